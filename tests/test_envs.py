"""Contract tests run on every registered Tulip environment."""

import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from tulip_gym.envs import ENV_IDS


@pytest.fixture(params=ENV_IDS)
def env_id(request) -> str:
    return request.param


def test_registered_ids_make(env_id):
    env = gym.make(env_id)
    base = env.unwrapped
    assert base.max_episode_steps * base.dt == pytest.approx(base.episode_time)
    env.close()


def test_gymnasium_check_env(env_id):
    env = gym.make(env_id).unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env, skip_render_check=True)
    # Unbounded observations are expected (as in Gymnasium's MuJoCo envs); nothing else.
    other = [str(w.message) for w in caught if "infinity" not in str(w.message)]
    assert not other, other
    env.close()


def test_sb3_check_env(env_id):
    env = gym.make(env_id)
    sb3_check_env(env, warn=False)
    env.close()


def test_same_seed_same_trajectory(env_id):
    def rollout(seed):
        env = gym.make(env_id)
        obs, _ = env.reset(seed=seed)
        env.action_space.seed(seed)
        out = [obs]
        for _ in range(30):
            obs, *_ = env.step(env.action_space.sample())
            out.append(obs)
        env.close()
        return np.array(out)

    a, b, c = rollout(3), rollout(3), rollout(4)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


@pytest.mark.parametrize("bad, match", [
    (np.full(12, np.nan), "non-finite"),
    (np.zeros(11), r"shape \(12,\)"),
    (np.zeros((2, 12)), r"shape \(12,\)"),
    (np.full(12, 1.5), r"outside \[-1, 1\]"),
])
def test_bad_action_raises_naming_the_problem(env_id, bad, match):
    env = gym.make(env_id)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(bad)
    env.close()


def test_observation_layout_matches_space(env_id):
    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    layout = env.unwrapped.observation_layout
    assert sum(n for _, n in layout) == obs.shape[0] == env.observation_space.shape[0]
    # the hot-path builder and the by-part dict give the same vector, after steps too
    env.step(env.action_space.sample())
    u = env.unwrapped
    by_part = u._get_obs_dict()
    assert [(k, v.size) for k, v in by_part.items()] == layout
    np.testing.assert_array_equal(u._get_obs(), np.concatenate([v.ravel() for v in by_part.values()]))
    env.close()


def test_offscreen_rgb_and_depth_render():
    for mode in ("rgb_array", "depth_array"):
        env = gym.make("TulipStand-v0", render_mode=mode, width=64, height=48)
        env.reset(seed=0)
        img = env.render()
        assert img.shape[:2] == (48, 64)
        assert np.isfinite(img).all() and np.ptp(img) > 0  # something is drawn
        env.close()


def test_scene_steps_ten_seconds_under_random_control_without_warnings():
    env = gym.make("TulipStand-v0", max_episode_steps=None).unwrapped
    env.reset(seed=1)
    rng = np.random.default_rng(1)
    steps = int(round(10.0 / env.dt))
    for _ in range(steps):
        env.step(rng.uniform(-1, 1, 12))
    assert env.time == pytest.approx(10.0)
    warn = env.data.warning
    counts = {mujoco.mjtWarning(i).name: int(warn[i].number) for i in range(len(warn))}
    assert all(n == 0 for n in counts.values()), counts
    assert np.isfinite(env.data.qpos).all()


def test_bad_constructor_arguments_are_named():
    with pytest.raises(ValueError, match="whole multiple"):
        gym.make("TulipStand-v0", timestep=0.003, control_dt=0.02)
    with pytest.raises(TypeError, match="no_such_weight"):
        gym.make("TulipStand-v0", no_such_weight=1.0)
