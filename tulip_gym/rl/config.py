"""Env names and hyperparameters: the Zoo-format config file, its checks, ``-p`` overrides.

The file (``configs/ppo.yaml``) is one that RL Baselines3 Zoo loads as it is
(``python -m rl_zoo3.train --algo ppo --env TulipWalk-v0 --gym-packages tulip_gym -conf
configs/ppo.yaml``), with one section the Zoo never reads::

    <env id>:       one entry per environment, with the Zoo's keys only (ZOO_KEYS); a
                    ``callback`` entry tulip_gym.rl.callbacks.ActionLogStd: {name: log std}
                    sets the initial std of named action entries (both tools apply it)
    train_ppo:      <env id>: {eval_freq, n_eval_episodes, save_freq} (RUN_KEYS): how
                    train/ppo.py evaluates and checkpoints (the Zoo has flags for these)
    _<name>:        templates for YAML anchors (``<<: *name``), ignored

:func:`load_config` merges an env's entry and its ``train_ppo`` settings into one flat dict
of :data:`KNOWN_KEYS` (``action_log_std`` from the callback): the *resolved* form, which
``-p`` overrides edit and a run folder's ``config.yml`` records. Every key and value is
checked (:func:`validate_entry`), so a bad one stops with its name before anything runs.
"""

from __future__ import annotations

import dataclasses
import difflib
import inspect
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

from tulip_gym.rl.errors import ConfigError
from tulip_gym.rl.kwargs_syntax import ALLOWED_NAMES, format_kwargs_string, parse_kwargs_string, parse_kwargs_value

__all__ = [
    "DEFAULT_CONFIG", "KNOWN_KEYS", "PPO_KEYS", "ZOO_KEYS", "RUN_KEYS", "RUN_SECTION", "ACTION_LOG_STD_CALLBACK",
    "resolve_env_id", "load_entries", "load_config", "validate_entry", "apply_overrides", "normalize_config",
    "check_rollout", "schedule",
]

#: The repository's config (``configs/ppo.yaml`` beside the package in a source checkout).
DEFAULT_CONFIG = Path(__file__).resolve().parents[2] / "configs" / "ppo.yaml"

#: Every key of a resolved entry, with what it means. Zoo keys first, then train/ppo.py's.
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
#: The PPO constructor's settings among them.
PPO_KEYS = ("n_steps", "batch_size", "gamma", "gae_lambda", "n_epochs", "learning_rate",
            "ent_coef", "vf_coef", "clip_range", "clip_range_vf", "max_grad_norm",
            "normalize_advantage", "target_kl", "use_sde", "sde_sample_freq")
#: The keys a file entry may hold: the Zoo reads each of them (``callback`` as a class hook).
ZOO_KEYS = ("n_timesteps", "policy", "n_envs", "normalize", "policy_kwargs", "env_kwargs", "callback", *PPO_KEYS)
#: train/ppo.py's own settings, kept in the file's ``train_ppo`` section.
RUN_KEYS = ("eval_freq", "n_eval_episodes", "save_freq")
RUN_SECTION = "train_ppo"
#: The one callback train/ppo.py understands (as ``action_log_std``); the Zoo imports it by name.
ACTION_LOG_STD_CALLBACK = "tulip_gym.rl.callbacks.ActionLogStd"
_ZOO_ONLY = ("env_wrapper", "vec_env_wrapper", "frame_stack", "monitor_kwargs")
_NESTED = ("policy_kwargs", "env_kwargs", "normalize")
_VEC_NORMALIZE_KEYS = ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "gamma", "epsilon",
                       "norm_obs_keys")


