"""Nothing untrusted is unpickled (issue 10, point 9): pickle-free statistics, signed model
zips, --trust for anything else, and a policy_kwargs parser without eval."""

from __future__ import annotations

import base64
import io
import json
import os
import pathlib
import pickle
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch.nn as nn
from ppo_helpers import trained_run

from tulip_gym.policy import OnnxPolicy
from tulip_gym.rl import artifacts
from tulip_gym.rl.artifacts import read_model_pair, record_path
from tulip_gym.rl.cli import eval_main, export_main, train_main
from tulip_gym.rl.config import DEFAULT_CONFIG, load_config
from tulip_gym.rl.errors import ArtifactError, ConfigError, DamagedArtifactError, UntrustedArtifactError
from tulip_gym.rl.factory import make_vec_env
from tulip_gym.rl.kwargs_syntax import format_kwargs_string, parse_kwargs_string
from tulip_gym.rl.runs import RunArtifacts
from tulip_gym.rl.stats import NormStats

pytestmark = pytest.mark.slow  # integration tier: tiny trainings, scripts, evaluations

ENV = "TulipStand-v0"
SHIPPED = Path(__file__).resolve().parents[1] / "policies"


class _Touch:
    """Unpickling this creates ``target``: what a crafted pickle could do (or worse)."""

    def __init__(self, target: Path) -> None:
        self.target = target

    def __reduce__(self):
        return (pathlib.Path.touch, (self.target,))


def _payload(target: Path) -> bytes:
    data = pickle.dumps(_Touch(target))
    probe = target.with_name(target.name + "_probe")
    pickle.loads(pickle.dumps(_Touch(probe)))  # the payload is live: unpickled, it writes a file
    assert probe.is_file()
    probe.unlink()
    return data


@pytest.fixture
def run_copy(tmp_path_factory, tmp_path) -> RunArtifacts:
    dst = tmp_path / "run"
    shutil.copytree(trained_run(ENV, tmp_path_factory), dst)
    return RunArtifacts(dst)


def _refused(capsys, call) -> str:
    with pytest.raises(SystemExit) as exc:
        call()
    assert exc.value.code == 2
    return capsys.readouterr().err


# ------------------------------------------------------------------ planted pickles never run
def test_planted_vecnormalize_pkl_is_never_unpickled(run_copy, tmp_path, capsys) -> None:
    run = run_copy
    pwned = tmp_path / "pwned"
    shutil.rmtree(run.checkpoints)  # no intact checkpoint to fall back to
    run.vecnormalize.unlink()
    (run.root / "vecnormalize.pkl").write_bytes(_payload(pwned))
    calls = {
        "evaluate": lambda: eval_main(["--policy", str(run.root), "--episodes", "1", "--no-progress",
                                       "--out", str(tmp_path / "ev")]),
        "export": lambda: export_main([str(run.root), "--out", str(tmp_path / "onnx")]),
        "resume": lambda: train_main(["--resume", str(run.root), "--total-timesteps", "384", "--no-progress"]),
    }
    for name, call in calls.items():
        err = _refused(capsys, call)
        assert f"refusing to unpickle {run.root / 'vecnormalize.pkl'}" in err, name
        assert "--trust" in err and "ONNX" in err, name
    assert not pwned.exists()
    assert not (tmp_path / "ev").exists() and not (tmp_path / "onnx").exists()


def _crafted_zip(real: Path, dst: Path, target: Path) -> None:
    """``real`` with a cloudpickled ``_Touch(target)`` in its data JSON (SB3 unpickles it on load)."""
    with zipfile.ZipFile(io.BytesIO(real.read_bytes())) as src, zipfile.ZipFile(dst, "w") as out:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "data":
                d = json.loads(data)
                d["policy_kwargs"] = {":type:": "<class 'dict'>",
                                      ":serialized:": base64.b64encode(pickle.dumps(_Touch(target))).decode()}
                data = json.dumps(d).encode()
            out.writestr(item, data)


def test_crafted_model_zip_never_runs(run_copy, tmp_path, capsys) -> None:
    from stable_baselines3.common.save_util import json_to_data

    run = run_copy
    pwned = tmp_path / "pwned"
    probe = tmp_path / "probe.zip"
    _crafted_zip(run.model, probe, tmp_path / "probe_ran")
    with zipfile.ZipFile(probe) as z:
        json_to_data(z.read("data").decode())  # what PPO.load does with it: the payload runs
    assert (tmp_path / "probe_ran").is_file()

    _crafted_zip(run.model, run.model, pwned)  # replaced, its old signature record kept
    err = _refused(capsys, lambda: export_main([str(run.root), "--out", str(tmp_path / "onnx")]))
    assert f"{run.model} does not match its signature record" in err
    record_path(run.model).unlink()  # no record at all
    err = _refused(capsys, lambda: eval_main(["--policy", str(run.model), "--episodes", "1",
                                              "--no-progress", "--out", str(tmp_path / "ev")]))
    assert f"refusing to load {run.model}" in err and "no signature record" in err and "--trust" in err
    assert train_main(["--resume", str(run.root), "--total-timesteps", "384", "--no-progress"]) == 0
    assert f"cannot resume from {run.model}: refusing to load" in capsys.readouterr().out
    assert not pwned.exists()


