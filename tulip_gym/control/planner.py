"""The gait controller's COM plan: the linear inverted pendulum over one step.

The sagittal COM motion is planned on the linear inverted pendulum (LIPM, Kajita et al.
2001; the cart-table model of Kajita et al. 2003 has the same dynamics): the COM at constant
height ``z_c`` above the floor, ``c`` its horizontal position relative to the stance ankle,
``p`` the ZMP (same frame), ``omega = sqrt(g / z_c)``::

    c'' = omega^2 (c - p)                                                    (1)

The ZMP reference of a step is held constant at ``p``, inside the stance foot and within the
ankle pitch motor's torque (the caller's feasible range). The periodic gait of steps ``L``
every ``T`` (the next stance ankle ``L`` ahead) is then the solution of (1) symmetric about
mid-stance, from ``p - L/2`` to ``p + L/2``::

    c(t) = p + (L / 2) sinh(omega (t - T/2)) / sinh(omega T / 2)             (2)
    c'(t) = (L / 2) omega cosh(omega (t - T/2)) / sinh(omega T / 2)

whose mean speed is ``L / T``; it is fastest at the touchdowns and slowest over the ankle
(the constant-speed motion ``c = p - L/2 + (L/T) t`` instead needs the ZMP to follow the COM
across the foot, ``p(t) = c(t)``: +-L/2, beyond the ankle motor's torque for steps longer
than about 0.1 m). The divergent component of motion (the capture point, Pratt et al. 2006)
``xi = c + c' / omega`` of (2) is ``p + L/2 (cosh + sinh) / sinh``; a velocity error ``dv``
moves it by ``dv / omega``, the basis of the footstep correction.

Every function is elementwise over arrays (one row per robot of a batch).
"""

from __future__ import annotations

import numpy as np

__all__ = ["lipm_omega", "periodic_com"]


def lipm_omega(com_height: float, gravity: float) -> float:
    """``omega = sqrt(g / z_c)`` [1/s] of (1); ``com_height`` > 0 [m]."""
    if not (com_height > 0 and gravity > 0):
        raise ValueError(f"com_height and gravity must be positive, got {com_height}, {gravity}")
    return float(np.sqrt(gravity / com_height))


def periodic_com(t: np.ndarray, step_length: np.ndarray, omega: float,
                 step_time: float) -> tuple[np.ndarray, np.ndarray]:
    """(2): how far the COM has moved over the stance ankle ``t`` into the step,
    ``c(t) - c(0)``, and its velocity ``c'(t)``, for steps ``step_length`` every
    ``step_time`` [m, m/s] (the ZMP ``p`` drops out of the displacement)."""
    if not step_time > 0:
        raise ValueError(f"step_time must be positive, got {step_time}")
    half = 0.5 * omega * step_time
    k = 0.5 * step_length / np.sinh(half)
    u = omega * t - half
    return k * (np.sinh(u) + np.sinh(half)), k * omega * np.cosh(u)
