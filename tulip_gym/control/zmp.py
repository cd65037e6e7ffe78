"""Zero moment point, centre of pressure, support polygon and unbalanced moment (ch. 4 §II-B).

Frames and signs. ``{side}_ankle_force`` / ``{side}_ankle_torque`` are MuJoCo force/torque
sensors at the site ``{side}_ankle`` on the foot body (its origin is the ankle joint). They
give the wrench the parent (the shank, through the ankle joints and springs) exerts on the
foot, in the site frame, the torque about the site (checked in ``tests/test_zmp_*``): with the
robot standing, ``F_z < 0`` (the leg pushes the foot down). That is the thesis' body wrench
``W^a = (M_a, F_a)`` acting on the foot.

Eq. 8 follows from the foot's quasi-static balance ``W^a + W^g + W^c = 0`` with the ground
wrench ``W^c`` having no moment about x and y at the ZMP ``P_z``. In the foot frame f (axes of
the foot, origin on the sole plane below the ankle, so the ankle is at ``p_a = (0, 0, h_a)``
and the foot's COM at ``p_g``)::

    F_N   = m_f g - F_az                                     (normal ground force)
    zmp_x = ( M_ay + F_ax p_az - F_az p_ax + m_f g p_gx) / F_N
    zmp_y = (-M_ax + F_ay p_az - F_az p_ay + m_f g p_gy) / F_N                       (eq. 8)

The ZMP computed this way is Vukobratovic's fictitious ZMP (Goswami's FRI): it may lie
outside the support polygon, where the COP cannot follow it; the difference gives the
unbalanced moment ``M_u = -F_N (P_z - P_c)`` (eq. 10).

The COP is the force-weighted mean of the contact points (eq. after 9),
``P_c = sum F_Nk P_k / sum F_Nk``. The support polygon is the convex hull of the sole
corners of the feet in contact; :func:`polygon_margin` is the signed distance of a point
to its boundary (> 0 inside).

Everything here is plain math on floats and sequences (no simulator; one implementation of
each function, written for the per-step hot path where numpy's per-call cost would
dominate); :mod:`tulip_gym.envs.contacts` reads the MuJoCo contacts and sole geoms.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from tulip_gym.robot import params as P

__all__ = [
    "FootGeometry",
    "ankle_zmp_xy",
    "normal_force",
    "foot_point_world",
    "cop",
    "sole_corners_xy",
    "convex_hull_xy",
    "support_polygon_xy",
    "polygon_margin_xy",
    "unbalanced_moment",
]


@dataclass(frozen=True)
class FootGeometry:
    """The foot as eq. 8 needs it: ankle height over the sole, foot COM and mass, gravity."""

    ankle_height: float = P.ANKLE_HEIGHT.value
    com: tuple[float, float, float] = (
        P.FOOT_SIZE.value[0] / 2 - P.HEEL_TO_ANKLE.value, 0.0, P.ANKLE_HEIGHT.value / 2)
    mass: float = P.BODY_MASS.value["foot"]
    gravity: float = P.GRAVITY.value
    length: float = P.FOOT_SIZE.value[0]
    width: float = P.FOOT_SIZE.value[1]
    heel_to_ankle: float = P.HEEL_TO_ANKLE.value

    def __post_init__(self) -> None:
        if self.ankle_height <= 0 or self.mass < 0 or self.gravity <= 0:
            raise ValueError("FootGeometry needs ankle_height > 0, mass >= 0, gravity > 0")


FOOT = FootGeometry()


def normal_force(force: np.ndarray, foot: FootGeometry = FOOT) -> float:
    """Normal ground force on the foot from the ankle force sensor: ``m_f g - F_az`` [N]."""
    return float(foot.mass * foot.gravity - force[2])  # indexing only: per-step hot path


def ankle_zmp_xy(force: Sequence[float], torque: Sequence[float], foot: FootGeometry = FOOT,
                 min_force: float = 1e-6) -> tuple[float, float]:
    """ZMP (x, y) in the foot frame relative to the point under the ankle, eq. 8 [m].

    ``force``/``torque``: the parent-on-foot wrench at the ankle (the sensors, 3 + 3 floats),
    foot frame. Returns NaNs when the foot carries less than ``min_force`` (no ZMP without
    load)."""
    fn = normal_force(force, foot)
    if not fn >= min_force:  # also NaN
        return (math.nan, math.nan)
    ha = foot.ankle_height
    wg = foot.mass * foot.gravity
    gx, gy, _ = foot.com
    # eq. 8 with the ankle at p_a = (0, 0, h_a)
    return ((torque[1] + force[0] * ha + wg * gx) / fn, (-torque[0] + force[1] * ha + wg * gy) / fn)


def foot_point_world(center: Sequence[float], rotation: Sequence[float], x: float, y: float,
                     depth: float) -> tuple[float, float]:
    """World (x, y) of the point (x, y, -depth) of a frame at ``center`` with ``rotation``
    (row-major 9): ``c + R (x, y, -depth)``; e.g. a foot-frame ZMP on the sole plane, ``depth``
    = the ankle height below the ankle site."""
    r, c = rotation, center
    return (c[0] + r[0] * x + r[1] * y - r[2] * depth, c[1] + r[3] * x + r[4] * y - r[5] * depth)


def cop(points: np.ndarray, normal_forces: np.ndarray) -> np.ndarray:
    """Centre of pressure: ``sum F_k P_k / sum F_k`` of contact points (n x 2 or n x 3)."""
    pts = np.asarray(points, dtype=float)
    fn = np.asarray(normal_forces, dtype=float)
    if pts.ndim != 2 or len(pts) != len(fn) or len(fn) == 0:
        raise ValueError(f"need n points (n x d) and n forces, got {pts.shape}, {fn.shape}")
    if np.any(fn < 0):
        raise ValueError("normal contact forces must be >= 0")
    total = fn.sum()
    if total <= 0:
        raise ValueError("no normal force: the COP is undefined")
    return (fn[:, None] * pts).sum(axis=0) / total


def sole_corners_xy(center: Sequence[float], rotation: Sequence[float],
                    half_size: Sequence[float]) -> list[tuple[float, float]]:
    """The 4 bottom corners (x, y) of a box sole in the world, ``center + R (+-a, +-b, -c)``
    (``rotation`` row-major, 9; ``half_size`` (a, b, c)), in order around the sole."""
    a, b, c = half_size[0], half_size[1], half_size[2]
    r00, r01, r02, r10, r11, r12 = rotation[0], rotation[1], rotation[2], rotation[3], rotation[4], rotation[5]
    x0, y0 = center[0] - r02 * c, center[1] - r12 * c
    return [(x0 + r00 * sa * a + r01 * sb * b, y0 + r10 * sa * a + r11 * sb * b)
            for sa, sb in ((1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0))]


def convex_hull_xy(points: Sequence[Sequence[float]]) -> list[tuple[float, float]]:
    """Convex hull (counter-clockwise, no repeated point) of 2D points, Andrew's monotone
    chain; raises when fewer than 3 distinct points are given.

    Plain Python: a support polygon has at most 8 corners, where numpy's per-call overhead
    would dominate (this runs every control step)."""
    pts = sorted(set(map(tuple, points)))
    if len(pts) < 3:
        raise ValueError(f"a support polygon needs at least 3 distinct points, got {len(pts)}")

    def cross(o: tuple, a: tuple, b: tuple) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[tuple] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


def support_polygon_xy(soles: Sequence[Sequence[tuple[float, float]]]) -> list[tuple[float, float]]:
    """The support polygon (counter-clockwise) of the loaded soles' corners (from
    :func:`sole_corners_xy`): one sole is its own rectangle (made counter-clockwise, no hull
    needed), several the convex hull of all their corners."""
    if len(soles) == 1:
        corners = list(soles[0])
        (ax, ay), (bx, by), (cx, cy) = corners[:3]
        return corners if (bx - ax) * (cy - ay) - (by - ay) * (cx - ax) > 0 else corners[::-1]
    return convex_hull_xy([p for sole in soles for p in sole])


def polygon_margin_xy(px: float, py: float, verts: Sequence[Sequence[float]]) -> float:
    """Signed distance from (px, py) to the boundary of the convex polygon ``verts``
    (counter-clockwise, as from :func:`convex_hull_xy`): positive inside, negative outside [m];
    NaN for a non-finite point."""
    if not (math.isfinite(px) and math.isfinite(py)):
        return float("nan")
    verts = list(verts)
    edges = list(zip(verts, verts[1:] + verts[:1]))
    inside_min = math.inf
    for (ax, ay), (bx, by) in edges:
        ex, ey = bx - ax, by - ay
        # inward normal of a counter-clockwise edge is (-ey, ex)
        inside_min = min(inside_min, (ex * (py - ay) - ey * (px - ax)) / math.sqrt(ex * ex + ey * ey))
    if inside_min >= 0:
        return inside_min
    outside_min = math.inf  # outside: the distance to the nearest edge segment
    for (ax, ay), (bx, by) in edges:
        ex, ey = bx - ax, by - ay
        t = min(1.0, max(0.0, ((px - ax) * ex + (py - ay) * ey) / (ex * ex + ey * ey)))
        outside_min = min(outside_min, math.hypot(ax + t * ex - px, ay + t * ey - py))
    return -outside_min


def unbalanced_moment(zmp: np.ndarray, cop_point: np.ndarray, fn: float) -> np.ndarray:
    """Eq. 10: ``M_u = -F_N (P_z - P_c)`` (x, y) [N m]; zero while the ZMP is the COP."""
    return -float(fn) * (np.asarray(zmp, dtype=float)[:2] - np.asarray(cop_point, dtype=float)[:2])
