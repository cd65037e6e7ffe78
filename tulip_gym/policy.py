"""Run an exported policy: ONNX + JSON, onnxruntime and numpy only (no torch, no SB3).

``eval/export.py`` writes a folder with

* ``policy.onnx``: ``obs [batch, obs_dim] float32 -> action [batch, 12] float32``; inside the
  graph the observation is normalized with the training statistics,
  ``clip((obs - mean) / sqrt(var + eps), -clip_obs, clip_obs)``, the deterministic action (the
  Gaussian's mean) is computed and clipped to [-1, 1];
* ``policy.json``: env id and version, observation layout, action scale, joint order,
  control rate, residual or absolute, env kwargs (see :class:`PolicySpec`).

In residual mode the environment adds the action to its scripted baseline, so running the
policy in the environment it was trained on includes the baseline::

    policy = OnnxPolicy.load("out/export")
    env = policy.make_env()
    result = run_episode(env, policy, seed=0)
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["PolicySpec", "OnnxPolicy", "EpisodeResult", "run_episode", "run_episodes", "SPEC_FILE", "ONNX_FILE",
           "PolicyMismatchError", "env_interface", "check_interface"]

SPEC_FILE = "policy.json"
ONNX_FILE = "policy.onnx"
SPEC_FORMAT = 1

#: Maps one observation to one action (float arrays); ``None`` stands for the env's baseline.
Policy = Callable[[np.ndarray], np.ndarray]


class PolicyMismatchError(ValueError):
    """An env that contradicts what a policy was trained with; the message names the keys."""


def _task_action_kwargs() -> list[str]:
    """Env kwargs that define task-level action entries (e.g. ``tempo_range``: the pace range)."""
    from tulip_gym.envs import RESIDUAL_ONLY_KWARGS

    return sorted(RESIDUAL_ONLY_KWARGS)


def _plain(value: Any) -> Any:
    """JSON-like form for comparisons: tuples/arrays -> lists, numpy scalars -> Python."""
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def env_interface(env: Any) -> dict[str, Any]:
    """What a policy depends on in ``env``: observation layout, action entries, residual or
    absolute, action scale, control rate, and the kwargs of task-level action entries.

    A policy trained in one env acts sensibly only in an env with the same interface; physics
    and perturbation kwargs (pushes, noise, commands) may differ.
    """
    base = env.unwrapped
    out: dict[str, Any] = {
        "observation_layout": [[str(k), int(n)] for k, n in base.observation_layout],
        "action_names": list(base.action_names),
        "residual": bool(base.residual),
        "action_scale": [float(x) for x in base.action_scale],
        "control_rate_hz": float(1.0 / base.dt),
    }
    for key in _task_action_kwargs():
        out[key] = _plain(getattr(base, key, None))
    return out


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) or isinstance(b, float):
        return (isinstance(a, (int, float)) and isinstance(b, (int, float))
                and bool(np.isclose(a, b, rtol=1e-9, atol=1e-12)))
    return a == b


def check_interface(expected: dict[str, Any], env: Any, what: str) -> None:
    """Raise :class:`PolicyMismatchError` naming every key of ``expected`` (an
    :func:`env_interface`) that ``env`` contradicts. In absolute mode the action scale is
    unused, so it is not compared."""
    actual = env_interface(env)
    diffs = [
        f"{key}: trained with {_plain(want)!r}, the env has {actual.get(key)!r}"
        for key, want in expected.items()
        if not (key == "action_scale" and expected.get("residual") is False)
        and not _same(_plain(want), actual.get(key))
    ]
    if diffs:
        raise PolicyMismatchError(f"the env contradicts {what}: " + "; ".join(diffs))


@dataclasses.dataclass(frozen=True)
class PolicySpec:
    """What a runtime needs besides the network (the contents of ``policy.json``)."""

    env_id: str
    env_version: int
    observation_layout: list[tuple[str, int]]
    action_scale: list[float]
    joint_order: list[str]
    control_rate_hz: float
    residual: bool
    env_kwargs: dict[str, Any]
    #: task-level action entries after the joints (e.g. ``routine_pace``), see ``action_names``
    task_actions: list[str] = dataclasses.field(default_factory=list)
    onnx_file: str = ONNX_FILE
    input_name: str = "obs"
    output_name: str = "action"
    format: int = SPEC_FORMAT
    extra: dict[str, Any] = dataclasses.field(default_factory=dict)

    @property
    def obs_dim(self) -> int:
        return sum(n for _, n in self.observation_layout)

    @property
    def action_dim(self) -> int:
        return len(self.joint_order) + len(self.task_actions)

    def interface(self) -> dict[str, Any]:
        """The :func:`env_interface` the policy was trained with, as recorded in this spec."""
        out: dict[str, Any] = {
            "observation_layout": [[k, int(n)] for k, n in self.observation_layout],
            "action_names": list(self.joint_order) + list(self.task_actions),
            "residual": bool(self.residual),
            "action_scale": [float(x) for x in self.action_scale],
            "control_rate_hz": float(self.control_rate_hz),
        }
        for key in _task_action_kwargs():
            out[key] = _plain(self.env_kwargs.get(key))
        return out

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), indent=2)

    @classmethod
    def from_json(cls, text: str) -> PolicySpec:
        data = json.loads(text)
        if data.get("format") != SPEC_FORMAT:
            raise ValueError(f"policy.json format {data.get('format')!r} is not {SPEC_FORMAT}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"policy.json has unknown keys {unknown}")
        data["observation_layout"] = [(str(k), int(n)) for k, n in data["observation_layout"]]
        return cls(**data)


class OnnxPolicy:
    """An exported policy: ``policy(obs) -> action`` for one observation or a batch."""

    def __init__(self, onnx_path: str | Path, spec: PolicySpec) -> None:
        import onnxruntime as ort

        self.spec = spec
        self.path = Path(onnx_path)
        options = ort.SessionOptions()
        options.intra_op_num_threads = 1  # a 64x256x256 MLP: threads cost more than they give
        self._session = ort.InferenceSession(str(self.path), options, providers=["CPUExecutionProvider"])

    @classmethod
    def load(cls, directory: str | Path) -> OnnxPolicy:
        """Load ``policy.onnx`` + ``policy.json`` from an export folder (or the .onnx path)."""
        directory = Path(directory)
        if directory.suffix == ".onnx":
            directory = directory.parent
        spec_path = directory / SPEC_FILE
        if not spec_path.is_file():
            raise FileNotFoundError(f"no {SPEC_FILE} in {directory} (write it with eval/export.py)")
        spec = PolicySpec.from_json(spec_path.read_text())
        return cls(directory / spec.onnx_file, spec)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic action(s) in [-1, 1]; ``obs`` is ``(obs_dim,)`` or ``(batch, obs_dim)``."""
        x = np.asarray(obs, dtype=np.float32)
        single = x.ndim == 1
        batch = x[None] if single else x
        if batch.ndim != 2 or batch.shape[1] != self.spec.obs_dim:
            raise ValueError(
                f"observation must have shape ({self.spec.obs_dim},) or (batch, {self.spec.obs_dim}) "
                f"for {self.spec.env_id}, got {x.shape}"
            )
        (action,) = self._session.run([self.spec.output_name], {self.spec.input_name: batch})
        return action[0] if single else action

    def make_env(self, **overrides: Any):
        """The environment the policy was trained on (its env kwargs, optionally overridden)."""
        import gymnasium as gym

        import tulip_gym  # noqa: F401  (registers the environments)

        env = gym.make(self.spec.env_id, **{**self.spec.env_kwargs, **overrides})
        self.check_env(env)
        return env

    def check_env(self, env: Any) -> None:
        """Raise :class:`PolicyMismatchError` if ``env`` contradicts the policy (observation
        layout, action entries, residual mode, action scale, control rate, task-action kwargs)."""
        check_interface(self.spec.interface(), env, f"policy {self.path}")


