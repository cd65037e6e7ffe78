"""The scripted getting-up routine of thesis ch. 3 (app. E.6, F): a posture state machine.

The routine holds a sequence of target postures (12 driven joint angles each). In state k it
moves the setpoints from where they were to posture k along a jerk-sine profile
(:class:`~tulip_gym.control.profile.JerkSineProfile`) and sets the state's PID gains. It goes
to state k+1 when (app. F, ``stateMachine``)::

    sum_i |posture_k,i - q_i| < epsilon      (the 12 driven joints, measured angles)
    and  t > t_mid                           (past the middle of the current profile)

and the new profile then starts from the *current setpoints* (which may still be short of
posture k when the error is already small). The app. F code increments the state without a
bound; here the last posture is held (the index saturates).

Two additions the thesis describes in ch. 3 but whose code is not in app. F:

* the shoulder "impulse" between postures iv and vi (§3.1-3.2: "this motion profile is not
  used for the shoulder joints at the moment of giving the impulse"): on leaving the
  impulse state, the shoulders move along a profile of their own, much shorter duration,
  so their servos saturate and throw the robot's weight back over the feet;
* a time-out (``timeout``, optional): if the error criterion is not met ``timeout`` seconds
  after the current profile has ended, the routine moves on anyway (``None`` = wait
  forever, as in the thesis). In contact-rich postures (arms on the floor, joints against
  end-stops) the summed error never falls below the thesis' epsilon, so without it the
  routine stalls.

The routine reads only time and the 12 measured joint angles; it never touches MuJoCo or an
environment, so the same object drives the plain simulation, the Gymnasium environment (as
the baseline of residual policies and as the source of its shaping reward) and tests.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from tulip_gym.control.pid import PidGains, gains_from_bandwidth
from tulip_gym.control.profile import JerkSineProfile, duration_for_acceleration
from tulip_gym.robot import params as P

__all__ = [
    "GetUpCommand",
    "GetUpRoutine",
    "StandCriterion",
    "posture_vector",
    "thesis_postures",
    "getup_gains",
]

N_DRIVEN = len(P.DRIVEN_JOINTS)


def posture_vector(posture: dict[str, float]) -> np.ndarray:
    """The 12 driven angles of a posture given per joint kind (both sides equal) or per
    joint name (``left_knee``); a joint name overrides its kind. Missing joints are errors."""
    out = np.full(N_DRIVEN, np.nan)
    for i, name in enumerate(P.DRIVEN_JOINTS):
        kind = name.split("_", 1)[1]
        if name in posture:
            out[i] = posture[name]
        elif kind in posture:
            out[i] = posture[kind]
    if np.any(np.isnan(out)):
        missing = [n for n, v in zip(P.DRIVEN_JOINTS, out) if np.isnan(v)]
        raise KeyError(f"posture lacks joints {missing}")
    return out


def thesis_postures() -> np.ndarray:
    """The get-up postures of ``params.GETUP_POSTURES`` as a (n_states, 12) array [rad]."""
    return np.array([posture_vector(p) for p in P.GETUP_POSTURES.value])


def getup_gains(bandwidth: dict[str, float], integral_ratio: float | None = None,
                zeta: float | None = None,
                inertia: dict[str, float] | None = None) -> PidGains:
    """PID gains of one get-up state from per-joint-kind bandwidths [rad/s].

    kp = I w^2, kv = 2 zeta I w, ki = r w kp (``gains_from_bandwidth``) with the joint
    inertia estimates ``params.GETUP_JOINT_INERTIA``, damping ratio zeta (0.7, §3.2) and
    integral ratio r (``params.GETUP_INTEGRAL_RATIO``).
    """
    zeta = P.GETUP_ZETA.value if zeta is None else zeta
    ratio = P.GETUP_INTEGRAL_RATIO.value if integral_ratio is None else integral_ratio
    inertia_vec = posture_vector(P.GETUP_JOINT_INERTIA.value if inertia is None else inertia)
    w = posture_vector(bandwidth)
    return gains_from_bandwidth(inertia_vec, w, zeta=zeta, integral_ratio=ratio)


@dataclass(frozen=True)
class GetUpCommand:
    """What the routine asks of the servos for the coming control step."""

    q_set: np.ndarray  #: 12 position setpoints [rad]
    qd_set: np.ndarray  #: 12 velocity setpoints [rad/s]
    gains: PidGains  #: the state's PID gains
    state: int  #: index of the posture being moved to / held
    progress: float  #: fraction of the current profile elapsed, in [0, 1]
    error: float  #: sum of |posture - q| over the 12 driven joints [rad]
    changed: bool  #: True on the step the state advanced


class GetUpRoutine:
    """Posture state machine of app. F (see module doc).

    Args:
        postures: (n_states, 12) target angles [rad], thesis joint order.
        gains: one :class:`PidGains` per state.
        epsilon: transition threshold on the summed absolute error [rad].
        duration: fixed profile duration [s] (app. F: 2 s), or one per state (the move
            *into* state k lasts ``duration[k]``; entry 0 is unused, see ``first_duration``);
            ``None`` uses eq. 3.3 with ``a_max`` instead.
        a_max: acceleration bound [rad/s^2] of eq. 3.3, used when ``duration`` is None
            (``min_duration`` is then the shortest move).
        impulse_state: the state whose *exit* move the shoulders make as an impulse (the
            move from posture iv/vi to vii), or ``None`` for no impulse.
        impulse_duration: the shoulders' profile duration on that move [s].
        impulse_joints: joint names that make the impulse (the two shoulders).
        timeout: advance anyway this long after the profile ended [s] (None = thesis: wait
            forever for the epsilon criterion).
        first_duration: duration of the first move, from the measured start pose to
            posture 0 [s] (app. F starts with a 4 s move).
    """

    def __init__(
        self,
        postures: np.ndarray | None = None,
        gains: Sequence[PidGains] | None = None,
        *,
        epsilon: float = P.GETUP_EPSILON.value,
        duration: float | Sequence[float] | None = P.GETUP_STATE_DURATION.value,
        a_max: float | None = None,
        min_duration: float = P.GETUP_DURATION.value,
        impulse_state: int | None = P.GETUP_IMPULSE_STATE.value,
        impulse_duration: float = P.GETUP_IMPULSE_DURATION.value,
        impulse_joints: Sequence[str] = ("left_shoulder", "right_shoulder"),
        timeout: float | None = P.GETUP_TIMEOUT.value,
        first_duration: float = P.GETUP_FIRST_DURATION.value,
    ) -> None:
        self.postures = thesis_postures() if postures is None else np.array(postures, dtype=float)
        if self.postures.ndim != 2 or self.postures.shape[1] != N_DRIVEN or len(self.postures) < 1:
            raise ValueError(f"postures must have shape (n_states >= 1, {N_DRIVEN}), "
                             f"got {self.postures.shape}")
        if not np.all(np.isfinite(self.postures)):
            raise ValueError("postures must be finite")
        self.n_states = len(self.postures)
        if gains is None:
            gains = [getup_gains(b) for b in P.GETUP_BANDWIDTH.value]
        self.gains = list(gains)
        if len(self.gains) != self.n_states:
            raise ValueError(f"need one PidGains per state ({self.n_states}), got {len(self.gains)}")
        if not epsilon > 0:
            raise ValueError(f"epsilon must be positive, got {epsilon}")
        if duration is None and (a_max is None or not a_max > 0):
            raise ValueError("give a fixed duration or a positive a_max (eq. 3.3)")
        if duration is not None:
            dur = np.broadcast_to(np.asarray(duration, dtype=float), (self.n_states,)).copy()
            if not np.all(dur > 0) or not np.all(np.isfinite(dur)):
                raise ValueError(f"durations must be positive and finite, got {duration}")
            duration = dur
        if not min_duration > 0 or not first_duration > 0 or not impulse_duration > 0:
            raise ValueError("min_duration, first_duration and impulse_duration must be positive")
        if impulse_state is not None and not 0 <= impulse_state < self.n_states - 1:
            raise ValueError(f"impulse_state must index a state with a successor, got {impulse_state}")
        if timeout is not None and not timeout >= 0:
            raise ValueError(f"timeout must be >= 0 or None, got {timeout}")
        unknown = [j for j in impulse_joints if j not in P.DRIVEN_JOINTS]
        if unknown:
            raise KeyError(f"impulse_joints {unknown} are not driven joints")
        self.epsilon = float(epsilon)
        self.duration: np.ndarray | None = duration
        self.a_max = a_max
        self.min_duration = float(min_duration)
        self.impulse_state = impulse_state
        self.impulse_duration = float(impulse_duration)
        self.impulse_mask = np.array([n in impulse_joints for n in P.DRIVEN_JOINTS])
        self.timeout = timeout
        self.first_duration = float(first_duration)
        self._state = 0
        self._profile: JerkSineProfile | None = None
        self._impulse: JerkSineProfile | None = None
        self._q_set = np.zeros(N_DRIVEN)

    # ------------------------------------------------------------------ state
    @property
    def state(self) -> int:
        return self._state

    @property
    def final_state(self) -> int:
        return self.n_states - 1

    @property
    def profile(self) -> JerkSineProfile:
        if self._profile is None:
            raise RuntimeError("call reset() before using the routine")
        return self._profile

    def reset(self, t: float, q: np.ndarray) -> GetUpCommand:
        """Start at state 0, moving from the measured angles ``q`` (12) to posture 0."""
        q = self._check_q(q)
        self._state = 0
        self._impulse = None
        self._profile = JerkSineProfile(q, self.postures[0], t, self.first_duration)
        return self._command(t, q, changed=False)

    def _move_duration(self, state: int, q0: np.ndarray, q1: np.ndarray) -> float:
        if self.duration is not None:
            return float(self.duration[state])
        assert self.a_max is not None
        return max(duration_for_acceleration(q1 - q0, self.a_max), self.min_duration)

    def _advance(self, t: float) -> None:
        """Go to the next state; its profile starts from the current setpoints (app. F)."""
        leaving = self._state
        self._state = min(self._state + 1, self.final_state)
        q0 = self._q_set.copy()
        q1 = self.postures[self._state]
        self._profile = JerkSineProfile(q0, q1, t, self._move_duration(self._state, q0, q1))
        self._impulse = None
        if leaving == self.impulse_state:
            self._impulse = JerkSineProfile(q0[self.impulse_mask], q1[self.impulse_mask], t,
                                            self.impulse_duration)

    def error(self, q: np.ndarray) -> float:
        """Summed absolute error of the 12 driven joints to the current posture [rad]."""
        return float(np.abs(self.postures[self._state] - q).sum())

    def step(self, t: float, q: np.ndarray) -> GetUpCommand:
        """One control step: check the transition with the measured angles ``q`` (12) at
        time ``t``, then return the setpoints for the coming step."""
        q = self._check_q(q)
        prof = self.profile
        changed = False
        if self._state < self.final_state:
            reached = self.error(q) < self.epsilon and t > prof.t_mid
            timed_out = self.timeout is not None and t > prof.t1 + self.timeout
            if reached or timed_out:
                self._advance(t)
                changed = True
        return self._command(t, q, changed)

    def _command(self, t: float, q: np.ndarray, changed: bool) -> GetUpCommand:
        q_set, qd_set, _ = self.profile(t)
        if self._impulse is not None:
            qi, qdi, _ = self._impulse(t)
            q_set[self.impulse_mask] = qi
            qd_set[self.impulse_mask] = qdi
        self._q_set = q_set.copy()
        return GetUpCommand(q_set=q_set, qd_set=qd_set, gains=self.gains[self._state],
                            state=self._state, progress=self.profile.progress(t),
                            error=self.error(q), changed=changed)

    @staticmethod
    def _check_q(q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (N_DRIVEN,):
            raise ValueError(f"q must hold the {N_DRIVEN} driven joint angles, got shape {q.shape}")
        if not np.all(np.isfinite(q)):
            raise ValueError(f"q must be finite, got {q}")
        return q


@dataclass(frozen=True)
class StandCriterion:
    """The 'standing' test of the get-up task, on quantities a caller measures.

    Standing = torso tilt below ``max_tilt``, torso height at least ``height_fraction`` of
    ``stand_height``, and both soles flat on the ground (each sole's normal within
    ``max_sole_tilt`` of vertical and pressing with at least ``min_sole_force``); success =
    standing without a break for ``hold_time``.
    """

    stand_height: float = P.GETUP_STAND_HEIGHT.value
    height_fraction: float = P.GETUP_HEIGHT_FRACTION.value
    max_tilt: float = P.GETUP_MAX_TILT.value
    max_sole_tilt: float = P.GETUP_MAX_SOLE_TILT.value
    min_sole_force: float = P.GETUP_MIN_SOLE_FORCE.value
    hold_time: float = P.GETUP_HOLD_TIME.value

    def __post_init__(self) -> None:
        for name in ("stand_height", "height_fraction", "max_tilt", "max_sole_tilt", "hold_time"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if self.min_sole_force < 0:
            raise ValueError(f"min_sole_force must be >= 0, got {self.min_sole_force}")

    def standing(self, tilt: float, height: float, sole_tilts: Sequence[float],
                 sole_forces: Sequence[float]) -> bool:
        """Whether the robot stands now (tilt, sole tilts [rad], height [m], forces [N])."""
        return bool(
            tilt < self.max_tilt
            and height >= self.height_fraction * self.stand_height
            and all(a < self.max_sole_tilt for a in sole_tilts)
            and all(f >= self.min_sole_force for f in sole_forces)
        )


class StandTimer:
    """Tracks how long the robot has stood without a break (for :class:`StandCriterion`)."""

    def __init__(self, criterion: StandCriterion) -> None:
        self.criterion = criterion
        self.reset()

    def reset(self) -> None:
        self.since: float | None = None  #: time the current standing stretch began
        self.first_success: float | None = None  #: time the hold was first completed

    def update(self, t: float, standing: bool) -> bool:
        """Feed one sample; returns True once the hold time has been completed."""
        if not standing:
            self.since = None
        elif self.since is None:
            self.since = t
        if self.since is not None and t - self.since >= self.criterion.hold_time - 1e-9:
            if self.first_success is None:
                self.first_success = t
            return True
        return False
