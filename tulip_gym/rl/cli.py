"""The command lines: ``train/ppo.py`` = ``tulip-train``, ``eval/evaluate.py`` = ``tulip-eval``,
``eval/export.py`` = ``tulip-export`` (each ``main(argv)`` returns the exit code).

Bad arguments, configs, env kwargs, busy or unusable run folders and untrusted files stop
with a parser error (exit code 2) naming the culprit, before anything is written.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from tulip_gym.policy import ONNX_FILE, SPEC_FILE, PolicyMismatchError
from tulip_gym.rl.config import DEFAULT_CONFIG, apply_overrides, resolve_env_id
from tulip_gym.rl.errors import ArtifactError, ConfigError
from tulip_gym.rl.factory import DEFAULT_VEC_ENV, VEC_ENVS

__all__ = ["train_parser", "train_main", "eval_parser", "eval_main", "export_main"]

_RAW = argparse.RawDescriptionHelpFormatter
_TRUST_HELP = ("load SB3 zips / .pkl statistics not written by a run on this machine (they can run code "
               "when loaded: only for files you trust; the ONNX export is the safe form to share)")


# ---------------------------------------------------------------------------------- train
def train_parser() -> argparse.ArgumentParser:
    """The arguments of ``train/ppo.py`` / ``tulip-train``."""
    p = argparse.ArgumentParser(description="Train (or resume) a residual PPO policy on a Tulip environment.",
                                formatter_class=_RAW, epilog="""\
examples:
  python train/ppo.py --env TulipWalk                      # latest TulipWalk-v*, residual
  python train/ppo.py --env TulipStand --from-scratch -p n_steps=512 -p policy_kwargs.log_std_init=-1
  python train/ppo.py --resume runs/TulipStand-v0__0__20250101-120000
  python train/ppo.py --env TulipWalk-v1 -i runs/old/best/best_model.zip --run-dir runs/finetune

Hyperparameters come from the config (RL Baselines3 Zoo format, one entry per env id, plus
its train_ppo section) and -p key=value overrides (values parsed as YAML; policy_kwargs.<k>,
env_kwargs.<k> and normalize.<k> reach into the nested dicts). Ctrl-C or SIGTERM saves a
checkpoint (exit code 130); --resume continues from the newest checkpoint or final model.""")
    p.add_argument("--env", help="env id or bare name (TulipWalk -> latest TulipWalk-v*)")
    p.add_argument("--config", default=str(DEFAULT_CONFIG), help="Zoo-format hyperparameter yaml")
    p.add_argument("--total-timesteps", type=int, help="override n_timesteps")
    p.add_argument("--n-envs", type=int, help="override n_envs")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--from-scratch", action="store_true",
                   help="absolute setpoints (residual=False): no baseline under the policy")
    p.add_argument("--run-dir", help="run folder (default runs/<env>__<seed>__<time>)")
    p.add_argument("--runs-root", default="runs", help="where default run folders go")
    p.add_argument("--resume", metavar="RUN_DIR",
                   help="continue a run from the newest of its checkpoints and final model")
    p.add_argument("-i", "--trained-agent", metavar="MODEL",
                   help="a new run that starts from this model's policy weights and normalization "
                        "statistics (fine-tuning, as RL Zoo's -i), under this run's own config: a "
                        "model zip, or an exported policy (a folder with policy.json + policy.onnx, "
                        "e.g. policies/TulipWalk-v1: its actor, with an untrained critic); the same "
                        "env id, entries that differ carried over by name")
    p.add_argument("--critic-warmup", type=int, metavar="STEPS",
                   help="with --trained-agent: hold the actor still for the first STEPS steps while "
                        "the critic learns (default: 200000 for an exported policy, 0 for a zip)")
    p.add_argument("--reset-log-std", action="store_true",
                   help="with --trained-agent: start from this run's configured action log std "
                        "(policy_kwargs' log_std_init, action_log_std) instead of the agent's learnt "
                        "one, e.g. to explore wider in a fine-tune")
    p.add_argument("--trust", action="store_true", help=f"with --resume or --trained-agent: {_TRUST_HELP}")
    p.add_argument("-p", "--param", action="append", default=[], metavar="KEY=VALUE",
                   help="hyperparameter override (YAML value), repeatable")
    p.add_argument("--vec-env", choices=VEC_ENVS, default=DEFAULT_VEC_ENV,
                   help="dummy / subproc: SB3's VecEnvs over single envs; batch: the env's vector env "
                        "on mujoco.batch.Batch (the same transitions, N envs per call); auto (default): "
                        "batch where the env has a vector env, else dummy")
    p.add_argument("--device", default="cpu", help="torch device (MLP PPO is fastest on cpu)")
    p.add_argument("--torch-threads", type=int, default=1,
                   help="torch CPU threads (default 1: with the small MLPs one thread is as fast, "
                        "and two runs side by side on two cores were 10x slower with torch's default)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--verbose", type=int, default=0)
    return p


def train_main(argv: list[str] | None = None) -> int:
    """Train (or resume) one run; returns 0, or 130 when interrupted (checkpoint saved)."""
    from tulip_gym.rl import trainer

    parser = train_parser()
    args = parser.parse_args(argv)
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        start = trainer.prepare(args, argv, defaults=vars(parser.parse_args([])))
    except (ConfigError, ArtifactError) as exc:
        parser.error(str(exc))
    return trainer.run(start, args)


# ---------------------------------------------------------------------------------- evaluate
def eval_parser() -> argparse.ArgumentParser:
    """The arguments of ``eval/evaluate.py`` / ``tulip-eval``."""
    from tulip_gym.rl.evaluation import DEFAULT_OUT_ROOT, EVAL_MODES, MAX_EVAL_BATCH

    p = argparse.ArgumentParser(
        description="Evaluate the scripted baseline and learned policies on the same seeds; table, CSV, plots.",
        formatter_class=_RAW, epilog="""\
