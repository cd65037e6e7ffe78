"""The gait controller's audit (tulip_gym.audit, tulip_gym.robot.perturb, eval/walk_targets.py).

Each measurement is checked against physics or a hand-computed case, not against itself: the
perturbed masses and friction are read back from the models the envs simulate (and the contact
MuJoCo builds), a push's impulse against the momentum it gives a robot floating without
gravity, the fall test against a robot lying on the floor, the velocity figures against a
trajectory whose answers are worked out by hand.
"""

from __future__ import annotations

import json
import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from scripts import load_script
from tulip_gym.audit import parse_seeds as audit_parse_seeds
from tulip_gym.audit import (ISSUE13_CASES, PushDriver, ScriptedPush, Target, Trace, WalkCase, fallen_state,
                             heading_velocity, run_case, select_cases, summarize_trace, torso_pose)
from tulip_gym.envs.kernels import MjDataFrame
from tulip_gym.robot import params as P
from tulip_gym.robot.model import load_model
from tulip_gym.robot.perturb import FLOOR_GEOM, ModelPerturbation


@pytest.fixture
def walk_env():
    """A TulipWalk-v0 single env reset with seed 0."""
    env = gym.make("TulipWalk-v0")
    env.reset(seed=0)
    yield env
    env.close()


def _vec(num_envs: int = 2, **kwargs):
    return gym.make_vec("TulipWalk-v0", num_envs=num_envs, vectorization_mode="vector_entry_point", nthread=1,
                        **kwargs)


# ---------------------------------------------------------------------- perturbations
def test_perturbation_changes_the_simulated_models() -> None:
    base = load_model()
    torso = base.body("torso").id
    floor = base.geom(FLOOR_GEOM).id
    p = ModelPerturbation(floor_friction=0.6, robot_mass=1.1, body_mass={"torso": 1.15})
    envs = _vec(perturbation=p)
    single = gym.make("TulipWalk-v0", perturbation={"floor_friction": 0.6, "robot_mass": 1.1,
                                                    "body_mass": {"torso": 1.15}})
    try:
        assert envs.unwrapped.perturbation == single.unwrapped.perturbation == p
        for m in (envs.unwrapped.batch.get_model(0), envs.unwrapped.batch.get_model(1), single.unwrapped.model):
            scale = np.full(base.nbody, 1.1)
            scale[0] = 1.0  # the world body
            scale[torso] *= 1.15
            np.testing.assert_allclose(m.body_mass, base.body_mass * scale, rtol=1e-12)
            np.testing.assert_allclose(m.body_inertia, base.body_inertia * scale[:, None], rtol=1e-12)
            np.testing.assert_allclose(m.geom_friction[floor], 0.6 * base.geom_friction[floor], rtol=1e-12)
            # the derived constants follow: the robot's mass is the sum of its bodies'
            assert m.body_subtreemass[torso] == pytest.approx(float(np.sum(base.body_mass * scale)), rel=1e-12)
        # the walk task's weight follows the perturbed mass
        assert envs.unwrapped.task.weight == pytest.approx(float(np.sum(base.body_mass * scale)) * P.GRAVITY.value)
        # the contacts MuJoCo builds with the floor carry the scaled friction (the floor's, not the feet's 0.5)
        single.reset(seed=0)
        d, m = single.unwrapped.data, single.unwrapped.model
        mujoco.mj_forward(m, d)
        assert d.ncon > 0
        np.testing.assert_allclose(d.contact.friction[:d.ncon, 0], 0.6 * base.geom_friction[floor, 0])
    finally:
        envs.close()
        single.close()


def test_no_perturbation_leaves_the_model_alone() -> None:
    base = load_model()
    env = gym.make("TulipWalk-v0", perturbation=ModelPerturbation())
    try:
        m = env.unwrapped.model
        assert ModelPerturbation().is_identity
        for name in ("body_mass", "body_inertia", "geom_friction", "geom_priority", "body_subtreemass"):
            np.testing.assert_array_equal(getattr(m, name), getattr(base, name), err_msg=name)
    finally:
        env.close()


