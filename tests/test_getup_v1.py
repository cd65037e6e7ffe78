"""TulipGetUp-v1 (tulip_gym/envs/getup_v1.py): the starts, the sensing routine from MuJoCo
state, the standing phase, the constant pace, the reward terms, the vector env."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from test_vector_equivalence import assert_same, assert_step_same, make_pair

import tulip_gym  # noqa: F401
from tulip_gym.control.getup import StandCriterion
from tulip_gym.envs.getup_v1 import GetUpV1Config, TulipGetUpV1Env
from tulip_gym.rl.config import load_config
from tulip_gym.robot import params as P
from tulip_gym.robot.perturb import ModelPerturbation

ZERO = np.zeros(12, dtype=np.float32)
CONFIG = Path(__file__).resolve().parents[1] / "configs" / "ppo.yaml"


def torso_axes(env) -> np.ndarray:
    """(3, 3): the torso's x (front), y (left), z (head) axes in world coordinates, as columns."""
    return env.data.xmat[env.robot.torso_id].reshape(3, 3)


def run(env, seed: int, action=ZERO, until=None):
    """Step an episode to its end (or until ``until(env, info)``); the torso heights [m] and
    the last info."""
    env.reset(seed=seed)
    heights = []
    while True:
        _, _, term, trunc, info = env.step(action)
        heights.append(env.robot.torso_height(env.data))
        if term or trunc or (until is not None and until(env, info)):
            return np.array(heights), info, term


@pytest.mark.parametrize("start,axis,sign", [("prone", 0, -1), ("supine", 0, 1), ("left_side", 1, -1),
                                             ("right_side", 1, 1)])
def test_fixed_starts_lie_as_named(start: str, axis: int, sign: int) -> None:
    env = TulipGetUpV1Env(start=start)
    env.reset(seed=0)
    R = torso_axes(env)
    assert R[2, axis] == pytest.approx(sign, abs=0.02)  # that torso axis along the world vertical
    assert env.robot.torso_height(env.data) < 0.2
    lowest = min(env.data.geom_xpos[g, 2] - env.model.geom_rbound[g] for g in range(1, env.model.ngeom)
                 if env.model.geom_contype[g])
    assert lowest < 0.01  # resting on the floor


def test_drawn_starts_follow_the_seed() -> None:
    sides, quats = set(), []
    for seed in range(8):
        env = TulipGetUpV1Env(start="side")
        env.reset(seed=seed)
        sides.add(round(float(torso_axes(env)[2, 1])))
        rnd = TulipGetUpV1Env(start="random")
        rnd.reset(seed=seed)
        quats.append(rnd.data.xquat[rnd.robot.torso_id].copy())
        rnd.reset(seed=seed)
        np.testing.assert_array_equal(rnd.data.xquat[rnd.robot.torso_id], quats[-1])
    assert sides == {-1, 1}
    assert len({tuple(np.round(q, 6)) for q in quats}) == 8


def test_prone_routine_stands_and_holds_the_standing_phase() -> None:
    """From prone the routine alone stands; the episode ends with success only after the
    standing phase: the torso (MuJoCo state) at standing height for the last 3 + 2 s."""
    env = TulipGetUpV1Env(start="prone")
    heights, info, term = run(env, seed=1)
    assert term and info["success"] and info["episode_metrics"]["success"] == 1.0
    hold = int(round((P.GETUP_HOLD_TIME.value + env.config.standing_time) / env.dt))
    assert np.all(heights[-hold:] >= P.GETUP_HEIGHT_FRACTION.value * P.GETUP_STAND_HEIGHT.value)
    t_stand = info["time_to_stand"]
    assert env.time == pytest.approx(t_stand + P.GETUP_HOLD_TIME.value + env.config.standing_time, abs=env.dt)
    assert t_stand < 12.0


