"""N Tulip simulations on one ``mujoco.batch.Batch``: control steps, resets, the frame.

:class:`BatchPhysics` does for N simulations what
:class:`~tulip_gym.robot.physics.PhysicsStepper` does for one ``MjData``, with the same
results bit for bit (``mujoco.batch`` steps each row as ``mj_step`` steps an ``MjData``, the
solver's warm start included, at any thread count):

* **Substeps and work.** A control step is one ``Batch.rollout(nstep)`` that records the
  actuators' force and velocity after every substep (``Batch.step(nstep=k)`` keeps only the
  last substep's derived fields); the work and peak torque come from those records through
  :func:`~tulip_gym.robot.physics.step_totals`, as for the single env. One rollout call is
  about 10 % faster than ``nstep`` calls of ``step(nstep=1)`` at N = 64 on 2 threads (the
  threads meet once per control step instead of once per substep) and as fast as a bare
  ``step(nstep=k)``.
* **Divergence.** The rollout stops a simulation whose warning counters rise, at that
  substep (any warning, also one that is not a divergence). The single env's rule is
  finer: it stops only where MuJoCo reset the state (time went back). So the rows whose
  counters rose, rare, are put back to the state they had before the step (the state rows
  are saved before each rollout) and stepped again substep by substep under the single
  env's rule (:meth:`BatchPhysics._substeps`), which gives their exact records, substep
  counts and causes. Non-finite states and divergence warnings without a reset are caught
  at the end of the step, as for the single env.
* **Resets** (:meth:`BatchPhysics.reset`): ``Batch.reset`` of the rows (MuJoCo's defaults),
  the start pose written into their state, the robot placed on the ground from the rows'
  kinematics (``forward(stage=mjSTAGE_POS)``, then
  :meth:`~tulip_gym.robot.terrain.Terrain.clearance`), as ``reset_model`` does for one.

* **Gains per simulation** (:meth:`BatchPhysics.set_gains`): the PID servos' gains are model
  fields (``actuator_gainprm``, ``actuator_biasprm``, as :class:`~tulip_gym.envs.servos.ServoBank`
  writes them for one ``MjModel``); the first call gives them per-simulation values
  (``Batch.expand``), then each call writes the rows whose gains change. Each row's kp and kv
  are written times its scale (:meth:`BatchPhysics.set_gain_scale`, the episode's domain
  randomization, 1 by default), as :class:`~tulip_gym.envs.servos.ServoBank` does.
* **Model fields per simulation** (:meth:`BatchPhysics.set_model_rows`): a randomized reset
  writes its rows' masses, COM, friction, stiffness and damping (``Batch.expand``), then
  ``Batch.set_const`` of those rows recomputes the constants derived from them.

The batch is not persistent (an ``MjData`` per thread): every field the envs read is one
that each call computes (state, kinematics, sensors, actuator force and velocity).
"""

from __future__ import annotations

import os

import mujoco
import numpy as np
from mujoco.batch import Batch

from tulip_gym.envs.kernels import FRAME_FIELDS, Frame
from tulip_gym.robot.model import TulipModel
from tulip_gym.robot.terrain import Terrain
from tulip_gym.robot.physics import (DIVERGENCE_WARNINGS, StepResult, check_actuators, divergence_cause,
                                     step_totals)

__all__ = ["BatchPhysics", "BatchFrame", "default_threads"]

_WARN_IDX = np.array([int(w) for w in DIVERGENCE_WARNINGS])
_RECORD = ("actuator_force", "actuator_velocity")


