"""Evaluate the scripted baseline and learned policies on the same seeds; summaries, table,
CSV and plots.

A learned controller comes from a run folder, a model ``.zip`` or an exported ``.onnx`` (or
its folder) and runs in the environment it was trained in (its env kwargs, residual or
absolute); the baseline runs the same env in residual mode with the zero action. Env kwargs
given on top apply to all of them; one that contradicts what a policy was trained with
(residual, action_scale, tempo_range, the observation layout:
:func:`tulip_gym.policy.check_interface`) is refused, naming the key.

An SB3 ``.zip`` holds pickled objects that can run code when loaded: one not written by a
run on this machine needs ``trust``; the ONNX export never does.

Episode ``k`` of every controller starts from ``reset(seed=seed + k)``, so the start states and
the push sequences (drawn from the env's RNG) match across controllers up to where their
actions make the trajectories differ. Metrics are whatever ``env.unwrapped.episode_metrics()``
returns, plus ``return`` and ``length``. :func:`write_outputs` writes into one folder
(:func:`default_out`: ``out/eval/<env id>__<policy name>`` or ``__baseline``)::

    metrics.md       mean ± std (and min..max) per metric and controller
    summary.csv      controller, metric, mean, std, min, median, max, n
    episodes.csv     one row per episode and controller
    metrics_box.png  box plots per metric;  metrics_bar.png  means with std error bars
"""

from __future__ import annotations

import csv
import dataclasses
import re
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from tulip_gym.policy import (SPEC_FILE, EpisodeResult, OnnxPolicy, Policy, PolicyMismatchError, run_episode,
                              run_episodes)
from tulip_gym.rl.errors import ConfigError
from tulip_gym.rl.runs import load_run

