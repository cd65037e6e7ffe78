"""The vector env's API, its batched physics and the array kernels it shares with the single env."""

from __future__ import annotations

import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import tulip_gym  # noqa: F401
from tulip_gym.envs import VECTOR_ENV_IDS
from tulip_gym.envs.rewards import tolerance
from tulip_gym.robot.physics import PhysicsStepper
from tulip_gym.vector import TulipStandVectorEnv
from tulip_gym.vector.physics import BatchPhysics, default_threads


def _vec(n: int = 3, **kwargs) -> gym.vector.VectorEnv:
    return gym.make_vec("TulipStand-v0", num_envs=n, vectorization_mode="vector_entry_point", **kwargs)


def test_registration_spaces_metadata_and_settings() -> None:
    assert {"TulipStand-v0", "TulipGetUp-v0", "TulipWalk-v0"} <= set(VECTOR_ENV_IDS)
    envs = gym.make_vec("TulipStand-v0", num_envs=3)  # the vector entry point is the default mode
    assert isinstance(envs, TulipStandVectorEnv)
    assert envs.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    single = gym.make("TulipStand-v0").unwrapped
    assert envs.single_observation_space == single.observation_space
    assert envs.single_action_space == single.action_space
    assert envs.observation_space.shape == (3, *single.observation_space.shape)
    assert envs.action_space.shape == (3, 12)
    assert envs.nthread == default_threads()
    assert envs.action_names == single.action_names and envs.observation_layout == single.observation_layout
    assert envs.dt == single.dt and envs.max_episode_steps == single.max_episode_steps
    custom = _vec(2, nthread=1, push_force=12.0, w_energy=0.0, episode_time=1.0)
    assert custom.nthread == 1 and custom.template.push_force == 12.0
    assert custom.config.reward_scales["energy"] == 0.0 and custom.max_episode_steps == 50
    with pytest.raises(TypeError):
        _vec(2, no_such_kwarg=1)
    with pytest.raises(ValueError, match="num_envs"):
        TulipStandVectorEnv(0)


def test_step_checks_its_actions_and_needs_a_reset() -> None:
    envs = _vec(2)
    with pytest.raises(RuntimeError, match="reset"):
        envs.step(np.zeros((2, 12)))
    envs.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        envs.step(np.zeros(12))
    bad = np.zeros((2, 12))
    bad[1, 3] = 1.5
    with pytest.raises(ValueError, match="env 1: left_hip_x = 1.5 is outside"):
        envs.step(bad)
    bad[1, 3] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        envs.step(bad)


def test_info_arrays_carry_the_reward_terms_and_masks() -> None:
    envs = _vec(3, episode_time=0.1)  # 5 steps an episode
    envs.reset(seed=1)
    for k in range(5):
        obs, reward, terminated, truncated, info = envs.step(np.zeros((3, 12), np.float32))
    assert truncated.all() and not terminated.any()
    assert set(info) == {"final_obs", "_final_obs", "final_info", "_final_info"}  # all were reset
    final = info["final_info"]
    terms = sum(final[f"reward_{n}"] for n in envs.config.reward_scales)
    np.testing.assert_allclose(terms, reward, rtol=1e-15)
    assert final["episode_metrics"]["duration"].tolist() == pytest.approx([0.1] * 3)
    assert final["_episode_metrics"].all() and all(o.shape == obs.shape[1:] for o in info["final_obs"])
    _, _, _, _, info = envs.step(np.zeros((3, 12), np.float32))
    assert info["_reward_alive"].all() and info["pushes"].dtype == np.int64 and "final_info" not in info


def test_render_draws_each_env() -> None:
    envs = _vec(2, render_mode="rgb_array", width=64, height=48)
    envs.reset(seed=0)
    frames = envs.render()
    assert len(frames) == 2 and frames[0].shape == (48, 64, 3) and frames[0].std() > 0


