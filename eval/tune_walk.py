"""Search the gait controller's parameters (``tulip_gym.tuning``): a diagonal evolution
strategy over ``SEARCH_SPACE``, each candidate scored on the vector env from MuJoCo state.

    python eval/tune_walk.py --generations 30 --out out/tune_walk.json
    python eval/tune_walk.py --start out/tune_walk.json --push 30,0 --push=-30,0 --push 0,30 --push=0,-30

Prints each generation's best and mean score and writes the best parameters (JSON: the
searched fields, the objective, the score) to ``--out`` after every generation, so an
interrupted search keeps its best.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import time
from functools import partial
from pathlib import Path

from tulip_gym.tuning import SEARCH_SPACE, DiagonalES, WalkObjective, evaluate, table_start


def _force(text: str) -> tuple[float, float]:
    try:
        fx, fy = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"a push is FX,FY in N, got {text!r}") from None
    return fx, fy


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--generations", type=int, default=20)
    ap.add_argument("--popsize", type=int, default=16)
    ap.add_argument("--sigma", type=float, default=0.15, help="initial step, in units of each parameter's range")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--speeds", type=float, nargs="+", default=list(WalkObjective.speeds))
    ap.add_argument("--seeds", type=int, nargs="+", default=list(WalkObjective.seeds), help="episode seeds")
    ap.add_argument("--duration", type=float, default=WalkObjective.duration)
    ap.add_argument("--push", type=_force, action="append", default=[], metavar="FX,FY",
                    help="rows pushed by (FX, FY) N for 0.1 s (repeat; a negative one as --push=-30,0)")
    ap.add_argument("--zmp-weight", type=float, default=0.0, help="score lost per cm of ZMP RMS error")
    ap.add_argument("--start", type=Path, help="a previous --out JSON to start from (default: the table's values)")
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("out/tune_walk.json"))
    args = ap.parse_args(argv)
    start = table_start()
    if args.start:
        start.update(json.loads(args.start.read_text())["params"])
    objective = WalkObjective(speeds=tuple(args.speeds), seeds=tuple(args.seeds), duration=args.duration,
                              pushes=tuple(args.push), zmp_weight=args.zmp_weight)
    es = DiagonalES(SEARCH_SPACE, start, sigma=args.sigma, popsize=args.popsize, seed=args.seed)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with mp.get_context("fork").Pool(args.processes) as pool:
        for g in range(args.generations):
            t0 = time.time()
            pts = es.ask()
            values = pool.map(partial(evaluate, objective=objective), [es.point(u) for u in pts])
            es.tell(pts, values)
            finite = [v for v in values if v > -1e9]
            print(f"gen {g:3d}: best {max(values):+.3f} mean {sum(finite) / max(len(finite), 1):+.3f} "
                  f"(mean point {values[0]:+.3f}) best so far {es.best[0]:+.3f} sigma {es.sigma:.3f} "
                  f"{time.time() - t0:.0f} s", flush=True)
            result = {"score": es.best[0], "params": es.best[1], "objective": {
                "speeds": objective.speeds, "seeds": objective.seeds, "duration": objective.duration,
                "pushes": objective.pushes, "zmp_weight": objective.zmp_weight}, "generation": g}
            args.out.write_text(json.dumps(result, indent=1))
    print(json.dumps(result["params"], indent=1))
    return result


if __name__ == "__main__":
    main()
