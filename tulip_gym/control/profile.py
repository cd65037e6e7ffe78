"""The jerk-sine point-to-point motion profile of the get-up routine (thesis eq. 3.1-3.3).

Between two postures each joint moves from ``q0`` (at ``t0``) to ``q1`` (at ``t1 = t0 + T``)
along a profile whose jerk is one period of a sine on each half of the move, so that the
acceleration, velocity and position are continuous everywhere (position of class C^3).
With ``s = t - t0``, ``dq = q1 - q0``, ``w = 4 pi / T`` and ``A = 4 dq / T^2``:

first half (``0 <= s <= T/2``)::

    q   = q0 + A ( (T/4pi)^2 (cos(w s) - 1) + s^2/2 )
    qd  = A ( s - sin(w s) / w )
    qdd = A ( 1 - cos(w s) )

second half (``T/2 < s <= T``)::

    q   = q0 - A ( (T/4pi)^2 (cos(w s) - 1 + 4 pi^2) + s^2/2 - T s )
    qd  = -A ( s - T - sin(w s) / w )
    qdd = -A ( 1 - cos(w s) )

and ``q = q0`` before ``t0``, ``q = q1`` after ``t1`` (velocity and acceleration zero).

Why ``4 pi^2`` and not the printed ``(4 pi)^2``: the constant is fixed by continuity at the
midpoint. At ``s = T/2`` the first branch gives ``q0 + A T^2/8 = q0 + dq/2``. The second
branch gives ``q0 - A ((T/4pi)^2 (1 - 1 + c) + T^2/8 - T^2/2)``, which equals ``q0 + dq/2``
only if ``(T/4pi)^2 c = T^2/4``, i.e. ``c = 4 pi^2``; then at ``s = T`` it gives
``q0 - A (T^2/4 + T^2/2 - T^2) = q0 + dq`` as required. With ``c = (4 pi)^2`` the position
would jump by ``3 dq`` at the midpoint. The C code of app. F has ``4*pow(pi,2)``.

The acceleration peaks at ``s = T/4`` (and ``3T/4``) with ``|qdd| = 2A = 8 |dq| / T^2``, so
choosing ``T = sqrt(8 |dq| / a_max)`` (eq. 3.3) caps the acceleration at ``a_max``. The
velocity peaks at the midpoint with ``qd = 2 dq / T`` (twice the mean speed).

:func:`jerk_sine` evaluates the profile for a batch of moves, one per row (the get-up
routine's over a batch of envs), in array operations only (``where`` selects the branch);
:class:`JerkSineProfile` is one move, a batch of one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["JerkSineProfile", "duration_for_acceleration", "jerk_sine", "elapsed_fraction"]

#: the second branch's constant 4 pi^2 (module doc: why not (4 pi)^2)
_MID_CONSTANT = 4.0 * np.pi**2


def duration_for_acceleration(dq: np.ndarray | float, a_max: float) -> np.ndarray | float:
    """Shortest duration whose profile keeps every joint's acceleration below ``a_max``.

    Eq. 3.3 per joint, T_i = sqrt(8 |dq_i| / a_max); one duration for all joints is the largest
    of them, so that all joints start and arrive together (as in the app. F code). ``dq``:
    (n,) joints (a float result) or (B, n), one move per row ((B,) results).
    """
    if not np.isfinite(a_max) or a_max <= 0:
        raise ValueError(f"a_max must be positive and finite, got {a_max}")
    dq = np.atleast_1d(np.asarray(dq, dtype=float))
    if not np.all(np.isfinite(dq)):
        raise ValueError(f"dq must be finite, got {dq}")
    out = np.sqrt(8.0 * np.max(np.abs(dq), axis=-1, initial=0.0) / a_max)
    return float(out) if out.ndim == 0 else out


def jerk_sine(q0: np.ndarray, q1: np.ndarray, t0: np.ndarray, duration: np.ndarray,
              t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity and acceleration setpoints (B, n) of B moves at times ``t`` (B,):
    row b moves from ``q0[b]`` (B, n) at ``t0[b]`` to ``q1[b]`` in ``duration[b]`` (> 0)
    (eq. 3.1-3.2, module doc). Both halves are evaluated and ``where`` picks each row's
    branch: before ``t0`` the start, after ``t0 + duration`` the end (velocity and
    acceleration zero)."""
    T = np.asarray(duration, dtype=float)[:, None]
    s = (np.asarray(t, dtype=float) - np.asarray(t0, dtype=float))[:, None]
    dq = q1 - q0
    a = 4.0 * dq / (T * T)
    w = 4.0 * np.pi / T
    c = T / (4.0 * np.pi)
    c = c * c
    cos_ws = np.cos(w * s)
    sin_ws_w = np.sin(w * s) / w
    first = s <= 0.5 * T
    q = np.where(first, q0 + a * (c * (cos_ws - 1.0) + 0.5 * s * s),
                 q0 - a * (c * (cos_ws - 1.0 + _MID_CONSTANT) + 0.5 * s * s - T * s))
    qd = np.where(first, a * (s - sin_ws_w), -a * (s - T - sin_ws_w))
    qdd = np.where(first, a * (1.0 - cos_ws), -a * (1.0 - cos_ws))
    before, after = s <= 0.0, s >= T
    q = np.where(before, q0, np.where(after, q1, q))
    moving = ~(before | after)
    return q, np.where(moving, qd, 0.0), np.where(moving, qdd, 0.0)


