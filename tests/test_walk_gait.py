"""Gait design (eq. 11-14): table I reproduced from its inputs, and where it is inconsistent."""

from __future__ import annotations

import numpy as np
import pytest

from tulip_gym.control import gait as G
from tulip_gym.robot import params as P

DEG = np.pi / 180
V, T = P.GAIT_TABLE_SPEED.value, P.GAIT_TABLE_STEP_TIME.value


def table_design(**kw) -> G.GaitDesign:
    return G.design_gait(V, T, splay=P.GAIT_SPLAY.value, hip_cos_splay=False, **kw)


def test_table_one_numbers() -> None:
    d = table_design()
    assert d.step_length == pytest.approx(0.35, abs=0.005)       # x_s = 0.35 m (0.347)
    assert d.hip_angle / DEG == pytest.approx(21.2, abs=0.05)    # phi_h = 21.2 deg
    assert d.omega0 / DEG == pytest.approx(104, abs=1.0)         # omega_0 = 104 deg/s
    a, b = P.GAIT_TABLE_MOMENT.value
    assert d.a == pytest.approx(a, abs=0.005)                    # a = 1.115
    assert d.b == pytest.approx(b, abs=0.01)                     # b = -13.95
    # the compass walker's lateral offset for phi_s = 10 deg
    assert d.lateral_offset == pytest.approx(0.48 * np.sin(10 * DEG))


def test_table_inconsistencies() -> None:
    # eq. 11 as printed (with cos phi_s) gives a larger hip angle than the table's 21.2 deg
    eq11 = G.design_gait(V, T, splay=P.GAIT_SPLAY.value)
    assert eq11.hip_angle / DEG == pytest.approx(21.5, abs=0.1)
    # a, b need m = 11.6 kg; the table's m_w = 11.5 kg misses b by > 0.1
    d115 = table_design(mass=11.5)
    assert abs(d115.b - P.GAIT_TABLE_MOMENT.value[1]) > 0.1
    # omega_0 from the energy condition is 104.8 deg/s (table: 104)
    assert table_design().omega0 / DEG == pytest.approx(104.75, abs=0.05)
    # the ZMP profile of eq. 14 leaves the foot: the text says it satisfies -0.05..0.13
    a, b = P.GAIT_TABLE_MOMENT.value
    z = G.zmp_reference(np.linspace(0, T, 1001), a, b, T)
    assert z.min() < G.ZMP_BOUNDS[0] - 0.05          # reaches -0.117 m on the heel side
    assert z.max() == pytest.approx(0.131, abs=0.002)


def test_rise_uses_cos_splay() -> None:
    d = table_design()
    assert d.rise == pytest.approx(0.48 * (1 - np.cos(d.hip_angle) * np.cos(d.splay)))
    # and the energy condition of eq. 11 holds with equality
    assert 0.5 * d.mass * 0.48**2 * d.omega0**2 == pytest.approx(d.mass * 9.81 * d.rise)


def test_moment_solves_eq12() -> None:
    """Integrate the swing with M(t): omega_step cos(phi_h) = omega_0 and the leg sweeps 2 phi_h."""
    d = table_design()
    inertia = d.mass * d.leg_length**2
    t = np.linspace(0, T, 20001)
    m = G.ankle_moment(t, d.a, d.b, T)
    omega = d.omega0 + np.concatenate([[0], np.cumsum((m[1:] + m[:-1]) / 2 * np.diff(t))]) / inertia
    angle = np.trapezoid(omega, t)
    assert omega[-1] * np.cos(d.hip_angle) == pytest.approx(d.omega0, rel=1e-6)
    assert angle == pytest.approx(2 * d.hip_angle, rel=1e-6)


def test_spring_potential_flattest() -> None:
    k = G.flattest_spring()
    assert k == pytest.approx(P.TOTAL_MASS.value * 9.81 * 0.48)     # 54.6 N m/rad
    assert k == pytest.approx(54.6, abs=0.05)
    phi = np.linspace(-0.05, 0.05, 101)
    v = G.spring_potential(phi, k, 0.0)
    # with K = m g l the quadratic part cancels: V varies only at fourth order
    assert np.ptp(v) < 1e-4
    steeper = G.spring_potential(phi, P.ANKLE_SPRING.value, 0.0)
    assert np.ptp(steeper) > 10 * np.ptp(v)
    # finite-difference slope against the analytic one
    h = 1e-6
    x, K, r = 0.1, P.ANKLE_SPRING.value, P.ANKLE_SPRING_REST.value
    fd = (G.spring_potential(x + h, K, r) - G.spring_potential(x - h, K, r)) / (2 * h)
    analytic = -P.TOTAL_MASS.value * 9.81 * 0.48 * np.sin(x) - K * (r - x)
    assert fd == pytest.approx(analytic, rel=1e-6)


def test_bad_design_inputs() -> None:
    with pytest.raises(ValueError):
        G.design_gait(-0.1, 0.5, splay=0.1)
    with pytest.raises(ValueError):
        G.design_gait(0.5, 0.5)
    with pytest.raises(ValueError):
        G.design_gait(5.0, 0.5, splay=0.1)