# ---------------------------------------------------------------------------------- env names
def resolve_env_id(name: str) -> str:
    """``TulipWalk`` -> the latest registered ``TulipWalk-v<N>``; a full id must be registered.

    Raises :class:`ConfigError` naming the env, the closest registered name and the Tulip ids.
    """
    import gymnasium as gym

    import tulip_gym

    registry = gym.registry
    if re.fullmatch(r".+-v\d+", name):
        if name in registry:
            return name
    else:
        pattern = re.compile(rf"{re.escape(name)}-v(\d+)")
        candidates = [k for k in registry if pattern.fullmatch(k)]
        if candidates:
            return max(candidates, key=lambda k: int(pattern.fullmatch(k).group(1)))  # type: ignore[union-attr]
    close = difflib.get_close_matches(name, [*registry, *(k.rsplit("-v", 1)[0] for k in tulip_gym.ENV_IDS)], n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    raise ConfigError(f"unknown environment {name!r}: no such id is registered with gymnasium{hint}. "
                      f"Registered Tulip environments: {tulip_gym.ENV_IDS}")


# ---------------------------------------------------------------------------------- value rules
# Each returns None when the value is fine, else what it must be (for the message).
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
        schedule(v, "value")
    except ConfigError:
        return "a positive number or 'lin_<positive number>'"
    return None


def _timesteps(v: Any) -> str | None:
    return None if _is_number(v) and v >= 1 and float(v).is_integer() else "a whole number >= 1"


def _policy_name(v: Any) -> str | None:
    from stable_baselines3 import PPO

    return None if v in PPO.policy_aliases else f"one of {sorted(PPO.policy_aliases)}"


def log_std_map_rule(v: Any) -> str | None:
    """The rule of ``action_log_std``: a mapping of action names to finite numbers."""
    ok = isinstance(v, dict) and all(isinstance(k, str) and _is_number(x) for k, x in v.items())
    return None if ok else "a mapping of action names to finite numbers"


#: The checks of each plain key's value (nested ones are checked by their parsers).
_VALUE_RULES: dict[str, Callable[[Any], str | None]] = {
    "n_timesteps": _timesteps, "policy": _policy_name, "n_envs": _int_at_least(1),
    "n_steps": _int_at_least(1), "batch_size": _int_at_least(1), "n_epochs": _int_at_least(1),
    "gamma": _number_in(0.0, 1.0, low_open=True), "gae_lambda": _number_in(0.0, 1.0),
    "learning_rate": _schedule_rule, "clip_range": _schedule_rule, "ent_coef": _non_negative,
    "vf_coef": _non_negative, "clip_range_vf": _optional(_positive), "max_grad_norm": _positive,
    "normalize_advantage": _boolean, "target_kl": _optional(_positive), "use_sde": _boolean,
    "sde_sample_freq": _int_at_least(-1), "eval_freq": _int_at_least(0), "n_eval_episodes": _int_at_least(1),
    "save_freq": _int_at_least(0), "action_log_std": log_std_map_rule,
}
_VEC_NORMALIZE_RULES: dict[str, Callable[[Any], str | None]] = {
    "norm_obs": _boolean, "norm_reward": _boolean, "clip_obs": _positive, "clip_reward": _positive,
    "gamma": _number_in(0.0, 1.0, low_open=True), "epsilon": _positive,
    "norm_obs_keys": lambda v: None if v is None else "null (the observations are one array)",
}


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


def normalize_config(cfg: dict[str, Any]) -> dict[str, Any] | None:
    """VecNormalize kwargs of an entry (``normalize`` merged with ``normalize_kwargs``), or None."""
    norm = _normalize_dict(cfg.get("normalize", False))
    if norm is None:
        return None
    return {**norm, **_normalize_dict(cfg.get("normalize_kwargs") or True)}


def validate_entry(env_id: str, entry: dict[str, Any]) -> None:
    """Check one resolved entry: every key known, every value of the right type and range,
    nested kwargs parse (see :data:`_VALUE_RULES`)."""
    if not isinstance(entry, dict):
        raise ConfigError(f"config entry for {env_id!r} must be a mapping, got {entry!r}")
    unknown = sorted(set(entry) - set(KNOWN_KEYS))
    if unknown:
        raise ConfigError(f"unknown config key(s) {unknown} for {env_id!r}; known keys: {sorted(KNOWN_KEYS)}")
    pk = parse_kwargs_string(entry.get("policy_kwargs"), f"policy_kwargs of {env_id}")
    bad = sorted(set(pk) - _policy_kwarg_names())
    if bad:
        raise ConfigError(f"unknown policy_kwargs key(s) {bad} for {env_id!r}")
    normalize_config(entry)
    if not isinstance(entry.get("env_kwargs", {}), dict):
        raise ConfigError(f"env_kwargs of {env_id!r} must be a mapping")
    for key, rule in _VALUE_RULES.items():
        if key in entry:
            problem = rule(entry[key])
            if problem:
                raise ConfigError(f"{key} of {env_id!r} must be {problem}, got {entry[key]!r}")


def check_rollout(cfg: dict[str, Any]) -> None:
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


# ---------------------------------------------------------------------------------- the file
def load_entries(path: str | Path) -> dict[str, dict[str, Any]]:
    """Every env's resolved entry of a config file (see the module doc), all checked."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"config file not found: {path}")
    data = yaml.safe_load(path.read_text()) or {}
    if not isinstance(data, dict):
        raise ConfigError(f"config {path} must map env ids to hyperparameters")
    run_settings = data.get(RUN_SECTION) or {}
    if not isinstance(run_settings, dict):
        raise ConfigError(f"{RUN_SECTION} of {path} must map env ids to {list(RUN_KEYS)}")
    entries: dict[str, dict[str, Any]] = {}
    for key, entry in data.items():
        if key == RUN_SECTION or str(key).startswith("_"):
            continue
        if not re.fullmatch(r".+-v\d+", str(key)):
            raise ConfigError(f"top-level key {key!r} of {path} is not an env id (<Name>-v<N>), the "
                              f"{RUN_SECTION!r} section or a '_template'")
        flat = {**_zoo_entry(key, entry), **_run_settings(key, run_settings.get(key))}
        flat = {k: flat[k] for k in KNOWN_KEYS if k in flat}
        validate_entry(key, flat)
        entries[key] = flat
    orphans = sorted(set(run_settings) - set(entries))
    if orphans:
        raise ConfigError(f"{RUN_SECTION} of {path} has settings for {orphans}, which have no entry")
    return entries


def _zoo_entry(env_id: str, entry: Any) -> dict[str, Any]:
    """A file entry as resolved keys: Zoo keys only, its ActionLogStd callback as ``action_log_std``."""
    if not isinstance(entry, dict):
        raise ConfigError(f"config entry for {env_id!r} must be a mapping, got {entry!r}")
    for key in entry:
        if key in RUN_KEYS:
            raise ConfigError(f"{key} in the entry of {env_id!r} is not a key the Zoo accepts: put it under "
                              f"{RUN_SECTION}.{env_id} (the Zoo's flags: --eval-freq, --eval-episodes, --save-freq)")
        if key == "action_log_std":
            raise ConfigError(f"action_log_std in the entry of {env_id!r}: write it as the callback "
                              f"{ACTION_LOG_STD_CALLBACK}: {{name: value}}, which the Zoo applies too")
        if key in _ZOO_ONLY:
            raise ConfigError(f"{key} of {env_id!r}: train/ppo.py does not apply the Zoo's {key}")
    unknown = sorted(set(entry) - set(ZOO_KEYS))
    if unknown:
        raise ConfigError(f"unknown config key(s) {unknown} for {env_id!r}; an entry holds the Zoo's keys "
                          f"{sorted(ZOO_KEYS)}")
    flat = {k: v for k, v in entry.items() if k != "callback"}
    if entry.get("callback") is not None:
        flat["action_log_std"] = _action_log_std_callback(env_id, entry["callback"])
    return flat


def _action_log_std_callback(env_id: str, value: Any) -> Any:
    """The kwargs of the :data:`ACTION_LOG_STD_CALLBACK` entry, in any of the Zoo's forms
    (a name, ``{name: kwargs}``, or a list of those)."""
    found = None
    for item in value if isinstance(value, list) else [value]:
        if isinstance(item, str):
            name, kwargs = item, {}
        elif isinstance(item, dict) and len(item) == 1:
            ((name, kwargs),) = item.items()
        else:
            raise ConfigError(f"callback of {env_id!r} must be a class name or {{name: kwargs}}, got {item!r}")
        if name != ACTION_LOG_STD_CALLBACK:
            raise ConfigError(f"callback {name!r} of {env_id!r}: train/ppo.py applies only "
                              f"{ACTION_LOG_STD_CALLBACK} (it sets its own checkpoint and evaluation callbacks)")
        if found is not None:
            raise ConfigError(f"callback {name!r} is given twice for {env_id!r}")
        found = {} if kwargs is None else kwargs
    return found


def _run_settings(env_id: str, settings: Any) -> dict[str, Any]:
    if settings is None:
        return {}
    if not isinstance(settings, dict) or set(settings) - set(RUN_KEYS):
        raise ConfigError(f"{RUN_SECTION}.{env_id} must hold only {list(RUN_KEYS)}, got {settings!r}")
    return dict(settings)


def load_config(path: str | Path, env_id: str) -> dict[str, Any]:
    """The resolved entry for ``env_id`` of a config file (all entries are checked)."""
    entries = load_entries(path)
    if env_id not in entries:
        raise ConfigError(f"config {path} has no entry for {env_id!r}; it has {sorted(entries)}")
    return dict(entries[env_id])


# ---------------------------------------------------------------------------------- overrides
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


def schedule(value: Any, what: str) -> float | Callable[[float], float]:
    """A positive float, or ``"lin_<x>"`` -> progress_remaining * x (the Zoo's linear schedule)."""
    if isinstance(value, str):
        m = re.fullmatch(r"lin_(.+)", value)
        try:
            start = float(m.group(1)) if m else math.nan
        except ValueError:
            start = math.nan
        if not (math.isfinite(start) and start > 0):
            raise ConfigError(f"{what} {value!r} must be a positive number or 'lin_<positive number>'")
        return LinearSchedule(start)
    if not _is_number(value) or value <= 0:
        raise ConfigError(f"{what} must be a positive number or 'lin_<positive number>', got {value!r}")
    return float(value)


@dataclasses.dataclass(frozen=True)
class LinearSchedule:
    """Linear decay ``progress_remaining * start`` (picklable, unlike a lambda)."""

    start: float

    def __call__(self, progress_remaining: float) -> float:
        return progress_remaining * self.start
