"""Vector envs, their normalization and the PPO model, built from a resolved config entry.

One factory for training (:mod:`tulip_gym.rl.trainer`) and the PPO throughput benchmark
(``bench/ppo_throughput.py``), so that both run the same envs and PPO settings.
"""

from __future__ import annotations

import functools
from typing import Any

import gymnasium as gym

from tulip_gym.rl.config import PPO_KEYS, normalize_config, schedule
from tulip_gym.rl.errors import ConfigError
from tulip_gym.rl.kwargs_syntax import parse_kwargs_string
from tulip_gym.rl.stats import NormStats

__all__ = ["DEFAULT_VEC_ENV", "VEC_ENVS", "resolve_vec_env", "make_vec_env", "check_env_kwargs", "training_env", "evaluation_env",
           "ppo_kwargs", "new_model"]

#: How the environments run: "dummy" / "subproc", SB3's Dummy- / SubprocVecEnv over single
#: envs; "batch", the env's vector env on mujoco.batch.Batch (tulip_gym.vector, for the ids in
#: tulip_gym.envs.VECTOR_ENV_IDS: the same transitions as "dummy", N envs per call); "auto",
#: batch where the env has a vector env, else dummy (bench/ppo_throughput.py on 2 cores:
#: batch beat dummy, dummy beat subproc; docs/training.md).
VEC_ENVS = ("auto", "dummy", "subproc", "batch")
DEFAULT_VEC_ENV = "auto"


def resolve_vec_env(env_id: str, vec_env: str) -> str:
    """The VecEnv kind ``vec_env`` (one of :data:`VEC_ENVS`) stands for with ``env_id``."""
    from tulip_gym.envs import VECTOR_ENV_IDS

    if vec_env not in VEC_ENVS:
        raise ConfigError(f"unknown vec env {vec_env!r}; choose from {list(VEC_ENVS)}")
    if vec_env == "auto":
        return "batch" if env_id in VECTOR_ENV_IDS else "dummy"
    return vec_env


def make_vec_env(env_id: str, n_envs: int, seed: int, env_kwargs: dict[str, Any], vec_env: str = DEFAULT_VEC_ENV):
    """``n_envs`` copies of ``env_id`` (env i seeded ``seed + i``) as an SB3 VecEnv (``vec_env``, see
    :data:`VEC_ENVS`): Monitor-wrapped envs in a Dummy- or SubprocVecEnv, or (``"batch"``) the batched vector env behind
    :class:`~tulip_gym.vector.sb3.SB3VecEnv` (which keeps Monitor's episode statistics)."""
    from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    classes = {"dummy": DummyVecEnv, "subproc": SubprocVecEnv}
    vec_env = resolve_vec_env(env_id, vec_env)
    if n_envs < 1:
        raise ConfigError(f"n_envs must be >= 1, got {n_envs}")
    if vec_env == "batch":
        return _batch_vec_env(env_id, n_envs, seed, env_kwargs)
    kwargs = {"start_method": "forkserver"} if vec_env == "subproc" else None
    return sb3_make_vec_env(functools.partial(_make_registered, env_id), n_envs=n_envs, seed=seed,
                            env_kwargs=env_kwargs, vec_env_cls=classes[vec_env], vec_env_kwargs=kwargs)


def _batch_vec_env(env_id: str, n_envs: int, seed: int, env_kwargs: dict[str, Any]):
    from tulip_gym.envs import VECTOR_ENV_IDS
    from tulip_gym.vector.sb3 import SB3VecEnv

    if env_id not in VECTOR_ENV_IDS:
        raise ConfigError(f"--vec-env batch: {env_id} has no vector env yet (those that have one: "
                          f"{VECTOR_ENV_IDS}); use --vec-env dummy")
    # monitor=True: the episode statistics as Monitor gives them to DummyVecEnv's envs, and the
    # same wrapper stack as "dummy" (SB3 syncs the normalization of training and eval envs by it)
    venv = SB3VecEnv(gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", **env_kwargs),
                     monitor=True)
    venv.seed(seed)
    return venv


def _make_registered(env_id: str, **kwargs: Any) -> gym.Env:
    """``gymnasium.make`` after registering the Tulip envs (subprocess workers start bare)."""
    import tulip_gym  # noqa: F401

    return gym.make(env_id, **kwargs)


def check_env_kwargs(env_id: str, env_kwargs: dict[str, Any]) -> list[str]:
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


def training_env(env_id: str, cfg: dict[str, Any], seed: int, vec_env: str = DEFAULT_VEC_ENV,
                 stats: NormStats | None = None):
    """The training VecEnv of ``cfg``: normalized with ``stats`` (a resume), with fresh statistics
    (VecNormalize with PPO's gamma, as the Zoo does) when ``cfg`` normalizes, else plain."""
    venv = make_vec_env(env_id, int(cfg.get("n_envs", 1)), seed, cfg.get("env_kwargs") or {}, vec_env)
    norm = normalize_config(cfg)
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


def evaluation_env(env_id: str, cfg: dict[str, Any], seed: int, n_envs: int = 1, vec_env: str = DEFAULT_VEC_ENV):
    """``n_envs`` envs for periodic evaluation (SB3's evaluation spreads its episodes over them:
    one each when ``n_envs`` is the episode count, run side by side in a batched vector env),
    wrapped in VecNormalize without training or reward normalization when ``cfg`` normalizes
    (SB3's EvalCallback copies the training statistics into it). A terrain curriculum is
    switched off there (``CURRICULUM_OFF``): its lanes move with the episodes, so each
    evaluation would run other ground; the evaluation draws its lanes at random, the same
    episodes every time."""
    from tulip_gym.envs.base import CURRICULUM_OFF

    kwargs = {**(cfg.get("env_kwargs") or {}), **CURRICULUM_OFF}
    venv = make_vec_env(env_id, n_envs, seed, kwargs, vec_env)
    norm = normalize_config(cfg)
    if norm is None:
        return venv
    from stable_baselines3.common.vec_env import VecNormalize

    return VecNormalize(venv, training=False, norm_reward=False, **{k: v for k, v in norm.items() if k != "norm_reward"})


def ppo_kwargs(cfg: dict[str, Any]) -> dict[str, Any]:
    """The PPO constructor's settings in ``cfg`` (``lin_<x>`` strings as schedules)."""
    kwargs = {k: cfg[k] for k in PPO_KEYS if k in cfg}
    for key in ("learning_rate", "clip_range"):
        if key in kwargs:
            kwargs[key] = schedule(kwargs[key], key)
    return kwargs


def new_model(cfg: dict[str, Any], venv: Any, seed: int, device: str = "cpu", tensorboard_log: str | None = None,
              verbose: int = 0):
    """PPO with the config's settings; a setting PPO or the policy rejects is a ConfigError."""
    from stable_baselines3 import PPO

    kwargs = ppo_kwargs(cfg)
    try:
        return PPO(cfg.get("policy", "MlpPolicy"), venv, seed=seed, device=device, tensorboard_log=tensorboard_log,
                   verbose=verbose, policy_kwargs=parse_kwargs_string(cfg.get("policy_kwargs")), **kwargs)
    except (TypeError, ValueError, AssertionError, RuntimeError) as exc:
        raise ConfigError(f"PPO rejected the configuration (policy_kwargs "
                          f"{cfg.get('policy_kwargs')!r}, PPO settings {kwargs}): {exc}") from None