def test_stats_npz_with_an_object_array_is_refused(tmp_path) -> None:
    pwned = tmp_path / "pwned"
    stats = NormStats.from_bytes(RunArtifacts(SHIPPED / "TulipWalk-v0" / "sb3").vecnormalize.read_bytes(), "s")
    arrays = dict(np.load(io.BytesIO(stats.to_bytes())))
    arrays["obs_mean"] = np.array([_Touch(pwned)], dtype=object)
    path = tmp_path / "vecnormalize.npz"
    np.savez(path, **arrays)
    with pytest.raises(DamagedArtifactError, match="vecnormalize.npz"):
        NormStats.from_bytes(path.read_bytes(), path)
    assert not pwned.exists()


# ------------------------------------------------------------------ shipped policies and keys
def test_shipped_sb3_policies_need_trust_and_match_their_onnx(tmp_path, capsys) -> None:
    for env_id in ("TulipWalk-v0", "TulipGetUp-v0"):
        sb3 = SHIPPED / env_id / "sb3"
        assert not list(sb3.glob("*.pkl"))  # statistics are shipped pickle-free
        err = _refused(capsys, lambda: export_main([str(sb3), "--out", str(tmp_path / env_id)]))
        assert f"refusing to load {sb3 / 'model.zip'}" in err and "ONNX" in err
        assert export_main([str(sb3), "--out", str(tmp_path / env_id), "--trust"]) == 0
        said = [line for line in capsys.readouterr().out.splitlines() if line.startswith("--trust:")]
        assert len(said) == 1 and "model.zip" in said[0]
        # the npz statistics are the shipped ones: re-exported actions equal the shipped ONNX's
        fresh, shipped = OnnxPolicy.load(tmp_path / env_id), OnnxPolicy.load(SHIPPED / env_id)
        stats = NormStats.from_bytes((sb3 / "vecnormalize.npz").read_bytes(), sb3)
        rng = np.random.default_rng(0)
        obs = stats.obs_rms.mean + np.sqrt(stats.obs_rms.var) * rng.normal(0, 3, (200, stats.obs_rms.mean.size))
        assert np.max(np.abs(fresh(obs) - shipped(obs))) < 1e-6


def test_another_machines_signature_is_not_trusted(run_copy, tmp_path, monkeypatch, capsys) -> None:
    run = run_copy
    read_model_pair(run.model, run.vecnormalize)  # this session's key: verified
    monkeypatch.setenv(artifacts.TRUST_KEY_ENV, str(tmp_path / "other.key"))
    artifacts.ensure_trust_key()
    with pytest.raises(UntrustedArtifactError, match="not signed with this machine's key"):
        read_model_pair(run.model, run.vecnormalize)
    pair = read_model_pair(run.model, run.vecnormalize, trust=True)
    assert not pair.signed and pair.stats is not None
    assert "--trust: loading" in capsys.readouterr().out


def test_trust_key_is_private(run_copy, tmp_path, monkeypatch) -> None:
    key = tmp_path / "cfg" / "trust.key"
    monkeypatch.setenv(artifacts.TRUST_KEY_ENV, str(key))
    with pytest.raises(UntrustedArtifactError):  # checking a signature never creates a key
        read_model_pair(run_copy.model, run_copy.vecnormalize)
    assert not key.exists()
    assert artifacts.ensure_trust_key() == key
    first = key.read_text()
    assert key.stat().st_mode & 0o777 == 0o600 and len(bytes.fromhex(first.strip())) == 32
    artifacts.ensure_trust_key()
    assert key.read_text() == first  # created once
    os.chmod(key, 0o644)
    with pytest.raises(ArtifactError, match=f"chmod 600 {key}"):
        read_model_pair(run_copy.model, run_copy.vecnormalize)


