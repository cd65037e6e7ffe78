"""The gait controller's audit: issue 13's targets measured from MuJoCo state on the vector env.

A :class:`WalkCase` is one experiment (a command or a command schedule, a duration, a model
perturbation, a scripted push, the motor model, env keywords) with the targets it is judged
by; :func:`run_case` runs it for the gait controller alone (zero residual action, the
baseline) on ``len(seeds)`` seeds side by side in one vector env (env i reset with seed i) and
returns a :class:`CaseResult`: per-seed arrays, the case's figures and each target's verdict.
:data:`ISSUE13_CASES` are issue 13's targets; ``eval/walk_targets.py`` prints them as a table.
A parameter search scores a candidate :class:`~tulip_gym.control.walk.WalkParams` by passing it
as ``walk_params``.

Everything is read from the simulator's state after each control step (the env's own flags
and metrics are not used): the robot's COM (the ``robot_com`` sensor, the torso's subtree =
the whole robot), the torso's pose (the ``imu`` site: height, tilt of its z axis from the
vertical, yaw of its x axis). The controller's ZMP pair is the one quantity taken from the
env's info (``zmp_meas``, ``zmp_ref``, ``stance``), as the issue's ZMP target is about them.

Definitions (T the duration, t0 = ``transient`` = 2 s the start transient, excluded from every
time average; dt the control step, 0.02 s):

* **Fall**: after a control step the torso is below ``fall_height`` (0.30 m) or its z axis is
  tilted more than ``fall_tilt`` (60 deg) from the vertical: the parameter table's numbers,
  tested here on the state (:func:`fallen_state`). The env's own termination ends the row's
  episode (the vector env resets it in that step); its last state is read from the final info
  (``torso_height`` above the ground under it and ``torso_tilt``, both of that state's imu
  site: TulipWalk-v1's observation holds neither exactly), its fall time is that step's end. A row that ends for another reason (a diverged simulation) is
  ``ended`` and no survivor either. ``survivors`` = seeds neither fallen nor ended,
  ``survival`` their fraction (the push and perturbation targets' ">= 8/10" is ``survival``
  >= 0.8, for any number of seeds).
* **Commanded heading** psi(t) = torso yaw at t = 0 + the integral of the yaw-rate command
  (stepwise constant per control step); the **heading frame** has x along psi, y to its left.
* **Velocity** in the heading frame: the COM's displacement over each control step projected
  on the heading at the step's middle, divided by dt. ``speed`` (``lateral_speed``) is its mean
  over [t0, T] (the COM's heading-frame path over [t0, T] / (T - t0)); ``speed_error`` is the
  mean over survivors of |speed - mean forward command over [t0, T]|; ``speed_error_1s`` the
  mean over survivors and over the consecutive one-second windows of [t0, T] (a last partial
  window is dropped) of |window mean velocity - window mean command|, which an oscillating
  walk cannot hide from. ``lateral_error`` alike for the lateral component.
* ``yaw_rate``: (torso yaw(T) - yaw(t0)) / (T - t0), yaw unwrapped over the steps;
  ``yaw_rate_error`` the mean over survivors of |yaw_rate - mean yaw command|.
* ``heading_drift``: |torso yaw(T) - psi(T)| in degrees, max over survivors (at zero yaw
  command |yaw(T) - yaw(0)|).
* ``com_displacement``: |COM_xy(T) - COM_xy(0)|, max over survivors [m].
* ``path_drift``: 10 m x |lateral speed| / forward speed (the heading frame's sideways path
  per 10 m of forward path over [t0, T]), max over survivors [m per 10 m]; NaN for a seed
  that did not move forward.
* ``zmp_rms``: sqrt of the mean of (zmp_meas - zmp_ref)^2 over every survivor's control steps
  in single support (the controller's stance foot's touch sensor at ``walk_touch_force`` or
  more after the step, the other foot's below) at t >= t0 with a measured ZMP, sampled at the
  control rate (50 Hz): each step's pair as the controller had it at the
  step's start (the sagittal ZMP of the stance foot from its ankle sensors, eq. 8, and the
  reference it set); ``zmp_unloaded`` the fraction of those single-support steps without a
  measurement.
* ``winding_temp_peak``: the hottest motor winding over the episode, max over seeds [C].
* ``controller_lateral``: the lateral command the gait controller was handed less the case's,
  mean over [t0, T] and over survivors [m/s] (TulipWalk-v1's ``info["controller_command"]``:
  a policy's command offset plus the path hold's correction; NaN in an env without it): how
  much of a straight or lateral walk is the hold's and the offset's, not the residual's.

A :class:`ScriptedPush` is a force on the torso's COM in the heading frame, for the control
steps in [start, start + duration): the harness adds it to the torso's ``xfrc_applied`` (the
batch's bound view) and removes exactly what it added, so that the env's random pushes, which
add and subtract only their own (:meth:`~tulip_gym.envs.kernels.TulipKernel.push`), are kept.
"""

from __future__ import annotations

