"""Search the sensing get-up routine's tuck-and-rock (``tulip_gym.getup_tuning``): a diagonal
evolution strategy over states 2-5's angles and the moves' durations, each candidate scored
on every model of ``SEARCH_CASES`` (nominal, torso and whole-body mass +-15 %, friction
0.5x / 1.25x) from MuJoCo state.

    python eval/tune_getup.py --generations 10 --out out/tune_getup.json
    python eval/tune_getup.py --start table --generations 5     # from params.GETUP_SENSING_*
    python eval/tune_getup.py --part roll --generations 5 --processes 2   # the roll, from face up / the sides
    python eval/tune_getup.py --part roll --randomized --roll-horizon 7 --episode-seeds 3000 3001 3002
                                                     # the roll alone, face down within 7 s

The search that set ``params.GETUP_SENSING_*`` ran from the v0 routine (the default start):
3 generations with ``--no-guards`` (ES seed 0), then 1 guarded generation from that best (ES
seed 1), both on episode seed 1000 and the guarded one in TulipGetUp-v0's 7-state task (the
settle and roll states came after), then rounded to 1 deg / 0.01 s; then the roll (``--part
roll --generations 8 --processes 2 --sigma 0.1``, seed 3000) and last the thesis' states under
the training randomization (``--randomized --start table --starts prone supine
--episode-seeds 3000 ... 3011 --generations 8 --sigma 0.08``: generation 6's best).

Prints each generation's best and mean score (a case that stands scores 10 + a time bonus
below 1, so the integer part counts the cases that stand) and writes the best values to
``--out`` after every generation, so an interrupted search keeps its best.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import time
from functools import partial
from pathlib import Path

from tulip_gym.getup_tuning import (case_envs, roll_values, score_randomized, score_roll, score_routine, search_space,
                                    values_of)
from tulip_gym.rl.config import load_config
from tulip_gym.robot import params as P
from tulip_gym.tuning import DiagonalES

_ENVS: dict = {}
CONFIG = Path(__file__).resolve().parents[1] / "configs" / "ppo.yaml"


#: the starts each part is scored from: the thesis' states from prone, the roll from face up
#: and both sides (which fall onto the back first)
PART_STARTS = {"main": ("prone",), "roll": ("supine", "left_side", "right_side")}


def _score(values: dict[str, float], seeds: tuple[int, ...], guarded: bool,
           starts: tuple[str, ...]) -> tuple[float, dict]:
    if not _ENVS:  # one set of case envs per worker process
        _ENVS.update(case_envs(guarded=guarded, starts=starts))
    total, out = 0.0, {}
    for seed in seeds:
        score, results = score_routine(values, _ENVS, seed, guarded)
        total += score
        out.update({f"{n}@{seed}": (r.success, round(r.time_to_stand, 2)) for n, r in results.items()})
    return total, out


def start_values(start: str, part: str = "main") -> dict[str, float]:
    """``v0``: the TulipGetUp-v0 routine's; ``table``: the sensing routine's; else a previous
    ``--out`` JSON file's ``params``; of the thesis' states (``part`` main) or the roll."""
    if start == "v0":
        if part != "main":
            raise SystemExit("--start v0 has no roll (the v0 routine starts prone)")
        return values_of(P.GETUP_POSTURES.value, P.GETUP_STATE_DURATION.value, P.GETUP_IMPULSE_DURATION.value)
    table = roll_values() if part == "roll" else values_of(
        P.GETUP_SENSING_POSTURES.value, P.GETUP_SENSING_DURATION.value, P.GETUP_SENSING_IMPULSE_DURATION.value)
    if start == "table":
        return table
    path = Path(start)
    if not path.is_file():
        raise SystemExit(f"--start: {start!r} is neither v0, table nor a JSON file")
    given = json.loads(path.read_text())["params"]
    unknown = set(given) - set(table)
    if unknown:
        raise SystemExit(f"--start {start}: unknown searched values {sorted(unknown)}")
    return {**table, **{k: float(v) for k, v in given.items()}}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--generations", type=int, default=10)
    ap.add_argument("--popsize", type=int, default=12)
    ap.add_argument("--sigma", type=float, default=0.12, help="initial step, in units of each value's range")
    ap.add_argument("--seed", type=int, default=0, help="the evolution strategy's seed")
    ap.add_argument("--episode-seeds", type=int, nargs="+", default=[3000],
                    help="the episodes' seeds, each case run from each (held-out seeds: 1000-1019)")
    ap.add_argument("--starts", nargs="+", default=None, help="the starts scored (default: the part's)")
    ap.add_argument("--part", choices=sorted(PART_STARTS), default="main",
                    help="main: the thesis' states 2-5 from prone; roll: the roll from face up and the sides")
    ap.add_argument("--start", default=None, help="v0 (main's default), table (roll's default) or a previous --out JSON")
    ap.add_argument("--no-guards", action="store_true", help="the thesis' time-driven transitions (v0)")
    ap.add_argument("--randomized", action="store_true",
                    help="score under configs/ppo.yaml's TulipGetUp-v1 randomization (each episode seed its own "
                         "model) instead of the model cases")
    ap.add_argument("--roll-horizon", type=float, default=None,
                    help="with --part roll --randomized: score only the roll, the seeds face down within this "
                         "many seconds (getup_tuning.score_roll), instead of whole episodes")
    ap.add_argument("--processes", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("out/tune_getup.json"))
    args = ap.parse_args(argv)
    if args.generations < 1 or args.processes < 1:
        ap.error("--generations and --processes must be >= 1")
    if args.part == "roll" and args.no_guards:
        ap.error("the roll is part of the sensing routine: --part roll takes no --no-guards")
    start = start_values(args.start or ("v0" if args.part == "main" else "table"), args.part)
    es = DiagonalES(search_space(start), start, sigma=args.sigma, popsize=args.popsize, seed=args.seed)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    starts = tuple(args.starts or PART_STARTS[args.part])
    if args.roll_horizon is not None and not (args.randomized and args.part == "roll" and args.roll_horizon > 0):
        ap.error("--roll-horizon scores the roll under the randomization: it needs --randomized, --part roll "
                 "and a positive horizon [s]")
    if args.randomized:
        if args.no_guards:
            ap.error("--randomized scores the sensing routine (TulipGetUp-v1): no --no-guards")
        kwargs = dict(load_config(CONFIG, "TulipGetUp-v1").get("env_kwargs", {}))
        kwargs.pop("start", None)
        if args.roll_horizon is not None:
            score = partial(score_roll, seeds=tuple(args.episode_seeds), starts=starts, env_kwargs=kwargs,
                            horizon=args.roll_horizon)
        else:
            score = partial(score_randomized, seeds=tuple(args.episode_seeds), starts=starts, env_kwargs=kwargs)
    else:
        score = partial(_score, seeds=tuple(args.episode_seeds), guarded=not args.no_guards, starts=starts)
    best: dict = {"score": -1.0}
    with mp.get_context("fork").Pool(args.processes) as pool:
        for g in range(args.generations):
            t0 = time.time()
            pts = es.ask()
            scored = pool.map(score, [es.point(u) for u in pts])
            values = [s for s, _ in scored]
            es.tell(pts, values)
            i = max(range(len(values)), key=values.__getitem__)
            if values[i] > best["score"]:
                best = {"score": values[i], "cases": scored[i][1], "params": es.point(pts[i]), "generation": g,
                        "part": args.part, "starts": starts, "guarded": not args.no_guards,
                        "randomized": args.randomized,
                        "episode_seeds": args.episode_seeds}
                args.out.write_text(json.dumps(best, indent=1))
            print(f"gen {g:3d}: best {values[i]:.2f} mean {sum(values) / len(values):.2f} best so far "
                  f"{best['score']:.2f} sigma {es.sigma:.3f} {time.time() - t0:.0f} s", flush=True)
    print(json.dumps(best, indent=1))
    return best


if __name__ == "__main__":
    main()