def test_success_bonus_falls_with_time_and_a_fall_in_the_phase_ends_without_success() -> None:
    env = TulipGetUpV1Env(start="prone")
    scale = env.config.reward_scales
    stood = lambda e, i: bool(i["stood"])  # noqa: E731
    _, info, _ = run(env, seed=2, until=stood)
    assert info["reward_success"] == pytest.approx(scale["success"] * (1 - info["time_to_stand"] / 25.0))
    assert not info["success"]
    env.data.xfrc_applied[env.robot.torso_id, 0] = 200.0  # shove it over in the standing phase
    fell = None
    for _ in range(100):
        _, _, term, trunc, info = env.step(ZERO)
        if term:
            fell = info
            break
    assert fell is not None and not fell["success"] and fell["reward_fall"] == -scale["fall"]
    assert fell["episode_metrics"]["success"] == 0.0 and fell["episode_metrics"]["stood"] == 1.0


def test_routine_pace_runs_the_clock_at_a_constant_rate() -> None:
    env = TulipGetUpV1Env(start="prone", routine_pace=1.5)
    env.reset(seed=0)
    for _ in range(50):
        _, _, _, _, info = env.step(ZERO)
    assert info["routine_clock"] == pytest.approx(1.5 * env.time, abs=1e-9)


@pytest.mark.parametrize("tempo", [False, True])
def test_pace_schedule_sets_the_clock_rate_per_routine_state(tempo: bool) -> None:
    """Along an episode the routine's clock (``info["routine_clock"]``) advances by the
    schedule's rate for the state the routine was in, ``routine_pace`` in the others; with
    ``tempo_range`` the pace entry's rate (1.5 at p = 0.5 in (0.5, 2.0)) times the
    schedule's (1 in the others). JSON-style digit keys are read as state indices."""
    schedule = {4: 2.0, 5: 0.8, 10: 1.5}
    kwargs = dict(start="prone", pace_schedule={str(k): v for k, v in schedule.items()})
    if tempo:
        kwargs["tempo_range"] = (0.5, 2.0)
    else:
        kwargs["routine_pace"] = 1.2
    env = gym.make("TulipGetUp-v1", **kwargs)
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    if tempo:
        action[-1] = 0.5
    env.reset(seed=1000)
    dt = env.unwrapped.dt
    state, clock = int(env.unwrapped.routine_state), float(env.unwrapped.routine_clock)
    seen = set()
    for _ in range(500):
        _, _, term, trunc, info = env.step(action)
        rate = (info["routine_clock"] - clock) / dt
        want = schedule.get(state, 1.0 if tempo else 1.2) * (1.5 if tempo else 1.0)
        assert rate == pytest.approx(want, rel=1e-9), (state, rate)
        seen.add(state)
        state, clock = int(info["routine_state"]), float(info["routine_clock"])
        if term or trunc:
            break
    assert {0, 4, 5, 6, 10} <= seen


def test_pace_schedule_refusals() -> None:
    with pytest.raises(ValueError, match="names states \\[11\\]; the routine has states 0..10"):
        gym.make("TulipGetUp-v1", pace_schedule={11: 1.0})
    with pytest.raises(ValueError, match="keys are routine state indices"):
        GetUpV1Config(pace_schedule={"squat": 1.0})
    with pytest.raises(ValueError, match="rate of state 4 must be positive"):
        GetUpV1Config(pace_schedule={4: -1.0})
    with pytest.raises(ValueError, match="rate of state 4 must be a number"):
        GetUpV1Config(pace_schedule={4: "fast"})
    with pytest.raises(ValueError, match="maps routine state indices"):
        GetUpV1Config(pace_schedule=[1.0, 2.0])


def test_rewards_pay_no_action_entry() -> None:
    env = TulipGetUpV1Env(start="prone", tempo_range=(0.5, 2.0))
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(13, dtype=np.float32))
    terms = {k[len("reward_"):] for k in info if k.startswith("reward_")}
    assert terms == {"progress", "success", "standing", "fall", "energy"}
    assert info["reward_energy"] == pytest.approx(-env.config.reward_scales["energy"] * env.power())


