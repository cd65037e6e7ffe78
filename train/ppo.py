"""Train a (residual) PPO policy on a Tulip environment with stable-baselines3.

    python train/ppo.py --env TulipWalk                      # latest TulipWalk-v*, residual
    python train/ppo.py --env TulipStand --from-scratch -p n_steps=512 -p policy_kwargs.log_std_init=-1
    python train/ppo.py --resume runs/TulipStand-v0__0__20250101-120000

Hyperparameters come from ``configs/ppo.yaml`` (RL Baselines3 Zoo format, one entry per env id)
and ``-p key=value`` overrides (values parsed as YAML; ``policy_kwargs.<k>``, ``env_kwargs.<k>``
and ``normalize.<k>`` reach into the nested dicts). Every key is checked against
:data:`KNOWN_KEYS` before anything runs, so a typo fails at once with its name.

A run folder (``runs/<env>__<seed>__<time>/`` or ``--run-dir``) holds::

    config.yml      resolved hyperparameters (Zoo format, keyed by env id)
    args.json       the parsed arguments + library versions
    command.txt     the command line(s) (a resume appends its own)
    tb/             TensorBoard logs
    checkpoints/    rl_model_<steps>_steps.zip + rl_model_vecnormalize_<steps>_steps.pkl
    best/           best_model.zip + vecnormalize.pkl (periodic deterministic evaluation)
    eval/           evaluations.npz of those evaluations
    model.zip, vecnormalize.pkl   the final model and its normalization statistics

Ctrl-C or SIGTERM saves a checkpoint before exiting (exit code 130); ``--resume RUN_DIR``
continues from the newest checkpoint with its normalization statistics and step count.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import functools
import inspect
import json
import pickle
import re
import shlex
import signal
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as ``python train/ppo.py``: make the repo root importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym
import numpy as np
import yaml

import tulip_gym
from tulip_gym.envs import RESIDUAL_ONLY_KWARGS

__all__ = [
    "main", "resolve_env_id", "load_config", "apply_overrides", "parse_kwargs_string",
    "format_kwargs_string", "ConfigError", "RunArtifacts", "find_model", "load_run",
    "make_vec_env", "DEFAULT_CONFIG", "KNOWN_KEYS",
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
def parse_kwargs_string(text: str | dict[str, Any] | None, what: str = "policy_kwargs") -> dict[str, Any]:
    """Parse a Zoo-style ``"dict(net_arch=[64, 64], activation_fn=nn.Tanh)"`` string.

    Only ``dict``, list/tuple literals, numbers, strings, ``True/False/None`` and ``nn.<Name>``
    (torch.nn) are allowed; a dict passes through (copied).
    """
    if text is None:
        return {}
    if isinstance(text, dict):
        return dict(text)
    if not isinstance(text, str):
        raise ConfigError(f"{what} must be a dict or a 'dict(...)' string, got {text!r}")
    import torch.nn as nn  # only needed when the string names activation functions

    try:
        value = eval(text, {"__builtins__": {}}, {"dict": dict, "nn": nn, "True": True,  # noqa: S307
                                                  "False": False, "None": None})
    except Exception as exc:  # a syntax error or an unknown name: say which string
        raise ConfigError(f"cannot parse {what} {text!r}: {exc}") from None
    if not isinstance(value, dict):
        raise ConfigError(f"{what} {text!r} does not evaluate to a dict")
    return value


def format_kwargs_string(kwargs: dict[str, Any]) -> str:
    """Inverse of :func:`parse_kwargs_string`: ``dict(a=1, activation_fn=nn.Tanh)``."""

    def fmt(v: Any) -> str:
        if isinstance(v, dict):
            return format_kwargs_string(v)
        if isinstance(v, type):
            return f"nn.{v.__name__}" if v.__module__.startswith("torch.nn") else v.__qualname__
        if isinstance(v, (list, tuple)):
            inner = ", ".join(fmt(x) for x in v)
            return f"[{inner}]" if isinstance(v, list) else f"({inner}{',' if len(v) == 1 else ''})"
        return repr(v)

    return "dict(" + ", ".join(f"{k}={fmt(v)}" for k, v in kwargs.items()) + ")"


def _policy_kwarg_names() -> set[str]:
    from stable_baselines3.common.policies import ActorCriticPolicy

    sig = inspect.signature(ActorCriticPolicy.__init__)
    return set(sig.parameters) - {"self", "observation_space", "action_space", "lr_schedule"}


def _normalize_dict(value: Any) -> dict[str, Any] | None:
    """``normalize`` as VecNormalize kwargs, or None when off."""
    if value is False or value is None:
        return None
    if value is True:
        return {}
    out = parse_kwargs_string(value, "normalize")
    bad = sorted(set(out) - set(_VEC_NORMALIZE_KEYS))
    if bad:
        raise ConfigError(f"unknown normalize key(s) {bad}; VecNormalize takes {_VEC_NORMALIZE_KEYS}")
    return out


def _normalize_config(cfg: dict[str, Any]) -> dict[str, Any] | None:
    """VecNormalize kwargs of an entry (``normalize`` merged with ``normalize_kwargs``), or None."""
    norm = _normalize_dict(cfg.get("normalize", False))
    if norm is None:
        return None
    return {**norm, **_normalize_dict(cfg.get("normalize_kwargs") or True)}


def validate_entry(env_id: str, entry: dict[str, Any]) -> None:
    """Check that every key of one config entry is known (and nested kwargs parse)."""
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
    for key in ("learning_rate", "clip_range"):
        _schedule(entry.get(key, 0.0), key)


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
        if top == "policy_kwargs" and isinstance(value, str) and value.startswith("nn."):
            value = parse_kwargs_string(f"dict(v={value})", key)["v"]
        nested[sub] = value
        out[top] = format_kwargs_string(nested) if top == "policy_kwargs" else nested
    validate_entry("the overrides", out)
    return out


def _schedule(value: Any, what: str) -> float | Callable[[float], float]:
    """A float, or ``"lin_<x>"`` -> progress_remaining * x (the Zoo's linear schedule)."""
    if isinstance(value, str):
        m = re.fullmatch(r"lin_([0-9.eE+-]+)", value)
        if not m:
            raise ConfigError(f"{what} {value!r} must be a number or 'lin_<number>'")
        start = float(m.group(1))
        return _LinearSchedule(start)
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise ConfigError(f"{what} must be a number or 'lin_<number>', got {value!r}")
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


def _check_env_kwargs(env_id: str, env_kwargs: dict[str, Any]) -> None:
    """Build the env once so that a bad env_kwargs key fails before any folder is written."""
    try:
        env = gym.make(env_id, **env_kwargs)
    except TypeError as exc:
        raise ConfigError(f"env_kwargs {env_kwargs} rejected by {env_id}: {exc}") from None
    env.close()


# ---------------------------------------------------------------------------------- run folders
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
    vecnormalize = property(lambda self: self.root / "vecnormalize.pkl")

    def checkpoint_list(self) -> list[tuple[int, Path, Path]]:
        """(steps, model.zip, vecnormalize.pkl) of every checkpoint, oldest first."""
        out = []
        for p in self.checkpoints.glob("rl_model_*_steps.zip"):
            m = re.fullmatch(r"rl_model_(\d+)_steps\.zip", p.name)
            if m:
                steps = int(m.group(1))
                out.append((steps, p, self.checkpoints / f"rl_model_vecnormalize_{steps}_steps.pkl"))
        return sorted(out)

    def read_config(self) -> tuple[str, dict[str, Any]]:
        """(env id, resolved hyperparameters) of the run."""
        if not self.config.is_file():
            raise ConfigError(f"{self.root} is not a run folder (no config.yml)")
        data = yaml.safe_load(self.config.read_text())
        (env_id, cfg), = data.items()
        return env_id, cfg


def vecnormalize_for(model_path: Path) -> Path | None:
    """The VecNormalize statistics saved next to a model file (None if it has none)."""
    m = re.fullmatch(r"rl_model_(\d+)_steps\.zip", model_path.name)
    if m:
        p = model_path.with_name(f"rl_model_vecnormalize_{m.group(1)}_steps.pkl")
    else:
        p = model_path.with_name("vecnormalize.pkl")
    return p if p.is_file() else None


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
        "best": run.best / "best_model.zip" if (run.best / "best_model.zip").is_file() else None,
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
    obs_normalizer: Any | None  # VecNormalize without venv (obs_rms, clip_obs, epsilon)
    env_id: str
    env_kwargs: dict[str, Any]
    model_path: Path

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """Observation as the policy sees it: (obs - mean) / sqrt(var + eps), clipped."""
        if self.obs_normalizer is None or not self.obs_normalizer.norm_obs:
            return np.asarray(obs, dtype=np.float64)
        return self.obs_normalizer.normalize_obs(np.asarray(obs, dtype=np.float64))

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic action for one observation (or a batch)."""
        action, _ = self.model.predict(self.normalize(obs), deterministic=True)
        return action


def load_run(run_or_model: str | Path, which: str = "final") -> LoadedRun:
    """Load a model (+ its VecNormalize statistics and the run's env settings) for evaluation."""
    from stable_baselines3 import PPO

    model_path = find_model(run_or_model, which)
    model = PPO.load(model_path, device="cpu")
    vn_path = vecnormalize_for(model_path)
    normalizer = None
    if vn_path is not None:
        with vn_path.open("rb") as f:
            normalizer = pickle.load(f)
    run = _run_root_of(model_path)
    if run is None:
        raise ConfigError(f"{model_path} is not inside a run folder (no config.yml next to it)")
    env_id, cfg = run.read_config()
    if normalizer is None and cfg.get("normalize"):
        raise FileNotFoundError(f"{model_path} was trained with normalization but has no statistics file")
    return LoadedRun(model, normalizer, env_id, dict(cfg.get("env_kwargs") or {}), model_path)


# ---------------------------------------------------------------------------------- callbacks
def _callbacks(run: RunArtifacts, cfg: dict[str, Any], env_id: str, n_envs: int, seed: int,
               done_steps: int = 0) -> list:
    """Checkpoints with VecNormalize stats, and periodic evaluation keeping the best model."""
    from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback
    from stable_baselines3.common.vec_env import VecNormalize

    class SaveVecNormalize(BaseCallback):
        """Save the training VecNormalize statistics next to the new best model."""

        def _on_step(self) -> bool:
            vn = self.model.get_vec_normalize_env()
            if vn is not None:
                vn.save(str(run.best / "vecnormalize.pkl"))
            return True

    out: list = []
    save_freq = int(cfg.get("save_freq", 0) or 0)
    if save_freq > 0:
        out.append(CheckpointCallback(max(save_freq // n_envs, 1), str(run.checkpoints),
                                      save_vecnormalize=True))
    eval_freq = int(cfg.get("eval_freq", 0) or 0)
    if eval_freq > 0:
        eval_env = make_vec_env(env_id, 1, seed + 10_000, dict(cfg.get("env_kwargs") or {}), "dummy")
        norm = _normalize_config(cfg)
        if norm is not None:
            eval_env = VecNormalize(eval_env, training=False, norm_reward=False,
                                    **{k: v for k, v in norm.items() if k != "norm_reward"})
        cb = EvalCallback(eval_env, callback_on_new_best=SaveVecNormalize(),
                          n_eval_episodes=int(cfg.get("n_eval_episodes", 5)),
                          eval_freq=max(eval_freq // n_envs, 1), log_path=str(run.eval),
                          best_model_save_path=str(run.best), deterministic=True, verbose=0)
        _restore_eval_history(cb, run, done_steps)
        out.append(cb)
    return out


def _restore_eval_history(cb: Any, run: RunArtifacts, done_steps: int) -> None:
    """On resume, keep earlier evaluations (and the best score) instead of overwriting them;
    those made after the checkpoint (``done_steps``) are dropped, as that stretch is redone."""
    path = run.eval / "evaluations.npz"
    if not path.is_file():
        return
    with np.load(path) as old:
        keep = np.asarray(old["timesteps"]) <= done_steps
        cb.evaluations_timesteps = list(old["timesteps"][keep])
        cb.evaluations_results = [list(r) for r in old["results"][keep]]
        cb.evaluations_length = [list(r) for r in old["ep_lengths"][keep]]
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
    """Save model + VecNormalize as ``checkpoints/rl_model_<steps>_steps``; return the zip."""
    run.checkpoints.mkdir(parents=True, exist_ok=True)
    steps = int(model.num_timesteps)
    path = run.checkpoints / f"rl_model_{steps}_steps.zip"
    model.save(path)
    vn = model.get_vec_normalize_env()
    if vn is not None:
        vn.save(str(run.checkpoints / f"rl_model_vecnormalize_{steps}_steps.pkl"))
    return path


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
    p.add_argument("--resume", metavar="RUN_DIR", help="continue a run from its newest checkpoint")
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
    return env_id, cfg


def _versions() -> dict[str, str]:
    import stable_baselines3
    import torch

    return {"tulip_gym": tulip_gym.__version__, "stable_baselines3": stable_baselines3.__version__,
            "torch": torch.__version__, "gymnasium": gym.__version__, "python": sys.version.split()[0]}


def main(argv: list[str] | None = None) -> int:
    """Train (or resume) one run; returns 0, or 130 when interrupted (checkpoint saved)."""
    parser = _parser()
    args = parser.parse_args(argv)
    argv = sys.argv[1:] if argv is None else list(argv)
    if args.torch_threads < 1:
        parser.error(f"--torch-threads must be >= 1, got {args.torch_threads}")
    import torch

    torch.set_num_threads(args.torch_threads)
    try:
        if args.resume:
            return _resume(args, argv)
        if not args.env:
            raise ConfigError("--env is required (or --resume RUN_DIR)")
        env_id, cfg = _resolve(args)
        _check_env_kwargs(env_id, cfg["env_kwargs"])
        stamp = time.strftime("%Y%m%d-%H%M%S")
        root = Path(args.run_dir) if args.run_dir else Path(args.runs_root) / f"{env_id}__{args.seed}__{stamp}"
        if root.exists() and any(root.iterdir()):
            raise ConfigError(f"run folder {root} exists and is not empty; use --resume {root}")
    except ConfigError as exc:
        parser.error(str(exc))
    run = RunArtifacts(root)
    root.mkdir(parents=True, exist_ok=True)
    run.config.write_text(yaml.safe_dump({env_id: cfg}, sort_keys=False))
    run.args.write_text(json.dumps({**vars(args), "env_id": env_id, "versions": _versions()}, indent=2))
    run.command.write_text(_command_line(argv) + "\n")
    print(f"run folder: {root}")
    venv = _training_env(env_id, cfg, args.seed, args.vec_env)
    model = _new_model(cfg, venv, run, args)
    return _learn(model, run, cfg, env_id, args, cfg["n_timesteps"], reset=True)


def _command_line(argv: list[str]) -> str:
    return shlex.join(["python", "train/ppo.py", *argv])


def _training_env(env_id: str, cfg: dict[str, Any], seed: int, vec_env: str, normalizer: Path | None = None):
    from stable_baselines3.common.vec_env import VecNormalize

    venv = make_vec_env(env_id, int(cfg.get("n_envs", 1)), seed, cfg["env_kwargs"], vec_env)
    norm = _normalize_config(cfg)
    if normalizer is not None:
        venv = VecNormalize.load(str(normalizer), venv)
        venv.training = True
    elif norm is not None:
        venv = VecNormalize(venv, **{"gamma": float(cfg.get("gamma", 0.99)), **norm})
    return venv


def _new_model(cfg: dict[str, Any], venv: Any, run: RunArtifacts, args: argparse.Namespace):
    from stable_baselines3 import PPO

    kwargs = {k: cfg[k] for k in _PPO_KEYS if k in cfg}
    for key in ("learning_rate", "clip_range"):
        if key in kwargs:
            kwargs[key] = _schedule(kwargs[key], key)
    model = PPO(cfg.get("policy", "MlpPolicy"), venv, seed=args.seed, device=args.device,
                tensorboard_log=str(run.tb), verbose=args.verbose,
                policy_kwargs=parse_kwargs_string(cfg.get("policy_kwargs")), **kwargs)
    _set_action_log_std(model, cfg.get("action_log_std") or {}, venv.get_attr("action_names")[0],
                        from_scratch=bool(args.from_scratch))
    return model


def _set_action_log_std(model: Any, per_action: dict[str, float], action_names: list[str],
                        from_scratch: bool) -> None:
    """Set the initial log std of named action entries (e.g. a task entry that needs more
    exploration than the joint residuals). From scratch, entries the env lacks (residual-only
    ones) are dropped with a message; otherwise an unknown name is an error."""
    if not isinstance(per_action, dict):
        raise ConfigError(f"action_log_std must map action names to numbers, got {per_action!r}")
    missing = sorted(set(per_action) - set(action_names))
    if missing and not from_scratch:
        raise ConfigError(f"action_log_std names unknown action entries {missing}; "
                          f"the env's are {action_names}")
    if missing:
        print(f"--from-scratch: dropped action_log_std for absent action entries {missing}")
    import torch

    with torch.no_grad():
        for name, value in per_action.items():
            if name in action_names:
                model.policy.log_std[action_names.index(name)] = float(value)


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
    model.save(run.model)
    vn = model.get_vec_normalize_env()
    if vn is not None:
        vn.save(str(run.vecnormalize))
    print(f"done: {model.num_timesteps} steps; final model {run.model}")
    return 0


def _close_quietly(venv: Any) -> None:
    """Close the envs; subprocess workers may already be gone after Ctrl-C (SIGINT hits them too)."""
    try:
        venv.close()
    except (EOFError, BrokenPipeError, ConnectionResetError) as exc:
        print(f"(vec env workers already stopped: {type(exc).__name__})")


_RESUME_FIXED = ("env", "from_scratch", "run_dir", "param", "seed")


def _resume(args: argparse.Namespace, argv: list[str]) -> int:
    """Continue a run from its newest checkpoint (model, VecNormalize stats, step count)."""
    from stable_baselines3 import PPO

    run = RunArtifacts(Path(args.resume))
    env_id, cfg = run.read_config()
    saved = json.loads(run.args.read_text())
    defaults = vars(_parser().parse_args([]))
    changed = [k for k in _RESUME_FIXED if getattr(args, k) != defaults[k] and getattr(args, k) != saved.get(k)]
    if changed:
        raise ConfigError(f"--resume continues a run as it was configured; cannot change {changed}")
    checkpoints = run.checkpoint_list()
    if not checkpoints:
        raise ConfigError(f"run {run.root} has no checkpoint to resume from")
    steps, model_path, vn_path = checkpoints[-1]
    if _normalize_config(cfg) is not None and not vn_path.is_file():
        raise ConfigError(f"checkpoint {model_path} has no VecNormalize statistics ({vn_path.name})")
    if args.total_timesteps is not None:
        cfg["n_timesteps"] = args.total_timesteps
        run.config.write_text(yaml.safe_dump({env_id: cfg}, sort_keys=False))
    if args.n_envs is not None:
        cfg["n_envs"] = args.n_envs
    with run.command.open("a") as f:
        f.write(_command_line(argv) + "\n")
    remaining = int(cfg["n_timesteps"]) - steps
    print(f"resuming {run.root} from {model_path.name} ({steps} steps, {max(remaining, 0)} to go)")
    seed = int(saved.get("seed", 0))
    venv = _training_env(env_id, cfg, seed + steps, args.vec_env,
                         vn_path if vn_path.is_file() else None)
    model = PPO.load(model_path, env=venv, device=args.device, tensorboard_log=str(run.tb))
    if remaining <= 0:
        venv.close()
        print("nothing left to train")
        return 0
    args.seed = seed
    return _learn(model, run, cfg, env_id, args, remaining, reset=False)


if __name__ == "__main__":
    sys.exit(main())
