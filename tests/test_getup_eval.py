"""eval/getup_baseline.py and eval/getup_figures.py run in-process and produce their outputs."""

import matplotlib.image as mpimg
import numpy as np
import pytest
from scripts import load_script

from tulip_gym.robot import params as P

pytestmark = pytest.mark.slow  # integration tier: tiny trainings, scripts, evaluations

getup_baseline = load_script("eval/getup_baseline.py")
getup_figures = load_script("eval/getup_figures.py")


def test_baseline_table(capsys):
    res = getup_baseline.main(["--episodes", "1", "--seed", "3"])
    out = capsys.readouterr().out
    assert "success rate | 100% (1/1)" in out
    assert "thesis table 3.1" in out
    assert all(name in out for name in P.DRIVEN_JOINTS)
    assert res["rows"][0]["success"] == 1.0
    assert np.all(res["peak"] <= res["limit"] + 1e-9)
    assert np.all(res["rms"] <= res["peak"])


def test_figures_written(tmp_path):
    paths = getup_figures.main(["--out", str(tmp_path), "--frames", "2", "--t-max", "2"])
    names = {p.name for p in paths}
    assert names == {"getup_joints.png", "getup_torques.png", "getup_power.png", "getup_strip.png"}
    for p in paths:  # each image shows something: ink over a good part of it
        img = mpimg.imread(p)[..., :3]
        assert np.any(img < 0.9, axis=2).mean() > 0.01, p.name
        assert img.std() > 0.05, p.name


def test_paced_routine_is_the_routine_on_a_faster_clock():
    import numpy as np

    evaluate, paced_routine = getup_baseline.evaluate, getup_baseline.paced_routine

    r = paced_routine(2.0)
    np.testing.assert_allclose(r.duration, np.asarray(P.GETUP_STATE_DURATION.value) / 2)
    assert r.first_duration == P.GETUP_FIRST_DURATION.value / 2
    assert r.impulse_duration == P.GETUP_IMPULSE_DURATION.value / 2
    plain, fast = (evaluate(1, 3, 0.01, pace)["rows"][0] for pace in (1.0, 1.4))
    assert plain["success"] == fast["success"] == 1.0
    assert fast["time_to_stand"] < 0.8 * plain["time_to_stand"]
    with pytest.raises(ValueError, match="pace"):
        paced_routine(0.0)
