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
    left = Z.sole_corners(np.array([0.0, 0.1, 0.0]), np.eye(3), np.array([0.09, 0.065, 0.005]))
    right = Z.sole_corners(np.array([0.2, -0.1, 0.0]), np.eye(3), np.array([0.09, 0.065, 0.005]))
    hull = Z.convex_hull(np.vstack([left, right, left[:2]]))  # repeated points are fine
    assert len(hull) == 6
    # a point between the feet is inside the double-support polygon
    assert Z.polygon_margin(np.array([0.1, 0.0]), hull) > 0
    # on one foot alone it is outside, by the distance to that sole's edge
    one = Z.convex_hull(left)
    assert Z.polygon_margin(np.array([0.0, 0.1]), one) == pytest.approx(0.065)
    assert Z.polygon_margin(np.array([0.0, 0.0]), one) == pytest.approx(-0.035)
    assert Z.polygon_margin(np.array([0.19, 0.265]), one) == pytest.approx(-np.hypot(0.1, 0.1))


def test_rotated_sole_corners() -> None:
    c, s = np.cos(0.3), np.sin(0.3)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    corners = Z.sole_corners(np.zeros(3), rot, np.array([0.09, 0.065, 0.005]))
    assert np.linalg.norm(corners, axis=1) == pytest.approx([np.hypot(0.09, 0.065)] * 4)
    hull = Z.convex_hull(corners)
    assert Z.polygon_margin(np.zeros(2), hull) == pytest.approx(0.065)


def test_degenerate_polygon_raises() -> None:
    with pytest.raises(ValueError):
        Z.convex_hull(np.array([[0.0, 0.0], [1.0, 1.0]]))
