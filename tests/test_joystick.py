"""TulipWalk-v1 (tulip_gym/envs/joystick.py): the command schedule, the joystick reward terms
against MuJoCo state, the vector env against the single envs."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from test_vector_equivalence import assert_same, assert_step_same, make_pair

import tulip_gym  # noqa: F401
from tulip_gym.envs.joystick import MAX_SEGMENTS, JoystickConfig, TulipJoystickEnv

ZERO = np.zeros(12, dtype=np.float32)


def test_schedule_is_drawn_per_episode_and_followed() -> None:
    """Segment starts every 4-8 s from 0, commands inside their ranges, the same for the
    same seed and not for another; the controller's command switches at the segment's start."""
    env = TulipJoystickEnv(episode_time=12.0, resample_interval=(1.0, 2.0))
    env.reset(seed=5)
    t, cmd = env.task.schedule_t[0].copy(), env.task.schedule_cmd[0].copy()
    finite = t[np.isfinite(t)]
    assert finite[0] == 0.0 and np.all(np.diff(finite) >= 1.0 - 1e-12) and np.all(np.diff(finite) <= 2.0 + 1e-12)
    assert finite[-1] < 12.0 and len(finite) >= 6
    lo, hi = np.array([(0.0, -0.1, -0.5)]), np.array([(0.694, 0.1, 0.5)])
    assert np.all((cmd[: len(finite)] >= lo) & (cmd[: len(finite)] <= hi))
    env.reset(seed=5)
    np.testing.assert_array_equal(env.task.schedule_t[0], t)
    env.reset(seed=6)
    assert not np.array_equal(env.task.schedule_cmd[0], cmd)
    env.reset(seed=5)
    seen = []
    for _ in range(int(4.0 / env.dt)):
        _, _, _, _, info = env.step(ZERO)
        seen.append((env.time, info["command"].copy()))
    second = finite[1]
    before = [c for tt, c in seen if tt < second - 0.03]
    after = [c for tt, c in seen if tt > second + 0.03]
    np.testing.assert_array_equal(before[-1], cmd[0])
    np.testing.assert_array_equal(after[0], cmd[1])


def test_zero_and_fixed_commands() -> None:
    env = TulipJoystickEnv(zero_command_prob=1.0, resample_interval=(2.0, 3.0))
    env.reset(seed=0)
    later = env.task.schedule_cmd[0, 1:][np.isfinite(env.task.schedule_t[0, 1:])]
    assert len(later) >= 5 and np.all(later == 0.0)
    fixed = TulipJoystickEnv(command=(0.3, 0.05, -0.2))
    fixed.reset(seed=0)
    assert np.isinf(fixed.task.schedule_t[0, 1:]).all()
    np.testing.assert_array_equal(fixed.command, [0.3, 0.05, -0.2])


def test_entry_zero_prob_zeroes_single_entries() -> None:
    """``entry_zero_prob`` sets each later segment's entry to 0 with its own probability: at
    (1, 0, 1) every later command is a pure lateral one (vx = yaw rate = 0, vy drawn in its
    range); at 0.5 on vy about half the later lateral entries are 0 and the others keep their
    draws; at (0, 0, 0) the schedule is the default's, draw for draw."""
    lateral = TulipJoystickEnv(entry_zero_prob=(1.0, 0.0, 1.0), zero_command_prob=0.0, resample_interval=(2.0, 3.0))
    lateral.reset(seed=0)
    later = lateral.task.schedule_cmd[0, 1:][np.isfinite(lateral.task.schedule_t[0, 1:])]
    assert len(later) >= 5
    assert np.all(later[:, [0, 2]] == 0.0)
    assert np.all(np.abs(later[:, 1]) <= 0.1) and np.all(later[:, 1] != 0.0)
    default, off = TulipJoystickEnv(), TulipJoystickEnv(entry_zero_prob=(0.0, 0.0, 0.0))
    half = TulipJoystickEnv(entry_zero_prob=(0.0, 0.5, 0.0), zero_command_prob=0.0, resample_interval=(2.0, 3.0))
    zeros = drawn = 0
    for seed in range(6):
        default.reset(seed=seed)
        off.reset(seed=seed)
        np.testing.assert_array_equal(default.task.schedule_cmd, off.task.schedule_cmd)
        np.testing.assert_array_equal(default.task.schedule_t, off.task.schedule_t)
        half.reset(seed=seed)
        vy = half.task.schedule_cmd[0, 1:, 1][np.isfinite(half.task.schedule_t[0, 1:])]
        zeros, drawn = zeros + int((vy == 0.0).sum()), drawn + len(vy)
    assert drawn >= 30 and 0.25 < zeros / drawn < 0.75
    with pytest.raises(ValueError, match="entry_zero_prob"):
        JoystickConfig(entry_zero_prob=(0.5, 1.5, 0.0))
    with pytest.raises(ValueError, match="entry_zero_prob"):
        JoystickConfig(entry_zero_prob=(0.5,))


