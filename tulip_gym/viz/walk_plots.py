"""Figures of the gait controller, read from the simulator: ZMP tracking, footprints, torques.

    trace = GaitTrace()
    run_episode(env, None, seed=0, on_step=trace)        # TulipWalk-v0, the controller alone
    loaded = trace.loaded()                              # (T, 2) feet on the ground
    mask = single_support(loaded, trace.stance)
    rms = zmp_rms(trace.zmp_meas, trace.zmp_ref, mask)
    plot_zmp(ax, trace.t, trace.zmp_ref, trace.zmp_meas, loaded, mask)

* :class:`GaitTrace` is :class:`~tulip_gym.envs.walk.WalkTrace` (the controller's ZMP,
  stance, COM, joints, foot touch sensors per control step) plus what the figures need from
  MuJoCo: the soles' corners, the joints' torques at the physics rate with the limits the
  servos ran under, the winding temperatures and the command;
* :func:`touchdowns` finds a foot's touchdowns as rising edges of its touch sensor (not the
  controller's step flags), :func:`support_phases` names each sample's support (single left,
  single right, double, none), :func:`zmp_rms` is the ZMP tracking error's RMS;
* :func:`plot_zmp`, :func:`plot_footprints` and :func:`plot_torques` draw into matplotlib
  axes; ``eval/walk_figures.py`` (docs/img) and ``eval/walk_baseline.py`` use them.

Support from the touch sensors: a foot is loaded when its sensor reads at least ``threshold``
(default ``WALK_TOUCH_FORCE``, the controller's and the walk task's test, 5 N).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tulip_gym.control import zmp as Z
from tulip_gym.envs.walk import WalkTrace
from tulip_gym.robot import params as P

__all__ = ["GaitTrace", "touchdowns", "support_phases", "single_support", "zmp_rms", "runs",
           "plot_zmp", "plot_footprints", "plot_torques", "SUPPORT_NONE", "SUPPORT_LEFT",
           "SUPPORT_RIGHT", "SUPPORT_DOUBLE", "SIDE_COLORS"]

#: support codes of :func:`support_phases`
SUPPORT_NONE, SUPPORT_LEFT, SUPPORT_RIGHT, SUPPORT_DOUBLE = 0, 1, 2, 3
#: the feet's colours in every figure
SIDE_COLORS = {"left": "tab:blue", "right": "tab:red"}
_SUPPORT_SIDE = {SUPPORT_LEFT: "left", SUPPORT_RIGHT: "right"}


@dataclass
class GaitTrace(WalkTrace):
    """:class:`~tulip_gym.envs.walk.WalkTrace` plus, per control step (after it): the soles'
    bottom corners in the world, the driven joints' torques at every physics substep, the
    torque limits the servos ran under, the winding temperatures and ``info["command"]``.

    A step hook for :func:`tulip_gym.policy.run_episode` (single ``TulipWalk-v0`` env)."""

    sole_xy: list[np.ndarray] = field(default_factory=list)  #: (2, 4, 2) corners (x, y) [m], ``P.SIDES`` order
    tau: list[np.ndarray] = field(default_factory=list)  #: (frame_skip, 12) torques [Nm], physics rate
    tau_limit: list[np.ndarray] = field(default_factory=list)  #: (12,) the servos' limits that step [Nm]
    winding_temp: list[np.ndarray] = field(default_factory=list)  #: (12,) [C]
    command: list[np.ndarray] = field(default_factory=list)  #: the env's command (1 or 3 entries)

    def __call__(self, env: Any, action: Any = None, reward: float = 0.0,
                 info: dict[str, Any] | None = None) -> None:
        super().__call__(env, action, reward, info)
        base = env.unwrapped
        r, m, d = base.robot, base.model, base.data
        soles = np.array([r.sole_geom[s] for s in P.SIDES])
        self.sole_xy.append(Z.sole_corners_xy(d.geom_xpos[soles], d.geom_xmat[soles], m.geom_size[soles]))
        self.tau.append(base.substep_torque)
        self.tau_limit.append(base.servo_torque_limit)
        self.winding_temp.append(base.winding_temp)
        command = (info or {}).get("command")
        self.command.append(np.atleast_1d(np.asarray(command if command is not None else np.nan, dtype=float)))

    def loaded(self, threshold: float = P.WALK_TOUCH_FORCE.value) -> np.ndarray:
        """(T, 2) bool: each foot (``P.SIDES`` order) on the ground, its touch sensor at
        ``threshold`` [N] or more."""
        force = np.array([[f[s] for s in P.SIDES] for f in self.foot_force], dtype=float)
        return np.reshape(force, (-1, len(P.SIDES))) >= threshold

    def physics_time(self, dt: float) -> np.ndarray:
        """(T * frame_skip,) the time [s] of each torque sample in :attr:`tau` (the substeps
        end at ``t - dt + k dt / frame_skip``, k = 1..frame_skip, ``dt`` the control period)."""
        t = np.asarray(self.t, dtype=float)
        n = np.asarray(self.tau[0]).shape[0] if self.tau else 0
        return (t[:, None] - dt + dt / max(n, 1) * np.arange(1, n + 1)).ravel()


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """The ``[start, stop)`` index ranges of the runs of True in the 1-D ``mask``."""
    m = np.asarray(mask, dtype=bool)
    if m.ndim != 1:
        raise ValueError(f"runs needs a 1-D mask, got shape {m.shape}")
    edges = np.flatnonzero(np.diff(np.concatenate([[0], m.astype(np.int8), [0]])))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]


def touchdowns(force: np.ndarray, threshold: float = P.WALK_TOUCH_FORCE.value, min_air: int = 1) -> np.ndarray:
    """Indices of one foot's touchdowns in its touch sensor signal ``force`` (T,) [N]: the
    samples where it reaches ``threshold`` after at least ``min_air`` samples below it (a
    bounce shorter than that is not a new step). A foot loaded at the first sample counts as
    a touchdown there (where it stands at the start)."""
    f = np.asarray(force, dtype=float)
    if f.ndim != 1:
        raise ValueError(f"touchdowns needs a 1-D force signal, got shape {f.shape}")
    if int(min_air) != min_air or min_air < 1:
        raise ValueError(f"min_air must be a positive number of samples, got {min_air}")
    on = f >= threshold
    out = []
    air = int(min_air)  # before the first sample: as if in the air long enough
    for i, loaded in enumerate(on):
        if loaded:
            if air >= min_air:
                out.append(i)
            air = 0
        else:
            air += 1
    return np.array(out, dtype=int)


def support_phases(loaded: np.ndarray) -> np.ndarray:
    """(T,) support code per sample from ``loaded`` (T, 2) (``P.SIDES`` order):
    ``SUPPORT_LEFT`` / ``SUPPORT_RIGHT`` (that foot alone), ``SUPPORT_DOUBLE``, ``SUPPORT_NONE``."""
    ld = np.asarray(loaded, dtype=bool)
    if ld.ndim != 2 or ld.shape[1] != len(P.SIDES):
        raise ValueError(f"loaded must be (T, {len(P.SIDES)}), got shape {ld.shape}")
    left, right = ld[:, P.SIDES.index("left")], ld[:, P.SIDES.index("right")]
    return np.select([left & right, left, right], [SUPPORT_DOUBLE, SUPPORT_LEFT, SUPPORT_RIGHT], SUPPORT_NONE)


def single_support(loaded: np.ndarray, stance: Sequence[str | None]) -> np.ndarray:
    """(T,) bool: single support on the controller's stance foot: one foot loaded (touch
    sensors) and it is the one ``stance`` names ("left"/"right"; the controller's
    ``zmp_meas`` is that foot's ZMP)."""
    phase = support_phases(loaded)
    if len(stance) != len(phase):
        raise ValueError(f"stance has {len(stance)} samples, loaded {len(phase)}")
    return np.array([_SUPPORT_SIDE.get(int(p)) == s and s is not None for p, s in zip(phase, stance)], dtype=bool)


def zmp_rms(zmp_meas: np.ndarray, zmp_ref: np.ndarray, mask: np.ndarray) -> float:
    """RMS of ``zmp_meas - zmp_ref`` [m] over the samples of ``mask`` where both are finite
    (the measured ZMP is NaN with the foot unloaded); NaN when there are none (e.g. an
    episode that ended before single support)."""
    meas, ref, m = (np.asarray(a, dtype=float) for a in (zmp_meas, zmp_ref, mask))
    if not meas.shape == ref.shape == m.shape:
        raise ValueError(f"zmp_meas, zmp_ref and mask need one shape, got {meas.shape}, {ref.shape}, {m.shape}")
    err = (meas - ref)[m.astype(bool) & np.isfinite(meas) & np.isfinite(ref)]
    return float(np.sqrt(np.mean(err * err))) if err.size else math.nan


def _spans(ax: Any, t: np.ndarray, mask: np.ndarray, dt: float, **style: Any) -> None:
    """Shade the runs of ``mask`` over ``t``, each sample covering ``dt`` around it."""
    label = style.pop("label", None)
    for a, b in runs(mask):
        ax.axvspan(t[a] - dt / 2, t[b - 1] + dt / 2, label=label, **style)
        label = None


def plot_zmp(ax: Any, t: np.ndarray, zmp_ref: np.ndarray, zmp_meas: np.ndarray, loaded: np.ndarray,
             single: np.ndarray | None = None) -> None:
    """The stance foot's sagittal ZMP against its reference over ``t``, the single-support
    intervals shaded in the stance foot's colour (``single``: which of them count, default
    all), double support hatched, the foot's heel and toe (ZMP bounds) dotted."""
    t = np.asarray(t, dtype=float)
    dt = float(np.median(np.diff(t))) if t.size > 1 else P.CONTROL_DT.value
    phase = support_phases(loaded)
    counted = np.ones(t.shape, dtype=bool) if single is None else np.asarray(single, dtype=bool)
    for code, side in _SUPPORT_SIDE.items():
        _spans(ax, t, (phase == code) & counted, dt, color=SIDE_COLORS[side], alpha=0.12, lw=0,
               label=f"single support, {side}")
    _spans(ax, t, phase == SUPPORT_DOUBLE, dt, facecolor="none", edgecolor="0.5", hatch="///", lw=0,
           label="double support")
    ax.plot(t, zmp_ref, color="k", lw=1.2, label="ZMP reference")
    ax.plot(t, zmp_meas, color="tab:green", lw=1.2, label="measured ZMP (eq. 8, stance foot)")
    for bound in (-P.HEEL_TO_ANKLE.value, P.FOOT_SIZE.value[0] - P.HEEL_TO_ANKLE.value):
        ax.axhline(bound, color="k", ls=":", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("zmp_x in the stance foot [m]")


def plot_footprints(ax: Any, trace: GaitTrace, threshold: float = P.WALK_TOUCH_FORCE.value, min_air: int = 1,
                    marks: Sequence[tuple[float, str]] = ()) -> dict[str, int]:
    """Seen from above: the sole at each touchdown (:func:`touchdowns` on the touch sensors),
    left/right coloured, and the COM path; ``marks`` (time [s], text) label the COM path at
    those times (e.g. command changes). Returns the touchdowns counted per foot."""
    com = np.asarray(trace.com, dtype=float)
    t = np.asarray(trace.t, dtype=float)
    ax.plot(com[:, 0], com[:, 1], "k-", lw=1, label="COM")
    counts = {}
    for k, side in enumerate(P.SIDES):
        force = np.array([f[side] for f in trace.foot_force])
        idx = touchdowns(force, threshold, min_air)
        counts[side] = len(idx)
        for i in idx:
            ax.fill(*trace.sole_xy[i][k].T, fill=False, ec=SIDE_COLORS[side], lw=0.8)
        ax.plot([], [], color=SIDE_COLORS[side], label=f"{side} footprints ({len(idx)})")
    for k, (time, text) in enumerate(marks):
        if not (t.size and time <= t[-1]):
            continue  # the episode ended before
        i = int(np.searchsorted(t, time))
        ax.plot(*com[i], "ko", ms=4)
        # above and below the path in turn: marks close together (standing) stay apart
        ax.annotate(text, com[i], textcoords="offset points", xytext=(4, 10 if k % 2 == 0 else -16), fontsize=8)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    return counts


def plot_torques(axes: Sequence[Any], t_phys: np.ndarray, tau: np.ndarray, t_ctrl: np.ndarray,
                 limit: np.ndarray, thermal: bool) -> None:
    """One panel per driven joint (``axes`` in ``P.DRIVEN_JOINTS`` order): its torque at the
    physics rate ``tau`` (n, 12) over ``t_phys``, the continuous limit (``TORQUE_LIMIT``)
    dashed and the thermal model's peak (``PEAK_TORQUE_LIMIT``); with ``thermal`` the limit
    the servos ran under each control step (``limit`` (T, 12) over ``t_ctrl``: the peak while
    the winding is cool enough, else the continuous), without it the peak dotted, unused."""
    tau, limit = np.asarray(tau, dtype=float), np.asarray(limit, dtype=float)
    for i, (ax, name) in enumerate(zip(axes, P.DRIVEN_JOINTS)):
        cont, peak = P.TORQUE_LIMIT.value[name], P.PEAK_TORQUE_LIMIT.value[name]
        ax.plot(t_phys, tau[:, i], lw=0.6, color="tab:blue", label="torque (physics rate)")
        for sign in (-1, 1):
            first = sign > 0
            ax.axhline(sign * cont, color="tab:red", ls="--", lw=0.8,
                       label="continuous limit (thesis §2.2)" if first else None)
            if thermal:
                ax.step(t_ctrl, sign * limit[:, i], where="pre", color="tab:purple", lw=0.8,
                        label="thermal model's limit" if first else None)
            else:
                ax.axhline(sign * peak, color="tab:purple", ls=":", lw=0.8,
                           label="thermal model's peak (not used)" if first else None)
        ax.set_ylim(-1.15 * peak, 1.15 * peak)
        ax.set_title(name, fontsize=8)
        ax.tick_params(labelsize=7)
