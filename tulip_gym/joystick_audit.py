"""Issue 14's targets: a TulipWalk-v1 policy against the gait controller at its best setting.

Every figure comes from MuJoCo state through :mod:`tulip_gym.audit` (its definitions: falls
from the torso's height and tilt, speeds from the robot's COM in the commanded heading frame,
and so on). A :class:`ComparedCase` is one of the issue's cases: a :class:`~tulip_gym.audit.WalkCase`
(its command, conditions and targets) and the settings the controller may use for it.

* The **policy** runs the case as it is, at the case's command, in TulipWalk-v1 with its
  training kwargs under the case's (``NOMINAL`` switches the training's randomization, sensor
  noise, action latency and random pushes off; the ``randomized_*`` cases keep them). Every case
  runs the path hold in every episode and on the case's own ground (``DEPLOYED``: flat unless
  the case names a terrain), also for a policy trained with ``path_hold_dropout`` or on rough
  lanes under a terrain curriculum.
* The **gait controller** runs the same case, the same env and seeds, at each of the
  ``candidates`` commands, and is judged for the case's command (``WalkCase.judged_against``):
  its **best setting** is the candidate with the smallest tracking error over all seeds, a
  fallen seed counting as no tracking at all (its error the whole command: :func:`rank_error`)
  for the tracking cases (``survival_first`` False: forward, lateral, yaw), and the candidate
  with the most survivors, then the smallest ``primary`` figure over them, for the robustness
  cases. A controller that walks 0.30 m/s at a 0.35 command is compared with the policy at a
  0.3 command by its error at 0.35, not by what it does at 0.3; one that falls on 1 seed of 20
  there is still preferred to standing still (error 0.3 on every seed).

Runs that differ only in what they judge share one simulation (:func:`compare_all` caches the
controller's traces per command and conditions).

The push cases push at one time (t = 5 s). On the nominal model every seed reaches it at nearly
the same point of the gait, so their 20 seeds judge one phase of the step, and a survival of
20/20 or 0/20 there can hold at that phase only. :func:`push_phase_sweep` runs them again
with the push started at ``phases`` points spread over one stride (two steps of the gait
controller's ``step_time``): a diagnostic beside the judged figure, not a target.
:func:`push_force_sweep` runs them at other magnitudes (same direction, start and duration):
where survival falls off below the judged 40 N; :func:`rough_amplitude_sweep` runs the rough
case on its field with the heights scaled.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from tulip_gym.audit import (FIGURES, CaseResult, Command, ScriptedPush, Target, Trace, WalkCase, pick_named,
                             record_case, summarize_trace)
from tulip_gym.control.walk import WalkParams
from tulip_gym.envs.base import CURRICULUM_OFF
from tulip_gym.robot import params as P
from tulip_gym.robot.terrain import Terrain

__all__ = ["ComparedCase", "Comparison", "ISSUE14_CASES", "DEPLOYED", "NOMINAL", "ENV_ID", "compare_all", "select",
           "FORWARD_GRID", "RANDOMIZED_PUSHES", "table", "report", "policy_targets_met", "rank_error",
           "PhaseSweep", "phase_starts", "push_phase_sweep", "phase_table", "phase_report",
           "ValueSweep", "check_levels", "push_force_sweep", "rough_amplitude_sweep", "sweep_table",
           "sweep_report"]

#: the env the policies of issue 14 act in (the controller runs in it too, with a zero residual)
ENV_ID = "TulipWalk-v1"
#: kwargs every case runs with, whatever the policy trained with: the path hold in every episode
#: (``path_hold_dropout`` drops it from training episodes only; a deployed walk runs its hold),
#: flat ground unless the case names its own (a policy trained on rough lanes is judged on the
#: case's ground, not on its training field), no terrain curriculum
DEPLOYED: dict[str, Any] = {"path_hold_dropout": 0.0, "terrain": "flat", "terrain_params": None, **CURRICULUM_OFF}
#: kwargs that switch the training's randomization off: the nominal robot, exact sensors, no
#: latency, no random pushes
NOMINAL: dict[str, Any] = {"randomization": None, "sensor_noise": None, "action_latency": (0.0, 0.0),
                           "push_force": 0.0, **DEPLOYED}
#: the random pushes of the ``randomized_*`` cases, the same for every policy (those of
#: configs/ppo.yaml's TulipWalk-v1 entry: 10 N for 0.1 s every 2-4 s, random directions): the
#: cases keep the policy's own randomization, noise and latency, but a policy trained with
#: stronger pushes is not judged under harder ones than the others
RANDOMIZED_PUSHES: dict[str, Any] = {"push_force": 10.0, "push_interval": (2.0, 4.0), "push_duration": 0.1,
                                      **DEPLOYED}
#: forward commands the controller may be given [m/s] (0 to 0.55 in 0.05 steps; above, it falls)
FORWARD_GRID: tuple[float, ...] = tuple(round(0.05 * i, 2) for i in range(12))


@dataclass(frozen=True)
class ComparedCase:
    """A case of issue 14: ``case`` (the policy's run and the targets), ``candidates`` the
    controller's commands (the case's own among them), ``primary`` the figure its best setting
    minimizes after the survival."""

    case: WalkCase
    candidates: tuple[Command, ...]
    primary: str
    #: rank by survival first (robustness cases); False: by :func:`rank_error` (tracking cases)
    survival_first: bool = True

    def __post_init__(self) -> None:
        if not self.survival_first and self.primary not in _COMPONENT:
            raise ValueError(f"case {self.case.name!r}: a tracking case ranks by one of {sorted(_COMPONENT)}, "
                             f"got {self.primary!r}")
        own = self.case.schedule[0][1]
        if len(self.case.schedule) != 1:
            raise ValueError(f"case {self.case.name!r}: a compared case holds one command")
        cands = tuple(tuple(float(x) for x in c) for c in self.candidates)
        if own not in cands:
            cands = (own, *cands)
        object.__setattr__(self, "candidates", cands)


@dataclass
class Comparison:
    """A case's outcome: the policy's result (None when only the controller ran), the
    controller's at its best setting (``best_command``; both None when only the policy ran) and
    every setting tried: (command, survival, primary figure)."""

    compared: ComparedCase
    policy: CaseResult | None
    controller: CaseResult | None  #: None when only the policy ran
    best_command: Command | None
    searched: list[tuple[Command, float, float]]

    def to_dict(self) -> dict[str, Any]:
        """Plain data for JSON."""
        def plain(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None
        return {"case": self.compared.case.name, "primary": self.compared.primary,
                "policy": None if self.policy is None else self.policy.to_dict(),
                "controller": None if self.controller is None else self.controller.to_dict(),
                "controller_command": None if self.best_command is None else list(self.best_command),
                "searched": [{"command": list(c), "survival": plain(s), self.compared.primary: plain(p)}
                             for c, s, p in self.searched]}


#: the command entry each tracking error measures
_COMPONENT = {"speed_error": 0, "lateral_error": 1, "yaw_rate_error": 2}


def rank_error(result: CaseResult, primary: str) -> float:
    """The mean over all seeds of ``primary``'s per-seed error, a seed that fell (or ended)
    counting the whole command entry it tracks (``abs(command)``: as if it had not moved); at
    a zero command, where that is no error, any fall gives inf (below every setting without)."""
    target = abs(result.case.judged_commands(1, 1.0)[0, _COMPONENT[primary]])
    err = np.asarray(result.per_seed[primary], dtype=float)
    lost = (result.per_seed["fell"] > 0) | (result.per_seed["ended"] > 0) | ~np.isfinite(err)
    if lost.any() and target == 0:
        return math.inf
    return float(np.where(lost, target, err).mean())


def _key(case: WalkCase) -> str:
    """What a run of ``case`` depends on (not its name, targets or what it is judged against)."""
    return repr(replace(case, name="", targets=(), reported=(), judged_against=None, stretch=False))


def compare_all(cases: Sequence[ComparedCase], seeds: Sequence[int], policy: Callable[[np.ndarray], Any] | None,
                base_kwargs: Mapping[str, Any], nthread: int | None = None,
                progress: Callable[[str], None] | None = None, controller: bool = True) -> list[Comparison]:
    """Run every case for ``policy`` (skipped when None) and for the controller at each
    candidate command (skipped when ``controller`` is False, e.g. to pick among policies on
    validation seeds), on ``seeds``, in :data:`ENV_ID` with ``base_kwargs`` under the cases'
    (the policy's training kwargs; the controller gets them with ``residual=True`` and a zero
    action). ``progress`` receives a line per case."""
    if policy is None and not controller:
        raise ValueError("compare_all has nothing to run: no policy and controller=False")
    seeds = tuple(int(s) for s in seeds)
    ctl_kwargs = {**base_kwargs, "residual": True}
    traces: dict[str, Trace] = {}
    out = []
    for cc in cases:
        case = cc.case
        target_cmd = case.schedule[0][1]
        pol = None
        if policy is not None:
            t0 = time.perf_counter()
            tr = record_case(case, seeds, nthread=nthread, policy=policy, env_id=ENV_ID, base_kwargs=base_kwargs)
            per_seed, figures = summarize_trace(case, tr)
            pol = CaseResult(case, seeds, per_seed, figures, time.perf_counter() - t0)
        searched: list[tuple[Command, float, float]] = []
        best: tuple[tuple[float, float], CaseResult, Command] | None = None
        for cmd in cc.candidates if controller else ():
            run = replace(case, command=cmd, judged_against=target_cmd)
            key = _key(run)
            t0 = time.perf_counter()
            if key not in traces:
                traces[key] = record_case(run, seeds, nthread=nthread, env_id=ENV_ID, base_kwargs=ctl_kwargs)
            per_seed, figures = summarize_trace(run, traces[key])
            res = CaseResult(run, seeds, per_seed, figures, time.perf_counter() - t0)
            prim = figures[cc.primary]
            searched.append((cmd, figures["survival"], prim))
            if cc.survival_first:
                rank = (-figures["survival"], prim if math.isfinite(prim) else math.inf)
            else:
                rank = (rank_error(res, cc.primary), -figures["survival"])
            if best is None or rank < best[0]:
                best = (rank, res, cmd)
        ctl = None if best is None else replace(best[1], case=replace(best[1].case, name=case.name))
        out.append(Comparison(cc, pol, ctl, None if best is None else best[2], searched))
        if progress is not None:
            progress(f"{case.name}: " + ", ".join(
                ([] if best is None else [f"controller best at {best[2]}"])
                + ([] if pol is None else [f"policy {'met' if pol.met else 'missed'}"])))
    return out


@dataclass(frozen=True)
class PhaseSweep:
    """A push case run with its push started at each of ``starts`` [s]: the survival on the
    seeds at each start, for the policy and for the controller at ``controller_command``
    (None: not run)."""

    case: str
    starts: tuple[float, ...]
    policy: tuple[float, ...] | None
    controller: tuple[float, ...] | None
    controller_command: Command | None

    def to_dict(self) -> dict[str, Any]:
        """Plain data for JSON."""
        return _sweep_dict(self, "starts", self.starts)


def phase_starts(push: ScriptedPush, phases: int, dt: float, stride: float) -> tuple[float, ...]:
    """``phases`` push starts from ``push.start`` over one ``stride`` [s], ``k stride / phases``
    later for k = 0 .. phases - 1, each rounded to a whole control step ``dt`` (a push acts
    over whole steps; distinct, as the spacing must be at least ``dt``); ``phases`` >= 1."""
    if not (isinstance(phases, int) and phases >= 1):
        raise ValueError(f"phases must be a whole number >= 1, got {phases!r}")
    if not (stride > 0 and dt > 0):
        raise ValueError(f"stride and dt must be positive, got {stride}, {dt}")
    if stride / phases < dt:
        raise ValueError(f"{phases} phases over a {stride} s stride are closer than the control step ({dt} s)")
    k0 = round(push.start / dt)
    return tuple(round((k0 + round(k * stride / phases / dt)) * dt, 10) for k in range(phases))


def push_phase_sweep(comparisons: Sequence[Comparison], seeds: Sequence[int],
                     policy: Callable[[np.ndarray], Any] | None, base_kwargs: Mapping[str, Any], phases: int = 5,
                     nthread: int | None = None, progress: Callable[[str], None] | None = None) -> list[PhaseSweep]:
    """The push cases among ``comparisons`` (:func:`compare_all`'s, on the same ``seeds``,
    ``policy`` and ``base_kwargs``; the cases without a ``push`` are skipped) with the push
    started at :func:`phase_starts` over one stride of the gait controller (two steps of the
    parameter table's ``step_time``, on its ``control_dt`` grid): the survival on ``seeds`` at
    each start, for the policy where the comparison ran it and for the controller at the
    comparison's best command where it ran that, in :data:`ENV_ID` (the controller's kwargs
    with ``residual=True``). The first start is the judged one: its survival is the
    comparison's own, not run again."""
    stride = 2.0 * WalkParams().step_time
    out = []
    for cmp in comparisons:
        push = cmp.compared.case.push
        if push is None:
            continue
        starts = phase_starts(push, phases, P.CONTROL_DT.value, stride)
        variants = [replace(cmp.compared.case, push=replace(push, start=t0)) for t0 in starts]
        runs = _survival_over(cmp, variants, 0, seeds, policy, base_kwargs, nthread)
        out.append(PhaseSweep(cmp.compared.case.name, starts, runs.get("policy"), runs.get("controller"),
                              cmp.best_command))
        if progress is not None:
            progress(f"{cmp.compared.case.name} push phases: " + ", ".join(f"{w} {list(v)}" for w, v in runs.items()))
    return out