def _assert_tracking(env: TulipJoystickEnv, info: dict, v: np.ndarray, cmd: tuple[float, float]) -> None:
    """The step's tracking_lin_vel is the kernel of world velocity ``v`` (xy) in the torso's
    heading frame (its yaw from MuJoCo's body rotation) less ``cmd`` (vx, vy)."""
    c = env.config
    R = env.data.xmat[env.robot.torso_id].reshape(3, 3)
    yaw = np.arctan2(R[1, 0], R[0, 0])
    vh = np.array([np.cos(yaw) * v[0] + np.sin(yaw) * v[1], -np.sin(yaw) * v[0] + np.cos(yaw) * v[1]])
    expect = np.exp(-np.sum((vh - np.asarray(cmd)) ** 2) / c.sigma_velocity ** 2)
    assert info["reward_tracking_lin_vel"] == pytest.approx(c.reward_scales["tracking_lin_vel"] * expect,
                                                            rel=1e-6, abs=1e-9)
    expect_y = np.exp(-(vh[1] - cmd[1]) ** 2 / c.sigma_velocity ** 2)
    assert info["reward_tracking_lat_vel"] == pytest.approx(c.reward_scales["tracking_lat_vel"] * expect_y,
                                                            rel=1e-6, abs=1e-9)


def test_reward_terms_against_mujoco_state() -> None:
    """The tracking kernels computed here from MuJoCo's own COM velocity and the torso's
    angular velocity; every cost <= 0; shaping terms in [0, 1]."""
    env = TulipJoystickEnv(command=(0.3, 0.0, 0.2))
    env.reset(seed=1)
    c = env.config
    m, d = env.model, env.data
    for k in range(120):
        _, _, _, _, info = env.step(ZERO)
        vel = np.zeros(6)
        mujoco.mj_subtreeVel(m, d)
        _assert_tracking(env, info, d.subtree_linvel[env.robot.torso_id][:2], (0.3, 0.0))
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, env.robot.torso_id, vel, 0)
        expect_w = np.exp(-(vel[2] - 0.2) ** 2 / c.sigma_yaw_rate ** 2)
        assert info["reward_tracking_ang_vel"] == pytest.approx(c.reward_scales["tracking_ang_vel"] * expect_w,
                                                                rel=1e-4, abs=1e-6)
        for name in ("orientation", "action_rate", "power", "foot_slip"):
            assert info[f"reward_{name}"] <= 0.0
        assert 0.0 <= info["reward_zmp"] <= c.reward_scales["zmp"]
    assert env.task.segment[0] == 0


def test_lateral_tracking_term_pays_where_the_product_kernel_does_not() -> None:
    """``w_tracking_lat_vel``: the lateral kernel alone, from MuJoCo's COM velocity; standing
    still at a (0.4, 0.1) command the product kernel pays almost nothing (0.4 m/s short) and the
    lateral one is its factor exp(-0.1^2 / sigma^2) (0.37 at sigma 0.1), not the product's 0.37 x 1e-7;
    the default scale is 0 (the shipped task's reward unchanged)."""
    assert JoystickConfig().reward_scales["tracking_lat_vel"] == 0.0
    env = TulipJoystickEnv(command=(0.4, 0.1, 0.0), w_tracking_lat_vel=2.0)
    env.reset(seed=1)
    m, d = env.model, env.data
    for _ in range(40):
        _, _, _, _, info = env.step(ZERO)
        mujoco.mj_subtreeVel(m, d)
        _assert_tracking(env, info, d.subtree_linvel[env.robot.torso_id][:2], (0.4, 0.1))
    still = TulipJoystickEnv(command=(0.4, 0.1, 0.0), w_tracking_lat_vel=1.0)
    still.reset(seed=1)
    _, _, _, _, info = still.step(ZERO)
    assert info["reward_tracking_lin_vel"] < 1e-5
    assert info["reward_tracking_lat_vel"] == pytest.approx(np.exp(-1.0), abs=0.05)


