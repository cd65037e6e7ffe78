"""Warm starts from an exported policy (tulip_gym/rl/export_start.py, ``train/ppo.py -i
<export folder>``): the new run's actor and statistics act as the export; the actor is held
still during the critic warm-up (FreezeActor) and trains after it; refusals name the problem."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from ppo_helpers import TINY, trained_run
from stable_baselines3 import PPO

import tulip_gym  # noqa: F401
from tulip_gym.policy import OnnxPolicy, env_interface
from tulip_gym.rl import trainer
from tulip_gym.rl.callbacks import FreezeActor
from tulip_gym.rl.cli import train_main, train_parser
from tulip_gym.rl.errors import ConfigError
from tulip_gym.rl.export import export
from tulip_gym.rl.export_start import read_export
from tulip_gym.rl.transfer import observation_entry_names, shared_pairs

ROOT = Path(__file__).resolve().parents[1]
SHIPPED_WALK = ROOT / "policies" / "TulipWalk-v1"
_EXPORTS: dict[str, Path] = {}


def _export_of(env_id: str, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An export of a tiny trained run of ``env_id`` (made once per session)."""
    if env_id not in _EXPORTS:
        out = tmp_path_factory.mktemp(f"export_{env_id}")
        export(trained_run(env_id, tmp_path_factory), out)
        _EXPORTS[env_id] = out
    return _EXPORTS[env_id]


def _prepare(argv: list[str]) -> tuple[trainer.Start, object]:
    args = train_parser().parse_args(argv)
    return trainer.prepare(args, argv, {}), args


def _actions(model: PPO, obs: np.ndarray) -> np.ndarray:
    """The new run's deterministic action for a raw observation, through its own statistics."""
    x = model.get_env().normalize_obs(obs[None])
    action, _ = model.predict(x, deterministic=True)
    return action[0]


@pytest.mark.slow
def test_export_start_acts_as_the_export(tmp_path_factory, tmp_path) -> None:
    """Same interface: the actor's parameters are the graph's, the statistics its mean and
    variance, and the new model's actions those of the ONNX policy along an episode."""
    env_id = "TulipStand-v0"
    folder = _export_of(env_id, tmp_path_factory)
    policy = OnnxPolicy.load(folder)
    start, args = _prepare(["--env", env_id, "--run-dir", str(tmp_path / "r"), "-i", str(folder), *TINY])
    try:
        exported = read_export(folder)
        state = start.model.policy.state_dict()
        for key, value in exported.actor.items():
            np.testing.assert_array_equal(state[key].numpy(), value, err_msg=key)
        venv = start.model.get_env()
        np.testing.assert_allclose(venv.obs_rms.mean, exported.obs_mean, rtol=0, atol=0)
        np.testing.assert_allclose(1.0 / np.sqrt(venv.obs_rms.var + venv.epsilon), exported.obs_inv_std, rtol=1e-6)
        env = policy.make_env()
        obs, _ = env.reset(seed=3)
        for _ in range(40):
            a_new = _actions(start.model, obs)
            np.testing.assert_allclose(a_new, policy(obs), atol=2e-5)
            obs, *_ = env.step(a_new)
        assert args.critic_warmup == trainer.EXPORT_CRITIC_WARMUP  # the default for an export, saved in args.json
    finally:
        start.lock.release()
        start.model.get_env().close()


def _config_without_offsets(tmp_path: Path) -> Path:
    """configs/ppo.yaml with TulipWalk-v1's command offsets (and their log-std callback) removed:
    a 12-action TulipWalk-v1 (the interface of the first shipped v1 policy)."""
    import yaml

    cfg = yaml.safe_load((ROOT / "configs" / "ppo.yaml").read_text())
    entry = cfg["TulipWalk-v1"]
    entry.pop("callback")
    entry["env_kwargs"].pop("command_offset")
    out = tmp_path / "ppo_no_offsets.yaml"
    out.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return out


