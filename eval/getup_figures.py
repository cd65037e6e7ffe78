"""Figures of the scripted get-up like the thesis' fig. 3.3-3.4 and app. D (fig. D.1-D.3).

    MUJOCO_GL=egl python -m eval.getup_figures --seed 0 --out out/getup

writes, for one run of ``TulipGetUp-v0`` with a zero residual (the scripted routine):

* ``getup_joints.png``  setpoints and measured angles of the left limbs over time (fig. 3.4/D.1),
* ``getup_torques.png`` the left limbs' motor torques with their continuous limits (D.2),
* ``getup_power.png``   absolute mechanical power and cumulative energy (D.3),
* ``getup_strip.png``   an image strip of the motion rendered offscreen (fig. 3.3),

with the routine's state changes marked. Offscreen rendering needs ``MUJOCO_GL=egl`` (or
``osmesa``); ``--no-strip`` skips it.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import tulip_gym  # noqa: F401  (registers the environments)
from tulip_gym.envs.getup import GetUpTrace
from tulip_gym.policy import run_episode
from tulip_gym.robot import params as P

__all__ = ["main"]

LEFT = [f"left_{k}" for k in P.LIMB_JOINTS]


def _mark_states(ax, t: np.ndarray, state: np.ndarray) -> None:
    for i in np.flatnonzero(np.diff(state)) + 1:
        ax.axvline(t[i], color="0.7", lw=0.8, ls="--")
        ax.text(t[i], 1.0, f" {state[i]}", transform=ax.get_xaxis_transform(), fontsize=7,
                va="top", color="0.4")


def _limb_grid(a: dict[str, np.ndarray], plot, unit: str, title: str, path: Path) -> None:
    """One panel per left-limb joint; ``plot(ax, i)`` draws joint i's curves."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    for ax, name in zip(axes.flat, LEFT):
        plot(ax, P.DRIVEN_JOINTS.index(name))
        ax.set_ylabel(f"{name} [{unit}]")
        _mark_states(ax, a["t"], a["state"])
    axes[0, 0].legend(fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _joint_figure(a: dict[str, np.ndarray], path: Path) -> None:
    def plot(ax, i: int) -> None:
        ax.plot(a["t"], np.degrees(a["q_set"][:, i]), label="setpoint", lw=1.2)
        ax.plot(a["t"], np.degrees(a["q"][:, i]), label="joint angle", lw=1.0)

    _limb_grid(a, plot, "deg", "Get-up: setpoints and joint angles, left limbs "
               "(cf. thesis fig. 3.4, D.1)", path)


def _torque_figure(a: dict[str, np.ndarray], limit: np.ndarray, path: Path) -> None:
    def plot(ax, i: int) -> None:
        ax.plot(a["t"], a["tau"][:, i], lw=1.0, label="motor torque")
        for s in (-1, 1):
            ax.axhline(s * limit[i], color="r", lw=0.8, ls=":",
                       label="continuous limit" if s > 0 else None)

    _limb_grid(a, plot, "Nm", "Get-up: motor torques, left limbs (cf. thesis fig. D.2)", path)


def _power_figure(a: dict[str, np.ndarray], dt: float, path: Path) -> None:
    import matplotlib.pyplot as plt

    energy = np.cumsum(a["power"]) * dt
    fig, ax = plt.subplots(figsize=(9, 4))
    ax.plot(a["t"], a["power"], lw=1.0, label="power sum |tau qd|, mean per control step [W]")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("power [W]")
    _mark_states(ax, a["t"], a["state"])
    ax2 = ax.twinx()
    ax2.plot(a["t"], energy, color="C1", lw=1.5, label="cumulative energy [J]")
    ax2.set_ylabel("energy [J]")
    fig.legend(loc="upper left", fontsize=8)
    ax.set_title(f"Get-up: power and energy ({energy[-1]:.0f} J; thesis table 3.1: 150 J)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _strip(base: Any, a: dict[str, np.ndarray], frames: int, path: Path) -> None:
    """Render ``frames`` side views of the recorded qpos with the env's model."""
    import matplotlib.pyplot as plt
    import mujoco

    model, data = base.model, mujoco.MjData(base.model)
    renderer = mujoco.Renderer(model, 300, 400)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.azimuth, cam.elevation, cam.distance = 90.0, -8.0, 1.5
    times = np.linspace(a["t"][0], a["t"][-1], frames)
    cols = min(frames, 6)
    rows = int(np.ceil(frames / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(2.6 * cols, 2.2 * rows), squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for ax, t in zip(axes.flat, times):
        i = min(int(np.searchsorted(a["t"], t)), len(a["t"]) - 1)
        data.qpos[:] = a["qpos"][i]
        mujoco.mj_forward(model, data)
        com = base.robot.com(data)
        cam.lookat[:] = [com[0], com[1], 0.25]
        renderer.update_scene(data, cam)
        ax.imshow(renderer.render())
        ax.set_title(f"t = {a['t'][i]:.1f} s, state {a['state'][i]}", fontsize=8)
    renderer.close()
    fig.suptitle("Get-up from prone (side view, head towards +x; cf. thesis fig. 3.3)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv: list[str] | None = None) -> list[Path]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--noise", type=float, default=0.01)
    parser.add_argument("--out", type=Path, default=Path("out/getup"))
    parser.add_argument("--frames", type=int, default=12, help="images in the strip")
    parser.add_argument("--no-strip", action="store_true", help="skip the rendered strip")
    parser.add_argument("--t-max", type=float, default=P.GETUP_EPISODE_TIME.value)
    args = parser.parse_args(argv)
    if args.frames < 1:
        parser.error("--frames must be >= 1")
    import matplotlib

    matplotlib.use("Agg")
    os.environ.setdefault("MUJOCO_GL", "egl")
    args.out.mkdir(parents=True, exist_ok=True)
    env = gym.make("TulipGetUp-v0", reset_noise_scale=args.noise, episode_time=args.t_max)
    base = env.unwrapped
    trace = GetUpTrace()
    metrics = run_episode(env, None, args.seed, on_step=trace).metrics
    a = trace.arrays()
    paths = [args.out / "getup_joints.png", args.out / "getup_torques.png",
             args.out / "getup_power.png"]
    _joint_figure(a, paths[0])
    _torque_figure(a, base.robot.torque_limit, paths[1])
    _power_figure(a, base.dt, paths[2])
    if not args.no_strip:
        paths.append(args.out / "getup_strip.png")
        _strip(base, a, args.frames, paths[-1])
    env.close()
    print(f"seed {args.seed}: success {bool(metrics['success'])}, time to stand "
          f"{metrics['time_to_stand']:.2f} s, energy {metrics['energy']:.1f} J")
    for p in paths:
        print(f"wrote {p}")
    return paths


if __name__ == "__main__":
    main()
