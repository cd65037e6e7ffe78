"""The gait controller: a ZMP-tracking, foot-placing walking controller for Tulip.

It reads a small robot state (:class:`WalkState`: time, joint angles, IMU, ankle wrenches,
foot contact) and returns servo setpoints (:class:`WalkOutput`). It never touches a
simulator: environments and scripts build the state from their sensors.

Structure (per control step, ``control_dt``):

1. **Estimate** the torso attitude (roll, pitch, yaw from the IMU quaternion), its velocity
   in the *heading frame* H (torso yaw only, z up; velocimeter, low-pass filtered) and the
   measured ZMP of the stance foot (eq. 8 from the ankle wrench, :mod:`.zmp`). The command
   (``vx``, ``vy``, ``yaw_rate``) is in H; the desired heading integrates ``yaw_rate`` from
   the torso's yaw at the start.
2. **Gait phase**: a step lasts ``step_time``; the swing foot becomes the stance foot at
   touchdown (foot force above ``touch_force`` after ``min_swing`` of the step) or at the
   latest at ``max_swing`` of the step. At every touchdown a speed integral adds
   ``k_i (vx - v_x)`` to the propulsion's speed (bounded by ``speed_int_max``), and the step's
   propulsion is set: ``L = (vx + integral + k_v (v_x - vx)) T``.
3. **Sagittal COM plan** (:mod:`.planner`): the ZMP reference is constant over a step
   (``zmp_nominal`` ahead of the stance ankle, inside the feasible ``walk_zmp_bounds``: under
   the foot and within the ankle motor's torque); the COM's motion over the stance ankle is
   the periodic linear-inverted-pendulum solution for that ZMP and steps ``L`` (planner
   eq. 2): fast at the touchdowns, slow over the ankle,
   where a constant-speed motion would need the ZMP to sweep the foot.
4. **Footstep plan** (where the swing foot lands, in H relative to the pelvis):

   * sagittal, ``x = (vx + integral) T / 2 + k_x (v_x - vx)``: the planned step, moved by the velocity error
     (Raibert 1986; the capture point's velocity term ``dv / omega`` of the LIPM, scaled);
   * lateral, the thesis' rule "swing foot at com_y + dy" (ch. 4 §IV-A) plus a fraction of
     the capture-point offset ``(v_y - vy) / omega`` of the lateral velocity error (Pratt et
     al. 2006); a lateral command moves the stance ankle sideways at ``k_vy vy`` (lateral
     propulsion, as the sagittal: shifting the placement instead moved the robot the
     other way, the passive ankle rolling it back over the sway).

   **Swing foot trajectory**: it stays where it was for ``swing_delay`` of the step (double
   support), then a cosine blend to the target (reached at ``swing_blend``) and a sine lift
   of ``clearance`` (positions in H, so they are level whatever the torso's attitude).
5. **Stance leg**: the stance ankle moves back relative to the pelvis along the planned COM
   motion (kinematic propulsion), at the walking height. Its IK is solved for the torso at
   the *desired* attitude (upright, leaning ``pitch_ref`` forward) minus
   ``attitude_gain x`` the measured attitude error, so with the foot on the ground the
   stance servos drive the torso back upright (the stance hip acts on the torso, as in
   SIMBICON's torso control, Yin et al. 2007); the swing leg's IK uses the measured
   attitude, so its targets are level in the world.
6. **Ankle pitch**: the stance ankle is set to keep the foot flat plus a ZMP-tracking
   correction: the error ``zmp_ref - zmp_meas`` is integrated into an ankle pitch offset.
7. **Heading**: the stance hip yaw holds the torso at the desired heading over the stance
   foot (whose yaw is stored at touchdown), the swing hip yaw turns the swing foot to lead
   the heading by ``yaw_lead yaw_rate T`` at its touchdown.
8. **Hip roll over the passive ankle**: the lateral foot target of the stance leg is moved
   towards the pelvis during stance by ``sway`` (the hip roll servo steers the body over the
   passive spring ankle).
9. **Leg IK** (:mod:`.ik`) turns the foot targets and yaws into joint setpoints.

Batches: the controller runs B robots at once (``batch``), its state (stance foot, step
clock, filtered velocity, lift-off and touchdown points, speed integral, heading, ZMP
integral, step count, command) as ``(B, ...)`` arrays and every step in array operations over the rows (both legs
of every row solved by one :func:`~tulip_gym.control.ik.leg_ik` call): the single env runs a
batch of one, the vector env one of N, with the same code. The stance foot is a side index
in the state (0 left, 1 right, ``P.SIDES`` order) and a code in the output and the envs'
observation and info: ``STANCE_LEFT = 1``, ``STANCE_RIGHT = -1``, ``STANCE_DOUBLE = 0``
(the start's double support).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tulip_gym.control import planner as PL
from tulip_gym.control import zmp as Z
from tulip_gym.control.ik import (SIDE_SIGNS, LegAngles, LegGeometry, check_workspace, leg_fk, leg_ik_reachable,
                                  workspace_clamp)
from tulip_gym.control.pid import PidGains
from tulip_gym.robot import params as P

__all__ = ["WalkState", "WalkOutput", "WalkParams", "WalkController", "standing_pose", "check_command", "wrap_angle",
           "COMMAND_RANGE", "COMMAND_NAMES", "with_command", "STANCE_LEFT", "STANCE_RIGHT", "STANCE_DOUBLE", "STANCE_NAMES"]

#: the stance codes of :attr:`WalkOutput.stance` (and the envs' observation and info)
STANCE_LEFT, STANCE_RIGHT, STANCE_DOUBLE = 1, -1, 0
#: a stance code's name
STANCE_NAMES = {STANCE_LEFT: "left", STANCE_RIGHT: "right", STANCE_DOUBLE: "double"}
#: the command's entries, in order: forward and lateral speed in the heading frame [m/s], yaw rate [rad/s]
COMMAND_NAMES = ("vx", "vy", "yaw_rate")
#: the commands the controller accepts, (lo, hi) per entry of :data:`COMMAND_NAMES` (the parameter table's)
COMMAND_RANGE = P.WALK_COMMAND_RANGE.value

#: a leg's driven joints, in the order of :class:`~tulip_gym.control.ik.LegAngles`
_LEG = ("hip_z", "hip_x", "hip_y", "knee", "ankle_y")
_N_JOINTS = len(P.JOINT_NAMES)
_N_DRIVEN = len(P.DRIVEN_JOINTS)
_IK_WORKSPACE = P.WALK_IK_WORKSPACE.value


@dataclass(frozen=True)
class WalkState:
    """What the controller reads, for B robots: angles in thesis order (14), IMU in the
    torso frame, the feet in ``P.SIDES`` order (left, right)."""

    time: np.ndarray  #: (B,) [s]
    q: np.ndarray  #: (B, 14) [rad]
    qd: np.ndarray  #: (B, 14) [rad/s]
    torso_quat: np.ndarray  #: (B, 4) (w, x, y, z)
    gyro: np.ndarray  #: (B, 3) [rad/s]
    torso_vel: np.ndarray  #: (B, 3) [m/s]
    ankle_force: np.ndarray  #: (B, 2, 3) parent-on-foot force at each ankle [N]
    ankle_torque: np.ndarray  #: (B, 2, 3) and torque [N m]
    foot_force: np.ndarray  #: (B, 2) touch sensors [N]

    def __post_init__(self) -> None:
        time = np.asarray(self.time, dtype=float)
        object.__setattr__(self, "time", time)
        if time.ndim != 1:
            raise ValueError(f"WalkState.time must be (B,), got shape {time.shape}")
        batch = time.shape[0]
        total = time.sum()
        for name, tail in _STATE_SHAPES:
            arr = getattr(self, name)
            if type(arr) is not np.ndarray or arr.dtype != np.float64:
                arr = np.asarray(arr, dtype=float)
                object.__setattr__(self, name, arr)
            if arr.shape != (batch, *tail):
                raise ValueError(f"WalkState.{name} must be ({batch}, {', '.join(map(str, tail))}) for "
                                 f"{batch} robots, got shape {arr.shape}")
            total = total + arr.sum()
        if not np.isfinite(total):  # one test for all: a NaN or inf anywhere makes the sum one
            bad = [n for n, _ in (("time", ()), *_STATE_SHAPES) if not np.all(np.isfinite(getattr(self, n)))]
            raise ValueError(f"WalkState.{bad[0]} must be finite, got {getattr(self, bad[0])}")


_STATE_SHAPES = (("q", (_N_JOINTS,)), ("qd", (_N_JOINTS,)), ("torso_quat", (4,)), ("gyro", (3,)),
                 ("torso_vel", (3,)), ("ankle_force", (2, 3)), ("ankle_torque", (2, 3)), ("foot_force", (2,)))


@dataclass
class WalkOutput:
    """Setpoints of the 12 driven joints (thesis order) and what the controller thinks, per
    robot (B rows)."""

    q_set: np.ndarray  #: (B, 12) [rad]
    qd_set: np.ndarray  #: (B, 12) [rad/s] (zero: position servoing)
    stance: np.ndarray  #: (B,) int: STANCE_LEFT, STANCE_RIGHT or STANCE_DOUBLE
    phase: np.ndarray  #: (B,) progress of the step, 0..1
    zmp_ref: np.ndarray  #: (B,) ZMP reference (the step plan's), stance foot x [m]
    zmp_meas: np.ndarray  #: (B,) measured ZMP x of the stance foot (left in double support) [m]; NaN unloaded
    ik_clamped: np.ndarray  #: (B,) bool: an ankle target had to be moved into the leg's workspace
    #: (B, 2) the footstep plan: where the swing ankle is to touch down, (x, y) [m] in the
    #: heading frame from the torso frame's origin (the Raibert / capture-point placement of
    #: step 5); NaN while standing
    footstep: np.ndarray


@dataclass(frozen=True)
class WalkParams:
    """Tunable numbers of the controller; defaults come from ``params.py`` (walking section)."""

    step_time: float = P.WALK_STEP_TIME.value
    height: float = P.WALK_HEIGHT.value
    com_height: float = P.WALK_COM_HEIGHT.value
    clearance: float = P.WALK_CLEARANCE.value
    dy: float = P.WALK_DY.value
    k_y: float = P.WALK_K_Y.value
    k_vy: float = P.WALK_K_VY.value
    k_x: float = P.WALK_K_X.value
    k_i: float = P.WALK_K_I.value
    k_v: float = P.WALK_K_V.value
    speed_int_max: float = P.WALK_SPEED_INT_MAX.value
    zmp_nominal: float = P.WALK_ZMP_NOMINAL.value
    level_roll: float = P.WALK_ATTITUDE_GAIN.value[0]
    level_pitch: float = P.WALK_ATTITUDE_GAIN.value[1]
    sway: float = P.WALK_SWAY.value
    pitch_ref: float = P.WALK_PITCH_REF.value
    k_zmp: float = P.WALK_K_ZMP.value
    yaw_lead: float = P.WALK_YAW_LEAD.value
    start_time: float = P.WALK_START_TIME.value
    min_swing: float = P.WALK_SWING_WINDOW.value[0]
    max_swing: float = P.WALK_SWING_WINDOW.value[1]
    touch_force: float = P.WALK_TOUCH_FORCE.value
    vel_filter: float = P.WALK_VEL_FILTER.value
    swing_blend: float = P.WALK_SWING_BLEND.value
    swing_delay: float = P.WALK_SWING_DELAY.value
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
        if not 0.1 <= self.step_time <= 1.0:
            raise ValueError(f"step_time must be in [0.1, 1] s, got {self.step_time}")
        if not 0.2 < self.height < LegGeometry().reach:
            raise ValueError(f"walking height {self.height} m must be below the leg reach")
        if not self.com_height > 0:
            raise ValueError(f"com_height must be positive, got {self.com_height}")
        lo, hi = P.WALK_ZMP_BOUNDS.value
        if not lo <= self.zmp_nominal <= hi:
            raise ValueError(f"zmp_nominal must be feasible, in [{lo}, {hi}] m (walk_zmp_bounds), got "
                             f"{self.zmp_nominal}")
        if not (self.k_i >= 0 and self.speed_int_max >= 0):
            raise ValueError(f"k_i and speed_int_max must be >= 0, got {self.k_i}, {self.speed_int_max}")
        if not 0 < self.min_swing < 1 <= self.max_swing:
            raise ValueError("need 0 < min_swing < 1 <= max_swing")
        if not 0 < self.vel_filter <= 1 or not 0 <= self.swing_delay < self.swing_blend <= 1:
            raise ValueError("need 0 < vel_filter <= 1 and 0 <= swing_delay < swing_blend <= 1")


def with_command(current: np.ndarray, command: np.ndarray | tuple[float, float, float],
                 mask: np.ndarray | None = None) -> np.ndarray:
    """(B, 3) ``current`` with the rows of ``mask`` (all if None) set to ``command``, (3,) for
    all of them or (B, 3) per row, validated (:func:`check_command`); a new array."""
    new = np.broadcast_to(check_command(command), current.shape)
    return new.copy() if mask is None else np.where(np.asarray(mask)[:, None], new, current)


def check_command(command: np.ndarray) -> np.ndarray:
    """``command`` as a float array ``(..., 3)`` (vx, vy, yaw_rate), refused (ValueError naming
    the entry) when not finite or outside :data:`COMMAND_RANGE`."""
    cmd = np.asarray(command, dtype=float)
    if cmd.ndim < 1 or cmd.shape[-1] != 3:
        raise ValueError(f"a walk command is (vx, vy, yaw_rate), got {command!r}")
    for k, (name, (lo, hi)) in enumerate(zip(COMMAND_NAMES, COMMAND_RANGE)):
        v = cmd[..., k]
        if not np.all((lo <= v) & (v <= hi)):
            raise ValueError(f"command {name} must be in [{lo}, {hi}], got {v}")
    return cmd


Rows = tuple[np.ndarray | float, ...]  # a (B,) rotation matrix as its 9 entries, row-major


def _quat_rows(q: np.ndarray) -> Rows:
    """Rotation matrices (row-major entries, (B,) each) of the quaternions (w, x, y, z)
    ``(B, 4)``, normalised first."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    n = np.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y))


