"""Physics stepping for one control step: substeps, mechanical work and divergence checks.

Every simulation loop of the package (the environments and the scripted get-up run) steps
MuJoCo through :class:`PhysicsStepper`, so that three things are done the same way:

* **Work at the physics rate.** After each ``mj_step`` the driven actuators' force and
  velocity of that step's state (``data.actuator_force``, ``data.actuator_velocity``, both
  computed by the same forward pass) are recorded, and the control step's work is

      W = sum_k sum_i |tau_ik * qd_ik| * timestep        (k: substeps, i: driven joints)

  i.e. the integral of the absolute mechanical power, both signs counted (the motors cannot
  recover energy). Sampling ``|tau qd|`` once per control step instead under-counts it
  by about 17 % on the get-up (the power peaks between samples).
* **Peak torque** over every substep, as a fraction of each motor's torque limit.
* **Divergence.** When the accelerations, velocities or positions turn non-finite or huge,
  MuJoCo warns (``mjWARN_BADQACC`` / ``BADQVEL`` / ``BADQPOS``) and resets the state to the
  model's default (time back to 0, the robot in ``qpos0``). Continuing from that silently
  teleports the robot; the stepper stops at the first such substep and reports the cause,
  so that the caller ends the episode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

__all__ = ["PhysicsStepper", "StepResult", "DIVERGENCE_WARNINGS"]

#: MuJoCo warnings that mean the simulation diverged (it auto-resets after each of them).
DIVERGENCE_WARNINGS: tuple[mujoco.mjtWarning, ...] = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQPOS,
)
_WARN_IDX = np.array([int(w) for w in DIVERGENCE_WARNINGS])


@dataclass(frozen=True)
class StepResult:
    """What one control step of physics did."""

    work: float  #: integral of sum |tau qd| over the step [J]
    peak_torque_ratio: float  #: max over substeps and joints of |tau| / torque limit
    substeps: int  #: physics steps actually taken (fewer than asked after a divergence)
    divergence: str | None  #: None, or what diverged (the MuJoCo warning, or "non-finite state")

    @property
    def diverged(self) -> bool:
        return self.divergence is not None


class PhysicsStepper:
    """Steps one ``MjData`` ``nstep`` physics steps at a time, accounting work and divergence.

    ``actuator_ids`` are the driven actuators (their joint transmissions make actuator force
    x actuator velocity the joint's mechanical power), ``torque_limit`` their limits [N m].
    The data's arrays are read through views bound once, so the per-substep cost is two
    small copies.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, actuator_ids: np.ndarray,
                 torque_limit: np.ndarray, nstep: int) -> None:
        ids = np.asarray(actuator_ids, dtype=int)
        limit = np.asarray(torque_limit, dtype=float)
        if ids.ndim != 1 or limit.shape != ids.shape:
            raise ValueError(f"need one torque limit per actuator, got {limit.shape} for {ids.shape}")
        if not np.all(limit > 0):
            raise ValueError(f"torque limits must be positive, got {limit}")
        if int(nstep) < 1:
            raise ValueError(f"nstep must be >= 1, got {nstep}")
        self.model, self.data = model, data
        self.nstep = int(nstep)
        self._inv_limit = 1.0 / limit
        # contiguous actuators (the generated model's case) are read as a slice view
        if ids.size and np.array_equal(ids, np.arange(ids[0], ids[0] + ids.size)):
            sel: slice | np.ndarray = slice(int(ids[0]), int(ids[0]) + ids.size)
        else:
            sel = ids
        self._sel = sel
        self._force = np.zeros((self.nstep, ids.size))
        self._vel = np.zeros((self.nstep, ids.size))

    def step(self) -> StepResult:
        """Take ``nstep`` physics steps (fewer if the simulation diverges)."""
        m, d, sel = self.model, self.data, self._sel
        force, vel = self._force, self._vel
        warn0 = d.warning.number[_WARN_IDX].copy()
        af, av = d.actuator_force, d.actuator_velocity
        n = 0
        t_prev = d.time
        divergence = None
        for k in range(self.nstep):
            mujoco.mj_step(m, d)
            if not d.time > t_prev:  # MuJoCo reset the state after a bad-state warning
                divergence = self._cause(warn0)
                break
            t_prev = d.time
            force[k] = af[sel]
            vel[k] = av[sel]
            n = k + 1
        if divergence is None and not math.isfinite(float(d.qpos.sum() + d.qvel.sum() + d.act.sum())):
            divergence = "non-finite state"
        if divergence is None and np.any(d.warning.number[_WARN_IDX] != warn0):
            divergence = self._cause(warn0)
        f = force[:n]
        work = float(np.abs(f * vel[:n]).sum()) * m.opt.timestep
        peak = float((np.abs(f).max(axis=0) * self._inv_limit).max()) if n else 0.0
        return StepResult(work, peak, n, divergence)

    def _cause(self, warn0: np.ndarray) -> str:
        now = self.data.warning.number[_WARN_IDX]
        names = [w.name for w, a, b in zip(DIVERGENCE_WARNINGS, now, warn0) if a != b]
        return ", ".join(names) if names else "state reset by MuJoCo (time went back)"
