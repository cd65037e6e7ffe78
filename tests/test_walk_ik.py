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


def test_batched_fk_and_ik_are_each_leg_alone() -> None:
    """A (B, 2) batch of legs with per-leg sides: FK and IK row by row as for one leg, bit
    for bit, and IK inverts FK."""
    n = 20
    angles = [_random_angles() for _ in range(2 * n)]
    sides = np.tile([1.0, -1.0], (n, 1))
    batch = LegAngles(*(np.reshape([getattr(a, k) for a in angles], (n, 2))
                        for k in ("hip_z", "hip_x", "hip_y", "knee", "ankle_y")))
    p = leg_fk(sides, batch)
    assert p.shape == (n, 2, 3)
    pitch = batch.hip_y + batch.knee + batch.ankle_y
    back = leg_ik(sides, p, foot_pitch=pitch, hip_z=batch.hip_z)
    for i in range(n):
        for k, side in enumerate(P.SIDES):
            a = angles[2 * i + k]
            np.testing.assert_array_equal(p[i, k], leg_fk(side, a))
            one = leg_ik(side, p[i, k], foot_pitch=pitch[i, k], hip_z=a.hip_z)
            for name in ("hip_x", "hip_y", "knee", "ankle_y"):
                assert getattr(back, name)[i, k] == getattr(one, name)
                assert getattr(back, name)[i, k] == pytest.approx(getattr(a, name), abs=1e-9)


def test_batched_ik_names_the_bad_rows() -> None:
    targets = np.array([[0.0, 0.05, -0.4], [0.0, 0.0, -0.5], [0.0, 0.0, -0.6]])
    with pytest.raises(ValueError, match=r"2 ankle target\(s\) is out of reach.*\[0.0, 0.0, -0.5\]"):
        leg_ik("left", targets)
    with pytest.raises(ValueError, match="side signs"):
        leg_ik(np.array([1.0, 0.5, 1.0]), targets)


def test_closed_form_fk_is_the_rotation_chain() -> None:
    """The closed form against the chain R_thigh = Rz(s psi) Rx(s r) Ry(theta_hip) of the
    module docstring, multiplied out here."""
    def rot(axis: int, a: float) -> np.ndarray:
        c, s = np.cos(a), np.sin(a)
        i, j = [(1, 2), (2, 0), (0, 1)][axis]
        m = np.eye(3)
        m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
        return m

    geom = LegGeometry()
    for side, s in (("left", 1.0), ("right", -1.0)):
        for _ in range(10):
            a = _random_angles()
            thigh = rot(2, s * a.hip_z) @ rot(0, s * a.hip_x) @ rot(1, a.hip_y)
            chain = thigh @ [0, 0, -geom.upper] + thigh @ rot(1, a.knee) @ [0, 0, -geom.lower]
            np.testing.assert_allclose(leg_fk(side, a, geom), chain, atol=1e-15)
