"""Terrain (tulip_gym/robot/terrain.py): flat is today's model, every terrain loads with the robot
standing on it, the vector env simulates the same ground, slope signs, bad values, audit cases."""

from __future__ import annotations

import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import tulip_gym  # noqa: F401  (registers the envs)
from tulip_gym import audit
from tulip_gym.robot import params as P
from tulip_gym.robot.model import SCENE_XML
from tulip_gym.robot.terrain import Terrain

TERRAINS = {"slope_+5": ("slope", {"angle_deg": 5.0}), "slope_-5": ("slope", {"angle_deg": -5.0}),
            "rough": ("rough", {"amplitude": 0.015}), "steps": ("steps", {"step_height": 0.02})}


def _model_arrays(model: mujoco.MjModel) -> dict[str, np.ndarray]:
    return {n: getattr(model, n) for n in dir(model)
            if not n.startswith("_") and isinstance(getattr(model, n, None), np.ndarray)}


def test_flat_is_the_scene_file_bitwise() -> None:
    env = gym.make("TulipWalk-v0", terrain="flat").unwrapped
    ref = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    ref.opt.timestep = P.TIMESTEP.value
    mine, theirs = _model_arrays(env.model), _model_arrays(ref)
    assert mine.keys() == theirs.keys()
    for name in set(theirs) - {"actuator_gainprm", "actuator_biasprm"}:  # the walk env's own servo gains
        assert np.array_equal(mine[name], theirs[name], equal_nan=True), name
    default = gym.make("TulipWalk-v0")
    a, _ = default.reset(seed=3)
    b, _ = env.reset(seed=3)
    assert np.array_equal(a, b)
    for _ in range(5):
        a = default.step(default.unwrapped.baseline_action())[0]
        b = env.step(env.baseline_action())[0]
    assert np.array_equal(a, b)


def test_terrain_heights_match_the_compiled_ground() -> None:
    """Terrain.height against what MuJoCo compiled: the slope's plane normal, the step boxes'
    tops, the height field's vertices."""
    slope = Terrain("slope", angle_deg=4.0)
    m = slope.load(str(SCENE_XML))
    normal = m.geom("floor").quat
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, normal)
    n = rot.reshape(3, 3)[:, 2]  # the plane's normal: z = -(n_x / n_z) x
    assert slope.height(np.array([[1.0, 0.3]]))[0] == pytest.approx(-n[0] / n[2], abs=1e-12)
    assert n[0] < 0  # rises along +x

    steps = Terrain("steps", step_height=0.015, step_start=0.5, step_length=0.4, step_count=3)
    m = steps.load(str(SCENE_XML))
    for i in (1, 2, 3):
        g = m.geom(f"step_{i}")
        x = g.pos[0]
        assert g.pos[2] + g.size[2] == pytest.approx(steps.height(np.array([[x, 0.0]]))[0]) == pytest.approx(0.015 * i)
    assert steps.height(np.array([[0.49, 0.0], [0.51, 0.0]])).tolist() == [0.0, 0.015]

    rough = Terrain("rough", amplitude=0.01, seed=5)
    m = rough.load(str(SCENE_XML))
    g, hf = m.geom("floor"), m.hfield("terrain")
    data = np.asarray(m.hfield_data).reshape(hf.nrow[0], hf.ncol[0])
    r, c = 37, 101
    x = g.pos[0] - hf.size[0] + 2 * hf.size[0] * c / (hf.ncol[0] - 1)
    y = g.pos[1] - hf.size[1] + 2 * hf.size[1] * r / (hf.nrow[0] - 1)
    z = g.pos[2] + data[r, c] * hf.size[2]
    assert rough.height(np.array([[x, y]]))[0] == pytest.approx(z, abs=1e-6)  # hfield data is float32
    assert np.ptp(data) == pytest.approx(1.0) and g.pos[2] == pytest.approx(-0.01)


def _stand_briefly(terrain: str, params: dict) -> tuple[float, np.ndarray, gym.Env]:
    env = gym.make("TulipWalk-v0", terrain=terrain, terrain_params=params, command=(0.0, 0.0, 0.0)).unwrapped
    env.reset(seed=0)
    for _ in range(10):  # 0.2 s in the controller's double-support start
        obs = env.step(env.baseline_action())[0]
    touch = np.array([env.robot.sensor(env.data, f"{s}_foot_touch")[0] for s in P.SIDES])
    return float(obs[0]), touch, env


