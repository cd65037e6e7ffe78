"""Issue 15's harness (tulip_gym/getup_audit.py, eval/getup_v1_targets.py) and the sensing
routine's search space (tulip_gym/getup_tuning.py)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import tulip_gym  # noqa: F401
from scripts import load_script
from tulip_gym.control.getup import sensing_routine
from tulip_gym.getup_audit import best_pace, run_getup
from tulip_gym.control.getup import posture_vector
from tulip_gym.getup_tuning import roll_values, routine_from, score_randomized, score_roll, search_space, values_of
from tulip_gym.robot import params as P

getup_v1_targets = load_script("eval/getup_v1_targets.py")

SEEDS = (1000, 1001)


def test_outcome_from_state_agrees_with_single_env_episodes() -> None:
    """Success and energy from the vector run equal the single env's own episode metrics, seed
    by seed (the state verdict and the env's flag agree); the time to stand is close."""
    out = run_getup(SEEDS, "prone", nthread=1)
    assert out.success.all() and out.flag_agrees.all()
    for i, seed in enumerate(SEEDS):
        env = gym.make("TulipGetUp-v1", start="prone")
        env.reset(seed=seed)
        while True:
            _, _, term, trunc, info = env.step(np.zeros(12, dtype=np.float32))
            if term or trunc:
                break
        m = info["episode_metrics"]
        # the torso enters the standing band (the state's time) no later than the env's hold
        # starts (its criterion also wants both soles flat and loaded)
        assert m["time_to_stand"] - 1.0 <= out.time_to_stand[i] <= m["time_to_stand"] + 0.021
        assert out.energy[i] == pytest.approx(m["energy"], rel=1e-9)


def test_zero_policy_is_the_routine_and_best_pace_prefers_the_fastest_that_stands() -> None:
    zero = lambda obs: np.zeros((len(obs), 12), dtype=np.float32)  # noqa: E731
    routine, learned = run_getup(SEEDS, "prone", nthread=1), run_getup(SEEDS, "prone", policy=zero, nthread=1)
    np.testing.assert_array_equal(routine.time_to_stand, learned.time_to_stand)
    pace, runs = best_pace(SEEDS, "prone", grid=(1.0, 1.3, 6.0), nthread=1)
    assert runs[6.0].n_success < len(SEEDS)  # six times the scripted clock: the robot cannot follow
    assert pace == 1.3 and runs[1.3].mean_time() < runs[1.0].mean_time()
    with pytest.raises(ValueError, match="pace must be 1"):
        run_getup(SEEDS, "prone", pace=1.3, policy=zero)
    with pytest.raises(ValueError, match="unknown model case"):
        run_getup(SEEDS, "prone", "heavy")


def test_searched_values_round_trip_to_the_table_routine() -> None:
    table = {**values_of(P.GETUP_SENSING_POSTURES.value, P.GETUP_SENSING_DURATION.value,
                         P.GETUP_SENSING_IMPULSE_DURATION.value), **roll_values()}
    r, ref = routine_from(table), sensing_routine()
    np.testing.assert_allclose(r.postures, ref.postures, atol=1e-12)
    np.testing.assert_allclose(r.duration, ref.duration)
    bounds = search_space(table)
    assert all(lo <= table[n] <= hi for n, (lo, hi) in bounds.items())
    assert bounds["rd0"] == (0.2, 2.0) and bounds["d2"] == (0.6, 4.0)
    with pytest.raises(ValueError, match="unknown searched values"):
        routine_from({"x9": 1.0})
    with pytest.raises(ValueError, match="guarded=True"):
        routine_from({"rd0": 0.5}, guarded=False)


def test_targets_cli_prints_the_table_and_writes_json(tmp_path: Path, capsys) -> None:
    out = getup_v1_targets.main(["--starts", "prone", "--cases", "nominal", "--seeds", "1000-1001", "--paces", "1.0",
                                 "1.3", "--pace-cases", "nominal", "--nthread", "1", "--json", str(tmp_path / "g.json")])
    text = capsys.readouterr().out
    assert "| prone | nominal | 2/2" in text and "1.3x: 2/2" in text
    saved = json.loads((tmp_path / "g.json").read_text())
    assert saved["rows"][0]["best_pace"] == 1.3 and out["rows"][0]["routine"]["success"] == 2


def test_randomized_score_counts_the_seeds_that_stand() -> None:
    """score_randomized runs the candidate routine (an env kwarg) on per-seed model draws: the
    table's routine from prone stands on these two seeds; a routine whose stand posture is
    the squat's never does."""
    table = values_of(P.GETUP_SENSING_POSTURES.value, P.GETUP_SENSING_DURATION.value,
                      P.GETUP_SENSING_IMPULSE_DURATION.value)
    kw = {"randomization": {"body_mass": (0.95, 1.05)}}
    score, out = score_randomized(table, SEEDS, ("prone",), kw)
    assert out["prone"][0] == 2 and 20.0 < score < 22.0
    squat = routine_from(table)
    squat.postures[-1] = squat.postures[-2]  # "stand" in the squat: the torso never comes up
    o = run_getup(SEEDS, "prone", env_kwargs={**kw, "routine": squat}, nthread=1)
    assert o.n_success == 0


def test_roll_score_counts_the_seeds_face_down_in_time() -> None:
    """score_roll: a prone start is face down at once (the settle state goes on to the
    thesis' postures within its 0.5 s move), so each seed scores nearly 2; the table's roll
    turns the robot over from supine within 7 s; a "roll" whose swings hold the prone pose
    never does; the horizon must be positive."""
    kw = {"randomization": {"body_mass": (0.95, 1.05)}}
    score, out = score_roll({}, SEEDS, ("prone",), kw, horizon=7.0)
    assert out["prone"][0] == 2 and out["prone"][1] < 0.6 and 3.8 < score < 4.0
    _, out = score_roll({}, SEEDS, ("supine",), kw, horizon=7.0)
    assert out["supine"][0] == 2 and 3.0 < out["supine"][1] < 7.0  # three swings (3.2 s), then the settle
    prone = posture_vector(P.GETUP_PRONE_POSE.value)
    still = {n: math.degrees(prone[P.DRIVEN_JOINTS.index(n.split("_", 1)[1])]) for n in roll_values() if n[1] != "d"}
    score, out = score_roll(still, SEEDS, ("supine",), kw, horizon=7.0)
    assert out["supine"][0] == 0 and score == 0.0
    with pytest.raises(ValueError, match="horizon"):
        score_roll({}, SEEDS, ("prone",), kw, horizon=0.0)


def test_table_names_the_reference_of_each_time_ratio() -> None:
    """A row with a pace grid divides the policy's time by the best pace's; one without by the
    routine's at 1.0x, and says so."""
    from tulip_gym.getup_audit import GetUpOutcome, GetUpRow, table

    def outcome(times: list[float], energy: float) -> GetUpOutcome:
        n = len(times)
        return GetUpOutcome((0,) * n, np.ones(n, bool), np.array(times), np.full(n, energy), np.ones(n, bool))

    routine, best, policy = outcome([10.0, 10.0], 100.0), outcome([8.0, 8.0], 110.0), outcome([6.0, 6.0], 90.0)
    with_grid = GetUpRow("prone", "randomized", routine, 1.2, best, policy)
    without = GetUpRow("prone", "nominal", routine, None, None, policy)
    lines = table([with_grid, without]).splitlines()
    assert lines[2].endswith("| 0.75 | 0.90 |") and "1.2x: 2/2, 8.00 s" in lines[2]
    assert lines[3].endswith("| 0.60 (vs 1.0x) | 0.90 |")


# ---------------------------------------------------------------------------- pace schedules
_TEMPO = dict(tempo_range=(0.7, 2.0), randomization=None, sensor_noise=None, action_latency=(0.0, 0.0))


def test_schedule_of_one_pace_in_every_state_is_the_routine_at_that_pace() -> None:
    """A schedule naming every routine state at 1.3x (its default 1.0 then never applies)
    stands exactly as the routine run at the constant pace 1.3 (``routine_pace``)."""
    from tulip_gym.getup_audit import PaceSchedule

    seeds = [1000, 1001, 1002]
    n_states = sensing_routine().n_states
    scripted = run_getup(seeds, "prone", pace=1.3, env_kwargs=_TEMPO, nthread=1)
    scheduled = PaceSchedule({k: 1.3 for k in range(n_states)}, default=1.0).run(seeds, "prone", env_kwargs=_TEMPO,
                                                                                  nthread=1)
    assert scripted.n_success == 3
    np.testing.assert_array_equal(scheduled.success, scripted.success)
    np.testing.assert_array_equal(scheduled.time_to_stand, scripted.time_to_stand)
    np.testing.assert_array_equal(scheduled.energy, scripted.energy)


def test_policy_on_a_schedule_is_compared_with_the_routine_at_constant_paces_and_the_schedule() -> None:
    """A policy trained on a schedule (``pace_schedule`` with ``tempo_range`` in its kwargs):
    the routine rows run without it (as the routine alone), the schedule row is the routine on
    it, and a zero action on the schedule's base stands exactly as the schedule alone."""
    from tulip_gym.getup_audit import compare

    seeds = [1000, 1001]
    schedule = {4: 1.6, 5: 1.6, 6: 1.4}
    zero = lambda obs: np.zeros((len(obs), 13), dtype=np.float32)  # noqa: E731
    (row,) = compare(["prone"], ["nominal"], seeds, env_kwargs={**_TEMPO, "pace_schedule": schedule}, policy=zero,
                     pace_cases=(), nthread=1)
    alone = run_getup(seeds, "prone", env_kwargs=_TEMPO, nthread=1)
    np.testing.assert_array_equal(row.routine.time_to_stand, alone.time_to_stand)
    assert row.schedule is not None and row.policy is not None and row.schedule.n_success == 2
    assert row.schedule.mean_time() < alone.mean_time() - 0.3  # the faster states show
    np.testing.assert_array_equal(row.policy.time_to_stand, row.schedule.time_to_stand)
    np.testing.assert_allclose(row.policy.energy, row.schedule.energy, rtol=1e-12)
    assert row.to_dict()["schedule"]["success"] == 2


def test_pace_schedule_refusals_name_the_problem() -> None:
    from tulip_gym.getup_audit import PaceSchedule

    with pytest.raises(ValueError, match="must be positive"):
        PaceSchedule({}, default=-1.0)
    with pytest.raises(ValueError, match="must be positive"):
        PaceSchedule({4: 0.0})
    with pytest.raises(ValueError, match="maps state indices"):
        PaceSchedule.parse('{"ten": 1.0}')
    with pytest.raises(ValueError, match="names states \\[40\\]"):
        PaceSchedule({40: 1.0}).run([1000], "prone", env_kwargs=_TEMPO, nthread=1)
