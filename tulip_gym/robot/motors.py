"""The motors' thermal model and the torque limit it allows (``motor_model="thermal"``).

The thesis clips every joint torque at the motor's maximum continuous torque (§2.2) and calls
that "an extremely conservative estimation, as the stall torque of a motor can be sustained
shortly". :class:`MotorThermal` estimates each driven joint's winding temperature with maxon's
standard two-node model (app. B's thermal data) and allows the peak torque while the winding
stays under its maximum.

Two nodes per motor, winding (w) and housing (h), as temperature rises over ambient
theta = T - T_amb::

    C_w dtheta_w/dt = P - (theta_w - theta_h) / R_th1
    C_h dtheta_h/dt = (theta_w - theta_h) / R_th1 - theta_h / R_th2
    C_w = tau_w / R_th1,  C_h = tau_m / R_th2                       (maxon's convention)

with the Joule power of the winding ``P = R I^2``, ``I = tau_motor / k_t`` and
``tau_motor = tau_joint / N`` (gear ratio N, an ideal gear as ``torque_limit`` has it). Under
a constant power the winding rises to ``(R_th1 + R_th2) P`` and the housing to ``R_th2 P``.

The control step dt keeps the power constant over the step, taken as the mean of tau^2 over
the physics substeps (what heats: ``mean_k tau_k^2``, not ``(mean_k tau_k)^2``), so the step
is integrated exactly: with ``x = (theta_w, theta_h)``, ``dx/dt = A x + b P``,

    x' = Phi x + Gamma P,   Phi = exp(A dt),   Gamma = A^-1 (Phi - I) b,

``exp(A dt)`` of each joint's 2 x 2 ``A`` by Sylvester's formula over its two (real,
negative, distinct) eigenvalues: ``exp(A t) = (e^(l1 t) (A - l2 I) - e^(l2 t) (A - l1 I)) / (l1 - l2)``.

The limit for the coming control step (:meth:`MotorThermal.limit`): the peak torque
(``peak_torque_limit``: stall torque x N, clipped at the gearhead's intermittent rating) where
the winding, predicted one step ahead as if it ran at the peak all step, stays at or under its
maximum; else the continuous limit (``torque_limit``). As the continuous torque alone heats the
windings to about 75 C (RE30: (6.0 + 1.7) K/W x 6.6 W; RE25 74 C), falling back to it always
cools a winding at its maximum, so the winding temperature never exceeds it.

Array functions over a batch, ``(B, 12)`` in thesis joint order; no MuJoCo.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from tulip_gym.robot import params as P

__all__ = ["MotorThermal", "MotorData"]


@dataclass(frozen=True)
class MotorData:
    """Per-joint motor data, (n,) arrays (SI units, temperatures in deg C)."""

    resistance: np.ndarray  #: terminal resistance R [ohm]
    torque_constant: np.ndarray  #: k_t [Nm/A]
    gear_ratio: np.ndarray  #: N [-]
    r_th_winding: np.ndarray  #: R_th1, winding-housing [K/W]
    r_th_housing: np.ndarray  #: R_th2, housing-ambient [K/W]
    tau_winding: np.ndarray  #: tau_w [s]
    tau_motor: np.ndarray  #: tau_m [s]
    cont_limit: np.ndarray  #: continuous joint torque limit [Nm]
    peak_limit: np.ndarray  #: peak joint torque limit [Nm]
    max_temp: float  #: max winding temperature [C]
    ambient: float  #: ambient temperature [C]

    @classmethod
    def from_params(cls, joints: Sequence[str] = P.DRIVEN_JOINTS) -> MotorData:
        """The table's values (``tulip_gym.robot.params``) for ``joints``."""
        motor = [P.JOINT_MOTOR.value[j] for j in joints]

        def per_motor(q: P.Quantity, k: int | None = None) -> np.ndarray:
            return np.array([q.value[m] if k is None else q.value[m][k] for m in motor], dtype=float)

        return cls(
            resistance=per_motor(P.MOTOR_RESISTANCE),
            torque_constant=per_motor(P.MOTOR_TORQUE_CONSTANT),
            gear_ratio=np.array([P.GEAR_RATIO.value[j] for j in joints], dtype=float),
            r_th_winding=per_motor(P.MOTOR_THERMAL_RESISTANCE, 0),
            r_th_housing=per_motor(P.MOTOR_THERMAL_RESISTANCE, 1),
            tau_winding=per_motor(P.MOTOR_THERMAL_TIME_CONSTANT, 0),
            tau_motor=per_motor(P.MOTOR_THERMAL_TIME_CONSTANT, 1),
            cont_limit=np.array([P.TORQUE_LIMIT.value[j] for j in joints], dtype=float),
            peak_limit=np.array([P.PEAK_TORQUE_LIMIT.value[j] for j in joints], dtype=float),
            max_temp=float(P.MOTOR_MAX_WINDING_TEMP.value),
            ambient=float(P.AMBIENT_TEMP.value),
        )


