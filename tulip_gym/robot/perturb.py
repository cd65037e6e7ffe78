"""Model perturbations: the same robot on a changed model (floor friction, body masses).

A :class:`ModelPerturbation` is an experiment setting, not a robot number (so it has no row in
the parameter table): a frozen, validated description of how the compiled model differs from
the generated one, applied in place to an ``MjModel`` before anything simulates it. The envs
take it as ``perturbation=`` (:class:`~tulip_gym.envs.base.TulipEnv`); the vector env builds its
batch from its template env's model, so the batch simulates the perturbed model too.

What it changes (each a scale factor > 0; 1 leaves the field as it is, untouched):

* ``floor_friction``: the floor geom's three friction coefficients (sliding, torsional,
  rolling). MuJoCo mixes the two geoms' frictions of a contact by their maximum (equal
  ``geom_priority``), so a lower floor friction alone would change nothing against the
  robot's feet (0.5 each, app. E.2); the floor's priority is raised above every other
  geom's, which makes its (scaled) friction the contact's. Its other contact parameters
  (condim, solref) equal the feet's, so the priority changes nothing else.
* ``robot_mass``: every body of the robot (all but the world body), mass and rotational
  inertia alike (a uniformly denser robot of the same shape: the inertia scales with the mass).
* ``body_mass``: bodies by name (e.g. ``{"torso": 1.15}``), mass and inertia, on top of
  ``robot_mass`` (the factors multiply).

The constants derived from the masses (``body_subtreemass``, the inverse weights) are
recomputed (``mj_setConst``), so that what reads them (the walk task's weight ``m g``)
follows.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any, TypeVar

import mujoco

__all__ = ["ModelPerturbation", "FLOOR_GEOM", "raise_floor_priority", "coerce_settings"]

T = TypeVar("T")

#: the floor geom of the scene (``robot/mjcf.py``'s scene)
FLOOR_GEOM = "floor"


def raise_floor_priority(model: mujoco.MjModel, floor: int) -> None:
    """Raise geom ``floor``'s ``geom_priority`` above every other geom's, so that its friction
    is that of its contacts (MuJoCo mixes equal-priority geoms' frictions by their maximum)."""
    others = [g for g in range(model.ngeom) if g != floor]
    model.geom_priority[floor] = int(model.geom_priority[others].max(initial=0)) + 1


def coerce_settings(cls: type[T], value: Any, keyword: str) -> T:
    """An instance of the frozen settings dataclass ``cls`` from itself, a mapping of its fields
    (what a config file gives; an unknown field is a ValueError naming it) or None (its
    default); anything else is a TypeError naming the env keyword ``keyword``."""
    if value is None:
        return cls()
    if isinstance(value, cls):
        return value
    if isinstance(value, Mapping):
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(value) - known)
        if unknown:
            raise ValueError(f"unknown {cls.__name__} fields {unknown}; the fields are {sorted(known)}")
        return cls(**value)
    raise TypeError(f"{keyword} must be a {cls.__name__}, a mapping of its fields or None, got {value!r}")


def _check_scale(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
        raise ValueError(f"ModelPerturbation.{name} must be a finite scale factor > 0, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class ModelPerturbation:
    """How a model differs from the generated one (see the module doc); the default changes
    nothing. ``body_mass`` may be given as a mapping; it is kept as sorted (name, scale) pairs
    (hashable, comparable)."""

    floor_friction: float = 1.0  #: scale of the floor geom's friction [-]
    robot_mass: float = 1.0  #: scale of every robot body's mass and inertia [-]
    body_mass: tuple[tuple[str, float], ...] = field(default=())  #: (body name, scale) pairs [-]

    def __post_init__(self) -> None:
        _check_scale("floor_friction", self.floor_friction)
        _check_scale("robot_mass", self.robot_mass)
        pairs = self.body_mass.items() if isinstance(self.body_mass, Mapping) else self.body_mass
        try:
            items = [(name, value) for name, value in pairs]
        except (TypeError, ValueError):
            raise ValueError(f"ModelPerturbation.body_mass must map body names to scales, got "
                             f"{self.body_mass!r}") from None
        names = [name for name, _ in items]
        if any(not isinstance(n, str) or not n for n in names) or len(set(names)) != len(names):
            raise ValueError(f"ModelPerturbation.body_mass needs distinct body names, got {names}")
        checked = tuple(sorted((n, _check_scale(f"body_mass[{n!r}]", v)) for n, v in items))
        object.__setattr__(self, "floor_friction", float(self.floor_friction))
        object.__setattr__(self, "robot_mass", float(self.robot_mass))
        object.__setattr__(self, "body_mass", checked)

    @classmethod
    def coerce(cls, value: ModelPerturbation | Mapping[str, Any] | None) -> ModelPerturbation:
        """A :class:`ModelPerturbation` from itself, a mapping of its fields (what a config
        file gives) or None (no perturbation)."""
        return coerce_settings(cls, value, "perturbation")

    @property
    def is_identity(self) -> bool:
        """True when it changes nothing."""
        return self == ModelPerturbation()

    def body_scales(self, model: mujoco.MjModel) -> dict[str, float]:
        """The mass scale of every robot body this perturbation changes, by name (bodies it
        leaves alone are absent). An unknown body name raises a ValueError naming the bodies."""
        bodies = [model.body(i).name for i in range(1, model.nbody)]  # 0 is the world
        unknown = [n for n, _ in self.body_mass if n not in bodies]
        if unknown:
            raise ValueError(f"ModelPerturbation.body_mass: the model has no robot body {unknown}; "
                             f"its bodies are {bodies}")
        own = dict(self.body_mass)
        scales = {n: self.robot_mass * own.get(n, 1.0) for n in bodies}
        return {n: s for n, s in scales.items() if s != 1.0}

    def apply(self, model: mujoco.MjModel) -> None:
        """Change ``model`` in place (see the module doc); the identity leaves it untouched."""
        scales = self.body_scales(model)
        if self.floor_friction != 1.0:
            floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM)
            if floor < 0:
                raise ValueError(f"ModelPerturbation.floor_friction: the model has no geom named {FLOOR_GEOM!r}")
            model.geom_friction[floor] *= self.floor_friction
            raise_floor_priority(model, floor)
        for name, scale in scales.items():
            body = model.body(name).id
            model.body_mass[body] *= scale
            model.body_inertia[body] *= scale
        if scales:
            mujoco.mj_setConst(model, mujoco.MjData(model))
