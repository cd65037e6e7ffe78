"""``tulip_gym.fall_draws`` and ``eval/randomized_falls.py``: each seed's randomization draws
beside its fall (MuJoCo state), summaries and bins, refusals by name."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tulip_gym.fall_draws import FallsAndDraws, binned, draw_summary, falls_by_draw
from tulip_gym.joystick_audit import ENV_ID, select
from tulip_gym.rl.evaluation import policy_or_config

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "ppo.yaml"


def test_a_torso_com_two_cm_back_fells_the_controller_and_half_a_cm_forward_does_not() -> None:
    """The gait controller alone at 0.3 m/s under configs/ppo.yaml's noise and latency, no
    pushes, only the torso COM offset drawn: 2 cm back, both seeds fall; 0.5 cm forward,
    neither; the draws reported are the ones asked for."""
    _, kwargs = policy_or_config(ENV_ID, None, CONFIG)
    case = select(["randomized_0.3"])[0].case
    back = falls_by_draw(case, [3000, 3001], None, kwargs, ranges={"torso_com_x": (-0.021, -0.019)}, only=True,
                         push_force=0.0)
    ahead = falls_by_draw(case, [3000, 3001], None, kwargs, ranges={"torso_com_x": (0.004, 0.006)}, only=True,
                          push_force=0.0)
    assert back.fell.all() and np.all(back.end_time < 5.0), back.end_time
    assert not ahead.fell.any() and np.isnan(ahead.end_time).all()
    assert np.all((-0.021 <= back.draws["torso_com_x"]) & (back.draws["torso_com_x"] <= -0.019))
    assert np.all((0.004 <= ahead.draws["torso_com_x"]) & (ahead.draws["torso_com_x"] <= 0.006))
    assert np.all(back.draws["floor_friction"] == 1.0)  # only: the others stay nominal


def test_summary_and_bins_on_known_draws() -> None:
    fd = FallsAndDraws((1, 2, 3, 4), {"a": np.array([0.0, 1.0, 2.0, 3.0]), "flat": np.ones(4)},
                       np.array([False, False, True, True]), np.array([np.nan, np.nan, 3.0, 4.0]))
    (name, fallen, stood, r), = draw_summary(fd)  # "flat" does not vary: left out
    assert (name, fallen, stood) == ("a", 2.5, 0.5)
    assert r == pytest.approx(2 / np.sqrt(5))  # cov 0.5 / (sqrt(1.25) * 0.5)
    assert binned(fd, "a", [0.0, 2.0, 3.0]) == [(0.0, 2.0, 2, 0), (2.0, 3.0, 2, 2)]  # the last bin closed
    with pytest.raises(ValueError, match="no draw 'b'"):
        binned(fd, "b", [0, 1])
    with pytest.raises(ValueError, match="increasing"):
        binned(fd, "a", [1.0, 0.0])


def test_bad_ranges_and_arguments_are_refused_by_name() -> None:
    _, kwargs = policy_or_config(ENV_ID, None, CONFIG)
    case = select(["randomized_0.3"])[0].case
    with pytest.raises(ValueError, match=r"unknown DomainRandomization fields \['torso_mass'\]"):
        falls_by_draw(case, [0], None, kwargs, ranges={"torso_mass": (1.0, 1.2)})
    with pytest.raises(ValueError, match="floor_friction"):
        falls_by_draw(case, [0], None, kwargs, ranges={"floor_friction": (1.2, 1.1)})
    with pytest.raises(ValueError, match="'forward_0.3' sets its own randomization"):
        falls_by_draw(select(["forward_0.3"])[0].case, [0], None, kwargs)
    with pytest.raises(ValueError, match="push_force"):
        falls_by_draw(case, [0], None, kwargs, push_force=-1.0)
    from tests.scripts import load_script
    cli = load_script("eval/randomized_falls.py")
    for argv in (["--only"], ["--set", "floor_friction=1.1"], ["--bins", "torso_com_x=a,b"], ["--case", "nope"]):
        with pytest.raises(SystemExit):
            cli.main(argv)
