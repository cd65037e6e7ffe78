"""Run the ZMP gait controller alone (TulipWalk-v0, zero residual) over N seeds.

    python eval/walk_baseline.py --episodes 10 --seed 0 --command 0.4 0 0 --out out/walk_baseline
    python eval/walk_baseline.py --episodes 10 --command 0.694 0 0 --out out/walk_0694

Prints the metrics table (mean ± std over episodes; episode k starts from
``reset(seed=seed + k)``, reset noise on) and writes into ``--out``:

    metrics.md          the table
    zmp.png             ZMP reference vs measured ZMP (stance foot, x) over a few steps
                        (cf. thesis fig. 6)
    footprints.png      footprints and the COM path seen from above
    joints.png          joint setpoints vs angles of the left leg
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import tulip_gym  # noqa: F401  (registers the environments)
from tulip_gym.policy import run_episode
from tulip_gym.robot import params as P
from tulip_gym.viz.walk_plots import GaitTrace, plot_footprints, plot_zmp, single_support, zmp_rms

__all__ = ["main", "summarize"]

METRICS = ("mean_speed", "distance", "fall", "cost_of_transport", "zmp_margin", "energy",
           "footsteps", "duration")


def summarize(rows: list[dict[str, float]]) -> str:
    """Markdown table: metric, mean ± std, min..max over the episodes."""
    lines = ["| metric | mean ± std | min .. max |", "|---|---|---|"]
    for k in METRICS:
        v = np.array([r[k] for r in rows], dtype=float)
        lines.append(f"| {k} | {np.mean(v):.3f} ± {np.std(v):.3f} | {np.min(v):.3f} .. {np.max(v):.3f} |")
    return "\n".join(lines)


def _plots(trace: GaitTrace, out: Path, speed: float) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array(trace.t)
    files = []
    # ZMP reference vs measured, a few steps after the start
    sel = (t > 2.0) & (t < 2.0 + 6 * P.WALK_STEP_TIME.value)
    fig, ax = plt.subplots(figsize=(8, 3.5))
    zr, zm = np.array(trace.zmp_ref), np.array(trace.zmp_meas)
    loaded = trace.loaded()
    single = single_support(loaded, trace.stance)
    plot_zmp(ax, t[sel], zr[sel], zm[sel], loaded[sel], single[sel])
    rms = zmp_rms(zm[sel], zr[sel], single[sel])
    ax.set_title(f"Stance-foot ZMP, command {speed} m/s, RMS error over single support {100 * rms:.1f} cm")
    ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout(), fig.savefig(out / "zmp.png", dpi=120), plt.close(fig)
    files.append(out / "zmp.png")
    # footprints and COM path from above
    fig, ax = plt.subplots(figsize=(9, 3.5))
    plot_footprints(ax, trace)
    ax.legend(loc="best")
    ax.set_title("Footprints at touchdown and the COM path, seen from above")
    fig.tight_layout(), fig.savefig(out / "footprints.png", dpi=120), plt.close(fig)
    files.append(out / "footprints.png")
    # joint setpoints vs angles (left leg)
    q, qs = np.degrees(np.array(trace.q)), np.degrees(np.array(trace.q_set))
    sel = (t > 2.0) & (t < 4.0)
    fig, axes = plt.subplots(5, 1, figsize=(8, 9), sharex=True)
    for ax, j in zip(axes, ("hip_z", "hip_x", "hip_y", "knee", "ankle_y")):
        i = P.DRIVEN_JOINTS.index(f"left_{j}")
        ax.plot(t[sel], qs[sel, i], "--", label="setpoint")
        ax.plot(t[sel], q[sel, i], label="angle")
        ax.set_ylabel(f"left_{j} [deg]")
    axes[0].legend(loc="upper right"), axes[-1].set_xlabel("t [s]")
    fig.tight_layout(), fig.savefig(out / "joints.png", dpi=120), plt.close(fig)
    files.append(out / "joints.png")
    return files


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--command", type=float, nargs=3, default=[P.WALK_SPEED.value, 0.0, 0.0],
                    metavar=("VX", "VY", "YAW_RATE"), help="command [m/s, m/s, rad/s]")
    ap.add_argument("--duration", type=float, default=None, help="episode length [s] (20)")
    ap.add_argument("--out", type=Path, default=Path("out/walk_baseline"))
    ap.add_argument("--no-plots", action="store_true")
    args = ap.parse_args(argv)
    if args.episodes < 1:
        ap.error("--episodes must be >= 1")
    args.out.mkdir(parents=True, exist_ok=True)
    kwargs: dict[str, Any] = {"command": tuple(args.command)}
    if args.duration is not None:
        kwargs["episode_time"] = args.duration
    env = gym.make("TulipWalk-v0", **kwargs)
    rows, first_trace = [], GaitTrace()
    for k in range(args.episodes):
        m = run_episode(env, None, args.seed + k, on_step=first_trace if k == 0 else None).metrics
        rows.append(m)
        print(f"episode {k} (seed {args.seed + k}): speed {m['mean_speed']:.3f} m/s, "
              f"distance {m['distance']:.2f} m, fall {int(m['fall'])}, "
              f"CoT {m['cost_of_transport']:.3f}, steps {int(m['footsteps'])}", flush=True)
    table = summarize(rows)
    header = (f"TulipWalk-v0 gait controller alone, command (vx, vy, yaw_rate) = {tuple(args.command)}, "
              f"{args.episodes} episodes from seed {args.seed}, falls "
              f"{int(sum(r['fall'] for r in rows))}/{args.episodes}")
    env.close()
    print(header)
    print(table)
    (args.out / "metrics.md").write_text(header + "\n\n" + table + "\n")
    files = [] if args.no_plots else _plots(first_trace, args.out, args.command[0])
    for f in files:
        print(f"wrote {f}")
    return {"rows": rows, "table": table, "files": files}


if __name__ == "__main__":
    main()
