"""eval/walk_figures.py and tulip_gym.viz.walk_plots: touchdowns, support, ZMP RMS, the trace's
physics-rate torques, the command schedule, and the script's files."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import gymnasium as gym
import matplotlib.image as mpimg
import numpy as np
import pytest
from scripts import load_script

from tulip_gym.policy import run_episode
from tulip_gym.robot import params as P
from tulip_gym.viz.walk_plots import (SUPPORT_DOUBLE, SUPPORT_LEFT, SUPPORT_NONE, SUPPORT_RIGHT, GaitTrace, runs,
                                      single_support, support_phases, touchdowns, zmp_rms)

walk_figures = load_script("eval/walk_figures.py")

THRESHOLD = 5.0


def _force(pattern: str, on: float = 60.0) -> np.ndarray:
    """A touch sensor signal from a string: '#' loaded (``on`` N), '=' exactly at the
    threshold, '.' in the air (1 N: below it)."""
    return np.array([{"#": on, "=": THRESHOLD, ".": 1.0}[c] for c in pattern])


def test_touchdowns_on_a_synthetic_force_signal() -> None:
    #          standing  step 1     bounce  step 2   at threshold
    pattern = "#####" + "...." + "####.###" + "...." + "###" + "..." + "=##"
    force = _force(pattern)
    # by hand: the start, after each run of '.', the bounce ('.' once) only when 1 sample counts
    starts = [i for i, c in enumerate(pattern) if c != "." and (i == 0 or pattern[i - 1] == ".")]
    bounce = pattern.index("####.###") + 5
    assert bounce in starts
    np.testing.assert_array_equal(touchdowns(force, THRESHOLD, min_air=1), starts)
    np.testing.assert_array_equal(touchdowns(force, THRESHOLD, min_air=2), [s for s in starts if s != bounce])
    assert len(touchdowns(force, THRESHOLD, min_air=2)) == 4  # the start and three steps
    # a foot in the air at the start has its first touchdown when it lands
    np.testing.assert_array_equal(touchdowns(_force("..##..#"), THRESHOLD), [2, 6])
    with pytest.raises(ValueError, match="min_air"):
        touchdowns(force, THRESHOLD, min_air=0)
    with pytest.raises(ValueError, match="1-D"):
        touchdowns(force.reshape(-1, 1), THRESHOLD)


def test_support_phases_and_single_support() -> None:
    loaded = np.array([[1, 1], [1, 0], [0, 1], [0, 0], [1, 0], [0, 1]], dtype=bool)  # (left, right)
    assert P.SIDES == ("left", "right")
    np.testing.assert_array_equal(support_phases(loaded), [SUPPORT_DOUBLE, SUPPORT_LEFT, SUPPORT_RIGHT,
                                                           SUPPORT_NONE, SUPPORT_LEFT, SUPPORT_RIGHT])
    stance = ["double", "left", "right", "left", "right", None]
    # single support counts only on the controller's stance foot (its zmp_meas is that foot's)
    np.testing.assert_array_equal(single_support(loaded, stance), [False, True, True, False, False, False])
    assert runs(np.array([0, 1, 1, 0, 1], dtype=bool)) == [(1, 3), (4, 5)]
    with pytest.raises(ValueError, match="samples"):
        single_support(loaded, stance[:-1])


def test_zmp_rms_by_hand() -> None:
    meas = np.array([0.01, np.nan, 0.03, 0.02, 0.05])
    ref = np.array([0.00, 0.00, 0.01, 0.00, 0.00])
    mask = np.array([True, True, True, False, True])
    # counted: samples 0, 2, 4 (1 is unloaded, 3 outside the mask): errors 1, 2, 5 cm
    expected = math.sqrt((0.01 ** 2 + 0.02 ** 2 + 0.05 ** 2) / 3)
    assert zmp_rms(meas, ref, mask) == pytest.approx(expected, rel=1e-12)
    assert math.isnan(zmp_rms(meas, ref, np.zeros(5, dtype=bool)))
    with pytest.raises(ValueError, match="one shape"):
        zmp_rms(meas, ref[:-1], mask)


def test_trace_records_physics_rate_torques_and_limits() -> None:
    """The trace's last torque sample of a step is MuJoCo's actuator force after that step;
    the thermal model starts cold, so its servos run under the peak limit."""
    env = gym.make("TulipWalk-v0", episode_time=0.2, motor_model="thermal")
    trace = GaitTrace()

    def check(env, action, reward, info) -> None:
        trace(env, action, reward, info)
        base = env.unwrapped
        np.testing.assert_array_equal(trace.tau[-1][-1], base.robot.actuator_torque(base.data))

    result = run_episode(env, None, seed=0, on_step=check)
    base = env.unwrapped
    assert len(trace.tau) == result.length
    assert trace.tau[0].shape == (base.frame_skip, len(P.DRIVEN_JOINTS))
    peak = np.array([P.PEAK_TORQUE_LIMIT.value[j] for j in P.DRIVEN_JOINTS])
    np.testing.assert_allclose(trace.tau_limit[0], peak)
    assert np.all(np.abs(np.concatenate(trace.tau)) <= peak + 1e-9)
    t_phys = trace.physics_time(base.dt)
    assert t_phys.shape == (result.length * base.frame_skip,)
    assert t_phys[base.frame_skip - 1] == pytest.approx(trace.t[0])
    assert np.all(np.diff(t_phys) == pytest.approx(base.dt / base.frame_skip))
    assert trace.sole_xy[0].shape == (2, 4, 2)
    env.close()


def test_command_schedule_sets_each_command_once_at_its_start() -> None:
    calls = []
    base = SimpleNamespace(time=0.0, set_command=lambda *c: calls.append((base.time, c)))
    env = SimpleNamespace(unwrapped=base)
    hook = walk_figures.CommandSchedule([(0.0, (0.3, 0.0, 0.0)), (0.1, (0.3, 0.0, 0.4)), (0.2, (0.0, 0.0, 0.0))])
    for k in range(1, 16):  # after each 20 ms step
        base.time = k * 0.02
        hook(env)
    assert calls == [(pytest.approx(0.1), (0.3, 0.0, 0.4)), (pytest.approx(0.2), (0.0, 0.0, 0.0))]
    with pytest.raises(ValueError, match="start at 0"):
        walk_figures.CommandSchedule([(1.0, (0.3, 0.0, 0.0))])


def test_walk_params_overrides() -> None:
    assert walk_figures._walk_params([]) is None
    assert walk_figures._walk_params(["step_time=0.4"]).step_time == 0.4
    with pytest.raises(ValueError, match="WalkParams field"):
        walk_figures._walk_params(["no_such=1"])
    with pytest.raises(ValueError, match="not a number"):
        walk_figures._walk_params(["step_time=fast"])
    with pytest.raises(SystemExit):
        walk_figures.main(["-p", "no_such=1", "--no-animation"])


def _has_ink(path: Path) -> bool:
    img = mpimg.imread(path)[..., :3]
    ink = np.any(img < 0.9, axis=2)
    rows, cols = np.flatnonzero(ink.any(axis=1)), np.flatnonzero(ink.any(axis=0))
    return ink.mean() > 0.01 and np.ptp(rows) > img.shape[0] / 3 and np.ptp(cols) > img.shape[1] / 3


def test_script_writes_the_figures(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    res = walk_figures.main(["--duration", "1.5", "--out", str(tmp_path), "--no-animation"])
    names = {"walk_zmp.png", "walk_footprints.png", "walk_torques.png"}
    assert {p.name for p in res["files"]} == names
    for name in names:
        assert _has_ink(tmp_path / name), name
    assert 0 < res["zmp_rms"] < 0.2
    assert res["touchdowns"]["left"] >= 1 and res["touchdowns"]["right"] >= 1
    for case in ("continuous", "thermal"):
        numbers = res["torques"][case]
        assert 0 < numbers["peak_over_servo_limit"] <= 1 + 1e-9  # the servos clip at their limit
        assert numbers["winding_temp_max"] >= P.AMBIENT_TEMP.value
    out = capsys.readouterr().out
    assert out.count("wrote ") == 3 and "RMS" in out


@pytest.fixture()
def gl_backend() -> None:
    """Skip unless offscreen rendering works here (MUJOCO_GL=egl or osmesa)."""
    env = gym.make("TulipStand-v0", render_mode="rgb_array", width=32, height=24)
    try:
        env.reset(seed=0)
        env.render()
    except RuntimeError as exc:
        pytest.skip(f"no OpenGL backend for offscreen rendering: {exc}")
    finally:
        env.close()


def test_script_writes_the_animation(tmp_path: Path, gl_backend: None) -> None:
    from PIL import Image

    walk_figures.main(["--duration", "1.0", "--out", str(tmp_path)])
    path = tmp_path / "walk_gait.gif"
    assert 0 < path.stat().st_size < 3e6
    with Image.open(path) as gif:
        assert gif.size == walk_figures.ANIMATION_SIZE
        assert gif.n_frames > 5
        first = np.asarray(gif.convert("RGB"), dtype=float)
        gif.seek(gif.n_frames - 1)
        last = np.asarray(gif.convert("RGB"), dtype=float)
    assert np.var(first - last) > 1.0  # the robot moves