examples:
  python eval/evaluate.py --env TulipStand --episodes 20 --out out/eval_stand
  python eval/evaluate.py --policy runs/TulipWalk-v0__0__... --scratch-policy out/export_scratch \\
      --episodes 20 --out out/eval_walk --rerun out/walk.rrd
  python eval/evaluate.py --env TulipStand --env-kwargs '{"push_force": 30}' --out out/push30

--policy / --scratch-policy take a run folder, a model .zip or an exported .onnx (or its
folder); each runs in the env it was trained in, the baseline in the same env with the zero
residual. Writes metrics.md, summary.csv, episodes.csv, metrics_box.png, metrics_bar.png.""")
    p.add_argument("--env", help="env id or bare name; optional when --policy names it")
    p.add_argument("--policy", help="run folder, model .zip or exported .onnx")
    p.add_argument("--scratch-policy", help="a from-scratch policy (same forms as --policy)")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", help=f"output folder (default {DEFAULT_OUT_ROOT}/<env id>__<policy name>, "
                                 f"or __baseline without --policy)")
    p.add_argument("--force", action="store_true",
                   help="replace the results already in the output folder (and the --rerun file)")
    p.add_argument("--trust", action="store_true", help=_TRUST_HELP)
    p.add_argument("--rerun", metavar="FILE.rrd", help="record the first episode of the learned policy "
                   "(the baseline without --policy) for the rerun viewer")
    p.add_argument("--env-kwargs", default="{}", help='JSON env kwargs for all controllers, e.g. {"push_force": 30}')
    p.add_argument("--video", metavar="DIR", help="also write every episode as DIR/<controller>_seed<seed>.mp4 "
                   "(baseline and policies; offscreen rendering: MUJOCO_GL=egl)")
    p.add_argument("--mode", choices=EVAL_MODES, default="auto",
                   help="batch: up to %d episodes at once in the env's vector env (the same results as "
                        "single for ONNX policies and the baseline); single: one env, episode after episode; "
                        "auto (default): batch where the env has a vector env and no --video" % MAX_EVAL_BATCH)
    p.add_argument("--no-progress", action="store_true")
    return p


def eval_main(argv: list[str] | None = None) -> int:
    """Evaluate, write the outputs and print the table; returns 0."""
    import torch

    from tulip_gym.rl import evaluation as ev

    parser = eval_parser()
    args = parser.parse_args(argv)
    # One policy forward per step on a tiny MLP: extra threads only contend with training runs
    # (with torch's default, evaluating beside two training runs was 10x slower).
    torch.set_num_threads(1)
    try:
        if args.episodes < 1:
            raise ConfigError(f"--episodes must be >= 1, got {args.episodes}")
        env_kwargs = json.loads(args.env_kwargs)
        if not isinstance(env_kwargs, dict):
            raise ConfigError(f"--env-kwargs must be a JSON object, got {args.env_kwargs!r}")
        learned = [ev.load_controller(n, s, args.trust)
                   for n, s in (("policy", args.policy), ("scratch", args.scratch_policy)) if s]
        env_id = resolve_env_id(args.env) if args.env else None
        ids = {c.env_id for c in learned} | ({env_id} if env_id else set())
        if not ids:
            raise ConfigError("give --env (baseline only) or --policy")
        if len(ids) > 1:
            raise ConfigError(f"the environment ids disagree: {sorted(ids)}")
        (env_id,) = ids
        out = Path(args.out) if args.out else ev.default_out(env_id, args.policy, args.scratch_policy)
        ev.check_free(out, args.rerun, args.force, args.video)
        base_kwargs = {k: v for k, v in (learned[0].env_kwargs if learned else {}).items() if k != "residual"}
        controllers = [ev.baseline_for(env_id, base_kwargs), *learned]
        # evaluate() builds and checks every env before the first episode, so a rejected or
        # contradicting env kwarg stops here too, before anything is written
        results = ev.evaluate(controllers, args.episodes, args.seed, env_kwargs, progress=not args.no_progress,
                              video_dir=args.video, mode=args.mode)
    except (ConfigError, ArtifactError, PolicyMismatchError, FileNotFoundError, json.JSONDecodeError) as exc:
        parser.error(str(exc))
    title = f"{env_id}" + (f" {env_kwargs}" if env_kwargs else "")
    paths = ev.write_outputs(results, out, title)
    print(paths["markdown"].read_text())
    print("wrote " + ", ".join(str(p) for p in paths.values()))
    if args.video:
        print(f"videos: {args.video}/<controller>_seed<seed>.mp4")
    if args.rerun:
        from tulip_gym.viz.rerun_log import record_episode

        main_c = controllers[-1] if not args.scratch_policy else controllers[1]
        env = ev.controller_env(main_c, env_kwargs)
        try:
            record_episode(env, main_c.policy, args.rerun, seed=args.seed)
        finally:
            env.close()
        print(f"recorded {main_c.name} (seed {args.seed}) to {args.rerun}: rerun {args.rerun}")
    return 0


# ---------------------------------------------------------------------------------- export
def export_main(argv: list[str] | None = None) -> int:
    """Export a run (or model file) to ONNX + JSON; returns 0."""
    from tulip_gym.rl.export import export

    p = argparse.ArgumentParser(
        description="Export a trained run to policy.onnx + policy.json for tulip_gym.policy.OnnxPolicy.",
        formatter_class=_RAW, epilog="""\
