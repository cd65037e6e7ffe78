"""Issue 15's comparison: the sensing get-up routine at its own and its best constant pace,
and a TulipGetUp-v1 policy, from every start and model change, judged from MuJoCo state.

    python eval/getup_v1_targets.py                                 # the routine alone
    python eval/getup_v1_targets.py --policy policies/TulipGetUp-v1 --json out/getup_v1.json
    python eval/getup_v1_targets.py --starts prone supine --cases nominal torso_mass_1.15 --seeds 1000-1009
    python eval/getup_v1_targets.py --pace-schedule '{"default": 2.0, "10": 1.0}' --cases randomized

Held-out seeds 1000-1019 by default. The model cases (nominal, torso and whole-body mass
+-15 %, friction 0.5x / 1.25x) run the robot without the training's randomization, sensor
noise and latency; ``randomized`` runs the training kwargs (configs/ppo.yaml's TulipGetUp-v1,
or the policy's). The routine's best constant pace (the fastest of ``--paces`` at which the
most seeds stand) is searched for the ``--pace-cases``. Success, time to stand and energy
(integrated at the physics rate) come from ``tulip_gym.getup_audit``. ``--pace-schedule`` adds
a row for the routine with a pace per routine state and zero joint residuals
(``getup_audit.PaceSchedule``, the env's ``pace_schedule``; JSON state index -> pace,
``default`` for the rest); a policy trained on a schedule (its kwargs' ``pace_schedule``) gets
that row by itself. The ratios judge the policy, else the schedule. Exit status 0 either way.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import tulip_gym  # noqa: F401  (registers the environments)
from tulip_gym.audit import parse_seeds, write_json
from tulip_gym.getup_audit import ENV_ID, MODEL_CASES, PACE_GRID, RANDOMIZED, STARTS, PaceSchedule, compare, table
from tulip_gym.rl.evaluation import policy_or_config

__all__ = ["main"]

HELD_OUT_SEEDS = "1000-1019"
CONFIG = Path(__file__).resolve().parents[1] / "configs" / "ppo.yaml"
CASES = (*MODEL_CASES, RANDOMIZED)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--policy", default=None, help="run folder, model .zip or exported policy (default: the "
                                                   "routine alone, with configs/ppo.yaml's TulipGetUp-v1 kwargs)")
    ap.add_argument("--pace-schedule", metavar="JSON", default=None,
                    help='also run the routine at a pace per routine state, e.g. '
                         '\'{"default": 2.0, "10": 1.0}\' (zero joint residuals)')
    ap.add_argument("--starts", nargs="+", choices=STARTS, default=list(STARTS))
    ap.add_argument("--cases", nargs="+", choices=CASES, default=list(CASES))
    ap.add_argument("--seeds", default=HELD_OUT_SEEDS, help="seeds, e.g. 1000-1019 (default, held out)")
    ap.add_argument("--paces", type=float, nargs="+", default=list(PACE_GRID),
                    help="the routine's constant paces tried for its best setting")
    ap.add_argument("--pace-cases", nargs="*", choices=CASES, default=[RANDOMIZED, "nominal"],
                    help="cases where the best constant pace is searched (none: --pace-cases with no name)")
    ap.add_argument("--json", type=Path, default=None, help="write the results here")
    ap.add_argument("--nthread", type=int, default=None, help="threads per vector env (default: the cores)")
    args = ap.parse_args(argv)
    try:
        seeds = parse_seeds(args.seeds)
    except ValueError as exc:
        ap.error(str(exc))
    if any(not p > 0 for p in args.paces):
        ap.error(f"--paces must be positive, got {args.paces}")
    try:
        policy, kwargs = policy_or_config(ENV_ID, args.policy, CONFIG)
        schedule = None if args.pace_schedule is None else PaceSchedule.parse(args.pace_schedule)
    except ValueError as exc:
        ap.error(str(exc))
    begin = time.perf_counter()
    rows = compare(args.starts, args.cases, seeds, env_kwargs=kwargs, policy=policy, schedule=schedule,
                   pace_cases=args.pace_cases,
                   grid=args.paces, nthread=args.nthread, progress=lambda line: print(line, flush=True))
    wall = time.perf_counter() - begin
    text = table(rows)
    print("\n" + text)
    print(f"wall time {wall:.1f} s")
    out = {"policy": args.policy, "pace_schedule": args.pace_schedule, "seeds": seeds, "paces": args.paces, "wall_time_s": wall,
           "rows": [r.to_dict() for r in rows]}
    if args.json is not None:
        write_json(args.json, out)
    return {**out, "table": text}


if __name__ == "__main__":
    main()
