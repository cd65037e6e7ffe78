"""TulipEnv: the base environment that owns physics, actuation, sensing and rendering.

A task subclasses :class:`TulipEnv` and supplies only what makes it a task: its config
(``self.config``, a :class:`~tulip_gym.envs.config.TaskConfig`: reward scales, margins,
episode time), its start pose, its default PID gains, and its math over a batch,
``make_task()``: a :class:`~tulip_gym.envs.kernels.BatchedTask` (the baseline setpoints of
the scripted controller the policy acts on, observation parts, task state, one function per
reward term, termination, info and episode metrics) that this env runs as a batch of one and
the vector env (:mod:`tulip_gym.vector`) as a batch of N.

Action (all tasks): the 12 driven joints' setpoints in thesis order, float32 in [-1, 1],
followed by the task's own entries where it has any (``action_names``; e.g. the get-up
routine's pace), each neutral at 0.

* residual mode (default): ``q_set = q_ref + action_scale * a``, where ``q_ref`` (and the
  velocity setpoint ``qd_ref``) come from the task's baseline, so a zero action reproduces
  the baseline exactly;
* absolute mode (``residual=False``, learning from scratch): ``q_set`` spans each joint's
  range linearly (the shoulders span ``absolute_shoulder_range``), ``qd_set = 0``.

The setpoints go to MuJoCo's native PID servos (:mod:`tulip_gym.control.pid`), which run at
every physics step; the policy and baseline run every ``control_dt``.

Motors (``motor_model``): ``"continuous"`` (default) clips each servo's torque at the motor's
max continuous torque x gear ratio (§2.2, the model's fixed ``forcerange``); ``"thermal"``
allows the peak torque (stall torque x ratio, clipped at the gearhead's intermittent rating)
while the estimated winding temperature stays under its maximum, else the continuous limit
(:mod:`tulip_gym.robot.motors`), written into the actuators' ``forcerange`` before each
control step. The winding temperatures are estimated in both: ``info["winding_temp_max"]``
(the hottest, deg C) and :attr:`TulipEnv.winding_temp` (per joint); ``peak_torque_ratio``
stays relative to the continuous limit (above 1 where the thermal model allows more).

Model perturbations (``perturbation``, a :class:`~tulip_gym.robot.perturb.ModelPerturbation`
or a mapping of its fields): floor friction and body masses scaled, applied to the model as it
is loaded, before anything reads it (the vector env's batch copies this perturbed model).

Domain randomization (``randomization``, a
:class:`~tulip_gym.envs.randomization.DomainRandomization`, a mapping of its fields, or None /
False: off): at every reset, after the reset's other draws, the env draws floor friction,
body masses, the torso's COM offset, torque limits, PID gain scales, ankle spring stiffness
and joint damping from its generator and writes them into its model from the nominal values
(the loaded, perturbed model's; never compounding); :attr:`TulipEnv.randomization_draws`
holds the episode's draws (:mod:`tulip_gym.envs.randomization` gives the order). Sensor noise
on the observation (``sensor_noise``, :class:`~tulip_gym.envs.noise.SensorNoise`; the
baselines read exact sensors) and an action latency (``action_latency=(lo, hi)`` [s], whole
physics substeps on the previous setpoints in every control step) are drawn after it, in that
order (:mod:`tulip_gym.envs.noise`).

The per-step math that does not depend on the task (setpoints, pushes, energy accounting,
observation, fall test, info) is :class:`~tulip_gym.envs.kernels.TulipKernel`'s, array
functions over a leading batch axis that this env calls with a batch of one (its ``MjData``
seen through :class:`~tulip_gym.envs.kernels.MjDataFrame`, its state in an
:class:`~tulip_gym.envs.kernels.EnvCore` of one row) and the vector env
(:mod:`tulip_gym.vector`) with a batch of N: one implementation for both.
"""

from __future__ import annotations

import math
import os
import sys
import warnings
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv

from tulip_gym.control.pid import PidGains
from tulip_gym.envs.config import TaskConfig
from tulip_gym.envs.kernels import (BatchedTask, EnvCore, MjDataFrame, TulipKernel, curriculum_outcome,
                                    draw_initial_level, draw_start_xy, latency_substeps, push_force_range,
                                    row_to_python)
