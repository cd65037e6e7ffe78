"""TulipGetUp-v0: get up from lying face down, on top of the scripted routine of ch. 3.

The episode starts prone (the MJCF keyframe ``prone``: ``params.GETUP_PRONE_POSE``, root
pitched +90 deg about y) and lasts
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

Reward per step: ``scale x term`` (scales and margins in :class:`GetUpConfig`), each term
reported as ``info["reward_<name>"]``:

* ``progress``  gamma * Phi(s') - Phi(s), potential-based shaping (Ng et al. 1999) with
  Phi = (k + exp(-e / error_scale)) / (n_states - 1), k the routine's state and e its summed
  joint error: rewards advancing through the posture sequence, but its discounted sum
  telescopes, so it cannot be farmed by going back and forth;
* ``height``    tolerance(torso height, [0.9 h_stand, inf), margin ``height_margin`` = 0.3 m);
* ``upright``   tolerance(tilt, [0, max_tilt], margin ``upright_margin`` = 60 deg);
* ``energy``    - mean sum |tau qd| over the step [W];
* ``residual``  - mean(a_joints^2);
* ``pace``      rate - 1, only with ``tempo_range``: pays for running the routine faster than
  scripted (bounded by the range), costs for running it slower;
* ``success``   1 on the step the standing criterion has held ``hold_time``;
* ``forgone``   on that step, what the height and upright terms could still pay until the
  time limit (scale 1: in full), so ending the episode by standing up is never worth less
  than lingering half-up to farm them.

Termination: success only (standing = tilt < 15 deg, torso height >= 90 % of 0.62 m, both soles
flat and loaded, held 2 s). The base environment's "fallen" test is not used: the robot starts
on the floor. The episode is truncated after ``episode_time`` (``episode_time / control_dt``
steps). At the end of an episode (success or the last step) ``info`` carries the episode
metrics ``success``, ``time_to_stand`` (NaN if it never stood), ``energy`` (integrated at the
physics rate) and ``peak_torque_ratio``, flat and under ``info["episode_metrics"]``;
``info["is_success"]`` is in every step's info.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tulip_gym.control.getup import GetUpCommand, GetUpRoutine, StandCriterion, StandTimer
from tulip_gym.control.pid import PidGains
from tulip_gym.envs.base import N_DRIVEN, TulipEnv
from tulip_gym.envs.config import TaskConfig, split_config
from tulip_gym.envs.rewards import tolerance
from tulip_gym.robot import params as P

__all__ = ["TulipGetUpEnv", "GetUpConfig", "GetUpMeasure", "GetUpTrace"]


@dataclass(frozen=True)
class GetUpConfig(TaskConfig):
    """TulipGetUp-v0's task settings (defaults here only; see the module doc)."""

    episode_time: float = P.GETUP_EPISODE_TIME.value
    reward_scales: dict[str, float] = field(default_factory=lambda: dict(
        progress=10.0, height=0.5, upright=0.5, energy=0.002, residual=0.05, success=50.0,
        forgone=1.0, pace=1.0))
    gamma: float = 0.99  #: discount of the progress potential (PPO's gamma)
    error_scale: float = 0.5  #: [rad] summed joint error where the potential's fraction is 1/e
    height_margin: float = 0.3  #: [m] below the standing band where ``height`` is 0.1
    upright_margin: float = math.radians(60)  #: [rad] beyond ``max_tilt`` where ``upright`` is 0.1
    #: (lo, hi): a 13th action entry sets the routine's clock rate in [lo, hi]; None = off
    tempo_range: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 0 < self.gamma <= 1:
            raise ValueError(f"gamma must be in (0, 1], got {self.gamma}")
        for name in ("error_scale", "height_margin", "upright_margin"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if self.tempo_range is not None:
            lo, hi = (float(x) for x in self.tempo_range)
            if not (0 < lo <= 1 <= hi and math.isfinite(hi)) or lo == hi:
                raise ValueError(f"tempo_range must be (lo, hi) with 0 < lo <= 1 <= hi, lo < hi; "
                                 f"got {self.tempo_range}")
            object.__setattr__(self, "tempo_range", (lo, hi))

@dataclass(frozen=True)
class GetUpMeasure:
    """The quantities of the standing criterion, measured in the simulation."""

    tilt: float  #: torso axis from vertical [rad]
    height: float  #: torso COM height [m]
    sole_tilts: tuple[float, float]  #: each sole's normal from vertical [rad] (left, right)
    sole_forces: tuple[float, float]  #: touch sensor of each sole [N] (left, right)


class TulipGetUpEnv(TulipEnv):
    """Get up from prone with the scripted routine as baseline and shaping (see module doc)."""

    #: lying face down: ``getup_prone_pose``, the root pitched +90 deg about y (torso front
    #: down, head forward along +x), as the MJCF keyframe ``prone`` holds it
    START_KEYFRAME = "prone"

    def __init__(self, *, config: GetUpConfig | None = None, routine: GetUpRoutine | None = None,
                 criterion: StandCriterion | None = None, **kwargs: Any) -> None:
        """``config``: a :class:`GetUpConfig`; keywords ``w_<term>`` and config field names
        (``tempo_range``, ``gamma``, ...) override it, the rest go to
        :class:`~tulip_gym.envs.base.TulipEnv`. ``routine`` and ``criterion``: the scripted
        routine and the standing criterion (the thesis' by default)."""
        self.config, kwargs = split_config(GetUpConfig(), config, kwargs)
        if self.config.tempo_range is not None and not kwargs.get("residual", True):
            raise ValueError("tempo_range (the routine's pace) needs residual=True: from scratch "
                             "the routine does not drive the joints")
        self.routine = routine or GetUpRoutine()
        self.criterion = criterion or StandCriterion()
        self.timer = StandTimer(self.criterion)
        self.tempo_range = self.config.tempo_range
        self._rate = 1.0
        self._clock_offset = 0.0  # routine clock - sim time [s]; exactly 0 at the scripted pace
        self._cmd: GetUpCommand | None = None
        self._fresh = False
        self._phi = 0.0
        self._success = False
        self._done_now = False  # the standing hold completed in this step
        self._measured: GetUpMeasure | None = None
        self._standing = False
        self._shaping = 0.0
        super().__init__(**kwargs)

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
        return (self.routine.state + float(np.exp(-e / self.config.error_scale))) / max(
            1, self.routine.n_states - 1)

    def measure(self) -> GetUpMeasure:
        """Tilt, torso height and sole state now (needs kinematics and sensors up to date)."""
        r, d = self.robot, self.data
        tilts = tuple(
            float(np.arccos(np.clip(d.geom_xmat[r.sole_geom[s]].reshape(3, 3)[2, 2], -1, 1)))
            for s in P.SIDES
        )
        forces = tuple(float(r.sensor(d, f"{s}_foot_touch")[0]) for s in P.SIDES)
        return GetUpMeasure(tilt=self.tilt(), height=r.torso_height(d),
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
        phi = self._potential()
        self._shaping = self.config.gamma * phi - self._phi
        self._phi = phi

    # ------------------------------------------------------------------ reward terms
    def _reward_term_names(self) -> list[str]:
        names = list(self.config.reward_scales)
        return names if self.tempo_range is not None else [n for n in names if n != "pace"]

    def _reward_progress(self) -> float:
        return self._shaping

    def _reward_height(self) -> float:
        m, c = self._measured, self.criterion
        assert m is not None
        return tolerance(m.height, (c.height_fraction * c.stand_height, np.inf), margin=self.config.height_margin)

    def _reward_upright(self) -> float:
        m = self._measured
        assert m is not None
        return tolerance(m.tilt, (0.0, self.criterion.max_tilt), margin=self.config.upright_margin)

    def _reward_energy(self) -> float:
        return -self.power()

    def _reward_residual(self) -> float:
        return -float(np.mean(self._last_action[:N_DRIVEN] ** 2))

    def _reward_success(self) -> float:
        return float(self._done_now)

    def _reward_forgone(self) -> float:
        """On success, the most the height and upright terms could still pay until the time
        limit, so that standing up (which ends the episode) is never worth less than staying
        near-standing without meeting the criterion to farm them."""
        if not self._done_now:
            return 0.0
        steps_left = max(0, self.max_episode_steps - self._episode["steps"])
        scales = self.config.reward_scales
        return (scales["height"] + scales["upright"]) * steps_left

    def _reward_pace(self) -> float:
        return self._rate - 1.0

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
