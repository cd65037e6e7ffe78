"""Training (train/ppo.py = tulip_gym.rl.cli.train_main): config resolution and validation, run
folders, checkpoints, resume, interrupts."""

from __future__ import annotations

import json
import re
import runpy
import signal
import subprocess
import sys

import numpy as np
import pytest
import yaml
from ppo_helpers import TINY, TINY_STEPS, trained_run
from scripts import ROOT, load_script
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback

import tulip_gym
from tulip_gym.rl import callbacks, config, factory, runs, trainer
from tulip_gym.rl.artifacts import record_path
from tulip_gym.rl.cli import train_main, train_parser
from tulip_gym.rl.errors import ConfigError
from tulip_gym.rl.kwargs_syntax import format_kwargs_string, parse_kwargs_string
from tulip_gym.rl.stats import NormStats

pytestmark = pytest.mark.slow  # integration tier: tiny trainings, scripts, evaluations


def _stats(path) -> NormStats:
    return NormStats.from_bytes(path.read_bytes(), path)


# ------------------------------------------------------------------------------ config
def test_bare_name_resolves_to_latest_version() -> None:
    latest: dict[str, int] = {}
    for env_id in tulip_gym.ENV_IDS:
        bare, version = env_id.rsplit("-v", 1)
        latest[bare] = max(latest.get(bare, -1), int(version))
        assert config.resolve_env_id(env_id) == env_id
    for bare, version in latest.items():
        assert config.resolve_env_id(bare) == f"{bare}-v{version}"
    assert config.resolve_env_id("TulipWalk") == "TulipWalk-v1"


def test_bare_name_picks_the_highest_version(monkeypatch: pytest.MonkeyPatch) -> None:
    import gymnasium as gym

    for version in (2, 10):
        monkeypatch.setitem(gym.registry, f"TulipFake-v{version}", gym.registry[tulip_gym.ENV_IDS[0]])
    assert config.resolve_env_id("TulipFake") == "TulipFake-v10"


@pytest.mark.parametrize("script, command", [("train/ppo.py", "tulip-train"), ("eval/evaluate.py", "tulip-eval"),
                                             ("eval/export.py", "tulip-export")])
def test_scripts_and_console_commands_run_the_same_command_line(script, command, monkeypatch, capsys) -> None:
    from importlib.metadata import entry_points

    (entry,) = entry_points(group="console_scripts", name=command)
    assert load_script(script).main is entry.load()
    monkeypatch.setattr(sys, "argv", [script, "--help"])
    with pytest.raises(SystemExit) as exc:
        runpy.run_path(str(ROOT / script), run_name="__main__")
    assert exc.value.code == 0 and "usage:" in capsys.readouterr().out