@pytest.mark.parametrize("kwargs, match", [
    (dict(floor_friction=0.0), "floor_friction"),
    (dict(floor_friction=-1.0), "floor_friction"),
    (dict(robot_mass=math.nan), "robot_mass"),
    (dict(robot_mass=True), "robot_mass"),
    (dict(body_mass={"torso": 0.0}), "torso"),
    (dict(body_mass=(("torso", 1.1), ("torso", 1.2))), "distinct"),
    (dict(body_mass=5), "body_mass"),
])
def test_bad_perturbations_raise(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ModelPerturbation(**kwargs)


def test_bad_perturbation_names_raise() -> None:
    with pytest.raises(ValueError, match="no robot body.*'tors'"):
        gym.make("TulipWalk-v0", perturbation=ModelPerturbation(body_mass={"tors": 1.1}))
    with pytest.raises(ValueError, match="unknown ModelPerturbation fields.*'friction'"):
        ModelPerturbation.coerce({"friction": 0.5})
    with pytest.raises(TypeError, match="perturbation must be"):
        ModelPerturbation.coerce(0.5)  # type: ignore[arg-type]


# ---------------------------------------------------------------------- pushes
def test_push_gives_the_impulse_f_dt(walk_env) -> None:
    """A floating robot without gravity: its momentum changes only by the push, F dt."""
    u = walk_env.unwrapped
    m, d, r = u.model, u.data, u.robot
    m.opt.gravity[:] = 0.0
    d.qpos[r.root_qpos_adr + 2] += 1.0  # well clear of the floor
    d.qvel[:] = 0.0
    d.xfrc_applied[r.torso_id, 2] = 4.0  # a force of the user's that must stay
    mujoco.mj_forward(m, d)
    mass = float(np.sum(m.body_mass))
    v0 = r.com_vel(d)
    push = ScriptedPush((30.0, 0.0, 0.0), start=0.04, duration=0.1)
    driver = PushDriver(push, r.torso_id, batch=1, dt=u.dt)
    frame = MjDataFrame(d)
    heading = np.array([math.pi / 2])  # the heading frame's x is the world's y
    steps = 10
    for k in range(steps):
        driver.write(frame, k, heading)
        assert d.xfrc_applied[r.torso_id, 1] == pytest.approx(30.0 if 2 <= k < 7 else 0.0)
        walk_env.step(u.baseline_action())
    mujoco.mj_forward(m, d)
    dv = r.com_vel(d) - v0
    t = steps * u.dt
    expected = np.array([0.0, 30.0 * 0.1, 4.0 * t]) / mass
    np.testing.assert_allclose(dv, expected, atol=0.01 * 30.0 * 0.1 / mass)
    assert d.xfrc_applied[r.torso_id, :3] == pytest.approx([0.0, 0.0, 4.0], abs=1e-12)


def test_bad_pushes_raise() -> None:
    with pytest.raises(ValueError, match="force"):
        ScriptedPush((1.0, 2.0), 5.0, 0.1)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="duration"):
        ScriptedPush((1.0, 0.0, 0.0), 5.0, 0.0)
    with pytest.raises(ValueError, match="whole multiples"):
        ScriptedPush((1.0, 0.0, 0.0), 5.001, 0.1).steps(0.02)


# ---------------------------------------------------------------------- the fall test
def test_fall_test_from_state(walk_env) -> None:
    u = walk_env.unwrapped
    m, d, r = u.model, u.data, u.robot
    mujoco.mj_forward(m, d)
    height, tilt, _ = torso_pose(MjDataFrame(d), r.imu_site)
    assert not fallen_state(height, tilt)[0]
    assert height[0] > 0.5 and tilt[0] < 0.05
    # lying on its back: pitched 90 deg about y, put on the floor
    adr = r.root_qpos_adr
    d.qpos[adr + 3:adr + 7] = [math.cos(math.pi / 4), 0.0, -math.sin(math.pi / 4), 0.0]
    r.place_on_floor(d)
    mujoco.mj_forward(m, d)
    height, tilt, _ = torso_pose(MjDataFrame(d), r.imu_site)
    assert fallen_state(height, tilt)[0]
    assert tilt[0] == pytest.approx(math.pi / 2, abs=1e-6)


