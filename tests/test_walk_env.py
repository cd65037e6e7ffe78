"""TulipWalk-v0: API checks, zero residual = the gait controller, rewards, metrics, options."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import tulip_gym.envs  # noqa: F401
from tulip_gym.control.walk import WalkController, WalkParams
from tulip_gym.envs.kernels import MjDataFrame
from tulip_gym.envs.walk import TulipWalkEnv, walk_state

TERMS = ("velocity", "zmp", "margin", "upright", "alive", "energy", "residual")


def test_zero_action_reproduces_the_controller() -> None:
    """A twin controller fed the same sensor state gives exactly the setpoints the env applies
    with a zero action, step after step; and two zero-action runs are identical."""
    env = TulipWalkEnv()
    env.reset(seed=3)
    twin = WalkController(env.walk_params, control_dt=env.dt)
    twin.set_command(env.command)
    twin(walk_state(env.robot, env.data))  # the call the env makes in reset()
    zero = np.zeros(12, dtype=np.float32)
    for _ in range(150):
        expected = twin(walk_state(env.robot, env.data))
        env.step(zero)
        q_set, qd_set = env.robot.setpoints(env.data)
        np.testing.assert_array_equal(q_set, expected.q_set[0])
        np.testing.assert_array_equal(qd_set, expected.qd_set[0])
    assert twin.steps[0] > 3  # it was walking, not standing
    np.testing.assert_array_equal(env.controller.steps, twin.steps)
    other = TulipWalkEnv()
    other.reset(seed=3)
    for _ in range(150):
        other.step(zero)
    np.testing.assert_array_equal(env.data.qpos, other.data.qpos)


def test_rewards_observations_and_metrics() -> None:
    env = gym.make("TulipWalk-v0")
    obs, _ = env.reset(seed=0)
    layout = dict(env.unwrapped.observation_layout)
    for name, size in (("gait_phase", 2), ("command", 3), ("zmp_ref", 1), ("zmp", 2),
                       ("stance", 1), ("zmp_margin", 1)):
        assert layout[name] == size
    model, data = env.unwrapped.model, env.unwrapped.data
    x0 = data.subtree_com[0][0]  # the whole robot's COM (world body subtree), read directly
    total = 0.0
    for i in range(200):
        obs, r, term, trunc, info = env.step(np.zeros(12, dtype=np.float32))
        assert set(f"reward_{k}" for k in TERMS) <= set(info)
        assert not term
        total += info["reward_velocity"]
    assert total > 0
    mujoco.mj_forward(model, data)
    distance = data.subtree_com[0][0] - x0
    m = env.unwrapped.episode_metrics()
    for key in ("distance", "mean_speed", "fall", "cost_of_transport", "zmp_margin", "energy"):
        assert key in m
    assert m["distance"] > 0.3  # 4 s of walking
    assert m["fall"] == 0.0
    assert m["distance"] == pytest.approx(distance, abs=1e-9)
    weight = model.body_mass.sum() * -model.opt.gravity[2]  # every body, MuJoCo's own gravity
    assert m["cost_of_transport"] == pytest.approx(m["energy"] / (weight * distance), rel=1e-9)


def test_episode_end_reports_metrics() -> None:
    env = TulipWalkEnv(episode_time=1.0)
    env.reset(seed=0)
    info = {}
    for _ in range(50):
        _, _, term, _, info = env.step(np.zeros(12, dtype=np.float32))
    assert "episode_metrics" in info and info["episode_metrics"]["duration"] == pytest.approx(1.0)


def test_options_and_validation() -> None:
    env = TulipWalkEnv(command=((0.2, 0.5), (-0.1, 0.1), 0.2), push_force=20.0, push_interval=(0.2, 0.3),
                       residual=False, action_scale=0.1)
    commands = set()
    for seed in range(3):
        env.reset(seed=seed)
        cmd = env.command
        commands.add(tuple(np.round(cmd, 6)))
        assert 0.2 <= cmd[0] <= 0.5 and -0.1 <= cmd[1] <= 0.1 and cmd[2] == 0.2
        for _ in range(30):
            env.step(env.baseline_action())
    assert len(commands) == 3
    assert env.episode_metrics()  # pushes happened without errors
    assert env._pushes > 0
    with pytest.raises(ValueError, match="vx must be in"):
        TulipWalkEnv(command=(-0.5, 0.0, 0.0))
    with pytest.raises(ValueError, match="lo <= hi"):
        TulipWalkEnv(command=((0.5, 0.2), 0.0, 0.0))
    with pytest.raises(ValueError, match="yaw_rate"):
        TulipWalkEnv(command=(0.3, 0.0, 2.0))
    with pytest.raises(ValueError, match=r"\(vx, vy, yaw_rate\)"):
        TulipWalkEnv(command=0.3)
    with pytest.raises(ValueError, match="vy must be in"):
        env.set_command(0.3, 1.0, 0.0)
    with pytest.raises(ValueError):
        TulipWalkEnv(push_force=-1.0)
    with pytest.raises(ValueError):
        WalkParams(step_time=5.0)


def test_residual_changes_setpoints() -> None:
    env = TulipWalkEnv(action_scale=0.2)
    env.reset(seed=1)
    a = np.zeros(12, dtype=np.float32)
    a[1] = 0.5
    env.step(a)
    q_set, _ = env.robot.setpoints(env.data)
    assert q_set[1] - env._q_ref[1] == pytest.approx(0.1)


def test_measured_zmp_and_sensor_reader_match_references() -> None:
    """The task's batched ZMP (eq. 8 per foot, force-weighted over the loaded feet, margin in
    their support polygon) and its sensor reader against references built here from the
    by-name sensor reads, the rotation matrices and the plain-Python hull, in double and
    single support."""
    from test_zmp_geometry import reference_margin

    from tulip_gym.control import zmp as Z
    from tulip_gym.envs.contacts import sole_corners_world
    from tulip_gym.envs.walk import WalkSensors
    from tulip_gym.robot import params as P

    env = TulipWalkEnv(push_force=10.0)
    env.reset(seed=5)
    r, d = env.robot, env.data
    reader = WalkSensors(r)
    seen = set()
    rng = np.random.default_rng(1)
    for _ in range(200):
        _, _, term, _, _ = env.step(rng.uniform(-0.2, 0.2, 12).astype(np.float32))
        if term:
            break
        pts, fns, corners = [], [], []
        for side in P.SIDES:
            force, torque = r.sensor(d, f"{side}_ankle_force"), r.sensor(d, f"{side}_ankle_torque")
            fn = Z.FootGeometry().mass * P.GRAVITY.value - force[2]
            if r.sensor(d, f"{side}_foot_touch")[0] < env.walk_params.touch_force or fn <= 0:
                continue
            zx, zy = Z.ankle_zmp_xy(force, torque)
            rot = d.site_xmat[r.ankle_site[side]].reshape(3, 3)
            pts.append((d.site_xpos[r.ankle_site[side]] + rot @ [zx, zy, -P.ANKLE_HEIGHT.value])[:2])
            fns.append(fn)
            corners.extend(sole_corners_world(env.model, d, r.sole_geom[side]).tolist())
        zmp, total, margin = env.zmp_world()
        seen.add(len(fns))
        if not fns:
            assert total == 0.0 and np.isnan(margin) and np.all(np.isnan(zmp))
            continue
        expected = Z.cop(np.array(pts), np.array(fns))
        np.testing.assert_allclose(zmp, expected, atol=1e-12)
        assert total == pytest.approx(sum(fns), abs=1e-9)
        assert margin == pytest.approx(reference_margin(expected[0], expected[1], corners), abs=1e-12)
        fast = reader(MjDataFrame(d))
        np.testing.assert_array_equal(fast.q[0], r.qpos(d))
        np.testing.assert_array_equal(fast.qd[0], r.qvel(d))
        for name, sensor in (("torso_quat", "torso_quat"), ("gyro", "torso_gyro"), ("torso_vel", "torso_vel")):
            np.testing.assert_array_equal(getattr(fast, name)[0], r.sensor(d, sensor))
        for k, side in enumerate(P.SIDES):
            np.testing.assert_array_equal(fast.ankle_force[0, k], r.sensor(d, f"{side}_ankle_force"))
            np.testing.assert_array_equal(fast.ankle_torque[0, k], r.sensor(d, f"{side}_ankle_torque"))
            assert fast.foot_force[0, k] == r.sensor(d, f"{side}_foot_touch")[0]
    assert {1, 2} <= seen  # single and double support both checked
    env.close()


def test_info_and_observation_entries() -> None:
    """The task's info entries and observation parts, with their types, and what they say:
    the stance code follows the controller's stance foot, the command is the episode's."""
    from tulip_gym.control.walk import STANCE_DOUBLE, STANCE_LEFT, STANCE_RIGHT

    env = TulipWalkEnv(command=((0.3, 0.5), 0.05, -0.2))
    obs, _ = env.reset(seed=2)
    layout = env.observation_layout
    cut = np.cumsum([0] + [n for _, n in layout])
    part = {name: slice(cut[i], cut[i + 1]) for i, (name, _) in enumerate(layout)}
    assert obs[part["stance"]] == [STANCE_DOUBLE] and obs[part["gait_phase"]].tolist() == [0.0, 1.0]
    stances = set()
    for _ in range(60):
        obs, _, _, _, info = env.step(np.zeros(12, dtype=np.float32))
        assert type(info["stance"]) is int and type(info["ik_clamped"]) is bool
        assert info["command"].shape == (3,) and np.array_equal(info["command"], env.command)
        assert obs[part["stance"]][0] == info["stance"] and np.array_equal(obs[part["command"]], info["command"])
        np.testing.assert_allclose(obs[part["gait_phase"]], [np.sin(2 * np.pi * info["phase"]),
                                                             np.cos(2 * np.pi * info["phase"])], atol=1e-15)
        stances.add(info["stance"])
        if info["stance"] != STANCE_DOUBLE:
            side = 0 if info["stance"] == STANCE_LEFT else 1
            assert int(env.controller.stance[0]) == side
    assert stances == {STANCE_DOUBLE, STANCE_LEFT, STANCE_RIGHT}
    assert 0.3 <= env.command[0] <= 0.5 and env.command[1] == 0.05 and env.command[2] == -0.2
    env.set_command(0.1, -0.05, 0.3)  # holds until the next reset
    _, _, _, _, info = env.step(np.zeros(12, dtype=np.float32))
    np.testing.assert_array_equal(info["command"], [0.1, -0.05, 0.3])
    env.reset(seed=2)
    assert 0.3 <= env.command[0] <= 0.5 and env.command[1] == 0.05


def test_fall_test_reads_the_current_state_outside_step() -> None:
    """step() evaluates the fall test once for reward, termination and info; outside step()
    it reads the state as it is now."""
    import mujoco

    env = TulipWalkEnv()
    env.reset(seed=0)
    _, _, term, _, info = env.step(np.zeros(12, dtype=np.float32))
    assert not term and not info["fallen"] and not env.fallen()
    env.data.qpos[env.robot.root_qpos_adr + 2] = 0.05  # drop the torso to the floor
    mujoco.mj_forward(env.model, env.data)
    assert env.fallen()
    env.close()


def test_batched_controller_is_each_row_alone() -> None:
    """A controller of 3 rows (per-row commands) fed the stacked sensor states of 3 walking
    envs gives each env's own controller's outputs and state bit for bit; a call with a
    mask leaves the other rows' state alone."""
    from tulip_gym.control.walk import WalkState

    envs = [TulipWalkEnv(command=((0.25, 0.55), (-0.1, 0.1), (-0.3, 0.3)), push_force=40.0, push_interval=(0.4, 0.8))
            for _ in range(3)]
    for seed, env in enumerate(envs):
        env.reset(seed=seed)
    commands = np.array([env.command for env in envs])
    assert len(set(commands[:, 0].tolist())) == 3
    batch = WalkController(envs[0].walk_params, control_dt=envs[0].dt, batch=3)
    singles = [WalkController(env.walk_params, control_dt=env.dt) for env in envs]
    batch.set_command(commands)
    for c, v in zip(singles, commands):
        c.set_command(v)
    rng = np.random.default_rng(0)
    fields = ("q_set", "stance", "phase", "zmp_ref", "zmp_meas", "ik_clamped")
    for k in range(120):
        states = [walk_state(env.robot, env.data) for env in envs]
        stacked = WalkState(*(np.concatenate([getattr(s, n) for s in states]) for n in WalkState.__dataclass_fields__))
        if k == 60:  # a masked call: only row 1 moves on
            before = (batch.zmp_int.copy(), batch.v_filt.copy())
            batch(stacked, np.array([False, True, False]))
            singles[1](states[1])
            np.testing.assert_array_equal(batch.zmp_int[[0, 2]], before[0][[0, 2]])
            np.testing.assert_array_equal(batch.v_filt[[0, 2]], before[1][[0, 2]])
        out = batch(stacked)
        for i, (c, s) in enumerate(zip(singles, states)):
            one = c(s)
            for name in fields:
                np.testing.assert_array_equal(getattr(out, name)[i], getattr(one, name)[0], err_msg=f"{name} {k}")
            for name in ("stance", "steps", "zmp_int", "v_filt", "lift", "t_switch", "heading", "v_int"):
                np.testing.assert_array_equal(getattr(batch, name)[i], getattr(c, name)[0])
        for env in envs:
            env.step(rng.uniform(-0.1, 0.1, 12).astype(np.float32))
    assert batch.steps.min() > 3
    with pytest.raises(ValueError, match="vx must be in"):
        batch.set_command(np.array([[0.3, 0, 0], [2.0, 0, 0], [0.3, 0, 0]]))
    with pytest.raises(ValueError, match="runs 3 robots"):
        batch(states[0])


def test_walk_params_as_a_mapping_over_the_table_and_bad_ones_refused() -> None:
    """A YAML config or a policy's json sets controller numbers by name; the rest stay the
    table's; an unknown name or a bad value is refused by name."""
    env = gym.make("TulipWalk-v1", walk_params={"pitch_ref": 0.05, "clearance": 0.03})
    p = env.unwrapped.walk_params
    assert (p.pitch_ref, p.clearance, p.step_time) == (0.05, 0.03, WalkParams().step_time)
    assert env.unwrapped.controller.p is p
    env.close()
    with pytest.raises(ValueError, match=r"unknown WalkParams fields \['k_trm'\]"):
        gym.make("TulipWalk-v1", walk_params={"k_trm": 2.0})
    with pytest.raises(ValueError, match="min_swing"):
        gym.make("TulipWalk-v1", walk_params={"min_swing": 1.5})
    with pytest.raises(TypeError, match="walk_params must be a WalkParams, a mapping of its fields or None"):
        gym.make("TulipWalk-v1", walk_params=3.0)