from tulip_gym.envs.randomization import DomainRandomization, DomainRandomizer
from tulip_gym.envs.noise import SensorNoise, draw_keys
from tulip_gym.envs.servos import ServoBank
from tulip_gym.robot import params as P
from tulip_gym.robot.model import SCENE_XML, TulipModel
from tulip_gym.robot.perturb import ModelPerturbation
from tulip_gym.robot.physics import PhysicsStepper
from tulip_gym.robot.terrain import Terrain

__all__ = ["TulipEnv", "ObsLayout"]

ObsLayout = list[tuple[str, int]]

N_DRIVEN = len(P.DRIVEN_JOINTS)
N_JOINTS = len(P.JOINT_NAMES)
#: the terrain curriculum's kwargs at their "off" values (an env whose lanes do not move with its
#: episodes: the periodic evaluation's and issue 14's judged cases')
CURRICULUM_OFF: dict[str, Any] = {"terrain_curriculum": False, "terrain_init_level": 0, "terrain_demote_fraction": 1.0}


_RENDER_HINT = ("render offscreen instead: render_mode='rgb_array' with MUJOCO_GL=egl (Debian: "
                "apt-get install libegl1 libgl1-mesa-dri) or MUJOCO_GL=osmesa")


def check_render_backend(render_mode: str) -> None:
    """Refuse ``render_mode="human"`` where no window can open (Linux without ``DISPLAY`` or
    ``WAYLAND_DISPLAY``): GLFW would abort the whole process there (SIGABRT), not raise."""
    if (render_mode == "human" and sys.platform.startswith("linux")
            and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))):
        raise RuntimeError(f"render_mode='human' needs a display and none is set (no DISPLAY or "
                           f"WAYLAND_DISPLAY); {_RENDER_HINT}")


