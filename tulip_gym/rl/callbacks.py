"""Training callbacks: signed checkpoints, the best model, evaluation history, and the initial
std of named action entries.

:class:`ActionLogStd` is also the config file's hook for RL Baselines3 Zoo: an entry's
``callback: [{tulip_gym.rl.callbacks.ActionLogStd: {routine_pace: -0.5}}]`` makes the Zoo set
those entries' initial log std when training starts; ``train/ppo.py`` reads the same entry as
``action_log_std`` and sets it right after building the model (:func:`set_action_log_std`).
"""

from __future__ import annotations

import time
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

from tulip_gym.rl.artifacts import write_model_pair
from tulip_gym.rl.config import log_std_map_rule
from tulip_gym.rl.errors import ConfigError
from tulip_gym.rl.factory import evaluation_env
from tulip_gym.rl.runs import STATS_FILE, RunArtifacts

__all__ = ["ActionLogStd", "TerrainLevelLog", "check_action_log_std", "set_action_log_std", "training_callbacks", "save_checkpoint",
           "EVAL_SEED_OFFSET"]

#: The evaluation env's seed is the run's seed plus this (its episodes differ from training's).
EVAL_SEED_OFFSET = 10_000


# ---------------------------------------------------------------------------------- action log std
def check_action_log_std(per_action: Any, action_names: list[str], from_scratch: bool = False) -> dict[str, float]:
    """The ``action_log_std`` entries to set, checked against the env's action names. From
    scratch, entries the env lacks (residual-only ones) are dropped with a message; otherwise an
    unknown name is an error, as is a value that is not a finite number."""
    if log_std_map_rule(per_action):
        raise ConfigError(f"action_log_std must map action names to finite numbers, got {per_action!r}")
    missing = sorted(set(per_action) - set(action_names))
    if missing and not from_scratch:
        raise ConfigError(f"action_log_std names unknown action entries {missing}; "
                          f"the env's are {action_names}")
    if missing:
        print(f"--from-scratch: dropped action_log_std for absent action entries {missing}")
    return {k: float(v) for k, v in per_action.items() if k in action_names}


def set_action_log_std(policy: Any, per_action: Any, action_names: list[str], from_scratch: bool = False) -> None:
    """Set the initial log std of named action entries of a Gaussian ``policy`` (e.g. a task
    entry that needs more exploration than the joint residuals), checked as
    :func:`check_action_log_std` does. With gSDE (``use_sde``) the log std is a
    (features, actions) matrix and the entry's column is set: that action's noise std is
    then exp(value) times the norm of the policy's latent features."""
    import torch

    with torch.no_grad():
        for name, value in check_action_log_std(per_action, action_names, from_scratch).items():
            policy.log_std[..., action_names.index(name)] = value


class ActionLogStd(BaseCallback):
    """``ActionLogStd(routine_pace=-0.5)``: when training starts, set those action entries'
    log std (names from the env's ``action_names``), overriding ``log_std_init`` for them.

    Only a model that has not been updated yet is changed, so continuing a trained agent
    (the Zoo's ``-i``) keeps its learned std.
    """

    def __init__(self, **per_action: float) -> None:
        super().__init__()
        if log_std_map_rule(per_action):
            raise ConfigError(f"ActionLogStd takes action names = finite numbers, got {per_action!r}")
        self.per_action = dict(per_action)

    def _on_training_start(self) -> None:
        if self.model._n_updates:  # SB3's update counter, saved with the model
            return
        (names,) = self.training_env.get_attr("action_names", indices=[0])
        set_action_log_std(self.model.policy, self.per_action, list(names))

    def _on_step(self) -> bool:
        return True


class FreezeActor(BaseCallback):
    """Hold the actor still (its own layers ``mlp_extractor.policy_net``, ``action_net`` and the
    action ``log_std``) until the model has ``until`` timesteps, so that PPO's updates train
    only the critic: a warm start whose critic is untrained (an exported policy,
    :mod:`tulip_gym.rl.export_start`) would otherwise move the actor along meaningless
    advantages. The rollouts still come from the (unchanged) actor; its KL to itself is 0."""

    def __init__(self, until: int) -> None:
        super().__init__()
        if not (isinstance(until, int) and until >= 0):
            raise ConfigError(f"FreezeActor needs a step count >= 0, got {until!r}")
        self.until = until
        self.frozen = False

    def actor_parameters(self) -> list[Any]:
        """The parameters that only the actor uses."""
        policy = self.model.policy
        return [*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters(), policy.log_std]

    def _set(self, frozen: bool) -> None:
        for p in self.actor_parameters():
            p.requires_grad_(not frozen)
        self.frozen = frozen

    def _on_training_start(self) -> None:
        if self.model.num_timesteps < self.until:
            self._set(True)
            print(f"critic warm-up: the actor is held until {self.until} steps")

    def _on_rollout_end(self) -> None:  # before the update of the rollout just collected
        if self.frozen and self.model.num_timesteps >= self.until:
            self._set(False)
            print(f"critic warm-up done at {self.model.num_timesteps} steps: the actor trains")

    def _on_training_end(self) -> None:
        if self.frozen:
            self._set(False)

    def _on_step(self) -> bool:
        return True


# ---------------------------------------------------------------------------------- run folders
def save_checkpoint(model: Any, run: RunArtifacts) -> Path:
    """Save model + statistics as the pair ``checkpoints/rl_model_<steps>_steps``; return the zip."""
    return write_model_pair(model, *run.checkpoint_pair(int(model.num_timesteps)))


