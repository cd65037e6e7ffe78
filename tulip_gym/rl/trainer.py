"""Train (or resume) one PPO run into a run folder (:mod:`tulip_gym.rl.runs`).

Every key and value is checked (known key, type, range, the env accepts its kwargs,
``action_log_std`` names its actions, PPO accepts the settings) before the run folder is
created, so a bad argument stops with its name and leaves nothing behind. Models are saved
with their statistics as signed pairs (checkpoints, best, final; :mod:`tulip_gym.rl.artifacts`).

Ctrl-C or SIGTERM saves a checkpoint before exiting (:data:`INTERRUPTED_EXIT_CODE`); a resume
continues from the newest of the checkpoints and the final model (normalization statistics
and step count included), falling back to the previous one when the newest cannot be loaded;
``--total-timesteps`` may extend a finished run. SB3 zips not signed here need ``--trust``.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import json
import shlex
import signal
import sys
import time
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import yaml

import tulip_gym
from tulip_gym.envs import RESIDUAL_ONLY_KWARGS
from tulip_gym.rl.artifacts import ensure_trust_key, read_model_pair, write_model_pair
from tulip_gym.rl.callbacks import (
    FreezeActor,
    check_action_log_std,
    save_checkpoint,
    set_action_log_std,
    training_callbacks,
)
from tulip_gym.rl.config import (
    apply_overrides,
    check_rollout,
    load_config,
    normalize_config,
    resolve_env_id,
    validate_entry,
)
from tulip_gym.rl.errors import ArtifactError, ConfigError
from tulip_gym.rl.factory import check_env_kwargs, new_model, resolve_vec_env, training_env
from tulip_gym.rl.kwargs_syntax import format_kwargs_string, parse_kwargs_string
from tulip_gym.rl.runs import RunArtifacts, RunLock, stats_or_legacy, vecnormalize_for

__all__ = ["Start", "prepare", "run", "resolve_config", "INTERRUPTED_EXIT_CODE", "COMMAND", "extra_callbacks"]

INTERRUPTED_EXIT_CODE = 130
#: [steps] ``--critic-warmup``'s default for a warm start from an exported policy (whose critic
#: is untrained): 200k, 49 updates of TulipWalk-v1's 4096-step rollouts (12 of TulipGetUp-v1's)
EXPORT_CRITIC_WARMUP = 200_000
#: How a run's command lines are recorded (and the resume hint spelled).
COMMAND = ("python", "train/ppo.py")
#: The arguments a resume cannot change (it continues the run as it was configured).
_RESUME_FIXED = ("env", "from_scratch", "run_dir", "param", "seed")
#: What loading a resume candidate can raise when the file is damaged or not ours.
_LOAD_ERRORS = (ArtifactError, zipfile.BadZipFile, OSError, ValueError, KeyError, EOFError, RuntimeError)

#: Hook for tests: extra callbacks appended to the training callbacks.
extra_callbacks: Callable[[], list] = lambda: []  # noqa: E731


@dataclasses.dataclass
class Start:
    """A run ready to learn: its model, folder (locked) and what to record once it starts."""

    run: RunArtifacts
    lock: RunLock
    env_id: str
    cfg: dict[str, Any]
    model: Any
    steps: int  # timesteps still to learn (<= 0: nothing to do)
    reset: bool  # reset the step counter (a new run) or continue it (a resume)
    record: Callable[[], None]  # writes config / args / command line when learning starts


def prepare(args: argparse.Namespace, argv: list[str], defaults: dict[str, Any]) -> Start:
    """Check the arguments, then build (or load) the model and lock its run folder.

    ``args`` are :func:`tulip_gym.rl.cli.train_parser`'s, ``argv`` the command line to record and
    ``defaults`` the parser's defaults (what a resume may leave unset). Raises
    :class:`ConfigError` / :class:`ArtifactError` before anything is written.
    """
    _check_args(args)
    import torch

    torch.set_num_threads(args.torch_threads)
    ensure_trust_key()  # every model this run saves is signed with it
    return _prepare_resume(args, argv, defaults) if args.resume else _prepare_new(args, argv)


def run(start: Start, args: argparse.Namespace) -> int:
    """Learn what is left; returns 0, or :data:`INTERRUPTED_EXIT_CODE` when interrupted
    (checkpoint saved). The lock is released in any case."""
    try:
        if start.steps <= 0:
            _close_quietly(start.model.get_env())
            print("nothing left to train")
            return 0
        start.record()
        return _learn(start, args)
    finally:
        start.lock.release()


def _check_args(args: argparse.Namespace) -> None:
    """The command-line values that the config checks do not see."""
    import torch

    for name, value, low in (("--torch-threads", args.torch_threads, 1), ("--n-envs", args.n_envs, 1),
                             ("--total-timesteps", args.total_timesteps, 1), ("--seed", args.seed, 0),
                             ("--verbose", args.verbose, 0)):
        if value is not None and value < low:
            raise ConfigError(f"{name} must be >= {low}, got {value}")
    try:
        torch.device(args.device)
    except RuntimeError as exc:
        raise ConfigError(f"--device {args.device!r} is not a torch device ({exc})") from None
    if args.trust and not (args.resume or args.trained_agent):
        raise ConfigError("--trust only applies to --resume and --trained-agent (a new run loads no files)")
    if args.resume and args.trained_agent:
        raise ConfigError("--trained-agent starts a new run; --resume continues one: give one of them")
    if getattr(args, "reset_log_std", False) and not args.trained_agent:
        raise ConfigError("--reset-log-std only applies to --trained-agent (a new model starts at the config's std)")
    warmup = getattr(args, "critic_warmup", None)
    if warmup is not None and not args.trained_agent:
        raise ConfigError("--critic-warmup only applies to --trained-agent (a resume keeps the run's own)")
    if warmup is not None and warmup < 0:
        raise ConfigError(f"--critic-warmup must be >= 0 steps, got {warmup}")


def resolve_config(args: argparse.Namespace) -> tuple[str, dict[str, Any]]:
    """(env id, resolved entry) of a new run: the config's entry, ``-p`` overrides, the
    command-line totals, and ``--from-scratch`` (absolute mode, residual-only kwargs dropped)."""
    env_id = resolve_env_id(args.env)
    cfg = apply_overrides(load_config(args.config, env_id), args.param)
    if args.total_timesteps is not None:
        cfg["n_timesteps"] = args.total_timesteps
    if args.n_envs is not None:
        cfg["n_envs"] = args.n_envs
    env_kwargs = dict(cfg.get("env_kwargs") or {})
    if args.from_scratch:
        env_kwargs["residual"] = False
        dropped = sorted(k for k in env_kwargs if k in RESIDUAL_ONLY_KWARGS)
        for k in dropped:
            del env_kwargs[k]
        if dropped:
            print(f"--from-scratch: dropped residual-only env_kwargs {dropped}")
    cfg["env_kwargs"] = env_kwargs
    cfg["policy_kwargs"] = format_kwargs_string(parse_kwargs_string(cfg.get("policy_kwargs")))
    cfg["n_timesteps"] = int(float(cfg.get("n_timesteps", 0)))
    if cfg["n_timesteps"] <= 0:
        raise ConfigError(f"n_timesteps must be positive, got {cfg['n_timesteps']}")
    check_rollout(cfg)
    return env_id, cfg


def _versions() -> dict[str, str]:
    import gymnasium
    import stable_baselines3
    import torch

    return {"tulip_gym": tulip_gym.__version__, "stable_baselines3": stable_baselines3.__version__,
            "torch": torch.__version__, "gymnasium": gymnasium.__version__, "python": sys.version.split()[0]}


def _command_line(argv: list[str]) -> str:
    return shlex.join([*COMMAND, *argv])


def _prepare_new(args: argparse.Namespace, argv: list[str]) -> Start:
    """Validate everything and build the model, then create and lock the run folder."""
    if not args.env:
        raise ConfigError("--env is required (or --resume RUN_DIR)")
    env_id, cfg = resolve_config(args)
    action_names = check_env_kwargs(env_id, cfg["env_kwargs"])
    log_std = check_action_log_std(cfg.get("action_log_std") or {}, action_names, bool(args.from_scratch))
    stamp = time.strftime("%Y%m%d-%H%M%S")
    root = Path(args.run_dir) if args.run_dir else Path(args.runs_root) / f"{env_id}__{args.seed}__{stamp}"
    if root.exists() and (not root.is_dir() or any(root.iterdir())):
        raise ConfigError(f"run folder {root} exists and is not empty; use --resume {root}")
    run_folder = RunArtifacts(root)
    source = _read_trained_agent(args.trained_agent, env_id, cfg, args.trust) if args.trained_agent else None
    if getattr(args, "critic_warmup", None) is None:  # recorded in args.json, so a resume keeps it
        args.critic_warmup = EXPORT_CRITIC_WARMUP if source is not None and source.export is not None else 0
    venv = training_env(env_id, cfg, args.seed, args.vec_env, None if source is None else source.stats)
    try:
        model = new_model(cfg, venv, args.seed, args.device, str(run_folder.tb), args.verbose)
        set_action_log_std(model.policy, log_std, action_names)
        if source is not None:
            reset = getattr(args, "reset_log_std", False)  # this run's exploration, not the agent's learnt std
            fresh_log_std = model.policy.log_std.detach().clone() if reset else None
            _load_policy_weights(model, source, args.trained_agent)
            if fresh_log_std is not None:
                import torch

                with torch.no_grad():
                    model.policy.log_std.copy_(fresh_log_std)
            if source.interfaces is not None:
                from tulip_gym.rl.transfer import measure_new_moments

                measured = measure_new_moments(model, *source.interfaces)
                if len(measured):
                    print(f"--trained-agent {args.trained_agent}: {len(measured)} new observation entries: their "
                          f"normalization from a rollout of this run's env")
        root.mkdir(parents=True, exist_ok=True)
        lock = RunLock(root)
        lock.acquire()
    except BaseException:
        venv.close()
        raise

    def record() -> None:
        run_folder.config.write_text(yaml.safe_dump({env_id: cfg}, sort_keys=False))
        run_folder.args.write_text(json.dumps({**vars(args), "env_id": env_id, "versions": _versions()}, indent=2))
        run_folder.command.write_text(_command_line(argv) + "\n")
        print(f"run folder: {root} ({cfg.get('n_envs', 1)} envs, vec env "
              f"{resolve_vec_env(env_id, args.vec_env)})")

    return Start(run_folder, lock, env_id, cfg, model, cfg["n_timesteps"], True, record)


@dataclasses.dataclass
class TrainedAgent:
    """``--trained-agent``'s model zip bytes (or, for an exported policy, its actor:
    :mod:`tulip_gym.rl.export_start`), its normalization statistics (None when this run does
    not normalize; for this run's observation when the interfaces differ) and, when its env's
    entries differ from this run's, both interfaces (:mod:`tulip_gym.rl.transfer`)."""

    model_bytes: bytes | None
    stats: Any
    interfaces: tuple[dict[str, Any], dict[str, Any]] | None = None
    export: Any = None  #: an :class:`~tulip_gym.rl.export_start.ExportedActor` (then no model bytes)


def _env_interface(env_id: str, env_kwargs: dict[str, Any] | None) -> dict[str, Any]:
    """:func:`tulip_gym.policy.env_interface` of ``env_id`` made with ``env_kwargs``."""
    import gymnasium as gym

    from tulip_gym.policy import env_interface

    env = gym.make(env_id, **dict(env_kwargs or {}))
    try:
        return env_interface(env)
    finally:
        env.close()


def _interfaces(path: Path, env_id: str, cfg: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]] | None:
    """(the model's env interface, this run's) when the model's run folder names this run's
    env id with other observation or action entries (other options of the same task), else None."""
    from tulip_gym.rl.runs import run_folder_of
    from tulip_gym.rl.transfer import check_compatible, needs_transfer

    run = run_folder_of(path)
    if run is None:  # a bare model: its spaces must be this run's (checked on loading)
        return None
    source = run.read_config()
    if source[0] != env_id:  # another task: only the same spaces carry over (checked on loading)
        return None
    ifaces = [_env_interface(env_name, kwargs.get("env_kwargs")) for env_name, kwargs in (source, (env_id, cfg))]
    if not needs_transfer(*ifaces):
        return None
    check_compatible(ifaces[0], ifaces[1], f"--trained-agent {path}")
    return ifaces[0], ifaces[1]


