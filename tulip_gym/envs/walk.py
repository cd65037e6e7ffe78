"""TulipWalk-v0: walk at a commanded speed on top of the ZMP gait controller.

The baseline is :class:`~tulip_gym.control.walk.WalkController` (ch. 4 gait, footstep plan,
ZMP tracking); the action is a residual on its setpoints (``q_set = q_ref + action_scale a``,
zero action = the controller exactly) or, with ``residual=False``, absolute setpoints from
scratch. The controller reads only what the robot senses (joint angles, IMU, ankle
force/torque sensors, foot contact), built here from the MuJoCo sensors.

Observation = the base observation + ``gait_phase`` (sin, cos), ``stance`` (+1 left, -1
right, 0 double), ``command`` (speed [m/s]), ``zmp_ref`` (x, stance foot frame), ``zmp``
(measured x, y of the stance foot, eq. 8; zeros when unloaded) and ``zmp_margin`` [m].

Reward: ``scale x term`` per term (scales and margins in :class:`WalkConfig`), each reported
as ``info["reward_<name>"]``:

* ``velocity``  tolerance(v_x - command, margin ``velocity_margin``)
* ``zmp``       tolerance(zmp_x - zmp_ref, margin ``zmp_margin_scale``)
* ``margin``    tolerance(signed distance of the ZMP inside the support polygon,
  [``zmp_margin_target``, inf), margin ``zmp_margin_scale``)
* ``upright``   tolerance(torso tilt, margin ``upright_margin`` = 20 deg)
* ``alive``     1 while not fallen
* ``energy``    - mean sum |tau qd| over the step [W]
* ``residual``  - mean squared action

A fall terminates. ``info["ik_clamped"]`` is True on a step where the controller had to pull
an ankle target into the leg's workspace (the torso knocked far over: the fall test usually
follows). Episode metrics (``info`` at the end and :meth:`episode_metrics`):
distance, mean_speed, fall, cost_of_transport = energy / (m g distance), zmp_margin (mean
over loaded control steps), footsteps (steps taken).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from tulip_gym.control import zmp as Z
from tulip_gym.control.pid import PidGains
from tulip_gym.control.walk import WalkController, WalkParams, WalkState
from tulip_gym.envs.base import N_DRIVEN, TulipEnv
from tulip_gym.envs.config import TaskConfig, split_config
from tulip_gym.envs.rewards import tolerance
from tulip_gym.robot import params as P

__all__ = ["TulipWalkEnv", "WalkConfig", "WalkSensors", "WalkTrace", "walk_state"]


@dataclass(frozen=True)
class WalkConfig(TaskConfig):
    """TulipWalk-v0's task settings (defaults here only; see the module doc)."""

    episode_time: float = P.WALK_EPISODE_TIME.value
    reward_scales: dict[str, float] = field(default_factory=lambda: dict(
        velocity=1.0, zmp=0.3, margin=0.3, upright=0.5, alive=0.5, energy=0.002, residual=0.05))
    #: [m/s] a number, or a (lo, hi) range drawn per episode
    command_speed: float | tuple[float, float] = P.WALK_SPEED.value
    velocity_margin: float = 0.2  #: [m/s] speed error where ``velocity`` is 0.1
    zmp_margin_scale: float = 0.03  #: [m] ZMP error (and margin shortfall) where the terms are 0.1
    zmp_margin_target: float = 0.01  #: [m] ZMP margin inside the support polygon that pays fully
    upright_margin: float = math.radians(20)  #: [rad] tilt where ``upright`` is 0.1

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("velocity_margin", "zmp_margin_scale", "upright_margin"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")


class WalkSensors:
    """Builds the controller's input (:class:`WalkState`) from a
    :class:`~tulip_gym.robot.model.TulipModel`'s sensors; addresses are looked up once."""

    def __init__(self, robot: Any) -> None:
        self.robot = robot
        sl = robot.sensor_slice
        self._quat, self._gyro, self._vel = sl("torso_quat"), sl("torso_gyro"), sl("torso_vel")
        self._feet = [(s, sl(f"{s}_ankle_force"), sl(f"{s}_ankle_torque"), sl(f"{s}_foot_touch").start)
                      for s in P.SIDES]

    def __call__(self, data: mujoco.MjData) -> WalkState:
        sd = data.sensordata.copy()  # the state's arrays are views of this copy
        r = self.robot
        return WalkState(
            time=float(data.time), q=data.qpos[r.qpos_adr], qd=data.qvel[r.dof_adr],
            torso_quat=sd[self._quat], gyro=sd[self._gyro], torso_vel=sd[self._vel],
            ankle_force={s: sd[f] for s, f, _, _ in self._feet},
            ankle_torque={s: sd[t] for s, _, t, _ in self._feet},
            foot_force={s: float(sd[k]) for s, _, _, k in self._feet},
        )


def walk_state(robot: Any, data: mujoco.MjData) -> WalkState:
    """The controller's input from a :class:`~tulip_gym.robot.model.TulipModel`'s sensors."""
    return WalkSensors(robot)(data)


class TulipWalkEnv(TulipEnv):
    """Walk forward at ``command_speed`` (a number, or a (lo, hi) range drawn per episode)."""

    def __init__(self, *, config: WalkConfig | None = None, walk_params: WalkParams | None = None,
                 **kwargs: Any) -> None:
        """``config``: a :class:`WalkConfig`; keywords ``w_<term>`` and config field names
        (``command_speed``, ``velocity_margin``, ...) override it, the rest go to
        :class:`~tulip_gym.envs.base.TulipEnv`. ``walk_params``: the gait controller's."""
        self.config, kwargs = split_config(WalkConfig(), config, kwargs)
        command_speed = self.config.command_speed
        lo, hi = (command_speed, command_speed) if np.isscalar(command_speed) else command_speed
        lo, hi = float(lo), float(hi)
        if not 0 <= lo <= hi:
            raise ValueError(f"command_speed must be >= 0 or a range lo <= hi, got {command_speed}")
        WalkParams(speed=hi)  # validates the range's top
        self.speed_range = (lo, hi)
        self.walk_params = walk_params or WalkParams.from_table(speed=lo)
        self.controller: WalkController  # built in _on_model_loaded, with the env's control_dt
        self._out = None
        self._zmp_cache: tuple[np.ndarray, float, float] | None = None
        self._margin = np.nan
        self._x0 = 0.0
        self._margin_sum = 0.0
        self._margin_n = 0
        self._foot_zmp: dict[str, tuple[float, float, float]] = {}
        super().__init__(**kwargs)

    # ------------------------------------------------------------------ hooks
    def _default_gains(self) -> PidGains:
        return self.walk_params.gains()

    def _initial_qpos(self) -> np.ndarray:
        q = np.zeros(len(P.JOINT_NAMES))
        q[:N_DRIVEN] = self.controller.standing_pose()
        return q

    @property
    def command_speed(self) -> float:
        return self.controller.p.speed

    def _on_reset(self) -> None:
        lo, hi = self.speed_range
        speed = lo if hi == lo else float(self.np_random.uniform(lo, hi))
        self.controller.reset()
        self.controller.set_speed(speed)
        mujoco.mj_forward(self.model, self.data)
        self._x0 = float(self.robot.com(self.data)[0])
        self._margin_sum, self._margin_n = 0.0, 0

    def _on_model_loaded(self) -> None:
        self.controller = WalkController(self.walk_params, control_dt=self.dt)
        r = self.robot
        self._sensors = WalkSensors(r)
        #: per foot: side, sensordata addresses of ankle force, ankle torque and touch, the
        #: ankle site and the sole geom with its half size
        self._zmp_sources = [
            (side, r.sensor_slice(f"{side}_ankle_force").start,
             r.sensor_slice(f"{side}_ankle_torque").start, r.sensor_slice(f"{side}_foot_touch").start,
             int(r.ankle_site[side]), int(r.sole_geom[side]),
             self.model.geom_size[r.sole_geom[side]].tolist())
            for side in P.SIDES]

    def _reference(self) -> tuple[np.ndarray, np.ndarray]:
        self._zmp_cache = None  # the physics state changes after this call
        self._out = self.controller(self._sensors(self.data))
        return self._out.q_set.copy(), self._out.qd_set.copy()

    # ------------------------------------------------------------------ ZMP bookkeeping
    def zmp_world(self) -> tuple[np.ndarray, float, float]:
        """Measured ZMP in the world (x, y), total normal force, and its signed margin inside
        the support polygon of the loaded feet (eq. 8 per foot, force-weighted).

        Computed once per physics state (the observation and the reward both ask)."""
        if self._zmp_cache is None:
            self._zmp_cache = self._compute_zmp_world()
        zmp, fn, margin = self._zmp_cache
        return zmp.copy(), fn, margin

    def _compute_zmp_world(self) -> tuple[np.ndarray, float, float]:
        d = self.data
        sd = d.sensordata
        pts, fns, soles = [], [], []
        foot_zmp = {}
        h = P.ANKLE_HEIGHT.value
        for side, fa, ta, touch, site, geom, sole_half in self._zmp_sources:
            force = sd[fa : fa + 3].tolist()
            zx, zy = Z.ankle_zmp_xy(force, sd[ta : ta + 3].tolist())
            fn = Z.normal_force(force)
            foot_zmp[side] = (zx, zy, fn)
            if sd[touch] < self.walk_params.touch_force or fn <= 0:
                continue
            # the ZMP point (zx, zy) on the sole plane, h below the ankle, in the world
            pts.append(Z.foot_point_world(d.site_xpos[site].tolist(), d.site_xmat[site].tolist(), zx, zy, h))
            fns.append(fn)
            soles.append(Z.sole_corners_xy(d.geom_xpos[geom].tolist(), d.geom_xmat[geom].tolist(),
                                           sole_half))
        self._foot_zmp = foot_zmp
        if not fns:
            return np.full(2, np.nan), 0.0, np.nan
        total = sum(fns)
        zmp_x = sum(f * p[0] for f, p in zip(fns, pts)) / total
        zmp_y = sum(f * p[1] for f, p in zip(fns, pts)) / total
        margin = Z.polygon_margin_xy(zmp_x, zmp_y, Z.support_polygon_xy(soles))
        return np.array([zmp_x, zmp_y]), float(total), margin

    #: the task's observation parts and their sizes, in the order _task_obs_vector builds them
    _TASK_OBS = (("gait_phase", 2), ("stance", 1), ("command", 1), ("zmp_ref", 1), ("zmp", 2),
                 ("zmp_margin", 1))

    def _task_obs(self) -> dict[str, np.ndarray]:
        names = [n for n, _ in self._TASK_OBS]
        cuts = np.cumsum([k for _, k in self._TASK_OBS])[:-1]
        return dict(zip(names, np.split(self._task_obs_vector(), cuts)))

    def _task_obs_vector(self) -> np.ndarray:
        out = self._out
        phase = 0.0 if out is None else out.phase
        stance = 0.0 if out is None or out.stance == "double" else (1.0 if out.stance == "left" else -1.0)
        zref = 0.0 if out is None else out.zmp_ref
        side = "left" if out is None or out.stance in ("double", "left") else "right"
        _, _, margin = self.zmp_world()
        zx, zy, fn = self._foot_zmp[side]
        if fn < self.walk_params.touch_force or not (math.isfinite(zx) and math.isfinite(zy)):
            zx, zy = 0.0, 0.0
        angle = 2 * math.pi * phase
        return np.array([math.sin(angle), math.cos(angle), stance, self.controller.p.speed, zref,
                         zx, zy, 0.0 if not math.isfinite(margin) else margin])

    def _update_task_state(self) -> None:
        """The ZMP margin of this step, and its running mean for the episode metrics."""
        _, _, self._margin = self.zmp_world()
        if np.isfinite(self._margin):
            self._margin_sum += self._margin
            self._margin_n += 1

    # ------------------------------------------------------------------ reward terms
    def _reward_velocity(self) -> float:
        v = float(self.robot.com_vel(self.data)[0])
        return tolerance(v - self.controller.p.speed, (0.0, 0.0), margin=self.config.velocity_margin)

    def _reward_zmp(self) -> float:
        out = self._out
        if out is None or not np.isfinite(out.zmp_meas):
            return 0.0
        return tolerance(out.zmp_meas - out.zmp_ref, (0.0, 0.0), margin=self.config.zmp_margin_scale)

    def _reward_margin(self) -> float:
        if not np.isfinite(self._margin):
            return 0.0
        c = self.config
        return tolerance(self._margin, (c.zmp_margin_target, np.inf), margin=c.zmp_margin_scale)

    def _reward_upright(self) -> float:
        return tolerance(self.tilt(), (0.0, 0.0), margin=self.config.upright_margin)

    def _reward_alive(self) -> float:
        return float(not self.fallen())

    def _reward_energy(self) -> float:
        return -self.power()

    def _reward_residual(self) -> float:
        a = self._last_action
        return -float(a @ a) / N_DRIVEN

    def _step_info(self) -> dict[str, Any]:
        info = super()._step_info()
        out = self._out
        info.update(command=self.controller.p.speed, stance=None if out is None else out.stance,
                    phase=None if out is None else out.phase,
                    zmp_ref=None if out is None else out.zmp_ref,
                    zmp_meas=None if out is None else out.zmp_meas,
                    zmp_margin=self._margin, pushes=self._pushes,
                    ik_clamped=self.controller.ik_clamps > 0)
        return info

    def _episode_metrics(self) -> dict[str, float]:
        dist = float(self.robot.com(self.data)[0]) - self._x0
        energy = self._episode["energy"]
        weight = float(self.model.body_subtreemass[self.robot.torso_id]) * P.GRAVITY.value
        return {
            "distance": dist,
            "mean_speed": dist / self.time if self.time > 0 else 0.0,
            "fall": float(self.fallen()),
            "cost_of_transport": energy / (weight * dist) if dist > 0 else float("inf"),
            "zmp_margin": self._margin_sum / self._margin_n if self._margin_n else float("nan"),
            "footsteps": float(self.controller.steps),
        }


@dataclass
class WalkTrace:
    """Samples of a walk episode, one row per control step (taken after the step).

    A step hook: pass it as ``on_step`` to :func:`tulip_gym.policy.run_episode`; the
    baseline's figures (ZMP tracking, footprints, joints) read its arrays."""

    t: list[float] = field(default_factory=list)
    zmp_ref: list[float] = field(default_factory=list)  #: NaN in double support at the start
    zmp_meas: list[float] = field(default_factory=list)
    stance: list[str | None] = field(default_factory=list)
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
        self.stance.append(info.get("stance"))
        self.com.append(r.com(d)[:2])
        self.q.append(r.qpos(d)[:N_DRIVEN])
        self.q_set.append(base.setpoints)
        self.foot_xy.append({s: d.xpos[r.foot_body[s]][:2].copy() for s in P.SIDES})
        self.foot_force.append({s: float(r.sensor(d, f"{s}_foot_touch")[0]) for s in P.SIDES})
