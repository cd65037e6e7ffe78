"""Shared helpers for the training/eval/export/rerun tests: tiny PPO runs, trained once per
env and session (a module-level cache, so every test file reuses them).

Importing this module points the trust key (:mod:`tulip_gym.rl.artifacts`) at a key file of
this test session, so the tests neither read nor create the user's ``~/.config/tulip_gym/trust.key``.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest

from tulip_gym.rl import artifacts
from tulip_gym.rl.cli import train_main

#: The session's trust key file (created 0600 on first use, like the real one).
TRUST_KEY_FILE = Path(tempfile.mkdtemp(prefix="tulip_trust_")) / "trust.key"
os.environ[artifacts.TRUST_KEY_ENV] = str(TRUST_KEY_FILE)

#: A PPO run of 256 steps on 2 envs: two 64-step rollouts, a checkpoint and an evaluation each.
TINY = ["--n-envs", "2", "-p", "n_steps=64", "-p", "batch_size=64", "-p", "n_epochs=2",
        "-p", "save_freq=128", "-p", "eval_freq=128", "-p", "n_eval_episodes=1",
        "-p", "policy_kwargs.net_arch=[32, 32]", "--no-progress"]
TINY_STEPS = 256

_RUNS: dict[tuple[str, bool], Path] = {}


def trained_run(env_id: str, tmp_path_factory: pytest.TempPathFactory, from_scratch: bool = False) -> Path:
    """A finished tiny run folder for ``env_id`` (trained on first use)."""
    key = (env_id, from_scratch)
    if key not in _RUNS:
        root = tmp_path_factory.mktemp(f"run_{env_id}_{'scratch' if from_scratch else 'residual'}")
        run_dir = root / "run"
        argv = ["--env", env_id, "--total-timesteps", str(TINY_STEPS), "--run-dir", str(run_dir), *TINY]
        if from_scratch:
            argv.append("--from-scratch")
        assert train_main(argv) == 0
        _RUNS[key] = run_dir
    return _RUNS[key]
