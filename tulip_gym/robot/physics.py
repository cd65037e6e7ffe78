"""Physics stepping for one control step: substeps, mechanical work and divergence checks.

Every simulation loop of the package (the environments and the scripted get-up run) steps
MuJoCo through :class:`PhysicsStepper` (one ``MjData``) or, for many simulations at once,
:class:`tulip_gym.vector.physics.BatchPhysics` (a ``mujoco.batch.Batch``), so that three
things are done the same way:

* **Work at the physics rate.** After each ``mj_step`` the driven actuators' force and
  velocity of that step's state (``data.actuator_force``, ``data.actuator_velocity``, both
  computed by the same forward pass) are recorded, and the control step's work is

      W = sum_k sum_i |tau_ik * qd_ik| * timestep        (k: substeps, i: driven joints)

  i.e. the integral of the absolute mechanical power, both signs counted (the motors cannot
  recover energy). Sampling ``|tau qd|`` once per control step instead under-counts it
  by about 17 % on the get-up (the power peaks between samples).
* **Peak torque** over every substep, as a fraction of each motor's torque limit (the
  continuous one, ``torque_limit``, whatever limit the actuators run under: under the thermal
  motor model the ratio may exceed 1).
* **Mean squared torque** per joint over the substeps, what heats the motors
  (:mod:`tulip_gym.robot.motors`).
* **Divergence.** When the accelerations, velocities or positions turn non-finite or huge,
  MuJoCo warns (``mjWARN_BADQACC`` / ``BADQVEL`` / ``BADQPOS``) and resets the state to the
  model's default (time back to 0, the robot in ``qpos0``). Continuing from that silently
  teleports the robot; the stepper stops at the first such substep and reports the cause,
  so that the caller ends the episode.

Both steppers record the substeps into ``(B, nstep, n)`` arrays (B simulations; 1 for the
``MjData`` one) and reduce them with :func:`step_totals`, one implementation of the work and
peak for both, and both report a :class:`StepResult` of ``(B,)`` arrays.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

__all__ = ["PhysicsStepper", "StepResult", "DIVERGENCE_WARNINGS", "step_totals", "divergence_cause",
           "check_actuators"]

#: MuJoCo warnings that mean the simulation diverged (it auto-resets after each of them).
DIVERGENCE_WARNINGS: tuple[mujoco.mjtWarning, ...] = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQPOS,
)
_WARN_IDX = np.array([int(w) for w in DIVERGENCE_WARNINGS])


@dataclass(frozen=True)
class StepResult:
    """What one control step of physics did, per simulation (arrays over a leading batch axis)."""

    work: np.ndarray  #: (B,) integral of sum |tau qd| over the step [J]
    peak_torque_ratio: np.ndarray  #: (B,) max over substeps and joints of |tau| / torque limit
    mean_sq_torque: np.ndarray  #: (B, n) mean over the substeps of each driven joint's tau^2 [Nm^2]
    substeps: np.ndarray  #: (B,) physics steps actually taken (fewer than asked after a divergence)
    #: (B,) None, or what diverged (the MuJoCo warning, or "non-finite state")
    divergence: tuple[str | None, ...]

    @property
    def diverged(self) -> np.ndarray:
        """(B,) bool: which simulations diverged in this step."""
        return np.array([c is not None for c in self.divergence], dtype=bool)


def check_actuators(actuator_ids: np.ndarray, torque_limit: np.ndarray, nstep: int) -> tuple[slice | np.ndarray,
                                                                                             np.ndarray]:
    """Validate the driven actuators, their torque limits [N m] and the substep count; return
    the selection of the driven actuators (a slice when contiguous, the generated model's
    case) and the inverse limits."""
    ids = np.asarray(actuator_ids, dtype=int)
    limit = np.asarray(torque_limit, dtype=float)
    if ids.ndim != 1 or limit.shape != ids.shape:
        raise ValueError(f"need one torque limit per actuator, got {limit.shape} for {ids.shape}")
    if not np.all(limit > 0):
        raise ValueError(f"torque limits must be positive, got {limit}")
    if int(nstep) < 1:
        raise ValueError(f"nstep must be >= 1, got {nstep}")
    if ids.size and np.array_equal(ids, np.arange(ids[0], ids[0] + ids.size)):
        return slice(int(ids[0]), int(ids[0]) + ids.size), 1.0 / limit
    return ids, 1.0 / limit


def step_totals(force: np.ndarray, vel: np.ndarray, timestep: float, inv_limit: np.ndarray,
                short: dict[int, int] | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Work [J] and peak torque ratio of each simulation's control step, ``(B,)`` each, and
    each driven joint's mean tau^2 over the substeps [Nm^2], ``(B, n)``.

    ``force``, ``vel``: ``(B, nstep, n)`` C-contiguous records of the driven actuators' force
    and velocity after each substep. ``short`` maps the rows that took fewer substeps (a
    diverged simulation stops early) to their count; they, rare, are reduced one by one."""
    nsim = force.shape[0]
    work = np.abs(force * vel).reshape(nsim, -1).sum(-1) * timestep
    peak = (np.abs(force).max(axis=1) * inv_limit).max(-1)
    mean_sq = (force * force).mean(axis=1)
    for b, n in (short or {}).items():  # diverged: only the substeps taken
        f = force[b, :n]
        work[b] = float(np.abs(f * vel[b, :n]).sum()) * timestep
        peak[b] = float((np.abs(f).max(axis=0) * inv_limit).max()) if n else 0.0
        mean_sq[b] = (f * f).mean(axis=0) if n else 0.0
    return work, peak, mean_sq


