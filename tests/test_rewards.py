"""The bounded shaping terms."""

import numpy as np
import pytest

from tulip_gym.envs.rewards import SIGMOIDS, tolerance


@pytest.mark.parametrize("sigmoid", SIGMOIDS)
def test_one_inside_bounds_and_value_at_margin(sigmoid):
    assert tolerance(0.5, (0.0, 1.0), margin=0.2, sigmoid=sigmoid) == 1.0
    assert tolerance(1.2, (0.0, 1.0), margin=0.2, sigmoid=sigmoid, value_at_margin=0.3) == pytest.approx(0.3)
    assert tolerance(-0.2, (0.0, 1.0), margin=0.2, sigmoid=sigmoid, value_at_margin=0.3) == pytest.approx(0.3)


@pytest.mark.parametrize("sigmoid", SIGMOIDS)
def test_bounded_and_monotone_outside(sigmoid):
    x = np.linspace(1.0, 5.0, 200)
    y = tolerance(x, (0.0, 1.0), margin=0.5, sigmoid=sigmoid)
    assert np.all((0 <= y) & (y <= 1))
    assert np.all(np.diff(y) <= 1e-12)


# dm_control's rewards.tolerance (x = distance / margin, v = value_at_margin):
#   gaussian  exp(-0.5 (x s)^2), s = sqrt(-2 ln v)
#   quadratic 1 - (x s)^2 where |x s| < 1 else 0, s = sqrt(1 - v)
#   linear    1 - |x s| where |x s| < 1 else 0, s = 1 - v
# worked out by hand for v = 0.1 at x = 0.5 and x = 2:
@pytest.mark.parametrize("sigmoid, half, double", [
    ("gaussian", 10 ** -0.25, 1e-4),   # exp(-0.5 * 0.25 * 2 ln 10) = 10^-1/4; at x = 2: 10^-4
    ("quadratic", 1 - 0.25 * 0.9, 0.0),  # 1 - 0.5^2 * 0.9 = 0.775; (2 s)^2 = 3.6 > 1
    ("linear", 1 - 0.5 * 0.9, 0.0),    # 0.55; 2 * 0.9 = 1.8 > 1
])
def test_values_from_dm_controls_definition(sigmoid, half, double):
    for x in (1.0 + 0.5 * 0.2, -0.5 * 0.2):  # half a margin beyond either bound of [0, 1]
        assert tolerance(x, (0.0, 1.0), margin=0.2, sigmoid=sigmoid) == pytest.approx(half, rel=1e-12)
    assert tolerance(1.4, (0.0, 1.0), margin=0.2, sigmoid=sigmoid) == pytest.approx(double, rel=1e-12,
                                                                                     abs=1e-15)
    arr = tolerance(np.array([0.5, 1.1, 1.4]), (0.0, 1.0), margin=0.2, sigmoid=sigmoid)
    assert arr == pytest.approx([1.0, half, double], rel=1e-12, abs=1e-15)


def test_zero_margin_is_indicator():
    assert tolerance(1.0, (0.0, 1.0)) == 1.0
    assert tolerance(1.01, (0.0, 1.0)) == 0.0


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="lower bound"):
        tolerance(0.0, (1.0, 0.0))
    with pytest.raises(ValueError, match="unknown sigmoid 'cosine'"):
        tolerance(0.0, (0.0, 1.0), margin=1.0, sigmoid="cosine")
    with pytest.raises(ValueError, match="value_at_margin"):
        tolerance(0.0, (0.0, 1.0), margin=1.0, value_at_margin=1.5)
