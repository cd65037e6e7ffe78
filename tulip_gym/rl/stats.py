"""VecNormalize's statistics without the pickle: ``.npz`` arrays read with ``allow_pickle=False``.

SB3's ``vecnormalize.pkl`` is a pickle, so loading it runs whatever code the file carries.
:class:`NormStats` keeps what a VecNormalize needs, its running means/variances/counts as
arrays plus its scalar settings (clip_obs, epsilon, norm_obs, norm_reward, gamma,
clip_reward) as a JSON string inside the same ``.npz`` file.
"""

from __future__ import annotations

import dataclasses
import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from tulip_gym.rl.errors import ArtifactError, DamagedArtifactError

__all__ = ["NormStats", "STATS_FORMAT"]

STATS_FORMAT = 1
_STATS_ARRAYS = ("obs_mean", "obs_var", "obs_count", "ret_mean", "ret_var", "ret_count")
_STATS_SETTINGS = {"norm_obs": bool, "norm_reward": bool, "clip_obs": float, "clip_reward": float,
                   "gamma": float, "epsilon": float}


@dataclasses.dataclass
class NormStats:
    """VecNormalize's statistics and settings, without the pickle (see the module doc).

    ``obs_rms`` / ``ret_rms`` are SB3 ``RunningMeanStd`` objects (mean, var, count), so the
    attributes read by evaluation and export are those of a VecNormalize.
    """

    norm_obs: bool
    norm_reward: bool
    clip_obs: float
    clip_reward: float
    gamma: float
    epsilon: float
    obs_rms: Any
    ret_rms: Any

    @classmethod
    def from_vec_normalize(cls, vn: Any) -> NormStats:
        """The statistics of a VecNormalize (copied: later training does not change them)."""
        if getattr(vn, "norm_obs_keys", None) is not None or isinstance(vn.obs_rms, dict):
            raise ArtifactError("dict observation spaces are not supported by the statistics format")
        return cls(bool(vn.norm_obs), bool(vn.norm_reward), float(vn.clip_obs), float(vn.clip_reward),
                   float(vn.gamma), float(vn.epsilon), vn.obs_rms.copy(), vn.ret_rms.copy())

    def to_vec_normalize(self, venv: Any, training: bool = True) -> Any:
        """A VecNormalize around ``venv`` with these statistics (what ``VecNormalize.load`` gave)."""
        from stable_baselines3.common.vec_env import VecNormalize

        vn = VecNormalize(venv, training=training, norm_obs=self.norm_obs, norm_reward=self.norm_reward,
                          clip_obs=self.clip_obs, clip_reward=self.clip_reward, gamma=self.gamma,
                          epsilon=self.epsilon)
        if vn.obs_rms.mean.shape != self.obs_rms.mean.shape:
            raise ArtifactError(f"statistics are for observations of shape {self.obs_rms.mean.shape}, "
                                f"the env has {vn.obs_rms.mean.shape}")
        vn.obs_rms = self.obs_rms.copy()
        vn.ret_rms = self.ret_rms.copy()
        return vn

    def normalize_obs(self, obs: np.ndarray) -> np.ndarray:
        """``VecNormalize.normalize_obs``: clip((obs - mean) / sqrt(var + eps)) as float32."""
        if not self.norm_obs:
            return np.array(obs, copy=True)
        x = (obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.epsilon)
        return np.clip(x, -self.clip_obs, self.clip_obs).astype(np.float32)

    def to_bytes(self) -> bytes:
        """The ``.npz`` file contents (arrays + a JSON string of the settings)."""
        settings = {"format": STATS_FORMAT, **{k: getattr(self, k) for k in _STATS_SETTINGS}}
        buf = io.BytesIO()
        np.savez(buf, settings=np.array(json.dumps(settings)),
                 obs_mean=np.asarray(self.obs_rms.mean, np.float64),
                 obs_var=np.asarray(self.obs_rms.var, np.float64),
                 obs_count=np.float64(self.obs_rms.count),
                 ret_mean=np.asarray(self.ret_rms.mean, np.float64),
                 ret_var=np.asarray(self.ret_rms.var, np.float64),
                 ret_count=np.float64(self.ret_rms.count))
        return buf.getvalue()

    @classmethod
    def from_bytes(cls, data: bytes, name: str | Path) -> NormStats:
        """Parse ``.npz`` contents (no pickle); errors name ``name`` and the bad key."""
        from stable_baselines3.common.running_mean_std import RunningMeanStd

        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as npz:
                arrays = {k: np.array(npz[k]) for k in npz.files}
        except Exception as exc:  # zipfile/format errors: the file is not a readable npz
            raise DamagedArtifactError(f"statistics file {name} is not a readable .npz ({exc})") from None
        missing = sorted({"settings", *_STATS_ARRAYS} - set(arrays))
        if missing:
            raise DamagedArtifactError(f"statistics file {name} lacks key(s) {missing}")
        try:
            settings = json.loads(str(arrays["settings"]))
        except json.JSONDecodeError as exc:
            raise DamagedArtifactError(f"statistics file {name}: key 'settings' is not JSON ({exc})") from None
        if not isinstance(settings, dict) or settings.get("format") != STATS_FORMAT:
            raise ArtifactError(f"statistics file {name}: settings format is not {STATS_FORMAT}")
        values: dict[str, Any] = {}
        for key, kind in _STATS_SETTINGS.items():
            value = settings.get(key)
            if kind is bool and not isinstance(value, bool):
                raise ArtifactError(f"statistics file {name}: setting {key!r} must be true/false, got {value!r}")
            if kind is float and (isinstance(value, bool) or not isinstance(value, (int, float))):
                raise ArtifactError(f"statistics file {name}: setting {key!r} must be a number, got {value!r}")
            values[key] = kind(value)
        rms = {}
        for part in ("obs", "ret"):
            mean, var, count = (arrays[f"{part}_{k}"] for k in ("mean", "var", "count"))
            for key, arr in ((f"{part}_mean", mean), (f"{part}_var", var), (f"{part}_count", count)):
                if arr.dtype.kind != "f" or not np.all(np.isfinite(arr)):
                    raise ArtifactError(f"statistics file {name}: key {key!r} must hold finite floats")
            if mean.shape != var.shape or count.shape != () or not count > 0 or np.any(var < 0):
                raise ArtifactError(f"statistics file {name}: {part}_mean/{part}_var/{part}_count have "
                                    f"shapes {mean.shape}/{var.shape}/{count.shape} (need equal, equal, "
                                    f"scalar), count > 0 and var >= 0")
            r = RunningMeanStd(shape=mean.shape)
            r.mean, r.var, r.count = mean.astype(np.float64), var.astype(np.float64), float(count)
            rms[part] = r
        return cls(obs_rms=rms["obs"], ret_rms=rms["ret"], **values)

