"""Domain randomization: the robot's model drawn anew at every reset, per env, as data.

A :class:`DomainRandomization` is a frozen, validated set of ranges (each a ``(lo, hi)`` pair,
drawn uniformly); the default randomizes nothing. The envs take it as ``randomization=``
(:class:`~tulip_gym.envs.base.TulipEnv`; the vector env passes it to its template like every
keyword). At every reset each env draws from its own generator (``draw_uniform``, so env i of
the vector env draws what the single env seeded ``seed + i`` draws), *after* every other
draw of the reset (reset noise, first push, the task's draws such as the walk command), so a
seed gives the same start, pushes and commands with randomization on or off.

What is drawn, in this order (every field is drawn once any range is set; a field left at its
default then draws its identity value exactly):

1. ``floor_friction`` (1 value): scale of the floor geom's three friction coefficients. As
   for :class:`~tulip_gym.robot.perturb.ModelPerturbation`, the floor's ``geom_priority`` is
   raised at construction (only when this range is set) so that its friction is the
   contact's (MuJoCo otherwise mixes by the maximum, and a lower floor friction would change
   nothing against the feet's 0.5).
2. ``body_mass`` (one per robot body, 15, in body id order, each independently): scale of the
   body's mass and rotational inertia (the inertia scales with the mass: a denser body of the
   same shape).
3. ``torso_com_x``, ``torso_com_y``, ``torso_com_z`` (1 each) [m]: offset of the torso's
   center of mass in its body frame (``body_ipos``).
4. ``torque_limit`` (one per driven motor, 12, thesis order): scale of the motor's torque
   limit. It multiplies whatever limit the actuators run under: the continuous limit, or the
   thermal motor model's of each step (:meth:`TulipKernel.torque_limit
   <tulip_gym.envs.kernels.TulipKernel.torque_limit>`); ``peak_torque_ratio`` stays relative
   to the nominal continuous limit.
5. ``kp``, then ``kv`` (one per driven joint, 12 each): scales of the PID servos' position
   and velocity gains, on top of whatever gains are set (the task's default gains, the get-up
   routine's gains per state): :class:`~tulip_gym.envs.servos.ServoBank` and
   :class:`~tulip_gym.vector.physics.BatchPhysics` hold the scale and write ``gain x scale``.
6. ``ankle_stiffness`` (one per passive ankle, 2, left then right): scale of the ``ankle_x``
   joints' spring stiffness (``jnt_stiffness``).
7. ``joint_damping`` (one per robot joint, 14, thesis order): scale of the joint's damping
   (``dof_damping``).

The model fields are written from the nominal values kept at construction (so draws never
compound over resets), and the constants derived from the masses and COM are recomputed
(``mj_setConst``; the vector env's ``Batch.set_const``). The nominal model is the one the env
loaded, after its ``perturbation=``: randomization scales the perturbed model's values.

Not randomized here: latency, sensor noise, pushes (``push_force`` has its own keywords).
What the task computed from the model at construction keeps the nominal values (the walk
task's weight ``m g`` for ``cost_of_transport``); a task that reads sensors at reset
(``reset_reads_sensors``: the walk controller's first call) reads them before this reset's
draws are applied, as the draws come last; what an episode is measured from (the walk task's
start COM) is read in ``BatchedTask.started``, after them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

import mujoco
import numpy as np

from tulip_gym.envs.kernels import draw_uniform
from tulip_gym.robot import params as P
from tulip_gym.robot.model import TulipModel
from tulip_gym.robot.perturb import FLOOR_GEOM, coerce_settings, raise_floor_priority

__all__ = ["DomainRandomization", "DomainRandomizer", "MODEL_FIELDS"]

Range = tuple[float, float]

#: the model fields a randomized reset writes (per simulation in the vector env)
MODEL_FIELDS = ("geom_friction", "body_mass", "body_inertia", "body_ipos", "jnt_stiffness", "dof_damping")

#: the offset fields, [m]; every other field is a scale factor [-]
_OFFSETS = ("torso_com_x", "torso_com_y", "torso_com_z")


@dataclass(frozen=True)
class DomainRandomization:
    """Per-episode ranges ``(lo, hi)``, drawn uniformly (see the module doc for what each
    changes, how many values it draws and in which order). A scale's identity is ``(1, 1)``,
    an offset's ``(0, 0)``; the default randomizes nothing."""

    floor_friction: Range = (1.0, 1.0)  #: scale of the floor's friction [-]
    body_mass: Range = (1.0, 1.0)  #: scale of each robot body's mass and inertia, per body [-]
    torso_com_x: Range = (0.0, 0.0)  #: torso COM offset along its x axis [m]
    torso_com_y: Range = (0.0, 0.0)  #: along its y axis [m]
    torso_com_z: Range = (0.0, 0.0)  #: along its z axis [m]
    torque_limit: Range = (1.0, 1.0)  #: scale of each driven motor's torque limit [-]
    kp: Range = (1.0, 1.0)  #: scale of each driven servo's position gain [-]
    kv: Range = (1.0, 1.0)  #: scale of each driven servo's velocity gain [-]
    ankle_stiffness: Range = (1.0, 1.0)  #: scale of each passive ankle's spring stiffness [-]
    joint_damping: Range = (1.0, 1.0)  #: scale of each robot joint's damping [-]

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            try:
                lo, hi = (float(v) for v in value)
            except (TypeError, ValueError):
                raise ValueError(f"DomainRandomization.{f.name} must be a (lo, hi) pair of numbers, "
                                 f"got {value!r}") from None
            if not (math.isfinite(lo) and math.isfinite(hi)):
                raise ValueError(f"DomainRandomization.{f.name} must be finite, got {value!r}")
            if lo > hi:
                raise ValueError(f"DomainRandomization.{f.name}: lo > hi in {value!r}")
            if f.name not in _OFFSETS and lo <= 0:
                raise ValueError(f"DomainRandomization.{f.name} is a scale factor and must be > 0, got {value!r}")
            object.__setattr__(self, f.name, (lo, hi))

    @classmethod
    def coerce(cls, value: DomainRandomization | Mapping[str, Any] | bool | None) -> DomainRandomization:
        """A :class:`DomainRandomization` from itself, a mapping of its fields (what a config
        file gives), or None / False (no randomization)."""
        return coerce_settings(cls, None if value is False else value, "randomization")

    @property
    def is_off(self) -> bool:
        """True when it randomizes nothing (then nothing is drawn and the model is untouched)."""
        return self == DomainRandomization()


