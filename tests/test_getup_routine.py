"""The get-up state machine (app. E.6, F) on synthetic joint angles: no MuJoCo involved.

The routine runs over a batch of envs (a :class:`RoutineState` of B rows); most tests drive
one row, and some drive rows with different inputs to check that each row is its own."""

import numpy as np
import pytest

from tulip_gym.control.getup import (
    GetUpRoutine, RoutineState, StandCriterion, StandTimer, getup_gains, posture_vector, thesis_postures,
)
from tulip_gym.control.pid import PidGains
from tulip_gym.robot import params as P

N = len(P.DRIVEN_JOINTS)


def _routine(n_states=3, **kw) -> GetUpRoutine:
    postures = np.array([np.full(N, 0.1 * (k + 1)) for k in range(n_states)])
    gains = [PidGains(np.full(N, 10.0 * (k + 1)), 0.0, 1.0) for k in range(n_states)]
    kw.setdefault("duration", 2.0)
    kw.setdefault("timeout", None)
    kw.setdefault("impulse_state", None)
    kw.setdefault("first_duration", 2.0)
    return GetUpRoutine(postures, gains, **kw)


class One:
    """One row of a routine: scalar time, (12,) angles (the tests' shorthand)."""

    def __init__(self, routine: GetUpRoutine, t: float = 0.0, q=None) -> None:
        self.r, self.rs = routine, RoutineState.zeros(1)
        routine.reset(self.rs, np.ones(1, bool), np.array([t]), np.zeros((1, N)) if q is None else np.array([q]))

    def step(self, t: float, q) -> "One":
        self.r.step(self.rs, np.ones(1, bool), np.array([t]), np.asarray(q, float)[None])
        return self

    @property
    def state(self) -> int:
        return int(self.rs.state[0])

    @property
    def changed(self) -> bool:
        return bool(self.rs.changed[0])

    @property
    def q_set(self) -> np.ndarray:
        return self.rs.q_set[0]


def test_no_transition_before_t_mid_even_at_target():
    r = _routine()
    one = One(r)
    target = r.postures[0]
    assert one.step(0.9, target).state == 0  # error 0 but t < t_mid = 1.0
    one.step(1.02, target)
    assert one.state == 1 and one.changed


def test_no_transition_while_error_large():
    r = _routine()
    one = One(r)
    q = r.postures[0] + r.epsilon / N * 1.01  # summed error just above epsilon
    for t in np.arange(0.02, 10.0, 0.02):
        assert one.step(t, q).state == 0
    q = r.postures[0] + r.epsilon / N * 0.99
    assert one.step(10.0, q).state == 1


def test_next_profile_starts_from_current_setpoints():
    r = _routine()
    one = One(r)
    mid_set = one.step(1.5, r.postures[0] + 1.0).q_set.copy()  # mid-profile setpoints, no transition
    assert one.state == 0
    assert np.all(mid_set < r.postures[0])  # still short of the posture
    one.step(1.5, r.postures[0])
    assert one.state == 1
    np.testing.assert_allclose(one.q_set, mid_set)  # the new profile starts where we were
    np.testing.assert_allclose(one.rs.q0[0], mid_set)
    one.step(1.5 + 2.0, r.postures[0])
    np.testing.assert_allclose(one.q_set, r.postures[1])  # ... and ends at the next posture


def test_state_index_bounded_and_gains_per_state():
    r = _routine(n_states=3)
    one = One(r)
    assert one.changed  # a reset makes state 0's gains due
    np.testing.assert_array_equal(r.gains_of(one.rs.state)[0], [np.full(N, 10.0)])
    t = 0.0
    for _ in range(20):
        t += 3.0
        one.step(t, r.postures[one.state])
    assert one.state == r.final_state == 2 and not one.changed
    kp, ki, kv = r.gains_of(one.rs.state)
    np.testing.assert_array_equal(kp, [np.full(N, 30.0)])
    np.testing.assert_array_equal(ki, [np.zeros(N)])
    np.testing.assert_array_equal(kv, [np.ones(N)])


def test_timeout_advances_after_profile_end():
    r = _routine(timeout=0.5)
    one = One(r)
    far = np.full(N, 5.0)
    assert one.step(2.4, far).state == 0
    assert one.step(2.52, far).state == 1


def test_shoulder_impulse_is_faster_than_the_profile():
    r = _routine(n_states=3, impulse_state=1, impulse_duration=0.2)
    one = One(r)
    one.step(1.5, r.postures[0])  # -> state 1 (no impulse on this move)
    assert one.state == 1 and not one.rs.impulse[0]
    sh = [P.DRIVEN_JOINTS.index(n) for n in ("left_shoulder", "right_shoulder")]
    knee = P.DRIVEN_JOINTS.index("left_knee")
    one.step(3.0, r.postures[1])  # leave state 1 -> state 2 with the impulse
    assert one.state == 2
    one.step(3.25, r.postures[1])
    np.testing.assert_allclose(one.q_set[sh], r.postures[2][sh])  # shoulders already there
    assert one.q_set[knee] < r.postures[2][knee] - 1e-3  # the others still on the 2 s profile


def test_duration_from_acceleration_rule():
    r = _routine(duration=None, a_max=2.0, min_duration=0.5)
    one = One(r)
    one.step(1.5, r.postures[0])
    dq = np.abs(r.postures[1] - one.rs.q0[0]).max()
    assert one.rs.duration[0] == pytest.approx(max(np.sqrt(8 * dq / 2.0), 0.5))


