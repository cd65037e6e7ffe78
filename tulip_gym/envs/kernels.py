"""The per-step math every Tulip env shares, as array functions over a leading batch axis.

One implementation serves the single env (:class:`~tulip_gym.envs.base.TulipEnv`, a batch
of one over its ``MjData``) and the vector env (:mod:`tulip_gym.vector`, a batch of N over a
``mujoco.batch.Batch``): the action-to-setpoint map, the random pushes, the energy and torque
accounting, the base observation, the fall test and the base info and episode metrics. A
task adds its own kernel on top (e.g. :class:`tulip_gym.envs.stand.StandTask`).

What a kernel reads:

* a :class:`Frame`: the physics arrays, ``(B, ...)``, live views of the ``MjData`` (the
  single env, :class:`MjDataFrame`) or of the batch's rows (``BatchFrame``);
* an :class:`EnvCore`: the base env's own per-env state (setpoints, last action, episode
  sums, push schedule), ``(B, ...)`` arrays.

Rules that keep the kernels portable and the two envs bitwise equal:

* only array operations that mean the same in NumPy, torch and JAX (``where``, arithmetic,
  comparisons, ``exp``/``acos``/``sin``/``cos``, ``concat``, ``vecdot``, integer-array
  indexing, reductions along an axis); no Python loop over envs and no NumPy-only tricks.
  State is updated by assigning new arrays to :class:`EnvCore`'s fields, never by writing
  into them, so that the same code could run on immutable arrays; the only writes go to the
  physics inputs (``ctrl``, ``xfrc_applied``), which the env shell does;
* per-row results must not depend on the batch size: reductions run along the last axis of
  C-contiguous arrays, dot products as ``vecdot`` (bitwise NumPy's ``dot``);
* the one thing that loops over envs is random numbers: Gymnasium's seeding gives env i its
  own generator (``seed + i``), so the draws (reset noise, push times and directions) are
  taken per env, for the envs that draw in this step only (:func:`draw_uniform`).
"""

from __future__ import annotations

import math
import dataclasses
from dataclasses import dataclass
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

from tulip_gym.envs.noise import SensorNoise, counter_normal, sensor_channels
from tulip_gym.robot import params as P
from tulip_gym.robot.model import TulipModel
from tulip_gym.robot.motors import MotorThermal
from tulip_gym.robot.physics import StepResult
from tulip_gym.robot.terrain import Terrain

__all__ = ["Frame", "MjDataFrame", "EnvCore", "PushState", "TulipKernel", "BatchedTask", "ServoGains",
           "draw_uniform", "draw_start_xy", "latency_substeps", "row_to_python", "FRAME_FIELDS", "MOTOR_MODELS"]

N_DRIVEN = len(P.DRIVEN_JOINTS)
N_JOINTS = len(P.JOINT_NAMES)

#: The motor models an env may run: ``continuous`` clips at the motors' continuous torque
#: (§2.2, the thesis' limit), ``thermal`` allows the peak while the windings stay cool
#: (:mod:`tulip_gym.robot.motors`).
MOTOR_MODELS = ("continuous", "thermal")

#: The physics arrays a :class:`Frame` holds (MjData field names).
FRAME_FIELDS = ("qpos", "qvel", "act", "ctrl", "xfrc_applied", "sensordata", "site_xpos", "site_xmat",
                "geom_xpos", "geom_xmat")


class Frame:
    """The physics arrays of B simulations, each ``(B, *MjData shape)``; ``time`` is ``(B,)``.

    State fields (qpos, qvel, act, ctrl, xfrc_applied) hold the current state; derived fields
    (sensordata, site_xpos, ...) those of the last ``mj_step`` or ``mj_forward``, as in MjData."""

    qpos: np.ndarray
    qvel: np.ndarray
    act: np.ndarray
    ctrl: np.ndarray
    xfrc_applied: np.ndarray
    sensordata: np.ndarray
    site_xpos: np.ndarray
    site_xmat: np.ndarray
    geom_xpos: np.ndarray
    geom_xmat: np.ndarray

    @property
    def time(self) -> np.ndarray:
        raise NotImplementedError


