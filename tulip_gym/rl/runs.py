"""Run folders: their layout, the lock against a second writer, and loading a trained model.

A run folder (``runs/<env>__<seed>__<time>/`` or ``--run-dir``) holds::

    config.yml      resolved hyperparameters (one env id -> its entry, :mod:`tulip_gym.rl.config`)
    args.json       the parsed arguments + library versions
    command.txt     the command line(s) (a resume that starts appends its own)
    train.lock      while training: the PID writing the folder (:class:`RunLock`)
    tb/             TensorBoard logs
    checkpoints/    rl_model_<steps>_steps.zip + rl_model_vecnormalize_<steps>_steps.npz (+ .zip.hmac)
    best/           best_model.zip + vecnormalize.npz (+ .zip.hmac; periodic deterministic evaluation)
    eval/           evaluations.npz of those evaluations
    model.zip, vecnormalize.npz, model.zip.hmac   the final model and its normalization statistics

Every model is saved with its statistics as a signed pair (:mod:`tulip_gym.rl.artifacts`).
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import os
import re
import socket
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml

from tulip_gym.policy import check_interface, env_interface
from tulip_gym.rl.artifacts import read_model_pair
from tulip_gym.rl.errors import ArtifactError, ConfigError
from tulip_gym.rl.stats import NormStats

__all__ = ["RunArtifacts", "RunLock", "LoadedRun", "load_run", "find_model", "model_steps", "vecnormalize_for",
           "stats_file_for", "stats_or_legacy", "STATS_FILE"]

STATS_FILE = "vecnormalize.npz"
_CHECKPOINT_RE = re.compile(r"rl_model_(\d+)_steps\.zip")


@dataclasses.dataclass(frozen=True)
class RunArtifacts:
    """The paths inside one run folder (see module doc)."""

    root: Path

    config = property(lambda self: self.root / "config.yml")
    args = property(lambda self: self.root / "args.json")
    command = property(lambda self: self.root / "command.txt")
    tb = property(lambda self: self.root / "tb")
    checkpoints = property(lambda self: self.root / "checkpoints")
    best = property(lambda self: self.root / "best")
    eval = property(lambda self: self.root / "eval")
    model = property(lambda self: self.root / "model.zip")
    vecnormalize = property(lambda self: self.root / STATS_FILE)
    best_model = property(lambda self: self.best / "best_model.zip")

    def checkpoint_pair(self, steps: int) -> tuple[Path, Path]:
        """(model.zip, statistics .npz) of the checkpoint at ``steps`` (SB3's CheckpointCallback names)."""
        return (self.checkpoints / f"rl_model_{steps}_steps.zip",
                self.checkpoints / f"rl_model_vecnormalize_{steps}_steps.npz")

    def checkpoint_list(self) -> list[tuple[int, Path, Path]]:
        """(steps, model.zip, statistics .npz) of every checkpoint, oldest first."""
        out = []
        for p in self.checkpoints.glob("rl_model_*_steps.zip"):
            m = _CHECKPOINT_RE.fullmatch(p.name)
            if m:
                steps = int(m.group(1))
                out.append((steps, p, self.checkpoint_pair(steps)[1]))
        return sorted(out)

    def resume_candidates(self) -> list[tuple[int | None, Path, Path]]:
        """(steps, model, statistics) of the checkpoints and the final model, newest first.

        The final model's step count is read from the zip's ``data`` JSON (no unpickling); at
        equal steps it comes first, as it is saved after the last update while a checkpoint
        at the same count is saved before it. A final model whose step count cannot be read
        (steps None) may be the newest, so it comes first: loading it says what is wrong.
        """
        out: list[tuple[float, int, Path, Path]] = [(s, 0, z, v) for s, z, v in self.checkpoint_list()]
        if self.model.is_file():
            steps = model_steps(self.model)
            out.append((math.inf if steps is None else steps, 1, self.model, self.vecnormalize))
        out.sort(key=lambda c: (c[0], c[1]), reverse=True)
        return [(None if s == math.inf else int(s), z, v) for s, _, z, v in out]

    def read_config(self) -> tuple[str, dict[str, Any]]:
        """(env id, resolved hyperparameters) of the run."""
        if not self.config.is_file():
            raise ConfigError(f"{self.root} is not a run folder (no config.yml)")
        data = yaml.safe_load(self.config.read_text())
        if not (isinstance(data, dict) and len(data) == 1 and isinstance(next(iter(data.values())), dict)):
            raise ConfigError(f"{self.config} must hold one env id mapped to its hyperparameters")
        (env_id, cfg), = data.items()
        return env_id, cfg


def model_steps(model_zip: Path) -> int | None:
    """``num_timesteps`` of an SB3 zip, read from its ``data`` JSON without unpickling anything
    (None when the zip or the entry is unreadable)."""
    try:
        with zipfile.ZipFile(model_zip) as z:
            steps = json.loads(z.read("data")).get("num_timesteps")
    except (zipfile.BadZipFile, OSError, KeyError, ValueError, AttributeError):
        return None
    return steps if isinstance(steps, int) and not isinstance(steps, bool) else None


def stats_file_for(model_path: Path) -> Path:
    """Where the ``.npz`` statistics of a model file are (beside it; may not exist)."""
    m = _CHECKPOINT_RE.fullmatch(model_path.name)
    return model_path.with_name(f"rl_model_vecnormalize_{m.group(1)}_steps.npz" if m else STATS_FILE)


def stats_or_legacy(stats: Path) -> Path:
    """The ``.npz`` statistics, or the legacy ``.pkl`` of that name when only it exists."""
    legacy = stats.with_suffix(".pkl")
    return legacy if not stats.is_file() and legacy.is_file() else stats


def vecnormalize_for(model_path: Path) -> Path | None:
    """The normalization statistics saved next to a model file: the ``.npz``, else a legacy
    ``.pkl`` (which only loads with trust); None if it has none."""
    path = stats_or_legacy(stats_file_for(model_path))
    return path if path.is_file() else None


def find_model(run_or_model: str | Path, which: str = "final") -> Path:
    """A model file: the path itself, or in a run folder the final / best / last checkpoint.

    ``which="final"`` falls back to the newest checkpoint when the run has no final model yet.
    """
    path = Path(run_or_model)
    if path.is_file():
        return path
    run = RunArtifacts(path)
    if not path.is_dir():
        raise FileNotFoundError(f"no run folder or model file at {path}")
    last = run.checkpoint_list()
    choices = {
        "final": run.model if run.model.is_file() else (last[-1][1] if last else None),
        "best": run.best_model if run.best_model.is_file() else None,
        "last": last[-1][1] if last else None,
    }
    if which not in choices:
        raise ValueError(f"which must be one of {sorted(choices)}, got {which!r}")
    if choices[which] is None:
        raise FileNotFoundError(f"run {path} has no {which} model")
    return choices[which]


def run_folder_of(model_path: str | Path) -> RunArtifacts | None:
    """The run folder a model file lies in (its own folder or the one above, as ``best/``
    and ``checkpoints/``: the first with a ``config.yml``), or None."""
    return _run_root_of(Path(model_path))


def _run_root_of(model_path: Path) -> RunArtifacts | None:
    for parent in (model_path.parent, model_path.parent.parent):
        if (parent / "config.yml").is_file():
            return RunArtifacts(parent)
    return None


@dataclasses.dataclass
class LoadedRun:
    """A trained model with what is needed to act: its normalization and env settings."""

    model: Any  # stable_baselines3.PPO
    obs_normalizer: NormStats | None  # obs_rms, clip_obs, epsilon, normalize_obs
    env_id: str
    env_kwargs: dict[str, Any]
    model_path: Path
    _interface: dict[str, Any] | None = dataclasses.field(default=None, repr=False)

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """Observation as the policy sees it: (obs - mean) / sqrt(var + eps), clipped."""
        if self.obs_normalizer is None or not self.obs_normalizer.norm_obs:
            return np.asarray(obs, dtype=np.float64)
        return self.obs_normalizer.normalize_obs(np.asarray(obs, dtype=np.float64))

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic action for one observation (or a batch)."""
        action, _ = self.model.predict(self.normalize(obs), deterministic=True)
        return action

    def interface(self) -> dict[str, Any]:
        """What the policy expects of an env (:func:`tulip_gym.policy.env_interface` of the env
        it was trained in)."""
        if self._interface is None:
            env = gym.make(self.env_id, **self.env_kwargs)
            try:
                self._interface = env_interface(env)
            finally:
                env.close()
        return self._interface

    def check_env(self, env: Any) -> None:
        """Raise :class:`PolicyMismatchError` if ``env`` contradicts the training env (the
        same check as :meth:`tulip_gym.policy.OnnxPolicy.check_env`)."""
        check_interface(self.interface(), env, f"policy {self.model_path}")


def load_run(run_or_model: str | Path, which: str = "final", trust: bool = False) -> LoadedRun:
    """Load a model (+ its normalization statistics and the run's env settings) for evaluation.

    The model zip must be signed by a run on this machine (:func:`tulip_gym.rl.artifacts.read_model_pair`)
    unless ``trust=True``; statistics are read from the pickle-free ``.npz``.
    """
    from stable_baselines3 import PPO

    model_path = find_model(run_or_model, which)
    run = _run_root_of(model_path)
    if run is None:
        raise ConfigError(f"{model_path} is not inside a run folder (no config.yml next to it)")
    env_id, cfg = run.read_config()
    vn_path = vecnormalize_for(model_path)
    if vn_path is None and cfg.get("normalize"):
        raise FileNotFoundError(f"{model_path} was trained with normalization but has no statistics file "
                                f"({STATS_FILE} beside it)")
    pair = read_model_pair(model_path, vn_path, trust=trust)
    model = PPO.load(io.BytesIO(pair.model_bytes), device="cpu")
    return LoadedRun(model, pair.stats, env_id, dict(cfg.get("env_kwargs") or {}), model_path)



# ---------------------------------------------------------------------------------- lock
class RunLock:
    """``<run>/train.lock``: at most one live process writes a run folder.

    The file names the writing PID and host; a live holder refuses a second writer, a dead
    one's lock (its PID no longer runs on this host) is taken over with a message.
    """

    NAME = "train.lock"

    def __init__(self, root: str | Path) -> None:
        self.path = Path(root) / self.NAME
        self._held = False

    def acquire(self) -> None:
        """Take the lock, or raise :class:`ArtifactError` naming the live holder's PID."""
        me = {"pid": os.getpid(), "host": socket.gethostname()}
        for _ in range(3):
            try:
                fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
            except FileExistsError:
                holder = self._holder()
                if holder is None:
                    continue  # released between our two looks
                if not self._stale(holder):
                    raise ArtifactError(
                        f"run folder {self.path.parent} is in use by PID {holder.get('pid')} on "
                        f"{holder.get('host')} (lock file {self.path}); wait for it to finish, or remove "
                        f"the lock file if that process is not training this run")
                print(f"taking over the stale lock {self.path} of PID {holder.get('pid')} (no longer running)")
                self.path.unlink(missing_ok=True)
                continue
            with os.fdopen(fd, "w") as f:
                json.dump(me, f)
            self._held = True
            return
        raise ArtifactError(f"could not take the lock {self.path}: other processes keep taking it")

    def _holder(self) -> dict[str, Any] | None:
        try:
            data = json.loads(self.path.read_text())
        except FileNotFoundError:
            return None
        except ValueError:  # a lock written half by a killed process: no PID to protect
            return {"pid": None, "host": socket.gethostname()}
        return data if isinstance(data, dict) else {"pid": None, "host": socket.gethostname()}

    @staticmethod
    def _stale(holder: dict[str, Any]) -> bool:
        """True when the holder is gone: its PID is not running here (another host: never)."""
        if holder.get("host") != socket.gethostname():
            return False
        pid = holder.get("pid")
        if not isinstance(pid, int) or pid <= 0:
            return True
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        except PermissionError:  # alive, another user's
            return False
        return False

    def release(self) -> None:
        """Remove the lock if this object holds it."""
        if self._held:
            self.path.unlink(missing_ok=True)
            self._held = False

    def __enter__(self) -> RunLock:
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()
