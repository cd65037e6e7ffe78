"""The MJCF's named keyframes are the envs' start states, and the model holds them.

Each keyframe is compared with what its env's ``reset`` (zero reset noise) puts into
``data.qpos``, and is then simulated with plain MuJoCo (``mj_step``, the model's own servo
gains, the keyframe's ``ctrl``) to check that a viewer resetting to it sees the robot stay put.
"""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from tulip_gym.robot import params as P
from tulip_gym.robot.mjcf import SCENE_XML

#: keyframe name -> the env whose reset it reproduces
KEYFRAME_ENVS: dict[str, str] = {"stand": "TulipStand-v0", "prone": "TulipGetUp-v0"}


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(SCENE_XML))


def _at_keyframe(model: mujoco.MjModel, name: str) -> mujoco.MjData:
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(name).id)
    mujoco.mj_forward(model, data)
    return data


def test_the_model_names_its_keyframes(model):
    assert sorted(model.key(k).name for k in range(model.nkey)) == sorted(KEYFRAME_ENVS)


@pytest.mark.parametrize("name, env_id", KEYFRAME_ENVS.items())
def test_keyframe_is_the_env_reset_without_noise(model, name, env_id):
    data = _at_keyframe(model, name)
    env = gym.make(env_id, reset_noise_scale=0.0)
    try:
        env.reset(seed=0)
        reset = env.unwrapped.data
        np.testing.assert_allclose(data.qpos, reset.qpos, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(data.qvel, 0.0)
        np.testing.assert_array_equal(reset.qvel, 0.0)
    finally:
        env.close()


@pytest.mark.parametrize("name", KEYFRAME_ENVS)
def test_keyframe_ctrl_holds_each_joint_at_its_angle(model, name):
    """Each PID actuator reads (position, velocity) setpoints: its joint's keyframe angle, 0."""
    key = model.key(name)
    for a in range(model.nactuator):
        assert model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
        joint_qpos = key.qpos[model.jnt_qposadr[model.actuator_trnid[a, 0]]]
        adr = model.actuator_ctrladr[a]
        assert model.actuator_ctrlnum[a] == 2
        assert key.ctrl[adr] == joint_qpos, model.actuator(a).name
        assert key.ctrl[adr + 1] == 0.0, model.actuator(a).name


def test_stand_is_upright_and_prone_lies_face_down(model):
    stand = _at_keyframe(model, "stand").body("torso").xmat.reshape(3, 3)
    prone = _at_keyframe(model, "prone").body("torso").xmat.reshape(3, 3)
    assert stand[2, 2] == pytest.approx(1.0)  # torso z axis up
    assert prone[2, 0] == pytest.approx(-1.0)  # torso front (+x) down
    assert prone[0, 2] == pytest.approx(1.0)  # head (+z) forward along world +x


@pytest.mark.parametrize("name", KEYFRAME_ENVS)
def test_robot_held_at_keyframe_stays_put_for_one_second(model, name):
    data = _at_keyframe(model, name)
    z0 = data.body("torso").xipos[2]
    ctrl = data.ctrl.copy()
    for _ in range(int(round(1.0 / model.opt.timestep))):
        mujoco.mj_step(model, data)
    np.testing.assert_array_equal(data.ctrl, ctrl)
    assert np.all(np.isfinite(data.qpos))
    assert abs(data.body("torso").xipos[2] - z0) < 0.01


def test_keyframe_joint_angles_are_the_tables_poses(model):
    """Independently of the generator: every joint of ``stand`` at ``stand_pose``, every driven
    joint of ``prone`` at ``getup_prone_pose`` (one angle per joint kind) with the passive
    ankles at 0, read by joint name."""
    data = mujoco.MjData(model)
    for name in ("stand", "prone"):
        mujoco.mj_resetDataKeyframe(model, data, model.key(name).id)
        for joint in P.JOINT_NAMES:
            angle = data.joint(joint).qpos[0]
            if name == "stand":
                expected = P.STAND_POSE.value[joint]
            elif joint in P.DRIVEN_JOINTS:
                expected = P.GETUP_PRONE_POSE.value[joint.split("_", 1)[1]]
            else:
                expected = 0.0
            assert angle == pytest.approx(expected, abs=1e-15), (name, joint)
