"""Issue 14's comparison harness (tulip_gym/joystick_audit.py, eval/walk_v1_targets.py): the
figures judged against another command, the controller's best setting, a policy run through
the same cases, the path drift."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from scripts import load_script
from tulip_gym.audit import ScriptedPush, Target, Trace, WalkCase, run_case, summarize_trace
from tulip_gym.joystick_audit import (ENV_ID, ISSUE14_CASES, NOMINAL, ComparedCase, compare_all, phase_report,
                                     phase_starts, phase_table, push_force_sweep, push_phase_sweep,
                                     rough_amplitude_sweep, select, sweep_report, sweep_table, table)


def _straight(case: WalkCase, fwd: float, lat: float, steps: int, dt: float) -> Trace:
    """One seed walking straight along x at ``fwd`` m/s and ``lat`` m/s to its left."""
    t = np.arange(steps + 1) * dt
    com = np.stack([fwd * t, lat * t], axis=-1)[:, None, :]
    z = np.zeros((steps, 1))
    return Trace(com, np.zeros((steps + 1, 1)), np.zeros((steps + 1, 1)), case.commands(steps, dt), z, z,
                 z, np.zeros((steps, 1, 2), dtype=bool), z, np.zeros(1, dtype=bool), np.zeros(1, dtype=bool),
                 np.full(1, np.nan), dt)


def test_figures_are_judged_against_the_other_command() -> None:
    """A walk at 0.3 m/s run at a 0.45 command and judged for 0.3: no speed error; judged for
    its own command: 0.15."""
    dt = 0.02
    run = WalkCase("run", (0.45, 0.0, 0.0), duration=10.0)
    judged = WalkCase("judged", (0.45, 0.0, 0.0), duration=10.0, judged_against=(0.3, 0.0, 0.0))
    trace = _straight(run, 0.3, 0.0, 500, dt)  # one run, summarized for both (as compare_all caches it)
    _, own = summarize_trace(run, trace)
    _, other = summarize_trace(judged, trace)
    assert own["speed_error"] == pytest.approx(0.15)
    assert other["speed_error"] == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match="judged_against"):
        WalkCase("x", (0.1, 0.0, 0.0), judged_against=(0.1, 0.0))


def test_path_drift_per_ten_metres() -> None:
    """0.25 m/s forward and 5 mm/s sideways: 0.2 m sideways per 10 m."""
    case = WalkCase("drift", (0.25, 0.0, 0.0), duration=10.0)
    _, fig = summarize_trace(case, _straight(case, 0.25, 0.005, 500, 0.02))
    assert fig["path_drift"] == pytest.approx(0.2)
    _, still = summarize_trace(case, _straight(case, 0.0, 0.0, 500, 0.02))
    assert math.isnan(still["path_drift"])


def test_the_issue_cases() -> None:
    names = [c.case.name for c in ISSUE14_CASES]
    assert len(names) == len(set(names))
    for c in ISSUE14_CASES:
        assert c.case.schedule[0][1] in c.candidates  # the controller may always use the case's own command
    fwd = {c.case.name: c for c in ISSUE14_CASES if c.case.name.startswith("forward_")}
    assert sorted(c.case.schedule[0][1][0] for c in fwd.values()) == [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.694]
    assert all(Target("speed_error", "<=", 0.07) in c.case.targets for c in fwd.values())
    pushes = [c for c in ISSUE14_CASES if c.case.push is not None]
    assert sorted(abs(max(c.case.push.force, key=abs)) for c in pushes) == [40.0] * 4
    for c in ISSUE14_CASES:  # only the randomized cases keep the training's randomization
        assert (c.case.env_kwargs.get("randomization", "kept") == "kept") == c.case.name.startswith("randomized")
    with pytest.raises(ValueError, match="unknown cases"):
        select(["forward_9"])


def test_randomized_cases_judge_every_policy_under_the_same_pushes() -> None:
    """A policy trained with stronger pushes (its kwargs: 0-40 N every 3-6 s) meets the
    randomized cases' 10 N every 2-4 s; its own randomization stays."""
    from tulip_gym.audit import make_case_env

    base = {"push_force": (0.0, 40.0), "push_interval": (3.0, 6.0), "randomization": {"floor_friction": [0.5, 0.6]}}
    for c in select(["randomized_0.1", "randomized_0.5"]):
        envs = make_case_env(c.case, 1, env_id=ENV_ID, base_kwargs=base)
        t = envs.template
        assert (t.push_force, t.push_interval, t.push_duration) == (10.0, (2.0, 4.0), 0.1)
        assert tuple(t.randomizer.config.floor_friction) == (0.5, 0.6)
        envs.close()