class MjDataFrame(Frame):
    """One ``MjData`` as a batch of one: ``(1, ...)`` live views of its arrays."""

    def __init__(self, data: mujoco.MjData) -> None:
        self.data = data
        for name in FRAME_FIELDS:
            setattr(self, name, getattr(data, name)[None])

    def __reduce__(self) -> tuple[Any, ...]:  # a copy views its own (copied) MjData
        return (MjDataFrame, (self.data,))

    @property
    def time(self) -> np.ndarray:
        return np.array([self.data.time])


@dataclass
class PushState:
    """The random pushes' schedule per env (see :meth:`TulipKernel.push`)."""

    next_time: np.ndarray  #: (B,) when the next push starts [s] (inf: pushes off)
    until: np.ndarray  #: (B,) when the current push ends [s]
    vec: np.ndarray  #: (B, 3) the current push's force [N]
    base: np.ndarray  #: (B, 3) the torso's xfrc_applied force before the current push
    active: np.ndarray  #: (B,) bool: a push of ours is in xfrc_applied
    count: np.ndarray  #: (B,) int: pushes started this episode


@dataclass
class EnvCore:
    """The base env's per-env state, ``(B, ...)`` arrays (the task's state lives in its kernel)."""

    q_ref: np.ndarray  #: (B, 12) the baseline's position setpoints of this step [rad]
    qd_ref: np.ndarray  #: (B, 12) its velocity setpoints [rad/s]
    q_set: np.ndarray  #: (B, 12) what the servos track [rad]
    qd_set: np.ndarray  #: (B, 12)
    last_action: np.ndarray  #: (B, n_action) the last validated action
    energy: np.ndarray  #: (B,) episode work [J]
    peak_torque_ratio: np.ndarray  #: (B,)
    steps: np.ndarray  #: (B,) int: control steps this episode
    power: np.ndarray  #: (B,) mean |tau qd| of the last step [W]
    t_step_start: np.ndarray  #: (B,) sim time at the start of the last step [s]
    diverged: np.ndarray  #: (B,) bool: the episode ended in a divergence
    push: PushState
    winding_temp: np.ndarray  #: (B, 12) the motors' estimated winding temperatures [C]
    housing_temp: np.ndarray  #: (B, 12) their housing temperatures [C]
    #: (B, 12) the episode's torque limit scale per motor (domain randomization; 1: nominal)
    torque_scale: np.ndarray
    #: (B,) uint64: the episode's sensor-noise key (:mod:`tulip_gym.envs.noise`; 0 with noise off)
    noise_key: np.ndarray
    #: (B,) int: the episode's action latency in physics substeps (0: none)
    latency: np.ndarray

    @classmethod
    def zeros(cls, batch: int, n_action: int) -> EnvCore:
        z = np.zeros
        push = PushState(np.full(batch, np.inf), np.full(batch, -1.0), z((batch, 3)), z((batch, 3)),
                         z(batch, dtype=bool), z(batch, dtype=np.int64))
        return cls(z((batch, N_DRIVEN)), z((batch, N_DRIVEN)), z((batch, N_DRIVEN)), z((batch, N_DRIVEN)),
                   z((batch, n_action)), z(batch), z(batch), z(batch, dtype=np.int64), z(batch), z(batch),
                   z(batch, dtype=bool), push, z((batch, N_DRIVEN)), z((batch, N_DRIVEN)),
                   np.ones((batch, N_DRIVEN)), z(batch, dtype=np.uint64), z(batch, dtype=np.int64))


