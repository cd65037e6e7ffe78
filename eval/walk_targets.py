"""Issue 13's targets for the gait controller alone, measured from MuJoCo state (``tulip_gym.audit``).

    python eval/walk_targets.py                                  # every case, held-out seeds 1000-1009
    python eval/walk_targets.py --cases forward_0.3 push_left --seeds 0-4
    python eval/walk_targets.py --cases slope_+3 slope_-3 rough_1.5cm step_2cm   # issue 14 terrain
    python eval/walk_targets.py -p step_time=0.3 -p k_x=0.2 --json out/walk_targets.json

Each case runs its seeds side by side in one vector env (``--nthread`` threads); the table has
one row per judged figure (case, figure, target, value, met or MISSED by how much) and the
reported figures without a target. ``-p name=value`` overrides a field of the controller's
``WalkParams`` (values are Python literals). Exit status 0 either way: missing a target is a
result, not an error.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import time
from pathlib import Path
from typing import Any

import tulip_gym  # noqa: F401  (registers the environments)
from tulip_gym.audit import FIGURES, CaseResult, parse_seeds, run_case, select_cases, write_json
from tulip_gym.control.walk import WalkParams

__all__ = ["main", "parse_params", "table"]

HELD_OUT_SEEDS = "1000-1009"


def parse_params(items: list[str]) -> WalkParams | None:
    """``["name=value", ...]`` as the parameter table's WalkParams with those fields
    overridden (None without overrides: the env's own default)."""
    if not items:
        return None
    names = [f.name for f in dataclasses.fields(WalkParams)]
    overrides: dict[str, Any] = {}
    for item in items:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or name not in names:
            raise ValueError(f"-p takes name=value with a WalkParams field name, got {item!r}; the fields are {names}")
        try:
            overrides[name] = ast.literal_eval(value.strip())
        except (ValueError, SyntaxError):
            raise ValueError(f"-p {name}: {value!r} is not a Python literal (a number, a tuple)") from None
    return WalkParams.from_table(**overrides)


def _fmt(value: float) -> str:
    return "nan" if value != value else f"{value:.4g}"


def table(results: list[CaseResult]) -> str:
    """The results as one markdown table: case, figure, target, value, verdict."""
    lines = ["| case | figure | target | value | verdict |", "|---|---|---|---|---|"]
    for r in results:
        case = r.case.name + (" (stretch)" if r.case.stretch else "")
        for target, value, ok in r.checks():
            unit = FIGURES[target.figure][0]
            verdict = "met" if ok else f"MISSED by {_fmt(target.miss(value))}" if value == value else "MISSED (no value)"
            lines.append(f"| {case} | {target.figure} | {f'{target} {unit}'.strip()} | {_fmt(value)} | {verdict} |")
        for name in r.case.reported:
            lines.append(f"| {case} | {name} | - | {f'{_fmt(r.figures[name])} {FIGURES[name][0]}'.strip()} | |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", nargs="+", default=None, metavar="NAME", help="cases to run (default: all)")
    ap.add_argument("--seeds", default=HELD_OUT_SEEDS, help="seeds, e.g. 1000-1009 (default, held out) or 3,5,8")
    ap.add_argument("-p", dest="params", action="append", default=[], metavar="NAME=VALUE",
                    help="override a WalkParams field (repeatable)")
    ap.add_argument("--json", type=Path, default=None, help="write the results here")
    ap.add_argument("--nthread", type=int, default=None, help="threads per vector env (default: the cores)")
    args = ap.parse_args(argv)
    try:
        seeds = parse_seeds(args.seeds)
        params = parse_params(args.params)
        cases = select_cases(args.cases)
    except ValueError as exc:
        ap.error(str(exc))
    start = time.perf_counter()
    results = []
    for case in cases:
        r = run_case(case, seeds, walk_params=params, nthread=args.nthread)
        verdict = "met" if r.met else "missed"
        print(f"{case.name}: {verdict} ({r.wall_time:.1f} s)", flush=True)
        results.append(r)
    wall = time.perf_counter() - start
    text = table(results)
    def count(stretch: bool) -> str:
        judged = [ok for r in results if r.case.stretch == stretch for _, _, ok in r.checks()]
        return f"{sum(judged)}/{len(judged)}"
    print(f"\ngait controller alone, seeds {args.seeds}, overrides {args.params or 'none'}: targets met "
          f"{count(False)} (stretch {count(True)})")
    print(text)
    print(f"wall time {wall:.1f} s")
    out = {"seeds": seeds, "params": args.params, "wall_time_s": wall, "cases": [r.to_dict() for r in results]}
    if args.json is not None:
        write_json(args.json, out)
    return {**out, "results": results, "table": text}


if __name__ == "__main__":
    main()
