"""Per-joint PID of the thesis (eq. 2.13, app. E.4), run natively by MuJoCo.

The thesis' controller is a parallel PID on the setpoint error e = q_set - q::

    uP = K e
    uI = integral(Ki e) dt
    uD = K Td s / (1 + beta Td s) e        ("tame" derivative, tameness beta)
    y  = on * (uP + uI + uD),  clipped at the motor's continuous torque x gear ratio

(app. E.4 writes uD = K e / beta - Kd * integral(uD), the same filter with Kd = 1/(beta Td)).

Here each driven joint is a MuJoCo ``pid`` actuator, evaluated at every physics step inside
``mj_step`` (no Python call per step)::

    tau = clip(kp (q_set - q) + kv (qd_set - qd) + ki * integral(q_set - q) dt, +-limit)

with kp = K, kv = K Td, ki = Ki. The derivative acts on the velocity error, using the
setpoint velocity the setpoint generator knows and the measured joint speed, instead of
filtering the numerical derivative of K e: it equals the thesis' derivative in the limit
beta -> 0 (no filter lag, no setpoint kick from a finite difference), and it lets MuJoCo's
implicit integrator treat kv as a damper, which keeps stiff gains stable at the physics
rate. :class:`ThesisPid` is a plain reference of the thesis equations for comparison.

The gains are written into the MuJoCo model at run time by
:class:`tulip_gym.envs.servos.ServoBank` (this module is plain math, no simulator).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Mapping

import numpy as np

from tulip_gym.robot import params as P

__all__ = ["PidGains", "ThesisPid", "gains_from_bandwidth"]


def _vec(x: float | Iterable[float], n: int, what: str) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(x, dtype=float), (n,)).copy()
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"{what} must be finite and non-negative, got {arr}")
    return arr


@dataclass(frozen=True)
class PidGains:
    """Gains for the 12 driven joints in thesis order: kp [Nm/rad], ki [Nm/(rad s)], kv [Nm s/rad]."""

    kp: np.ndarray
    ki: np.ndarray
    kv: np.ndarray

    def __post_init__(self) -> None:
        n = len(P.DRIVEN_JOINTS)
        object.__setattr__(self, "kp", _vec(self.kp, n, "kp"))
        object.__setattr__(self, "ki", _vec(self.ki, n, "ki"))
        object.__setattr__(self, "kv", _vec(self.kv, n, "kv"))

    @classmethod
    def from_table(cls, table: Mapping[str, tuple[float, float, float]]) -> "PidGains":
        """Build from a per-joint ``{name: (kp, ki, kv)}`` table such as ``params.STAND_GAINS``."""
        missing = [n for n in P.DRIVEN_JOINTS if n not in table]
        if missing:
            raise KeyError(f"gain table lacks joints {missing}")
        rows = np.array([table[n] for n in P.DRIVEN_JOINTS], dtype=float)
        return cls(rows[:, 0], rows[:, 1], rows[:, 2])

    @classmethod
    def stand(cls) -> "PidGains":
        return cls.from_table(P.STAND_GAINS.value)


def gains_from_bandwidth(
    inertia: float | np.ndarray, bandwidth: float | np.ndarray, zeta: float = 0.7,
    integral_ratio: float = 0.0,
) -> PidGains:
    """Gains placing each joint's closed loop at natural frequency ``bandwidth`` [rad/s].

    For a joint of inertia I: kp = I w^2, kv = 2 zeta I w (damping ratio zeta; the thesis
    uses 0.7 for getting up, §3.2) and ki = integral_ratio * w * kp (ratio 0 = PD).
    """
    n = len(P.DRIVEN_JOINTS)
    inertia = _vec(inertia, n, "inertia")
    w = _vec(bandwidth, n, "bandwidth")
    if not 0 < zeta:
        raise ValueError(f"zeta must be positive, got {zeta}")
    kp = inertia * w**2
    return PidGains(kp=kp, ki=integral_ratio * w * kp, kv=2 * zeta * inertia * w)


class ThesisPid:
    """Reference implementation of eq. 2.13 / app. E.4 for any number of joints.

    Integrates the I and tame-D states with the exact zero-order-hold discretisation of the
    first-order filter, so it is accurate at any step size. ``kv`` is the derivative gain
    K Td; ``beta`` the tameness (filter time constant beta Td).
    """

    def __init__(self, kp: np.ndarray | float, ki: np.ndarray | float, kv: np.ndarray | float,
                 beta: float = P.PID_TAMENESS.value,
                 limit: np.ndarray | float = np.inf) -> None:
        self.kp = np.atleast_1d(np.asarray(kp, dtype=float))
        self.ki = np.broadcast_to(np.asarray(ki, dtype=float), self.kp.shape).copy()
        self.kv = np.broadcast_to(np.asarray(kv, dtype=float), self.kp.shape).copy()
        if not 0 < beta:
            raise ValueError(f"tameness beta must be positive, got {beta}")
        self.beta = beta
        self.limit = np.broadcast_to(np.asarray(limit, dtype=float), self.kp.shape).copy()
        self.reset()

    def reset(self) -> None:
        self.integral = np.zeros_like(self.kp)
        self.d_state = np.zeros_like(self.kp)  # filtered K e (the derivative filter's output)
        self._started = False

    def __call__(self, error: np.ndarray, dt: float) -> np.ndarray:
        e = np.asarray(error, dtype=float)
        if not self._started:  # start the filter settled on the first error: no kick
            self._started = True
            self.d_state = self.kp * e
        # uD = K Td s/(1 + beta Td s) e = Td x' with x the first-order lag of K e
        # (time constant beta Td); x is advanced exactly (zero-order hold), so uD tends to
        # the backward-difference derivative K Td (e_k - e_k-1)/dt as beta -> 0.
        td = np.divide(self.kv, self.kp, out=np.zeros_like(self.kp), where=self.kp > 0)
        tau_f = self.beta * td
        alpha = np.exp(-dt / np.where(tau_f > 0, tau_f, 1.0)) * (tau_f > 0)
        x_old = self.d_state
        self.d_state = alpha * x_old + (1 - alpha) * self.kp * e
        u_d = td * (self.d_state - x_old) / dt
        self.integral += self.ki * e * dt
        return np.clip(self.kp * e + self.integral + u_d, -self.limit, self.limit)
