"""Fuzz every Tulip env: random and saturated actions, hard pushes, outside forces.

    python bench/fuzz.py                       # 300k steps over all envs, 2 worker processes
    python bench/fuzz.py --steps 20000 --workers 1

Each episode draws its env (every registered id, in turn), its constructor arguments
(residual or absolute actions, the env's own random pushes of 0-300 N, the get-up routine's
pace entry, walk commands of 0-1.2 m/s) and one action mode: uniform random, saturated
(every entry at -1 or +1, flipped at random), sticky random (held for 1-20 steps), or zero.
On top, the fuzzer itself writes forces of up to 300 N and torques of up to 20 N m into the
torso's ``xfrc_applied`` for random stretches of time, as a user's own robustness test would,
and in 5 % of the episodes a non-physical 1e30 N force at a random step (a crafted input that
makes MuJoCo's accelerations blow up), which the env must flag as a divergence.

It counts, and prints at the end:

* ``exceptions``: any exception out of ``reset`` or ``step`` (must be 0);
* ``non-finite``: observations or rewards with NaN or inf (must be 0);
* ``diverged``: episodes the env ended with ``info["diverged"]`` (allowed: that is the flag),
  and ``blow-ups not flagged``: injected 1e30 N steps that did not end the episode with the
  flag (must be 0);
* ``unflagged resets``: the simulation time went backwards within an episode without the
  flag (a MuJoCo auto-reset the env missed; must be 0);
* falls, time-outs, other ends (a get-up's success) and steps whose IK targets were
  clamped, for information.

The exit code is 1 when a must-be-0 count is not 0. Not part of the test run (minutes).
"""

from __future__ import annotations

import argparse
import collections
import multiprocessing as mp
import sys
import time
import traceback
import warnings
from typing import Any

import gymnasium as gym
import numpy as np

import tulip_gym
from tulip_gym.control.walk import COMMAND_RANGE

MAX_PUSH = 300.0  #: N, the env's own pushes and the fuzzer's forces
MAX_TORQUE = 20.0  #: N m, the fuzzer's torques on the torso
MODES = ("uniform", "saturated", "sticky", "zero")
BLOW_UP = 1e30  #: N, the crafted force of the blow-up episodes
BLOW_UP_SHARE = 0.05


def _env_kwargs(env_id: str, rng: np.random.Generator) -> dict[str, Any]:
    kwargs: dict[str, Any] = {"residual": bool(rng.random() < 0.75)}
    if rng.random() < 0.6:
        kwargs.update(push_force=float(rng.uniform(0, MAX_PUSH)),
                      push_interval=(0.2, float(rng.uniform(0.2, 3.0))),
                      push_duration=float(rng.uniform(0.02, 0.3)))
    if env_id.startswith("TulipGetUp") and kwargs["residual"] and rng.random() < 0.5:
        kwargs["tempo_range"] = (0.5, 2.0)
    if env_id.startswith("TulipWalk"):
        (vx, vy, yaw) = COMMAND_RANGE
        kwargs["command"] = (float(rng.uniform(*vx)), float(rng.uniform(*vy)), float(rng.uniform(*yaw)))
    return kwargs


class _Actions:
    """One episode's action stream."""

    def __init__(self, mode: str, shape: tuple[int, ...], rng: np.random.Generator) -> None:
        self.mode, self.shape, self.rng = mode, shape, rng
        self.held = np.zeros(shape, dtype=np.float32)
        self.left = 0

    def __call__(self) -> np.ndarray:
        rng = self.rng
        if self.mode == "zero":
            return np.zeros(self.shape, dtype=np.float32)
        if self.mode == "uniform":
            return rng.uniform(-1, 1, self.shape).astype(np.float32)
        if self.left <= 0:
            self.left = int(rng.integers(1, 21))
            self.held = (rng.choice([-1.0, 1.0], self.shape) if self.mode == "saturated"
                         else rng.uniform(-1, 1, self.shape)).astype(np.float32)
        self.left -= 1
        return self.held


def _outside_force(base: Any, rng: np.random.Generator, state: dict[str, Any]) -> None:
    """Switch a random torso wrench on or off, as a user's test harness would."""
    xfrc = base.data.xfrc_applied[base.robot.torso_id]
    if state["on"] and rng.random() < 0.2:
        xfrc[:] -= state["wrench"]
        state["on"] = False
    elif not state["on"] and rng.random() < 0.05:
        direction = rng.normal(size=3)
        axis = rng.normal(size=3)
        state["wrench"] = np.concatenate([
            rng.uniform(0, MAX_PUSH) * direction / np.linalg.norm(direction),
            rng.uniform(0, MAX_TORQUE) * axis / np.linalg.norm(axis)])
        xfrc[:] += state["wrench"]
        state["on"] = True


