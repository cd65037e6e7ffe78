"""Analytic leg kinematics of Tulip: forward kinematics, inverse kinematics, Jacobian.

One leg is the chain hip_z (yaw) -> hip_x (roll) -> hip_y (pitch) -> knee (pitch) ->
ankle_y (pitch) -> ankle_x (passive roll), with the three hip axes through one point (the
hip centre, ``(0, +-hip_offset_y, 0)`` in the torso frame), the knee ``upper_leg_length``
below it and the ankle ``lower_leg_length`` below the knee (``tulip_gym/robot/mjcf.py``).
Axes follow the sign conventions of :mod:`tulip_gym.robot.params`: the roll and yaw axes
are mirrored, ``s = +1`` (left) / ``-1`` (right)::

    R_thigh = Rz(s psi) Rx(s r) Ry(theta_hip)
    p_knee  = R_thigh (0, 0, -L1)
    p_ankle = p_knee + R_thigh Ry(theta_knee) (0, 0, -L2)          (relative to the hip centre)
    foot pitch in the leg plane = theta_hip + theta_knee + theta_ankle

In closed form (``a = s psi``, ``b = s r``, the leg-plane point
``x' = -L1 sin theta_hip - L2 sin(theta_hip + theta_knee)``,
``z' = -L1 cos theta_hip - L2 cos(theta_hip + theta_knee)``)::

    p_ankle = (cos a x' + sin a sin b z',  sin a x' - cos a sin b z',  cos b z')

Inverse kinematics (for a given yaw psi): rotate the target into the yawed frame,
``r = s atan2(p_y, -p_z)`` puts the leg plane through the ankle, then the planar two-link
solution in that plane: ``cos theta_knee = (D^2 - L1^2 - L2^2) / (2 L1 L2)`` with the knee
flexed (theta_knee >= 0, the human-like branch), ``theta_hip = alpha - beta`` with
``alpha = atan2(-x', -z')`` the direction of the ankle and
``beta = atan2(L2 sin theta_knee, L1 + L2 cos theta_knee)``, and the ankle pitch closes the
requested foot pitch. The passive ankle roll is not commanded (it is a spring).

Batches: every function takes a side (``"left"``/``"right"``, or the signs ``s`` as an array)
and arrays of any one shape (a leading batch axis, legs, ...), with the 3-vectors on the last
axis; a single leg is the same call on plain floats / ``(3,)`` vectors. The math is array
operations only (``where``, ``arctan2``, ``hypot``, ``arccos``, arithmetic), so the gait
controller solves both legs of every env in one call.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tulip_gym.robot import params as P

__all__ = ["LegGeometry", "LegAngles", "leg_fk", "leg_ik", "leg_jacobian", "side_sign",
           "clamp_to_workspace", "check_workspace", "workspace_clamp", "leg_ik_reachable", "SIDE_SIGNS"]

#: ``s`` of each side in ``P.SIDES`` order (left +1, right -1)
SIDE_SIGNS = np.array([1.0, -1.0])


def side_sign(side: str) -> float:
    """+1 for the left leg, -1 for the right (the mirrored roll and yaw axes)."""
    if side == "left":
        return 1.0
    if side == "right":
        return -1.0
    raise ValueError(f"side must be 'left' or 'right', got {side!r}")


def _signs(side: str | np.ndarray | float) -> np.ndarray | float:
    """A side's sign, or the signs as given (an array of +-1 per leg of a batch)."""
    if isinstance(side, str):
        return side_sign(side)
    s = np.asarray(side, dtype=float)
    if not np.all(np.abs(s) == 1.0):
        raise ValueError(f"side signs must be +1 (left) or -1 (right), got {side}")
    return s


@dataclass(frozen=True)
class LegGeometry:
    """Leg dimensions [m]: hip half width, thigh L1, shank L2, ankle height above the sole."""

    hip_offset_y: float = P.HIP_OFFSET_Y.value
    upper: float = P.UPPER_LEG_LENGTH.value
    lower: float = P.LOWER_LEG_LENGTH.value
    ankle_height: float = P.ANKLE_HEIGHT.value

    def __post_init__(self) -> None:
        for name in ("hip_offset_y", "upper", "lower", "ankle_height"):
            if not getattr(self, name) > 0:
                raise ValueError(f"LegGeometry.{name} must be positive, got {getattr(self, name)}")

    def hip(self, side: str) -> np.ndarray:
        """Hip centre in the torso frame."""
        return np.array([0.0, side_sign(side) * self.hip_offset_y, 0.0])

    @property
    def reach(self) -> float:
        """Longest hip-to-ankle distance (straight knee)."""
        return self.upper + self.lower