class MotorThermal:
    """Winding and housing temperatures of n motors over a batch, stepped every ``dt`` s
    (see the module doc for the model, its exact step and the limit rule)."""

    def __init__(self, dt: float, data: MotorData | None = None) -> None:
        if not dt > 0:
            raise ValueError(f"the thermal model's step dt must be positive, got {dt}")
        d = MotorData.from_params() if data is None else data
        fields = (d.resistance, d.torque_constant, d.gear_ratio, d.r_th_winding, d.r_th_housing,
                  d.tau_winding, d.tau_motor, d.cont_limit, d.peak_limit)
        if not all(np.all(np.asarray(f) > 0) for f in fields):
            raise ValueError("motor data (resistances, constants, ratios, time constants, limits) must be positive")
        if not d.max_temp > d.ambient:
            raise ValueError(f"max winding temperature {d.max_temp} C must exceed the ambient {d.ambient} C")
        self.data = d
        self.dt = float(dt)
        #: P = joule_gain * tau_joint^2 [W/Nm^2]: R / (N k_t)^2
        self.joule_gain = d.resistance / (d.gear_ratio * d.torque_constant) ** 2
        c_w = d.tau_winding / d.r_th_winding
        c_h = d.tau_motor / d.r_th_housing
        # A = [[a, b], [c, e]] per joint, b_in = (1 / C_w, 0)
        a, b = -1.0 / (d.r_th_winding * c_w), 1.0 / (d.r_th_winding * c_w)
        c, e = 1.0 / (d.r_th_winding * c_h), -(1.0 / d.r_th_winding + 1.0 / d.r_th_housing) / c_h
        half_trace, det = (a + e) / 2, a * e - b * c
        root = np.sqrt(half_trace ** 2 - det)
        l1, l2 = half_trace + root, half_trace - root
        e1, e2 = np.exp(l1 * self.dt), np.exp(l2 * self.dt)
        # Sylvester: Phi = (e1 (A - l2 I) - e2 (A - l1 I)) / (l1 - l2)
        self.phi_ww = (e1 * (a - l2) - e2 * (a - l1)) / (l1 - l2)
        self.phi_wh = (e1 - e2) * b / (l1 - l2)
        self.phi_hw = (e1 - e2) * c / (l1 - l2)
        self.phi_hh = (e1 * (e - l2) - e2 * (e - l1)) / (l1 - l2)
        # Gamma = A^-1 (Phi - I) (1 / C_w, 0); A^-1 = [[e, -b], [-c, a]] / det
        gw, gh = (self.phi_ww - 1.0) / c_w, self.phi_hw / c_w
        self.gamma_w = (e * gw - b * gh) / det
        self.gamma_h = (-c * gw + a * gh) / det
        #: the winding's rise under the peak torque's power, predicted one step ahead
        self._peak_rise = self.gamma_w * self.joule_gain * d.peak_limit ** 2

    def ambient(self, shape: tuple[int, ...]) -> np.ndarray:
        """Motors at ambient temperature (an episode's start), ``shape`` [C]."""
        return np.full(shape, self.data.ambient)

    def power(self, mean_sq_torque: np.ndarray) -> np.ndarray:
        """(B, n) Joule power of the windings [W] from the joints' mean tau^2 over a step [Nm^2]."""
        return self.joule_gain * mean_sq_torque

    def advance(self, winding: np.ndarray, housing: np.ndarray,
                mean_sq_torque: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(winding, housing) temperatures [C], (B, n) each, one step ``dt`` on from these
        under the joints' mean tau^2 over that step (B, n) [Nm^2]."""
        amb = self.data.ambient
        tw, th, p = winding - amb, housing - amb, self.power(mean_sq_torque)
        return (amb + (self.phi_ww * tw + self.phi_wh * th + self.gamma_w * p),
                amb + (self.phi_hw * tw + self.phi_hh * th + self.gamma_h * p))

    def limit(self, winding: np.ndarray, housing: np.ndarray) -> np.ndarray:
        """(B, n) joint torque limit [Nm] for the coming step: the peak where the winding
        stays at or under its maximum after a step at the peak, else the continuous limit."""
        amb, d = self.data.ambient, self.data
        predicted = self.phi_ww * (winding - amb) + self.phi_wh * (housing - amb) + self._peak_rise
        return np.where(predicted <= d.max_temp - amb, d.peak_limit, d.cont_limit)
