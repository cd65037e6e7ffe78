"""The gait controller's figures for docs/ (issue 13), from MuJoCo state, the controller alone.

    MUJOCO_GL=egl python -m eval.walk_figures --out docs/img
    MUJOCO_GL=egl python -m eval.walk_figures -p k_zmp=0.5 -p step_time=0.4   # re-tuned WalkParams

writes into ``--out`` (TulipWalk-v0, zero residual, no pushes, reset noise on, ``--seed``):

* ``walk_zmp.png``: the stance foot's measured sagittal ZMP (eq. 8, ``info["zmp_meas"]``)
  against its reference (``info["zmp_ref"]``) over the last 3 s of a 5 s run at 0.3 m/s,
  single support (one foot on the ground by the touch sensors, the controller's stance foot)
  shaded, double support hatched; the title gives the RMS error over single support;
* ``walk_footprints.png``: the soles at every touchdown (rising edges of the touch sensors)
  and the COM path under the command schedule ``SCHEDULE`` within one 16 s episode
  (``env.unwrapped.set_command``);
* ``walk_torques.png``: the 12 driven joints' torques at the physics rate against the
  continuous limit (``TORQUE_LIMIT``) and the thermal model's (``PEAK_TORQUE_LIMIT`` while the
  winding is cool enough), over the last 3 s of 5 s at 0.3 m/s under ``motor_model=
  "continuous"`` and at the thesis' 0.694 m/s under ``"thermal"``;
* ``walk_gait.gif``: the last 3 s of the 0.3 m/s run in real time, 320x240, rendered
  offscreen by the ``track`` camera (``MUJOCO_GL=egl``; ``--no-animation`` skips it).

Prints each file and the key numbers: ZMP RMS, touchdowns, peak torque / limit ratios, peak
winding temperature. ``--duration`` shortens every run (tests); ``-p name=value`` sets a
field of the gait controller's ``WalkParams`` (``walk_params=`` of TulipWalkEnv).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

Command = tuple[float, float, float]  # (vx [m/s], vy [m/s], yaw_rate [rad/s])

#: the ZMP figure's and the animation's command
ZMP_COMMAND: Command = (0.3, 0.0, 0.0)
#: (start time [s], command) of the footprint figure's one episode; it ends at SCHEDULE_END
SCHEDULE: tuple[tuple[float, Command], ...] = (
    (0.0, (0.3, 0.0, 0.0)),  # forward
    (4.0, (0.3, 0.0, 0.4)),  # forward and turning left
    (8.0, (0.0, 0.1, 0.0)),  # sideways to the left
    (12.0, (0.0, 0.0, 0.0)),  # stand
)
SCHEDULE_END = 16.0  #: [s]
#: (motor model, command) of the torque figure's rows: the thesis' limit at 0.3 m/s, the
#: thermal model at the thesis' 0.694 m/s (table I)
TORQUE_CASES: tuple[tuple[str, Command], ...] = (("continuous", (0.3, 0.0, 0.0)), ("thermal", (0.694, 0.0, 0.0)))
RUN_TIME = 5.0  #: [s] the ZMP and torque runs
WINDOW = 3.0  #: [s] their figures show the last this much: steady walking after the start
ANIMATION_TIME = 3.0  #: [s] the animation: the end of the ZMP run, in real time
ANIMATION_SIZE = (320, 240)  #: [px]
ANIMATION_EVERY = 3  #: keep every 3rd control step (50 Hz): 16.7 fps, the GIF under 3 MB
RENDER_SIZE = (640, 480)  #: [px] rendered, cropped by ANIMATION_ZOOM and shrunk (as eval/make_media.py)
ANIMATION_ZOOM = 1.6
MIN_AIR = 0.04  #: [s] a foot off the ground for less than this (a bounce) has not stepped
DPI = 100


def _walk_params(pairs: Sequence[str]) -> Any:
    """The ``WalkParams`` of ``name=value`` overrides (None: the env's default)."""
    from tulip_gym.control.walk import WalkParams

    if not pairs:
        return None
    fields = {f.name for f in dataclasses.fields(WalkParams)}
    overrides: dict[str, float] = {}
    for pair in pairs:
        name, sep, value = pair.partition("=")
        if not sep or name not in fields:
            raise ValueError(f"-p needs name=value with a WalkParams field ({', '.join(sorted(fields))}), got {pair!r}")
        try:
            overrides[name] = float(value)
        except ValueError:
            raise ValueError(f"-p {name}: {value!r} is not a number") from None
    return WalkParams.from_table(**overrides)


class CommandSchedule:
    """A step hook that gives the env the command of ``schedule`` ((start [s], command), by
    start) in force at the coming step's time; the first entry is the env's own."""

    def __init__(self, schedule: Sequence[tuple[float, Command]]) -> None:
        starts = [s for s, _ in schedule]
        if not schedule or starts[0] != 0.0 or np.any(np.diff(starts) <= 0):
            raise ValueError(f"the schedule must start at 0 s and rise, got starts {starts}")
        self.schedule = list(schedule)
        self._current = 0

    def __call__(self, env: Any, action: Any = None, reward: float = 0.0, info: Any = None) -> None:
        k = int(np.searchsorted([s for s, _ in self.schedule], env.unwrapped.time + 1e-9, side="right")) - 1
        if k != self._current:
            env.unwrapped.set_command(*self.schedule[k][1])
            self._current = k


def _hooks(*hooks: Callable[..., None]) -> Callable[..., None]:
    """One step hook calling ``hooks`` in order."""
    def call(*args: Any) -> None:
        for hook in hooks:
            hook(*args)
    return call


def _run(command: Command, seconds: float, seed: int, walk_params: Any,
         make_hook: Callable[[Any], Callable[..., None]] | None = None,
         **env_kwargs: Any) -> tuple[Any, Any, Any, Any]:
    """One episode of the controller alone at ``command`` for ``seconds``, recorded by a
    :class:`GaitTrace` and the step hook ``make_hook(env)`` gives (if any); returns the trace,
    the episode result, the (closed) env's unwrapped base and that hook."""
    import gymnasium as gym

    from tulip_gym.policy import run_episode
    from tulip_gym.robot import params as P
    from tulip_gym.viz.walk_plots import GaitTrace

    steps = max(1, int(round(seconds / P.CONTROL_DT.value)))
    env = gym.make("TulipWalk-v0", command=tuple(command), episode_time=steps * P.CONTROL_DT.value,
                   push_force=0.0, walk_params=walk_params, **env_kwargs)
    trace = GaitTrace()
    extra = None if make_hook is None else make_hook(env)
    result = run_episode(env, None, seed, on_step=trace if extra is None else _hooks(trace, extra))
    env.close()
    return trace, result, env.unwrapped, extra


def _window(t: np.ndarray) -> np.ndarray:
    """The last ``WINDOW`` s of ``t`` (all of it when shorter)."""
    return t > t[-1] - WINDOW if t.size else np.zeros(0, dtype=bool)


def _outcome(result: Any, dt: float) -> str:
    return f"fell at {result.length * dt:.2f} s" if result.metrics["fall"] else f"{result.length * dt:.0f} s, no fall"


def _min_air_samples(dt: float) -> int:
    return max(1, int(round(MIN_AIR / dt)))


def zmp_figure(out: Path, seconds: float, seed: int, walk_params: Any, animate: bool) -> dict[str, Any]:
    """``walk_zmp.png`` (and, with ``animate``, ``walk_gait.gif`` from the same run)."""
    import matplotlib.pyplot as plt

    from tulip_gym.viz.walk_plots import plot_zmp, single_support, zmp_rms

    render: dict[str, Any] = {}
    make_recorder = None
    if animate:
        from tulip_gym.viz.video import VideoRecorder

        render = {"render_mode": "rgb_array", "width": RENDER_SIZE[0], "height": RENDER_SIZE[1],
                  "camera_name": "track"}

        def make_recorder(env: Any) -> VideoRecorder:
            return VideoRecorder(env, every=ANIMATION_EVERY, size=ANIMATION_SIZE, zoom=ANIMATION_ZOOM)
    trace, result, base, recorder = _run(ZMP_COMMAND, seconds, seed, walk_params, make_recorder, **render)
    dt = base.dt
    t = np.asarray(trace.t)
    sel = _window(t)
    loaded = trace.loaded()
    single = single_support(loaded, trace.stance)
    zr, zm = np.asarray(trace.zmp_ref), np.asarray(trace.zmp_meas)
    rms = zmp_rms(zm[sel], zr[sel], single[sel])
    fig, ax = plt.subplots(figsize=(9, 3.8))
    plot_zmp(ax, t[sel], zr[sel], zm[sel], loaded[sel], single[sel])
    ax.set_title(f"Stance-foot sagittal ZMP at {ZMP_COMMAND[0]} m/s ({_outcome(result, dt)}): RMS error over "
                 f"single support {100 * rms:.2f} cm", fontsize=10)
    ax.legend(loc="upper left", fontsize=7, ncol=3)
    fig.tight_layout()
    path = out / "walk_zmp.png"
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    files = [path]
    print(f"ZMP at {ZMP_COMMAND[0]} m/s, t = {t[sel][0]:.2f}..{t[-1]:.2f} s: RMS(meas - ref) over single "
          f"support {100 * rms:.2f} cm ({int(np.sum(single[sel] & np.isfinite(zm[sel])))} samples), "
          f"{_outcome(result, dt)}")
    if animate:
        files.append(_animation(recorder, base, out / "walk_gait.gif"))
    return {"files": files, "zmp_rms": rms, "fall": bool(result.metrics["fall"])}


def _animation(rec: Any, base: Any, path: Path) -> Path:
    """The recorder's frames of the last ``ANIMATION_TIME`` s, labelled, as a looping GIF."""
    from tulip_gym.viz.video import draw_label, write_animation

    dt = base.dt
    if not rec.frames:
        raise ValueError(f"the run ended before its first animation frame (every {ANIMATION_EVERY} steps): "
                         f"a longer --duration, or --no-animation")
    steps = np.asarray(rec.steps)
    keep = steps * dt >= steps[-1] * dt - ANIMATION_TIME
    frames = [draw_label(f, ["gait controller", f"{ZMP_COMMAND[0]} m/s, t = {s * dt:4.1f} s"], font_size=12)
              for f, s, k in zip(rec.frames, steps, keep) if k]
    n = write_animation(frames, path, fps=1.0 / (ANIMATION_EVERY * dt))
    print(f"animation: {n} frames, {n * ANIMATION_EVERY * dt:.1f} s in real time, "
          f"{path.stat().st_size / 1e3:.0f} kB")
    return path


def footprint_figure(out: Path, seconds: float, seed: int, walk_params: Any) -> dict[str, Any]:
    """``walk_footprints.png``: one episode under ``SCHEDULE``."""
    import matplotlib.pyplot as plt

    from tulip_gym.viz.walk_plots import plot_footprints

    schedule = CommandSchedule(SCHEDULE)
    trace, result, base, _ = _run(SCHEDULE[0][1], seconds, seed, walk_params, lambda env: schedule)
    marks = [(start, f"{start:g} s: ({c[0]:g}, {c[1]:g}, {c[2]:g})") for start, c in SCHEDULE]
    fig, ax = plt.subplots(figsize=(9, 5))
    counts = plot_footprints(ax, trace, min_air=_min_air_samples(base.dt), marks=marks)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"Footprints at touchdown and the COM path under commands (vx [m/s], vy [m/s], yaw rate "
                 f"[rad/s]); {_outcome(result, base.dt)}", fontsize=9)
    fig.tight_layout()
    path = out / "walk_footprints.png"
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    com = np.asarray(trace.com)
    applied = np.asarray(trace.command)
    print(f"footprints: touchdowns {counts}, COM from ({com[0, 0]:.2f}, {com[0, 1]:.2f}) to ({com[-1, 0]:.2f}, "
          f"{com[-1, 1]:.2f}) m, commands applied (info['command']) {np.unique(applied, axis=0).tolist()}, "
          f"{_outcome(result, base.dt)}")
    return {"files": [path], "touchdowns": counts, "fall": bool(result.metrics["fall"])}