@pytest.mark.parametrize("name", list(TERRAINS))
def test_robot_starts_standing_on_the_terrain(name: str) -> None:
    flat_height, _, _ = _stand_briefly("flat", {})
    height, touch, env = _stand_briefly(*TERRAINS[name])
    # both feet on the ground; on +5 deg the upright robot rests on its soles' uphill edges
    # and rocks back onto one foot within 0.2 s (the controller does not know the slope)
    assert np.all(touch > 0) if name != "slope_+5" else np.any(touch > 0), touch
    assert not env.fallen()
    # the observation's torso height is above the ground under the torso (independently computed)
    xy = env.data.site_xpos[env.robot.imu_site, :2]
    assert height == pytest.approx(env.data.site_xpos[env.robot.imu_site, 2] - env.terrain.height(xy[None])[0])
    tol = 0.03 if name == "rough" else 0.01  # rough: the feet rest on its highest point under the soles
    assert abs(height - flat_height) < tol


@pytest.mark.parametrize("name", list(TERRAINS))
def test_reset_places_the_lowest_point_on_the_ground(name: str) -> None:
    """MuJoCo's own collision test: at the reset pose nothing penetrates the ground, and 1 mm
    lower the robot does (it touches the terrain, not a point above it)."""
    kind, params = TERRAINS[name]
    env = gym.make("TulipWalk-v0", terrain=kind, terrain_params=params).unwrapped
    env.reset(seed=1)
    m, d = env.model, env.data
    ground = {g for g in range(m.ngeom) if m.geom_conaffinity[g] and not m.geom_contype[g]}

    def ground_contacts(dz: float) -> int:
        d2 = mujoco.MjData(m)
        d2.qpos[:] = d.qpos
        d2.qpos[env.robot.root_qpos_adr + 2] += dz
        mujoco.mj_forward(m, d2)
        return sum(1 for c in d2.contact[:d2.ncon] if {c.geom1, c.geom2} & ground and c.dist < 0)

    tol = 3e-3 if kind == "rough" else 1e-6  # rough: bilinear heights vs MuJoCo's triangles
    assert ground_contacts(+tol) == 0
    assert ground_contacts(-1e-3 - tol) > 0


def test_vector_env_simulates_the_same_terrain_bitwise() -> None:
    kw = dict(terrain="rough", terrain_params={"amplitude": 0.015, "seed": 2}, command=(0.3, 0.0, 0.0))
    vec = gym.make_vec("TulipWalk-v0", num_envs=2, vectorization_mode="vector_entry_point", nthread=2, **kw)
    singles = [gym.make("TulipWalk-v0", **kw) for _ in range(2)]
    obs_v, _ = vec.reset(seed=7)
    obs_s = [e.reset(seed=7 + i)[0] for i, e in enumerate(singles)]
    assert np.array_equal(obs_v, np.stack(obs_s))
    for _ in range(40):
        obs_v, rew_v, term_v, _, _ = vec.step(vec.unwrapped.baseline_action())
        out = [e.step(e.unwrapped.baseline_action()) for e in singles]
        assert np.array_equal(obs_v, np.stack([o[0] for o in out]))
        assert np.array_equal(rew_v, np.array([o[1] for o in out]))
    vec.close()


@pytest.mark.parametrize("angle", [5.0, -5.0])
def test_a_passive_robot_goes_downhill(angle: float) -> None:
    """The stand env with its servos holding the pose on a 5 deg slope: its COM moves downhill
    (-x where the ground rises along +x)."""
    env = gym.make("TulipStand-v0", terrain="slope", terrain_params={"angle_deg": angle}).unwrapped
    env.reset(seed=0)
    x0 = env.robot.com(env.data)[0]
    for _ in range(50):
        env.step(env.baseline_action())
    dx = env.robot.com(env.data)[0] - x0
    assert math.copysign(1.0, dx) == -math.copysign(1.0, angle) and abs(dx) > 1e-3, dx