@dataclass(frozen=True)
class ValueSweep:
    """A case run again with one setting (``varied``, in ``unit``) at each of ``values``, the
    rest of the case kept: the survival on the seeds at each, for the policy and for the
    controller at ``controller_command`` (its best for the judged case; None: not run)."""

    case: str
    varied: str
    unit: str
    values: tuple[float, ...]
    policy: tuple[float, ...] | None
    controller: tuple[float, ...] | None
    controller_command: Command | None

    def to_dict(self) -> dict[str, Any]:
        """Plain data for JSON."""
        return {**_sweep_dict(self, "values", self.values), "varied": self.varied, "unit": self.unit}


def _sweep_dict(sweep: PhaseSweep | ValueSweep, key: str, values: Sequence[float]) -> dict[str, Any]:
    """A sweep as plain data: its case, what was varied under ``key``, the survivals."""
    def listed(v: Sequence[float] | None) -> list[float] | None:
        return None if v is None else list(v)
    return {"case": sweep.case, key: list(values), "policy": listed(sweep.policy),
            "controller": listed(sweep.controller), "controller_command": listed(sweep.controller_command)}


def check_levels(values: Sequence[float], what: str) -> tuple[float, ...]:
    """``values`` as floats, refused (ValueError naming ``what`` and them) unless there is at
    least one and each is finite and > 0."""
    levels = tuple(float(v) for v in values)
    if not levels or not all(math.isfinite(v) and v > 0 for v in levels):
        raise ValueError(f"{what} must be finite and > 0, at least one, got {list(values)!r}")
    return levels


