"""Tuning the gait controller: a batched objective and a small evolution strategy.

The gait controller's numbers (``WalkParams``, the ``walk_*`` rows of the parameter table)
were set by searching them in simulation: the thesis never ran its gait. This module is that
search, so that it can be re-run when the controller or the model changes
(``python eval/tune_walk.py``).

* :func:`score_walk` runs one candidate on a vector env: one row per (command, seed), the
  gait controller alone (zero residual), and scores it from MuJoCo state (the robot's COM and
  the env's fall test): survival, forward speed against the command after a start transient
  and the RMS of the measured stance-foot ZMP against its reference over single support
  (``zmp_weight``). Optional rows push the torso for 0.1 s.
* :class:`DiagonalES` is a (mu/mu_w, lambda) evolution strategy with a diagonal covariance
  (a separable CMA-ES without its path-length step control: Hansen 2016, "The CMA evolution
  strategy: a tutorial", the rank-mu update of the diagonal), on the parameters scaled to
  [0, 1] between their bounds, clipped to them.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from tulip_gym.control.walk import WalkParams

__all__ = ["SEARCH_SPACE", "WalkObjective", "score_walk", "DiagonalES", "WalkScore"]

#: the searched WalkParams fields and their bounds (the rest keep the table's values)
SEARCH_SPACE: dict[str, tuple[float, float]] = {
    "step_time": (0.22, 0.45), "height": (0.40, 0.436), "clearance": (0.015, 0.05), "dy": (0.08, 0.18),
    "k_y": (0.0, 0.6), "k_x": (0.0, 0.3), "k_i": (0.0, 0.6), "k_v": (0.0, 1.0), "level_roll": (-1.0, 0.5),
    "level_pitch": (-1.0, 0.5), "sway": (-0.6, 0.4), "pitch_ref": (-0.05, 0.25), "swing_blend": (0.3, 0.9),
    "swing_delay": (0.0, 0.2), "min_swing": (0.5, 0.95), "k_zmp": (0.0, 5.0), "kp": (40.0, 120.0),
    "kv": (2.0, 8.0), "vel_filter": (0.1, 0.6), "zmp_nominal": (-0.03, 0.03),
}


@dataclass(frozen=True)
class WalkObjective:
    """What a candidate is scored on: every forward command of ``speeds`` on ``seeds``, for
    ``duration`` s; ``pushes`` adds rows at ``push_speed`` pushed by each horizontal force
    (N) for 0.1 s at ``push_time``. Speeds are measured from ``transient`` s on."""

    speeds: tuple[float, ...] = (0.0, 0.15, 0.3, 0.45)
    seeds: tuple[int, ...] = (0, 1)
    duration: float = 10.0
    transient: float = 2.0
    pushes: tuple[tuple[float, float], ...] = ()
    push_speed: float = 0.3
    push_time: float = 4.0
    zmp_weight: float = 0.0  #: score lost per cm of ZMP RMS error (capped at 5 cm)
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)

    def rows(self) -> tuple[np.ndarray, list[tuple[float, float]]]:
        """The rows' forward commands (N,) and pushes ((0, 0): none)."""
        speeds = [v for v in self.speeds for _ in self.seeds]
        push = [(0.0, 0.0)] * len(speeds)
        for f in self.pushes:
            speeds += [self.push_speed] * len(self.seeds)
            push += [f] * len(self.seeds)
        return np.array(speeds), push


@dataclass
class WalkScore:
    """A candidate's result, per row: survival time [s], mean forward speed [m/s] (NaN when it
    fell before ``transient`` + 1 s), the ZMP RMS error over single support [m] (NaN: none
    measured), and the score (higher is better)."""

    survived: np.ndarray
    speed: np.ndarray
    command: np.ndarray
    zmp_rms: np.ndarray
    score: float


