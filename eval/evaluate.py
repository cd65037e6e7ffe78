"""Evaluate the scripted baseline and learned policies on the same seeds; table, CSV, plots.

    python eval/evaluate.py --env TulipStand --episodes 20 --out out/eval_stand
    python eval/evaluate.py --policy runs/TulipWalk-v0__0__... --scratch-policy out/export_scratch \
        --episodes 20 --out out/eval_walk --rerun out/walk.rrd
    python eval/evaluate.py --env TulipStand --env-kwargs '{"push_force": 30}' --out out/push30

``--policy`` / ``--scratch-policy`` take a run folder, a model ``.zip`` or an exported ``.onnx``
(or its folder). Each controller runs in the environment it was trained in (its env kwargs,
residual or absolute); the baseline runs the same env in residual mode with the zero action.
``--env-kwargs`` (JSON) overrides env kwargs for all of them, e.g. the push force; an override
that contradicts what a policy was trained with (residual, action_scale, tempo_range, the
observation layout: :func:`tulip_gym.policy.check_interface`) is refused, naming the key.

An SB3 ``.zip`` holds pickled objects that can run code when loaded: one not written by a
run on this machine (e.g. ``policies/*/sb3``) needs ``--trust``; the ONNX export never does.

Episode ``k`` of every controller starts from ``reset(seed=seed + k)``, so the start states and
the push sequences (drawn from the env's RNG) match across controllers up to where their
actions make the trajectories differ. Metrics are whatever ``env.unwrapped.episode_metrics()``
returns, plus ``return`` and ``length``; the outputs in ``--out`` (default
``out/eval/<env id>__<policy name>`` or ``__baseline``; a folder that already holds results is
only replaced with ``--force``):

    metrics.md       mean ± std (and min..max) per metric and controller
    summary.csv      controller, metric, mean, std, min, median, max, n
    episodes.csv     one row per episode and controller
    metrics_box.png  box plots per metric;  metrics_bar.png  means with std error bars
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import re
import sys
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as ``python eval/evaluate.py``: make the repo root importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym
import numpy as np

from train.artifacts import ArtifactError
from train.ppo import ConfigError, load_run, resolve_env_id
from tulip_gym.policy import SPEC_FILE, EpisodeResult, OnnxPolicy, Policy, PolicyMismatchError, run_episode

__all__ = ["main", "Controller", "load_controller", "evaluate", "summarize", "write_outputs",
           "controller_env", "default_out"]

DEFAULT_OUT_ROOT = Path("out/eval")


@dataclasses.dataclass
class Controller:
    """A named way to act in an env: ``policy=None`` is the scripted baseline alone."""

    name: str
    env_id: str
    env_kwargs: dict[str, Any]
    policy: Policy | None


def load_controller(name: str, source: str | Path, trust: bool = False) -> Controller:
    """A learned controller from a run folder, a model .zip, an .onnx file or an export folder.

    An SB3 zip not signed by a run on this machine needs ``trust`` (it can run code when
    loaded, see :func:`train.artifacts.read_model_pair`); ONNX never does.
    """
    path = Path(source)
    if path.suffix == ".onnx" or (path.is_dir() and (path / SPEC_FILE).is_file()):
        onnx = OnnxPolicy.load(path)
        return Controller(name, onnx.spec.env_id, dict(onnx.spec.env_kwargs), onnx)
    run = load_run(path, trust=trust)
    return Controller(name, run.env_id, dict(run.env_kwargs), run)


def baseline_for(env_id: str, env_kwargs: dict[str, Any]) -> Controller:
    """The scripted baseline in the same env (residual mode, zero action)."""
    return Controller("baseline", env_id, {**env_kwargs, "residual": True}, None)


def controller_env(c: Controller, env_kwargs: dict[str, Any] | None = None) -> gym.Env:
    """The env ``c`` runs in (its kwargs, then ``env_kwargs`` on top), checked against the
    policy: raises :class:`ConfigError` for kwargs the env rejects and
    :class:`PolicyMismatchError` for ones that contradict the policy, naming the key."""
    overrides = dict(env_kwargs or {})
    try:
        env = gym.make(c.env_id, **{**c.env_kwargs, **overrides})
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"env kwargs {overrides} rejected by {c.env_id} ({c.name}): {exc}") from None
    check = getattr(c.policy, "check_env", None)
    try:
        if check is not None:
            check(env)
    except PolicyMismatchError as exc:
        env.close()
        given = f" (env kwargs given: {overrides})" if overrides else ""
        raise PolicyMismatchError(f"{c.name}: {exc}{given}") from None
    return env


def evaluate(controllers: list[Controller], episodes: int, seed: int, env_kwargs: dict[str, Any] | None = None,
             progress: bool = True) -> dict[str, list[EpisodeResult]]:
    """Run every controller for ``episodes`` episodes on seeds ``seed, seed + 1, ...``.

    All envs are built and checked (:func:`controller_env`) before the first episode.
    """
    from tqdm.auto import tqdm

    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    envs: list[gym.Env] = []
    try:
        for c in controllers:
            envs.append(controller_env(c, env_kwargs))
        results: dict[str, list[EpisodeResult]] = {}
        bar = tqdm(total=episodes * len(controllers), desc="episodes", unit="ep", disable=not progress)
        for c, env in zip(controllers, envs):
            results[c.name] = []
            for k in range(episodes):
                bar.set_postfix_str(c.name)
                results[c.name].append(run_episode(env, c.policy, seed + k))
                bar.update()
        bar.close()
    finally:
        for env in envs:
            env.close()
    return results


def _rows(results: dict[str, list[EpisodeResult]]) -> list[dict[str, Any]]:
    rows = []
    for name, eps in results.items():
        for k, r in enumerate(eps):
            rows.append({"controller": name, "episode": k, "seed": r.seed, "return": r.episode_return,
                         "length": r.length, **r.metrics})
    return rows


def metric_names(results: dict[str, list[EpisodeResult]]) -> list[str]:
    """``return``, ``length`` and the env's metrics, in first-seen order."""
    names = ["return", "length"]
    for eps in results.values():
        for r in eps:
            names += [k for k in r.metrics if k not in names]
    return names


