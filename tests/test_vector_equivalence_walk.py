"""TulipWalk-v0's vector env is the single env N times: env i of ``reset(seed=s)`` equals the
single env reset with ``s + i``, bit for bit, over whole episodes with resets (falls and
truncations), per-episode speed commands, pushes and divergences; the gait controller runs
batched in one and as a batch of one in the other.

The reference is Gymnasium's ``SyncVectorEnv`` over the single envs (autoreset SAME_STEP), as
in ``test_vector_equivalence.py`` (Stand), whose comparison helpers these tests use.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from test_vector_equivalence import assert_same, assert_step_same

import tulip_gym  # noqa: F401
from tulip_gym.robot.perturb import ModelPerturbation


def make_pair(n: int, nthread: int = 2, **kwargs):
    vec = gym.make_vec("TulipWalk-v0", num_envs=n, vectorization_mode="vector_entry_point", nthread=nthread,
                       **kwargs)
    ref = gym.make_vec("TulipWalk-v0", num_envs=n, vectorization_mode="sync",
                       vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP}, **kwargs)
    return vec, ref


@pytest.mark.parametrize("n, kwargs, steps, scale", [
    # speed commands drawn per episode, pushes, short episodes: resets by truncation and falls
    (3, dict(command=((0.2, 0.6), (-0.1, 0.1), (-0.4, 0.4)), push_force=60.0, push_interval=(0.3, 0.6), episode_time=1.0), 200, 0.3),
    # large random residuals: falls (terminations, clamped IK targets) mixed with truncations
    (3, dict(episode_time=2.0, reset_noise_scale=0.05), 200, 1.0),
    # one env, hard pushes
    (1, dict(push_force=150.0, push_interval=(0.2, 0.4), episode_time=0.8), 150, 0.2),
    # absolute actions from scratch
    (3, dict(residual=False, episode_time=0.6), 90, 0.5),
    # a perturbed model (the batch simulates the template's perturbed model)
    (3, dict(perturbation=ModelPerturbation(floor_friction=0.6, body_mass={"torso": 1.15}), episode_time=1.0), 100, 0.3),
    # domain randomization per episode (every field), on the thermal motor model's limits
    (3, dict(randomization=dict(floor_friction=(0.5, 1.2), body_mass=(0.8, 1.25), torso_com_x=(-0.02, 0.02),
                                torso_com_y=(-0.01, 0.01), torso_com_z=(-0.01, 0.01), torque_limit=(0.7, 1.0),
                                kp=(0.7, 1.3), kv=(0.7, 1.3), ankle_stiffness=(0.7, 1.3), joint_damping=(0.5, 2.0)),
             motor_model="thermal", episode_time=1.0), 120, 0.4),
])
def test_walk_vector_env_equals_the_single_envs_over_episodes(n, kwargs, steps, scale) -> None:
    vec, ref = make_pair(n, **kwargs)
    assert_same(vec.reset(seed=7), ref.reset(seed=7), "reset")
    rng = np.random.default_rng(7)
    ended, falls, stances, clamped = 0, 0, set(), 0
    for k in range(steps):
        a = (rng.uniform(-1, 1, (n, 12)) * scale).astype(np.float32)
        r1, r2 = vec.step(a), ref.step(a)
        assert_step_same(r1, r2, k)
        done = r1[2] | r1[3]
        ended += int(done.sum())
        falls += int(r1[2].sum())
        info = r1[4]
        if "stance" in info:
            stances |= set(info["stance"][info["_stance"]].tolist())
            clamped += int(info["ik_clamped"].sum())
    assert ended >= 2 * n  # several resets per env were compared
    if scale == 1.0:
        assert falls > 0
    assert 1 in stances  # walking, not only standing
    if kwargs["episode_time"] >= 1.0:
        assert -1 in stances  # both feet were the stance foot
    vec.close()
    ref.close()


def test_walk_partial_resets_seed_lists_and_thread_counts() -> None:
    """A seed list, a reset of some envs (``reset_mask``) mid-episode, 2 threads vs 1."""
    n, kw = 3, dict(command=((0.3, 0.5), (-0.05, 0.05), (-0.3, 0.3)), episode_time=0.8, push_force=30.0, push_interval=(0.3, 0.5))
    vec, ref = make_pair(n, **kw)
    one, _ = make_pair(n, nthread=1, **kw)
    seeds = [11, 4, 0]
    out = [env.reset(seed=seeds) for env in (vec, ref, one)]
    assert_same(out[0], out[1], "reset")
    rng = np.random.default_rng(1)
    for k in range(90):
        if k == 30:
            mask = np.array([False, True, False])
            out = [env.reset(seed=[None, 9, None], options={"reset_mask": mask.copy()}) for env in (vec, ref, one)]
            assert_same(out[0], out[1], "partial reset")
            assert_same(out[0], out[2], "partial reset, 1 thread")
        a = rng.uniform(-0.3, 0.3, (n, 12)).astype(np.float32)
        r1, r2, r3 = vec.step(a), ref.step(a), one.step(a)
        assert_step_same(r1, r2, k)
        assert_same(r1, r3, f"step {k}: 2 threads vs 1")


def test_walk_divergence_ends_the_same_episode() -> None:
    n = 3
    vec, ref = make_pair(n, command=((0.3, 0.5), (-0.05, 0.05), (-0.3, 0.3)))
    vec.reset(seed=2)
    ref.reset(seed=2)
    zero = np.zeros((n, 12), np.float32)
    for k in range(25):
        if k == 20:  # break env 2 from outside, in both
            vec.unwrapped.batch.bind("qvel")[2, 0] = 1e12
            ref.envs[2].unwrapped.data.qvel[0] = 1e12
        with warnings.catch_warnings(record=True):
            warnings.simplefilter("always")
            r1, r2 = vec.step(zero), ref.step(zero)
        assert_step_same(r1, r2, k)
        if k == 20:
            assert r1[2].tolist() == [False, False, True]
            metrics = r1[4]["final_info"]["episode_metrics"]
            assert metrics["diverged"][2] == 1.0 and metrics["fall"][2] == 1.0


@pytest.mark.slow
def test_walk_vector_env_equals_the_single_envs_over_full_episodes() -> None:
    """The baseline walking whole 20 s episodes (a command per episode: forward, lateral and
    turning) and into the next one: long enough for any last-bit difference to grow into a
    visible one."""
    n = 3
    vec, ref = make_pair(n, command=((0.2, 0.35), (-0.05, 0.05), (-0.3, 0.3)))
    assert_same(vec.reset(seed=21), ref.reset(seed=21), "reset")
    zero = np.zeros((n, 12), np.float32)
    truncated = 0
    for k in range(vec.unwrapped.max_episode_steps + 50):
        r1, r2 = vec.step(zero), ref.step(zero)
        assert_step_same(r1, r2, k)
        truncated += int(r1[3].sum())
    assert truncated == n  # every env walked its whole episode
