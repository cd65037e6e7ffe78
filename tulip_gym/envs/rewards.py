"""Bounded, named shaping terms (after dm_control's ``rewards.tolerance``).

Every term maps a physical quantity to [0, 1] (1 inside the target band, decaying outside
with a chosen width), so a task's reward is a weighted sum of bounded pieces whose weights
are constructor arguments and whose values are reported one by one in ``info``.

Written in array operations only (``where``, ``exp``, arithmetic: they mean the same in
torch or JAX): the batched tasks (:mod:`tulip_gym.envs.kernels`) call a :class:`Tolerance`
over their leading batch axis; :func:`tolerance` is the same for one value or array.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["tolerance", "Tolerance", "SIGMOIDS"]

SIGMOIDS = ("gaussian", "quadratic", "linear")


def tolerance(
    x: float | np.ndarray,
    bounds: tuple[float, float] = (0.0, 0.0),
    margin: float = 0.0,
    sigmoid: str = "gaussian",
    value_at_margin: float = 0.1,
) -> float | np.ndarray:
    """1 where ``bounds[0] <= x <= bounds[1]``, falling to ``value_at_margin`` at ``margin``
    outside the bounds (a float for a float ``x``, else an array of ``x``'s shape).

    gaussian: exp(-(d/margin)^2 ln(1/v)); quadratic: max(0, 1 - (1 - v)(d/margin)^2)
    (reaches 0 at d = margin / sqrt(1 - v)); linear: max(0, 1 - (1 - v) d/margin), where d is
    the distance to the nearer bound. ``margin = 0`` gives the indicator of the band.
    """
    y = Tolerance(bounds, margin, sigmoid, value_at_margin)(np.asarray(x, dtype=float))
    return float(y) if np.ndim(x) == 0 else y


class Tolerance:
    """:func:`tolerance` with its arguments checked once: a per-step reward term."""

    def __init__(self, bounds: tuple[float, float] = (0.0, 0.0), margin: float = 0.0,
                 sigmoid: str = "gaussian", value_at_margin: float = 0.1) -> None:
        self.lo, self.hi = float(bounds[0]), float(bounds[1])
        _check(self.lo, self.hi, margin, sigmoid, value_at_margin)
        self.margin, self.sigmoid, self.value_at_margin = float(margin), sigmoid, float(value_at_margin)
        self._neg_log_inv = -math.log(1.0 / value_at_margin)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        lo, hi, v = self.lo, self.hi, self.value_at_margin
        if hi == math.inf:  # one-sided bands skip the comparison that is always false
            d = np.where(x < lo, lo - x, 0.0)
        elif lo == -math.inf:
            d = np.where(x > hi, x - hi, 0.0)
        else:
            d = np.where(x < lo, lo - x, np.where(x > hi, x - hi, 0.0))
        if self.margin == 0:
            return np.where(d == 0, 1.0, 0.0)
        z = d / self.margin
        if self.sigmoid == "gaussian":
            return np.exp((z * z) * self._neg_log_inv)  # -(z^2) ln(1/v), the same rounding
        if self.sigmoid == "quadratic":
            return np.maximum(0.0, 1.0 - (1.0 - v) * z * z)
        return np.maximum(0.0, 1.0 - (1.0 - v) * z)


def _check(lo: float, hi: float, margin: float, sigmoid: str, value_at_margin: float) -> None:
    if lo > hi:
        raise ValueError(f"tolerance: lower bound {lo} above upper bound {hi}")
    if margin < 0:
        raise ValueError(f"tolerance: margin must be >= 0, got {margin}")
    if not 0 < value_at_margin < 1:
        raise ValueError(f"tolerance: value_at_margin must be in (0, 1), got {value_at_margin}")
    if sigmoid not in SIGMOIDS:
        raise ValueError(f"tolerance: unknown sigmoid {sigmoid!r}; choose from {SIGMOIDS}")