def test_training_script_runs_from_anywhere(tmp_path) -> None:
    """``python train/ppo.py`` imports the installed package: no repository path is needed."""
    proc = subprocess.run([sys.executable, str(ROOT / "train" / "ppo.py"), "--env", "TulipStnd"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "unknown environment 'TulipStnd'" in proc.stderr and "did you mean 'TulipStand'?" in proc.stderr


@pytest.mark.parametrize("name", ["TulipNope", "TulipStand-v99"])
def test_unknown_env_fails_naming_it(name: str, capsys: pytest.CaptureFixture[str], tmp_path) -> None:
    with pytest.raises(SystemExit):
        train_main(["--env", name, "--run-dir", str(tmp_path / "r")])
    assert name in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_config_has_entries_for_all_planned_envs() -> None:
    entries = config.load_entries(config.DEFAULT_CONFIG)
    assert {"TulipStand-v0", "TulipGetUp-v0", "TulipWalk-v0"} <= set(entries)
    for env_id, entry in entries.items():
        config.validate_entry(env_id, entry)
        assert entry["normalize"] is True and entry["eval_freq"] > 0 and entry["save_freq"] > 0, env_id
    assert entries["TulipGetUp-v0"]["action_log_std"] == {"routine_pace": -0.5}  # from its callback entry
    # an entry's own keys over the anchor's defaults: Walk's batched rollout, Stand's defaults
    assert (entries["TulipWalk-v0"]["n_steps"], entries["TulipWalk-v0"]["n_envs"]) == (16, 256)
    assert (entries["TulipStand-v0"]["n_steps"], entries["TulipStand-v0"]["n_envs"]) == (1024, 2)


def test_config_entries_are_what_the_zoo_accepts() -> None:
    """RL Baselines3 Zoo passes every entry key it does not handle itself to PPO (so an
    ``eval_freq`` there failed), evaluates policy_kwargs as Python and imports callbacks by name."""
    import importlib
    import inspect

    import torch as th
    from torch import nn

    zoo_handled = {"n_timesteps", "policy", "n_envs", "normalize", "policy_kwargs", "env_kwargs", "callback"}
    ppo_args = set(inspect.signature(PPO.__init__).parameters)
    data = yaml.safe_load(config.DEFAULT_CONFIG.read_text())
    for env_id in tulip_gym.ENV_IDS:
        entry = data[env_id]
        assert set(entry) - zoo_handled <= ppo_args, env_id
        text = entry["policy_kwargs"]
        assert eval(text, {"nn": nn, "th": th}) == parse_kwargs_string(text)  # noqa: S307 (the Zoo's reading)
        for item in entry.get("callback", []):
            ((name, kwargs),) = item.items()
            module, cls = name.rsplit(".", 1)
            assert isinstance(getattr(importlib.import_module(module), cls)(**kwargs), BaseCallback)
    assert config.ACTION_LOG_STD_CALLBACK == f"{callbacks.__name__}.{callbacks.ActionLogStd.__name__}"


@pytest.mark.parametrize("edit, culprit", [
    (lambda d: d["TulipStand-v0"].update(eval_freq=100), "eval_freq in the entry of 'TulipStand-v0'"),
    (lambda d: d["TulipGetUp-v0"].update(action_log_std={"routine_pace": 0.0}), "ActionLogStd"),
    (lambda d: d["TulipGetUp-v0"].update(callback=["rl_zoo3.callbacks.RawStatisticsCallback"]),
     "rl_zoo3.callbacks.RawStatisticsCallback"),
    (lambda d: d["TulipWalk-v0"].update(frame_stack=4), "frame_stack"),
    (lambda d: d["train_ppo"]["TulipWalk-v0"].update(n_steps=8), "train_ppo.TulipWalk-v0"),
    (lambda d: d["train_ppo"].update({"TulipNope-v0": {}}), "TulipNope-v0"),
    (lambda d: d.update(defaults={}), "'defaults'"),
])
def test_config_file_keeps_the_zoo_entries_loadable(edit, culprit, tmp_path) -> None:
    """What the Zoo would reject (or ignore) in an entry is refused here too, saying where it goes."""
    data = yaml.safe_load(config.DEFAULT_CONFIG.read_text())
    edit(data)
    path = tmp_path / "edited.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=re.escape(culprit)):
        config.load_entries(path)


def test_unknown_config_key_fails_naming_it(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = yaml.safe_load(config.DEFAULT_CONFIG.read_text())
    cfg["TulipStand-v0"]["n_stepz"] = 64
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(cfg))
    with pytest.raises(SystemExit):
        train_main(["--env", "TulipStand", "--config", str(path), "--run-dir", str(tmp_path / "r")])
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
        train_main(["--env", "TulipStand", "-p", override, "--run-dir", str(tmp_path / "r")])
    assert culprit in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_overrides_parse_yaml_and_nested_kwargs() -> None:
    cfg = config.load_config(config.DEFAULT_CONFIG, "TulipStand-v0")
    out = config.apply_overrides(cfg, ["n_steps=32", "learning_rate=lin_1e-3", "policy_kwargs.net_arch=[8, 8]",
                                       "policy_kwargs.activation_fn=nn.ReLU", "env_kwargs.push_force=5",
                                       "normalize.norm_reward=false"])
    import torch.nn as nn

    pk = parse_kwargs_string(out["policy_kwargs"])
    assert out["n_steps"] == 32 and pk["net_arch"] == [8, 8] and pk["activation_fn"] is nn.ReLU
    assert pk["log_std_init"] == parse_kwargs_string(cfg["policy_kwargs"])["log_std_init"]
    assert out["env_kwargs"]["push_force"] == 5 and out["normalize"] == {"norm_reward": False}
    schedule = config.schedule(out["learning_rate"], "learning_rate")
    assert schedule(1.0) == pytest.approx(1e-3) and schedule(0.25) == pytest.approx(2.5e-4)
    assert cfg["n_steps"] != 32  # the loaded entry is not mutated


def test_kwargs_string_round_trips() -> None:
    text = "dict(log_std_init=-1.5, ortho_init=False, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64]))"
    parsed = parse_kwargs_string(text)
    assert parse_kwargs_string(format_kwargs_string(parsed)) == parsed
    with pytest.raises(ConfigError, match="open"):
        parse_kwargs_string("dict(x=open('f'))")


# ------------------------------------------------------------------------------ runs
@pytest.mark.parametrize("env_id", tulip_gym.ENV_IDS)
def test_run_folder_holds_everything(env_id: str, tmp_path_factory) -> None:
    run = runs.RunArtifacts(trained_run(env_id, tmp_path_factory))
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
    assert runs.find_model(run.root) == run.model


def test_existing_run_folder_is_not_overwritten(tmp_path_factory, capsys: pytest.CaptureFixture[str]) -> None:
    run = trained_run(tulip_gym.ENV_IDS[0], tmp_path_factory)
    before = {p: p.stat().st_mtime_ns for p in run.rglob("*")}
    with pytest.raises(SystemExit):
        train_main(["--env", tulip_gym.ENV_IDS[0], "--run-dir", str(run), *TINY])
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
    monkeypatch.setattr(trainer, "extra_callbacks", lambda: [_SigtermAt(200)])
    handler_before = signal.getsignal(signal.SIGTERM)
    assert train_main(argv) == trainer.INTERRUPTED_EXIT_CODE
    assert signal.getsignal(signal.SIGTERM) is handler_before
    run = runs.RunArtifacts(run_dir)
    (steps, model_path, vn_path), = run.checkpoint_list()
    assert steps == 200 and vn_path.is_file() and not run.model.exists()
    count_at_interrupt = _stats(vn_path).obs_rms.count

    monkeypatch.setattr(trainer, "extra_callbacks", lambda: [])
    assert train_main(["--resume", str(run_dir), "--no-progress"]) == 0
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
    assert train_main(["--resume", str(run_dir), "--total-timesteps", "384", "--no-progress"]) == 0
    run = runs.RunArtifacts(run_dir)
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
    run = runs.RunArtifacts(run_dir)
    (_, last_zip, last_vn) = run.checkpoint_list()[-1]
    for path in (last_zip, last_vn, run.model, run.vecnormalize):  # the newest left is at 128
        path.unlink()
    assert train_main(["--resume", str(run_dir), "--no-progress"]) == 0
    with np.load(run.eval / "evaluations.npz") as ev:
        assert list(ev["timesteps"]) == [128, 256]


def test_from_scratch_drops_residual_only_env_kwargs(capsys: pytest.CaptureFixture[str]) -> None:
    env_id = "TulipGetUp-v0"
    _, cfg = trainer.resolve_config(train_parser().parse_args(["--env", env_id]))
    assert "tempo_range" in cfg["env_kwargs"]  # the config's residual run sets the pace range
    _, cfg = trainer.resolve_config(train_parser().parse_args(["--env", env_id, "--from-scratch"]))
    assert "tempo_range" not in cfg["env_kwargs"] and cfg["env_kwargs"]["residual"] is False
    assert "dropped residual-only env_kwargs ['tempo_range']" in capsys.readouterr().out


def test_resume_refuses_to_change_the_run(tmp_path_factory, capsys: pytest.CaptureFixture[str]) -> None:
    run = trained_run(tulip_gym.ENV_IDS[0], tmp_path_factory)
    with pytest.raises(SystemExit):
        train_main(["--resume", str(run), "-p", "gamma=0.5"])
    assert "param" in capsys.readouterr().err


def test_from_scratch_trains_absolute_mode(tmp_path_factory) -> None:
    run = runs.RunArtifacts(trained_run(tulip_gym.ENV_IDS[0], tmp_path_factory, from_scratch=True))
    (_, cfg), = yaml.safe_load(run.config.read_text()).items()
    assert cfg["env_kwargs"]["residual"] is False
    loaded = runs.load_run(run.root)
    assert loaded.env_kwargs["residual"] is False


@pytest.mark.parametrize("vec_env", ["dummy", "subproc"])
def test_vec_env_choice(vec_env: str) -> None:
    venv = factory.make_vec_env(tulip_gym.ENV_IDS[0], 2, 0, {}, vec_env)
    try:
        obs = venv.reset()
        assert obs.shape[0] == 2 and type(venv).__name__.lower().startswith(vec_env)
    finally:
        venv.close()
    with pytest.raises(ConfigError, match="threads"):
        factory.make_vec_env(tulip_gym.ENV_IDS[0], 2, 0, {}, "threads")


def test_override_reads_exponent_floats():
    cfg = config.apply_overrides(config.load_config(config.DEFAULT_CONFIG, "TulipStand-v0"),
                                 ["learning_rate=1e-4", "ent_coef=5e-3"])
    assert cfg["learning_rate"] == 1e-4 and cfg["ent_coef"] == 5e-3


def test_action_log_std_sets_named_entries_and_rejects_unknown_names() -> None:
    from types import SimpleNamespace

    import torch

    names = ["left_knee", "right_knee", "routine_pace"]
    policy = SimpleNamespace(log_std=torch.full((3,), -2.5))
    callbacks.set_action_log_std(policy, {"routine_pace": -0.5}, names, from_scratch=False)
    assert policy.log_std.tolist() == [-2.5, -2.5, -0.5]
    with pytest.raises(ConfigError, match="routine_pace"):
        callbacks.set_action_log_std(policy, {"routine_pace": -0.5}, names[:2], from_scratch=False)
    callbacks.set_action_log_std(policy, {"routine_pace": 0.0}, names[:2], from_scratch=True)  # dropped
    assert policy.log_std.tolist() == [-2.5, -2.5, -0.5]
    with pytest.raises(ConfigError, match="map action names"):
        callbacks.set_action_log_std(policy, [-0.5], names, from_scratch=False)


def test_action_log_std_sets_a_gsde_policys_column() -> None:
    """With gSDE the log std is a (features, actions) matrix: the named action's noise (the
    distribution's std, exp(log std) times the latent features' norm) changes, the others not."""
    import gymnasium as gym
    import numpy as np
    import torch
    from stable_baselines3 import PPO

    env = gym.make("Pendulum-v1")

    class TwoActions(gym.ActionWrapper):
        def __init__(self, inner: gym.Env) -> None:
            super().__init__(inner)
            self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)

        def action(self, a: np.ndarray) -> np.ndarray:
            return a[:1]

    model = PPO("MlpPolicy", TwoActions(env), use_sde=True, n_steps=64, batch_size=64, seed=0,
                policy_kwargs=dict(log_std_init=-3.0, net_arch=[16]))
    obs = torch.as_tensor(np.array([[1.0, 0.0, 0.5], [0.0, 1.0, -2.0]]), dtype=torch.float32)

    def std() -> np.ndarray:
        with torch.no_grad():
            return model.policy.get_distribution(obs).distribution.stddev.numpy()

    before = std()
    callbacks.set_action_log_std(model.policy, {"pace": -1.0}, ["joint", "pace"], from_scratch=False)
    after = std()
    assert model.policy.log_std.shape == (16, 2)
    np.testing.assert_allclose(after[:, 0], before[:, 0])
    np.testing.assert_allclose(after[:, 1], before[:, 1] * np.exp(2.0), rtol=1e-3)  # SB3 adds 1e-6 to the variance


def test_action_log_std_callback_sets_an_untrained_model_only() -> None:
    """The Zoo's hook: at the start of training, the named entries of a model never updated."""
    import torch

    venv = factory.make_vec_env("TulipGetUp-v0", 1, 0, {"tempo_range": (0.7, 1.4)})
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, device="cpu", policy_kwargs={"log_std_init": -2.5})
    cb = callbacks.ActionLogStd(routine_pace=-0.5)
    cb.init_callback(model)
    cb.on_training_start({}, {})
    assert model.policy.log_std.tolist() == [-2.5] * 12 + [-0.5]
    with torch.no_grad():
        model.policy.log_std.fill_(-1.0)
    model._n_updates = 3  # a trained agent continued (the Zoo's -i) keeps its learned std
    cb.on_training_start({}, {})
    assert model.policy.log_std.tolist() == [-1.0] * 13
    venv.close()
    with pytest.raises(ConfigError, match="finite numbers"):
        callbacks.ActionLogStd(routine_pace="wide")


