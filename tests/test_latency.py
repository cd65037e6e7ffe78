"""Action latency (``action_latency=(lo, hi)`` [s]): the servos run on the previous setpoints
for the episode's latency, in whole physics substeps, then on the new ones; checked against a
hand-stepped MjData, and the vector env against the single envs."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from test_vector_equivalence import assert_same, assert_step_same, make_pair

import tulip_gym  # noqa: F401
from tulip_gym.envs.stand import TulipStandEnv


def test_latency_holds_the_old_setpoints_for_its_substeps() -> None:
    """One step with a 4 ms latency (2 substeps of 2 ms) equals, bit for bit, stepping a copy
    of the state by hand: 2 substeps on the previous setpoints, then 8 on the new ones; and it
    differs from the same step without latency."""
    env = TulipStandEnv(action_latency=(0.004, 0.004))
    env.reset(seed=0)
    assert env._core.latency.tolist() == [2]
    for _ in range(5):
        env.step(np.zeros(12, dtype=np.float32))
    m, d = env.model, env.data
    copy = mujoco.MjData(m)
    mujoco.mj_copyData(copy, m, d)
    action = np.full(12, 0.5, dtype=np.float32)
    env.step(action)
    q_set, qd_set = env.robot.setpoints(d)
    for _ in range(2):
        mujoco.mj_step(m, copy)
    env.robot.set_setpoints(copy, q_set, qd_set)
    for _ in range(env.frame_skip - 2):
        mujoco.mj_step(m, copy)
    np.testing.assert_array_equal(copy.qpos, d.qpos)
    np.testing.assert_array_equal(copy.qvel, d.qvel)
    prompt = TulipStandEnv()
    prompt.reset(seed=0)
    for _ in range(5):
        prompt.step(np.zeros(12, dtype=np.float32))
    prompt.step(action)
    assert not np.array_equal(prompt.data.qvel, d.qvel)


def test_latency_is_drawn_per_episode_in_whole_substeps() -> None:
    env = TulipStandEnv(action_latency=(0.0, 0.02))
    seen = set()
    for seed in range(12):
        env.reset(seed=seed)
        d = int(env._core.latency[0])
        assert 0 <= d <= env.frame_skip
        seen.add(d)
    assert len(seen) >= 5
    off = TulipStandEnv()
    off.reset(seed=0)
    assert off._core.latency.tolist() == [0]


def test_full_period_latency_is_one_step_late() -> None:
    """latency = control_dt: the new setpoints act from the next step's start on."""
    env = TulipStandEnv(action_latency=(0.02, 0.02))
    env.reset(seed=1)
    before = env.robot.setpoints(env.data)[0].copy()
    env.step(np.full(12, 0.3, dtype=np.float32))
    after = env.robot.setpoints(env.data)[0]  # written after the step's last substep
    assert not np.array_equal(before, after)


def test_vector_env_equals_single_envs_with_latency() -> None:
    kw = dict(episode_time=1.0, action_latency=(0.0, 0.02), push_force=30.0, push_interval=(0.3, 0.6))
    vec, ref = make_pair(3, env_id="TulipWalk-v1", **kw)
    assert_same(vec.reset(seed=4), ref.reset(seed=4), "reset")
    rng = np.random.default_rng(2)
    for k in range(120):
        a = rng.uniform(-0.3, 0.3, (3, 12)).astype(np.float32)
        assert_step_same(vec.step(a), ref.step(a), k)
    vec.close(), ref.close()


def test_bad_latency() -> None:
    with pytest.raises(ValueError, match="action_latency"):
        TulipStandEnv(action_latency=(0.0, 0.05))
    with pytest.raises(ValueError, match="action_latency"):
        gym.make("TulipWalk-v1", action_latency=(0.01, 0.0))
