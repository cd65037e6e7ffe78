"""Benchmark: TulipStand-v0 against Gymnasium's Humanoid-v5, measured in one run.

Prints, for each env: env steps per second, simulated seconds per wall second, and the
cost of one env step over the cost of the raw ``mj_step`` calls it contains (the env
overhead: actions, observation, reward, PID bookkeeping). Both envs get uniformly random
actions, are reset when an episode ends, and are timed after a warm-up, interleaved in
rounds so that machine noise hits both alike. The raw physics time replays the states the
env visited (same seeds and actions) through bare ``mj_step(model, data, nstep=frame_skip)``.

    python bench/env_throughput.py [--steps 5000] [--rounds 3]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import mujoco
import numpy as np

import tulip_gym  # noqa: F401  (registers TulipStand-v0)


def time_env(env: gym.Env, steps: int, seed: int) -> float:
    """Wall seconds for ``steps`` env steps under random actions (resets included)."""
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    actions = rng.uniform(low, high, size=(steps, *env.action_space.shape)).astype(np.float32)
    start = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return time.perf_counter() - start


def record_states(env: gym.Env, steps: int, seed: int) -> list[tuple[np.ndarray, ...]]:
    """The physics state and controls before each env step of the same random run."""
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    actions = rng.uniform(low, high, size=(steps, *env.action_space.shape)).astype(np.float32)
    d = env.unwrapped.data
    states = []
    for a in actions:
        before = (d.qpos.copy(), d.qvel.copy(), d.act.copy())
        _, _, term, trunc, _ = env.step(a)
        states.append((*before, d.ctrl.copy()))
        if term or trunc:
            env.reset()
    return states


def time_raw_physics(env: gym.Env, states: list[tuple[np.ndarray, ...]]) -> float:
    """Wall seconds for the ``mj_step`` calls alone, replayed from the recorded states."""
    u = env.unwrapped
    model, data = u.model, mujoco.MjData(u.model)
    total = 0.0
    for qpos, qvel, act, ctrl in states:
        data.qpos[:], data.qvel[:], data.act[:], data.ctrl[:] = qpos, qvel, act, ctrl
        start = time.perf_counter()
        mujoco.mj_step(model, data, nstep=u.frame_skip)
        total += time.perf_counter() - start
    return total


def main(argv: list[str] | None = None) -> dict[str, dict[str, float]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000, help="env steps per round")
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args(argv)
    envs = {"TulipStand-v0": gym.make("TulipStand-v0"), "Humanoid-v5": gym.make("Humanoid-v5")}
    for env in envs.values():  # warm-up
        time_env(env, 200, seed=0)
    wall = {k: [] for k in envs}
    raw = {k: [] for k in envs}
    for r in range(args.rounds):
        for name, env in envs.items():
            wall[name].append(time_env(env, args.steps, seed=r))
            raw[name].append(time_raw_physics(env, record_states(env, args.steps, seed=r)))
    results: dict[str, dict[str, float]] = {}
    print(f"{'env':<15} {'dt [s]':>8} {'steps/s':>10} {'sim s / wall s':>15} {'env / raw mj_step':>18}")
    for name, env in envs.items():
        w, p = float(np.median(wall[name])), float(np.median(raw[name]))
        dt = env.unwrapped.dt
        res = {"dt": dt, "steps_per_s": args.steps / w, "sim_per_wall": args.steps * dt / w,
               "overhead": w / p}
        results[name] = res
        print(f"{name:<15} {dt:>8.4f} {res['steps_per_s']:>10.0f} {res['sim_per_wall']:>15.1f} "
              f"{res['overhead']:>17.2f}x")
    t, h = results["TulipStand-v0"], results["Humanoid-v5"]
    print(f"\nTulip / Humanoid-v5 simulated seconds per wall second: {t['sim_per_wall'] / h['sim_per_wall']:.2f} "
          f"(target >= 1)")
    print(f"Tulip env step / raw physics: {t['overhead']:.2f}x (target <= 1.3x)")
    return results


if __name__ == "__main__":
    main()