def _rot_rp(roll: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """R = Ry(pitch) Rx(roll): torso frame -> heading frame (yaw removed), row-major on a new
    last axis: ``(..., 9)`` for angles ``(...)``."""
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    return np.stack([cp, sp * sr, sp * cr, np.zeros(cr.shape), cr, -sr, -sp, cp * sr, cp * cr], axis=-1)


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """An angle in [-pi, pi) [rad]."""
    return (angle + np.pi) % (2 * np.pi) - np.pi


def _leg_columns() -> tuple[np.ndarray, np.ndarray]:
    """Where each side's leg joints (``_LEG`` order) sit among the 12 driven joints, (2, 5);
    and the permutation that takes the columns (side, ankle_y, knee, hip_y, hip_x, hip_z,
    shoulder) to the driven joints' order."""
    idx = np.array([[P.DRIVEN_JOINTS.index(f"{side}_{k}") for k in _LEG] for side in P.SIDES])
    stacked = [f"{side}_{k}" for side in P.SIDES for k in ("ankle_y", "knee", "hip_y", "hip_x", "hip_z", "shoulder")]
    return idx, np.array([stacked.index(n) for n in P.DRIVEN_JOINTS])


_LEG_IDX, _Q_SET_ORDER = _leg_columns()
_HIP_Z = np.array([P.JOINT_NAMES.index(f"{side}_hip_z") for side in P.SIDES])  # (2,) in q


def _legs_ik(target: tuple[np.ndarray, np.ndarray, np.ndarray], rot: np.ndarray, foot_pitch: np.ndarray,
             zmp_offset: np.ndarray, foot_yaw: np.ndarray, geom: LegGeometry) -> tuple[np.ndarray, np.ndarray]:
    """Both legs' IK for the ankles at ``target`` (x, y, z in the heading frame, (B, 2) each,
    legs in ``P.SIDES`` order) with the torso at ``rot`` ((B, 2, 9), row-major): the target in the
    torso frame is ``rot^T target - hip``, moved into the workspace, turned into the frame of
    the hip yaw ``foot_yaw`` (B, 2) (the foot's yaw relative to the torso, > 0 to the left
    for either leg: the joint angle is ``s foot_yaw``), then solved with the soles at
    ``foot_pitch``; ``zmp_offset`` (B, 2) is added to the ankle pitches. Returns the 12 driven
    setpoints (B, 12) (shoulders 0) and which rows had a target clamped (B,)."""
    tx, ty, tz = target
    r = [rot[..., k] for k in range(9)]
    px = r[0] * tx + r[3] * ty + r[6] * tz
    py = r[1] * tx + r[4] * ty + r[7] * tz - SIDE_SIGNS * geom.hip_offset_y
    pz = r[2] * tx + r[5] * ty + r[8] * tz
    px, py, pz, clamped = workspace_clamp(px, py, pz, geom, *_IK_WORKSPACE)
    c, sn = np.cos(foot_yaw), np.sin(foot_yaw)  # Rz(-foot_yaw): the leg's yawed frame
    px, py = c * px + sn * py, -sn * px + c * py
    hip_x, hip_y, knee, ankle_y = leg_ik_reachable(SIDE_SIGNS, px, py, pz, foot_pitch, geom)
    zero = np.zeros(px.shape)
    cols = np.stack([ankle_y + zmp_offset, knee, hip_y, hip_x, SIDE_SIGNS * foot_yaw, zero], axis=-1)  # shoulder 0
    return np.reshape(cols, (px.shape[0], 2 * cols.shape[-1]))[:, _Q_SET_ORDER], clamped.any(-1)


def standing_pose(params: "WalkParams", geometry: LegGeometry = LegGeometry()) -> np.ndarray:
    """The 12 driven setpoints of the start pose (double support at the start width, torso
    upright), (12,)."""
    check_workspace(geometry, *_IK_WORKSPACE)
    one, zero = np.ones((1, 2)), np.zeros((1, 2))
    upright = np.broadcast_to(np.eye(3).ravel(), (1, 2, 9))
    target = (zero, SIDE_SIGNS * params.start_width * one, -params.height * one)
    q_set, _ = _legs_ik(target, upright, zero, zero, zero, geometry)
    return q_set[0]


class WalkController:
    """Footstep-planning, ZMP-tracking gait controller for ``batch`` robots (see the module
    docstring); its state is one row per robot, ``(batch, ...)`` arrays."""

    def __init__(self, params: WalkParams = WalkParams(), geometry: LegGeometry = LegGeometry(),
                 control_dt: float = P.CONTROL_DT.value, batch: int = 1,
                 command: tuple[float, float, float] = (P.WALK_SPEED.value, 0.0, 0.0)) -> None:
        if not control_dt > 0:
            raise ValueError(f"control_dt must be positive, got {control_dt}")
        if not (isinstance(batch, (int, np.integer)) and batch >= 1):
            raise ValueError(f"batch must be a whole number >= 1, got {batch!r}")
        check_workspace(geometry, *_IK_WORKSPACE)
        self.p = params
        self.geom = geometry
        #: the period at which it is called [s] (the ZMP integral and the heading integrate over it)
        self.control_dt = float(control_dt)
        self.batch = int(batch)
        #: the LIPM's omega [1/s] (:mod:`.planner`)
        self.omega = PL.lipm_omega(params.com_height, P.GRAVITY.value)
        self._rows = np.arange(self.batch)
        #: (B, 3) the command (vx, vy, yaw_rate) [m/s, m/s, rad/s], heading frame
        self.command = np.broadcast_to(check_command(command), (self.batch, 3)).copy()
        #: (B,) bool: an ankle target was moved into the leg's workspace in the last call
        self.ik_clamped = np.zeros(self.batch, dtype=bool)
        self.reset()

    def set_command(self, command: np.ndarray | tuple[float, float, float], mask: np.ndarray | None = None) -> None:
        """Change the command of the rows of ``mask`` (all if None) to ``command``: (3,) for
        all of them or (B, 3) per row, validated (:func:`check_command`). It takes effect at
        once: the heading integrates the new yaw rate, the next footstep uses the new speeds."""
        self.command = with_command(self.command, command, mask)

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Start the rows of ``mask`` (all if None) standing, left foot first (the command
        stays)."""
        b = self.batch
        self._commit(mask, **{
            "stance": np.zeros(b, dtype=np.int64),  # side index: left
            "t_switch": np.full(b, self.p.start_time),
            "started": np.zeros(b, dtype=bool),
            "v_filt": np.zeros((b, 3)),
            "lift": np.zeros((b, 2, 3)),  # both ankles in the heading frame at the last lift-off
            "stance_td": np.zeros((b, 3)),  # the stance ankle at its touchdown (heading frame)
            "v_int": np.zeros(b),  # the speed integral added to the propulsion's speed [m/s]
            "length": np.zeros(b),  # this step's propulsion: how far the stance ankle moves back [m]
            "heading": np.zeros(b),  # the desired heading (world yaw) [rad]
            "foot_yaw": np.zeros(b),  # the stance foot's world yaw, at its touchdown [rad]
            "lift_yaw": np.zeros(b),  # the swing foot's yaw relative to the torso at lift-off [rad]
            "zmp_int": np.zeros(b),  # the ZMP integral: the stance ankle's pitch offset [rad]
            "steps": np.zeros(b, dtype=np.int64),  # touchdowns after the first lift-off
        })

    def standing_pose(self) -> np.ndarray:
        """The 12 driven setpoints of the start pose (double support at the start width)."""
        return standing_pose(self.p, self.geom)

    # ------------------------------------------------------------------ helpers
    def _feet_in_heading(self, q: np.ndarray, rot: np.ndarray) -> np.ndarray:
        """Both ankles in the heading frame from the joint angles q (B, 14): ``r (FK + hip)``
        with the torso at r ((B, 9), row-major), (B, 2, 3)."""
        ang = LegAngles(*(q[:, _LEG_IDX[:, k]] for k in range(len(_LEG))))
        foot = leg_fk(SIDE_SIGNS, ang, self.geom)
        x, y, z = foot[..., 0], foot[..., 1] + SIDE_SIGNS * self.geom.hip_offset_y, foot[..., 2]
        r = [rot[:, k, None] for k in range(9)]
        return np.stack([r[0] * x + r[1] * y + r[2] * z, r[3] * x + r[4] * y + r[5] * z,
                         r[6] * x + r[7] * y + r[8] * z], axis=-1)

    # ------------------------------------------------------------------ main
    def __call__(self, s: WalkState, mask: np.ndarray | None = None) -> WalkOutput:
        """One control step of every row (or only of the rows of ``mask``: the others' state
        is left as it is and their outputs are to be ignored)."""
        p = self.p
        if s.time.shape != (self.batch,):
            raise ValueError(f"the controller runs {self.batch} robots, the state has {s.time.shape[0]}")
        rows, w, T = self._rows, self.omega, p.step_time
        vx_cmd, vy_cmd, yaw_rate = self.command[:, 0], self.command[:, 1], self.command[:, 2]
        # ---- 1. estimation: attitude, heading-frame COM and velocity (low-pass), heading
        R = _quat_rows(s.torso_quat)
        yaw = np.arctan2(R[3], R[0])
        cy, sy = np.cos(yaw), np.sin(yaw)
        # r_rp = Rz(yaw)^T R (its last row is R's: a yaw leaves z alone)
        r_rp = (cy * R[0] + sy * R[3], cy * R[1] + sy * R[4], cy * R[2] + sy * R[5],
                -sy * R[0] + cy * R[3], -sy * R[1] + cy * R[4], -sy * R[2] + cy * R[5],
                R[6], R[7], R[8])
        pitch = np.arctan2(-r_rp[6], np.hypot(r_rp[7], r_rp[8]))
        roll = np.arctan2(r_rp[7], r_rp[8])
        vx, vy, vz = s.torso_vel[:, 0], s.torso_vel[:, 1], s.torso_vel[:, 2]
        a = p.vel_filter
        vf = self.v_filt
        v_filt = np.stack([(1 - a) * vf[:, 0] + a * (r_rp[0] * vx + r_rp[1] * vy + r_rp[2] * vz),
                           (1 - a) * vf[:, 1] + a * (r_rp[3] * vx + r_rp[4] * vy + r_rp[5] * vz),
                           (1 - a) * vf[:, 2] + a * (r_rp[6] * vx + r_rp[7] * vy + r_rp[8] * vz)], axis=-1)
        # swing leg: measured attitude (targets level in the world); stance leg: the desired
        # attitude (upright, pitch_ref), so the stance servos drive the torso to it
        # (B, 2, 9): [:, 0] measured, [:, 1] desired
        attitude = _rot_rp(np.stack([roll, -p.level_roll * roll], axis=-1),
                           np.stack([pitch, p.pitch_ref - p.level_pitch * (pitch - p.pitch_ref)], axis=-1))

        # ---- 2. gait phase: touchdown or timeout switches the stance foot (not before the start)
        standing = s.time < p.start_time
        swing = 1 - self.stance
        phase = (s.time - self.t_switch) / T
        touched = s.foot_force[rows, swing] > p.touch_force
        switch = ~standing & (~self.started | ((phase >= p.min_swing) & touched) | (phase >= p.max_swing))
        swap = switch & self.started
        stance = np.where(swap, swing, self.stance)
        swing = 1 - stance
        steps = self.steps + swap
        started = self.started | switch
        t_switch = np.where(switch, s.time, self.t_switch)
        phase = np.where(switch, 0.0, phase)
        heading = np.where(standing, yaw, self.heading + yaw_rate * self.control_dt)
        hip_yaw = SIDE_SIGNS * s.q[:, _HIP_Z]  # (B, 2) each foot's yaw relative to the torso
        lift, stance_td, zmp_int, v_int, length = self.lift, self.stance_td, self.zmp_int, self.v_int, self.length
        foot_yaw, lift_yaw = self.foot_yaw, self.lift_yaw
        if switch.any():
            sw = switch[:, None]
            feet = self._feet_in_heading(s.q, attitude[:, 0])
            lift = np.where(sw[..., None], feet, lift)
            stance_td = np.where(sw, lift[rows, stance], stance_td)
            zmp_int = np.where(switch, 0.0, zmp_int)
            foot_yaw = np.where(switch, yaw + hip_yaw[rows, stance], foot_yaw)
            lift_yaw = np.where(switch, hip_yaw[rows, swing], lift_yaw)
            # the speed integral: the step's speed error (the velocity at touchdown) accumulates
            # into the propulsion, bounded by speed_int_max (anti-windup)
            v_int = np.where(swap, np.clip(v_int + p.k_i * (vx_cmd - v_filt[:, 0]), -p.speed_int_max,
                                           p.speed_int_max), v_int)
            # the step's propulsion (planner eq. 2's L), set at its touchdown: the command plus
            # the integral, plus k_v of the velocity error (a pushed body keeps part of its push
            # instead of being braked by the stance servos, and the footstep catches it)
            length = np.where(switch, (vx_cmd + v_int + p.k_v * (v_filt[:, 0] - vx_cmd)) * T, length)
        ph = np.minimum(phase, 1.0)
        elapsed = s.time - t_switch

        # ---- 3.-5. the stance ankle along the periodic LIPM COM motion, the swing foot to the
        # Raibert / capture-point placement
        moved, _ = PL.periodic_com(np.minimum(elapsed, T * p.max_swing), length, w, T)
        x_t = (vx_cmd + v_int) * T / 2 + p.k_x * (v_filt[:, 0] - vx_cmd)
        y_t = SIDE_SIGNS[swing] * p.dy + p.k_y * (v_filt[:, 1] - vy_cmd) / w
        # horizontal: a cosine from swing_delay (the end of the double support) to swing_blend of the step
        blend = 0.5 - 0.5 * np.cos(np.pi * np.clip((ph - p.swing_delay) / (p.swing_blend - p.swing_delay), 0.0, 1.0))
        l0 = lift[rows, swing]
        # vertical: a sine lift of ``clearance`` after the double support
        lift_ph = np.clip((ph - p.swing_delay) / (1.0 - p.swing_delay), 0.0, 1.0)
        swing_t = (l0[:, 0] + (x_t - l0[:, 0]) * blend, l0[:, 1] + (y_t - l0[:, 1]) * blend,
                   -p.height + p.clearance * np.sin(np.pi * lift_ph))
        # the stance ankle: back along the planned COM motion; sideways, the sway and the
        # lateral propulsion at k_vy vy
        stance_t = (stance_td[:, 0] - moved,
                    stance_td[:, 1] * (1 - p.sway * ph) - p.k_vy * vy_cmd * np.minimum(elapsed, T * p.max_swing))
        # heading: the stance foot's yaw relative to the torso that turns the torso to the
        # desired heading; the swing foot turns to lead it at touchdown
        stance_yaw = wrap_angle(foot_yaw - heading)
        swing_yaw = lift_yaw + (p.yaw_lead * yaw_rate * T - lift_yaw) * blend
        zmp_ref = np.full(self.batch, p.zmp_nominal)

        # ---- 6. ZMP reference (the plan's) and its tracking by the stance ankle pitch
        zx_feet, _ = Z.ankle_zmp_xy(s.ankle_force, s.ankle_torque)
        zm = np.where(standing, zx_feet[:, 0], zx_feet[rows, stance])
        integrate = ~standing & (s.foot_force[rows, stance] > p.touch_force) & np.isfinite(zm)
        zmp_int = np.where(integrate, zmp_int + p.k_zmp * (zmp_ref - zm) * self.control_dt, zmp_int)

        # ---- 7.-8. both legs' targets and IK: before the start both stand at the start width
        stand = standing[:, None]
        is_stance = np.arange(2) == stance[:, None]
        use_des = stand | is_stance
        target = (np.where(stand, 0.0, np.where(is_stance, stance_t[0][:, None], swing_t[0][:, None])),
                  np.where(stand, SIDE_SIGNS * p.start_width,
                           np.where(is_stance, stance_t[1][:, None], swing_t[1][:, None])),
                  np.where(use_des, -p.height, swing_t[2][:, None]))
        rot = attitude[rows[:, None], use_des.astype(np.int64)]  # each leg's: (B, 2, 9)
        foot_pitch = np.where(use_des, -p.pitch_ref, -pitch[:, None])
        offset = np.where(is_stance & ~stand, zmp_int[:, None], 0.0)
        leg_yaw = np.where(stand, 0.0, np.where(is_stance, stance_yaw[:, None], swing_yaw[:, None]))
        q_set, clamped = _legs_ik(target, rot, foot_pitch, offset, leg_yaw, self.geom)
        self._commit(mask, v_filt=v_filt, stance=stance, steps=steps, started=started, t_switch=t_switch,
                     lift=lift, stance_td=stance_td, v_int=v_int, length=length, heading=heading, foot_yaw=foot_yaw,
                     lift_yaw=lift_yaw, zmp_int=zmp_int, ik_clamped=clamped)
        return WalkOutput(q_set, np.zeros(q_set.shape), np.where(standing, STANCE_DOUBLE, 1 - 2 * stance),
                          np.where(standing, 0.0, ph), np.where(standing, 0.0, zmp_ref), zm, clamped,
                          np.where(stand, np.nan, np.stack([x_t, y_t], axis=-1)))

    def _commit(self, mask: np.ndarray | None, **state: np.ndarray) -> None:
        """The new state, in the rows of ``mask`` (all if None)."""
        for name, new in state.items():
            if mask is not None:
                old = getattr(self, name)
                new = np.where(np.reshape(mask, mask.shape + (1,) * (old.ndim - 1)), new, old)
            setattr(self, name, new)
