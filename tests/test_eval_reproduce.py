"""eval/reproduce.py runs the shipped policy against its baseline (one short episode)."""

import csv

import pytest
from scripts import load_script

pytestmark = pytest.mark.slow  # integration tier: tiny trainings, scripts, evaluations

reproduce = load_script("eval/reproduce.py")


@pytest.mark.skipif(not (reproduce.POLICIES / "TulipWalk-v0").is_dir(), reason="no shipped walk policy")
def test_reproduce_one_table(tmp_path):
    assert reproduce.main(["--episodes", "1", "--only", "walk_0694", "--out", str(tmp_path)]) == 0
    rows = list(csv.DictReader((tmp_path / "walk_0694" / "episodes.csv").open()))
    by = {r["controller"]: r for r in rows}
    assert set(by) == {"baseline", "policy"}
    assert by["baseline"]["seed"] == by["policy"]["seed"] == str(reproduce.HELD_OUT_SEED)
    # the shipped policy walks farther than the controller it sits on at 0.694 m/s
    assert float(by["policy"]["distance"]) > float(by["baseline"]["distance"])


def test_missing_policy_is_named(tmp_path, monkeypatch):
    monkeypatch.setattr(reproduce, "POLICIES", tmp_path)
    with pytest.raises(SystemExit):
        reproduce.main(["--episodes", "1", "--only", "walk_0694"])


def test_reproduce_getup_table(tmp_path):
    assert reproduce.main(["--episodes", "1", "--only", "getup", "--out", str(tmp_path)]) == 0
    rows = list(csv.DictReader((tmp_path / "getup" / "episodes.csv").open()))
    by = {r["controller"]: r for r in rows}
    assert by["baseline"]["success"] == by["policy"]["success"] == "1.0"
    # the shipped policy (it also sets the routine's pace) stands up sooner than the routine
    assert float(by["policy"]["time_to_stand"]) < 0.85 * float(by["baseline"]["time_to_stand"])


@pytest.mark.skipif(not (reproduce.POLICIES / "TulipWalk-v1").is_dir(), reason="no shipped TulipWalk-v1 policy")
def test_reproduce_walk_v1_comparison(tmp_path):
    """Issue 14's comparison for one case: the shipped policy and the controller at its best
    command, judged from state, written as a table and JSON."""
    import json

    assert reproduce.main(["--episodes", "1", "--only", "walk_v1", "--cases", "forward_0.3", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "walk_v1" / "results.json").read_text())
    (case,) = data["cases"]
    assert data["seeds"] == [reproduce.HELD_OUT_SEED] and case["case"] == "forward_0.3"
    assert case["controller_command"] in [c["command"] for c in case["searched"]]
    assert case["policy"]["figures"]["falls"] == 0 and case["policy"]["figures"]["speed"] > 0.15
    assert "| forward_0.3 | speed_error |" in (tmp_path / "walk_v1" / "table.md").read_text()
    assert data["push_phase_sweep"] == []  # no push case selected: no sweep


@pytest.mark.slow
@pytest.mark.skipif(not (reproduce.POLICIES / "TulipWalk-v1").is_dir(), reason="no shipped TulipWalk-v1 policy")
def test_reproduce_walk_v1_sweeps_the_push_phase(tmp_path):
    """A push case is also run with the push started at PUSH_PHASES points over one stride; its
    first start is the judged one, so its survival there is the case's own."""
    import json

    assert reproduce.main(["--episodes", "1", "--only", "walk_v1", "--cases", "push_right_40N",
                           "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "walk_v1" / "results.json").read_text())
    (case,), (sweep,) = data["cases"], data["push_phase_sweep"]
    assert sweep["case"] == "push_right_40N" and len(sweep["starts"]) == reproduce.PUSH_PHASES
    assert sweep["starts"][0] == 5.0 and sweep["starts"] == sorted(sweep["starts"])
    assert sweep["policy"][0] == case["policy"]["figures"]["survival"]
    assert sweep["controller"][0] == case["controller"]["figures"]["survival"]
    assert sweep["controller_command"] == case["controller_command"]
    assert "| push_right_40N (from 5 s) | policy |" in (tmp_path / "walk_v1" / "table.md").read_text()


def test_unknown_comparison_case_is_named(capsys):
    with pytest.raises(SystemExit):
        reproduce.main(["--only", "walk_v1", "--cases", "forward_9"])
    assert "forward_9" in capsys.readouterr().err


@pytest.mark.skipif(not (reproduce.POLICIES / "TulipGetUp-v1").is_dir(), reason="no shipped TulipGetUp-v1 policy")
def test_reproduce_getup_v1_comparison(tmp_path):
    """Issue 15's comparison from one start: the shipped policy, the routine at its own pace
    and at its best constant pace, every case, written as a table and JSON."""
    import json

    assert reproduce.main(["--episodes", "1", "--only", "getup_v1", "--starts", "prone", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "getup_v1" / "results.json").read_text())
    assert data["seeds"] == [reproduce.HELD_OUT_SEED]
    rows = {r["case"]: r for r in data["rows"]}
    assert set(rows) == set(reproduce.GETUP_CASES) and {r["start"] for r in data["rows"]} == {"prone"}
    assert rows["randomized"]["best"] is not None and rows["nominal"]["best"] is None  # the pace grid's case
    assert rows["nominal"]["policy"]["success"] == rows["nominal"]["routine"]["success"] == 1
    assert "| prone | randomized |" in (tmp_path / "getup_v1" / "table.md").read_text()


def test_a_selection_for_a_table_not_run_is_refused(capsys):
    """--starts picks getup_v1's rows and --cases walk_v1's: without that table they would do nothing."""
    with pytest.raises(SystemExit):
        reproduce.main(["--only", "walk_v1", "--starts", "prone"])
    assert "--starts" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        reproduce.main(["--only", "getup_v1", "--cases", "forward_0.3"])
    assert "--cases" in capsys.readouterr().err
