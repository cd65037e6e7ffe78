"""Domain randomization (``randomization=``): off is the nominal model bit for bit; the draws
are per seed, within their ranges, written into the single env's model and the vector env's
batch rows from the nominal values (no compounding), composed with the thermal torque limit
and the get-up task's gains; bad ranges are refused; the mass the physics sees follows."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import tulip_gym  # noqa: F401
from tulip_gym.envs.randomization import DomainRandomization
from tulip_gym.robot import params as P

RANGES = dict(floor_friction=(0.5, 1.2), body_mass=(0.8, 1.25), torso_com_x=(-0.02, 0.02),
              torso_com_y=(-0.01, 0.01), torso_com_z=(-0.015, 0.0), torque_limit=(0.8, 1.0), kp=(0.7, 1.3),
              kv=(0.6, 1.4), ankle_stiffness=(0.7, 1.3), joint_damping=(0.5, 2.0))

#: every model field a randomization may touch, compared for "off is nominal"
FIELDS = ("geom_friction", "geom_priority", "body_mass", "body_inertia", "body_ipos", "body_subtreemass",
          "jnt_stiffness", "dof_damping", "actuator_biasprm", "actuator_gainprm", "actuator_forcerange",
          "dof_invweight0", "body_invweight0")


def _walk(**kw):
    return gym.make("TulipWalk-v0", episode_time=1.0, **kw).unwrapped


def _nominal():
    env = _walk()
    env.reset(seed=0)
    return env


def _expected(nom, draws):
    """What the randomized model's fields must hold, from a nominal env's model and the draws."""
    m, r = nom.model, nom.robot
    floor = m.geom("floor").id
    friction = m.geom_friction.copy()
    friction[floor] *= draws["floor_friction"][0]
    ipos = m.body_ipos.copy()
    ipos[r.torso_id] += [draws["torso_com_x"][0], draws["torso_com_y"][0], draws["torso_com_z"][0]]
    stiff = m.jnt_stiffness.copy()
    for k, side in enumerate(P.SIDES):
        stiff[m.joint(f"{side}_ankle_x").id] *= draws["ankle_stiffness"][k]
    damping = m.dof_damping.copy()
    for k, name in enumerate(P.JOINT_NAMES):
        damping[m.joint(name).dofadr[0]] *= draws["joint_damping"][k]
    act = r.actuator_ids
    return dict(geom_friction=friction, body_mass=m.body_mass * np.r_[1.0, draws["body_mass"]],
                body_inertia=m.body_inertia * np.r_[1.0, draws["body_mass"]][:, None], body_ipos=ipos,
                jnt_stiffness=stiff, dof_damping=damping,
                kp=-m.actuator_biasprm[act, 1] * draws["kp"], kv=-m.actuator_biasprm[act, 2] * draws["kv"],
                limit=m.actuator_forcerange[act, 1] * draws["torque_limit"])


def _assert_model(model, robot, exp) -> None:
    for name in ("geom_friction", "body_mass", "body_inertia", "body_ipos", "jnt_stiffness", "dof_damping"):
        np.testing.assert_allclose(getattr(model, name), exp[name], rtol=1e-12, atol=1e-15, err_msg=name)
    act = robot.actuator_ids
    np.testing.assert_allclose(-model.actuator_biasprm[act, 1], exp["kp"], rtol=1e-12)
    np.testing.assert_allclose(-model.actuator_biasprm[act, 2], exp["kv"], rtol=1e-12)
    np.testing.assert_allclose(model.actuator_forcerange[act, 1], exp["limit"], rtol=1e-12)
    np.testing.assert_allclose(model.actuator_forcerange[act, 0], -exp["limit"], rtol=1e-12)


@pytest.mark.parametrize("off", [None, False, DomainRandomization(), {}])
def test_off_is_the_nominal_model_bit_for_bit(off) -> None:
    ref, env = _walk(), _walk(randomization=off)
    assert env.randomizer is None
    rng = np.random.default_rng(0)
    for episode in range(2):
        o1, _ = ref.reset(seed=episode)
        o2, _ = env.reset(seed=episode)
        assert np.array_equal(o1, o2)
        for name in FIELDS:
            assert np.array_equal(getattr(ref.model, name), getattr(env.model, name)), name
        for _ in range(15):
            a = rng.uniform(-0.3, 0.3, 12).astype(np.float32)
            s1, s2 = ref.step(a), env.step(a)
            assert np.array_equal(s1[0], s2[0]) and s1[1] == s2[1]
    assert env.randomization_draws is None


def test_draws_in_range_per_seed_and_written_into_the_model() -> None:
    env, nom = _walk(randomization=RANGES), _nominal()
    seen = []
    for seed in (0, 1, 0):
        env.reset(seed=seed)
        d = env.randomization_draws
        sizes = {"floor_friction": 1, "body_mass": env.model.nbody - 1, "torque_limit": 12, "kp": 12, "kv": 12,
                 "ankle_stiffness": 2, "joint_damping": 14, "torso_com_x": 1, "torso_com_y": 1, "torso_com_z": 1}
        assert {k: v.shape for k, v in d.items()} == {k: (n,) for k, n in sizes.items()}
        for name, (lo, hi) in RANGES.items():
            assert np.all((d[name] >= lo) & (d[name] <= hi)), name
        _assert_model(env.model, env.robot, _expected(nom, d))
        seen.append(d)
    for name in RANGES:
        assert np.array_equal(seen[0][name], seen[2][name]), name  # same seed, same draws
        assert not np.array_equal(seen[0][name], seen[1][name]), name  # another seed, others
    assert env.model.geom_priority[env.model.geom("floor").id] > nom.model.geom_priority.max()


def test_no_compounding_over_resets_and_other_draws_unchanged() -> None:
    """Three resets without seeds: each episode's model is the nominal one times its own draws;
    the start state, pushes and command drawn before are those of the unrandomized env."""
    env, nom, plain = _walk(randomization=RANGES), _nominal(), _walk()
    o_plain, _ = plain.reset(seed=3)
    o_env, _ = env.reset(seed=3)
    np.testing.assert_array_equal(env.data.qpos, plain.data.qpos)  # same reset noise
    for _ in range(3):
        _assert_model(env.model, env.robot, _expected(nom, env.randomization_draws))
        env.step(np.zeros(12, dtype=np.float32))
        env.reset()


def test_bad_ranges_name_the_field() -> None:
    with pytest.raises(ValueError, match="kp: lo > hi"):
        DomainRandomization(kp=(1.2, 0.8))
    with pytest.raises(ValueError, match="body_mass is a scale factor"):
        DomainRandomization(body_mass=(0.0, 1.0))
    with pytest.raises(ValueError, match="joint_damping is a scale factor"):
        DomainRandomization(joint_damping=(-1.0, 1.0))
    with pytest.raises(ValueError, match="torso_com_x must be a"):
        DomainRandomization(torso_com_x=0.01)
    with pytest.raises(ValueError, match="floor_friction must be finite"):
        DomainRandomization(floor_friction=(0.5, float("inf")))
    with pytest.raises(ValueError, match=r"unknown DomainRandomization fields \['latency'\]"):
        _walk(randomization={"latency": (0.0, 0.02)})
    with pytest.raises(TypeError, match="randomization must be a DomainRandomization"):
        _walk(randomization=True)
    assert DomainRandomization(torso_com_z=(-0.01, 0.01)).torso_com_z == (-0.01, 0.01)  # offsets may be < 0


def test_heavier_torso_is_the_robot_mass_the_physics_sees() -> None:
    """The robot's total mass (mj_setConst's subtree mass of the root body) is the nominal
    masses times their draws; standing still, the floor carries that weight."""
    env, nom = _walk(randomization=dict(body_mass=(1.3, 1.6)), reset_noise_scale=0.0), _nominal()
    env.reset(seed=5)
    scale = env.randomization_draws["body_mass"]
    total = float(np.sum(nom.model.body_mass[1:] * scale))
    torso = env.robot.torso_id
    assert env.model.body_subtreemass[torso] == pytest.approx(total, rel=1e-12)
    assert total > 1.25 * nom.model.body_subtreemass[torso]
    import mujoco

    stand = gym.make("TulipStand-v0", randomization=dict(body_mass=(1.3, 1.6)), reset_noise_scale=0.0).unwrapped
    stand.reset(seed=5)
    for _ in range(50):  # 1 s: settled
        stand.step(np.zeros(12, dtype=np.float32))
    m, d = stand.model, stand.data
    normal = 0.0
    force = np.zeros(6)
    for i in range(d.ncon):
        mujoco.mj_contactForce(m, d, i, force)
        normal += force[0]  # the contact frame's x axis is the normal
    expected = float(np.sum(gym.make("TulipStand-v0").unwrapped.model.body_mass[1:]
                            * stand.randomization_draws["body_mass"])) * P.GRAVITY.value
    assert normal == pytest.approx(expected, rel=0.03)


def test_thermal_limit_and_getup_gains_are_scaled_not_replaced() -> None:
    """Under the thermal motor model the limit of every step is the nominal env's times the
    draw; the get-up task's gains per state are its gains times the kp, kv draws."""
    rand = dict(torque_limit=(0.6, 0.9))
    plain, env = (gym.make("TulipWalk-v0", motor_model="thermal", **kw).unwrapped for kw in ({}, dict(randomization=rand)))
    plain.reset(seed=2)
    env.reset(seed=2)
    scale = env.randomization_draws["torque_limit"]
    assert plain.servo_torque_limit.max() > env.kernel.continuous_limit.max()  # thermal: the peak
    np.testing.assert_allclose(env.servo_torque_limit, plain.servo_torque_limit * scale, rtol=1e-12)
    plain.step(np.zeros(12, dtype=np.float32))
    env.step(np.zeros(12, dtype=np.float32))
    np.testing.assert_allclose(env.servo_torque_limit, plain.servo_torque_limit * scale, rtol=1e-12)

    getup = gym.make("TulipGetUp-v0", randomization=dict(kp=(0.7, 0.9), kv=(1.1, 1.3))).unwrapped
    getup.reset(seed=4)
    d = getup.randomization_draws
    act = getup.robot.actuator_ids
    for _ in range(60):  # the routine changes states (and gains) within its first seconds
        gains = getup.servos.gains
        np.testing.assert_allclose(-getup.model.actuator_biasprm[act, 1], gains.kp * d["kp"], rtol=1e-12)
        np.testing.assert_allclose(-getup.model.actuator_biasprm[act, 2], gains.kv * d["kv"], rtol=1e-12)
        np.testing.assert_array_equal(getup.model.actuator_gainprm[act, 0], gains.ki)
        getup.step(np.zeros(getup.action_space.shape, dtype=np.float32))