def summarize(results: dict[str, list[EpisodeResult]]) -> dict[str, dict[str, dict[str, float]]]:
    """``{controller: {metric: {mean, std, min, median, max, n}}}`` (metrics a controller lacks: NaN)."""
    rows = _rows(results)
    out: dict[str, dict[str, dict[str, float]]] = {}
    for name in results:
        values = [r for r in rows if r["controller"] == name]
        out[name] = {}
        for m in metric_names(results):
            v = np.array([float(r.get(m, np.nan)) for r in values])
            out[name][m] = {"mean": float(np.mean(v)), "std": float(np.std(v)), "min": float(np.min(v)),
                            "median": float(np.median(v)), "max": float(np.max(v)), "n": int(v.size)}
    return out


def _fmt(x: float) -> str:
    return f"{x:.4g}"


def markdown_table(summary: dict[str, dict[str, dict[str, float]]], title: str) -> str:
    names = list(summary)
    metrics = list(next(iter(summary.values())))
    lines = [f"### {title}", "", "| metric | " + " | ".join(names) + " |",
             "|---|" + "---|" * len(names)]
    for m in metrics:
        cells = [f"{_fmt(s['mean'])} ± {_fmt(s['std'])} ({_fmt(s['min'])}..{_fmt(s['max'])})"
                 for s in (summary[n][m] for n in names)]
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    n = next(iter(summary.values()))[metrics[0]]["n"]
    lines += ["", f"mean ± std (min..max) over {n} episodes per controller, same seeds."]
    return "\n".join(lines) + "\n"


def _plots(results: dict[str, list[EpisodeResult]], out: Path, title: str) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metrics = metric_names(results)
    rows = _rows(results)
    names = list(results)
    cols = min(4, len(metrics))
    nrows = int(np.ceil(len(metrics) / cols))
    paths = []
    for kind in ("box", "bar"):
        fig, axes = plt.subplots(nrows, cols, figsize=(3.2 * cols, 2.8 * nrows), squeeze=False)
        for ax, m in zip(axes.flat, metrics):
            data = [np.array([float(r.get(m, np.nan)) for r in rows if r["controller"] == n]) for n in names]
            if kind == "box":
                ax.boxplot(data, tick_labels=names)
            else:
                ax.bar(names, [np.mean(d) for d in data], yerr=[np.std(d) for d in data], capsize=4,
                       color=[f"C{i}" for i in range(len(names))])
            ax.set_title(m)
            ax.tick_params(axis="x", labelrotation=20)
        for ax in axes.flat[len(metrics):]:
            ax.axis("off")
        fig.suptitle(title)
        fig.tight_layout()
        path = out / f"metrics_{kind}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths.append(path)
    return paths


