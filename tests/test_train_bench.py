"""bench/ppo_throughput.py (PPO steps/s on a Tulip env and on Humanoid-v5 with the same
settings): tiny trainings that check the printed tables and the saved numbers."""

from __future__ import annotations

import json
import statistics
from pathlib import Path

import pytest
from scripts import load_script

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
        assert all(m > 0 and m >= g for m, g in zip(r["rss_mib"], r["rss_growth_mib"]))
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
def test_batch_is_skipped_with_a_note_for_an_id_without_vector_env(capsys: pytest.CaptureFixture[str],
                                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    # every Tulip task has a vector env today; a task added without one (the id taken out here)
    missing = ["TulipStand-v0"]
    monkeypatch.setattr(ppo_throughput, "VECTOR_ENV_IDS", [i for i in VECTOR_ENV_IDS if i not in missing])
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


def test_round_warms_up_each_configuration_then_takes_updates_round_robin(monkeypatch: pytest.MonkeyPatch) -> None:
    log: list[tuple[str, int, bool]] = []
    closed: list[int] = []

    class FakeModel:  # what run_round uses of SB3's PPO
        def __init__(self, settings: dict) -> None:
            self.settings, self.num_timesteps, self._n_updates = settings, 0, 0

        def learn(self, total: int, callback=None, reset_num_timesteps: bool = True, progress_bar: bool = False):
            log.append((self.settings["tag"], self.settings["n_steps"], reset_num_timesteps))
            self.num_timesteps += total
            self._n_updates += 3

    class FakeVenv:
        def close(self) -> None:
            closed.append(1)

    monkeypatch.setattr(ppo_throughput, "training_env", lambda env_id, settings, seed, vec: FakeVenv())
    monkeypatch.setattr(ppo_throughput, "new_model", lambda settings, venv, seed: FakeModel(settings))
    configs = [ppo_throughput.Config("A-v0", "dummy", 2), ppo_throughput.Config("B-v0", "dummy", 8)]
    out = ppo_throughput.run_round(configs, {"A-v0": {"tag": "A"}, "B-v0": {"tag": "B"}}, rollout=64, rollouts=3,
                                   seed=0)
    # warm-up (a fresh learn) of each in order, then 3 continued updates, A B A B A B; n_steps = 64 / N
    assert log == [("A", 32, True), ("B", 8, True)] + [("A", 32, False), ("B", 8, False)] * 3
    assert len(closed) == 2
    for r in out.values():
        assert r["epochs"] == 3  # counted over the timed updates only
        assert r["steps_per_s"] * (r["collect_s"] + r["train_s"]) == pytest.approx(3 * 64)
