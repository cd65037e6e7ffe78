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
corners of the feet in contact; :func:`polygon_margin_xy` is the signed distance of a point
to its boundary (> 0 inside), :func:`support_margin_xy` that of the two feet with a
loaded-foot mask.

Everything here is plain math (no simulator) in array operations over any leading axes (a
batch of envs, the two feet): the vectors on the last axis, a single foot or point is the
same call on ``(3,)`` / ``(2,)`` arrays, so the walk task measures every env's two feet in
one call. :mod:`tulip_gym.envs.contacts` reads the MuJoCo contacts and sole geoms.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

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
    "polygon_margin_xy",
    "support_margin_xy",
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


def normal_force(force: np.ndarray, foot: FootGeometry = FOOT) -> np.ndarray:
    """Normal ground force on the foot from the ankle force sensor ``(..., 3)``:
    ``m_f g - F_az`` [N], ``(...)``."""
    return foot.mass * foot.gravity - np.asarray(force, dtype=float)[..., 2]


def ankle_zmp_xy(force: np.ndarray, torque: np.ndarray, foot: FootGeometry = FOOT,
                 min_force: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """ZMP (x, y) in the foot frame relative to the point under the ankle, eq. 8 [m].

    ``force``/``torque``: the parent-on-foot wrench at the ankle (the sensors), foot frame,
    ``(..., 3)`` each; returns x and y, ``(...)`` each, NaN where the foot carries less than
    ``min_force`` (no ZMP without load)."""
    f, t = np.asarray(force, dtype=float), np.asarray(torque, dtype=float)
    fn = normal_force(f, foot)
    loaded = fn >= min_force  # False for NaN too
    fn = np.where(loaded, fn, 1.0)
    ha = foot.ankle_height
    wg = foot.mass * foot.gravity
    gx, gy, _ = foot.com
    # eq. 8 with the ankle at p_a = (0, 0, h_a)
    zx = (t[..., 1] + f[..., 0] * ha + wg * gx) / fn
    zy = (-t[..., 0] + f[..., 1] * ha + wg * gy) / fn
    return np.where(loaded, zx, np.nan), np.where(loaded, zy, np.nan)


def foot_point_world(center: np.ndarray, rotation: np.ndarray, x: np.ndarray, y: np.ndarray,
                     depth: float) -> tuple[np.ndarray, np.ndarray]:
    """World (x, y) of the point (x, y, -depth) of a frame at ``center`` ``(..., 3)`` with
    ``rotation`` ``(..., 9)`` (row-major): ``c + R (x, y, -depth)``; e.g. a foot-frame ZMP on
    the sole plane, ``depth`` = the ankle height below the ankle site."""
    c, r = np.asarray(center, dtype=float), np.asarray(rotation, dtype=float)
    return (c[..., 0] + r[..., 0] * x + r[..., 1] * y - r[..., 2] * depth,
            c[..., 1] + r[..., 3] * x + r[..., 4] * y - r[..., 5] * depth)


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


#: the sole corners' signs (+-a, +-b), in order around the sole
_CORNER_SIGNS = (np.array([1.0, -1.0, -1.0, 1.0]), np.array([1.0, 1.0, -1.0, -1.0]))


def sole_corners_xy(center: np.ndarray, rotation: np.ndarray, half_size: np.ndarray) -> np.ndarray:
    """The 4 bottom corners (x, y) of a box sole in the world, ``center + R (+-a, +-b, -c)``
    (``center`` ``(..., 3)``, ``rotation`` ``(..., 9)`` row-major, ``half_size`` (a, b, c)
    ``(..., 3)``), in order around the sole: ``(..., 4, 2)``."""
    c, r, h = np.asarray(center, dtype=float), np.asarray(rotation, dtype=float), np.asarray(half_size, dtype=float)
    sa, sb = _CORNER_SIGNS
    x0 = (c[..., 0] - r[..., 2] * h[..., 2])[..., None]
    y0 = (c[..., 1] - r[..., 5] * h[..., 2])[..., None]
    a, b = h[..., 0:1], h[..., 1:2]
    x = x0 + r[..., 0:1] * sa * a + r[..., 1:2] * sb * b
    y = y0 + r[..., 3:4] * sa * a + r[..., 4:5] * sb * b
    return np.stack([x, y], axis=-1)


def convex_hull_xy(points: Sequence[Sequence[float]]) -> list[tuple[float, float]]:
    """Convex hull (counter-clockwise, no repeated point) of 2D points, Andrew's monotone
    chain, as a list of vertices (to draw a contact polygon); raises when fewer than 3
    distinct points are given."""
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


@lru_cache(maxsize=8)
def _ordered_pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(i, j) of every ordered pair of n points, i != j."""
    i, j = np.nonzero(~np.eye(n, dtype=bool))
    return i, j


#: [m^2] how far right of a segment (as the cross product |e| d) a point may be and still count
#: as on it: keeps hull edges through collinear corners (two feet side by side) whatever rounds
HULL_TOLERANCE = 1e-12


def polygon_margin_xy(point: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Signed distance from ``point`` ``(..., 2)`` to the boundary of the convex hull of
    ``points`` ``(..., n, 2)``: positive inside, negative outside [m], ``(...)``; NaN for a
    non-finite point. Repeated points are fine; for points on one line (no inside) it is
    minus the distance to their segment.

    Without building the hull: the segment from point i to point j (i != j) is a
    counter-clockwise hull edge when no point lies right of it,
    ``(p_j - p_i) x (p_k - p_i) >= 0`` for every k (:func:`_edges_margin` then takes the
    edges). Every array is ``(..., n (n - 1), n)`` at most: a fixed size per row, as the
    batched envs need."""
    pts = np.asarray(points, dtype=float)
    z = np.asarray(point, dtype=float)
    lead = z.shape[:-1]
    pts = np.reshape(pts, (-1, *pts.shape[-2:]))
    i, j = _ordered_pairs(pts.shape[-2])
    start = pts[:, i]  # (R, m, 2)
    e = pts[:, j] - start
    d = pts[:, None] - start[:, :, None]  # every point from every segment's start, (R, m, n, 2)
    ex, ey = e[..., 0], e[..., 1]
    cross = ex[..., None] * d[..., 1] - ey[..., None] * d[..., 0]
    edge = (cross >= -HULL_TOLERANCE).all(-1) & ((ex * ex + ey * ey) > 0)
    margin = _edges_margin(np.reshape(z, (-1, 2)), start[..., 0], start[..., 1], ex, ey, edge)
    return np.reshape(margin, lead)


def _edges_margin(point: np.ndarray, ax: np.ndarray, ay: np.ndarray, ex: np.ndarray, ey: np.ndarray,
                  edge: np.ndarray | None) -> np.ndarray:
    """Signed distance from ``point`` ``(R, 2)`` to the convex polygon whose
    counter-clockwise edges start at (ax, ay) with direction (ex, ey), ``(R, m)`` each (only
    those of ``edge``, or all when None), ``(R,)``: inside (every inward distance
    ``(e x (z - a)) / |e|`` >= 0) the smallest one, outside minus the distance to the nearest
    edge segment (computed for the rows outside only); NaN for a non-finite point."""
    len2 = ex * ex + ey * ey
    if edge is not None:
        len2 = np.where(edge, len2, 1.0)
    px, py = point[:, 0:1], point[:, 1:2]
    # inward normal of a counter-clockwise edge is (-ey, ex)
    inward = (ex * (py - ay) - ey * (px - ax)) / np.sqrt(len2)
    if edge is not None:
        inward = np.where(edge, inward, np.inf)
    margin = inward.min(-1)
    outside = ~(margin >= 0)  # NaN too
    if outside.any():
        r = np.flatnonzero(outside)
        qx, qy, bx, by, fx, fy, l2 = px[r], py[r], ax[r], ay[r], ex[r], ey[r], len2[r]
        t = np.minimum(1.0, np.maximum(0.0, ((qx - bx) * fx + (qy - by) * fy) / l2))
        dist = np.hypot(bx + t * fx - qx, by + t * fy - qy)
        if edge is not None:
            dist = np.where(edge[r], dist, np.inf)
        away = np.zeros(margin.shape)
        away[r] = dist.min(-1)
        margin = np.where(outside, -away, margin)
    return np.where(np.isfinite(point[:, 0]) & np.isfinite(point[:, 1]), margin, np.nan)


_NEXT_CORNER = np.array([1, 2, 3, 0])


def support_margin_xy(point: np.ndarray, corners: np.ndarray, loaded: np.ndarray) -> np.ndarray:
    """:func:`polygon_margin_xy` of ``point`` ``(B, 2)`` in the support polygon of the loaded
    feet, ``(B,)``: ``corners`` ``(B, 2, 4, 2)`` the two soles' corners in order around
    each sole (:func:`sole_corners_xy`), ``loaded`` ``(B, 2)`` which feet carry load; NaN
    where none does.

    One loaded sole is its own quadrilateral: its 4 edges, turned counter-clockwise where
    the corners run clockwise (a sole seen from below); two are the hull of all 8 corners
    (:func:`polygon_margin_xy`, for those rows only: its edge test is the costly part)."""
    c = np.asarray(corners, dtype=float)
    both = loaded[:, 0] & loaded[:, 1]
    sole = np.where(loaded[:, 0, None, None], c[:, 0], c[:, 1])  # (B, 4, 2)
    ax, ay = sole[..., 0], sole[..., 1]
    ex, ey = sole[:, _NEXT_CORNER, 0] - ax, sole[:, _NEXT_CORNER, 1] - ay
    ccw = (ex[:, 0] * ey[:, 1] - ey[:, 0] * ex[:, 1] > 0)[:, None]
    # clockwise: the edges run from corner k + 1 to corner k
    bx, by = np.where(ccw, ax, ax + ex), np.where(ccw, ay, ay + ey)
    margin = _edges_margin(point, bx, by, np.where(ccw, ex, ax - bx), np.where(ccw, ey, ay - by), None)
    if both.any():
        rows = np.flatnonzero(both)
        double = np.zeros(margin.shape)
        double[rows] = polygon_margin_xy(point[rows], np.reshape(c[rows], (len(rows), 8, 2)))
        margin = np.where(both, double, margin)
    return np.where(loaded[:, 0] | loaded[:, 1], margin, np.nan)


def unbalanced_moment(zmp: np.ndarray, cop_point: np.ndarray, fn: float) -> np.ndarray:
    """Eq. 10: ``M_u = -F_N (P_z - P_c)`` (x, y) [N m]; zero while the ZMP is the COP."""
    return -float(fn) * (np.asarray(zmp, dtype=float)[:2] - np.asarray(cop_point, dtype=float)[:2])
