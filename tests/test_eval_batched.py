"""Batch evaluation: many episodes per call in the env's vector env, the results of one env
running them one after the other (``run_episodes`` vs ``run_episode``, ``evaluate``'s modes)."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import tulip_gym
from tulip_gym.envs import VECTOR_ENV_IDS
from tulip_gym.policy import OnnxPolicy, run_episode, run_episodes
from tulip_gym.rl import evaluation as ev
from tulip_gym.rl.errors import ConfigError
from tulip_gym.rl.factory import resolve_vec_env

def same(a, b) -> bool:
    """Episode results equal bit for bit, NaN metrics (a get-up that never stood) included:
    ``repr`` of a float round-trips exactly, and writes NaN as ``nan`` on both sides."""
    return repr(a) == repr(b)


POLICIES = Path(__file__).resolve().parents[1] / "policies"
#: short episodes that end at different steps: pushes knock some envs over, others time out
SHORT = {"episode_time": 1.5, "push_force": 60.0}


def wobble(n_action: int):
    """A fixed policy of ``n_action`` entries, row by row the same for a batch as for one
    observation (so that the two runs must agree bit for bit)."""
    freq = np.arange(n_action, dtype=float)

    def policy(obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs)
        return np.sin(3.0 * obs[..., :1] + freq * obs[..., 1:2]).astype(np.float32)

    return policy


@pytest.mark.parametrize("env_id", VECTOR_ENV_IDS)
@pytest.mark.parametrize("use_policy", [False, True])
def test_run_episodes_is_run_episode_per_env(env_id: str, use_policy: bool) -> None:
    seeds = [7, 3, 12]
    single = gym.make(env_id, **SHORT)
    policy = wobble(len(single.unwrapped.action_names)) if use_policy else None
    envs = gym.make_vec(env_id, num_envs=len(seeds), vectorization_mode="vector_entry_point", nthread=2, **SHORT)
    try:
        batched = run_episodes(envs, policy, seeds)
        expected = [run_episode(single, policy, s) for s in seeds]
    finally:
        envs.close()
        single.close()
    assert same(batched, expected)  # seed, return, length, flags, metrics, reward terms
    assert all(r.reward_terms and r.metrics for r in batched)
    if use_policy and env_id == "TulipStand-v0":  # here the pushes end episodes at different steps:
        assert len({r.length for r in batched}) > 1  # envs done early run on, uncounted


def test_run_episodes_checks_its_arguments() -> None:
    envs = gym.make_vec("TulipStand-v0", num_envs=2, vectorization_mode="vector_entry_point", nthread=1)
    try:
        with pytest.raises(ValueError, match=r"one seed per env \(2\), got 3"):
            run_episodes(envs, None, [0, 1, 2])
    finally:
        envs.close()
    sync = gym.make_vec("TulipStand-v0", num_envs=2, vectorization_mode="sync")  # NEXT_STEP autoreset
    try:
        with pytest.raises(ValueError, match="SAME_STEP"):
            run_episodes(sync, None, [0, 1])
    finally:
        sync.close()


def shipped() -> list[Path]:
    return [p for p in sorted(POLICIES.glob("*/policy.onnx"))]


@pytest.mark.slow
@pytest.mark.parametrize("onnx", shipped(), ids=lambda p: p.parent.name)
def test_shipped_policy_evaluates_the_same_in_both_modes(onnx: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The shipped ONNX policies and their baselines: the same episodes, bit for bit, in one
    env after the other and in batches (split in two batches here: 3 episodes, batches of 2)."""
    policy = OnnxPolicy.load(onnx)
    if policy.spec.env_id not in VECTOR_ENV_IDS:
        pytest.skip(f"{policy.spec.env_id} has no vector env")
    monkeypatch.setattr(ev, "MAX_EVAL_BATCH", 2)
    controllers = [ev.baseline_for(policy.spec.env_id, {k: v for k, v in policy.spec.env_kwargs.items()
                                                         if k != "residual"}),
                   ev.Controller("policy", policy.spec.env_id, dict(policy.spec.env_kwargs), policy)]
    kwargs = {"episode_time": 2.0}
    batch = ev.evaluate(controllers, 3, 100, kwargs, progress=False, mode="batch")
    single = ev.evaluate(controllers, 3, 100, kwargs, progress=False, mode="single")
    assert same(batch, single)
    assert [r.seed for r in batch["policy"]] == [100, 101, 102]


def test_evaluation_modes_are_checked(tmp_path) -> None:
    c = ev.baseline_for("TulipStand-v0", {})
    with pytest.raises(ConfigError, match="unknown evaluation mode 'fast'"):
        ev.evaluate([c], 1, 0, mode="fast")
    with pytest.raises(ConfigError, match="--video renders one env at a time"):
        ev.evaluate([c], 1, 0, video_dir=tmp_path, mode="batch")


def test_auto_picks_batch_where_a_vector_env_exists(monkeypatch: pytest.MonkeyPatch) -> None:
    assert resolve_vec_env("TulipStand-v0", "auto") == "batch"
    assert resolve_vec_env("TulipStand-v0", "dummy") == "dummy"
    without = tulip_gym.ENV_IDS[-1]
    monkeypatch.setattr(tulip_gym.envs, "VECTOR_ENV_IDS", [i for i in VECTOR_ENV_IDS if i != without])
    assert resolve_vec_env(without, "auto") == "dummy"
    with pytest.raises(ConfigError, match="unknown vec env 'threads'"):
        resolve_vec_env(without, "threads")
