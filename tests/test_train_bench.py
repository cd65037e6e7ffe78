"""bench/ppo_throughput.py runs end to end (tiny settings) and reports the ratio."""

from __future__ import annotations

import re

import pytest
from scripts import load_script

pytestmark = pytest.mark.slow  # integration tier: tiny trainings, scripts, evaluations

ppo_throughput = load_script("bench/ppo_throughput.py")


def test_benchmark_prints_both_envs_and_ratio(capsys: pytest.CaptureFixture[str]) -> None:
    assert ppo_throughput.main(["--rollouts", "1", "--repeats", "1", "--vec-envs", "dummy",
                                "-p", "n_steps=32", "-p", "batch_size=32", "-p", "n_epochs=1"]) == 0
    out = capsys.readouterr().out
    row = re.search(r"\| dummy \| (\d+) \| (\d+) \| ([0-9.]+)", out)
    assert row, out
    tulip, humanoid, ratio = float(row[1]), float(row[2]), float(row[3])
    assert tulip > 0 and humanoid > 0
    assert ratio == pytest.approx(tulip / humanoid, abs=0.01)
