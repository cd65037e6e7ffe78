"""Gait design from the 3D compass walker (ch. 4 §III-A, §IV, eq. 11-14, table I).

From a target speed ``v`` and a step time ``T`` (eq. 11)::

    x_s   = v T                                     step length
    y_s   = 2 d,   phi_s = arcsin(y_s / (2 l))     lateral placement and leg splay
    phi_h = arcsin(x_s / (2 l cos phi_s))           hip angle at impact
    dh    = l (1 - cos phi_h cos phi_s)             mid-stance rise (eq. 11 prints "sin phi_s",
                                                    a typo: the energy line of eq. 11 has cos)
    omega_0 = sqrt(2 g dh / l^2)                    from 1/2 m l^2 omega_0^2 = m g dh (eq. 11)

The ankle roll spring's potential (eq. 13), with the flattest spring ``K = m g l``::

    V(phi) = m g l cos phi + 1/2 K (phi_0 - phi)^2

Sagittal ankle moment (eq. 12, 14): ``M(t) = a sin(pi t/T) + b sin(2 pi t/T)`` with, for the
inertia ``I = m l^2`` and the conditions ``omega_0 = cos(phi_h) omega_step`` (impact loss
made up during the swing) and ``delta_phi = 2 phi_h`` (the stance leg sweeps from -phi_h to
+phi_h)::

    a = I omega_0 (1 / cos phi_h - 1) pi / (2 T)
    b = 2 pi ((2 phi_h - omega_0 T) I / T^2 - a / pi)

and the ZMP reference ``zmp_x = M / (m_w g)`` (bounds -0.05..0.13 m: heel and toe).

Table I, reproduced (``tests/test_walk_gait.py``), and where it is inconsistent:

* ``x_s = 0.35`` is ``v T = 0.347`` rounded; the rounding moves phi_h by 0.2 deg.
* ``phi_h = 21.2 deg`` is ``arcsin(v T / (2 l))``, without eq. 11's ``cos phi_s``
  (with it: 21.5 deg).
* ``omega_0 = 104 deg/s`` is the energy condition's 104.8 deg/s truncated.
* ``a = 1.115, b = -13.95`` come out (to 4 digits) with ``m = 11.6 kg`` (the text's mass),
  not the table's ``m_w = 11.5 kg``, and with phi_h = 21.2 deg, omega_0 = 104.8 deg/s.
* The text's claim that the profile satisfies -0.05 <= zmp_x <= 0.13 is false: zmp_x
  reaches -0.117 m (heel side) and +0.131 m; it also needs 14.7 N m at the ankle, 2.6 times
  the ankle pitch's continuous torque here. The walking controller therefore uses the
  profile's shape scaled to fit both (:func:`zmp_reference_walk`), and says so.
* ``dy = 0.06 m`` differs from ``d = l sin(phi_s) = 0.083 m``: dy is the placement relative
  to the COM (§IV-A), d the foot offset of the compass walker.
* "2.5 km/h = 0.68 m/s" in §IV-B: 2.5 km/h is 0.694 m/s (the table's value).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tulip_gym.robot import params as P

__all__ = ["GaitDesign", "design_gait", "moment_coefficients", "ankle_moment", "zmp_reference",
           "spring_potential", "flattest_spring", "profile_extremes", "ZMP_BOUNDS"]

#: ZMP x range under the stance foot relative to the ankle: heel and toe distance (§IV-B).
ZMP_BOUNDS: tuple[float, float] = (-P.HEEL_TO_ANKLE.value,
                                   P.FOOT_SIZE.value[0] - P.HEEL_TO_ANKLE.value)


@dataclass(frozen=True)
class GaitDesign:
    """The compass-walker gait of eq. 11 (angles in rad, lengths in m)."""

    speed: float
    step_time: float
    step_length: float
    lateral_offset: float
    splay: float
    hip_angle: float
    rise: float
    omega0: float
    a: float
    b: float
    leg_length: float
    mass: float


def design_gait(speed: float, step_time: float, splay: float | None = None,
                lateral_offset: float | None = None, leg_length: float = P.LEG_LENGTH.value,
                mass: float = P.TOTAL_MASS.value, gravity: float = P.GRAVITY.value,
                hip_cos_splay: bool = True) -> GaitDesign:
    """Eq. 11 from a target speed and step time; give either the splay ``phi_s`` or the
    lateral offset ``d`` (``y_s = 2 d``). ``hip_cos_splay=False`` drops eq. 11's
    ``cos phi_s`` from the hip angle, as table I does."""
    if speed <= 0 or step_time <= 0 or leg_length <= 0 or mass <= 0:
        raise ValueError("speed, step_time, leg_length and mass must be positive")
    if (splay is None) == (lateral_offset is None):
        raise ValueError("give exactly one of splay or lateral_offset")
    if splay is None:
        if not 0 <= lateral_offset < leg_length:
            raise ValueError(f"lateral offset {lateral_offset} m out of [0, l)")
        splay = float(np.arcsin(2 * lateral_offset / (2 * leg_length)))
    lateral_offset = leg_length * np.sin(splay)
    x_s = speed * step_time
    denom = 2 * leg_length * (np.cos(splay) if hip_cos_splay else 1.0)
    if x_s >= denom:
        raise ValueError(f"step length {x_s:.3f} m is longer than the legs allow ({denom:.3f} m)")
    phi_h = float(np.arcsin(x_s / denom))
    rise = leg_length * (1 - np.cos(phi_h) * np.cos(splay))
    omega0 = float(np.sqrt(2 * gravity * rise) / leg_length)
    a, b = moment_coefficients(phi_h, omega0, step_time, mass * leg_length**2)
    return GaitDesign(speed, step_time, x_s, float(lateral_offset), float(splay), phi_h,
                      float(rise), omega0, a, b, leg_length, mass)


def moment_coefficients(hip_angle: float, omega0: float, step_time: float,
                        inertia: float) -> tuple[float, float]:
    """(a, b) of eq. 14 solving eq. 12 for ``I = inertia`` (see the module docstring)."""
    if inertia <= 0 or step_time <= 0:
        raise ValueError("inertia and step_time must be positive")
    t = step_time
    a = inertia * omega0 * (1 / np.cos(hip_angle) - 1) * np.pi / (2 * t)
    b = 2 * np.pi * ((2 * hip_angle - omega0 * t) * inertia / t**2 - a / np.pi)
    return float(a), float(b)


def ankle_moment(t: np.ndarray | float, a: float | np.ndarray, b: float | np.ndarray,
                 step_time: float) -> np.ndarray | float:
    """Eq. 14: ``M(t) = a sin(pi t / T) + b sin(2 pi t / T)`` [N m] (elementwise: one
    profile per env when a, b are arrays)."""
    t = np.asarray(t, dtype=float)
    out = a * np.sin(np.pi * t / step_time) + b * np.sin(2 * np.pi * t / step_time)
    return float(out) if out.ndim == 0 else out


def zmp_reference(t: np.ndarray | float, a: float, b: float, step_time: float,
                  mass: float = P.WALK_TABLE_MASS.value,
                  gravity: float = P.GRAVITY.value) -> np.ndarray | float:
    """``zmp_x = M(t) / (m_w g)`` (§IV-B; m_w of table I), unbounded [m]."""
    return ankle_moment(t, a, b, step_time) / (mass * gravity)


def spring_potential(phi: np.ndarray | float, stiffness: float, rest: float,
                     mass: float = P.TOTAL_MASS.value, leg_length: float = P.LEG_LENGTH.value,
                     gravity: float = P.GRAVITY.value) -> np.ndarray | float:
    """Eq. 13: ``V = m g l cos phi + K (phi_0 - phi)^2 / 2`` [J]."""
    phi = np.asarray(phi, dtype=float)
    out = mass * gravity * leg_length * np.cos(phi) + 0.5 * stiffness * (rest - phi) ** 2
    return float(out) if out.ndim == 0 else out


def flattest_spring(mass: float = P.TOTAL_MASS.value, leg_length: float = P.LEG_LENGTH.value,
                    gravity: float = P.GRAVITY.value) -> float:
    """K = m g l: with cos x = 1 - x^2/2 it cancels gravity's curvature in eq. 13 [N m/rad]."""
    return mass * gravity * leg_length


def profile_extremes(a: float, b: float, step_time: float, n: int = 2001) -> tuple[float, float]:
    """Min and max of eq. 14 over one step [N m]."""
    m = ankle_moment(np.linspace(0, step_time, n), a, b, step_time)
    return float(np.min(m)), float(np.max(m))
