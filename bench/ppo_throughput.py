"""PPO training throughput on a Tulip env next to Gymnasium's Humanoid-v5 with the same PPO
settings, measured in one run.

PPO steps per second = the timesteps of SB3's ``model.learn`` over its wall time (rollout
collection and training together), with the Tulip env's entry of ``configs/ppo.yaml``
(:func:`tulip_gym.rl.config.load_config`: n_steps, batch_size, n_epochs, network,
VecNormalize, learning rate, target_kl ...; ``-p`` overrides as in ``train/ppo.py``) and the
envs, normalization and model that training builds (:mod:`tulip_gym.rl.factory`), on

* the Tulip env under each VecEnv of ``--vec-env``: ``dummy`` and ``subproc`` (SB3's, over
  single envs) and ``batch`` (the env's vector env on ``mujoco.batch.Batch`` behind the SB3
  adapter; an id without a vector env yet is said so and skipped);
* Humanoid-v5 with the same settings (without the Tulip env's ``env_kwargs``) under each of
  ``--humanoid-vec``; the fastest of them (by mean) is the peer "its best vectorization";

each for every number of envs of ``--n-envs``. The rollout keeps the config's size
(n_steps x n_envs of the entry): with N envs, n_steps = that size / N, so the update (its
samples, minibatches and epochs) and its cost per sample are the config's at every N.
``subproc`` is skipped above :data:`SUBPROC_ENVS_PER_CORE` envs per core (one process per
env: beyond that the workers only time-slice and their start-up dominates).

Each run (``--runs R``) is one round: every configuration is built and warmed up by one
untimed update, then its ``--rollouts`` timed updates are taken round robin over all
configurations (``learn`` continued one rollout at a time), so that a load change on the
shared machine hits all of them alike. Printed per configuration, as mean +- sd over the
runs and per run: PPO steps/s, the wall time split into collection (env steps, policy
inference and advantages: SB3's rollout phase, timed by a callback) and training (the
gradient epochs), the epochs run per update (``target_kl`` can stop an update early, and
does so differently per env), the ratio to Humanoid-v5's best in the same run, and memory
(psutil): the resident set of the process and its workers after the configuration was built
and warmed up, with the configurations built before it in the round still alive, and the
growth over the reading before it was built (its envs, model and rollout buffer, roughly).

    python bench/ppo_throughput.py [--env TulipWalk] [--runs 3] [--vec-env dummy subproc batch]
                                   [--n-envs 2 64] [--rollouts 2] [-p key=value] [--json out.json]
"""

from __future__ import annotations

import argparse
import gc
import importlib.util
import os
import resource
import statistics
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType
from typing import Any, NamedTuple

import torch
from stable_baselines3.common.callbacks import BaseCallback

from tulip_gym.envs import VECTOR_ENV_IDS
from tulip_gym.rl.config import DEFAULT_CONFIG, apply_overrides, load_config, resolve_env_id
from tulip_gym.rl.errors import ConfigError
from tulip_gym.rl.factory import DEFAULT_VEC_ENV, VEC_ENVS, new_model, training_env


