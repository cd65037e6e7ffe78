"""Bounded, named shaping terms (after dm_control's ``rewards.tolerance``).

Every term maps a physical quantity to [0, 1] (1 inside the target band, decaying outside
with a chosen width), so a task's reward is a weighted sum of bounded pieces whose weights
are constructor arguments and whose values are reported one by one in ``info``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["tolerance", "SIGMOIDS"]

SIGMOIDS = ("gaussian", "quadratic", "linear")


def tolerance(
    x: float | np.ndarray,
    bounds: tuple[float, float] = (0.0, 0.0),
    margin: float = 0.0,
    sigmoid: str = "gaussian",
    value_at_margin: float = 0.1,
) -> float | np.ndarray:
    """1 where ``bounds[0] <= x <= bounds[1]``, falling to ``value_at_margin`` at ``margin``
    outside the bounds.

    gaussian: exp(-(d/margin)^2 ln(1/v)); quadratic: max(0, 1 - (1 - v)(d/margin)^2)
    (reaches 0 at d = margin / sqrt(1 - v)); linear: max(0, 1 - (1 - v) d/margin), where d is
    the distance to the nearer bound. ``margin = 0`` gives the indicator of the band.
    """
    lo, hi = bounds
    if lo > hi:
        raise ValueError(f"tolerance: lower bound {lo} above upper bound {hi}")
    if margin < 0:
        raise ValueError(f"tolerance: margin must be >= 0, got {margin}")
    if not 0 < value_at_margin < 1:
        raise ValueError(f"tolerance: value_at_margin must be in (0, 1), got {value_at_margin}")
    if sigmoid not in SIGMOIDS:
        raise ValueError(f"tolerance: unknown sigmoid {sigmoid!r}; choose from {SIGMOIDS}")
    if isinstance(x, (float, int)) or np.ndim(x) == 0:  # per-step rewards: plain floats
        return _tolerance_scalar(float(x), lo, hi, margin, sigmoid, value_at_margin)
    return np.vectorize(_tolerance_scalar, otypes=[float])(np.asarray(x, dtype=float), lo, hi, margin,
                                                           sigmoid, value_at_margin)


def _tolerance_scalar(x: float, lo: float, hi: float, margin: float, sigmoid: str,
                      value_at_margin: float) -> float:
    d = lo - x if x < lo else (x - hi if x > hi else 0.0)
    if margin == 0:
        return float(d == 0)
    z = d / margin
    if sigmoid == "gaussian":
        return math.exp(-(z * z) * math.log(1.0 / value_at_margin))
    if sigmoid == "quadratic":
        return max(0.0, 1.0 - (1.0 - value_at_margin) * z * z)
    return max(0.0, 1.0 - (1.0 - value_at_margin) * z)
