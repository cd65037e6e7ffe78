"""TulipWalk-v0: walk at a commanded velocity on top of the ZMP gait controller.

The baseline is :class:`~tulip_gym.control.walk.WalkController` (ch. 4 gait, footstep plan,
ZMP tracking); the action is a residual on its setpoints (``q_set = q_ref + action_scale a``,
zero action = the controller exactly) or, with ``residual=False``, absolute setpoints from
scratch. The controller reads only what the robot senses (joint angles, IMU, ankle
force/torque sensors, foot contact), built here from the MuJoCo sensors.

Observation = the base observation + ``gait_phase`` (sin, cos), ``stance`` (+1 left, -1
right, 0 double), ``command`` (vx, vy [m/s], yaw_rate [rad/s]), ``zmp_ref`` (x, stance foot frame), ``zmp``
(measured x, y of the stance foot, eq. 8; zeros when unloaded) and ``zmp_margin`` [m].

Reward: ``scale x term`` per term (scales and margins in :class:`WalkConfig`), each reported
as ``info["reward_<name>"]``:

* ``velocity``  tolerance(|v - (vx, vy)|, margin ``velocity_margin``), v the robot's
  horizontal COM velocity (the ``robot_com_vel`` sensor) in the torso's heading frame
* ``zmp``       tolerance(zmp_x - zmp_ref, margin ``zmp_margin_scale``)
* ``margin``    tolerance(signed distance of the ZMP inside the support polygon,
  [``zmp_margin_target``, inf), margin ``zmp_margin_scale``)
* ``upright``   tolerance(torso tilt, margin ``upright_margin`` = 20 deg)
* ``alive``     1 while not fallen
* ``energy``    - mean sum |tau qd| over the step [W]
* ``residual``  - mean squared action

The command: ``command=(vx, vy, yaw_rate)``, each entry a number or a (lo, hi) range drawn
per episode, inside the controller's ``COMMAND_RANGE`` (:mod:`tulip_gym.control.walk`);
``set_command(vx, vy, yaw_rate)`` changes it during an episode (it holds until the next
reset, which draws again from ``command``).

A fall terminates. Info per step: the reward terms, the base entries, ``command`` ((3,)),
``stance`` (int: +1 left, -1 right, 0 double support at the start; the controller's
``STANCE_*`` codes, ``STANCE_NAMES`` names them), ``phase`` (0..1 of the step),
``zmp_ref`` (the controller's reference for the step, stance foot x [m]) and ``zmp_meas``
(the stance foot's sagittal ZMP after the step, eq. 8 from its ankle sensor; NaN when the
foot carries less than ``touch_force``),
``zmp_margin`` [m] (NaN with no foot loaded), ``pushes`` and ``ik_clamped`` (True on a step
where the controller had to pull an ankle target into the leg's workspace: the torso knocked
far over, the fall test usually follows). Episode metrics (``info`` at the end and
:meth:`episode_metrics`): distance (of the robot's COM, the ``robot_com`` sensor),
mean_speed, fall, cost_of_transport = energy / (m g distance), zmp_margin (mean over loaded
control steps), footsteps (steps taken).

The task's math is :class:`WalkTask`, array functions over a leading batch axis (the gait
controller included), shared by this single env (a batch of one) and the vector env
(``gym.make_vec("TulipWalk-v0", ...)``, :mod:`tulip_gym.vector`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import mujoco
import numpy as np

from tulip_gym.control import zmp as Z
from tulip_gym.control.pid import PidGains
from tulip_gym.control.walk import (COMMAND_NAMES, STANCE_DOUBLE, STANCE_NAMES, STANCE_RIGHT,
                                    WalkController, WalkOutput, WalkParams, WalkState, check_command, standing_pose,
                                    with_command)
from tulip_gym.envs.base import N_DRIVEN, TulipEnv
from tulip_gym.envs.config import TaskConfig, scaled_terms, split_config
from tulip_gym.envs.kernels import BatchedTask, EnvCore, Frame, MjDataFrame, TulipKernel, draw_uniform
from tulip_gym.envs.rewards import Tolerance
from tulip_gym.robot import params as P
from tulip_gym.robot.perturb import coerce_settings

__all__ = ["TulipWalkEnv", "WalkConfig", "WalkSensors", "WalkTask", "WalkTrace", "walk_state", "command_ranges"]


def command_ranges(command: Sequence[float | Sequence[float]]) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi), (3,) each, of a command ``(vx, vy, yaw_rate)`` whose entries are numbers or
    (lo, hi) ranges; refused (ValueError naming the entry) unless lo <= hi inside the
    controller's ``COMMAND_RANGE``."""
    if isinstance(command, str) or not isinstance(command, (Sequence, np.ndarray)) or len(command) != len(COMMAND_NAMES):
        raise ValueError(f"command must be (vx, vy, yaw_rate), each a number or a (lo, hi) range; got {command!r}")
    lo, hi = np.empty(3), np.empty(3)
    for k, (name, entry) in enumerate(zip(COMMAND_NAMES, command)):
        pair = (entry, entry) if np.isscalar(entry) else tuple(entry)
        if len(pair) != 2 or not pair[0] <= pair[1]:
            raise ValueError(f"command {name} must be a number or a range lo <= hi, got {entry!r}")
        lo[k], hi[k] = float(pair[0]), float(pair[1])
    check_command(lo), check_command(hi)
    return lo, hi