def write_outputs(results: dict[str, list[EpisodeResult]], out: str | Path, title: str) -> dict[str, Path]:
    """Write metrics.md, summary.csv, episodes.csv and the two PNGs into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(results)
    (out / "metrics.md").write_text(markdown_table(summary, title))
    with (out / "summary.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["controller", "metric", "mean", "std", "min", "median", "max", "n"])
        for name, per in summary.items():
            for m, s in per.items():
                w.writerow([name, m, s["mean"], s["std"], s["min"], s["median"], s["max"], s["n"]])
    rows = _rows(results)
    fields = ["controller", "episode", "seed"] + metric_names(results)
    with (out / "episodes.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields, restval="")
        w.writeheader()
        w.writerows(rows)
    box, bar = _plots(results, out, title)
    return {"markdown": out / "metrics.md", "summary": out / "summary.csv",
            "episodes": out / "episodes.csv", "box": box, "bar": bar}


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="eval/evaluate.py", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", help="env id or bare name; optional when --policy names it")
    p.add_argument("--policy", help="run folder, model .zip or exported .onnx")
    p.add_argument("--scratch-policy", help="a from-scratch policy (same forms as --policy)")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", help=f"output folder (default {DEFAULT_OUT_ROOT}/<env id>__<policy name>, "
                                 f"or __baseline without --policy)")
    p.add_argument("--force", action="store_true",
                   help="replace the results already in the output folder (and the --rerun file)")
    p.add_argument("--trust", action="store_true",
                   help="load SB3 zips / .pkl statistics not written by a run on this machine (they can "
                        "run code when loaded; the ONNX export is the safe form to share)")
    p.add_argument("--rerun", metavar="FILE.rrd", help="record the first episode of the learned policy "
                   "(the baseline without --policy) for the rerun viewer")
    p.add_argument("--env-kwargs", default="{}", help='JSON env kwargs for all controllers, e.g. {"push_force": 30}')
    p.add_argument("--no-progress", action="store_true")
    return p


def _source_name(source: str | Path) -> str:
    """A short folder-safe name for a policy path: its folder (``<run>``, ``TulipWalk-v0_sb3``),
    with the file's stem when that is not the default ``policy`` / ``model``."""
    path = Path(source).resolve()
    name = path.parent.name if path.suffix in (".onnx", ".zip") else path.name
    if path.suffix in (".onnx", ".zip") and path.stem not in ("policy", "model"):
        name = f"{name}_{path.stem}"
    if name in ("sb3", "best", "checkpoints"):
        parent = path.parent.parent if path.suffix in (".onnx", ".zip") else path.parent
        name = f"{parent.name}_{name}"
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name) or "policy"


def default_out(env_id: str, policy: str | Path | None = None, scratch: str | Path | None = None) -> Path:
    """``out/eval/<env id>__<policy name>[__<scratch name>]``, or ``...__baseline``: one folder
    per env and controllers, so evaluations of different policies do not collide."""
    names = [_source_name(s) for s in (policy, scratch) if s] or ["baseline"]
    return DEFAULT_OUT_ROOT / "__".join([env_id, *names])


def _check_free(out: Path, rerun: str | None, force: bool) -> None:
    """Refuse to replace earlier results silently (``--force`` replaces them)."""
    if force:
        return
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        held = sorted(p.name for p in out.iterdir())[:6] if out.is_dir() else [out.name]
        raise ConfigError(f"output folder {out} already holds results ({', '.join(held)}); pass --force "
                          f"to replace them or --out to write elsewhere")
    if rerun and Path(rerun).exists():
        raise ConfigError(f"recording {rerun} exists; pass --force to replace it or name another file")


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    import torch

    # One policy forward per step on a tiny MLP: extra threads only contend with training runs
    # (with torch's default, evaluating beside two training runs was 10x slower).
    torch.set_num_threads(1)
    try:
        if args.episodes < 1:
            raise ConfigError(f"--episodes must be >= 1, got {args.episodes}")
        env_kwargs = json.loads(args.env_kwargs)
        if not isinstance(env_kwargs, dict):
            raise ConfigError(f"--env-kwargs must be a JSON object, got {args.env_kwargs!r}")
        learned = [load_controller(n, s, args.trust)
                   for n, s in (("policy", args.policy), ("scratch", args.scratch_policy)) if s]
        env_id = resolve_env_id(args.env) if args.env else None
        ids = {c.env_id for c in learned} | ({env_id} if env_id else set())
        if not ids:
            raise ConfigError("give --env (baseline only) or --policy")
        if len(ids) > 1:
            raise ConfigError(f"the environment ids disagree: {sorted(ids)}")
        (env_id,) = ids
        out = Path(args.out) if args.out else default_out(env_id, args.policy, args.scratch_policy)
        _check_free(out, args.rerun, args.force)
        base_kwargs = {k: v for k, v in (learned[0].env_kwargs if learned else {}).items() if k != "residual"}
        controllers = [baseline_for(env_id, base_kwargs), *learned]
        # evaluate() builds and checks every env before the first episode, so a rejected or
        # contradicting env kwarg stops here too, before anything is written
        results = evaluate(controllers, args.episodes, args.seed, env_kwargs, progress=not args.no_progress)
    except (ConfigError, ArtifactError, PolicyMismatchError, FileNotFoundError, json.JSONDecodeError) as exc:
        parser.error(str(exc))
    title = f"{env_id}" + (f" {env_kwargs}" if env_kwargs else "")
    paths = write_outputs(results, out, title)
    print(paths["markdown"].read_text())
    print("wrote " + ", ".join(str(p) for p in paths.values()))
    if args.rerun:
        from tulip_gym.viz.rerun_log import record_episode

        main_c = controllers[-1] if not args.scratch_policy else controllers[1]
        env = controller_env(main_c, env_kwargs)
        try:
            record_episode(env, main_c.policy, args.rerun, seed=args.seed)
        finally:
            env.close()
        print(f"recorded {main_c.name} (seed {args.seed}) to {args.rerun}: rerun {args.rerun}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