examples:
  python eval/export.py runs/TulipStand-v0__0__20250101-120000 --out out/export
  python eval/export.py runs/.../best/best_model.zip --out out/export_best
  python eval/export.py policies/TulipWalk-v0/sb3 --out out/walk --trust   # a zip from elsewhere
  python eval/export.py runs/.../best/best_model.zip --out out/walk --env-kwarg path_gain=3.0""")
    p.add_argument("run", help="run folder or model .zip")
    p.add_argument("--out", required=True, help="folder for policy.onnx + policy.json")
    p.add_argument("--which", choices=("final", "best", "last"), default="final",
                   help="which model of a run folder")
    p.add_argument("--trust", action="store_true", help=_TRUST_HELP)
    p.add_argument("--env-kwarg", action="append", default=[], metavar="KEY=VALUE",
                   help="a setting the policy runs with over its training kwargs (YAML value; repeatable), "
                        "e.g. path_gain=3.0; recorded in policy.json")
    args = p.parse_args(argv)
    for kv in args.env_kwarg:
        if "=" not in kv:
            p.error(f"--env-kwarg {kv!r} must look like KEY=VALUE")
    try:
        changed = apply_overrides({"env_kwargs": {}}, [f"env_kwargs.{kv}" for kv in args.env_kwarg])["env_kwargs"]
        out = export(args.run, args.out, args.which, args.trust, env_kwargs=changed)
    except (ConfigError, ArtifactError, FileNotFoundError) as exc:
        p.error(str(exc))
    print(f"wrote {out / ONNX_FILE} and {out / SPEC_FILE}")
    return 0
