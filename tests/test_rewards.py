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
    # the scalar fast path agrees with the array path
    assert [tolerance(float(v), (0.0, 1.0), margin=0.5, sigmoid=sigmoid) for v in x[::20]] == pytest.approx(y[::20])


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
