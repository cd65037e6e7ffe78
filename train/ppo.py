"""Train a (residual) PPO policy on a Tulip environment with stable-baselines3.

    python train/ppo.py --env TulipWalk                      # latest TulipWalk-v*, residual
    python train/ppo.py --env TulipStand --from-scratch -p n_steps=512 -p policy_kwargs.log_std_init=-1
    python train/ppo.py --resume runs/TulipStand-v0__0__20250101-120000

Hyperparameters come from ``configs/ppo.yaml`` (RL Baselines3 Zoo format, one entry per env id)
and ``-p key=value`` overrides (values parsed as YAML; ``policy_kwargs.<k>``, ``env_kwargs.<k>``
and ``normalize.<k>`` reach into the nested dicts). Every key and value is checked (known key,
type, range, the env accepts its kwargs, ``action_log_std`` names its actions, PPO accepts the
settings) before the run folder is created, so a bad argument stops with its name (exit 2)
and leaves nothing behind.

A run folder (``runs/<env>__<seed>__<time>/`` or ``--run-dir``) holds::

    config.yml      resolved hyperparameters (Zoo format, keyed by env id)
    args.json       the parsed arguments + library versions
    command.txt     the command line(s) (a resume that starts appends its own)
    train.lock      while training: the PID writing the folder (refuses a second writer)
    tb/             TensorBoard logs
    checkpoints/    rl_model_<steps>_steps.zip + rl_model_vecnormalize_<steps>_steps.npz (+ .zip.hmac)
    best/           best_model.zip + vecnormalize.npz (+ .zip.hmac; periodic deterministic evaluation)
    eval/           evaluations.npz of those evaluations
    model.zip, vecnormalize.npz, model.zip.hmac   the final model and its normalization statistics

Every model is saved with its statistics as a pair (:mod:`train.artifacts`): statistics (npz,
no pickle), model, then a record with both files' SHA-256 signed with this machine's key,
each written atomically; a pair is complete and trusted when its record verifies.

Ctrl-C or SIGTERM saves a checkpoint before exiting (exit code 130); ``--resume RUN_DIR``
continues from the newest of the checkpoints and the final model (normalization statistics
and step count included), falling back to the previous one when the newest cannot be loaded;
``--total-timesteps`` may extend a finished run. SB3 zips not signed here need ``--trust``.
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import dataclasses
import functools
import inspect
import io
import json
import math
import re
import shlex
import signal
import sys
import time
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as ``python train/ppo.py``: make the repo root importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym
import numpy as np
import yaml

import tulip_gym
from train.artifacts import ArtifactError, NormStats, RunLock, ensure_trust_key, read_model_pair, write_model_pair
from tulip_gym.envs import RESIDUAL_ONLY_KWARGS
from tulip_gym.policy import check_interface, env_interface

__all__ = [
    "main", "resolve_env_id", "load_config", "apply_overrides", "parse_kwargs_string",
    "format_kwargs_string", "ConfigError", "RunArtifacts", "find_model", "load_run",
    "make_vec_env", "DEFAULT_CONFIG", "KNOWN_KEYS", "ALLOWED_NAMES",
]

REPO_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_CONFIG = REPO_ROOT / "configs" / "ppo.yaml"

#: Every key a config entry may hold, with what it means. Zoo keys first, then ours.
KNOWN_KEYS: dict[str, str] = {
    "n_timesteps": "total environment steps to train for",
    "policy": "SB3 policy class name (MlpPolicy)",
    "n_envs": "number of parallel environments",
    "normalize": "VecNormalize on/off (bool) or its kwargs (dict or 'dict(...)' string)",
    "normalize_kwargs": "extra VecNormalize kwargs (merged into normalize)",
    "n_steps": "rollout length per environment",
    "batch_size": "minibatch size",
    "gamma": "discount factor",
    "gae_lambda": "GAE lambda",
    "n_epochs": "optimisation epochs per rollout",
    "learning_rate": "float or 'lin_<value>'",
    "ent_coef": "entropy bonus",
    "vf_coef": "value loss weight",
    "clip_range": "float or 'lin_<value>'",
    "clip_range_vf": "value clipping (null = off)",
    "max_grad_norm": "gradient clipping",
    "normalize_advantage": "normalize advantages per minibatch",
    "target_kl": "early stop an update past this KL (null = off)",
    "use_sde": "state-dependent exploration",
    "sde_sample_freq": "gSDE noise resampling period",
    "policy_kwargs": "policy constructor kwargs (Zoo-style 'dict(...)' string or dict)",
    "env_kwargs": "keyword arguments of gymnasium.make for the environment",
    "eval_freq": "timesteps between deterministic evaluations (best model); 0 = off",
    "n_eval_episodes": "episodes per evaluation",
    "save_freq": "timesteps between checkpoints; 0 = only at the end / on interrupt",
    "action_log_std": "initial log std per named action entry ({name: value}), overriding "
                      "policy_kwargs.log_std_init for those entries (names from env.action_names)",
}
_PPO_KEYS = ("n_steps", "batch_size", "gamma", "gae_lambda", "n_epochs", "learning_rate",
             "ent_coef", "vf_coef", "clip_range", "clip_range_vf", "max_grad_norm",
             "normalize_advantage", "target_kl", "use_sde", "sde_sample_freq")
_NESTED = ("policy_kwargs", "env_kwargs", "normalize")
_VEC_NORMALIZE_KEYS = ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "gamma", "epsilon",
                       "norm_obs_keys")
#: Which VecEnv runs the environments by default: measured with bench/ppo_throughput.py on
#: 2 cores (see docs/training.md); "dummy" (same process) beat "subproc".
DEFAULT_VEC_ENV = "dummy"
INTERRUPTED_EXIT_CODE = 130


class ConfigError(ValueError):
    """A bad env name, config key, override or run folder; the message names the culprit."""


# ---------------------------------------------------------------------------------- env names
def resolve_env_id(name: str) -> str:
    """``TulipWalk`` -> the latest registered ``TulipWalk-v<N>``; a full id must be registered.

    Raises :class:`ConfigError` naming the env and listing the registered Tulip ids.
    """
    registry = gym.registry
    if re.fullmatch(r".+-v\d+", name):
        if name in registry:
            return name
        candidates: list[str] = []
    else:
        pattern = re.compile(rf"{re.escape(name)}-v(\d+)")
        candidates = [k for k in registry if pattern.fullmatch(k)]
        if candidates:
            return max(candidates, key=lambda k: int(pattern.fullmatch(k).group(1)))  # type: ignore[union-attr]
    raise ConfigError(
        f"unknown environment {name!r}: it is not registered with gymnasium (is it implemented "
        f"yet?). Registered Tulip environments: {tulip_gym.ENV_IDS}"
    )


# ---------------------------------------------------------------------------------- config
#: The names a ``policy_kwargs`` string may use (module, attribute): activation functions and
#: an optimizer. Nothing else is looked up, so a config cannot reach other Python objects.
ALLOWED_NAMES: dict[str, tuple[str, str]] = {
    **{f"nn.{n}": ("torch.nn", n) for n in ("Tanh", "ReLU", "ELU", "LeakyReLU", "SiLU", "GELU")},
    "th.optim.Adam": ("torch.optim", "Adam"),
}


def _allowed_objects() -> dict[str, Any]:
    import importlib

    return {name: getattr(importlib.import_module(mod), attr) for name, (mod, attr) in ALLOWED_NAMES.items()}


def parse_kwargs_string(text: str | dict[str, Any] | None, what: str = "policy_kwargs") -> dict[str, Any]:
    """Parse a Zoo-style ``"dict(net_arch=[64, 64], activation_fn=nn.Tanh)"`` string, no ``eval``.

    The text is parsed with :func:`ast.parse` and only these are accepted: ``dict(k=v, ...)``,
    dict / list / tuple literals, numbers (with a unary minus), strings, ``True/False/None`` and
    the names of :data:`ALLOWED_NAMES`. Anything else (a call, an attribute, an operator) is a
    :class:`ConfigError` naming that piece. A dict passes through (copied).
    """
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
    """One value in the ``policy_kwargs`` language of :func:`parse_kwargs_string`."""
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


def _policy_kwarg_names() -> set[str]:
    from stable_baselines3.common.policies import ActorCriticPolicy

    sig = inspect.signature(ActorCriticPolicy.__init__)
    return set(sig.parameters) - {"self", "observation_space", "action_space", "lr_schedule"}


def _normalize_dict(value: Any) -> dict[str, Any] | None:
    """``normalize`` as VecNormalize kwargs (keys and values checked), or None when off."""
    if value is False or value is None:
        return None
    if value is True:
        return {}
    out = parse_kwargs_string(value, "normalize")
    bad = sorted(set(out) - set(_VEC_NORMALIZE_KEYS))
    if bad:
        raise ConfigError(f"unknown normalize key(s) {bad}; VecNormalize takes {_VEC_NORMALIZE_KEYS}")
    for key, value in out.items():
        problem = _VEC_NORMALIZE_RULES[key](value)
        if problem:
            raise ConfigError(f"normalize.{key} must be {problem}, got {value!r}")
    return out


def _normalize_config(cfg: dict[str, Any]) -> dict[str, Any] | None:
    """VecNormalize kwargs of an entry (``normalize`` merged with ``normalize_kwargs``), or None."""
    norm = _normalize_dict(cfg.get("normalize", False))
    if norm is None:
        return None
    return {**norm, **_normalize_dict(cfg.get("normalize_kwargs") or True)}


# Value rules: each returns None when the value is fine, else what it must be (for the message).
def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _int_at_least(low: int) -> Callable[[Any], str | None]:
    return lambda v: None if isinstance(v, int) and not isinstance(v, bool) and v >= low else f"an integer >= {low}"


def _number_in(low: float, high: float, low_open: bool = False) -> Callable[[Any], str | None]:
    def rule(v: Any) -> str | None:
        ok = _is_number(v) and (v > low if low_open else v >= low) and v <= high
        return None if ok else f"a number in {'(' if low_open else '['}{low}, {high}]"
    return rule


def _positive(v: Any) -> str | None:
    return None if _is_number(v) and v > 0 else "a positive number"


def _non_negative(v: Any) -> str | None:
    return None if _is_number(v) and v >= 0 else "a number >= 0"


def _optional(rule: Callable[[Any], str | None]) -> Callable[[Any], str | None]:
    return lambda v: None if v is None else (None if rule(v) is None else f"null or {rule(v)}")


def _boolean(v: Any) -> str | None:
    return None if isinstance(v, bool) else "true or false"


def _schedule_rule(v: Any) -> str | None:
    try:
        _schedule(v, "value")
    except ConfigError:
        return "a positive number or 'lin_<positive number>'"
    return None


def _timesteps(v: Any) -> str | None:
    return None if _is_number(v) and v >= 1 and float(v).is_integer() else "a whole number >= 1"


def _policy_name(v: Any) -> str | None:
    from stable_baselines3 import PPO

    return None if v in PPO.policy_aliases else f"one of {sorted(PPO.policy_aliases)}"


def _log_std_map(v: Any) -> str | None:
    ok = isinstance(v, dict) and all(isinstance(k, str) and _is_number(x) for k, x in v.items())
    return None if ok else "a mapping of action names to finite numbers"


#: The checks of each plain config key's value (nested ones are checked by their parsers).
_VALUE_RULES: dict[str, Callable[[Any], str | None]] = {
    "n_timesteps": _timesteps,
    "policy": _policy_name,
    "n_envs": _int_at_least(1),
    "n_steps": _int_at_least(1),
    "batch_size": _int_at_least(1),
    "n_epochs": _int_at_least(1),
    "gamma": _number_in(0.0, 1.0, low_open=True),
    "gae_lambda": _number_in(0.0, 1.0),
    "learning_rate": _schedule_rule,
    "clip_range": _schedule_rule,
    "ent_coef": _non_negative,
    "vf_coef": _non_negative,
    "clip_range_vf": _optional(_positive),
    "max_grad_norm": _positive,
    "normalize_advantage": _boolean,
    "target_kl": _optional(_positive),
    "use_sde": _boolean,
    "sde_sample_freq": _int_at_least(-1),
    "eval_freq": _int_at_least(0),
    "n_eval_episodes": _int_at_least(1),
    "save_freq": _int_at_least(0),
    "action_log_std": _log_std_map,
}
_VEC_NORMALIZE_RULES: dict[str, Callable[[Any], str | None]] = {
    "norm_obs": _boolean, "norm_reward": _boolean, "clip_obs": _positive, "clip_reward": _positive,
    "gamma": _number_in(0.0, 1.0, low_open=True), "epsilon": _positive,
    "norm_obs_keys": lambda v: None if v is None else "null (the observations are one array)",
}


def validate_entry(env_id: str, entry: dict[str, Any]) -> None:
    """Check one config entry: every key known, every value of the right type and range,
    nested kwargs parse (see :data:`_VALUE_RULES`)."""
    if not isinstance(entry, dict):
        raise ConfigError(f"config entry for {env_id!r} must be a mapping, got {entry!r}")
    unknown = sorted(set(entry) - set(KNOWN_KEYS))
    if unknown:
        raise ConfigError(
            f"unknown config key(s) {unknown} for {env_id!r}; known keys: {sorted(KNOWN_KEYS)}"
        )
    pk = parse_kwargs_string(entry.get("policy_kwargs"), f"policy_kwargs of {env_id}")
    bad = sorted(set(pk) - _policy_kwarg_names())
    if bad:
        raise ConfigError(f"unknown policy_kwargs key(s) {bad} for {env_id!r}")
    _normalize_config(entry)
    if not isinstance(entry.get("env_kwargs", {}), dict):
        raise ConfigError(f"env_kwargs of {env_id!r} must be a mapping")
    for key, rule in _VALUE_RULES.items():
        if key in entry:
            problem = rule(entry[key])
            if problem:
                raise ConfigError(f"{key} of {env_id!r} must be {problem}, got {entry[key]!r}")


def _check_rollout(cfg: dict[str, Any]) -> None:
    """The rollout/minibatch sizes PPO needs: n_steps * n_envs holds at least one minibatch,
    and normalized advantages need more than one sample (SB3 asserts both deep inside)."""
    from stable_baselines3 import PPO

    defaults = {k: v.default for k, v in inspect.signature(PPO.__init__).parameters.items()}
    n_steps = int(cfg.get("n_steps", defaults["n_steps"]))
    batch = int(cfg.get("batch_size", defaults["batch_size"]))
    n_envs = int(cfg.get("n_envs", 1))
    buffer = n_steps * n_envs
    if batch > buffer:
        raise ConfigError(f"batch_size {batch} is larger than the rollout n_steps * n_envs = "
                          f"{n_steps} * {n_envs} = {buffer}; lower batch_size or raise n_steps / n_envs")
    if cfg.get("normalize_advantage", defaults["normalize_advantage"]) and (batch < 2 or buffer < 2):
        raise ConfigError(f"normalize_advantage needs batch_size >= 2 and n_steps * n_envs >= 2, got "
                          f"batch_size {batch}, n_steps * n_envs = {buffer}")


def load_config(path: str | Path, env_id: str) -> dict[str, Any]:
    """The validated entry for ``env_id`` of a Zoo-format yaml file (all entries are checked)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"config file not found: {path}")
    data = yaml.safe_load(path.read_text()) or {}
    if not isinstance(data, dict):
        raise ConfigError(f"config {path} must map env ids to hyperparameters")
    for key, entry in data.items():
        validate_entry(key, entry)
    if env_id not in data:
        raise ConfigError(f"config {path} has no entry for {env_id!r}; it has {sorted(data)}")
    return dict(data[env_id])


