"""tulip_gym.push_sampling: the residual sampler that asks whether a push has a way out."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import tulip_gym  # noqa: F401
from tulip_gym.audit import ScriptedPush
from tulip_gym.joystick_audit import NOMINAL
from tulip_gym.push_sampling import (
    SamplerSettings,
    knot_noise,
    pushed_walks,
    recover,
    run_base,
)


def _make(command: tuple[float, float, float] = (0.35, 0.0, 0.0)):
    return lambda: gym.make("TulipWalk-v1", command=command, **NOMINAL).unwrapped


def test_knot_noise_is_piecewise_linear_through_its_knots():
    rng = np.random.default_rng(3)
    seq = knot_noise(rng, n=5, knots=4, steps=7, dim=2, sigma=1.0)
    knots = np.random.default_rng(3).normal(0.0, 1.0, (5, 4, 2))
    assert seq.shape == (5, 7, 2)
    # 7 steps over 4 knots: the knots sit at steps 0, 2, 4, 6, the steps between halfway
    np.testing.assert_allclose(seq[:, [0, 2, 4, 6]], knots, atol=1e-12)
    np.testing.assert_allclose(seq[:, 1], 0.5 * (knots[:, 0] + knots[:, 1]), atol=1e-12)
    np.testing.assert_allclose(seq[:, 5], 0.5 * (knots[:, 2] + knots[:, 3]), atol=1e-12)


def test_knot_noise_scales_with_sigma_and_refuses_too_few_knots():
    big = knot_noise(np.random.default_rng(0), 2000, 2, 1, 1, sigma=2.0)
    assert 1.8 < big.std() < 2.2
    with pytest.raises(ValueError, match="knots >= 2"):
        knot_noise(np.random.default_rng(0), 1, 1, 5, 1, 1.0)


@pytest.mark.parametrize("kwargs, match", [({"samples": 1}, "samples"), ({"knots": 1}, "knots"),
                                           ({"sigma": 0.0}, "sigma"), ({"temperature": -1.0}, "temperature"),
                                           ({"w_rate": float("nan")}, "w_rate"), ({"plan_steps": 2.5}, "plan_steps")])
def test_settings_refuse_bad_numbers(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SamplerSettings(**kwargs)


def test_the_push_is_applied_in_its_steps_and_removed_after():
    push = ScriptedPush((-40.0, 10.0, 0.0), start=0.04, duration=0.04)  # control steps 2 and 3
    walk = pushed_walks(_make(), None, push, [0])[0]
    torso = walk.env.robot.torso_id
    seen = []
    for _ in range(5):
        walk.step()
        seen.append(walk.env.data.xfrc_applied[torso, :3].copy())
    heading = walk._yaw0  # the command turns nothing: the heading is the start's yaw
    c, s = np.cos(heading), np.sin(heading)
    expected = np.array([-40.0 * c - 10.0 * s, -40.0 * s + 10.0 * c, 0.0])
    np.testing.assert_allclose(seen[0], 0.0)
    np.testing.assert_allclose(seen[1], 0.0)
    np.testing.assert_allclose(seen[2], expected, atol=1e-9)
    np.testing.assert_allclose(seen[3], expected, atol=1e-9)
    np.testing.assert_allclose(seen[4], 0.0, atol=1e-9)
    assert walk.time == pytest.approx(5 * walk.dt)


def test_a_residual_step_is_clipped_to_the_action_box():
    walk = pushed_walks(_make(), None, ScriptedPush((0.0, 0.0, 0.0), 1.0, 0.1), [0])[0]
    _, action, tilt, rate2 = walk.step(np.full(walk.env.action_space.shape, 5.0))
    np.testing.assert_array_equal(action, 1.0)
    assert 0.0 <= tilt < 0.5 and rate2 >= 0.0


def test_recover_refuses_a_window_past_the_end_and_no_workers():
    walk = pushed_walks(_make(), None, ScriptedPush((-40.0, 0.0, 0.0), 0.2, 0.1), [0])[0]
    with pytest.raises(ValueError, match="window"):
        recover(walk, window=0.5, end=0.5)
    with pytest.raises(ValueError, match="window"):
        recover(walk, window=0.0, end=2.0)
    with pytest.raises(ValueError, match="workers"):
        recover(walk, window=0.2, end=2.0, workers=0)


@pytest.mark.slow
def test_a_sampled_residual_outlasts_the_controller_under_a_40N_front_push():
    """The gait controller falls within half a second of a 40 N, 0.1 s push from the front
    (docs/walk_v1.md); a residual sampled on copies of the env keeps it up longer, judged from
    the torso's height and tilt. (Sampling and chaos make the exact fall time machine-bound, so
    the test asks for a clear margin, not for a fixed outcome.)"""
    push = ScriptedPush((-40.0, 0.0, 0.0), start=2.0, duration=0.1)
    alone = run_base(pushed_walks(_make(), None, push, [1000])[0], end=4.0)
    assert not alone.survived and 2.0 < alone.fall_time < 3.0
    settings = SamplerSettings(samples=24, sigma=0.5, plan_steps=15)
    walk = pushed_walks(_make(), None, push, [1000])[0]
    sampled = recover(walk, window=0.4, end=4.0, settings=settings, seed=0, workers=2)
    assert sampled.survived or sampled.fall_time > alone.fall_time + 0.3
    assert sampled.actions.shape == sampled.base_actions.shape == (20, 12)
    assert np.all(np.abs(sampled.actions) <= 1.0)
    assert np.abs(sampled.actions - sampled.base_actions).mean() > 0.01  # it did act


# ---------------------------------------------------------------- eval/push_feasibility.py
def _cli():
    from tests.scripts import load_script

    return load_script("eval/push_feasibility.py")


@pytest.mark.parametrize("argv, match", [
    (["--cases", "forward_0.3"], "without a push"),
    (["--cases", "no_such_case"], "no_such_case"),
    (["--window", "0"], "--window"),
    (["--policy", "policies/TulipWalk-v1", "--action-scale", "0.3"], "--action-scale"),
    (["--action-scale", "-0.1"], "--action-scale"),
    (["--samples", "1"], "samples"),
])
def test_cli_refuses_bad_arguments(argv, match, capsys):
    with pytest.raises(SystemExit):
        _cli().main(argv)
    assert match in capsys.readouterr().err


def test_cli_reports_each_seed_alone_and_sampled(tmp_path):
    """A tiny run (one seed, a one-step window, two samples): the JSON holds both verdicts per
    seed, the counts are theirs, and the base alone under the 40 N front push falls, as the
    controller's 0/20 in docs/walk_v1.md."""
    out = tmp_path / "pf.json"
    res = _cli().main(["--cases", "push_front_40N", "--seeds", "1000", "--window", "0.02", "--samples", "2",
                       "--plan-steps", "2", "--tail-steps", "0", "--workers", "1", "--json", str(out)])
    import json

    saved = json.loads(out.read_text())
    (case,) = saved["cases"]
    assert case["case"] == "push_front_40N" and case["command"] == [0.3, 0.0, 0.0]
    (row,) = case["seeds"]
    assert row["seed"] == 1000 and row["alone"] is False and 5.0 < row["alone_fall_time"] < 6.5
    assert case["alone_survivors"] == int(row["alone"]) and case["sampled_survivors"] == int(row["sampled"])
    assert saved["action_scale"] == pytest.approx(0.15)  # configs/ppo.yaml's: the policy's action space
    assert "| push_front_40N | 0/1 |" in res["table"]