def test_vector_env_rows_hold_each_envs_draws() -> None:
    """Env i of the vector env draws what the single env seeded s + i draws, and its batch row
    holds that model (the per-simulation fields)."""
    n, seed = 3, 11
    vec = gym.make_vec("TulipWalk-v0", num_envs=n, vectorization_mode="vector_entry_point", nthread=1,
                       randomization=RANGES, episode_time=1.0)
    vec.reset(seed=seed)
    u, nom = vec.unwrapped, _nominal()
    draws = u.randomization_draws
    b = u.batch
    act = u.template.robot.actuator_ids
    for i in range(n):
        single = _walk(randomization=RANGES)
        single.reset(seed=seed + i)
        mine = {k: v[i] for k, v in draws.items()}
        for name, value in single.randomization_draws.items():
            assert np.array_equal(mine[name], value), name
        exp = _expected(nom, mine)
        for name in ("geom_friction", "body_mass", "body_inertia", "body_ipos", "jnt_stiffness", "dof_damping"):
            np.testing.assert_array_equal(b.expanded(name)[i], getattr(single.model, name), err_msg=name)
            np.testing.assert_allclose(b.expanded(name)[i], exp[name], rtol=1e-12, atol=1e-15, err_msg=name)
        np.testing.assert_array_equal(b.expanded("body_subtreemass")[i], single.model.body_subtreemass)
        np.testing.assert_allclose(-b.expanded("actuator_biasprm")[i, act, 1], exp["kp"], rtol=1e-12)
        np.testing.assert_allclose(b.expanded("actuator_forcerange")[i, act, 1], exp["limit"], rtol=1e-12)
    vec.close()


