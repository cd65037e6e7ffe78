"""TulipGetUp-v0's vector env is the single env N times, bit for bit: env i of
``reset(seed=s)`` equals the single env reset with ``s + i`` (Gymnasium's SyncVectorEnv with
SAME_STEP autoreset as the reference) over whole episodes with resets, with the routine's
pace action, pushes and successes; and the routine's PID gains act per simulation."""

from __future__ import annotations

import contextlib

import gymnasium as gym
import numpy as np
import pytest
from test_vector_equivalence import assert_same, assert_step_same, make_pair

from tulip_gym.control.pid import PidGains
from tulip_gym.robot import params as P

GETUP = "TulipGetUp-v0"
N_JOINTS = len(P.DRIVEN_JOINTS)


def _run(n: int, kwargs: dict, steps: int, actions) -> tuple[int, int, int]:
    """Step the pair ``steps`` times with ``actions(rng, k)``; (episodes ended, successes,
    steps in which the envs' routines were in different states)."""
    vec, ref = make_pair(n, env_id=GETUP, **kwargs)
    assert_same(vec.reset(seed=7), ref.reset(seed=7), "reset")
    rng = np.random.default_rng(7)
    ended = succeeded = mixed = 0
    for k in range(steps):
        a = actions(rng, k).astype(np.float32)
        r1, r2 = vec.step(a), ref.step(a)
        assert_step_same(r1, r2, k)
        done = r1[2] | r1[3]
        ended += int(done.sum())
        info = r1[4]
        if "routine_state" in info:
            mixed += np.unique(info["routine_state"][info["_routine_state"]]).size > 1
        if done.any():
            succeeded += int(np.nansum(r1[4]["final_info"]["episode_metrics"]["success"][done]))
    vec.close()
    ref.close()
    return ended, succeeded, mixed


@pytest.mark.parametrize("n", [1, 3])
def test_random_actions_with_pace_and_pushes(n: int) -> None:
    """Random joint and pace actions, the routine's clock running at varying rates, pushes,
    short episodes (truncations: NaN time_to_stand, several resets per env)."""
    kwargs = dict(tempo_range=(0.7, 1.5), push_force=30.0, push_interval=(0.3, 0.6), episode_time=2.0,
                  reset_noise_scale=0.05)
    ended, _, _ = _run(n, kwargs, 260, lambda rng, k: rng.uniform(-1, 1, (n, N_JOINTS + 1)) * 0.5)
    assert ended >= 2 * n


def test_domain_randomization_on_the_gains_per_state() -> None:
    """Per-episode randomization (kp, kv scales on top of the routine's gains per state, masses,
    torque limits), drawn by each env from its own generator: the rows equal the single envs."""
    n = 3
    rand = dict(kp=(0.7, 1.3), kv=(0.7, 1.3), body_mass=(0.9, 1.1), torque_limit=(0.8, 1.0),
                joint_damping=(0.5, 2.0))
    ended, _, _ = _run(n, dict(randomization=rand, episode_time=1.5), 160,
                       lambda rng, k: rng.uniform(-1, 1, (n, N_JOINTS)) * 0.3)
    assert ended >= 2 * n


def test_absolute_actions_from_scratch() -> None:
    """residual=False: the routine runs for the observation and the shaping only."""
    n = 3
    ended, _, _ = _run(n, dict(residual=False, episode_time=1.0), 120, lambda rng, k: rng.uniform(-1, 1, (n, N_JOINTS)))
    assert ended >= 2 * n


@pytest.mark.slow
def test_whole_get_ups_with_successes_and_state_changes() -> None:
    """The scripted routine at a fast pace, a different one per env (so the rows change
    state, and gains, at different steps), with small random residuals and pace noise, stands
    up (termination by success, the routine through all its states); the envs that stood
    start over in the same step (SAME_STEP autoreset) while the others go on."""
    n = 3
    pace = 1.0 - 0.15 * np.arange(n)  # routine clock rates 1.6, 1.51, 1.42

    def actions(rng, k):
        a = rng.uniform(-1, 1, (n, N_JOINTS + 1)) * 0.02
        a[:, -1] = pace - rng.uniform(0, 0.05, n)
        return a

    ended, succeeded, mixed = _run(n, dict(tempo_range=(0.7, 1.6)), 680, actions)
    assert succeeded == n and ended == n, (ended, succeeded)
    assert mixed >= 50, mixed  # steps in which the rows were in different states


