"""ZMP from the ankle force/torque sensors (eq. 8) against the COP from the contact forces."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from tulip_gym.control import zmp as Z
from tulip_gym.envs.contacts import contact_cop
from tulip_gym.control.pid import PidGains
from tulip_gym.envs.servos import ServoBank
from tulip_gym.robot import params as P
from tulip_gym.robot.model import TulipModel, load_model


def _sim(q: np.ndarray | None = None):
    model = load_model()
    robot = TulipModel(model)
    data = mujoco.MjData(model)
    q = np.array([P.STAND_POSE.value[n] for n in P.JOINT_NAMES]) if q is None else q
    robot.set_qpos(data, q)
    robot.place_on_floor(data)
    robot.set_setpoints(data, q[: len(P.DRIVEN_JOINTS)], np.zeros(len(P.DRIVEN_JOINTS)))
    mujoco.mj_forward(model, data)
    return model, robot, data


def _zmp_and_cop(model, robot, data, side):
    mujoco.mj_rnePostConstraint(model, data)
    force = robot.sensor(data, f"{side}_ankle_force")
    torque = robot.sensor(data, f"{side}_ankle_torque")
    zx, zy = Z.ankle_zmp_xy(force, torque)
    site = robot.ankle_site[side]
    rot = data.site_xmat[site].reshape(3, 3)
    zmp_w = data.site_xpos[site] + rot @ np.array([zx, zy, -P.ANKLE_HEIGHT.value])
    cop_w, fn = contact_cop(model, data, [robot.sole_geom[side]], robot.floor_geom)
    return zmp_w, cop_w, fn, Z.normal_force(force)


def test_sensor_sign_convention() -> None:
    """The sensors give the parent-on-foot wrench: standing, the leg pushes the foot down and
    the normal force from eq. 8's F_N = m_f g - F_az equals the contact normal force."""
    model, robot, data = _sim()
    for _ in range(500):
        mujoco.mj_step(model, data)
    for side in P.SIDES:
        zmp_w, cop_w, fn_contact, fn_sensor = _zmp_and_cop(model, robot, data, side)
        assert robot.sensor(data, f"{side}_ankle_force")[2] < 0
        assert fn_sensor == pytest.approx(fn_contact, rel=0.02)
    total = sum(_zmp_and_cop(model, robot, data, s)[2] for s in P.SIDES)
    assert total == pytest.approx(P.TOTAL_MASS.value * 9.81, rel=0.02)


def test_standing_zmp_equals_cop() -> None:
    model, robot, data = _sim()
    for _ in range(1000):
        mujoco.mj_step(model, data)
    for side in P.SIDES:
        zmp_w, cop_w, fn, _ = _zmp_and_cop(model, robot, data, side)
        assert fn > 20
        assert np.linalg.norm(zmp_w[:2] - cop_w[:2]) < 0.005


def test_quasi_static_lean_tracks_cop() -> None:
    """Lean slowly back and forth on the ankles: the ZMP moves, and stays on the COP."""
    model, robot, data = _sim()
    n = len(P.DRIVEN_JOINTS)
    ServoBank(robot, PidGains(kp=np.full(n, 150.0), ki=np.zeros(n), kv=np.full(n, 3.0)))
    base = np.array([P.STAND_POSE.value[n] for n in P.DRIVEN_JOINTS])
    idx = [P.DRIVEN_JOINTS.index(f"{s}_ankle_y") for s in P.SIDES]
    errors, zmps = [], []
    while data.time < 4.0:
        q_set = base.copy()
        q_set[idx] = 0.03 * np.sin(2 * np.pi * data.time / 4.0)
        robot.set_setpoints(data, q_set, np.zeros_like(q_set))
        mujoco.mj_step(model, data, nstep=10)
        if data.time > 0.5:
            zmp_w, cop_w, fn, _ = _zmp_and_cop(model, robot, data, "left")
            assert robot.torso_height(data) > 0.55  # still standing
            errors.append(np.linalg.norm(zmp_w[:2] - cop_w[:2]))
            zmps.append(zmp_w[0] - data.site_xpos[robot.ankle_site["left"]][0])
    assert max(errors) < 0.01
    assert np.ptp(zmps) > 0.01  # it really moved