class DomainRandomizer:
    """Draws a :class:`DomainRandomization` per env and turns the draws into model values,
    for the single env (one ``MjModel``) and the vector env (the batch's rows) alike.

    Built from the env's model as loaded (perturbed, not yet randomized): it keeps the
    nominal values of the fields it writes, and raises the floor's contact priority when the
    floor friction is randomized (a change of ``model``, before the vector env copies it)."""

    def __init__(self, config: DomainRandomization, robot: TulipModel) -> None:
        self.config = config
        model = robot.model
        self._floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM)
        if config.floor_friction != (1.0, 1.0):
            if self._floor < 0:
                raise ValueError(f"DomainRandomization.floor_friction: the model has no geom named {FLOOR_GEOM!r}")
            raise_floor_priority(model, self._floor)
        self._torso = robot.torso_id
        self._ankles = np.array([model.joint(f"{s}_ankle_x").id for s in P.SIDES])
        self._dofs = np.asarray(robot.dof_adr)
        #: the nominal values of :data:`MODEL_FIELDS` (copies of the loaded model's)
        self.nominal = {name: getattr(model, name).copy() for name in MODEL_FIELDS}
        n_body = model.nbody - 1  # all but the world body
        #: what each draw is, in draw order: (name, values per env)
        self.layout: tuple[tuple[str, int], ...] = (
            ("floor_friction", 1), ("body_mass", n_body), ("torso_com_x", 1), ("torso_com_y", 1),
            ("torso_com_z", 1), ("torque_limit", len(P.DRIVEN_JOINTS)), ("kp", len(P.DRIVEN_JOINTS)),
            ("kv", len(P.DRIVEN_JOINTS)), ("ankle_stiffness", len(self._ankles)),
            ("joint_damping", len(self._dofs)))

    def draw(self, rngs: Sequence[np.random.Generator], ids: np.ndarray) -> dict[str, np.ndarray]:
        """The draws of the envs ``ids``, each from its own generator, in the module's order:
        ``{name: (len(ids), count)}`` (:attr:`layout` gives the names and counts)."""
        return {name: draw_uniform(rngs, ids, *getattr(self.config, name), size)
                for name, size in self.layout}

    def identity(self, n: int) -> dict[str, np.ndarray]:
        """What ``n`` envs of the nominal model would have drawn (scales 1, offsets 0)."""
        return {name: np.full((n, size), 0.0 if name in _OFFSETS else 1.0) for name, size in self.layout}

    def model_values(self, draws: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The values of :data:`MODEL_FIELDS` for the envs of ``draws``: ``{field: (n, *shape)}``,
        the nominal values scaled (offset) by the draws; call ``mj_setConst`` after writing."""
        n = draws["floor_friction"].shape[0]
        out = {name: np.repeat(value[None], n, axis=0) for name, value in self.nominal.items()}
        if self._floor >= 0:
            out["geom_friction"][:, self._floor] *= draws["floor_friction"]
        mass = draws["body_mass"]
        out["body_mass"][:, 1:] *= mass
        out["body_inertia"][:, 1:] *= mass[..., None]
        com = np.concatenate([draws[name] for name in _OFFSETS], axis=-1)
        out["body_ipos"][:, self._torso] += com
        out["jnt_stiffness"][:, self._ankles] *= draws["ankle_stiffness"]
        out["dof_damping"][:, self._dofs] *= draws["joint_damping"]
        return out
