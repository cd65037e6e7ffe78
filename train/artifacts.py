"""Run-folder artifacts written and read safely: atomic files, pickle-free normalization
statistics, signed SB3 models and a lock against a second writer.

Why: an SB3 ``.zip`` holds cloudpickled objects and SB3's ``vecnormalize.pkl`` is a pickle, so
loading either runs whatever code the file carries; a file written in place is half a file
after ``kill -9``. Hence:

* **Atomic writes** (:func:`atomic_write`): a temp file in the same folder, fsync, ``os.replace``.
* **Statistics** (:class:`NormStats`): VecNormalize's running means/variances/counts as
  ``.npz`` arrays read with ``allow_pickle=False``, plus its scalar settings (clip_obs,
  epsilon, norm_obs, norm_reward, gamma, clip_reward) as a JSON string inside the same file.
* **Pairs** (:func:`write_model_pair` / :func:`read_model_pair`): statistics, then the model
  zip, then a record ``<model>.zip.hmac`` with the SHA-256 of both files and an HMAC-SHA256 of
  that over a machine-local secret key (:func:`trust_key_file`). The record is written last,
  so it marks the pair complete: a pair whose record is missing or does not match both files
  is half-written, damaged or not ours.
* **Trust**: a model zip whose record verifies with this machine's key was written by this
  project here and is loaded; any other pickle-based file (an unsigned zip, a legacy ``.pkl``)
  needs ``trust=True`` (``--trust``), and says why in one printed line.
* **Lock** (:class:`RunLock`): ``train.lock`` in the run folder names the writing PID; a live
  holder refuses a second writer, a dead one's lock is taken over with a message.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import hmac
import io
import json
import os
import secrets
import socket
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np

__all__ = [
    "ArtifactError", "UntrustedArtifactError", "DamagedArtifactError", "atomic_write",
    "NormStats", "trust_key_file", "ensure_trust_key", "record_path", "write_model_pair", "read_model_pair",
    "ModelPair", "RunLock", "TRUST_KEY_ENV", "STATS_FORMAT", "RECORD_SUFFIX",
]

#: Environment variable naming the trust key file (tests point it into a temp folder).
TRUST_KEY_ENV = "TULIP_GYM_TRUST_KEY_FILE"
STATS_FORMAT = 1
RECORD_FORMAT = 1
RECORD_SUFFIX = ".hmac"
_KEY_BYTES = 32
_STATS_ARRAYS = ("obs_mean", "obs_var", "obs_count", "ret_mean", "ret_var", "ret_count")
_STATS_SETTINGS = {"norm_obs": bool, "norm_reward": bool, "clip_obs": float, "clip_reward": float,
                   "gamma": float, "epsilon": float}
UNTRUSTED_ADVICE = ("an SB3 .zip (and a .pkl) contains pickled Python objects that can run code "
                    "when loaded; use the exported ONNX policy (policy.onnx + policy.json), or pass "
                    "--trust (trust=True) if you trust where the file comes from")


class ArtifactError(ValueError):
    """A run artifact that cannot be used; the message names the file and why."""


class UntrustedArtifactError(ArtifactError):
    """A pickle-based file not written by this project on this machine, loaded without trust."""


class DamagedArtifactError(ArtifactError):
    """A file that does not match what was written (truncated, half-written or modified)."""


# ---------------------------------------------------------------------------------- atomic files
@contextlib.contextmanager
def atomic_write(path: str | Path) -> Iterator[IO[bytes]]:
    """Write ``path`` through a binary temp file in the same folder, renamed over it at the end.

    Readers see the old file or the complete new one, never a partial one; on an exception the
    temp file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        with tmp.open("xb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)


def _fsync_dir(folder: Path) -> None:
    """Make a rename durable (best effort: not every file system lets a folder be opened)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _write_bytes(path: Path, data: bytes) -> None:
    with atomic_write(path) as f:
        f.write(data)


# ---------------------------------------------------------------------------------- statistics
@dataclasses.dataclass
class NormStats:
    """VecNormalize's statistics and settings, without the pickle (see module doc).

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


# ---------------------------------------------------------------------------------- trust key
def trust_key_file() -> Path:
    """``$TULIP_GYM_TRUST_KEY_FILE``, else ``$XDG_CONFIG_HOME/tulip_gym/trust.key`` (~/.config)."""
    if os.environ.get(TRUST_KEY_ENV):
        return Path(os.environ[TRUST_KEY_ENV])
    config = Path(os.environ.get("XDG_CONFIG_HOME") or Path.home() / ".config")
    return config / "tulip_gym" / "trust.key"


def _trust_key(create: bool) -> bytes | None:
    """The machine-local secret (created 0600 on first use when ``create``); None if absent.

    A key others can read or write could sign a crafted model, so that is an error.
    """
    path = trust_key_file()
    if not path.exists():
        if not create:
            return None
        path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        except FileExistsError:  # another process created it meanwhile: use that one
            pass
        else:
            with os.fdopen(fd, "w") as f:
                f.write(secrets.token_hex(_KEY_BYTES) + "\n")
    mode = path.stat().st_mode & 0o777
    if mode & 0o077:
        raise ArtifactError(f"trust key {path} is accessible by other users (mode {mode:04o}); "
                            f"run: chmod 600 {path}")
    text = path.read_text().strip()
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) < 16:
        raise ArtifactError(f"trust key {path} is not a hex key of at least 16 bytes; delete it to "
                            f"make a new one (models signed with it will then need --trust)")
    return key


