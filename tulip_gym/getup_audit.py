"""Issue 15's figures: the sensing get-up routine, at its own and at its best constant pace,
and a TulipGetUp-v1 policy, from every start and model change, judged from MuJoCo state.

* :func:`run_getup` runs one (start, model case) on ``len(seeds)`` envs of the vector env
  (env i reset with ``seeds[i]``) until every env has ended its first episode, for the
  routine alone at a constant ``pace`` (zero residual) or for a policy. Each env's outcome is
  judged from its torso's height and tilt over the episode (MuJoCo state, the ``torso_height``
  and ``torso_tilt`` of every step's info): it **succeeded** when the episode terminated with
  the torso in the standing band (``StandCriterion.upright``: at least 90 % of the standing
  height, within 15 deg of vertical) for the last
  ``hold_time + standing_time`` (2 + 3 s) of it; **time to stand** is the start of that
  stretch; **energy** the episode's work integrated at the physics rate (the kernel's sum of
  |tau qd| over every physics step) [J]. The env's own ``success`` flag is reported beside it
  (``flag_agrees``).
* :func:`best_pace`: the routine at each pace of a grid on the same seeds; the best is the
  fastest pace at which the most seeds succeed (issue 15: "the fastest pace that still
  succeeds on the held-out seeds").
* :class:`PaceSchedule`: the routine with its pace set per routine state (the env's
  ``pace_schedule``), zero joint residuals: what a state-dependent pace, which a policy's
  pace entry can learn, gains over the best constant one. A policy trained on a schedule
  (``pace_schedule`` with ``tempo_range``: its pace entry multiplies the schedule's) is
  compared with the routine at constant paces and with its schedule alone.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from tulip_gym.envs.getup_v1 import pace_schedule_rates
from tulip_gym.robot.perturb import ModelPerturbation

__all__ = ["ENV_ID", "STARTS", "MODEL_CASES", "PACE_GRID", "NOMINAL", "RANDOMIZED", "GetUpOutcome", "GetUpRow", "run_getup", "final_value",
           "best_pace", "compare", "table", "PaceSchedule"]

ENV_ID = "TulipGetUp-v1"
#: the fixed and drawn starts judged (``side`` is covered by both fixed sides)
STARTS: tuple[str, ...] = ("prone", "supine", "left_side", "right_side", "random")
#: issue 15's model changes (name -> ModelPerturbation fields)
MODEL_CASES: dict[str, dict[str, Any]] = {
    "nominal": {},
    "torso_mass_1.15": {"body_mass": {"torso": 1.15}},
    "torso_mass_0.85": {"body_mass": {"torso": 0.85}},
    "robot_mass_1.15": {"robot_mass": 1.15},
    "robot_mass_0.85": {"robot_mass": 0.85},
    "floor_friction_0.5": {"floor_friction": 0.5},
    "floor_friction_1.25": {"floor_friction": 1.25},
}
#: the routine's constant paces tried for its best setting (v0's routine stood at 1.6x, fell at 1.8x)
PACE_GRID: tuple[float, ...] = tuple(round(1.0 + 0.1 * i, 1) for i in range(11))


@dataclass(frozen=True)
class GetUpOutcome:
    """One (start, case, controller)'s episodes, per seed: ``success`` (from MuJoCo state,
    module doc), ``time_to_stand`` [s] (NaN unless it succeeded), ``energy`` [J],
    ``flag_agrees`` (the env's ``success`` equals the state's verdict)."""

    seeds: tuple[int, ...]
    success: np.ndarray
    time_to_stand: np.ndarray
    energy: np.ndarray
    flag_agrees: np.ndarray

    @property
    def n_success(self) -> int:
        return int(self.success.sum())

    def mean_time(self) -> float:
        """Mean time to stand over the seeds that succeeded [s] (NaN if none)."""
        return float(np.mean(self.time_to_stand[self.success])) if self.success.any() else math.nan

    def mean_energy(self) -> float:
        """Mean episode energy over the seeds that succeeded [J] (NaN if none)."""
        return float(np.mean(self.energy[self.success])) if self.success.any() else math.nan

    def summary(self) -> dict[str, Any]:
        return {"success": self.n_success, "of": len(self.seeds), "time_to_stand": self.mean_time(),
                "energy": self.mean_energy(), "flag_agrees": bool(self.flag_agrees.all()),
                "per_seed": {"seeds": list(self.seeds), "success": self.success.tolist(),
                             "time_to_stand": self.time_to_stand.tolist(), "energy": self.energy.tolist()}}


def final_value(info: Mapping[str, Any], key: str, done: np.ndarray) -> np.ndarray:
    """A step's info value per row, from ``final_info`` for the rows whose episode ended in it
    (the vector env's info holds only ``final_info`` when every row ended in the step)."""
    live = np.asarray(info[key], dtype=float) if key in info else np.full(done.shape, np.nan)
    if not done.any():
        return live
    return np.where(done, np.asarray(info["final_info"][key], dtype=float), live)


def run_getup(seeds: Sequence[int], start: str, case: str = "nominal", *, pace: float = 1.0,
              policy: Callable[[np.ndarray], Any] | None = None, env_kwargs: Mapping[str, Any] | None = None,
              nthread: int | None = None) -> GetUpOutcome:
    """Run ``start`` under model case ``case`` (:data:`MODEL_CASES`) on ``seeds`` for the
    routine at constant ``pace`` (``policy`` None) or for ``policy`` (a batch of observations
    -> a batch of actions; ``pace`` must then be 1); ``env_kwargs`` go to the env under the
    start and the case's perturbation (e.g. the policy's training kwargs)."""
    seeds = tuple(int(s) for s in seeds)
    if not seeds:
        raise ValueError("run_getup needs at least one seed")
    if case not in MODEL_CASES:
        raise ValueError(f"unknown model case {case!r}; cases: {sorted(MODEL_CASES)}")
    if policy is not None and pace != 1.0:
        raise ValueError("a policy sets its own pace (tempo_range) or runs the scripted one: pace must be 1")
    kwargs = dict(env_kwargs or {})
    kwargs.update(start=start, perturbation=ModelPerturbation(**MODEL_CASES[case]))
    if policy is None:
        kwargs["routine_pace"] = pace
        kwargs.pop("tempo_range", None)  # the routine alone: no pace entry
    n = len(seeds)
    extra = {} if nthread is None else {"nthread": nthread}
    envs = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **extra, **kwargs)
    try:
        check = getattr(policy, "check_env", None)
        if check is not None:
            check(envs.unwrapped.template)
        return _run(envs, seeds, policy)
    finally:
        envs.close()


