"""Warm starts across env interfaces: a trained policy carried over by named entries.

``train/ppo.py -i MODEL_ZIP`` starts a new run from a model's weights and normalization
statistics. When the new run's env has other observation or action entries than the model's
(TulipWalk-v1 with ``command_offset`` adds three action entries, and with them three
``last_action`` entries to the observation), the weights are carried over **by name**:

* every observation entry is named ``<part>[<i>]`` after the env's ``observation_layout``,
  except the ``last_action`` part, whose entries are named by the action they repeat
  (``last_action[<action name>]``); every action entry by its action name;
* the first layer of each network (policy and value, ``mlp_extractor.<net>.0.weight``) gets
  the model's column for each entry both envs have and a zero column for a new one, so a new
  input changes nothing until training moves it; the action head (``action_net``) gets the
  model's row for each shared action and zero weights and bias for a new one (its mean action
  is 0: for a residual entry, the baseline), ``log_std`` the model's value for shared actions
  and the new run's initial value (``log_std_init`` / ``action_log_std``) for new ones; every
  other parameter is copied as it is (it must have the same shape);
* the observation statistics: the model's mean and variance for shared entries, mean 0 and
  variance 1 for new ones, the model's count and return statistics; then, before training,
  :func:`measure_new_moments` replaces the new entries' mean and variance by those of a short
  rollout of the new run's env under the carried policy and lowers the (shared) count to that
  rollout's samples: VecNormalize keeps one count for all entries, and with the model's
  millions of steps a new entry's statistics would move for millions more (a heading error
  of 0.15 rad std still had variance 0.65 after 2.6M steps of a fine-tune). The shared
  entries keep the model's moments; the env being the same, the count only lets the new
  run's rollouts refine them sooner.

What the policy acts through must agree otherwise: residual or absolute mode, the control
rate and each shared action's scale (:func:`check_compatible`). gSDE policies are refused
(their exploration matrix has a feature dimension of its own).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from tulip_gym.rl.errors import ConfigError

__all__ = ["observation_entry_names", "shared_pairs", "check_compatible", "transfer_state_dict",
           "transfer_moments", "transfer_stats", "needs_transfer"]

#: the observation part that repeats the action (its entries are named by the action names)
LAST_ACTION = "last_action"
_ACTION_KEYS = ("action_net.weight", "action_net.bias", "log_std")


def observation_entry_names(interface: Mapping[str, Any]) -> list[str]:
    """The names of an env's observation entries, in order (see the module doc);
    ``interface`` is :func:`tulip_gym.policy.env_interface`'s."""
    names: list[str] = []
    actions = list(interface["action_names"])
    for part, size in interface["observation_layout"]:
        if part == LAST_ACTION:
            if size != len(actions):
                raise ConfigError(f"observation part {LAST_ACTION!r} has {size} entries for {len(actions)} actions")
            names += [f"{LAST_ACTION}[{a}]" for a in actions]
        else:
            names += [f"{part}[{i}]" for i in range(int(size))]
    return names


