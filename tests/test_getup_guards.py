"""The sensing get-up routine's guards (StateGuard) on synthetic senses: no MuJoCo involved.

Each state ends when its guard's checks pass past the middle of its profile, or, as a
fallback, after its time-out (then a retry state, at most ``max_retries`` times); the
settle state branches on lying face up; swings end with their profile."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tulip_gym.control.getup import (
    SENSING_MAIN, SENSING_ROLL, GetUpRoutine, RoutineSenses, RoutineState, StateGuard, sensing_routine,
)
from tulip_gym.control.pid import PidGains
from tulip_gym.robot import params as P

N = len(P.DRIVEN_JOINTS)


def senses(up=(0.0, 0.0, 1.0), gyro=(0.0, 0.0, 0.0), force=(50.0, 50.0), com=(0.0, 0.0)) -> RoutineSenses:
    return RoutineSenses(np.array([up], float), np.array([gyro], float), np.array([force], float),
                         np.array([com], float))


def routine(guards, **kw) -> GetUpRoutine:
    n = len(guards)
    postures = np.array([np.full(N, 0.1 * (k + 1)) for k in range(n)])
    gains = [PidGains(np.full(N, 1.0), 0.0, 1.0)] * n
    return GetUpRoutine(postures, gains, duration=2.0, first_duration=2.0, impulse_state=None, guards=guards, **kw)


class Row:
    def __init__(self, r: GetUpRoutine) -> None:
        self.r, self.rs = r, RoutineState.zeros(1)
        r.reset(self.rs, np.ones(1, bool), np.zeros(1), np.zeros((1, N)))

    def step(self, t: float, s: RoutineSenses, q=None) -> int:
        q = self.r.postures[self.rs.state[0]] if q is None else q
        self.r.step(self.rs, np.ones(1, bool), np.array([t]), np.asarray(q, float)[None], s)
        return int(self.rs.state[0])


def test_each_check_holds_the_state_until_it_passes():
    """A guard with one check: the state stays while that check fails (up to its time-out)
    and ends on the first step past mid-profile where it passes."""
    cases = [
        (StateGuard(up_range=(0.5, 1.0), timeout=5.0), senses(up=(0, 0, 0.2)), senses(up=(0, 0, 0.9))),
        (StateGuard(front_range=(-1.0, -0.7), timeout=5.0), senses(up=(0.3, 0, 0.9)), senses(up=(-0.9, 0, 0.1))),
        (StateGuard(feet_loaded=True, timeout=5.0), senses(force=(50.0, 1.0)), senses(force=(50.0, 6.0))),
        (StateGuard(max_com_offset=0.05, timeout=5.0), senses(com=(0.04, 0.04)), senses(com=(0.03, -0.03))),
        (StateGuard(max_rate=0.3, timeout=5.0), senses(gyro=(0.2, 0.2, 0.2)), senses(gyro=(0.1, 0.1, 0.1))),
    ]
    for guard, failing, passing in cases:
        row = Row(routine([guard, StateGuard()]))
        assert row.step(0.9, passing) == 0  # before mid-profile (1 s)
        for t in np.arange(1.02, 6.9, 0.1):
            assert row.step(t, failing) == 0, (guard, t)
        assert row.step(6.95, passing) == 1, guard


def test_posture_tolerance_is_the_summed_joint_error():
    row = Row(routine([StateGuard(tolerance=0.3, timeout=10.0), StateGuard()]))
    target = row.r.postures[0]
    assert row.step(1.5, senses(), q=target + 0.31 / N) == 0
    assert row.step(1.52, senses(), q=target + 0.29 / N) == 1


def test_timeout_advances_or_retries_at_most_max_retries():
    guards = [StateGuard(tolerance=0.3), StateGuard(up_range=(0.5, 1.0), timeout=0.5, retry=0), StateGuard()]
    row = Row(routine(guards, max_retries=2))
    bad = senses(up=(0, 0, 0.0))
    assert row.step(1.5, bad) == 1  # state 0's posture reached
    times, t = [], 1.5
    while row.rs.state[0] != 2 and t < 30:
        t += 0.02
        before = int(row.rs.state[0])
        after = row.step(t, bad)
        if after != before:
            times.append((round(t, 2), after))
    # state 1 times out 0.5 s after its 2 s profile: back to 0 twice, then on to 2
    assert [s for _, s in times] == [0, 1, 0, 1, 2] and row.rs.retries[0] == 2
    assert times[0][0] == pytest.approx(1.5 + 2.5, abs=0.03)


def test_settle_branches_unless_face_down_and_swings_end_with_their_profile():
    guards = [StateGuard(max_rate=0.2, next=3, next_unless_face_down=1), StateGuard(swing=True), StateGuard(swing=True),
              StateGuard()]
    for front, path in ((-0.9, [3]), (0.9, [1, 2, 3]), (-0.4, [1, 2, 3])):  # face down, up, on a side
        row = Row(routine(guards))
        s = senses(up=(front, 0.0, 0.1))
        seen, t = [], 0.0
        while t < 8.0:
            t += 0.02
            k = row.step(t, s, q=np.full(N, 9.0))  # far from every posture: swings do not look
            if not seen or seen[-1][1] != k:
                seen.append((round(t, 2), k))
        assert [k for _, k in seen[1:]] == path
        if front > 0:  # each swing ends when its 2 s profile ends
            starts = dict((k, t) for t, k in seen)
            assert starts[2] - starts[1] == pytest.approx(2.0, abs=0.03)
            assert starts[3] - starts[2] == pytest.approx(2.0, abs=0.03)


def test_sensing_routine_layout():
    r = sensing_routine()
    assert r.n_states == SENSING_MAIN + len(P.GETUP_SENSING_POSTURES.value)
    g = r.guard_table
    assert g["next"][0] == SENSING_MAIN and g["next_unless_face_down"][0] == SENSING_ROLL
    assert g["next"][SENSING_ROLL + 2] == 0  # after the roll it settles and looks again
    assert r.impulse_state == SENSING_MAIN + P.GETUP_IMPULSE_STATE.value
    thesis = np.array([[p[n.split("_", 1)[1]] for n in P.DRIVEN_JOINTS] for p in P.GETUP_POSTURES.value])
    np.testing.assert_allclose(r.postures[SENSING_MAIN:][[0, 1, -1]], thesis[[0, 1, -1]])  # i, ii, vii
    assert math.degrees(r.postures[-1][P.DRIVEN_JOINTS.index("left_shoulder")]) == pytest.approx(360.0)
    # the roll's servos are stiffer: kp = I w^2 with the roll's bandwidth, the rest the get-up's
    inertia = np.array([P.GETUP_JOINT_INERTIA.value[n.split("_", 1)[1]] for n in P.DRIVEN_JOINTS])
    for k, w in [(0, 15.0), (SENSING_ROLL, P.GETUP_ROLL_BANDWIDTH.value), (SENSING_MAIN - 1, P.GETUP_ROLL_BANDWIDTH.value),
                 (SENSING_MAIN, 15.0), (r.n_states - 1, 15.0)]:
        np.testing.assert_allclose(r.gains[k].kp, inertia * w ** 2)


def test_bad_guards():
    with pytest.raises(ValueError, match="up_range"):
        StateGuard(up_range=(0.5, 0.2))
    with pytest.raises(ValueError, match="positive"):
        StateGuard(max_rate=0.0)
    with pytest.raises(ValueError, match="timeout"):
        StateGuard(timeout=-1.0)
    with pytest.raises(ValueError, match="earlier state"):
        routine([StateGuard(retry=1), StateGuard()])
    with pytest.raises(ValueError, match="index a state"):
        routine([StateGuard(next=5), StateGuard()])
    with pytest.raises(ValueError, match="one StateGuard per state"):
        GetUpRoutine(np.zeros((3, N)), [PidGains(np.ones(N), 0.0, 1.0)] * 3, duration=2.0, impulse_state=None,
                     guards=[StateGuard()] * 2)
    row = Row(routine([StateGuard(), StateGuard()]))
    with pytest.raises(ValueError, match="RoutineSenses"):
        row.r.step(row.rs, np.ones(1, bool), np.ones(1), np.zeros((1, N)))
