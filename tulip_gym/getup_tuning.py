"""Tuning the sensing get-up routine: a robust objective over model changes, searched with
:class:`~tulip_gym.tuning.DiagonalES` (``python eval/tune_getup.py``).

The sensing routine of TulipGetUp-v1 (:func:`~tulip_gym.control.getup.sensing_routine`)
keeps the thesis' postures i, ii and vii and its jerk-sine profiles; the tuck-and-rock in
between (states 2-5: ankle, knee, hip pitch and shoulder angles, both sides equal) and the
moves' durations were searched so that the routine stands on models it was not tuned on.

* :data:`SEARCH_CASES`: the models a candidate is scored on: nominal, torso mass +-15 %,
  every body's mass +-15 %, floor friction 0.5x and 1.25x (issue 15's cases,
  :data:`tulip_gym.getup_audit.MODEL_CASES`).
* :func:`score_routine`: one candidate, one episode per case with the routine alone (zero
  residual) from prone: guarded, the whole sensing routine in TulipGetUp-v1 (success: its
  standing phase completed); ``guarded=False``, the 7 postures with v0's time-driven
  transitions in TulipGetUp-v0 (success: its standing criterion held). A case that stands
  scores 10 + (T - time to stand) / T (T the episode time), one that does not the final
  torso height over the standing height (at most 1); a candidate that fails the nominal
  model is not run on the others.
* :func:`score_randomized`: one candidate on a training config's randomization instead: per
  start, one vector env of the seeds (each its own draw of the model), scored 10 per seed
  that stands (:func:`tulip_gym.getup_audit.run_getup`, judged from MuJoCo state) plus the
  same time bonus.
* :func:`score_roll`: the roll alone under the randomization: per start, the seeds whose
  routine found itself face down and went on to the thesis' postures within ``horizon``
  seconds (one roll and its settle), 1 each plus a bonus below 1 for the sooner: a short,
  cheap objective over many seeds (the rest of the routine starts from the settled prone
  pose whatever the roll did).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from tulip_gym.control.getup import SENSING_MAIN, GetUpRoutine, posture_vector, sensing_routine
from tulip_gym.envs.getup_v1 import GetUpV1Config
from tulip_gym.getup_audit import MODEL_CASES, final_value, run_getup
from tulip_gym.robot import params as P
from tulip_gym.robot.perturb import ModelPerturbation

__all__ = ["SEARCH_CASES", "SEARCHED_STATES", "SEARCHED_JOINTS", "CaseResult", "search_space", "routine_from",
           "values_of", "score_routine", "score_randomized", "score_roll"]

#: the model changes a candidate is scored on (name -> ModelPerturbation fields)
SEARCH_CASES: dict[str, dict] = MODEL_CASES
SEARCHED_STATES = (2, 3, 4, 5)  #: the tuck-and-rock's postures (the others are the thesis')
SEARCHED_JOINTS = ("ankle_y", "knee", "hip_y", "shoulder")  #: per joint kind, both sides equal [deg]
#: [deg] the searched angles stay this far inside the joint ranges (as the v0 postures)
_RANGE_MARGIN = 2.0
_SPAN = 40.0  #: [deg] each angle's search interval around its start value, either side
_DURATION_BOUNDS = (0.6, 4.0)  #: [s] of each searched move
_IMPULSE_BOUNDS = (0.1, 1.0)  #: [s] of the shoulders' impulse move
_ROLL_DURATION_BOUNDS = (0.2, 2.0)  #: [s] of each roll move (swings)


def _joint_bounds_deg(kind: str) -> tuple[float, float]:
    if kind == "shoulder":  # unlimited: the get-up targets' span (params.ABSOLUTE_SHOULDER_RANGE)
        lo, hi = P.ABSOLUTE_SHOULDER_RANGE.value
    else:
        lo, hi = P.JOINT_RANGE.value[f"left_{kind}"]
    return math.degrees(lo) + _RANGE_MARGIN, math.degrees(hi) - _RANGE_MARGIN


def values_of(postures: Sequence[Mapping[str, float]], durations: Sequence[float],
              impulse_duration: float) -> dict[str, float]:
    """The searched values (``s<k>_<joint>`` [deg], ``d<k>`` [s], ``impulse`` [s]) of a routine
    given as per-kind postures [rad] (``params.GETUP_POSTURES``' form), durations and impulse."""
    out = {f"s{k}_{j}": math.degrees(postures[k][j]) for k in SEARCHED_STATES for j in SEARCHED_JOINTS}
    out.update({f"d{k}": float(durations[k]) for k in (*SEARCHED_STATES, len(durations) - 1)})
    out["impulse"] = float(impulse_duration)
    return out


def roll_values() -> dict[str, float]:
    """The roll's searched values from the table: ``r<k>_<joint name>`` [deg] (each joint of
    each side) and ``rd<k>`` [s] for the three roll moves (``params.GETUP_ROLL_*``)."""
    out = {f"r{k}_{name}": math.degrees(v) for k, p in enumerate(P.GETUP_ROLL_POSTURES.value) for name, v in p.items()}
    out.update({f"rd{k}": float(d) for k, d in enumerate(P.GETUP_ROLL_DURATION.value)})
    return out


def search_space(start: Mapping[str, float]) -> dict[str, tuple[float, float]]:
    """Bounds of each searched value: the thesis states' angles +-40 deg around ``start``
    within the joint ranges, their durations 0.6-4 s, the impulse 0.1-1 s; the roll's angles
    over the joint ranges, its durations 0.2-2 s."""
    bounds: dict[str, tuple[float, float]] = {}
    for name, v in start.items():
        if name.startswith("rd"):
            bounds[name] = _ROLL_DURATION_BOUNDS
        elif name.startswith("r"):
            bounds[name] = _joint_bounds_deg(name.split("_", 2)[2])
        elif name.startswith("s"):
            lo, hi = _joint_bounds_deg(name.split("_", 1)[1])
            bounds[name] = (max(lo, v - _SPAN), min(hi, v + _SPAN))
        elif name == "impulse":
            bounds[name] = _IMPULSE_BOUNDS
        else:
            bounds[name] = _DURATION_BOUNDS
    return bounds


def routine_from(values: Mapping[str, float], guarded: bool = True) -> GetUpRoutine:
    """The routine of searched ``values`` on the sensing routine's other settings (the
    settle and roll states, the thesis postures i, ii, vii, the first moves' durations, the
    guards); ``guarded=False``: the 7 postures with the thesis' time-driven transitions of v0."""
    postures = [dict(p) for p in P.GETUP_SENSING_POSTURES.value]
    durations = list(P.GETUP_SENSING_DURATION.value)
    roll = [dict(p) for p in P.GETUP_ROLL_POSTURES.value]
    roll_durations = list(P.GETUP_ROLL_DURATION.value)
    unknown = []
    for name, v in values.items():
        head, _, joint = name.partition("_")
        if name.startswith("rd"):
            roll_durations[int(name[2:])] = float(v)
        elif name.startswith("r") and joint in roll[0]:
            roll[int(head[1:])][joint] = math.radians(v)
        elif name.startswith("s") and joint in SEARCHED_JOINTS:
            postures[int(head[1:])][joint] = math.radians(v)
        elif name.startswith("d"):
            durations[int(name[1:])] = float(v)
        elif name != "impulse":
            unknown.append(name)
    if unknown:
        raise ValueError(f"unknown searched values {unknown}")
    if not guarded and any(n.startswith("r") for n in values):
        raise ValueError("the roll belongs to the sensing routine: roll values need guarded=True")
    main = np.array([posture_vector(p) for p in postures])
    impulse = float(values.get("impulse", P.GETUP_SENSING_IMPULSE_DURATION.value))
    if guarded:
        return sensing_routine(main_postures=main, main_durations=durations, impulse_duration=impulse,
                               roll_postures=np.array([posture_vector(p) for p in roll]),
                               roll_durations=roll_durations)
    return GetUpRoutine(main, duration=durations, impulse_duration=impulse)


@dataclass(frozen=True)
class CaseResult:
    """One case's episode: whether it stood, when (NaN if not) and the final torso height [m]."""

    success: bool
    time_to_stand: float
    final_height: float
    episode_time: float  #: [s] the episode's time limit

    @property
    def score(self) -> float:
        if self.success:
            return 10.0 + (self.episode_time - self.time_to_stand) / self.episode_time
        return min(self.final_height / P.GETUP_STAND_HEIGHT.value, 1.0)


def run_routine(env: gym.Env, routine: GetUpRoutine, seed: int) -> CaseResult:
    """One episode of ``routine`` alone (zero residual) from ``seed`` in ``env`` (a TulipGetUp
    env whose routine has as many states)."""
    u = env.unwrapped
    if routine.n_states != u.task.routine.n_states:
        raise ValueError(f"the routine has {routine.n_states} states, the env's {u.task.routine.n_states}")
    u.routine = u.task.routine = routine
    env.reset(seed=seed)
    zero = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    while True:
        _, _, terminated, truncated, info = env.step(zero)
        if terminated or truncated:
            break
    m = info["episode_metrics"]
    return CaseResult(bool(m["success"]), float(m["time_to_stand"]), float(info["torso_height"]),
                      float(u.episode_time))


def score_routine(values: Mapping[str, float], envs: Mapping[str, gym.Env], seed: int,
                  guarded: bool = True) -> tuple[float, dict[str, CaseResult]]:
    """The candidate's summed case scores (module doc) and each case's result, on ``envs``
    (case name -> a TulipGetUp-v0 env of that model; "nominal" first)."""
    routine = routine_from(values, guarded)
    results: dict[str, CaseResult] = {}
    for name, env in envs.items():
        results[name] = run_routine(env, routine, seed)
        if name.startswith("nominal") and not results[name].success:
            break
    return sum(r.score for r in results.values()), results


def score_randomized(values: Mapping[str, float], seeds: Sequence[int], starts: Sequence[str],
                     env_kwargs: Mapping[str, Any]) -> tuple[float, dict[str, tuple[int, float]]]:
    """The candidate's score under the randomization of ``env_kwargs`` (module doc) and, per
    start, (seeds that stood, their mean time to stand [s])."""
    routine = routine_from(values)
    limit = GetUpV1Config().episode_time
    total, out = 0.0, {}
    for start in starts:
        o = run_getup(seeds, start, env_kwargs={**env_kwargs, "routine": routine}, nthread=1)
        total += 10.0 * o.n_success + float(np.sum((limit - o.time_to_stand[o.success]) / limit))
        out[start] = (o.n_success, round(o.mean_time(), 2))
    return total, out


def score_roll(values: Mapping[str, float], seeds: Sequence[int], starts: Sequence[str],
               env_kwargs: Mapping[str, Any], horizon: float) -> tuple[float, dict[str, tuple[int, float]]]:
    """The candidate's roll score under the randomization of ``env_kwargs`` (module doc) and,
    per start, (seeds that reached the thesis' postures within ``horizon`` [s], their mean
    time to it [s])."""
    if not horizon > 0:
        raise ValueError(f"horizon must be positive [s], got {horizon}")
    routine = routine_from(values)
    kwargs = {k: v for k, v in env_kwargs.items() if k != "tempo_range"}  # the routine alone
    total, out = 0.0, {}
    for start in starts:
        envs = gym.make_vec("TulipGetUp-v1", num_envs=len(seeds), vectorization_mode="vector_entry_point", nthread=1,
                            **{**kwargs, "start": start, "routine": routine})
        try:
            envs.reset(seed=list(seeds))
            zero = np.zeros((len(seeds), *envs.single_action_space.shape), dtype=envs.single_action_space.dtype)
            reached = np.full(len(seeds), np.nan)
            dt = float(envs.unwrapped.dt)
            for k in range(int(round(horizon / dt))):
                _, _, term, trunc, info = envs.step(zero)
                state = final_value(info, "routine_state", term | trunc)
                reached = np.where(np.isnan(reached) & (state >= SENSING_MAIN), (k + 1) * dt, reached)
        finally:
            envs.close()
        ok = np.isfinite(reached)
        total += float(ok.sum() + np.sum((horizon - reached[ok]) / horizon))
        out[start] = (int(ok.sum()), round(float(np.mean(reached[ok])), 2) if ok.any() else math.nan)
    return total, out


def case_envs(cases: Mapping[str, dict] = SEARCH_CASES, guarded: bool = True,
              starts: Sequence[str] = ("prone",)) -> dict[str, gym.Env]:
    """One env per case (its ModelPerturbation) and start, named ``case`` (one start) or
    ``case/start``, "nominal" first: TulipGetUp-v1 for the guarded routine, TulipGetUp-v0
    (prone) for ``guarded=False``."""
    if not guarded and tuple(starts) != ("prone",):
        raise ValueError("the v0 routine starts prone only")
    order = sorted(cases, key=lambda n: n != "nominal")
    out = {}
    for n in order:
        for start in starts:
            kw = {"id": "TulipGetUp-v1", "start": start} if guarded else {"id": "TulipGetUp-v0"}
            out[n if len(starts) == 1 else f"{n}/{start}"] = gym.make(**kw, perturbation=ModelPerturbation(**cases[n]))
    return out
