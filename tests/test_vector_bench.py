"""bench/vector_throughput.py runs end to end (tiny settings) and reports its ratios."""

from __future__ import annotations

import pytest

from scripts import load_script

vector_throughput = load_script("bench/vector_throughput.py")


def test_benchmark_prints_the_table_ratios_and_memory(capsys: pytest.CaptureFixture[str]) -> None:
    out = vector_throughput.main(["--env-steps", "40", "--sizes", "1", "4", "--threads", "1"])
    text = capsys.readouterr().out
    assert "vs the single env" in text and "vs raw Batch" in text and "resident memory" in text
    assert set(out["raw"]) == {(1, 1), (4, 1)} and all(v > 0 for v in out["vector"].values())
    assert out["vs_raw"] > 0 and out["rss_mib"]["with"] >= out["rss_mib"]["start"] > 0