def _number_or_yaml(raw: str) -> Any:
    """YAML value of an override, reading ``1e-4`` as a float (YAML 1.1 wants ``1.0e-4``)."""
    value = yaml.safe_load(raw)
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


def apply_overrides(cfg: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Apply ``key=value`` overrides (YAML values); ``policy_kwargs.k=v`` etc. set nested keys."""
    out = dict(cfg)
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override {item!r} must look like key=value")
        key, raw = item.split("=", 1)
        key = key.strip()
        try:
            value = _number_or_yaml(raw)
        except yaml.YAMLError as exc:
            raise ConfigError(f"override {item!r}: value is not valid YAML ({exc})") from None
        top, _, sub = key.partition(".")
        if top not in KNOWN_KEYS:
            raise ConfigError(f"unknown override key {top!r} (in {item!r}); known keys: {sorted(KNOWN_KEYS)}")
        if not sub:
            out[top] = value
            continue
        if top not in _NESTED:
            raise ConfigError(f"override {item!r}: only {list(_NESTED)} have nested keys")
        nested = _normalize_dict(out.get(top)) if top == "normalize" else parse_kwargs_string(out.get(top), top)
        nested = dict(nested or {})
        if top == "policy_kwargs" and isinstance(value, str) and value in ALLOWED_NAMES:
            value = parse_kwargs_value(value, key)
        nested[sub] = value
        out[top] = format_kwargs_string(nested) if top == "policy_kwargs" else nested
    validate_entry("the overrides", out)
    return out


def _schedule(value: Any, what: str) -> float | Callable[[float], float]:
    """A positive float, or ``"lin_<x>"`` -> progress_remaining * x (the Zoo's linear schedule)."""
    if isinstance(value, str):
        m = re.fullmatch(r"lin_(.+)", value)
        try:
            start = float(m.group(1)) if m else math.nan
        except ValueError:
            start = math.nan
        if not (math.isfinite(start) and start > 0):
            raise ConfigError(f"{what} {value!r} must be a positive number or 'lin_<positive number>'")
        return _LinearSchedule(start)
    if not _is_number(value) or value <= 0:
        raise ConfigError(f"{what} must be a positive number or 'lin_<positive number>', got {value!r}")
    return float(value)


@dataclasses.dataclass(frozen=True)
class _LinearSchedule:
    """Linear decay ``progress_remaining * start`` (picklable, unlike a lambda)."""

    start: float

    def __call__(self, progress_remaining: float) -> float:
        return progress_remaining * self.start


# ---------------------------------------------------------------------------------- envs
def make_vec_env(env_id: str, n_envs: int, seed: int, env_kwargs: dict[str, Any], vec_env: str = DEFAULT_VEC_ENV):
    """``n_envs`` Monitor-wrapped copies of ``env_id`` in a Dummy- or SubprocVecEnv."""
    from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    classes = {"dummy": DummyVecEnv, "subproc": SubprocVecEnv}
    if vec_env not in classes:
        raise ConfigError(f"unknown vec env {vec_env!r}; choose from {sorted(classes)}")
    if n_envs < 1:
        raise ConfigError(f"n_envs must be >= 1, got {n_envs}")
    kwargs = {"start_method": "forkserver"} if vec_env == "subproc" else None
    return sb3_make_vec_env(functools.partial(_make_registered, env_id), n_envs=n_envs, seed=seed,
                            env_kwargs=env_kwargs, vec_env_cls=classes[vec_env], vec_env_kwargs=kwargs)


def _make_registered(env_id: str, **kwargs: Any) -> gym.Env:
    """``gymnasium.make`` after registering the Tulip envs (subprocess workers start bare)."""
    import tulip_gym  # noqa: F401

    return gym.make(env_id, **kwargs)


def _check_env_kwargs(env_id: str, env_kwargs: dict[str, Any]) -> list[str]:
    """Build the env once so that a bad env_kwargs key or value (the envs raise TypeError for an
    unknown key, ValueError for a bad value) fails before any folder is written; returns the
    env's action names (for ``action_log_std``)."""
    try:
        env = gym.make(env_id, **env_kwargs)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"env_kwargs {env_kwargs} rejected by {env_id}: {exc}") from None
    try:
        return list(env.unwrapped.action_names)
    finally:
        env.close()


# ---------------------------------------------------------------------------------- run folders
_CHECKPOINT_RE = re.compile(r"rl_model_(\d+)_steps\.zip")


@dataclasses.dataclass(frozen=True)
class RunArtifacts:
    """The paths inside one run folder (see module doc)."""

    root: Path

    config = property(lambda self: self.root / "config.yml")
    args = property(lambda self: self.root / "args.json")
    command = property(lambda self: self.root / "command.txt")
    tb = property(lambda self: self.root / "tb")
    checkpoints = property(lambda self: self.root / "checkpoints")
    best = property(lambda self: self.root / "best")
    eval = property(lambda self: self.root / "eval")
    model = property(lambda self: self.root / "model.zip")
    vecnormalize = property(lambda self: self.root / STATS_FILE)
    best_model = property(lambda self: self.best / "best_model.zip")

    def checkpoint_list(self) -> list[tuple[int, Path, Path]]:
        """(steps, model.zip, statistics .npz) of every checkpoint, oldest first."""
        out = []
        for p in self.checkpoints.glob("rl_model_*_steps.zip"):
            m = _CHECKPOINT_RE.fullmatch(p.name)
            if m:
                steps = int(m.group(1))
                out.append((steps, p, self.checkpoints / f"rl_model_vecnormalize_{steps}_steps.npz"))
        return sorted(out)

    def resume_candidates(self) -> list[tuple[int | None, Path, Path]]:
        """(steps, model, statistics) of the checkpoints and the final model, newest first.

        The final model's step count is read from the zip's ``data`` JSON (no unpickling); at
        equal steps it comes first, as it is saved after the last update while a checkpoint
        at the same count is saved before it. A final model whose step count cannot be read
        (steps None) may be the newest, so it comes first: loading it says what is wrong.
        """
        out: list[tuple[float, int, Path, Path]] = [(s, 0, z, v) for s, z, v in self.checkpoint_list()]
        if self.model.is_file():
            steps = model_steps(self.model)
            out.append((math.inf if steps is None else steps, 1, self.model, self.vecnormalize))
        out.sort(key=lambda c: (c[0], c[1]), reverse=True)
        return [(None if s == math.inf else int(s), z, v) for s, _, z, v in out]

    def read_config(self) -> tuple[str, dict[str, Any]]:
        """(env id, resolved hyperparameters) of the run."""
        if not self.config.is_file():
            raise ConfigError(f"{self.root} is not a run folder (no config.yml)")
        data = yaml.safe_load(self.config.read_text())
        if not (isinstance(data, dict) and len(data) == 1 and isinstance(next(iter(data.values())), dict)):
            raise ConfigError(f"{self.config} must hold one env id mapped to its hyperparameters")
        (env_id, cfg), = data.items()
        return env_id, cfg


STATS_FILE = "vecnormalize.npz"


def model_steps(model_zip: Path) -> int | None:
    """``num_timesteps`` of an SB3 zip, read from its ``data`` JSON without unpickling anything
    (None when the zip or the entry is unreadable)."""
    try:
        with zipfile.ZipFile(model_zip) as z:
            steps = json.loads(z.read("data")).get("num_timesteps")
    except (zipfile.BadZipFile, OSError, KeyError, ValueError, AttributeError):
        return None
    return steps if isinstance(steps, int) and not isinstance(steps, bool) else None


def _stats_file_for(model_path: Path) -> Path:
    """Where the ``.npz`` statistics of a model file are (beside it; may not exist)."""
    m = _CHECKPOINT_RE.fullmatch(model_path.name)
    return model_path.with_name(f"rl_model_vecnormalize_{m.group(1)}_steps.npz" if m else STATS_FILE)


def _stats_or_legacy(stats: Path) -> Path:
    """The ``.npz`` statistics, or the legacy ``.pkl`` of that name when only it exists."""
    legacy = stats.with_suffix(".pkl")
    return legacy if not stats.is_file() and legacy.is_file() else stats


def vecnormalize_for(model_path: Path) -> Path | None:
    """The normalization statistics saved next to a model file: the ``.npz``, else a legacy
    ``.pkl`` (which only loads with trust); None if it has none."""
    path = _stats_or_legacy(_stats_file_for(model_path))
    return path if path.is_file() else None


def find_model(run_or_model: str | Path, which: str = "final") -> Path:
    """A model file: the path itself, or in a run folder the final / best / last checkpoint.

    ``which="final"`` falls back to the newest checkpoint when the run has no final model yet.
    """
    path = Path(run_or_model)
    if path.is_file():
        return path
    run = RunArtifacts(path)
    if not path.is_dir():
        raise FileNotFoundError(f"no run folder or model file at {path}")
    last = run.checkpoint_list()
    choices = {
        "final": run.model if run.model.is_file() else (last[-1][1] if last else None),
        "best": run.best_model if run.best_model.is_file() else None,
        "last": last[-1][1] if last else None,
    }
    if which not in choices:
        raise ValueError(f"which must be one of {sorted(choices)}, got {which!r}")
    if choices[which] is None:
        raise FileNotFoundError(f"run {path} has no {which} model")
    return choices[which]


def _run_root_of(model_path: Path) -> RunArtifacts | None:
    for parent in (model_path.parent, model_path.parent.parent):
        if (parent / "config.yml").is_file():
            return RunArtifacts(parent)
    return None


@dataclasses.dataclass
class LoadedRun:
    """A trained model with what is needed to act: its normalization and env settings."""

    model: Any  # stable_baselines3.PPO
    obs_normalizer: NormStats | None  # obs_rms, clip_obs, epsilon, normalize_obs
    env_id: str
    env_kwargs: dict[str, Any]
    model_path: Path
    _interface: dict[str, Any] | None = dataclasses.field(default=None, repr=False)

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """Observation as the policy sees it: (obs - mean) / sqrt(var + eps), clipped."""
        if self.obs_normalizer is None or not self.obs_normalizer.norm_obs:
            return np.asarray(obs, dtype=np.float64)
        return self.obs_normalizer.normalize_obs(np.asarray(obs, dtype=np.float64))

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic action for one observation (or a batch)."""
        action, _ = self.model.predict(self.normalize(obs), deterministic=True)
        return action

    def interface(self) -> dict[str, Any]:
        """What the policy expects of an env (:func:`tulip_gym.policy.env_interface` of the env
        it was trained in)."""
        if self._interface is None:
            env = gym.make(self.env_id, **self.env_kwargs)
            try:
                self._interface = env_interface(env)
            finally:
                env.close()
        return self._interface

    def check_env(self, env: Any) -> None:
        """Raise :class:`PolicyMismatchError` if ``env`` contradicts the training env (the
        same check as :meth:`tulip_gym.policy.OnnxPolicy.check_env`)."""
        check_interface(self.interface(), env, f"policy {self.model_path}")


def load_run(run_or_model: str | Path, which: str = "final", trust: bool = False) -> LoadedRun:
    """Load a model (+ its normalization statistics and the run's env settings) for evaluation.

    The model zip must be signed by a run on this machine (:func:`train.artifacts.read_model_pair`)
    unless ``trust=True``; statistics are read from the pickle-free ``.npz``.
    """
    from stable_baselines3 import PPO

    model_path = find_model(run_or_model, which)
    run = _run_root_of(model_path)
    if run is None:
        raise ConfigError(f"{model_path} is not inside a run folder (no config.yml next to it)")
    env_id, cfg = run.read_config()
    vn_path = vecnormalize_for(model_path)
    if vn_path is None and cfg.get("normalize"):
        raise FileNotFoundError(f"{model_path} was trained with normalization but has no statistics file "
                                f"({STATS_FILE} beside it)")
    pair = read_model_pair(model_path, vn_path, trust=trust)
    model = PPO.load(io.BytesIO(pair.model_bytes), device="cpu")
    return LoadedRun(model, pair.stats, env_id, dict(cfg.get("env_kwargs") or {}), model_path)


# ---------------------------------------------------------------------------------- callbacks
def _callbacks(run: RunArtifacts, cfg: dict[str, Any], env_id: str, n_envs: int, seed: int,
               done_steps: int = 0) -> list:
    """Atomic checkpoints with their statistics, and periodic evaluation keeping the best model
    (also saved as a signed pair: SB3's own savers write in place)."""
    from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
    from stable_baselines3.common.vec_env import VecNormalize

    class Checkpoint(BaseCallback):
        """Every ``every`` calls (``save_freq`` timesteps over ``n_envs``), as SB3's
        CheckpointCallback counts, save a checkpoint pair atomically."""

        def __init__(self, every: int) -> None:
            super().__init__()
            self.every = every

        def _on_step(self) -> bool:
            if self.n_calls % self.every == 0:
                _save_checkpoint(self.model, run)
            return True

    class SaveBest(BaseCallback):
        """Save the new best model with the training statistics as a signed pair."""

        def _on_step(self) -> bool:
            write_model_pair(self.model, run.best_model, run.best / STATS_FILE)
            return True

    out: list = []
    save_freq = int(cfg.get("save_freq", 0) or 0)
    if save_freq > 0:
        out.append(Checkpoint(max(save_freq // n_envs, 1)))
    eval_freq = int(cfg.get("eval_freq", 0) or 0)
    if eval_freq > 0:
        eval_env = make_vec_env(env_id, 1, seed + 10_000, dict(cfg.get("env_kwargs") or {}), "dummy")
        norm = _normalize_config(cfg)
        if norm is not None:
            eval_env = VecNormalize(eval_env, training=False, norm_reward=False,
                                    **{k: v for k, v in norm.items() if k != "norm_reward"})
        cb = EvalCallback(eval_env, callback_on_new_best=SaveBest(),
                          n_eval_episodes=int(cfg.get("n_eval_episodes", 5)),
                          eval_freq=max(eval_freq // n_envs, 1), log_path=str(run.eval),
                          best_model_save_path=None, deterministic=True, verbose=0)
        _restore_eval_history(cb, run, done_steps)
        out.append(cb)
    return out


def _restore_eval_history(cb: Any, run: RunArtifacts, done_steps: int) -> None:
    """On resume, keep earlier evaluations (and the best score) instead of overwriting them;
    those made after the checkpoint (``done_steps``) are dropped, as that stretch is redone.
    An unreadable history (SB3 writes it in place: a kill can cut it) is named and restarted."""
    path = run.eval / "evaluations.npz"
    if not path.is_file():
        return
    try:
        with np.load(path, allow_pickle=False) as old:
            keep = np.asarray(old["timesteps"]) <= done_steps
            timesteps, results, lengths = old["timesteps"][keep], old["results"][keep], old["ep_lengths"][keep]
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
        print(f"cannot read the evaluation history {path} ({exc}); it starts afresh")
        return
    cb.evaluations_timesteps = list(timesteps)
    cb.evaluations_results = [list(r) for r in results]
    cb.evaluations_length = [list(r) for r in lengths]
    if cb.evaluations_results:
        cb.best_mean_reward = float(max(np.mean(r) for r in cb.evaluations_results))


#: Hook for tests: extra callbacks appended to the training callbacks.
extra_callbacks: Callable[[], list] = lambda: []  # noqa: E731


@contextlib.contextmanager
def _sigterm_as_keyboard_interrupt() -> Iterator[None]:
    """Turn SIGTERM into KeyboardInterrupt while training, so both save a checkpoint."""

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _save_checkpoint(model: Any, run: RunArtifacts) -> Path:
    """Save model + statistics as the pair ``checkpoints/rl_model_<steps>_steps``; return the zip."""
    steps = int(model.num_timesteps)
    path = run.checkpoints / f"rl_model_{steps}_steps.zip"
    return write_model_pair(model, path, run.checkpoints / f"rl_model_vecnormalize_{steps}_steps.npz")


# ---------------------------------------------------------------------------------- main
def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="train/ppo.py", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", help="env id or bare name (TulipWalk -> latest TulipWalk-v*)")
    p.add_argument("--config", default=str(DEFAULT_CONFIG), help="Zoo-format hyperparameter yaml")
    p.add_argument("--total-timesteps", type=int, help="override n_timesteps")
    p.add_argument("--n-envs", type=int, help="override n_envs")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--from-scratch", action="store_true",
                   help="absolute setpoints (residual=False): no baseline under the policy")
    p.add_argument("--run-dir", help="run folder (default runs/<env>__<seed>__<time>)")
    p.add_argument("--runs-root", default="runs", help="where default run folders go")
    p.add_argument("--resume", metavar="RUN_DIR",
                   help="continue a run from the newest of its checkpoints and final model")
    p.add_argument("--trust", action="store_true",
                   help="with --resume: load model zips / .pkl statistics not written by a run on this "
                        "machine (they can run code when loaded: only for files you trust)")
    p.add_argument("-p", "--param", action="append", default=[], metavar="KEY=VALUE",
                   help="hyperparameter override (YAML value), repeatable")
    p.add_argument("--vec-env", choices=("dummy", "subproc"), default=DEFAULT_VEC_ENV)
    p.add_argument("--device", default="cpu", help="torch device (MLP PPO is fastest on cpu)")
    p.add_argument("--torch-threads", type=int, default=1,
                   help="torch CPU threads (default 1: with the small MLPs one thread is as fast, "
                        "and two runs side by side on two cores were 10x slower with torch's default)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--verbose", type=int, default=0)
    return p


def _check_args(args: argparse.Namespace) -> None:
    """The command-line values that the config checks do not see."""
    import torch

    for name, value, low in (("--torch-threads", args.torch_threads, 1), ("--n-envs", args.n_envs, 1),
                             ("--total-timesteps", args.total_timesteps, 1), ("--seed", args.seed, 0),
                             ("--verbose", args.verbose, 0)):
        if value is not None and value < low:
            raise ConfigError(f"{name} must be >= {low}, got {value}")
    try:
        torch.device(args.device)
    except RuntimeError as exc:
        raise ConfigError(f"--device {args.device!r} is not a torch device ({exc})") from None
    if args.trust and not args.resume:
        raise ConfigError("--trust only applies to --resume (a new run loads no files)")


def _resolve(args: argparse.Namespace) -> tuple[str, dict[str, Any]]:
    env_id = resolve_env_id(args.env)
    cfg = apply_overrides(load_config(args.config, env_id), args.param)
    if args.total_timesteps is not None:
        cfg["n_timesteps"] = args.total_timesteps
    if args.n_envs is not None:
        cfg["n_envs"] = args.n_envs
    env_kwargs = dict(cfg.get("env_kwargs") or {})
    if args.from_scratch:
        env_kwargs["residual"] = False
        dropped = sorted(k for k in env_kwargs if k in RESIDUAL_ONLY_KWARGS)
        for k in dropped:
            del env_kwargs[k]
        if dropped:
            print(f"--from-scratch: dropped residual-only env_kwargs {dropped}")
    cfg["env_kwargs"] = env_kwargs
    cfg["policy_kwargs"] = format_kwargs_string(parse_kwargs_string(cfg.get("policy_kwargs")))
    cfg["n_timesteps"] = int(float(cfg.get("n_timesteps", 0)))
    if cfg["n_timesteps"] <= 0:
        raise ConfigError(f"n_timesteps must be positive, got {cfg['n_timesteps']}")
    _check_rollout(cfg)
    return env_id, cfg


def _versions() -> dict[str, str]:
    import stable_baselines3
    import torch

    return {"tulip_gym": tulip_gym.__version__, "stable_baselines3": stable_baselines3.__version__,
            "torch": torch.__version__, "gymnasium": gym.__version__, "python": sys.version.split()[0]}


@dataclasses.dataclass
class _Start:
    """A run ready to learn: its model, folder (locked) and what to record once it starts."""

    run: RunArtifacts
    lock: RunLock
    env_id: str
    cfg: dict[str, Any]
    model: Any
    steps: int  # timesteps still to learn (<= 0: nothing to do)
    reset: bool  # reset the step counter (a new run) or continue it (a resume)
    record: Callable[[], None]  # writes config / args / command line when learning starts


def main(argv: list[str] | None = None) -> int:
    """Train (or resume) one run; returns 0, or 130 when interrupted (checkpoint saved).

    Bad arguments, configs, env kwargs, busy or unusable run folders stop with a parser error
    (exit code 2) before anything is written.
    """
    parser = _parser()
    args = parser.parse_args(argv)
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        _check_args(args)
        import torch

        torch.set_num_threads(args.torch_threads)
        ensure_trust_key()  # every model this run saves is signed with it
        start = _prepare_resume(args, argv) if args.resume else _prepare_new(args, argv)
    except (ConfigError, ArtifactError) as exc:
        parser.error(str(exc))
    try:
        if start.steps <= 0:
            _close_quietly(start.model.get_env())
            print("nothing left to train")
            return 0
        start.record()
        return _learn(start.model, start.run, start.cfg, start.env_id, args, start.steps, start.reset)
    finally:
        start.lock.release()


def _prepare_new(args: argparse.Namespace, argv: list[str]) -> _Start:
    """Validate everything and build the model, then create and lock the run folder."""
    if not args.env:
        raise ConfigError("--env is required (or --resume RUN_DIR)")
    env_id, cfg = _resolve(args)
    action_names = _check_env_kwargs(env_id, cfg["env_kwargs"])
    log_std = _check_action_log_std(cfg.get("action_log_std") or {}, action_names, bool(args.from_scratch))
    stamp = time.strftime("%Y%m%d-%H%M%S")
    root = Path(args.run_dir) if args.run_dir else Path(args.runs_root) / f"{env_id}__{args.seed}__{stamp}"
    if root.exists() and (not root.is_dir() or any(root.iterdir())):
        raise ConfigError(f"run folder {root} exists and is not empty; use --resume {root}")
    run = RunArtifacts(root)
    venv = _training_env(env_id, cfg, args.seed, args.vec_env)
    try:
        model = _new_model(cfg, venv, run, args)
        _apply_action_log_std(model, log_std, action_names)
        root.mkdir(parents=True, exist_ok=True)
        lock = RunLock(root)
        lock.acquire()
    except BaseException:
        venv.close()
        raise

    def record() -> None:
        run.config.write_text(yaml.safe_dump({env_id: cfg}, sort_keys=False))
        run.args.write_text(json.dumps({**vars(args), "env_id": env_id, "versions": _versions()}, indent=2))
        run.command.write_text(_command_line(argv) + "\n")
        print(f"run folder: {root}")

    return _Start(run, lock, env_id, cfg, model, cfg["n_timesteps"], True, record)


def _command_line(argv: list[str]) -> str:
    return shlex.join(["python", "train/ppo.py", *argv])


def _training_env(env_id: str, cfg: dict[str, Any], seed: int, vec_env: str, stats: NormStats | None = None):
    """The training VecEnv: normalized with ``stats`` (a resume) or fresh statistics."""
    venv = make_vec_env(env_id, int(cfg.get("n_envs", 1)), seed, cfg["env_kwargs"], vec_env)
    norm = _normalize_config(cfg)
    if stats is not None:
        try:
            return stats.to_vec_normalize(venv, training=True)
        except BaseException:
            venv.close()
            raise
    if norm is not None:
        from stable_baselines3.common.vec_env import VecNormalize

        return VecNormalize(venv, **{"gamma": float(cfg.get("gamma", 0.99)), **norm})
    return venv


def _new_model(cfg: dict[str, Any], venv: Any, run: RunArtifacts, args: argparse.Namespace):
    """PPO with the config's settings; a setting PPO or the policy rejects is a ConfigError."""
    from stable_baselines3 import PPO

    kwargs = {k: cfg[k] for k in _PPO_KEYS if k in cfg}
    for key in ("learning_rate", "clip_range"):
        if key in kwargs:
            kwargs[key] = _schedule(kwargs[key], key)
    try:
        return PPO(cfg.get("policy", "MlpPolicy"), venv, seed=args.seed, device=args.device,
                   tensorboard_log=str(run.tb), verbose=args.verbose,
                   policy_kwargs=parse_kwargs_string(cfg.get("policy_kwargs")), **kwargs)
    except (TypeError, ValueError, AssertionError, RuntimeError) as exc:
        raise ConfigError(f"PPO rejected the configuration (policy_kwargs "
                          f"{cfg.get('policy_kwargs')!r}, PPO settings {kwargs}): {exc}") from None


def _check_action_log_std(per_action: Any, action_names: list[str], from_scratch: bool) -> dict[str, float]:
    """The ``action_log_std`` entries to set, checked against the env's action names. From
    scratch, entries the env lacks (residual-only ones) are dropped with a message; otherwise an
    unknown name is an error, as is a value that is not a finite number."""
    if _log_std_map(per_action):
        raise ConfigError(f"action_log_std must map action names to finite numbers, got {per_action!r}")
    missing = sorted(set(per_action) - set(action_names))
    if missing and not from_scratch:
        raise ConfigError(f"action_log_std names unknown action entries {missing}; "
                          f"the env's are {action_names}")
    if missing:
        print(f"--from-scratch: dropped action_log_std for absent action entries {missing}")
    return {k: float(v) for k, v in per_action.items() if k in action_names}


def _apply_action_log_std(model: Any, per_action: dict[str, float], action_names: list[str]) -> None:
    import torch

    with torch.no_grad():
        for name, value in per_action.items():
            model.policy.log_std[action_names.index(name)] = value


def _set_action_log_std(model: Any, per_action: dict[str, float], action_names: list[str],
                        from_scratch: bool) -> None:
    """Set the initial log std of named action entries (e.g. a task entry that needs more
    exploration than the joint residuals), checked as :func:`_check_action_log_std` does."""
    _apply_action_log_std(model, _check_action_log_std(per_action, action_names, from_scratch), action_names)


def _learn(model: Any, run: RunArtifacts, cfg: dict[str, Any], env_id: str, args: argparse.Namespace,
           steps: int, reset: bool) -> int:
    """Learn ``steps`` more timesteps; save a checkpoint on Ctrl-C/SIGTERM, the final model at the end."""
    callbacks = (_callbacks(run, cfg, env_id, model.n_envs, args.seed, int(model.num_timesteps))
                 + list(extra_callbacks()))
    try:
        with _sigterm_as_keyboard_interrupt():
            model.learn(steps, callback=callbacks, progress_bar=not args.no_progress,
                        reset_num_timesteps=reset, tb_log_name="PPO")
    except KeyboardInterrupt:
        path = _save_checkpoint(model, run)
        print(f"\ninterrupted at {model.num_timesteps} steps: saved {path}; "
              f"continue with: python train/ppo.py --resume {run.root}")
        return INTERRUPTED_EXIT_CODE
    finally:
        _close_quietly(model.get_env())
    write_model_pair(model, run.model, run.vecnormalize)
    print(f"done: {model.num_timesteps} steps; final model {run.model}")
    return 0


def _close_quietly(venv: Any) -> None:
    """Close the envs; subprocess workers may already be gone after Ctrl-C (SIGINT hits them too)."""
    try:
        venv.close()
    except (EOFError, BrokenPipeError, ConnectionResetError) as exc:
        print(f"(vec env workers already stopped: {type(exc).__name__})")


_RESUME_FIXED = ("env", "from_scratch", "run_dir", "param", "seed")
#: What loading a resume candidate can raise when the file is damaged or not ours.
_LOAD_ERRORS = (ArtifactError, zipfile.BadZipFile, OSError, ValueError, KeyError, EOFError, RuntimeError)


def _prepare_resume(args: argparse.Namespace, argv: list[str]) -> _Start:
    """Lock the run and load the newest loadable of its checkpoints and final model."""
    run = RunArtifacts(Path(args.resume))
    if not run.root.is_dir():
        raise ConfigError(f"--resume {run.root}: no such run folder")
    env_id, cfg = run.read_config()
    try:
        saved = json.loads(run.args.read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(f"cannot read {run.args} ({exc})") from None
    defaults = vars(_parser().parse_args([]))
    changed = [k for k in _RESUME_FIXED if getattr(args, k) != defaults[k] and getattr(args, k) != saved.get(k)]
    if changed:
        raise ConfigError(f"--resume continues a run as it was configured; cannot change {changed}")
    if args.total_timesteps is not None:
        cfg["n_timesteps"] = args.total_timesteps
    if args.n_envs is not None:
        cfg["n_envs"] = args.n_envs
    validate_entry(f"{env_id} (in {run.config})", cfg)
    _check_rollout(cfg)
    lock = RunLock(run.root)
    lock.acquire()
    try:
        seed = int(saved.get("seed", 0))
        model, steps, path = _load_newest(run, env_id, cfg, seed, args)
    except BaseException:
        lock.release()
        raise
    remaining = int(cfg["n_timesteps"]) - steps
    print(f"resuming {run.root} from {path.relative_to(run.root)} ({steps} steps, {max(remaining, 0)} to go)")
    args.seed = seed

    def record() -> None:
        if args.total_timesteps is not None:
            run.config.write_text(yaml.safe_dump({env_id: cfg}, sort_keys=False))
        with run.command.open("a") as f:
            f.write(_command_line(argv) + "\n")

    return _Start(run, lock, env_id, cfg, model, remaining, False, record)


def _load_newest(run: RunArtifacts, env_id: str, cfg: dict[str, Any], seed: int,
                 args: argparse.Namespace) -> tuple[Any, int, Path]:
    """(model with its training env, steps, path) of the newest candidate that loads; each one
    that does not is named with the reason, and the previous one is tried."""
    from stable_baselines3 import PPO

    normalized = _normalize_config(cfg) is not None
    problems: list[str] = []
    for steps, model_path, stats_path in run.resume_candidates():
        try:
            pair = read_model_pair(model_path, _stats_or_legacy(stats_path) if normalized else None, args.trust)
            if steps is None:
                raise ArtifactError("its step count (num_timesteps in the zip's data) is unreadable")
            venv = _training_env(env_id, cfg, seed + steps, args.vec_env, pair.stats)
            try:
                model = PPO.load(io.BytesIO(pair.model_bytes), env=venv, device=args.device,
                                 tensorboard_log=str(run.tb))
            except BaseException:
                venv.close()
                raise
        except _LOAD_ERRORS as exc:
            reason = str(exc) if isinstance(exc, ArtifactError) else f"{type(exc).__name__}: {exc}"
            problems.append(f"{model_path}: {reason}")
            print(f"cannot resume from {model_path}: {reason}; trying the previous checkpoint")
            continue
        if int(model.num_timesteps) != steps:
            print(f"note: {model_path.name} holds {model.num_timesteps} steps")
        return model, int(model.num_timesteps), model_path
    if not problems:
        raise ConfigError(f"run {run.root} has no checkpoint or final model to resume from; remove the "
                          f"folder to start it anew")
    hint = (" (pass --trust if you trust these files)"
            if any("--trust" in p for p in problems) else "")
    raise ConfigError(f"run {run.root}: no checkpoint or final model could be loaded{hint}:\n  "
                      + "\n  ".join(problems))


if __name__ == "__main__":
    sys.exit(main())