@dataclass(frozen=True)
class WalkConfig(TaskConfig):
    """TulipWalk-v0's task settings (defaults here only; see the module doc)."""

    episode_time: float = P.WALK_EPISODE_TIME.value
    reward_scales: dict[str, float] = field(default_factory=lambda: dict(
        velocity=1.0, zmp=0.3, margin=0.3, upright=0.5, alive=0.5, energy=0.002, residual=0.05))
    #: (vx [m/s], vy [m/s], yaw_rate [rad/s]) in the heading frame, each a number or a (lo, hi)
    #: range drawn per episode
    command: tuple[float | tuple[float, float], ...] = (P.WALK_SPEED.value, 0.0, 0.0)
    velocity_margin: float = 0.2  #: [m/s] speed error where ``velocity`` is 0.1
    zmp_margin_scale: float = 0.03  #: [m] ZMP error (and margin shortfall) where the terms are 0.1
    zmp_margin_target: float = 0.01  #: [m] ZMP margin inside the support polygon that pays fully
    upright_margin: float = math.radians(20)  #: [rad] tilt where ``upright`` is 0.1

    def __post_init__(self) -> None:
        super().__post_init__()
        command_ranges(self.command)  # validates
        for name in ("velocity_margin", "zmp_margin_scale", "upright_margin"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")


class WalkSensors:
    """Builds the controller's input (:class:`WalkState`, B rows) from a
    :class:`~tulip_gym.envs.kernels.Frame` of a :class:`~tulip_gym.robot.model.TulipModel`'s
    sensors; addresses are looked up once, the sensors are read with one gather."""

    def __init__(self, robot: Any) -> None:
        self.robot = robot
        sl = robot.sensor_slice
        names = (["torso_quat", "torso_gyro", "torso_vel"] + [f"{s}_ankle_force" for s in P.SIDES]
                 + [f"{s}_ankle_torque" for s in P.SIDES] + [f"{s}_foot_touch" for s in P.SIDES])
        self._idx = np.concatenate([np.arange(sl(n).start, sl(n).stop) for n in names])

    def __call__(self, frame: Frame) -> WalkState:
        sd = frame.sensordata[:, self._idx]  # a copy: the state's arrays are views of it
        r, batch = self.robot, sd.shape[0]
        return WalkState(
            time=frame.time, q=frame.qpos[:, r.qpos_adr], qd=frame.qvel[:, r.dof_adr],
            torso_quat=sd[:, 0:4], gyro=sd[:, 4:7], torso_vel=sd[:, 7:10],
            ankle_force=np.reshape(sd[:, 10:16], (batch, 2, 3)), ankle_torque=np.reshape(sd[:, 16:22], (batch, 2, 3)),
            foot_force=sd[:, 22:24],
        )


def walk_state(robot: Any, data: mujoco.MjData) -> WalkState:
    """The controller's input (a batch of one) from a
    :class:`~tulip_gym.robot.model.TulipModel`'s sensors in ``data``."""
    return WalkSensors(robot)(MjDataFrame(data))


class MeasuredZmp(NamedTuple):
    """The ZMP as the sensors give it, per env (B rows) and foot (``P.SIDES`` order)."""

    foot_x: np.ndarray  #: (B, 2) eq. 8 x in each foot's frame [m] (NaN unloaded)
    foot_y: np.ndarray  #: (B, 2) and y [m]
    foot_fn: np.ndarray  #: (B, 2) normal force from the ankle sensor [N]
    world: np.ndarray  #: (B, 2) the feet's ZMPs in the world, force-weighted over the loaded feet [m]
    total: np.ndarray  #: (B,) their total normal force [N] (0 with none loaded)
    margin: np.ndarray  #: (B,) signed distance of ``world`` inside the support polygon [m] (NaN: none loaded)


class WalkTask(BatchedTask):
    """TulipWalk-v0's task as array functions over a leading batch axis: the single env
    calls them with a batch of one, the vector env (:mod:`tulip_gym.vector`) with N.

    Its state: the gait controller's (one row per env, :class:`WalkController`), the
    controller's last output (observation and info read it), the COM's start x and the
    episode's ZMP margin sum and count. The measured ZMP is computed once per physics state
    (the update, the reward, the info and the observation all read it)."""

    obs_layout = (("gait_phase", 2), ("stance", 1), ("command", 3), ("zmp_ref", 1), ("zmp", 2), ("zmp_margin", 1))
    reset_reads_sensors = True  # the controller's first call and the COM's start read them

    def __init__(self, config: WalkConfig, kernel: TulipKernel, walk_params: WalkParams,
                 batch: int) -> None:
        self.config = config
        self.kernel = kernel
        #: (lo, hi) of each command entry, (3,) each (``config.command``)
        self.command_range = command_ranges(config.command)
        self.walk_params = walk_params
        r = kernel.robot
        #: the gait controller of every env (a batch of ``batch``)
        self.controller = WalkController(walk_params, control_dt=kernel.dt, batch=batch,
                                         command=tuple(self.command_range[0]))
        #: (B, 3) the task's command (vx, vy, yaw_rate) [m/s, m/s, rad/s], heading frame: what
        #: the rewards, the observation and the info judge against; the controller's input is
        #: :meth:`controller_command` of it, set at every step
        self.command = self.controller.command.copy()
        self.sensors = WalkSensors(r)
        sl = r.sensor_slice
        self._force = np.array([np.arange(sl(f"{s}_ankle_force").start, sl(f"{s}_ankle_force").stop) for s in P.SIDES])
        self._torque = np.array([np.arange(sl(f"{s}_ankle_torque").start, sl(f"{s}_ankle_torque").stop)
                                 for s in P.SIDES])
        self._touch = np.array([sl(f"{s}_foot_touch").start for s in P.SIDES])
        self._com_x = sl("robot_com").start
        self._com_vel_xy = np.arange(sl("robot_com_vel").start, sl("robot_com_vel").start + 2)
        self._torso_quat = np.arange(sl("torso_quat").start, sl("torso_quat").stop)
        self._ankle_site = np.array([r.ankle_site[s] for s in P.SIDES])
        self._sole_geom = np.array([r.sole_geom[s] for s in P.SIDES])
        self._sole_half = r.model.geom_size[self._sole_geom].copy()  # (2, 3)
        self.weight = float(r.model.body_subtreemass[r.torso_id]) * P.GRAVITY.value  #: m g [N]
        self.term_names = list(config.reward_scales)
        missing = [n for n in self.term_names if not hasattr(self, f"_term_{n}")]
        if missing:
            raise NotImplementedError(f"WalkTask has no reward term {missing}")
        c = config
        self._velocity = Tolerance((0.0, 0.0), margin=c.velocity_margin)
        self._zmp_error = Tolerance((0.0, 0.0), margin=c.zmp_margin_scale)
        self._margin = Tolerance((c.zmp_margin_target, math.inf), margin=c.zmp_margin_scale)
        # tolerance(tilt, [0, 0]); a tilt is >= 0, so the band's lower side never acts
        self._upright = Tolerance((-math.inf, 0.0), margin=c.upright_margin)
        self._rows = np.arange(batch)
        zeros = np.zeros(batch)
        self.x0 = zeros  #: (B,) the robot's COM x at the episode's start [m]
        self.margin_sum = zeros  #: (B,) the episode's sum of finite ZMP margins [m]
        self.margin_n = np.zeros(batch, dtype=np.int64)  #: (B,) and their count
        #: the controller's last output (before the first reset: standing, nothing measured)
        self.out = WalkOutput(np.zeros((batch, N_DRIVEN)), np.zeros((batch, N_DRIVEN)),
                              np.full(batch, STANCE_DOUBLE), zeros, zeros, np.full(batch, np.nan),
                              np.zeros(batch, dtype=bool), np.full((batch, 2), np.nan))
        self._zmp: MeasuredZmp | None = None  # of the current physics state, once computed

    # ------------------------------------------------------------------ BatchedTask
    def reset(self, frame: Frame, core: EnvCore, mask: np.ndarray,
              rngs: Sequence[np.random.Generator]) -> tuple[np.ndarray, np.ndarray]:
        """Start the controller in the rows of ``mask`` at a command (each entry drawn per env
        from its range in ``config.command``, in order, after the base env's draws); the
        controller's first call (double support) gives the first setpoints."""
        lo, hi = self.command_range
        command = np.broadcast_to(lo, (mask.shape[0], 3)).copy()
        ids = np.flatnonzero(mask)
        for k in np.flatnonzero(hi != lo):
            command[ids, k] = draw_uniform(rngs, ids, lo[k], hi[k])
        ctl = self.controller
        ctl.reset(mask)
        self.set_command(command, mask)
        self.margin_sum = np.where(mask, 0.0, self.margin_sum)
        self.margin_n = np.where(mask, 0, self.margin_n)
        out = ctl(self.sensors(frame), mask)
        # the other rows keep their last output
        self.out = WalkOutput(*(np.where(np.reshape(mask, mask.shape + (1,) * (np.ndim(new) - 1)), new, old)
                                for new, old in zip(_fields(out), _fields(self.out))))
        self._zmp = None  # the rows' physics state is about to change
        return self.out.q_set, self.out.qd_set

    def started(self, frame: Frame, mask: np.ndarray) -> None:
        """The COM's start x, from the complete reset state (after the model's randomization:
        the COM depends on the masses drawn)."""
        self.x0 = np.where(mask, frame.sensordata[:, self._com_x], self.x0)

    def set_command(self, command: np.ndarray | tuple[float, float, float], mask: np.ndarray | None = None) -> None:
        """Change the task's command of the rows of ``mask`` (all if None): (3,) for all of
        them or (B, 3) per row, validated (``check_command``); those rows of the controller get
        :meth:`controller_command` of it."""
        self.command = with_command(self.command, command, mask)
        self.controller.set_command(self.controller_command(), mask)

    def controller_command(self) -> np.ndarray:
        """(B, 3) the command the gait controller walks at: the task's (a subclass may add
        the policy's offset to it, and then hands the controller the sum when it changes)."""
        return self.command

    def reference(self, frame: Frame, core: EnvCore) -> tuple[np.ndarray, np.ndarray]:
        """The gait controller's setpoints from the sensors of every env."""
        self._zmp = None  # the physics state changes after this call
        self.out = self.controller(self.sensors(frame))
        return self.out.q_set, self.out.qd_set

    def update(self, frame: Frame, core: EnvCore, live: np.ndarray) -> None:
        """The episode's ZMP margin sum and count (steps with a loaded foot)."""
        margin = self.measured_zmp(frame).margin
        counted = live & np.isfinite(margin)
        self.margin_sum = np.where(counted, self.margin_sum + margin, self.margin_sum)
        self.margin_n = self.margin_n + counted

    def evaluate(self, frame: Frame, core: EnvCore) -> tuple[dict[str, np.ndarray], np.ndarray, dict[str, np.ndarray]]:
        """The step's scaled reward terms, termination (a fall) and info (see the module doc)."""
        k = self.kernel
        tilt = k.tilt(frame)
        fallen = k.fallen(frame, core, tilt)
        zmp = self.measured_zmp(frame)
        scales = self.config.reward_scales
        terms = scaled_terms(self, self.term_names, scales, len(fallen), frame, core, fallen, tilt, zmp)
        info = {f"reward_{n}": v for n, v in terms.items()}
        info.update(k.step_info(frame, core, fallen, tilt))
        out = self.out
        info.update(command=self.command.copy(), stance=out.stance, phase=out.phase, zmp_ref=out.zmp_ref,
                    zmp_meas=self._zmp_x(frame), zmp_margin=zmp.margin, pushes=core.push.count,
                    ik_clamped=out.ik_clamped)
        return terms, fallen, info

    def task_obs(self, frame: Frame, core: EnvCore) -> np.ndarray:
        """(B, 10): gait phase (sin, cos), stance code, command (3), ZMP reference, the stance
        foot's measured ZMP (x, y; the left foot's in double support; zeros when it carries
        less than ``touch_force``) and the margin (0 when undefined)."""
        out, zmp = self.out, self.measured_zmp(frame)
        angle = 2 * np.pi * out.phase
        zx, zy, ok = self.stance_zmp(frame)
        margin = zmp.margin
        cmd = self.command
        return np.stack([np.sin(angle), np.cos(angle), 1.0 * out.stance, cmd[:, 0], cmd[:, 1], cmd[:, 2],
                         out.zmp_ref, np.where(ok, zx, 0.0), np.where(ok, zy, 0.0),
                         np.where(np.isfinite(margin), margin, 0.0)], axis=-1)

    def stance_zmp(self, frame: Frame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The stance foot's measured ZMP (x, y) in its frame (eq. 8; the left foot's in double
        support) now, and where it is defined (the foot carries ``touch_force`` or more), (B,)
        each."""
        zmp = self.measured_zmp(frame)
        side = np.where(self.out.stance == STANCE_RIGHT, 1, 0)
        zx, zy = zmp.foot_x[self._rows, side], zmp.foot_y[self._rows, side]
        ok = (zmp.foot_fn[self._rows, side] >= self.walk_params.touch_force) & np.isfinite(zx) & np.isfinite(zy)
        return zx, zy, ok

    def episode_metrics(self, frame: Frame, core: EnvCore) -> dict[str, np.ndarray]:
        """The task's episode metrics, (B,) each (see the module doc)."""
        dist = frame.sensordata[:, self._com_x] - self.x0
        time = frame.time
        moved, counted, started = dist > 0, self.margin_n > 0, time > 0
        return {
            "distance": dist,
            "mean_speed": np.where(started, dist / np.where(started, time, 1.0), 0.0),
            "fall": np.where(self.kernel.fallen(frame, core), 1.0, 0.0),
            "cost_of_transport": np.where(moved, core.energy / (self.weight * np.where(moved, dist, 1.0)), np.inf),
            "zmp_margin": np.where(counted, self.margin_sum / np.where(counted, self.margin_n, 1), np.nan),
            "footsteps": 1.0 * self.controller.steps,
        }

    # ------------------------------------------------------------------ the measured ZMP
    def _zmp_x(self, frame: Frame) -> np.ndarray:
        """(B,) the stance foot's measured sagittal ZMP after the step (NaN where undefined)."""
        zx, _, ok = self.stance_zmp(frame)
        return np.where(ok, zx, np.nan)

    def measured_zmp(self, frame: Frame) -> MeasuredZmp:
        """The ZMP from the ankle sensors (eq. 8 per foot), in the world force-weighted over
        the loaded feet (touch sensor at ``touch_force`` or more and a positive normal
        force), and its margin in the loaded soles' support polygon; computed once per
        physics state."""
        if self._zmp is None:
            self._zmp = self._measure(frame)
        return self._zmp

    def _measure(self, frame: Frame) -> MeasuredZmp:
        sd = frame.sensordata
        force, torque = sd[:, self._force], sd[:, self._torque]  # (B, 2, 3)
        zx, zy = Z.ankle_zmp_xy(force, torque)
        fn = Z.normal_force(force)
        loaded = (sd[:, self._touch] >= self.walk_params.touch_force) & (fn > 0)
        # each foot's ZMP point (zx, zy) on the sole plane, h below the ankle, in the world
        wx, wy = Z.foot_point_world(frame.site_xpos[:, self._ankle_site], frame.site_xmat[:, self._ankle_site],
                                    zx, zy, P.ANKLE_HEIGHT.value)
        f = np.where(loaded, fn, 0.0)
        total = f[:, 0] + f[:, 1]
        any_loaded = loaded[:, 0] | loaded[:, 1]
        fx, fy = np.where(loaded, f * wx, 0.0), np.where(loaded, f * wy, 0.0)
        den = np.where(any_loaded, total, 1.0)
        world = np.stack([np.where(any_loaded, (fx[:, 0] + fx[:, 1]) / den, np.nan),
                          np.where(any_loaded, (fy[:, 0] + fy[:, 1]) / den, np.nan)], axis=-1)
        corners = Z.sole_corners_xy(frame.geom_xpos[:, self._sole_geom], frame.geom_xmat[:, self._sole_geom],
                                    self._sole_half)
        return MeasuredZmp(zx, zy, fn, world, total, Z.support_margin_xy(world, corners, loaded))

    def torso_yaw(self, frame: Frame) -> np.ndarray:
        """(B,): the torso's heading [rad], the yaw of its orientation sensor's quaternion
        (w, x, y, z): atan2(2 (w z + x y), 1 - 2 (y^2 + z^2))."""
        q = frame.sensordata[:, self._torso_quat]
        w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
        return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))

    def velocity_error(self, frame: Frame, velocity: np.ndarray | None = None) -> np.ndarray:
        """(B, 2): the COM's horizontal velocity (or ``velocity``, (B, 2) world xy [m/s]) in
        the torso's heading frame minus the command's (vx, vy) [m/s]."""
        yaw = self.torso_yaw(frame)
        c, s = np.cos(yaw), np.sin(yaw)
        v = frame.sensordata[:, self._com_vel_xy] if velocity is None else velocity
        cmd = self.command
        return np.stack([c * v[:, 0] + s * v[:, 1] - cmd[:, 0], -s * v[:, 0] + c * v[:, 1] - cmd[:, 1]], axis=-1)

    # ------------------------------------------------------------------ reward terms (unscaled)
    # each (frame, core, fallen, tilt, zmp) -> (B,); fallen, tilt and zmp are the step's, computed once
    def _term_velocity(self, frame: Frame, core: EnvCore, fallen: np.ndarray, tilt: np.ndarray,
                       zmp: MeasuredZmp) -> np.ndarray:
        return self._velocity(np.hypot(*self.velocity_error(frame).T))

    def _term_zmp(self, frame: Frame, core: EnvCore, fallen: np.ndarray, tilt: np.ndarray,
                  zmp: MeasuredZmp) -> np.ndarray:
        out = self.out
        zx = self._zmp_x(frame)
        return np.where(np.isfinite(zx), self._zmp_error(zx - out.zmp_ref), 0.0)

    def _term_margin(self, frame: Frame, core: EnvCore, fallen: np.ndarray, tilt: np.ndarray,
                     zmp: MeasuredZmp) -> np.ndarray:
        return np.where(np.isfinite(zmp.margin), self._margin(zmp.margin), 0.0)

    def _term_upright(self, frame: Frame, core: EnvCore, fallen: np.ndarray, tilt: np.ndarray,
                      zmp: MeasuredZmp) -> np.ndarray:
        return self._upright(tilt)

    def _term_alive(self, frame: Frame, core: EnvCore, fallen: np.ndarray, tilt: np.ndarray,
                    zmp: MeasuredZmp) -> np.ndarray:
        return np.where(fallen, 0.0, 1.0)

    def _term_energy(self, frame: Frame, core: EnvCore, fallen: np.ndarray, tilt: np.ndarray,
                     zmp: MeasuredZmp) -> np.ndarray:
        return -core.power

    def _term_residual(self, frame: Frame, core: EnvCore, fallen: np.ndarray, tilt: np.ndarray,
                       zmp: MeasuredZmp) -> np.ndarray:
        a = core.last_action
        return -np.vecdot(a, a) / N_DRIVEN