def _run(envs: Any, seeds: tuple[int, ...], policy: Callable[[np.ndarray], Any] | None) -> GetUpOutcome:
    v = envs.unwrapped
    t = v.template
    n, dt = len(seeds), float(v.dt)
    steps = t.max_episode_steps
    need = int(round((t.criterion.hold_time + t.config.standing_time) / dt))
    zero = np.zeros((n, *envs.single_action_space.shape), dtype=envs.single_action_space.dtype)
    obs, _ = envs.reset(seed=list(seeds))
    upright_run = np.zeros(n, dtype=int)  # steps the torso has been up without a break
    live = np.ones(n, dtype=bool)
    success, flag = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    t_stand, energy = np.full(n, np.nan), np.full(n, np.nan)
    for k in range(steps):
        action = zero if policy is None else np.asarray(policy(obs))
        obs, _, term, trunc, info = envs.step(action)
        done = term | trunc
        up = t.criterion.upright(final_value(info, "torso_tilt", done), final_value(info, "torso_height", done))
        upright_run = np.where(up, upright_run + 1, 0)
        ended = live & done
        if ended.any():
            metrics = info["final_info"]["episode_metrics"]
            ok = ended & term & (upright_run >= need)
            success = success | ok
            t_stand = np.where(ok, (k + 1 - upright_run) * dt, t_stand)
            energy = np.where(ended, np.asarray(metrics["energy"], dtype=float), energy)
            flag = np.where(ended, np.asarray(info["final_info"]["success"], dtype=bool), flag)
            live = live & ~done
        if not live.any():
            break
    return GetUpOutcome(seeds, success, t_stand, energy, flag == success)