def _short(name: str, command: tuple[float, float, float], candidates: tuple) -> ComparedCase:
    case = WalkCase(name, command, duration=4.0, transient=1.0, env_kwargs=NOMINAL,
                    targets=(Target("falls", "<=", 0),), reported=("speed",))
    return ComparedCase(case, candidates, "speed_error")


def test_the_controller_is_reported_at_its_best_command() -> None:
    """Every candidate is run and judged for the case's command; the best is the one with the
    smallest speed error among the most survivors, and its figures are that run's (checked
    against run_case of the same run on its own)."""
    cc = _short("fwd", (0.3, 0.0, 0.0), ((0.1, 0.0, 0.0), (0.45, 0.0, 0.0)))
    assert cc.candidates[0] == (0.3, 0.0, 0.0)
    (r,) = compare_all([cc], [1000], None, {}, nthread=1)
    assert r.policy is None and [c for c, _, _ in r.searched] == list(cc.candidates)
    ranked = sorted(r.searched, key=lambda e: (-e[1], e[2]))
    assert r.best_command == ranked[0][0]
    alone = run_case(WalkCase("x", r.best_command, duration=4.0, transient=1.0, env_kwargs=NOMINAL,
                              judged_against=(0.3, 0.0, 0.0)), [1000], nthread=1, env_id=ENV_ID,
                     base_kwargs={"residual": True})
    assert r.controller.figures["speed_error"] == pytest.approx(alone.figures["speed_error"])
    assert r.controller.figures["speed_error"] == pytest.approx(abs(alone.figures["speed"] - 0.3))
    # at 0.1 the controller walks far below 0.3: that setting is not the best
    assert r.best_command != (0.1, 0.0, 0.0)


def test_a_zero_residual_policy_is_the_controller() -> None:
    """A policy acting with a zero residual in TulipWalk-v1 gets the controller's figures at
    the case's command (the same env, seeds and steps)."""
    cc = _short("fwd", (0.2, 0.0, 0.0), ())
    zero = lambda obs: np.zeros((obs.shape[0], 12))  # noqa: E731
    (r,) = compare_all([cc], [1000, 1001], zero, {"residual": True}, nthread=1)
    assert r.policy is not None
    for fig in ("speed", "speed_error", "lateral_speed", "falls"):
        assert r.policy.figures[fig] == pytest.approx(r.controller.figures[fig])


@pytest.mark.slow
def test_cli_runs_a_case(tmp_path) -> None:
    cli = load_script("eval/walk_v1_targets.py")
    out = cli.main(["--cases", "yaw_+0.5", "--seeds", "1000", "--nthread", "1", "--json", str(tmp_path / "t.json")])
    assert "| yaw_+0.5 | yaw_rate_error |" in out["table"]
    data = json.loads((tmp_path / "t.json").read_text())
    (case,) = data["cases"]
    assert case["policy"] is None and len(case["searched"]) == 3
    assert case["controller"]["figures"]["yaw_rate"] > 0.3  # it turns (left) at its best setting


def test_policy_only_skips_the_controller() -> None:
    cc = _short("fwd", (0.2, 0.0, 0.0), ((0.3, 0.0, 0.0),))
    zero = lambda obs: np.zeros((obs.shape[0], 12))  # noqa: E731
    (r,) = compare_all([cc], [1000], zero, {"residual": True}, nthread=1, controller=False)
    assert r.controller is None and r.best_command is None and r.searched == []
    assert r.policy is not None and r.policy.figures["speed"] > 0.1
    assert "| fwd | falls | <= 0 |" in table([r])
    with pytest.raises(ValueError, match="nothing to run"):
        compare_all([cc], [1000], None, {}, controller=False)