def ensure_trust_key() -> Path:
    """Create the trust key if needed and check it (a training run calls this before it
    starts, so a key others can read stops it at once instead of at the first save)."""
    _trust_key(create=True)
    return trust_key_file()


# ---------------------------------------------------------------------------------- signed pairs
def record_path(model_zip: Path) -> Path:
    """Where the signature record of a model zip lives: ``<name>.zip.hmac`` beside it."""
    return model_zip.with_name(model_zip.name + RECORD_SUFFIX)


def _digest(files: dict[str, str], key: bytes) -> str:
    payload = json.dumps({"format": RECORD_FORMAT, "files": files}, sort_keys=True).encode()
    return hmac.new(key, payload, hashlib.sha256).hexdigest()


def write_model_pair(model: Any, model_zip: str | Path, stats_file: str | Path | None) -> Path:
    """Save ``model`` (an SB3 algorithm) and its VecNormalize statistics as a signed pair.

    Order: statistics, model, record; each atomically. ``stats_file`` None (or a model without
    VecNormalize) writes no statistics (an old statistics file of that name is removed, so it
    cannot be paired with the new model). Returns the model path.
    """
    model_zip = Path(model_zip)
    files: dict[str, str] = {}
    vn = model.get_vec_normalize_env()
    if stats_file is not None:
        stats_file = Path(stats_file)
        if stats_file.parent != model_zip.parent:
            raise ValueError(f"statistics {stats_file} must be in the model's folder {model_zip.parent}")
        if vn is not None:
            data = NormStats.from_vec_normalize(vn).to_bytes()
            _write_bytes(stats_file, data)
            files[stats_file.name] = hashlib.sha256(data).hexdigest()
        else:
            stats_file.unlink(missing_ok=True)
    buf = io.BytesIO()
    model.save(buf)
    data = buf.getvalue()
    _write_bytes(model_zip, data)
    files[model_zip.name] = hashlib.sha256(data).hexdigest()
    key = _trust_key(create=True)
    assert key is not None
    record = {"format": RECORD_FORMAT, "files": files, "hmac": _digest(files, key)}
    _write_bytes(record_path(model_zip), (json.dumps(record, indent=1) + "\n").encode())
    return model_zip


@dataclasses.dataclass(frozen=True)
class ModelPair:
    """A model zip's bytes (load them with ``PPO.load(io.BytesIO(...))``) and its statistics."""

    model_zip: Path
    model_bytes: bytes
    stats: NormStats | None
    signed: bool  # True: the record verified with this machine's key


