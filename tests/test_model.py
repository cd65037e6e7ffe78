"""The MJCF matches the parameter table: masses, dimensions, joints, springs, contacts."""

import mujoco
import numpy as np
import pytest

from tulip_gym.robot import mjcf
from tulip_gym.robot import params as P
from tulip_gym.robot.model import SENSORS, TulipModel, load_model


@pytest.fixture(scope="module")
def robot() -> TulipModel:
    return TulipModel(load_model())


def test_committed_mjcf_is_generated_from_the_table():
    assert mjcf.ROBOT_XML.read_text() == mjcf.robot_xml(), "run python -m tulip_gym.robot.mjcf"
    assert mjcf.SCENE_XML.read_text() == mjcf.scene_xml(), "run python -m tulip_gym.robot.mjcf"


def test_parameter_doc_is_rendered_from_the_table():
    from pathlib import Path

    doc = Path(__file__).resolve().parents[1] / "docs" / "parameters.md"
    assert doc.read_text() == P.render_markdown(), "run python -m tulip_gym.robot.params > docs/parameters.md"


def test_total_mass_matches_table(robot):
    m = robot.model
    assert sum(P.BODY_MASS.value[k] * (1 if k == "torso" else 2) for k in P.BODY_MASS.value) == pytest.approx(
        P.TOTAL_MASS.value
    )
    assert m.body_subtreemass[robot.torso_id] == pytest.approx(P.TOTAL_MASS.value, abs=1e-3)


def test_eleven_bodies_with_mass_and_four_helpers(robot):
    m = robot.model
    masses = m.body_mass[1:]  # skip world
    heavy = int(np.sum(masses > 0.01))
    light = int(np.sum(masses <= 0.01))
    assert (heavy, light) == (11, 4)


def test_joint_names_and_order(robot):
    assert len(P.JOINT_NAMES) == 14
    assert P.JOINT_NAMES[:6] == tuple(f"left_{j}" for j in P.LIMB_JOINTS)
    assert P.JOINT_NAMES[12:] == ("left_ankle_x", "right_ankle_x")
    for name in P.JOINT_NAMES:
        assert mujoco.mj_name2id(robot.model, mujoco.mjtObj.mjOBJ_JOINT, name) >= 0


def _site_pos(robot, data, name):
    return data.site_xpos[mujoco.mj_name2id(robot.model, mujoco.mjtObj.mjOBJ_SITE, name)]


def test_key_dimensions(robot):
    m = robot.model
    d = mujoco.MjData(m)
    robot.place_on_floor(d)
    mujoco.mj_kinematics(m, d)
    # Leg length: hip axis to sole at zero angles.
    hip = d.xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "left_hip")]
    sole = robot.sole_geom["left"]
    sole_bottom = d.geom_xpos[sole, 2] - m.geom_size[sole, 2]
    assert hip[2] - sole_bottom == pytest.approx(P.LEG_LENGTH.value, abs=1e-9)
    # Sole 0.18 x 0.13 m, ankle 0.05 m from the heel.
    assert 2 * m.geom_size[sole, :2] == pytest.approx(P.FOOT_SIZE.value)
    ankle = _site_pos(robot, d, "left_ankle")
    heel_x = d.geom_xpos[sole, 0] - m.geom_size[sole, 0]
    assert ankle[0] - heel_x == pytest.approx(P.HEEL_TO_ANKLE.value)
    # Torso ellipsoid and contact shapes.
    torso = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "torso_shell")
    assert m.geom_type[torso] == mujoco.mjtGeom.mjGEOM_ELLIPSOID
    assert m.geom_size[torso] == pytest.approx(P.TORSO_ELLIPSOID.value)
    for side in P.SIDES:
        for g in (f"{side}_knee_cap", f"{side}_arm_tip"):
            gid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g)
            assert m.geom_type[gid] == mujoco.mjtGeom.mjGEOM_SPHERE


def test_only_thesis_contact_shapes_collide_and_only_with_the_floor(robot):
    m = robot.model
    names = sorted(m.geom(g).name for g in robot.collision_geoms)
    expected = sorted(["torso_shell"] + [f"{s}_{k}" for s in P.SIDES for k in ("sole", "knee_cap", "arm_tip")])
    assert names == expected
    for g in robot.collision_geoms:
        assert m.geom_conaffinity[g] == 0  # robot geoms never collide with each other
    floor = robot.floor_geom
    assert m.geom_friction[floor] == pytest.approx(P.FRICTION.value)


def test_touch_sites_are_the_soles_grown_by_the_margin(robot):
    """The touch sensor counts contacts inside its site: the sole's box plus the margin."""
    m = robot.model
    pad, pad_z = P.TOUCH_SITE_MARGIN.value
    for side in P.SIDES:
        sole, site = robot.sole_geom[side], m.site(f"{side}_sole_touch")
        assert site.bodyid[0] == m.geom_bodyid[sole]
        assert site.pos == pytest.approx(m.geom_pos[sole])
        assert site.size == pytest.approx(m.geom_size[sole] + np.array([pad, pad, pad_z]))