def push_force_sweep(comparisons: Sequence[Comparison], seeds: Sequence[int],
                     policy: Callable[[np.ndarray], Any] | None, base_kwargs: Mapping[str, Any],
                     forces: Sequence[float], nthread: int | None = None,
                     progress: Callable[[str], None] | None = None) -> list[ValueSweep]:
    """The push cases among ``comparisons`` (as :func:`push_phase_sweep`) with the push's
    magnitude set to each of ``forces`` [N], in the push's own direction, from its own start
    for its own duration: where a walker's survival falls off below the judged magnitude (a
    curve, as legged-robot push tests report). A force equal to the judged push's magnitude
    takes the comparison's own survival. ``forces``: finite and > 0, at least one."""
    levels = check_levels(forces, "push forces [N]")
    out = []
    for cmp in comparisons:
        case = cmp.compared.case
        magnitude = 0.0 if case.push is None else float(np.linalg.norm(case.push.force))
        if magnitude == 0:
            continue  # no push, or none with a direction to scale
        unit = np.asarray(case.push.force, dtype=float) / magnitude
        variants = [replace(case, push=replace(case.push, force=tuple(float(c) for c in f * unit))) for f in levels]
        judged = next((k for k, f in enumerate(levels) if math.isclose(f, magnitude)), None)
        out.append(_value_sweep(cmp, "push force", "N", levels, variants, judged, seeds, policy, base_kwargs,
                                nthread, progress))
    return out