def test_a_knocked_down_robot_falls_in_the_harness() -> None:
    """300 N from the side for 0.2 s at t = 1 s knocks the robot down; the harness sees the
    fall (from the final observation's state) after the push started."""
    case = WalkCase("knock", (0.1, 0.0, 0.0), duration=4.0, push=ScriptedPush((0.0, 300.0, 0.0), 1.0, 0.2),
                    targets=(Target("falls", "<=", 0),))
    r = run_case(case, [0, 1], nthread=1)
    assert r.figures["falls"] == 2 and r.figures["survivors"] == 0
    assert np.all((r.per_seed["end_time"] > 1.0) & (r.per_seed["end_time"] < 4.0))
    assert not r.met and math.isnan(r.figures["speed"])


# ---------------------------------------------------------------------- the velocity figures
def test_heading_velocity_of_a_hand_computed_path() -> None:
    dt, psi = 0.02, 0.5
    t = np.arange(11) * dt
    fwd, lat = 0.3, 0.1
    com = np.stack([fwd * t * math.cos(psi) - lat * t * math.sin(psi),
                    fwd * t * math.sin(psi) + lat * t * math.cos(psi)], axis=-1)
    vf, vl = heading_velocity(com, np.full(10, psi), dt)
    np.testing.assert_allclose(vf, fwd)
    np.testing.assert_allclose(vl, lat, atol=1e-12)


def _trace(case: WalkCase, speeds: np.ndarray, yaw_rate: float, dt: float) -> Trace:
    """A straight walk along x at ``speeds`` per step (one seed), turning its torso at ``yaw_rate``."""
    steps = speeds.size
    com = np.zeros((steps + 1, 1, 2))
    com[1:, 0, 0] = np.cumsum(speeds) * dt
    yaw = (np.arange(steps + 1) * dt * yaw_rate)[:, None]
    stance = np.tile([1.0, -1.0, 0.0], steps)[:steps, None]
    zmp_ref = np.full((steps, 1), 0.02)
    zmp_meas = np.full((steps, 1), 0.05)  # 3 cm off wherever single support is measured
    zmp_meas[1::3] = 0.5  # the right stance steps: the left foot still loaded (not single support)
    loaded = np.zeros((steps, 1, 2), dtype=bool)
    loaded[0::3, 0, 0] = True  # left stance, left foot alone on the ground
    loaded[1::3, 0, :] = True  # right stance, both feet loaded: double support by the sensors
    return Trace(com, yaw, np.zeros((steps + 1, 1)), case.commands(steps, dt), zmp_meas, zmp_ref, stance,
                 loaded, np.full((steps, 1), 30.0), np.zeros(1, dtype=bool), np.zeros(1, dtype=bool), np.full(1, np.nan), dt)


def test_velocity_figures_of_a_hand_computed_walk() -> None:
    """10 s at 0.2 m/s then 10 s at 0.4 m/s, command 0.3: over [2, 20] s the mean speed is
    (8 * 0.2 + 10 * 0.4) / 18 and every one-second window is 0.1 m/s off."""
    dt = 0.02
    case = WalkCase("hand", (0.3, 0.0, 0.0), duration=20.0)
    speeds = np.where(np.arange(1000) < 500, 0.2, 0.4)
    per_seed, fig = summarize_trace(case, _trace(case, speeds, yaw_rate=0.01, dt=dt))
    mean = (8 * 0.2 + 10 * 0.4) / 18
    assert fig["speed"] == pytest.approx(mean)
    assert fig["speed_error"] == pytest.approx(abs(mean - 0.3))
    assert fig["speed_error_1s"] == pytest.approx(0.1)
    assert fig["lateral_speed"] == pytest.approx(0.0, abs=1e-12)
    assert fig["yaw_rate"] == pytest.approx(0.01)
    assert fig["heading_drift"] == pytest.approx(math.degrees(0.01 * 20))
    assert fig["com_displacement"] == pytest.approx(10 * 0.2 + 10 * 0.4)
    assert fig["zmp_rms"] == pytest.approx(0.03)
    assert fig["falls"] == 0 and fig["survivors"] == 1
    assert per_seed["speed"].shape == (1,)