def _read_trained_agent(path: str, env_id: str, cfg: dict[str, Any], trust: bool) -> TrainedAgent:
    """``--trained-agent``'s model, statistics and interfaces: signed by a run on this machine
    unless ``trust``; statistics are needed when this run normalizes. A model whose env has
    other entries than this run's (its run folder's config says) is carried over by name."""
    from tulip_gym.rl.export_start import is_export
    from tulip_gym.rl.transfer import transfer_stats

    if is_export(path):
        return _read_export(path, env_id, cfg)
    model_path = Path(path)
    if not model_path.is_file():
        raise ConfigError(f"--trained-agent {path}: no such model file")
    normalized = normalize_config(cfg) is not None
    stats_path = vecnormalize_for(model_path) if normalized else None
    if normalized and stats_path is None:
        raise ConfigError(f"--trained-agent {path}: this run normalizes observations and the model has no "
                          f"statistics file next to it")
    pair = read_model_pair(model_path, stats_path, trust)
    ifaces = _interfaces(model_path, env_id, cfg)
    stats = pair.stats
    if ifaces is not None:
        print(f"--trained-agent {path}: its env's entries differ from this run's; carried over by name")
        if stats is not None:
            stats = transfer_stats(stats, *ifaces)
    return TrainedAgent(pair.model_bytes, stats, ifaces)