def rough_amplitude_sweep(comparisons: Sequence[Comparison], seeds: Sequence[int],
                          policy: Callable[[np.ndarray], Any] | None, base_kwargs: Mapping[str, Any],
                          amplitudes: Sequence[float], nthread: int | None = None,
                          progress: Callable[[str], None] | None = None) -> list[ValueSweep]:
    """The rough-ground cases among ``comparisons`` (``terrain="rough"`` in the case's env
    kwargs; as :func:`push_phase_sweep`) on the same field at each of ``amplitudes`` [m]: its
    vertex heights scaled, the grid, the field's seed and the starts kept. An amplitude equal
    to the case's takes the comparison's own survival. Each amplitude is checked as the
    terrain checks it (``Terrain``: > 0 and at most issue 14's 1.5 cm) before anything runs."""
    levels = check_levels(amplitudes, "rough amplitudes [m]")
    out = []
    for cmp in comparisons:
        case = cmp.compared.case
        if case.env_kwargs.get("terrain") != "rough":
            continue
        params = dict(case.env_kwargs.get("terrain_params") or {})
        for a in levels:
            Terrain.coerce("rough", {**params, "amplitude": a})
        variants = [replace(case, env_kwargs={**case.env_kwargs, "terrain_params": {**params, "amplitude": a}})
                    for a in levels]
        own = Terrain.coerce("rough", params).amplitude
        judged = next((k for k, a in enumerate(levels) if math.isclose(a, own)), None)
        out.append(_value_sweep(cmp, "rough amplitude", "m", levels, variants, judged, seeds, policy, base_kwargs,
                                nthread, progress))
    return out


