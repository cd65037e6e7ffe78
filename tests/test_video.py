"""tulip_gym.viz.video: mp4 recording through run_episode's hook, animations, clear errors."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from tulip_gym.policy import run_episode
from tulip_gym.viz.video import (VideoRecorder, draw_label, fit_frame, record_video, side_by_side,
                                 write_animation)

W, H = 160, 120  # 120 is not a multiple of 16: the mp4 must keep the size anyway
STEPS = 10


@pytest.fixture()
def stand_env():
    env = gym.make("TulipStand-v0", render_mode="rgb_array", width=W, height=H)
    yield env
    env.close()


def _read_mp4(path) -> tuple[list[np.ndarray], dict]:
    import imageio.v2 as imageio

    reader = imageio.get_reader(str(path), format="FFMPEG")
    try:
        return [np.asarray(f) for f in reader], reader.get_meta_data()
    finally:
        reader.close()


def _diff_var(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.var(a.astype(float) - b.astype(float)))


def test_record_video_writes_every_frame_at_the_control_rate(stand_env, tmp_path):
    path = tmp_path / "stand.mp4"
    result = record_video(stand_env, None, path, seed=0, max_steps=STEPS)
    assert result.length == STEPS
    frames, meta = _read_mp4(path)
    assert len(frames) == STEPS + 1  # the reset state, then one frame per step
    assert frames[0].shape == (H, W, 3)
    assert meta["fps"] == pytest.approx(stand_env.metadata["render_fps"])
    assert meta["codec"] == "h264"


def test_recorded_frames_show_the_motion(stand_env, tmp_path):
    """The raw frames change over the episode (the robot settles from its noisy start) while
    two renders of one state are identical, so the check can fail; the mp4 decodes to them."""
    rec = VideoRecorder(stand_env)
    run_episode(rec.wrap(stand_env), None, seed=0, max_steps=STEPS, on_step=rec)
    assert rec.steps == list(range(STEPS + 1))
    first, last = rec.frames[0], rec.frames[-1]
    assert _diff_var(last, stand_env.render()) == 0.0  # same state, same image
    assert _diff_var(first, last) > 1.0

    path = tmp_path / "stand.mp4"
    record_video(stand_env, None, path, seed=0, max_steps=STEPS)
    decoded, _ = _read_mp4(path)
    errors = [np.abs(d.astype(float) - r.astype(float)).mean() for d, r in zip(decoded, rec.frames)]
    assert max(errors) < 4.0  # lossy, but the same pictures
    assert _diff_var(decoded[0], decoded[-1]) > 1.0


def test_every_and_size(stand_env):
    rec = VideoRecorder(stand_env, every=3, size=(80, 60), zoom=1.5)
    run_episode(rec.wrap(stand_env), None, seed=0, max_steps=STEPS, on_step=rec)
    assert rec.steps == [0, 3, 6, 9]
    assert all(f.shape == (60, 80, 3) for f in rec.frames)


@pytest.mark.parametrize("render_mode", [None, "depth_array"])
def test_needs_rgb_array(render_mode, tmp_path):
    env = gym.make("TulipStand-v0", render_mode=render_mode)
    try:
        with pytest.raises(ValueError, match="render_mode='rgb_array'"):
            record_video(env, None, tmp_path / "x.mp4", seed=0, max_steps=2)
        with pytest.raises(ValueError, match="render_mode='rgb_array'"):
            VideoRecorder(env)
    finally:
        env.close()
    assert not (tmp_path / "x.mp4").exists()


def _synthetic(n: int, w: int = 48, h: int = 32) -> list[np.ndarray]:
    """n frames that all differ (a bar moving right), so no writer can merge them."""
    frames = []
    for i in range(n):
        f = np.full((h, w, 3), 30, dtype=np.uint8)
        f[:, 2 * i : 2 * i + 4] = (250, 200, 40)
        frames.append(f)
    return frames


@pytest.mark.parametrize("suffix", [".webp", ".gif"])
def test_write_animation_frames_size_and_timing(suffix, tmp_path):
    from PIL import Image, ImageSequence

    path = tmp_path / f"anim{suffix}"
    n = write_animation(_synthetic(20), path, fps=25, every=2, size=(24, 16))
    assert n == 10
    with Image.open(path) as im:
        assert im.n_frames == 10
        assert im.size == (24, 16)
        assert im.info.get("loop") == 0
        durations = []
        for frame in ImageSequence.Iterator(im):
            frame.load()  # WebP fills info["duration"] on decoding
            durations.append(frame.info["duration"])
    assert sum(durations) == pytest.approx(10 * 40, abs=10)


def test_write_animation_refuses_other_formats(tmp_path):
    with pytest.raises(ValueError, match=".webp or .gif"):
        write_animation(_synthetic(2), tmp_path / "a.mp4", fps=10)
    with pytest.raises(ValueError, match="no frames"):
        write_animation([], tmp_path / "a.webp", fps=10)


def test_composition_helpers():
    a, b = _synthetic(3), _synthetic(5)
    out = side_by_side([a, b], gap=2)
    assert len(out) == 5 and out[0].shape == (32, 98, 3)
    assert np.array_equal(out[4][:, :48], a[-1])  # the shorter clip holds its last frame
    with pytest.raises(ValueError, match="same frame height"):
        side_by_side([a, _synthetic(1, h=20)])
    labelled = draw_label(a[0], ["baseline", "t = 0.0 s"])
    assert labelled.shape == a[0].shape and not np.array_equal(labelled, a[0])
    assert fit_frame(np.zeros((100, 200, 3), np.uint8), zoom=2.0).shape == (50, 100, 3)


@pytest.mark.slow
def test_evaluate_writes_one_video_per_episode_and_the_same_results(tmp_path):
    """``eval/evaluate.py --video DIR``: one mp4 per controller and episode, with a frame per
    step (plus the reset frame), and the metrics of a run without videos."""
    import csv

    from tulip_gym.rl.cli import eval_main

    common = ["--env", "TulipStand", "--episodes", "2", "--seed", "5", "--no-progress",
              "--env-kwargs", '{"episode_time": 0.2, "push_force": 30.0, "push_interval": [0.05, 0.1]}']
    assert eval_main(common + ["--out", str(tmp_path / "plain")]) == 0
    assert eval_main(common + ["--out", str(tmp_path / "video"), "--video", str(tmp_path / "mp4")]) == 0
    names = sorted(p.name for p in (tmp_path / "mp4").iterdir())
    assert names == ["baseline_seed5.mp4", "baseline_seed6.mp4"]
    frames, _ = _read_mp4(tmp_path / "mp4" / "baseline_seed5.mp4")
    assert len(frames) == 10 + 1  # 0.2 s at 50 Hz, and the frame after reset
    rows = [list(csv.DictReader((tmp_path / d / "episodes.csv").open())) for d in ("plain", "video")]
    assert rows[0] == rows[1]
    with pytest.raises(SystemExit):  # the videos are not replaced silently
        eval_main(common + ["--out", str(tmp_path / "again"), "--video", str(tmp_path / "mp4")])