import json
import math
import time as _time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from tulip_gym.control.walk import STANCE_DOUBLE, STANCE_RIGHT, WalkParams
from tulip_gym.envs.kernels import MOTOR_MODELS, Frame
from tulip_gym.robot import params as P
from tulip_gym.robot.perturb import ModelPerturbation

__all__ = ["Command", "ScriptedPush", "PushDriver", "case_env_kwargs", "Target", "WalkCase", "CaseResult", "FIGURES", "ISSUE13_CASES", "TERRAIN_CASES",
           "Trace", "run_case", "record_case", "make_case_env", "summarize_trace", "fallen_state", "torso_pose", "heading_velocity", "select_cases", "parse_seeds", "write_json", "pick_named"]

#: (vx [m/s], vy [m/s], yaw_rate [rad/s]): forward and lateral speed and turning rate
Command = tuple[float, float, float]

#: every figure a case reports: name -> (unit, what)
FIGURES: dict[str, tuple[str, str]] = {
    "falls": ("", "seeds that fell (torso height or tilt from state)"),
    "ended": ("", "seeds whose episode ended without a fall (diverged)"),
    "survivors": ("", "seeds neither fallen nor ended"),
    "survival": ("", "survivors / seeds"),
    "speed": ("m/s", "mean forward COM velocity in the commanded heading over [t0, T], mean over survivors"),
    "speed_error": ("m/s", "mean over survivors of |speed - command|"),
    "speed_error_1s": ("m/s", "mean over survivors and 1 s windows of |window speed - command|"),
    "lateral_speed": ("m/s", "mean lateral COM velocity in the commanded heading, mean over survivors"),
    "lateral_error": ("m/s", "mean over survivors of |lateral speed - command|"),
    "yaw_rate": ("rad/s", "torso yaw rate over [t0, T], mean over survivors"),
    "yaw_rate_error": ("rad/s", "mean over survivors of |yaw rate - command|"),
    "heading_drift": ("deg", "|torso yaw(T) - commanded heading(T)|, max over survivors"),
    "com_displacement": ("m", "|COM_xy(T) - COM_xy(0)|, max over survivors"),
    "path_drift": ("m/10 m", "|lateral path| per 10 m of forward path over [t0, T], max over survivors"),
    "zmp_rms": ("m", "RMS of sagittal ZMP measured - reference over single support, survivors, t >= t0"),
    "zmp_unloaded": ("", "fraction of those single-support steps without a measured ZMP"),
    "winding_temp_peak": ("C", "hottest motor winding over the episodes, max over seeds"),
    "controller_lateral": ("m/s", "the gait controller's lateral command less the case's over [t0, T], "
                                  "mean over survivors"),
}

#: the start transient excluded from every time average [s] (the double-support start and the
#: first steps up to speed)
TRANSIENT = 2.0
#: the window of the windowed speed error [s]
SPEED_WINDOW = 1.0


# ---------------------------------------------------------------------- state readers
def torso_pose(frame: Frame, imu_site: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(B,) each: the torso's height [m] (its imu site, at the torso's COM), the tilt of its z
    axis from the vertical [rad] and the yaw of its x axis [rad], from the frame's state."""
    rot = frame.site_xmat[:, imu_site]  # (B, 9), row-major
    return frame.site_xpos[:, imu_site, 2], _tilt(rot[:, 8]), np.arctan2(rot[:, 3], rot[:, 0])


def _tilt(r22: np.ndarray) -> np.ndarray:
    """The tilt of the torso's z axis from the vertical [rad] from its rotation's R[2, 2]."""
    return np.arccos(np.clip(r22, -1.0, 1.0))


def fallen_state(height: np.ndarray, tilt: np.ndarray) -> np.ndarray:
    """(B,) bool: a fall, the torso below ``fall_height`` or tilted past ``fall_tilt``."""
    return (np.asarray(height) < P.FALL_HEIGHT.value) | (np.asarray(tilt) > P.FALL_TILT.value)


