"""The envs under abuse: hard pushes, divergence, outside forces, energy, episode length, rendering.

Each test is the regression test of one finding of the fault-injection audit (issue 10).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import tulip_gym  # noqa: F401
from tulip_gym.control.ik import LegGeometry, LegAngles, clamp_to_workspace, leg_fk, leg_ik
from tulip_gym.control.walk import WalkController, WalkState
from tulip_gym.envs import ENV_IDS
from tulip_gym.robot import params as P

N_DRIVEN = len(P.DRIVEN_JOINTS)


def _zero(env: gym.Env) -> np.ndarray:
    return np.zeros(env.action_space.shape, dtype=np.float32)


# ---------------------------------------------------------------- 1. unreachable IK targets
def test_hard_push_does_not_raise_and_ends_as_a_fall() -> None:
    """The audit's case: 200 N pushes, seed 1, zero action raised in the IK at step 125."""
    env = gym.make("TulipWalk-v0", push_force=200.0)
    env.reset(seed=1)
    clamped = 0
    for k in range(400):
        _, reward, terminated, truncated, info = env.step(_zero(env))
        assert math.isfinite(reward)
        clamped += info["ik_clamped"]
        if terminated or truncated:
            break
    assert clamped > 0  # the case did reach the IK's limits
    assert terminated and info["fallen"]
    # a fall, judged from the state: the torso is tilted past the fall test or low
    base = env.unwrapped
    assert base.tilt() > P.FALL_TILT.value or base.robot.torso_height(base.data) < P.FALL_HEIGHT.value
    env.close()


@pytest.mark.parametrize("target", [(0.4, -0.05, 0.07), (0.0, 0.0, 0.3), (0.1, 0.2, 0.0),
                                    (0.6, 0.0, -0.3), (0.0, 0.0, -2.0), (-0.3, 0.3, 0.0)])
def test_clamped_target_is_solvable_and_fk_reaches_it(target) -> None:
    geom = LegGeometry()
    with pytest.raises(ValueError):
        leg_ik("left", target, geom=geom)  # the raw target is out of reach
    point, clamped = clamp_to_workspace(target, geom)
    assert clamped
    assert point[2] < 0 and np.linalg.norm(point) <= geom.reach
    angles = leg_ik("left", point, geom=geom)
    np.testing.assert_allclose(leg_fk("left", angles, geom), point, atol=1e-9)


def test_reachable_target_is_not_moved() -> None:
    geom = LegGeometry()
    target = leg_fk("right", LegAngles(0.1, 0.05, -0.3, 0.5, 0.0), geom)
    point, clamped = clamp_to_workspace(target, geom)
    assert not clamped and np.array_equal(point, target)


def test_clamp_mask_is_per_row() -> None:
    """A batch of targets: only the unreachable rows move (each as it would alone) and are
    flagged; the reachable ones come back bit for bit."""
    geom = LegGeometry()
    good = leg_fk("left", LegAngles(0.0, 0.1, -0.2, 0.6, 0.0), geom)
    targets = np.array([good, (0.4, -0.05, 0.07), good, (0.0, 0.0, -2.0)])
    points, clamped = clamp_to_workspace(targets, geom)
    assert clamped.tolist() == [False, True, False, True]
    np.testing.assert_array_equal(points[[0, 2]], targets[[0, 2]])
    for i in (1, 3):
        alone, _ = clamp_to_workspace(targets[i], geom)
        np.testing.assert_array_equal(points[i], alone)
    angles = leg_ik("left", points, geom=geom)  # every row solvable
    np.testing.assert_allclose(leg_fk("left", angles, geom), points, atol=1e-9)


# ---------------------------------------------------------------- 2. divergence
@pytest.mark.parametrize("how", ["qvel", "force"])
def test_divergence_terminates_with_a_named_flag(how: str) -> None:
    env = gym.make("TulipStand-v0")
    env.reset(seed=0)
    base = env.unwrapped
    for _ in range(10):
        env.step(_zero(env))
    t_before = base.data.time
    if how == "qvel":
        base.data.qvel[0] = 1e12  # beyond MuJoCo's bad-value threshold
    else:
        base.data.xfrc_applied[base.robot.torso_id, :3] = 1e30
    with pytest.warns(RuntimeWarning, match="diverged"):
        obs, reward, terminated, truncated, info = env.step(_zero(env))
    assert base.data.time < t_before  # MuJoCo did reset the state ...
    assert terminated and info["diverged"] and info["divergence"].startswith("mjWARN_BAD")
    assert reward == 0.0 and np.all(np.isfinite(obs))
    assert info["episode_metrics"]["diverged"] == 1.0
    assert info["episode_metrics"]["survived"] == 0.0  # ... which is not taken for a standing robot
    env.close()