def test_rows_are_independent_and_masked():
    """Rows with different inputs follow their own transitions; a row outside the step's
    mask keeps its state and setpoints; a reset of one row leaves the others."""
    r = _routine(n_states=3, impulse_state=1, impulse_duration=0.2)
    rs = RoutineState.zeros(3)
    everyone = np.ones(3, bool)
    r.reset(rs, everyone, np.zeros(3), np.zeros((3, N)))
    at = np.tile(r.postures[0], (3, 1))
    far = at + 1.0
    r.step(rs, everyone, np.full(3, 1.5), np.stack([at[0], far[1], at[2]]))
    assert rs.state.tolist() == [1, 0, 1] and rs.changed.tolist() == [True, False, True]
    singles = [One(r) for _ in range(3)]
    for one, q in zip(singles, (at[0], far[1], at[2])):
        one.step(1.5, q)
    np.testing.assert_array_equal(rs.q_set, np.stack([o.q_set for o in singles]))  # bitwise each row's own
    held = rs.q_set.copy()
    r.step(rs, np.array([False, True, False]), np.full(3, 1.7), np.tile(r.postures[1], (3, 1)))
    np.testing.assert_array_equal(rs.q_set[[0, 2]], held[[0, 2]])  # outside the mask: unchanged
    assert not np.array_equal(rs.q_set[1], held[1])
    r.reset(rs, np.array([True, False, False]), np.full(3, 2.0), np.zeros((3, N)))
    assert rs.state.tolist() == [0, 0, 1] and rs.changed.tolist() == [True, False, False]
    np.testing.assert_array_equal(rs.q_set[2], held[2])


def test_thesis_postures_and_params():
    post = thesis_postures()
    assert post.shape == (len(P.GETUP_POSTURES.value), N)
    lo, hi = [], []
    for name in P.DRIVEN_JOINTS:
        rng = P.JOINT_RANGE.value[name]
        lo.append(-np.inf if rng is None else rng[0])
        hi.append(np.inf if rng is None else rng[1])
    assert np.all(post >= np.array(lo)) and np.all(post <= np.array(hi)), "postures out of range"
    # the first two and the last posture are the thesis' (table 3.2 / app. E.6)
    deg = np.degrees(post[:, :6])
    np.testing.assert_allclose(deg[0], [-60, 45, 0, 0, 0, 10])
    np.testing.assert_allclose(deg[1], [-60, 45, 0, 0, 0, 180])
    np.testing.assert_allclose(deg[-1], [0, 0, 0, 0, 0, 360])
    np.testing.assert_allclose(post[:, :6], post[:, 6:])  # symmetric
    g = getup_gains(P.GETUP_BANDWIDTH.value[0])
    inertia = posture_vector(P.GETUP_JOINT_INERTIA.value)
    w = posture_vector(P.GETUP_BANDWIDTH.value[0])
    np.testing.assert_allclose(g.kv / (2 * inertia * w), P.GETUP_ZETA.value)  # zeta = 0.7
    assert len(P.GETUP_BANDWIDTH.value) == len(P.GETUP_STATE_DURATION.value) == len(post)


def test_bad_construction():
    with pytest.raises(ValueError):
        GetUpRoutine(np.zeros((2, 5)))
    with pytest.raises(ValueError):
        _routine(epsilon=0.0)
    with pytest.raises(ValueError):
        _routine(impulse_state=2)  # last state has no successor
    with pytest.raises(KeyError):
        _routine(impulse_joints=("left_elbow",))
    with pytest.raises(ValueError):
        _routine(duration=None)
    one = One(_routine())
    with pytest.raises(ValueError, match="driven joint angles"):
        one.step(0.1, np.zeros(N - 1))
    with pytest.raises(ValueError, match="finite"):
        one.step(0.1, np.full(N, np.nan))
    with pytest.raises(KeyError):
        posture_vector({"knee": 0.0})


def test_stand_criterion_and_timer():
    c = StandCriterion(hold_time=1.0)
    h = c.stand_height
    flat, loaded = np.zeros((1, 2)), np.full((1, 2), 50.0)
    cases = [  # (tilt, height, sole tilts, sole forces) -> standing
        ((0.1, h, flat, loaded), True),
        ((c.max_tilt + 0.01, h, flat, loaded), False),
        ((0.1, 0.89 * h, flat, loaded), False),
        ((0.1, h, np.array([[0.0, c.max_sole_tilt + 0.01]]), loaded), False),
        ((0.1, h, flat, np.array([[50.0, 0.0]])), False),
    ]
    args = [np.concatenate([np.atleast_1d(a[i]) for a, _ in cases]) for i in range(4)]
    np.testing.assert_array_equal(c.standing(*args), [s for _, s in cases])  # one row per case
    timer = StandTimer(c, 2)
    both = np.ones(2, bool)
    samples = [(0.0, True, False), (0.5, True, False), (0.6, False, False), (1.0, True, False), (2.0, True, True)]
    for t, standing, held in samples:  # row 0 as listed; row 1 stands throughout
        out = timer.update(both, np.full(2, t), np.array([standing, True]))
        assert out[0] == held  # a break restarts the count
    assert timer.first_success[0] == 2.0 and timer.first_success[1] == 1.0
    timer.reset(np.array([True, False]))
    assert np.isnan(timer.first_success[0]) and timer.first_success[1] == 1.0
