"""Leg kinematics: IK inverts FK, FK matches the MJCF, the Jacobian matches finite differences."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from tulip_gym.control.ik import LegAngles, LegGeometry, leg_fk, leg_ik, leg_jacobian
from tulip_gym.robot import params as P
from tulip_gym.robot.model import TulipModel, load_model

RNG = np.random.default_rng(0)


def _random_angles() -> LegAngles:
    return LegAngles(hip_z=RNG.uniform(-0.4, 0.4), hip_x=RNG.uniform(-0.3, 0.5),
                     hip_y=RNG.uniform(-1.0, 0.5), knee=RNG.uniform(0.05, 1.5),
                     ankle_y=RNG.uniform(-0.5, 0.5))


@pytest.mark.parametrize("side", P.SIDES)
def test_ik_inverts_fk(side: str) -> None:
    for _ in range(50):
        a = _random_angles()
        p = leg_fk(side, a)
        b = leg_ik(side, p, foot_pitch=a.hip_y + a.knee + a.ankle_y, hip_z=a.hip_z)
        np.testing.assert_allclose(leg_fk(side, b), p, atol=1e-10)
        np.testing.assert_allclose([b.hip_x, b.hip_y, b.knee, b.ankle_y],
                                   [a.hip_x, a.hip_y, a.knee, a.ankle_y], atol=1e-9)


@pytest.mark.parametrize("side", P.SIDES)
def test_fk_matches_mujoco(side: str) -> None:
    model = load_model()
    robot = TulipModel(model)
    data = mujoco.MjData(model)
    geom = LegGeometry()
    for _ in range(10):
        a = _random_angles()
        q = np.zeros(len(P.JOINT_NAMES))
        for k, v in a.as_dict(side).items():
            q[P.JOINT_NAMES.index(k)] = v
        robot.set_qpos(data, q)
        mujoco.mj_kinematics(model, data)
        torso_R = data.xmat[robot.torso_id].reshape(3, 3)
        ankle = torso_R.T @ (data.site_xpos[robot.ankle_site[side]] - data.xpos[robot.torso_id])
        np.testing.assert_allclose(leg_fk(side, a) + geom.hip(side), ankle, atol=1e-9)
        # the foot pitch in the leg plane is the sum of the three pitch angles
        foot_R = torso_R.T @ data.xmat[robot.foot_body[side]].reshape(3, 3)
        if abs(a.hip_x) < 1e-9 and abs(a.hip_z) < 1e-9:
            pitch = np.arctan2(foot_R[0, 2], foot_R[0, 0])
            assert pitch == pytest.approx(a.hip_y + a.knee + a.ankle_y, abs=1e-9)


@pytest.mark.parametrize("side", P.SIDES)
def test_jacobian_finite_difference(side: str) -> None:
    eps = 1e-6
    for _ in range(10):
        a = _random_angles()
        jac = leg_jacobian(side, a)
        names = ("hip_z", "hip_x", "hip_y", "knee")
        for col, name in enumerate(names):
            plus = LegAngles(**{**a.__dict__, name: getattr(a, name) + eps})
            minus = LegAngles(**{**a.__dict__, name: getattr(a, name) - eps})
            fd = (leg_fk(side, plus) - leg_fk(side, minus)) / (2 * eps)
            np.testing.assert_allclose(jac[:, col], fd, atol=1e-7)


def test_ik_reports_bad_targets() -> None:
    with pytest.raises(ValueError, match="out of reach"):
        leg_ik("left", np.array([0.0, 0.0, -0.5]))
    with pytest.raises(ValueError, match="below the hip"):
        leg_ik("left", np.array([0.0, 0.0, 0.1]))
    with pytest.raises(ValueError, match="side"):
        leg_ik("middle", np.array([0.0, 0.0, -0.4]))
    with pytest.raises(ValueError, match="finite"):
        leg_ik("left", np.array([np.nan, 0.0, -0.4]))


def test_ik_signs_follow_conventions() -> None:
    """Abducting puts the foot outwards on both sides with hip_x > 0; a forward foot needs
    hip_y < 0 (thigh lifted forward); a flexed knee is positive."""
    for side, s in (("left", 1.0), ("right", -1.0)):
        a = leg_ik(side, np.array([0.0, s * 0.05, -0.40]))
        assert a.hip_x > 0 and a.knee > 0
        b = leg_ik(side, np.array([0.1, 0.0, -0.40]))
        assert b.hip_y < 0