def test_zmp_outside_polygon_is_reported() -> None:
    """A wrench whose eq. 8 ZMP lies beyond the toe: negative margin, non-zero M_u."""
    fn = 100.0
    foot = Z.FootGeometry(mass=0.0)
    force = np.array([0.0, 0.0, -fn])
    torque = np.array([0.0, 0.2 * fn, 0.0])  # M_ay = 0.2 F_N: ZMP 0.2 m ahead of the ankle
    zmp = np.array(Z.ankle_zmp_xy(force, torque, foot))
    assert zmp == pytest.approx([0.2, 0.0])
    corners = Z.sole_corners_xy([0.04, 0.0, 0.005], np.eye(3).ravel(), [0.09, 0.065, 0.005])
    margin = Z.polygon_margin_xy(zmp, corners)
    assert margin == pytest.approx(-(0.2 - 0.13))
    cop_edge = np.array([0.13, 0.0])  # the COP can only reach the toe edge
    mu = Z.unbalanced_moment(zmp, cop_edge, fn)
    assert mu == pytest.approx([-fn * 0.07, 0.0])
    assert Z.unbalanced_moment(cop_edge, cop_edge, fn) == pytest.approx([0.0, 0.0])


def test_eq8_terms_against_statics() -> None:
    """Eq. 8 with all terms (lateral forces, foot mass): the ground wrench it implies has no
    x/y moment about the ZMP."""
    rng = np.random.default_rng(3)
    foot = Z.FootGeometry()
    for _ in range(20):
        f = np.array([rng.normal(0, 10), rng.normal(0, 10), -rng.uniform(20, 120)])
        m = rng.normal(0, 3, 3)
        zx, zy = Z.ankle_zmp_xy(f, m, foot)
        pz = np.array([zx, zy, 0.0])
        pa = np.array([0.0, 0.0, foot.ankle_height])
        pg = np.array(foot.com)
        fg = np.array([0.0, 0.0, -foot.mass * foot.gravity])
        # ground wrench = -(parent + gravity); its moment about P_z
        f_c = -(f + fg)
        m_c_about_origin = -(m + np.cross(pa, f) + np.cross(pg, fg))
        m_c_about_z = m_c_about_origin - np.cross(pz, f_c)
        assert m_c_about_z[:2] == pytest.approx([0.0, 0.0], abs=1e-9)
    assert np.all(np.isnan(Z.ankle_zmp_xy([0, 0, 10.0], [0.0, 0.0, 0.0])))


def test_eq8_over_a_batch_of_feet() -> None:
    """Eq. 8 on (B, 2, 3) wrenches: every foot as alone, NaN exactly where unloaded."""
    rng = np.random.default_rng(5)
    force = np.stack([rng.normal(0, 10, (6, 2)), rng.normal(0, 10, (6, 2)), -rng.uniform(-5, 120, (6, 2))], axis=-1)
    force[1, 0, 2] = 20.0  # the shank pulls the foot up: no load
    force[4, 1, 2] = Z.FootGeometry().mass * 9.81 - 1e-7  # a hanging foot, just below min_force
    torque = rng.normal(0, 3, (6, 2, 3))
    zx, zy = Z.ankle_zmp_xy(force, torque)
    fn = Z.normal_force(force)
    assert fn.shape == zx.shape == (6, 2)
    assert np.array_equal(np.isnan(zx), fn < 1e-6) and np.isnan(zx).sum() == 2
    for i in range(6):
        for k in range(2):
            one = Z.ankle_zmp_xy(force[i, k], torque[i, k])
            np.testing.assert_array_equal([zx[i, k], zy[i, k]], one)
            assert fn[i, k] == Z.FootGeometry().mass * 9.81 - force[i, k, 2]
