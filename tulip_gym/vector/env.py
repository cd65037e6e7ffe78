"""The Tulip vector env: N envs of one task, one ``mujoco.batch.Batch``, one set of array ops.

:class:`TulipVectorEnv` is a ``gymnasium.vector.VectorEnv`` whose env i behaves exactly as
the single env (:class:`~tulip_gym.envs.base.TulipEnv`) reset with ``seed + i``, fed the same
actions: observations, rewards, terminations, truncations and infos equal bit for bit
(``tests/test_vector_equivalence.py``). It runs the single env's own code on a batch:

* the physics of :class:`~tulip_gym.vector.physics.BatchPhysics` (substeps, work, divergence,
  resets on the batch's rows, ``nthread`` threads);
* the base env's kernel (:class:`~tulip_gym.envs.kernels.TulipKernel`: setpoints, pushes,
  accounting, observation, fall test) and the task's
  (:class:`~tulip_gym.envs.kernels.BatchedTask`, e.g. :class:`~tulip_gym.envs.stand.StandTask`),
  taken from a *template* single env built with the same keywords, so that settings, model,
  spaces and defaults cannot drift apart.

Autoreset: ``AutoresetMode.SAME_STEP`` (``metadata["autoreset_mode"]``). An env whose episode
ends (terminated or truncated) is reset inside the same ``step``: the returned observation is
the new episode's first, the last one is ``info["final_obs"][i]`` and the last step's info
``info["final_info"]`` (masks ``_final_obs``, ``_final_info``), as Gymnasium's
``SyncVectorEnv(autoreset_mode=SAME_STEP)`` returns them. Every step's action counts (no
reset step to discard), and it maps onto SB3's ``terminal_observation`` one to one.

Info: Gymnasium's vector convention, a dict of ``(N,)`` arrays each with a boolean mask
``_key``; the keys, dtypes and masks are those ``SyncVectorEnv`` builds from the single envs'
infos (an env whose episode ended this step carries its step info in ``final_info`` and
nothing at the top level, which holds the reset info: none for Tulip).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from tulip_gym.envs.base import N_DRIVEN, N_JOINTS, TulipEnv
from tulip_gym.envs.kernels import (EnvCore, curriculum_outcome, draw_initial_level, draw_start_xy, draw_uniform,
                                    latency_substeps)
from tulip_gym.envs.noise import draw_keys
from tulip_gym.vector.physics import BatchPhysics, default_threads

__all__ = ["TulipVectorEnv"]


class TulipVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` copies of the single env ``env_class`` on one ``mujoco.batch.Batch``.

    ``nthread``: threads stepping the batch (default: the cores this process may use);
    ``render_mode``: None or ``"rgb_array"`` (``render()`` draws every env, ``render_env(i)``
    one); any other keyword goes to ``env_class`` as for ``gymnasium.make``. A subclass sets
    ``env_class`` (see :mod:`tulip_gym.vector`)."""

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": ["rgb_array"],
                                "render_fps": 50}
    env_class: type[TulipEnv]

    def __init__(self, num_envs: int = 1, *, nthread: int | None = None, render_mode: str | None = None,
                 **kwargs: Any) -> None:
        if not (isinstance(num_envs, (int, np.integer)) and num_envs >= 1):
            raise ValueError(f"num_envs must be a whole number >= 1, got {num_envs!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array' for the vector env, got {render_mode!r}")
        #: the single env these envs are copies of: model, robot, settings, spaces, kernels
        self.template: TulipEnv = self.env_class(render_mode=render_mode, **kwargs)
        t = self.template
        if t.task is None:
            raise NotImplementedError(f"{type(t).__name__} has no batched task (make_task) yet; "
                                      f"only batched tasks run in the vector env")
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        self.metadata = {**type(self).metadata, "render_fps": t.metadata["render_fps"]}
        self.single_observation_space = t.observation_space
        self.single_action_space = t.action_space
        self.observation_space = batch_space(t.observation_space, self.num_envs)
        self.action_space = batch_space(t.action_space, self.num_envs)
        self.physics = BatchPhysics(t.model, self.num_envs, default_threads() if nthread is None else nthread,
                                    t.robot, t.frame_skip, t.terrain)
        self.frame = self.physics.frame
        self.kernel = t.kernel
        self.task = t.make_task(self.num_envs)
        self.core = EnvCore.zeros(self.num_envs, len(t.action_names))
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._obs = np.zeros(self.observation_space.shape)
        self._started = False
        #: (num_envs,) each env's lane under the terrain curriculum (the template's ``terrain_curriculum``)
        self._terrain_level = np.zeros(self.num_envs, dtype=np.int64)
        #: (num_envs,) whether each env's first lane was drawn (``terrain_init_level``: at its first reset)
        self._terrain_level_drawn = np.zeros(self.num_envs, dtype=bool)
        r = t.robot
        self._ctrl_pos, self._ctrl_vel = r.ctrl_pos_adr, r.ctrl_vel_adr
        self._qpos0 = t.init_qpos.copy()
        self._start_q = t._initial_qpos()
        self._start_quat = t._initial_root_quat()
        self._all = np.arange(self.num_envs)
        self.randomizer = t.randomizer
        #: every env's domain randomization draws of its episode, (num_envs, count) each
        self._draws = None if t.randomizer is None else t.randomizer.identity(self.num_envs)

    # ------------------------------------------------------------------ the single env's settings
    @property
    def nthread(self) -> int:
        """Threads stepping the batch."""
        return self.physics.nthread

    @property
    def batch(self):
        """The ``mujoco.batch.Batch`` (its ``bind`` views are the envs' live state)."""
        return self.physics.batch

    @property
    def model(self):
        """The envs' ``MjModel`` (the template's; the batch runs a copy of it)."""
        return self.template.model

    action_names = property(lambda self: self.template.action_names)
    observation_layout = property(lambda self: self.template.observation_layout)
    residual = property(lambda self: self.template.residual)
    action_scale = property(lambda self: self.template.action_scale)
    dt = property(lambda self: self.template.dt)
    max_episode_steps = property(lambda self: self.template.max_episode_steps)
    episode_time = property(lambda self: self.template.episode_time)
    config = property(lambda self: self.template.config)
    motor_model = property(lambda self: self.template.motor_model)
    perturbation = property(lambda self: self.template.perturbation)
    randomization = property(lambda self: self.template.randomization)

    @property
    def randomization_draws(self) -> dict[str, np.ndarray] | None:
        """Every env's domain randomization draws of its episode by name, (num_envs, count)
        each (row i: the single env's ``randomization_draws``); None when it is off."""
        if self._draws is None:
            return None
        return {name: value.copy() for name, value in self._draws.items()}

    terrain = property(lambda self: self.template.terrain)

    @property
    def winding_temp(self) -> np.ndarray:
        """(num_envs, 12) the motors' estimated winding temperatures [C] (the single env's
        ``winding_temp`` per row)."""
        return self.core.winding_temp.copy()

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every env (or those of ``options["reset_mask"]``, a (num_envs,) bool array);
        ``seed``: an int (env i gets ``seed + i``), one per env, or None (an env keeps its
        generator, or draws a random seed the first time)."""
        super().reset(seed=seed if isinstance(seed, int) else None)
        n = self.num_envs
        seeds = [None] * n if seed is None else [seed + i for i in range(n)] if isinstance(seed, int) else list(seed)
        if len(seeds) != n:
            raise ValueError(f"need one seed per env ({n}), got {len(seeds)}")
        mask = np.ones(n, dtype=bool)
        if options and "reset_mask" in options:
            mask = np.asarray(options["reset_mask"])
            if mask.shape != (n,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(f"options['reset_mask'] must be a ({n},) bool array with a True entry")
        elif not (options is None or options == {}):
            raise ValueError(f"unknown reset options {sorted(options)}; the vector env takes 'reset_mask'")
        for i in np.flatnonzero(mask):
            if seeds[i] is not None or self._rngs[i] is None:
                self._rngs[i], _ = seeding.np_random(seeds[i])
        self._reset_rows(mask)
        self._started = True
        return self._obs.copy(), {}

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if not self._started:
            raise RuntimeError("call reset() before step()")
        a = self._validate(actions)
        c, k, task, f = self.core, self.kernel, self.task, self.frame
        if a.shape[1] > N_DRIVEN:
            task.apply_task_action(a[:, N_DRIVEN:])
        c.q_ref, c.qd_ref = task.reference(f, c)
        self._write_task_gains()
        c.q_set, c.qd_set = k.setpoints(c, a[:, :N_DRIVEN])
        late = None
        if self.template.action_latency[1] > 0:  # each env's servos see them latency substeps late
            new = f.ctrl.copy()
            new[:, self._ctrl_pos], new[:, self._ctrl_vel] = c.q_set, c.qd_set
            late = (c.latency, new)
        else:
            f.ctrl[:, self._ctrl_pos] = c.q_set
            f.ctrl[:, self._ctrl_vel] = c.qd_set
        torso = f.xfrc_applied[:, k.torso, :3]
        new = k.push(c, f.time, torso, self._rngs)
        if new is not torso:
            torso[...] = new
        self._write_torque_limit()
        physics = self.physics.step(late)
        c.last_action = a
        k.account(c, physics)
        truncated = c.steps >= self.max_episode_steps
        diverged = physics.diverged
        if diverged.any():
            c.diverged = c.diverged | diverged
            self._warn_diverged(diverged, physics.divergence)
        task.update(f, c, ~diverged)
        terms, terminated, info = task.evaluate(f, c)
        reward = 0.0
        for term in terms.values():  # in the terms' order, as the single env sums them
            reward = reward + term
        reward = np.where(diverged, 0.0, reward)
        terminated = terminated | diverged
        done = terminated | truncated
        obs = k.observation(f, c, task.task_obs(f, c), task.privileged_obs)
        if self.template.terrain_curriculum:  # the episode's lane (an ended one's in final_info)
            info = {**info, "terrain_level": self._terrain_level.copy()}
            fell, survived = curriculum_outcome(done & terminated, done & truncated, c.steps,
                                                self.max_episode_steps, self.template.terrain_demote_fraction)
            self._terrain_level = self.template.terrain.next_level(self._terrain_level, fell, survived)
        infos = _masked(info, ~done)
        if done.any():
            infos.update(self._final(obs, info, done, diverged, physics.divergence))
            self._reset_rows(done)
            obs = self._obs
        else:
            self._obs = obs
        return obs.copy(), reward, terminated, truncated, infos

    def baseline_action(self) -> np.ndarray:
        """(num_envs, n_action): the actions that make every env's servos track its baseline
        (the single env's ``baseline_action`` per row; zero in residual mode)."""
        return self.kernel.baseline_action(self.core)

    def render(self) -> tuple[np.ndarray, ...] | None:
        """Every env's frame (``render_mode="rgb_array"``), as SyncVectorEnv renders."""
        if self.render_mode is None:
            return None
        return tuple(self.render_env(i) for i in range(self.num_envs))

    def render_env(self, i: int) -> np.ndarray:
        """Env ``i``'s frame: its state copied into the template env, which renders it."""
        import mujoco

        t = self.template
        self.physics.batch.get_data(int(i), t.data)
        mujoco.mj_forward(t.model, t.data)
        return t.render()

    def close_extras(self, **kwargs: Any) -> None:
        self.template.close()

    # ------------------------------------------------------------------ internals
    def _validate(self, actions: Any) -> np.ndarray:
        a = np.asarray(actions, dtype=float)
        shape = self.action_space.shape
        if a.shape != shape:
            raise ValueError(f"actions must have shape {shape} (num_envs, entries {self.action_names}), "
                             f"got shape {a.shape}")
        if not np.abs(a).max() <= 1.0 + 1e-6:  # one pass; NaN fails the comparison too
            bad = ~np.isfinite(a) | (np.abs(a) > 1.0 + 1e-6)
            env, entry = np.argwhere(bad)[0]
            what = "non-finite (NaN or inf)" if not np.isfinite(a[env, entry]) else "outside [-1, 1]"
            raise ValueError(f"{int(bad.any(1).sum())} envs have actions that are non-finite or outside [-1, 1]; "
                             f"the first, env {env}: {self.action_names[entry]} = {a[env, entry]} is {what}")
        return a

    def _reset_rows(self, mask: np.ndarray) -> None:
        """Start a new episode in the rows of ``mask`` (as the single env's ``reset_model``)."""
        ids = np.flatnonzero(mask)
        k, c, f, t = self.kernel, self.core, self.frame, self.template
        noise = t.reset_noise_scale
        noise_q = draw_uniform(self._rngs, ids, -noise, noise, N_JOINTS)
        noise_qd = draw_uniform(self._rngs, ids, -noise, noise, N_JOINTS)
        r = t.robot
        qpos = np.tile(self._qpos0, (len(ids), 1))
        root = r.root_qpos_adr
        drawn = t.start_poses(self._rngs, ids)
        quat, start_q = (self._start_quat, self._start_q) if drawn is None else drawn
        qpos[:, root + 3:root + 7] = quat
        if t.terrain_curriculum:  # a first episode's lane, as the single env draws it
            first = ids[~self._terrain_level_drawn[ids]]
            if t.terrain_init_level and first.size:
                self._terrain_level[first] = draw_initial_level(self._rngs, first, t.terrain_init_level)
            self._terrain_level_drawn[ids] = True
        start = draw_start_xy(t.terrain, self._rngs, ids, self._terrain_level[ids] if t.terrain_curriculum else None)
        if start is not None:
            qpos[:, root:root + 2] = start
        qpos[:, r.qpos_adr] = start_q + noise_q
        qvel = np.zeros((len(ids), t.model.nv))
        qvel[:, r.dof_adr] = noise_qd
        self.physics.reset(ids, qpos, qvel)
        first_push = np.zeros(self.num_envs)
        first_push[ids] = k.first_push(self._rngs, ids)
        k.reset_rows(c, mask, first_push)
        self._write_torque_limit()
        if self.task.reset_reads_sensors:
            self.physics.forward(ids)
        q_ref, qd_ref = self.task.reset(f, c, mask, self._rngs)
        self._write_task_gains()
        if self.randomizer is not None:
            self._randomize(ids)
        if not k.noise.is_off:  # the episodes' noise keys
            keys = c.noise_key.copy()
            keys[ids] = draw_keys(self._rngs, ids)
            c.noise_key = keys
        if t.action_latency[1] > 0:  # the episodes' latencies: the resets' last draws
            latency = c.latency.copy()
            latency[ids] = latency_substeps(self._rngs, ids, t.action_latency, t.model.opt.timestep)
            c.latency = latency
        m = mask[:, None]
        c.q_ref, c.qd_ref = np.where(m, q_ref, c.q_ref), np.where(m, qd_ref, c.qd_ref)
        c.q_set, c.qd_set = np.where(m, c.q_ref, c.q_set), np.where(m, c.qd_ref, c.qd_set)
        f.ctrl[np.ix_(ids, self._ctrl_pos)] = c.q_set[ids]
        f.ctrl[np.ix_(ids, self._ctrl_vel)] = c.qd_set[ids]
        self.physics.forward(ids)
        self.task.started(f, mask)
        self._obs = k.observation(f, c, self.task.task_obs(f, c), self.task.privileged_obs)

    def _randomize(self, ids: np.ndarray) -> None:
        """Draw the episode's model of the envs ``ids`` (their resets' last draws) and write
        it into their rows, as the single env's ``_randomize`` into its model."""
        r, c = self.randomizer, self.core
        draws = r.draw(self._rngs, ids)
        self.physics.set_model_rows(ids, r.model_values(draws))
        self.physics.set_gain_scale(ids, draws["kp"], draws["kv"])
        scale = c.torque_scale.copy()
        scale[ids] = draws["torque_limit"]
        c.torque_scale = scale
        self._write_torque_limit()
        for name, value in draws.items():
            self._draws[name][ids] = value

    def _write_torque_limit(self) -> None:
        """Give the batch's servos the coming step's torque limits (the thermal motor model's,
        or the randomized one's; under ``continuous`` without randomization the model's
        ``forcerange`` stays)."""
        limit = self.kernel.torque_limit(self.core)
        if limit is not None:
            self.physics.set_torque_limit(limit)

    def _write_task_gains(self) -> None:
        """Give the batch's servos the PID gains the task asks for (its ``servo_gains``)."""
        gains = self.task.servo_gains()
        if gains is not None:
            self.physics.set_gains(gains.rows, gains.kp, gains.ki, gains.kv)

    def _final(self, obs: np.ndarray, info: dict[str, np.ndarray], done: np.ndarray, diverged: np.ndarray,
               divergence: tuple[str | None, ...]) -> dict[str, Any]:
        """``final_obs`` and ``final_info`` of the envs whose episode ended, with their masks."""
        n = self.num_envs
        final_obs = np.full(n, None, dtype=object)
        for i in np.flatnonzero(done):
            final_obs[i] = obs[i].copy()
        normal = done & ~diverged
        final = _masked(info, normal)
        if diverged.any():
            cause = np.full(n, None, dtype=object)
            for i in np.flatnonzero(diverged):
                cause[i] = divergence[i]
            div = self.kernel.diverged_info(self.core)
            if "terrain_level" in info:  # as the single env's diverged step reports it
                div = {**div, "terrain_level": info["terrain_level"]}
            for key, value in div.items():  # a diverged env's entries replace its step info's
                base = final.get(key, np.zeros(n, dtype=value.dtype))
                final[key] = np.where(diverged, value, base)
                final[f"_{key}"] = final.get(f"_{key}", np.zeros(n, dtype=bool)) | diverged
            final["divergence"], final["_divergence"] = cause, diverged.copy()
        metrics = {**self.kernel.episode_metrics(self.core), **self.task.episode_metrics(self.frame, self.core)}
        final["episode_metrics"] = _masked(metrics, done)
        final["_episode_metrics"] = done.copy()
        return {"final_obs": final_obs, "_final_obs": done.copy(), "final_info": final, "_final_info": done.copy()}

    def _warn_diverged(self, diverged: np.ndarray, divergence: tuple[str | None, ...]) -> None:
        ids = np.flatnonzero(diverged)
        t0 = self.core.t_step_start
        what = "; ".join(f"env {i} at t = {t0[i]:.3f} s ({divergence[i]})" for i in ids)
        warnings.warn(f"{type(self).__name__}: the simulation diverged in {what}; those episodes are "
                      f"terminated (final_info['diverged'] = True)", RuntimeWarning, stacklevel=3)


def _masked(values: dict[str, np.ndarray], mask: np.ndarray) -> dict[str, Any]:
    """Gymnasium's vector info of (N, ...) ``values`` present in the rows of ``mask``: each key
    with its values there (zero elsewhere, as SyncVectorEnv leaves them) and its mask ``_key``;
    no keys when ``mask`` is empty."""
    out: dict[str, Any] = {}
    if not mask.any():
        return out
    every = mask.all()
    for key, value in values.items():
        value = np.asarray(value)  # copied either way: some are live views of the batch
        rows = np.reshape(mask, mask.shape + (1,) * (value.ndim - 1))
        out[key] = value.copy() if every else np.where(rows, value, np.zeros((), dtype=value.dtype))
        out[f"_{key}"] = mask.copy()
    return out