def _value_sweep(cmp: Comparison, varied: str, unit: str, levels: tuple[float, ...], variants: Sequence[WalkCase],
                 judged: int | None, seeds: Sequence[int], policy: Callable[[np.ndarray], Any] | None,
                 base_kwargs: Mapping[str, Any], nthread: int | None,
                 progress: Callable[[str], None] | None) -> ValueSweep:
    """One :class:`ValueSweep`: ``cmp``'s case run as each of ``variants`` (its setting
    ``varied`` at ``levels``), reported through ``progress``."""
    runs = _survival_over(cmp, variants, judged, seeds, policy, base_kwargs, nthread)
    if progress is not None:
        progress(f"{cmp.compared.case.name} {varied}: " + ", ".join(f"{w} {list(v)}" for w, v in runs.items()))
    return ValueSweep(cmp.compared.case.name, varied, unit, levels, runs.get("policy"), runs.get("controller"),
                      cmp.best_command)


def _survival_over(cmp: Comparison, variants: Sequence[WalkCase], judged: int | None, seeds: Sequence[int],
                   policy: Callable[[np.ndarray], Any] | None, base_kwargs: Mapping[str, Any],
                   nthread: int | None) -> dict[str, tuple[float, ...]]:
    """The survival on ``seeds`` of each of ``variants`` (``cmp``'s case with one setting
    changed), for the policy (where the comparison ran it, at the case's command) and the
    controller (where it ran, at its best command; ``base_kwargs`` with ``residual=True``);
    the variant at index ``judged`` (None: none) is the case itself, whose survival is the
    comparison's."""
    case = cmp.compared.case
    seeds = tuple(int(s) for s in seeds)
    runs: dict[str, tuple[float, ...]] = {}
    for who, result, cmd in (("policy", cmp.policy, case.schedule[0][1]),
                             ("controller", cmp.controller, cmp.best_command)):
        if result is None:
            continue
        if who == "policy" and policy is None:
            raise ValueError(f"case {case.name!r}: the comparison ran a policy, the sweep got none")
        surv = []
        for k, run in enumerate(variants):
            if k == judged:
                surv.append(float(result.figures["survival"]))
                continue
            if who == "policy":
                tr = record_case(run, seeds, nthread=nthread, policy=policy, env_id=ENV_ID, base_kwargs=base_kwargs)
            else:
                run = replace(run, command=cmd, judged_against=case.schedule[0][1])
                tr = record_case(run, seeds, nthread=nthread, env_id=ENV_ID, base_kwargs={**base_kwargs, "residual": True})
            surv.append(float(summarize_trace(run, tr)[1]["survival"]))
        runs[who] = tuple(surv)
    return runs


def phase_table(sweeps: Sequence[PhaseSweep], n_seeds: int) -> str:
    """The sweeps as a markdown table: a row per (case, who), survivors / seeds at each push
    start (the starts in the header are the first case's, relative to its judged start)."""
    if not sweeps:
        return ""
    offsets = [t - sweeps[0].starts[0] for t in sweeps[0].starts]
    head = "| case | who | " + " | ".join(f"+{o:.2f} s" for o in offsets) + " |"
    lines = [head, "|" + "---|" * (2 + len(offsets))]
    for s in sweeps:
        lines += _survival_rows(s, f"{s.case} (from {s.starts[0]:g} s)", n_seeds)
    return "\n".join(lines)


