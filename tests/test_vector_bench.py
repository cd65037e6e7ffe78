"""bench/env_throughput.py (single env, vector env, raw Batch physics, Humanoid-v5 in one run):
tiny runs that check the printed tables and the saved numbers against each other."""

from __future__ import annotations

import json
import statistics
from pathlib import Path

import gymnasium as gym
import pytest
from scripts import load_script

import tulip_gym
from tulip_gym.envs import VECTOR_ENV_IDS

env_throughput = load_script("bench/env_throughput.py")

TINY = ["--runs", "2", "--steps", "8", "--humanoid-sizes", "2", "--humanoid-vec", "dummy"]


def table_rows(text: str, caption: str) -> dict[str, list[str]]:
    """The rows (label -> cells) of the printed markdown table whose title line contains ``caption``."""
    block = text.split(caption, 1)[1].split("\n\n", 2)[1]
    rows = [line.strip("|").split(" | ") for line in block.splitlines()[2:]]
    return {cells[0].strip(): [c.strip() for c in cells[1:]] for cells in rows}


def number(cell: str) -> float:
    return float(cell.replace(",", ""))


@pytest.mark.slow
def test_vector_env_run_prints_and_saves_consistent_figures(capsys: pytest.CaptureFixture[str],
                                                            tmp_path: Path) -> None:
    env_id = VECTOR_ENV_IDS[0]
    path = tmp_path / "out.json"
    out = env_throughput.main(["--env", env_id, "--sizes", "1", "4", "--threads", "1", "2", *TINY,
                               "--json", str(path)])
    text = capsys.readouterr().out
    assert json.loads(path.read_text()) == out  # the file holds exactly what main returned
    res, rel = out["results"], out["ratios"]
    expected = {"single random", "single zero", "Humanoid-v5 single", "Humanoid-v5 dummy N=2"}
    expected |= {f"raw N={n} T={t}" for n in (1, 4) for t in (1, 2)}
    expected |= {f"vector N={n} T={t} {a}" for n in (1, 4) for t in (1, 2) for a in ("random", "zero")}
    assert set(res) == expected == set(out["configs"])
    # the peer is the Humanoid-v5 configuration with the highest mean rate
    refs = [k for k in res if k.startswith("Humanoid-v5")]
    best = max(refs, key=lambda k: statistics.fmean(res[k]["steps_per_s"]))
    assert out["humanoid_best"] == best
    tulip_dt = gym.make(env_id).unwrapped.dt
    for label, r in res.items():
        assert len(r["steps_per_s"]) == 2 and all(v > 0 for v in r["steps_per_s"])
        dt = 0.015 if label.startswith("Humanoid-v5") else tulip_dt  # Humanoid-v5: 5 x 3 ms
        assert r["sim_per_wall"] == pytest.approx([v * dt for v in r["steps_per_s"]])
        assert all(m > 0 and m >= g for m, g in zip(r["rss_mib"], r["rss_growth_mib"]))
    for label, r in rel.items():  # ratios are within a run: run i's values over run i's
        rate = res[label]["steps_per_s"]
        assert r["vs_humanoid"] == pytest.approx([a / b for a, b in zip(rate, res[best]["steps_per_s"])])
        if label.startswith("vector"):
            # the share of its time in its own physics.step(): a fraction, per run
            assert all(0 < x < 1 for x in res[label]["vs_own_physics"])
            _, n, t, actions = label.split()
            assert r["vs_single"] == pytest.approx([a / b for a, b in zip(rate, res[f"single {actions}"]["steps_per_s"])])
            assert r["vs_raw"] == pytest.approx([a / b for a, b in zip(rate, res[f"raw {n} {t}"]["steps_per_s"])])
        elif label.startswith("single"):  # the single env over one simulation's physics
            assert r["vs_raw"] == pytest.approx([a / b for a, b in zip(rate, res["raw N=1 T=1"]["steps_per_s"])])
    assert set(rel) == expected - set(refs)
    # the printed tables: mean +- sd over the runs, then the per-run values, of the same numbers
    mean_rows, run_rows = table_rows(text, "(mean +- sd over runs)"), table_rows(text, "(per run)")
    assert set(mean_rows) == set(run_rows) == expected
    label = "vector N=4 T=2 random"
    rate = res[label]["steps_per_s"]
    assert [number(x) for x in run_rows[label][0].split(" / ")] == pytest.approx(rate, abs=0.5)
    mean, sd = (number(x) for x in mean_rows[label][0].split(" +- "))
    assert mean == pytest.approx(statistics.fmean(rate), abs=0.5)
    assert sd == pytest.approx(statistics.stdev(rate), abs=0.5)
    assert number(mean_rows[label][2].split(" +- ")[0]) == pytest.approx(statistics.fmean(rel[label]["vs_single"]),
                                                                         abs=0.005)
    # the targets are stated for the largest N and threads measured when N=64, T=2 is not
    assert out["targets"]["config"] == [4, 2]
    assert out["targets"]["random"]["vs_raw"] == rel[label]["vs_raw"]
    assert "vector N=4 T=2 random / single random:" in text and "target >= 4x" in text
    largest = [res[f"vector N=4 T={t} {a}"] for t in (1, 2) for a in ("random", "zero")]
    assert out["targets"]["rss_mib_at_largest"] == max(max(r["rss_mib"]) for r in largest)
    assert out["targets"]["rss_growth_mib_at_largest"] == max(max(r["rss_growth_mib"]) for r in largest)


