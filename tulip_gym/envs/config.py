"""Task configuration, MuJoCo Playground style: one frozen dataclass per task.

Each task module defines a ``<Task>Config`` subclass of :class:`TaskConfig` holding every
number that makes the task (reward scales, margins, episode time, commands) with its default
in one place. An env is built from its config, with Gymnasium-style keyword overrides::

    gym.make("TulipWalk-v0")                                   # the defaults
    gym.make("TulipWalk-v0", w_energy=0.01, velocity_margin=0.3)
    gym.make("TulipWalk-v0", config=WalkConfig(episode_time=10.0))

``w_<term>`` sets the scale of reward term ``<term>`` (``reward_scales``), any other config
field by its name; the remaining keywords go to :class:`~tulip_gym.envs.base.TulipEnv`
(physics, actions, pushes, rendering). A task computes each reward term in an array method
``_term_<term>`` of its batched task (an unscaled value: bounded shaping terms in [0, 1],
costs <= 0), multiplied by its scale in one place (:func:`scaled_terms`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

__all__ = ["TaskConfig", "split_config", "scaled_terms"]


@dataclass(frozen=True)
class TaskConfig:
    """What every task has: its episode length and its reward scales (term -> scale >= 0)."""

    episode_time: float = 10.0  #: [s]; a whole number of control steps
    reward_scales: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        bad = {k: v for k, v in self.reward_scales.items()
               if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0)}
        if bad:
            raise ValueError(f"reward scales must be finite and >= 0 (each term carries its own "
                             f"sign), got {bad}")
        object.__setattr__(self, "reward_scales", {k: float(v) for k, v in self.reward_scales.items()})


C = TypeVar("C", bound=TaskConfig)


def split_config(default: C, config: C | None, kwargs: dict[str, Any]) -> tuple[C, dict[str, Any]]:
    """The task config (``config`` or ``default``, with the overrides in ``kwargs`` applied)
    and the keywords left for the base env.

    ``w_<term>`` must name a term of the config's ``reward_scales``; an unknown ``w_`` name is
    an error that lists the terms.
    """
    base = config if config is not None else default
    if not isinstance(base, type(default)):
        raise TypeError(f"config must be a {type(default).__name__}, got {type(base).__name__}")
    names = {f.name for f in dataclasses.fields(base)} - {"reward_scales"}
    scales = dict(base.reward_scales)
    fields_: dict[str, Any] = {}
    rest: dict[str, Any] = {}
    for key, value in kwargs.items():
        if key.startswith("w_"):
            term = key[2:]
            if term not in scales:
                raise ValueError(f"unknown reward term {term!r} ({key}); the terms of "
                                 f"{type(base).__name__} are {sorted(scales)}")
            scales[term] = value
        elif key in names:
            fields_[key] = value
        else:
            rest[key] = value
    return dataclasses.replace(base, reward_scales=scales, **fields_), rest


def scaled_terms(task: Any, names: Sequence[str], scales: Mapping[str, float], batch: int,
                 *args: Any) -> dict[str, np.ndarray]:
    """Each reward term of ``names``, scaled: ``scales[n] * task._term_<n>(*args)``, (batch,)
    each, in ``names``' order.

    A term at scale 0 is not computed (its entry is zeros, what the product would be for a
    finite term), so a term switched off in the config costs nothing per step. Term methods
    compute and change no task state (a task updates its state before it evaluates), so
    skipping one changes nothing else.
    """
    return {n: scales[n] * getattr(task, f"_term_{n}")(*args) if scales[n] != 0.0 else np.zeros(batch)
            for n in names}
