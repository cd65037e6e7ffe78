"""Is there a way out of a push? Predictive sampling of a short residual over a walking base.

Issue 14's 40 N pushes from the front and from behind fell every walker so far: the gait
controller at every setting and the trained policies (docs/walk_v1.md). This module asks whether
the fault is the robot's or the walker's: whether, from the state a push meets, any sequence of
actions in the policy's own action space, held for a short window after the push, brings the
walk back so that the base (the gait controller, or a policy on it) walks on unaided. It is a
diagnostic, an upper bound on what a residual policy of the same action space can do with the
true model's full state; it is not a controller (it plans with the simulator itself).

At each control step of the window (every ``replan_every`` steps) :func:`recover` samples
``samples`` residual sequences around the current plan: piecewise linear in ``knots`` knots over
``plan_steps`` control steps, each knot ``N(0, sigma^2)`` per action entry (the first sample is
the plan itself, the second the zero residual), the sum ``base + residual`` clipped to the action
box [-1, 1]. Each is rolled out on a copy of the env (``copy.deepcopy``: the env itself, its
gait controller, servos, contacts and the push) for its plan and ``tail_steps`` more with the
base alone, and costs

    J = sum_k (tilt_k^2 + w_rate |omega_k|^2) + w_effort sum_k |r_k|^2 + fall(k_f) (P + (n - k_f))

(tilt the torso's from the vertical [rad], omega its angular velocity [rad/s], r the residual, n
the rollout's steps, a fall at step k_f costs ``P`` plus one per step it cut off). The plan
moves to the weighted mean of the samples, weights ``exp(-(J - min J) / (temperature std J))``
(MPPI's update, the temperature relative to the costs' spread so that it does not depend on their
scale), is executed for one step and shifted. After the window the base runs alone to ``end``;
the verdict comes from MuJoCo state (:func:`tulip_gym.audit.fallen_state`), as in the audits.

Rollouts run in ``workers`` forked processes (the env and the base are inherited, copies of the
env are sent with each rollout's actions); ``workers=1`` runs them here.
"""

from __future__ import annotations

import copy
import math
import multiprocessing
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tulip_gym.audit import PushDriver, ScriptedPush, fallen_state, torso_pose
from tulip_gym.envs.kernels import MjDataFrame

__all__ = ["PushedWalk", "Recovery", "SamplerSettings", "knot_noise", "pushed_walks", "recover", "run_base"]

#: a base: one observation -> one action in [-1, 1]; ``None`` is the env's baseline (zero
#: residual on the gait controller)
Base = Callable[[np.ndarray], np.ndarray] | None


@dataclass(frozen=True)
class SamplerSettings:
    """The sampler's numbers (see the module doc). docs/walk_v1.md's session-15 runs use these
    but 48 samples (``eval/push_feasibility.py --samples 48``)."""

    samples: int = 40  #: rollouts per replanning
    sigma: float = 1.0  #: knot noise per action entry (action units)
    plan_steps: int = 20  #: control steps a plan spans
    knots: int = 4  #: knots of the piecewise-linear residual (>= 2)
    tail_steps: int = 35  #: control steps of the base alone after a rollout's plan
    replan_every: int = 2  #: control steps between replannings
    temperature: float = 0.1  #: of the weights, relative to the costs' standard deviation
    w_rate: float = 0.025  #: cost per (rad/s)^2 of torso angular velocity per step
    w_effort: float = 0.01  #: cost per unit^2 of residual per step and entry
    fall_penalty: float = 100.0  #: cost of a fall in a rollout (plus one per step left)

    def __post_init__(self) -> None:
        ints = {"samples": (self.samples, 2), "plan_steps": (self.plan_steps, 1), "knots": (self.knots, 2),
                "tail_steps": (self.tail_steps, 0), "replan_every": (self.replan_every, 1)}
        for name, (value, low) in ints.items():
            if not isinstance(value, (int, np.integer)) or value < low:
                raise ValueError(f"SamplerSettings.{name} must be an integer >= {low}, got {value!r}")
        floats = {"sigma": self.sigma, "temperature": self.temperature, "w_rate": self.w_rate,
                  "w_effort": self.w_effort, "fall_penalty": self.fall_penalty}
        for name, value in floats.items():
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"SamplerSettings.{name} must be finite and >= 0, got {value!r}")
        if self.sigma == 0 or self.temperature == 0:
            raise ValueError("SamplerSettings.sigma and temperature must be > 0")