def best_pace(seeds: Sequence[int], start: str, case: str = "nominal", *, grid: Sequence[float] = PACE_GRID,
              env_kwargs: Mapping[str, Any] | None = None, nthread: int | None = None
              ) -> tuple[float, dict[float, GetUpOutcome]]:
    """The routine at each constant pace of ``grid`` on ``seeds``: (the fastest pace with the
    most successes, every pace's outcome)."""
    if not grid:
        raise ValueError("best_pace needs at least one pace")
    runs = {float(p): run_getup(seeds, start, case, pace=float(p), env_kwargs=env_kwargs, nthread=nthread)
            for p in grid}
    most = max(o.n_success for o in runs.values())
    return max(p for p, o in runs.items() if o.n_success == most), runs


@dataclass(frozen=True)
class PaceSchedule:
    """The routine on a pace per routine state (``paces``: state index -> clock rate,
    ``default`` in the others), run by the env's own ``pace_schedule`` (TulipGetUp-v1) with
    zero joint residuals: the scripted reference a state-dependent pace gives, which a
    policy's pace entry can learn (or take as its base, ``pace_schedule`` with
    ``tempo_range``). :func:`compare` runs it beside the routine and the policy."""

    paces: Mapping[int, float]
    default: float = 1.0

    def __post_init__(self) -> None:
        default = float(self.default)
        if not (math.isfinite(default) and default > 0):
            raise ValueError(f"PaceSchedule: the default pace must be positive, got {default}")
        object.__setattr__(self, "paces", pace_schedule_rates(dict(self.paces)))  # the env's own check
        object.__setattr__(self, "default", default)

    @classmethod
    def parse(cls, text: str) -> PaceSchedule:
        """From JSON ``{"default": 2.0, "10": 1.0}`` (state index -> pace; ValueError otherwise)."""
        import json

        try:
            data = json.loads(text)
        except ValueError as exc:
            raise ValueError(f"a pace schedule is JSON like '{{\"default\": 2.0, \"10\": 1.0}}': {exc}") from None
        if not isinstance(data, dict) or not all(k == "default" or str(k).isdigit() for k in data):
            raise ValueError(f"a pace schedule maps state indices (and 'default') to paces, got {text!r}")
        default = data.pop("default", 1.0)
        return cls({int(k): v for k, v in data.items()}, default)

    def run(self, seeds: Sequence[int], start: str, case: str = "nominal", *,
            env_kwargs: Mapping[str, Any] | None = None, nthread: int | None = None) -> GetUpOutcome:
        """:func:`run_getup` of the routine on this schedule (``routine_pace`` = ``default``)."""
        kwargs = {**dict(env_kwargs or {}), "pace_schedule": dict(self.paces)}
        return run_getup(seeds, start, case, pace=self.default, env_kwargs=kwargs, nthread=nthread)


#: kwargs that switch a training config's randomization off: the nominal robot, exact
#: sensors, no latency, no pushes (the model cases judge the routine on these)
NOMINAL: dict[str, Any] = {"randomization": None, "sensor_noise": None, "action_latency": (0.0, 0.0),
                           "push_force": 0.0}
#: the pseudo-case of the training randomization (the kwargs as given, nominal perturbation)
RANDOMIZED = "randomized"


@dataclass(frozen=True)
class GetUpRow:
    """One (start, case) of the comparison: the routine at its own pace, at its best constant
    pace (None where no pace grid ran), on a pace schedule (None without one) and the policy
    (None without one)."""

    start: str
    case: str
    routine: GetUpOutcome
    best_pace: float | None = None
    best: GetUpOutcome | None = None
    policy: GetUpOutcome | None = None
    schedule: GetUpOutcome | None = None

    @property
    def judged(self) -> GetUpOutcome | None:
        """What the ratio columns judge: the policy, else the schedule."""
        return self.policy if self.policy is not None else self.schedule

    def to_dict(self) -> dict[str, Any]:
        return {"start": self.start, "case": self.case, "routine": self.routine.summary(),
                "best_pace": self.best_pace, "best": None if self.best is None else self.best.summary(),
                "policy": None if self.policy is None else self.policy.summary(),
                "schedule": None if self.schedule is None else self.schedule.summary()}