def elapsed_fraction(t0: np.ndarray, duration: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(B,) fraction of each move's duration elapsed at ``t``, clipped to [0, 1]."""
    return np.minimum(np.maximum((t - t0) / duration, 0.0), 1.0)


@dataclass(frozen=True)
class JerkSineProfile:
    """One point-to-point move of any number of joints from ``q0`` at ``t0`` to ``q1`` at
    ``t0 + duration`` (see module doc for the equations).

    ``q0`` and ``q1`` are arrays of equal shape (one entry per joint); evaluation with
    :meth:`__call__` returns (q, qd, qdd) of that shape.
    """

    q0: np.ndarray
    q1: np.ndarray
    t0: float
    duration: float

    def __post_init__(self) -> None:
        q0 = np.array(self.q0, dtype=float)
        q1 = np.array(self.q1, dtype=float)
        if q0.shape != q1.shape:
            raise ValueError(f"q0 and q1 must have the same shape, got {q0.shape} and {q1.shape}")
        if not (np.all(np.isfinite(q0)) and np.all(np.isfinite(q1))):
            raise ValueError("q0 and q1 must be finite")
        if not np.isfinite(self.t0):
            raise ValueError(f"t0 must be finite, got {self.t0}")
        if not np.isfinite(self.duration) or self.duration <= 0:
            raise ValueError(f"duration must be positive and finite, got {self.duration}")
        q0.setflags(write=False)
        q1.setflags(write=False)
        object.__setattr__(self, "q0", q0)
        object.__setattr__(self, "q1", q1)
        object.__setattr__(self, "t0", float(self.t0))
        object.__setattr__(self, "duration", float(self.duration))

    @classmethod
    def with_max_acceleration(cls, q0: np.ndarray, q1: np.ndarray, t0: float,
                              a_max: float, min_duration: float = 0.0) -> "JerkSineProfile":
        """The move whose duration follows eq. 3.3 (``sqrt(8 |dq| / a_max)``, largest joint),
        but at least ``min_duration`` (which must be positive when ``q0 == q1``)."""
        dq = np.asarray(q1, dtype=float) - np.asarray(q0, dtype=float)
        return cls(q0, q1, t0, max(duration_for_acceleration(dq, a_max), min_duration))

    @property
    def t_mid(self) -> float:
        return self.t0 + 0.5 * self.duration

    @property
    def t1(self) -> float:
        return self.t0 + self.duration

    @property
    def peak_acceleration(self) -> np.ndarray:
        """|qdd| at t0 + T/4: 8 |dq| / T^2 per joint."""
        return 8.0 * np.abs(self.q1 - self.q0) / self.duration**2

    def progress(self, t: float) -> float:
        """Fraction of the duration elapsed at ``t``, clipped to [0, 1]."""
        return float(elapsed_fraction(np.array([self.t0]), np.array([self.duration]), np.array([float(t)]))[0])

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration setpoints at time ``t`` (:func:`jerk_sine`
        for a batch of one)."""
        if not np.isfinite(t):
            raise ValueError(f"t must be finite, got {t}")
        q, qd, qdd = jerk_sine(self.q0[None], self.q1[None], np.array([self.t0]), np.array([self.duration]),
                               np.array([float(t)]))
        return q[0], qd[0], qdd[0]