def test_rank_error_counts_a_fall_as_no_tracking() -> None:
    """Two seeds at a 0.3 command judged for 0.3: one tracks within 0.01, one fell: (0.01 + 0.3) / 2."""
    from tulip_gym.audit import CaseResult
    from tulip_gym.joystick_audit import rank_error

    case = WalkCase("x", (0.35, 0.0, 0.0), judged_against=(0.3, 0.0, 0.0))
    per_seed = {"speed_error": np.array([0.01, np.nan]), "fell": np.array([0.0, 1.0]), "ended": np.zeros(2)}
    assert rank_error(CaseResult(case, (0, 1), per_seed, {}, 0.0), "speed_error") == pytest.approx(0.155)
    stand = WalkCase("y", (0.5, 0.0, 0.0), judged_against=(0.0, 0.0, 0.0))
    assert rank_error(CaseResult(stand, (0, 1), per_seed, {}, 0.0), "speed_error") == math.inf
    tracking = [c for c in ISSUE14_CASES if not c.survival_first]
    assert {c.case.name.split("_")[0] for c in tracking} == {"forward", "lateral", "yaw"}
    with pytest.raises(ValueError, match="tracking case"):
        ComparedCase(case, (), "survival", survival_first=False)


def test_phase_starts_spread_over_one_stride() -> None:
    """The starts begin at the case's, step by about stride / phases, lie on the control grid
    and stay within one stride; bad arguments are refused by name."""
    push = ScriptedPush((40.0, 0.0, 0.0), 5.0, 0.1)
    starts = phase_starts(push, 5, 0.02, 0.4624)
    assert starts[0] == 5.0 and len(set(starts)) == 5
    assert all(abs(t / 0.02 - round(t / 0.02)) < 1e-9 for t in starts)
    assert all(b - a == pytest.approx(0.4624 / 5, abs=0.0201) for a, b in zip(starts, starts[1:]))  # each within dt/2
    assert starts[-1] < 5.0 + 0.4624
    with pytest.raises(ValueError, match="phases"):
        phase_starts(push, 0, 0.02, 0.46)
    with pytest.raises(ValueError, match="closer than the control step"):
        phase_starts(push, 50, 0.02, 0.46)


def _push_case(force: float) -> ComparedCase:
    case = WalkCase(f"push_{force:g}", (0.3, 0.0, 0.0), duration=6.0, transient=1.0, env_kwargs=NOMINAL,
                    push=ScriptedPush((-force, 0.0, 0.0), 3.0, 0.1), targets=(Target("survival", ">=", 0.9),))
    return ComparedCase(case, (), "speed_error")


def test_push_phase_sweep_judges_each_start_from_the_simulation() -> None:
    """The controller alone at 0.3 m/s: a 40 N push from the front topples it at every start
    of the stride (it falls within half a second: docs/walk_v1.md), a 5 N one at none; a case
    without a push is skipped, and a policy is run at the case's own command."""
    plain = _short("fwd", (0.3, 0.0, 0.0), ())
    strong, weak = _push_case(40.0), _push_case(5.0)
    results = compare_all([plain, strong, weak], [1000], None, {}, nthread=1)
    out = push_phase_sweep(results, [1000], None, {}, phases=2, nthread=1)
    assert [s.case for s in out] == [strong.case.name, weak.case.name]
    assert out[0].policy is None and out[0].starts[0] == 3.0 and len(out[0].starts) == 2
    assert out[0].controller_command == (0.3, 0.0, 0.0)
    assert out[0].controller == (0.0, 0.0)
    assert out[1].controller == (1.0, 1.0)
    zero = lambda obs: np.zeros((obs.shape[0], 12))  # noqa: E731
    judged = compare_all([weak], [1000], zero, {"residual": True}, nthread=1, controller=False)
    (pol,) = push_phase_sweep(judged, [1000], zero, {"residual": True}, phases=2, nthread=1)
    assert pol.controller is None and pol.policy == (1.0, 1.0)
    assert "| push_5 (from 3 s) | policy | 1/1 | 1/1 |" in phase_table([pol], 1)
    assert phase_table([pol], 1) in phase_report([pol], 1) and phase_report([], 1) == ""
    with pytest.raises(ValueError, match="got none"):  # a policy's comparison swept without the policy
        push_phase_sweep(judged, [1000], None, {})


