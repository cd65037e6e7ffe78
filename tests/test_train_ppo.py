"""train/ppo.py: config resolution and validation, run folders, checkpoints, resume, interrupts."""

from __future__ import annotations

import json
import signal

import numpy as np
import pytest
import yaml
from ppo_helpers import TINY, TINY_STEPS, trained_run
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback

import tulip_gym
from train import ppo
from train.artifacts import NormStats, record_path


def _stats(path) -> NormStats:
    return NormStats.from_bytes(path.read_bytes(), path)


# ------------------------------------------------------------------------------ config
def test_bare_name_resolves_to_latest_version() -> None:
    for env_id in tulip_gym.ENV_IDS:
        bare = env_id.rsplit("-v", 1)[0]
        assert ppo.resolve_env_id(bare) == env_id
        assert ppo.resolve_env_id(env_id) == env_id


def test_bare_name_picks_the_highest_version(monkeypatch: pytest.MonkeyPatch) -> None:
    import gymnasium as gym

    for version in (2, 10):
        monkeypatch.setitem(gym.registry, f"TulipFake-v{version}", gym.registry[tulip_gym.ENV_IDS[0]])
    assert ppo.resolve_env_id("TulipFake") == "TulipFake-v10"


@pytest.mark.parametrize("name", ["TulipNope", "TulipStand-v99"])
def test_unknown_env_fails_naming_it(name: str, capsys: pytest.CaptureFixture[str], tmp_path) -> None:
    with pytest.raises(SystemExit):
        ppo.main(["--env", name, "--run-dir", str(tmp_path / "r")])
    assert name in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_config_has_entries_for_all_planned_envs() -> None:
    data = yaml.safe_load(ppo.DEFAULT_CONFIG.read_text())
    assert {"TulipStand-v0", "TulipGetUp-v0", "TulipWalk-v0"} <= set(data)
    for env_id, entry in data.items():
        ppo.validate_entry(env_id, entry)
        assert entry["normalize"] is True


