"""The get-up state machine (app. E.6, F) on synthetic joint angles: no MuJoCo involved."""

import numpy as np
import pytest

from tulip_gym.control.getup import (
    GetUpRoutine, StandCriterion, StandTimer, getup_gains, posture_vector, thesis_postures,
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


def test_no_transition_before_t_mid_even_at_target():
    r = _routine()
    r.reset(0.0, np.zeros(N))
    target = r.postures[0]
    assert r.step(0.9, target).state == 0  # error 0 but t < t_mid = 1.0
    cmd = r.step(1.02, target)
    assert cmd.state == 1 and cmd.changed


def test_no_transition_while_error_large():
    r = _routine()
    r.reset(0.0, np.zeros(N))
    q = r.postures[0] + r.epsilon / N * 1.01  # summed error just above epsilon
    for t in np.arange(0.02, 10.0, 0.02):
        assert r.step(t, q).state == 0
    q = r.postures[0] + r.epsilon / N * 0.99
    assert r.step(10.0, q).state == 1


def test_next_profile_starts_from_current_setpoints():
    r = _routine()
    r.reset(0.0, np.zeros(N))
    before = r.step(1.5, r.postures[0] + 1.0)  # mid-profile setpoints, no transition
    assert before.state == 0
    mid_set = before.q_set
    assert np.all(mid_set < r.postures[0])  # still short of the posture
    cmd = r.step(1.5, r.postures[0])
    assert cmd.state == 1
    np.testing.assert_allclose(cmd.q_set, mid_set)  # the new profile starts where we were
    np.testing.assert_allclose(r.profile.q0, mid_set)
    np.testing.assert_allclose(r.profile.q1, r.postures[1])


def test_state_index_bounded_and_gains_per_state():
    r = _routine(n_states=3)
    cmd = r.reset(0.0, np.zeros(N))
    np.testing.assert_array_equal(cmd.gains.kp, 10.0)
    t = 0.0
    for _ in range(20):
        t += 3.0
        cmd = r.step(t, r.postures[r.state])
    assert cmd.state == r.final_state == 2
    np.testing.assert_array_equal(cmd.gains.kp, 30.0)


def test_timeout_advances_after_profile_end():
    r = _routine(timeout=0.5)
    r.reset(0.0, np.zeros(N))
    far = np.full(N, 5.0)
    assert r.step(2.4, far).state == 0
    assert r.step(2.52, far).state == 1


def test_shoulder_impulse_is_faster_than_the_profile():
    r = _routine(n_states=3, impulse_state=1, impulse_duration=0.2)
    r.reset(0.0, np.zeros(N))
    r.step(1.5, r.postures[0])  # -> state 1 (no impulse on this move)
    sh = [P.DRIVEN_JOINTS.index(n) for n in ("left_shoulder", "right_shoulder")]
    knee = P.DRIVEN_JOINTS.index("left_knee")
    cmd = r.step(3.0, r.postures[1])  # leave state 1 -> state 2 with the impulse
    assert cmd.state == 2
    cmd = r.step(3.25, r.postures[1])
    np.testing.assert_allclose(cmd.q_set[sh], r.postures[2][sh])  # shoulders already there
    assert cmd.q_set[knee] < r.postures[2][knee] - 1e-3  # the others still on the 2 s profile


def test_duration_from_acceleration_rule():
    r = _routine(duration=None, a_max=2.0, min_duration=0.5)
    r.reset(0.0, np.zeros(N))
    r.step(1.5, r.postures[0])
    dq = np.abs(r.postures[1] - r.profile.q0).max()
    assert r.profile.duration == pytest.approx(max(np.sqrt(8 * dq / 2.0), 0.5))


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
    r = _routine()
    with pytest.raises(RuntimeError):
        r.step(0.0, np.zeros(N))
    r.reset(0.0, np.zeros(N))
    with pytest.raises(ValueError):
        r.step(0.1, np.zeros(N - 1))
    with pytest.raises(KeyError):
        posture_vector({"knee": 0.0})


def test_stand_criterion_and_timer():
    c = StandCriterion(hold_time=1.0)
    h = c.stand_height
    assert c.standing(0.1, h, (0.0, 0.0), (50.0, 50.0))
    assert not c.standing(c.max_tilt + 0.01, h, (0.0, 0.0), (50.0, 50.0))
    assert not c.standing(0.1, 0.89 * h, (0.0, 0.0), (50.0, 50.0))
    assert not c.standing(0.1, h, (0.0, c.max_sole_tilt + 0.01), (50.0, 50.0))
    assert not c.standing(0.1, h, (0.0, 0.0), (50.0, 0.0))
    timer = StandTimer(c)
    assert not timer.update(0.0, True)
    assert not timer.update(0.5, True)
    assert not timer.update(0.6, False)  # a break restarts the count
    assert not timer.update(1.0, True)
    assert timer.update(2.0, True) and timer.first_success == 2.0
