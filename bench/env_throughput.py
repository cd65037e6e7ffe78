"""Benchmark: env steps per second of a Tulip task's single env, its vector env and raw Batch
physics, next to Gymnasium's Humanoid-v5, all measured in one run.

Measured (an env step = one control step of one robot; resets included where episodes end):

* ``single``: the single env ``gym.make(env_id)``, one step at a time;
* ``vector``: ``gym.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point",
  nthread=T)`` for each N of ``--sizes`` and T of ``--threads`` (autoreset SAME_STEP);
* ``raw``: :class:`~tulip_gym.vector.physics.BatchPhysics` (the vector env's own stepping on
  ``mujoco.batch.Batch``) of the same N and T with fixed controls, the start setpoints of the
  single env's first reset: the limit a vector env can reach here, MuJoCo alone;
* ``x own physics``: the share of a vector env's time spent in its own ``physics.step()``
  (:class:`PhysicsClock`), i.e. vector / raw physics of the very states and controls it
  visited: the overhead above MuJoCo on the same work (a robot that walks or falls costs
  MuJoCo more than the raw run's fixed standing controls);
* ``Humanoid-v5``: its single env and SB3's ``DummyVecEnv`` / ``SubprocVecEnv`` (the
  Monitor-wrapped envs training builds, :func:`tulip_gym.rl.factory.make_vec_env`) at each
  N of ``--humanoid-sizes``; the fastest of them (by mean) is the peer "its best
  vectorization".

Action streams (``--actions``): ``random`` (uniform over the action space: the robots fall
and are reset) and ``zero`` (the task's own controller alone; for TulipStand-v0 exactly the
raw run's fixed controls, so vector zero / raw is the env's own cost). Humanoid-v5 gets
random actions.

Each run (``--runs R``) is one round: every configuration is built and warmed up, then its
timed steps are taken in :data:`SLICES` slices, round robin over all configurations, so that
a load change on the shared machine hits all of them alike. Each figure is printed as mean
+- sd over the runs, then per run. Ratios are taken within a run (vector / single, vector /
raw, single / raw N=1 T=1, Tulip / Humanoid-v5's best), then summarized. Memory (psutil):
the resident set of the process and its children after a configuration's env is built and
warmed up, with the envs built before it in the round still alive (the Tulip envs come
first, from the smallest N up, so a row's reading bounds the process with that env alive),
and the growth over the reading before it was built (the env's own memory, roughly: the
allocator may reuse what earlier rounds freed).

An id without a vector env yet (not in ``tulip_gym.envs.VECTOR_ENV_IDS``) is said so; its
single env, raw Batch physics and Humanoid-v5 are still measured.

    python bench/env_throughput.py [--env TulipWalk-v0] [--runs 3] [--sizes 1 8 64 256]
                                   [--threads 1 2] [--steps 8000] [--json out.json]
"""

from __future__ import annotations

import argparse
import gc
import json
import statistics
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
import psutil
import stable_baselines3  # noqa: F401  (imported before the first memory reading: every reading holds it)

import tulip_gym
from tulip_gym.envs import VECTOR_ENV_IDS
from tulip_gym.rl.config import resolve_env_id
from tulip_gym.rl.errors import ConfigError
from tulip_gym.rl.factory import make_vec_env
from tulip_gym.vector.physics import BatchPhysics

__all__ = ["Config", "configurations", "run_round", "ratios", "main", "rss_mib", "summary", "print_tables",
           "write_json", "REFERENCE_ENV"]

REFERENCE_ENV = "Humanoid-v5"  #: the peer: Gymnasium's MuJoCo humanoid
TARGET_VS_SINGLE = 4.0  #: issue 12: vector N=64, 2 threads >= 4x the single env
TARGET_VS_RAW = 0.75  #: issue 12: within 25 % of raw Batch physics at the same N
TARGET_RSS_MIB = 2048.0  #: issue 12: memory under 2 GB at N = 256
TARGET_CONFIG = (64, 2)  #: (N, threads) the issue's targets are stated for
WARMUP_CALLS = 20  #: untimed step calls first (caches, allocator, first resets)
SLICES = 8  #: timed slices per configuration and round, taken round robin over the configurations
MIN_CALLS = 3 * SLICES  #: the fewest timed step calls (3 per slice), so that a large N is timed over many
MIB = 2.0**20
ACTION_STREAMS = ("random", "zero")
SB3_VEC_ENVS = ("dummy", "subproc")  #: the SB3 vectorizations tried for Humanoid-v5