def test_randomization_scales_the_perturbed_model() -> None:
    """With ``perturbation=`` the nominal values are the perturbed model's."""
    from tulip_gym.robot.perturb import ModelPerturbation

    pert = ModelPerturbation(body_mass={"torso": 1.15})
    nom = _walk(perturbation=pert)
    env = _walk(perturbation=pert, randomization=dict(body_mass=(0.9, 1.1)))
    for seed in (0, 1):
        env.reset(seed=seed)
        np.testing.assert_allclose(env.model.body_mass[1:], nom.model.body_mass[1:] * env.randomization_draws["body_mass"],
                                   rtol=1e-12)


def test_walk_distance_starts_from_the_randomized_model() -> None:
    """The walk task's start COM is read after the episode's masses are drawn: an episode's
    distance does not depend on the episode before it (the model it left behind)."""

    kw = {"randomization": {"body_mass": (0.85, 1.15)}}

    def distance(env, seed: int) -> float:
        env.reset(seed=seed)
        for _ in range(5):
            env.step(env.unwrapped.baseline_action())
        return float(env.unwrapped.episode_metrics()["distance"])

    used, fresh = gym.make("TulipWalk-v1", **kw), gym.make("TulipWalk-v1", **kw)
    distance(used, 7)
    assert distance(used, 8) == distance(fresh, 8)
