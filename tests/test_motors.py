"""The thermal motor model (``motor_model="thermal"``): the two-node model against its closed
form, the limit rule, and what the env does with it (continuous mode unchanged)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import tulip_gym  # noqa: F401
from tulip_gym.robot import params as P
from tulip_gym.robot.motors import MotorData, MotorThermal

DT = P.CONTROL_DT.value
RE30_JOINT = P.DRIVEN_JOINTS.index("left_knee")
RE25_JOINT = P.DRIVEN_JOINTS.index("left_shoulder")


def closed_form_winding(r1: float, r2: float, tau_w: float, tau_m: float, power: float, t: float) -> float:
    """Winding rise over ambient at time t under constant power from cold: the 2-node ODE
    solved by its eigenvectors (written out here, independent of the model's Sylvester step)."""
    cw, ch = tau_w / r1, tau_m / r2
    a, b = -1 / (r1 * cw), 1 / (r1 * cw)
    c, e = 1 / (r1 * ch), -(1 / r1 + 1 / r2) / ch
    tr, det = a + e, a * e - b * c
    lams = [(tr + s * math.sqrt(tr * tr - 4 * det)) / 2 for s in (1, -1)]
    vecs = [(b, lam - a) for lam in lams]  # (A - lam I) v = 0, first row
    ss = ((r1 + r2) * power, r2 * power)
    # x(0) = 0 = ss + k1 v1 + k2 v2
    (v1w, v1h), (v2w, v2h) = vecs
    d = v1w * v2h - v2w * v1h
    k1 = (-ss[0] * v2h + ss[1] * v2w) / d
    k2 = (-ss[1] * v1w + ss[0] * v1h) / d
    return ss[0] + k1 * v1w * math.exp(lams[0] * t) + k2 * v2w * math.exp(lams[1] * t)


@pytest.mark.parametrize("joint", [RE30_JOINT, RE25_JOINT])
def test_constant_current_rise_matches_the_closed_form(joint: int) -> None:
    model = MotorThermal(DT)
    d = model.data
    r1, r2, tw, tm = (float(x[joint]) for x in (d.r_th_winding, d.r_th_housing, d.tau_winding, d.tau_motor))
    torque = 0.5 * d.peak_limit
    power = float(model.power(torque ** 2)[joint])
    # P = R I^2 with I = tau / (N k_t)
    current = float(torque[joint] / (d.gear_ratio[joint] * d.torque_constant[joint]))
    assert power == pytest.approx(float(d.resistance[joint]) * current ** 2, rel=1e-12)
    w = h = model.ambient((1, 12))
    steps = int(round(5 * tm / DT))
    checks = {int(round(t / DT)) for t in (tw, 3 * tw, tm, 5 * tm)}
    for k in range(1, steps + 1):
        w, h = model.advance(w, h, np.broadcast_to(torque ** 2, (1, 12)))
        if k in checks:
            t = k * DT
            exact = closed_form_winding(r1, r2, tw, tm, power, t)
            assert w[0, joint] - d.ambient == pytest.approx(exact, rel=1e-9), t
            # maxon's approximation of two decoupled first-order rises, R_th1 P with tau_w and
            # R_th2 P with tau_m, within 3 % of the final rise
            approx = r1 * power * (1 - math.exp(-t / tw)) + r2 * power * (1 - math.exp(-t / tm))
            assert abs(w[0, joint] - d.ambient - approx) < 0.03 * (r1 + r2) * power, t
    # after 5 motor time constants: within 1 % of the steady rises (R_th1 + R_th2) P and R_th2 P
    assert w[0, joint] - d.ambient == pytest.approx((r1 + r2) * power, rel=0.01)
    assert h[0, joint] - d.ambient == pytest.approx(r2 * power, rel=0.01)


def test_limit_is_the_peak_when_cold_and_continuous_when_hot() -> None:
    model = MotorThermal(DT)
    d = model.data
    cold = model.ambient((2, 12))
    np.testing.assert_array_equal(model.limit(cold, cold)[0], [P.PEAK_TORQUE_LIMIT.value[j] for j in P.DRIVEN_JOINTS])
    hot = np.full((2, 12), d.max_temp)
    warm = hot - 5.0  # housing: the winding loses 5 K / R_th1 to it, less than the peak's power
    np.testing.assert_array_equal(model.limit(hot, warm)[1], [P.TORQUE_LIMIT.value[j] for j in P.DRIVEN_JOINTS])
    # the rule predicts: a hot winding over a cold housing cools faster than the peak heats it
    np.testing.assert_array_equal(model.limit(hot, cold), model.limit(cold, cold))
    assert np.all(d.peak_limit > d.cont_limit)


def test_running_at_the_limit_never_overheats_and_falls_back() -> None:
    """Worst case: every joint at its allowed limit every step for 20 min (the housings warm
    too): the winding never passes its maximum; the RE25 ones reach it and fall back."""
    model = MotorThermal(DT)
    d = model.data
    w = h = model.ambient((1, 12))
    fell_back = np.zeros(12, dtype=bool)
    hottest = w.copy()
    for _ in range(int(1200 / DT)):
        limit = model.limit(w, h)
        fell_back |= (limit == d.cont_limit)[0]
        w, h = model.advance(w, h, limit ** 2)
        hottest = np.maximum(hottest, w)
    assert np.all(hottest <= d.max_temp)
    assert fell_back[RE25_JOINT] and hottest[0, RE25_JOINT] > d.max_temp - 1.0
    # the RE30's gearhead-bound peak stays under the maximum even in steady state:
    # (R_th1 + R_th2) R (7.5 / (66 k_t))^2 = 91 K over 25 C
    assert not fell_back[RE30_JOINT]


def test_bad_motor_data_and_step_are_refused() -> None:
    with pytest.raises(ValueError, match="dt must be positive"):
        MotorThermal(0.0)
    d = MotorData.from_params()
    bad = MotorData(**{**d.__dict__, "max_temp": d.ambient})
    with pytest.raises(ValueError, match="must exceed the ambient"):
        MotorThermal(DT, bad)
    with pytest.raises(ValueError, match="motor_model must be one of"):
        gym.make("TulipStand-v0", motor_model="stall")


def _saturating_run(motor_model: str, steps: int = 15, hot: bool = False):
    env = gym.make("TulipStand-v0", motor_model=motor_model).unwrapped
    env.reset(seed=1)
    if hot:  # as after minutes of work: every winding at its maximum
        env._core.winding_temp[:] = P.MOTOR_MAX_WINDING_TEMP.value
        env._core.housing_temp[:] = P.MOTOR_MAX_WINDING_TEMP.value - 5.0
    action = np.ones(12, dtype=np.float32)  # every setpoint 0.3 rad off: the servos saturate
    info = {}
    for _ in range(steps):
        _, _, terminated, _, info = env.step(action)
        if terminated:
            break
    return env, info


def test_thermal_mode_allows_more_torque_than_continuous_and_falls_back_when_hot() -> None:
    cont_env, cont = _saturating_run("continuous")
    generated = gym.make("TulipStand-v0").unwrapped.model.actuator_forcerange
    np.testing.assert_array_equal(cont_env.model.actuator_forcerange, generated)  # untouched
    assert cont["peak_torque_ratio"] <= 1.0 + 1e-9
    therm_env, therm = _saturating_run("thermal")
    assert therm["peak_torque_ratio"] > 1.2  # past the continuous limit
    assert therm["winding_temp_max"] > cont["winding_temp_max"] > P.AMBIENT_TEMP.value
    assert therm["winding_temp_max"] == therm_env.winding_temp.max()
    _, hot = _saturating_run("thermal", steps=1, hot=True)
    assert hot["peak_torque_ratio"] <= 1.0 + 1e-9  # back at the continuous limit
