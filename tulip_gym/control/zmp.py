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

Everything here takes arrays, so it is testable without a simulator; :func:`contact_cop` and
:func:`sole_corners_world` read a MuJoCo model/data for convenience.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from tulip_gym.robot import params as P

__all__ = [
    "FootGeometry",
    "ankle_zmp",
    "ankle_zmp_xy",
    "normal_force",
    "cop",
    "contact_cop",
    "sole_corners",
    "sole_corners_xy",
    "sole_corners_world",
    "convex_hull",
    "convex_hull_xy",
    "polygon_margin",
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

    @property
    def x_bounds(self) -> tuple[float, float]:
        """ZMP x range under the foot relative to the ankle: (-heel, toe) = (-0.05, 0.13) m."""
        return (-self.heel_to_ankle, self.length - self.heel_to_ankle)


FOOT = FootGeometry()


def normal_force(force: np.ndarray, foot: FootGeometry = FOOT) -> float:
    """Normal ground force on the foot from the ankle force sensor: ``m_f g - F_az`` [N]."""
    return float(foot.mass * foot.gravity - force[2])  # indexing only: per-step hot path


def ankle_zmp(force: np.ndarray, torque: np.ndarray, foot: FootGeometry = FOOT,
              min_force: float = 1e-6) -> np.ndarray:
    """ZMP (x, y) in the foot frame relative to the point under the ankle, eq. 8 [m].

    ``force``/``torque``: the parent-on-foot wrench at the ankle (the sensors), foot frame.
    Returns NaNs when the foot carries less than ``min_force`` (no ZMP without load).
    """
    f = np.asarray(force, dtype=float)
    m = np.asarray(torque, dtype=float)
    if f.shape != (3,) or m.shape != (3,):
        raise ValueError(f"force and torque must be 3-vectors, got {f.shape}, {m.shape}")
    return np.array(ankle_zmp_xy(f.tolist(), m.tolist(), foot, min_force))


def ankle_zmp_xy(force: Sequence[float], torque: Sequence[float], foot: FootGeometry = FOOT,
                 min_force: float = 1e-6) -> tuple[float, float]:
    """:func:`ankle_zmp` on plain floats (3 + 3, unchecked), as a tuple: the per-step form
    for the controller and the environment, where numpy's per-call cost would dominate."""
    fn = normal_force(force, foot)
    if not fn >= min_force:  # also NaN
        return (math.nan, math.nan)
    ha = foot.ankle_height
    wg = foot.mass * foot.gravity
    gx, gy, _ = foot.com
    # eq. 8 with the ankle at p_a = (0, 0, h_a)
    return ((torque[1] + force[0] * ha + wg * gx) / fn, (-torque[0] + force[1] * ha + wg * gy) / fn)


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


def contact_cop(model: mujoco.MjModel, data: mujoco.MjData, geoms: list[int],
                floor: int) -> tuple[np.ndarray, float]:
    """World COP (x, y, z) and total normal force of the contacts between ``geoms`` and
    ``floor``. Returns ``(nan, 0)`` when there is none."""
    pts, fns = [], []
    wrench = np.zeros(6)
    gset = set(int(g) for g in geoms)
    for i in range(data.ncon):
        c = data.contact[i]
        pair = {int(c.geom1), int(c.geom2)}
        if floor in pair and pair & gset:
            mujoco.mj_contactForce(model, data, i, wrench)
            pts.append(c.pos.copy())
            fns.append(max(wrench[0], 0.0))  # normal along the contact frame's first axis
    if not fns or sum(fns) <= 0:
        return np.full(3, np.nan), 0.0
    return cop(np.array(pts), np.array(fns)), float(sum(fns))


def sole_corners(center: np.ndarray, rotation: np.ndarray, half_size: np.ndarray) -> np.ndarray:
    """The 4 bottom corners (x, y) of a box sole in the world: ``center + R (+-a, +-b, -c)``."""
    r = np.asarray(rotation, dtype=float).reshape(9).tolist()
    return np.array(sole_corners_xy(np.asarray(center, dtype=float).tolist(), r,
                                    np.asarray(half_size, dtype=float).tolist()))


def sole_corners_xy(center: Sequence[float], rotation: Sequence[float],
                    half_size: Sequence[float]) -> list[tuple[float, float]]:
    """:func:`sole_corners` on plain floats (``rotation`` row-major, 9), as (x, y) tuples."""
    a, b, c = half_size[0], half_size[1], half_size[2]
    r00, r01, r02, r10, r11, r12 = rotation[0], rotation[1], rotation[2], rotation[3], rotation[4], rotation[5]
    x0, y0 = center[0] - r02 * c, center[1] - r12 * c
    return [(x0 + r00 * sa * a + r01 * sb * b, y0 + r10 * sa * a + r11 * sb * b)
            for sa, sb in ((1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0))]


def sole_corners_world(model: mujoco.MjModel, data: mujoco.MjData, geom: int) -> np.ndarray:
    """World corners (x, y) of a box sole geom."""
    return sole_corners(data.geom_xpos[geom], data.geom_xmat[geom], model.geom_size[geom])


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Convex hull (counter-clockwise, no repeated point) of 2D points; Andrew's monotone chain."""
    return np.array(convex_hull_xy(np.asarray(points, dtype=float).reshape(-1, 2).tolist()))


def convex_hull_xy(points: Sequence[Sequence[float]]) -> list[tuple[float, float]]:
    """:func:`convex_hull` on plain (x, y) pairs, as a list of tuples.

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


def polygon_margin(point: np.ndarray, hull: np.ndarray) -> float:
    """Signed distance from ``point`` to the boundary of the convex polygon ``hull``
    (counter-clockwise vertices): positive inside, negative outside [m]."""
    h = np.asarray(hull, dtype=float)
    if h.ndim != 2 or h.shape[1] != 2 or len(h) < 3:
        raise ValueError("hull must be n >= 3 counter-clockwise 2D vertices")
    px, py = (float(v) for v in np.asarray(point, dtype=float)[:2])
    return polygon_margin_xy(px, py, h.tolist())


def polygon_margin_xy(px: float, py: float, verts: Sequence[Sequence[float]]) -> float:
    """:func:`polygon_margin` on plain floats (``verts`` as from :func:`convex_hull_xy`)."""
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