def torque_figure(out: Path, seconds: float, seed: int, walk_params: Any) -> dict[str, Any]:
    """``walk_torques.png``: a row pair (left leg and arm, right) per ``TORQUE_CASES`` entry."""
    import matplotlib.pyplot as plt

    from tulip_gym.robot import params as P
    from tulip_gym.viz.walk_plots import plot_torques

    fig = plt.figure(figsize=(15, 9.5))
    subfigs = fig.subfigures(len(TORQUE_CASES), 1)
    numbers = {}
    cont = np.array([P.TORQUE_LIMIT.value[j] for j in P.DRIVEN_JOINTS])
    for sub, (motor_model, command) in zip(subfigs, TORQUE_CASES):
        trace, result, base, _ = _run(command, seconds, seed, walk_params, motor_model=motor_model)
        dt = base.dt
        t, t_phys = np.asarray(trace.t), trace.physics_time(dt)
        sel = _window(t)
        sel_phys = np.repeat(sel, base.frame_skip)
        tau = np.concatenate(trace.tau)  # (T * frame_skip, 12)
        limit = np.asarray(trace.tau_limit)
        peak = np.abs(tau).max(axis=0)
        ratio_cont = peak / cont
        ratio_servo = (np.abs(tau) / np.repeat(limit, base.frame_skip, axis=0)).max(axis=0)
        temp = np.asarray(trace.winding_temp).max()
        worst = int(np.argmax(ratio_cont))
        numbers[motor_model] = {"command": command, "peak_over_continuous": float(ratio_cont.max()),
                                "joint": P.DRIVEN_JOINTS[worst], "peak_over_servo_limit": float(ratio_servo.max()),
                                "winding_temp_max": float(temp), "fall": bool(result.metrics["fall"])}
        axes = sub.subplots(2, len(P.LIMB_JOINTS), sharex=True)
        plot_torques(axes.ravel(), t_phys[sel_phys], tau[sel_phys], t[sel], limit[sel], motor_model == "thermal")
        for ax in axes[:, 0]:
            ax.set_ylabel("torque [Nm]", fontsize=8)
        for ax in axes[-1]:
            ax.set_xlabel("t [s]", fontsize=8)
        axes[0, 0].legend(fontsize=6, loc="lower left")
        sub.suptitle(f"motor_model={motor_model!r}, {command[0]} m/s ({_outcome(result, dt)}): peak |torque| / "
                     f"continuous limit {ratio_cont.max():.2f} ({P.DRIVEN_JOINTS[worst]}), / the servos' limit "
                     f"{ratio_servo.max():.2f}; peak winding temperature {temp:.1f} C", fontsize=10)
        print(f"torques, {motor_model} at {command[0]} m/s: peak |tau| / continuous limit {ratio_cont.max():.3f} "
              f"({P.DRIVEN_JOINTS[worst]}), / the servos' limit {ratio_servo.max():.3f}, peak winding temperature "
              f"{temp:.1f} C, {_outcome(result, dt)}")
    path = out / "walk_torques.png"
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return {"files": [path], "torques": numbers}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(prog="eval/walk_figures.py", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "img", help="output folder")
    ap.add_argument("--duration", type=float, default=None,
                    help=f"cap every run at this many seconds (default: {RUN_TIME:g} s, the schedule's {SCHEDULE_END:g} s)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("-p", dest="params", action="append", default=[], metavar="NAME=VALUE",
                    help="a WalkParams field of the gait controller (repeatable)")
    ap.add_argument("--no-animation", action="store_true", help="skip walk_gait.gif (no offscreen rendering)")
    args = ap.parse_args(argv)
    if args.duration is not None and not args.duration > 0:
        ap.error(f"--duration must be positive, got {args.duration}")
    try:
        walk_params = _walk_params(args.params)
    except ValueError as exc:
        ap.error(str(exc))
    os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo creates a GL context
    import matplotlib

    matplotlib.use("Agg")
    import tulip_gym  # noqa: F401  (registers the environments)

    def cap(seconds: float) -> float:
        return seconds if args.duration is None else min(seconds, args.duration)

    args.out.mkdir(parents=True, exist_ok=True)
    res: dict[str, Any] = {"files": []}
    for part in (zmp_figure(args.out, cap(RUN_TIME), args.seed, walk_params, not args.no_animation),
                 footprint_figure(args.out, cap(SCHEDULE_END), args.seed, walk_params),
                 torque_figure(args.out, cap(RUN_TIME), args.seed, walk_params)):
        res["files"] += part.pop("files")
        res.update(part)
    for f in res["files"]:
        print(f"wrote {f} ({f.stat().st_size / 1e3:.0f} kB)")
    return res


if __name__ == "__main__":
    main()