def test_push_force_sweep_scales_the_push_in_its_own_direction() -> None:
    """The controller alone at 0.3 m/s, a push from the front at 3 s: it survives the case's
    40 N scaled down to 5 N (as it survives a 5 N case of its own) and not 40 N, whose survival
    is the comparison's; the push's direction is kept (5 N from the front, not from behind, at
    the same start), a case without a push is skipped, bad forces are refused by name."""
    plain = _short("fwd", (0.3, 0.0, 0.0), ())
    strong, weak = _push_case(40.0), _push_case(5.0)
    results = compare_all([plain, strong, weak], [1000], None, {}, nthread=1)
    out = push_force_sweep(results[:2], [1000], None, {}, forces=(5.0, 40.0), nthread=1)
    assert [s.case for s in out] == [strong.case.name] and out[0].values == (5.0, 40.0)
    assert out[0].controller == (results[2].controller.figures["survival"], results[1].controller.figures["survival"])
    assert out[0].controller == (1.0, 0.0) and out[0].policy is None
    assert out[0].to_dict()["values"] == [5.0, 40.0] and out[0].to_dict()["varied"] == "push force"
    assert "| push_40 | controller (0.3, 0, 0) | 1/1 | 0/1 |" in sweep_table(out, 1)
    assert "| 5 N | 40 N |" in sweep_table(out, 1)
    assert sweep_table(out, 1) in sweep_report(out, 1) and sweep_report([], 1) == ""
    for bad in ((), (0.0,), (float("nan"),), (-5.0, 10.0)):
        with pytest.raises(ValueError, match="push forces"):
            push_force_sweep(results, [1000], None, {}, forces=bad)


def test_push_force_sweep_keeps_the_direction_start_and_duration(monkeypatch) -> None:
    """The 40 N front push scaled to 5 N is exactly the 5 N case's push (direction, start and
    duration kept): the sweep runs the case with that push."""
    import tulip_gym.joystick_audit as JA

    strong, weak = _push_case(40.0), _push_case(5.0)
    (cmp,) = compare_all([strong], [1000], None, {}, nthread=1)
    ran = []
    real = JA.record_case
    monkeypatch.setattr(JA, "record_case", lambda case, *a, **k: ran.append(case.push) or real(case, *a, **k))
    push_force_sweep([cmp], [1000], None, {}, forces=(5.0,), nthread=1)
    assert ran == [weak.case.push]


def test_rough_amplitude_sweep_scales_the_field_and_keeps_the_rest(monkeypatch) -> None:
    """The controller alone at 0.3 m/s on a rough field (5 cm cells): it falls at
    +-1.5 cm (the comparison's own survival) and walks on at +-1 mm of the same field; the
    variant keeps the field's cell, seed and starts; the flat case is skipped; an amplitude
    the terrain refuses (over 1.5 cm) is refused before anything runs."""
    import tulip_gym.joystick_audit as JA

    params = {"amplitude": 0.015, "cell": 0.05, "seed": 3, "start_spread": 1.0}
    rough = ComparedCase(WalkCase("rough", (0.3, 0.0, 0.0), duration=5.0, transient=1.0,
                                  env_kwargs={**NOMINAL, "terrain": "rough", "terrain_params": params}), (), "speed_error")
    plain = _short("fwd", (0.3, 0.0, 0.0), ())
    results = compare_all([plain, rough], [1000], None, {}, nthread=1)
    ran = []
    real = JA.record_case
    monkeypatch.setattr(JA, "record_case", lambda case, *a, **k: ran.append(case.env_kwargs) or real(case, *a, **k))
    (out,) = rough_amplitude_sweep(results, [1000], None, {}, amplitudes=(0.001, 0.015), nthread=1)
    assert out.case == "rough" and out.unit == "m" and out.controller == (1.0, 0.0)
    assert out.controller[1] == results[1].controller.figures["survival"]
    (kw,) = ran  # only the new amplitude ran; the judged one is the comparison's
    assert kw["terrain_params"] == {**params, "amplitude": 0.001} and kw["terrain"] == "rough"
    with pytest.raises(ValueError, match="amplitude"):
        rough_amplitude_sweep(results, [1000], None, {}, amplitudes=(0.02,))
    assert len(ran) == 1


def test_cli_refuses_bad_push_forces(capsys) -> None:
    cli = load_script("eval/walk_v1_targets.py")
    with pytest.raises(SystemExit):
        cli.main(["--cases", "push_front_40N", "--push-forces", "20", "-5"])
    assert "push forces" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["--cases", "rough_1.5cm", "--rough-amplitudes", "0.02"])
    assert "amplitude" in capsys.readouterr().err


def test_cli_refuses_negative_push_phases() -> None:
    cli = load_script("eval/walk_v1_targets.py")
    with pytest.raises(SystemExit):
        cli.main(["--cases", "push_front_40N", "--push-phases", "-1"])


