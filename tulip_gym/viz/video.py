"""Videos and animations of Tulip episodes, rendered offscreen (``MUJOCO_GL=egl``).

    env = gym.make("TulipWalk-v0", render_mode="rgb_array")
    result = record_video(env, policy, "out/walk_seed0.mp4", seed=0)   # policy=None: baseline

* :class:`VideoRecorder` collects ``env.render()`` frames as the ``on_step`` hook of
  :func:`tulip_gym.policy.run_episode` (every ``every``-th step), plus the first frame after
  each reset when the env is wrapped with :meth:`VideoRecorder.wrap`; frames are kept in
  ``frames`` or handed to a ``sink`` (an mp4 writer), so a long episode needs no memory;
* :func:`record_video` runs one episode and writes an H.264 mp4 (``imageio`` with the
  ``imageio-ffmpeg`` binary), played at the control rate, i.e. in real time;
* :func:`write_animation` writes animated WebP or GIF (Pillow) for READMEs, with frame
  subsampling and resizing; :func:`side_by_side` and :func:`draw_label` compose labelled
  panels (``eval/make_media.py`` makes the README's animations with them).

Frames are ``(height, width, 3)`` uint8 RGB arrays, as MuJoCo's renderer returns them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from tulip_gym.policy import EpisodeResult, Policy, run_episode

__all__ = ["VideoRecorder", "record_video", "write_mp4", "write_animation", "fit_frame",
           "side_by_side", "draw_label", "check_rgb_env"]

Frame = np.ndarray
#: Receives each captured frame (e.g. an open mp4 writer's ``append_data``).
FrameSink = Callable[[Frame], None]


def check_rgb_env(env: Any) -> None:
    """Raise ValueError unless ``env`` renders RGB arrays (``render_mode="rgb_array"``).

    Recording calls ``env.render()`` and needs an image back; an env made without a render
    mode returns None, and ``"human"`` opens a window instead.
    """
    mode = getattr(env, "render_mode", None)
    if mode != "rgb_array":
        spec = getattr(env, "spec", None)
        env_id = spec.id if spec is not None else type(env.unwrapped).__name__
        raise ValueError(
            f"recording needs an env with render_mode='rgb_array', this one has {mode!r}: make it "
            f"with gym.make({env_id!r}, render_mode='rgb_array') (or policy.make_env("
            f"render_mode='rgb_array')), and MUJOCO_GL=egl on a machine without a display"
        )


def fit_frame(frame: Frame, size: tuple[int, int] | None = None, zoom: float = 1.0) -> Frame:
    """Crop the central ``1/zoom`` of ``frame`` and resize it to ``size = (width, height)``.

    ``zoom > 1`` frames the robot tighter than the camera does (the ``track`` camera keeps the
    COM near the image centre); rendering large and shrinking gives smoother edges than
    rendering small. ``size=None`` keeps the cropped size.
    """
    if zoom < 1.0:
        raise ValueError(f"zoom must be >= 1 (a crop), got {zoom}")
    img = np.asarray(frame)
    if zoom > 1.0:
        h, w = img.shape[:2]
        ch, cw = max(1, round(h / zoom)), max(1, round(w / zoom))
        top, left = (h - ch) // 2, (w - cw) // 2
        img = img[top : top + ch, left : left + cw]
    if size is not None and (img.shape[1], img.shape[0]) != tuple(size):
        from PIL import Image

        img = np.asarray(Image.fromarray(img).resize(tuple(size), Image.Resampling.LANCZOS))
    return np.ascontiguousarray(img)


class VideoRecorder:
    """Collects rendered frames of an episode; use it as ``run_episode``'s ``on_step`` hook.

    ``every=k`` keeps every k-th step's frame (counted from the last reset); ``size`` and
    ``zoom`` are applied to each frame as it is captured (see :func:`fit_frame`). Without a
    ``sink`` frames accumulate in ``frames`` (with ``steps``, the control step of each frame:
    0 is the state after reset); with one they are handed over and not kept.

    ``run_episode`` resets the env itself and calls the hook only after steps, so the frame
    after reset needs the env wrapped::

        rec = VideoRecorder(env, every=2)
        run_episode(rec.wrap(env), policy, seed=0, on_step=rec)
    """

    def __init__(self, env: Any, every: int = 1, size: tuple[int, int] | None = None,
                 zoom: float = 1.0, sink: FrameSink | None = None) -> None:
        check_rgb_env(env)
        if int(every) != every or every < 1:
            raise ValueError(f"every must be a positive integer, got {every}")
        self.env = env
        self.every = int(every)
        self.size = size
        self.zoom = float(zoom)
        self.sink = sink
        self.frames: list[Frame] = []
        self.steps: list[int] = []
        self._step = 0

    @property
    def dt(self) -> float:
        """Control period of the env [s]: frame ``i`` shows time ``steps[i] * dt``."""
        return float(self.env.unwrapped.dt)

    def capture(self) -> None:
        """Render the env now and keep (or hand over) the frame."""
        frame = self.env.render()
        if frame is None:  # render_mode was changed under us
            check_rgb_env(self.env)
            raise RuntimeError("env.render() returned None")
        frame = fit_frame(frame, self.size, self.zoom)
        if self.sink is not None:
            self.sink(frame)
        else:
            self.frames.append(frame)
        self.steps.append(self._step)

    def on_reset(self) -> None:
        """Start counting steps anew and capture the frame of the reset state."""
        self._step = 0
        self.capture()

    def __call__(self, env: Any, action: np.ndarray, reward: float, info: dict[str, Any]) -> None:
        """The ``on_step`` hook: capture every ``every``-th step's frame."""
        self._step += 1
        if self._step % self.every == 0:
            self.capture()

    def wrap(self, env: Any) -> gym.Env:
        """``env`` with a reset that also calls :meth:`on_reset` (pass it to ``run_episode``)."""
        return _CaptureReset(env, self)


