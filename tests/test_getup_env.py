"""TulipGetUp-v0: prone start, zero residual == plain scripted run, success, shaping, modes."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from tulip_gym.envs.getup import GetUpTrace, TulipGetUpEnv
from tulip_gym.robot import params as P
from tulip_gym.robot.model import TulipModel, load_model


def test_stand_height_param_matches_model():
    m = load_model()
    d = mujoco.MjData(m)
    r = TulipModel(m)
    r.set_qpos(d, np.zeros(len(P.JOINT_NAMES)))
    r.place_on_floor(d)
    assert r.torso_height(d) == pytest.approx(P.GETUP_STAND_HEIGHT.value, abs=1e-3)


def test_prone_start_rests_on_torso_knees_and_arm_tips():
    env = TulipGetUpEnv()
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.zeros(12))
    m, d = env.model, env.data
    touching = {m.geom(g).name for c in d.contact[: d.ncon] for g in (c.geom1, c.geom2)}
    assert touching == {"floor", "torso_shell", "left_knee_cap", "right_knee_cap",
                        "left_arm_tip", "right_arm_tip"}
    up = env.robot.torso_up(d)
    assert abs(up[2]) < 0.1 and up[0] > 0.9  # torso lying, head forward (+x)
    env.close()


def test_zero_residual_is_the_routine_and_stands_up():
    """With a zero action the servos track exactly the routine's setpoints, and the routine
    gets up (seed 7, judged from the state; the 10-seed check is eval/getup_baseline.py)."""
    seed = 7
    env = TulipGetUpEnv(action_scale=0.5)
    env.reset(seed=seed)
    trace = GetUpTrace()
    info, k = {}, 0
    for k in range(env.max_episode_steps):
        _, _, term, _, info = env.step(np.zeros(12))
        trace(env)
        np.testing.assert_array_equal(trace.q_set[-1], env.task.routine_state.q_set[0])
        if term:
            break
    assert info["is_success"] and term
    a = trace.arrays()
    held = a["t"] >= a["t"][-1] - P.GETUP_HOLD_TIME.value + 1e-9
    assert a["standing"][held].all()  # the last 2 s all stand ...
    assert np.all(a["height"][held] > 0.9 * P.GETUP_STAND_HEIGHT.value)  # ... tall
    assert np.all(np.degrees(a["tilt"][held]) < 15.0)  # ... and upright
    assert np.sum(a["power"]) * env.dt == pytest.approx(info["energy"], rel=1e-12)
    metrics = info["episode_metrics"]
    assert metrics["success"] == 1.0 and metrics["final_state"] == len(P.GETUP_POSTURES.value) - 1
    assert 0 < metrics["time_to_stand"] < P.GETUP_EPISODE_TIME.value - P.GETUP_HOLD_TIME.value
    # the hold began when the standing stretch that ended the episode began
    stretch = np.flatnonzero(~a["standing"])[-1] + 1
    assert metrics["time_to_stand"] == pytest.approx(a["t"][stretch], abs=1e-9)
    assert metrics["energy"] == info["energy"]
    assert 0 < metrics["peak_torque_ratio"] <= 1.0 + 1e-9  # torques clipped at the limits
    assert info["reward_success"] > 0
    env.close()


def test_residual_scale_and_absolute_mode():
    a = np.full(12, 0.5)
    runs = {}
    for scale in (0.0, 0.2):
        env = TulipGetUpEnv(action_scale=scale)
        env.reset(seed=1)
        for _ in range(50):
            env.step(a)
        runs[scale] = env.data.qpos.copy()
        env.close()
    env = TulipGetUpEnv()
    env.reset(seed=1)
    for _ in range(50):
        env.step(np.zeros(12))
    np.testing.assert_array_equal(runs[0.0], env.data.qpos)  # scale 0 == baseline
    assert not np.allclose(runs[0.2], env.data.qpos)
    env.close()

    env = TulipGetUpEnv(residual=False)
    obs, _ = env.reset(seed=1)
    states = []
    for _ in range(200):
        obs, r, term, trunc, info = env.step(env.baseline_action())
        states.append(info["routine_state"])
    assert states[-1] > states[0]  # the routine runs on (for shaping) in absolute mode
    env.close()


def test_observation_parts_and_progress_potential_telescopes():
    env = TulipGetUpEnv(gamma=1.0)
    obs, _ = env.reset(seed=2)
    layout = dict(env.observation_layout)
    assert layout["routine_state"] == len(P.GETUP_POSTURES.value)
    assert layout["routine_progress"] == 1
    phi0 = env.task.phi[0]
    total, rng = 0.0, np.random.default_rng(0)
    for _ in range(150):
        _, r, _, _, info = env.step(rng.uniform(-1, 1, 12))
        total += info["reward_progress"]
        terms = sum(v for k, v in info.items() if k.startswith("reward_"))
        assert r == pytest.approx(terms)
    # with gamma = 1 the shaping sums to w (Phi_T - Phi_0): no net gain from going back and forth
    assert total == pytest.approx(env.config.reward_scales["progress"] * (env.task.phi[0] - phi0))
    obs_parts = np.split(obs, np.cumsum([n for _, n in env.observation_layout])[:-1])
    onehot = obs_parts[[n for n, _ in env.observation_layout].index("routine_state")]
    assert onehot.sum() == 1.0
    env.close()


def test_registered_and_bad_args():
    env = gym.make("TulipGetUp-v0")
    assert env.unwrapped.max_episode_steps == 1000
    env.close()
    with pytest.raises(ValueError):
        TulipGetUpEnv(gamma=0.0)
    with pytest.raises(ValueError):
        TulipGetUpEnv(w_energy=-1.0)


def test_routine_pace_action():
    """tempo_range adds a 13th action entry that runs the routine's clock faster or slower:
    p = 0 is the scripted run step for step; p = 1 advances the clock by hi * dt per step and
    gets up sooner; p = -1 by lo * dt; the pace term pays w_pace (rate - 1)."""
    lo, hi = 0.7, 1.4
    plain = TulipGetUpEnv()
    paced = TulipGetUpEnv(tempo_range=(lo, hi))
    assert paced.action_space.shape == (13,) and paced.action_names[-1] == "routine_pace"
    assert plain.action_space.shape == (12,)
    plain.reset(seed=4)
    paced.reset(seed=4)
    for _ in range(60):
        plain.step(np.zeros(12))
        _, _, _, _, info = paced.step(np.zeros(13))
        np.testing.assert_array_equal(plain.data.qpos, paced.data.qpos)
    assert info["routine_clock"] == info["time"] and info["reward_pace"] == 0.0
    plain.close()

    for p, rate in ((1.0, hi), (-1.0, lo), (0.5, 1 + 0.5 * (hi - 1))):
        paced.reset(seed=4)
        a = np.zeros(13)
        a[-1] = p
        n = 40
        for _ in range(n):
            _, r, _, _, info = paced.step(a)
        assert info["routine_clock"] == pytest.approx(n * rate * paced.dt)
        assert info["reward_pace"] == pytest.approx(paced.config.reward_scales["pace"] * (rate - 1))
        assert r == pytest.approx(sum(v for k, v in info.items() if k.startswith("reward_")))

    times = {}
    for p in (0.0, 1.0):
        paced.reset(seed=4)
        a = np.zeros(13)
        a[-1] = p
        while True:
            _, _, term, trunc, info = paced.step(a)
            if term or trunc:
                break
        assert info["episode_metrics"]["success"] == 1.0
        times[p] = info["episode_metrics"]["time_to_stand"]
    assert times[1.0] < 0.85 * times[0.0]  # the scripted durations leave slack
    paced.close()


def test_pace_needs_residual_and_a_valid_range():
    for bad in ((0.0, 1.5), (1.1, 1.5), (0.5, 0.9), (1.0, 1.0)):
        with pytest.raises(ValueError, match="tempo_range"):
            TulipGetUpEnv(tempo_range=bad)
    with pytest.raises(ValueError, match="residual=True"):
        TulipGetUpEnv(tempo_range=(0.7, 1.4), residual=False)
    env = TulipGetUpEnv(tempo_range=(0.7, 1.4))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="routine_pace"):
        env.step(np.r_[np.zeros(12), np.nan])
    with pytest.raises(ValueError, match=r"shape \(13,\)"):
        env.step(np.zeros(12))
    env.close()
