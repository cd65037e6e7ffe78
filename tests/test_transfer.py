"""Warm starts across env interfaces (tulip_gym/rl/transfer.py): a TulipWalk-v1 policy of 12
actions carried over to TulipWalk-v1 with three command entries acts as before, the new entries
at zero; refusals name the problem."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.running_mean_std import RunningMeanStd

import tulip_gym  # noqa: F401
from tulip_gym.policy import env_interface
from tulip_gym.rl.errors import ConfigError
from tulip_gym.rl.stats import NormStats
from tulip_gym.rl.transfer import (check_compatible, needs_transfer, observation_entry_names, transfer_state_dict,
                                   transfer_stats)

OFFSET = (0.1, 0.05, 0.05)
KW = dict(command=(0.3, 0.0, 0.0), randomization=None, sensor_noise=None)


def _iface(**kw) -> dict:
    env = gym.make("TulipWalk-v1", **{**KW, **kw})
    try:
        return env_interface(env)
    finally:
        env.close()


def test_entry_names_follow_the_layout_and_the_actions() -> None:
    old, new = _iface(), _iface(command_offset=OFFSET)
    o, n = observation_entry_names(old), observation_entry_names(new)
    assert len(o) == 70 and len(n) == 73 and len(set(n)) == 73
    assert set(n) - set(o) == {"last_action[command_vx]", "last_action[command_vy]", "last_action[command_yaw_rate]"}
    assert "last_action[left_knee]" in o and "command[2]" in o
    assert needs_transfer(old, new) and not needs_transfer(old, _iface())


def _random_stats(n: int, rng: np.random.Generator) -> NormStats:
    obs, ret = RunningMeanStd(shape=(n,)), RunningMeanStd(shape=())
    obs.mean, obs.var, obs.count = rng.normal(size=n), rng.uniform(0.5, 2.0, n), 1234.0
    return NormStats(True, True, 10.0, 10.0, 0.995, 1e-8, obs, ret)


def test_carried_policy_acts_as_the_model_with_the_new_entries_at_zero() -> None:
    """Same seed, same physics: the new policy's joint actions and value equal the model's
    (float32 rounding), its command entries are 0, its new log stds its own initial values."""
    rng = np.random.default_rng(0)
    old_env, new_env = gym.make("TulipWalk-v1", **KW), gym.make("TulipWalk-v1", command_offset=OFFSET, **KW)
    kw = dict(policy_kwargs=dict(net_arch=dict(pi=[32], vf=[32]), log_std_init=-1.5), device="cpu", seed=0)
    src, dst = PPO("MlpPolicy", old_env, **kw), PPO("MlpPolicy", new_env, **{**kw, "seed": 1})
    with torch.no_grad():  # a "trained" source: nothing at its initial values
        for p in src.policy.parameters():
            p.add_(torch.as_tensor(rng.normal(0, 0.1, p.shape), dtype=p.dtype))
    ifaces = env_interface(old_env), env_interface(new_env)
    state = transfer_state_dict(src.policy.state_dict(), dst.policy.state_dict(), *ifaces)
    dst.policy.load_state_dict(state)
    s_old = _random_stats(70, rng)
    s_new = transfer_stats(s_old, *ifaces)
    assert s_new.obs_rms.count == 1234.0 and s_old.obs_rms.mean.shape == (70,)  # the model's left as it was
    np.testing.assert_array_equal(dst.policy.log_std.detach()[12:].numpy(), np.full(3, -1.5, np.float32))
    np.testing.assert_array_equal(dst.policy.log_std.detach()[:12].numpy(), src.policy.log_std.detach().numpy())
    o_old, _ = old_env.reset(seed=4)
    o_new, _ = new_env.reset(seed=4)
    for _ in range(30):
        x_old, x_new = s_old.normalize_obs(o_old), s_new.normalize_obs(o_new)
        a_old, _ = src.predict(x_old, deterministic=True)
        a_new, _ = dst.predict(x_new, deterministic=True)
        np.testing.assert_allclose(a_new[:12], a_old, atol=1e-6)
        assert np.all(a_new[12:] == 0.0)
        with torch.no_grad():
            v_old = src.policy.predict_values(torch.as_tensor(x_old[None]))
            v_new = dst.policy.predict_values(torch.as_tensor(x_new[None]))
        assert float(v_new) == pytest.approx(float(v_old), abs=1e-5)
        o_old, *_ = old_env.step(a_old)
        o_new, *_ = new_env.step(a_new)
        np.testing.assert_allclose(new_env.unwrapped.data.qpos, old_env.unwrapped.data.qpos, atol=1e-5)


def test_refusals_name_the_problem() -> None:
    old = _iface()
    with pytest.raises(ConfigError, match="residual"):
        check_compatible(old, {**copy.deepcopy(old), "residual": False}, "model")
    with pytest.raises(ConfigError, match="action_scale"):
        check_compatible(old, {**copy.deepcopy(old), "action_scale": [2 * x for x in old["action_scale"]]}, "model")
    with pytest.raises(ConfigError, match="control_rate_hz"):
        check_compatible(old, {**copy.deepcopy(old), "control_rate_hz": 100.0}, "model")
    src = PPO("MlpPolicy", gym.make("TulipWalk-v1", **KW), policy_kwargs=dict(net_arch=[16]), device="cpu")
    dst = PPO("MlpPolicy", gym.make("TulipWalk-v1", command_offset=OFFSET, **KW), policy_kwargs=dict(net_arch=[32]),
              device="cpu")
    with pytest.raises(ConfigError, match="policy_kwargs differ"):
        transfer_state_dict(src.policy.state_dict(), dst.policy.state_dict(), old, _iface(command_offset=OFFSET))
