"""Reproduce the README's results tables from the policies shipped in ``policies/``.

Each table is one ``eval/evaluate.py`` run (:func:`tulip_gym.rl.cli.eval_main`): the scripted
baseline and the shipped policy on the same held-out seeds, 1000..1019, never used in
training, which drew seeds from 0..:

    python eval/reproduce.py                 # all tables, into out/results/
    python eval/reproduce.py --episodes 5    # quicker, fewer seeds
    python eval/reproduce.py --force         # replace tables written before

The policies run from their ONNX export (``policies/<env>/policy.onnx``), which loads no
pickled code, so no ``--trust`` is needed.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--out", type=Path, default=Path("out/results"))
    parser.add_argument("--only", choices=sorted(TABLES), nargs="*", help="a subset of the tables")
    parser.add_argument("--force", action="store_true", help="replace tables already in --out")
    args = parser.parse_args(argv)
    names = args.only or list(TABLES)
    for name in names:  # all checks before the first table, so a refusal leaves no partial set
        policy = POLICIES / TABLES[name][0]
        if not policy.is_dir():
            parser.error(f"shipped policy {policy} is missing")
        out = args.out / name
        if not args.force and out.is_dir() and any(out.iterdir()):
            parser.error(f"{out} already holds a table; pass --force to replace it or --out elsewhere")
    for name in names:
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