def test_an_id_without_vector_env_is_said_and_the_rest_measured(capsys: pytest.CaptureFixture[str],
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    # every Tulip task has a vector env today; a task added without one (the id taken out here)
    missing = [tulip_gym.ENV_IDS[-1]]
    monkeypatch.setattr(env_throughput, "VECTOR_ENV_IDS", [i for i in VECTOR_ENV_IDS if i not in missing])
    # repeated values name one configuration each
    out = env_throughput.main(["--env", missing[0], "--sizes", "2", "2", "--threads", "1", "1", "--actions", "random",
                               "random", "--runs", "1", "--steps", "8", "--humanoid-sizes", "2", "2",
                               "--humanoid-vec", "dummy"])
    text = capsys.readouterr().out
    assert f"note: {missing[0]} has no vector env yet" in text
    assert out["vector_env"] is False
    assert set(out["results"]) == {"single random", "raw N=2 T=1", "Humanoid-v5 single", "Humanoid-v5 dummy N=2"}
    assert all(len(r["steps_per_s"]) == 1 for r in out["results"].values())
    assert set(out["ratios"]) == {"single random", "raw N=2 T=1"}
    assert set(out["ratios"]["raw N=2 T=1"]) == {"vs_humanoid"}


@pytest.mark.parametrize("argv, message", [
    (["--env", "Humanoid-v5"], "is not a Tulip env id"),
    (["--sizes", "0"], "--sizes must be >= 1"),
    (["--runs", "0"], "--runs must be >= 1"),
])
def test_bad_arguments_stop_with_the_reason(argv: list[str], message: str,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        env_throughput.main(argv)
    assert exc.value.code == 2 and message in capsys.readouterr().err


def test_round_lists_every_configuration_once() -> None:
    configs = env_throughput.configurations("TulipStand-v0", [1, 8], [1, 2], ["random"], [2, 8],
                                            ["dummy", "subproc"], vector=True)
    labels = [c.label for c in configs]
    assert len(labels) == len(set(labels)) == 1 + 4 * 2 + 1 + 4
    assert "vector N=8 T=2 random" in labels and "Humanoid-v5 subproc N=8" in labels
    without = env_throughput.configurations("TulipWalk-v0", [1], [1], ["random"], [2], ["dummy"], vector=False)
    assert not any(c.kind == "vector" for c in without)


def test_round_times_every_configuration_in_slices_taken_round_robin(monkeypatch: pytest.MonkeyPatch) -> None:
    calls_log: list[tuple[str, int]] = []
    closed: list[str] = []

    class FakeEnv:  # a configuration's env as run_round uses it: dt, close
        def __init__(self, label: str) -> None:
            self.label, self.unwrapped = label, self
            self.dt = 0.5

        def close(self) -> None:
            closed.append(self.label)

    def build(cfg, calls: int, seed: int):
        return FakeEnv(cfg.label), lambda i: calls_log.append((cfg.label, i))

    monkeypatch.setattr(env_throughput, "_build", build)
    configs = [env_throughput.Config("single", "TulipStand-v0", actions=a) for a in ("random", "zero")]
    steps = 50 * env_throughput.SLICES
    out = env_throughput.run_round(configs, steps, seed=0)
    warm = env_throughput.WARMUP_CALLS
    labels = [c.label for c in configs]
    assert calls_log[:2 * warm] == [(lb, i) for lb in labels for i in range(warm)]  # built and warmed up in order
    timed = calls_log[2 * warm:]
    for lb in labels:  # every timed call once, in order
        assert [i for x, i in timed if x == lb] == list(range(warm, warm + steps))
    switches = sum(a[0] != b[0] for a, b in zip(timed, timed[1:]))
    assert switches == 2 * env_throughput.SLICES - 1  # A B A B ...: one switch between consecutive slices
    assert closed == labels
    for lb in labels:
        assert out[lb]["sim_per_wall"] == pytest.approx(out[lb]["steps_per_s"] * 0.5)


def test_physics_clock_counts_the_time_inside_physics_step() -> None:
    import time

    class Slow:
        def step(self, late=None):  # BatchPhysics.step's signature
            time.sleep(0.01)
            return "result" if late is None else late

    physics = Slow()
    clock = env_throughput.PhysicsClock(physics)
    start = time.perf_counter()
    assert [physics.step() for _ in range(3)] == ["result"] * 3  # the step itself is unchanged
    assert physics.step("late") == "late"  # and its argument passed on
    total = time.perf_counter() - start
    assert 0.03 <= clock.seconds <= total
