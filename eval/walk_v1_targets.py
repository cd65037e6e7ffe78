"""Issue 14's targets: a TulipWalk-v1 policy against the gait controller at its best setting.

    python eval/walk_v1_targets.py --policy policies/TulipWalk-v1 --json out/walk_v1_targets.json
    python eval/walk_v1_targets.py --policy runs/m14/res_s0 --cases forward_0.3 push_front_40N
    python eval/walk_v1_targets.py                     # the controller alone (configs/ppo.yaml's kwargs)
    python eval/walk_v1_targets.py --policy runs/m14/res_s1 --policy-only --seeds 2000-2019   # selection
    python eval/walk_v1_targets.py --policy policies/TulipWalk-v1 --cases push_front_40N --push-phases 5
    python eval/walk_v1_targets.py --policy policies/TulipWalk-v1 --cases push_front_40N --push-forces 20 30 35
    python eval/walk_v1_targets.py --policy policies/TulipWalk-v1 --cases rough_1.5cm --rough-amplitudes 0.003 0.006 0.01

Held-out seeds 1000-1019 by default (training draws from seeds 0-255 and their streams). Each
case runs its seeds side by side in one vector env; the controller runs at every candidate
command and is reported at its best (``tulip_gym.joystick_audit``). The table: case, figure,
target, the policy's value and verdict (MISSED by how much), the controller's best command and
value. Exit status 0 either way: a missed target is a result, not an error.

``--push-phases N`` also runs the push cases with the push started at N points over one
stride (``tulip_gym.joystick_audit.push_phase_sweep``: the judged start is one gait phase for
every seed), the controller at its best command for the judged start; a diagnostic table
after the targets, not a target. ``--push-forces F ...`` runs them with the push's magnitude set
to each F [N] (``push_force_sweep``: its direction, start and duration kept), another table;
``--rough-amplitudes A ...`` the rough case on its field with the heights scaled to +-A [m]
(``rough_amplitude_sweep``).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import tulip_gym  # noqa: F401  (registers the environments)
from tulip_gym.audit import parse_seeds, write_json
from tulip_gym.joystick_audit import (ENV_ID, check_levels, compare_all, phase_report, push_force_sweep, push_phase_sweep, report,
                                     rough_amplitude_sweep, select, sweep_report)
from tulip_gym.rl.evaluation import policy_or_config
from tulip_gym.robot.terrain import Terrain

__all__ = ["main"]

HELD_OUT_SEEDS = "1000-1019"
CONFIG = Path(__file__).resolve().parents[1] / "configs" / "ppo.yaml"


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--policy", default=None, help="run folder, model .zip or exported policy (default: none, the "
                                                   "controller alone with configs/ppo.yaml's TulipWalk-v1 kwargs)")
    ap.add_argument("--cases", nargs="+", default=None, metavar="NAME", help="cases to run (default: all)")
    ap.add_argument("--seeds", default=HELD_OUT_SEEDS, help="seeds, e.g. 1000-1019 (default, held out)")
    ap.add_argument("--json", type=Path, default=None, help="write the results here")
    ap.add_argument("--nthread", type=int, default=None, help="threads per vector env (default: the cores)")
    ap.add_argument("--policy-only", action="store_true",
                    help="skip the controller (e.g. to pick among policies on validation seeds 2000-2019)")
    ap.add_argument("--push-phases", type=int, default=0, metavar="N",
                    help="also run the push cases with the push started at N points over one stride (default 0: no)")
    ap.add_argument("--push-forces", type=float, nargs="+", default=None, metavar="F",
                    help="also run the push cases with the push's magnitude at each F [N] (its direction and start kept)")
    ap.add_argument("--rough-amplitudes", type=float, nargs="+", default=None, metavar="A",
                    help="also run the rough case on its field with vertex heights within +-A [m] (at most 0.015)")
    args = ap.parse_args(argv)
    if args.push_phases < 0:
        ap.error(f"--push-phases must be >= 0, got {args.push_phases}")
    try:
        if args.push_forces is not None:
            check_levels(args.push_forces, "push forces [N]")
        if args.rough_amplitudes is not None:
            for a in check_levels(args.rough_amplitudes, "rough amplitudes [m]"):
                Terrain("rough", amplitude=a)
        seeds = parse_seeds(args.seeds)
        cases = select(args.cases)
    except ValueError as exc:
        ap.error(str(exc))
    try:
        policy, kwargs = policy_or_config(ENV_ID, args.policy, CONFIG)
    except ValueError as exc:
        ap.error(str(exc))
    if args.policy_only and policy is None:
        ap.error("--policy-only needs --policy")
    start = time.perf_counter()
    results = compare_all(cases, seeds, policy, kwargs, nthread=args.nthread,
                          progress=lambda line: print(line, flush=True), controller=not args.policy_only)
    sweeps = []
    if args.push_phases:
        sweeps = push_phase_sweep(results, seeds, policy, kwargs, phases=args.push_phases, nthread=args.nthread,
                                  progress=lambda line: print(line, flush=True))
    forces = []
    if args.push_forces:
        forces = push_force_sweep(results, seeds, policy, kwargs, args.push_forces, nthread=args.nthread,
                                  progress=lambda line: print(line, flush=True))
    roughs = []
    if args.rough_amplitudes:
        roughs = rough_amplitude_sweep(results, seeds, policy, kwargs, args.rough_amplitudes, nthread=args.nthread,
                                       progress=lambda line: print(line, flush=True))
    wall = time.perf_counter() - start
    text = (report(results, args.policy or "controller alone", seeds) + phase_report(sweeps, len(seeds))
            + sweep_report(forces, len(seeds)) + sweep_report(roughs, len(seeds)))
    print("\n" + text)
    print(f"wall time {wall:.1f} s")
    out = {"policy": args.policy, "seeds": seeds, "wall_time_s": wall, "cases": [r.to_dict() for r in results],
           "push_phase_sweep": [s.to_dict() for s in sweeps], "push_force_sweep": [s.to_dict() for s in forces],
           "rough_amplitude_sweep": [s.to_dict() for s in roughs]}
    if args.json is not None:
        write_json(args.json, out)
    return {**out, "results": results, "table": text}


if __name__ == "__main__":
    main()