def push_force_range(push_force: float | Sequence[float]) -> tuple[float, float]:
    """(lo, hi) [N] of a ``push_force`` given as one number (lo = hi) or a (lo, hi) range;
    a ValueError names a negative, non-finite or reversed one."""
    pair = (push_force, push_force) if np.ndim(push_force) == 0 else tuple(push_force)
    if len(pair) != 2:
        raise ValueError(f"push_force must be a number or a (lo, hi) range [N], got {push_force!r}")
    lo, hi = float(pair[0]), float(pair[1])
    if not (0 <= lo <= hi and math.isfinite(hi)):
        raise ValueError(f"push_force must be finite with 0 <= lo <= hi [N], got {push_force!r}")
    return lo, hi


def draw_uniform(rngs: Sequence[np.random.Generator], ids: np.ndarray, low: float, high: float,
                 size: int | None = None) -> np.ndarray:
    """One ``rngs[i].uniform(low, high, size)`` per env ``i`` of ``ids``: ``(len(ids),)`` or
    ``(len(ids), size)``. Env i's own generator, so that env i of a vector env draws what the
    single env seeded ``seed + i`` draws; a loop over the envs that draw, not over all."""
    shape = (len(ids),) if size is None else (len(ids), size)
    out = np.empty(shape)
    for k, i in enumerate(ids):
        out[k] = rngs[i].uniform(low, high, size)
    return out


def draw_start_xy(terrain: Terrain, rngs: Sequence[np.random.Generator], ids: np.ndarray,
                  lane: np.ndarray | None = None) -> np.ndarray | None:
    """The start positions (len(ids), 2) [m] of the envs ``ids``' episodes on ``terrain``
    (:meth:`Terrain.start_xy`, its ``start_draws`` uniform draws per env; ``lane``: the envs'
    lanes instead of the drawn ones), or None where the terrain has one start (the origin;
    nothing drawn)."""
    if not terrain.start_draws:
        return None
    return terrain.start_xy(draw_uniform(rngs, ids, 0.0, 1.0, size=terrain.start_draws), lane)


def draw_initial_level(rngs: Sequence[np.random.Generator], ids: np.ndarray, top: int) -> np.ndarray:
    """The first lanes (len(ids),) of the envs ``ids`` under a terrain curriculum whose
    ``terrain_init_level`` is ``top``: one ``rngs[i].integers(0, top + 1)`` per env, uniform over
    lanes 0..top (legged_gym's ``max_init_terrain_level``: a batch that starts spread over the
    levels instead of waiting, episode by episode, to climb from the flat lane)."""
    return np.array([rngs[i].integers(0, top + 1) for i in ids], dtype=np.int64)