def fuzz(steps: int, seed: int, worker: int = 0) -> collections.Counter:
    """Run episodes until ``steps`` env steps are done; return the counts."""
    rng = np.random.default_rng([seed, worker])
    ids = list(tulip_gym.ENV_IDS)
    counts: collections.Counter = collections.Counter()
    episode = 0
    while counts["steps"] < steps:
        env_id = ids[(episode + worker) % len(ids)]
        kwargs = _env_kwargs(env_id, rng)
        mode = MODES[int(rng.integers(len(MODES)))]
        episode += 1
        counts["episodes"] += 1
        counts[f"mode {mode}"] += 1
        try:
            env = gym.make(env_id, **kwargs)
        except Exception as exc:
            counts["exceptions"] += 1
            counts[f"exception in make {env_id} {kwargs}: {exc!r}"] += 1
            continue
        base = env.unwrapped
        actions = _Actions(mode, env.action_space.shape, rng)
        force = {"on": False, "wrench": np.zeros(6)}
        blow_up_at = int(rng.integers(1, 200)) if rng.random() < BLOW_UP_SHARE else -1
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # the divergence warning: counted from info
                obs, _ = env.reset(seed=int(rng.integers(2**31)))
                t_prev = base.data.time
                k = 0
                while True:
                    k += 1
                    _outside_force(base, rng, force)
                    if k == blow_up_at:
                        base.data.xfrc_applied[base.robot.torso_id, :3] = BLOW_UP
                        counts["blow-ups"] += 1
                    obs, reward, terminated, truncated, info = env.step(actions())
                    if k == blow_up_at and not (terminated and info["diverged"]):
                        counts["blow-ups not flagged"] += 1
                    counts["steps"] += 1
                    counts["ik clamped steps"] += bool(info.get("ik_clamped", False))
                    if not (np.all(np.isfinite(obs)) and np.isfinite(reward)):
                        counts["non-finite"] += 1
                    if info["diverged"]:
                        counts["diverged"] += 1
                    elif base.data.time < t_prev:
                        counts["unflagged resets"] += 1
                    t_prev = base.data.time
                    if terminated or truncated:
                        if info["diverged"]:
                            pass
                        elif terminated:
                            counts["falls" if info.get("fallen") else "other ends"] += 1
                        else:
                            counts["truncated"] += 1
                        break
        except Exception as exc:
            counts["exceptions"] += 1
            counts[f"exception {env_id} {type(exc).__name__}: {exc}"] += 1
            traceback.print_exc()
        finally:
            env.close()
    return counts


def _worker(args: tuple[int, int, int]) -> collections.Counter:
    return fuzz(*args)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=300_000, help="env steps in all")
    p.add_argument("--workers", type=int, default=2, help="processes")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    if args.steps < 1 or args.workers < 1:
        p.error("--steps and --workers must be >= 1")
    t0 = time.perf_counter()
    jobs = [(-(-args.steps // args.workers), args.seed, w) for w in range(args.workers)]
    if args.workers == 1:
        parts = [_worker(jobs[0])]
    else:
        with mp.get_context("forkserver").Pool(args.workers) as pool:
            parts = pool.map(_worker, jobs)
    total: collections.Counter = sum(parts, collections.Counter())
    wall = time.perf_counter() - t0
    print(f"envs: {', '.join(tulip_gym.ENV_IDS)}; pushes up to {MAX_PUSH:.0f} N, outside torques up "
          f"to {MAX_TORQUE:.0f} N m")
    print(f"steps: {total['steps']} in {total['episodes']} episodes ({wall:.0f} s, {args.workers} workers)")
    for key in ("exceptions", "non-finite", "unflagged resets", "blow-ups not flagged"):
        print(f"{key}: {total[key]} (must be 0)")
    print(f"diverged (flagged, episode ended): {total['diverged']}, of which injected 1e30 N "
          f"blow-ups: {total['blow-ups']}")
    print(f"falls: {total['falls']}, time-outs: {total['truncated']}, other ends (get-up success): "
          f"{total['other ends']}, "
          f"ik clamped steps: {total['ik clamped steps']}")
    print("action modes: " + ", ".join(f"{m} {total['mode ' + m]}" for m in MODES))
    for key, n in sorted(total.items()):
        if key.startswith("exception "):
            print(f"  {n} x {key}")
    bad = (total["exceptions"] + total["non-finite"] + total["unflagged resets"]
           + total["blow-ups not flagged"])
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