@pytest.mark.parametrize("env,pace_log_std", [("TulipGetUp-v0", -0.5), ("TulipGetUp", -1.0)])  # bare name: v1
def test_getup_config_trains_with_the_pace_std(tmp_path, env: str, pace_log_std: float) -> None:
    run_dir = tmp_path / "run"
    assert train_main(["--env", env, "--total-timesteps", "128", "--run-dir", str(run_dir),
                       *TINY, "-p", "save_freq=0", "-p", "eval_freq=0"]) == 0
    model = PPO.load(run_dir / "model.zip", device="cpu")
    log_std = model.policy.log_std.detach()
    assert log_std.shape == (13,)
    assert float(log_std[-1]) == pytest.approx(pace_log_std, abs=0.05)  # routine_pace, one small update
    assert float(log_std[:12].max()) == pytest.approx(-2.5, abs=0.05)


@pytest.mark.slow
def test_rl_zoo_trains_from_the_config(tmp_path) -> None:
    """``python -m rl_zoo3.train ... -conf configs/ppo.yaml`` trains TulipGetUp-v0 with the
    entry's settings, its ActionLogStd callback included (a tiny budget)."""
    pytest.importorskip("rl_zoo3")
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", "TulipGetUp-v0", "--gym-packages",
           "tulip_gym", "-conf", str(config.DEFAULT_CONFIG), "-n", "256", "--log-folder", str(tmp_path),
           "--eval-freq", "-1", "--seed", "1", "-params", "n_steps:64", "batch_size:64", "n_epochs:1"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "env_kwargs={'action_scale': 0.1, 'tempo_range': [0.7, 1.4]}" in proc.stdout
    (model_zip,) = tmp_path.glob("ppo/TulipGetUp-v0_*/TulipGetUp-v0.zip")
    model = PPO.load(model_zip, device="cpu")  # written by this test
    assert model.num_timesteps == 256 and model.target_kl == 0.03
    log_std = model.policy.log_std.detach()
    assert float(log_std[-1]) == pytest.approx(-0.5, abs=0.05)  # routine_pace, from the callback
    assert float(log_std[:12].max()) == pytest.approx(-2.5, abs=0.05)  # policy_kwargs' log_std_init


