"""The gait controller: a ZMP-tracking, foot-placing walking controller for Tulip.

It reads a small robot state (:class:`WalkState`: time, joint angles, IMU, ankle wrenches,
foot contact) and returns servo setpoints (:class:`WalkOutput`). It never touches a
simulator: environments and scripts build the state from their sensors.

Structure (per control step, ``control_dt``):

1. **Estimate** the torso attitude (roll, pitch, yaw from the IMU quaternion), its velocity
   in the *heading frame* H (torso yaw only, z up; velocimeter, low-pass filtered) and the
   measured ZMP of the stance foot (eq. 8 from the ankle wrench, :mod:`.zmp`).
2. **Gait phase**: a step lasts ``step_time``; the swing foot becomes the stance foot at
   touchdown (foot force above ``touch_force`` after ``min_swing`` of the step) or at the
   latest at ``max_swing`` of the step.
3. **Footstep plan** (where the swing foot lands, in H relative to the pelvis):

   * sagittal, Raibert's rule (Raibert 1986, "Legged robots that balance"):
     ``x = v_cmd T / 2 + k_x (v_x - v_cmd)``, so the designed step length ``v_cmd T``
     results at the commanded speed and a speed error moves the foot to catch it;
   * lateral, the thesis' rule "swing foot at com_y + dy" (ch. 4 §IV-A) plus the
     capture point of a linear inverted pendulum (Pratt et al. 2006, "Capture point"):
     ``y = s dy + v_y / omega``, ``omega = sqrt(g / z_com)``.

4. **Swing foot trajectory**: cosine blend from lift-off to the target, a sine lift of
   ``clearance`` (positions in H, so they are level whatever the torso's attitude).
5. **Stance leg**: the stance ankle moves backwards relative to the pelvis at the command
   speed (kinematic propulsion), at the walking height. Its IK is solved for the torso at
   the *desired* attitude (upright, leaning ``pitch_ref`` forward) minus
   ``attitude_gain x`` the measured attitude error, so with the foot on the ground the
   stance servos drive the torso back upright (the stance hip acts on the torso, as in
   SIMBICON's torso control, Yin et al. 2007); the swing leg's IK uses the measured
   attitude, so its targets are level in the world.
6. **Ankle pitch**: the stance ankle is set to keep the foot flat plus a ZMP-tracking
   correction: the ZMP error ``zmp_ref - zmp_meas`` (ref from eq. 14, scaled to the step and
   bounded by the foot, :mod:`.gait`) is integrated into an ankle pitch offset.
7. **Hip roll over the passive ankle**: the lateral foot target of the stance leg is moved
   towards the pelvis during stance by ``sway`` (the hip roll servo steers the body over the
   passive spring ankle).
8. **Leg IK** (:mod:`.ik`) turns the foot targets into joint setpoints.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from tulip_gym.control.ik import LegAngles, LegGeometry, clamp_to_workspace, leg_fk, leg_ik, side_sign
from tulip_gym.control.pid import PidGains
from tulip_gym.control import zmp as Z
from tulip_gym.control import gait as GD
from tulip_gym.robot import params as P

__all__ = ["WalkState", "WalkOutput", "WalkParams", "WalkController"]

_LEG = ("hip_z", "hip_x", "hip_y", "knee", "ankle_y")


def _other(side: str) -> str:
    return "right" if side == "left" else "left"


@dataclass(frozen=True)
class WalkState:
    """What the controller reads. Angles in thesis order (14), IMU in the torso frame."""

    time: float
    q: np.ndarray
    qd: np.ndarray
    torso_quat: np.ndarray
    gyro: np.ndarray
    torso_vel: np.ndarray
    ankle_force: dict[str, np.ndarray]
    ankle_torque: dict[str, np.ndarray]
    foot_force: dict[str, float]

    def __post_init__(self) -> None:
        arrays = []
        for name, size in _STATE_VECTORS:
            arr = getattr(self, name)
            if type(arr) is not np.ndarray or arr.dtype != np.float64:
                arr = np.asarray(arr, dtype=float)
                object.__setattr__(self, name, arr)
            if arr.shape != (size,):
                raise ValueError(f"WalkState.{name} must be a finite vector of {size}, got {arr}")
            arrays.append(arr)
        if not np.isfinite(np.concatenate(arrays)).all():
            bad = [n for (n, _), a in zip(_STATE_VECTORS, arrays) if not np.all(np.isfinite(a))]
            raise ValueError(f"WalkState.{bad[0]} must be a finite vector, got {getattr(self, bad[0])}")
        for name in ("ankle_force", "ankle_torque", "foot_force"):
            if getattr(self, name).keys() != _SIDE_SET:
                raise ValueError(f"WalkState.{name} must be keyed by {P.SIDES}")


_STATE_VECTORS = (("q", len(P.JOINT_NAMES)), ("qd", len(P.JOINT_NAMES)), ("torso_quat", 4),
                  ("gyro", 3), ("torso_vel", 3))
_SIDE_SET = frozenset(P.SIDES)


@dataclass
class WalkOutput:
    """Setpoints of the 12 driven joints (thesis order) and what the controller thinks."""

    q_set: np.ndarray
    qd_set: np.ndarray
    stance: str
    phase: float
    zmp_ref: float
    zmp_meas: float


@dataclass(frozen=True)
class WalkParams:
    """Tunable numbers of the controller; defaults come from ``params.py`` (walking section)."""

    speed: float = P.WALK_SPEED.value
    step_time: float = P.WALK_STEP_TIME.value
    height: float = P.WALK_HEIGHT.value
    clearance: float = P.WALK_CLEARANCE.value
    dy: float = P.WALK_DY.value
    k_x: float = P.WALK_K_X.value
    k_y: float = P.WALK_K_Y.value
    level_roll: float = P.WALK_ATTITUDE_GAIN.value[0]
    level_pitch: float = P.WALK_ATTITUDE_GAIN.value[1]
    sway: float = P.WALK_SWAY.value
    pitch_ref: float = P.WALK_PITCH_REF.value
    k_zmp: float = P.WALK_K_ZMP.value
    start_time: float = P.WALK_START_TIME.value
    min_swing: float = P.WALK_SWING_WINDOW.value[0]
    max_swing: float = P.WALK_SWING_WINDOW.value[1]
    touch_force: float = P.WALK_TOUCH_FORCE.value
    vel_filter: float = P.WALK_VEL_FILTER.value
    swing_blend: float = P.WALK_SWING_BLEND.value
    kp: float = P.WALK_GAINS.value[0]
    kv: float = P.WALK_GAINS.value[1]
    start_width: float = P.WALK_START_WIDTH.value

    @classmethod
    def from_table(cls, **overrides: float) -> "WalkParams":
        """The parameter table's values (``params.py``, walking section) with overrides."""
        return cls(**overrides)

    def gains(self) -> PidGains:
        """Servo gains while walking: (kp, kv) on the legs, ``stand_gains`` on the shoulders."""
        stand = PidGains.stand()
        legs = np.array([not n.endswith("shoulder") for n in P.DRIVEN_JOINTS])
        return PidGains(kp=np.where(legs, self.kp, stand.kp), ki=np.where(legs, 0.0, stand.ki),
                        kv=np.where(legs, self.kv, stand.kv))

    def __post_init__(self) -> None:
        if not 0 <= self.speed < 1.5:
            raise ValueError(f"speed command must be in [0, 1.5) m/s, got {self.speed}")
        if not 0.1 <= self.step_time <= 1.0:
            raise ValueError(f"step_time must be in [0.1, 1] s, got {self.step_time}")
        if not 0.2 < self.height < LegGeometry().reach:
            raise ValueError(f"walking height {self.height} m must be below the leg reach")
        if not 0 < self.min_swing < 1 <= self.max_swing:
            raise ValueError("need 0 < min_swing < 1 <= max_swing")
        if not 0 < self.vel_filter <= 1 or not 0 < self.swing_blend <= 1:
            raise ValueError("vel_filter and swing_blend must be in (0, 1]")