# ---------------------------------------------------------------------------------- report helpers
def rss_mib() -> float:
    """Resident memory of this process and its child processes now [MiB]."""
    me = psutil.Process()
    total = me.memory_info().rss
    for child in me.children(recursive=True):
        try:
            total += child.memory_info().rss
        except psutil.NoSuchProcess:  # a worker that just exited
            pass
    return total / MIB


def summary(values: Sequence[float], digits: int) -> str:
    """``mean +- sd`` of per-run values (the sample sd; the value alone for one run)."""
    if len(values) == 1:
        return f"{values[0]:,.{digits}f}"
    return f"{statistics.fmean(values):,.{digits}f} +- {statistics.stdev(values):,.{digits}f}"


def per_run(values: Sequence[float], digits: int) -> str:
    """The per-run values, ``a / b / c``."""
    return " / ".join(f"{v:,.{digits}f}" for v in values)


def print_tables(title: str, rows: dict[str, dict[str, list[float]]], columns: Sequence[tuple[str, str, int]],
                 runs: int) -> None:
    """``rows`` (label -> {column key: per-run values}) as a markdown table of mean +- sd and,
    for more than one run, a second one of the per-run values. ``columns``: (key, header,
    decimals); a row without a key shows an empty cell."""
    tables = [("mean +- sd over runs" if runs > 1 else "one run", summary)]
    if runs > 1:
        tables.append(("per run", per_run))
    for caption, cell in tables:
        print(f"\n{title} ({caption}):\n")
        print("| config | " + " | ".join(h for _, h, _ in columns) + " |")
        print("|---|" + "---|" * len(columns))
        for label, values in rows.items():
            cells = [cell(values[k], d) if k in values else "" for k, _, d in columns]
            print(f"| {label} | " + " | ".join(cells) + " |")


def write_json(path: str, data: dict[str, Any]) -> None:
    """Save the numbers (``--json``)."""
    Path(path).write_text(json.dumps(data, indent=1) + "\n")
    print(f"\nnumbers saved to {path}")


# ---------------------------------------------------------------------------------- configurations
class Config(NamedTuple):
    """One measured configuration: ``kind`` "single" / "vector" / "raw" (the Tulip env) or
    "reference" (Humanoid-v5: ``vec`` None for its single env, else the SB3 VecEnv), with
    ``n`` envs on ``threads`` threads (the Batch's) under the ``actions`` stream."""

    kind: str
    env_id: str
    n: int = 1
    threads: int | None = None
    actions: str = "random"
    vec: str | None = None

    @property
    def label(self) -> str:
        if self.kind == "single":
            return f"single {self.actions}"
        if self.kind == "vector":
            return f"vector N={self.n} T={self.threads} {self.actions}"
        if self.kind == "raw":
            return f"raw N={self.n} T={self.threads}"
        return f"{self.env_id} single" if self.vec is None else f"{self.env_id} {self.vec} N={self.n}"


def configurations(env_id: str, sizes: Sequence[int], threads: Sequence[int], actions: Sequence[str],
                   humanoid_sizes: Sequence[int], humanoid_vec: Sequence[str], vector: bool) -> list[Config]:
    """Every configuration of one round, in the order they are measured."""
    out = [Config("single", env_id, actions=a) for a in actions]
    for n in sizes:
        for t in threads:
            out.append(Config("raw", env_id, n, t, actions="fixed"))
            if vector:
                out += [Config("vector", env_id, n, t, a) for a in actions]
    out.append(Config("reference", REFERENCE_ENV))
    out += [Config("reference", REFERENCE_ENV, n, vec=v) for v in humanoid_vec for n in humanoid_sizes]
    return out


# ---------------------------------------------------------------------------------- timing
def _draw(space: gym.spaces.Box, stream: str, shape: tuple[int, ...], seed: int) -> np.ndarray:
    """Actions of ``stream`` for ``shape`` leading dims (calls, [envs]) of ``space``."""
    if stream == "zero":
        return np.zeros((*shape, *space.shape), dtype=space.dtype)
    rng = np.random.default_rng(seed)
    return rng.uniform(space.low, space.high, (*shape, *space.shape)).astype(space.dtype)