def _read_export(path: str, env_id: str, cfg: dict[str, Any]) -> TrainedAgent:
    """An exported policy as a trained agent (:mod:`tulip_gym.rl.export_start`): the same env
    id and, where the entries differ, both interfaces. Its statistics go into the run's own
    VecNormalize (:func:`_load_export_weights`), which is built as for a fresh run."""
    from tulip_gym.rl.export_start import read_export
    from tulip_gym.rl.transfer import check_compatible, needs_transfer

    export = read_export(path)
    if export.spec.env_id != env_id:
        raise ConfigError(f"--trained-agent {path}: an export of {export.spec.env_id}, this run trains {env_id}")
    theirs, mine = export.spec.interface(), _env_interface(env_id, cfg.get("env_kwargs"))
    check_compatible(theirs, mine, f"--trained-agent {path}")
    ifaces = (theirs, mine) if needs_transfer(theirs, mine) else None
    if ifaces is not None:
        print(f"--trained-agent {path}: its env's entries differ from this run's; carried over by name")
    return TrainedAgent(None, None, ifaces, export)


def _load_policy_weights(model: Any, source: TrainedAgent, path: str) -> None:
    """Copy the policy (networks and action log std) of the zip into ``model``: as it is when
    the envs' entries agree (then its observation and action spaces must be the model's), by
    name when they differ (:func:`tulip_gym.rl.transfer.transfer_state_dict`)."""
    from stable_baselines3 import PPO

    from tulip_gym.rl.transfer import transfer_state_dict

    if source.export is not None:
        _load_export_weights(model, source, path)
        return
    src = PPO.load(io.BytesIO(source.model_bytes), device=model.device)
    state = src.policy.state_dict()
    if source.interfaces is not None:
        state = transfer_state_dict(state, model.policy.state_dict(), *source.interfaces)
    else:
        for what in ("observation_space", "action_space"):
            mine, theirs = getattr(model, what), getattr(src, what)
            if mine.shape != theirs.shape:
                raise ConfigError(f"--trained-agent {path}: its {what} {theirs.shape} is not this run's {mine.shape}")
    try:
        model.policy.load_state_dict(state)
    except RuntimeError as exc:
        raise ConfigError(f"--trained-agent {path}: its policy does not fit this run's policy_kwargs ({exc})") from None


