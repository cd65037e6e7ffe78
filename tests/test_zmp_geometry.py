"""COP, support polygon and signed margin on plain arrays."""

from __future__ import annotations

import numpy as np
import pytest

from tulip_gym.control import zmp as Z


def test_cop_is_force_weighted_mean() -> None:
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 2.0]])
    assert Z.cop(pts, np.array([1.0, 1.0, 2.0])) == pytest.approx([0.25, 1.0])
    assert Z.cop(pts, np.array([0.0, 3.0, 0.0])) == pytest.approx([1.0, 0.0])
    with pytest.raises(ValueError):
        Z.cop(pts, np.array([0.0, 0.0, 0.0]))
    with pytest.raises(ValueError):
        Z.cop(pts, np.array([1.0, -1.0, 1.0]))


def test_hull_and_margin_two_feet() -> None:
    left = Z.sole_corners_xy([0.0, 0.1, 0.0], np.eye(3).ravel(), [0.09, 0.065, 0.005])
    right = Z.sole_corners_xy([0.2, -0.1, 0.0], np.eye(3).ravel(), [0.09, 0.065, 0.005])
    hull = Z.convex_hull_xy(left + right + left[:2])  # repeated points are fine
    assert len(hull) == 6
    # a point between the feet is inside the double-support polygon
    assert Z.polygon_margin_xy(0.1, 0.0, hull) > 0
    # on one foot alone it is outside, by the distance to that sole's edge
    one = Z.convex_hull_xy(left)
    assert Z.polygon_margin_xy(0.0, 0.1, one) == pytest.approx(0.065)
    assert Z.polygon_margin_xy(0.0, 0.0, one) == pytest.approx(-0.035)
    assert Z.polygon_margin_xy(0.19, 0.265, one) == pytest.approx(-np.hypot(0.1, 0.1))


def test_rotated_sole_corners() -> None:
    c, s = np.cos(0.3), np.sin(0.3)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    corners = Z.sole_corners_xy([0.0, 0.0, 0.0], rot.ravel(), [0.09, 0.065, 0.005])
    assert np.linalg.norm(corners, axis=1) == pytest.approx([np.hypot(0.09, 0.065)] * 4)
    hull = Z.convex_hull_xy(corners)
    assert Z.polygon_margin_xy(0.0, 0.0, hull) == pytest.approx(0.065)


def test_degenerate_polygon_raises() -> None:
    with pytest.raises(ValueError):
        Z.convex_hull_xy([[0.0, 0.0], [1.0, 1.0]])


def test_support_polygon_of_one_sole_is_its_rectangle_counter_clockwise() -> None:
    """Whatever order the corners come in (a sole seen upside down reverses them), one sole's
    polygon is its rectangle, counter-clockwise: the same as the hull of its corners."""
    corners = Z.sole_corners_xy([0.3, -0.2, 0.0], np.eye(3).ravel(), [0.09, 0.065, 0.005])
    for order in (corners, corners[::-1]):
        poly = Z.support_polygon_xy([order])
        area2 = sum(ax * by - bx * ay for (ax, ay), (bx, by) in zip(poly, poly[1:] + poly[:1]))
        assert area2 == pytest.approx(2 * 0.18 * 0.13)  # positive: counter-clockwise
        assert set(poly) == set(Z.convex_hull_xy(order))
    both = Z.support_polygon_xy([corners, Z.sole_corners_xy([0.5, 0.0, 0.0], np.eye(3).ravel(),
                                                            [0.09, 0.065, 0.005])])
    assert Z.polygon_margin_xy(0.4, -0.1, both) > 0  # between the feet: inside


def test_foot_point_world() -> None:
    c, s = np.cos(0.4), np.sin(0.4)
    rot = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])  # pitched foot
    center = np.array([1.0, 2.0, 0.3])
    x, y = Z.foot_point_world(center, rot.ravel(), 0.05, -0.02, 0.04)
    expected = center + rot @ np.array([0.05, -0.02, -0.04])
    assert (x, y) == pytest.approx(tuple(expected[:2]), abs=1e-15)