def _fields(out: WalkOutput) -> tuple[np.ndarray, ...]:
    return tuple(getattr(out, f.name) for f in dataclasses.fields(out))


class TulipWalkEnv(TulipEnv):
    """Walk at ``command`` = (vx, vy, yaw_rate) (each a number, or a (lo, hi) range drawn per
    episode); :meth:`set_command` changes it during an episode.

    The task's math is :class:`WalkTask` (``self.task``), over this env as a batch of one;
    ``self.controller`` is its gait controller (one row)."""

    #: the task config's class (a subclass's task may extend WalkConfig)
    CONFIG: type[WalkConfig] = WalkConfig

    def __init__(self, *, config: WalkConfig | None = None,
                 walk_params: WalkParams | Mapping[str, float] | None = None, **kwargs: Any) -> None:
        """``config``: a :class:`WalkConfig` (``CONFIG``); keywords ``w_<term>`` and config field
        names (``command``, ``velocity_margin``, ...) override it, the rest go to
        :class:`~tulip_gym.envs.base.TulipEnv`. ``walk_params``: the gait controller's numbers, a
        :class:`WalkParams` or a mapping of field names to values over the parameter table's (so a
        YAML config or a policy's json can set them)."""
        self.config, kwargs = split_config(self.CONFIG(), config, kwargs)
        self.walk_params = coerce_settings(WalkParams, walk_params, "walk_params")
        self._stand_q = standing_pose(self.walk_params)
        super().__init__(**kwargs)

    # ------------------------------------------------------------------ hooks
    def _default_gains(self) -> PidGains:
        return self.walk_params.gains()

    def _initial_qpos(self) -> np.ndarray:
        q = np.zeros(len(P.JOINT_NAMES))
        q[:N_DRIVEN] = self._stand_q
        return q

    def make_task(self, batch: int = 1) -> WalkTask:
        return WalkTask(self.config, self.kernel, self.walk_params, batch)

    @property
    def controller(self) -> WalkController:
        """The gait controller (the task's, one row)."""
        return self.task.controller

    @property
    def command(self) -> np.ndarray:
        """This episode's command (vx, vy, yaw_rate) now, (3,) [m/s, m/s, rad/s]."""
        return self.task.command[0].copy()

    def set_command(self, vx: float, vy: float = 0.0, yaw_rate: float = 0.0) -> None:
        """Change the command from the next step on, until the next reset (validated:
        ``COMMAND_RANGE`` of :mod:`tulip_gym.control.walk`)."""
        self.task.set_command((vx, vy, yaw_rate))

    def zmp_world(self) -> tuple[np.ndarray, float, float]:
        """Measured ZMP in the world (x, y), total normal force, and its signed margin inside
        the support polygon of the loaded feet (:meth:`WalkTask.measured_zmp`, this env's
        row)."""
        z = self.task.measured_zmp(self._frame)
        return z.world[0].copy(), float(z.total[0]), float(z.margin[0])