class _CaptureReset(gym.Wrapper):
    """Calls ``recorder.on_reset()`` after every reset; everything else passes through."""

    def __init__(self, env: Any, recorder: VideoRecorder) -> None:
        super().__init__(env)
        self._recorder = recorder

    def reset(self, **kwargs: Any):
        out = self.env.reset(**kwargs)
        self._recorder.on_reset()
        return out


def _ffmpeg_writer(path: Path, fps: float):
    """An imageio writer for H.264 mp4 (yuv420p, plays in browsers and common players)."""
    try:
        import imageio_ffmpeg  # noqa: F401  (the ffmpeg binary imageio's FFMPEG plugin uses)
    except ImportError as exc:
        raise RuntimeError("writing mp4 needs the ffmpeg binary of imageio-ffmpeg: "
                           "pip install imageio-ffmpeg") from exc
    import imageio.v2 as imageio

    path.parent.mkdir(parents=True, exist_ok=True)
    # yuv420p needs even sizes: macro_block_size=2 pads odd ones (16 would rescale 120 px)
    return imageio.get_writer(str(path), format="FFMPEG", mode="I", fps=float(fps), codec="libx264",
                              pixelformat="yuv420p", macro_block_size=2, ffmpeg_log_level="error")


def write_mp4(frames: Sequence[Frame], path: str | Path, fps: float) -> Path:
    """Write ``frames`` as an H.264 mp4 at ``fps`` frames per second; returns the path."""
    if not len(frames):
        raise ValueError("no frames to write")
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    path = Path(path)
    writer = _ffmpeg_writer(path, fps)
    try:
        for frame in frames:
            writer.append_data(np.asarray(frame))
    finally:
        writer.close()
    return path


def record_video(env: Any, policy: Policy | None, path: str | Path, seed: int,
                 max_steps: int | None = None, fps: float | None = None, every: int = 1,
                 size: tuple[int, int] | None = None) -> EpisodeResult:
    """Run one episode (``run_episode(env, policy, seed, max_steps)``; ``policy=None`` is the
    baseline) and write it to ``path`` as an H.264 mp4: the frame after reset, then every
    ``every``-th step's frame.

    ``fps`` defaults to the env's control rate over ``every`` (``env.metadata["render_fps"]``
    is the control rate), so the video plays in real time. Frames go straight to the encoder:
    memory does not grow with the episode. ``env`` must have ``render_mode="rgb_array"``; the
    frame size is the env's ``width`` x ``height`` unless ``size`` is given.
    """
    check_rgb_env(env)
    if fps is None:
        fps = float(env.metadata["render_fps"]) / every
    path = Path(path)
    if path.suffix.lower() != ".mp4":
        raise ValueError(f"record_video writes mp4 files, got {path}")
    writer = _ffmpeg_writer(path, fps)
    try:
        rec = VideoRecorder(env, every=every, size=size, sink=lambda f: writer.append_data(f))
        result = run_episode(rec.wrap(env), policy, seed, max_steps=max_steps, on_step=rec)
    finally:
        writer.close()
    return result


