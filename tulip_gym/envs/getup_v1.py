"""TulipGetUp-v1: get up from any fall with a routine that senses, and stay standing.

The v0 task starts prone only, runs a routine whose states end on time-outs and pays the
policy for the routine's pace directly (issue 15). TulipGetUp-v1 (``gym.make("TulipGetUp-v1")``,
the vector env ``gym.make_vec("TulipGetUp-v1", ...)``):

* **Starts** (``start=``): ``prone`` (v0's keyframe), ``supine`` (root pitched -90 deg about
  y: face up, head toward -x), ``left_side`` / ``right_side`` (the prone pose rolled +-90 deg
  about the body's long axis: lying on that side), ``side`` (either, drawn per episode) and
  ``random`` (a uniformly random root orientation, drawn per episode); every start has the
  prone pose's joint angles plus v0's reset noise and is placed with its lowest point on
  the ground, then let go: side and random starts fall and settle in the episode's first
  second(s).
* **The routine** is :func:`~tulip_gym.control.getup.sensing_routine`: it waits until the
  robot has settled, rolls from face up to face down when it lies face up, then runs the
  thesis' postures, each state ending on what the robot senses (attitude, feet contact,
  COM over the feet), time-outs only as a fallback. ``routine_pace=p`` runs its clock at a
  constant rate p (1 = scripted); ``pace_schedule={state: rate}`` runs it at a rate per
  routine state instead (``routine_pace`` in the states it does not name);
  ``tempo_range=(lo, hi)`` gives the policy a 13th action entry that sets the rate instead
  (v0's, without a reward for it), times the schedule's rate where there is one (the
  schedule is then the residual's base pace, as the routine's postures are its base pose).
* **The episode** goes on after the robot stood (v0's criterion held ``hold_time``): a
  standing phase of ``standing_time`` s (3 s) in which the torso must stay in the standing
  band (height >= 90 % of the standing height, tilt < 15 deg; a sole may lift and land). It
  ends (``terminated``) when the phase is complete (``info["success"]`` True) or when the
  torso leaves the band (a fall); else it is truncated at ``episode_time`` (25 s).
  ``info["success"]`` and ``info["time_to_stand"]`` (the stand's start as v0; inf until it
  stood) are in every step's info, and in ``info["episode_metrics"]`` at the end (there NaN
  unless it succeeded, as v0).
* **Rewards** (scales in :class:`GetUpV1Config`, ``info["reward_<term>"]``): ``progress``
  v0's potential-based shaping over the routine's states (its discounted sum telescopes);
  ``success`` on the step it stood, 1 - time_to_stand / episode_time (so standing sooner
  pays more); ``standing`` 1 per step of the standing phase; ``fall`` -1 on
  the step the standing phase breaks; ``energy`` - the step's mean power sum |tau qd| [W]
  from the work integrated at the physics rate. No term pays for an action entry.
* **Observation**: v0's, without the torso height and linear velocity that Tulip does not
  sense (``privileged_obs = False``, as TulipWalk-v1); ``sensor_noise=`` adds noise to it.
  The routine reads the simulator's exact IMU, foot forces and kinematics
  (:meth:`GetUpTask.senses <tulip_gym.envs.getup.GetUpTask.senses>`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tulip_gym.control.getup import GetUpRoutine, StandCriterion, sensing_routine
from tulip_gym.envs.getup import GetUpConfig, GetUpTask, TulipGetUpEnv
from tulip_gym.envs.kernels import EnvCore, Frame
from tulip_gym.robot import params as P

__all__ = ["START_POSES", "GetUpV1Config", "GetUpV1Task", "TulipGetUpV1Env", "pace_schedule_rates", "start_quaternion"]

#: the ``start=`` choices of TulipGetUp-v1
START_POSES = ("prone", "supine", "left_side", "right_side", "side", "random")


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions (w, x, y, z)."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def _axis_quat(axis: int, angle: float) -> np.ndarray:
    q = np.zeros(4)
    q[0], q[1 + axis] = math.cos(angle / 2), math.sin(angle / 2)
    return q


def start_quaternion(start: str) -> np.ndarray:
    """The root orientation (w, x, y, z) of a fixed start: ``prone`` pitched +90 deg about y
    (front down, head toward +x), ``supine`` -90 deg (front up, head toward -x), the sides
    the prone orientation rolled about the world x axis (the body's long axis lying down)
    by -90 deg (``left_side``: the left side down) or +90 deg (``right_side``)."""
    prone = _axis_quat(1, math.pi / 2)
    quats = {"prone": prone, "supine": _axis_quat(1, -math.pi / 2),
             "left_side": _quat_mul(_axis_quat(0, -math.pi / 2), prone),
             "right_side": _quat_mul(_axis_quat(0, math.pi / 2), prone)}
    if start not in quats:
        raise ValueError(f"start_quaternion takes one of {sorted(quats)}, got {start!r}")
    return quats[start]


@dataclass(frozen=True)
class GetUpV1Config(GetUpConfig):
    """TulipGetUp-v1's task settings (defaults here only; see the module doc)."""

    #: [s] 25: the slowest starts (face up, then the roll) stand after ~15 s, plus the 3 s phase
    episode_time: float = 25.0
    #: success 100: each second sooner pays 4 (100 / 25 s); standing 0.2 per step (30 over the
    #: 3 s phase) against the fall's 50; energy 0.002 per W, 0.1 per J at 50 Hz (the routine's
    #: ~90 J from prone cost 9, its ~200 J from face up 20): a second sooner is worth 40 J, so
    #: standing sooner comes first and wasted work still costs (at 0.0005 the residual runs
    #: spent 2-17 % more than the routine; a first run at 0.002 with v0's other scales lost
    #: get-ups); progress 20 over the routine's states
    reward_scales: dict[str, float] = field(default_factory=lambda: dict(
        progress=20.0, success=100.0, standing=0.2, fall=50.0, energy=0.002))
    start: str = "random"  #: one of :data:`START_POSES`
    routine_pace: float = 1.0  #: the routine clock's constant rate (without ``tempo_range``)
    #: the routine clock's rate per routine state (state index -> rate; ``routine_pace`` in the
    #: others); with ``tempo_range`` the base the policy's pace entry multiplies (1 in the others).
    #: Digit-string keys (a JSON export's) are read as indices. None = no schedule
    pace_schedule: dict[int, float] | None = None
    #: [s] of balanced standing after the robot stood (issue 15: at least 3 s)
    standing_time: float = 3.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.start not in START_POSES:
            raise ValueError(f"start must be one of {START_POSES}, got {self.start!r}")
        if not (self.routine_pace > 0 and math.isfinite(self.routine_pace)):
            raise ValueError(f"routine_pace must be positive and finite, got {self.routine_pace}")
        if self.tempo_range is not None and self.routine_pace != 1.0:
            raise ValueError("routine_pace fixes the routine's clock rate and tempo_range lets the policy set it: "
                             "give one of them")
        if not self.standing_time > 0:
            raise ValueError(f"standing_time must be positive [s], got {self.standing_time}")
        if self.pace_schedule is not None:
            object.__setattr__(self, "pace_schedule", pace_schedule_rates(self.pace_schedule))


def pace_schedule_rates(schedule: Any) -> dict[int, float]:
    """``pace_schedule`` as {state index: rate}: a mapping with int or digit-string keys and
    positive finite rates (ValueError naming the entry otherwise)."""
    if not isinstance(schedule, dict):
        raise ValueError(f"pace_schedule maps routine state indices to clock rates, got {schedule!r}")
    out = {}
    for key, rate in schedule.items():
        if isinstance(key, bool) or not (isinstance(key, int) or (isinstance(key, str) and key.isdigit())):
            raise ValueError(f"pace_schedule: keys are routine state indices, got {key!r}")
        try:
            value = float(rate)
        except (TypeError, ValueError):
            raise ValueError(f"pace_schedule: the rate of state {key} must be a number, got {rate!r}") from None
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"pace_schedule: the rate of state {key} must be positive and finite, got {rate!r}")
        out[int(key)] = value
    return out