def test_heading_and_straight_path_terms_against_mujoco_state() -> None:
    """At a fixed command the heading term is the kernel of the torso's yaw (from MuJoCo's
    body rotation) less the start yaw plus yaw_rate * t, and the cross-track offset is the
    COM's displacement (MuJoCo's subtree COM) across the start heading less vy * t."""
    c = JoystickConfig()
    for cmd in ((0.3, 0.05, 0.0), (0.2, 0.0, 0.3)):
        env = TulipJoystickEnv(command=cmd, randomization=None, sensor_noise=None)
        env.reset(seed=2)
        d = env.data
        R = d.xmat[env.robot.torso_id].reshape(3, 3)
        yaw0 = np.arctan2(R[1, 0], R[0, 0])
        p0 = d.subtree_com[0, :2].copy()
        normal = np.array([-np.sin(yaw0), np.cos(yaw0)])
        for k in range(150):
            _, _, term, _, info = env.step(ZERO)
            assert not term
            R = d.xmat[env.robot.torso_id].reshape(3, 3)
            err = np.angle(np.exp(1j * (np.arctan2(R[1, 0], R[0, 0]) - yaw0 - cmd[2] * env.time)))
            assert info["reward_heading"] == pytest.approx(
                c.reward_scales["heading"] * np.exp(-err ** 2 / c.sigma_heading ** 2), rel=1e-6, abs=1e-9)
            if cmd[2] == 0.0:
                offset = (d.subtree_com[0, :2] - p0) @ normal - cmd[1] * env.time
                assert env.task.cross_track[0] == pytest.approx(offset, abs=0.005)
                assert info["reward_straight"] == pytest.approx(
                    c.reward_scales["straight"] * np.exp(-env.task.cross_track[0] ** 2 / c.sigma_cross_track ** 2))
        assert 0.0 < info["reward_straight"] <= c.reward_scales["straight"]


def test_vector_env_equals_single_envs_with_resampling() -> None:
    """Env i of the vector env equals the single env seeded s + i bit for bit, with the
    schedule resampled several times per episode, resets and random residuals."""
    kw = dict(episode_time=3.0, resample_interval=(0.5, 1.0), push_force=20.0, push_interval=(0.5, 1.0))
    n = 3
    vec, ref = make_pair(n, env_id="TulipWalk-v1", **kw)
    assert_same(vec.reset(seed=11), ref.reset(seed=11), "reset")
    rng = np.random.default_rng(0)
    segments = set()
    for k in range(200):
        a = rng.uniform(-0.3, 0.3, (n, 12)).astype(np.float32)
        r1, r2 = vec.step(a), ref.step(a)
        assert_step_same(r1, r2, k)
        segments.update(vec.unwrapped.task.segment.tolist())
    assert max(segments) >= 2  # the schedule moved on
    vec.close(), ref.close()


def test_bad_settings() -> None:
    with pytest.raises(ValueError, match="resample_interval"):
        JoystickConfig(resample_interval=(3.0, 1.0))
    with pytest.raises(ValueError, match=f"more than {MAX_SEGMENTS}"):
        JoystickConfig(resample_interval=(0.1, 0.2))
    with pytest.raises(ValueError, match="zero_command_prob"):
        JoystickConfig(zero_command_prob=1.5)
    with pytest.raises(ValueError, match="sigma_velocity"):
        gym.make("TulipWalk-v1", sigma_velocity=0.0)
    with pytest.raises(ValueError, match="vx must be in"):
        gym.make("TulipWalk-v1", command=((0.0, 2.0), 0.0, 0.0))


def test_observation_holds_only_sensed_quantities() -> None:
    """v1 observes no torso height and no torso linear velocity (v0 does); its vector is the
    layout's parts in order (the gyro is the IMU's, read here from the sensor directly)."""
    v1, v0 = TulipJoystickEnv(), gym.make("TulipWalk-v0").unwrapped
    names1 = [n for n, _ in v1.observation_layout]
    names0 = [n for n, _ in v0.observation_layout]
    assert {"torso_height", "torso_linvel"} <= set(names0)
    assert not {"torso_height", "torso_linvel"} & set(names1)
    assert set(names0) - set(names1) == {"torso_height", "torso_linvel"}
    obs, _ = v1.reset(seed=0)
    for _ in range(20):
        obs, *_ = v1.step(ZERO)
    cut = np.cumsum([0] + [n for _, n in v1.observation_layout])
    part = {name: obs[cut[i]:cut[i + 1]] for i, (name, _) in enumerate(v1.observation_layout)}
    np.testing.assert_array_equal(part["torso_gyro"], v1.robot.sensor(v1.data, "torso_gyro"))
    np.testing.assert_array_equal(part["joint_pos"], v1.robot.qpos(v1.data))
    assert obs.shape == v1.observation_space.shape


# ---------------------------------------------------------------------- command_offset
OFFSET = (0.1, 0.05, 0.1)


