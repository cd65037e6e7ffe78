"""The gait controller alone walks (issue 4's bar) and the baseline script writes its outputs."""

from __future__ import annotations

from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest
from scripts import load_script

walk_baseline = load_script("eval/walk_baseline.py")


@pytest.mark.slow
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


@pytest.mark.slow
def test_baseline_plots(tmp_path: Path) -> None:
    """The three figures are written and show something: each image has ink in it (pixels
    that are not the white background) spread over more than a few rows and columns."""
    res = walk_baseline.main(["--episodes", "1", "--duration", "5", "--out", str(tmp_path)])
    for name in ("zmp.png", "footprints.png", "joints.png"):
        img = mpimg.imread(tmp_path / name)[..., :3]
        ink = np.any(img < 0.9, axis=2)
        assert ink.mean() > 0.01, name
        rows, cols = np.flatnonzero(ink.any(axis=1)), np.flatnonzero(ink.any(axis=0))
        assert np.ptp(rows) > img.shape[0] / 3 and np.ptp(cols) > img.shape[1] / 3, name
    assert res["rows"][0]["distance"] > 0.5