def compare(starts: Sequence[str], cases: Sequence[str], seeds: Sequence[int], *,
            env_kwargs: Mapping[str, Any] | None = None, policy: Callable[[np.ndarray], Any] | None = None,
            schedule: PaceSchedule | None = None, pace_cases: Sequence[str] = (RANDOMIZED,),
            grid: Sequence[float] = PACE_GRID, nthread: int | None = None,
            progress: Callable[[str], None] | None = None) -> list[GetUpRow]:
    """Every (start, case): the routine at pace 1, at its best constant pace (for the cases of
    ``pace_cases``), on ``schedule`` and ``policy`` (each if given), on the same seeds.
    ``case`` :data:`RANDOMIZED` runs ``env_kwargs`` as given (a training config's
    randomization); the model cases run them with :data:`NOMINAL` on top and the case's
    perturbation. A ``pace_schedule`` in ``env_kwargs`` (a policy trained on one) is the
    policy's base only: the routine rows run at constant paces, and it is the schedule row
    when no ``schedule`` is given."""
    base = dict(env_kwargs or {})
    trained = base.pop("pace_schedule", None)
    if schedule is None and trained is not None:
        schedule = PaceSchedule(trained)
    rows = []
    for start in starts:
        for case in cases:
            if case == RANDOMIZED:
                model, kw = "nominal", dict(base)
            else:
                model, kw = case, {**base, **NOMINAL}
            routine = run_getup(seeds, start, model, env_kwargs=kw, nthread=nthread)
            pace, best = None, None
            if case in pace_cases:
                pace, runs = best_pace(seeds, start, model, grid=grid, env_kwargs=kw, nthread=nthread)
                best = runs[pace]
            scheduled = None if schedule is None else schedule.run(seeds, start, model, env_kwargs=kw, nthread=nthread)
            learned = None
            if policy is not None:
                pkw = kw if trained is None else {**kw, "pace_schedule": trained}
                learned = run_getup(seeds, start, model, policy=policy, env_kwargs=pkw, nthread=nthread)
            rows.append(GetUpRow(start, case, routine, pace, best, learned, scheduled))
            if progress is not None:
                progress(f"{start:10s} {case:20s} " + _cells(rows[-1]))
    return rows


def _cell(o: GetUpOutcome | None) -> str:
    if o is None:
        return "-"
    return f"{o.n_success}/{len(o.seeds)}, {o.mean_time():.2f} s, {o.mean_energy():.1f} J"


def _cells(r: GetUpRow) -> str:
    best = "-" if r.best is None else f"{r.best_pace:.1f}x: {_cell(r.best)}"
    sched = "" if r.schedule is None else f" | schedule {_cell(r.schedule)}"
    return f"routine {_cell(r.routine)} | best pace {best}{sched} | policy {_cell(r.policy)}"


def table(rows: Sequence[GetUpRow]) -> str:
    """A markdown table: per (start, case) the routine at its pace, at its best constant pace,
    on the schedule (a column only when one ran) and the policy: successes / seeds, mean time
    to stand and energy over the successes; the policy's (else the schedule's) time against
    the best pace's (against the routine at 1.0x, marked "vs 1.0x", where no pace grid ran)
    and its energy against the routine's."""
    with_schedule = any(r.schedule is not None for r in rows)
    head = ["start", "case", "routine (1.0x)", "routine at its best pace", *(["routine on the schedule"] * with_schedule),
            "policy", "policy time / best pace",
            "policy energy / routine"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        best = "-" if r.best is None else f"{r.best_pace:.1f}x: {_cell(r.best)}"
        t_ratio = e_ratio = "-"
        judged = r.judged
        if judged is not None:
            ref = r.best if r.best is not None else r.routine
            t_ratio = f"{judged.mean_time() / ref.mean_time():.2f}" + (" (vs 1.0x)" if r.best is None else "")
            e_ratio = f"{judged.mean_energy() / r.routine.mean_energy():.2f}"
        cells = [r.start, r.case, _cell(r.routine), best, *([_cell(r.schedule)] * with_schedule), _cell(r.policy),
                 t_ratio, e_ratio]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