def test_batch_physics_follows_the_single_env_rule_on_warnings() -> None:
    """A warning that is no divergence (bad control: MuJoCo zeroes the controls and goes on)
    stops the batch's rollout; the step is redone substep by substep so that the row, like
    the single env, runs all its substeps; a bad velocity diverges in both."""
    env = gym.make("TulipStand-v0").unwrapped
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.zeros(12))
    m, r = env.model, env.robot
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    state = np.zeros(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, env.data, state, spec)
    physics = BatchPhysics(m, 3, 2, r, env.frame_skip)
    physics.batch.state[:] = state
    physics.forward()
    physics.batch.bind("ctrl")[1, 0] = np.nan
    physics.batch.bind("qvel")[2, 0] = 1e12
    got = physics.step()
    assert got.divergence == (None, None, "mjWARN_BADQVEL") and got.substeps.tolist() == [10, 10, 0]
    for i in range(3):
        data = mujoco.MjData(m)
        mujoco.mj_setState(m, data, state, spec)
        mujoco.mj_forward(m, data)
        data.ctrl[0] = np.nan if i == 1 else data.ctrl[0]
        data.qvel[0] = 1e12 if i == 2 else data.qvel[0]
        want = PhysicsStepper(m, data, r.actuator_ids, r.torque_limit, env.frame_skip).step()
        assert (want.work[0], want.peak_torque_ratio[0]) == (got.work[i], got.peak_torque_ratio[i])
        assert np.array_equal(data.qpos, physics.batch.bind("qpos")[i])
        assert np.array_equal(data.warning.number, physics.batch.warning[i, :, 1])


def test_lowest_points_is_the_geom_loop_bitwise() -> None:
    env = gym.make("TulipStand-v0").unwrapped
    m, d, r = env.model, env.data, env.robot

    def by_loop() -> float:  # the per-geom definition
        low = math.inf
        for g in r.collision_geoms:
            size, rot, z = m.geom_size[g], d.geom_xmat[g].reshape(3, 3), d.geom_xpos[g, 2]
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE:
                low = min(low, z - size[0])
            elif m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
                low = min(low, z - float(np.abs(rot[2]) @ size))
            else:
                low = min(low, z - float(np.sqrt(((rot[2] * size) ** 2).sum())))
        return low

    rng = np.random.default_rng(0)
    xpos, xmat, want = [], [], []
    for _ in range(200):
        d.qpos[:] = env.init_qpos + rng.normal(size=m.nq)
        d.qpos[3:7] /= np.linalg.norm(d.qpos[3:7])
        mujoco.mj_kinematics(m, d)
        want.append(by_loop())
        assert r.lowest_point(d) == want[-1]
        xpos.append(d.geom_xpos.copy())
        xmat.append(d.geom_xmat.copy())
    assert np.array_equal(r.lowest_points(np.array(xpos), np.array(xmat)), want)


@pytest.mark.parametrize("sigmoid", ["gaussian", "quadratic", "linear"])
@pytest.mark.parametrize("bounds, margin", [((0.0, 1.0), 0.3), ((0.5, math.inf), 0.1), ((0.0, 0.0), 0.0)])
def test_tolerance_array_is_the_formula_within_one_rounding(sigmoid, bounds, margin) -> None:
    """The array form against dm_control's formulas written out with libm per value."""
    def reference(v: float) -> float:
        lo, hi = bounds
        d = lo - v if v < lo else (v - hi if v > hi else 0.0)
        if margin == 0:
            return float(d == 0)
        z = d / margin
        if sigmoid == "gaussian":
            return math.exp(-(z * z) * math.log(1.0 / 0.1))
        return max(0.0, 1.0 - 0.9 * z * z) if sigmoid == "quadratic" else max(0.0, 1.0 - 0.9 * z)

    x = np.random.default_rng(1).uniform(-2, 3, 5000)
    got = tolerance(x, bounds, margin, sigmoid)
    want = np.array([reference(v) for v in x])
    if sigmoid == "gaussian":  # NumPy's exp is not libm's: within one rounding
        np.testing.assert_allclose(got, want, rtol=2.3e-16, atol=0)
    else:
        assert np.array_equal(got, want)
    assert tolerance(float(x[0]), bounds, margin, sigmoid) == got[0]  # one value: a float, the same