class GetUpV1Task(GetUpTask):
    """TulipGetUp-v1's task (module doc): v0's routine clock, standing criterion and
    potential, with the standing phase, the v1 reward terms and the sensed observation."""

    privileged_obs = False

    def __init__(self, config: GetUpV1Config, *args: Any, **kwargs: Any) -> None:
        super().__init__(config, *args, **kwargs)
        batch = len(self.rate)
        schedule = config.pace_schedule or {}
        bad = sorted(k for k in schedule if not 0 <= k < self.routine.n_states)
        if bad:
            raise ValueError(f"pace_schedule names states {bad}; the routine has states 0..{self.routine.n_states - 1}")
        other = 1.0 if config.tempo_range is not None else config.routine_pace
        #: (n_states,) the clock's base rate in each routine state (module doc)
        self.base_rate = np.array([schedule.get(k, other) for k in range(self.routine.n_states)])
        self.complete = np.zeros(batch, dtype=bool)  #: (B,) the standing phase is complete
        self.fell = np.zeros(batch, dtype=bool)  #: (B,) the standing phase broke
        self._fell_now = np.zeros(batch, dtype=bool)

    def reset(self, frame: Frame, core: EnvCore, mask: np.ndarray,
              rngs: Sequence[np.random.Generator]) -> tuple[np.ndarray, np.ndarray]:
        out = super().reset(frame, core, mask, rngs)
        self.rate = np.where(mask, self.base_rate[self.routine_state.state], self.rate)
        self.complete = self.complete & ~mask
        self.fell = self.fell & ~mask
        self._fell_now = self._fell_now & ~mask
        return out

    def apply_task_action(self, task_action: np.ndarray) -> None:
        """v0's rate from the ``routine_pace`` entry, times the base rate of each row's routine
        state (1 without ``pace_schedule``)."""
        super().apply_task_action(task_action)
        self.rate = self.rate * self.base_rate[self.routine_state.state]

    def reference(self, frame: Frame, core: EnvCore) -> tuple[np.ndarray, np.ndarray]:
        """Without the pace entry, the clock runs at the base rate of each row's state (the
        schedule's, else ``routine_pace``); then v0's setpoints."""
        if self.config.tempo_range is None:
            self.rate = self.base_rate[self.routine_state.state]
        return super().reference(frame, core)

    def update(self, frame: Frame, core: EnvCore, live: np.ndarray) -> None:
        """v0's measurement, hold timer and potential; then the standing phase: it starts
        when the hold completes, breaks on a step that does not stand, completes
        ``standing_time`` after its start."""
        super().update(frame, core, live)
        in_phase = live & self.stood() & ~self.complete & ~self.fell
        # a fall: the torso leaves the standing band (a sole may lift and land)
        upright = self.criterion.upright(self.tilt, self.height)
        self._fell_now = in_phase & ~upright
        self.fell = self.fell | self._fell_now
        done = in_phase & upright & (frame.time - self.timer.first_success >= self.config.standing_time - 1e-9)
        self.complete = self.complete | done

    def stood(self) -> np.ndarray:
        """(B,) bool: the hold has completed this episode (the timer's first success)."""
        return np.isfinite(self.timer.first_success)

    def time_to_stand(self) -> np.ndarray:
        """(B,) when the stand began (the hold's start, as v0) [s]; NaN until it stood."""
        return self.timer.first_success - self.criterion.hold_time

    def evaluate(self, frame: Frame, core: EnvCore) -> tuple[dict[str, np.ndarray], np.ndarray, dict[str, np.ndarray]]:
        """v0's terms and info; terminated when the phase completes or breaks; ``success``
        (the phase completed) and ``time_to_stand`` in the info."""
        terms, _, info = super().evaluate(frame, core)
        info["is_success"] = self.complete
        info["success"] = self.complete
        t = self.time_to_stand()
        info["time_to_stand"] = np.where(np.isfinite(t), t, np.inf)  # inf (not NaN: equal to itself) until it stood
        info["stood"] = self.stood()
        return terms, self.complete | self.fell, info

    def episode_metrics(self, frame: Frame, core: EnvCore) -> dict[str, np.ndarray]:
        """``success`` (the standing phase completed), ``time_to_stand`` (NaN unless it
        succeeded), ``stood`` (the hold completed, phase or not) and ``final_state``."""
        out = super().episode_metrics(frame, core)
        out["success"] = np.where(self.complete, 1.0, 0.0)
        out["time_to_stand"] = np.where(self.complete, self.time_to_stand(), np.nan)
        out["stood"] = np.where(self.stood(), 1.0, 0.0)
        return out

    # ------------------------------------------------------------------ reward terms (unscaled), (core) -> (B,)
    def _term_success(self, core: EnvCore) -> np.ndarray:
        t = self.time_to_stand()
        return np.where(self.done_now, np.maximum(0.0, 1.0 - t / self.episode_time), 0.0)

    def _term_standing(self, core: EnvCore) -> np.ndarray:
        in_phase = self.stood() & ~self._fell_now
        return np.where(in_phase, 1.0, 0.0)

    def _term_fall(self, core: EnvCore) -> np.ndarray:
        return np.where(self._fell_now, -1.0, 0.0)


