"""TulipGetUp-v0: get up from lying face down, on top of the scripted routine of ch. 3.

The episode starts prone (``params.GETUP_PRONE_POSE``, root pitched +90 deg about y) and lasts
``GETUP_EPISODE_TIME`` = 20 s (1000 control steps at 50 Hz). The scripted routine
(:class:`~tulip_gym.control.getup.GetUpRoutine`) runs every control step and sets the PID
gains of its state.

Action (12, [-1, 1]; 13 with ``tempo_range``):

* ``residual=True`` (default): ``q_set = q_routine + action_scale * a``, ``qd_set`` = the
  routine's; a zero action is the scripted routine (``eval/getup_baseline.py`` runs it so);
* ``tempo_range=(lo, hi)`` (residual mode only) adds a 13th entry, ``routine_pace`` p, that
  sets how fast the routine's clock runs: each control step it advances by ``rate * dt``
  with ``rate = 1 + p (hi - 1)`` for p >= 0 and ``1 + p (1 - lo)`` for p < 0 (p = 0: the
  scripted pace). The policy can so hurry the routine through postures where that is safe
  and slow it where it is not, besides correcting its setpoints;
* ``residual=False`` (learning from scratch): the action spans the joint ranges (see
  :class:`TulipEnv`); the routine still runs, for the observation and the shaping
  potential, but does not drive the joints.

Observation: the base parts (torso height, gravity in the torso frame, velocities, joints,
the routine's setpoints as ``reference``, foot forces, last action) plus ``routine_state``
(one-hot of the posture index), ``routine_progress`` (fraction of the current profile done),
``routine_error`` (sum |posture - q| [rad]) and ``time_left`` (fraction of the episode).

Reward per step (each term reported as ``info["reward_<name>"]``):

* ``progress``  w_progress * (gamma * Phi(s') - Phi(s)), potential-based shaping (Ng et al.
  1999) with Phi = (k + exp(-e / e_scale)) / (n_states - 1), k the routine's state and e its
  summed joint error: rewards advancing through the posture sequence, but its discounted sum
  telescopes, so it cannot be farmed by going back and forth;
* ``height``    w_height * tolerance(torso height, [0.9 h_stand, inf), margin 0.3 m);
* ``upright``   w_upright * tolerance(tilt, [0, max_tilt], margin 60 deg);
* ``energy``    -w_energy * sum |tau qd| [W];
* ``residual``  -w_residual * mean(a_joints^2);
* ``pace``      w_pace * (rate - 1), only with ``tempo_range``: pays for running the routine
  faster than scripted (bounded by the range), costs for running it slower;
* ``success``   on the step the standing criterion has held ``hold_time``: w_success plus
  what the height and upright terms could still pay until the time limit, so ending the
  episode by standing up is never worth less than lingering half-up to farm them.

Termination: success only (standing = tilt < 15 deg, torso height >= 90 % of 0.62 m, both soles
flat and loaded, held 2 s). The base environment's "fallen" test is not used: the robot starts
on the floor. The episode is truncated after ``episode_time`` (``episode_time / control_dt``
steps). At the end of an episode (success or the last step) ``info`` carries the episode
metrics ``success``, ``time_to_stand`` (NaN if it never stood), ``energy`` (integrated at the
physics rate) and ``peak_torque_ratio``, flat and under ``info["episode_metrics"]``;
``info["is_success"]`` is in every step's info.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tulip_gym.control.getup import (GetUpCommand, GetUpRoutine, StandCriterion, StandTimer,
                                     posture_vector)
from tulip_gym.control.pid import PidGains
from tulip_gym.envs.base import N_DRIVEN, N_JOINTS, TulipEnv
from tulip_gym.envs.rewards import tolerance
from tulip_gym.robot import params as P

__all__ = ["TulipGetUpEnv", "GetUpMeasure", "GetUpTrace", "PRONE_ROOT_QUAT", "prone_qpos"]

#: Root orientation of the prone start: +90 deg about y puts the torso front (+x) down and
#: the head (+z) forward along world +x.
PRONE_ROOT_QUAT = np.array([np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0])


def prone_qpos() -> np.ndarray:
    """The 14 joint angles of the prone start (driven from params, passive ankles 0)."""
    return np.concatenate([posture_vector(P.GETUP_PRONE_POSE.value), np.zeros(N_JOINTS - N_DRIVEN)])


@dataclass(frozen=True)
class GetUpMeasure:
    """The quantities of the standing criterion, measured in the simulation."""

    tilt: float  #: torso axis from vertical [rad]
    height: float  #: torso COM height [m]
    sole_tilts: tuple[float, float]  #: each sole's normal from vertical [rad] (left, right)
    sole_forces: tuple[float, float]  #: touch sensor of each sole [N] (left, right)


class TulipGetUpEnv(TulipEnv):
    """Get up from prone with the scripted routine as baseline and shaping (see module doc)."""

    def __init__(
        self,
        *,
        routine: GetUpRoutine | None = None,
        criterion: StandCriterion | None = None,
        gamma: float = 0.99,
        w_progress: float = 10.0,
        w_height: float = 0.5,
        w_upright: float = 0.5,
        w_energy: float = 0.002,
        w_residual: float = 0.05,
        w_success: float = 50.0,
        error_scale: float = 0.5,
        episode_time: float = P.GETUP_EPISODE_TIME.value,
        tempo_range: tuple[float, float] | None = None,
        w_pace: float = 1.0,
        **kwargs: Any,
    ) -> None:
        if not 0 < gamma <= 1:
            raise ValueError(f"gamma must be in (0, 1], got {gamma}")
        if tempo_range is not None:
            lo, hi = (float(x) for x in tempo_range)
            if not (0 < lo <= 1 <= hi and np.isfinite(hi)) or lo == hi:
                raise ValueError(f"tempo_range must be (lo, hi) with 0 < lo <= 1 <= hi, lo < hi; "
                                 f"got {tempo_range}")
            if not kwargs.get("residual", True):
                raise ValueError("tempo_range (the routine's pace) needs residual=True: from scratch "
                                 "the routine does not drive the joints")
            tempo_range = (lo, hi)
        weights = dict(progress=w_progress, height=w_height, upright=w_upright,
                       energy=w_energy, residual=w_residual, success=w_success, pace=w_pace)
        bad = {k: v for k, v in weights.items() if not (np.isfinite(v) and v >= 0)}
        if bad:
            raise ValueError(f"reward weights must be finite and >= 0, got {bad}")
        if not error_scale > 0:
            raise ValueError(f"error_scale must be positive, got {error_scale}")
        self.weights = weights
        self.gamma = float(gamma)
        self.error_scale = float(error_scale)
        self.routine = routine or GetUpRoutine()
        self.criterion = criterion or StandCriterion()
        self.timer = StandTimer(self.criterion)
        self.tempo_range = tempo_range
        self._rate = 1.0
        self._clock_offset = 0.0  # routine clock - sim time [s]; exactly 0 at the scripted pace
        self._cmd: GetUpCommand | None = None
        self._fresh = False
        self._phi = 0.0
        self._success = False
        self._done_now = False  # the standing hold completed in this step
        self._measured: GetUpMeasure | None = None
        self._standing = False
        super().__init__(episode_time=episode_time, **kwargs)

    # ------------------------------------------------------------------ task hooks
    def _task_action_names(self) -> tuple[str, ...]:
        return () if self.tempo_range is None else ("routine_pace",)

    def _apply_task_action(self, task_action: np.ndarray) -> None:
        assert self.tempo_range is not None
        lo, hi = self.tempo_range
        p = float(task_action[0])
        self._rate = 1.0 + p * (hi - 1.0) if p >= 0 else 1.0 + p * (1.0 - lo)

    @property
    def routine_clock(self) -> float:
        """The routine's time [s]: the sim time, shifted by the pace the policy chose."""
        return self.time + self._clock_offset

    def _default_gains(self) -> PidGains:
        return self.routine.gains[0]

    def _initial_qpos(self) -> np.ndarray:
        return prone_qpos()

    def _initial_root_quat(self) -> np.ndarray:
        return PRONE_ROOT_QUAT.copy()

    def _on_reset(self) -> None:
        q = self.robot.qpos(self.data)[:N_DRIVEN]
        self._rate, self._clock_offset = 1.0, 0.0
        self._cmd = self.routine.reset(self.routine_clock, q)
        self._fresh = True
        self.timer.reset()
        self._success = False
        self._done_now = False
        self._measured = None
        self._standing = False
        self._phi = self._potential()

    def _reference(self) -> tuple[np.ndarray, np.ndarray]:
        """The routine's setpoints; at reset the reset command, afterwards one routine step
        with the measured angles."""
        if self._fresh:
            self._fresh = False
        else:
            if self._rate != 1.0:
                self._clock_offset += (self._rate - 1.0) * self.dt
            self._cmd = self.routine.step(self.routine_clock, self.robot.qpos(self.data)[:N_DRIVEN])
        assert self._cmd is not None
        self.servos.set_gains(self._cmd.gains)
        return self._cmd.q_set.copy(), self._cmd.qd_set.copy()

    def _task_obs(self) -> dict[str, np.ndarray]:
        onehot = np.zeros(self.routine.n_states)
        progress, error = 0.0, 0.0
        if self._cmd is not None:
            onehot[self._cmd.state] = 1.0
            progress = self._cmd.progress
            error = self.routine.error(self.robot.qpos(self.data)[:N_DRIVEN])
        return {
            "routine_state": onehot,
            "routine_progress": np.array([progress]),
            "routine_error": np.array([error]),
            "time_left": np.array([max(0.0, 1.0 - self.time / self.episode_time)]),
        }

    def _potential(self) -> float:
        """Phi = (k + exp(-e / e_scale)) / (n_states - 1): progress through the postures."""
        e = self.routine.error(self.robot.qpos(self.data)[:N_DRIVEN])
        return (self.routine.state + float(np.exp(-e / self.error_scale))) / max(
            1, self.routine.n_states - 1)

    def measure(self) -> GetUpMeasure:
        """Tilt, torso height and sole state now (needs kinematics and sensors up to date)."""
        r, d = self.robot, self.data
        up = r.torso_up(d)
        tilts = tuple(
            float(np.arccos(np.clip(d.geom_xmat[r.sole_geom[s]].reshape(3, 3)[2, 2], -1, 1)))
            for s in P.SIDES
        )
        forces = tuple(float(r.sensor(d, f"{s}_foot_touch")[0]) for s in P.SIDES)
        return GetUpMeasure(tilt=float(np.arccos(np.clip(up[2], -1.0, 1.0))), height=r.torso_height(d),
                            sole_tilts=tilts, sole_forces=forces)  # type: ignore[arg-type]

    @property
    def measured(self) -> GetUpMeasure | None:
        """This step's measurement (None before the first step)."""
        return self._measured

    @property
    def standing(self) -> bool:
        """Whether this step meets the standing criterion (before it has held ``hold_time``)."""
        return self._standing

    def _update_task_state(self) -> None:
        """Measure the standing state once per step and advance the hold timer."""
        m = self._measured = self.measure()
        self._standing = self.criterion.standing(m.tilt, m.height, m.sole_tilts, m.sole_forces)
        self._done_now = self.timer.update(self.time, self._standing) and not self._success
        self._success = self._success or self._done_now

    def _reward_terms(self, action: np.ndarray) -> dict[str, float]:
        m = self._measured
        assert m is not None
        c = self.criterion
        done_now = self._done_now
        w = self.weights
        phi = self._potential()
        shaping = self.gamma * phi - self._phi
        self._phi = phi
        joints = action[:N_DRIVEN]
        terms = {
            "progress": w["progress"] * shaping,
            "height": w["height"] * tolerance(m.height, (c.height_fraction * c.stand_height, np.inf),
                                              margin=0.3),
            "upright": w["upright"] * tolerance(m.tilt, (0.0, c.max_tilt), margin=np.radians(60)),
            "energy": -w["energy"] * self.power(),
            "residual": -w["residual"] * float(np.mean(joints**2)),
            "success": (w["success"] + self._forgone_reward()) * float(done_now),
        }
        if self.tempo_range is not None:
            terms["pace"] = w["pace"] * (self._rate - 1.0)
        return terms

    def _forgone_reward(self) -> float:
        """The most the height and upright terms could still pay until the time limit.

        Paid with the success bonus, so that standing up (which ends the episode) is never
        worth less than staying near-standing without meeting the criterion to farm them."""
        steps_left = max(0, self.max_episode_steps - self._episode["steps"])
        return (self.weights["height"] + self.weights["upright"]) * steps_left

    def _terminated(self) -> bool:
        return self._success

    def _step_info(self) -> dict[str, Any]:
        info = super()._step_info()
        assert self._cmd is not None
        info["is_success"] = self._success
        info["routine_state"] = self._cmd.state
        info["routine_clock"] = self.routine_clock
        if self._success or self._episode["steps"] >= self.max_episode_steps:
            info.update(self.episode_metrics())  # also flat in info, where SB3's Monitor reads them
        return info

    def _episode_metrics(self) -> dict[str, float]:
        first = self.timer.first_success
        return {
            "success": float(self._success),
            "time_to_stand": float("nan") if first is None else first - self.criterion.hold_time,
            "final_state": float(self.routine.state),
        }


