"""Reproduce the README's results tables from the policies shipped in ``policies/``.

Each table is one ``eval/evaluate.py`` run (:func:`tulip_gym.rl.cli.eval_main`): the scripted
baseline and the shipped policy on the same held-out seeds, 1000..1019, never used in
training, which drew seeds from 0..:

    python eval/reproduce.py                 # all tables, into out/results/
    python eval/reproduce.py --episodes 5    # quicker, fewer seeds
    python eval/reproduce.py --force         # replace tables written before
    python eval/reproduce.py --only walk_v1 --cases forward_0.3 push_front_40N   # part of issue 14's
    python eval/reproduce.py --only getup_v1 --starts prone supine               # part of issue 15's

``walk_v1`` is issue 14's comparison (:mod:`tulip_gym.joystick_audit`): the shipped TulipWalk-v1
policy and the gait controller at its best command in every case, on the same held-out seeds,
judged from MuJoCo state (``table.md`` and ``results.json``; the same run as
``eval/walk_v1_targets.py --policy policies/TulipWalk-v1 --push-phases 5``: the push cases also
with the push started at five points over one stride, a diagnostic beside the judged start).

``getup_v1`` is issue 15's comparison (:mod:`tulip_gym.getup_audit`): the shipped
TulipGetUp-v1 policy, the sensing routine at its own pace and at its best constant pace (the
pace grid searched under the training randomization) from every start, under the training
randomization and the model changes (the same run as ``eval/getup_v1_targets.py --policy
policies/TulipGetUp-v1 --pace-cases randomized``).

The policies run from their ONNX export (``policies/<env>/policy.onnx``), which loads no
pickled code, so no ``--trust`` is needed.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from tulip_gym import getup_audit as GA
from tulip_gym import joystick_audit as JA
from tulip_gym.audit import write_json
from tulip_gym.policy import OnnxPolicy
from tulip_gym.rl.cli import eval_main

ROOT = Path(__file__).resolve().parents[1]
POLICIES = ROOT / "policies"
HELD_OUT_SEED = 1000

#: name -> (shipped policy folder, env kwargs applied to the baseline and the policy alike;
#: they override the training settings, so every table names its pushes)
TABLES: dict[str, tuple[str, dict]] = {
    "walk_0694": ("TulipWalk-v0", {"command": (0.694, 0.0, 0.0), "push_force": 0.0}),
    "walk_0694_push10": ("TulipWalk-v0", {"command": (0.694, 0.0, 0.0), "push_force": 10.0}),
    "getup": ("TulipGetUp-v0", {}),
}
#: name -> shipped policy folder of the issues' comparisons: walk_v1 is issue 14's (every case of
#: ``JA.ISSUE14_CASES``), getup_v1 issue 15's (every start of ``GA.STARTS``, every ``GETUP_CASES``)
COMPARISONS: dict[str, str] = {"walk_v1": "TulipWalk-v1", "getup_v1": "TulipGetUp-v1"}
#: walk_v1 also runs its push cases with the push started at this many points over one stride
#: (``JA.push_phase_sweep``: the judged start is one gait phase for every nominal seed)
PUSH_PHASES = 5
#: issue 15's cases: the model changes and the training randomization
GETUP_CASES: tuple[str, ...] = (*GA.MODEL_CASES, GA.RANDOMIZED)


def compare(folder: str, out: Path, episodes: int, cases: list[str] | None) -> None:
    """Issue 14's comparison of the shipped policy in ``folder`` with the controller at its best
    command, on seeds HELD_OUT_SEED..+episodes; writes ``out/table.md`` and ``out/results.json``."""
    policy = OnnxPolicy.load(POLICIES / folder)
    seeds = list(range(HELD_OUT_SEED, HELD_OUT_SEED + episodes))
    results = JA.compare_all(JA.select(cases), seeds, policy, policy.spec.env_kwargs,
                             progress=lambda line: print(line, flush=True))
    sweeps = JA.push_phase_sweep(results, seeds, policy, policy.spec.env_kwargs, phases=PUSH_PHASES,
                                 progress=lambda line: print(line, flush=True))
    text = JA.report(results, f"{folder} (shipped)", seeds) + JA.phase_report(sweeps, len(seeds))
    _write_comparison(out, text, {"policy": folder, "seeds": seeds, "cases": [r.to_dict() for r in results],
                                  "push_phase_sweep": [s.to_dict() for s in sweeps]})


def compare_getup(folder: str, out: Path, episodes: int, starts: list[str] | None) -> None:
    """Issue 15's comparison of the shipped policy in ``folder`` with the routine at its own
    and its best constant pace, on seeds HELD_OUT_SEED..+episodes; writes ``out/table.md`` and
    ``out/results.json``."""
    policy = OnnxPolicy.load(POLICIES / folder)
    seeds = list(range(HELD_OUT_SEED, HELD_OUT_SEED + episodes))
    rows = GA.compare(starts or list(GA.STARTS), GETUP_CASES, seeds, env_kwargs=policy.spec.env_kwargs,
                      policy=policy, pace_cases=(GA.RANDOMIZED,), progress=lambda line: print(line, flush=True))
    _write_comparison(out, GA.table(rows), {"policy": folder, "seeds": seeds, "rows": [r.to_dict() for r in rows]})


def _write_comparison(out: Path, table: str, results: dict) -> None:
    """Print a comparison's table and write it as ``out/table.md``, its results as ``out/results.json``."""
    print(table)
    out.mkdir(parents=True, exist_ok=True)
    (out / "table.md").write_text(table)
    write_json(out / "results.json", results)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--out", type=Path, default=Path("out/results"))
    parser.add_argument("--only", choices=sorted({**TABLES, **COMPARISONS}), nargs="*", help="a subset of the tables")
    parser.add_argument("--cases", nargs="+", default=None, metavar="NAME",
                        help="with walk_v1: only these of issue 14's cases (default: all)")
    parser.add_argument("--starts", nargs="+", choices=GA.STARTS, default=None,
                        help="with getup_v1: only these starts (default: all)")
    parser.add_argument("--force", action="store_true", help="replace tables already in --out")
    args = parser.parse_args(argv)
    names = args.only or [*TABLES, *COMPARISONS]
    #: comparison -> (its selection flag and value, what it runs, how)
    comparisons = {
        "walk_v1": ("--cases", args.cases, "issue 14's cases",
                    lambda folder, out: compare(folder, out, args.episodes, args.cases)),
        "getup_v1": ("--starts", args.starts, "issue 15's starts and cases",
                     lambda folder, out: compare_getup(folder, out, args.episodes, args.starts)),
    }
    for table, (flag, value, _, _) in comparisons.items():
        if value and table not in names:
            parser.error(f"{flag} selects {table}'s rows, which --only {' '.join(names)} does not run")
    try:
        JA.select(args.cases)
    except ValueError as exc:
        parser.error(str(exc))
    for name in names:  # all checks before the first table, so a refusal leaves no partial set
        policy = POLICIES / (TABLES[name][0] if name in TABLES else COMPARISONS[name])
        if not policy.is_dir():
            parser.error(f"shipped policy {policy} is missing")
        out = args.out / name
        if not args.force and out.is_dir() and any(out.iterdir()):
            parser.error(f"{out} already holds a table; pass --force to replace it or --out elsewhere")
    for name in names:
        if name in COMPARISONS:
            _, _, what, run = comparisons[name]
            print(f"== {name}: {COMPARISONS[name]}, {what}")
            run(COMPARISONS[name], args.out / name)
            continue
        folder, kwargs = TABLES[name]
        print(f"== {name}: {folder} with {kwargs}")
        code = eval_main(["--policy", str(POLICIES / folder), "--episodes", str(args.episodes),
                              "--seed", str(HELD_OUT_SEED), "--env-kwargs", json.dumps(kwargs),
                              "--out", str(args.out / name), "--no-progress", "--force"])
        if code:
            return code
    return 0


if __name__ == "__main__":
    sys.exit(main())
