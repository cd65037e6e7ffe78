"""The jerk-sine profile of eq. 3.1-3.3: continuity, endpoints, peak acceleration, derivatives."""

import numpy as np
import pytest

from tulip_gym.control.profile import JerkSineProfile, duration_for_acceleration

Q0 = np.array([0.0, 1.0, -0.5, 2.0])
Q1 = np.array([1.5, -1.0, -0.5, 6.2])
T0, DT = 0.7, 2.0


@pytest.fixture
def prof() -> JerkSineProfile:
    return JerkSineProfile(Q0, Q1, T0, DT)


def test_endpoints_exact(prof):
    q, qd, qdd = prof(T0)
    np.testing.assert_array_equal(q, Q0)
    np.testing.assert_array_equal(qd, 0)
    q, qd, qdd = prof(T0 + DT)
    np.testing.assert_array_equal(q, Q1)
    assert np.all(qd == 0) and np.all(qdd == 0)
    np.testing.assert_array_equal(prof(T0 - 1)[0], Q0)
    np.testing.assert_array_equal(prof(T0 + DT + 1)[0], Q1)


@pytest.mark.parametrize("where", ["t0", "mid", "t1"])
def test_continuous(prof, where):
    """q, qd and qdd agree on both sides of t0, t_mid and t1 (the printed (4 pi)^2 would
    make q jump by 3 dq at t_mid)."""
    t = {"t0": prof.t0, "mid": prof.t_mid, "t1": prof.t1}[where]
    h = 1e-7
    for a, b in zip(prof(t - h), prof(t + h)):
        np.testing.assert_allclose(a, b, atol=1e-5)
    q_mid = prof(prof.t_mid)[0]
    np.testing.assert_allclose(q_mid, (Q0 + Q1) / 2, atol=1e-12)


def test_peak_acceleration_and_velocity(prof):
    t = np.linspace(prof.t0, prof.t1, 20001)
    qdd = np.array([prof(x)[2] for x in t])
    qd = np.array([prof(x)[1] for x in t])
    dq = Q1 - Q0
    np.testing.assert_allclose(np.abs(qdd).max(axis=0), 8 * np.abs(dq) / DT**2, rtol=1e-6)
    np.testing.assert_allclose(prof.peak_acceleration, 8 * np.abs(dq) / DT**2)
    np.testing.assert_allclose(np.abs(qd).max(axis=0), 2 * np.abs(dq) / DT, rtol=1e-6)
    # the peak sits at a quarter of the move
    i = np.argmax(np.abs(qdd[:, 0]))
    assert abs(t[i] - (prof.t0 + DT / 4)) < 1e-3


@pytest.mark.parametrize("t", [0.75, 1.1, 1.69, 1.71, 2.3, 2.69])
def test_finite_difference(prof, t):
    h = 1e-6
    q_p, qd_p, _ = prof(t + h)
    q_m, qd_m, _ = prof(t - h)
    _, qd, qdd = prof(t)
    np.testing.assert_allclose((q_p - q_m) / (2 * h), qd, atol=1e-6)
    np.testing.assert_allclose((qd_p - qd_m) / (2 * h), qdd, atol=1e-5)


def test_duration_rule():
    dq = np.array([0.1, -2.0, 0.5])
    a_max = 1.3
    T = duration_for_acceleration(dq, a_max)
    assert T == pytest.approx(np.sqrt(8 * 2.0 / a_max))
    p = JerkSineProfile.with_max_acceleration(np.zeros(3), dq, 0.0, a_max)
    assert p.duration == pytest.approx(T)
    assert np.max(p.peak_acceleration) == pytest.approx(a_max)
    still = JerkSineProfile.with_max_acceleration(np.ones(2), np.ones(2), 0.0, a_max, min_duration=0.5)
    assert still.duration == 0.5


def test_bad_input():
    with pytest.raises(ValueError):
        JerkSineProfile(np.zeros(2), np.zeros(3), 0.0, 1.0)
    with pytest.raises(ValueError):
        JerkSineProfile(np.zeros(2), np.zeros(2), 0.0, 0.0)
    with pytest.raises(ValueError):
        JerkSineProfile(np.zeros(2), np.array([np.nan, 0]), 0.0, 1.0)
    with pytest.raises(ValueError):
        duration_for_acceleration(1.0, -1.0)
    with pytest.raises(ValueError):
        JerkSineProfile(np.zeros(1), np.ones(1), 0.0, 1.0)(np.inf)
