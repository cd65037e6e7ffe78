"""PPO training throughput on Tulip next to gymnasium's Humanoid-v5 (same PPO settings).

    python bench/ppo_throughput.py                       # TulipWalk-v0 (else TulipStand-v0)
    python bench/ppo_throughput.py --env TulipStand --n-envs 2 --rollouts 2 --repeats 2

For each vector env kind (dummy = same process, subproc = one process per env) it trains PPO
with the Tulip env's entry of ``configs/ppo.yaml`` (n_steps, batch_size, n_epochs, network,
VecNormalize) for ``rollouts`` rollouts on the Tulip env and on Humanoid-v5, alternating the
two ``repeats`` times (the machine is shared, so interleaving spreads load changes over both),
and prints steps/s (best of the repeats; wall time of ``learn``, rollouts and updates together),
the ratio Tulip / Humanoid (target >= 0.9) and which vector env is faster for Tulip.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import gymnasium as gym

import tulip_gym
from tulip_gym.rl.config import DEFAULT_CONFIG, apply_overrides, load_config, resolve_env_id
from tulip_gym.rl.errors import ConfigError
from tulip_gym.rl.factory import DEFAULT_VEC_ENV, VEC_ENVS, new_model, training_env

__all__ = ["main", "measure", "env_step_rate"]

REFERENCE_ENV = "Humanoid-v5"
TARGET_RATIO = 0.9


def measure(env_id: str, cfg: dict, n_envs: int, vec_env: str, timesteps: int, seed: int = 0) -> float:
    """PPO training steps per second (``learn`` wall time) with config entry ``cfg``: the envs,
    normalization and model that training builds (:mod:`tulip_gym.rl.factory`)."""
    venv = training_env(env_id, {**cfg, "n_envs": n_envs}, seed, vec_env)
    model = new_model(cfg, venv, seed)
    try:
        t0 = time.perf_counter()
        model.learn(timesteps, progress_bar=False)
        return model.num_timesteps / (time.perf_counter() - t0)
    finally:
        venv.close()


def env_step_rate(env_id: str, env_kwargs: dict, steps: int = 2000, seed: int = 0) -> float:
    """Raw single-env steps/s with random actions (no learning), for context."""
    env = gym.make(env_id, **env_kwargs)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(env.action_space.sample() * 0.1)
        if term or trunc:
            env.reset()
    rate = steps / (time.perf_counter() - t0)
    env.close()
    return rate


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bench/ppo_throughput.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="TulipWalk", help="Tulip env (falls back to TulipStand if absent)")
    p.add_argument("--config", default=str(DEFAULT_CONFIG))
    p.add_argument("--n-envs", type=int, default=2)
    p.add_argument("--rollouts", type=int, default=2, help="rollouts (+ updates) per measurement")
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--vec-envs", nargs="+", default=["dummy", "subproc"], choices=VEC_ENVS,
                   help="batch: the Tulip env's vector env (where it has one); Humanoid-v5 then runs "
                        "on dummy, its fastest here")
    p.add_argument("-p", "--param", action="append", default=[], help="PPO override, as in train/ppo.py")
    p.add_argument("--torch-threads", type=int, default=1, help="torch CPU threads (train/ppo.py's default)")
    args = p.parse_args(argv)
    import torch

    torch.set_num_threads(args.torch_threads)
    try:
        env_id = resolve_env_id(args.env)
    except ConfigError:
        env_id = resolve_env_id("TulipStand")
        print(f"note: {args.env} is not registered yet (registered: {tulip_gym.ENV_IDS}); "
              f"measuring {env_id} instead")
    cfg = apply_overrides(load_config(args.config, env_id), args.param)
    timesteps = args.rollouts * int(cfg["n_steps"]) * args.n_envs
    print(f"PPO settings from {Path(args.config).name}[{env_id}]: n_steps={cfg['n_steps']} "
          f"batch_size={cfg['batch_size']} n_epochs={cfg['n_epochs']} policy_kwargs={cfg['policy_kwargs']}")
    print(f"n_envs={args.n_envs}, {timesteps} timesteps per measurement, best of {args.repeats}")
    tulip_kwargs = dict(cfg.get("env_kwargs") or {})
    print(f"raw env steps/s (1 env, no learning): {env_id} {env_step_rate(env_id, tulip_kwargs):.0f}, "
          f"{REFERENCE_ENV} {env_step_rate(REFERENCE_ENV, {}):.0f}")
    ref_cfg = {**cfg, "env_kwargs": {}}
    rates: dict[tuple[str, str], list[float]] = {}
    for vec in args.vec_envs:
        for _ in range(args.repeats):
            rates.setdefault((env_id, vec), []).append(measure(env_id, cfg, args.n_envs, vec, timesteps))
            ref_vec = "dummy" if vec == "batch" else vec  # Humanoid-v5 has no batched vector env
            rates.setdefault((REFERENCE_ENV, vec), []).append(measure(REFERENCE_ENV, ref_cfg, args.n_envs, ref_vec,
                                                                      timesteps))
    best = {k: max(v) for k, v in rates.items()}
    print(f"\n| vec env | {env_id} steps/s | {REFERENCE_ENV} steps/s | ratio |")
    print("|---|---|---|---|")
    for vec in args.vec_envs:
        t, h = best[env_id, vec], best[REFERENCE_ENV, vec]
        ok = "ok" if t / h >= TARGET_RATIO else f"below {TARGET_RATIO}"
        print(f"| {vec} | {t:.0f} | {h:.0f} | {t / h:.2f} ({ok}) |")
    if len(args.vec_envs) > 1:
        fastest = max(args.vec_envs, key=lambda v: best[env_id, v])
        print(f"\nfaster vector env for {env_id} with {args.n_envs} envs: {fastest} "
              f"(train/ppo.py default: {DEFAULT_VEC_ENV})")
    print("all samples: " + ", ".join(f"{k[0]}/{k[1]}: {[round(x) for x in v]}" for k, v in rates.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
