"""TulipGetUp-v0: get up from lying face down, on top of the scripted routine of ch. 3.

The episode starts prone (the MJCF keyframe ``prone``: ``params.GETUP_PRONE_POSE``, root
pitched +90 deg about y) and lasts
``GETUP_EPISODE_TIME`` = 20 s (1000 control steps at 50 Hz). The scripted routine
(:class:`~tulip_gym.control.getup.GetUpRoutine`) runs every control step and sets the PID
gains of its state (``servo_gains``: the single env writes its ``MjModel``, the vector env
the batch's per-simulation gains).

Action (12, [-1, 1]; 13 with ``tempo_range``):

* ``residual=True`` (default): ``q_set = q_routine + action_scale * a``, ``qd_set`` = the
  routine's; a zero action is the scripted routine (``eval/getup_baseline.py`` runs it so);
* ``tempo_range=(lo, hi)`` (residual mode only) adds a 13th entry, ``routine_pace`` p, that
  sets how fast the routine's clock runs: each control step it advances by ``rate * dt``
  with ``rate = 1 + p (hi - 1)`` for p >= 0 and ``1 + p (1 - lo)`` for p < 0 (p = 0: the
  scripted pace). The policy can so hurry the routine through postures where that is safe
  and slow it where it is not, besides correcting its setpoints;
* ``residual=False`` (learning from scratch): the action spans the joint ranges (see
  :class:`TulipEnv`); the routine still runs, for the observation and the shaping
  potential, but does not drive the joints.

Observation: the base parts (torso height, gravity in the torso frame, velocities, joints,
the routine's setpoints as ``reference``, foot forces, last action) plus ``routine_state``
(one-hot of the posture index), ``routine_progress`` (fraction of the current profile done),
``routine_error`` (sum |posture - q| [rad]) and ``time_left`` (fraction of the episode).

Reward per step: ``scale x term`` (scales and margins in :class:`GetUpConfig`), each term
reported as ``info["reward_<name>"]``:

* ``progress``  gamma * Phi(s') - Phi(s), potential-based shaping (Ng et al. 1999) with
  Phi = (k + exp(-e / error_scale)) / (n_states - 1), k the routine's state and e its summed
  joint error: rewards advancing through the posture sequence, but its discounted sum
  telescopes, so it cannot be farmed by going back and forth;
* ``height``    tolerance(torso height, [0.9 h_stand, inf), margin ``height_margin`` = 0.3 m);
* ``upright``   tolerance(tilt, [0, max_tilt], margin ``upright_margin`` = 60 deg);
* ``energy``    - mean sum |tau qd| over the step [W];
* ``residual``  - mean(a_joints^2);
* ``pace``      rate - 1, only with ``tempo_range``: pays for running the routine faster than
  scripted (bounded by the range), costs for running it slower;
* ``success``   1 on the step the standing criterion has held ``hold_time``;
* ``forgone``   on that step, what the height and upright terms could still pay until the
  time limit (scale 1: in full), so ending the episode by standing up is never worth less
  than lingering half-up to farm them.

Termination: success only (standing = tilt < 15 deg, torso height >= 90 % of 0.62 m, both soles
flat and loaded, held 2 s). The base environment's "fallen" test is not used: the robot starts
on the floor. The episode is truncated after ``episode_time`` (``episode_time / control_dt``
steps). At the end of an episode (success or the last step) ``info`` carries the episode
metrics ``success``, ``time_to_stand`` (NaN if it never stood), ``final_state``, ``energy``
(integrated at the physics rate) and ``peak_torque_ratio`` under ``info["episode_metrics"]``;
``info["is_success"]``, ``routine_state`` and ``routine_clock`` are in every step's info.

The task's math is :class:`GetUpTask`, array functions over a leading batch axis, shared by
this single env (a batch of one) and the vector env (``gym.make_vec("TulipGetUp-v0", ...)``,
:mod:`tulip_gym.vector`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tulip_gym.control.getup import GetUpRoutine, RoutineSenses, RoutineState, StandCriterion, StandTimer
from tulip_gym.control.pid import PidGains
from tulip_gym.envs.base import N_DRIVEN, TulipEnv
from tulip_gym.envs.config import TaskConfig, scaled_terms, split_config
from tulip_gym.envs.kernels import BatchedTask, EnvCore, Frame, ServoGains, TulipKernel
from tulip_gym.envs.rewards import Tolerance
from tulip_gym.robot import params as P
from tulip_gym.robot.model import TulipModel

__all__ = ["TulipGetUpEnv", "GetUpConfig", "GetUpMeasure", "GetUpTask", "GetUpTrace"]


@dataclass(frozen=True)
class GetUpConfig(TaskConfig):
    """TulipGetUp-v0's task settings (defaults here only; see the module doc)."""

    episode_time: float = P.GETUP_EPISODE_TIME.value
    reward_scales: dict[str, float] = field(default_factory=lambda: dict(
        progress=10.0, height=0.5, upright=0.5, energy=0.002, residual=0.05, success=50.0,
        forgone=1.0, pace=1.0))
    gamma: float = 0.99  #: discount of the progress potential (PPO's gamma)
    error_scale: float = 0.5  #: [rad] summed joint error where the potential's fraction is 1/e
    height_margin: float = 0.3  #: [m] below the standing band where ``height`` is 0.1
    upright_margin: float = math.radians(60)  #: [rad] beyond ``max_tilt`` where ``upright`` is 0.1
    #: (lo, hi): a 13th action entry sets the routine's clock rate in [lo, hi]; None = off
    tempo_range: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 0 < self.gamma <= 1:
            raise ValueError(f"gamma must be in (0, 1], got {self.gamma}")
        for name in ("error_scale", "height_margin", "upright_margin"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if self.tempo_range is not None:
            lo, hi = (float(x) for x in self.tempo_range)
            if not (0 < lo <= 1 <= hi and math.isfinite(hi)) or lo == hi:
                raise ValueError(f"tempo_range must be (lo, hi) with 0 < lo <= 1 <= hi, lo < hi; "
                                 f"got {self.tempo_range}")
            object.__setattr__(self, "tempo_range", (lo, hi))


@dataclass(frozen=True)
class GetUpMeasure:
    """The quantities of the standing criterion, measured in the simulation (one env)."""

    tilt: float  #: torso axis from vertical [rad]
    height: float  #: torso COM height [m]
    sole_tilts: tuple[float, float]  #: each sole's normal from vertical [rad] (left, right)
    sole_forces: tuple[float, float]  #: touch sensor of each sole [N] (left, right)


class GetUpTask(BatchedTask):
    """TulipGetUp-v0's task as array functions over a leading batch axis: the single env
    calls them with a batch of one, the vector env (:mod:`tulip_gym.vector`) with N.

    Its state, ``(B, ...)`` arrays: the routine's (:class:`RoutineState`, ``self.routine_state``),
    the routine clock's rate and offset (the ``routine_pace`` action), the standing timer,
    this step's measurement (tilt, height, soles), standing and success flags, and the
    progress potential Phi with this step's shaping ``gamma Phi(s') - Phi(s)``."""

    def __init__(self, config: GetUpConfig, kernel: TulipKernel, routine: GetUpRoutine,
                 criterion: StandCriterion, *, batch: int, max_episode_steps: int, episode_time: float) -> None:
        self.config = config
        self.kernel = kernel
        self.routine = routine
        self.criterion = criterion
        self.max_episode_steps = max_episode_steps
        self.episode_time = episode_time
        robot: TulipModel = kernel.robot
        self._q_adr = robot.qpos_adr[:N_DRIVEN]
        self._sole_geoms = np.array([robot.sole_geom[s] for s in P.SIDES])
        self._touch_adr = np.array([robot.sensor_slice(f"{s}_foot_touch").start for s in P.SIDES])
        self._gyro = np.arange(robot.sensor_slice("torso_gyro").start, robot.sensor_slice("torso_gyro").stop)
        self._com_xy = np.arange(robot.sensor_slice("robot_com").start, robot.sensor_slice("robot_com").start + 2)
        self.obs_layout = (("routine_state", routine.n_states), ("routine_progress", 1), ("routine_error", 1),
                           ("time_left", 1))
        names = list(config.reward_scales)
        self.term_names = names if config.tempo_range is not None else [n for n in names if n != "pace"]
        missing = [n for n in self.term_names if not hasattr(self, f"_term_{n}")]
        if missing:
            raise NotImplementedError(f"GetUpTask has no reward term {missing}")
        c = criterion
        self._height = Tolerance((c.height_fraction * c.stand_height, math.inf), margin=config.height_margin)
        # tolerance(tilt, [0, max_tilt]); a tilt is >= 0, so the band's lower side never acts
        self._upright = Tolerance((-math.inf, c.max_tilt), margin=config.upright_margin)
        self._states = np.arange(routine.n_states)
        z = np.zeros
        self.routine_state = RoutineState.zeros(batch)
        self.timer = StandTimer(criterion, batch)
        self.rate = np.ones(batch)  #: (B,) the routine clock's rate this step
        self.clock_offset = z(batch)  #: (B,) routine clock - sim time [s]; exactly 0 at the scripted pace
        self.tilt = z(batch)  #: (B,) this step's torso tilt [rad]
        self.height = z(batch)  #: (B,) this step's torso height [m]
        self.sole_tilts = z((batch, len(P.SIDES)))  #: (B, 2) [rad]
        self.sole_forces = z((batch, len(P.SIDES)))  #: (B, 2) [N]
        #: (B, 2, window) the soles' forces over the criterion's contact hold, newest last [N]
        self.sole_force_window = z((batch, len(P.SIDES), criterion.window(kernel.dt)))
        self.standing = z(batch, dtype=bool)  #: (B,) this step meets the standing criterion
        self.success = z(batch, dtype=bool)  #: (B,) the hold has been completed this episode
        self.done_now = z(batch, dtype=bool)  #: (B,) ... in this step
        self.phi = z(batch)  #: (B,) the potential Phi of the current state
        self.shaping = z(batch)  #: (B,) gamma Phi(s') - Phi(s) of this step

    # ------------------------------------------------------------------ routine
    def _joints(self, frame: Frame) -> np.ndarray:
        """(B, 12) the measured driven joint angles [rad]."""
        return frame.qpos[:, self._q_adr]

    def senses(self, frame: Frame) -> RoutineSenses:
        """What a sensing routine reads (:class:`RoutineSenses`): the IMU's up axis and gyro,
        the soles' touch forces and the COM's horizontal offset from the soles' midpoint (the
        simulator's exact values of what the encoders' kinematics and the IMU give; the
        observation's sensor noise is not applied to them)."""
        soles = frame.geom_xpos[:, self._sole_geoms, :2].mean(axis=1)
        return RoutineSenses(up=frame.site_xmat[:, self.kernel.imu, 6:9], gyro=frame.sensordata[:, self._gyro],
                             sole_force=frame.sensordata[:, self._touch_adr],
                             com_offset=frame.sensordata[:, self._com_xy] - soles)

    def routine_clock(self, frame: Frame) -> np.ndarray:
        """(B,) the routine's time [s]: the sim time, shifted by the pace the policy chose."""
        return frame.time + self.clock_offset

    def potential(self, frame: Frame) -> np.ndarray:
        """(B,) Phi = (k + exp(-e / e_scale)) / (n_states - 1): progress through the postures
        (k the routine's state, e its summed joint error)."""
        e = self.routine.error(self.routine_state, self._joints(frame))
        return (self.routine_state.state + np.exp(-e / self.config.error_scale)) / max(1, self.routine.n_states - 1)

    def reset(self, frame: Frame, core: EnvCore, mask: np.ndarray,
              rngs: Sequence[np.random.Generator]) -> tuple[np.ndarray, np.ndarray]:
        """Start the routine from the measured pose in the rows of ``mask`` (nothing drawn)."""
        self.rate = np.where(mask, 1.0, self.rate)
        self.clock_offset = np.where(mask, 0.0, self.clock_offset)
        rs = self.routine_state
        self.routine.reset(rs, mask, self.routine_clock(frame), self._joints(frame))
        self.timer.reset(mask)
        self.sole_force_window = np.where(mask[:, None, None], 0.0, self.sole_force_window)
        self.success = self.success & ~mask
        self.done_now = self.done_now & ~mask
        self.standing = self.standing & ~mask
        self.phi = np.where(mask, self.potential(frame), self.phi)
        return rs.q_set, rs.qd_set

    def apply_task_action(self, task_action: np.ndarray) -> None:
        """``routine_pace`` p (B, 1) sets the clock rate: 1 + p (hi - 1) for p >= 0, else
        1 + p (1 - lo) (``tempo_range`` = (lo, hi))."""
        lo, hi = self.config.tempo_range  # type: ignore[misc]  (the entry exists only with it)
        p = task_action[:, 0]
        self.rate = np.where(p >= 0, 1.0 + p * (hi - 1.0), 1.0 + p * (1.0 - lo))

    def reference(self, frame: Frame, core: EnvCore) -> tuple[np.ndarray, np.ndarray]:
        """The routine's setpoints for the coming step, every row: the clock advances by
        ``(rate - 1) dt`` beyond the sim time, then the routine takes one step with the
        measured angles (on an episode's first step too: at the scripted pace the clock is
        still at the reset time, so the setpoints are the reset command's)."""
        self.clock_offset = np.where(self.rate != 1.0, self.clock_offset + (self.rate - 1.0) * self.kernel.dt,
                                     self.clock_offset)
        rs = self.routine_state
        senses = None if self.routine.guards is None else self.senses(frame)
        self.routine.step(rs, np.ones(rs.state.shape, dtype=bool), self.routine_clock(frame), self._joints(frame),
                          senses)
        return rs.q_set, rs.qd_set

    def servo_gains(self) -> ServoGains:
        """The gains of each row's state, due in the rows that started or changed state."""
        rs = self.routine_state
        return ServoGains(rs.changed, *self.routine.gains_of(rs.state))

    # ------------------------------------------------------------------ state, reward
    def update(self, frame: Frame, core: EnvCore, live: np.ndarray) -> None:
        """Measure the standing state, advance the hold timer and the potential (rows of ``live``)."""
        k = self.kernel
        xmat = frame.geom_xmat[:, self._sole_geoms, 8]  # R[2, 2] of each sole
        self.tilt = np.where(live, k.tilt(frame), self.tilt)
        self.height = np.where(live, k.torso_height(frame), self.height)
        live2 = live[:, None]
        self.sole_tilts = np.where(live2, np.arccos(np.minimum(np.maximum(xmat, -1.0), 1.0)), self.sole_tilts)
        self.sole_forces = np.where(live2, frame.sensordata[:, self._touch_adr], self.sole_forces)
        window = np.concatenate([self.sole_force_window[..., 1:], self.sole_forces[..., None]], axis=-1)
        self.sole_force_window = np.where(live[:, None, None], window, self.sole_force_window)
        standing = self.criterion.standing(self.tilt, self.height, self.sole_tilts, self.sole_force_window.max(axis=-1))
        self.standing = np.where(live, standing, self.standing)
        held = self.timer.update(live, frame.time, standing)
        self.done_now = np.where(live, held & ~self.success, self.done_now)
        self.success = self.success | self.done_now
        phi = self.potential(frame)
        self.shaping = np.where(live, self.config.gamma * phi - self.phi, self.shaping)
        self.phi = np.where(live, phi, self.phi)

    def evaluate(self, frame: Frame, core: EnvCore) -> tuple[dict[str, np.ndarray], np.ndarray, dict[str, np.ndarray]]:
        """The step's scaled reward terms, termination (success) and info (reward terms, the
        base entries, then ``is_success``, ``routine_state``, ``routine_clock``), each (B,)."""
        scales = self.config.reward_scales
        terms = scaled_terms(self, self.term_names, scales, len(core.steps), core)
        info = {f"reward_{n}": v for n, v in terms.items()}
        info.update(self.kernel.step_info(frame, core, self.kernel.fallen(frame, core, self.tilt), self.tilt))
        info["is_success"] = self.success
        info["routine_state"] = self.routine_state.state
        info["routine_clock"] = self.routine_clock(frame)
        return terms, self.success, info

    def task_obs(self, frame: Frame, core: EnvCore) -> np.ndarray:
        """(B, n_states + 3): the one-hot routine state, its progress, its summed joint error
        and the fraction of the episode left."""
        rs = self.routine_state
        onehot = np.where(rs.state[:, None] == self._states, 1.0, 0.0)
        error = self.routine.error(rs, self._joints(frame))
        time_left = np.maximum(0.0, 1.0 - frame.time / self.episode_time)
        return np.concatenate([onehot, rs.progress[:, None], error[:, None], time_left[:, None]], axis=-1)

    def episode_metrics(self, frame: Frame, core: EnvCore) -> dict[str, np.ndarray]:
        """``success``, ``time_to_stand`` (start of the completed hold; NaN where it never
        stood) and ``final_state``, (B,) each."""
        return {"success": np.where(self.success, 1.0, 0.0),
                "time_to_stand": self.timer.first_success - self.criterion.hold_time,
                "final_state": 1.0 * self.routine_state.state}

    # ------------------------------------------------------------------ reward terms (unscaled), (core) -> (B,)
    def _term_progress(self, core: EnvCore) -> np.ndarray:
        return self.shaping

    def _term_height(self, core: EnvCore) -> np.ndarray:
        return self._height(self.height)

    def _term_upright(self, core: EnvCore) -> np.ndarray:
        return self._upright(self.tilt)

    def _term_energy(self, core: EnvCore) -> np.ndarray:
        return -core.power

    def _term_residual(self, core: EnvCore) -> np.ndarray:
        a = core.last_action[:, :N_DRIVEN]
        return -np.mean(a * a, axis=-1)

    def _term_success(self, core: EnvCore) -> np.ndarray:
        return np.where(self.done_now, 1.0, 0.0)

    def _term_forgone(self, core: EnvCore) -> np.ndarray:
        """On success, the most the height and upright terms could still pay until the time
        limit, so that standing up (which ends the episode) is never worth less than staying
        near-standing without meeting the criterion to farm them."""
        scales = self.config.reward_scales
        steps_left = np.maximum(0, self.max_episode_steps - core.steps)
        return np.where(self.done_now, (scales["height"] + scales["upright"]) * steps_left, 0.0)

    def _term_pace(self, core: EnvCore) -> np.ndarray:
        return self.rate - 1.0


class TulipGetUpEnv(TulipEnv):
    """Get up from prone with the scripted routine as baseline and shaping (see module doc).

    The task's math is :class:`GetUpTask` (``self.task``), over this env as a batch of one;
    the properties below read its row."""

    CONFIG: type[GetUpConfig] = GetUpConfig  #: the task config's class (v1 extends it)
    TASK: type[GetUpTask] = GetUpTask  #: the task's class (v1 extends it)
    #: lying face down: ``getup_prone_pose``, the root pitched +90 deg about y (torso front
    #: down, head forward along +x), as the MJCF keyframe ``prone`` holds it
    START_KEYFRAME = "prone"

    def __init__(self, *, config: GetUpConfig | None = None, routine: GetUpRoutine | None = None,
                 criterion: StandCriterion | None = None, **kwargs: Any) -> None:
        """``config``: a :class:`GetUpConfig`; keywords ``w_<term>`` and config field names
        (``tempo_range``, ``gamma``, ...) override it, the rest go to
        :class:`~tulip_gym.envs.base.TulipEnv`. ``routine`` and ``criterion``: the scripted
        routine and the standing criterion (the thesis' by default)."""
        self.config, kwargs = split_config(self.CONFIG(), config, kwargs)
        if self.config.tempo_range is not None and not kwargs.get("residual", True):
            raise ValueError("tempo_range (the routine's pace) needs residual=True: from scratch "
                             "the routine does not drive the joints")
        self.routine = routine or GetUpRoutine()
        self.criterion = criterion or StandCriterion()
        self.tempo_range = self.config.tempo_range
        super().__init__(**kwargs)

    def make_task(self, batch: int = 1) -> GetUpTask:
        return self.TASK(self.config, self.kernel, self.routine, self.criterion, batch=batch,
                         max_episode_steps=self.max_episode_steps, episode_time=self.episode_time)

    def _task_action_names(self) -> tuple[str, ...]:
        return () if self.tempo_range is None else ("routine_pace",)

    def _default_gains(self) -> PidGains:
        return self.routine.gains[0]

    # ------------------------------------------------------------------ this env's row of the task
    @property
    def routine_clock(self) -> float:
        """The routine's time [s]: the sim time, shifted by the pace the policy chose."""
        return float(self.task.routine_clock(self._frame)[0])

    @property
    def routine_state(self) -> int:
        """The index of the posture the routine moves to or holds."""
        return int(self.task.routine_state.state[0])

    @property
    def measured(self) -> GetUpMeasure | None:
        """This step's measurement (None before the first step of an episode)."""
        if self._core.steps[0] == 0:
            return None
        t = self.task
        return GetUpMeasure(tilt=float(t.tilt[0]), height=float(t.height[0]),
                            sole_tilts=tuple(t.sole_tilts[0].tolist()),  # type: ignore[arg-type]
                            sole_forces=tuple(t.sole_forces[0].tolist()))  # type: ignore[arg-type]

    @property
    def standing(self) -> bool:
        """Whether this step meets the standing criterion (before it has held ``hold_time``)."""
        return bool(self.task.standing[0])


@dataclass
class GetUpTrace:
    """Samples of a get-up episode, one row per control step (taken after the step).

    A step hook: pass it as ``on_step`` to :func:`tulip_gym.policy.run_episode` (or call it
    after each ``env.step``); the figures and the baseline table read its arrays."""

    t: list[float] = field(default_factory=list)
    q: list[np.ndarray] = field(default_factory=list)  #: 14 joint angles [rad]
    q_set: list[np.ndarray] = field(default_factory=list)  #: 12 setpoints [rad]
    tau: list[np.ndarray] = field(default_factory=list)  #: 12 motor torques at the step's end [Nm]
    power: list[float] = field(default_factory=list)  #: mean sum |tau qd| over the step [W]
    state: list[int] = field(default_factory=list)
    height: list[float] = field(default_factory=list)
    tilt: list[float] = field(default_factory=list)
    standing: list[bool] = field(default_factory=list)
    qpos: list[np.ndarray] = field(default_factory=list)  #: full MuJoCo qpos (for rendering)

    def __call__(self, env: Any, action: Any = None, reward: float = 0.0,
                 info: dict[str, Any] | None = None) -> None:
        base: TulipGetUpEnv = env.unwrapped
        r, d = base.robot, base.data
        m = base.measured
        assert m is not None, "record after a step"
        self.t.append(base.time)
        self.q.append(r.qpos(d))
        self.q_set.append(base.setpoints)
        self.tau.append(r.actuator_torque(d))
        self.power.append(base.power())
        self.state.append(base.routine_state)
        self.height.append(m.height)
        self.tilt.append(m.tilt)
        self.standing.append(base.standing)
        self.qpos.append(d.qpos.copy())

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v) for k, v in self.__dict__.items()}