def score_walk(params: WalkParams, objective: WalkObjective = WalkObjective(), nthread: int = 1) -> WalkScore:
    """Run ``params`` on every row of ``objective`` side by side and score it: per row
    ``2 s/T - min(|v - v_cmd|, 0.3) / 0.1 - zmp_weight min(rms, 0.05) / 0.01`` (``s`` the
    survival time of ``T``, rms the ZMP error over its single support), averaged."""
    speeds, push = objective.rows()
    n = len(speeds)
    envs = gym.make_vec("TulipWalk-v0", num_envs=n, vectorization_mode="vector_entry_point", nthread=nthread,
                        walk_params=params, episode_time=objective.duration, command=(0.0, 0.0, 0.0),
                        **dict(objective.env_kwargs))
    try:
        u = envs.unwrapped
        envs.reset(seed=list(objective.seeds) * (n // len(objective.seeds)))
        u.set_command(speeds)
        robot = u.kernel.robot
        com = robot.sensor_slice("robot_com")
        torso = robot.torso_id
        xfrc = u.batch.bind("xfrc_applied") if objective.pushes else None
        force = np.array([[fx, fy, 0.0] for fx, fy in push])
        steps = int(round(objective.duration / u.dt)) - 1  # the last step would reset
        k0 = int(round(objective.transient / u.dt))
        alive = np.ones(n, dtype=bool)
        survived = np.full(n, objective.duration)
        x0 = np.full(n, np.nan)
        x = np.full(n, np.nan)
        sq, count = np.zeros(n), np.zeros(n)
        for k in range(steps):
            t = k * u.dt
            if xfrc is not None:
                on = (objective.push_time <= t < objective.push_time + 0.1)
                xfrc[:, torso, :3] = force * on
            _, _, term, _, info = envs.step(u.baseline_action())
            fell = alive & term
            if "zmp_meas" in info:
                e = info["zmp_meas"] - info["zmp_ref"]
                single = alive & ~term & (info["stance"] != 0) & np.isfinite(e) & (k + 1 >= k0)
                sq += np.where(single, e * e, 0.0)
                count += single
            survived[fell] = (k + 1) * u.dt
            alive &= ~term
            cx = u.frame.sensordata[:, com.start]
            if k + 1 == k0:
                x0 = cx.copy()
            x = np.where(alive, cx, x)
            if not alive.any():
                break
        span = survived - objective.transient
        ok = span > 1.0
        speed = np.where(ok, (x - x0) / np.where(ok, span, 1.0), np.nan)
        err = np.where(ok, np.minimum(np.abs(speed - speeds), 0.3), 0.3)
        rms = np.where(count > 0, np.sqrt(sq / np.maximum(count, 1)), np.nan)
        zmp_cost = objective.zmp_weight * np.where(count > 0, np.minimum(rms, 0.05), 0.05) / 0.01
        score = float(np.mean(2.0 * survived / objective.duration - err / 0.1 - zmp_cost))
        return WalkScore(survived, speed, speeds, rms, score)
    finally:
        envs.close()


class DiagonalES:
    """Minimise or maximise over a box: (mu/mu_w, lambda) ES with a diagonal covariance.

    ``ask()`` returns ``popsize`` points in the box, ``tell(points, values)`` (higher is
    better) moves the mean to the weighted mean of the best ``popsize // 2``, adapts each
    coordinate's spread to their spread (rank-mu update, learning rate ``c_mu``) and the
    global step by the success rule (x 1.1 when the best beats the previous best, x 0.95
    otherwise). The best point so far is re-evaluated in every population, so a lucky score
    does not stay the best. Coordinates are scaled to [0, 1] between the bounds."""

    def __init__(self, bounds: Mapping[str, tuple[float, float]], start: Mapping[str, float], sigma: float = 0.15,
                 popsize: int = 16, seed: int = 0, c_mu: float = 0.3) -> None:
        missing = set(bounds) - set(start)
        if missing:
            raise ValueError(f"no start value for {sorted(missing)}")
        if not (0 < sigma <= 1 and popsize >= 4 and 0 < c_mu <= 1):
            raise ValueError(f"need 0 < sigma <= 1, popsize >= 4 and 0 < c_mu <= 1; got {sigma}, {popsize}, {c_mu}")
        self.names = list(bounds)
        self.lo = np.array([bounds[n][0] for n in self.names], dtype=float)
        self.hi = np.array([bounds[n][1] for n in self.names], dtype=float)
        if not np.all(self.hi > self.lo):
            raise ValueError("every bound needs lo < hi")
        self.mean = np.clip((np.array([start[n] for n in self.names]) - self.lo) / (self.hi - self.lo), 0, 1)
        self.sigma = sigma
        self.scale = np.ones(len(self.names))
        self.popsize = popsize
        self.c_mu = c_mu
        self.rng = np.random.default_rng(seed)
        mu = popsize // 2
        w = np.log(mu + 0.5) - np.log(np.arange(1, mu + 1))
        self.weights = w / w.sum()
        self.best: tuple[float, dict[str, float]] = (-math.inf, self.point(self.mean))
        self._best_u = self.mean.copy()

    def point(self, u: np.ndarray) -> dict[str, float]:
        """The parameters of the unit-box point ``u``."""
        return {n: float(v) for n, v in zip(self.names, self.lo + np.clip(u, 0, 1) * (self.hi - self.lo))}

    def ask(self) -> list[np.ndarray]:
        """``popsize`` unit-box points: the mean, the best so far (re-evaluated: the scores are
        noisy) and ``popsize - 2`` around the mean."""
        z = self.rng.standard_normal((self.popsize - 2, len(self.names)))
        pts = np.clip(self.mean + self.sigma * self.scale * z, 0.0, 1.0)
        return [self.mean.copy(), self._best_u.copy(), *pts]

    def tell(self, points: Sequence[np.ndarray], values: Sequence[float]) -> None:
        """Update from the points' values (higher is better)."""
        order = np.argsort(values)[::-1]
        top = np.array([points[i] for i in order[: len(self.weights)]])
        step = (top - self.mean) / (self.sigma * self.scale)
        self.mean = np.clip(self.weights @ top, 0.0, 1.0)
        var = self.weights @ (step * step)
        self.scale = np.clip(self.scale * np.sqrt((1 - self.c_mu) + self.c_mu * var), 0.2, 3.0)
        best = float(values[order[0]])
        self.sigma *= 1.1 if best > self.best[0] else 0.95
        # the best is this generation's (its re-evaluated best so far competes in it)
        self.best = (best, self.point(points[order[0]]))
        self._best_u = np.asarray(points[order[0]], dtype=float).copy()


def candidate(values: Mapping[str, float], base: WalkParams | None = None) -> WalkParams | None:
    """``base`` (the table's) with ``values``; None when they are not a valid WalkParams
    (e.g. swing_delay above swing_blend), which the search scores as the worst."""
    try:
        return dataclasses.replace(base or WalkParams(), **values)
    except ValueError:
        return None


def evaluate(values: Mapping[str, float], objective: WalkObjective,
             scorer: Callable[[WalkParams, WalkObjective], WalkScore] = score_walk) -> float:
    """The score of the parameter values (``-inf`` if invalid)."""
    params = candidate(values)
    return -math.inf if params is None else scorer(params, objective).score


def table_start() -> dict[str, float]:
    """The parameter table's values of the searched fields."""
    base = WalkParams()
    return {n: float(getattr(base, n)) for n in SEARCH_SPACE}