def _com_speed(env: TulipJoystickEnv, seconds: float, action: np.ndarray) -> float:
    """Mean forward speed [m/s] of MuJoCo's subtree COM over ``seconds`` under ``action``."""
    x0 = env.data.subtree_com[0, 0]
    steps = int(round(seconds / env.dt))
    for _ in range(steps):
        _, _, term, _, _ = env.step(action)
        assert not term
    return float((env.data.subtree_com[0, 0] - x0) / (steps * env.dt))


def test_command_offset_entries_move_the_controllers_command() -> None:
    """Three named entries follow the joints; zero entries walk exactly as the env without
    them; +1 on command_vx gives the controller the command plus the offset (the task's
    command, the rewards' reference, unchanged) and the robot walks faster (MuJoCo's COM)."""
    env = TulipJoystickEnv(command=(0.2, 0.0, 0.0), command_offset=OFFSET, randomization=None, sensor_noise=None)
    plain = TulipJoystickEnv(command=(0.2, 0.0, 0.0), randomization=None, sensor_noise=None)
    assert env.action_names[12:] == ["command_vx", "command_vy", "command_yaw_rate"]
    assert env.action_space.shape == (15,) and plain.action_space.shape == (12,)
    env.reset(seed=3), plain.reset(seed=3)
    rng = np.random.default_rng(1)
    for _ in range(60):
        a = rng.uniform(-0.2, 0.2, 12).astype(np.float32)
        _, r1, _, _, i1 = env.step(np.concatenate([a, np.zeros(3, np.float32)]))
        _, r2, _, _, i2 = plain.step(a)
        assert r1 == r2
        np.testing.assert_array_equal(env.data.qpos, plain.data.qpos)
    np.testing.assert_array_equal(i1["controller_command"], [0.2, 0.0, 0.0])

    speeds = {}
    for push in (0.0, 1.0):
        env.reset(seed=4)
        a = np.zeros(15, np.float32)
        a[12] = push
        _com_speed(env, 2.0, a)  # start-up
        speeds[push] = _com_speed(env, 4.0, a)
        _, _, _, _, info = env.step(a)
        np.testing.assert_allclose(info["controller_command"], [0.2 + OFFSET[0] * push, 0.0, 0.0])
        np.testing.assert_array_equal(info["command"], [0.2, 0.0, 0.0])
    assert speeds[1.0] > speeds[0.0] + 0.03, speeds


def test_command_offset_is_limited_to_the_controllers_range_and_validated() -> None:
    """At the top of the controller's vx range the sum is held at its end (reported in info);
    bad offsets and from-scratch mode are refused by name."""
    env = TulipJoystickEnv(command=(0.75, 0.0, 0.0), command_offset=OFFSET, randomization=None, sensor_noise=None)
    env.reset(seed=0)
    a = np.zeros(15, np.float32)
    a[12] = 1.0
    _, _, _, _, info = env.step(a)
    assert info["controller_command"][0] == pytest.approx(0.8)  # COMMAND_RANGE's vx end
    for bad in ((0.1, 0.05), (0.1, -0.05, 0.1), (0.1, float("nan"), 0.1), "abc"):
        with pytest.raises(ValueError, match="command_offset"):
            JoystickConfig(command_offset=bad)
    with pytest.raises(ValueError, match="command_offset .* needs residual=True"):
        TulipJoystickEnv(command_offset=OFFSET, residual=False)


def test_a_zero_command_offset_switches_that_entry_off() -> None:
    """A zero scale keeps the entry in the action (a trained policy's interface) but the
    controller's command ignores it: an inference-time ablation of one entry, the others act."""
    env = TulipJoystickEnv(command=(0.2, 0.0, 0.0), command_offset=(0.0, 0.05, 0.1), randomization=None,
                           sensor_noise=None)
    env.reset(seed=0)
    a = np.zeros(15, np.float32)
    a[12:] = (1.0, 1.0, -1.0)
    _, _, _, _, info = env.step(a)
    np.testing.assert_allclose(info["controller_command"], [0.2, 0.05, -0.1])


def test_vector_env_equals_single_envs_with_command_offsets() -> None:
    """The command entries act per env: the vector env equals the single envs bit for bit."""
    n = 3
    vec, ref = make_pair(n, env_id="TulipWalk-v1", episode_time=2.0, command_offset=OFFSET, w_footstep=1.0)
    assert_same(vec.reset(seed=5), ref.reset(seed=5), "reset")
    rng = np.random.default_rng(2)
    for k in range(150):
        a = rng.uniform(-1.0, 1.0, (n, 15)).astype(np.float32)
        a[:, :12] *= 0.2
        assert_step_same(vec.step(a), ref.step(a), k)
    vec.close(), ref.close()


