"""The vector env is the single env N times: env i of ``reset(seed=s)`` equals the single env
reset with ``s + i``, bit for bit, over whole episodes with resets, pushes and divergences.

The reference is Gymnasium's own ``SyncVectorEnv`` over the single envs with the same
autoreset mode (SAME_STEP), so observations, rewards, terminations, truncations and the whole
info (keys, masks, dtypes, ``final_obs``, ``final_info``, episode metrics) are compared as
Gymnasium builds them from the single envs.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import tulip_gym  # noqa: F401


def assert_same(a, b, path: str = "") -> None:
    """Equal bit for bit: same keys, dtypes, shapes and values (NaN equal to NaN)."""
    if isinstance(a, dict) or isinstance(b, dict):
        assert isinstance(a, dict) and isinstance(b, dict), path
        assert set(a) == set(b), f"{path}: keys differ: {sorted(set(a) ^ set(b))}"
        for key in a:
            assert_same(a[key], b[key], f"{path}.{key}")
        return
    if isinstance(a, tuple):  # (obs, info), (obs, reward, ...)
        assert isinstance(b, tuple) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{path}[{i}]")
        return
    a, b = np.asarray(a), np.asarray(b)
    assert (a.dtype, a.shape) == (b.dtype, b.shape), f"{path}: {a.dtype}{a.shape} vs {b.dtype}{b.shape}"
    if a.dtype == object:
        for i, (x, y) in enumerate(zip(a, b)):
            if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
                assert_same(x, y, f"{path}[{i}]")
            else:
                assert x == y, f"{path}[{i}]: {x!r} vs {y!r}"
    else:
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), f"{path}: {a} vs {b}"


def make_pair(n: int, nthread: int = 2, env_id: str = "TulipStand-v0", **kwargs):
    """The vector env of ``env_id`` and Gymnasium's SyncVectorEnv (SAME_STEP) over its single envs."""
    vec = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", nthread=nthread,
                       **kwargs)
    ref = gym.make_vec(env_id, num_envs=n, vectorization_mode="sync",
                       vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP}, **kwargs)
    return vec, ref


def assert_step_same(r1, r2, k: int) -> None:
    for name, x, y in zip(("obs", "reward", "terminated", "truncated", "info"), r1, r2):
        assert_same(x, y, f"step {k} {name}")


@pytest.mark.parametrize("kwargs, steps, scale", [
    # pushes: several push cycles per episode, episodes cut short to get resets
    (dict(push_force=40.0, push_interval=(0.3, 0.6), push_duration=0.1, episode_time=1.0), 250, 0.6),
    # large random actions: falls (terminations) mixed with truncations
    (dict(episode_time=2.0, reset_noise_scale=0.05), 250, 1.0),
    # absolute actions from scratch, hard pushes
    (dict(residual=False, push_force=300.0, push_interval=(0.2, 0.3), episode_time=0.6), 150, 1.0),
    # the thermal motor model: peak torques, per-simulation torque limits
    (dict(motor_model="thermal", episode_time=2.0, reset_noise_scale=0.05), 250, 1.0),
])
def test_vector_env_equals_the_single_envs_over_episodes(kwargs, steps, scale) -> None:
    n = 5
    vec, ref = make_pair(n, **kwargs)
    assert_same(vec.reset(seed=3), ref.reset(seed=3), "reset")
    rng = np.random.default_rng(3)
    ended = 0
    for k in range(steps):
        a = (rng.uniform(-1, 1, (n, 12)) * scale).astype(np.float32)
        r1, r2 = vec.step(a), ref.step(a)
        assert_step_same(r1, r2, k)
        ended += int(np.sum(r1[2] | r1[3]))
    assert ended >= 2 * n  # several resets per env were compared
    vec.close()
    ref.close()