def _survival_rows(sweep: PhaseSweep | ValueSweep, label: str, n_seeds: int) -> list[str]:
    """A sweep's table rows: the policy's and the controller's (at its command) survivors /
    seeds at each point, those that ran, under ``label`` in the case column."""
    ctl = "controller" + ("" if sweep.controller_command is None else " " + _cmd(sweep.controller_command))
    return [f"| {label} | {who} | " + " | ".join(f"{round(v * n_seeds)}/{n_seeds}" for v in vals) + " |"
            for who, vals in (("policy", sweep.policy), (ctl, sweep.controller)) if vals is not None]


def phase_report(sweeps: Sequence[PhaseSweep], n_seeds: int) -> str:
    """:func:`phase_table` under a line that says what it is, for the end of a report ("" when
    there are no sweeps)."""
    if not sweeps:
        return ""
    return ("\nPush survival with the push started later within one stride (the judged start first; a "
            "diagnostic, not a target):\n\n" + phase_table(sweeps, n_seeds) + "\n")


def sweep_table(sweeps: Sequence[ValueSweep], n_seeds: int) -> str:
    """Value sweeps as a markdown table: a row per (case, who), survivors / seeds at each value
    (the header's are the first sweep's)."""
    if not sweeps:
        return ""
    head = "| case | who | " + " | ".join(f"{v:g} {sweeps[0].unit}" for v in sweeps[0].values) + " |"
    lines = [head, "|" + "---|" * (2 + len(sweeps[0].values))]
    for s in sweeps:
        lines += _survival_rows(s, s.case, n_seeds)
    return "\n".join(lines)


def sweep_report(sweeps: Sequence[ValueSweep], n_seeds: int) -> str:
    """:func:`sweep_table` under a line that says what was varied ("" when there are no sweeps)."""
    if not sweeps:
        return ""
    return (f"\nSurvival with the {sweeps[0].varied} changed (the rest of the case kept; the controller at its "
            "best command for the judged case; a diagnostic, not a target):\n\n" + sweep_table(sweeps, n_seeds) + "\n")


def _fmt(value: float) -> str:
    return "nan" if value != value else f"{value:.3g}"


def _cmd(c: tuple[float, float, float]) -> str:
    return "(" + ", ".join(f"{x:g}" for x in c) + ")"


def table(results: Sequence[Comparison]) -> str:
    """The comparisons as one markdown table: per case a row per judged figure (target, the
    policy's value and verdict, the controller's value at its best command), then the
    reported figures."""
    lines = ["| case | figure | target | policy | verdict | controller (best command) |", "|---|---|---|---|---|---|"]
    for r in results:
        name, ctl = r.compared.case.name, r.controller
        at = "" if r.best_command is None else _cmd(r.best_command)

        def ctl_cell(fig: str) -> str:
            return "-" if ctl is None else f"{_fmt(ctl.figures[fig])} at {at}"
        for target in r.compared.case.targets:
            unit = FIGURES[target.figure][0]
            if r.policy is None:
                value, verdict = "-", "-"
            else:
                v = r.policy.figures[target.figure]
                value = _fmt(v)
                verdict = "met" if target.met(v) else f"MISSED by {_fmt(target.miss(v))}" if v == v else "MISSED"
            lines.append(f"| {name} | {target.figure} | {f'{target} {unit}'.strip()} | {value} | {verdict} | "
                         f"{ctl_cell(target.figure)} |")
        for fig in r.compared.case.reported:
            pol = "-" if r.policy is None else _fmt(r.policy.figures[fig])
            lines.append(f"| {name} | {fig} | - | {pol} | | {ctl_cell(fig)} |")
    return "\n".join(lines)


def report(results: Sequence[Comparison], who: str, seeds: Sequence[int]) -> str:
    """A headline (``who``, the seeds, the policy's targets met) and :func:`table`."""
    met, judged = policy_targets_met(results)
    span = f"{seeds[0]}-{seeds[-1]}" if list(seeds) == list(range(seeds[0], seeds[-1] + 1)) else ",".join(map(str, seeds))
    return (f"{who} against the gait controller at its best command, seeds {span}: policy targets met "
            f"{met}/{judged}\n\n{table(results)}\n")


def policy_targets_met(results: Sequence[Comparison]) -> tuple[int, int]:
    """(targets the policy met, targets judged) over ``results`` (none without a policy)."""
    judged = [t.met(r.policy.figures[t.figure]) for r in results if r.policy is not None
              for t in r.compared.case.targets]
    return sum(judged), len(judged)