def curriculum_outcome(terminated: np.ndarray, truncated: np.ndarray, steps: np.ndarray, max_steps: int,
                       demote_fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """How ended episodes move a terrain curriculum (:meth:`Terrain.next_level`'s ``fell`` and
    ``survived``, arrays of one shape): survived = ran to the time limit without a fall; fell =
    a fall within the first ``demote_fraction`` of the episode's ``max_steps`` control steps
    (``steps``: the steps it ran). A later fall keeps the lane (legged_gym moves a robot down
    only when it walked less than half its commanded distance); 1.0: every fall."""
    terminated, truncated = np.asarray(terminated, dtype=bool), np.asarray(truncated, dtype=bool)
    fell = terminated & (np.asarray(steps) <= demote_fraction * max_steps)
    return fell, truncated & ~terminated


def latency_substeps(rngs: Sequence[np.random.Generator], ids: np.ndarray, latency: tuple[float, float],
                     timestep: float) -> np.ndarray:
    """Each env of ``ids``'s action latency for its episode: :func:`draw_uniform` in
    ``latency`` [s], rounded to whole physics substeps of ``timestep``, int ``(len(ids),)`` (the
    servos run on the previous setpoints for that many substeps of every control step)."""
    return np.rint(draw_uniform(rngs, ids, *latency) / timestep).astype(np.int64)


def row_to_python(values: dict[str, Any], row: int = 0) -> dict[str, Any]:
    """Row ``row`` of a dict of ``(B,)`` arrays (nested dicts too) as Python scalars; of a
    ``(B, ...)`` array as a copy of its row (an array)."""
    return {k: row_to_python(v, row) if isinstance(v, dict) else v.item(row) if v.ndim == 1 else v[row].copy()
            for k, v in values.items()}


@dataclass
class ServoGains:
    """PID gains a task asks the env to give the servos of some rows before the next physics
    step (the get-up routine's gains per state): the single env writes them into its
    ``MjModel``, the vector env into the batch's per-simulation model fields."""

    rows: np.ndarray  #: (B,) bool: the rows whose gains change
    kp: np.ndarray  #: (B, 12) [Nm/rad] (only the rows of ``rows`` are read)
    ki: np.ndarray  #: (B, 12) [Nm/(rad s)]
    kv: np.ndarray  #: (B, 12) [Nm s/rad]


class BatchedTask:
    """A task's own math over a batch: what the single env (a batch of one) and the vector env
    call each step, in this order:

    ``reset`` (rows starting an episode, after the physics reset) -> ``started`` (once their
    reset, the model's randomization included, is complete and forwarded) -> per step
    ``apply_task_action`` (task action entries) -> ``reference`` (the baseline's setpoints)
    -> (after ``reset`` and ``reference``: ``servo_gains``, written by the env) -> physics -> ``update`` (task state from the new physics state; rows that diverged are
    left as they are) -> ``evaluate`` (reward terms, termination, info) -> ``task_obs``
    (observation parts) and, for rows whose episode ends, ``episode_metrics``.

    All arguments and results are ``(B, ...)`` arrays; a task that keeps state holds it as
    ``(B, ...)`` arrays of its own, updated only in the rows of ``mask``/``live``. The
    defaults are those of a task without state, action entries or observation parts."""

    #: the task's observation parts after the base ones: (name, size), in order
    obs_layout: tuple[tuple[str, int], ...] = ()
    #: whether the base observation holds the simulator-only torso height and linear
    #: velocity (a robot senses neither directly; a task without them observes only sensors)
    privileged_obs: bool = True
    #: whether ``reset`` reads the reset state's sensors or other derived fields: the env
    #: shells then compute them (``mj_forward``) before calling it; otherwise the frame holds
    #: only the reset rows' kinematics there
    reset_reads_sensors: bool = False

    def reset(self, frame: Frame, core: EnvCore, mask: np.ndarray,
              rngs: Sequence[np.random.Generator]) -> tuple[np.ndarray, np.ndarray]:
        """Start the task in the rows of ``mask`` (their generators in ``rngs``, drawn after
        the base env's draws); returns their first (q_ref, qd_ref), (B, 12) (rows outside
        ``mask`` are ignored)."""
        return self.reference(frame, core)

    def started(self, frame: Frame, mask: np.ndarray) -> None:
        """The rows of ``mask`` have started their episode: the reset is complete (the model's
        randomization written, the state forwarded); read what the episode is measured from."""

    def apply_task_action(self, task_action: np.ndarray) -> None:
        """Use the task's action entries (B, k), before ``reference``."""

    def servo_gains(self) -> ServoGains | None:
        """The PID gains due after the last ``reset`` or ``reference`` call, which both envs
        write before the physics runs (None: the task never changes the servos' gains)."""
        return None

    def reference(self, frame: Frame, core: EnvCore) -> tuple[np.ndarray, np.ndarray]:
        """The baseline setpoints (q_ref, qd_ref), (B, 12), for the coming control step."""
        raise NotImplementedError

    def update(self, frame: Frame, core: EnvCore, live: np.ndarray) -> None:
        """Update the task state from the new physics state in the rows of ``live``."""

    def evaluate(self, frame: Frame, core: EnvCore) -> tuple[dict[str, np.ndarray], np.ndarray,
                                                             dict[str, np.ndarray]]:
        """The step's scaled reward terms (their sum is the reward), termination and info."""
        raise NotImplementedError

    def task_obs(self, frame: Frame, core: EnvCore) -> np.ndarray:
        """(B, k): the task's observation parts (``obs_layout``), concatenated."""
        return np.zeros((core.q_ref.shape[0], 0))

    def episode_metrics(self, frame: Frame, core: EnvCore) -> dict[str, np.ndarray]:
        """The task's episode metrics, (B,) each."""
        return {}


class TulipKernel:
    """What every task shares, over a batch: setpoints, pushes, accounting, observation, fall.

    Built once per env from its settings (:class:`~tulip_gym.envs.base.TulipEnv` documents
    them); the vector env reuses the kernel of a template single env."""

    def __init__(self, robot: TulipModel, *, n_action: int, residual: bool, action_scale: np.ndarray,
                 push_force: tuple[float, float], push_interval: tuple[float, float], push_duration: float,
                 dt: float, motor_model: str = "continuous", scale_torque: bool = False,
                 terrain: Terrain = Terrain(), noise: SensorNoise = SensorNoise()) -> None:
        if motor_model not in MOTOR_MODELS:
            raise ValueError(f"motor_model must be one of {MOTOR_MODELS}, got {motor_model!r}")
        self.robot = robot
        self.motor_model = motor_model
        #: the ground: heights (the fall test, the observation, the rewards) are above it
        self.terrain = terrain
        #: the observation's sensor noise (:mod:`tulip_gym.envs.noise`; off: the exact observation)
        self.noise = noise
        #: the motors' thermal model, stepped every control step in either motor model (the
        #: temperatures are reported in both); only ``thermal`` lets it set the torque limit
        self.motors = MotorThermal(dt)
        #: whether the torque limits are scaled per episode (``core.torque_scale``, domain
        #: randomization): then the continuous limit is written every step too
        self.scale_torque = scale_torque
        #: (12,) the continuous limits as the model's ``forcerange`` holds them [Nm]
        self.continuous_limit = robot.model.actuator_forcerange[robot.actuator_ids, 1].copy()
        self.n_action = n_action
        self.residual = residual
        self.action_scale = action_scale
        lo = robot.joint_range[:N_DRIVEN, 0].copy()
        hi = robot.joint_range[:N_DRIVEN, 1].copy()
        for i, name in enumerate(P.DRIVEN_JOINTS):
            if name.endswith("shoulder"):
                lo[i], hi[i] = P.ABSOLUTE_SHOULDER_RANGE.value
        self.abs_center, self.abs_half = (hi + lo) / 2, (hi - lo) / 2
        #: [N] (lo, hi): each push's magnitude, uniform in the range (lo == hi: that force, no draw)
        self.push_force = push_force
        self.push_interval = push_interval
        self.push_duration = push_duration
        self.dt = dt
        sl = robot.sensor_slice
        self.obs_sensor_idx = np.concatenate(
            [np.arange(sl(n).start, sl(n).stop) for n in ("torso_vel", "torso_gyro")]
            + [[sl(f"{side}_foot_touch").start] for side in P.SIDES]
        )
        self.imu = robot.imu_site
        self.torso = robot.torso_id

    # ------------------------------------------------------------------ state of the torso
    def torso_height(self, frame: Frame) -> np.ndarray:
        """(B,) height of the torso COM above the ground under it [m] (the terrain's height at
        the torso's xy subtracted; on flat ground the absolute z)."""
        z = frame.site_xpos[:, self.imu, 2]
        if self.terrain.is_flat:
            return z
        return z - self.terrain.height(frame.site_xpos[:, self.imu, :2])

    def tilt(self, frame: Frame) -> np.ndarray:
        """(B,) angle between the torso's z axis and the vertical [rad]."""
        return np.arccos(np.minimum(np.maximum(frame.site_xmat[:, self.imu, 8], -1.0), 1.0))  # R[2, 2]

    def fallen(self, frame: Frame, core: EnvCore, tilt: np.ndarray | None = None) -> np.ndarray:
        """(B,) bool: torso below ``fall_height`` or tilted past ``fall_tilt``, or the
        simulation diverged (its state is MuJoCo's reset, not the robot's). ``tilt``: this
        state's :meth:`tilt`, where the caller has it already."""
        tilt = self.tilt(frame) if tilt is None else tilt
        return core.diverged | (self.torso_height(frame) < P.FALL_HEIGHT.value) | (tilt > P.FALL_TILT.value)

    # ------------------------------------------------------------------ actions
    def setpoints(self, core: EnvCore, joint_action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q_set, qd_set), (B, 12) each, from the joint entries of a validated action: on top
        of the reference in residual mode, spanning the joint ranges in absolute mode."""
        if self.residual:
            return core.q_ref + self.action_scale * joint_action, np.asarray(core.qd_ref, copy=True)
        return self.abs_center + self.abs_half * joint_action, np.zeros(core.qd_ref.shape)

    def baseline_action(self, core: EnvCore) -> np.ndarray:
        """(B, n_action) float32: the action that makes the servos track the baseline, zero in
        residual mode; in absolute mode the reference mapped onto the joint ranges (clipped to
        [-1, 1], as an absolute action cannot leave them); task entries zero, their neutral value."""
        a = np.zeros(core.last_action.shape, dtype=np.float32)
        if not self.residual:
            a[:, :N_DRIVEN] = np.clip((core.q_ref - self.abs_center) / self.abs_half, -1.0, 1.0)
        return a

    # ------------------------------------------------------------------ pushes
    def push(self, core: EnvCore, time: np.ndarray, xfrc: np.ndarray,
             rngs: Sequence[np.random.Generator]) -> np.ndarray:
        """Random pushes: ``push_force`` N on the torso COM, horizontal in a uniformly random
        direction, for ``push_duration`` s, every ``push_interval`` = (min, max) s (0 N: off);
        a (lo, hi) ``push_force`` draws each push's magnitude uniformly in the range.

        ``xfrc`` (B, 3) is the torso's ``xfrc_applied`` force now; returns what it must be for
        the coming step (and updates ``core.push``). A push is added to whatever the torso's
        force holds and, when it ends, exactly that value is restored (or, if the user changed
        the force meanwhile, the push alone is subtracted), so a force the user applies from
        outside the env stays."""
        p = core.push
        starts = time >= p.next_time
        if not (starts | p.active).any():  # the common case: no push now, none starts
            return xfrc
        any_start = starts.any()
        ending = p.active & (starts | (time >= p.until))
        if not (any_start or ending.any()):
            return xfrc
        unchanged = (xfrc == p.base + p.vec).all(-1)
        xfrc = _mask_rows(ending, _mask_rows(unchanged, p.base, xfrc - p.vec), xfrc)
        active = p.active & ~ending
        if not any_start:
            core.push = dataclasses.replace(p, active=active)
            return xfrc
        angle, interval, force = self._draw_push(rngs, starts)
        vec = force[:, None] * np.stack([np.cos(angle), np.sin(angle), np.zeros(angle.shape)], axis=-1)
        core.push = PushState(
            next_time=np.where(starts, time + interval, p.next_time),
            until=np.where(starts, time + self.push_duration, p.until),
            vec=_mask_rows(starts, vec, p.vec),
            base=_mask_rows(starts, xfrc, p.base),
            active=active | starts,
            count=p.count + starts,
        )
        return _mask_rows(starts, xfrc + vec, xfrc)

    def _draw_push(self, rngs: Sequence[np.random.Generator],
                   starts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(B,) each: a starting env's push direction, its time to the next push and, for a
        force range, its magnitude (drawn in that order from its generator); 0 for the others."""
        angle, interval, force = np.zeros(starts.shape), np.zeros(starts.shape), np.zeros(starts.shape)
        lo, hi = self.push_force
        for i in np.flatnonzero(starts):
            angle[i] = rngs[i].uniform(0, 2 * np.pi)
            interval[i] = rngs[i].uniform(*self.push_interval)
            force[i] = lo if lo == hi else rngs[i].uniform(lo, hi)
        return angle, interval, force

    def first_push(self, rngs: Sequence[np.random.Generator], ids: np.ndarray) -> np.ndarray:
        """When each env of ``ids`` pushes first after a reset (time 0), drawn from its own
        generator; inf for all when pushes are off (nothing is drawn)."""
        if self.push_force[1] > 0:
            return 0.0 + draw_uniform(rngs, ids, *self.push_interval)
        return np.full(len(ids), np.inf)

    # ------------------------------------------------------------------ physics bookkeeping
    def account(self, core: EnvCore, physics: StepResult) -> None:
        """Episode energy (the work integrated at the physics rate), peak torque ratio (of the
        continuous limit, in either motor model), steps, the step's mean absolute power and the
        motors' temperatures."""
        core.winding_temp, core.housing_temp = self.motors.advance(core.winding_temp, core.housing_temp,
                                                                   physics.mean_sq_torque)
        core.t_step_start = core.steps * self.dt
        core.power = physics.work / self.dt
        core.energy = core.energy + physics.work
        core.peak_torque_ratio = np.where(physics.peak_torque_ratio > core.peak_torque_ratio,
                                          physics.peak_torque_ratio, core.peak_torque_ratio)
        core.steps = core.steps + 1

    def torque_limit(self, core: EnvCore) -> np.ndarray | None:
        """(B, 12) the driven joints' torque limits for the coming step [Nm]: the thermal motor
        model's (:meth:`MotorThermal.limit <tulip_gym.robot.motors.MotorThermal.limit>`) or,
        under ``continuous``, the model's continuous limit, times the episode's ``core.torque_scale``
        (domain randomization; 1 without). None under ``continuous`` without scaling, whose
        limit is the model's fixed ``forcerange``."""
        if self.motor_model == "continuous":
            if not self.scale_torque:
                return None
            return self.continuous_limit * core.torque_scale
        return self.motors.limit(core.winding_temp, core.housing_temp) * core.torque_scale

    def reset_rows(self, core: EnvCore, mask: np.ndarray, first_push: np.ndarray) -> None:
        """Start a new episode in the rows of ``mask``; ``first_push`` (B,): their first push
        time. The motors start at ambient temperature (cold)."""
        zero = np.zeros(mask.shape)
        cold = self.motors.ambient(core.winding_temp.shape)
        core.winding_temp = _mask_rows(mask, cold, core.winding_temp)
        core.housing_temp = _mask_rows(mask, cold, core.housing_temp)
        core.last_action = _mask_rows(mask, np.zeros(core.last_action.shape), core.last_action)
        core.energy = np.where(mask, zero, core.energy)
        core.peak_torque_ratio = np.where(mask, zero, core.peak_torque_ratio)
        core.steps = np.where(mask, 0, core.steps)
        core.power = np.where(mask, zero, core.power)
        core.t_step_start = np.where(mask, zero, core.t_step_start)
        core.diverged = core.diverged & ~mask
        p = core.push
        core.push = PushState(np.where(mask, first_push, p.next_time), np.where(mask, -1.0, p.until), p.vec,
                              p.base, p.active & ~mask, np.where(mask, 0, p.count))

    # ------------------------------------------------------------------ observation, info
    def observation(self, frame: Frame, core: EnvCore, task_obs: np.ndarray, privileged: bool = True) -> np.ndarray:
        """(B, n) the observation: torso height (above the ground under it), gravity in the torso frame, torso velocity and
        gyro, joint angles and speeds, the reference, the foot forces, the last action, then
        the task's parts ``task_obs`` (B, k) (``TulipEnv.observation_layout`` names them);
        without ``privileged`` no torso height and no torso velocity (the IMU's gravity
        direction and gyro, the encoders and the contact sensors only). With ``noise`` on, the
        IMU's and the encoders' parts carry it (:mod:`tulip_gym.envs.noise`)."""
        r = self.robot
        sens = frame.sensordata[:, self.obs_sensor_idx]
        gravity = self.measured_gravity(frame, core)
        gyro, q, qd = sens[:, 3:6], frame.qpos[:, r.qpos_adr], frame.qvel[:, r.dof_adr]
        nz = self.noise
        if not nz.is_off:  # the sensors' noise of this (env, step), counter-based (noise.py)
            e = counter_normal(core.noise_key, core.steps, sensor_channels(q.shape[1]))
            n = q.shape[1]
            gyro = gyro + nz.gyro * e[:, 3:6]
            q, qd = q + nz.joint_pos * e[:, 6:6 + n], qd + nz.joint_vel * e[:, 6 + n:]
        head = ([self.torso_height(frame)[:, None], gravity, sens[:, 0:3], gyro] if privileged else [gravity, gyro])
        return np.concatenate([
            *head,
            q,
            qd,
            core.q_ref,
            sens[:, 6:],
            core.last_action,
            task_obs,
        ], axis=-1)

    def measured_gravity(self, frame: Frame, core: EnvCore) -> np.ndarray:
        """(B, 3) the IMU's gravity direction in the torso frame as the observation has it at
        this (env, step): R^T (0, 0, -1) plus ``noise.gravity`` (counter channels 0-2)."""
        gravity = -frame.site_xmat[:, self.imu, 6:9]  # R^T (0, 0, -1) = -(row 2 of R)
        if self.noise.gravity > 0:
            gravity = gravity + self.noise.gravity * counter_normal(core.noise_key, core.steps, 3)
        return gravity

    def step_info(self, frame: Frame, core: EnvCore, fallen: np.ndarray, tilt: np.ndarray) -> dict[str, np.ndarray]:
        """The base entries of a (not diverged) step's info, (B,) each; ``tilt`` this state's
        :meth:`tilt` (the task has it already for its fall test)."""
        return {
            "time": frame.time,
            "torso_height": self.torso_height(frame),
            "torso_tilt": tilt,
            "fallen": fallen,
            "diverged": np.zeros(fallen.shape, dtype=bool),
            "energy": core.energy,
            "peak_torque_ratio": core.peak_torque_ratio,
            "winding_temp_max": core.winding_temp.max(-1),
        }

    def diverged_info(self, core: EnvCore) -> dict[str, np.ndarray]:
        """The info entries of a diverged step but its cause and episode metrics, (B,) each:
        the time is that of the step's start (MuJoCo has reset the state)."""
        ones = np.ones(core.energy.shape, dtype=bool)
        return {"diverged": ones, "time": core.t_step_start, "fallen": ones, "energy": core.energy,
                "peak_torque_ratio": core.peak_torque_ratio, "winding_temp_max": core.winding_temp.max(-1)}

    def episode_metrics(self, core: EnvCore) -> dict[str, np.ndarray]:
        """Metrics of the episodes so far, (B,) each (tasks add theirs): ``energy`` is the
        integral of sum |tau qd| over the driven joints at the physics rate [J]; ``diverged``
        is 1 when the episode ended because the simulation diverged."""
        return {"energy": core.energy, "peak_torque_ratio": core.peak_torque_ratio,
                "duration": core.steps * self.dt, "diverged": np.where(core.diverged, 1.0, 0.0)}


def _mask_rows(mask: np.ndarray, new: np.ndarray, old: np.ndarray) -> np.ndarray:
    """``new`` where ``mask`` (B,), else ``old`` (B, ...)."""
    return np.where(np.reshape(mask, mask.shape + (1,) * (np.ndim(old) - 1)), new, old)
