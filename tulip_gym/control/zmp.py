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

from dataclasses import dataclass

import mujoco
import numpy as np

from tulip_gym.robot import params as P

__all__ = [
    "FootGeometry",
    "ankle_zmp",
    "normal_force",
    "cop",
    "contact_cop",
    "sole_corners",
    "sole_corners_world",
    "convex_hull",
    "polygon_margin",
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
    return float(foot.mass * foot.gravity - np.asarray(force, dtype=float)[2])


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
    fn = normal_force(f, foot)
    if fn < min_force:
        return np.array([np.nan, np.nan])
    pa = np.array([0.0, 0.0, foot.ankle_height])
    pg = np.asarray(foot.com, dtype=float)
    wg = foot.mass * foot.gravity
    x = (m[1] + f[0] * pa[2] - f[2] * pa[0] + wg * pg[0]) / fn
    y = (-m[0] + f[1] * pa[2] - f[2] * pa[1] + wg * pg[1]) / fn
    return np.array([x, y])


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
    r = np.asarray(rotation, dtype=float).reshape(3, 3)
    a, b, c = np.asarray(half_size, dtype=float)
    local = np.array([[a, b, -c], [-a, b, -c], [-a, -b, -c], [a, -b, -c]])
    return (np.asarray(center, dtype=float) + local @ r.T)[:, :2]


def sole_corners_world(model: mujoco.MjModel, data: mujoco.MjData, geom: int) -> np.ndarray:
    """World corners (x, y) of a box sole geom."""
    return sole_corners(data.geom_xpos[geom], data.geom_xmat[geom], model.geom_size[geom])


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Convex hull (counter-clockwise, no repeated point) of 2D points; Andrew's monotone chain.

    Plain Python on tuples: a support polygon has at most 8 corners, where numpy's per-call
    overhead would dominate (this runs every control step)."""
    pts = sorted(set(map(tuple, np.asarray(points, dtype=float).reshape(-1, 2).tolist())))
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
    return np.array(lower[:-1] + upper[:-1])


def polygon_margin(point: np.ndarray, hull: np.ndarray) -> float:
    """Signed distance from ``point`` to the boundary of the convex polygon ``hull``
    (counter-clockwise vertices): positive inside, negative outside [m]."""
    h = np.asarray(hull, dtype=float)
    if h.ndim != 2 or h.shape[1] != 2 or len(h) < 3:
        raise ValueError("hull must be n >= 3 counter-clockwise 2D vertices")
    px, py = (float(v) for v in np.asarray(point, dtype=float)[:2])
    if not (math.isfinite(px) and math.isfinite(py)):
        return float("nan")
    verts = h.tolist()
    inside_min, outside_min = math.inf, math.inf
    for (ax, ay), (bx, by) in zip(verts, verts[1:] + verts[:1]):
        ex, ey = bx - ax, by - ay
        length2 = ex * ex + ey * ey
        # inward normal of a counter-clockwise edge is (-ey, ex)
        inside_min = min(inside_min, (ex * (py - ay) - ey * (px - ax)) / math.sqrt(length2))
        t = min(1.0, max(0.0, ((px - ax) * ex + (py - ay) * ey) / length2))
        outside_min = min(outside_min, math.hypot(ax + t * ex - px, ay + t * ey - py))
    return inside_min if inside_min >= 0 else -outside_min


def unbalanced_moment(zmp: np.ndarray, cop_point: np.ndarray, fn: float) -> np.ndarray:
    """Eq. 10: ``M_u = -F_N (P_z - P_c)`` (x, y) [N m]; zero while the ZMP is the COP."""
    return -float(fn) * (np.asarray(zmp, dtype=float)[:2] - np.asarray(cop_point, dtype=float)[:2])