def heading_velocity(com_xy: np.ndarray, heading_mid: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The COM velocity in the heading frame per control step: ``com_xy`` (K + 1, ..., 2) the
    COM at the steps' ends (index 0 the start), ``heading_mid`` (K, ...) the commanded heading
    at each step's middle [rad]; returns (forward, lateral), (K, ...) each [m/s]."""
    d = np.diff(com_xy, axis=0) / dt
    c, s = np.cos(heading_mid), np.sin(heading_mid)
    return d[..., 0] * c + d[..., 1] * s, -d[..., 0] * s + d[..., 1] * c


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Angles to (-pi, pi]."""
    return np.arctan2(np.sin(angle), np.cos(angle))


# ---------------------------------------------------------------------- pushes
@dataclass(frozen=True)
class ScriptedPush:
    """A force ``force`` [N] (x forward, y left in the commanded heading frame, z up) on the
    torso's COM during the control steps in [``start``, ``start + duration``) [s]."""

    force: tuple[float, float, float]
    start: float
    duration: float

    def __post_init__(self) -> None:
        f = tuple(float(x) for x in self.force)
        if len(f) != 3 or not all(math.isfinite(x) for x in f):
            raise ValueError(f"ScriptedPush.force must be 3 finite numbers [N], got {self.force!r}")
        if not (math.isfinite(self.start) and self.start >= 0 and math.isfinite(self.duration)
                and self.duration > 0):
            raise ValueError(f"ScriptedPush needs start >= 0 and duration > 0 [s], got {self.start}, {self.duration}")
        object.__setattr__(self, "force", f)

    def steps(self, dt: float) -> range:
        """The control steps it acts in (step k spans [k dt, (k + 1) dt)); start and
        duration must be whole numbers of steps."""
        k0, n = self.start / dt, self.duration / dt
        if abs(k0 - round(k0)) > 1e-9 or abs(n - round(n)) > 1e-9:
            raise ValueError(f"ScriptedPush start ({self.start} s) and duration ({self.duration} s) must be whole "
                             f"multiples of the control step ({dt} s)")
        return range(round(k0), round(k0) + round(n))


class PushDriver:
    """Applies a :class:`ScriptedPush` to the torso of a batch (a single env's
    :class:`~tulip_gym.envs.kernels.MjDataFrame` or the vector env's frame): before control
    step k, :meth:`write` adds this step's push and removes the last step's, whatever else the
    torso's ``xfrc_applied`` holds."""

    def __init__(self, push: ScriptedPush, torso_body: int, batch: int, dt: float) -> None:
        self.push = push
        self.torso = torso_body
        self.active_steps = push.steps(dt)
        self.applied = np.zeros((batch, 3))  #: (B, 3) the force this driver has in xfrc_applied [N]

    def write(self, frame: Frame, step: int, heading: np.ndarray) -> None:
        """Set the push for control step ``step``; ``heading`` (B,) the commanded heading [rad]."""
        fx, fy, fz = self.push.force
        on = step in self.active_steps
        c, s = np.cos(heading), np.sin(heading)
        new = np.stack([fx * c - fy * s, fx * s + fy * c, np.full(c.shape, fz)], axis=-1) if on else np.zeros((c.size, 3))
        if on or self.applied.any():
            torso = frame.xfrc_applied[:, self.torso, :3]
            torso[...] = torso - self.applied + new
            self.applied = new

    def reset_rows(self, rows: np.ndarray) -> None:
        """Rows whose simulation was reset (MuJoCo cleared their ``xfrc_applied``)."""
        self.applied[rows] = 0.0


# ---------------------------------------------------------------------- cases and targets
@dataclass(frozen=True)
class Target:
    """A figure's target: ``figure op bound`` (op ``"<="`` or ``">="``)."""

    figure: str
    op: str
    bound: float

    def __post_init__(self) -> None:
        if self.figure not in FIGURES:
            raise ValueError(f"unknown figure {self.figure!r}; the figures are {sorted(FIGURES)}")
        if self.op not in ("<=", ">="):
            raise ValueError(f"Target.op must be '<=' or '>=', got {self.op!r}")

    def met(self, value: float) -> bool:
        """Whether ``value`` meets it (NaN, e.g. no survivors to measure, never does)."""
        return bool(value <= self.bound) if self.op == "<=" else bool(value >= self.bound)

    def miss(self, value: float) -> float:
        """By how much ``value`` misses the bound (<= 0 when met; NaN stays NaN)."""
        return value - self.bound if self.op == "<=" else self.bound - value

    def __str__(self) -> str:
        return f"{self.op} {self.bound:g}"


def _as_schedule(command: Any) -> tuple[tuple[float, Command], ...]:
    """A command or a schedule ((t, command), ...) as a schedule starting at t = 0."""
    plain = len(command) == 3 and all(np.isscalar(x) for x in command)
    entries = ((0.0, command),) if plain else tuple(command)
    out = []
    for entry in entries:
        try:
            t, cmd = entry
            cmd = tuple(float(x) for x in cmd)
            t = float(t)
        except (TypeError, ValueError):
            raise ValueError(f"a command is (vx, vy, yaw_rate) and a schedule ((t, (vx, vy, yaw_rate)), ...); "
                             f"got {command!r}") from None
        if len(cmd) != 3 or not all(math.isfinite(x) for x in (t, *cmd)):
            raise ValueError(f"a command is 3 finite numbers (vx, vy, yaw_rate) at a finite time, got {entry!r}")
        out.append((t, cmd))
    times = [t for t, _ in out]
    if not out or times[0] != 0.0 or any(b <= a for a, b in zip(times, times[1:])):
        raise ValueError(f"a command schedule starts at t = 0 with increasing times, got times {times}")
    return tuple(out)


@dataclass(frozen=True)
class WalkCase:
    """One audit experiment (see the module doc): ``command`` (vx, vy, yaw_rate) or a schedule
    ((t, command), ...) from t = 0; ``duration`` [s]; ``perturbation`` of the model; ``push``;
    ``motor_model``; ``env_kwargs`` for TulipWalk-v0 (not ``command`` nor ``episode_time``,
    which the case sets); ``targets`` judged and ``reported`` figures shown without a target;
    ``stretch``: a stretch goal (reported apart from the targets proper)."""

    name: str
    command: Command | tuple[tuple[float, Command], ...]
    duration: float = 20.0
    perturbation: ModelPerturbation = ModelPerturbation()
    push: ScriptedPush | None = None
    motor_model: str = "continuous"
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    targets: tuple[Target, ...] = ()
    reported: tuple[str, ...] = ()
    transient: float = TRANSIENT
    stretch: bool = False
    #: the command the figures are measured against (the heading frame, the speed, lateral and
    #: yaw-rate errors) when it is not the one given: a controller run at another command
    #: judged for this case's (:mod:`tulip_gym.joystick_audit`'s best setting); None: ``command``
    judged_against: Command | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "command", _as_schedule(self.command))
        object.__setattr__(self, "perturbation", ModelPerturbation.coerce(self.perturbation))
        if not (math.isfinite(self.duration) and self.duration > self.transient + SPEED_WINDOW and self.transient >= 0):
            raise ValueError(f"case {self.name!r}: need 0 <= transient and transient + {SPEED_WINDOW} s < duration, "
                             f"got {self.transient}, {self.duration}")
        if self.command[-1][0] >= self.duration:
            raise ValueError(f"case {self.name!r}: the command schedule runs past the duration ({self.duration} s)")
        if self.motor_model not in MOTOR_MODELS:
            raise ValueError(f"case {self.name!r}: motor_model must be one of {MOTOR_MODELS}, got {self.motor_model!r}")
        owned = sorted({"command", "episode_time", "perturbation", "motor_model", "walk_params",
                        "config"} & set(self.env_kwargs))
        if owned:
            raise ValueError(f"case {self.name!r}: env_kwargs {owned} are set by the case's own fields")
        if self.judged_against is not None:
            try:
                judged = tuple(float(x) for x in self.judged_against)
            except (TypeError, ValueError):
                judged = ()
            if len(judged) != 3 or not all(math.isfinite(x) for x in judged):
                raise ValueError(f"case {self.name!r}: judged_against must be one command (vx, vy, yaw_rate) of "
                                 f"finite numbers, got {self.judged_against!r}")
            object.__setattr__(self, "judged_against", judged)
        bad = [f for f in self.reported if f not in FIGURES]
        if bad:
            raise ValueError(f"case {self.name!r}: unknown figures {bad}; the figures are {sorted(FIGURES)}")

    @property
    def schedule(self) -> tuple[tuple[float, Command], ...]:
        """The command schedule ((t, command), ...), from t = 0."""
        return self.command  # type: ignore[return-value]

    def judged_commands(self, steps: int, dt: float) -> np.ndarray:
        """(steps, 3) the command each control step is judged against (``judged_against`` or
        the schedule's)."""
        if self.judged_against is None:
            return self.commands(steps, dt)
        return np.broadcast_to(np.asarray(self.judged_against, dtype=float), (steps, 3)).copy()

    def commands(self, steps: int, dt: float) -> np.ndarray:
        """(steps, 3) the command of each control step."""
        t = np.arange(steps) * dt
        out = np.empty((steps, 3))
        for start, cmd in self.schedule:
            out[t >= start - 1e-9] = cmd
        return out