def test_unknown_config_key_fails_naming_it(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = yaml.safe_load(ppo.DEFAULT_CONFIG.read_text())
    cfg["TulipStand-v0"]["n_stepz"] = 64
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(cfg))
    with pytest.raises(SystemExit):
        ppo.main(["--env", "TulipStand", "--config", str(path), "--run-dir", str(tmp_path / "r")])
    assert "n_stepz" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("override, culprit", [
    ("n_stepz=3", "n_stepz"),
    ("policy_kwargs.net_archh=[4]", "net_archh"),
    ("normalize.norm_obz=false", "norm_obz"),
    ("gamma", "gamma"),
    ("learning_rate=fast", "fast"),
    ("env_kwargs.bogus_weight=1", "bogus_weight"),
])
def test_bad_override_fails_naming_it(override: str, culprit: str, tmp_path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        ppo.main(["--env", "TulipStand", "-p", override, "--run-dir", str(tmp_path / "r")])
    assert culprit in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_overrides_parse_yaml_and_nested_kwargs() -> None:
    cfg = ppo.load_config(ppo.DEFAULT_CONFIG, "TulipStand-v0")
    out = ppo.apply_overrides(cfg, ["n_steps=32", "learning_rate=lin_1e-3", "policy_kwargs.net_arch=[8, 8]",
                                    "policy_kwargs.activation_fn=nn.ReLU", "env_kwargs.push_force=5",
                                    "normalize.norm_reward=false"])
    import torch.nn as nn

    pk = ppo.parse_kwargs_string(out["policy_kwargs"])
    assert out["n_steps"] == 32 and pk["net_arch"] == [8, 8] and pk["activation_fn"] is nn.ReLU
    assert pk["log_std_init"] == ppo.parse_kwargs_string(cfg["policy_kwargs"])["log_std_init"]
    assert out["env_kwargs"]["push_force"] == 5 and out["normalize"] == {"norm_reward": False}
    schedule = ppo._schedule(out["learning_rate"], "learning_rate")
    assert schedule(1.0) == pytest.approx(1e-3) and schedule(0.25) == pytest.approx(2.5e-4)
    assert cfg["n_steps"] != 32  # the loaded entry is not mutated


def test_kwargs_string_round_trips() -> None:
    text = "dict(log_std_init=-1.5, ortho_init=False, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64]))"
    parsed = ppo.parse_kwargs_string(text)
    assert ppo.parse_kwargs_string(ppo.format_kwargs_string(parsed)) == parsed
    with pytest.raises(ppo.ConfigError, match="open"):
        ppo.parse_kwargs_string("dict(x=open('f'))")


# ------------------------------------------------------------------------------ runs
@pytest.mark.parametrize("env_id", tulip_gym.ENV_IDS)
def test_run_folder_holds_everything(env_id: str, tmp_path_factory) -> None:
    run = ppo.RunArtifacts(trained_run(env_id, tmp_path_factory))
    (cfg_env, cfg), = yaml.safe_load(run.config.read_text()).items()
    assert cfg_env == env_id and cfg["n_timesteps"] == TINY_STEPS and cfg["n_steps"] == 64
    args = json.loads(run.args.read_text())
    assert args["env_id"] == env_id and "stable_baselines3" in args["versions"]
    assert run.command.read_text().startswith("python train/ppo.py --env")
    assert list(run.tb.glob("PPO_*/events.out.tfevents.*"))
    assert [s for s, _, _ in run.checkpoint_list()] == [128, 256]
    assert all(vn.is_file() and vn.suffix == ".npz" for _, _, vn in run.checkpoint_list())
    assert (run.best / "best_model.zip").is_file() and (run.best / "vecnormalize.npz").is_file()
    assert (run.eval / "evaluations.npz").is_file()
    # every model has its signature record; no pickle, temp file or lock is left behind
    for zip_path in [run.model, run.best / "best_model.zip", *(z for _, z, _ in run.checkpoint_list())]:
        assert record_path(zip_path).is_file()
    leftovers = [p.name for p in run.root.rglob("*") if p.suffix in (".pkl", ".tmp") or p.name == "train.lock"]
    assert leftovers == []
    model = PPO.load(run.model, device="cpu")
    assert model.num_timesteps == TINY_STEPS
    assert _stats(run.vecnormalize).obs_rms.count > TINY_STEPS  # updated on every training observation
    assert ppo.find_model(run.root) == run.model


def test_existing_run_folder_is_not_overwritten(tmp_path_factory, capsys: pytest.CaptureFixture[str]) -> None:
    run = trained_run(tulip_gym.ENV_IDS[0], tmp_path_factory)
    before = {p: p.stat().st_mtime_ns for p in run.rglob("*")}
    with pytest.raises(SystemExit):
        ppo.main(["--env", tulip_gym.ENV_IDS[0], "--run-dir", str(run), *TINY])
    assert "--resume" in capsys.readouterr().err
    assert {p: p.stat().st_mtime_ns for p in run.rglob("*")} == before


class _SigtermAt(BaseCallback):
    """Send ourselves SIGTERM once ``steps`` timesteps are done (the real signal path)."""

    def __init__(self, steps: int) -> None:
        super().__init__()
        self.steps = steps

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.steps:
            signal.raise_signal(signal.SIGTERM)
        return True


@pytest.mark.parametrize("env_id", tulip_gym.ENV_IDS)
def test_sigterm_saves_checkpoint_and_resume_continues(env_id: str, tmp_path, monkeypatch) -> None:
    run_dir = tmp_path / "run"
    argv = ["--env", env_id, "--total-timesteps", "384", "--run-dir", str(run_dir), *TINY,
            "-p", "save_freq=0", "-p", "eval_freq=0"]
    monkeypatch.setattr(ppo, "extra_callbacks", lambda: [_SigtermAt(200)])
    handler_before = signal.getsignal(signal.SIGTERM)
    assert ppo.main(argv) == ppo.INTERRUPTED_EXIT_CODE
    assert signal.getsignal(signal.SIGTERM) is handler_before
    run = ppo.RunArtifacts(run_dir)
    (steps, model_path, vn_path), = run.checkpoint_list()
    assert steps == 200 and vn_path.is_file() and not run.model.exists()
    count_at_interrupt = _stats(vn_path).obs_rms.count

    monkeypatch.setattr(ppo, "extra_callbacks", lambda: [])
    assert ppo.main(["--resume", str(run_dir), "--no-progress"]) == 0
    model = PPO.load(run.model, device="cpu")
    assert model.num_timesteps >= 384  # continued from 200, not restarted at 0
    assert model.num_timesteps < 384 + 2 * 64 * 2
    vn = _stats(run.vecnormalize)
    # statistics continued from the checkpoint's: its count plus the steps trained since
    trained = model.num_timesteps - 200
    n_envs = 2  # (+ one reset observation per env when learning restarts)
    assert count_at_interrupt + trained <= vn.obs_rms.count <= count_at_interrupt + trained + n_envs
    assert run.command.read_text().count("\n") == 2  # the resume appended its command line
    assert len(list(run.tb.glob("PPO_*"))) == 1  # TensorBoard continued the same run


def test_resume_extends_total_and_keeps_earlier_evaluations(tmp_path_factory, tmp_path) -> None:
    import shutil

    src = trained_run(tulip_gym.ENV_IDS[0], tmp_path_factory)
    run_dir = tmp_path / "copy"
    shutil.copytree(src, run_dir)
    assert ppo.main(["--resume", str(run_dir), "--total-timesteps", "384", "--no-progress"]) == 0
    run = ppo.RunArtifacts(run_dir)
    assert [s for s, _, _ in run.checkpoint_list()] == [128, 256, 384]
    with np.load(run.eval / "evaluations.npz") as ev:
        assert list(ev["timesteps"]) == [128, 256, 384]
    assert yaml.safe_load(run.config.read_text())[tulip_gym.ENV_IDS[0]]["n_timesteps"] == 384


def test_resume_redoes_evaluations_after_the_checkpoint(tmp_path_factory, tmp_path) -> None:
    """Resuming from an older checkpoint drops the evaluations made after it (that stretch is
    trained again), so the curve has one point per evaluation step."""
    import shutil

    src = trained_run(tulip_gym.ENV_IDS[0], tmp_path_factory)
    run_dir = tmp_path / "older"
    shutil.copytree(src, run_dir)
    run = ppo.RunArtifacts(run_dir)
    (_, last_zip, last_vn) = run.checkpoint_list()[-1]
    for path in (last_zip, last_vn, run.model, run.vecnormalize):  # the newest left is at 128
        path.unlink()
    assert ppo.main(["--resume", str(run_dir), "--no-progress"]) == 0
    with np.load(run.eval / "evaluations.npz") as ev:
        assert list(ev["timesteps"]) == [128, 256]


def test_from_scratch_drops_residual_only_env_kwargs(capsys: pytest.CaptureFixture[str]) -> None:
    env_id = "TulipGetUp-v0"
    _, cfg = ppo._resolve(ppo._parser().parse_args(["--env", env_id]))
    assert "tempo_range" in cfg["env_kwargs"]  # the config's residual run sets the pace range
    _, cfg = ppo._resolve(ppo._parser().parse_args(["--env", env_id, "--from-scratch"]))
    assert "tempo_range" not in cfg["env_kwargs"] and cfg["env_kwargs"]["residual"] is False
    assert "dropped residual-only env_kwargs ['tempo_range']" in capsys.readouterr().out


def test_resume_refuses_to_change_the_run(tmp_path_factory, capsys: pytest.CaptureFixture[str]) -> None:
    run = trained_run(tulip_gym.ENV_IDS[0], tmp_path_factory)
    with pytest.raises(SystemExit):
        ppo.main(["--resume", str(run), "-p", "gamma=0.5"])
    assert "param" in capsys.readouterr().err


def test_from_scratch_trains_absolute_mode(tmp_path_factory) -> None:
    run = ppo.RunArtifacts(trained_run(tulip_gym.ENV_IDS[0], tmp_path_factory, from_scratch=True))
    (_, cfg), = yaml.safe_load(run.config.read_text()).items()
    assert cfg["env_kwargs"]["residual"] is False
    loaded = ppo.load_run(run.root)
    assert loaded.env_kwargs["residual"] is False


@pytest.mark.parametrize("vec_env", ["dummy", "subproc"])
def test_vec_env_choice(vec_env: str) -> None:
    venv = ppo.make_vec_env(tulip_gym.ENV_IDS[0], 2, 0, {}, vec_env)
    try:
        obs = venv.reset()
        assert obs.shape[0] == 2 and type(venv).__name__.lower().startswith(vec_env)
    finally:
        venv.close()
    with pytest.raises(ppo.ConfigError, match="threads"):
        ppo.make_vec_env(tulip_gym.ENV_IDS[0], 2, 0, {}, "threads")


def test_override_reads_exponent_floats():
    cfg = ppo.apply_overrides(ppo.load_config(ppo.DEFAULT_CONFIG, "TulipStand-v0"),
                              ["learning_rate=1e-4", "ent_coef=5e-3"])
    assert cfg["learning_rate"] == 1e-4 and cfg["ent_coef"] == 5e-3


def test_action_log_std_sets_named_entries_and_rejects_unknown_names() -> None:
    from types import SimpleNamespace

    import torch

    names = ["left_knee", "right_knee", "routine_pace"]
    model = SimpleNamespace(policy=SimpleNamespace(log_std=torch.full((3,), -2.5)))
    ppo._set_action_log_std(model, {"routine_pace": -0.5}, names, from_scratch=False)
    assert model.policy.log_std.tolist() == [-2.5, -2.5, -0.5]
    with pytest.raises(ppo.ConfigError, match="routine_pace"):
        ppo._set_action_log_std(model, {"routine_pace": -0.5}, names[:2], from_scratch=False)
    ppo._set_action_log_std(model, {"routine_pace": 0.0}, names[:2], from_scratch=True)  # dropped
    assert model.policy.log_std.tolist() == [-2.5, -2.5, -0.5]
    with pytest.raises(ppo.ConfigError, match="map action names"):
        ppo._set_action_log_std(model, [-0.5], names, from_scratch=False)


def test_getup_config_trains_with_the_pace_std(tmp_path) -> None:
    run_dir = tmp_path / "run"
    assert ppo.main(["--env", "TulipGetUp", "--total-timesteps", "128", "--run-dir", str(run_dir),
                     *TINY, "-p", "save_freq=0", "-p", "eval_freq=0"]) == 0
    model = PPO.load(run_dir / "model.zip", device="cpu")
    log_std = model.policy.log_std.detach()
    assert log_std.shape == (13,)
    assert float(log_std[-1]) == pytest.approx(-0.5, abs=0.05)  # routine_pace, one small update
    assert float(log_std[:12].max()) == pytest.approx(-2.5, abs=0.05)