@dataclasses.dataclass
class EpisodeResult:
    """One episode: seed, return, length, the env's episode metrics and summed reward terms."""

    seed: int
    episode_return: float
    length: int
    terminated: bool
    metrics: dict[str, float]
    reward_terms: dict[str, float]


def run_episode(env: Any, policy: Policy | None, seed: int, max_steps: int | None = None,
                on_step: Callable[[Any, np.ndarray, float, dict[str, Any]], None] | None = None) -> EpisodeResult:
    """Run one episode from ``env.reset(seed=seed)``; ``policy=None`` runs the baseline alone.

    The baseline action is ``env.unwrapped.baseline_action()`` (zero in residual mode).
    ``on_step(env, action, reward, info)`` is called after every step (recorders use it).
    """
    obs, _ = env.reset(seed=seed)
    total, steps, terminated, truncated = 0.0, 0, False, False
    terms: dict[str, float] = {}
    while not (terminated or truncated):
        action = env.unwrapped.baseline_action() if policy is None else np.asarray(policy(obs))
        obs, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        steps += 1
        for key, value in info.items():
            if key.startswith("reward_"):
                terms[key[7:]] = terms.get(key[7:], 0.0) + float(value)
        if on_step is not None:
            on_step(env, action, float(reward), info)
        if max_steps is not None and steps >= max_steps:
            break
    metrics = {k: float(v) for k, v in env.unwrapped.episode_metrics().items()}
    return EpisodeResult(seed, total, steps, bool(terminated), metrics, terms)