@dataclass
class WalkTrace:
    """Samples of a walk episode, one row per control step (taken after the step).

    A step hook: pass it as ``on_step`` to :func:`tulip_gym.policy.run_episode`; the
    baseline's figures (ZMP tracking, footprints, joints) read its arrays."""

    t: list[float] = field(default_factory=list)
    zmp_ref: list[float] = field(default_factory=list)  #: 0 in double support at the start
    zmp_meas: list[float] = field(default_factory=list)
    stance: list[str | None] = field(default_factory=list)  #: "left", "right", "double" (None: no info)
    com: list[np.ndarray] = field(default_factory=list)  #: COM (x, y) [m]
    q: list[np.ndarray] = field(default_factory=list)  #: 12 driven joint angles [rad]
    q_set: list[np.ndarray] = field(default_factory=list)  #: their setpoints [rad]
    foot_xy: list[dict[str, np.ndarray]] = field(default_factory=list)  #: foot body (x, y) [m]
    foot_force: list[dict[str, float]] = field(default_factory=list)  #: touch sensors [N]

    def __call__(self, env: Any, action: Any = None, reward: float = 0.0,
                 info: dict[str, Any] | None = None) -> None:
        base: TulipWalkEnv = env.unwrapped
        r, d = base.robot, base.data
        info = info or {}
        self.t.append(base.time)
        self.zmp_ref.append(math.nan if info.get("zmp_ref") is None else float(info["zmp_ref"]))
        self.zmp_meas.append(math.nan if info.get("zmp_meas") is None else float(info["zmp_meas"]))
        self.stance.append(None if info.get("stance") is None else STANCE_NAMES[int(info["stance"])])
        self.com.append(r.com(d)[:2])
        self.q.append(r.qpos(d)[:N_DRIVEN])
        self.q_set.append(base.setpoints)
        self.foot_xy.append({s: d.xpos[r.foot_body[s]][:2].copy() for s in P.SIDES})
        self.foot_force.append({s: float(r.sensor(d, f"{s}_foot_touch")[0]) for s in P.SIDES})