def divergence_cause(now: np.ndarray, before: np.ndarray) -> str:
    """Name the divergence warnings whose counters differ between ``before`` and ``now``
    (the counters of :data:`DIVERGENCE_WARNINGS`, in order)."""
    names = [w.name for w, a, b in zip(DIVERGENCE_WARNINGS, now, before) if a != b]
    return ", ".join(names) if names else "state reset by MuJoCo (time went back)"


class PhysicsStepper:
    """Steps one ``MjData`` ``nstep`` physics steps at a time, accounting work and divergence.

    ``actuator_ids`` are the driven actuators (their joint transmissions make actuator force
    x actuator velocity the joint's mechanical power), ``torque_limit`` their limits [N m].
    The data's arrays are read through views bound once, so the per-substep cost is two
    small copies. Results are batches of one (:class:`StepResult`).
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, actuator_ids: np.ndarray,
                 torque_limit: np.ndarray, nstep: int) -> None:
        self._sel, self._inv_limit = check_actuators(actuator_ids, torque_limit, nstep)
        self.model, self.data = model, data
        self.nstep = int(nstep)
        n = np.asarray(actuator_ids).size
        self._force = np.zeros((1, self.nstep, n))
        self._vel = np.zeros((1, self.nstep, n))

    @property
    def substep_force(self) -> np.ndarray:
        """(nstep, n) the driven actuators' force [N m] after each substep of the last
        :meth:`step` (a copy; zeros before the first, stale rows past a divergence)."""
        return self._force[0].copy()

    def step(self, late: tuple[int, Callable[[], None]] | None = None) -> StepResult:
        """Take ``nstep`` physics steps (fewer if the simulation diverges). ``late`` = (k,
        apply): ``apply()`` (e.g. writing new setpoints) runs before substep k, or after the
        loop when it has not run by then (k = nstep, or a divergence ended the loop first), as
        ``BatchPhysics.step`` leaves the new controls in place (an action latency of k substeps)."""
        m, d, sel = self.model, self.data, self._sel
        force, vel = self._force[0], self._vel[0]
        warn0 = d.warning.number[_WARN_IDX].copy()
        af, av = d.actuator_force, d.actuator_velocity
        n = 0
        t_prev = d.time
        divergence = None
        at, apply = late if late is not None else (-1, None)
        for k in range(self.nstep):
            if k == at:
                apply()
                apply = None
            mujoco.mj_step(m, d)
            if not d.time > t_prev:  # MuJoCo reset the state after a bad-state warning
                divergence = divergence_cause(d.warning.number[_WARN_IDX], warn0)
                break
            t_prev = d.time
            force[k] = af[sel]
            vel[k] = av[sel]
            n = k + 1
        if apply is not None:
            apply()
        if divergence is None and not np.isfinite(d.qpos.sum() + d.qvel.sum() + d.act.sum()):
            divergence = "non-finite state"
        if divergence is None and np.any(d.warning.number[_WARN_IDX] != warn0):
            divergence = divergence_cause(d.warning.number[_WARN_IDX], warn0)
        work, peak, mean_sq = step_totals(self._force, self._vel, m.opt.timestep, self._inv_limit,
                                          {0: n} if n < self.nstep else None)
        return StepResult(work, peak, mean_sq, np.array([n]), (divergence,))
