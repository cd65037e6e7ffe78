"""Sensor noise on the observation (tulip_gym/envs/noise.py): the counter-based generator's
statistics, the noise's size per part against the exact observation, the baseline untouched,
the vector env against the single envs."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from test_vector_equivalence import assert_same, assert_step_same, make_pair

import tulip_gym  # noqa: F401
from tulip_gym.envs.noise import NOISE_PARTS, SensorNoise, counter_normal

NOISE = {"gyro": 0.05, "gravity": 0.02, "joint_pos": 0.005, "joint_vel": 0.1}
ZERO = np.zeros(12, dtype=np.float32)


def test_counter_normal_is_a_standard_normal_per_key_step_and_channel() -> None:
    keys = np.arange(1, 2001, dtype=np.uint64) * np.uint64(0x9E3779B97F4A7C15)
    x = counter_normal(keys, np.full(2000, 7), 50)
    assert abs(x.mean()) < 0.01 and abs(x.std() - 1.0) < 0.01
    assert abs(np.mean(np.abs(x) < 1.0) - 0.6827) < 0.01  # the normal's one-sigma mass
    c = np.corrcoef(x[:, :5].T)
    assert np.all(np.abs(c[np.triu_indices(5, 1)]) < 0.06)  # channels independent
    np.testing.assert_array_equal(x, counter_normal(keys, np.full(2000, 7), 50))  # a pure function
    y = counter_normal(keys, np.full(2000, 8), 50)
    assert abs(np.corrcoef(x.ravel(), y.ravel())[0, 1]) < 0.01  # the next step is new noise


def test_noise_sizes_and_the_untouched_baseline() -> None:
    """Observation minus the exact one: per part the configured standard deviation (within
    10 %), zero elsewhere; the zero-action trajectory equals the noise-free one bit for bit."""
    noisy = gym.make("TulipWalk-v1", sensor_noise=NOISE).unwrapped
    exact = gym.make("TulipWalk-v1").unwrapped
    o1, _ = noisy.reset(seed=3)
    o2, _ = exact.reset(seed=3)
    diffs = [o1 - o2]
    for _ in range(150):
        o1, *_ = noisy.step(ZERO)
        o2, *_ = exact.step(ZERO)
        diffs.append(o1 - o2)
    np.testing.assert_array_equal(noisy.data.qpos, exact.data.qpos)
    d = np.array(diffs)
    cut = np.cumsum([0] + [n for _, n in exact.observation_layout])
    for i, (name, _) in enumerate(exact.observation_layout):
        part = d[:, cut[i]:cut[i + 1]]
        if name in NOISE_PARTS:
            assert part.std() == pytest.approx(NOISE[NOISE_PARTS[name]], rel=0.1), name
        else:
            assert np.all(part == 0.0), name
    again = gym.make("TulipWalk-v1", sensor_noise=NOISE).unwrapped
    a, _ = again.reset(seed=3)
    b, _ = noisy.reset(seed=3)
    np.testing.assert_array_equal(a, b)
    c, _ = noisy.reset(seed=4)
    assert not np.array_equal(b, c)


def test_off_is_the_exact_observation() -> None:
    obs = [gym.make("TulipStand-v0", sensor_noise=s).reset(seed=0)[0] for s in (None, {}, SensorNoise())]
    np.testing.assert_array_equal(obs[0], obs[1])
    np.testing.assert_array_equal(obs[0], obs[2])


def test_vector_env_equals_single_envs_with_noise() -> None:
    kw = dict(episode_time=1.0, sensor_noise=NOISE, push_force=30.0, push_interval=(0.3, 0.6))
    n = 3
    vec, ref = make_pair(n, env_id="TulipWalk-v1", **kw)
    assert_same(vec.reset(seed=2), ref.reset(seed=2), "reset")
    rng = np.random.default_rng(1)
    for k in range(120):  # two resets per env by truncation
        a = rng.uniform(-0.2, 0.2, (n, 12)).astype(np.float32)
        assert_step_same(vec.step(a), ref.step(a), k)
    vec.close(), ref.close()


def test_bad_noise() -> None:
    with pytest.raises(ValueError, match="gyro"):
        SensorNoise(gyro=-0.1)
    with pytest.raises(ValueError, match="no field"):
        gym.make("TulipStand-v0", sensor_noise={"accel": 0.1})
    with pytest.raises(TypeError, match="sensor_noise"):
        gym.make("TulipStand-v0", sensor_noise=0.1)


def test_counter_normal_channels_from_first() -> None:
    """Channels first..first+n-1 are those of a draw of first+n channels (the heading
    estimate's channel is independent of the kernel's); negative channels are refused."""
    keys = np.array([1, 2, 3], dtype=np.uint64)
    steps = np.array([0, 5, 9])
    full = counter_normal(keys, steps, 70)
    np.testing.assert_array_equal(counter_normal(keys, steps, 6, first=64), full[:, 64:])
    with pytest.raises(ValueError, match="channels"):
        counter_normal(keys, steps, 1, first=-1)