def write_animation(frames: Sequence[Frame], path: str | Path, fps: float, every: int = 1,
                    size: tuple[int, int] | None = None, quality: int = 60,
                    hold_last_s: float = 0.0) -> int:
    """Write an endlessly looping animated WebP or GIF (by ``path``'s suffix) with Pillow.

    Keeps every ``every``-th frame (the first always), resized to ``size = (width, height)``,
    shown at ``fps`` (pick ``fps`` below the source rate times ``1/every`` for slow motion,
    above it to speed up); ``hold_last_s`` shows the last frame that much longer, so a loop
    does not restart at once. ``quality`` is WebP's lossy quality (0-100; GIF is lossless
    with a 256-colour palette per frame). Returns the number of frames written.

    Pillow merges consecutive identical frames of a GIF into one longer frame; WebP keeps
    them.
    """
    from PIL import Image

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".webp", ".gif"):
        raise ValueError(f"write_animation writes .webp or .gif, got {path}")
    if int(every) != every or every < 1:
        raise ValueError(f"every must be a positive integer, got {every}")
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    kept = [fit_frame(f, size) for f in list(frames)[:: int(every)]]
    if not kept:
        raise ValueError("no frames to write")
    images = [Image.fromarray(f) for f in kept]
    frame_ms = 1000.0 / fps
    # integer milliseconds per frame; spread the rounding so the total time stays right
    ends = np.round(np.arange(1, len(images) + 1) * frame_ms).astype(int)
    durations = np.diff(np.concatenate([[0], ends])).tolist()
    durations[-1] += int(round(hold_last_s * 1000))
    path.parent.mkdir(parents=True, exist_ok=True)
    options: dict[str, Any] = {"save_all": True, "append_images": images[1:],
                               "duration": durations, "loop": 0}
    if suffix == ".webp":
        # method 4: within 1 % of the size of method 6 at 1/30 of its encoding time
        options.update(quality=int(quality), method=4, lossless=False)
    else:
        images = [im.convert("P", palette=Image.Palette.ADAPTIVE, colors=256) for im in images]
        options.update(append_images=images[1:], optimize=True, disposal=1)
    images[0].save(path, **options)
    return len(images)


def draw_label(frame: Frame, lines: Sequence[str], font_size: int = 14,
               corner: str = "top-left") -> Frame:
    """``frame`` with ``lines`` of text on a translucent dark box in a corner
    (``top-left``, ``top-right``, ``bottom-left``, ``bottom-right``)."""
    from PIL import Image, ImageDraw, ImageFont

    if corner not in ("top-left", "top-right", "bottom-left", "bottom-right"):
        raise ValueError(f"corner must be top-/bottom- plus left/right, got {corner!r}")
    img = Image.fromarray(np.asarray(frame)).convert("RGBA")
    overlay = Image.new("RGBA", img.size, (0, 0, 0, 0))
    draw = ImageDraw.Draw(overlay)
    font = ImageFont.load_default(size=font_size)
    text = "\n".join(lines)
    pad = 4
    x0, y0, x1, y1 = draw.multiline_textbbox((0, 0), text, font=font, spacing=2)
    w, h = x1 - x0 + 2 * pad, y1 - y0 + 2 * pad
    left = 0 if corner.endswith("left") else img.width - w
    top = 0 if corner.startswith("top") else img.height - h
    draw.rectangle((left, top, left + w, top + h), fill=(0, 0, 0, 140))
    draw.multiline_text((left + pad - x0, top + pad - y0), text, font=font, spacing=2,
                        fill=(255, 255, 255, 255))
    return np.asarray(Image.alpha_composite(img, overlay).convert("RGB"))


def side_by_side(clips: Sequence[Sequence[Frame]], gap: int = 2,
                 gap_color: tuple[int, int, int] = (255, 255, 255)) -> list[Frame]:
    """Frames with the clips' frames next to each other, left to right, separated by a
    ``gap``-pixel bar. A shorter clip holds its last frame (an episode that ended, e.g. a
    fall, stays visible). All frames must have the same height."""
    if not clips or any(len(c) == 0 for c in clips):
        raise ValueError("side_by_side needs at least one clip and no empty clips")
    heights = {np.asarray(c[0]).shape[0] for c in clips}
    if len(heights) != 1:
        raise ValueError(f"clips must have the same frame height, got {sorted(heights)}")
    (height,) = heights
    bar = np.empty((height, gap, 3), dtype=np.uint8)
    bar[:] = gap_color
    out = []
    for i in range(max(len(c) for c in clips)):
        parts: list[np.ndarray] = []
        for j, clip in enumerate(clips):
            if j and gap:
                parts.append(bar)
            parts.append(np.asarray(clip[min(i, len(clip) - 1)]))
        out.append(np.concatenate(parts, axis=1))
    return out