class _Checkpoint(BaseCallback):
    """Every ``every`` calls (``save_freq`` timesteps over ``n_envs``), as SB3's
    CheckpointCallback counts, save a checkpoint pair atomically."""

    def __init__(self, run: RunArtifacts, every: int) -> None:
        super().__init__()
        self.run, self.every = run, every

    def _on_step(self) -> bool:
        if self.n_calls % self.every == 0:
            save_checkpoint(self.model, self.run)
        return True


class _SaveBest(BaseCallback):
    """Save the new best model with the training statistics as a signed pair (SB3's own
    saver writes in place)."""

    def __init__(self, run: RunArtifacts) -> None:
        super().__init__()
        self.run = run

    def _on_step(self) -> bool:
        write_model_pair(self.model, self.run.best_model, self.run.best / STATS_FILE)
        return True


def training_callbacks(run: RunArtifacts, cfg: dict[str, Any], env_id: str, n_envs: int, seed: int,
                       done_steps: int = 0) -> list[BaseCallback]:
    """Atomic checkpoints every ``save_freq`` steps and an evaluation every ``eval_freq``
    steps keeping the best model, both as signed pairs; on resume (``done_steps``) the
    earlier evaluations are kept."""
    out: list[BaseCallback] = []
    save_freq = int(cfg.get("save_freq", 0) or 0)
    if save_freq > 0:
        out.append(_Checkpoint(run, max(save_freq // n_envs, 1)))
    eval_freq = int(cfg.get("eval_freq", 0) or 0)
    if eval_freq > 0:
        episodes = int(cfg.get("n_eval_episodes", 5))
        eval_seed = seed + EVAL_SEED_OFFSET
        cb = _TimedEval(evaluation_env(env_id, cfg, eval_seed, episodes),
                        eval_seed=eval_seed, callback_on_new_best=_SaveBest(run), n_eval_episodes=episodes,
                        eval_freq=max(eval_freq // n_envs, 1), log_path=str(run.eval),
                        best_model_save_path=None, deterministic=True, verbose=0)
        _restore_eval_history(cb, run, done_steps)
        out.append(cb)
    if (cfg.get("env_kwargs") or {}).get("terrain_curriculum"):
        out.append(TerrainLevelLog())
    return out


class TerrainLevelLog(BaseCallback):
    """Under a terrain curriculum, the training envs' mean lane (``info["terrain_level"]``) at
    each rollout's end, logged as ``rollout/terrain_level`` (tensorboard and the progress log):
    how far up the lanes the policy has earned its way."""

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        levels = [info["terrain_level"] for info in self.locals.get("infos", ()) if "terrain_level" in info]
        if levels:
            self.logger.record("rollout/terrain_level", float(np.mean(levels)))


class _TimedEval(EvalCallback):
    """SB3's EvalCallback that also records, per evaluation, the run's wall-clock time
    (``walltime`` in ``evaluations.npz``, seconds of training including the evaluations, since
    the run started; a resumed run continues from the last evaluation it kept), so that
    learning curves can be drawn against wall time (``eval/learning_curves.py --x walltime``).

    ``eval_seed``: every evaluation re-seeds its env with it first, so that each runs the same
    episodes (starts, model draws, pushes) and the returns compare across evaluations and the
    best model is the best policy, not the luckiest draw; None: SB3's (the env's generators
    go on from one evaluation to the next)."""

    def __init__(self, *args: Any, eval_seed: int | None = None, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.eval_seed = eval_seed
        self.walltimes: list[float] = []
        self._t0 = 0.0
        self._offset = 0.0

    def _on_training_start(self) -> None:
        super()._on_training_start()
        self._t0 = time.perf_counter()
        self._offset = self.walltimes[-1] if self.walltimes else 0.0

    def _on_step(self) -> bool:
        before = len(self.evaluations_timesteps)
        if self.eval_seed is not None and self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
            self.eval_env.seed(self.eval_seed)  # applied at the evaluation's reset
        go_on = super()._on_step()
        if len(self.evaluations_timesteps) > before:
            self.walltimes.append(self._offset + time.perf_counter() - self._t0)
            np.savez(self.log_path, timesteps=self.evaluations_timesteps, results=self.evaluations_results,
                     ep_lengths=self.evaluations_length, walltime=self.walltimes)
        return go_on


def _restore_eval_history(cb: EvalCallback, run: RunArtifacts, done_steps: int) -> None:
    """On resume, keep earlier evaluations (and the best score) instead of overwriting them;
    those made after the checkpoint (``done_steps``) are dropped, as that stretch is redone.
    An unreadable history (SB3 writes it in place: a kill can cut it) is named and restarted."""
    path = run.eval / "evaluations.npz"
    if not path.is_file():
        return
    try:
        with np.load(path, allow_pickle=False) as old:
            keep = np.asarray(old["timesteps"]) <= done_steps
            timesteps, results, lengths = old["timesteps"][keep], old["results"][keep], old["ep_lengths"][keep]
            walltimes = old["walltime"][keep] if "walltime" in old else []
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
        print(f"cannot read the evaluation history {path} ({exc}); it starts afresh")
        return
    cb.evaluations_timesteps = list(timesteps)
    cb.evaluations_results = [list(r) for r in results]
    cb.evaluations_length = [list(r) for r in lengths]
    if isinstance(cb, _TimedEval) and len(walltimes) == len(timesteps):
        cb.walltimes = [float(t) for t in walltimes]
    if cb.evaluations_results:
        cb.best_mean_reward = float(max(np.mean(r) for r in cb.evaluations_results))
