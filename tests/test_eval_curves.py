"""eval/learning_curves.py on real (tiny) run folders."""

import matplotlib.colors as mcolors
import matplotlib.image as mpimg
import numpy as np
import pytest
from ppo_helpers import trained_run
from scripts import load_script

pytestmark = pytest.mark.slow  # integration tier: tiny trainings, scripts, evaluations

learning_curves = load_script("eval/learning_curves.py")


def test_curves_from_run_folders(tmp_path_factory, tmp_path, capsys):
    res = trained_run("TulipStand-v0", tmp_path_factory)
    scr = trained_run("TulipStand-v0", tmp_path_factory, from_scratch=True)
    steps, returns = learning_curves.load_curve(res)
    data = np.load(res / "eval" / "evaluations.npz")
    np.testing.assert_array_equal(steps, data["timesteps"])
    np.testing.assert_allclose(returns, data["results"].mean(axis=1))
    out = tmp_path / "curves.png"
    assert learning_curves.main(["--residual", str(res), "--scratch", str(scr), "--out", str(out),
                                 "--title", "TulipStand-v0"]) == 0
    img = mpimg.imread(out)[..., :3]
    for color in ("#1f77b4", "#ff7f0e"):  # matplotlib's C0 and C1: both groups' curves are drawn
        rgb = np.array(mcolors.to_rgb(color))
        assert (np.abs(img - rgb).max(axis=2) < 0.05).sum() > 50, color
    assert "from scratch" in capsys.readouterr().out


def test_missing_evaluations_are_named(tmp_path):
    with pytest.raises(SystemExit):
        learning_curves.main(["--residual", str(tmp_path / "nope")])


def test_budget_crops_both_groups_and_names_short_runs(tmp_path_factory, tmp_path, capsys):
    res = trained_run("TulipStand-v0", tmp_path_factory)
    scr = trained_run("TulipStand-v0", tmp_path_factory, from_scratch=True)
    out = tmp_path / "curves.png"
    assert learning_curves.main(["--residual", str(res), "--scratch", str(scr), "--budget", "128",
                                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert printed.count("steps 128..128") == 2  # both groups end at the budget
    with pytest.raises(SystemExit):
        learning_curves.main(["--residual", str(res), "--budget", "1e9", "--out", str(out)])
    assert "stop before the budget" in capsys.readouterr().err


def test_wall_time_axis_groups_and_target(tmp_path_factory, tmp_path, capsys):
    """Runs record the wall time of every evaluation (increasing, one per evaluation); curves
    against it, a labelled group and the first time a target return is reached."""
    res = trained_run("TulipStand-v0", tmp_path_factory)
    data = np.load(res / "eval" / "evaluations.npz")
    wall = data["walltime"]
    assert wall.shape == data["timesteps"].shape and np.all(np.diff(wall) > 0) and wall[0] > 0
    _, returns = learning_curves.load_curve(res, "walltime")
    target = float(returns.max())
    out = tmp_path / "wall.png"
    assert learning_curves.main(["--group", "tiny", str(res), "--x", "walltime", "--target", str(target),
                                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    reach = wall[np.flatnonzero(returns >= target)[0]]
    assert "tiny: walltime" in printed and f"reaches {target:g} at {reach:.0f} s" in printed
    assert learning_curves.main(["--group", "tiny", str(res), "--target", str(target + 1e6),
                                 "--out", str(out)]) == 0
    assert "does not reach" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        learning_curves.main(["--group", "lonely", "--out", str(out)])
    assert "needs a label and at least one run folder" in capsys.readouterr().err