def _read_record(model_zip: Path) -> tuple[dict[str, str] | None, str]:
    """(files -> sha256, why-not-signed) from the record; files None when there is no usable one."""
    path = record_path(model_zip)
    if not path.is_file():
        return None, f"it has no signature record {path.name}"
    try:
        record = json.loads(path.read_text())
        files, digest = record["files"], record["hmac"]
        if not (isinstance(files, dict) and all(isinstance(v, str) for v in files.values())
                and isinstance(digest, str)):
            raise TypeError("bad types")
    except (ValueError, KeyError, TypeError) as exc:
        raise DamagedArtifactError(f"signature record {path} is unreadable ({exc})") from None
    key = _trust_key(create=False)
    if key is None or not hmac.compare_digest(_digest(files, key), digest):
        return files, f"its record {path.name} was not signed with this machine's key ({trust_key_file()})"
    return files, ""


def _check_sha(path: Path, data: bytes, files: dict[str, str] | None, record: Path) -> None:
    """Raise :class:`DamagedArtifactError` when the record lists ``path`` with other contents."""
    if files is not None and path.name in files and hashlib.sha256(data).hexdigest() != files[path.name]:
        raise DamagedArtifactError(f"{path} does not match its signature record {record} (truncated, "
                                   f"half-written or modified after it was saved)")


def read_model_pair(model_zip: str | Path, stats_file: str | Path | None, trust: bool = False) -> ModelPair:
    """Read a model zip and its statistics, checking the pair (see module doc).

    * signed with this machine's key and both files match: loaded;
    * the record lists a file whose contents differ: :class:`DamagedArtifactError` (even with
      ``trust``: it is not what was saved);
    * no record, or another key's: :class:`UntrustedArtifactError` unless ``trust``, when one
      line says why the file is loaded anyway;
    * ``stats_file`` may be a legacy pickle (``.pkl``), which always needs ``trust``.

    The model's bytes are read once and returned, so what was checked is what gets loaded.
    """
    model_zip = Path(model_zip)
    if not model_zip.is_file():
        raise ArtifactError(f"model file {model_zip} does not exist")
    stats_path = Path(stats_file) if stats_file is not None else None
    if stats_path is not None and stats_path.suffix == ".pkl" and not trust:  # before any other read
        raise _pickle_refused(stats_path)
    files, unsigned_because = _read_record(model_zip)
    model_bytes = model_zip.read_bytes()
    _check_sha(model_zip, model_bytes, files, record_path(model_zip))
    if files is not None and not unsigned_because:
        listed = sorted(n for n in files if n != model_zip.name)
        if stats_path is not None and listed != [stats_path.name]:
            raise DamagedArtifactError(f"signature record of {model_zip} lists {listed}, not the statistics "
                                       f"{stats_path.name}")
    if unsigned_because:
        if not trust:
            raise UntrustedArtifactError(f"refusing to load {model_zip}: {unsigned_because}, so it was not "
                                         f"written by a tulip_gym run on this machine; {UNTRUSTED_ADVICE}")
        print(f"--trust: loading {model_zip} although {unsigned_because} (SB3 zips can run code)")
    stats = None
    if stats_path is not None:
        if not stats_path.is_file():
            raise DamagedArtifactError(f"statistics file {stats_path} of {model_zip} does not exist")
        stats = _read_stats(stats_path, files, trust, record_path(model_zip))
    return ModelPair(model_zip, model_bytes, stats, signed=not unsigned_because)


def _pickle_refused(path: Path) -> UntrustedArtifactError:
    return UntrustedArtifactError(f"refusing to unpickle {path}: a legacy pickle of VecNormalize statistics "
                                  f"can run code; {UNTRUSTED_ADVICE}")


def _read_stats(path: Path, files: dict[str, str] | None, trust: bool, record: Path) -> NormStats:
    if path.suffix == ".pkl":
        if not trust:
            raise _pickle_refused(path)
        import pickle

        print(f"--trust: unpickling legacy statistics {path} (pickles can run code)")
        with path.open("rb") as f:
            return NormStats.from_vec_normalize(pickle.load(f))  # noqa: S301  (trusted by the caller)
    data = path.read_bytes()
    _check_sha(path, data, files, record)
    return NormStats.from_bytes(data, path)


# ---------------------------------------------------------------------------------- lock
class RunLock:
    """``<run>/train.lock``: at most one live process writes a run folder (see module doc)."""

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
