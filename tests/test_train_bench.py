"""bench/ppo_throughput.py (PPO steps/s on a Tulip env and on Humanoid-v5 with the same
settings): tiny trainings that check the printed tables and the saved numbers."""

from __future__ import annotations

import json
import statistics
from pathlib import Path

import pytest
from scripts import load_script

import tulip_gym
from tulip_gym.envs import VECTOR_ENV_IDS

ppo_throughput = load_script("bench/ppo_throughput.py")

#: a tiny PPO: a rollout of 16 x 2 = 32 steps (the config's n_envs is 2), 2 epochs of one minibatch
TINY = ["--rollouts", "2", "--humanoid-vec", "dummy", "-p", "n_steps=16", "-p", "batch_size=32",
        "-p", "n_epochs=2"]


@pytest.mark.slow
def test_benchmark_keeps_the_rollout_and_reports_consistent_ratios(capsys: pytest.CaptureFixture[str],
                                                                    tmp_path: Path) -> None:
    env_id = VECTOR_ENV_IDS[0]
    path = tmp_path / "out.json"
    out = ppo_throughput.main(["--env", env_id, "--runs", "2", "--n-envs", "2", "4", "--vec-env", "dummy", "batch",
                               *TINY, "--json", str(path)])
    text = capsys.readouterr().out
    assert json.loads(path.read_text()) == out
    res = out["results"]
    tulip = {f"{env_id} {v} N={n}" for v in ("dummy", "batch") for n in (2, 4)}
    refs = {"Humanoid-v5 dummy N=2", "Humanoid-v5 dummy N=4"}
    assert set(res) == tulip | refs and out["rollout"] == 32
    for label, r in res.items():
        # every configuration trains the same 2 updates of 32 steps: n_steps = 32 / N
        wall = [c + t for c, t in zip(r["collect_s"], r["train_s"])]
        assert [s * w for s, w in zip(r["steps_per_s"], wall)] == pytest.approx([64, 64])
        assert all(c > 0 and t > 0 for c, t in zip(r["collect_s"], r["train_s"]))
        assert r["epochs"] == [2.0, 2.0]  # n_epochs=2, no target_kl for Stand
        assert all(m > 0 for m in r["peak_rss_mib"])
    best = max(refs, key=lambda k: statistics.fmean(res[k]["steps_per_s"]))
    assert out["humanoid_best"] == best
    assert set(out["ratios"]) == tulip
    for label in tulip:  # run i's Tulip rate over run i's Humanoid-v5 best
        expected = [a / b for a, b in zip(res[label]["steps_per_s"], res[best]["steps_per_s"])]
        assert out["ratios"][label]["vs_humanoid"] == pytest.approx(expected)
    assert out["tulip_best"] == max(tulip, key=lambda k: statistics.fmean(res[k]["steps_per_s"]))
    for label in res:  # both tables (mean +- sd, per run) have every configuration
        assert text.count(f"| {label} | ") == 2
    assert f"fastest for {env_id}: {out['tulip_best']}" in text and "target >= 3,800" in text


@pytest.mark.slow
def test_batch_is_skipped_with_a_note_for_an_id_without_vector_env(capsys: pytest.CaptureFixture[str]) -> None:
    missing = [i for i in tulip_gym.ENV_IDS if i not in VECTOR_ENV_IDS]
    if not missing:
        pytest.skip("every Tulip env has a vector env")
    out = ppo_throughput.main(["--env", missing[0], "--runs", "1", "--n-envs", "2", "--vec-env", "batch", "dummy",
                               *TINY])
    assert f"note: {missing[0]} has no vector env yet" in capsys.readouterr().out
    assert set(out["results"]) == {f"{missing[0]} dummy N=2", "Humanoid-v5 dummy N=2"}


def test_subproc_is_skipped_above_its_cap_and_said() -> None:
    configs, notes = ppo_throughput.configurations("TulipStand-v0", ["dummy", "subproc"], ["subproc"], [2, 64],
                                                   cores=2)
    labels = {c.label for c in configs}
    cap = ppo_throughput.SUBPROC_ENVS_PER_CORE * 2
    assert labels == {"TulipStand-v0 dummy N=2", "TulipStand-v0 dummy N=64", "TulipStand-v0 subproc N=2",
                      "Humanoid-v5 subproc N=2"}
    assert notes == [f"subproc skipped at N > {cap} ({ppo_throughput.SUBPROC_ENVS_PER_CORE} envs per core x 2 cores)"]


@pytest.mark.parametrize("argv, message", [
    (["--env", "NoSuchEnv"], "unknown environment"),
    (["--env", "TulipStand", "--n-envs", "2048"], "fewer than 2 steps per env"),
    (["--env", "TulipStand", "--runs", "0"], "--runs must be >= 1"),
])
def test_bad_arguments_stop_with_the_reason(argv: list[str], message: str,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        ppo_throughput.main(argv)
    assert exc.value.code == 2 and message in capsys.readouterr().err