def test_controller_lateral_is_what_the_gait_controller_got_sideways() -> None:
    """``controller_lateral``: the lateral command the gait controller was handed less the
    case's. A policy holding its lateral command entry at +1 (command_offset 0.06 m/s) without
    the path hold: 0.06 exactly; with the hold at 3 /s it differs (the hold's correction);
    TulipWalk-v0, which has no such info: NaN."""
    case = WalkCase("lat", (0.2, 0.05, 0.0), duration=4.0, env_kwargs=NOMINAL)
    kw = {"residual": True, "command_offset": (0.1, 0.06, 0.1)}

    def entry_vy(obs: np.ndarray) -> np.ndarray:
        a = np.zeros((obs.shape[0], 15))
        a[:, 13] = 1.0  # command_vy, after the 12 joints and command_vx
        return a

    plain = run_case(case, [1000], nthread=1, env_id=ENV_ID, policy=entry_vy, base_kwargs={**kw, "path_gain": 0.0})
    assert plain.figures["controller_lateral"] == pytest.approx(0.06, abs=1e-12)
    held = run_case(case, [1000], nthread=1, env_id=ENV_ID, policy=entry_vy, base_kwargs={**kw, "path_gain": 3.0})
    assert abs(held.figures["controller_lateral"] - 0.06) > 1e-3
    v0 = run_case(WalkCase("v0", (0.2, 0.0, 0.0), duration=3.5), [1000], nthread=1)
    assert math.isnan(v0.figures["controller_lateral"])


def test_every_case_runs_the_path_hold_for_a_policy_trained_without_it_at_times() -> None:
    """A policy trained with ``path_hold_dropout`` 1.0 (no episode with the hold) is judged
    with its hold in every episode: the case's env keeps the policy's gain (3 /s) in every
    row, and its trace equals that of the same policy trained without dropout."""
    from tulip_gym.audit import make_case_env

    base = {"residual": True, "path_gain": 3.0, "path_hold_dropout": 1.0}
    for c in ISSUE14_CASES:
        envs = make_case_env(c.case, 4, env_id=ENV_ID, base_kwargs=base, nthread=1)
        envs.reset(seed=1000)
        assert np.all(envs.template.task.path_gain == 3.0), c.case.name
        envs.close()
    case = WalkCase("fwd", (0.2, 0.0, 0.0), duration=4.0, transient=1.0, env_kwargs=NOMINAL)
    dropped = run_case(case, [1000], nthread=1, env_id=ENV_ID, base_kwargs=base)
    kept = run_case(case, [1000], nthread=1, env_id=ENV_ID, base_kwargs={**base, "path_hold_dropout": 0.0})
    assert dropped.figures["path_drift"] == kept.figures["path_drift"]
    assert dropped.figures["controller_lateral"] == kept.figures["controller_lateral"]


def test_every_case_runs_on_its_own_ground_for_a_policy_trained_on_rough_lanes() -> None:
    """A policy trained on rough lanes under a terrain curriculum: the flat-ground cases run on
    flat ground, the slopes and the rough case on theirs (the judged field: one lane, seed 0),
    none under the curriculum (the envs as MuJoCo built them: the floor's geom type)."""
    import mujoco

    from tulip_gym.audit import make_case_env

    base = {"residual": True, "terrain": "rough", "terrain_curriculum": True,
            "terrain_params": {"amplitude": 0.015, "lanes": 6, "seed": 1, "start_spread": 0.35}}
    kinds = {}
    for c in ISSUE14_CASES:
        envs = make_case_env(c.case, 2, env_id=ENV_ID, base_kwargs=base, nthread=1)
        t = envs.template
        hfield = t.model.geom("floor").type == mujoco.mjtGeom.mjGEOM_HFIELD
        kinds[c.case.name] = (t.terrain.kind, t.terrain.lanes, t.terrain.seed, bool(hfield), t.terrain_curriculum)
        envs.close()
    assert kinds["rough_1.5cm"] == ("rough", 1, 0, True, False)
    assert kinds["slope_+3"][:1] == ("slope",) and kinds["slope_-3"][:1] == ("slope",)
    others = {k: v for k, v in kinds.items() if not k.startswith(("rough", "slope"))}
    assert len(others) == len(ISSUE14_CASES) - 3
    assert set(others.values()) == {("flat", 1, 0, False, False)}, others
