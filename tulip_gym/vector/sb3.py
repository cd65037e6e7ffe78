"""Stable-Baselines3's ``VecEnv`` over a :class:`~tulip_gym.vector.env.TulipVectorEnv`.

:class:`SB3VecEnv` gives SB3 what ``DummyVecEnv`` over the single envs gives: the same
observations, ``float32`` rewards, ``dones`` (terminated or truncated) and one info dict per
env, with ``terminal_observation`` (the last observation of an episode that ended in this
step; the returned one is already the next episode's) and ``TimeLimit.truncated``
(``truncated and not terminated``), the single env's info entries as Python scalars, and
``episode_metrics`` at an episode's end. Seeds (``seed(s)``: env i gets ``s + i``) apply at
the next ``reset()``, as in SB3. Episode returns and lengths for SB3's logger: with
``monitor=True`` the adapter adds ``info["episode"]`` at each episode's end exactly as SB3's
``Monitor`` around each env of a ``DummyVecEnv`` does (``r`` rounded to 6 decimals, ``l``,
``t``), so the wrapper stack is the one training builds for ``DummyVecEnv``
(``VecNormalize(SB3VecEnv(...))``, matching the evaluation env's for SB3's normalization
sync); ``VecMonitor`` on top also works::

    venv = VecNormalize(SB3VecEnv(gym.make_vec("TulipStand-v0", num_envs=64,
                                               vectorization_mode="vector_entry_point"), monitor=True))

``get_attr`` answers from the vector env, else from its template single env (settings such as
``action_names``, ``dt``, ``observation_layout``: the same for every env). Per-env state lives
in the batch's arrays, not in env objects, so ``set_attr`` and ``env_method`` (but
``render``) are refused rather than answered from the template.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

__all__ = ["SB3VecEnv"]


class SB3VecEnv(VecEnv):
    """SB3 ``VecEnv`` adapter of a Tulip vector env (``gym.make_vec(..., "vector_entry_point")``)."""

    def __init__(self, venv: gym.vector.VectorEnv, monitor: bool = False) -> None:
        self.venv = venv
        self.monitor = bool(monitor)
        self._actions: np.ndarray | None = None
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._returns = np.zeros(self.num_envs)
        self._lengths = np.zeros(self.num_envs, dtype=int)
        self._t_start = time.time()

    # ------------------------------------------------------------------ VecEnv API
    def reset(self) -> np.ndarray:
        if any(self._options):
            raise ValueError(f"the Tulip vector env takes no per-env reset options, got {self._options}")
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        obs, _ = self.venv.reset(seed=seeds)
        self._returns[:] = 0.0
        self._lengths[:] = 0
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        dones = terminated | truncated
        infos = _rows(info, self.num_envs)
        final = info.get("final_info")
        if final is not None:
            finals = _rows(final, self.num_envs)
            for i in np.flatnonzero(dones):
                infos[i] = finals[i]
                infos[i]["terminal_observation"] = info["final_obs"][i]
        limit = (truncated & ~terminated).tolist()
        for row, cut in zip(infos, limit):
            row["TimeLimit.truncated"] = cut
        if self.monitor:
            self._returns += rewards
            self._lengths += 1
            for i in np.flatnonzero(dones):  # as stable_baselines3.common.monitor.Monitor
                infos[i]["episode"] = {"r": round(float(self._returns[i]), 6), "l": int(self._lengths[i]),
                                       "t": round(time.time() - self._t_start, 6)}
            self._returns[dones] = 0.0
            self._lengths[dones] = 0
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The attribute, for each env of ``indices`` (one value for all: a setting)."""
        if hasattr(self.venv, attr_name):
            value = getattr(self.venv, attr_name)
        else:
            value = getattr(self.venv.unwrapped.template, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise NotImplementedError(f"set_attr({attr_name!r}): the Tulip vector env's settings are fixed when "
                                  f"it is built and its per-env state lives in arrays; build a new one")

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        if method_name == "render":
            return [self.venv.unwrapped.render_env(i) for i in self._get_indices(indices)]
        raise NotImplementedError(f"env_method({method_name!r}): the Tulip vector env has no env objects "
                                  f"to call (only 'render' is answered, per env)")

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """True for SB3's ``Monitor`` with ``monitor=True`` (the adapter does its job), else False."""
        from stable_baselines3.common.monitor import Monitor

        wrapped = self.monitor and issubclass(wrapper_class, Monitor)
        return [wrapped for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            return [None for _ in range(self.num_envs)]
        return [self.venv.unwrapped.render_env(i) for i in range(self.num_envs)]


def _rows(info: dict[str, Any], n: int) -> list[dict[str, Any]]:
    """Gymnasium's vector info (arrays with ``_key`` masks) as one dict per env, Python
    scalars for the single env's; ``final_obs``/``final_info`` are left to the caller."""
    rows: list[dict[str, Any]] = [{} for _ in range(n)]
    for key, value in info.items():
        if key.startswith("_") or key in ("final_obs", "final_info"):
            continue
        present = info[f"_{key}"]
        values = _rows(value, n) if isinstance(value, dict) else value.tolist()
        for i in np.flatnonzero(present):
            rows[i][key] = values[i]
    return rows