def test_helper_bodies_are_tiny_point_masses(robot):
    m = robot.model
    helpers = [b for b in range(m.nbody) if m.body(b).name.endswith("_helper")]
    assert len(helpers) == 4
    r = P.HELPER_GYRATION_RADIUS.value
    for b in helpers:
        assert m.body_mass[b] == pytest.approx(P.HELPER_MASS.value)
        assert m.body_inertia[b] == pytest.approx(np.full(3, P.HELPER_MASS.value * r**2))


def test_contact_time_constant_is_sqrt_penetration_over_gravity(robot):
    """eq. 2.3: K = M g / eps_ss makes the contact's time constant sqrt(eps_ss / g)."""
    sole = robot.sole_geom["left"]
    tau = np.sqrt(P.CONTACT_PENETRATION.value / P.GRAVITY.value)
    assert robot.model.geom_solref[sole] == pytest.approx((tau, 1.0))
    assert robot.model.geom_solref[robot.floor_geom] == pytest.approx((tau, 1.0))


def test_passive_ankles_have_spring_and_no_actuator(robot):
    m = robot.model
    for name in P.PASSIVE_JOINTS:
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
        assert not np.any(m.actuator_trnid[:, 0] == j)
        assert m.jnt_stiffness[j] == pytest.approx(P.ANKLE_SPRING.value)
        assert m.qpos_spring[m.jnt_qposadr[j]] == pytest.approx(P.ANKLE_SPRING_REST.value)
        assert m.dof_damping[m.jnt_dofadr[j]] == pytest.approx(P.ANKLE_X_DAMPING.value)
    assert m.nu == 2 * len(P.DRIVEN_JOINTS)  # pos + vel setpoint per driven joint


def test_spring_torque_is_thesis_spring(robot):
    """Deflect a passive ankle and read MuJoCo's spring torque: -K (q - q0)."""
    m = robot.model
    d = mujoco.MjData(m)
    q = np.zeros(14)
    q[12] = 0.1
    robot.set_qpos(d, q)
    mujoco.mj_forward(m, d)
    tau = robot.passive_torque(d)[0]
    assert tau == pytest.approx(-P.ANKLE_SPRING.value * (0.1 - P.ANKLE_SPRING_REST.value), rel=1e-9)


def test_endstops_on_limited_joints_only(robot):
    m = robot.model
    for name in P.JOINT_NAMES:
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
        rng = P.JOINT_RANGE.value[name]
        assert bool(m.jnt_limited[j]) == (rng is not None), name
        if rng is not None:
            assert m.jnt_range[j] == pytest.approx(rng)
            assert m.jnt_solref[j] == pytest.approx(P.ENDSTOP_SOLREF.value)
    for side in P.SIDES:  # get-up targets reach 360 deg
        assert not m.jnt_limited[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{side}_shoulder")]


def test_torque_limits_from_motor_and_gear(robot):
    m = robot.model
    for name, aid in zip(P.DRIVEN_JOINTS, robot.actuator_ids):
        limit = P.MOTOR_CONT_TORQUE.value[P.JOINT_MOTOR.value[name]] * P.GEAR_RATIO.value[name]
        assert m.actuator_forcerange[aid] == pytest.approx((-limit, limit))
        assert m.actuator_forcelimited[aid]
    limits = P.TORQUE_LIMIT.value
    weakest = min(limits, key=limits.get)
    assert weakest.endswith("shoulder")


def test_sensors_exist(robot):
    d = mujoco.MjData(robot.model)
    mujoco.mj_forward(robot.model, d)
    for name in SENSORS:
        assert robot.sensor(d, name).size in (1, 3, 4)
    with pytest.raises(KeyError, match="no sensor 'nope'"):
        robot.sensor(d, "nope")


def test_missing_model_file_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.xml"):
        load_model(tmp_path / "missing.xml")


def test_parameter_names_are_unique():
    with pytest.raises(ValueError, match="defined twice"):
        P._q("total_mass", 1.0, "kg", "test")


def test_com_velocity_is_the_derivative_of_the_com(robot):
    """com_vel (the subtreelinvel sensor) matches a finite difference of the COM."""
    m = robot.model
    d = mujoco.MjData(m)
    robot.place_on_floor(d, clearance=0.2)
    d.qvel[:3] = (0.3, -0.2, 0.1)
    d.qvel[robot.dof_adr] = np.linspace(-1, 1, 14)
    for _ in range(5):
        mujoco.mj_step(m, d)
    mujoco.mj_forward(m, d)
    c0, v = robot.com(d), robot.com_vel(d)
    h = 1e-6
    d2 = mujoco.MjData(m)
    d2.qpos[:], d2.qvel[:] = d.qpos, d.qvel
    mujoco.mj_integratePos(m, d2.qpos, d2.qvel, h)
    mujoco.mj_kinematics(m, d2)
    mujoco.mj_comPos(m, d2)
    np.testing.assert_allclose((robot.com(d2) - c0) / h, v, atol=1e-4)
    assert np.linalg.norm(v) > 0.1
