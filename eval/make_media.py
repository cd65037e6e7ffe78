"""The README's animations: baseline | shipped policy, side by side, for the get-up and the walk.

    python eval/make_media.py --out docs/img

writes (offscreen rendering; ``MUJOCO_GL`` defaults to ``egl`` here):

* ``getup.webp``: TulipGetUp-v0, seed 1000: the scripted get-up routine (ch. 3) beside the
  shipped residual policy (``policies/TulipGetUp-v0``), every ``--getup-every``-th control step
  shown at ``--fps``, i.e. sped up (the label says how much), until both have stood 2 s;
* ``walk.webp``: TulipWalk-v0 at the thesis' 0.694 m/s command without pushes, seed 1000: the
  ZMP gait controller (ch. 4; it falls after ~1.3 s and its panel holds the fall) beside the
  shipped residual policy (``policies/TulipWalk-v0``), the first ``--walk-seconds`` in real time.

Both controllers of a task run in the same env (the policy's env kwargs, the baseline with the
zero residual), rendered by the ``track`` camera (it follows the robot's COM) at 640x480,
cropped to the central 1/``--zoom`` and shrunk to ``--panel`` pixels; each panel is labelled
with the controller and the simulated time, and with the outcome once its episode has ended.
``--format gif`` writes GIFs instead (about 3x larger). The README keeps all files under 2 MB.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
from pathlib import Path
from typing import Any

__all__ = ["main", "Clip", "render_clip"]

ROOT = Path(__file__).resolve().parents[1]
RENDER_SIZE = (640, 480)  # rendered, then cropped by --zoom and shrunk to --panel


@dataclasses.dataclass
class Clip:
    """One controller's episode as frames, with the control step of each frame."""

    name: str
    frames: list[Any]
    steps: list[int]
    dt: float
    outcome: str  # e.g. "fell at 1.26 s", shown once the episode has ended
    ended: bool  # the episode ended (terminated) within the recorded steps


def render_clip(env: Any, policy: Any, name: str, seed: int, every: int, size: tuple[int, int],
                zoom: float, max_steps: int | None = None) -> Clip:
    """Run one episode (``policy=None``: the baseline) and keep every ``every``-th frame."""
    from tulip_gym.policy import run_episode
    from tulip_gym.viz.video import VideoRecorder

    rec = VideoRecorder(env, every=every, size=size, zoom=zoom)
    result = run_episode(rec.wrap(env), policy, seed, max_steps=max_steps, on_step=rec)
    if rec.steps[-1] != result.length:  # the last step (the end state) is always shown
        rec.capture()
        rec.steps[-1] = result.length
    t_end = result.length * rec.dt
    m = result.metrics
    if m.get("fall", 0.0) > 0:
        outcome = f"fell at {t_end:.2f} s"
    elif m.get("success", 0.0) > 0:
        outcome = f"stood up at {m.get('time_to_stand', t_end):.1f} s"
    elif result.terminated:
        outcome = f"ended at {t_end:.2f} s"
    else:
        outcome = f"{m['distance']:.1f} m in {t_end:.0f} s" if "distance" in m else ""
    return Clip(name, rec.frames, rec.steps, rec.dt, outcome, result.terminated)


def _labelled(clip: Clip, note: str) -> list[Any]:
    """The clip's frames with its name, the simulated time and (at the end) the outcome."""
    from tulip_gym.viz.video import draw_label

    out = []
    for i, (frame, step) in enumerate(zip(clip.frames, clip.steps)):
        lines = [clip.name, f"t = {step * clip.dt:4.1f} s"]
        if i == len(clip.frames) - 1 and clip.outcome:
            lines.append(clip.outcome)
        frame = draw_label(frame, lines, font_size=13)
        if note:
            frame = draw_label(frame, [note], font_size=11, corner="bottom-right")
        out.append(frame)
    return out


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="eval/make_media.py", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "img", help="output folder")
    p.add_argument("--policies", type=Path, default=ROOT / "policies",
                   help="folder with TulipGetUp-v0/ and TulipWalk-v0/ (policy.onnx + policy.json)")
    p.add_argument("--seed", type=int, default=1000)
    p.add_argument("--format", choices=["webp", "gif"], default="webp")
    p.add_argument("--panel", type=int, nargs=2, default=(320, 240), metavar=("W", "H"),
                   help="size of each panel [px]")
    p.add_argument("--zoom", type=float, default=1.6, help="crop the camera image by this factor")
    p.add_argument("--fps", type=float, default=25.0, help="frames per second of the animations")
    p.add_argument("--getup-every", type=int, default=6,
                   help="get-up: keep every n-th control step (50 Hz): n * fps / 50 x speed")
    p.add_argument("--walk-every", type=int, default=2,
                   help="walk: keep every n-th control step (2 at 25 fps = real time)")
    p.add_argument("--walk-seconds", type=float, default=5.0, help="walk: simulated seconds shown")
    p.add_argument("--walk-speed", type=float, default=0.694, help="walk: command speed [m/s]")
    p.add_argument("--quality", type=int, default=50, help="WebP quality (0-100)")
    return p


def _speed_note(every: int, fps: float, dt: float) -> str:
    speed = every * fps * dt
    return "real time" if abs(speed - 1.0) < 1e-6 else f"{speed:g}x speed"


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo creates a GL context

    import gymnasium as gym

    import tulip_gym  # noqa: F401  (registers the environments)
    from tulip_gym.policy import OnnxPolicy
    from tulip_gym.viz.video import side_by_side, write_animation

    panel = tuple(args.panel)
    render = {"render_mode": "rgb_array", "width": RENDER_SIZE[0], "height": RENDER_SIZE[1],
              "camera_name": "track"}
    tasks = [
        ("getup", "TulipGetUp-v0", {}, args.getup_every, None, "scripted routine"),
        ("walk", "TulipWalk-v0", {"command": (args.walk_speed, 0.0, 0.0), "push_force": 0.0},
         args.walk_every, args.walk_seconds, "gait controller"),
    ]
    written = []
    for stem, env_id, overrides, every, seconds, baseline_name in tasks:
        policy = OnnxPolicy.load(args.policies / env_id)
        if policy.spec.env_id != env_id:
            raise SystemExit(f"{args.policies / env_id} holds a policy for {policy.spec.env_id}")
        kwargs = {**policy.spec.env_kwargs, **overrides}
        clips = []
        for name, ctrl in ((baseline_name, None), ("residual policy", policy)):
            env = policy.make_env(**render, **overrides) if ctrl is not None else gym.make(
                env_id, **kwargs, **render)
            max_steps = None if seconds is None else int(round(seconds / env.unwrapped.dt))
            clips.append(render_clip(env, ctrl, name, args.seed, every, panel, args.zoom, max_steps))
            env.close()
        note = _speed_note(every, args.fps, clips[0].dt)
        if stem == "walk":
            note = f"{args.walk_speed:g} m/s command, {note}"
        frames = side_by_side([_labelled(c, note) for c in clips])
        path = args.out / f"{stem}.{args.format}"
        n = write_animation(frames, path, fps=args.fps, quality=args.quality, hold_last_s=1.5)
        written.append(path)
        outcomes = "; ".join(f"{c.name}: {c.outcome or 'ran to the end'}" for c in clips)
        print(f"{path}: {n} frames, {n / args.fps:.1f} s, {path.stat().st_size / 1e3:.0f} kB ({outcomes})")
    total = sum(p.stat().st_size for p in written)
    print(f"total {total / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