def _single(cfg: Config, calls: int, seed: int) -> tuple[Any, Callable[[int], None]]:
    env = gym.make(cfg.env_id)
    env.reset(seed=seed)
    actions = _draw(env.action_space, cfg.actions, (WARMUP_CALLS + calls,), seed)

    def step(i: int) -> None:
        _, _, terminated, truncated, _ = env.step(actions[i])
        if terminated or truncated:
            env.reset()

    return env, step


class PhysicsClock:
    """Wall seconds a vector env spends inside its own ``physics.step()`` (the Batch rollout):
    the physics of exactly the states and controls the env visits, so that vector / own
    physics is the env's overhead above MuJoCo on the same work (the raw run's fixed
    controls are cheaper physics than a walking or falling robot's)."""

    def __init__(self, physics: BatchPhysics) -> None:
        self.seconds = 0.0
        step = physics.step

        def timed(late: Any = None) -> Any:
            start = time.perf_counter()
            try:
                return step(late)
            finally:
                self.seconds += time.perf_counter() - start

        physics.step = timed  # this instance only


def _vector(cfg: Config, calls: int, seed: int) -> tuple[Any, Callable[[int], None]]:
    envs = gym.make_vec(cfg.env_id, num_envs=cfg.n, vectorization_mode="vector_entry_point", nthread=cfg.threads)
    envs.clock = PhysicsClock(envs.unwrapped.physics)
    envs.reset(seed=seed)
    actions = _draw(envs.single_action_space, cfg.actions, (WARMUP_CALLS + calls, cfg.n), seed)
    return envs, lambda i: envs.step(actions[i])


def _raw(cfg: Config, calls: int, seed: int) -> tuple[Any, Callable[[int], None]]:
    env = gym.make(cfg.env_id)
    env.reset(seed=seed)
    u = env.unwrapped
    physics = BatchPhysics(u.model, cfg.n, cfg.threads, u.robot, u.frame_skip)
    ids = np.arange(cfg.n)
    physics.reset(ids, np.tile(u.data.qpos, (cfg.n, 1)), np.tile(u.data.qvel, (cfg.n, 1)))
    physics.frame.ctrl[:] = u.data.ctrl
    physics.forward()
    return env, lambda i: physics.step()


def _sb3(cfg: Config, calls: int, seed: int) -> tuple[Any, Callable[[int], None]]:
    venv = make_vec_env(cfg.env_id, cfg.n, seed, {}, cfg.vec)
    venv.reset()
    actions = _draw(venv.action_space, cfg.actions, (WARMUP_CALLS + calls, cfg.n), seed)
    return venv, lambda i: venv.step(actions[i])


def _build(cfg: Config, calls: int, seed: int) -> tuple[Any, Callable[[int], None]]:
    """``cfg``'s env (to close) and ``step(i)``, its i-th call (actions drawn beforehand)."""
    if cfg.kind == "vector":
        return _vector(cfg, calls, seed)
    if cfg.kind == "raw":
        return _raw(cfg, calls, seed)
    if cfg.kind == "reference" and cfg.vec is not None:
        return _sb3(cfg, calls, seed)
    return _single(cfg, calls, seed)


