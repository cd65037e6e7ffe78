"""``--vec-env batch``: PPO on the batched vector env learns exactly what it learns on DummyVecEnv."""

from __future__ import annotations

import pytest
import torch

import tulip_gym  # noqa: F401
from tulip_gym.rl.errors import ConfigError
from tulip_gym.rl.factory import make_vec_env

pytestmark = pytest.mark.slow  # integration tier: tiny trainings


def test_ppo_on_batch_equals_ppo_on_dummy() -> None:
    """Same seeds, same config: every policy and value parameter bitwise equal after 768 steps
    of 4 envs with resets (1 s episodes) and pushes."""
    from stable_baselines3 import PPO

    params = {}
    for kind in ("dummy", "batch"):
        venv = make_vec_env("TulipStand-v0", 4, 3, {"push_force": 20.0, "episode_time": 1.0}, kind)
        model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, seed=3, device="cpu", verbose=0)
        model.learn(768)
        params[kind] = {k: v.detach().clone() for k, v in model.policy.state_dict().items()}
        venv.close()
    assert params["dummy"].keys() == params["batch"].keys()
    for key, value in params["dummy"].items():
        assert torch.equal(value, params["batch"][key]), key


def test_batch_needs_a_vector_env() -> None:
    with pytest.raises(ConfigError, match=r"TulipWalk-v0 has no vector env yet.*TulipStand-v0"):
        make_vec_env("TulipWalk-v0", 2, 0, {}, "batch")
