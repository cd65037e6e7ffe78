"""Reproduce the README's results tables from the policies shipped in ``policies/``.

Each table is one ``eval/evaluate.py`` run (the scripted baseline and the shipped policy on
the same held-out seeds, 1000..1019, never used in training, which drew seeds from 0..):

    python eval/reproduce.py                 # all tables, into out/results/
    python eval/reproduce.py --episodes 5    # quicker, fewer seeds
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

if __package__ in (None, ""):  # run as ``python eval/reproduce.py``
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from eval import evaluate

ROOT = Path(__file__).resolve().parents[1]
POLICIES = ROOT / "policies"
HELD_OUT_SEED = 1000

#: name -> (shipped policy folder, env kwargs applied to the baseline and the policy alike;
#: they override the training settings, so every table names its pushes)
TABLES: dict[str, tuple[str, dict]] = {
    "walk_0694": ("TulipWalk-v0", {"command_speed": 0.694, "push_force": 0.0}),
    "walk_0694_push10": ("TulipWalk-v0", {"command_speed": 0.694, "push_force": 10.0}),
    "getup": ("TulipGetUp-v0", {}),
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--out", type=Path, default=Path("out/results"))
    parser.add_argument("--only", choices=sorted(TABLES), nargs="*", help="a subset of the tables")
    args = parser.parse_args(argv)
    for name in args.only or TABLES:
        folder, kwargs = TABLES[name]
        policy = POLICIES / folder
        if not policy.is_dir():
            parser.error(f"shipped policy {policy} is missing")
        print(f"== {name}: {folder} with {kwargs}")
        code = evaluate.main(["--policy", str(policy), "--episodes", str(args.episodes),
                              "--seed", str(HELD_OUT_SEED), "--env-kwargs", json.dumps(kwargs),
                              "--out", str(args.out / name), "--no-progress"])
        if code:
            return code
    return 0


if __name__ == "__main__":
    sys.exit(main())