def shared_pairs(src: Sequence[str], dst: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """(dst indices, src indices) of the names both lists hold, in ``dst``'s order."""
    where = {n: i for i, n in enumerate(src)}
    pairs = [(j, where[n]) for j, n in enumerate(dst) if n in where]
    d, s = (np.array([p[k] for p in pairs], dtype=np.int64) for k in (0, 1))
    return d, s


def needs_transfer(src: Mapping[str, Any], dst: Mapping[str, Any]) -> bool:
    """Whether the two interfaces differ in their observation or action entries."""
    return (observation_entry_names(src) != observation_entry_names(dst)
            or list(src["action_names"]) != list(dst["action_names"]))


def check_compatible(src: Mapping[str, Any], dst: Mapping[str, Any], what: str) -> None:
    """Refuse (ConfigError naming ``what`` and the key) interfaces a policy cannot carry over
    between: residual vs absolute, another control rate, another scale of a shared action,
    or no shared action at all."""
    for key in ("residual", "control_rate_hz"):
        if src[key] != dst[key]:
            raise ConfigError(f"{what}: its env has {key}={src[key]!r}, this run's {dst[key]!r}")
    if len(shared_pairs(src["action_names"], dst["action_names"])[0]) == 0:
        raise ConfigError(f"{what}: no action entry in common with this run's env")
    scale_src, scale_dst = np.asarray(src["action_scale"]), np.asarray(dst["action_scale"])
    n = min(len(scale_src), len(scale_dst))  # the scales of the joint entries (they come first)
    if not np.allclose(scale_src[:n], scale_dst[:n], rtol=1e-9, atol=0.0):
        raise ConfigError(f"{what}: its action_scale {scale_src.tolist()} is not this run's {scale_dst.tolist()}")


def _is_input_layer(key: str) -> bool:
    parts = key.split(".")
    return len(parts) == 4 and parts[0] == "mlp_extractor" and parts[2] == "0" and parts[3] == "weight"


def transfer_state_dict(src: Mapping[str, Any], dst: Mapping[str, Any], src_iface: Mapping[str, Any],
                        dst_iface: Mapping[str, Any]) -> dict[str, Any]:
    """The new run's policy parameters (torch tensors, ``dst``'s shapes) from the model's
    ``src`` by entry name (module doc); ``dst`` supplies the new entries' log std."""
    import torch

    if "log_std" in src and src["log_std"].ndim != 1:
        raise ConfigError("a gSDE policy cannot be carried over to other entries (its log std is a matrix)")
    obs_d, obs_s = shared_pairs(observation_entry_names(src_iface), observation_entry_names(dst_iface))
    act_d, act_s = shared_pairs(src_iface["action_names"], dst_iface["action_names"])
    missing = sorted(set(dst) - set(src))
    if missing:
        raise ConfigError(f"the model has no parameters {missing}: its policy_kwargs differ from this run's")
    out: dict[str, Any] = {}
    for key, mine in dst.items():
        theirs = src[key]
        by_name = 1 if _is_input_layer(key) else 0 if key in _ACTION_KEYS else None  # the axis mapped by name
        if theirs.ndim != mine.ndim or any(a != b for k, (a, b) in enumerate(zip(theirs.shape, mine.shape))
                                           if k != by_name):
            raise ConfigError(f"the model's {key} has shape {tuple(theirs.shape)}, this run's "
                              f"{tuple(mine.shape)}: its policy_kwargs differ")
        if by_name == 1:
            new = torch.zeros_like(mine)
            new[:, obs_d] = theirs[:, obs_s].to(mine.dtype)
        elif by_name == 0:
            new = mine.clone() if key == "log_std" else torch.zeros_like(mine)
            new[act_d] = theirs[act_s].to(mine.dtype)
        else:
            new = theirs.clone().to(mine.dtype)
        out[key] = new
    return out


def transfer_moments(mean: np.ndarray, var: np.ndarray, src_iface: Mapping[str, Any],
                     dst_iface: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """The observation mean and variance of the model for the new run's observation: shared
    entries keep theirs, new ones get mean 0 and variance 1."""
    d, s = shared_pairs(observation_entry_names(src_iface), observation_entry_names(dst_iface))
    n = len(observation_entry_names(dst_iface))
    out_mean, out_var = np.zeros(n), np.ones(n)
    out_mean[d], out_var[d] = np.asarray(mean)[s], np.asarray(var)[s]
    return out_mean, out_var


def transfer_stats(stats: Any, src_iface: Mapping[str, Any], dst_iface: Mapping[str, Any]) -> Any:
    """The model's normalization statistics (:class:`~tulip_gym.rl.stats.NormStats`) for the
    new run's observation (:func:`transfer_moments`)."""
    import copy

    out = copy.deepcopy(stats)
    out.obs_rms.mean, out.obs_rms.var = transfer_moments(stats.obs_rms.mean, stats.obs_rms.var, src_iface, dst_iface)
    return out


#: control steps of the rollout that measures new observation entries' moments (times the
#: run's envs: 256 x 50 = 12800 samples for TulipWalk-v1, over 1 s of each episode's start)
MEASURE_STEPS = 50


def new_observation_entries(src_iface: Mapping[str, Any], dst_iface: Mapping[str, Any]) -> np.ndarray:
    """Indices of the new run's observation entries the model's env lacks."""
    src = set(observation_entry_names(src_iface))
    return np.array([j for j, n in enumerate(observation_entry_names(dst_iface)) if n not in src], dtype=np.int64)


def measure_new_moments(model: Any, src_iface: Mapping[str, Any], dst_iface: Mapping[str, Any],
                        steps: int = MEASURE_STEPS) -> np.ndarray:
    """Set the new observation entries' mean and variance in ``model``'s VecNormalize to those
    of ``steps`` control steps of its env under the model's deterministic action (the carried
    policy: its new inputs have zero weights, so the placeholder statistics do not change what
    it does), and the count to the samples taken if it is larger (module doc). An entry that
    stays constant in the rollout (variance below 1e-8, e.g. the last action of a new action
    entry, which the carried policy holds at 0) keeps variance 1 until training moves it.
    Returns the entries measured (none: nothing done, nor without a normalizing VecNormalize).
    The raw env is reset first and left mid-episode (learning starts with a reset of its own);
    the statistics are not updated by the rollout itself."""
    from stable_baselines3.common.vec_env import VecNormalize

    new = new_observation_entries(src_iface, dst_iface)
    venv = model.get_env()
    if len(new) == 0 or not isinstance(venv, VecNormalize) or not venv.norm_obs:
        return new[:0]
    if steps < 1:
        raise ValueError(f"measure_new_moments needs steps >= 1, got {steps}")
    raw = venv.venv
    obs = raw.reset()
    seen = [obs[:, new]]
    for _ in range(steps - 1):
        action, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
        obs, _, _, _ = raw.step(action)
        seen.append(obs[:, new])
    sample = np.concatenate(seen, axis=0)
    var = sample.var(0)
    venv.obs_rms.mean[new] = sample.mean(0)
    venv.obs_rms.var[new] = np.where(var < 1e-8, 1.0, var)
    venv.obs_rms.count = float(min(venv.obs_rms.count, len(sample)))
    return new
