"""The scripted getting-up routine of thesis ch. 3 (app. E.6, F): a posture state machine.

The routine holds a sequence of target postures (12 driven joint angles each). In state k it
moves the setpoints from where they were to posture k along a jerk-sine profile
(:func:`~tulip_gym.control.profile.jerk_sine`) and sets the state's PID gains. It goes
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
environment, so the same object drives the single Gymnasium env, the vector env (as the
baseline of residual policies and as the source of their shaping reward) and tests. Its state
is per env, a :class:`RoutineState` of ``(B, ...)`` arrays that :meth:`GetUpRoutine.reset` and
:meth:`GetUpRoutine.step` update with array operations only (``where`` for the state
changes, no loop over envs), as :mod:`tulip_gym.envs.kernels` lays down; the single env is a
batch of one. :class:`StandCriterion` and :class:`StandTimer` work on ``(B,)`` arrays alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import NamedTuple, Sequence

import numpy as np

from tulip_gym.control.pid import PidGains, gains_from_bandwidth
from tulip_gym.control.profile import duration_for_acceleration, elapsed_fraction, jerk_sine
from tulip_gym.robot import params as P

__all__ = [
    "RoutineState",
    "RoutineSenses",
    "StateGuard",
    "GetUpRoutine",
    "StandTimer",
    "StandCriterion",
    "posture_vector",
    "thesis_postures",
    "sensing_guards",
    "sensing_routine",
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


#: the sensing routine's states: settle, the three roll moves, then the thesis' seven
#: (``params.GETUP_SENSING_POSTURES``); the roll returns to settle
SENSING_SETTLE, SENSING_ROLL, SENSING_MAIN = 0, 1, 4


def sensing_guards() -> tuple[StateGuard, ...]:
    """The sensing routine's guards, one per state: the settle state's (on to the thesis'
    postures, or to the roll unless face down), the roll's (three swings, then settle again:
    a roll that did not end face down rolls again), the thesis' states' (``params.GETUP_GUARDS``,
    retry states shifted to the routine's numbering; a fall from the stand settles again)."""
    settle = P.GETUP_SETTLE.value
    main = []
    for g in P.GETUP_GUARDS.value:
        g = dict(g)
        if g.get("retry") is not None:
            g["retry"] += SENSING_MAIN
        main.append(StateGuard(**g))
    main[-1] = replace(main[-1], next=SENSING_SETTLE)  # fallen from the stand: start over
    return (StateGuard(max_rate=settle["max_rate"], timeout=settle["timeout"], next=SENSING_MAIN,
                       next_unless_face_down=SENSING_ROLL, face_down_below=settle["face_down_below"]),
            StateGuard(swing=True), StateGuard(swing=True), StateGuard(swing=True, next=SENSING_SETTLE), *main)


def sensing_routine(**overrides: object) -> GetUpRoutine:
    """TulipGetUp-v1's routine: settle (hold the start pose until the torso rests), roll face
    down if it lies face up (``params.GETUP_ROLL_*``), then the postures, durations and
    impulse of ``params.GETUP_SENSING_*``; the roll's servos at ``params.GETUP_ROLL_BANDWIDTH``,
    the others at ``params.GETUP_BANDWIDTH``'s first state's; every state ends on its guard
    (:func:`sensing_guards`), at most ``params.GETUP_MAX_RETRIES`` retries. The postures are
    ``(start pose, 3 roll postures, 7 thesis postures)``; keywords override
    :class:`GetUpRoutine`'s (``main_postures``: the 7 thesis-routine postures, (7, 12) [rad];
    ``main_durations``: their 7 moves' durations [s]; ``roll_postures``, ``roll_durations``:
    the roll's 3)."""
    main = overrides.pop("main_postures", None)
    main = np.array([posture_vector(p) for p in P.GETUP_SENSING_POSTURES.value]) if main is None else np.asarray(main)
    main_durations = overrides.pop("main_durations", P.GETUP_SENSING_DURATION.value)
    roll = overrides.pop("roll_postures", None)
    roll = [posture_vector(p) for p in P.GETUP_ROLL_POSTURES.value] if roll is None else list(np.asarray(roll))
    roll_durations = overrides.pop("roll_durations", P.GETUP_ROLL_DURATION.value)
    if len(roll) != SENSING_MAIN - SENSING_ROLL or len(roll_durations) != len(roll):
        raise ValueError(f"the roll has {SENSING_MAIN - SENSING_ROLL} postures and durations, got {len(roll)} "
                         f"and {len(roll_durations)}")
    settle = posture_vector(P.GETUP_PRONE_POSE.value)
    postures = np.array([settle, *roll, *main])
    durations = (P.GETUP_SETTLE.value["duration"], *roll_durations, *main_durations)
    base_gains = getup_gains(P.GETUP_BANDWIDTH.value[0])
    roll_gains = getup_gains({kind: P.GETUP_ROLL_BANDWIDTH.value for kind in P.GETUP_BANDWIDTH.value[0]})
    gains = [base_gains] + [roll_gains] * len(roll) + [base_gains] * len(main)
    kw: dict[str, object] = dict(
        postures=postures, gains=gains, duration=durations,
        first_duration=P.GETUP_SETTLE.value["duration"], impulse_state=SENSING_MAIN + P.GETUP_IMPULSE_STATE.value,
        impulse_duration=P.GETUP_SENSING_IMPULSE_DURATION.value, guards=sensing_guards(),
        max_retries=P.GETUP_MAX_RETRIES.value)
    kw.update(overrides)
    return GetUpRoutine(**kw)  # type: ignore[arg-type]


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


@dataclass
class RoutineState:
    """The routine's state in B envs, ``(B, ...)`` arrays, updated by assigning new arrays
    (never by writing into them; see :mod:`tulip_gym.envs.kernels` for why).

    The current profile of row b moves from ``q0[b]`` at ``t0[b]`` to the posture of
    ``state[b]`` in ``duration[b]``; with ``impulse[b]`` the impulse joints follow a profile
    of their own from ``impulse_q0[b]`` at ``impulse_t0[b]`` to the same posture."""

    state: np.ndarray  #: (B,) int: index of the posture being moved to / held
    t0: np.ndarray  #: (B,) start of the current profile [s] (routine clock)
    duration: np.ndarray  #: (B,) its duration [s]
    q0: np.ndarray  #: (B, 12) its start setpoints [rad]
    impulse: np.ndarray  #: (B,) bool: the impulse joints follow the impulse profile
    impulse_t0: np.ndarray  #: (B,) start of the impulse profile [s]
    impulse_q0: np.ndarray  #: (B, 12) its start setpoints [rad] (its impulse joints' entries act)
    q_set: np.ndarray  #: (B, 12) the last command's position setpoints [rad]
    qd_set: np.ndarray  #: (B, 12) the last command's velocity setpoints [rad/s]
    progress: np.ndarray  #: (B,) fraction of the current profile elapsed at the last command, [0, 1]
    retries: np.ndarray  #: (B,) int: how often the row went back to a guard's ``retry`` state this episode
    #: (B,) bool: the last call started the row or changed its state, so its PID gains
    #: (the state's) are due before the coming physics step
    changed: np.ndarray

    @classmethod
    def zeros(cls, batch: int) -> RoutineState:
        """B rows not started yet (state 0, setpoints 0; :meth:`GetUpRoutine.reset` starts them)."""
        z = np.zeros
        return cls(z(batch, dtype=np.int64), z(batch), np.ones(batch), z((batch, N_DRIVEN)), z(batch, dtype=bool),
                   z(batch), z((batch, N_DRIVEN)), z((batch, N_DRIVEN)), z((batch, N_DRIVEN)), z(batch),
                   z(batch, dtype=np.int64), z(batch, dtype=bool))


class RoutineSenses(NamedTuple):
    """What a sensing routine reads besides its clock and the joint angles, (B, ...) arrays:
    what Tulip's sensors give, or the model computes from them."""

    up: np.ndarray  #: (B, 3) the world's vertical in the torso frame (the IMU's gravity direction, negated)
    gyro: np.ndarray  #: (B, 3) the torso's angular velocity [rad/s] (the IMU's gyro)
    sole_force: np.ndarray  #: (B, 2) each sole's normal force [N] (left, right; the ankle force sensors)
    #: (B, 2) the whole-body COM minus the soles' midpoint, horizontal, world axes [m]: the forward
    #: kinematics of the encoders with the IMU's attitude, on the robot's mass model
    com_offset: np.ndarray


@dataclass(frozen=True)
class StateGuard:
    """When one state of a sensing routine ends: past the middle of its profile, with every
    check below that is set passing (its posture reached: summed |posture - q| <
    ``tolerance``; the attitude, contact, COM and rate checks); or, as a fallback,
    ``timeout`` s after its profile ended (inf: never), when it goes back to state ``retry``
    (at most the routine's ``max_retries`` times an episode) or, without one, on as if it had
    passed. The last state of a routine ends only when its guard names a ``next`` (so that a
    robot that falls while rising can start over).

    ``up_range``, ``front_range``: (lo, hi) of the world vertical's component along the
    torso's up (head) axis (cos of the tilt: 1 upright, 0 lying, -1 upside down) and along
    its front axis (1 lying face up, -1 face down); ``feet_loaded``: both soles press with at
    least the routine's ``min_sole_force``; ``max_com_offset`` [m]: the COM's horizontal
    distance from the soles' midpoint; ``max_rate`` [rad/s]: the torso's angular speed
    (settled). On its way the state goes to ``next`` (None: the state after it) or, lying
    face up or on a side (the front-axis component at least ``face_down_below``), to
    ``next_unless_face_down`` when that is set.

    ``swing=True`` marks a state whose move is the point rather than its posture (a swing
    that throws the body over, as the roll's): it ends when its profile ends, without checks."""

    tolerance: float = math.inf
    up_range: tuple[float, float] = (-1.0, 1.0)
    front_range: tuple[float, float] = (-1.0, 1.0)
    feet_loaded: bool = False
    max_com_offset: float = math.inf
    max_rate: float = math.inf
    timeout: float = 1.0
    retry: int | None = None
    next: int | None = None
    next_unless_face_down: int | None = None
    face_down_below: float = P.GETUP_SETTLE.value["face_down_below"]
    swing: bool = False

    def __post_init__(self) -> None:
        if not (self.tolerance > 0 and self.max_com_offset > 0 and self.max_rate > 0):
            raise ValueError(f"tolerance, max_com_offset and max_rate must be positive, got {self}")
        if not -1.0 <= self.face_down_below <= 1.0:
            raise ValueError(f"face_down_below must be in [-1, 1], got {self.face_down_below}")
        for name in ("up_range", "front_range"):
            lo, hi = getattr(self, name)
            if not (-1.0 <= lo < hi <= 1.0):
                raise ValueError(f"{name} must be (lo, hi) with -1 <= lo < hi <= 1, got {getattr(self, name)}")
        if not self.timeout >= 0:
            raise ValueError(f"timeout must be >= 0 [s] (inf: no fallback), got {self.timeout}")


class GetUpRoutine:
    """Posture state machine of app. F (see module doc), over a batch of envs.

    The routine object holds the settings (postures, gains, durations); the state of B envs
    is a :class:`RoutineState` that :meth:`reset` and :meth:`step` update in the rows of a
    mask, in array operations only (one implementation for one env, B = 1, and for many).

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
        guards: one :class:`StateGuard` per state: a *sensing* routine, whose states end on
            what the robot senses (:class:`RoutineSenses`, given to :meth:`step`), with
            each guard's time-out only as a fallback; ``epsilon`` and ``timeout`` are then
            not used. None: the thesis' transition (epsilon and ``timeout``).
        max_retries: how often an episode may go back to a guard's ``retry`` state.
        min_sole_force: [N] a sole counts as loaded for ``StateGuard.feet_loaded``.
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
        guards: Sequence[StateGuard] | None = None,
        max_retries: int = P.GETUP_MAX_RETRIES.value,
        min_sole_force: float = P.GETUP_MIN_SOLE_FORCE.value,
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
        self.guards = None if guards is None else tuple(guards)
        if self.guards is not None:
            if len(self.guards) != self.n_states or not all(isinstance(g, StateGuard) for g in self.guards):
                raise ValueError(f"guards must be one StateGuard per state ({self.n_states}), got {guards!r}")
            bad = [k for k, g in enumerate(self.guards) if g.retry is not None and not 0 <= g.retry < k]
            if bad:
                raise ValueError(f"a guard's retry must be an earlier state; states {bad} are not")
            bad = [k for k, g in enumerate(self.guards)
                   if any(n is not None and not 0 <= n < self.n_states for n in (g.next, g.next_unless_face_down))]
            if bad:
                raise ValueError(f"a guard's next states must index a state; states {bad} do not")
        if not (isinstance(max_retries, (int, np.integer)) and max_retries >= 0):
            raise ValueError(f"max_retries must be an int >= 0, got {max_retries!r}")
        if not min_sole_force >= 0:
            raise ValueError(f"min_sole_force must be >= 0 [N], got {min_sole_force}")
        self.max_retries = int(max_retries)
        self.min_sole_force = float(min_sole_force)
        #: the guards as per-state arrays (n_states,), looked up per row (empty without guards)
        nexts = [] if self.guards is None else [min(k + 1, self.n_states - 1) if g.next is None else g.next
                                                for k, g in enumerate(self.guards)]
        self.guard_table = {} if self.guards is None else {
            "tolerance": np.array([g.tolerance for g in self.guards]),
            "up_lo": np.array([g.up_range[0] for g in self.guards]),
            "up_hi": np.array([g.up_range[1] for g in self.guards]),
            "front_lo": np.array([g.front_range[0] for g in self.guards]),
            "front_hi": np.array([g.front_range[1] for g in self.guards]),
            "feet": np.array([g.feet_loaded for g in self.guards]),
            "com": np.array([g.max_com_offset for g in self.guards]),
            "rate": np.array([g.max_rate for g in self.guards]),
            "timeout": np.array([g.timeout for g in self.guards]),
            "retry": np.array([-1 if g.retry is None else g.retry for g in self.guards]),
            "swing": np.array([g.swing for g in self.guards]),
            "face_down_below": np.array([g.face_down_below for g in self.guards]),
            "next": np.array(nexts),
            "next_unless_face_down": np.array([n if g.next_unless_face_down is None else g.next_unless_face_down
                                               for n, g in zip(nexts, self.guards)]),
        }
        #: the gains per state, (n_states, 12) each, by name (kp, ki, kv): looked up per row
        self.gain_table = {name: np.stack([getattr(g, name) for g in self.gains]) for name in ("kp", "ki", "kv")}

    # ------------------------------------------------------------------ settings
    @property
    def final_state(self) -> int:
        return self.n_states - 1

    def gains_of(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(kp, ki, kv), (B, 12) each: the PID gains of each row's state (B,)."""
        t = self.gain_table
        return t["kp"][state], t["ki"][state], t["kv"][state]

    def error(self, rs: RoutineState, q: np.ndarray) -> np.ndarray:
        """(B,) summed absolute error of the 12 driven joints ``q`` (B, 12) to each row's
        current posture [rad]."""
        return np.abs(self.postures[rs.state] - q).sum(axis=-1)

    # ------------------------------------------------------------------ the state machine
    def reset(self, rs: RoutineState, mask: np.ndarray, t: np.ndarray, q: np.ndarray) -> None:
        """Start the rows of ``mask`` at state 0, moving from the measured angles ``q``
        (B, 12) at their time ``t`` (B,) to posture 0 in ``first_duration``."""
        q = self._check_q(q)
        rs.state = np.where(mask, 0, rs.state)
        rs.retries = np.where(mask, 0, rs.retries)
        rs.impulse = rs.impulse & ~mask
        rs.t0 = np.where(mask, t, rs.t0)
        rs.duration = np.where(mask, self.first_duration, rs.duration)
        rs.q0 = _rows(mask, q, rs.q0)
        self._command(rs, mask, t, changed=np.asarray(mask, dtype=bool))

    def step(self, rs: RoutineState, mask: np.ndarray, t: np.ndarray, q: np.ndarray,
             senses: RoutineSenses | None = None) -> None:
        """One control step of the rows of ``mask``: check each row's transition with its
        measured angles ``q`` (B, 12) at its time ``t`` (B,) (and, for a sensing routine, what
        it senses), then set the setpoints for the coming step (``rs.q_set``, ``rs.qd_set``);
        the other rows keep theirs."""
        q = self._check_q(q)
        if self.guards is None:
            reached = (self.error(rs, q) < self.epsilon) & (t > rs.t0 + 0.5 * rs.duration)
            if self.timeout is not None:
                reached = reached | (t > (rs.t0 + rs.duration) + self.timeout)
            back = np.zeros(rs.state.shape, dtype=bool)
            target = np.minimum(rs.state + 1, self.final_state)
        else:  # the final state leaves only for a ``next`` of its own (a fall: start over)
            if senses is None:
                raise ValueError("a routine with guards senses: step() needs its RoutineSenses")
            reached, back = self._guarded(rs, t, q, senses)
            g = self.guard_table
            face_down = senses.up[:, 0] < g["face_down_below"][rs.state]
            target = np.where(face_down, g["next"][rs.state], g["next_unless_face_down"][rs.state])
        live = mask & (target != rs.state)
        advance, back = live & reached & ~back, mask & back
        if advance.any():
            self._advance(rs, advance, t, target)
        if back.any():
            rs.retries = np.where(back, rs.retries + 1, rs.retries)
            self._advance(rs, back, t, self.guard_table["retry"][rs.state])
        self._command(rs, mask, t, changed=advance | back)

    def check(self, rs: RoutineState, q: np.ndarray, senses: RoutineSenses) -> np.ndarray:
        """(B,) bool: whether each row meets its state's guard now (posture, attitude, feet,
        COM, rate; not the time conditions)."""
        g, k = self.guard_table, rs.state
        up_z, front = senses.up[:, 2], senses.up[:, 0]
        loaded = np.all(senses.sole_force >= self.min_sole_force, axis=-1)
        return ((self.error(rs, q) < g["tolerance"][k]) & (up_z >= g["up_lo"][k]) & (up_z <= g["up_hi"][k])
                & (front >= g["front_lo"][k]) & (front <= g["front_hi"][k])
                & (loaded | ~g["feet"][k]) & (np.hypot(*senses.com_offset.T) < g["com"][k])
                & (np.linalg.norm(senses.gyro, axis=-1) < g["rate"][k]))

    def _guarded(self, rs: RoutineState, t: np.ndarray, q: np.ndarray,
                 senses: RoutineSenses) -> tuple[np.ndarray, np.ndarray]:
        """(reached, back), (B,) bool each: the guard holds past the profile's middle, or its
        time-out passed (then ``back`` where the guard has a retry state and retries are left)."""
        g, k = self.guard_table, rs.state
        swing = g["swing"][k]
        ok = np.where(swing, t > rs.t0 + rs.duration, self.check(rs, q, senses) & (t > rs.t0 + 0.5 * rs.duration))
        timed_out = ~ok & ~swing & (t > rs.t0 + rs.duration + g["timeout"][k])
        back = timed_out & (g["retry"][k] >= 0) & (rs.retries < self.max_retries)
        return ok | timed_out, back

    def _advance(self, rs: RoutineState, rows: np.ndarray, t: np.ndarray, target: np.ndarray) -> None:
        """Go to state ``target`` (B,) in ``rows``; its profile starts from the current
        setpoints (app. F), and leaving ``impulse_state`` for the next state starts the
        impulse joints' own profile."""
        leaving = rs.state
        state = np.where(rows, target, leaving)
        q0 = rs.q_set
        if self.duration is not None:
            duration = self.duration[state]
        else:
            assert self.a_max is not None
            duration = np.maximum(duration_for_acceleration(self.postures[state] - q0, self.a_max),
                                  self.min_duration)
        rs.state = state
        rs.t0 = np.where(rows, t, rs.t0)
        rs.duration = np.where(rows, duration, rs.duration)
        rs.q0 = _rows(rows, q0, rs.q0)
        impulse = ((leaving == self.impulse_state) & (state == leaving + 1) if self.impulse_state is not None
                   else np.zeros(leaving.shape, dtype=bool))
        rs.impulse = np.where(rows, impulse, rs.impulse)
        rs.impulse_t0 = np.where(rows, t, rs.impulse_t0)
        rs.impulse_q0 = _rows(rows, q0, rs.impulse_q0)

    def _command(self, rs: RoutineState, mask: np.ndarray, t: np.ndarray, changed: np.ndarray) -> None:
        """The setpoints at ``t`` in the rows of ``mask``: the profile, its impulse joints
        replaced by the impulse profile where that runs."""
        q1 = self.postures[rs.state]
        q, qd, _ = jerk_sine(rs.q0, q1, rs.t0, rs.duration, t)
        if rs.impulse.any():
            qi, qdi, _ = jerk_sine(rs.impulse_q0, q1, rs.impulse_t0, np.full(t.shape, self.impulse_duration), t)
            over = rs.impulse[:, None] & self.impulse_mask
            q, qd = np.where(over, qi, q), np.where(over, qdi, qd)
        rs.q_set = _rows(mask, q, rs.q_set)
        rs.qd_set = _rows(mask, qd, rs.qd_set)
        rs.progress = np.where(mask, elapsed_fraction(rs.t0, rs.duration, t), rs.progress)
        rs.changed = changed

    @staticmethod
    def _check_q(q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.ndim != 2 or q.shape[1] != N_DRIVEN:
            raise ValueError(f"q must hold the {N_DRIVEN} driven joint angles per row, (B, {N_DRIVEN}), "
                             f"got shape {q.shape}")
        if not np.all(np.isfinite(q)):
            raise ValueError(f"q must be finite, got {q}")
        return q


def _rows(mask: np.ndarray, new: np.ndarray, old: np.ndarray) -> np.ndarray:
    """``new`` in the rows of ``mask`` (B,), ``old`` elsewhere (B, n)."""
    return np.where(mask[:, None], new, old)


@dataclass(frozen=True)
class StandCriterion:
    """The 'standing' test of the get-up task, on quantities a caller measures.

    Standing = torso tilt below ``max_tilt``, torso height at least ``height_fraction`` of
    ``stand_height``, and both soles flat on the ground (each sole's normal within
    ``max_sole_tilt`` of vertical and pressing with at least ``min_sole_force``); success =
    standing without a break for ``hold_time``. ``contact_hold`` [s] is how long a sole's
    press counts (a debounce of the touch sensor): its caller passes each sole's largest force
    over the last ``contact_hold`` (:meth:`window`; 0: this sample's).
    """

    stand_height: float = P.GETUP_STAND_HEIGHT.value
    height_fraction: float = P.GETUP_HEIGHT_FRACTION.value
    max_tilt: float = P.GETUP_MAX_TILT.value
    max_sole_tilt: float = P.GETUP_MAX_SOLE_TILT.value
    min_sole_force: float = P.GETUP_MIN_SOLE_FORCE.value
    hold_time: float = P.GETUP_HOLD_TIME.value
    contact_hold: float = 0.0

    def __post_init__(self) -> None:
        for name in ("stand_height", "height_fraction", "max_tilt", "max_sole_tilt", "hold_time"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if self.min_sole_force < 0:
            raise ValueError(f"min_sole_force must be >= 0, got {self.min_sole_force}")
        if not (self.contact_hold >= 0 and math.isfinite(self.contact_hold)):
            raise ValueError(f"contact_hold must be >= 0 and finite [s], got {self.contact_hold}")

    def window(self, dt: float) -> int:
        """The samples, at the control period ``dt`` [s], whose largest sole force counts:
        this one and those of the last ``contact_hold``."""
        return 1 + int(round(self.contact_hold / dt))

    def upright(self, tilt: np.ndarray, height: np.ndarray) -> np.ndarray:
        """(B,) bool: the torso in the standing band (tilt below ``max_tilt``, height at least
        ``height_fraction`` of ``stand_height``), whatever the soles do."""
        return (tilt < self.max_tilt) & (height >= self.height_fraction * self.stand_height)

    def standing(self, tilt: np.ndarray, height: np.ndarray, sole_tilts: np.ndarray,
                 sole_forces: np.ndarray) -> np.ndarray:
        """(B,) bool: whether each row stands now, from its torso tilt [rad] and height [m]
        (B,), and its soles' tilts [rad] and touch forces [N] (B, 2) (left, right; each the
        largest over the :meth:`window`)."""
        return (self.upright(tilt, height) & np.all(sole_tilts < self.max_sole_tilt, axis=-1)
                & np.all(sole_forces >= self.min_sole_force, axis=-1))


class StandTimer:
    """How long each of B rows has stood without a break (for :class:`StandCriterion`):
    ``(B,)`` arrays, NaN where there is no time yet."""

    #: [s] slack on the hold time, so that a hold of exactly ``hold_time`` control steps
    #: counts despite the rounding of the sampled times
    TIME_SLACK = 1e-9

    def __init__(self, criterion: StandCriterion, batch: int) -> None:
        self.criterion = criterion
        self.since = np.full(batch, np.nan)  #: time the current standing stretch began
        self.first_success = np.full(batch, np.nan)  #: time the hold was first completed

    def reset(self, mask: np.ndarray) -> None:
        """Forget the rows of ``mask`` (start of an episode)."""
        self.since = np.where(mask, np.nan, self.since)
        self.first_success = np.where(mask, np.nan, self.first_success)

    def update(self, mask: np.ndarray, t: np.ndarray, standing: np.ndarray) -> np.ndarray:
        """Feed the rows of ``mask`` one sample (time ``t``, ``standing``, (B,)); returns (B,)
        bool: True in the rows of ``mask`` whose hold time has been completed."""
        since = np.where(standing, np.where(np.isnan(self.since), t, self.since), np.nan)
        held = mask & standing & (t - since >= self.criterion.hold_time - self.TIME_SLACK)
        self.since = np.where(mask, since, self.since)
        self.first_success = np.where(held & np.isnan(self.first_success), t, self.first_success)
        return held
