"""Native PID servos: the thesis law, switches, runtime gains, torque limit, reference check."""

import mujoco
import numpy as np
import pytest

from tulip_gym.control.pid import PidGains, ThesisPid, gains_from_bandwidth
from tulip_gym.envs.pid_check import compare_with_reference
from tulip_gym.envs.servos import ServoBank
from tulip_gym.robot import params as P
from tulip_gym.robot.model import TulipModel, load_model


@pytest.fixture()
def rig():
    robot = TulipModel(load_model())
    data = mujoco.MjData(robot.model)
    return robot, data, ServoBank(robot)


def _torque(robot, data, q_set, qd_set, act=0.0):
    robot.set_setpoints(data, q_set, qd_set)
    data.act[:] = act
    mujoco.mj_forward(robot.model, data)
    return robot.actuator_torque(data)


def test_native_servo_is_parallel_pid_on_error(rig):
    robot, data, servos = rig
    rng = np.random.default_rng(0)
    q = rng.uniform(-0.2, 0.2, 14)
    qd = rng.uniform(-0.5, 0.5, 14)
    robot.set_qpos(data, q)
    data.qvel[robot.dof_adr] = qd
    q_set, qd_set = rng.uniform(-0.2, 0.2, 12), rng.uniform(-0.5, 0.5, 12)
    gains = PidGains(kp=rng.uniform(1, 5, 12), ki=rng.uniform(0, 2, 12), kv=rng.uniform(0, 0.1, 12))
    servos.set_gains(gains)
    tau = _torque(robot, data, q_set, qd_set, act=0.05)
    expected = gains.kp * (q_set - q[:12]) + gains.kv * (qd_set - qd[:12]) + gains.ki * 0.05
    np.testing.assert_allclose(tau, np.clip(expected, -robot.torque_limit, robot.torque_limit), rtol=1e-9)


def test_torque_is_clipped_at_continuous_limit(rig):
    robot, data, _ = rig
    tau = _torque(robot, data, np.full(12, 1.0), np.zeros(12))
    np.testing.assert_allclose(np.abs(tau), robot.torque_limit)


def test_switching_one_joint_off_leaves_the_others(rig):
    robot, data, servos = rig
    q_set = np.full(12, 0.01)
    before = _torque(robot, data, q_set, np.zeros(12))
    servos.enable("left_knee", False)
    after = _torque(robot, data, q_set, np.zeros(12))
    k = P.DRIVEN_JOINTS.index("left_knee")
    assert after[k] == 0.0
    np.testing.assert_array_equal(np.delete(after, k), np.delete(before, k))
    servos.enable("left_knee", True)
    np.testing.assert_array_equal(_torque(robot, data, q_set, np.zeros(12)), before)
    with pytest.raises(KeyError, match="no driven joint 'left_elbow'"):
        servos.enable("left_elbow", False)


def test_gains_change_at_run_time(rig):
    robot, data, servos = rig
    q_set = np.full(12, 0.01)
    base = _torque(robot, data, q_set, np.zeros(12))
    servos.set_joint_gains("left_hip_y", kp=80.0, ki=0.0, kv=1.0)
    i = P.DRIVEN_JOINTS.index("left_hip_y")
    assert _torque(robot, data, q_set, np.zeros(12))[i] == pytest.approx(80.0 * 0.01)
    assert base[i] == pytest.approx(P.STAND_GAINS.value["left_hip_y"][0] * 0.01)


def test_gains_validated():
    with pytest.raises(ValueError, match="kp must be finite and non-negative"):
        PidGains(kp=-np.ones(12), ki=np.zeros(12), kv=np.zeros(12))
    with pytest.raises(ValueError, match="zeta"):
        gains_from_bandwidth(0.1, 10.0, zeta=0.0)


def test_bandwidth_gains_give_the_requested_damping_ratio():
    g = gains_from_bandwidth(0.2, 12.0, zeta=0.7)
    # closed loop I s^2 + kv s + kp: wn = sqrt(kp / I), zeta = kv / (2 sqrt(kp I))
    assert np.sqrt(g.kp / 0.2) == pytest.approx(np.full(12, 12.0))
    assert g.kv / (2 * np.sqrt(g.kp * 0.2)) == pytest.approx(np.full(12, 0.7))


def test_reference_pid_tame_derivative_matches_its_transfer_function():
    """A ramp e = r t: the tame derivative rises to K Td r as 1 - exp(-t / (beta Td))."""
    kp, kv, beta, r, dt = 10.0, 0.5, 0.1, 2.0, 1e-4
    pid = ThesisPid(kp, 0.0, kv, beta=beta)
    td = kv / kp
    t = np.arange(0, 2001) * dt  # the first call (e = 0) settles the filter
    out = np.array([pid(np.array([r * tk]), dt)[0] for tk in t])
    expected = kp * r * t + kv * r * (1 - np.exp(-t / (beta * td)))
    # zero-order hold of a ramp lags by dt/2: 1 % of the derivative's final value here
    np.testing.assert_allclose(out, expected, atol=0.02 * kv * r)
    assert out[-1] - kp * r * t[-1] == pytest.approx(kv * r, rel=1e-3)


def test_native_servo_matches_thesis_reference_on_one_joint():
    loose = compare_with_reference("left_hip_y", beta=0.3)
    tight = compare_with_reference("left_hip_y", beta=0.001)
    # The only modelled difference is the derivative filter: shrinking it closes the gap.
    assert tight.max_angle_diff < loose.max_angle_diff
    assert tight.max_angle_diff < 1e-3  # rad, over a 0.6 rad swing
    assert tight.rms_tracking_error < 0.1
