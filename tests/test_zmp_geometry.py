"""COP, sole corners, support polygon and signed margin, single and batched.

The margin functions are checked by hand-computed cases and against an independent
reference written here: Andrew's monotone-chain hull and the signed distance to its edges,
in plain Python (the per-step code builds no hull, it finds the hull edges by a test on
every pair of corners)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tulip_gym.control import zmp as Z

HALF = np.array([0.09, 0.065, 0.005])


def reference_margin(px: float, py: float, points: list[tuple[float, float]]) -> float:
    """Signed distance of (px, py) to the hull of ``points``: > 0 inside (plain Python)."""
    hull = Z.convex_hull_xy(points)
    edges = list(zip(hull, hull[1:] + hull[:1]))
    inside = min(((bx - ax) * (py - ay) - (by - ay) * (px - ax)) / math.hypot(bx - ax, by - ay)
                 for (ax, ay), (bx, by) in edges)
    if inside >= 0:
        return inside
    dist = []
    for (ax, ay), (bx, by) in edges:
        ex, ey = bx - ax, by - ay
        t = min(1.0, max(0.0, ((px - ax) * ex + (py - ay) * ey) / (ex * ex + ey * ey)))
        dist.append(math.hypot(ax + t * ex - px, ay + t * ey - py))
    return -min(dist)


def _rot(yaw: float, pitch: float = 0.0, roll: float = 0.0) -> np.ndarray:
    cy, sy, cp, sp, cr, sr = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def test_cop_is_force_weighted_mean() -> None:
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 2.0]])
    assert Z.cop(pts, np.array([1.0, 1.0, 2.0])) == pytest.approx([0.25, 1.0])
    assert Z.cop(pts, np.array([0.0, 3.0, 0.0])) == pytest.approx([1.0, 0.0])
    with pytest.raises(ValueError):
        Z.cop(pts, np.array([0.0, 0.0, 0.0]))
    with pytest.raises(ValueError):
        Z.cop(pts, np.array([1.0, -1.0, 1.0]))


def test_hull_and_margin_two_feet() -> None:
    left = Z.sole_corners_xy([0.0, 0.1, 0.0], np.eye(3).ravel(), HALF)
    right = Z.sole_corners_xy([0.2, -0.1, 0.0], np.eye(3).ravel(), HALF)
    assert len(Z.convex_hull_xy(np.concatenate([left, right, left[:2]]).tolist())) == 6  # repeats are fine
    both = np.concatenate([left, right, left[:2]])
    # a point between the feet is inside the double-support polygon
    assert Z.polygon_margin_xy(np.array([0.1, 0.0]), both) > 0
    # on one foot alone it is outside, by the distance to that sole's edge
    assert Z.polygon_margin_xy(np.array([0.0, 0.1]), left) == pytest.approx(0.065)
    assert Z.polygon_margin_xy(np.array([0.0, 0.0]), left) == pytest.approx(-0.035)
    assert Z.polygon_margin_xy(np.array([0.19, 0.265]), left) == pytest.approx(-np.hypot(0.1, 0.1))
    # the bridge edge of the two soles: from the left toe's outer corner (0.09, 0.165) to the
    # right toe's outer corner (0.29, -0.035); a point beyond it is outside by its distance
    a, b = np.array([0.09, 0.165]), np.array([0.29, -0.035])
    normal = np.array([1.0, 1.0]) / np.sqrt(2)  # outward normal of that edge
    p = (a + b) / 2 + 0.02 * normal
    assert Z.polygon_margin_xy(p, both) == pytest.approx(-0.02, abs=1e-12)
    assert np.isnan(Z.polygon_margin_xy(np.array([np.nan, 0.0]), left))


def test_rotated_sole_corners() -> None:
    rot = _rot(0.3)
    corners = Z.sole_corners_xy([0.0, 0.0, 0.0], rot.ravel(), HALF)
    assert np.linalg.norm(corners, axis=1) == pytest.approx([np.hypot(0.09, 0.065)] * 4)
    assert Z.polygon_margin_xy(np.zeros(2), corners) == pytest.approx(0.065)
    # a tilted sole: c + R (+-a, +-b, -c), by hand for one corner
    rot = _rot(0.2, 0.3, -0.1)
    center = np.array([0.1, -0.2, 0.05])
    corners = Z.sole_corners_xy(center, rot.ravel(), HALF)
    np.testing.assert_allclose(corners[2], (center + rot @ [-0.09, -0.065, -0.005])[:2], atol=1e-15)


def test_degenerate_polygons() -> None:
    with pytest.raises(ValueError):
        Z.convex_hull_xy([[0.0, 0.0], [1.0, 1.0]])
    # points on one line have no inside: minus the distance to their segment (0 on it)
    line = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 0.0]])
    assert Z.polygon_margin_xy(np.array([0.5, 0.2]), line) == pytest.approx(-0.2)
    assert Z.polygon_margin_xy(np.array([1.3, -0.4]), line) == pytest.approx(-0.5)
    assert Z.polygon_margin_xy(np.array([0.3, 0.0]), line) == 0.0


def test_support_margin_of_one_sole_is_its_rectangle_whatever_the_order() -> None:
    """One loaded sole: the margin in its rectangle, also with the corners clockwise (a sole
    seen from below reverses them); two loaded: the hull of both; none: NaN."""
    left = Z.sole_corners_xy([0.3, -0.2, 0.0], np.eye(3).ravel(), HALF)
    right = Z.sole_corners_xy([0.5, 0.0, 0.0], np.eye(3).ravel(), HALF)
    points = np.array([[0.3, -0.2], [0.35, -0.16], [0.4, -0.1], [0.2, -0.4], [0.6, 0.05]])
    for order in (left, left[::-1]):
        corners = np.broadcast_to(np.stack([order, right]), (len(points), 2, 4, 2))
        for loaded, feet in (((True, False), [order]), ((False, True), [right]), ((True, True), [order, right])):
            mask = np.broadcast_to(np.array(loaded), (len(points), 2))
            got = Z.support_margin_xy(points, corners, mask)
            want = [reference_margin(px, py, np.concatenate(feet).tolist()) for px, py in points]
            np.testing.assert_allclose(got, want, atol=1e-15)
        none = Z.support_margin_xy(points, corners, np.zeros((len(points), 2), dtype=bool))
        assert np.all(np.isnan(none))
    assert Z.support_margin_xy(points[2:3], np.stack([left, right])[None], np.array([[True, True]]))[0] > 0


def test_support_margin_matches_the_hull_reference_on_random_feet() -> None:
    """Random poses of two tilted soles, random points, random loads: the batched margin is
    the reference hull's (1e-12), and a row's value does not depend on its batch."""
    rng = np.random.default_rng(4)
    n = 400
    centers = rng.uniform(-0.3, 0.3, (n, 2, 3))
    rots = np.array([[_rot(*rng.uniform(-0.6, 0.6, 3)).ravel() for _ in range(2)] for _ in range(n)])
    corners = Z.sole_corners_xy(centers, rots, HALF)
    loaded = rng.uniform(size=(n, 2)) < 0.7
    points = rng.uniform(-0.5, 0.5, (n, 2))
    got = Z.support_margin_xy(points, corners, loaded)
    seen = set()
    for i in range(n):
        feet = [corners[i, k] for k in range(2) if loaded[i, k]]
        if not feet:
            assert np.isnan(got[i])
            continue
        want = reference_margin(*points[i], np.concatenate(feet).tolist())
        assert got[i] == pytest.approx(want, abs=1e-12), i
        seen.add((len(feet), want > 0))
        one = Z.support_margin_xy(points[i:i + 1], corners[i:i + 1], loaded[i:i + 1])
        assert one[0] == got[i]  # bitwise, alone or in the batch
    assert seen == {(1, True), (1, False), (2, True), (2, False)}


def test_foot_point_world() -> None:
    c, s = np.cos(0.4), np.sin(0.4)
    rot = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])  # pitched foot
    center = np.array([1.0, 2.0, 0.3])
    x, y = Z.foot_point_world(center, rot.ravel(), 0.05, -0.02, 0.04)
    expected = center + rot @ np.array([0.05, -0.02, -0.04])
    assert (x, y) == pytest.approx(tuple(expected[:2]), abs=1e-15)
    # a batch of frames and points: each row as alone
    centers = np.stack([center, center + 0.1])
    xs, ys = Z.foot_point_world(centers, np.stack([rot.ravel()] * 2), np.array([0.05, 0.0]), np.array([-0.02, 0.1]), 0.04)
    assert (xs[0], ys[0]) == (x, y)
    assert (xs[1], ys[1]) == pytest.approx(tuple((centers[1] + rot @ [0.0, 0.1, -0.04])[:2]), abs=1e-15)