def _load_export_weights(model: Any, source: TrainedAgent, path: str) -> None:
    """The export's actor into ``model`` (by name where the entries differ), and its observation
    statistics into the model's VecNormalize when the run normalizes (var = 1 / inv_std^2 - eps
    with the run's eps, count the export's steps, so the first rollouts barely move them; the
    return statistics stay fresh); the critic and the log std stay the new model's own (an
    export has neither)."""
    import torch
    from stable_baselines3.common.vec_env import VecNormalize

    from tulip_gym.rl.transfer import transfer_moments, transfer_state_dict

    mine = model.policy.state_dict()
    unknown = sorted(set(source.export.actor) - set(mine))
    if unknown:
        raise ConfigError(f"--trained-agent {path}: its actor has parameters {unknown} that this run's policy "
                          f"lacks: its policy_kwargs differ")
    src = {k: v.clone() for k, v in mine.items()}
    for key, value in source.export.actor.items():
        src[key] = torch.as_tensor(value, dtype=mine[key].dtype)
    if source.interfaces is not None:
        src = transfer_state_dict(src, mine, *source.interfaces)
    bad = [f"{k}: {tuple(src[k].shape)} vs {tuple(mine[k].shape)}" for k in mine if src[k].shape != mine[k].shape]
    if bad:
        raise ConfigError(f"--trained-agent {path}: its actor does not fit this run's policy_kwargs ({'; '.join(bad)})")
    model.policy.load_state_dict(src)
    venv = model.get_env()
    if isinstance(venv, VecNormalize) and venv.norm_obs:
        export = source.export
        mean, var = export.obs_mean.copy(), export.obs_var(venv.epsilon)
        if source.interfaces is not None:
            mean, var = transfer_moments(mean, var, *source.interfaces)
        venv.obs_rms.mean, venv.obs_rms.var = mean, var
        venv.obs_rms.count = float(max(export.num_timesteps, 1))
    print(f"--trained-agent {path}: the exported actor is loaded; the critic starts untrained "
          f"(held-actor warm-up: --critic-warmup)")


