"""Which domain-randomization draws go with the falls of a randomized walk case.

A ``randomized_*`` case of issue 14 (:mod:`tulip_gym.joystick_audit`) judges survival under the
policy's training randomization; when it misses, the question is which draws the falls come
with. :func:`falls_by_draw` runs a case for a policy (or the gait controller alone) on many
seeds, reads each seed's draws from the vector env (``randomization_draws``: the same seeds give
the same draws, the draws come after the reset's others) and its fall from MuJoCo state
(:func:`tulip_gym.audit.run_case`: the torso's height and tilt), optionally with the
randomization's ranges changed (``ranges``; ``only`` drops the others) and the random pushes
set. :func:`draw_summary` compares the fallen seeds' draws with the survivors' (a draw with
several entries, e.g. ``body_mass`` per body, by its mean), :func:`binned` counts falls over
bins of one draw.

Session 16 (docs/walk_v1.md): the shipped policy's falls under the randomization at 0.5 m/s
come with the torso COM more than 1 cm from its modelled place.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from tulip_gym.audit import WalkCase, make_case_env, run_case
from tulip_gym.envs.randomization import DomainRandomization

__all__ = ["FallsAndDraws", "falls_by_draw", "draw_summary", "binned"]


@dataclass
class FallsAndDraws:
    """Per seed: its draws (name -> (N,) the draw's mean over its entries), whether it fell
    and when [s] (NaN: survived), judged from MuJoCo state."""

    seeds: tuple[int, ...]
    draws: dict[str, np.ndarray]
    fell: np.ndarray
    end_time: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        return {"seeds": list(self.seeds), "draws": {k: v.tolist() for k, v in self.draws.items()},
                "fell": self.fell.tolist(), "end_time": [None if np.isnan(t) else float(t) for t in self.end_time]}


def falls_by_draw(case: WalkCase, seeds: Sequence[int], policy: Callable[[np.ndarray], Any] | None,
                  base_kwargs: Mapping[str, Any], ranges: Mapping[str, tuple[float, float]] | None = None,
                  only: bool = False, push_force: float | None = None, nthread: int | None = 1,
                  env_id: str = "TulipWalk-v1") -> FallsAndDraws:
    """Run ``case`` on ``seeds`` for ``policy`` (None: the gait controller alone) in ``env_id``
    with ``base_kwargs`` (the policy's training kwargs) whose randomization ranges ``ranges``
    replace (``only``: the only ones drawn; the others at their nominal values) and, if
    ``push_force`` is given, the case's random pushes at that force [N] (0: none)."""
    if "randomization" in case.env_kwargs:
        raise ValueError(f"case {case.name!r} sets its own randomization (a nominal case); its draws are "
                         f"not the policy's: use a randomized_* case")
    kwargs = dict(base_kwargs)
    current = {} if only else dict(kwargs.get("randomization") or {})
    current.update({k: (float(lo), float(hi)) for k, (lo, hi) in (ranges or {}).items()})
    if not current:
        raise ValueError("no randomization to draw: give ranges, or a base whose training randomizes")
    kwargs["randomization"] = DomainRandomization.coerce(current)  # an unknown draw refused by name
    if push_force is not None:
        if not push_force >= 0:
            raise ValueError(f"push_force must be >= 0 N, got {push_force}")
        case = replace(case, env_kwargs={**case.env_kwargs, "push_force": float(push_force)})
    seeds = tuple(int(s) for s in seeds)
    envs = make_case_env(case, len(seeds), nthread=nthread, env_id=env_id, base_kwargs=kwargs)
    try:
        envs.reset(seed=list(seeds))
        raw = envs.unwrapped.randomization_draws
    finally:
        envs.close()
    result = run_case(case, seeds, nthread=nthread, policy=policy, env_id=env_id, base_kwargs=kwargs)
    draws = {k: np.asarray(v, float).reshape(len(seeds), -1).mean(axis=1) for k, v in raw.items()}
    return FallsAndDraws(seeds, draws, result.per_seed["fell"] > 0, np.asarray(result.per_seed["end_time"], float))


def draw_summary(fd: FallsAndDraws) -> list[tuple[str, float, float, float]]:
    """Per draw that varies: (name, mean over the fallen seeds, mean over the survivors, the
    correlation of the draw with falling); NaN where a group is empty."""
    rows = []
    for name, v in fd.draws.items():
        if np.ptp(v) == 0:
            continue
        fallen = float(v[fd.fell].mean()) if fd.fell.any() else float("nan")
        stood = float(v[~fd.fell].mean()) if (~fd.fell).any() else float("nan")
        r = float(np.corrcoef(v, fd.fell)[0, 1]) if 0 < fd.fell.sum() < len(v) else float("nan")
        rows.append((name, fallen, stood, r))
    return rows


def binned(fd: FallsAndDraws, name: str, edges: Sequence[float]) -> list[tuple[float, float, int, int]]:
    """Falls over the bins [edges[i], edges[i + 1]) of draw ``name`` (the last bin closed):
    (lo, hi, seeds in it, falls among them)."""
    if name not in fd.draws:
        raise ValueError(f"no draw {name!r} in this run; its draws are {sorted(fd.draws)}")
    e = np.asarray(edges, float)
    if e.ndim != 1 or len(e) < 2 or not np.all(np.diff(e) > 0):
        raise ValueError(f"bin edges must be at least two increasing numbers, got {list(edges)}")
    v = fd.draws[name]
    rows = []
    for i, (lo, hi) in enumerate(zip(e[:-1], e[1:])):
        inside = (v >= lo) & ((v <= hi) if i == len(e) - 2 else (v < hi))
        rows.append((float(lo), float(hi), int(inside.sum()), int((inside & fd.fell).sum())))
    return rows