class TulipGetUpV1Env(TulipGetUpEnv):
    """TulipGetUp-v1 (module doc). ``config``: a :class:`GetUpV1Config`; keywords ``w_<term>``
    and its field names (``start``, ``routine_pace``, ...) override it, the rest go to the
    base env; ``routine`` defaults to :func:`~tulip_gym.control.getup.sensing_routine`,
    ``criterion`` to the thesis' standing test with ``params.GETUP_CONTACT_HOLD`` (how long a
    sole's press counts: a debounce of the touch sensor)."""

    CONFIG = GetUpV1Config
    TASK = GetUpV1Task

    def __init__(self, *, routine: GetUpRoutine | None = None, criterion: StandCriterion | None = None,
                 **kwargs: Any) -> None:
        super().__init__(routine=routine or sensing_routine(),
                         criterion=criterion or StandCriterion(contact_hold=P.GETUP_CONTACT_HOLD.value), **kwargs)

    def start_poses(self, rngs: Any, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Each episode's root orientation for ``start`` (module doc): ``side`` draws the side
        (one uniform per env), ``random`` a uniform orientation (four normals per env,
        normalised); the joints hold the prone pose."""
        start, n = self.config.start, len(ids)
        q = np.tile(self._initial_qpos(), (n, 1))
        if start == "side":
            sides = [start_quaternion("left_side" if rngs[i].uniform() < 0.5 else "right_side") for i in ids]
            return np.array(sides), q
        if start == "random":
            quats = np.array([rngs[i].standard_normal(4) for i in ids])
            return quats / np.linalg.norm(quats, axis=1, keepdims=True), q
        return np.tile(start_quaternion(start), (n, 1)), q
