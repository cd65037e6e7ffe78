"""Which randomization draws go with a TulipWalk-v1 policy's falls (``tulip_gym.fall_draws``).

    python eval/randomized_falls.py --policy policies/TulipWalk-v1 --case randomized_0.5 --seeds 3000-3059
    python eval/randomized_falls.py --policy policies/TulipWalk-v1 --seeds 3000-3079 \\
        --set floor_friction=1.15:1.25 --push-force 0 --bins torso_com_x=-0.02,-0.01,0,0.01,0.02

Runs the case (a ``randomized_*`` case of issue 14; default ``randomized_0.5``) on the seeds
under the policy's training randomization (without ``--policy``: the gait controller alone with
configs/ppo.yaml's TulipWalk-v1 kwargs), each seed's fall judged from MuJoCo state, and prints
per draw the fallen seeds' mean, the survivors' and its correlation with falling; ``--set
NAME=LO:HI`` changes a range (``--only``: the only draws), ``--push-force`` the case's random
pushes [N], ``--bins NAME=E0,E1,...`` counts falls over bins of one draw. Seeds 3000 on by
default (not the judged 1000-1019 nor the selection's 2000-2019).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import tulip_gym  # noqa: F401  (registers the environments)
from tulip_gym.audit import parse_seeds, write_json
from tulip_gym.fall_draws import binned, draw_summary, falls_by_draw
from tulip_gym.joystick_audit import ENV_ID, select
from tulip_gym.rl.evaluation import policy_or_config

__all__ = ["main"]

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "ppo.yaml"


def _range(text: str) -> tuple[str, tuple[float, float]]:
    name, _, rng = text.partition("=")
    lo, _, hi = rng.partition(":")
    try:
        return name.strip(), (float(lo), float(hi))
    except ValueError:
        raise argparse.ArgumentTypeError(f"a range is NAME=LO:HI, got {text!r}") from None


def _bins(text: str) -> tuple[str, list[float]]:
    name, _, edges = text.partition("=")
    try:
        return name.strip(), [float(e) for e in edges.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"bins are NAME=E0,E1,..., got {text!r}") from None


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--policy", default=None, help="run folder, model .zip or exported policy (default: the "
                                                   "controller alone with configs/ppo.yaml's TulipWalk-v1 kwargs)")
    ap.add_argument("--case", default="randomized_0.5", help="an issue-14 case (default randomized_0.5)")
    ap.add_argument("--seeds", default="3000-3039", help="seeds, e.g. 3000-3039 (default)")
    ap.add_argument("--set", type=_range, action="append", default=[], metavar="NAME=LO:HI",
                    help="a randomization range instead of the training's (repeat)")
    ap.add_argument("--only", action="store_true", help="draw only the --set ranges (the others nominal)")
    ap.add_argument("--push-force", type=float, default=None, help="the case's random pushes [N] (0: none)")
    ap.add_argument("--bins", type=_bins, default=None, metavar="NAME=E0,E1,...", help="falls over bins of a draw")
    ap.add_argument("--nthread", type=int, default=1)
    ap.add_argument("--json", type=Path, default=None, help="write the per-seed draws and falls here")
    args = ap.parse_args(argv)
    try:
        seeds = parse_seeds(args.seeds)
        case = select([args.case])[0].case
        policy, kwargs = policy_or_config(ENV_ID, args.policy, CONFIG)
    except ValueError as exc:
        ap.error(str(exc))
    if args.only and not args.set:
        ap.error("--only needs at least one --set")
    start = time.perf_counter()
    try:
        fd = falls_by_draw(case, seeds, policy, kwargs, ranges=dict(args.set), only=args.only,
                           push_force=args.push_force, nthread=args.nthread)
        bins = binned(fd, *args.bins) if args.bins else []
    except ValueError as exc:
        ap.error(str(exc))
    lines = [f"{args.policy or 'controller alone'} on {args.case}, seeds {args.seeds}: "
             f"{int(fd.fell.sum())} of {len(fd.seeds)} fell",
             "| draw | mean, fallen | mean, survived | correlation with falling |", "|---|---|---|---|"]
    lines += [f"| {n} | {f:+.4f} | {s:+.4f} | {r:+.2f} |" for n, f, s, r in draw_summary(fd)]
    if bins:
        lines += ["", f"| {args.bins[0]} from | to | seeds | fell |", "|---|---|---|---|"]
        lines += [f"| {lo:+.4g} | {hi:+.4g} | {n} | {k} |" for lo, hi, n, k in bins]
    text = "\n".join(lines)
    print(text)
    print(f"wall time {time.perf_counter() - start:.1f} s")
    out = {"policy": args.policy, "case": args.case, "ranges": dict(args.set), "only": args.only,
           "push_force": args.push_force, **fd.to_dict(), "bins": bins}
    if args.json is not None:
        write_json(args.json, out)
    return {**out, "table": text}


if __name__ == "__main__":
    main()
