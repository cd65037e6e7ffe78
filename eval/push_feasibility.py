"""Is there a way out of issue 14's pushes? A sampled residual over the walk, against the walk alone.

    python eval/push_feasibility.py --seeds 2000-2003                       # the gait controller
    python eval/push_feasibility.py --policy policies/TulipWalk-v1 --seeds 2000-2003 --cases push_front_40N
    python eval/push_feasibility.py --policy policies/TulipWalk-v1 --json out/push_feasibility.json

For each push case and seed: the base (the gait controller at the case's command, or the
policy with its training kwargs under the case's, as in ``eval/walk_v1_targets.py``) alone
through the push, and the base with a residual found by predictive sampling on copies of the
env over ``--window`` seconds from the push's start, the base alone after it
(``tulip_gym.push_sampling``); both judged from MuJoCo state to the case's end. A diagnostic: an
upper bound on what a residual in the policy's action space can do with the simulator's full
state, not a controller and not a target. Each sampled run takes 0.5-1 min on two cores.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import tulip_gym  # noqa: F401  (registers the environments)
from tulip_gym.audit import case_env_kwargs, parse_seeds, write_json
from tulip_gym.joystick_audit import ENV_ID, ISSUE14_CASES, select
from tulip_gym.push_sampling import SamplerSettings, pushed_walks, recover, run_base
from tulip_gym.rl.evaluation import policy_or_config

__all__ = ["main"]

HELD_OUT_SEEDS = "1000-1019"
CONFIG = Path(__file__).resolve().parents[1] / "configs" / "ppo.yaml"
PUSH_CASES = tuple(cc.case.name for cc in ISSUE14_CASES if cc.case.push is not None)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--policy", default=None, help="run folder, model .zip or exported policy (default: none, the "
                                                   "gait controller with configs/ppo.yaml's TulipWalk-v1 kwargs)")
    ap.add_argument("--cases", nargs="+", default=list(PUSH_CASES), metavar="NAME",
                    help=f"push cases (default: {' '.join(PUSH_CASES)})")
    ap.add_argument("--seeds", default=HELD_OUT_SEEDS, help="seeds, e.g. 1000-1019 (default, held out)")
    ap.add_argument("--window", type=float, default=0.6, help="residual window from the push's start [s] (0.6)")
    ap.add_argument("--workers", type=int, default=2, help="processes for the rollouts (2)")
    ap.add_argument("--samples", type=int, default=SamplerSettings.samples, help="rollouts per replanning")
    ap.add_argument("--sigma", type=float, default=SamplerSettings.sigma, help="knot noise (action units)")
    ap.add_argument("--plan-steps", type=int, default=SamplerSettings.plan_steps, help="control steps per plan")
    ap.add_argument("--tail-steps", type=int, default=SamplerSettings.tail_steps,
                    help="control steps of the base alone after each rollout's plan")
    ap.add_argument("--action-scale", type=float, default=None, metavar="RAD",
                    help="the residual's joint scale [rad per action unit] for the gait controller (default: "
                         "configs/ppo.yaml's, the policy's action space); not with --policy")
    ap.add_argument("--json", type=Path, default=None, help="write the results here")
    args = ap.parse_args(argv)
    try:
        seeds = parse_seeds(args.seeds)
        cases = select(args.cases)
        settings = SamplerSettings(samples=args.samples, sigma=args.sigma, plan_steps=args.plan_steps,
                                   tail_steps=args.tail_steps)
        policy, kwargs = policy_or_config(ENV_ID, args.policy, CONFIG)
    except ValueError as exc:
        ap.error(str(exc))
    if args.workers < 1 or not args.window > 0:
        ap.error(f"--workers must be >= 1 and --window > 0, got {args.workers}, {args.window}")
    if args.action_scale is not None:
        if policy is not None:
            ap.error("--action-scale is for the gait controller; a policy keeps its own action space")
        if not args.action_scale > 0:
            ap.error(f"--action-scale must be > 0, got {args.action_scale}")
        kwargs = {**kwargs, "action_scale": args.action_scale}
    no_push = [cc.case.name for cc in cases if cc.case.push is None]
    if no_push:
        ap.error(f"cases without a push: {no_push}; the push cases are {list(PUSH_CASES)}")
    base = None if policy is None else (lambda obs: np.asarray(policy(np.asarray(obs)[None]))[0])
    who = args.policy or "gait controller"
    rows, out_cases = [], []
    start = time.perf_counter()
    for cc in cases:
        case = cc.case
        env_kwargs = case_env_kwargs(case, base_kwargs=kwargs if policy is not None else {**kwargs, "residual": True})
        if policy is not None and hasattr(policy, "check_env"):
            probe = gym.make(ENV_ID, **env_kwargs)
            policy.check_env(probe)
            probe.close()

        def make_env(kw: dict[str, Any] = env_kwargs) -> Any:
            return gym.make(ENV_ID, **kw).unwrapped

        per_seed = []
        for seed in seeds:
            alone = run_base(pushed_walks(make_env, base, case.push, [seed])[0], case.duration)
            t0 = time.perf_counter()
            sampled = recover(pushed_walks(make_env, base, case.push, [seed])[0], args.window, case.duration,
                              settings, seed=seed, workers=args.workers)
            per_seed.append({"seed": seed, "alone": alone.survived, "alone_fall_time": alone.fall_time,
                             "sampled": sampled.survived, "sampled_fall_time": sampled.fall_time,
                             "residual_rms": float(np.sqrt(np.mean((sampled.actions - sampled.base_actions) ** 2)))
                             if len(sampled.actions) else float("nan")})
            print(f"{case.name} seed {seed}: alone {'survives' if alone.survived else 'falls'}, with the sampled "
                  f"residual {'survives' if sampled.survived else 'falls'} ({time.perf_counter() - t0:.0f} s)",
                  flush=True)
        n_alone = sum(r["alone"] for r in per_seed)
        n_sampled = sum(r["sampled"] for r in per_seed)
        rows.append(f"| {case.name} | {n_alone}/{len(seeds)} | {n_sampled}/{len(seeds)} |")
        out_cases.append({"case": case.name, "command": list(case.schedule[0][1]), "seeds": per_seed,
                          "alone_survivors": n_alone, "sampled_survivors": n_sampled})
    wall = time.perf_counter() - start
    text = "\n".join([f"{who}, seeds {args.seeds}, window {args.window} s, action scale {kwargs.get('action_scale')} rad:", "",
                      "| case | the base alone | with a sampled residual |", "|---|---|---|", *rows])
    print("\n" + text)
    print(f"wall time {wall:.1f} s")
    out = {"policy": args.policy, "seeds": seeds, "window_s": args.window, "action_scale": kwargs.get("action_scale"), "settings": asdict(settings),
           "wall_time_s": wall, "cases": out_cases}
    if args.json is not None:
        write_json(args.json, out)
    return {**out, "table": text}


if __name__ == "__main__":
    main()