def run_episodes(envs: Any, policy: Policy | None, seeds: list[int]) -> list[EpisodeResult]:
    """One episode in each env of a Gymnasium vector env, env ``i`` from seed ``seeds[i]``;
    ``policy=None`` runs the baseline alone (``envs.baseline_action()``).

    The batched form of :func:`run_episode`: env ``i``'s :class:`EpisodeResult` is the one
    ``run_episode(single_env, policy, seeds[i])`` gives when env ``i`` of ``envs`` is the single
    env (the Tulip vector envs are, bit for bit) and ``policy`` maps a batch of observations
    row by row as it maps each alone (true of the ONNX export; a torch MLP's float32 products
    depend on the batch size, by about 1e-7). ``envs`` must autoreset in the same step
    (``metadata["autoreset_mode"]`` SAME_STEP, the Tulip vector envs' mode): an env whose episode
    has ended runs on into its next one until the last env is done, and only its first episode
    counts. Returns, per step, sums and the final info's ``episode_metrics`` per env."""
    from gymnasium.vector import AutoresetMode

    n = envs.num_envs
    if len(seeds) != n:
        raise ValueError(f"need one seed per env ({n}), got {len(seeds)}")
    mode = envs.metadata.get("autoreset_mode")
    if mode != AutoresetMode.SAME_STEP:
        raise ValueError(f"run_episodes needs a vector env that autoresets in the same step "
                         f"(AutoresetMode.SAME_STEP), this one's mode is {mode!r}")
    obs, _ = envs.reset(seed=[int(s) for s in seeds])
    done = np.zeros(n, dtype=bool)
    terminated = np.zeros(n, dtype=bool)
    totals, lengths = np.zeros(n), np.zeros(n, dtype=np.int64)
    terms: dict[str, np.ndarray] = {}
    metrics: list[dict[str, float]] = [{} for _ in range(n)]
    while not done.all():
        actions = envs.baseline_action() if policy is None else np.asarray(policy(obs))
        obs, reward, term, trunc, info = envs.step(actions)
        live = ~done
        totals = np.where(live, totals + reward, totals)  # per row in step order, as run_episode sums
        lengths = lengths + live
        ended = live & (term | trunc)
        final = info.get("final_info", {})
        for key in [k for k in dict.fromkeys((*info, *final)) if k.startswith("reward_")]:  # in info's order
            name = key[7:]
            value = np.where(ended, final.get(key, 0.0), info.get(key, 0.0))
            terms[name] = np.where(live, terms.get(name, 0.0) + value, terms.get(name, 0.0))
        for i in np.flatnonzero(ended):
            em = final["episode_metrics"]
            metrics[i] = {k: float(v[i]) for k, v in em.items() if not k.startswith("_")}
        terminated = np.where(ended, term, terminated)
        done = done | ended
    return [EpisodeResult(int(seeds[i]), float(totals[i]), int(lengths[i]), bool(terminated[i]), metrics[i],
                          {k: float(v[i]) for k, v in terms.items()}) for i in range(n)]
