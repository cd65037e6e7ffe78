"""Benchmark: the Tulip vector env against the single env and against raw Batch physics.

In one run, env steps per second (an env step = one control step of one robot) of

* ``single``: the single env ``gym.make(env_id)``, one step at a time;
* ``vector``: ``gym.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point",
  nthread=t)`` for each N of ``--sizes`` and t of ``--threads``;
* ``raw``: a bare ``mujoco.batch.Batch`` of the same N and threads, ``step(nstep=frame_skip)``
  with fixed controls (the standing pose's setpoints) from the standing start: the limit a
  vector env can reach on this machine, nothing but MuJoCo;

each under two action streams: ``zero`` (the baseline: every robot holds its pose, which is
exactly the raw run's fixed controls, so vector / raw is the env's own cost) and ``random``
(uniform in [-1, 1], as bench/env_throughput.py: the robots fall and are reset, so resets
and the push/fall paths are in the timing). It prints the table, the ratios the issue sets
targets for (vector N=64 on 2 threads vs the single env; vector vs raw Batch), and the
process's resident memory with the largest vector env alive.

The machine is shared: run it when nothing else is (``uptime``); a busy second core shows
as 2 threads no faster than 1.

    python bench/vector_throughput.py [--env TulipStand-v0] [--env-steps 16000]
                                      [--sizes 1 8 64 256] [--threads 1 2]
"""

from __future__ import annotations

import argparse
import gc
import time
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from mujoco.batch import Batch

import tulip_gym  # noqa: F401  (registers the envs)

__all__ = ["main", "time_single", "time_vector", "time_raw", "rss_mib"]

TARGET_VS_SINGLE = 4.0  #: issue 12: vector N=64, 2 threads >= 4x the single env
TARGET_VS_RAW = 0.75  #: issue 12: within 25 % of raw Batch physics
TARGET_RSS_MIB = 2048  #: issue 12: under 2 GB at N = 256


def rss_mib() -> float:
    """The process's resident set size now [MiB] (Linux /proc; else the peak from getrusage)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _actions(mode: str, shape: tuple[int, ...], steps: int, seed: int) -> np.ndarray:
    if mode == "zero":
        return np.zeros((steps, *shape), np.float32)
    return np.random.default_rng(seed).uniform(-1, 1, (steps, *shape)).astype(np.float32)


def time_single(env_id: str, mode: str, steps: int, seed: int = 0) -> float:
    """Env steps/s of the single env (resets included)."""
    env = gym.make(env_id)
    env.reset(seed=seed)
    actions = _actions(mode, env.action_space.shape, steps + 50, seed)
    for a in actions[:50]:  # warm-up
        if any(env.step(a)[2:4]):
            env.reset()
    start = time.perf_counter()
    for a in actions[50:]:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    rate = steps / (time.perf_counter() - start)
    env.close()
    return rate


def time_vector(env_id: str, n: int, nthread: int, mode: str, env_steps: int, seed: int = 0,
                keep: list[Any] | None = None) -> float:
    """Env steps/s of the vector env of ``n`` envs on ``nthread`` threads (autoresets
    included); ``keep``: a list to leave the env in (for a memory reading), else it is closed."""
    envs = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", nthread=nthread)
    envs.reset(seed=seed)
    steps = max(20, env_steps // n)
    actions = _actions(mode, envs.action_space.shape, steps + 5, seed)
    for a in actions[:5]:
        envs.step(a)
    start = time.perf_counter()
    for a in actions[5:]:
        envs.step(a)
    rate = steps * n / (time.perf_counter() - start)
    if keep is not None:
        keep.append(envs)
    else:
        envs.close()
    return rate


def time_raw(env_id: str, n: int, nthread: int, env_steps: int) -> float:
    """Env steps/s of bare ``Batch.step(nstep=frame_skip)`` with the standing pose's fixed
    controls, from the single env's (noise-free) start."""
    single = gym.make(env_id, reset_noise_scale=0.0).unwrapped
    single.reset(seed=0)
    model, data = single.model, single.data
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    state = np.zeros(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state, spec)
    batch = Batch(model, n, nthread=nthread)
    batch.state[:] = state
    batch.forward()
    steps = max(20, env_steps // n)
    for _ in range(5):
        batch.step(nstep=single.frame_skip)
    start = time.perf_counter()
    for _ in range(steps):
        batch.step(nstep=single.frame_skip)
    rate = steps * n / (time.perf_counter() - start)
    single.close()
    return rate


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="TulipStand-v0", help="a registered id with a vector env")
    parser.add_argument("--env-steps", type=int, default=16000, help="env steps timed per configuration")
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 8, 64, 256])
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args(argv)
    modes = ("zero", "random")
    gc.collect()  # the start reading without whatever dead objects the process still holds
    rss = {"start": rss_mib()}
    single = {m: time_single(args.env, m, min(args.env_steps, 5000)) for m in modes}
    vector: dict[tuple[str, int, int], float] = {}
    raw: dict[tuple[int, int], float] = {}
    largest = max(args.sizes)
    for n in args.sizes:
        for t in args.threads:
            raw[n, t] = time_raw(args.env, n, t, args.env_steps)
            for m in modes:
                keep: list[Any] | None = [] if (n, m) == (largest, "random") and t == args.threads[-1] else None
                vector[m, n, t] = time_vector(args.env, n, t, m, args.env_steps, keep=keep)
                if keep is not None:
                    rss["with"] = rss_mib()
                    keep[0].close()
    print(f"{args.env}: env steps/s (single env: zero actions {single['zero']:.0f}, random {single['random']:.0f})")
    print(f"{'N':>5} {'threads':>7} {'raw Batch':>10} {'vector zero':>12} {'vector random':>14} "
          f"{'zero/raw':>9} {'random/single':>14}")
    for n in args.sizes:
        for t in args.threads:
            z, r, b = vector["zero", n, t], vector["random", n, t], raw[n, t]
            print(f"{n:>5} {t:>7} {b:>10.0f} {z:>12.0f} {r:>14.0f} {z / b:>9.2f} {r / single['random']:>14.2f}")
    out: dict[str, Any] = {"single": single, "vector": vector, "raw": raw, "rss_mib": rss}
    ref = (64, 2) if (64 in args.sizes and 2 in args.threads) else (largest, max(args.threads))
    n, t = ref
    vs_single = {m: vector[m, n, t] / single[m] for m in modes}
    vs_raw = vector["zero", n, t] / raw[n, t]
    out.update(vs_single=vs_single, vs_raw=vs_raw)
    print(f"\nvector N={n}, {t} threads vs the single env: {vs_single['random']:.2f}x random actions, "
          f"{vs_single['zero']:.2f}x zero actions (target >= {TARGET_VS_SINGLE:.0f}x)")
    print(f"vector N={n}, {t} threads vs raw Batch (zero actions = its fixed controls): {vs_raw:.2f} "
          f"(target >= {TARGET_VS_RAW:.2f}, within 25 %)")
    print(f"resident memory of this process with the N={largest} vector env alive (after its steps): "
          f"{rss['with']:.0f} MiB ({rss['start']:.0f} MiB at the start; target < {TARGET_RSS_MIB} MiB)")
    return out


if __name__ == "__main__":
    main()