def test_thermal_fallback_per_env_equals_the_single_envs() -> None:
    """Envs 1 and 3 start hot (windings at their maximum): their torque limits fall back to
    the continuous ones while the others run at the peak, per simulation, as the single envs."""
    n = 4
    vec, ref = make_pair(n, motor_model="thermal", episode_time=0.4)
    assert_same(vec.reset(seed=7), ref.reset(seed=7), "reset")
    hot_w, hot_h = 125.0, 120.0  # the winding loses 5 K / R_th1 to the housing, less than the peak heats
    hot = [1, 3]
    vec.unwrapped.core.winding_temp[hot] = hot_w
    vec.unwrapped.core.housing_temp[hot] = hot_h
    for i in hot:
        ref.envs[i].unwrapped._core.winding_temp[0] = hot_w
        ref.envs[i].unwrapped._core.housing_temp[0] = hot_h
    rng = np.random.default_rng(7)
    ratios = []
    for k in range(40):
        a = rng.uniform(-1, 1, (n, 12)).astype(np.float32)
        r1, r2 = vec.step(a), ref.step(a)
        assert_step_same(r1, r2, k)
        if k == 0:
            ratios = r1[4]["peak_torque_ratio"]
    assert ratios[0] > 1.0 and ratios[2] > 1.0 and ratios[1] <= 1.0 and ratios[3] <= 1.0
    np.testing.assert_array_equal(vec.unwrapped.winding_temp[0], ref.envs[0].unwrapped.winding_temp)
    vec.close()
    ref.close()


def test_seeds_per_env_partial_resets_and_thread_counts() -> None:
    """A seed list, a reset of some envs (``reset_mask``), and 1 vs 2 threads."""
    n = 4
    vec, ref = make_pair(n, push_force=20.0, push_interval=(0.3, 0.5), episode_time=0.4)
    one, _ = make_pair(n, nthread=1, push_force=20.0, push_interval=(0.3, 0.5), episode_time=0.4)
    seeds = [11, None, 5, 0]
    for env in (vec, ref, one):
        env.reset(seed=seeds)
    rng = np.random.default_rng(0)
    for k in range(60):
        a = rng.uniform(-0.5, 0.5, (n, 12)).astype(np.float32)
        r1, r2, r3 = vec.step(a), ref.step(a), one.step(a)
        if k in (0, 1):  # env 1 drew a random seed: compare the seeded envs only, until reset
            for x, y, z in zip(r1[:4], r2[:4], r3[:4]):
                assert_same(np.asarray(x)[[0, 2, 3]], np.asarray(y)[[0, 2, 3]], f"step {k}")
                assert_same(np.asarray(x)[[0, 2, 3]], np.asarray(z)[[0, 2, 3]], f"step {k}: 2 threads vs 1")
        if k == 1:
            mask = np.array([True, True, False, False])
            out = [env.reset(seed=[2, 3, None, None], options={"reset_mask": mask.copy()})
                   for env in (vec, ref, one)]
            assert_same(out[0], out[1], "partial reset")
            assert_same(out[0], out[2], "partial reset, 1 thread")
        if k > 1:
            assert_step_same(r1, r2, k)
            assert_same(r1, r3, f"step {k}: 2 threads vs 1")
    assert out[0][0].shape == (n, vec.single_observation_space.shape[0])


@pytest.mark.parametrize("how", ["qvel", "force"])
def test_divergence_ends_the_same_episode_with_the_same_cause(how: str) -> None:
    n = 3
    vec, ref = make_pair(n, push_force=30.0, push_interval=(0.2, 0.4))
    vec.reset(seed=5)
    ref.reset(seed=5)
    zero = np.zeros((n, 12), np.float32)
    for k in range(12):
        if k == 8:  # break env 1 from outside, in both
            if how == "qvel":
                vec.unwrapped.batch.bind("qvel")[1, 0] = 1e12
                ref.envs[1].unwrapped.data.qvel[0] = 1e12
            else:
                vec.unwrapped.batch.bind("xfrc_applied")[1, 1, :3] = 1e30
                ref.envs[1].unwrapped.data.xfrc_applied[1, :3] = 1e30
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            r1, r2 = vec.step(zero), ref.step(zero)
        assert_step_same(r1, r2, k)
        if k == 8:
            assert r1[2].tolist() == [False, True, False]
            final = r1[4]["final_info"]
            assert final["diverged"][1] and final["divergence"][1].startswith("mjWARN_BAD")
            assert final["episode_metrics"]["diverged"][1] == 1.0
            assert any("diverged in env 1" in str(w.message) for w in caught)