def select(names: Sequence[str] | None, cases: Sequence[ComparedCase] | None = None) -> list[ComparedCase]:
    """The cases named (all when None); an unknown name raises a ValueError listing them."""
    cases = list(ISSUE14_CASES if cases is None else cases)
    return cases if names is None else pick_named(cases, names, lambda c: c.case.name)


def _issue14_cases() -> tuple[ComparedCase, ...]:
    """Issue 14's targets (20 s each, pushes 15 s; the seeds are the caller's)."""
    no_fall = Target("falls", "<=", 0)
    fwd = tuple((v, 0.0, 0.0) for v in FORWARD_GRID)
    cases = []
    for vx in (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.694):
        targets = (no_fall, Target("speed_error", "<=", 0.07))
        if vx >= 0.2:  # path drift: at zero lateral command, per 10 m forward
            targets += (Target("path_drift", "<=", 0.2),)
        cases.append(ComparedCase(WalkCase(f"forward_{vx:g}", (vx, 0.0, 0.0), env_kwargs=NOMINAL, targets=targets,
                                           reported=("speed", "speed_error_1s", "heading_drift")),
                                  fwd, "speed_error", survival_first=False))
    for vy in (0.1, -0.1):
        cands = tuple((0.0, round(vy * k, 4), 0.0) for k in (0.5, 0.75, 1.0, 1.25, 1.5))
        cases.append(ComparedCase(WalkCase(f"lateral_{vy:+g}", (0.0, vy, 0.0), env_kwargs=NOMINAL,
                                           targets=(no_fall, Target("lateral_error", "<=", 0.25 * abs(vy))),
                                           reported=("lateral_speed", "speed")), cands, "lateral_error",
                                  survival_first=False))
    for rate in (0.5, -0.5):
        cands = tuple((0.0, 0.0, round(rate * k, 4)) for k in (0.8, 1.0, 1.2))
        cases.append(ComparedCase(WalkCase(f"yaw_{rate:+g}", (0.0, 0.0, rate), env_kwargs=NOMINAL,
                                           targets=(no_fall, Target("yaw_rate_error", "<=", 0.25 * abs(rate))),
                                           reported=("yaw_rate", "speed")), cands, "yaw_rate_error",
                                  survival_first=False))
    for vx in (0.1, 0.3, 0.5):  # the training's randomization, noise, latency: the policy's kwargs
        cases.append(ComparedCase(WalkCase(f"randomized_{vx:g}", (vx, 0.0, 0.0), env_kwargs=RANDOMIZED_PUSHES,
                                           targets=(Target("survival", ">=", 0.95),),
                                           reported=("survivors", "speed", "speed_error")), fwd, "speed_error"))
    push = 40.0
    for name, force in (("push_front", (-push, 0.0, 0.0)), ("push_behind", (push, 0.0, 0.0)),
                        ("push_left", (0.0, push, 0.0)), ("push_right", (0.0, -push, 0.0))):
        cases.append(ComparedCase(WalkCase(f"{name}_40N", (0.3, 0.0, 0.0), duration=15.0, env_kwargs=NOMINAL,
                                           push=ScriptedPush(force, 5.0, 0.1), targets=(Target("survival", ">=", 0.9),),
                                           reported=("survivors", "speed")), fwd, "speed_error"))
    for name, terrain, params, need in (("slope_+3", "slope", {"angle_deg": 3.0}, 1.0),
                                        ("slope_-3", "slope", {"angle_deg": -3.0}, 1.0),
                                        # each seed's start drawn within +-3 m across the one field
                                        # (the terrain's seed is fixed): 20 seeds walk 20 paths
                                        ("rough_1.5cm", "rough", {"amplitude": 0.015, "start_spread": 3.0}, 0.9)):
        kw = {**NOMINAL, "terrain": terrain, "terrain_params": params}
        cases.append(ComparedCase(WalkCase(name, (0.3, 0.0, 0.0), env_kwargs=kw,
                                           targets=(Target("survival", ">=", need),),
                                           reported=("survivors", "speed")), fwd, "speed_error"))
    return tuple(cases)


#: issue 14's cases (``eval/walk_v1_targets.py`` runs them)
ISSUE14_CASES: tuple[ComparedCase, ...] = _issue14_cases()