# ---------------------------------------------------------------------- footstep
def test_footstep_term_against_mujoco_state() -> None:
    """At each stance switch the term is the kernel of the distance between the new stance
    ankle (MuJoCo's site, relative to the torso body's origin, in the torso's heading frame
    from its body rotation) and the plan the controller gave the step before; one event per
    step the controller counts; 0 between them."""
    c = JoystickConfig()
    env = TulipJoystickEnv(command=(0.3, 0.0, 0.2), randomization=None, sensor_noise=None, w_footstep=2.0)
    env.reset(seed=6)
    d, r = env.data, env.robot

    def state() -> tuple[np.ndarray, float, np.ndarray, dict[str, np.ndarray]]:
        """The plan now, and the torso's yaw, origin and the ankles from MuJoCo's bodies and sites."""
        R = d.xmat[r.torso_id].reshape(3, 3)
        return (env.task.out.footstep[0].copy(), float(np.arctan2(R[1, 0], R[0, 0])), d.xpos[r.torso_id, :2].copy(),
                {s: d.site_xpos[r.ankle_site[s], :2].copy() for s in ("left", "right")})

    plan, prev_yaw, prev_torso, prev_ankle = state()
    events = 0
    for _ in range(300):
        stance_before = int(env.task.out.stance[0])
        _, _, term, _, info = env.step(ZERO)
        assert not term
        stance = int(info["stance"])
        if stance != stance_before and stance_before != 0 and stance != 0:
            events += 1
            # the state the controller switched on: the one before this step's physics, i.e.
            # the step before's end; recompute it from the recorded MuJoCo quantities
            side = "left" if stance == 1 else "right"
            rel = prev_ankle[side] - prev_torso
            ch, sh = np.cos(prev_yaw), np.sin(prev_yaw)
            e = np.array([ch * rel[0] + sh * rel[1], -sh * rel[0] + ch * rel[1]]) - plan
            assert info["footstep"] and info["footstep_error"] == pytest.approx(np.hypot(*e), abs=1e-9)
            assert info["reward_footstep"] == pytest.approx(2.0 * np.exp(-(e @ e) / c.sigma_footstep ** 2), rel=1e-9)
        else:
            assert not info["footstep"] and info["footstep_error"] == 0.0 and info["reward_footstep"] == 0.0
        plan, prev_yaw, prev_torso, prev_ankle = state()
    assert events == int(env.controller.steps[0]) and events >= 15


# ---------------------------------------------------------------------- observe_heading
def _heading_part(env: TulipJoystickEnv, obs: np.ndarray) -> float:
    names = [n for n, _ in env.observation_layout]
    assert names[-1] == "heading_error"
    return float(obs[-1])


def test_heading_error_observation_against_mujoco_state() -> None:
    """With ``observe_heading`` the observation ends in wrap(start yaw + yaw_rate * t - yaw)
    (the yaw from MuJoCo's torso rotation); without it the layout is v1's, one entry shorter;
    the shared entries are equal."""
    for cmd in ((0.3, 0.0, 0.0), (0.1, 0.0, 0.4)):
        env = TulipJoystickEnv(command=cmd, randomization=None, sensor_noise=None, observe_heading=True)
        plain = TulipJoystickEnv(command=cmd, randomization=None, sensor_noise=None)
        assert env.observation_space.shape[0] == plain.observation_space.shape[0] + 1
        assert "heading_error" not in [n for n, _ in plain.observation_layout]
        obs, _ = env.reset(seed=4)
        obs_p, _ = plain.reset(seed=4)
        d = env.data
        R = d.xmat[env.robot.torso_id].reshape(3, 3)
        yaw0 = np.arctan2(R[1, 0], R[0, 0])
        assert _heading_part(env, obs) == pytest.approx(0.0, abs=1e-12)
        seen = []
        for _ in range(150):
            obs, _, term, _, _ = env.step(ZERO)
            obs_p, *_ = plain.step(ZERO)
            assert not term
            R = d.xmat[env.robot.torso_id].reshape(3, 3)
            want = np.angle(np.exp(1j * (yaw0 + cmd[2] * env.time - np.arctan2(R[1, 0], R[0, 0]))))
            assert _heading_part(env, obs) == pytest.approx(want, abs=1e-9)
            np.testing.assert_array_equal(obs[:-1], obs_p)
            seen.append(want)
        assert np.ptp(seen) > 1e-3  # the heading moved: the check above compared real values


