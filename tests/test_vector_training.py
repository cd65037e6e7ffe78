"""``--vec-env batch``: PPO on the batched vector env learns exactly what it learns on DummyVecEnv."""

from __future__ import annotations

import pytest
import torch

import tulip_gym  # noqa: F401
from tulip_gym.rl.factory import make_vec_env

pytestmark = pytest.mark.slow  # integration tier: tiny trainings


@pytest.mark.parametrize("env_id, kwargs", [
    ("TulipStand-v0", {"push_force": 20.0, "episode_time": 1.0}),
    ("TulipWalk-v0", {"push_force": 20.0, "episode_time": 1.0, "command": ((0.3, 0.5), 0.0, 0.0)}),
])
def test_ppo_on_batch_equals_ppo_on_dummy(env_id, kwargs) -> None:
    """Same seeds, same config: every policy and value parameter bitwise equal after 768 steps
    of 4 envs with resets (1 s episodes) and pushes."""
    from stable_baselines3 import PPO

    params = {}
    for kind in ("dummy", "batch"):
        venv = make_vec_env(env_id, 4, 3, kwargs, kind)
        model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, seed=3, device="cpu", verbose=0)
        model.learn(768)
        params[kind] = {k: v.detach().clone() for k, v in model.policy.state_dict().items()}
        venv.close()
    assert params["dummy"].keys() == params["batch"].keys()
    for key, value in params["dummy"].items():
        assert torch.equal(value, params["batch"][key]), key


def test_train_script_on_batch_equals_dummy(tmp_path) -> None:
    """train/ppo.py --vec-env batch, with the config's VecNormalize and a periodic evaluation
    (SB3 syncs the normalization of training and evaluation envs through their wrappers):
    the final model and every evaluation as with --vec-env dummy."""
    import numpy as np
    from stable_baselines3 import PPO

    from tulip_gym.rl.cli import train_main

    runs = {}
    for kind in ("dummy", "batch"):
        runs[kind] = tmp_path / kind
        assert train_main(["--env", "TulipStand", "--vec-env", kind, "--n-envs", "4", "--total-timesteps", "2048",
                           "-p", "n_steps=128", "-p", "batch_size=128", "-p", "eval_freq=1024",
                           "-p", "n_eval_episodes=2", "-p", "env_kwargs.episode_time=1.0",
                           "--run-dir", str(runs[kind]), "--no-progress"]) == 0
    models = {k: PPO.load(p / "model.zip", device="cpu") for k, p in runs.items()}
    for key, value in models["dummy"].policy.state_dict().items():
        assert torch.equal(value, models["batch"].policy.state_dict()[key]), key
    evals = {k: np.load(p / "eval" / "evaluations.npz") for k, p in runs.items()}
    for key in ("timesteps", "results", "ep_lengths"):
        np.testing.assert_array_equal(evals["dummy"][key], evals["batch"][key])
