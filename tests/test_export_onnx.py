"""Export (eval/export.py = tulip_gym.rl.cli.export_main) + tulip_gym.policy: ONNX parity with SB3, runtime episodes, policy.json."""

from __future__ import annotations

import json
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from ppo_helpers import trained_run

import tulip_gym
from tulip_gym.policy import OnnxPolicy, PolicySpec, run_episode
from tulip_gym.rl.cli import export_main
from tulip_gym.rl.runs import load_run
from tulip_gym.robot import params as P

pytestmark = pytest.mark.slow  # integration tier: tiny trainings, scripts, evaluations

PARITY_TOL = 1e-5


def _exported(env_id: str, tmp_path_factory, from_scratch: bool = False):
    run = trained_run(env_id, tmp_path_factory, from_scratch)
    out = run.parent / "export"
    if not (out / "policy.onnx").is_file():
        assert export_main([str(run), "--out", str(out)]) == 0
    return run, out


def _rollout_obs(env_id: str, loaded, n: int, seed: int = 0) -> np.ndarray:
    """Observations the policy actually meets (its own rollout, resets on termination)."""
    env = gym.make(env_id, **loaded.env_kwargs)
    obs, _ = env.reset(seed=seed)
    out = []
    for _ in range(n):
        out.append(obs)
        obs, _, term, trunc, _ = env.step(loaded(obs))
        if term or trunc:
            obs, _ = env.reset()
    env.close()
    return np.array(out)


@pytest.mark.parametrize("env_id", tulip_gym.ENV_IDS)
def test_onnx_matches_sb3_predict(env_id: str, tmp_path_factory) -> None:
    run, out = _exported(env_id, tmp_path_factory)
    loaded = load_run(run)
    onnx = OnnxPolicy.load(out)
    obs = _rollout_obs(env_id, loaded, 150)
    rng = np.random.default_rng(0)
    mean, std = loaded.obs_normalizer.obs_rms.mean, np.sqrt(loaded.obs_normalizer.obs_rms.var)
    far = mean + std * rng.normal(0, 30, size=(50, obs.shape[1]))  # beyond clip_obs: clipping is in the graph
    for batch in (obs, far, obs[:1], obs[:7]):
        sb3_action, _ = loaded.model.predict(loaded.normalize(batch), deterministic=True)
        onnx_action = onnx(batch)
        assert onnx_action.shape == sb3_action.shape
        err = np.max(np.abs(onnx_action - sb3_action))
        assert err < PARITY_TOL, f"ONNX vs SB3 max |diff| {err:.2e}"
    assert np.all(np.abs(onnx(far)) <= 1.0)
    assert np.allclose(onnx(obs[3]), onnx(obs[:5])[3], atol=1e-7)  # unbatched == batched row


#: Control steps over which the two paths must give the same return. ONNX Runtime and torch
#: round float32 matrix products differently (~1e-7 in the action); contact events and the
#: get-up state machine's thresholds can amplify that into a different trajectory late in a
#: long episode (seen after 174 steps on one TulipGetUp seed), so the comparison covers the
#: first 2 s (50 Hz), where both paths must agree to 1e-4 (measured: up to ~1e-5).
RETURN_HORIZON = 100


@pytest.mark.parametrize("env_id", tulip_gym.ENV_IDS)
def test_runtime_episode_return_equals_sb3(env_id: str, tmp_path_factory) -> None:
    run, out = _exported(env_id, tmp_path_factory)
    loaded = load_run(run)
    onnx = OnnxPolicy.load(out)
    env = onnx.make_env()
    for seed in (5, 6):
        via_onnx = run_episode(env, onnx, seed=seed, max_steps=RETURN_HORIZON)
        via_sb3 = run_episode(env, loaded, seed=seed, max_steps=RETURN_HORIZON)
        assert via_onnx.length == via_sb3.length
        assert via_onnx.episode_return == pytest.approx(via_sb3.episode_return, rel=1e-4, abs=1e-6)
        # The energy term integrates |tau qd| at every physics step; standing, qd is near zero
        # and changes sign, so the ~1e-7 action differences move its sum by up to ~0.2 %.
        energy = {k: v for k, v in via_onnx.reward_terms.items() if k == "energy"}
        others = {k: v for k, v in via_onnx.reward_terms.items() if k != "energy"}
        assert others == pytest.approx({k: via_sb3.reward_terms[k] for k in others}, rel=1e-4, abs=1e-5)
        assert energy == pytest.approx({k: via_sb3.reward_terms[k] for k in energy}, rel=1e-2)
        assert via_onnx.metrics.keys() == via_sb3.metrics.keys()
    env.close()


