"""Evaluation (eval/evaluate.py = tulip_gym.rl.cli.eval_main) refuses env kwargs that contradict
a policy (issue 10, point 10) and never replaces earlier results silently (point 12)."""

from __future__ import annotations

import gymnasium as gym
import pytest
from ppo_helpers import trained_run
from scripts import load_script

from tulip_gym.policy import OnnxPolicy, PolicyMismatchError, check_interface, env_interface
from tulip_gym.rl import evaluation
from tulip_gym.rl.cli import eval_main, export_main

pytestmark = pytest.mark.slow  # integration tier: tiny trainings, scripts, evaluations

reproduce = load_script("eval/reproduce.py")
SHIPPED = reproduce.POLICIES


@pytest.fixture(scope="module")
def stand_policies(tmp_path_factory):
    """(run folder, its ONNX export) of the tiny TulipStand run."""
    run = trained_run("TulipStand-v0", tmp_path_factory)
    out = tmp_path_factory.mktemp("stand_export")
    assert export_main([str(run), "--out", str(out)]) == 0
    return run, out


def _err(capsys, argv) -> str:
    with pytest.raises(SystemExit) as exc:
        eval_main(argv)
    assert exc.value.code == 2
    return capsys.readouterr().err


# ------------------------------------------------------------------ 10: contradicting env kwargs
@pytest.mark.parametrize("kwargs, key", [
    ('{"residual": false}', "residual"),
    ('{"action_scale": 0.5}', "action_scale"),
    ('{"control_dt": 0.04}', "control_rate_hz"),
])
@pytest.mark.parametrize("form", ["sb3", "onnx"])
def test_contradicting_env_kwargs_are_refused(stand_policies, form, kwargs, key, tmp_path, capsys) -> None:
    run, onnx = stand_policies
    source = run if form == "sb3" else onnx / "policy.onnx"
    err = _err(capsys, ["--policy", str(source), "--env-kwargs", kwargs, "--episodes", "1", "--no-progress",
                        "--out", str(tmp_path / "ev")])
    assert f"{key}: trained with" in err and "the env contradicts policy" in err
    assert not (tmp_path / "ev").exists()


def test_physics_kwargs_may_differ(stand_policies, tmp_path) -> None:
    run, onnx = stand_policies
    assert eval_main(["--policy", str(run), "--scratch-policy", str(onnx), "--episodes", "1",
                      "--no-progress", "--env-kwargs", '{"push_force": 25, "residual": true}',
                      "--out", str(tmp_path / "ev")]) == 0


def test_shipped_walk_policy_refuses_absolute_mode(tmp_path, capsys) -> None:
    """The issue's command: a residual policy in absolute mode (SB3 with --trust, and ONNX)."""
    for source, extra in ((SHIPPED / "TulipWalk-v0" / "sb3", ["--trust"]), (SHIPPED / "TulipWalk-v0", [])):
        err = _err(capsys, ["--policy", str(source), "--env-kwargs", '{"residual": false}', *extra,
                            "--out", str(tmp_path / "ev")])
        assert "residual: trained with True, the env has False" in err
    assert not (tmp_path / "ev").exists()


def test_getup_pace_range_is_part_of_the_policy() -> None:
    policy = OnnxPolicy.load(SHIPPED / "TulipGetUp-v0")
    kwargs = dict(policy.spec.env_kwargs)
    policy.check_env(gym.make("TulipGetUp-v0", **kwargs))
    with pytest.raises(PolicyMismatchError, match=r"tempo_range: trained with \[0.7, 1.4\], the env has \[0.5, 2.0\]"):
        policy.check_env(gym.make("TulipGetUp-v0", **{**kwargs, "tempo_range": [0.5, 2.0]}))
    with pytest.raises(PolicyMismatchError, match="action_names") as exc:
        policy.check_env(gym.make("TulipGetUp-v0", action_scale=0.1))  # no pace entry
    assert "tempo_range: trained with [0.7, 1.4], the env has None" in str(exc.value)


def test_absolute_policies_ignore_the_action_scale() -> None:
    scratch = env_interface(gym.make("TulipStand-v0", residual=False))
    check_interface(scratch, gym.make("TulipStand-v0", residual=False, action_scale=0.9), "p")
    with pytest.raises(PolicyMismatchError, match="action_scale"):
        check_interface(env_interface(gym.make("TulipStand-v0")), gym.make("TulipStand-v0", action_scale=0.9), "p")


def test_env_kwargs_the_env_rejects_are_a_clear_error(stand_policies, tmp_path, capsys) -> None:
    run, _ = stand_policies
    err = _err(capsys, ["--policy", str(run), "--env-kwargs", '{"push_force": -5}', "--out", str(tmp_path / "e")])
    assert "push_force" in err and "rejected by TulipStand-v0" in err


# ------------------------------------------------------------------ 12: output folders
def test_default_output_is_per_env_and_policy_and_never_replaced(stand_policies, tmp_path, monkeypatch,
                                                                 capsys) -> None:
    _, onnx = stand_policies
    monkeypatch.setattr(evaluation, "DEFAULT_OUT_ROOT", tmp_path / "out" / "eval")
    base = ["--episodes", "1", "--no-progress"]
    assert eval_main(["--policy", str(onnx / "policy.onnx"), *base]) == 0
    assert eval_main(["--env", "TulipStand", *base]) == 0
    folders = sorted(p.name for p in (tmp_path / "out" / "eval").iterdir())
    assert folders == ["TulipStand-v0__baseline", f"TulipStand-v0__{onnx.name}"]
    table = tmp_path / "out" / "eval" / "TulipStand-v0__baseline" / "metrics.md"
    before = table.stat().st_mtime_ns
    capsys.readouterr()
    err = _err(capsys, ["--env", "TulipStand", *base])
    assert "TulipStand-v0__baseline already holds results" in err and "--force" in err
    assert table.stat().st_mtime_ns == before
    assert eval_main(["--env", "TulipStand", *base, "--force"]) == 0
    assert table.stat().st_mtime_ns > before


def test_policy_names_for_output_folders(tmp_path) -> None:
    shipped = evaluation.default_out("TulipWalk-v0", SHIPPED / "TulipWalk-v0" / "sb3")
    assert shipped.name == "TulipWalk-v0__TulipWalk-v0_sb3"
    assert evaluation.default_out("E-v0", "runs/r1/best/best_model.zip").name == "E-v0__best_best_model"
    assert evaluation.default_out("E-v0", "out/exp/policy.onnx", "out/scr").name == "E-v0__exp__scr"
    assert evaluation.default_out("E-v0").name == "E-v0__baseline"


def test_reproduce_refuses_to_replace_a_table(tmp_path, capsys) -> None:
    (tmp_path / "walk_0694").mkdir()
    (tmp_path / "walk_0694" / "metrics.md").write_text("earlier")
    with pytest.raises(SystemExit):
        reproduce.main(["--episodes", "1", "--only", "walk_0694", "--out", str(tmp_path)])
    assert "--force" in capsys.readouterr().err
    assert (tmp_path / "walk_0694" / "metrics.md").read_text() == "earlier"