# Rotations as 9 floats, row-major: the controller runs every control step on 3-vectors,
# where plain float math is several times faster than numpy's small-array calls.
Rows = tuple[float, float, float, float, float, float, float, float, float]


def _quat_rows(q: np.ndarray) -> Rows:
    """Rotation matrix (row-major) of the quaternion (w, x, y, z), normalised first."""
    w, x, y, z = q.tolist()
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y))


def _rot_rp(roll: float, pitch: float) -> Rows:
    """R = Ry(pitch) Rx(roll): torso frame -> heading frame (yaw removed)."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    return (cp, sp * sr, sp * cr, 0.0, cr, -sr, -sp, cp * sr, cp * cr)


def _mat(r: Rows) -> np.ndarray:
    return np.array(r).reshape(3, 3)


class WalkController:
    """Footstep-planning, ZMP-tracking gait controller (see the module docstring)."""

    def __init__(self, params: WalkParams = WalkParams(), geometry: LegGeometry = LegGeometry(),
                 control_dt: float = P.CONTROL_DT.value) -> None:
        if not control_dt > 0:
            raise ValueError(f"control_dt must be positive, got {control_dt}")
        self.p = params
        self.geom = geometry
        #: the period at which it is called [s] (the ZMP integral integrates over it)
        self.control_dt = float(control_dt)
        #: ankle targets moved into the leg's workspace in the last call (0 in normal walking)
        self.ik_clamps = 0
        self.omega = float(np.sqrt(P.GRAVITY.value / params.height))
        self._idx = {n: i for i, n in enumerate(P.DRIVEN_JOINTS)}
        self._leg_idx = {side: tuple(self._idx[f"{side}_{k}"]
                                     for k in ("ankle_y", "knee", "hip_y", "hip_x", "hip_z"))
                         for side in P.SIDES}
        self.reset()

    def set_speed(self, speed: float) -> None:
        """Change the velocity command (validated like the constructor's)."""
        self.p = replace(self.p, speed=float(speed))

    def reset(self) -> None:
        self.stance = "left"
        self.t_switch = self.p.start_time
        self.started = False
        self.v_filt = np.zeros(3)
        self.lift: dict[str, np.ndarray] = {}
        self.stance_td = np.zeros(3)
        self.zmp_int = 0.0
        self.steps = 0

    # ------------------------------------------------------------------ helpers
    def _foot_in_heading(self, side: str, q: np.ndarray, r_rp: Rows) -> np.ndarray:
        ang = LegAngles(*(q[self._idx[f"{side}_{k}"]] for k in _LEG))
        return _mat(r_rp) @ (leg_fk(side, ang, self.geom) + self.geom.hip(side))

    def _ik_into(self, out: np.ndarray, side: str, target_h: tuple[float, float, float], r_rp: Rows,
                 foot_pitch: float) -> None:
        """Leg IK for the ankle at ``target_h`` (heading frame) with the torso at ``r_rp``:
        the target in the torso frame is ``r_rp^T target_h - hip``."""
        tx, ty, tz = target_h
        r = r_rp
        px = r[0] * tx + r[3] * ty + r[6] * tz
        py = r[1] * tx + r[4] * ty + r[7] * tz - side_sign(side) * self.geom.hip_offset_y
        pz = r[2] * tx + r[5] * ty + r[8] * tz
        target, clamped = clamp_to_workspace((px, py, pz), self.geom)
        self.ik_clamps += clamped
        ang = leg_ik(side, target, foot_pitch=foot_pitch, geom=self.geom)
        i_ankle, i_knee, i_hip_y, i_hip_x, i_hip_z = self._leg_idx[side]
        out[i_ankle], out[i_knee], out[i_hip_y] = ang.ankle_y, ang.knee, ang.hip_y
        out[i_hip_x], out[i_hip_z] = ang.hip_x, ang.hip_z

    def standing_pose(self) -> np.ndarray:
        """The 12 driven setpoints of the start pose (double support at the start width)."""
        q = np.zeros(len(P.DRIVEN_JOINTS))
        for side in P.SIDES:
            self._ik_into(q, side, (0.0, side_sign(side) * self.p.start_width, -self.p.height),
                          (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0), 0.0)
        return q

    # ------------------------------------------------------------------ main
    def __call__(self, s: WalkState) -> WalkOutput:
        p = self.p
        self.ik_clamps = 0
        R = _quat_rows(s.torso_quat)
        yaw = math.atan2(R[3], R[0])
        cy, sy = math.cos(yaw), math.sin(yaw)
        # r_rp = Rz(yaw)^T R (its last row is R's: a yaw leaves z alone)
        r_rp = (cy * R[0] + sy * R[3], cy * R[1] + sy * R[4], cy * R[2] + sy * R[5],
                -sy * R[0] + cy * R[3], -sy * R[1] + cy * R[4], -sy * R[2] + cy * R[5],
                R[6], R[7], R[8])
        pitch = math.atan2(-r_rp[6], math.hypot(r_rp[7], r_rp[8]))
        roll = math.atan2(r_rp[7], r_rp[8])
        vx, vy, vz = s.torso_vel.tolist()
        a = p.vel_filter
        vf = self.v_filt
        self.v_filt = np.array([(1 - a) * vf[0] + a * (r_rp[0] * vx + r_rp[1] * vy + r_rp[2] * vz),
                                (1 - a) * vf[1] + a * (r_rp[3] * vx + r_rp[4] * vy + r_rp[5] * vz),
                                (1 - a) * vf[2] + a * (r_rp[6] * vx + r_rp[7] * vy + r_rp[8] * vz)])
        # swing leg: measured attitude (targets level in the world); stance leg: the desired
        # attitude (upright, pitch_ref), so the stance servos drive the torso to it
        r_meas = _rot_rp(roll, pitch)
        r_des = _rot_rp(-p.level_roll * roll, p.pitch_ref - p.level_pitch * (pitch - p.pitch_ref))
        q_set = np.zeros(len(P.DRIVEN_JOINTS))

        if s.time < p.start_time:
            for side in P.SIDES:
                self._ik_into(q_set, side, (0.0, side_sign(side) * p.start_width, -p.height), r_des,
                              -p.pitch_ref)
            zx, _ = Z.ankle_zmp_xy(s.ankle_force["left"].tolist(), s.ankle_torque["left"].tolist())
            return WalkOutput(q_set, np.zeros_like(q_set), "double", 0.0, 0.0, zx)

        swing = _other(self.stance)
        phase = (s.time - self.t_switch) / p.step_time
        touched = s.foot_force[swing] > p.touch_force
        if not self.started or (phase >= p.min_swing and touched) or phase >= p.max_swing:
            if self.started:
                self.stance, swing = swing, self.stance
                self.steps += 1
            self.started = True
            self.t_switch = s.time
            phase = 0.0
            self.lift = {sd: self._foot_in_heading(sd, s.q, r_meas) for sd in P.SIDES}
            self.stance_td = self.lift[self.stance].copy()
            self.zmp_int = 0.0
        st, sw = self.stance, swing
        ph = min(phase, 1.0)

        # footstep plan (Raibert sagittal, capture point + dy lateral)
        v = self.v_filt
        x_t = p.speed * p.step_time / 2 + p.k_x * (v[0] - p.speed)
        y_t = side_sign(sw) * p.dy + p.k_y * v[1] / self.omega
        blend = 0.5 - 0.5 * math.cos(math.pi * min(ph / p.swing_blend, 1.0))
        l0 = self.lift[sw]
        swing_t = (float(l0[0] + (x_t - l0[0]) * blend), float(l0[1] + (y_t - l0[1]) * blend),
                   -p.height + p.clearance * math.sin(math.pi * ph))
        # stance: ankle moves back at the command speed, sways towards the pelvis
        elapsed = s.time - self.t_switch
        stance_t = (float(self.stance_td[0] - p.speed * elapsed),
                    float(self.stance_td[1] * (1 - p.sway * ph)), -p.height)
        # ZMP reference (sagittal, eq. 14 profile scaled to this gait) and its tracking
        zref = GD.zmp_reference_walk(ph, p.speed, p.step_time)
        zm, _ = Z.ankle_zmp_xy(s.ankle_force[st].tolist(), s.ankle_torque[st].tolist())
        if s.foot_force[st] > p.touch_force and math.isfinite(zm):
            self.zmp_int += p.k_zmp * (zref - zm) * self.control_dt
        self._ik_into(q_set, sw, swing_t, r_meas, -pitch)
        self._ik_into(q_set, st, stance_t, r_des, -p.pitch_ref)
        q_set[self._idx[f"{st}_ankle_y"]] += self.zmp_int
        return WalkOutput(q_set, np.zeros_like(q_set), st, float(ph), float(zref), zm)