@dataclass
class CaseResult:
    """A case's outcome: ``per_seed`` arrays (NaN where undefined, e.g. a fallen seed's speed),
    ``figures`` (:data:`FIGURES`) and the targets' verdicts."""

    case: WalkCase
    seeds: tuple[int, ...]
    per_seed: dict[str, np.ndarray]
    figures: dict[str, float]
    wall_time: float  #: [s] to run it

    def checks(self) -> list[tuple[Target, float, bool]]:
        """(target, value, met) of each target."""
        return [(t, self.figures[t.figure], t.met(self.figures[t.figure])) for t in self.case.targets]

    @property
    def met(self) -> bool:
        """Whether every target is met."""
        return all(ok for _, _, ok in self.checks())

    def to_dict(self) -> dict[str, Any]:
        """Plain data for JSON (NaN as None)."""
        def plain(x: Any) -> Any:
            x = float(x)
            return x if math.isfinite(x) else None
        return {
            "case": self.case.name, "seeds": list(self.seeds), "wall_time_s": self.wall_time,
            "figures": {k: plain(v) for k, v in self.figures.items()},
            "targets": [{"figure": t.figure, "op": t.op, "bound": t.bound, "value": plain(v), "met": ok}
                        for t, v, ok in self.checks()],
            "per_seed": {k: [plain(x) for x in v] for k, v in self.per_seed.items()},
        }


# ---------------------------------------------------------------------- running a case
def _command_kwargs(command: Command) -> dict[str, Any]:
    """TulipWalk-v0's keywords for a constant command."""
    return {"command": tuple(command)}


