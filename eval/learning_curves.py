"""Learning curves: evaluation return against environment steps, residual vs from scratch.

Reads the periodic evaluations every run folder of ``train/ppo.py`` keeps
(``eval/evaluations.npz``: SB3's EvalCallback, deterministic policy) and draws, per group,
the mean over runs (seeds) with the band between the lowest and highest run, on the steps
all runs of the group reached.

    python eval/learning_curves.py --residual runs/walk_res_s1 runs/walk_res_s2 \
        --scratch runs/walk_scr_s1 runs/walk_scr_s2 --budget 500000 --title TulipWalk-v0 \
        --out out/curves_walk.png
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

__all__ = ["load_curve", "main"]


def load_curve(run: Path) -> tuple[np.ndarray, np.ndarray]:
    """(timesteps, mean evaluation return) of one run folder."""
    path = Path(run) / "eval" / "evaluations.npz"
    if not path.is_file():
        raise FileNotFoundError(f"{run}: no evaluations ({path} missing); was eval_freq reached?")
    data = np.load(path)
    return np.asarray(data["timesteps"], dtype=float), np.asarray(data["results"], dtype=float).mean(axis=1)


def _group(runs: list[Path], budget: float | None = None
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    curves = [load_curve(r) for r in runs]
    end = min(t[-1] for t, _ in curves)
    if budget is not None:
        if end < budget:
            short = [str(r) for r, (t, _) in zip(runs, curves) if t[-1] < budget]
            raise ValueError(f"runs {short} stop before the budget of {budget:.0f} steps")
        end = budget
    grid = np.unique(np.concatenate([t[t <= end] for t, _ in curves]))
    ys = np.array([np.interp(grid, t, y) for t, y in curves])
    return grid, ys.mean(axis=0), ys.min(axis=0), ys.max(axis=0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--residual", nargs="+", type=Path, required=True, help="residual run folders")
    parser.add_argument("--scratch", nargs="*", type=Path, default=[], help="from-scratch run folders")
    parser.add_argument("--budget", type=float, help="plot every run up to this many steps (the "
                        "same budget for both groups; each run must have reached it)")
    parser.add_argument("--title", default="")
    parser.add_argument("--out", type=Path, default=Path("out/learning_curves.png"))
    args = parser.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    try:
        groups = {"residual (on the scripted baseline)": _group(args.residual, args.budget)}
        if args.scratch:
            groups["from scratch"] = _group(args.scratch, args.budget)
    except (FileNotFoundError, ValueError) as exc:
        parser.error(str(exc))
    fig, ax = plt.subplots(figsize=(7, 4))
    for label, (x, mean, lo, hi) in groups.items():
        n = len(args.residual) if label.startswith("residual") else len(args.scratch)
        ax.plot(x, mean, label=f"{label}, {n} seed{'s' * (n > 1)}")
        ax.fill_between(x, lo, hi, alpha=0.25)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("evaluation return (deterministic)")
    ax.set_title(args.title)
    ax.grid(alpha=0.3)
    ax.legend()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    for label, (x, mean, _, _) in groups.items():
        print(f"{label}: steps {int(x[0])}..{int(x[-1])}, return {mean[0]:.1f} -> {mean[-1]:.1f}")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
