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

Inverse kinematics (for a given yaw psi): rotate the target into the yawed frame,
``r = s atan2(p_y, -p_z)`` puts the leg plane through the ankle, then the planar two-link
solution in that plane: ``cos theta_knee = (D^2 - L1^2 - L2^2) / (2 L1 L2)`` with the knee
flexed (theta_knee >= 0, the human-like branch), ``theta_hip = alpha - beta`` with
``alpha = atan2(-x', -z')`` the direction of the ankle and
``beta = atan2(L2 sin theta_knee, L1 + L2 cos theta_knee)``, and the ankle pitch closes the
requested foot pitch. The passive ankle roll is not commanded (it is a spring).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tulip_gym.robot import params as P

__all__ = ["LegGeometry", "LegAngles", "leg_fk", "leg_ik", "leg_jacobian", "side_sign",
           "clamp_to_workspace"]


def side_sign(side: str) -> float:
    """+1 for the left leg, -1 for the right (the mirrored roll and yaw axes)."""
    if side == "left":
        return 1.0
    if side == "right":
        return -1.0
    raise ValueError(f"side must be 'left' or 'right', got {side!r}")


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
    """The five driven angles of one leg [rad], thesis sign conventions."""

    hip_z: float
    hip_x: float
    hip_y: float
    knee: float
    ankle_y: float

    def as_dict(self, side: str) -> dict[str, float]:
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


def leg_fk(side: str, angles: LegAngles, geom: LegGeometry = LegGeometry()) -> np.ndarray:
    """Ankle position relative to the hip centre, in the torso frame [m]."""
    s = side_sign(side)
    r_thigh = _rz(s * angles.hip_z) @ _rx(s * angles.hip_x) @ _ry(angles.hip_y)
    knee = r_thigh @ np.array([0.0, 0.0, -geom.upper])
    return knee + r_thigh @ _ry(angles.knee) @ np.array([0.0, 0.0, -geom.lower])


def leg_ik(
    side: str,
    ankle: np.ndarray,
    foot_pitch: float = 0.0,
    hip_z: float = 0.0,
    geom: LegGeometry = LegGeometry(),
) -> LegAngles:
    """Joint angles that put the ankle at ``ankle`` (relative to the hip centre, torso frame).

    ``foot_pitch`` is the sole's pitch in the leg plane relative to the torso (> 0 toes
    down), ``hip_z`` the leg's yaw. Raises ``ValueError`` if the target is out of reach
    (farther than the straight leg or closer than the fully folded knee): the caller must
    plan reachable targets, nothing is clipped silently.
    """
    if type(ankle) is tuple and len(ankle) == 3:  # the controller's per-step call
        p0, p1, p2 = (float(v) for v in ankle)
    else:
        arr = np.asarray(ankle, dtype=float)
        if arr.shape != (3,):
            raise ValueError(f"ankle target must be a finite 3-vector, got {ankle}")
        p0, p1, p2 = arr.tolist()
    if not (math.isfinite(p0) and math.isfinite(p1) and math.isfinite(p2)):
        raise ValueError(f"ankle target must be a finite 3-vector, got {ankle}")
    p = (p0, p1, p2)
    s = side_sign(side)
    # Scalar math from here on: this runs twice per control step in the gait controller.
    if hip_z:
        c, sn = math.cos(-s * hip_z), math.sin(-s * hip_z)
        qx, qy, qz = c * p0 - sn * p1, sn * p0 + c * p1, p2
    else:
        qx, qy, qz = p0, p1, p2
    if qz >= 0:
        raise ValueError(f"ankle target {p} is not below the hip")
    roll = math.atan2(qy, -qz)
    # rotated by -roll about x into the leg plane: y' = 0, z' = -sqrt(qy^2 + qz^2)
    x, z = qx, -math.hypot(qy, qz)
    l1, l2 = geom.upper, geom.lower
    dist2 = x * x + z * z
    c_knee = (dist2 - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    if c_knee > 1.0 + 1e-12 or c_knee < -1.0:
        raise ValueError(
            f"ankle target {p} at {math.sqrt(dist2):.4f} m from the {side} hip is out of reach "
            f"({abs(l1 - l2):.3f}..{l1 + l2:.3f} m)"
        )
    knee = math.acos(min(c_knee, 1.0))
    alpha = math.atan2(-x, -z)
    beta = math.atan2(l2 * math.sin(knee), l1 + l2 * math.cos(knee))
    hip_y = alpha - beta
    return LegAngles(hip_z=float(hip_z), hip_x=s * roll, hip_y=hip_y, knee=knee,
                     ankle_y=float(foot_pitch) - hip_y - knee)


def clamp_to_workspace(ankle: tuple[float, float, float], geom: LegGeometry = LegGeometry(),
                       reach_fraction: float = P.WALK_IK_WORKSPACE.value[0],
                       min_depth: float = P.WALK_IK_WORKSPACE.value[1],
                       ) -> tuple[tuple[float, float, float], bool]:
    """The nearest ankle target :func:`leg_ik` can solve, and whether it had to move.

    The ankle must lie below the hip (the roll ``atan2(p_y, -p_z)`` puts the leg plane
    through the ankle only for ``p_z < 0``) and in the shell
    ``|l1 - l2| <= |p| <= reach_fraction (l1 + l2)`` (relative to the hip centre, torso
    frame). A target with ``p_z > -min_depth`` is first lowered to ``p_z = -min_depth``
    (x, y kept), then the vector is scaled radially into the shell, which keeps ``p_z < 0``.
    Both steps are the identity for a target that needs neither, which is returned
    unchanged with ``False``.

    Controllers call this for targets computed from a measured attitude, which can point
    anywhere when the torso is knocked far over; the caller reports the clamp (nothing is
    clipped silently) and the fall test ends the episode if the robot is going down.
    """
    if not (0 < reach_fraction <= 1 and 0 < min_depth < reach_fraction * geom.reach):
        raise ValueError(f"need 0 < reach_fraction <= 1 and 0 < min_depth < reach; got "
                         f"{reach_fraction}, {min_depth}")
    px, py, pz = ankle
    if not (math.isfinite(px) and math.isfinite(py) and math.isfinite(pz)):
        raise ValueError(f"ankle target must be finite, got {ankle}")
    clamped = False
    if pz > -min_depth:
        pz, clamped = -min_depth, True
    n = math.sqrt(px * px + py * py + pz * pz)
    far, near = reach_fraction * geom.reach, abs(geom.upper - geom.lower)
    if n > far or n < near:
        scale = (far if n > far else near) / n
        px, py, pz = px * scale, py * scale, pz * scale
        clamped = True
    return (px, py, pz), clamped


def leg_jacobian(side: str, angles: LegAngles, geom: LegGeometry = LegGeometry()) -> np.ndarray:
    """d(ankle position)/d(hip_z, hip_x, hip_y, knee), 3x4 [m/rad], analytic.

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
