"""Warm starts from an exported policy (``policy.onnx`` + ``policy.json``), with no pickle.

The shipped policies are ONNX exports (:mod:`tulip_gym.rl.export`): the only form that is
safe to share, and the only one that survives when a run folder is gone. ``train/ppo.py -i
policies/TulipWalk-v1`` starts a new run from one:

* the **actor** (``mlp_extractor.policy_net.*`` and ``action_net.*``, stored in the graph
  under SB3's parameter names with a ``policy.`` prefix) is copied into the new model;
* the **observation statistics**: the graph's ``mean`` and ``inv_std`` = 1 / sqrt(var + eps)
  give var = 1 / inv_std^2 - eps (eps the new run's ``normalize`` epsilon), with a count of
  the export's ``num_timesteps`` (so the first rollouts barely move them); the return
  statistics start fresh (the export has none);
* the **critic** and the action **log std** are not in an export: the critic starts from the
  new run's initialization, the log std from its ``log_std_init`` / ``ActionLogStd``. An
  untrained critic gives meaningless advantages, so the trainer holds the actor still for the
  first ``--critic-warmup`` steps (:class:`tulip_gym.rl.callbacks.FreezeActor`) while the
  critic learns the copied policy's returns.

The export's ``policy.json`` names its env id and interface; the new run must train the same
env id, and where its observation or action entries differ (other task options) the weights
are carried over by name as for a model zip (:mod:`tulip_gym.rl.transfer`).

ONNX files are parsed as data (protobuf) only; nothing is executed or unpickled.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from tulip_gym.rl.errors import ConfigError

__all__ = ["ExportedActor", "is_export", "read_export", "ACTOR_PREFIX"]

#: the prefix of the actor's parameter names in an exported graph (the export's module holds
#: SB3's policy as ``self.policy``)
ACTOR_PREFIX = "policy."
_ACTOR_KEYS = ("mlp_extractor.policy_net.", "action_net.")


@dataclasses.dataclass(frozen=True)
class ExportedActor:
    """What an export holds for a warm start (see the module doc)."""

    path: Path  #: the export folder
    spec: Any  #: its :class:`~tulip_gym.policy.PolicySpec`
    actor: dict[str, np.ndarray]  #: SB3 policy parameter name -> value (float32)
    obs_mean: np.ndarray  #: (obs_dim,) the normalization's mean
    obs_inv_std: np.ndarray  #: (obs_dim,) 1 / sqrt(var + eps)
    num_timesteps: int  #: the exported model's step count (0 when the export does not say)

    def obs_var(self, epsilon: float) -> np.ndarray:
        """The normalization's variance for the new run's ``epsilon``, at least 0."""
        return np.maximum(1.0 / self.obs_inv_std.astype(np.float64) ** 2 - epsilon, 0.0)


def is_export(path: str | Path) -> bool:
    """Whether ``path`` names an export: a folder with ``policy.json`` or an ``.onnx`` file."""
    from tulip_gym.policy import SPEC_FILE

    p = Path(path)
    return p.suffix == ".onnx" or (p.is_dir() and (p / SPEC_FILE).is_file())


def read_export(path: str | Path) -> ExportedActor:
    """The actor, statistics and spec of the export at ``path`` (a folder or its ``.onnx``);
    ConfigError naming the file when it is missing or is not a :mod:`tulip_gym.rl.export` graph."""
    import onnx
    from onnx import numpy_helper

    from tulip_gym.policy import SPEC_FILE, PolicySpec

    folder = Path(path)
    if folder.suffix == ".onnx":
        folder = folder.parent
    spec_path = folder / SPEC_FILE
    if not spec_path.is_file():
        raise ConfigError(f"--trained-agent {path}: no {SPEC_FILE} in {folder} (an export is policy.onnx + "
                          f"{SPEC_FILE}, written by eval/export.py)")
    try:
        spec = PolicySpec.from_json(spec_path.read_text())
    except (ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"--trained-agent {path}: cannot read {spec_path} ({exc})") from None
    graph_path = folder / spec.onnx_file
    try:
        graph = onnx.load(str(graph_path), load_external_data=False).graph
    except Exception as exc:  # noqa: BLE001  (OSError, protobuf's DecodeError, ...: all mean "not readable")
        raise ConfigError(f"--trained-agent {path}: cannot read {graph_path} ({exc})") from None
    tensors = {t.name: numpy_helper.to_array(t) for t in graph.initializer}
    actor = {name[len(ACTOR_PREFIX):]: np.array(value, dtype=np.float32) for name, value in tensors.items()
             if name.startswith(ACTOR_PREFIX) and name[len(ACTOR_PREFIX):].startswith(_ACTOR_KEYS)}
    missing = [k for k in ("mean", "inv_std") if k not in tensors]
    if missing or not any(k.startswith("action_net.") for k in actor):
        raise ConfigError(f"--trained-agent {path}: {graph_path} is not a tulip_gym export (no "
                          f"{missing or 'action_net'} tensors)")
    mean, inv_std = (np.asarray(tensors[k], dtype=np.float64).reshape(-1) for k in ("mean", "inv_std"))
    if mean.shape != (spec.obs_dim,) or inv_std.shape != (spec.obs_dim,) or not np.all(inv_std > 0):
        raise ConfigError(f"--trained-agent {path}: its normalization has {mean.size} entries (inv_std > 0 "
                          f"expected) for an observation of {spec.obs_dim}")
    steps = spec.extra.get("num_timesteps", 0) if isinstance(spec.extra, dict) else 0
    return ExportedActor(folder, spec, actor, mean, inv_std, int(steps or 0))
