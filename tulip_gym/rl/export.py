"""Export a trained run to ``policy.onnx`` + ``policy.json`` for :mod:`tulip_gym.policy`.

The graph computes, for a batch of float32 observations,

    x = clip((obs - mean) / sqrt(var + eps), -clip_obs, clip_obs)      (VecNormalize)
    action = clip(mu(x), -1, 1)                                         (deterministic action)

with ``mu`` the actor's mean (features -> actor MLP -> action_net), exactly what SB3's
``predict(deterministic=True)`` returns for a Box action space.

The SB3 zip is loaded with :func:`tulip_gym.rl.runs.load_run`: one not written by a run on this
machine can run code when loaded and needs ``trust``. The ONNX + JSON written here holds no
code and is the form to share.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from tulip_gym.policy import ONNX_FILE, SPEC_FILE, PolicySpec
from tulip_gym.rl.errors import ConfigError
from tulip_gym.rl.runs import LoadedRun, load_run
from tulip_gym.robot import params as P

__all__ = ["export", "actor_module", "OPSET"]

OPSET = 17


def actor_module(run: LoadedRun):
    """A torch module: normalized deterministic actor of ``run`` (see module doc)."""
    import torch
    from gymnasium import spaces
    from stable_baselines3.common.distributions import DiagGaussianDistribution

    policy = run.model.policy
    if not isinstance(policy.action_space, spaces.Box):
        raise ValueError(f"only Box action spaces can be exported, got {policy.action_space}")
    if not isinstance(policy.action_dist, DiagGaussianDistribution) or getattr(policy, "squash_output", False):
        raise ValueError("only unsquashed diagonal Gaussian policies (PPO without gSDE) are exported")
    obs_dim = int(np.prod(policy.observation_space.shape))
    norm = run.obs_normalizer
    if norm is not None and norm.norm_obs:
        mean = np.asarray(norm.obs_rms.mean, dtype=np.float64)
        std = np.sqrt(np.asarray(norm.obs_rms.var, dtype=np.float64) + norm.epsilon)
        clip = float(norm.clip_obs)
    else:
        mean, std, clip = np.zeros(obs_dim), np.ones(obs_dim), float("inf")
    low = torch.as_tensor(policy.action_space.low, dtype=torch.float32)
    high = torch.as_tensor(policy.action_space.high, dtype=torch.float32)

    class OnnxActor(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.policy = policy
            self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32))
            self.register_buffer("inv_std", torch.as_tensor(1.0 / std, dtype=torch.float32))
            self.register_buffer("low", low)
            self.register_buffer("high", high)
            self.clip = clip

        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            x = (obs - self.mean) * self.inv_std
            if np.isfinite(self.clip):
                x = torch.clamp(x, -self.clip, self.clip)
            features = self.policy.extract_features(x, self.policy.pi_features_extractor)
            latent = self.policy.mlp_extractor.forward_actor(features)
            action = self.policy.action_net(latent)
            return torch.maximum(torch.minimum(action, self.high), self.low)

    return OnnxActor().eval(), obs_dim


def export(run_or_model: str | Path, out: str | Path, which: str = "final", trust: bool = False,
           env_kwargs: Mapping[str, Any] | None = None) -> Path:
    """Write ``policy.onnx`` and ``policy.json`` for a run (or model file) into ``out``
    (``trust``: see :func:`tulip_gym.rl.runs.load_run`).

    ``env_kwargs``: settings the exported policy runs with over its training kwargs (e.g. the
    path hold's gain at inference, ``{"path_gain": 3.0}``); they go into ``policy.json``'s
    ``env_kwargs`` and are listed in its ``extra["env_kwargs_at_export"]``, the run keeps its
    training config. A key the env rejects, or one that changes the observation's size, raises
    a :class:`~tulip_gym.rl.errors.ConfigError` before anything is written to ``out``."""
    import torch

    run = load_run(run_or_model, which, trust=trust)
    module, obs_dim = actor_module(run)
    changed = dict(env_kwargs or {})
    kwargs = {**run.env_kwargs, **changed}
    try:
        env = gym.make(run.env_id, **kwargs)
    except (TypeError, ValueError) as exc:
        if not changed:
            raise
        raise ConfigError(f"{run.env_id} rejects the export's env kwargs {changed}: {exc}") from None
    try:
        spec = _spec(run, env.unwrapped, kwargs, changed)
    finally:
        env.close()
    if spec.obs_dim != obs_dim:
        problem = f"{run.env_id} observations have {spec.obs_dim} entries, the model takes {obs_dim}"
        if changed:
            raise ConfigError(f"{problem} (with the export's env kwargs {changed})")
        raise ValueError(problem)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    dummy = torch.zeros(1, obs_dim, dtype=torch.float32)
    with torch.no_grad(), warnings.catch_warnings():
        # The TorchScript exporter is deprecated in favour of dynamo, which needs onnxscript
        # (not a dependency); for a plain MLP both give the same graph.
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(module, (dummy,), str(out / ONNX_FILE), input_names=["obs"], output_names=["action"],
                          dynamic_axes={"obs": {0: "batch"}, "action": {0: "batch"}},
                          opset_version=OPSET, dynamo=False)
    (out / SPEC_FILE).write_text(spec.to_json() + "\n")
    return out


def _spec(run: LoadedRun, base: Any, env_kwargs: Mapping[str, Any], changed: Mapping[str, Any]) -> PolicySpec:
    import stable_baselines3

    import tulip_gym

    version = int(run.env_id.rsplit("-v", 1)[1]) if "-v" in run.env_id else 0
    norm = run.obs_normalizer
    return PolicySpec(
        env_id=run.env_id,
        env_version=version,
        observation_layout=[(k, int(n)) for k, n in base.observation_layout],
        action_scale=[float(x) for x in base.action_scale],
        joint_order=list(P.DRIVEN_JOINTS),
        task_actions=list(base.action_names[len(P.DRIVEN_JOINTS):]),
        control_rate_hz=float(1.0 / base.dt),
        residual=bool(base.residual),
        env_kwargs=dict(env_kwargs),
        extra={
            "source_model": str(run.model_path),
            "num_timesteps": int(run.model.num_timesteps),
            "obs_normalization_in_graph": bool(norm is not None and norm.norm_obs),
            "clip_obs": float(norm.clip_obs) if norm is not None else None,
            "action_clip": [-1.0, 1.0],
            "tulip_gym": tulip_gym.__version__,
            "stable_baselines3": stable_baselines3.__version__,
            "opset": OPSET,
            **({"env_kwargs_at_export": dict(changed)} if changed else {}),
        },
    )