def _learn(start: Start, args: argparse.Namespace) -> int:
    """Learn ``start.steps`` more timesteps; save a checkpoint on Ctrl-C/SIGTERM, the final
    model at the end."""
    model, run_folder = start.model, start.run
    callbacks = (training_callbacks(run_folder, start.cfg, start.env_id, model.n_envs, args.seed,
                                    int(model.num_timesteps)) + list(extra_callbacks()))
    warmup = int(getattr(args, "critic_warmup", None) or 0)
    if warmup > model.num_timesteps:
        callbacks.append(FreezeActor(warmup))
    try:
        with _sigterm_as_keyboard_interrupt():
            model.learn(start.steps, callback=callbacks, progress_bar=not args.no_progress,
                        reset_num_timesteps=start.reset, tb_log_name="PPO")
    except KeyboardInterrupt:
        path = save_checkpoint(model, run_folder)
        print(f"\ninterrupted at {model.num_timesteps} steps: saved {path}; "
              f"continue with: {shlex.join([*COMMAND, '--resume', str(run_folder.root)])}")
        return INTERRUPTED_EXIT_CODE
    finally:
        _close_quietly(model.get_env())
    write_model_pair(model, run_folder.model, run_folder.vecnormalize)
    print(f"done: {model.num_timesteps} steps; final model {run_folder.model}")
    return 0


@contextlib.contextmanager
def _sigterm_as_keyboard_interrupt() -> Iterator[None]:
    """Turn SIGTERM into KeyboardInterrupt while training, so both save a checkpoint."""

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _close_quietly(venv: Any) -> None:
    """Close the envs; subprocess workers may already be gone after Ctrl-C (SIGINT hits them too)."""
    try:
        venv.close()
    except (EOFError, BrokenPipeError, ConnectionResetError) as exc:
        print(f"(vec env workers already stopped: {type(exc).__name__})")