def test_normal_steps_say_not_diverged() -> None:
    env = gym.make("TulipWalk-v0")
    env.reset(seed=0)
    _, _, _, _, info = env.step(_zero(env))
    assert info["diverged"] is False
    env.close()


# ---------------------------------------------------------------- 3. the user's own force
def test_pushes_leave_the_users_force_alone() -> None:
    env = gym.make("TulipStand-v0", push_force=20.0, push_interval=(0.3, 0.5), push_duration=0.1)
    env.reset(seed=3)
    base = env.unwrapped
    xfrc = base.data.xfrc_applied[base.robot.torso_id]
    user = np.array([0.7, -0.3, 1.1, 0.01, 0.02, -0.03])
    xfrc[:] = user
    seen_push, seen_plain = 0, 0
    for _ in range(150):
        t0 = base.time
        env.step(_zero(env))
        if t0 < base._push_until:  # a push acted in this step: ours is added to the user's
            seen_push += 1
            np.testing.assert_allclose(np.linalg.norm(xfrc[:3] - user[:3]), 20.0, rtol=1e-12)
            np.testing.assert_array_equal(xfrc[3:], user[3:])
        else:
            seen_plain += 1
            np.testing.assert_array_equal(xfrc, user)  # exactly the user's value
    assert base._pushes >= 3 and seen_push > 0 and seen_plain > 0
    env.close()


def test_a_users_force_moves_the_robot() -> None:
    """No pushes of the env's own: a force written from outside acts (it used to be erased)."""
    def drift(force: float) -> float:
        env = gym.make("TulipStand-v0")
        env.reset(seed=0)
        base = env.unwrapped
        x0 = base.robot.com(base.data)[0]
        base.data.xfrc_applied[base.robot.torso_id, 0] = force
        for _ in range(25):
            env.step(_zero(env))
        out = base.robot.com(base.data)[0] - x0
        env.close()
        return float(out)

    assert drift(15.0) > drift(0.0) + 0.005


# ---------------------------------------------------------------- 4. energy at the physics rate
def test_energy_is_the_physics_rate_integral() -> None:
    """Recompute the episode energy by stepping a copy of the data substep by substep, with the
    joint-space actuator force (qfrc_actuator) and the velocity at the start of each substep:
    a different route to sum |tau qd| dt than the env's actuator-space reading."""
    env = gym.make("TulipGetUp-v0")
    env.reset(seed=0)
    base = env.unwrapped
    m = base.model
    shadow = mujoco.MjData(m)
    dofs = base.robot.dof_adr[:N_DRIVEN]
    expected, sampled = 0.0, 0.0
    for _ in range(150):
        # the step writes setpoints, then runs frame_skip physics steps; mirror it on a copy
        action = _zero(env)
        e_before = base.episode_metrics()["energy"]
        state = mujoco.MjData(m)
        mujoco.mj_copyData(state, m, base.data)
        _, _, _, _, info = env.step(action)
        # replay the physics of that step on the copy, with the setpoints the env wrote
        mujoco.mj_copyData(shadow, m, state)
        shadow.ctrl[:] = base.data.ctrl
        work = 0.0
        for _ in range(base.frame_skip):
            qd = shadow.qvel[dofs].copy()
            mujoco.mj_step(m, shadow)
            work += float(np.abs(shadow.qfrc_actuator[dofs] * qd).sum()) * m.opt.timestep
        np.testing.assert_array_equal(shadow.qpos, base.data.qpos)  # the same physics
        assert info["energy"] - e_before == pytest.approx(work, rel=1e-9, abs=1e-12)
        expected += work
        tau = base.data.actuator_force[base.robot.actuator_ids]
        sampled += float(np.abs(tau * base.data.qvel[dofs]).sum()) * base.dt
    assert base.episode_metrics()["energy"] == pytest.approx(expected, rel=1e-9)
    # the old control-rate sample is a different (lower) number on the get-up
    assert abs(sampled - expected) > 0.02 * expected
    env.close()


