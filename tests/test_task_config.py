"""Task configs (one dataclass per task, keyword overrides) and reward terms recomputed by hand."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import tulip_gym  # noqa: F401
from tulip_gym.envs.getup import GetUpConfig
from tulip_gym.envs.stand import StandConfig
from tulip_gym.envs.walk import WalkConfig
from tulip_gym.robot import params as P


@pytest.mark.parametrize("env_id, cls", [("TulipStand-v0", StandConfig), ("TulipGetUp-v0", GetUpConfig),
                                         ("TulipWalk-v0", WalkConfig)])
def test_defaults_come_from_the_config(env_id: str, cls: type) -> None:
    base = gym.make(env_id).unwrapped
    assert base.config == cls()
    assert base.max_episode_steps == round(cls().episode_time / base.dt)


def test_keyword_overrides_reach_the_config_and_the_base_env() -> None:
    base = gym.make("TulipWalk-v0", w_energy=0.01, velocity_margin=0.3, push_force=5.0).unwrapped
    assert base.config.reward_scales["energy"] == 0.01
    assert base.config.reward_scales["velocity"] == WalkConfig().reward_scales["velocity"]
    assert base.config.velocity_margin == 0.3
    assert base.push_force == 5.0  # a base-env keyword passes through


def test_a_config_object_and_overrides_combine() -> None:
    cfg = WalkConfig(episode_time=4.0, command=(0.3, 0.0, 0.0))
    base = gym.make("TulipWalk-v0", config=cfg, w_alive=2.0).unwrapped
    assert base.config.episode_time == 4.0 and base.command.tolist() == [0.3, 0.0, 0.0]
    assert base.config.reward_scales["alive"] == 2.0


def test_bad_config_input_is_named() -> None:
    with pytest.raises(ValueError, match=r"unknown reward term 'speed'.*velocity"):
        gym.make("TulipWalk-v0", w_speed=1.0)
    with pytest.raises(ValueError, match="finite and >= 0"):
        gym.make("TulipStand-v0", w_alive=-1.0)
    with pytest.raises(ValueError, match="velocity_margin"):
        gym.make("TulipWalk-v0", velocity_margin=0.0)
    with pytest.raises(TypeError, match="WalkConfig"):
        gym.make("TulipWalk-v0", config=StandConfig())


def test_a_zero_scale_reports_a_zero_term() -> None:
    env = gym.make("TulipStand-v0", w_alive=0.0)
    env.reset(seed=0)
    _, reward, _, _, info = env.step(np.zeros(12))
    assert info["reward_alive"] == 0.0
    assert reward == pytest.approx(sum(v for k, v in info.items() if k.startswith("reward_")))


def test_a_zero_scale_term_is_not_computed(monkeypatch: pytest.MonkeyPatch) -> None:
    """A term switched off (scale 0) is skipped, not computed and multiplied by 0: its method
    is never called, its entry is 0, and the other terms are the same as with it computed."""
    from tulip_gym.envs.joystick import JoystickTask

    def run(w_lat: float) -> tuple[float, dict]:
        env = gym.make("TulipWalk-v1", command=(0.2, 0.0, 0.0), w_tracking_lat_vel=w_lat)
        env.reset(seed=3)
        for _ in range(5):
            _, reward, _, _, info = env.step(np.zeros(env.action_space.shape))
        return reward, info

    reward_on, info_on = run(1.0)
    assert info_on["reward_tracking_lat_vel"] > 0.0  # the term is live at a nonzero scale

    def boom(self, *args):  # noqa: ANN001, ANN002, ANN202
        raise AssertionError("a zero-scale term was computed")

    monkeypatch.setattr(JoystickTask, "_term_tracking_lat_vel", boom)
    reward_off, info_off = run(0.0)
    assert info_off["reward_tracking_lat_vel"] == 0.0
    others = [k for k in info_on if k.startswith("reward_") and k != "reward_tracking_lat_vel"]
    assert others and all(info_off[k] == info_on[k] for k in others)
    assert reward_off == pytest.approx(reward_on - info_on["reward_tracking_lat_vel"])


def test_stand_terms_from_the_state_by_hand() -> None:
    """dm_control's gaussian tolerance, exp(-(d/margin)^2 ln(1/0.1)), on the torso's tilt and
    height read from MuJoCo, and the action cost as the plain mean square."""
    env = gym.make("TulipStand-v0", push_force=40.0, push_interval=(0.1, 0.2))
    env.reset(seed=1)
    base = env.unwrapped
    cfg = base.config
    rng = np.random.default_rng(0)
    for _ in range(40):
        a = rng.uniform(-0.5, 0.5, 12)
        _, _, terminated, _, info = env.step(a)
        r = base.data.site_xmat[base.robot.imu_site].reshape(3, 3)
        tilt = math.acos(max(-1.0, min(1.0, r[2, 2])))
        expected_upright = math.exp(-((tilt / cfg.upright_margin) ** 2) * math.log(10.0))
        assert info["reward_upright"] == pytest.approx(cfg.reward_scales["upright"] * expected_upright, rel=1e-12)
        h = base.data.xipos[base.robot.torso_id][2]  # the torso body's COM height
        lo = cfg.height_fraction * base.stand_height
        expected_height = 1.0 if h >= lo else math.exp(-(((lo - h) / cfg.height_margin) ** 2) * math.log(10.0))
        assert info["reward_height"] == pytest.approx(cfg.reward_scales["height"] * expected_height, rel=1e-12)
        assert info["reward_action"] == pytest.approx(-cfg.reward_scales["action"] * np.mean(a**2), rel=1e-12)
        if terminated:
            break


def test_walk_alive_and_energy_terms_by_hand() -> None:
    env = gym.make("TulipWalk-v0")
    env.reset(seed=0)
    base = env.unwrapped
    scales = base.config.reward_scales
    e_prev = 0.0
    for _ in range(30):
        _, _, _, _, info = env.step(np.zeros(12))
        work = info["energy"] - e_prev  # J in this step, integrated at the physics rate
        e_prev = info["energy"]
        assert info["reward_energy"] == pytest.approx(-scales["energy"] * work / base.dt, rel=1e-12)
        assert info["reward_alive"] == scales["alive"] * (base.robot.torso_height(base.data) > P.FALL_HEIGHT.value)


def test_getup_success_and_forgone_terms() -> None:
    """On the success step: the bonus, plus what height and upright could still have paid."""
    env = gym.make("TulipGetUp-v0")
    env.reset(seed=7)
    base = env.unwrapped
    scales = base.config.reward_scales
    for k in range(1, base.max_episode_steps + 1):
        _, _, terminated, _, info = env.step(np.zeros(12))
        if terminated:
            break
        assert info["reward_success"] == 0.0 and info["reward_forgone"] == 0.0
    assert terminated and info["is_success"]
    assert info["reward_success"] == scales["success"]
    assert info["reward_forgone"] == (scales["height"] + scales["upright"]) * (base.max_episode_steps - k)