# ------------------------------------------------------------------ statistics format
def test_stats_round_trip_reproduces_vec_normalize(tmp_path) -> None:
    from stable_baselines3.common.vec_env import VecNormalize

    venv = make_vec_env(ENV, 2, 0, {}, "dummy")
    vn = VecNormalize(venv, clip_obs=3.0, gamma=0.95)
    vn.reset()
    for _ in range(30):
        vn.step(np.zeros((2, *venv.action_space.shape), dtype=np.float32))
    stats = NormStats.from_bytes(NormStats.from_vec_normalize(vn).to_bytes(), "mem")
    rebuilt = stats.to_vec_normalize(make_vec_env(ENV, 2, 0, {}, "dummy"), training=False)
    for name in ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "gamma", "epsilon"):
        assert getattr(rebuilt, name) == getattr(vn, name), name
    for part in ("obs_rms", "ret_rms"):
        a, b = getattr(vn, part), getattr(rebuilt, part)
        assert np.array_equal(a.mean, b.mean) and np.array_equal(a.var, b.var) and a.count == b.count
    obs = np.random.default_rng(1).normal(0, 5, (64, venv.observation_space.shape[0]))
    assert np.array_equal(stats.normalize_obs(obs), vn.normalize_obs(obs))
    assert np.array_equal(rebuilt.normalize_reward(np.array([3.0, -1.0])), vn.normalize_reward(np.array([3.0, -1.0])))
    vn.close()
    rebuilt.close()


@pytest.mark.parametrize("key", ["settings", "obs_var", "ret_count"])
def test_stats_file_missing_a_key_is_named(key, tmp_path) -> None:
    stats = NormStats.from_bytes((SHIPPED / "TulipWalk-v0" / "sb3" / "vecnormalize.npz").read_bytes(), "s")
    arrays = dict(np.load(io.BytesIO(stats.to_bytes())))
    del arrays[key]
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    with pytest.raises(DamagedArtifactError, match=f"f.npz lacks key.*{key}"):
        NormStats.from_bytes(buf.getvalue(), "f.npz")


# ------------------------------------------------------------------ policy_kwargs without eval
@pytest.mark.parametrize("text, piece", [
    ("().__class__.__base__.__subclasses__()", "().__class__.__base__.__subclasses__()"),
    ("dict(x=().__class__.__base__.__subclasses__())", "().__class__.__base__.__subclasses__()"),
    ("__import__('os').system('touch /tmp/x')", "__import__('os').system('touch /tmp/x')"),
    ("dict(x=open('f'))", "open('f')"),
    ("dict(a=nn.Tanh())", "nn.Tanh()"),
    ("dict(a=nn.Module)", "nn.Module"),
    ("dict(a=nn.Tanh.__init__)", "nn.Tanh.__init__"),
    ("dict(a=1 + 2)", "1 + 2"),
    ("dict(a=[i for i in range(3)])", "[i for i in range(3)]"),
    ("dict(a=lambda: 0)", "lambda: 0"),
    ("dict(**{'a': 1})", "**"),
    ("{1: 2}", "1"),
    ("dict(a=x)", "x"),
    ("dict(a=b'x')", "b'x'"),
    ("dict(a=1, a=2)", "'a' is given twice"),
    ("[1, 2]", "not a dict"),
    ("dict(a=", "cannot parse"),
])
def test_policy_kwargs_parser_rejects_code(text: str, piece: str) -> None:
    with pytest.raises(ConfigError) as exc:
        parse_kwargs_string(text)
    assert piece in str(exc.value)


def test_policy_kwargs_parser_accepts_the_allowed_forms() -> None:
    import torch

    parsed = parse_kwargs_string(
        "dict(a=-1.5, b=[1, -2], c=(3,), d={'k': None}, e=True, f='s', g=nn.SiLU, h=th.optim.Adam, "
        "i=dict(pi=[8], vf=[]))")
    assert parsed == {"a": -1.5, "b": [1, -2], "c": (3,), "d": {"k": None}, "e": True, "f": "s",
                      "g": nn.SiLU, "h": torch.optim.Adam, "i": {"pi": [8], "vf": []}}
    assert parse_kwargs_string(format_kwargs_string(parsed)) == parsed


def test_shipped_config_parses_to_the_same_values() -> None:
    """The values written in configs/ppo.yaml, spelled out here by hand."""
    expected = {
        "TulipStand-v0": dict(log_std_init=-1.5, ortho_init=False, activation_fn=nn.Tanh,
                              net_arch=dict(pi=[128, 128], vf=[128, 128])),
        "TulipGetUp-v0": dict(log_std_init=-2.5, ortho_init=True, activation_fn=nn.Tanh,
                              net_arch=dict(pi=[256, 256], vf=[256, 256])),
        "TulipWalk-v0": dict(log_std_init=-2.0, ortho_init=True, activation_fn=nn.Tanh,
                             net_arch=dict(pi=[256, 256], vf=[256, 256])),
    }
    for env_id, kwargs in expected.items():
        cfg = load_config(DEFAULT_CONFIG, env_id)
        assert parse_kwargs_string(cfg["policy_kwargs"]) == kwargs
