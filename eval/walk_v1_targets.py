"""Issue 14's targets: a TulipWalk-v1 policy against the gait controller at its best setting.

    python eval/walk_v1_targets.py --policy policies/TulipWalk-v1 --json out/walk_v1_targets.json
    python eval/walk_v1_targets.py --policy runs/m14/res_s0 --cases forward_0.3 push_front_40N
    python eval/walk_v1_targets.py                     # the controller alone (configs/ppo.yaml's kwargs)

Held-out seeds 1000-1019 by default (training draws from seeds 0-255 and their streams). Each
case runs its seeds side by side in one vector env; the controller runs at every candidate
command and is reported at its best (``tulip_gym.joystick_audit``). The table: case, figure,
target, the policy's value and verdict (MISSED by how much), the controller's best command and
value. Exit status 0 either way: a missed target is a result, not an error.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import tulip_gym  # noqa: F401  (registers the environments)
from tulip_gym.audit import FIGURES, parse_seeds, write_json
from tulip_gym.joystick_audit import ENV_ID, Comparison, compare_all, select
from tulip_gym.rl.config import load_config
from tulip_gym.rl.evaluation import load_controller

__all__ = ["main", "table"]

HELD_OUT_SEEDS = "1000-1019"
CONFIG = Path(__file__).resolve().parents[1] / "configs" / "ppo.yaml"


def _fmt(value: float) -> str:
    return "nan" if value != value else f"{value:.3g}"


def _cmd(c: tuple[float, float, float]) -> str:
    return "(" + ", ".join(f"{x:g}" for x in c) + ")"


def table(results: list[Comparison]) -> str:
    """One markdown row per judged figure, then the reported ones."""
    lines = ["| case | figure | target | policy | verdict | controller (best command) |", "|---|---|---|---|---|---|"]
    for r in results:
        name, ctl = r.compared.case.name, r.controller
        ctl_cell = lambda fig: f"{_fmt(ctl.figures[fig])} at {_cmd(r.best_command)}"  # noqa: E731
        for target in r.compared.case.targets:
            unit = FIGURES[target.figure][0]
            if r.policy is None:
                value, verdict = "-", "-"
            else:
                v = r.policy.figures[target.figure]
                value = _fmt(v)
                verdict = "met" if target.met(v) else f"MISSED by {_fmt(target.miss(v))}" if v == v else "MISSED"
            lines.append(f"| {name} | {target.figure} | {f'{target} {unit}'.strip()} | {value} | {verdict} | "
                         f"{ctl_cell(target.figure)} |")
        for fig in r.compared.case.reported:
            pol = "-" if r.policy is None else _fmt(r.policy.figures[fig])
            lines.append(f"| {name} | {fig} | - | {pol} | | {ctl_cell(fig)} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--policy", default=None, help="run folder, model .zip or exported policy (default: none, the "
                                                   "controller alone with configs/ppo.yaml's TulipWalk-v1 kwargs)")
    ap.add_argument("--cases", nargs="+", default=None, metavar="NAME", help="cases to run (default: all)")
    ap.add_argument("--seeds", default=HELD_OUT_SEEDS, help="seeds, e.g. 1000-1019 (default, held out)")
    ap.add_argument("--json", type=Path, default=None, help="write the results here")
    ap.add_argument("--nthread", type=int, default=None, help="threads per vector env (default: the cores)")
    args = ap.parse_args(argv)
    try:
        seeds = parse_seeds(args.seeds)
        cases = select(args.cases)
    except ValueError as exc:
        ap.error(str(exc))
    if args.policy is None:
        policy, kwargs = None, dict(load_config(CONFIG, ENV_ID).get("env_kwargs", {}))
    else:
        c = load_controller("policy", args.policy)
        if c.env_id != ENV_ID:
            ap.error(f"--policy {args.policy} acts in {c.env_id}, these targets are {ENV_ID}'s")
        policy, kwargs = c.policy, c.env_kwargs
    start = time.perf_counter()
    results = compare_all(cases, seeds, policy, kwargs, nthread=args.nthread,
                          progress=lambda line: print(line, flush=True))
    wall = time.perf_counter() - start
    text = table(results)
    judged = [t.met(r.policy.figures[t.figure]) for r in results if r.policy is not None for t in r.compared.case.targets]
    print(f"\n{args.policy or 'controller alone'}, seeds {args.seeds}: policy targets met {sum(judged)}/{len(judged)}")
    print(text)
    print(f"wall time {wall:.1f} s")
    out = {"policy": args.policy, "seeds": seeds, "wall_time_s": wall, "cases": [r.to_dict() for r in results]}
    if args.json is not None:
        write_json(args.json, out)
    return {**out, "results": results, "table": text}


if __name__ == "__main__":
    main()