def _prepare_resume(args: argparse.Namespace, argv: list[str], defaults: dict[str, Any]) -> Start:
    """Lock the run and load the newest loadable of its checkpoints and final model."""
    run_folder = RunArtifacts(Path(args.resume))
    if not run_folder.root.is_dir():
        raise ConfigError(f"--resume {run_folder.root}: no such run folder")
    env_id, cfg = run_folder.read_config()
    try:
        saved = json.loads(run_folder.args.read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(f"cannot read {run_folder.args} ({exc})") from None
    changed = [k for k in _RESUME_FIXED if getattr(args, k) != defaults[k] and getattr(args, k) != saved.get(k)]
    if changed:
        raise ConfigError(f"--resume continues a run as it was configured; cannot change {changed}")
    if args.total_timesteps is not None:
        cfg["n_timesteps"] = args.total_timesteps
    if args.n_envs is not None:
        cfg["n_envs"] = args.n_envs
    validate_entry(f"{env_id} (in {run_folder.config})", cfg)
    check_rollout(cfg)
    lock = RunLock(run_folder.root)
    lock.acquire()
    try:
        seed = int(saved.get("seed", 0))
        model, steps, path = _load_newest(run_folder, env_id, cfg, seed, args)
    except BaseException:
        lock.release()
        raise
    remaining = int(cfg["n_timesteps"]) - steps
    print(f"resuming {run_folder.root} from {path.relative_to(run_folder.root)} ({steps} steps, "
          f"{max(remaining, 0)} to go)")
    args.seed = seed
    args.critic_warmup = int(saved.get("critic_warmup") or 0)  # the run's own (a resume in the warm-up holds the actor on)

    def record() -> None:
        if args.total_timesteps is not None:
            run_folder.config.write_text(yaml.safe_dump({env_id: cfg}, sort_keys=False))
        with run_folder.command.open("a") as f:
            f.write(_command_line(argv) + "\n")

    return Start(run_folder, lock, env_id, cfg, model, remaining, False, record)


def _load_newest(run_folder: RunArtifacts, env_id: str, cfg: dict[str, Any], seed: int,
                 args: argparse.Namespace) -> tuple[Any, int, Path]:
    """(model with its training env, steps, path) of the newest candidate that loads; each one
    that does not is named with the reason, and the previous one is tried."""
    from stable_baselines3 import PPO

    normalized = normalize_config(cfg) is not None
    problems: list[str] = []
    for steps, model_path, stats_path in run_folder.resume_candidates():
        try:
            pair = read_model_pair(model_path, stats_or_legacy(stats_path) if normalized else None, args.trust)
            if steps is None:
                raise ArtifactError("its step count (num_timesteps in the zip's data) is unreadable")
            venv = training_env(env_id, cfg, seed + steps, args.vec_env, pair.stats)
            try:
                model = PPO.load(io.BytesIO(pair.model_bytes), env=venv, device=args.device,
                                 tensorboard_log=str(run_folder.tb))
            except BaseException:
                venv.close()
                raise
        except _LOAD_ERRORS as exc:
            reason = str(exc) if isinstance(exc, ArtifactError) else f"{type(exc).__name__}: {exc}"
            problems.append(f"{model_path}: {reason}")
            print(f"cannot resume from {model_path}: {reason}; trying the previous checkpoint")
            continue
        if int(model.num_timesteps) != steps:
            print(f"note: {model_path.name} holds {model.num_timesteps} steps")
        return model, int(model.num_timesteps), model_path
    if not problems:
        raise ConfigError(f"run {run_folder.root} has no checkpoint or final model to resume from; remove the "
                          f"folder to start it anew")
    hint = " (pass --trust if you trust these files)" if any("--trust" in p for p in problems) else ""
    raise ConfigError(f"run {run_folder.root}: no checkpoint or final model could be loaded{hint}:\n  "
                      + "\n  ".join(problems))
