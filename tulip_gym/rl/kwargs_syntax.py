"""The ``policy_kwargs`` language: Zoo-style ``"dict(net_arch=[64, 64], activation_fn=nn.Tanh)"``
strings read as restricted literals, never with ``eval``.

A config file is data: a string in it must not reach arbitrary Python objects. So the text
is parsed with :func:`ast.parse` and only ``dict(k=v, ...)``, dict / list / tuple literals,
numbers (with a unary minus), strings, ``True/False/None`` and the names of
:data:`ALLOWED_NAMES` are accepted. Every such string is also valid Python with the names
RL Baselines3 Zoo defines (``nn`` = ``torch.nn``, ``th`` = ``torch``), so the Zoo, which does
``eval`` it, reads the same values.
"""

from __future__ import annotations

import ast
import importlib
from typing import Any

from tulip_gym.rl.errors import ConfigError

__all__ = ["ALLOWED_NAMES", "parse_kwargs_string", "parse_kwargs_value", "format_kwargs_string"]

#: The names a ``policy_kwargs`` string may use (module, attribute): activation functions and
#: an optimizer. Nothing else is looked up, so a config cannot reach other Python objects.
ALLOWED_NAMES: dict[str, tuple[str, str]] = {
    **{f"nn.{n}": ("torch.nn", n) for n in ("Tanh", "ReLU", "ELU", "LeakyReLU", "SiLU", "GELU")},
    "th.optim.Adam": ("torch.optim", "Adam"),
}


def _allowed_objects() -> dict[str, Any]:
    return {name: getattr(importlib.import_module(mod), attr) for name, (mod, attr) in ALLOWED_NAMES.items()}


def parse_kwargs_string(text: str | dict[str, Any] | None, what: str = "policy_kwargs") -> dict[str, Any]:
    """Parse a ``"dict(...)"`` / ``"{...}"`` string of the allowed forms (module doc) into a
    dict; a dict passes through (copied), None is ``{}``. Anything else (a call, an attribute,
    an operator) is a :class:`ConfigError` naming that piece and ``what``."""
    if text is None:
        return {}
    if isinstance(text, dict):
        return dict(text)
    if not isinstance(text, str):
        raise ConfigError(f"{what} must be a dict or a 'dict(...)' string, got {text!r}")
    value = parse_kwargs_value(text, what)
    if not isinstance(value, dict):
        raise ConfigError(f"{what} {text!r} is not a dict(...) or {{...}} expression")
    return value


def parse_kwargs_value(text: str, what: str) -> Any:
    """One value in the language of :func:`parse_kwargs_string` (e.g. ``"nn.ReLU"``)."""
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ConfigError(f"cannot parse {what} {text!r}: {exc.msg}") from None
    return _literal(tree.body, text, what, _allowed_objects())


def _literal(node: ast.AST, text: str, what: str, names: dict[str, Any]) -> Any:
    """The value of an allowed expression node (see :func:`parse_kwargs_string`)."""

    def sub(n: ast.AST) -> Any:
        return _literal(n, text, what, names)

    if isinstance(node, ast.Constant) and (node.value is None or type(node.value) in (bool, int, float, str)):
        return node.value
    if (isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub) and isinstance(node.operand, ast.Constant)
            and type(node.operand.value) in (int, float)):
        return -node.operand.value
    if isinstance(node, ast.List):
        return [sub(e) for e in node.elts]
    if isinstance(node, ast.Tuple):
        return tuple(sub(e) for e in node.elts)
    if isinstance(node, ast.Dict):
        out: dict[str, Any] = {}
        for k, v in zip(node.keys, node.values):
            if not (isinstance(k, ast.Constant) and isinstance(k.value, str)):
                piece = "**" + ast.unparse(v) if k is None else ast.unparse(k)
                raise ConfigError(f"{what} {text!r}: dict key {piece!r} must be a string literal")
            _put(out, k.value, sub(v), text, what)
        return out
    if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict"
            and not node.args and all(k.arg is not None for k in node.keywords)):
        out = {}
        for kw in node.keywords:
            _put(out, str(kw.arg), sub(kw.value), text, what)
        return out
    dotted = _dotted_name(node)
    if dotted in names:
        return names[dotted]
    raise ConfigError(
        f"{what} {text!r}: {ast.unparse(node)!r} is not allowed; allowed are dict(k=v, ...), "
        f"dict/list/tuple literals, numbers, strings, True/False/None and the names {sorted(names)}"
    )


def _put(out: dict[str, Any], key: str, value: Any, text: str, what: str) -> None:
    if key in out:
        raise ConfigError(f"{what} {text!r}: key {key!r} is given twice")
    out[key] = value


def _dotted_name(node: ast.AST) -> str | None:
    """``nn.Tanh`` for an attribute chain of plain names, else None."""
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if not isinstance(node, ast.Name):
        return None
    return ".".join([node.id, *reversed(parts)])


def format_kwargs_string(kwargs: dict[str, Any]) -> str:
    """Inverse of :func:`parse_kwargs_string`: ``dict(a=1, activation_fn=nn.Tanh)``."""
    spelled = {obj: name for name, obj in _allowed_objects().items()}

    def fmt(v: Any) -> str:
        if isinstance(v, dict):
            return "dict(" + ", ".join(f"{k}={fmt(x)}" for k, x in v.items()) + ")"
        if isinstance(v, type):
            if v not in spelled:
                raise ConfigError(f"{v!r} cannot be written in a policy_kwargs string; "
                                  f"allowed: {sorted(ALLOWED_NAMES)}")
            return spelled[v]
        if isinstance(v, (list, tuple)):
            inner = ", ".join(fmt(x) for x in v)
            return f"[{inner}]" if isinstance(v, list) else f"({inner}{',' if len(v) == 1 else ''})"
        return repr(v)

    return fmt(dict(kwargs))