def test_bad_settings() -> None:
    with pytest.raises(ValueError, match="start must be one of"):
        GetUpV1Config(start="upside_down")
    with pytest.raises(ValueError, match="routine_pace"):
        gym.make("TulipGetUp-v1", routine_pace=0.0)
    with pytest.raises(ValueError, match="give one of them"):
        gym.make("TulipGetUp-v1", routine_pace=1.5, tempo_range=(0.5, 2.0))
    with pytest.raises(ValueError, match="standing_time"):
        GetUpV1Config(standing_time=0.0)


def test_heavier_torso_still_stands_from_prone() -> None:
    """The v0 routine fails at torso mass +15 % (issue 15); the sensing routine stands."""
    env = TulipGetUpV1Env(start="prone", perturbation=ModelPerturbation(body_mass={"torso": 1.15}))
    _, info, _ = run(env, seed=3)
    assert info["success"]
    v0 = gym.make("TulipGetUp-v0", perturbation=ModelPerturbation(body_mass={"torso": 1.15}))
    v0.reset(seed=3)
    while True:
        _, _, term, trunc, info0 = v0.step(ZERO)
        if term or trunc:
            break
    assert not info0["episode_metrics"]["success"]


def test_vector_env_equals_single_envs_from_random_starts() -> None:
    n = 3
    vec, ref = make_pair(n, env_id="TulipGetUp-v1", start="random", episode_time=2.0)
    assert_same(vec.reset(seed=7), ref.reset(seed=7), "reset")
    rng = np.random.default_rng(0)
    for k in range(130):  # past the 2 s time limit: autoreset draws new starts
        a = rng.uniform(-0.3, 0.3, (n, 12)).astype(np.float32)
        assert_step_same(vec.step(a), ref.step(a), k)
    vec.close(), ref.close()


def test_contact_hold_counts_a_chattering_stand() -> None:
    """Under the training's noise and latency the standing robot's feet chatter: a sole reads
    0 N for single samples while the torso stays upright (seed 2006 from prone, validation).
    Without the contact hold (v0's test, this sample only) every 2 s hold breaks and the
    episode runs out; with v1's 0.1 s hold it stands. Judged from the sensor and the torso."""
    kwargs = dict(load_config(CONFIG, "TulipGetUp-v1")["env_kwargs"])
    kwargs.pop("tempo_range")
    kwargs["start"] = "prone"
    assert StandCriterion(contact_hold=P.GETUP_CONTACT_HOLD.value).window(0.02) == 6
    assert StandCriterion().window(0.02) == 1
    with pytest.raises(ValueError, match="contact_hold"):
        StandCriterion(contact_hold=-0.1)
    outcome = {}
    for name, criterion in [("none", StandCriterion()), ("v1", None)]:
        env = TulipGetUpV1Env(criterion=criterion, **kwargs)
        env.reset(seed=2006)
        chatter, upright, term = 0, [], False
        while True:
            _, _, term, trunc, info = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
            if env.data.time > 10.0:  # stood up by then (the stand begins near 7.5 s)
                up = env.task.criterion.upright(env.task.tilt, env.task.height)[0]
                upright.append(up)
                chatter += int(up and env.task.sole_forces[0].min() < P.GETUP_MIN_SOLE_FORCE.value)
            if term or trunc:
                break
        outcome[name] = (bool(info["success"]), term, chatter, all(upright))
    none, v1 = outcome["none"], outcome["v1"]
    assert none[3] and none[2] >= 5  # upright to the end, and a sole lost its reading >= 5 times
    assert not none[0] and not none[1]  # the hold never completed: truncated at the time limit
    assert v1[0] and v1[1] and v1[3]  # with the hold it stood, held the phase and stayed upright