@pytest.mark.parametrize("env_id", tulip_gym.ENV_IDS)
def test_policy_json_describes_the_env(env_id: str, tmp_path_factory) -> None:
    run, out = _exported(env_id, tmp_path_factory)
    spec = PolicySpec.from_json((out / "policy.json").read_text())
    loaded = load_run(run)
    env = gym.make(env_id, **loaded.env_kwargs)
    base = env.unwrapped
    assert spec.env_id == env_id and spec.env_version == int(env_id.rsplit("-v", 1)[1])
    assert spec.observation_layout == [(k, n) for k, n in base.observation_layout]
    assert spec.obs_dim == env.observation_space.shape[0]
    assert spec.joint_order == list(P.DRIVEN_JOINTS) and spec.action_dim == env.action_space.shape[0]
    assert spec.joint_order + spec.task_actions == env.unwrapped.action_names
    assert spec.action_scale == pytest.approx(list(base.action_scale))
    assert spec.control_rate_hz == pytest.approx(1.0 / base.dt)
    assert spec.residual is True and spec.env_kwargs == loaded.env_kwargs
    env.close()
    data = json.loads((out / "policy.json").read_text())
    data["surprise"] = 1
    with pytest.raises(ValueError, match="surprise"):
        PolicySpec.from_json(json.dumps(data))


def test_from_scratch_export_is_absolute(tmp_path_factory) -> None:
    env_id = tulip_gym.ENV_IDS[0]
    run, out = _exported(env_id, tmp_path_factory, from_scratch=True)
    onnx = OnnxPolicy.load(out)
    assert onnx.spec.residual is False
    env = onnx.make_env()
    assert env.unwrapped.residual is False
    residual_env = gym.make(env_id)
    with pytest.raises(ValueError, match="residual"):
        onnx.check_env(residual_env)
    loaded = load_run(run)
    obs = _rollout_obs(env_id, loaded, 40)
    sb3_action, _ = loaded.model.predict(loaded.normalize(obs), deterministic=True)
    assert np.max(np.abs(onnx(obs) - sb3_action)) < PARITY_TOL


def test_runtime_rejects_wrong_observation_shape(tmp_path_factory) -> None:
    _, out = _exported(tulip_gym.ENV_IDS[0], tmp_path_factory)
    onnx = OnnxPolicy.load(out)
    with pytest.raises(ValueError, match=str(onnx.spec.obs_dim)):
        onnx(np.zeros(onnx.spec.obs_dim + 1))


def test_runtime_needs_neither_torch_nor_sb3(tmp_path_factory) -> None:
    """A fresh interpreter runs the exported policy without importing torch or SB3."""
    _, out = _exported(tulip_gym.ENV_IDS[0], tmp_path_factory)
    code = (
        "import sys\n"
        "from tulip_gym.policy import OnnxPolicy, run_episode\n"
        f"p = OnnxPolicy.load({str(out)!r})\n"
        "r = run_episode(p.make_env(), p, seed=0, max_steps=20)\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('torch', 'stable_baselines3'))\n"
        "print(r.length, bad)\n"
        "sys.exit(1 if bad else 0)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert 1 <= int(proc.stdout.split()[0]) <= 20


def test_env_kwarg_at_export_sets_a_deployment_setting(tmp_path_factory, tmp_path, capsys) -> None:
    """``--env-kwarg path_gain=3.0``: policy.json's env_kwargs carry the new gain (listed in
    ``extra``), its env runs with it, the graph is the plain export's; a key the env rejects,
    or one that changes the observation's size, is refused naming it, and an export already in
    the folder is left as it was."""
    run, plain = _exported("TulipWalk-v1", tmp_path_factory)
    out = tmp_path / "held"
    assert export_main([str(run), "--out", str(out), "--env-kwarg", "path_gain=3.0"]) == 0
    spec = PolicySpec.from_json((out / "policy.json").read_text())
    assert spec.env_kwargs["path_gain"] == 3.0 and spec.extra["env_kwargs_at_export"] == {"path_gain": 3.0}
    assert load_run(run).env_kwargs.get("path_gain") != 3.0  # the run's config is not touched
    held, base = OnnxPolicy.load(out), OnnxPolicy.load(plain)
    env = held.make_env()
    assert env.unwrapped.task.config.path_gain == 3.0
    obs, _ = env.reset(seed=3)
    np.testing.assert_array_equal(held(obs), base(obs))
    env.close()
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    for bad, named in (("no_such_setting=1", "no_such_setting"), ("gravity_filter=0.5", "gravity_filter")):
        with pytest.raises(SystemExit):
            export_main([str(run), "--out", str(out), "--env-kwarg", bad])
        assert named in capsys.readouterr().err
        assert {p.name: p.read_bytes() for p in out.iterdir()} == before, named