@pytest.mark.parametrize("terrain, params, field", [
    ("slope", {"angle_deg": 6.0}, "angle_deg"), ("rough", {"amplitude": 0.02}, "amplitude"),
    ("rough", {"amplitude": 0.0}, "amplitude"), ("steps", {"step_height": 0.03}, "step_height"),
    ("rough", {"cell": -1.0}, "cell"), ("steps", {"step_count": 0}, "step_count"),
    ("slope", {"amplitude": 0.01}, "amplitude"), ("slope", {"tilt": 1.0}, "tilt"), ("hills", {}, "hills"),
    ("steps", {"step_count": 100}, "step_count"), ("rough", {"lanes": 0}, "lanes"),
    ("rough", {"lanes": 2.5}, "lanes"), ("rough", {"lanes": 200}, "lanes"), ("slope", {"lanes": 2}, "lanes"),
    ("rough", {"start_spread": -0.1}, "start_spread"), ("rough", {"start_spread": 3.8}, "start_spread"),
    ("rough", {"lanes": 4, "start_spread": 0.8}, "start_spread"), ("slope", {"start_spread": 1.0}, "start_spread"),
])
def test_bad_terrain_values_raise_naming_the_field(terrain: str, params: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        gym.make("TulipWalk-v0", terrain=terrain, terrain_params=params)


def test_terrain_audit_cases() -> None:
    names = [c.name for c in audit.TERRAIN_CASES]
    assert names == ["slope_+3", "slope_-3", "rough_1.5cm", "step_2cm"]
    assert not set(names) & {c.name for c in audit.ISSUE13_CASES}
    assert [c.name for c in audit.select_cases(["slope_-3", "forward_0.3"])] == ["slope_-3", "forward_0.3"]
    assert audit.select_cases(None) == list(audit.ISSUE13_CASES)
    env = audit.make_case_env(audit.select_cases(["slope_-3"])[0], 1)
    assert env.unwrapped.terrain == Terrain("slope", angle_deg=-3.0)
    env.close()


LANES = dict(terrain="rough", terrain_params={"amplitude": 0.015, "seed": 3, "lanes": 4, "half_width": 6.0})


def test_rough_lanes_rise_from_flat_to_the_amplitude() -> None:
    """Four lanes 3 m wide: the compiled height field's vertices (read back from MuJoCo) are 0
    in the first lane and span +-amplitude k / 3 in lane k; one lane is the plain field."""
    t = Terrain("rough", amplitude=0.015, seed=3, lanes=4, half_width=6.0)
    m = t.load(str(SCENE_XML))
    g, hf = m.geom("floor"), m.hfield("terrain")
    z = g.pos[2] + np.asarray(m.hfield_data).reshape(hf.nrow[0], hf.ncol[0]) * hf.size[2]
    y = g.pos[1] + np.linspace(-hf.size[1], hf.size[1], hf.nrow[0])
    np.testing.assert_allclose(t.lane_centers, [-4.5, -1.5, 1.5, 4.5])
    for k, lo in enumerate((-6.0, -3.0, 0.0, 3.0)):
        inner = (y > lo + 0.1) & (y < lo + 2.9)
        peak = np.abs(z[inner]).max()
        assert peak == pytest.approx(0.015 * k / 3, abs=1e-6), (k, peak)
    one = Terrain("rough", amplitude=0.015, seed=3, half_width=6.0)
    assert np.array_equal(one._height_grid[2], Terrain("rough", amplitude=0.015, seed=3, lanes=1,
                                                       half_width=6.0)._height_grid[2])
    assert one.start_xy(np.array([0.3])) is None


def test_episodes_start_in_drawn_lanes_on_the_ground() -> None:
    """Each reset puts the robot at x = 0 on a lane's centre line (MuJoCo's root position), the
    lanes drawn per episode (all four over 24 resets), standing on that lane's ground (its
    torso as high above the ground under it as on flat ground, within the rough test's 3 cm)."""
    flat_height, _, _ = _stand_briefly("flat", {})
    env = gym.make("TulipWalk-v1", command=(0.0, 0.0, 0.0), **LANES).unwrapped
    centers = env.terrain.lane_centers
    seen = set()
    for seed in range(24):
        env.reset(seed=seed)
        x, y = env.data.qpos[env.robot.root_qpos_adr:env.robot.root_qpos_adr + 2]
        assert x == 0.0 and np.min(np.abs(centers - y)) == 0.0
        seen.add(int(np.argmin(np.abs(centers - y))))
        for _ in range(10):
            env.step(env.baseline_action())
        assert not env.fallen() and any(env.robot.sensor(env.data, f"{s}_foot_touch")[0] > 0 for s in P.SIDES)
        imu = env.data.site_xpos[env.robot.imu_site]
        assert abs(imu[2] - env.terrain.height(imu[None, :2])[0] - flat_height) < 0.03
    assert seen == {0, 1, 2, 3}


SPREAD = dict(terrain="rough", terrain_params={"amplitude": 0.015, "seed": 3, "start_spread": 3.0})


@pytest.mark.parametrize("lanes", [1, 4])
def test_start_spread_puts_each_episode_on_other_ground(lanes: int) -> None:
    """A start spread: every reset starts at x = 0, y drawn within +-spread of the lane's centre
    line (MuJoCo's root position), 12 resets at 12 different y spread over most of the range,
    each standing on the ground under it; without a spread (one lane) every start is the origin."""
    spread = 3.0 if lanes == 1 else 0.6
    kw = dict(terrain="rough", terrain_params={"amplitude": 0.015, "seed": 3, "lanes": lanes, "half_width": 4.0,
                                                "start_spread": spread})
    env = gym.make("TulipWalk-v1", command=(0.0, 0.0, 0.0), **kw).unwrapped
    flat_height, _, _ = _stand_briefly("flat", {})
    centers = env.terrain.lane_centers
    offsets = []
    for seed in range(12):
        env.reset(seed=seed)
        x, y = env.data.qpos[env.robot.root_qpos_adr:env.robot.root_qpos_adr + 2]
        off = y - centers[np.argmin(np.abs(centers - y))]
        assert x == 0.0 and abs(off) <= spread
        offsets.append(off)
        for _ in range(10):
            env.step(env.baseline_action())
        imu = env.data.site_xpos[env.robot.imu_site]
        assert abs(imu[2] - env.terrain.height(imu[None, :2])[0] - flat_height) < 0.03
    assert len(set(np.round(offsets, 9))) == 12 and np.ptp(offsets) > spread
    plain = gym.make("TulipWalk-v1", command=(0.0, 0.0, 0.0), terrain="rough",
                     terrain_params={"amplitude": 0.015, "seed": 3}).unwrapped
    for seed in (0, 1):
        plain.reset(seed=seed)
        assert np.all(plain.data.qpos[plain.robot.root_qpos_adr:plain.robot.root_qpos_adr + 2] == 0.0)


@pytest.mark.parametrize("terrain", [LANES, SPREAD], ids=["lanes", "spread"])
def test_vector_env_draws_the_same_lanes_bitwise(terrain: dict) -> None:
    vec = gym.make_vec("TulipWalk-v1", num_envs=3, vectorization_mode="vector_entry_point", nthread=2,
                       command=(0.3, 0.0, 0.0), **terrain)
    singles = [gym.make("TulipWalk-v1", command=(0.3, 0.0, 0.0), **terrain) for _ in range(3)]
    obs_v, _ = vec.reset(seed=11)
    assert np.array_equal(obs_v, np.stack([e.reset(seed=11 + i)[0] for i, e in enumerate(singles)]))
    root = singles[0].unwrapped.robot.root_qpos_adr
    np.testing.assert_array_equal(vec.unwrapped.frame.qpos[:, root:root + 2],
                                  np.stack([e.unwrapped.data.qpos[root:root + 2] for e in singles]))
    for _ in range(30):
        obs_v, rew_v, *_ = vec.step(np.zeros((3, 12), np.float32))
        out = [e.step(np.zeros(12, np.float32)) for e in singles]
        assert np.array_equal(obs_v, np.stack([o[0] for o in out]))
        assert np.array_equal(rew_v, np.array([o[1] for o in out]))
    vec.close()


CURRICULUM = dict(terrain="rough", terrain_params={"amplitude": 0.015, "seed": 3, "lanes": 4, "half_width": 6.0},
                  terrain_curriculum=True, command=(0.0, 0.0, 0.0), episode_time=2.0)


def test_next_level_moves_up_after_a_survived_episode_and_down_after_a_fall() -> None:
    t = Terrain("rough", lanes=4, half_width=6.0)
    level = np.array([0, 0, 1, 3, 3, 2])
    fell = np.array([True, False, True, False, True, False])
    survived = np.array([False, True, False, True, False, False])
    np.testing.assert_array_equal(t.next_level(level, fell, survived), [0, 1, 0, 3, 2, 2])


def test_terrain_curriculum_starts_each_episode_in_the_lane_it_earned() -> None:
    """Episodes of 2 s, the gait controller stepping in place: the first starts on the flat lane;
    each next one starts one lane up after an episode that ran its 2 s and one lane down after
    a fall (both read from MuJoCo: the torso's height above the ground and its tilt), never below the flat
    lane (a fall there, forced by a 300 N shove, keeps it); ``info["terrain_level"]`` is the
    episode's lane."""
    env = gym.make("TulipWalk-v1", **CURRICULUM).unwrapped
    centers, root = env.terrain.lane_centers, env.robot.root_qpos_adr
    expected, outcomes = 0, []
    for episode in range(5):
        env.reset(seed=episode)
        assert env.data.qpos[root] == 0.0 and env.data.qpos[root + 1] == centers[expected], episode
        shove = episode == 4
        for k in range(env.max_episode_steps):
            if shove:
                env.data.xfrc_applied[env.robot.torso_id, 0] = 300.0
            _, _, terminated, truncated, info = env.step(env.baseline_action())
            assert info["terrain_level"] == expected
            if terminated or truncated:
                break
        env.data.xfrc_applied[:] = 0.0
        imu = env.data.site_xpos[env.robot.imu_site]
        height = imu[2] - env.terrain.height(imu[None, :2])[0]
        tilt = np.arccos(np.clip(env.data.site_xmat[env.robot.imu_site][8], -1.0, 1.0))
        down = bool(audit.fallen_state(np.array([height]), np.array([tilt]))[0])
        assert terminated == down and truncated == (k == env.max_episode_steps - 1 and not down)
        outcomes.append("fell" if terminated else "ran")
        expected = max(expected - 1, 0) if terminated else min(expected + 1, 3)
    assert "ran" in outcomes and "fell" in outcomes, outcomes
    with pytest.raises(ValueError, match="terrain_curriculum"):
        gym.make("TulipWalk-v1", terrain="rough", terrain_curriculum=True)
    with pytest.raises(TypeError, match="terrain_curriculum"):
        gym.make("TulipWalk-v1", **{**CURRICULUM, "terrain_curriculum": "yes"})
    with pytest.raises(ValueError, match="start lanes"):
        env.terrain.start_xy(np.array([[0.3]]), lane=np.array([4]))


def test_terrain_init_level_spreads_the_first_episodes_over_the_lower_lanes() -> None:
    """``terrain_init_level=2``: each env's first episode starts on the centre line of a lane
    from 0 to 2 (read from the root position MuJoCo starts it at), drawn per env, so 24 envs
    of other seeds start in each of the three and never in lane 3; a later ``reset(seed=...)``
    of the same env draws no new lane (it keeps the one its episodes reached). Without the
    curriculum, outside the lanes or not a whole number, it is refused, naming the argument."""
    kw = {**CURRICULUM, "terrain_init_level": 2}
    first = []
    for seed in range(24):
        env = gym.make("TulipWalk-v1", **kw).unwrapped
        env.reset(seed=seed)
        centers, root = env.terrain.lane_centers, env.robot.root_qpos_adr
        lane = int(np.flatnonzero(np.isclose(centers, env.data.qpos[root + 1]))[0])
        first.append(lane)
        if seed == 0:  # the next reset, reseeded, starts where the first episode left the level
            env.reset(seed=1000)
            assert env.data.qpos[root + 1] == centers[lane]
    assert set(first) == {0, 1, 2}, first
    with pytest.raises(ValueError, match="terrain_init_level.*terrain_curriculum"):
        gym.make("TulipWalk-v1", **{**kw, "terrain_curriculum": False})
    with pytest.raises(ValueError, match="terrain_init_level must be a lane, 0 to 3"):
        gym.make("TulipWalk-v1", **{**kw, "terrain_init_level": 4})
    with pytest.raises(TypeError, match="terrain_init_level"):
        gym.make("TulipWalk-v1", **{**kw, "terrain_init_level": True})


def test_curriculum_outcome_demotes_only_early_falls() -> None:
    """Of four ended episodes of at most 100 steps with ``demote_fraction`` 0.5: a fall at step 30
    demotes, one at step 70 keeps the lane, a run to the limit promotes, a fall on the last step
    neither promotes nor demotes; with 1.0 every fall demotes."""
    from tulip_gym.envs.kernels import curriculum_outcome
    terminated = np.array([True, True, False, True])
    truncated = np.array([False, False, True, True])
    steps = np.array([30, 70, 100, 100])
    fell, survived = curriculum_outcome(terminated, truncated, steps, 100, 0.5)
    np.testing.assert_array_equal(fell, [True, False, False, False])
    np.testing.assert_array_equal(survived, [False, False, True, False])
    fell, _ = curriculum_outcome(terminated, truncated, steps, 100, 1.0)
    np.testing.assert_array_equal(fell, [True, True, False, True])


def test_terrain_demote_fraction_keeps_the_lane_after_a_late_fall() -> None:
    """``terrain_demote_fraction=0.5``, episodes of 2 s stepping in place: the first runs its 2 s
    (lane 0 -> 1); the second is shoved over (300 N) from 1.2 s on and falls after half its time,
    so the third starts in lane 1 again; the third is shoved from its start, falls early, and
    the fourth starts on the flat lane (lanes read from the root's start position in MuJoCo)."""
    env = gym.make("TulipWalk-v1", **{**CURRICULUM, "terrain_demote_fraction": 0.5}).unwrapped
    centers, root = env.terrain.lane_centers, env.robot.root_qpos_adr
    lanes, fall_steps = [], []
    for episode, shove_from in enumerate([None, 60, 0, None]):
        env.reset(seed=episode)
        lanes.append(int(np.flatnonzero(np.isclose(centers, env.data.qpos[root + 1]))[0]))
        for k in range(env.max_episode_steps):
            if shove_from is not None and k >= shove_from:
                env.data.xfrc_applied[env.robot.torso_id, 0] = 300.0
            _, _, terminated, truncated, _ = env.step(env.baseline_action())
            if terminated or truncated:
                break
        env.data.xfrc_applied[:] = 0.0
        fall_steps.append(k + 1 if terminated else None)
    assert fall_steps[0] is None and fall_steps[1] > 50 and fall_steps[2] <= 50, fall_steps
    assert lanes == [0, 1, 1, 0], (lanes, fall_steps)
    with pytest.raises(ValueError, match="terrain_demote_fraction.*terrain_curriculum"):
        gym.make("TulipWalk-v1", terrain_demote_fraction=0.5)
    with pytest.raises(ValueError, match=r"terrain_demote_fraction must be in \(0, 1\]"):
        gym.make("TulipWalk-v1", **{**CURRICULUM, "terrain_demote_fraction": 0.0})


@pytest.mark.parametrize("extra", [{"terrain_init_level": 0},
                                   {"terrain_init_level": 3, "terrain_demote_fraction": 0.5,
                                    "push_force": 300.0, "push_interval": (0.05, 0.6)}])
def test_vector_env_runs_the_terrain_curriculum_as_the_single_envs(extra: dict) -> None:
    """The vector env's rows move between lanes as single envs do (their own resets after each
    ended episode; with ``terrain_init_level`` each row's first lane drawn as the single env
    seeded ``seed + i`` draws it; with ``terrain_demote_fraction`` and hard pushes, falls early
    and late): the same observations and root positions, bit for bit, over several episodes of
    1 s."""
    kw = {**CURRICULUM, "episode_time": 1.0, **extra}
    vec = gym.make_vec("TulipWalk-v1", num_envs=3, vectorization_mode="vector_entry_point", nthread=2, **kw)
    singles = [gym.make("TulipWalk-v1", **kw) for _ in range(3)]
    obs_v, _ = vec.reset(seed=21)
    obs_s = [e.reset(seed=21 + i)[0] for i, e in enumerate(singles)]
    assert np.array_equal(obs_v, np.stack(obs_s))
    levels, falls = set(), set()
    for _ in range(160):
        obs_v, _, _, _, info_v = vec.step(np.zeros((3, 12), np.float32))
        for i, e in enumerate(singles):
            o, _, te, tr, info = e.step(np.zeros(12, np.float32))
            row = info_v["final_info"] if te or tr else info_v  # Gymnasium's vector info: an ended row's is final
            assert row["_terrain_level"][i] and info["terrain_level"] == row["terrain_level"][i]
            levels.add(info["terrain_level"])
            if te:  # early (demoting) or late (keeping the lane) under the demote fraction
                falls.add(info["episode_metrics"]["duration"] <= 0.5 * kw["episode_time"])
            obs_s[i] = e.reset()[0] if te or tr else o
        assert np.array_equal(obs_v, np.stack(obs_s))
    assert len(levels) >= 2  # the rows did move between lanes
    if "terrain_demote_fraction" in extra:
        assert falls == {True, False}, falls
    vec.close()