def test_trained_agent_starts_a_new_run_from_its_weights(tmp_path_factory, tmp_path) -> None:
    """--trained-agent: a new run (own folder, config, step counter at 0) whose policy starts as
    the source model's and whose normalization starts from its statistics."""
    env_id = tulip_gym.ENV_IDS[0]
    src = runs.RunArtifacts(trained_run(env_id, tmp_path_factory))
    args = train_parser().parse_args(["--env", env_id, "--run-dir", str(tmp_path / "ft"), "-i", str(src.model),
                                      *TINY, "--total-timesteps", "128"])
    start = trainer.prepare(args, [], {})
    try:
        source = PPO.load(src.model, device="cpu")
        for (name, mine), theirs in zip(start.model.policy.state_dict().items(), source.policy.state_dict().values()):
            np.testing.assert_array_equal(mine.numpy(), theirs.numpy(), err_msg=name)
        np.testing.assert_array_equal(start.model.get_env().obs_rms.mean, _stats(src.vecnormalize).obs_rms.mean)
        assert start.reset and start.model.num_timesteps == 0
    finally:
        start.lock.release()
        start.model.get_env().close()


def test_reset_log_std_starts_from_this_runs_std(tmp_path_factory, tmp_path) -> None:
    """--reset-log-std: the agent's networks, but the action log std of this run's config (a
    wider exploration in a fine-tune); without it the agent's learnt std is kept."""
    env_id = tulip_gym.ENV_IDS[0]
    src = runs.RunArtifacts(trained_run(env_id, tmp_path_factory))
    source = PPO.load(src.model, device="cpu")
    learnt = source.policy.log_std.detach().numpy().copy()
    for reset, folder in ((False, "keep"), (True, "reset")):
        argv = ["--env", env_id, "--run-dir", str(tmp_path / folder), "-i", str(src.model), *TINY,
                "--total-timesteps", "128", "-p", "policy_kwargs.log_std_init=-1.25"]
        args = train_parser().parse_args(argv + (["--reset-log-std"] if reset else []))
        start = trainer.prepare(args, [], {})
        try:
            got = start.model.policy.log_std.detach().numpy()
            np.testing.assert_array_equal(got, np.full_like(learnt, -1.25) if reset else learnt)
            np.testing.assert_array_equal(start.model.policy.action_net.weight.detach().numpy(),
                                          source.policy.action_net.weight.detach().numpy())
        finally:
            start.lock.release()
            start.model.get_env().close()
    assert not np.allclose(learnt, -1.25)  # the two cases differ