__all__ = ["Controller", "load_controller", "baseline_for", "controller_env", "evaluate", "summarize",
           "metric_names", "markdown_table", "write_outputs", "default_out", "check_free", "DEFAULT_OUT_ROOT",
           "EVAL_MODES", "MAX_EVAL_BATCH"]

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
    loaded, see :func:`tulip_gym.rl.artifacts.read_model_pair`); ONNX never does.
    """
    path = Path(source)
    if path.suffix == ".onnx" or (path.is_dir() and (path / SPEC_FILE).is_file()):
        onnx = OnnxPolicy.load(path)
        return Controller(name, onnx.spec.env_id, dict(onnx.spec.env_kwargs), onnx)
    run = load_run(path, trust=trust)
    return Controller(name, run.env_id, dict(run.env_kwargs), run)


def policy_or_config(env_id: str, source: str | Path | None, config: str | Path) -> tuple[Any, dict[str, Any]]:
    """(policy, env kwargs) for a comparison in ``env_id``: the learned controller of
    ``source`` (run folder, model .zip or export) with its training kwargs, or, without one,
    None and the ``env_kwargs`` of ``config``'s entry for ``env_id``. A ValueError names a
    policy that acts in another env."""
    if source is None:
        from tulip_gym.rl.config import load_config

        return None, dict(load_config(config, env_id).get("env_kwargs", {}))
    c = load_controller("policy", source)
    if c.env_id != env_id:
        raise ValueError(f"--policy {source} acts in {c.env_id}, these targets are {env_id}'s")
    return c.policy, c.env_kwargs


def baseline_for(env_id: str, env_kwargs: dict[str, Any]) -> Controller:
    """The scripted baseline in the same env (residual mode, zero action)."""
    return Controller("baseline", env_id, {**env_kwargs, "residual": True}, None)


def controller_env(c: Controller, env_kwargs: dict[str, Any] | None = None,
                   render_mode: str | None = None, num_envs: int | None = None) -> Any:
    """The env ``c`` runs in (its kwargs, then ``env_kwargs`` on top), checked against the
    policy: raises :class:`ConfigError` for kwargs the env rejects and
    :class:`PolicyMismatchError` for ones that contradict the policy, naming the key.

    ``num_envs``: the env's vector env with that many envs (``gym.make_vec``'s vector entry
    point, :mod:`tulip_gym.vector`) instead of one env."""
    overrides = dict(env_kwargs or {})
    extra = {} if render_mode is None else {"render_mode": render_mode}
    kwargs = {**c.env_kwargs, **overrides, **extra}
    try:
        if num_envs is None:
            env = gym.make(c.env_id, **kwargs)
        else:
            env = gym.make_vec(c.env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"env kwargs {overrides} rejected by {c.env_id} ({c.name}): {exc}") from None
    check = getattr(c.policy, "check_env", None)
    try:
        if check is not None:
            check(env if num_envs is None else env.template)
    except PolicyMismatchError as exc:
        env.close()
        given = f" (env kwargs given: {overrides})" if overrides else ""
        raise PolicyMismatchError(f"{c.name}: {exc}{given}") from None
    return env


#: How :func:`evaluate` runs the episodes: "batch" (many episodes per call in the env's vector
#: env), "single" (one env, one episode after the other), "auto" (batch where the env has a
#: vector env and no video is recorded).
EVAL_MODES = ("auto", "batch", "single")
#: The most episodes one vector env runs side by side (more are run in further batches).
MAX_EVAL_BATCH = 64


def evaluate(controllers: list[Controller], episodes: int, seed: int, env_kwargs: dict[str, Any] | None = None,
             progress: bool = True, video_dir: str | Path | None = None,
             mode: str = "auto") -> dict[str, list[EpisodeResult]]:
    """Run every controller for ``episodes`` episodes on seeds ``seed, seed + 1, ...``.

    All envs are built and checked (:func:`controller_env`) before the first episode. With
    ``video_dir``, every episode is also written there as ``<controller>_seed<seed>.mp4``
    (rendering offscreen: ``MUJOCO_GL=egl``); rendering does not change the simulation, so
    the results are the same as without. ``mode`` (:data:`EVAL_MODES`): "batch" runs up to
    :data:`MAX_EVAL_BATCH` episodes at once in the env's vector env
    (:func:`tulip_gym.policy.run_episodes`: the same results as "single" for an ONNX policy
    and the baseline, bit for bit; a torch policy's batched actions differ by ~1e-7).
    """
    from tulip_gym.envs import VECTOR_ENV_IDS

    if mode not in EVAL_MODES:
        raise ConfigError(f"unknown evaluation mode {mode!r}; choose from {list(EVAL_MODES)}")
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    batched = {c.env_id for c in controllers} <= set(VECTOR_ENV_IDS) and video_dir is None
    if mode == "batch" and not batched:
        why = "--video renders one env at a time" if video_dir is not None else (
            f"{sorted({c.env_id for c in controllers} - set(VECTOR_ENV_IDS))} has no vector env")
        raise ConfigError(f"batch evaluation is not possible here: {why}; use mode 'single'")
    if mode == "single" or not batched:
        return _evaluate_single(controllers, episodes, seed, env_kwargs, progress, video_dir)
    return _evaluate_batched(controllers, episodes, seed, env_kwargs, progress)


def _evaluate_batched(controllers: list[Controller], episodes: int, seed: int, env_kwargs: dict[str, Any] | None,
                      progress: bool) -> dict[str, list[EpisodeResult]]:
    from tqdm.auto import tqdm

    sizes = [min(MAX_EVAL_BATCH, episodes - k) for k in range(0, episodes, MAX_EVAL_BATCH)]
    envs = []
    try:
        for c in controllers:
            envs.append({n: controller_env(c, env_kwargs, num_envs=n) for n in sorted(set(sizes))})
        results: dict[str, list[EpisodeResult]] = {}
        bar = tqdm(total=episodes * len(controllers), desc="episodes", unit="ep", disable=not progress)
        for c, by_size in zip(controllers, envs):
            results[c.name] = []
            first = seed
            for n in sizes:
                bar.set_postfix_str(c.name)
                results[c.name] += run_episodes(by_size[n], c.policy, list(range(first, first + n)))
                first += n
                bar.update(n)
        bar.close()
    finally:
        for by_size in envs:
            for env in by_size.values():
                env.close()
    return results


def _evaluate_single(controllers: list[Controller], episodes: int, seed: int, env_kwargs: dict[str, Any] | None,
                     progress: bool, video_dir: str | Path | None) -> dict[str, list[EpisodeResult]]:
    if video_dir is not None:
        from tulip_gym.viz.video import record_video

        video_dir = Path(video_dir)
        video_dir.mkdir(parents=True, exist_ok=True)
    from tqdm.auto import tqdm

    envs: list[gym.Env] = []
    try:
        for c in controllers:
            envs.append(controller_env(c, env_kwargs, None if video_dir is None else "rgb_array"))
        results: dict[str, list[EpisodeResult]] = {}
        bar = tqdm(total=episodes * len(controllers), desc="episodes", unit="ep", disable=not progress)
        for c, env in zip(controllers, envs):
            results[c.name] = []
            for k in range(episodes):
                bar.set_postfix_str(c.name)
                if video_dir is None:
                    results[c.name].append(run_episode(env, c.policy, seed + k))
                else:
                    path = video_dir / f"{c.name}_seed{seed + k}.mp4"
                    results[c.name].append(record_video(env, c.policy, path, seed + k))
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


def source_name(source: str | Path) -> str:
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
    names = [source_name(s) for s in (policy, scratch) if s] or ["baseline"]
    return DEFAULT_OUT_ROOT / "__".join([env_id, *names])


def check_free(out: Path, rerun: str | None, force: bool, video_dir: str | Path | None = None) -> None:
    """Refuse to replace earlier results (the folder ``out``, the recording ``rerun``, the
    videos in ``video_dir``) silently: a :class:`ConfigError` unless ``force`` (``--force``)."""
    if force:
        return
    if video_dir is not None and Path(video_dir).is_dir() and any(Path(video_dir).glob("*.mp4")):
        raise ConfigError(f"video folder {video_dir} already holds videos; pass --force to replace "
                          f"them or name another folder")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        held = sorted(p.name for p in out.iterdir())[:6] if out.is_dir() else [out.name]
        raise ConfigError(f"output folder {out} already holds results ({', '.join(held)}); pass --force "
                          f"to replace them or --out to write elsewhere")
    if rerun and Path(rerun).exists():
        raise ConfigError(f"recording {rerun} exists; pass --force to replace it or name another file")
