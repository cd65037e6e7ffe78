"""Learning curves: evaluation return against environment steps or wall-clock time, per group
of runs (residual vs from scratch, or any labelled groups).

Reads the periodic evaluations every run folder of ``train/ppo.py`` keeps
(``eval/evaluations.npz``: SB3's EvalCallback, deterministic policy, plus ``walltime``, the
run's wall seconds at each evaluation) and draws, per group, the mean over runs (seeds) with
the band between the lowest and highest run, on the x values all runs of the group reached.
``--target R`` draws the return R (e.g. a shipped policy's evaluation return) and prints
where each group's mean first reaches it.

    python eval/learning_curves.py --residual runs/walk_res_s1 runs/walk_res_s2 \
        --scratch runs/walk_scr_s1 runs/walk_scr_s2 --budget 500000 --title TulipWalk-v0 \
        --out out/curves_walk.png
    python eval/learning_curves.py --group "batch, 64 envs" runs/walk_b64 --x walltime \
        --target 712.0 --out out/curves_walk_wall.png
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

__all__ = ["load_curve", "main"]


X_AXES = {"steps": ("timesteps", "environment steps"), "walltime": ("walltime", "wall-clock time [s]")}


def load_curve(run: Path, x: str = "steps") -> tuple[np.ndarray, np.ndarray]:
    """(x, mean evaluation return) of one run folder; ``x``: "steps" or "walltime"."""
    path = Path(run) / "eval" / "evaluations.npz"
    if not path.is_file():
        raise FileNotFoundError(f"{run}: no evaluations ({path} missing); was eval_freq reached?")
    data = np.load(path)
    key = X_AXES[x][0]
    if key not in data:
        raise ValueError(f"{run}: its evaluations have no {key!r} (runs record wall time since the "
                         f"batched-simulation release); use --x steps")
    return np.asarray(data[key], dtype=float), np.asarray(data["results"], dtype=float).mean(axis=1)


def _group(runs: list[Path], budget: float | None = None, x: str = "steps"
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    curves = [load_curve(r, x) for r in runs]
    end = min(t[-1] for t, _ in curves)
    if budget is not None:
        if end < budget:
            short = [str(r) for r, (t, _) in zip(runs, curves) if t[-1] < budget]
            raise ValueError(f"runs {short} stop before the budget of {budget:g} ({X_AXES[x][1]})")
        end = budget
    grid = np.unique(np.concatenate([t[t <= end] for t, _ in curves]))
    ys = np.array([np.interp(grid, t, y) for t, y in curves])
    return grid, ys.mean(axis=0), ys.min(axis=0), ys.max(axis=0)


def first_reach(x: np.ndarray, y: np.ndarray, target: float) -> float | None:
    """The first x at which ``y`` is at least ``target`` (None if never)."""
    hit = np.flatnonzero(y >= target)
    return float(x[hit[0]]) if hit.size else None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--residual", nargs="+", type=Path, default=[], help="residual run folders")
    parser.add_argument("--scratch", nargs="*", type=Path, default=[], help="from-scratch run folders")
    parser.add_argument("--group", nargs="+", action="append", default=[], metavar=("LABEL", "RUN"),
                        help="a labelled group of run folders (repeatable)")
    parser.add_argument("--x", choices=sorted(X_AXES), default="steps", help="the x axis")
    parser.add_argument("--budget", type=float, help="plot every run up to this x (steps or seconds; the "
                        "same for all groups; each run must have reached it)")
    parser.add_argument("--target", type=float, help="a return to reach: drawn, and where each group reaches it printed")
    parser.add_argument("--title", default="")
    parser.add_argument("--out", type=Path, default=Path("out/learning_curves.png"))
    args = parser.parse_args(argv)
    named = [("residual (on the scripted baseline)", args.residual), ("from scratch", args.scratch)]
    for group in args.group:
        if len(group) < 2:
            parser.error(f"--group {group[0]!r} needs a label and at least one run folder")
        named.append((group[0], [Path(r) for r in group[1:]]))
    named = [(label, runs) for label, runs in named if runs]
    if not named:
        parser.error("give run folders: --residual, --scratch or --group LABEL RUN...")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    try:
        groups = {label: (_group(runs, args.budget, args.x), len(runs)) for label, runs in named}
    except (FileNotFoundError, ValueError) as exc:
        parser.error(str(exc))
    fig, ax = plt.subplots(figsize=(7, 4))
    for label, ((x, mean, lo, hi), n) in groups.items():
        ax.plot(x, mean, label=f"{label}, {n} seed{'s' * (n > 1)}")
        ax.fill_between(x, lo, hi, alpha=0.25)
    if args.target is not None:
        ax.axhline(args.target, color="k", linestyle="--", linewidth=1, label=f"target {args.target:g}")
    ax.set_xlabel(X_AXES[args.x][1])
    ax.set_ylabel("evaluation return (deterministic)")
    ax.set_title(args.title)
    ax.grid(alpha=0.3)
    ax.legend()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    unit = "s" if args.x == "walltime" else "steps"
    for label, ((x, mean, _, _), _) in groups.items():
        line = f"{label}: {args.x} {x[0]:.0f}..{x[-1]:.0f} {unit}, return {mean[0]:.1f} -> {mean[-1]:.1f}"
        if args.target is not None:
            reach = first_reach(x, mean, args.target)
            line += (f"; reaches {args.target:g} at {reach:.0f} {unit}" if reach is not None
                     else f"; does not reach {args.target:g} (best {mean.max():.1f})")
        print(line)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
