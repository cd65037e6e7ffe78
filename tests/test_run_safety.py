"""Run-folder safety (train/ppo.py = tulip_gym.rl.cli.train_main): resume from the newest of checkpoints and final model,
fallback past damaged files, atomic signed pairs, the run lock, and argument validation
before any folder exists (issue 10, points 6-8)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from ppo_helpers import TINY, trained_run
from stable_baselines3 import PPO

from tulip_gym.rl import artifacts
from tulip_gym.rl.artifacts import atomic_write, read_model_pair, record_path
from tulip_gym.rl.cli import train_main
from tulip_gym.rl.errors import ArtifactError, DamagedArtifactError
from tulip_gym.rl.runs import RunArtifacts, RunLock
from tulip_gym.rl.stats import NormStats

pytestmark = pytest.mark.slow  # integration tier: tiny trainings, scripts, evaluations

ENV = "TulipStand-v0"


@pytest.fixture
def run_copy(tmp_path_factory, tmp_path) -> RunArtifacts:
    """A private copy of the finished tiny run: checkpoints at 128 and 256, final model at 256."""
    dst = tmp_path / "run"
    shutil.copytree(trained_run(ENV, tmp_path_factory), dst)
    return RunArtifacts(dst)


def _resume(run: RunArtifacts, *extra: str) -> int:
    return train_main(["--resume", str(run.root), "--no-progress", *extra])


def _steps(zip_path: Path) -> int:
    return PPO.load(zip_path, device="cpu").num_timesteps


# ------------------------------------------------------------------ 6: newest of checkpoints and final
def test_finished_run_without_checkpoints_resumes_from_its_final_model(tmp_path, capsys) -> None:
    run_dir = tmp_path / "run"
    assert train_main(["--env", ENV, "--total-timesteps", "128", "--run-dir", str(run_dir), *TINY,
                       "-p", "save_freq=0", "-p", "eval_freq=0"]) == 0
    run = RunArtifacts(run_dir)
    assert run.checkpoint_list() == [] and _steps(run.model) == 128
    capsys.readouterr()
    assert _resume(run, "--total-timesteps", "256") == 0
    assert "from model.zip (128 steps, 128 to go)" in capsys.readouterr().out
    assert _steps(run.model) == 256  # continued the step count, not restarted


def test_resume_takes_the_final_model_over_an_older_checkpoint(run_copy, capsys) -> None:
    run = run_copy
    (_, zip256, npz256) = run.checkpoint_list()[-1]
    zip256.unlink()
    npz256.unlink()
    record_path(zip256).unlink()
    assert _resume(run, "--total-timesteps", "384") == 0
    assert "from model.zip (256 steps, 128 to go)" in capsys.readouterr().out
    # from 256 the next checkpoint is 384; had it restarted at 128, 256 would be saved again
    assert [s for s, _, _ in run.checkpoint_list()] == [128, 384]
    assert _steps(run.model) == 384


def test_finished_run_with_nothing_left_records_nothing(run_copy, capsys) -> None:
    run = run_copy
    before = run.command.read_text(), run.config.read_text(), run.model.read_bytes()
    assert _resume(run) == 0
    assert "nothing left to train" in capsys.readouterr().out
    assert (run.command.read_text(), run.config.read_text(), run.model.read_bytes()) == before
    assert not (run.root / RunLock.NAME).exists()


# ------------------------------------------------------------------ 7: damaged files, atomic pairs, lock
@pytest.mark.parametrize("damaged", ["model.zip", "vecnormalize.npz"])
def test_truncated_newest_file_is_named_and_the_previous_checkpoint_used(run_copy, capsys, damaged) -> None:
    run = run_copy
    path = run.root / damaged
    os.truncate(path, 100)
    assert _resume(run, "--total-timesteps", "384") == 0
    out = capsys.readouterr().out
    assert f"cannot resume from {run.model}" in out and str(path) in out
    assert "from checkpoints/rl_model_256_steps.zip (256 steps, 128 to go)" in out
    assert _steps(run.model) == 384


def test_checkpoint_without_its_record_counts_as_half_written(run_copy, capsys) -> None:
    """A save cut before the record was written: the pair is skipped, never taken as complete."""
    run = run_copy
    for path in (run.model, run.vecnormalize, record_path(run.model)):
        path.unlink()
    record_path(run.checkpoint_list()[-1][1]).unlink()
    assert _resume(run, "--total-timesteps", "384") == 0
    out = capsys.readouterr().out
    assert "rl_model_256_steps.zip: refusing to load" in out and "no signature record" in out
    assert "from checkpoints/rl_model_128_steps.zip (128 steps" in out


def test_pair_cut_after_its_statistics_is_detected(run_copy, monkeypatch) -> None:
    """Overwriting a pair writes statistics, model, record; a crash after the statistics
    leaves new statistics beside the old model and record: reading it fails, naming the file."""
    run = run_copy
    model = PPO.load(run.model, device="cpu")
    newer = NormStats.from_bytes(run.vecnormalize.read_bytes(), run.vecnormalize)
    newer.obs_rms.count += 1.0  # other statistics than the pair on disk
    monkeypatch.setattr(model, "get_vec_normalize_env", lambda: newer)

    def crash(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(model, "save", crash)
    with pytest.raises(OSError, match="disk full"):
        artifacts.write_model_pair(model, run.model, run.vecnormalize)
    assert NormStats.from_bytes(run.vecnormalize.read_bytes(), "new").obs_rms.count == newer.obs_rms.count
    with pytest.raises(DamagedArtifactError, match=str(run.vecnormalize)):
        read_model_pair(run.model, run.vecnormalize)


def test_atomic_write_keeps_the_old_file_when_writing_fails(tmp_path) -> None:
    path = tmp_path / "f.bin"
    path.write_bytes(b"old contents")
    with pytest.raises(RuntimeError):
        with atomic_write(path) as f:
            f.write(b"half of the new")
            raise RuntimeError("killed")
    assert path.read_bytes() == b"old contents"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.bin"]  # no temp file left


def test_failed_resume_is_not_recorded(run_copy, capsys) -> None:
    run = run_copy
    for _, zip_path, _ in run.checkpoint_list():
        os.truncate(zip_path, 100)
    os.truncate(run.model, 100)
    before = run.command.read_text(), run.config.read_text()
    with pytest.raises(SystemExit) as exc:
        _resume(run, "--total-timesteps", "384")
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "no checkpoint or final model could be loaded" in err and "rl_model_128_steps.zip" in err
    assert (run.command.read_text(), run.config.read_text()) == before
    assert not (run.root / RunLock.NAME).exists()


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_lock_refuses_a_second_live_writer_and_takes_over_a_dead_ones(run_copy, capsys) -> None:
    run = run_copy
    import json
    import socket

    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        lock = run.root / RunLock.NAME
        lock.write_text(json.dumps({"pid": sleeper.pid, "host": socket.gethostname()}))
        before = run.command.read_text()
        with pytest.raises(SystemExit) as exc:
            _resume(run, "--total-timesteps", "384")
        assert exc.value.code == 2
        assert f"in use by PID {sleeper.pid}" in capsys.readouterr().err
        assert run.command.read_text() == before and lock.exists()
    finally:
        sleeper.kill()
        sleeper.wait()
    dead = _dead_pid()
    lock.write_text(json.dumps({"pid": dead, "host": socket.gethostname()}))
    assert _resume(run, "--total-timesteps", "384") == 0
    assert f"taking over the stale lock {lock} of PID {dead}" in capsys.readouterr().out
    assert not lock.exists() and _steps(run.model) == 384


def test_lock_in_one_process(tmp_path) -> None:
    first = RunLock(tmp_path)
    first.acquire()
    with pytest.raises(ArtifactError, match=f"PID {os.getpid()}"):
        RunLock(tmp_path).acquire()
    first.release()
    with RunLock(tmp_path):
        assert (tmp_path / RunLock.NAME).is_file()
    assert not (tmp_path / RunLock.NAME).exists()


# ------------------------------------------------------------------ 8: validation before the folder
@pytest.mark.parametrize("extra, culprit", [
    (["--n-envs", "0"], "--n-envs"),
    (["-p", "n_steps=0"], "n_steps"),
    (["-p", "batch_size=0"], "batch_size"),
    (["-p", "n_epochs=0"], "n_epochs"),
    (["-p", "n_steps=2.5"], "n_steps"),
    (["-p", "gamma=1.5"], "gamma"),
    (["-p", "learning_rate=-1"], "learning_rate"),
    (["-p", "learning_rate=lin_x"], "lin_x"),
    (["-p", "clip_range=0"], "clip_range"),
    (["-p", "normalize.clip_obs=-1"], "normalize.clip_obs"),
    (["-p", "batch_size=512"], "batch_size 512 is larger than the rollout"),
    (["-p", "action_log_std={routine_pace: -0.5}"], "routine_pace"),
    (["-p", "action_log_std={left_knee: abc}"], "action_log_std"),
    (["-p", "action_log_std=[1, 2]"], "action_log_std"),
    (["-p", "env_kwargs.push_force=-5"], "push_force"),
    (["-p", "policy_kwargs.net_arch=abc"], "net_arch"),
    (["--seed", "-1"], "--seed"),
    (["--device", "gpuu"], "gpuu"),
])
def test_bad_argument_fails_before_the_run_folder_exists(extra, culprit, tmp_path, capsys) -> None:
    run_dir = tmp_path / "r"
    with pytest.raises(SystemExit) as exc:
        train_main(["--env", ENV, "--total-timesteps", "128", "--run-dir", str(run_dir), *TINY, *extra])
    assert exc.value.code == 2
    assert culprit in capsys.readouterr().err
    assert not run_dir.exists()


def test_bad_resume_arguments_change_nothing(run_copy, capsys) -> None:
    run = run_copy
    before = {p: p.read_bytes() for p in run.root.rglob("*") if p.is_file()}
    for extra in (["--n-envs", "0"], ["--total-timesteps", "0"], ["--n-envs", "1", "-p", "batch_size=64"]):
        with pytest.raises(SystemExit) as exc:
            _resume(run, *extra)
        assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--n-envs must be >= 1" in err and "--total-timesteps must be >= 1" in err and "param" in err
    assert {p: p.read_bytes() for p in run.root.rglob("*") if p.is_file()} == before


def test_resume_with_fewer_envs_checks_the_rollout(run_copy, capsys) -> None:
    """The rollout check uses the resumed n_envs."""
    run = run_copy
    cfg_path = run.config
    (env_id, cfg), = yaml.safe_load(cfg_path.read_text()).items()
    cfg["batch_size"] = 128  # = 64 * 2 envs: fits the run's rollout, not one of 64 * 1
    cfg_path.write_text(yaml.safe_dump({env_id: cfg}))
    with pytest.raises(SystemExit):
        _resume(run, "--n-envs", "1", "--total-timesteps", "384")
    assert "batch_size 128 is larger than the rollout n_steps * n_envs = 64 * 1" in capsys.readouterr().err