@pytest.mark.slow
def test_exported_walk_policy_carries_over_to_command_offsets(tmp_path) -> None:
    """An export of TulipWalk-v1 without command offsets (12 actions) into a run with them (15
    actions, configs/ppo.yaml): its joint actions are the export's on the shared observation
    entries, the three command entries 0."""
    config = _config_without_offsets(tmp_path)
    run = tmp_path / "src"
    assert train_main(["--config", str(config), "--env", "TulipWalk-v1", "--run-dir", str(run),
                       "--total-timesteps", "128", *TINY]) == 0
    export(run, tmp_path / "export")
    policy = OnnxPolicy.load(tmp_path / "export")
    assert len(policy.spec.interface()["action_names"]) == 12
    start, _ = _prepare(["--env", "TulipWalk-v1", "--run-dir", str(tmp_path / "r"), "-i", str(tmp_path / "export"),
                         *TINY])
    try:
        offset = start.cfg["env_kwargs"]["command_offset"]
        env = gym.make("TulipWalk-v1", **{**policy.spec.env_kwargs, "command_offset": tuple(offset)})
        new_names = observation_entry_names(env_interface(env))
        old_names = observation_entry_names(policy.spec.interface())
        d, s = shared_pairs(new_names, old_names)  # export's entries, picked from the new observation
        assert len(d) == len(old_names) == 70 and len(new_names) == 73
        obs, _ = env.reset(seed=5)
        for _ in range(25):
            a_new = _actions(start.model, obs)
            old_obs = np.empty(len(old_names), dtype=np.float32)
            old_obs[d] = obs[s]
            np.testing.assert_allclose(a_new[:12], policy(old_obs), atol=2e-5)
            assert np.all(a_new[12:] == 0.0)
            obs, *_ = env.step(a_new)
    finally:
        start.lock.release()
        start.model.get_env().close()


def _params(module: torch.nn.Module) -> list[np.ndarray]:
    return [p.detach().numpy().copy() for p in module.parameters()]


@pytest.mark.parametrize("until, actor_moves", [(10**9, False), (128, True)])
def test_freeze_actor_holds_the_actor_while_the_critic_learns(until: int, actor_moves: bool) -> None:
    """Two rollouts of 128 steps: held throughout, the actor's parameters and log std are
    bit for bit the initial ones while the critic's change; released after the first
    rollout, the actor changes in the second update."""
    env = gym.make("TulipStand-v0")
    model = PPO("MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=2, learning_rate=1e-3, seed=0, device="cpu",
                policy_kwargs=dict(net_arch=dict(pi=[16], vf=[16])))
    pi, head, vf = (_params(m) for m in (model.policy.mlp_extractor.policy_net, model.policy.action_net,
                                         model.policy.mlp_extractor.value_net))
    log_std = model.policy.log_std.detach().numpy().copy()
    cb = FreezeActor(until)
    model.learn(256, callback=cb)
    same = [np.array_equal(a, b) for a, b in zip(pi + head, _params(model.policy.mlp_extractor.policy_net)
                                                  + _params(model.policy.action_net))]
    assert all(same) != actor_moves
    assert np.array_equal(log_std, model.policy.log_std.detach().numpy()) != actor_moves
    assert not any(np.array_equal(a, b) for a, b in zip(vf, _params(model.policy.mlp_extractor.value_net)))
    assert not cb.frozen and all(p.requires_grad for p in model.policy.parameters())  # released at the end


def test_export_start_refusals(tmp_path_factory, tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):  # another env id
        train_main(["--env", "TulipGetUp-v1", "--run-dir", str(tmp_path / "a"), "-i", str(SHIPPED_WALK), *TINY])
    assert "an export of TulipWalk-v1, this run trains TulipGetUp-v1" in capsys.readouterr().err
    assert not (tmp_path / "a").exists()
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "policy.json").write_text((SHIPPED_WALK / "policy.json").read_text())
    (broken / "policy.onnx").write_bytes(b"not a graph")
    with pytest.raises(ConfigError, match="cannot read .*policy.onnx"):
        read_export(broken)
    with pytest.raises(SystemExit):
        train_main(["--env", "TulipWalk-v1", "--run-dir", str(tmp_path / "b"), "--critic-warmup", "10", *TINY])
    assert "--critic-warmup only applies to --trained-agent" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        train_main(["--env", "TulipWalk-v1", "--run-dir", str(tmp_path / "c"), "-i", str(SHIPPED_WALK),
                    "--critic-warmup", "-1", *TINY])
    assert "--critic-warmup must be >= 0" in capsys.readouterr().err