def test_trained_agent_refusals(tmp_path_factory, tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    stand = runs.RunArtifacts(trained_run(tulip_gym.ENV_IDS[0], tmp_path_factory))
    with pytest.raises(SystemExit):  # another env's observation
        train_main(["--env", "TulipGetUp-v0", "--run-dir", str(tmp_path / "a"), "-i", str(stand.model), *TINY])
    assert "observations of shape (64,), the env has (75,)" in capsys.readouterr().err  # the statistics' check
    assert not (tmp_path / "a").exists() or not any((tmp_path / "a").iterdir())
    with pytest.raises(SystemExit):
        train_main(["--env", tulip_gym.ENV_IDS[0], "--run-dir", str(tmp_path / "b"), "-i", str(tmp_path / "no.zip")])
    assert "no such model file" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        train_main(["--resume", str(stand.root), "-i", str(stand.model)])
    assert "give one of them" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        train_main(["--env", tulip_gym.ENV_IDS[0], "--run-dir", str(tmp_path / "c"), "--reset-log-std", *TINY])
    assert "--reset-log-std only applies to --trained-agent" in capsys.readouterr().err


def test_every_evaluation_runs_the_same_episodes(tmp_path) -> None:
    """The periodic evaluation re-seeds its env: a policy that hardly changes (learning rate
    1e-12, no observation normalization whose statistics would move) scores the same at every
    evaluation, episode for episode; with SB3's default the
    env's generators would go on and each evaluation draw other episodes (reset noise, pushes)."""
    run_dir = tmp_path / "run"
    argv = ["--env", "TulipStand-v0", "--total-timesteps", "384", "--run-dir", str(run_dir), *TINY,
            "-p", "n_eval_episodes=2", "-p", "learning_rate=1e-12", "-p", "normalize=false", "--seed", "3"]
    assert train_main(argv) == 0
    data = np.load(run_dir / "eval" / "evaluations.npz")
    results = data["results"]
    assert len(results) == 3
    np.testing.assert_allclose(results, np.broadcast_to(results[0], results.shape), rtol=1e-6)
    assert abs(results[0, 0] - results[0, 1]) > 1e-3 * abs(results[0, 0])  # two different episodes


CURRICULUM_KWARGS = ("-p", "env_kwargs.terrain=rough", "-p", "env_kwargs.terrain_params={amplitude: 0.015, lanes: 3}",
                     "-p", "env_kwargs.terrain_curriculum=true", "-p", "env_kwargs.terrain_init_level=2",
                     "-p", "env_kwargs.terrain_demote_fraction=0.5")


def test_a_terrain_curriculum_trains_and_its_evaluations_run_the_same_episodes(tmp_path) -> None:
    """Under ``terrain_curriculum`` the training envs move between lanes, the evaluation env does
    not (the curriculum is off there: its lanes are drawn, the same ones every evaluation), so
    an unchanging policy scores the same at every evaluation; the training logs its envs' mean
    lane through TerrainLevelLog."""
    run_dir = tmp_path / "run"
    argv = ["--env", "TulipStand-v0", "--total-timesteps", "384", "--run-dir", str(run_dir), *TINY,
            "-p", "n_eval_episodes=2", "-p", "learning_rate=1e-12", "-p", "normalize=false", "--seed", "3",
            *CURRICULUM_KWARGS]
    assert train_main(argv) == 0
    results = np.load(run_dir / "eval" / "evaluations.npz")["results"]
    np.testing.assert_allclose(results, np.broadcast_to(results[0], results.shape), rtol=1e-6)
    cfg = yaml.safe_load((run_dir / "config.yml").read_text())["TulipStand-v0"]
    assert cfg["env_kwargs"]["terrain_curriculum"] is True
    cbs = callbacks.training_callbacks(runs.RunArtifacts(tmp_path / "other"), {**cfg, "eval_freq": 0}, "TulipStand-v0",
                                       2, 3)
    assert [type(cb) for cb in cbs if isinstance(cb, callbacks.TerrainLevelLog)] == [callbacks.TerrainLevelLog]
    env = factory.evaluation_env("TulipStand-v0", cfg, seed=1, n_envs=1)
    assert env.get_attr("terrain_curriculum") == [False] and env.get_attr("terrain_init_level") == [0]
    assert env.get_attr("terrain_demote_fraction") == [1.0]
    env.close()


def test_terrain_level_log_records_the_mean_lane() -> None:
    class Logger:
        def __init__(self) -> None:
            self.records: dict[str, float] = {}

        def record(self, key: str, value: float) -> None:
            self.records[key] = value

    cb = callbacks.TerrainLevelLog()
    log = Logger()
    cb.model = type("Model", (), {"logger": log})()
    cb.locals = {"infos": [{"terrain_level": 1}, {"terrain_level": 4}, {}]}
    cb._on_rollout_end()
    assert log.records == {"rollout/terrain_level": 2.5}
    log.records.clear()
    cb.locals = {"infos": [{}, {}]}
    cb._on_rollout_end()
    assert log.records == {}