def knot_noise(rng: np.random.Generator, n: int, knots: int, steps: int, dim: int, sigma: float) -> np.ndarray:
    """(n, steps, dim): ``n`` piecewise-linear sequences through ``knots`` knots ~ N(0, sigma^2)
    spaced evenly over ``steps`` steps (the first step at the first knot, the last at the last)."""
    if knots < 2 or steps < 1:
        raise ValueError(f"knot_noise needs knots >= 2 and steps >= 1, got {knots}, {steps}")
    values = rng.normal(0.0, sigma, (n, knots, dim))
    pos = np.linspace(0.0, knots - 1.0, steps) if steps > 1 else np.zeros(1)
    lo = np.minimum(np.floor(pos).astype(int), knots - 2)
    frac = (pos - lo)[None, :, None]
    return values[:, lo] * (1.0 - frac) + values[:, lo + 1] * frac


class PushedWalk:
    """One TulipWalk env, its base and a scripted push: the state a rollout copies.

    ``env``: a single (unwrapped) TulipWalk-v1 env right after ``reset``; ``observation`` that
    reset's; ``base``: see :data:`Base`; the push's force is in the commanded heading frame (the
    torso's yaw at the reset plus the command's yaw rate times the time), as in the audits."""

    def __init__(self, env: Any, observation: np.ndarray, base: Base, push: ScriptedPush) -> None:
        self.env = env
        self.base = base
        self.obs = np.asarray(observation, dtype=np.float64)
        self.dt = float(env.dt)
        self.step_index = 0
        self.frame = MjDataFrame(env.data)
        self.push = PushDriver(push, env.robot.torso_id, 1, self.dt)
        self._yaw0 = float(torso_pose(self.frame, env.robot.imu_site)[2][0])
        dof = int(env.model.body_dofadr[env.robot.torso_id])  # the torso's free joint
        self._omega = slice(dof + 3, dof + 6)  # its angular velocity (torso frame)
        self.fell = False

    @property
    def time(self) -> float:
        return self.step_index * self.dt

    def base_action(self) -> np.ndarray:
        if self.base is None:
            return np.asarray(self.env.baseline_action(), dtype=np.float64)
        return np.asarray(self.base(self.obs), dtype=np.float64)

    def step(self, residual: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, float, float]:
        """One control step of base + residual (clipped to [-1, 1]); returns the base's action,
        the action taken, the torso's tilt [rad] and |angular velocity|^2 [rad^2/s^2] after it;
        sets ``fell``."""
        heading = self._yaw0 + float(self.env.command[2]) * self.time
        self.push.write(self.frame, self.step_index, np.array([heading]))
        base = self.base_action()
        action = base if residual is None else np.clip(base + residual, -1.0, 1.0)
        self.obs, _, _, _, _ = self.env.step(action.astype(np.float32))
        self.step_index += 1
        height, tilt, _ = torso_pose(self.frame, self.env.robot.imu_site)
        self.fell = self.fell or bool(fallen_state(height, tilt)[0])
        omega = self.env.data.qvel[self._omega]
        return base, action, float(tilt[0]), float(omega @ omega)


@dataclass
class Recovery:
    """One pushed run: whether the walk survived to ``end`` and what the window did."""

    survived: bool
    fall_time: float  #: [s] NaN when it survived
    times: np.ndarray = field(repr=False)  #: (W,) each window step's start [s]
    observations: np.ndarray = field(repr=False)  #: (W, obs) the observation each window step acted on
    base_actions: np.ndarray = field(repr=False)  #: (W, A) the base's action there
    actions: np.ndarray = field(repr=False)  #: (W, A) the action taken (base + residual, clipped)


def _rollout_cost(walk: PushedWalk, residuals: np.ndarray, s: SamplerSettings) -> float:
    w = copy.deepcopy(walk)
    n = len(residuals) + s.tail_steps
    cost = s.w_effort * float(np.sum(residuals ** 2))
    for k in range(n):
        _, _, tilt, rate2 = w.step(residuals[k] if k < len(residuals) else None)
        cost += tilt ** 2 + s.w_rate * rate2
        if w.fell:
            return cost + s.fall_penalty + (n - k - 1)
    return cost