def test_heading_noise_is_on_the_heading_entry_only() -> None:
    """``sensor_noise.heading`` adds zero-mean noise of that deviation to ``heading_error``
    alone (the other noise fields 0: every other entry exact); the simulation is unchanged."""
    kw = dict(command=(0.2, 0.0, 0.0), randomization=None, observe_heading=True)
    exact = TulipJoystickEnv(sensor_noise=None, **kw)
    noisy = TulipJoystickEnv(sensor_noise=dict(heading=0.02), **kw)
    exact.reset(seed=6), noisy.reset(seed=6)
    diff = []
    for _ in range(300):
        o1, *_ = exact.step(ZERO)
        o2, *_ = noisy.step(ZERO)
        np.testing.assert_array_equal(o1[:-1], o2[:-1])
        diff.append(o2[-1] - o1[-1])
    diff = np.array(diff)
    assert abs(diff.mean()) < 4 * 0.02 / np.sqrt(len(diff))
    assert diff.std() == pytest.approx(0.02, rel=0.15)
    np.testing.assert_array_equal(exact.data.qpos, noisy.data.qpos)


def test_vector_env_equals_single_envs_with_the_heading_observation() -> None:
    """The heading entry (and its noise) per env: the vector env equals the single envs bit
    for bit across resampled commands."""
    n = 3
    vec, ref = make_pair(n, env_id="TulipWalk-v1", episode_time=2.0, resample_interval=(0.5, 1.0),
                         observe_heading=True, sensor_noise=dict(heading=0.01, gyro=0.05))
    assert_same(vec.reset(seed=8), ref.reset(seed=8), "reset")
    rng = np.random.default_rng(3)
    for k in range(120):
        a = rng.uniform(-0.2, 0.2, (n, 12)).astype(np.float32)
        assert_step_same(vec.step(a), ref.step(a), k)
    vec.close(), ref.close()


# ---------------------------------------------------------------------- velocity_window
def test_windowed_tracking_velocity_against_mujoco_positions() -> None:
    """With ``velocity_window`` the tracking kernel judges the COM's displacement (MuJoCo's
    subtree COM, recorded here at every step from the reset) over the last window (over the
    steps since the reset before it fills) divided by its time, in the torso's heading frame
    now; it differs from the instantaneous kernel (the sway) and equals it with a zero window."""
    window = 0.3
    n = int(round(window / 0.02))
    env = TulipJoystickEnv(command=(0.3, 0.0, 0.2), randomization=None, sensor_noise=None, velocity_window=window)
    plain = TulipJoystickEnv(command=(0.3, 0.0, 0.2), randomization=None, sensor_noise=None)
    env.reset(seed=3), plain.reset(seed=3)
    d = env.data
    path = [d.subtree_com[0, :2].copy()]
    differ = 0
    for k in range(150):
        _, _, term, _, info = env.step(ZERO)
        _, _, _, _, info_p = plain.step(ZERO)
        assert not term
        path.append(d.subtree_com[0, :2].copy())
        back = min(k + 1, n)
        _assert_tracking(env, info, (path[-1] - path[-1 - back]) / (back * env.dt), (0.3, 0.0))
        differ += abs(info["reward_tracking_lin_vel"] - info_p["reward_tracking_lin_vel"]) > 1e-3
        # the simulation is the same: the window changes the reward only
        np.testing.assert_array_equal(d.qpos, plain.data.qpos)
    assert differ > 100


def test_velocity_window_resets_with_the_episode_and_is_validated() -> None:
    """A reset starts the window anew (the first step's velocity from the new start, not the
    last episode's positions); bad windows are refused."""
    env = TulipJoystickEnv(command=(0.3, 0.0, 0.0), randomization=None, sensor_noise=None, velocity_window=0.6)
    env.reset(seed=1)
    for _ in range(60):
        env.step(ZERO)
    env.reset(seed=1)
    _, _, _, _, again = env.step(ZERO)
    fresh = TulipJoystickEnv(command=(0.3, 0.0, 0.0), randomization=None, sensor_noise=None, velocity_window=0.6)
    fresh.reset(seed=1)
    _, _, _, _, first = fresh.step(ZERO)
    assert again["reward_tracking_lin_vel"] == first["reward_tracking_lin_vel"]
    with pytest.raises(ValueError, match="velocity_window"):
        TulipJoystickEnv(velocity_window=-0.1)
    with pytest.raises(ValueError, match="whole multiple"):
        TulipJoystickEnv(velocity_window=0.03)


def test_vector_env_equals_single_envs_with_a_velocity_window() -> None:
    """The window (and the path hold) per env across resets: the vector env equals the
    single envs bit for bit."""
    n = 3
    vec, ref = make_pair(n, env_id="TulipWalk-v1", episode_time=1.0, resample_interval=(0.3, 0.6),
                         velocity_window=0.4, observe_heading=True, path_gain=0.5)
    assert_same(vec.reset(seed=9), ref.reset(seed=9), "reset")
    rng = np.random.default_rng(4)
    for k in range(130):  # past the 50-step episodes: autoresets inside
        a = rng.uniform(-0.2, 0.2, (n, 12)).astype(np.float32)
        assert_step_same(vec.step(a), ref.step(a), k)
    vec.close(), ref.close()