def test_heading_follows_the_yaw_command() -> None:
    """A command schedule: the commanded heading turns at the yaw command from its start."""
    case = WalkCase("turn", ((0.0, (0.2, 0.0, 0.0)), (3.0, (0.2, 0.0, 0.5))), duration=4.0)
    cmd = case.commands(200, 0.02)
    assert np.all(cmd[:150, 2] == 0.0) and np.all(cmd[150:, 2] == 0.5) and np.all(cmd[:, 0] == 0.2)


# ---------------------------------------------------------------------- cases and the CLI
def test_cases_and_bad_inputs() -> None:
    names = [c.name for c in ISSUE13_CASES]
    assert len(set(names)) == len(names)
    for name in ("forward_0.45", "forward_0.5", "lateral_+0.1", "lateral_-0.1", "yaw_+0.5_vx_0", "yaw_-0.5_vx_0.2",
                 "stand", "push_left", "push_right", "push_front", "push_behind", "friction_0.6",
                 "torso_mass_0.85", "torso_mass_1.15", "thermal_0.694"):
        assert name in names
    assert select_cases(["stand"])[0].name == "stand"
    with pytest.raises(ValueError, match="unknown cases"):
        select_cases(["flying"])
    with pytest.raises(ValueError, match="increasing"):
        WalkCase("x", ((1.0, (0.1, 0.0, 0.0)),))
    with pytest.raises(ValueError, match="a command is"):
        WalkCase("x", (0.1, 0.0))
    with pytest.raises(ValueError, match="motor_model"):
        WalkCase("x", (0.1, 0.0, 0.0), motor_model="hot")
    with pytest.raises(ValueError, match="set by the case"):
        WalkCase("x", (0.1, 0.0, 0.0), env_kwargs={"episode_time": 5.0})
    with pytest.raises(ValueError, match="unknown figure"):
        Target("speeed", "<=", 1.0)
    t = Target("speed", ">=", 0.62)
    assert t.met(0.7) and not t.met(0.6) and not t.met(math.nan) and t.miss(0.6) == pytest.approx(0.02)
    with pytest.raises(ValueError, match="at least one seed"):
        run_case(select_cases(["stand"])[0], [])
    cli = load_script("eval/walk_targets.py")
    assert audit_parse_seeds("1000-1002,7") == [1000, 1001, 1002, 7]
    with pytest.raises(ValueError, match="--seeds"):
        audit_parse_seeds("a-b")
    assert cli.parse_params(["step_time=0.3"]).step_time == 0.3
    assert cli.parse_params([]) is None
    with pytest.raises(ValueError, match="WalkParams field"):
        cli.parse_params(["stride=0.3"])


def test_cli_runs_a_case(tmp_path) -> None:
    cli = load_script("eval/walk_targets.py")
    out = cli.main(["--cases", "forward_0.3", "--seeds", "0-1", "--nthread", "1", "--json", str(tmp_path / "t.json")])
    assert "| forward_0.3 | zmp_rms |" in out["table"]
    data = json.loads((tmp_path / "t.json").read_text())
    case = data["cases"][0]
    assert case["case"] == "forward_0.3" and case["seeds"] == [0, 1]
    assert {t["figure"] for t in case["targets"]} == {"falls", "speed_error", "speed_error_1s", "heading_drift",
                                                        "zmp_rms"}
    # the controller walks forward at 0.3 m/s, slower than commanded but forward
    assert 0.0 < case["figures"]["speed"] < 0.4


def test_a_command_schedule_reaches_the_controller() -> None:
    """Straight for 1 s, then turning at 0.5 rad/s: the torso turns (measured from state)."""
    case = WalkCase("turn", ((0.0, (0.1, 0.0, 0.0)), (1.0, (0.1, 0.0, 0.5))), duration=4.0, transient=2.0)
    r = run_case(case, [0], nthread=1)
    assert r.figures["survivors"] == 1
    assert r.figures["yaw_rate"] > 0.25