def make_case_env(case: WalkCase, num_envs: int, walk_params: WalkParams | None = None,
                  nthread: int | None = None, env_id: str = "TulipWalk-v0",
                  base_kwargs: Mapping[str, Any] | None = None) -> Any:
    """The case's vector env of ``env_id`` (TulipWalk-v0, or v1 for a policy trained there)
    with :func:`case_env_kwargs`."""
    return gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", nthread=nthread,
                        **case_env_kwargs(case, walk_params, base_kwargs))


def case_env_kwargs(case: WalkCase, walk_params: WalkParams | None = None,
                    base_kwargs: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The env kwargs of a case: ``base_kwargs`` (e.g. a policy's training kwargs), then the
    case's, then its command, its perturbation and motor model and an episode one control step
    longer than the case, so that no row is truncated and reset before the last state is read."""
    merged = {**(base_kwargs or {}), **case.env_kwargs}
    dt = float(merged.get("control_dt", P.CONTROL_DT.value))
    steps = case.duration / dt
    if abs(steps - round(steps)) > 1e-9:
        raise ValueError(f"case {case.name!r}: duration {case.duration} s is not a whole number of control steps "
                         f"({dt} s)")
    kwargs = dict(merged, **_command_kwargs(case.schedule[0][1]), episode_time=case.duration + dt,
                  perturbation=case.perturbation, motor_model=case.motor_model)
    if walk_params is not None:
        kwargs["walk_params"] = walk_params
    return kwargs


@dataclass
class Trace:
    """What one run records, per control step k (K steps) and seed (B), for
    :func:`summarize_trace`."""

    com: np.ndarray  #: (K + 1, B, 2) COM xy after step k - 1 (index 0: the start); NaN once ended
    yaw: np.ndarray  #: (K + 1, B) torso yaw, unwrapped [rad]; NaN once ended
    heading: np.ndarray  #: (K + 1, B) commanded heading at the steps' starts [rad]
    command: np.ndarray  #: (K, 3) the command of each step (what the robot was given)
    zmp_meas: np.ndarray  #: (K, B) [m]
    zmp_ref: np.ndarray  #: (K, B) [m]
    stance: np.ndarray  #: (K, B) stance code
    loaded: np.ndarray  #: (K, B, 2) bool: each foot's touch sensor at WALK_TOUCH_FORCE or more (left, right)
    winding: np.ndarray  #: (K, B) hottest winding [C]
    fell: np.ndarray  #: (B,) bool
    ended: np.ndarray  #: (B,) bool: ended without a fall
    end_time: np.ndarray  #: (B,) [s] when the episode ended (NaN: ran through)
    dt: float
    #: (K, B) the lateral command the gait controller was handed [m/s] (NaN once ended or where
    #: the env does not report it; None: not recorded)
    controller_vy: np.ndarray | None = None


def _step_value(info: dict[str, Any], key: str, ended: np.ndarray, entry: int | None = None) -> np.ndarray:
    """A step's info value per row: from ``final_info`` for the rows whose episode ended in it;
    ``entry``: that column of a (B, n) value; NaN where the info has no ``key``."""
    def rows(d: dict[str, Any]) -> np.ndarray:
        if key not in d:
            return np.full(ended.shape, np.nan)
        value = np.asarray(d[key], dtype=float)
        return value if entry is None else value[:, entry]

    live = rows(info)
    if not ended.any():
        return live
    return np.where(ended, rows(info.get("final_info", {})), live)


def _record(case: WalkCase, envs: Any, seeds: Sequence[int], policy: Callable[[np.ndarray], Any] | None = None
            ) -> Trace:
    v = envs.unwrapped
    t, n, dt = v.template, len(seeds), float(v.dt)
    steps = round(case.duration / dt)
    imu, com_idx = t.robot.imu_site, t.robot.sensor_slice("robot_com").start
    touch = np.array([t.robot.sensor_slice(f"{side}_foot_touch").start for side in P.SIDES])
    commands = case.commands(steps, dt)
    push = PushDriver(case.push, t.robot.torso_id, n, dt) if case.push is not None else None
    com = np.full((steps + 1, n, 2), np.nan)
    yaw = np.full((steps + 1, n), np.nan)
    heading = np.empty((steps + 1, n))
    zmp_meas, zmp_ref, stance, winding, controller_vy = (np.full((steps, n), np.nan) for _ in range(5))
    loaded = np.zeros((steps, n, 2), dtype=bool)
    fell, ended_other = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    end_time = np.full(n, np.nan)

    obs, _ = envs.reset(seed=[int(s) for s in seeds])
    f = v.frame
    com[0] = f.sensordata[:, com_idx:com_idx + 2]
    _, _, yaw[0] = torso_pose(f, imu)
    heading[0] = yaw[0]
    live = np.ones(n, dtype=bool)
    for k in range(steps):
        if k and not np.array_equal(commands[k], commands[k - 1]):
            v.set_command(*commands[k])
        if push is not None:
            push.write(f, k, heading[k])
        action = v.baseline_action() if policy is None else np.asarray(policy(obs))
        obs, _, term, trunc, info = envs.step(action)
        heading[k + 1] = heading[k] + commands[k, 2] * dt
        done = term | trunc
        for arr, key in ((zmp_meas, "zmp_meas"), (zmp_ref, "zmp_ref"), (stance, "stance"),
                         (winding, "winding_temp_max")):
            arr[k] = np.where(live, _step_value(info, key, done), np.nan)
        controller_vy[k] = np.where(live, _step_value(info, "controller_command", done, entry=1), np.nan)
        height, tilt, yaw_now = torso_pose(f, imu)
        height = height - t.terrain.height(f.site_xpos[:, imu, :2])  # above the ground under it
        loaded[k] = (live & ~done)[:, None] & (f.sensordata[:, touch] >= P.WALK_TOUCH_FORCE.value)
        if done.any():  # their last state is in the final info (the frame holds the next episode)
            height = np.where(done, _step_value(info, "torso_height", done), height)
            tilt = np.where(done, _step_value(info, "torso_tilt", done), tilt)
            if push is not None:
                push.reset_rows(done)
        down = live & fallen_state(height, tilt)
        stopped = live & done & ~down
        end_time = np.where(down | stopped, (k + 1) * dt, end_time)
        fell, ended_other = fell | down, ended_other | stopped
        live = live & ~down & ~done
        com[k + 1] = np.where(live[:, None], f.sensordata[:, com_idx:com_idx + 2], np.nan)
        yaw[k + 1] = np.where(live, yaw[k] + _wrap(yaw_now - yaw[k]), np.nan)
        if not live.any():
            break
    return Trace(com, yaw, heading, commands, zmp_meas, zmp_ref, stance, loaded, winding, fell, ended_other,
                 end_time, dt, controller_vy)


def summarize_trace(case: WalkCase, tr: Trace) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """Per-seed arrays and the figures of a trace (see the module doc for the definitions)."""
    dt = tr.dt
    # the figures are measured against the case's command (or the one it is judged against),
    # which need not be the trace's: one run can be summarized for several cases
    cmd = case.judged_commands(tr.command.shape[0], dt)
    psi = tr.heading[0] + np.concatenate([[0.0], np.cumsum(cmd[:, 2]) * dt])[:, None]  # (K + 1, 1)
    steps, n = tr.zmp_meas.shape
    k0 = round(case.transient / dt)
    survivor = ~(tr.fell | tr.ended)
    fwd, lat = heading_velocity(tr.com, psi[:-1] + cmd[:, None, 2] * dt / 2, dt)  # (K, B)
    span = (steps - k0) * dt
    speed = fwd[k0:].sum(0) * dt / span
    lateral = lat[k0:].sum(0) * dt / span
    cmd_mean = cmd[k0:].mean(0)
    w = round(SPEED_WINDOW / dt)
    nwin = (steps - k0) // w
    win = fwd[k0:k0 + nwin * w].reshape(nwin, w, n).mean(1)
    win_cmd = cmd[k0:k0 + nwin * w, 0].reshape(nwin, w).mean(1)
    yaw_rate = (tr.yaw[-1] - tr.yaw[k0]) / span
    per_seed = {
        "fell": tr.fell.astype(float), "ended": tr.ended.astype(float), "end_time": tr.end_time,
        "speed": speed, "speed_error": np.abs(speed - cmd_mean[0]),
        "speed_error_1s": np.abs(win - win_cmd[:, None]).mean(0),
        "lateral_speed": lateral, "lateral_error": np.abs(lateral - cmd_mean[1]),
        "yaw_rate": yaw_rate, "yaw_rate_error": np.abs(yaw_rate - cmd_mean[2]),
        "heading_drift": np.degrees(np.abs(tr.yaw[-1] - psi[-1])),
        "com_displacement": np.linalg.norm(tr.com[-1] - tr.com[0], axis=-1),
        "path_drift": np.where(speed > 0, 10.0 * np.abs(lateral) / np.where(speed > 0, speed, 1.0), np.nan),
        "winding_temp_peak": np.nanmax(tr.winding, axis=0, initial=-np.inf),
        "controller_lateral": (np.full(n, np.nan) if tr.controller_vy is None
                               else (tr.controller_vy[k0:] - cmd[k0:, 1, None]).mean(0)),
    }
    # single support from the touch sensors: the controller's stance foot loaded, the other not
    side = np.where(tr.stance == STANCE_RIGHT, 1, 0)
    stance_loaded = np.take_along_axis(tr.loaded, side[..., None], axis=-1)[..., 0]
    other_loaded = np.take_along_axis(tr.loaded, 1 - side[..., None], axis=-1)[..., 0]
    single = ((tr.stance != STANCE_DOUBLE) & np.isfinite(tr.stance) & stance_loaded & ~other_loaded
              & survivor[None] & (np.arange(steps) >= k0)[:, None])
    measured = single & np.isfinite(tr.zmp_meas)
    err = (tr.zmp_meas - tr.zmp_ref)[measured]

    def over_survivors(name: str, how: Any = np.mean) -> float:
        return float(how(per_seed[name][survivor])) if survivor.any() else math.nan

    figures = {
        "falls": float(tr.fell.sum()), "ended": float(tr.ended.sum()), "survivors": float(survivor.sum()),
        "survival": float(survivor.mean()),
        **{name: over_survivors(name) for name in ("speed", "speed_error", "speed_error_1s", "lateral_speed",
                                                    "lateral_error", "yaw_rate", "yaw_rate_error",
                                                    "controller_lateral")},
        "heading_drift": over_survivors("heading_drift", np.max),
        "path_drift": over_survivors("path_drift", np.max),
        "com_displacement": over_survivors("com_displacement", np.max),
        "zmp_rms": float(np.sqrt(np.mean(err ** 2))) if err.size else math.nan,
        "zmp_unloaded": float(1 - measured.sum() / single.sum()) if single.any() else math.nan,
        "winding_temp_peak": float(np.max(per_seed["winding_temp_peak"])),
    }
    return per_seed, figures


def run_case(case: WalkCase, seeds: Sequence[int], walk_params: WalkParams | None = None,
             nthread: int | None = None, policy: Callable[[np.ndarray], Any] | None = None,
             env_id: str = "TulipWalk-v0", base_kwargs: Mapping[str, Any] | None = None) -> CaseResult:
    """Run ``case`` on ``seeds`` (one vector env of ``len(seeds)``, env i reset with
    ``seeds[i]``) for the gait controller alone (``policy`` None: the env's baseline action) or
    for ``policy`` (a batch of observations -> a batch of actions; one with a ``check_env``
    method is checked against the env's template first); ``env_id`` and ``base_kwargs``: the
    env and the kwargs under the case's (:func:`make_case_env`); ``walk_params``: the
    controller's numbers (default: the parameter table's); ``nthread``: the batch's threads."""
    start = _time.perf_counter()
    seeds = tuple(int(s) for s in seeds)
    trace = record_case(case, seeds, walk_params, nthread, policy, env_id, base_kwargs)
    per_seed, figures = summarize_trace(case, trace)
    return CaseResult(case, seeds, per_seed, figures, _time.perf_counter() - start)


def record_case(case: WalkCase, seeds: Sequence[int], walk_params: WalkParams | None = None,
                nthread: int | None = None, policy: Callable[[np.ndarray], Any] | None = None,
                env_id: str = "TulipWalk-v0", base_kwargs: Mapping[str, Any] | None = None) -> Trace:
    """:func:`run_case`'s run, the :class:`Trace` before it is summarized (one trace can be
    summarized for several cases that differ only in what they judge)."""
    seeds = tuple(int(s) for s in seeds)
    if not seeds:
        raise ValueError("run_case needs at least one seed")
    envs = make_case_env(case, len(seeds), walk_params, nthread, env_id=env_id, base_kwargs=base_kwargs)
    try:
        check = getattr(policy, "check_env", None)
        if check is not None:
            check(envs.unwrapped.template)
        return _record(case, envs, seeds, policy)
    finally:
        envs.close()


def parse_seeds(text: str) -> list[int]:
    """``"1000-1009"`` (inclusive), ``"3,5,8"`` or a mix (``"0-2,7"``) as a list of seeds."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            lo, _, hi = part.strip().partition("-")
            seeds.extend(range(int(lo), int(hi) + 1) if hi else [int(lo)])
    except ValueError:
        raise ValueError(f"--seeds must be like 1000-1009 or 3,5,8, got {text!r}") from None
    if not seeds or len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds must name distinct seeds, got {text!r}")
    return seeds


def write_json(path: str | Path, data: Mapping[str, Any]) -> None:
    """Write ``data`` (a results dict) as indented JSON to ``path`` (its folder made), and say so."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=1))
    print(f"wrote {path}")


def select_cases(names: Sequence[str] | None, cases: Sequence[WalkCase] | None = None) -> list[WalkCase]:
    """The cases named, from ``cases`` (default: :data:`ISSUE13_CASES` and
    :data:`TERRAIN_CASES`); all of ``cases`` when ``names`` is None (default: issue 13's
    only); an unknown name raises a ValueError listing the names."""
    if names is None:
        return list(ISSUE13_CASES if cases is None else cases)
    return pick_named(list(ISSUE13_CASES + TERRAIN_CASES if cases is None else cases), names, lambda c: c.name)


def pick_named(items: Sequence[Any], names: Sequence[str], name_of: Callable[[Any], str]) -> list[Any]:
    """The items called ``names`` (in that order; ``name_of`` gives an item's name); an
    unknown name raises a ValueError listing the names there are."""
    by_name = {name_of(item): item for item in items}
    unknown = [n for n in names if n not in by_name]
    if unknown:
        raise ValueError(f"unknown cases {unknown}; the cases are {list(by_name)}")
    return [by_name[n] for n in names]


# ---------------------------------------------------------------------- issue 13's targets
def _issue13_cases() -> tuple[WalkCase, ...]:
    """Issue 13's targets (10 seeds per case; 20 s unless noted)."""
    no_fall = Target("falls", "<=", 0)
    tracked = (Target("speed_error", "<=", 0.05), Target("speed_error_1s", "<=", 0.05))
    cases = [WalkCase(f"forward_{vx:g}", (vx, 0.0, 0.0), targets=(no_fall, *tracked), reported=("speed",),
                      stretch=vx > 0.45) for vx in (0.1, 0.2, 0.3, 0.4, 0.45, 0.5)]
    i = [c.name for c in cases].index("forward_0.3")
    cases[i] = replace(cases[i], targets=(*cases[i].targets, Target("heading_drift", "<=", 5.0),
                                          Target("zmp_rms", "<=", 0.015)), reported=("speed", "zmp_unloaded"))
    for vy in (0.1, -0.1):
        cases.append(WalkCase(f"lateral_{vy:+g}", (0.0, vy, 0.0),
                              targets=(no_fall, Target("lateral_error", "<=", 0.25 * abs(vy))),
                              reported=("lateral_speed", "speed")))
    for vx in (0.0, 0.2):
        for rate in (0.5, -0.5):
            cases.append(WalkCase(f"yaw_{rate:+g}_vx_{vx:g}", (vx, 0.0, rate),
                                  targets=(no_fall, Target("yaw_rate_error", "<=", 0.25 * abs(rate))),
                                  reported=("yaw_rate", "speed")))
    cases.append(WalkCase("stand", (0.0, 0.0, 0.0), targets=(no_fall, Target("com_displacement", "<=", 0.05)),
                          reported=("heading_drift",)))
    push_time, push_duration, push_force = 5.0, 0.1, 30.0
    for name, force in (("push_left", (0.0, push_force, 0.0)), ("push_right", (0.0, -push_force, 0.0)),
                        ("push_front", (-push_force, 0.0, 0.0)), ("push_behind", (push_force, 0.0, 0.0))):
        cases.append(WalkCase(name, (0.3, 0.0, 0.0), duration=15.0,
                              push=ScriptedPush(force, push_time, push_duration),
                              targets=(Target("survival", ">=", 0.8),), reported=("survivors", "speed")))
    cases.append(WalkCase("friction_0.6", (0.3, 0.0, 0.0), duration=15.0,
                          perturbation=ModelPerturbation(floor_friction=0.6), targets=(Target("survival", ">=", 1.0),),
                          reported=("survivors", "speed")))
    for scale in (0.85, 1.15):
        cases.append(WalkCase(f"torso_mass_{scale:g}", (0.3, 0.0, 0.0), duration=15.0,
                              perturbation=ModelPerturbation(body_mass={"torso": scale}),
                              targets=(Target("survival", ">=", 0.8),), reported=("survivors", "speed")))
    cases.append(WalkCase("thermal_0.694", (0.694, 0.0, 0.0), motor_model="thermal",
                          targets=(no_fall, Target("speed", ">=", 0.62)), reported=("winding_temp_peak",)))
    return tuple(cases)


#: issue 13's targets as cases (``eval/walk_targets.py`` runs them; see docs/walking.md)
ISSUE13_CASES: tuple[WalkCase, ...] = _issue13_cases()


def _terrain_cases() -> tuple[WalkCase, ...]:
    """Issue 14's terrain cases for the gait controller (10 seeds, 20 s at 0.3 m/s, the
    speed of the perturbation cases): slopes of +-3 deg (uphill and downhill in x), rough
    ground of +-1.5 cm, a staircase of 2 cm steps; the targets are issue 14's (slopes 20/20,
    rough >= 18/20: ``survival`` 1 and 0.9), the steps' survival reported."""
    command, duration = (0.3, 0.0, 0.0), 20.0
    shown = ("survivors", "speed")

    def case(name: str, terrain: str, params: dict[str, Any], targets: tuple[Target, ...]) -> WalkCase:
        return WalkCase(name, command, duration=duration, env_kwargs={"terrain": terrain, "terrain_params": params},
                        targets=targets, reported=shown)
    return (case("slope_+3", "slope", {"angle_deg": 3.0}, (Target("survival", ">=", 1.0),)),
            case("slope_-3", "slope", {"angle_deg": -3.0}, (Target("survival", ">=", 1.0),)),
            case("rough_1.5cm", "rough", {"amplitude": 0.015}, (Target("survival", ">=", 0.9),)),
            case("step_2cm", "steps", {"step_height": 0.02}, ()))


#: issue 14's terrain cases (``eval/walk_targets.py --cases slope_+3 ...``; not in the default run)
TERRAIN_CASES: tuple[WalkCase, ...] = _terrain_cases()