# ---------------------------------------------------------------------------- path hold
def test_path_hold_hands_the_controller_the_lateral_command_less_the_offset_across_the_path() -> None:
    """With ``path_gain`` k the controller's lateral command is the task's less k times the
    COM's offset across the commanded path after the step before (the task's ``cross_track``),
    limited to the controller's range; the forward and yaw entries are the task's."""
    from tulip_gym.control.walk import COMMAND_RANGE

    k = 0.8
    env = TulipJoystickEnv(command=(0.25, 0.05, 0.0), path_gain=k)
    env.reset(seed=3)
    offset = float(env.task.cross_track[0])
    assert offset == 0.0
    moved = 0.0
    for _ in range(150):
        _, _, term, _, info = env.step(ZERO)
        assert not term
        np.testing.assert_allclose(info["controller_command"], [0.25, np.clip(0.05 - k * offset, *COMMAND_RANGE[1]), 0.0],
                                   atol=1e-12)
        offset = float(env.task.cross_track[0])
        moved = max(moved, abs(offset))
    assert moved > 0.005  # the correction did something


def test_path_hold_walks_a_drifting_policy_back_onto_its_path() -> None:
    """The shipped TulipWalk-v1 policy drifts sideways at a 0.3 m/s command without the path
    hold (its residual; session 11's network 0.33-0.48 m per 10 m on validation seeds); with
    the hold at the gain it ships with (policy.json's ``path_gain``, 3 /s; trained at 1 /s) its
    COM, from MuJoCo's subtree COM over 2-12 s, moves less than a third as far across its start
    heading for the same forward walk."""
    from tulip_gym.rl.evaluation import load_controller

    c = load_controller("policy", "policies/TulipWalk-v1")
    drift = {}
    gain = c.env_kwargs["path_gain"]
    assert gain > 0
    for k in (0.0, gain):
        env = gym.make("TulipWalk-v1", **{**c.env_kwargs, "randomization": None, "sensor_noise": None,
                                          "action_latency": (0.0, 0.0), "push_force": 0.0, "command": (0.3, 0.0, 0.0),
                                          "path_gain": k}).unwrapped
        obs, _ = env.reset(seed=2000)
        torso = env.data.xmat[env.robot.torso_id].reshape(3, 3)
        psi0 = np.arctan2(torso[1, 0], torso[0, 0])
        ahead, across = np.array([np.cos(psi0), np.sin(psi0)]), np.array([-np.sin(psi0), np.cos(psi0)])
        for i in range(600):
            obs, _, term, _, _ = env.step(c.policy(obs[None])[0])
            assert not term
            if i == 99:
                start = env.data.subtree_com[0, :2].copy()
        d = env.data.subtree_com[0, :2] - start
        drift[k] = (abs(d @ across), d @ ahead)
    assert drift[0.0][1] > 1.5 and drift[gain][1] > 1.5  # both walked on
    assert drift[gain][0] < drift[0.0][0] / 3, drift


def test_path_gain_is_validated() -> None:
    with pytest.raises(ValueError, match="path_gain must be >= 0"):
        JoystickConfig(path_gain=-1.0)
    with pytest.raises(ValueError, match="path_hold_dropout must be a probability"):
        JoystickConfig(path_gain=1.0, path_hold_dropout=1.5)
    with pytest.raises(ValueError, match="path_gain is 0"):
        JoystickConfig(path_hold_dropout=0.5)


def test_path_hold_dropout_runs_whole_episodes_without_the_hold() -> None:
    """``path_hold_dropout=p``: an episode runs without the hold with probability p, drawn at
    its reset and held for the episode: with p = 1 the controller gets the task's lateral
    command while the COM is off its path; with p = 0.5 over 64 envs about half the episodes
    hold, each episode's gain is 0 or ``path_gain`` at every step, and a reset draws anew."""
    k = 2.0
    env = TulipJoystickEnv(command=(0.25, 0.05, 0.0), path_gain=k, path_hold_dropout=1.0)
    env.reset(seed=3)
    moved = 0.0
    for _ in range(150):
        _, _, term, _, info = env.step(ZERO)
        assert not term
        assert info["path_gain"] == 0.0
        np.testing.assert_allclose(info["controller_command"], [0.25, 0.05, 0.0], atol=1e-12)
        moved = max(moved, abs(float(env.task.cross_track[0])))
    assert moved > 0.005  # off the path, and no correction
    vec = gym.make_vec("TulipWalk-v1", num_envs=64, vectorization_mode="vector_entry_point", path_gain=k,
                       path_hold_dropout=0.5, episode_time=0.2)
    vec.reset(seed=0)
    gains = []
    for _ in range(20):  # two episodes of 10 steps (all envs end and reset at step 10: its info is theirs)
        _, _, _, trunc, info = vec.step(np.zeros(vec.action_space.shape))
        gains.append(info["final_info"]["path_gain"] if trunc.all() else info["path_gain"])
    vec.close()
    g = np.array(gains)
    first, second = g[0], g[10]
    assert set(np.unique(g)) <= {0.0, k}
    assert np.all(g[:10] == first) and np.all(g[10:] == second)  # held over each episode
    assert 20 <= (first == 0.0).sum() <= 44
    assert np.any(first != second)  # drawn anew at the reset
    default = TulipJoystickEnv(path_gain=k)
    default.reset(seed=0)
    assert default.step(ZERO)[4]["path_gain"] == k