def run_round(configs: Sequence[Config], steps: int, seed: int) -> dict[str, dict[str, float]]:
    """One round: every configuration built and warmed up (:data:`WARMUP_CALLS` calls) in
    order, the memory read after each, then about ``steps`` env steps each (at least
    :data:`MIN_CALLS` calls) timed in :data:`SLICES` slices taken round robin over all of
    them, so that a load change on the shared machine hits every configuration alike.
    Returns per label: env steps/s, simulated seconds per wall second, RSS [MiB] of the
    process and its children with this and the earlier configurations' envs alive, and
    the RSS growth over the reading before this env was built."""
    built: list[tuple[Config, Any, Callable[[int], None], int]] = []
    out: dict[str, dict[str, float]] = {}
    try:
        for cfg in configs:
            gc.collect()
            before = rss_mib()
            calls = max(MIN_CALLS, steps // cfg.n)
            env, step = _build(cfg, calls, seed)
            built.append((cfg, env, step, calls))
            for i in range(WARMUP_CALLS):
                step(i)
            rss = rss_mib()
            dt = float(env.get_attr("dt")[0]) if cfg.vec else float(env.unwrapped.dt)
            out[cfg.label] = {"dt": dt, "rss_mib": rss, "rss_growth_mib": rss - before}
        elapsed = dict.fromkeys(out, 0.0)
        in_physics = dict.fromkeys(out, 0.0)
        for k in range(SLICES):
            for cfg, env, step, calls in built:
                first, end = (WARMUP_CALLS + calls * j // SLICES for j in (k, k + 1))
                clock = getattr(env, "clock", None)
                before = clock.seconds if clock else 0.0
                start = time.perf_counter()
                for i in range(first, end):
                    step(i)
                elapsed[cfg.label] += time.perf_counter() - start
                in_physics[cfg.label] += (clock.seconds - before) if clock else 0.0
    finally:
        for _, env, _, _ in built:
            env.close()
    for cfg, _, _, calls in built:
        r = out[cfg.label]
        rate = calls * cfg.n / elapsed[cfg.label]
        out[cfg.label] = {"steps_per_s": rate, "sim_per_wall": rate * r.pop("dt"), **r}
        if cfg.kind == "vector":  # its own physics' share of its time: vector / own physics
            out[cfg.label]["vs_own_physics"] = in_physics[cfg.label] / elapsed[cfg.label]
    return out


# ---------------------------------------------------------------------------------- ratios
def ratios(configs: Sequence[Config], results: dict[str, dict[str, list[float]]],
           reference: str) -> dict[str, dict[str, list[float]]]:
    """Per run, in env steps/s: vector / single (same actions), vector / raw (same N and
    threads), single / raw N=1 T=1 (where measured: the single env's cost over one simulation's
    physics), and every Tulip configuration / ``reference`` (Humanoid-v5's best)."""
    rate = {label: r["steps_per_s"] for label, r in results.items()}

    def over(a: str, b: str) -> list[float]:
        return [x / y for x, y in zip(rate[a], rate[b], strict=True)]

    out: dict[str, dict[str, list[float]]] = {}
    for cfg in configs:
        if cfg.kind == "reference":
            continue
        r = out.setdefault(cfg.label, {"vs_humanoid": over(cfg.label, reference)})
        if cfg.kind == "vector":
            r["vs_single"] = over(cfg.label, Config("single", cfg.env_id, actions=cfg.actions).label)
            r["vs_raw"] = over(cfg.label, Config("raw", cfg.env_id, cfg.n, cfg.threads).label)
        elif cfg.kind == "single" and (one := Config("raw", cfg.env_id, 1, 1).label) in rate:
            r["vs_raw"] = over(cfg.label, one)
    return out


def _target_lines(env_id: str, results: dict[str, dict[str, list[float]]],
                  rel: dict[str, dict[str, list[float]]], sizes: Sequence[int], threads: Sequence[int],
                  actions: Sequence[str], vector: bool) -> dict[str, Any]:
    """Print the issue's targets against this run's figures; returns them."""
    n, t = TARGET_CONFIG if (TARGET_CONFIG[0] in sizes and TARGET_CONFIG[1] in threads) else (max(sizes), max(threads))
    largest = max(sizes)
    out: dict[str, Any] = {"config": [n, t]}
    print()
    if vector:
        for a in actions:
            label = Config("vector", env_id, n, t, a).label
            s, r = rel[label]["vs_single"], rel[label]["vs_raw"]
            own = results[label]["vs_own_physics"]
            print(f"{label} / single {a}: {summary(s, 2)}x (target >= {TARGET_VS_SINGLE:.0f}x: "
                  f"{sum(x >= TARGET_VS_SINGLE for x in s)} of {len(s)} runs)")
            print(f"{label} / raw N={n} T={t}: {summary(r, 2)} (target >= {TARGET_VS_RAW}: "
                  f"{sum(x >= TARGET_VS_RAW for x in r)} of {len(r)} runs)")
            print(f"{label} / its own physics (the same states and controls): {summary(own, 2)} "
                  f"(target >= {TARGET_VS_RAW}: {sum(x >= TARGET_VS_RAW for x in own)} of {len(own)} runs)")
            out[a] = {"vs_single": s, "vs_raw": r, "vs_own_physics": own}
        at_largest = [results[Config("vector", env_id, largest, tt, a).label] for tt in threads for a in actions]
        peak = max(max(r["rss_mib"]) for r in at_largest)
        own = max(max(r["rss_growth_mib"]) for r in at_largest)
        print(f"memory with the N={largest} vector envs alive (and every other Tulip env of the round): "
              f"{peak:.0f} MiB RSS, of which one N={largest} vector env grew it by at most {own:.1f} MiB "
              f"(target < {TARGET_RSS_MIB:.0f} MiB at N=256)")
        out["rss_mib_at_largest"] = peak
        out["rss_growth_mib_at_largest"] = own
    else:
        print(f"{env_id} has no vector env yet: no vector / single, vector / raw or memory-at-N figures "
              f"(raw Batch physics above is the limit its vector env will meet)")
    return out


# ---------------------------------------------------------------------------------- main
def _positive_ints(parser: argparse.ArgumentParser, name: str, values: Sequence[int]) -> None:
    if any(v < 1 for v in values):
        parser.error(f"{name} must be >= 1, got {list(values)}")


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(prog="bench/env_throughput.py", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="TulipWalk-v0", help=f"a Tulip env id, one of {tulip_gym.ENV_IDS}")
    parser.add_argument("--runs", type=int, default=3, help="interleaved rounds (mean +- sd over them)")
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 8, 64, 256], help="vector env sizes N")
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="Batch threads")
    parser.add_argument("--steps", type=int, default=8000, help="env steps timed per configuration and run")
    parser.add_argument("--actions", nargs="+", default=list(ACTION_STREAMS), choices=ACTION_STREAMS)
    parser.add_argument("--humanoid-sizes", type=int, nargs="+", default=[2, 8],
                        help=f"envs per SB3 VecEnv for {REFERENCE_ENV}")
    parser.add_argument("--humanoid-vec", nargs="+", default=list(SB3_VEC_ENVS), choices=SB3_VEC_ENVS)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", help="save the numbers to this file")
    args = parser.parse_args(argv)
    try:
        args.env = resolve_env_id(args.env)
    except ConfigError as exc:
        parser.error(f"--env: {exc}")
    if args.env not in tulip_gym.ENV_IDS:
        parser.error(f"--env {args.env!r} is not a Tulip env id; choose from {tulip_gym.ENV_IDS}")
    for name in ("runs", "steps", "sizes", "threads", "humanoid_sizes"):
        value = getattr(args, name)
        _positive_ints(parser, f"--{name.replace('_', '-')}", value if isinstance(value, list) else [value])
    for name in ("sizes", "threads", "actions", "humanoid_sizes", "humanoid_vec"):  # one configuration each
        setattr(args, name, list(dict.fromkeys(getattr(args, name))))
    vector = args.env in VECTOR_ENV_IDS
    if not vector:
        print(f"note: {args.env} has no vector env yet (those with one: {VECTOR_ENV_IDS}); measuring its "
              f"single env, raw Batch physics and {REFERENCE_ENV} only")
    configs = configurations(args.env, args.sizes, args.threads, args.actions, args.humanoid_sizes,
                             args.humanoid_vec, vector)
    print(f"{len(configs)} configurations x {args.runs} runs, about {args.steps} env steps each, "
          f"{psutil.cpu_count()} CPUs, load average {' '.join(f'{x:.2f}' for x in psutil.getloadavg())}")
    results: dict[str, dict[str, list[float]]] = {c.label: {} for c in configs}
    for run in range(args.runs):
        for label, values in run_round(configs, args.steps, args.seed + run).items():
            for key, value in values.items():
                results[label].setdefault(key, []).append(value)
    refs = [c.label for c in configs if c.kind == "reference"]
    best = max(refs, key=lambda label: statistics.fmean(results[label]["steps_per_s"]))
    rel = ratios(configs, results, best)
    rows = {label: {**values, **rel.get(label, {})} for label, values in results.items()}
    columns = [("steps_per_s", "env steps/s", 0), ("sim_per_wall", "sim s / wall s", 1),
               ("vs_single", "x single", 2), ("vs_raw", "x raw", 2), ("vs_own_physics", "x own physics", 2),
               ("vs_humanoid", f"x {best}", 2),
               ("rss_mib", "RSS MiB", 0), ("rss_growth_mib", "RSS growth MiB", 1)]
    print_tables(f"{args.env} env throughput, {REFERENCE_ENV} best: {best}", rows, columns, args.runs)
    targets = _target_lines(args.env, results, rel, args.sizes, args.threads, args.actions, vector)
    out = {"env": args.env, "vector_env": vector, "runs": args.runs, "steps": args.steps,
           "humanoid_best": best, "configs": {c.label: c._asdict() for c in configs},
           "results": results, "ratios": rel, "targets": targets}
    if args.json:
        write_json(args.json, out)
    return out


if __name__ == "__main__":
    main()