# ---------------------------------------------------------------- 5. episode length
@pytest.mark.parametrize("control_dt", [0.01, 0.004])
def test_stand_episode_lasts_its_time_at_any_control_rate(control_dt: float) -> None:
    env = gym.make("TulipStand-v0", control_dt=control_dt)
    env.reset(seed=0)
    n = 0
    while True:
        _, _, terminated, truncated, info = env.step(_zero(env))
        n += 1
        if terminated or truncated:
            break
    assert truncated and not terminated
    assert n == round(P.STAND_EPISODE_TIME.value / control_dt)
    assert env.unwrapped.time == pytest.approx(P.STAND_EPISODE_TIME.value)
    assert info["episode_metrics"]["duration"] == pytest.approx(P.STAND_EPISODE_TIME.value)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("control_dt", [0.01, 0.004])
def test_step_limit_follows_episode_time_and_control_dt(env_id: str, control_dt: float) -> None:
    default = gym.make(env_id, control_dt=control_dt).unwrapped
    assert default.max_episode_steps == round(default.episode_time / control_dt)
    env = gym.make(env_id, control_dt=control_dt, episode_time=0.4)
    env.reset(seed=0)
    for k in range(1, 1000):
        _, _, terminated, truncated, info = env.step(_zero(env))
        if terminated or truncated:
            break
    assert truncated and k == round(0.4 / control_dt)
    assert "episode_metrics" in info
    env.close()


def test_episode_time_must_be_whole_control_steps() -> None:
    with pytest.raises(ValueError, match="episode_time"):
        gym.make("TulipStand-v0", episode_time=1.005)


def test_walk_controller_integrates_with_its_own_dt() -> None:
    """The ZMP integral: k_zmp * (ref - meas) * dt per call, with the controller's dt."""
    def integral_after_one_step(dt: float) -> float:
        c = WalkController(control_dt=dt)
        q = np.zeros((1, len(P.JOINT_NAMES)))
        q[0, :N_DRIVEN] = c.standing_pose()
        force = np.array([0.0, 0.0, -60.0])  # the leg pushes the foot down (zmp.py's signs)
        torque = np.array([0.0, 1.2, 0.0])  # a ZMP about 2 cm ahead of the ankle (eq. 8)
        state = WalkState(time=np.array([c.p.start_time + 0.1]), q=q, qd=np.zeros_like(q),
                          torso_quat=np.array([[1.0, 0, 0, 0]]), gyro=np.zeros((1, 3)), torso_vel=np.zeros((1, 3)),
                          ankle_force=np.array([[force, force]]), ankle_torque=np.array([[torque, torque]]),
                          foot_force=np.array([[60.0, 60.0]]))
        c(state)  # first call starts the step
        c(state)
        return float(c.zmp_int[0])

    a, b = integral_after_one_step(0.02), integral_after_one_step(0.005)
    assert a != 0.0
    assert b == pytest.approx(a / 4, rel=1e-12)


# ---------------------------------------------------------------- 11. rendering without a display
def test_human_render_without_display_is_a_python_error(monkeypatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    with pytest.raises(RuntimeError, match=r"rgb_array.*MUJOCO_GL=egl"):
        gym.make("TulipStand-v0", render_mode="human")


def test_offscreen_render_without_backend_gives_the_hint() -> None:
    """MUJOCO_GL unset and no display: GLFW cannot make a context (a subprocess, since MuJoCo
    picks its GL backend once per process)."""
    code = ("import gymnasium as gym, tulip_gym\n"
            "env = gym.make('TulipStand-v0', render_mode='rgb_array'); env.reset(seed=0)\n"
            "try:\n    env.render()\nexcept RuntimeError as e:\n    print('HINT', e)\n")
    envvars = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM",
                                                                "DISPLAY", "WAYLAND_DISPLAY")}
    out = subprocess.run([sys.executable, "-c", code], env=envvars, capture_output=True, text=True,
                         timeout=120)
    assert "HINT" in out.stdout and "MUJOCO_GL=egl" in out.stdout, out.stdout + out.stderr
