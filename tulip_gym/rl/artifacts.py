"""Model files written and read safely: atomic files and signed model + statistics pairs.

Why: an SB3 ``.zip`` holds cloudpickled objects, so loading one runs whatever code the file
carries; a file written in place is half a file after ``kill -9``. Hence:

* **Atomic writes** (:func:`atomic_write`): a temp file in the same folder, fsync, ``os.replace``.
* **Pairs** (:func:`write_model_pair` / :func:`read_model_pair`): statistics
  (:class:`~tulip_gym.rl.stats.NormStats`, no pickle), then the model zip, then a record
  ``<model>.zip.hmac`` with the SHA-256 of both files and an HMAC-SHA256 of that over a
  machine-local secret key (:func:`trust_key_file`). The record is written last, so it marks
  the pair complete: a pair whose record is missing or does not match both files is
  half-written, damaged or not ours.
* **Trust**: a model zip whose record verifies with this machine's key was written by this
  project here and is loaded; any other pickle-based file (an unsigned zip, a legacy ``.pkl``)
  needs ``trust=True`` (``--trust``), and says why in one printed line.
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
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from tulip_gym.rl.errors import ArtifactError, DamagedArtifactError, UntrustedArtifactError
from tulip_gym.rl.stats import NormStats

__all__ = [
    "atomic_write", "trust_key_file", "ensure_trust_key", "record_path", "write_model_pair", "read_model_pair",
    "ModelPair", "TRUST_KEY_ENV", "RECORD_SUFFIX", "UNTRUSTED_ADVICE",
]

#: Environment variable naming the trust key file (tests point it into a temp folder).
TRUST_KEY_ENV = "TULIP_GYM_TRUST_KEY_FILE"
RECORD_FORMAT = 1
RECORD_SUFFIX = ".hmac"
_KEY_BYTES = 32
UNTRUSTED_ADVICE = ("an SB3 .zip (and a .pkl) contains pickled Python objects that can run code "
                    "when loaded; use the exported ONNX policy (policy.onnx + policy.json), or pass "
                    "--trust (trust=True) if you trust where the file comes from")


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