def default_threads() -> int:
    """The CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


class BatchFrame(Frame):
    """The batch's rows as a :class:`~tulip_gym.envs.kernels.Frame`: live ``(N, ...)`` views
    (state fields writable, derived fields read-only and refreshed by every call)."""

    def __init__(self, batch: Batch) -> None:
        for name in FRAME_FIELDS:
            setattr(self, name, batch.bind(name))
        self._time = batch.bind("time")

    @property
    def time(self) -> np.ndarray:
        return self._time


class BatchPhysics:
    """``nsim`` simulations of ``model`` stepped ``nstep`` substeps per control step.

    ``robot`` names the driven actuators (their torque limits) and the bodies the resets
    need; ``terrain`` the ground the resets place the robot on (the model's); ``nthread`` threads step the rows (the caller's thread among them)."""

    def __init__(self, model: mujoco.MjModel, nsim: int, nthread: int, robot: TulipModel, nstep: int,
                 terrain: Terrain = Terrain()) -> None:
        if int(nsim) < 1:
            raise ValueError(f"need at least one simulation, got {nsim}")
        if int(nthread) < 1:
            raise ValueError(f"nthread must be >= 1, got {nthread}")
        self._sel, self._inv_limit = check_actuators(robot.actuator_ids, robot.torque_limit, nstep)
        self.model = model
        self.robot = robot
        self.terrain = terrain
        self.nsim, self.nstep = int(nsim), int(nstep)
        self.batch = Batch(model, self.nsim, nthread=int(nthread))
        self.frame = BatchFrame(self.batch)
        b = self.batch
        self._af, self._av = b.bind("actuator_force"), b.bind("actuator_velocity")
        nact = self._af.shape[1]
        self._rec = {name: np.empty((self.nsim, self.nstep, nact)) for name in _RECORD}
        self._all = isinstance(self._sel, slice) and self._sel == slice(0, nact)
        self._saved = np.empty_like(b.state)
        self._timestep = float(model.opt.timestep)
        self._gainprm: np.ndarray | None = None  # per-simulation servo gains, once set_gains expands them
        self._biasprm: np.ndarray | None = None
        act = robot.actuator_ids
        # every row's gains as set (before the scales), from the model: (nsim, 12) each
        self._kp = np.tile(-model.actuator_biasprm[act, 1], (self.nsim, 1))
        self._kv = np.tile(-model.actuator_biasprm[act, 2], (self.nsim, 1))
        self._ki = np.tile(model.actuator_gainprm[act, 0], (self.nsim, 1))
        self._kp_scale = np.ones((self.nsim, len(act)))
        self._kv_scale = np.ones((self.nsim, len(act)))
        self._forcerange: np.ndarray | None = None  # per-simulation torque limits, once set_torque_limit expands them

    @property
    def nthread(self) -> int:
        return self.batch.nthread

    # ------------------------------------------------------------------ control steps
    def step(self, late: tuple[np.ndarray, np.ndarray] | None = None) -> StepResult:
        """Take ``nstep`` substeps in every simulation (fewer in one that diverges). ``late`` =
        (delay (nsim,) int, ctrl (nsim, nu)): simulation i keeps its current controls for
        ``delay[i]`` substeps, then runs on ``ctrl[i]`` (an action latency; ``delay = nstep``:
        the next period's start), as the single env's ``PhysicsStepper.step(late=...)``."""
        b = self.batch
        warn0 = b.warning[:, :, 1].copy()  # the counters (mjWarningStat: lastinfo, number)
        np.copyto(self._saved, b.state)
        control = None
        if late is not None:
            delay, new = late
            old = self.frame.ctrl.copy()
            switched = np.arange(self.nstep)[None, :, None] >= delay[:, None, None]  # (nsim, nstep, 1)
            control = np.where(switched, new[:, None, :], old[:, None, :])
        rec = b.rollout(self.nstep, control=control, control_spec=int(mujoco.mjtState.mjSTATE_CTRL),
                        record=_RECORD, out=self._rec)
        force, vel = rec["actuator_force"], rec["actuator_velocity"]
        if not self._all:
            force, vel = np.ascontiguousarray(force[:, :, self._sel]), np.ascontiguousarray(vel[:, :, self._sel])
        divergence: list[str | None] = [None] * self.nsim
        short: dict[int, int] = {}
        rose = np.flatnonzero((b.warning[:, :, 1] != warn0).any(-1))
        if rose.size:  # rare: redo those rows under the single env's rule
            b.state[rose] = self._saved[rose]
            b.warning[rose, :, 1] = warn0[rose]
            short, divergence = self._substeps(rose, force, vel, warn0[:, _WARN_IDX], control)
        st = self.frame
        finite = np.isfinite(st.qpos.sum(-1) + st.qvel.sum(-1) + st.act.sum(-1))
        for i in np.flatnonzero(~finite):
            if divergence[i] is None:
                divergence[i] = "non-finite state"
        for i in rose:  # a divergence warning without MuJoCo's reset
            now = b.warning[i, _WARN_IDX, 1]
            if divergence[i] is None and np.any(now != warn0[i, _WARN_IDX]):
                divergence[i] = divergence_cause(now, warn0[i, _WARN_IDX])
        substeps = np.full(self.nsim, self.nstep)
        for i, n in short.items():
            substeps[i] = n
        work, peak, mean_sq = step_totals(force, vel, self._timestep, self._inv_limit, short)
        if late is not None:  # the new controls hold from here on (also where delay = nstep)
            self.frame.ctrl[...] = late[1]
        return StepResult(work, peak, mean_sq, substeps, tuple(divergence))

    def _substeps(self, ids: np.ndarray, force: np.ndarray, vel: np.ndarray, warn0: np.ndarray,
                  control: np.ndarray | None = None) -> tuple[dict[int, int], list[str | None]]:
        """Step rows ``ids`` one substep at a time under the single env's rule (stop a row
        where its time does not advance: MuJoCo reset it), writing their records into
        ``force``/``vel`` (with ``control``, (nsim, nstep, nu), the controls of each substep);
        returns the rows that stopped early with their substep counts,
        and every row's divergence cause (None for the rows that ran through)."""
        b, sel = self.batch, self._sel
        time = self.frame.time
        divergence: list[str | None] = [None] * self.nsim
        short: dict[int, int] = {}
        active = np.asarray(ids, dtype=np.int64)
        t_prev = time[active].copy()
        for k in range(self.nstep):
            if control is not None:  # the rollout's controls of this substep
                self.frame.ctrl[active] = control[active, k]
            b.step(active, nstep=1)
            t = time[active]
            ok = t > t_prev
            for i in active[~ok]:
                short[int(i)] = k
                divergence[int(i)] = divergence_cause(b.warning[i, _WARN_IDX, 1], warn0[i])
            active, t_prev = active[ok], t[ok]
            force[active, k] = self._af[active][:, sel]
            vel[active, k] = self._av[active][:, sel]
            if not active.size:
                break
        return short, divergence

    # ------------------------------------------------------------------ servo gains
    def set_gains(self, rows: np.ndarray, kp: np.ndarray, ki: np.ndarray, kv: np.ndarray) -> None:
        """Give the driven servos of the simulations in ``rows`` ((nsim,) bool) the PID gains
        kp, ki, kv ((nsim, 12) each, read in those rows), in the model fields
        :class:`~tulip_gym.envs.servos.ServoBank` writes for one model (``biasprm[1] = -kp``,
        ``biasprm[2] = -kv``, ``gainprm[0] = ki``); the other simulations keep theirs."""
        ids = np.flatnonzero(rows)
        if not ids.size:
            return
        self._kp[ids], self._ki[ids], self._kv[ids] = kp[ids], ki[ids], kv[ids]
        self._write_gains(ids)

    def set_gain_scale(self, ids: np.ndarray, kp_scale: np.ndarray, kv_scale: np.ndarray) -> None:
        """Scale kp and kv of the simulations ``ids`` (kp_scale, kv_scale: (len(ids), 12)) on
        top of their gains, now and for every later :meth:`set_gains`, until the next call."""
        self._kp_scale[ids], self._kv_scale[ids] = kp_scale, kv_scale
        self._write_gains(ids)

    def _write_gains(self, ids: np.ndarray) -> None:
        """Write rows ``ids``' gains x scales into their per-simulation model fields."""
        if self._gainprm is None:
            self._gainprm = self.batch.expand("actuator_gainprm")
            self._biasprm = self.batch.expand("actuator_biasprm")
        assert self._biasprm is not None
        act = self.robot.actuator_ids
        sel = np.ix_(ids, act)
        self._biasprm[sel + (1,)] = -(self._kp[ids] * self._kp_scale[ids])
        self._biasprm[sel + (2,)] = -(self._kv[ids] * self._kv_scale[ids])
        self._gainprm[sel + (0,)] = self._ki[ids]

    # ------------------------------------------------------------------ model fields
    def set_model_rows(self, ids: np.ndarray, values: dict[str, np.ndarray]) -> None:
        """Give the simulations ``ids`` their own values of model fields (``{field: (len(ids),
        *shape)}``, MjModel names), then recompute their derived constants (``set_const``)."""
        for name, value in values.items():
            self.batch.expand(name)[ids] = value
        self.batch.set_const(ids)

    # ------------------------------------------------------------------ torque limits
    def set_torque_limit(self, limit: np.ndarray) -> None:
        """Give the driven servos of every simulation the torque limits ``limit`` ((nsim, 12)
        [Nm]) as their ``forcerange`` (-limit, limit), the field the single env writes in its
        model (the thermal motor model's limit per control step)."""
        if self._forcerange is None:
            self._forcerange = self.batch.expand("actuator_forcerange")
        act = self.robot.actuator_ids
        self._forcerange[:, act, 0] = -limit
        self._forcerange[:, act, 1] = limit

    # ------------------------------------------------------------------ resets
    def reset(self, ids: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Start rows ``ids`` (sorted) from MuJoCo's defaults with joint state ``qpos``
        (len(ids), nq) and ``qvel`` (len(ids), nv), the PID integrals zeroed, then shift
        each root vertically so that its lowest collision point touches the floor (as
        :meth:`~tulip_gym.robot.model.TulipModel.place_on_floor`). The controls are the
        caller's to write; :meth:`forward` then computes the rows' derived fields."""
        b, f, r = self.batch, self.frame, self.robot
        b.reset(ids, stage=mujoco.mjtStage.mjSTAGE_NONE)
        f.qpos[ids] = qpos
        f.qvel[ids] = qvel
        b.forward(ids, stage=mujoco.mjtStage.mjSTAGE_POS)  # kinematics, as mj_kinematics
        gap = self.terrain.clearance(r, f.geom_xpos[ids], f.geom_xmat[ids])
        z = r.root_qpos_adr + 2
        f.qpos[ids, z] = f.qpos[ids, z] - gap  # as TulipEnv._place_on_ground
        f.act[ids] = 0.0  # the servos' integral states (ServoBank.reset)

    def forward(self, ids: np.ndarray | None = None) -> None:
        """``mj_forward`` of rows ``ids`` (all if None)."""
        self.batch.forward(ids)