def test_divergence_ends_the_same_episode() -> None:
    """A simulation broken from outside (huge joint speed) diverges in env 1 only: the task
    state of that row is left as it was (the single env skips its update), the episode ends
    with the same info and metrics, and the row starts over bitwise the single env."""
    n = 3
    vec, ref = make_pair(n, env_id=GETUP, tempo_range=(0.7, 1.4))
    vec.reset(seed=5)
    ref.reset(seed=5)
    rng = np.random.default_rng(5)
    for k in range(30):
        if k == 8:
            vec.unwrapped.batch.bind("qvel")[1, 0] = 1e12
            ref.envs[1].unwrapped.data.qvel[0] = 1e12
        a = rng.uniform(-0.3, 0.3, (n, N_JOINTS + 1)).astype(np.float32)
        with pytest.warns(RuntimeWarning, match="diverged") if k == 8 else contextlib.nullcontext():
            r1, r2 = vec.step(a), ref.step(a)
        assert_step_same(r1, r2, k)
        if k == 8:
            assert r1[2].tolist() == [False, True, False]
            assert r1[4]["final_info"]["episode_metrics"]["diverged"][1] == 1.0
            assert np.isnan(r1[4]["final_info"]["episode_metrics"]["time_to_stand"][1])
    vec.close()
    ref.close()


def test_gains_per_row_act_on_that_row_only() -> None:
    """BatchPhysics.set_gains gives one simulation other PID gains: that row follows a
    single env whose servos have those gains, bit for bit, the others the unchanged ones."""
    n, seed = 3, 2
    vec, ref = make_pair(n, env_id=GETUP)
    vec.reset(seed=seed)
    ref.reset(seed=seed)
    g = ref.envs[1].unwrapped.servos.gains
    other = PidGains(2.0 * g.kp, 0.5 * g.ki, 3.0 * g.kv)
    changed = gym.make(GETUP).unwrapped
    changed.reset(seed=seed + 1)
    changed.servos.set_gains(other)
    vec.unwrapped.physics.set_gains(np.array([False, True, False]), *(np.tile(x, (n, 1)) for x in
                                                                     (other.kp, other.ki, other.kv)))
    ids = changed.robot.actuator_ids
    for name in ("actuator_biasprm", "actuator_gainprm"):
        rows = vec.unwrapped.batch.expanded(name)
        assert_same(rows[1][ids], getattr(changed.model, name)[ids], f"row 1's {name}")
        assert_same(rows[[0, 2]][:, ids], np.stack([getattr(e.unwrapped.model, name)[ids] for e in ref.envs[::2]]),
                    f"rows 0, 2's {name}")
    zero = np.zeros((n, N_JOINTS), np.float32)
    for k in range(25):  # 0.5 s: the routine's first move, no state change (no gain write)
        obs, *_ = vec.step(zero)
        ref_obs, *_ = ref.step(zero)
        one, *_ = changed.step(zero[1])
        assert_same(obs[[0, 2]], ref_obs[[0, 2]], f"step {k}: unchanged rows")
        assert_same(obs[1], one, f"step {k}: row 1 with its own gains")
    assert not np.array_equal(obs[1], ref_obs[1])  # the gains act
    vec.close()
    ref.close()
    changed.close()


@pytest.mark.slow
def test_sb3_adapter_gives_what_dummy_vec_env_gives() -> None:
    """Through the SB3 adapter (infos per env, terminal_observation) as DummyVecEnv over the
    single envs gives it, with the pace entry."""
    from stable_baselines3.common.vec_env import DummyVecEnv
    from test_vector_sb3 import _same_info

    from tulip_gym.vector import SB3VecEnv

    n, kwargs = 3, dict(tempo_range=(0.7, 1.4), episode_time=0.6, push_force=20.0, push_interval=(0.2, 0.4))
    ours = SB3VecEnv(gym.make_vec(GETUP, num_envs=n, vectorization_mode="vector_entry_point", nthread=2, **kwargs))
    ref = DummyVecEnv([lambda: gym.make(GETUP, **kwargs) for _ in range(n)])
    ours.seed(4)
    ref.seed(4)
    assert np.array_equal(ours.reset(), ref.reset())
    rng = np.random.default_rng(4)
    ends = 0
    for k in range(70):
        a = rng.uniform(-1, 1, (n, N_JOINTS + 1)).astype(np.float32)
        (o1, r1, d1, i1), (o2, r2, d2, i2) = ours.step(a), ref.step(a)
        assert np.array_equal(o1, o2) and np.array_equal(r1, r2) and np.array_equal(d1, d2), f"step {k}"
        for i in range(n):
            _same_info(i1[i], i2[i], f"step {k} env {i}")
        ends += int(d1.sum())
    assert ends >= 2 * n
    ours.close()
    ref.close()