class _Inherited:
    """Marks a walk sent to a worker without its base: the worker has the base from the fork
    (a policy, e.g. an ONNX session or a lambda, need not pickle)."""


_WORKER_BASE: Base = None


def _init_worker(base: Base) -> None:
    global _WORKER_BASE
    _WORKER_BASE = base


def _worker_cost(args: tuple[PushedWalk, np.ndarray, SamplerSettings]) -> float:
    walk, residuals, settings = args
    if walk.base is _Inherited:
        walk.base = _WORKER_BASE
    return _rollout_cost(walk, residuals, settings)


def _without_window(walk: PushedWalk) -> Recovery:
    """The verdict of a run that sampled nothing (its window arrays empty)."""
    empty = np.zeros((0,))
    return Recovery(not walk.fell, walk.time if walk.fell else math.nan, empty, empty, empty, empty)


def _run_to(walk: PushedWalk, end: float) -> None:
    while walk.time < end - 1e-9 and not walk.fell:
        walk.step()


def run_base(walk: PushedWalk, end: float) -> Recovery:
    """The base alone through the push to ``end`` [s] (the comparison for :func:`recover`)."""
    _run_to(walk, end)
    return _without_window(walk)


def recover(walk: PushedWalk, window: float, end: float, settings: SamplerSettings | None = None,
            seed: int = 0, workers: int = 1, progress: Callable[[str], None] | None = None) -> Recovery:
    """Run ``walk``'s base to its push, sample a residual over ``window`` [s] from the push's
    start (the module doc), then the base alone to ``end`` [s]."""
    s = settings or SamplerSettings()
    start = walk.push.push.start
    if not (window > 0 and end >= start + window):
        raise ValueError(f"recover needs window > 0 and end >= push start + window, got window {window}, "
                         f"end {end}, push start {start}")
    if workers < 1:
        raise ValueError(f"recover needs workers >= 1, got {workers}")
    _run_to(walk, start)
    if walk.fell:
        return _without_window(walk)
    rng = np.random.default_rng(seed)
    dim = int(np.prod(walk.env.action_space.shape))
    plan = np.zeros((s.plan_steps, dim))
    steps = round(window / walk.dt)
    times, observations, base_actions, actions = [], [], [], []
    pool = multiprocessing.get_context("fork").Pool(workers, _init_worker, (walk.base,)) if workers > 1 else None
    try:
        for k in range(steps):
            if k % s.replan_every == 0:
                cands = plan[None] + knot_noise(rng, s.samples, s.knots, s.plan_steps, dim, s.sigma)
                cands[0], cands[1] = plan, 0.0
                if pool is not None:
                    sent = copy.copy(walk)  # pickled with each job: its env, not its base
                    sent.base = _Inherited
                    costs = np.array(pool.map(_worker_cost, [(sent, c, s) for c in cands]))
                else:
                    costs = np.array([_rollout_cost(walk, c, s) for c in cands])
                spread = max(float(costs.std()), 1e-9)
                weights = np.exp(-(costs - costs.min()) / (s.temperature * spread))
                plan = np.einsum("n,nkd->kd", weights / weights.sum(), cands)
                if progress is not None:
                    progress(f"t {walk.time:.2f} s: best cost {costs.min():.2f}, zero residual {costs[1]:.2f}")
            times.append(walk.time)
            observations.append(walk.obs.copy())
            base, action, _, _ = walk.step(plan[0])
            base_actions.append(base)
            actions.append(action)
            plan = np.vstack([plan[1:], np.zeros((1, dim))])
            if walk.fell:
                break
    finally:
        if pool is not None:
            pool.close()
            pool.join()
    _run_to(walk, end)
    return Recovery(not walk.fell, walk.time if walk.fell else math.nan, np.array(times), np.array(observations),
                    np.array(base_actions), np.array(actions))


def pushed_walks(make_env: Callable[[], Any], base: Base, push: ScriptedPush,
                 seeds: Sequence[int]) -> list[PushedWalk]:
    """A fresh :class:`PushedWalk` per seed (``make_env()`` builds the env)."""
    walks = []
    for seed in seeds:
        env = make_env()
        obs, _ = env.reset(seed=int(seed))
        walks.append(PushedWalk(env, obs, base, push))
    return walks
