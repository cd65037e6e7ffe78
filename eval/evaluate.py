"""Evaluate the scripted baseline and learned policies on the same seeds (= ``tulip-eval``).

    python eval/evaluate.py --env TulipStand --episodes 20 --out out/eval_stand
    python eval/evaluate.py --policy runs/TulipWalk-v0__0__... --scratch-policy out/export_scratch \
        --episodes 20 --out out/eval_walk --rerun out/walk.rrd
    python eval/evaluate.py --env TulipStand --env-kwargs '{"push_force": 30}' --out out/push30

The command line is :func:`tulip_gym.rl.cli.eval_main`; the evaluation, its outputs and the
checks of env kwargs against a policy: :mod:`tulip_gym.rl.evaluation`.
"""

import sys

from tulip_gym.rl.cli import eval_main as main

if __name__ == "__main__":
    sys.exit(main())