@pytest.mark.slow
def test_a_resume_inside_the_warm_up_keeps_the_actor_held(tmp_path_factory, tmp_path) -> None:
    """--critic-warmup is the run's own: a resume before it ends trains the critic only, so the
    resumed run's final actor is still the export's (args.json records the warm-up)."""

    folder = _export_of("TulipStand-v0", tmp_path_factory)
    run = tmp_path / "r"
    assert train_main(["--env", "TulipStand-v0", "--run-dir", str(run), "-i", str(folder), "--critic-warmup",
                       "1000000", "--total-timesteps", "128", *TINY]) == 0
    assert json.loads((run / "args.json").read_text())["critic_warmup"] == 1000000
    assert train_main(["--resume", str(run), "--total-timesteps", "256"]) == 0
    model = PPO.load(run / "model.zip", device="cpu")
    assert model.num_timesteps == 256
    state = model.policy.state_dict()
    for key, value in read_export(folder).actor.items():
        np.testing.assert_array_equal(state[key].numpy(), value, err_msg=key)


def _without_net_arch(argv: list[str]) -> list[str]:
    """``argv`` less its ``-p policy_kwargs.net_arch=...`` pair (the shipped export's networks)."""
    i = argv.index(next(a for a in argv if a.startswith("policy_kwargs.net_arch")))
    return argv[:i - 1] + argv[i + 1:]


def test_new_observation_entries_get_measured_statistics(tmp_path) -> None:
    """The shipped export (no heading entry) into a run that observes its heading with 0.05 rad
    of noise, standing (the zero command, no pushes): the new entry's normalization is that of the env (a mean of a few hundredths of a
    radian, a variance of about the noise's 0.05^2), not the placeholder (0, 1); the shared
    entries keep the export's mean; the count is the rollout's samples."""
    from tulip_gym.rl.export_start import read_export
    from tulip_gym.rl.transfer import MEASURE_STEPS

    start, _ = _prepare(["--env", "TulipWalk-v1", "--run-dir", str(tmp_path / "r"), "-i", str(SHIPPED_WALK),
                         "-p", "env_kwargs.observe_heading=true", "-p", "env_kwargs.sensor_noise={heading: 0.05}",
                         "-p", "env_kwargs.command=[0.0, 0.0, 0.0]", "-p", "env_kwargs.push_force=0.0",
                         *_without_net_arch(TINY)])
    try:
        venv = start.model.get_env()
        rms = venv.obs_rms
        layout = json.loads((SHIPPED_WALK / "policy.json").read_text())["observation_layout"]
        shared = sum(n for name, n in layout if name != "gravity_lowpass")  # the run has no filter
        assert rms.mean.shape == (shared + 1,)  # the export's entries this run has, and heading_error, last
        # the noise alone gives 0.05^2; the carried policy turns the robot by a degree or two
        assert abs(rms.mean[-1]) < 0.05 and rms.mean[-1] != 0.0
        assert 0.7 * 0.05 ** 2 < rms.var[-1] < 3.0 * 0.05 ** 2
        offsets = np.cumsum([0] + [n for _, n in layout])
        kept = np.concatenate([np.arange(offsets[i], offsets[i] + n) for i, (name, n) in enumerate(layout)
                               if name != "gravity_lowpass"])
        np.testing.assert_allclose(rms.mean[:-1], read_export(SHIPPED_WALK).obs_mean[kept], rtol=0, atol=0)
        assert rms.count == 2 * MEASURE_STEPS  # TINY's 2 envs
    finally:
        start.lock.release()
        start.model.get_env().close()