def test_gravity_filter_appends_the_imu_gravity_low_passed() -> None:
    """``gravity_filter=tau``: a ``gravity_lowpass`` part after the others; at a reset it is the
    reading, from the first step on the first-order filter of the observed (noisy) readings,
    recomputed here from the observation's own gravity part; the vector env gives the same."""
    tau = 0.5
    kwargs = dict(command=(0.3, 0.0, 0.0), gravity_filter=tau, sensor_noise={"gravity": 0.02})
    env = TulipJoystickEnv(**kwargs)
    obs, _ = env.reset(seed=2)
    layout = env.observation_layout
    assert layout[-1] == ("gravity_lowpass", 3) and obs.shape == (sum(n for _, n in layout),)
    g0 = [k for k, _ in layout].index("gravity_in_torso")
    assert g0 == 0 and layout[0][1] == 3
    np.testing.assert_array_equal(obs[-3:], obs[:3])
    a = env.dt / tau
    vec = gym.make_vec("TulipWalk-v1", num_envs=1, vectorization_mode="vector_entry_point", **kwargs)
    vobs, _ = vec.reset(seed=[2])
    readings, filtered = [], []
    for _ in range(150):
        obs, *_ = env.step(np.zeros(env.action_space.shape, np.float32))
        vobs, *_ = vec.step(np.zeros((1,) + env.action_space.shape, np.float32))
        np.testing.assert_array_equal(vobs[0], obs)
        readings.append(obs[:3].astype(float))
        filtered.append(obs[-3:].astype(float))
    expect = readings[0]
    np.testing.assert_allclose(filtered[0], expect, atol=1e-6)
    for r, f in zip(readings[1:], filtered[1:]):
        expect = expect + a * (r - expect)
        np.testing.assert_allclose(f, expect, atol=1e-5)
    assert np.std(np.array(filtered)[-50:, 0]) < 0.5 * np.std(np.array(readings)[-50:, 0])
    obs, _ = env.reset(seed=3)
    np.testing.assert_array_equal(obs[-3:], obs[:3])
    vec.close()
    for bad in (-1.0, 0.001, float("nan")):
        with pytest.raises(ValueError, match="gravity_filter"):
            TulipJoystickEnv(gravity_filter=bad)


def test_gravity_filter_axes_keeps_the_named_components() -> None:
    """``gravity_filter_axes="x"``: the part holds the forward component alone, the same value
    as the full filter's first entry on the same seed (the filter runs on all three; the
    observation picks); "zx" gives those two in that order; bad letters are refused by name."""
    kwargs = dict(command=(0.3, 0.1, 0.0), gravity_filter=0.5, sensor_noise={"gravity": 0.02})
    full, fwd, zx = (TulipJoystickEnv(**kwargs, gravity_filter_axes=a) for a in ("xyz", "x", "zx"))
    assert fwd.observation_layout[-1] == ("gravity_lowpass", 1)
    assert zx.observation_layout[-1] == ("gravity_lowpass", 2)
    for env in (full, fwd, zx):
        env.reset(seed=4)
    zero = np.zeros(full.action_space.shape, np.float32)
    for _ in range(60):
        a, b, c = (env.step(zero)[0] for env in (full, fwd, zx))
        np.testing.assert_array_equal(a[:-3], b[:-1])  # every other part unchanged
        assert b[-1] == a[-3] and tuple(c[-2:]) == (a[-1], a[-3])
    assert abs(a[-3]) > 1e-4  # a real lean reading, not an empty entry
    for bad in ("", "xx", "q", 1):
        with pytest.raises(ValueError, match="gravity_filter_axes"):
            TulipJoystickEnv(gravity_filter=1.0, gravity_filter_axes=bad)
