"""The gait controller alone walks (issue 4's bar) and the baseline script writes its outputs."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from eval import walk_baseline  # noqa: E402


def test_controller_walks_ten_seeds(tmp_path: Path) -> None:
    """20 s from standing, reset noise on, flat ground: >= 0.25 m/s and no fall, 10 of 10."""
    res = walk_baseline.main(["--episodes", "10", "--seed", "0", "--out", str(tmp_path),
                              "--no-plots"])
    rows = res["rows"]
    assert len(rows) == 10
    assert all(r["fall"] == 0.0 for r in rows)
    assert all(abs(r["duration"] - 20.0) < 1e-6 for r in rows)
    assert min(r["mean_speed"] for r in rows) >= 0.25
    assert all(np.isfinite(r["cost_of_transport"]) and r["cost_of_transport"] > 0 for r in rows)
    assert (tmp_path / "metrics.md").read_text().count("mean_speed") == 1


def test_baseline_plots(tmp_path: Path) -> None:
    res = walk_baseline.main(["--episodes", "1", "--duration", "5", "--out", str(tmp_path)])
    for name in ("zmp.png", "footprints.png", "joints.png"):
        f = tmp_path / name
        assert f.is_file() and f.stat().st_size > 10_000
    assert res["rows"][0]["distance"] > 0.5
