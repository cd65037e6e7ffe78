"""The SB3 adapter: what DummyVecEnv over the single envs gives, and PPO trains on it."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor, VecNormalize

import tulip_gym  # noqa: F401
from tulip_gym.vector import SB3VecEnv

KWARGS = dict(push_force=40.0, push_interval=(0.3, 0.6), episode_time=0.6)


def _adapter(n: int, **kwargs) -> SB3VecEnv:
    return SB3VecEnv(gym.make_vec("TulipStand-v0", num_envs=n, vectorization_mode="vector_entry_point",
                                  nthread=2, **kwargs))


def _same_info(x, y, path: str) -> None:
    if isinstance(x, dict):
        assert set(x) == set(y), f"{path}: {sorted(set(x) ^ set(y))}"
        for key in x:
            _same_info(x[key], y[key], f"{path}.{key}")
    elif isinstance(x, np.ndarray):
        assert x.dtype == y.dtype and np.array_equal(x, y), path
    else:
        assert type(x) is type(y) and (x == y or (x != x and y != y)), f"{path}: {x!r} vs {y!r}"


CURRICULUM = dict(KWARGS, terrain="rough", terrain_params={"amplitude": 0.015, "lanes": 3}, terrain_curriculum=True)


@pytest.mark.parametrize("kwargs", [KWARGS, CURRICULUM], ids=["plain", "terrain_curriculum"])
def test_adapter_gives_what_dummy_vec_env_gives(kwargs: dict) -> None:
    """The per-row infos (the terrain curriculum's ``terrain_level`` too), observations, rewards
    and dones of the adapter equal DummyVecEnv's over the single envs."""
    n = 3
    ours = _adapter(n, **kwargs)
    ref = DummyVecEnv([lambda: gym.make("TulipStand-v0", **kwargs) for _ in range(n)])
    ours.seed(7)
    ref.seed(7)
    obs, ref_obs = ours.reset(), ref.reset()
    assert obs.dtype == ref_obs.dtype and np.array_equal(obs, ref_obs)
    rng = np.random.default_rng(0)
    ends = 0
    for k in range(80):
        a = rng.uniform(-1, 1, (n, 12)).astype(np.float32)
        (o1, r1, d1, i1), (o2, r2, d2, i2) = ours.step(a), ref.step(a)
        assert np.array_equal(o1, o2) and r1.dtype == r2.dtype == np.float32 and np.array_equal(r1, r2)
        assert np.array_equal(d1, d2)
        for i in range(n):
            _same_info(i1[i], i2[i], f"step {k} env {i}")
        ends += int(d1.sum())
    assert ends >= n  # terminal_observation and TimeLimit.truncated were compared
    names = ours.get_attr("action_names", indices=[0])[0]
    assert names == ref.get_attr("action_names", indices=[0])[0]
    assert ours.get_attr("dt") == [0.02] * n and ours.render_mode is None
    assert ours.env_is_wrapped(gym.Wrapper) == [False] * n
    with pytest.raises(NotImplementedError, match="set_attr"):
        ours.set_attr("push_force", 1.0)
    with pytest.raises(NotImplementedError, match="env_method"):
        ours.env_method("fallen")
    ours.close()


def test_ppo_learns_on_the_adapter_under_vec_normalize() -> None:
    venv = VecNormalize(VecMonitor(_adapter(4, episode_time=0.4)), gamma=0.99)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(256)
    assert model.num_timesteps >= 256
    assert len(model.ep_info_buffer) > 0  # episodes ended and were logged through VecMonitor
    assert np.all(np.isfinite(venv.obs_rms.mean)) and venv.obs_rms.count > 256
    obs = venv.reset()
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (4, 12)
    venv.close()