@dataclass(frozen=True)
class LegAngles:
    """The five driven angles of one leg [rad], thesis sign conventions: floats, or arrays
    of one shape for a batch of legs."""

    hip_z: float | np.ndarray
    hip_x: float | np.ndarray
    hip_y: float | np.ndarray
    knee: float | np.ndarray
    ankle_y: float | np.ndarray

    def as_dict(self, side: str) -> dict[str, float]:
        """One leg's angles by joint name (floats)."""
        return {f"{side}_{k}": float(getattr(self, k))
                for k in ("ankle_y", "knee", "hip_y", "hip_x", "hip_z")}


def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _ry(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def leg_fk(side: str | np.ndarray, angles: LegAngles, geom: LegGeometry = LegGeometry()) -> np.ndarray:
    """Ankle position relative to the hip centre, in the torso frame [m]: ``(..., 3)`` for
    angles of shape ``(...)`` (the closed form of the module docstring)."""
    s = _signs(side)
    a, b = s * np.asarray(angles.hip_z, dtype=float), s * np.asarray(angles.hip_x, dtype=float)
    hip, knee = np.asarray(angles.hip_y, dtype=float), np.asarray(angles.knee, dtype=float)
    x = -geom.upper * np.sin(hip) - geom.lower * np.sin(hip + knee)
    z = -geom.upper * np.cos(hip) - geom.lower * np.cos(hip + knee)
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    return np.stack([ca * x + sa * sb * z, sa * x - ca * sb * z, cb * z], axis=-1)


def leg_ik(
    side: str | np.ndarray,
    ankle: np.ndarray,
    foot_pitch: float | np.ndarray = 0.0,
    hip_z: float | np.ndarray = 0.0,
    geom: LegGeometry = LegGeometry(),
) -> LegAngles:
    """Joint angles that put the ankle at ``ankle`` (``(..., 3)``, relative to the hip
    centre, torso frame); angles of shape ``(...)``.

    ``foot_pitch`` is the sole's pitch in the leg plane relative to the torso (> 0 toes
    down), ``hip_z`` the leg's yaw. Raises ``ValueError`` if a target is not finite, not
    below the hip or out of reach (farther than the straight leg or closer than the fully
    folded knee), naming how many and the first: the caller must plan reachable targets
    (:func:`clamp_to_workspace`), nothing is clipped silently.
    """
    p = np.asarray(ankle, dtype=float)
    if p.ndim < 1 or p.shape[-1] != 3:
        raise ValueError(f"ankle target must be a finite 3-vector (or (..., 3)), got {ankle}")
    s = _signs(side)
    px, py, pz = p[..., 0], p[..., 1], p[..., 2]
    _refuse(~np.isfinite(p).all(-1), p, "must be a finite 3-vector")
    if np.any(hip_z):
        c, sn = np.cos(-s * hip_z), np.sin(-s * hip_z)
        px, py = c * px - sn * py, sn * px + c * py
    _refuse(pz >= 0, p, "is not below the hip")
    l1, l2 = geom.upper, geom.lower
    c_knee = (px * px + py * py + pz * pz - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    leg = f"the {side} leg" if isinstance(side, str) else "the leg"
    _refuse((c_knee > 1.0 + 1e-12) | (c_knee < -1.0), p,
            f"is out of reach of {leg} ({abs(l1 - l2):.3f}..{l1 + l2:.3f} m from the hip)")
    hip_x, hip_y, knee, ankle_y = leg_ik_reachable(s, px, py, pz, foot_pitch, geom)
    return LegAngles(hip_z=np.broadcast_to(np.asarray(hip_z, dtype=float), np.shape(px)), hip_x=hip_x,
                     hip_y=hip_y, knee=knee, ankle_y=ankle_y)


def _refuse(bad: np.ndarray, targets: np.ndarray, what: str) -> None:
    if np.any(bad):
        idx = np.argwhere(np.atleast_1d(bad))[0]
        first = np.atleast_2d(targets)[tuple(idx)] if np.ndim(bad) else targets
        raise ValueError(f"{int(np.sum(bad))} ankle target(s) {what}: the first, {first.tolist()}")


def leg_ik_reachable(s: np.ndarray | float, px: np.ndarray, py: np.ndarray, pz: np.ndarray,
                     foot_pitch: np.ndarray | float, geom: LegGeometry) -> tuple[np.ndarray, ...]:
    """(hip_x, hip_y, knee, ankle_y) of reachable targets (px, py, pz) in the yawed frame:
    :func:`leg_ik`'s solution (the module docstring's) without its checks, for a caller whose
    targets are reachable by construction (the gait controller clamps them first)."""
    roll = np.arctan2(py, -pz)
    # rotated by -roll about x into the leg plane: y' = 0, z' = -sqrt(py^2 + pz^2)
    x, z = px, -np.hypot(py, pz)
    l1, l2 = geom.upper, geom.lower
    c_knee = (x * x + z * z - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    knee = np.arccos(np.minimum(c_knee, 1.0))
    alpha = np.arctan2(-x, -z)
    beta = np.arctan2(l2 * np.sin(knee), l1 + l2 * np.cos(knee))
    hip_y = alpha - beta
    return s * roll, hip_y, knee, foot_pitch - hip_y - knee


def clamp_to_workspace(ankle: np.ndarray, geom: LegGeometry = LegGeometry(),
                       reach_fraction: float = P.WALK_IK_WORKSPACE.value[0],
                       min_depth: float = P.WALK_IK_WORKSPACE.value[1],
                       ) -> tuple[np.ndarray, np.ndarray]:
    """The nearest ankle targets :func:`leg_ik` can solve, ``(..., 3)``, and the mask
    ``(...)`` of those it had to move.

    The ankle must lie below the hip (the roll ``atan2(p_y, -p_z)`` puts the leg plane
    through the ankle only for ``p_z < 0``) and in the shell
    ``|l1 - l2| <= |p| <= reach_fraction (l1 + l2)`` (relative to the hip centre, torso
    frame). A target with ``p_z > -min_depth`` is first lowered to ``p_z = -min_depth``
    (x, y kept), then the vector is scaled radially into the shell, which keeps ``p_z < 0``.
    Both steps are the identity for a target that needs neither, which is returned
    unchanged (mask False).

    Controllers call this for targets computed from a measured attitude, which can point
    anywhere when the torso is knocked far over; the caller reports the clamp (nothing is
    clipped silently) and the fall test ends the episode if the robot is going down.
    """
    check_workspace(geom, reach_fraction, min_depth)
    p = np.asarray(ankle, dtype=float)
    if p.ndim < 1 or p.shape[-1] != 3 or not np.all(np.isfinite(p)):
        raise ValueError(f"ankle targets must be finite 3-vectors (..., 3), got {ankle}")
    x, y, z, clamped = workspace_clamp(p[..., 0], p[..., 1], p[..., 2], geom, reach_fraction, min_depth)
    return np.stack([x, y, z], axis=-1), clamped


def check_workspace(geom: LegGeometry, reach_fraction: float, min_depth: float) -> None:
    """Refuse a workspace that :func:`clamp_to_workspace` cannot use."""
    if not (0 < reach_fraction <= 1 and 0 < min_depth < reach_fraction * geom.reach):
        raise ValueError(f"need 0 < reach_fraction <= 1 and 0 < min_depth < reach; got "
                         f"{reach_fraction}, {min_depth}")


def workspace_clamp(px: np.ndarray, py: np.ndarray, pz: np.ndarray, geom: LegGeometry, reach_fraction: float,
                    min_depth: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`clamp_to_workspace` on the components of checked targets: (x, y, z, clamped)."""
    low = pz > -min_depth
    pz = np.where(low, -min_depth, pz)
    n = np.sqrt(px * px + py * py + pz * pz)
    far, near = reach_fraction * geom.reach, abs(geom.upper - geom.lower)
    beyond = n > far
    out = beyond | (n < near)
    scale = np.where(out, np.where(beyond, far, near) / n, 1.0)
    return px * scale, py * scale, pz * scale, low | out


def leg_jacobian(side: str, angles: LegAngles, geom: LegGeometry = LegGeometry()) -> np.ndarray:
    """d(ankle position)/d(hip_z, hip_x, hip_y, knee) of one leg (float angles), 3x4
    [m/rad], analytic.

    Each column is ``axis_i x (p_ankle - p_joint_i)`` with the joint axes in the torso frame
    (the hip axes pass through the hip centre, the knee axis through the knee).
    """
    s = side_sign(side)
    rz = _rz(s * angles.hip_z)
    rzx = rz @ _rx(s * angles.hip_x)
    r_thigh = rzx @ _ry(angles.hip_y)
    knee_pos = r_thigh @ np.array([0.0, 0.0, -geom.upper])
    ankle = leg_fk(side, angles, geom)
    axes = [np.array([0.0, 0.0, s]), rz @ np.array([s, 0.0, 0.0]), rzx @ np.array([0.0, 1.0, 0.0]),
            r_thigh @ np.array([0.0, 1.0, 0.0])]
    origins = [np.zeros(3), np.zeros(3), np.zeros(3), knee_pos]
    return np.column_stack([np.cross(a, ankle - o) for a, o in zip(axes, origins)])