class TulipEnv(MujocoEnv):
    """Tulip in MuJoCo with PID actuation; subclasses define the task (see module doc)."""

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"], "render_fps": 50}
    #: The MJCF keyframe an episode starts from (before reset noise and placing on the floor).
    START_KEYFRAME: str = "stand"

    def __init__(
        self,
        *,
        residual: bool = True,
        action_scale: float | np.ndarray = 0.3,
        timestep: float = P.TIMESTEP.value,
        control_dt: float = P.CONTROL_DT.value,
        reset_noise_scale: float = 0.01,
        push_force: float | tuple[float, float] = 0.0,
        push_interval: tuple[float, float] = (2.0, 4.0),
        push_duration: float = 0.1,
        model_path: str = str(SCENE_XML),
        render_mode: str | None = None,
        width: int = 640,
        height: int = 480,
        camera_name: str | None = "track",
        motor_model: str = "continuous",
        perturbation: ModelPerturbation | Mapping[str, Any] | None = None,
        randomization: DomainRandomization | Mapping[str, Any] | bool | None = None,
        terrain: Terrain | str = "flat",
        terrain_params: Mapping[str, Any] | None = None,
        terrain_curriculum: bool = False,
        terrain_init_level: int = 0,
        terrain_demote_fraction: float = 1.0,
        sensor_noise: SensorNoise | Mapping[str, float] | None = None,
        action_latency: tuple[float, float] = (0.0, 0.0),
        **kwargs: Any,
    ) -> None:
        if not (timestep > 0 and control_dt > 0):
            raise ValueError(f"timestep and control_dt must be positive, got {timestep}, {control_dt}")
        frame_skip = int(round(control_dt / timestep))
        if frame_skip < 1 or abs(frame_skip * timestep - control_dt) > 1e-9:
            raise ValueError(
                f"control_dt ({control_dt} s) must be a whole multiple of timestep ({timestep} s)"
            )
        lat = tuple(float(v) for v in action_latency)
        if not (len(lat) == 2 and 0.0 <= lat[0] <= lat[1] <= control_dt and all(map(math.isfinite, lat))):
            raise ValueError(f"action_latency must be a range 0 <= lo <= hi <= control_dt ({control_dt} s), "
                             f"got {action_latency}")
        #: (lo, hi) of the per-episode action latency [s] (whole physics substeps; (0, 0): none)
        self.action_latency = lat
        self.residual = residual
        self.action_scale = np.broadcast_to(np.asarray(action_scale, dtype=float), (N_DRIVEN,)).copy()
        if np.any(self.action_scale < 0) or not np.all(np.isfinite(self.action_scale)):
            raise ValueError(f"action_scale must be finite and >= 0, got {action_scale}")
        if not (reset_noise_scale >= 0 and math.isfinite(reset_noise_scale)):
            raise ValueError(f"reset_noise_scale must be finite and >= 0, got {reset_noise_scale}")
        self.reset_noise_scale = float(reset_noise_scale)
        if not isinstance(getattr(self, "config", None), TaskConfig):
            raise TypeError(f"{type(self).__name__} must set self.config (a TaskConfig) before "
                            f"TulipEnv.__init__")
        episode_time = self.config.episode_time
        steps = int(round(episode_time / control_dt)) if episode_time > 0 else 0
        if steps < 1 or abs(steps * control_dt - episode_time) > 1e-9:
            raise ValueError(
                f"episode_time ({episode_time} s) must be a positive whole multiple of control_dt "
                f"({control_dt} s)"
            )
        #: The episode length: ``episode_time / control_dt`` control steps; ``step`` returns
        #: ``truncated=True`` at the last one (the registration adds no TimeLimit of its own).
        self.episode_time = float(episode_time)
        self.max_episode_steps = steps
        if render_mode is not None:
            check_render_backend(render_mode)
        force_lo, force_hi = push_force_range(push_force)
        if not (push_duration >= 0 and 0 < push_interval[0] <= push_interval[1] and math.isfinite(push_interval[1])):
            raise ValueError(
                f"pushes need duration >= 0 and 0 < interval min <= max; got "
                f"{push_duration}, {push_interval}"
            )
        #: [N] the pushes' force, a number or a (lo, hi) range each push's magnitude is drawn from
        self.push_force = float(push_force) if force_lo == force_hi else (force_lo, force_hi)
        self.push_interval = (float(push_interval[0]), float(push_interval[1]))
        self.push_duration = float(push_duration)
        self._timestep = float(timestep)
        #: how this env's model differs from the generated one (applied as it is loaded)
        self.perturbation = ModelPerturbation.coerce(perturbation)
        #: the per-episode domain randomization (its default: none)
        self.randomization = DomainRandomization.coerce(randomization)
        #: the ground (built into the scene as it is loaded; fixed for this env's lifetime)
        self.terrain = Terrain.coerce(terrain, terrain_params)
        if not isinstance(terrain_curriculum, bool):
            raise TypeError(f"terrain_curriculum must be True or False, got {terrain_curriculum!r}")
        if terrain_curriculum and self.terrain.lanes < 2:
            raise ValueError("terrain_curriculum needs lanes to move between: a rough terrain with "
                             f"terrain_params lanes >= 2, got terrain {self.terrain.kind!r} with {self.terrain.lanes} lane(s)")
        #: lanes as levels (:meth:`Terrain.next_level`): each episode starts in the lane its
        #: predecessors earned, from the flat first lane up; False: lanes drawn at random
        self.terrain_curriculum = terrain_curriculum
        if isinstance(terrain_init_level, bool) or not isinstance(terrain_init_level, (int, np.integer)):
            raise TypeError(f"terrain_init_level must be a whole number of lanes, got {terrain_init_level!r}")
        if terrain_init_level and not terrain_curriculum:
            raise ValueError(f"terrain_init_level ({terrain_init_level}) is the curriculum's highest first lane: "
                             "it needs terrain_curriculum=True")
        if not 0 <= terrain_init_level < max(self.terrain.lanes, 1):
            raise ValueError(f"terrain_init_level must be a lane, 0 to {self.terrain.lanes - 1}, "
                             f"got {terrain_init_level}")
        #: under the curriculum, the highest lane an env's first episode may start in (drawn
        #: uniformly from 0 to it at the first reset; 0: every env starts on the flat lane)
        self.terrain_init_level = int(terrain_init_level)
        if not (isinstance(terrain_demote_fraction, (int, float)) and 0.0 < terrain_demote_fraction <= 1.0):
            raise ValueError(f"terrain_demote_fraction must be in (0, 1], got {terrain_demote_fraction!r}")
        if terrain_demote_fraction != 1.0 and not terrain_curriculum:
            raise ValueError(f"terrain_demote_fraction ({terrain_demote_fraction}) moves the curriculum's lanes: "
                             "it needs terrain_curriculum=True")
        #: under the curriculum, a fall moves an env down a lane only within this fraction of the
        #: episode's time (1.0: every fall; a later one keeps the lane)
        self.terrain_demote_fraction = float(terrain_demote_fraction)
        self._terrain_level = 0
        self._terrain_level_drawn = False
        self._episode_end: tuple[bool, bool] | None = None  # (fell, survived) of the episode that ended
        self.metadata = {**type(self).metadata, "render_fps": int(round(1.0 / control_dt))}
        self._obs_layout: ObsLayout | None = None
        self._render_ok = False  # the first render() created its OpenGL context
        # MujocoEnv loads the model, then asks for an observation space; ours is built after.
        super().__init__(
            model_path,
            frame_skip,
            observation_space=None,
            render_mode=render_mode,
            width=width,
            height=height,
            camera_name=camera_name,
            **kwargs,
        )
        self.robot = TulipModel(self.model)
        try:
            key = self.model.key(self.START_KEYFRAME)
        except KeyError:
            raise ValueError(f"{type(self).__name__} starts from the keyframe {self.START_KEYFRAME!r}, "
                             f"which {model_path} does not define") from None
        self._start_q = key.qpos[self.robot.qpos_adr].copy()
        root = self.robot.root_qpos_adr
        self._start_root_quat = key.qpos[root + 3 : root + 7].copy()
        #: draws and writes the randomized model at every reset (None: randomization off)
        self.randomizer = None if self.randomization.is_off else DomainRandomizer(self.randomization, self.robot)
        self._draws: dict[str, np.ndarray] | None = None
        self._const_data = mujoco.MjData(self.model) if self.randomizer is not None else None  # mj_setConst's scratch
        self._stepper = PhysicsStepper(self.model, self.data, self.robot.actuator_ids,
                                       self.robot.torque_limit, self.frame_skip)
        self.servos = ServoBank(self.robot, self._default_gains())
        self._action_names = list(P.DRIVEN_JOINTS) + list(self._task_action_names())
        self._n_action = len(self._action_names)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(self._n_action,), dtype=np.float32)
        #: the task-independent per-step math, shared with the vector env (see module doc)
        self.kernel = TulipKernel(self.robot, n_action=self._n_action, residual=residual,
                                  action_scale=self.action_scale, push_force=(force_lo, force_hi),
                                  push_interval=self.push_interval, push_duration=self.push_duration,
                                  dt=self.dt, motor_model=motor_model,
                                  scale_torque=self.randomizer is not None, terrain=self.terrain,
                                  noise=SensorNoise.coerce(sensor_noise))
        self._core = EnvCore.zeros(1, self._n_action)  # this env's state: a batch of one
        self._frame = MjDataFrame(self.data)
        self._on_model_loaded()
        #: the task's math over a batch, this env a batch of one (the vector env builds one of N)
        self.task: BatchedTask = self.make_task()
        obs = self._get_obs_dict()
        self._obs_layout = [(k, int(np.size(v))) for k, v in obs.items()]
        size = sum(n for _, n in self._obs_layout)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float64)

    # ------------------------------------------------------------------ MujocoEnv plumbing
    def _initialize_simulation(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        if self.terrain.is_flat:  # the scene file as it is
            model, data = super()._initialize_simulation()
        else:
            model = self.terrain.load(self.fullpath)
            model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
            model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
            data = mujoco.MjData(model)
        model.opt.timestep = self._timestep
        self.perturbation.apply(model)
        return model, data

    def render(self) -> np.ndarray | None:
        """Gymnasium's MuJoCo rendering; a failure to create the first OpenGL context (no
        backend, e.g. ``MUJOCO_GL`` unset on a machine without a display) is re-raised as a
        RuntimeError that says how to render offscreen."""
        if self._render_ok:
            return super().render()
        try:
            frame = super().render()
        except Exception as exc:
            backend = os.environ.get("MUJOCO_GL", "unset (glfw)")
            raise RuntimeError(f"could not render with MUJOCO_GL={backend}: {exc}; {_RENDER_HINT}") from exc
        self._render_ok = True
        return frame

    # ------------------------------------------------------------------ hooks for tasks
    def _default_gains(self) -> PidGains:
        return PidGains.stand()

    def _on_model_loaded(self) -> None:
        """Called once the model and ``self.robot`` exist, before the first observation: look
        up what the task reads every step (sensor addresses, site and geom ids)."""

    def make_task(self, batch: int = 1) -> BatchedTask:
        """The task's :class:`~tulip_gym.envs.kernels.BatchedTask` for ``batch`` envs of this
        env's settings (this env uses one of one; the vector env builds one of N): its
        reference, observation parts, state, reward terms, termination, info and metrics."""
        raise NotImplementedError(f"{type(self).__name__} must define make_task()")

    def _task_action_names(self) -> tuple[str, ...]:
        """Names of task-level action entries that follow the 12 joint entries (default none)."""
        return ()

    def _apply_task_action(self, task_action: np.ndarray) -> None:
        """Use the task-level action entries; called before the task's ``reference`` each step."""
        self.task.apply_task_action(task_action[None])

    def _initial_qpos(self) -> np.ndarray:
        """The 14 joint angles of the start pose (thesis order): those of ``START_KEYFRAME``
        (``stand``: ``stand_pose``, straight legs splayed so the passive ankles rest with
        flat soles)."""
        return self._start_q.copy()

    def start_poses(self, rngs: Any, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Each episode's start pose for the envs ``ids``, drawn from their generators
        ``rngs`` (after the reset noise): root orientations (n, 4) (w, x, y, z) and the 14
        joint angles (n, 14), before the reset noise and the placement on the ground. None
        (the default, nothing drawn): ``START_KEYFRAME``'s pose in every episode."""
        return None

    def _initial_root_quat(self) -> np.ndarray:
        """The root orientation of the start pose (``START_KEYFRAME``'s)."""
        return self._start_root_quat.copy()

    def _task_obs(self) -> dict[str, np.ndarray]:
        """The task's observation parts by name (``task.obs_layout``)."""
        if not self.task.obs_layout:
            return {}
        vec = self._task_obs_vector()
        cuts = np.cumsum([n for _, n in self.task.obs_layout])[:-1]
        return dict(zip([k for k, _ in self.task.obs_layout], np.split(vec, cuts)))

    def _task_obs_vector(self) -> np.ndarray:
        """``_task_obs()`` flattened in order."""
        return self.task.task_obs(self._frame, self._core)[0]

    def _evaluate(self) -> tuple[dict[str, float], bool, dict[str, Any]]:
        """The step's scaled reward terms, termination and info: the task's, for this row."""
        terms_b, terminated_b, info_b = self.task.evaluate(self._frame, self._core)
        info = row_to_python(info_b)  # holds the terms as reward_<name>
        return {n: info[f"reward_{n}"] for n in terms_b}, bool(terminated_b[0]), info

    # ------------------------------------------------------------------ shared helpers
    @property
    def time(self) -> float:
        return float(self.data.time)

    # this env's row of its EnvCore, under the names the tasks and tests read
    @property
    def _q_ref(self) -> np.ndarray:
        return self._core.q_ref[0]

    @property
    def _q_set(self) -> np.ndarray:
        return self._core.q_set[0]

    @property
    def _last_action(self) -> np.ndarray:
        return self._core.last_action[0]

    @property
    def _pushes(self) -> int:
        return int(self._core.push.count[0])

    @property
    def _push_until(self) -> float:
        return float(self._core.push.until[0])

    @property
    def motor_model(self) -> str:
        """``"continuous"`` or ``"thermal"`` (see the module doc)."""
        return self.kernel.motor_model

    @property
    def winding_temp(self) -> np.ndarray:
        """The 12 driven motors' estimated winding temperatures [C] (thesis order)."""
        return self._core.winding_temp[0].copy()

    @property
    def substep_torque(self) -> np.ndarray:
        """(frame_skip, 12) the driven joints' torques [Nm] after each physics substep of the
        last control step (thesis order): the physics-rate record the energy and the motors'
        heating are computed from."""
        return self._stepper.substep_force

    @property
    def servo_torque_limit(self) -> np.ndarray:
        """(12,) the torque limits [Nm] the servos ran the last control step under (the
        actuators' ``forcerange``: the continuous limit, or the thermal model's of that step)."""
        return self.model.actuator_forcerange[self.robot.actuator_ids, 1].copy()

    @property
    def randomization_draws(self) -> dict[str, np.ndarray] | None:
        """This episode's domain randomization draws by name, ``(count,)`` each, in draw order
        (:attr:`DomainRandomizer.layout <tulip_gym.envs.randomization.DomainRandomizer.layout>`:
        scales [-], the torso COM offsets [m]); None when randomization is off."""
        if self._draws is None:
            return None
        return {name: value[0].copy() for name, value in self._draws.items()}

    @property
    def observation_layout(self) -> ObsLayout:
        """Names and sizes of the observation's parts, in order."""
        assert self._obs_layout is not None
        return list(self._obs_layout)

    @property
    def setpoints(self) -> np.ndarray:
        """The 12 joint position setpoints the servos track in this step [rad] (thesis order)."""
        return self._q_set.copy()

    @property
    def action_names(self) -> list[str]:
        """What each action entry drives: the 12 joints (thesis order), then task entries."""
        return list(self._action_names)

    def fallen(self) -> bool:
        """Whether the current state is a fall: the torso below ``fall_height`` or its axis
        tilted past ``fall_tilt`` from vertical, or the simulation diverged (its state is
        MuJoCo's reset, not the robot's). Always read from the state as it is (no cache), so
        the reward, the termination and the info of a step, and any caller, get one answer."""
        return bool(self.kernel.fallen(self._frame, self._core)[0])

    def tilt(self) -> float:
        """Angle between the torso's z axis and the vertical [rad]: ``kernel.tilt`` for this
        env's row (one formula for the fall test, the batched tasks and the scalar ones)."""
        return float(self.kernel.tilt(self._frame)[0])

    def action_to_setpoints(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Map a validated action to (q_set, qd_set) on top of the current reference."""
        q_set, qd_set = self.kernel.setpoints(self._core, np.asarray(action)[None, :N_DRIVEN])
        return q_set[0], qd_set[0]

    def baseline_action(self) -> np.ndarray:
        """The action that makes the servos track the baseline (zero in residual mode; task
        entries zero, their neutral value): :meth:`TulipKernel.baseline_action` of this env's row."""
        return self.kernel.baseline_action(self._core)[0]

    def _validate_action(self, action: Any) -> np.ndarray:
        a = np.asarray(action, dtype=float)
        if a.shape != (self._n_action,):
            raise ValueError(
                f"action must have shape ({self._n_action},) (entries {self._action_names}), "
                f"got shape {a.shape}"
            )
        if not np.abs(a).max() <= 1.0 + 1e-6:  # one pass; NaN fails the comparison too
            names = self._action_names
            if not np.all(np.isfinite(a)):
                bad = [names[i] for i in np.flatnonzero(~np.isfinite(a))]
                raise ValueError(f"action has non-finite entries (NaN or inf) for {bad}")
            bad = [names[i] for i in np.flatnonzero(np.abs(a) > 1.0 + 1e-6)]
            raise ValueError(f"action outside [-1, 1] for {bad}: {a}")
        return a

    # ------------------------------------------------------------------ observation
    def _get_obs_dict(self) -> dict[str, np.ndarray]:
        """The observation by part (names and sizes give ``observation_layout``)."""
        r, d = self.robot, self.data
        obs = {
            "torso_height": self.kernel.torso_height(self._frame),
            # gravity direction in the torso frame: R^T (0, 0, -1) = -(row 2 of R)
            "gravity_in_torso": -d.site_xmat[r.imu_site, 6:9].copy(),
            "torso_linvel": r.sensor(d, "torso_vel"),
            "torso_gyro": r.sensor(d, "torso_gyro"),
            "joint_pos": r.qpos(d),
            "joint_vel": r.qvel(d),
            "reference": self._q_ref.copy(),
            "foot_force": np.array([r.sensor(d, f"{s}_foot_touch")[0] for s in P.SIDES]),
            "last_action": self._last_action.copy(),
        }
        if not self.task.privileged_obs:
            del obs["torso_height"], obs["torso_linvel"]
        obs.update(self._task_obs())
        return obs

    def _get_obs(self) -> np.ndarray:
        """Same vector as concatenating ``_get_obs_dict()``, built by the kernel (hot path)."""
        return self.kernel.observation(self._frame, self._core, self._task_obs_vector()[None],
                                       self.task.privileged_obs)[0]

    # ------------------------------------------------------------------ gym API
    def reset_model(self) -> np.ndarray:
        noise = self.reset_noise_scale
        qpos = self.init_qpos.copy()
        qvel = np.zeros(self.model.nv)
        self.data.qpos[:] = qpos
        adr = self.robot.root_qpos_adr
        noise_q = self.np_random.uniform(-noise, noise, N_JOINTS)
        noise_qd = self.np_random.uniform(-noise, noise, N_JOINTS)
        drawn = self.start_poses([self.np_random], np.zeros(1, dtype=int))
        quat, q = (self._initial_root_quat(), self._initial_qpos()) if drawn is None else (drawn[0][0], drawn[1][0])
        self.data.qpos[adr + 3 : adr + 7] = quat
        lane = None
        if self.terrain_curriculum:
            if self.terrain_init_level and not self._terrain_level_drawn:
                self._terrain_level = int(draw_initial_level([self.np_random], np.zeros(1, dtype=int),
                                                             self.terrain_init_level)[0])
            self._terrain_level_drawn = True
            if self._episode_end is not None:
                self._terrain_level = int(self.terrain.next_level(np.array([self._terrain_level]),
                                                                  *(np.array([v]) for v in self._episode_end))[0])
            self._episode_end = None
            lane = np.array([self._terrain_level])
        start = draw_start_xy(self.terrain, [self.np_random], np.zeros(1, dtype=int), lane)
        if start is not None:
            self.data.qpos[adr : adr + 2] = start[0]
        self.robot.set_qpos(self.data, q + noise_q)
        qvel[self.robot.dof_adr] = noise_qd
        self.data.qvel[:] = qvel
        self._place_on_ground()
        self.servos.reset(self.data)
        # mj_resetData cleared xfrc_applied, a push of ours with it
        one = np.ones(1, dtype=bool)
        self.kernel.reset_rows(self._core, one, self.kernel.first_push([self.np_random], np.zeros(1, dtype=int)))
        self._write_torque_limit()
        if self.task.reset_reads_sensors:
            mujoco.mj_forward(self.model, self.data)
        c = self._core
        c.q_ref, c.qd_ref = self.task.reset(self._frame, c, one, [self.np_random])
        self._write_task_gains()
        if self.randomizer is not None:
            self._randomize()
        if not self.kernel.noise.is_off:  # the episode's noise key
            c.noise_key = draw_keys([self.np_random], np.zeros(1, dtype=int))
        if self.action_latency[1] > 0:  # the episode's latency: the reset's last draw
            c.latency = latency_substeps([self.np_random], np.zeros(1, dtype=int), self.action_latency,
                                         self._timestep)
        c.q_set, c.qd_set = c.q_ref.copy(), c.qd_ref.copy()
        self.robot.set_setpoints(self.data, c.q_set[0], c.qd_set[0])
        mujoco.mj_forward(self.model, self.data)
        self.task.started(self._frame, one)
        return self._get_obs()

    def _randomize(self) -> None:
        """Draw this episode's model (the reset's last draws) and write it: the model fields
        from their nominal values, then ``mj_setConst``; the gain and torque limit scales on
        top of whatever sets the gains and limits."""
        draws = self.randomizer.draw([self.np_random], np.zeros(1, dtype=int))
        for name, value in self.randomizer.model_values(draws).items():
            getattr(self.model, name)[...] = value[0]
        mujoco.mj_setConst(self.model, self._const_data)
        self.servos.set_scale(draws["kp"][0], draws["kv"][0])
        self._core.torque_scale = draws["torque_limit"]
        self._write_torque_limit()
        self._draws = draws

    def _place_on_ground(self) -> None:
        """Shift the root vertically so that the robot's lowest collision point rests on the
        terrain under it (:meth:`Terrain.clearance`; on flat ground ``place_on_floor``'s z = 0)."""
        mujoco.mj_kinematics(self.model, self.data)
        f = self._frame
        self.data.qpos[self.robot.root_qpos_adr + 2] -= self.terrain.clearance(self.robot, f.geom_xpos, f.geom_xmat)[0]
        mujoco.mj_kinematics(self.model, self.data)

    def _write_torque_limit(self) -> None:
        """Give the servos the torque limit of the coming step (the thermal motor model's, or
        the randomized one's; under ``continuous`` without randomization the model's
        ``forcerange`` stays as generated)."""
        limit = self.kernel.torque_limit(self._core)
        if limit is not None:
            fr = self.model.actuator_forcerange
            act = self.robot.actuator_ids
            fr[act, 0] = -limit[0]
            fr[act, 1] = limit[0]

    def _write_task_gains(self) -> None:
        """Give the servos the PID gains the batched task asks for (its ``servo_gains``), if
        it asks for a change in this env's row."""
        gains = self.task.servo_gains()
        if gains is not None and gains.rows[0]:
            self.servos.set_gains(PidGains(gains.kp[0], gains.ki[0], gains.kv[0]))

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = self._validate_action(action)
        if self._n_action > N_DRIVEN:
            self._apply_task_action(a[N_DRIVEN:])
        c, k = self._core, self.kernel
        c.q_ref, c.qd_ref = self.task.reference(self._frame, c)  # the baseline's setpoints, (1, 12)
        self._write_task_gains()
        c.q_set, c.qd_set = k.setpoints(c, a[None, :N_DRIVEN])
        q_set, qd_set = c.q_set[0], c.qd_set[0]
        late = None
        if c.latency[0] > 0:  # the servos see the new setpoints latency substeps into the step
            late = (int(c.latency[0]), lambda: self.robot.set_setpoints(self.data, q_set, qd_set))
        else:
            self.robot.set_setpoints(self.data, q_set, qd_set)
        self._apply_disturbance()
        self._write_torque_limit()
        physics = self._stepper.step(late)
        c.last_action = a[None]
        k.account(c, physics)
        truncated = bool(c.steps[0] >= self.max_episode_steps)
        if physics.divergence[0] is not None:
            return self._diverged_step(physics.divergence[0], truncated)
        self.task.update(self._frame, self._core, np.ones(1, dtype=bool))
        terms, terminated, info = self._evaluate()
        reward = float(sum(terms.values()))
        if terminated or truncated:
            info["episode_metrics"] = self.episode_metrics()
        self._note_terrain_level(info, terminated, truncated)
        if self.render_mode == "human":
            self.render()
        return self._get_obs(), reward, terminated, truncated, info

    def _diverged_step(self, cause: str | None, truncated: bool) -> tuple[np.ndarray, float, bool, bool,
                                                                           dict[str, Any]]:
        """End the episode of a diverged simulation: MuJoCo has reset the state to the model's
        default, which must not be taken for the robot's. Reward 0, ``info["diverged"]``."""
        t0 = float(self._core.t_step_start[0])
        warnings.warn(f"{type(self).__name__}: the simulation diverged at t = {t0:.3f} s "
                      f"({cause}); the episode is terminated (info['diverged'] = True)",
                      RuntimeWarning, stacklevel=3)
        self._core.diverged = np.ones(1, dtype=bool)
        info = row_to_python(self.kernel.diverged_info(self._core))
        info["divergence"] = cause
        info["episode_metrics"] = self.episode_metrics()
        self._note_terrain_level(info, True, truncated)
        return self._get_obs(), 0.0, True, truncated, info

    def _note_terrain_level(self, info: dict[str, Any], terminated: bool, truncated: bool) -> None:
        """With the terrain curriculum: ``info["terrain_level"]`` (this episode's lane) and, when
        the episode ends, how (the next reset moves the lane by it)."""
        if self.terrain_curriculum:
            info["terrain_level"] = self._terrain_level
            if terminated or truncated:
                fell, survived = curriculum_outcome(np.array([terminated]), np.array([truncated]), self._core.steps,
                                                    self.max_episode_steps, self.terrain_demote_fraction)
                self._episode_end = (bool(fell[0]), bool(survived[0]))

    def episode_metrics(self) -> dict[str, float]:
        """Metrics of the episode so far (tasks add theirs); evaluation reads these.

        ``energy`` is the integral of sum |tau qd| over the driven joints at the physics rate
        [J]; ``diverged`` is 1 when the episode ended because the simulation diverged."""
        out = row_to_python(self.kernel.episode_metrics(self._core))
        out.update(row_to_python(self.task.episode_metrics(self._frame, self._core)))
        return out

    def _apply_disturbance(self) -> None:
        """Random pushes (:meth:`TulipKernel.push <tulip_gym.envs.kernels.TulipKernel.push>`):
        ``push_force`` N (a number, or a (lo, hi) range each push's magnitude is drawn from) on
        the torso COM, horizontal in a uniformly random direction, for ``push_duration`` s,
        every ``push_interval`` = (min, max) s (0 N = off), added to
        whatever ``data.xfrc_applied`` holds for the torso (a force the user applies stays)."""
        xfrc = self.data.xfrc_applied[self.robot.torso_id, :3]
        xfrc[:] = self.kernel.push(self._core, self._frame.time, xfrc[None], [self.np_random])[0]

    def power(self) -> float:
        """Mean absolute mechanical power sum |tau qd| of the driven joints over the last
        control step [W] (its work, integrated at the physics rate, over ``dt``)."""
        return float(self._core.power[0])
