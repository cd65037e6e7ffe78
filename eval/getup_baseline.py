"""Evaluate the scripted get-up routine (thesis ch. 3) over N seeds and print its metrics.

    python -m eval.getup_baseline --episodes 10 --seed 0

Each episode is ``TulipGetUp-v0`` with a zero residual (the scripted routine alone) from
prone with reset noise, until the standing criterion has held 2 s or 20 s have passed. Printed: success rate, time to stand
(start of the successful standing stretch), energy (integral of sum |tau qd| dt over the 12
driven joints, at the physics rate), peak torque ratio (max |tau| / continuous limit), per-joint peak and RMS torque
against the continuous limit, and the wall-clock time (total, per episode, and the real-time
factor simulated s / wall s). The thesis (table 3.1) reports 12 s simulated, 150 J and
159.98 s wall-clock in 20-sim.

``--pace RATE`` runs the routine with every duration divided by RATE: what
``TulipGetUp-v0(tempo_range=...)`` does with a constant ``routine_pace`` action, the
no-learning reference for the residual policy that sets the pace.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import tulip_gym  # noqa: F401  (registers the environments)
from tulip_gym.control.getup import GetUpRoutine
from tulip_gym.envs.getup import GetUpTrace
from tulip_gym.policy import run_episode
from tulip_gym.robot import params as P

__all__ = ["main", "evaluate"]

THESIS = {"simulated_time": 12.0, "energy": 150.0, "wall_clock": 159.98}


def paced_routine(pace: float) -> GetUpRoutine:
    """The routine with every duration (profiles, first move, shoulder impulse) / ``pace``."""
    if not pace > 0:
        raise ValueError(f"pace must be positive, got {pace}")
    if pace == 1.0:
        return GetUpRoutine()
    return GetUpRoutine(duration=np.asarray(P.GETUP_STATE_DURATION.value) / pace,
                        first_duration=P.GETUP_FIRST_DURATION.value / pace,
                        impulse_duration=P.GETUP_IMPULSE_DURATION.value / pace)


def evaluate(episodes: int, seed: int, noise: float, pace: float = 1.0) -> dict[str, object]:
    """Run the routine ``episodes`` times (seeds seed, seed+1, ...); metrics and torques."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    env = gym.make("TulipGetUp-v0", routine=paced_routine(pace), reset_noise_scale=noise)
    limit = env.unwrapped.robot.torque_limit.copy()
    rows, peaks, sq_sums, n_samples = [], [], np.zeros(len(P.DRIVEN_JOINTS)), 0
    at_limit = np.zeros(len(P.DRIVEN_JOINTS))
    t_wall = time.perf_counter()
    for k in range(episodes):
        trace = GetUpTrace()
        t0 = time.perf_counter()
        m = dict(run_episode(env, None, seed + k, on_step=trace).metrics)
        m["wall"] = time.perf_counter() - t0
        rows.append(m)
        tau = np.asarray(trace.tau)
        peaks.append(np.abs(tau).max(axis=0))
        sq_sums += (tau**2).sum(axis=0)
        at_limit += (np.abs(tau) >= limit * (1 - 1e-6)).sum(axis=0)
        n_samples += len(tau)
    wall = time.perf_counter() - t_wall
    env.close()
    return {
        "rows": rows,
        "peak": np.max(peaks, axis=0),
        "rms": np.sqrt(sq_sums / n_samples),
        "limit": limit,
        "saturated": at_limit / n_samples,
        "wall": wall,
    }


def _ms(values: list[float]) -> str:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return "n/a"
    return f"{v.mean():.2f} ± {v.std():.2f}"


def main(argv: list[str] | None = None) -> dict[str, object]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--noise", type=float, default=0.01,
                        help="reset noise scale (uniform, rad and rad/s), as TulipGetUp-v0")
    parser.add_argument("--pace", type=float, default=1.0,
                        help="run the routine's clock this much faster (durations / pace)")
    args = parser.parse_args(argv)
    res = evaluate(args.episodes, args.seed, args.noise, args.pace)
    rows = res["rows"]
    succ = [r["success"] for r in rows]
    sim_time = [r["duration"] for r in rows]
    print(f"Scripted get-up routine, {args.episodes} episodes, seeds {args.seed}.."
          f"{args.seed + args.episodes - 1}, reset noise {args.noise}, pace {args.pace}")
    print()
    print("| metric | this model (mean ± std) | thesis table 3.1 |")
    print("|---|---|---|")
    print(f"| success rate | {np.mean(succ):.0%} ({int(sum(succ))}/{len(succ)}) | 1/1 |")
    print(f"| time to stand [s] (start of the 2 s hold) | {_ms([r['time_to_stand'] for r in rows])} | 12 (simulated time) |")
    print(f"| simulated time to success [s] | {_ms(sim_time)} | 12 |")
    print(f"| energy [J] | {_ms([r['energy'] for r in rows])} | 150 |")
    print(f"| peak torque ratio | {_ms([r['peak_torque_ratio'] for r in rows])} | within specs (app. D) |")
    print(f"| wall-clock per episode [s] | {_ms([r['wall'] for r in rows])} | 159.98 (20-sim) |")
    print(f"| real-time factor | {np.sum(sim_time) / res['wall']:.0f}x | 0.075x |")
    print()
    print("| joint | peak abs tau [Nm] | RMS tau [Nm] | continuous limit [Nm] | peak / limit "
          "| RMS / limit | samples at the limit |")
    print("|---|---|---|---|---|---|---|")
    for name, pk, rms, lim, sat in zip(P.DRIVEN_JOINTS, res["peak"], res["rms"], res["limit"],
                                       res["saturated"]):
        print(f"| {name} | {pk:.2f} | {rms:.2f} | {lim:.2f} | {pk / lim:.2f} | {rms / lim:.2f} "
              f"| {sat:.1%} |")
    print()
    print(f"wall-clock total {res['wall']:.2f} s for {np.sum(sim_time):.1f} s simulated")
    return res


if __name__ == "__main__":
    main()
