"""Evaluation (eval/evaluate.py = tulip_gym.rl.cli.eval_main): baseline vs learned policies on the same seeds; table, CSV, plots."""

from __future__ import annotations

import csv

import gymnasium as gym
import matplotlib.image as mpimg
import numpy as np
import pytest
from ppo_helpers import trained_run

import tulip_gym
from tulip_gym.policy import run_episode
from tulip_gym.rl.cli import eval_main, export_main
from tulip_gym.rl.runs import load_run

pytestmark = pytest.mark.slow  # integration tier: tiny trainings, scripts, evaluations


def ppo_env_kwargs(run) -> dict:
    return {**load_run(run).env_kwargs, "residual": True}


def _read_csv(path):
    with path.open() as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize("env_id", tulip_gym.ENV_IDS)
def test_baseline_only_evaluation(env_id: str, tmp_path) -> None:
    out = tmp_path / "ev"
    assert eval_main(["--env", env_id.rsplit("-v", 1)[0], "--episodes", "2", "--out", str(out),
                      "--no-progress"]) == 0
    env = gym.make(env_id)
    env.reset(seed=0)
    metric_keys = list(env.unwrapped.episode_metrics())
    env.close()
    episodes = _read_csv(out / "episodes.csv")
    assert [r["controller"] for r in episodes] == ["baseline", "baseline"]
    assert [int(r["seed"]) for r in episodes] == [0, 1]
    assert set(metric_keys) <= set(episodes[0])  # every metric the env reports is tabulated
    summary = {(r["controller"], r["metric"]): r for r in _read_csv(out / "summary.csv")}
    for key in ["return", "length", *metric_keys]:
        values = [float(r[key]) for r in episodes]
        assert float(summary["baseline", key]["mean"]) == pytest.approx(np.mean(values))
        assert float(summary["baseline", key]["std"]) == pytest.approx(np.std(values))
    table = (out / "metrics.md").read_text()
    assert all(f"| {k} |" in table for k in metric_keys) and "baseline" in table
    for png in ("metrics_box.png", "metrics_bar.png"):  # a figure with something drawn in it
        img = mpimg.imread(out / png)[..., :3]
        assert np.any(img < 0.9, axis=2).mean() > 0.01 and img.std() > 0.05, png


def test_absolute_mode_baseline_action_holds_the_baseline() -> None:
    """From scratch (absolute setpoints), ``baseline_action()`` maps the baseline's setpoints
    back onto the joint ranges: run as the policy, it holds the stand as the residual env's
    zero action does, torso height and joint angles to 1e-6 over the whole episode (they
    differ only by the rounding of the range mapping)."""
    heights = {}
    for residual in (True, False):
        env = gym.make("TulipStand-v0", residual=residual)
        trace: list[np.ndarray] = []
        run_episode(env, None, seed=3, on_step=lambda e, a, r, i: trace.append(
            np.concatenate([[e.unwrapped.robot.torso_height(e.unwrapped.data)],
                            e.unwrapped.robot.qpos(e.unwrapped.data)])))
        env.close()
        heights[residual] = np.array(trace)
    assert heights[True].shape == heights[False].shape == (500, 15)
    np.testing.assert_allclose(heights[False], heights[True], atol=1e-6)


@pytest.mark.parametrize("env_id", tulip_gym.ENV_IDS)
def test_policy_and_scratch_evaluated_on_the_same_seeds(env_id: str, tmp_path_factory, tmp_path) -> None:
    run = trained_run(env_id, tmp_path_factory)
    onnx_dir = tmp_path / "export"
    export_main([str(run), "--out", str(onnx_dir)])
    out = tmp_path / "ev"
    assert eval_main(["--policy", str(run), "--scratch-policy", str(onnx_dir / "policy.onnx"),
                      "--episodes", "2", "--seed", "7", "--out", str(out), "--no-progress"]) == 0
    rows = _read_csv(out / "episodes.csv")
    by = {c: [r for r in rows if r["controller"] == c] for c in ("baseline", "policy", "scratch")}
    assert all([int(r["seed"]) for r in v] == [7, 8] for v in by.values())
    # the baseline rows are the baseline's episodes from those seeds (in the policy's env settings)
    env = gym.make(env_id, **ppo_env_kwargs(run))
    for row in by["baseline"]:
        direct = run_episode(env, None, seed=int(row["seed"]))
        assert float(row["return"]) == pytest.approx(direct.episode_return, rel=1e-12)
        assert int(row["length"]) == direct.length
    env.close()
    table = (out / "metrics.md").read_text()
    assert "| baseline | policy | scratch |" in table


def test_env_kwargs_reach_every_controller(tmp_path) -> None:
    if "TulipStand-v0" not in tulip_gym.ENV_IDS:
        pytest.skip("needs TulipStand-v0")
    out = tmp_path / "ev"
    eval_main(["--env", "TulipStand", "--episodes", "1", "--out", str(out), "--no-progress",
               "--env-kwargs", '{"push_force": 25, "push_interval": [0.2, 0.3]}'])
    (row,) = _read_csv(out / "episodes.csv")
    assert float(row["pushes"]) >= 1


@pytest.mark.parametrize("argv, culprit", [
    (["--env", "TulipNope"], "TulipNope"),
    (["--env", "TulipStand", "--env-kwargs", "[1, 2]"], "JSON object"),
    ([], "--env"),
])
def test_bad_arguments_fail_clearly(argv, culprit, tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        eval_main([*argv, "--out", str(tmp_path / "ev")])
    assert culprit in capsys.readouterr().err
    assert not (tmp_path / "ev").exists()