def _sibling(name: str) -> ModuleType:
    """``bench/<name>.py`` as a module (the bench scripts are files, not a package)."""
    spec = importlib.util.spec_from_file_location(f"bench_{name}", Path(__file__).with_name(f"{name}.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


#: the report helpers (memory, mean +- sd, tables, json) shared with bench/env_throughput.py
report = _sibling("env_throughput")

__all__ = ["Config", "PhaseTimer", "configurations", "run_round", "main"]

REFERENCE_ENV = report.REFERENCE_ENV
SB3_VEC_ENVS = report.SB3_VEC_ENVS
TARGET_STEPS_PER_S = 3800.0  #: issue 12: PPO on TulipWalk >= 3,800 steps/s
TARGET_VS_HUMANOID = 2.5  #: issue 12: >= 2.5x Humanoid-v5 with the same PPO settings
LARGE_N_ENVS = 64  #: the second default size: the N of issue 12's vector env targets
SUBPROC_ENVS_PER_CORE = 4  #: subproc runs above this many envs per core are skipped (see the docstring)


class Config(NamedTuple):
    """One measured configuration: PPO on ``env_id`` with ``n_envs`` envs in VecEnv ``vec``."""

    env_id: str
    vec: str
    n_envs: int

    @property
    def label(self) -> str:
        return f"{self.env_id} {self.vec} N={self.n_envs}"


class PhaseTimer(BaseCallback):
    """Wall time of SB3's rollout phases (collection: env steps, policy inference, advantages)."""

    def __init__(self) -> None:
        super().__init__()
        self.collect_s = 0.0
        self._start = 0.0

    def _on_rollout_start(self) -> None:
        self._start = time.perf_counter()

    def _on_rollout_end(self) -> None:
        self.collect_s += time.perf_counter() - self._start

    def _on_step(self) -> bool:
        return True


def configurations(env_id: str, vec_envs: Sequence[str], humanoid_vec: Sequence[str], n_envs: Sequence[int],
                   cores: int) -> tuple[list[Config], list[str]]:
    """The configurations of one round (Tulip first, then Humanoid-v5) and notes on those skipped."""
    notes: list[str] = []
    if "batch" in vec_envs and env_id not in VECTOR_ENV_IDS:
        notes.append(f"{env_id} has no vector env yet (those with one: {VECTOR_ENV_IDS}): --vec-env batch skipped")
        vec_envs = [v for v in vec_envs if v != "batch"]
    cap = SUBPROC_ENVS_PER_CORE * cores
    if any(n > cap for n in n_envs) and ("subproc" in vec_envs or "subproc" in humanoid_vec):
        notes.append(f"subproc skipped at N > {cap} ({SUBPROC_ENVS_PER_CORE} envs per core x {cores} cores)")
    wanted = [(env_id, v) for v in vec_envs] + [(REFERENCE_ENV, v) for v in humanoid_vec]
    out = [Config(e, v, n) for e, v in wanted for n in n_envs if not (v == "subproc" and n > cap)]
    return out, notes


def run_round(configs: Sequence[Config], entries: dict[str, dict[str, Any]], rollout: int, rollouts: int,
              seed: int) -> dict[str, dict[str, float]]:
    """One round: every configuration built (VecEnv, normalization, PPO with its env's entry
    of ``entries``, n_steps = ``rollout`` / N) and warmed up by one untimed update, the memory
    read after each, then ``rollouts`` timed updates each (``learn`` of one rollout, continued),
    taken round robin over the configurations so that a load change on the shared machine hits
    all alike. Returns per label: PPO steps/s, collection and training seconds, epochs run per
    update, RSS [MiB] of the process and its workers with this and the earlier configurations
    alive, and the RSS growth over the reading before this one was built."""
    built: list[tuple[Config, Any, Any, PhaseTimer]] = []
    memory: dict[str, dict[str, float]] = {}
    done: dict[str, tuple[int, int]] = {}  # (timesteps, epochs) after the warm-up
    wall: dict[str, float] = {}
    try:
        for cfg in configs:
            gc.collect()
            before = report.rss_mib()
            settings = {**entries[cfg.env_id], "n_envs": cfg.n_envs, "n_steps": rollout // cfg.n_envs}
            venv = training_env(cfg.env_id, settings, seed, cfg.vec)
            model = new_model(settings, venv, seed)
            built.append((cfg, venv, model, PhaseTimer()))
            model.learn(rollout, progress_bar=False)  # the warm-up update
            rss = report.rss_mib()
            memory[cfg.label] = {"rss_mib": rss, "rss_growth_mib": rss - before}
            done[cfg.label] = (model.num_timesteps, model._n_updates)  # SB3 counts the epochs run
            wall[cfg.label] = 0.0
        for _ in range(rollouts):
            for cfg, _, model, timer in built:
                start = time.perf_counter()
                model.learn(rollout, callback=timer, reset_num_timesteps=False, progress_bar=False)
                wall[cfg.label] += time.perf_counter() - start
    finally:
        for _, venv, _, _ in built:
            venv.close()
    out: dict[str, dict[str, float]] = {}
    for cfg, _, model, timer in built:
        steps, epochs = done[cfg.label]
        t = wall[cfg.label]
        out[cfg.label] = {"steps_per_s": (model.num_timesteps - steps) / t, "collect_s": timer.collect_s,
                          "train_s": t - timer.collect_s, "epochs": (model._n_updates - epochs) / rollouts,
                          **memory[cfg.label]}
    return out


def main(argv: list[str] | None = None) -> dict[str, Any]:
    p = argparse.ArgumentParser(prog="bench/ppo_throughput.py", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="TulipWalk", help="Tulip env id or bare name (TulipWalk -> TulipWalk-v0)")
    p.add_argument("--config", default=str(DEFAULT_CONFIG))
    p.add_argument("--runs", type=int, default=3, help="interleaved rounds (mean +- sd over them)")
    p.add_argument("--vec-env", nargs="+", default=list(VEC_ENVS), choices=VEC_ENVS,
                   help="VecEnvs for the Tulip env")
    p.add_argument("--humanoid-vec", nargs="+", default=list(SB3_VEC_ENVS), choices=SB3_VEC_ENVS,
                   help=f"VecEnvs for {REFERENCE_ENV} (its best is the peer)")
    p.add_argument("--n-envs", type=int, nargs="+",
                   help=f"numbers of envs N (default: the config's n_envs and {LARGE_N_ENVS}); the rollout stays "
                        f"the entry's n_steps x n_envs (after -p), n_steps = rollout / N")
    p.add_argument("--rollouts", type=int, default=2, help="timed PPO updates per configuration and run")
    p.add_argument("-p", "--param", action="append", default=[], help="PPO override, as in train/ppo.py")
    p.add_argument("--torch-threads", type=int, default=1, help="torch CPU threads (train/ppo.py's default)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", help="save the numbers to this file")
    args = p.parse_args(argv)
    try:
        env_id = resolve_env_id(args.env)
        entry = apply_overrides(load_config(args.config, env_id), args.param)
    except ConfigError as exc:
        p.error(str(exc))
    rollout = int(entry["n_steps"]) * int(entry["n_envs"])
    n_envs = list(dict.fromkeys(args.n_envs or sorted({int(entry["n_envs"]), LARGE_N_ENVS})))
    for name, value in (("--runs", args.runs), ("--rollouts", args.rollouts), ("--n-envs", min(n_envs))):
        if value < 1:
            p.error(f"{name} must be >= 1, got {value}")
    if max(n_envs) > rollout // 2:
        p.error(f"--n-envs {max(n_envs)} leaves fewer than 2 steps per env in the config's rollout of {rollout}")
    torch.set_num_threads(args.torch_threads)
    cores = len(os.sched_getaffinity(0))
    vec_envs, humanoid_vec = list(dict.fromkeys(args.vec_env)), list(dict.fromkeys(args.humanoid_vec))
    configs, notes = configurations(env_id, vec_envs, humanoid_vec, n_envs, cores)
    for note in notes:
        print(f"note: {note}")
    if not any(c.env_id == env_id for c in configs) or not any(c.env_id == REFERENCE_ENV for c in configs):
        p.error(f"nothing left to compare after the skips: {[c.label for c in configs]}")
    print(f"PPO settings from {Path(args.config).name}[{env_id}]: batch_size={entry['batch_size']} "
          f"n_epochs={entry['n_epochs']} target_kl={entry.get('target_kl')} policy_kwargs={entry['policy_kwargs']}; "
          f"rollout {rollout} steps (n_steps {entry['n_steps']} x n_envs {entry['n_envs']}), "
          f"n_steps = {rollout} / N; 1 warm-up + {args.rollouts} timed updates per configuration and run, "
          f"{args.runs} runs, "
          f"torch threads {args.torch_threads}, {cores} cores")
    results: dict[str, dict[str, list[float]]] = {c.label: {} for c in configs}
    entries = {env_id: entry, REFERENCE_ENV: {**entry, "env_kwargs": {}}}
    for run in range(args.runs):
        for label, values in run_round(configs, entries, rollout, args.rollouts, args.seed + run).items():
            for key, value in values.items():
                results[label].setdefault(key, []).append(value)
    mean = {label: statistics.fmean(r["steps_per_s"]) for label, r in results.items()}
    best_ref = max((c.label for c in configs if c.env_id == REFERENCE_ENV), key=mean.__getitem__)
    best = max((c.label for c in configs if c.env_id == env_id), key=mean.__getitem__)
    ref_rate = results[best_ref]["steps_per_s"]
    rows = {label: dict(r) for label, r in results.items()}
    for c in configs:
        if c.env_id == env_id:
            rows[c.label]["vs_humanoid"] = [t / h for t, h in zip(results[c.label]["steps_per_s"], ref_rate,
                                                                  strict=True)]
    columns = [("steps_per_s", "PPO steps/s", 0), ("collect_s", "collect s", 2), ("train_s", "train s", 2),
               ("epochs", "epochs / update", 1), ("vs_humanoid", f"x {best_ref}", 2),
               ("rss_mib", "RSS MiB", 0), ("rss_growth_mib", "RSS growth MiB", 0)]
    report.print_tables(f"PPO throughput, {env_id} and {REFERENCE_ENV} (best: {best_ref})", rows, columns, args.runs)
    rate, ratio = results[best]["steps_per_s"], rows[best]["vs_humanoid"]
    print(f"\nfastest for {env_id}: {best} (train/ppo.py default vec env: {DEFAULT_VEC_ENV}): "
          f"{report.summary(rate, 0)} steps/s (target >= {TARGET_STEPS_PER_S:,.0f}: "
          f"{sum(x >= TARGET_STEPS_PER_S for x in rate)} of {len(rate)} runs), "
          f"{report.summary(ratio, 2)}x {best_ref} (target >= {TARGET_VS_HUMANOID}x: "
          f"{sum(x >= TARGET_VS_HUMANOID for x in ratio)} of {len(ratio)} runs)")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux
    print(f"peak resident memory of this process over the whole benchmark (getrusage; the subproc workers "
          f"apart): {peak:.0f} MiB")
    out = {"env": env_id, "runs": args.runs, "rollout": rollout, "rollouts": args.rollouts, "notes": notes,
           "configs": {c.label: c._asdict() for c in configs}, "results": results,
           "ratios": {label: {"vs_humanoid": r["vs_humanoid"]} for label, r in rows.items() if "vs_humanoid" in r},
           "humanoid_best": best_ref, "tulip_best": best, "peak_rss_mib": peak}
    if args.json:
        report.write_json(args.json, out)
    return out


if __name__ == "__main__":
    main(sys.argv[1:])