@dataclass
class GetUpTrace:
    """Samples of a get-up episode, one row per control step (taken after the step).

    A step hook: pass it as ``on_step`` to :func:`tulip_gym.policy.run_episode` (or call it
    after each ``env.step``); the figures and the baseline table read its arrays."""

    t: list[float] = field(default_factory=list)
    q: list[np.ndarray] = field(default_factory=list)  #: 14 joint angles [rad]
    q_set: list[np.ndarray] = field(default_factory=list)  #: 12 setpoints [rad]
    tau: list[np.ndarray] = field(default_factory=list)  #: 12 motor torques at the step's end [Nm]
    power: list[float] = field(default_factory=list)  #: mean sum |tau qd| over the step [W]
    state: list[int] = field(default_factory=list)
    height: list[float] = field(default_factory=list)
    tilt: list[float] = field(default_factory=list)
    standing: list[bool] = field(default_factory=list)
    qpos: list[np.ndarray] = field(default_factory=list)  #: full MuJoCo qpos (for rendering)

    def __call__(self, env: Any, action: Any = None, reward: float = 0.0,
                 info: dict[str, Any] | None = None) -> None:
        base: TulipGetUpEnv = env.unwrapped
        r, d = base.robot, base.data
        m = base.measured
        assert m is not None, "record after a step"
        self.t.append(base.time)
        self.q.append(r.qpos(d))
        self.q_set.append(base.setpoints)
        self.tau.append(r.actuator_torque(d))
        self.power.append(base.power())
        self.state.append(base.routine.state)
        self.height.append(m.height)
        self.tilt.append(m.tilt)
        self.standing.append(base.standing)
        self.qpos.append(d.qpos.copy())

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v) for k, v in self.__dict__.items()}
