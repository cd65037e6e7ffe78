"""The gait controller's COM plan (tulip_gym/control/planner.py) against the LIPM itself."""

from __future__ import annotations

import numpy as np
import pytest

from tulip_gym.control import planner as PL


def test_periodic_com_solves_the_pendulum() -> None:
    """c(t) - c(0) of the plan has c'' = omega^2 (c - p) with p the ZMP at the step's middle
    point (finite differences), moves the COM by L in T at a mean speed L / T, and ends the step
    at the speed it began it (periodic)."""
    omega, T, L = 4.9, 0.3, np.array([0.05, 0.135])
    h = 1e-5
    for t in (0.03, 0.15, 0.27):
        d0, v = PL.periodic_com(np.array(t), L, omega, T)
        dm, _ = PL.periodic_com(np.array(t - h), L, omega, T)
        dp, _ = PL.periodic_com(np.array(t + h), L, omega, T)
        np.testing.assert_allclose((dp - dm) / (2 * h), v, rtol=1e-7)
        accel = (dp - 2 * d0 + dm) / h**2
        # the COM starts L/2 behind the ZMP: c - p = d - L/2
        np.testing.assert_allclose(accel, omega**2 * (d0 - L / 2), rtol=1e-4, atol=1e-4)
    end, v_end = PL.periodic_com(np.array(T), L, omega, T)
    _, v_start = PL.periodic_com(np.array(0.0), L, omega, T)
    np.testing.assert_allclose(end, L, rtol=1e-12)
    np.testing.assert_allclose(v_end, v_start, rtol=1e-12)
    ts = np.linspace(0, T, 20001)
    _, vs = PL.periodic_com(ts[:, None], L, omega, T)
    np.testing.assert_allclose(np.trapezoid(vs, ts, axis=0) / T, L / T, rtol=1e-6)
    assert np.all(vs[0] > vs[10000])  # fastest at the touchdown, slowest over the ankle


def test_long_pendulum_tends_to_constant_speed() -> None:
    """omega -> 0 (a very tall pendulum) gives the constant-speed motion L t / T."""
    d, v = PL.periodic_com(np.array([0.1, 0.2]), 0.12, 1e-4, 0.3)
    np.testing.assert_allclose(d, [0.04, 0.08], rtol=1e-6)
    np.testing.assert_allclose(v, 0.4, rtol=1e-6)


def test_bad_inputs() -> None:
    with pytest.raises(ValueError, match="com_height"):
        PL.lipm_omega(0.0, 9.81)
    with pytest.raises(ValueError, match="step_time"):
        PL.periodic_com(np.array(0.1), 0.1, 4.9, 0.0)
    assert PL.lipm_omega(0.41, 9.81) == pytest.approx(np.sqrt(9.81 / 0.41))
