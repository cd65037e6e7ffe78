"""TulipStand-v0 behaviour: holding still, pushes, residual and absolute actions."""

import gymnasium as gym
import numpy as np
import pytest

from tulip_gym.robot import params as P


def test_zero_action_stands_ten_seconds_with_under_1cm_drift():
    env = gym.make("TulipStand-v0")
    env.reset(seed=0)
    u = env.unwrapped
    h0 = u.robot.torso_height(u.data)
    heights = []
    for _ in range(int(round(10.0 / u.dt))):
        _, _, term, trunc, info = env.step(np.zeros(12))
        assert not term, f"fell at t={u.time:.2f} s"
        heights.append(info["torso_height"])
    assert trunc  # the 10 s time limit truncates, it does not terminate
    assert max(abs(h - h0) for h in heights) < 0.01


def test_strong_pushes_topple_and_terminate():
    env = gym.make("TulipStand-v0", push_force=400.0, push_interval=(0.2, 0.3), push_duration=0.2)
    env.reset(seed=0)
    for _ in range(500):
        _, _, term, trunc, info = env.step(np.zeros(12))
        if term:
            break
    assert term and info["fallen"] and info["pushes"] >= 1


def test_residual_action_offsets_setpoints():
    env = gym.make("TulipStand-v0", action_scale=0.2).unwrapped
    env.reset(seed=0)
    a = np.linspace(-1, 1, 12)
    env.step(a)
    q_set, _ = env.robot.setpoints(env.data)
    np.testing.assert_allclose(q_set, env._q_ref + 0.2 * a)


def test_absolute_action_spans_joint_ranges():
    env = gym.make("TulipStand-v0", residual=False).unwrapped
    env.reset(seed=0)
    env.step(np.ones(12))
    q_set, qd_set = env.robot.setpoints(env.data)
    knee = P.DRIVEN_JOINTS.index("left_knee")
    shoulder = P.DRIVEN_JOINTS.index("left_shoulder")
    assert q_set[knee] == pytest.approx(P.JOINT_RANGE.value["left_knee"][1])
    assert q_set[shoulder] == pytest.approx(P.ABSOLUTE_SHOULDER_RANGE.value[1])
    assert np.all(qd_set == 0)
    # The baseline action in absolute mode reproduces the reference setpoints.
    env.reset(seed=0)
    env.step(env.baseline_action())
    q_set, _ = env.robot.setpoints(env.data)
    np.testing.assert_allclose(q_set, env._q_ref, atol=1e-6)  # float32 action


def test_push_force_range_draws_each_push_in_range():
    """A (lo, hi) push_force: the torso's applied force during each push has a magnitude
    inside the range and differs between pushes; a reversed or negative range is an error."""
    env = gym.make("TulipStand-v0", push_force=(5.0, 15.0), push_interval=(0.2, 0.3), push_duration=0.1)
    env.reset(seed=3)
    u = env.unwrapped
    seen = set()
    for _ in range(200):
        env.step(np.zeros(12))
        f = np.linalg.norm(u.data.xfrc_applied[u.robot.torso_id, :3])
        if f > 0:
            assert 5.0 - 1e-9 <= f <= 15.0 + 1e-9
            seen.add(round(f, 6))
    assert len(seen) >= 5
    for bad in ((15.0, 5.0), (-1.0, 5.0), (1.0, 2.0, 3.0), float("inf")):
        with pytest.raises(ValueError, match="push_force"):
            gym.make("TulipStand-v0", push_force=bad)
