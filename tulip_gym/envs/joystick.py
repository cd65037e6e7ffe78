"""TulipWalk-v1: track randomly changing velocity commands on top of the gait controller.

The v0 walk task holds one forward command per episode and pays a tolerance on the speed
error that gives almost no gradient a few tenths of a m/s away (issue 14). TulipWalk-v1
(``gym.make("TulipWalk-v1")``, the vector env ``gym.make_vec("TulipWalk-v1", ...)``):

* **Commands** (vx, vy, yaw rate) resampled at random times: at every reset the episode's
  schedule is drawn, a new command every ``resample_interval`` = (lo, hi) s, each entry
  uniform in its ``command`` range (default vx 0..0.694 m/s, vy +-0.1 m/s, yaw +-0.5 rad/s),
  the zero command with probability ``zero_command_prob`` (and each entry 0 with
  ``entry_zero_prob``'s probability). ``command=(vx, vy, yaw_rate)``
  (three numbers) holds one command for the whole episode instead (evaluation);
  ``set_command`` as in v0 holds a command until the next resample.
* **Rewards** as legged_gym and MuJoCo Playground's joystick tasks, one method per term,
  the scales in :class:`JoystickConfig` (``info["reward_<term>"]``):

  ``tracking_lin_vel`` exp(-|v_xy - cmd_xy|^2 / sigma_v^2), v_xy the COM's horizontal
  velocity in the torso's heading frame; ``tracking_ang_vel`` exp(-(w_z - cmd_yaw)^2 /
  sigma_w^2), w_z the torso's yaw rate (gyro about the world vertical); ``tracking_lat_vel``
  exp(-(v_y - cmd_y)^2 / sigma_v^2), the lateral error alone (scale 0 by default: the
  product kernel above scales its lateral factor by the forward one, about 0.02 at a 0.2 m/s
  forward miss, so where the forward command is missed a lateral error costs almost
  nothing); ``zmp`` the gait
  controller's ZMP reference as a shaping term, exp(-(zmp - zmp_ref)^2 / sigma_zmp^2) over
  a loaded stance foot; ``feet_air_time`` at a foot's touchdown its time in the air minus
  ``air_time_target`` (0 at a zero command); ``heading`` exp(-wrap(psi - psi_ref)^2 /
  sigma_psi^2), psi the torso's yaw and psi_ref the heading the command asks for (the yaw at
  the command segment's start plus the integral of the yaw-rate command); ``straight``
  exp(-e^2 / sigma_e^2), e the cross-track offset [m] from the commanded path: the integral
  since the segment's start of the COM velocity across psi_ref minus the lateral command
  (the velocity kernel hardly notices the 0.006 m/s of sideways speed that drift 0.2 m per
  10 m at 0.3 m/s, issue 14's path target); ``footstep`` the controller's footstep plan as a
  shaping term: at each switch of its stance foot exp(-|p - p_plan|^2 / sigma_f^2), p the new
  stance foot's ankle from the torso frame's origin in the heading frame (MuJoCo's sites) and
  p_plan the placement the controller planned for that step (``WalkOutput.footstep``), 0
  between footsteps (scale 0 by default: v1's reward as its shipped policy trained on it);
  ``alive`` 1; costs (<= 0): ``orientation``
  -|g_xy|^2 of gravity in the torso frame, ``action_rate`` -mean (a_t - a_{t-1})^2,
  ``power`` -sum |tau qd| [W] (physics rate), ``foot_slip`` -sum over loaded feet of the
  sole's horizontal speed^2 [m^2/s^2].

``command_offset=(dvx, dvy, dyaw)`` (residual mode) adds three action entries
(:data:`COMMAND_ACTIONS`) that offset the command the gait controller walks at by up to those
amounts: the policy may ask the controller for more or less than the task's command (it walks
0.22 m/s at a 0.25 m/s command), while the rewards and the observation keep the task's. A
zero amount keeps its entry in the action but switches it off (an ablation of a trained policy's entry).
``path_gain=k`` [1/s] (the path hold) lowers the controller's lateral command by k times the
``straight`` term's cross-track offset, so the base controller walks a sideways drift back onto
the commanded path (the residual's or a disturbance's); the policy's inputs and rewards are
unchanged. ``path_hold_dropout=p`` runs an episode without the hold with probability p.

The observation holds only what Tulip senses: the IMU's gravity direction and gyro, the
joint encoders (angles, speeds), the gait controller's reference, the foot contact forces,
the last action, then v0's task parts (gait phase, stance, command, ZMP reference, the
stance foot's ZMP from its ankle force/torque sensor and the support margin); v0's torso
height and torso linear velocity (simulator quantities) are left out (``info`` still has
``torso_height`` for diagnostics); ``observe_heading=True`` appends ``heading_error``, the
commanded heading less the IMU's yaw estimate (what the heading term pays for),
``gravity_filter=tau`` ``gravity_lowpass``, the IMU's gravity direction low-passed (a steady lean;
``gravity_filter_axes`` picks its components);
``sensor_noise=`` (:mod:`tulip_gym.envs.noise`) adds the IMU's and the encoders' noise. The action (a residual on the gait
controller, or absolute with ``residual=False``), pushes and the fall test are v0's
(:mod:`tulip_gym.envs.walk`); the task's state adds the command schedule, the feet's air
time and the last sole positions.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tulip_gym.control.walk import COMMAND_RANGE, STANCE_DOUBLE, STANCE_LEFT, WalkOutput, WalkParams, wrap_angle
from tulip_gym.envs.base import N_DRIVEN
from tulip_gym.envs.kernels import EnvCore, Frame, TulipKernel, draw_uniform
from tulip_gym.envs.noise import HEADING_CHANNEL, counter_normal, sensor_channels
from tulip_gym.envs.walk import MeasuredZmp, TulipWalkEnv, WalkConfig, WalkTask, command_ranges
from tulip_gym.robot import params as P

__all__ = ["JoystickConfig", "JoystickTask", "TulipJoystickEnv", "MAX_SEGMENTS", "COMMAND_ACTIONS"]

#: the most command segments a schedule holds (an episode of 20 s resampled every >= 2 s: 10)
MAX_SEGMENTS = 32
#: the names of the command entries of the action (``command_offset``), after the 12 joints'
COMMAND_ACTIONS = ("command_vx", "command_vy", "command_yaw_rate")
_COMMAND_LO, _COMMAND_HI = np.array(COMMAND_RANGE, dtype=float).T


def _three_floats(value: Any) -> tuple[float, ...]:
    """``value`` as a tuple of floats (a config's three-entry field from YAML or JSON: a list),
    or () where it is not a sequence of numbers; the caller checks the length and the range."""
    try:
        return tuple(float(v) for v in value)
    except (TypeError, ValueError):
        return ()


@dataclass(frozen=True)
class JoystickConfig(WalkConfig):
    """TulipWalk-v1's task settings (defaults here only; see the module doc). ``command``
    (WalkConfig's) gives the range each entry is drawn from; all three fixed numbers hold
    one command for the whole episode (no resampling, no zero command)."""

    reward_scales: dict[str, float] = field(default_factory=lambda: dict(
        tracking_lin_vel=1.5, tracking_ang_vel=0.75, zmp=0.2, feet_air_time=0.5, heading=0.5, straight=0.5,
        alive=0.5, orientation=2.0, action_rate=0.05, power=0.002, foot_slip=0.5, footstep=0.0,
        tracking_lat_vel=0.0))
    command: tuple[float | tuple[float, float], ...] = ((0.0, 0.694), (-0.1, 0.1), (-0.5, 0.5))
    resample_interval: tuple[float, float] = (4.0, 8.0)  #: [s] between two drawn commands
    zero_command_prob: float = 0.1  #: probability that a drawn command is (0, 0, 0)
    #: (vx, vy, yaw rate): the probability that a later segment's drawn entry is set to 0, each
    #: entry on its own (after the zero command's draw), so that pure lateral or pure yaw
    #: commands, rare corners of three independent uniform draws (a lateral command at vx
    #: within 0.05 m/s of 0 is 7 % of draws), come up as often as asked; (0, 0, 0): off (the
    #: random stream as before). A fine-tune with (0.3, 0.3, 0.3) lost the -0.1 m/s lateral
    #: command at zero forward speed as the fine-tunes without it did (docs/walk_v1.md, session 18)
    entry_zero_prob: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: [m/s] of the linear tracking kernel: 0.1, a third of a mid command, so that a 0.1 m/s
    #: error costs 63 % of the term (at 0.25 it cost 15 %, and a first 8.5M-step run walked
    #: 0.20 m/s at a 0.3 m/s command, slower than the controller alone)
    sigma_velocity: float = 0.1
    sigma_yaw_rate: float = 0.25  #: [rad/s] of the yaw-rate tracking kernel (half the largest command)
    sigma_zmp: float = 0.03  #: [m] of the ZMP shaping kernel
    air_time_target: float = 0.2  #: [s] air time per step that the air-time term pays from
    #: [rad] of the heading kernel: 0.1 (5.7 deg; the v0 policy turned 6-7 deg, issue 14)
    sigma_heading: float = 0.1
    #: [m] of the cross-track kernel: 0.1, half issue 14's 0.2 m drift per 10 m
    sigma_cross_track: float = 0.1
    #: [m] of the footstep kernel: 0.03, about the gait controller's own miss (median 2.4-3.4
    #: cm at 0-0.5 m/s with a zero residual, mostly sideways: its soft servos land the swing
    #: foot inside the plan), so that the term still grades the controller's footsteps
    sigma_footstep: float = 0.03
    #: (dvx [m/s], dvy [m/s], dyaw [rad/s]): the largest offset the policy's three command
    #: entries add to the command the gait controller walks at (residual mode only); None: no
    #: such entries (the controller walks at the task's command)
    command_offset: tuple[float, float, float] | None = None
    #: add ``heading_error`` to the observation: wrap(psi_ref - psi) [rad], the commanded
    #: heading less the IMU's yaw estimate (``sensor_noise``'s ``heading`` on it). Without it
    #: the heading and straight terms pay for an error the policy cannot see (an MLP has no
    #: memory to integrate the gyro): the shipped policy of session 11 turned 2.5-14.5 deg off
    #: its heading at forward commands (issue 14's path drift)
    observe_heading: bool = False
    #: [s] the tracking term's velocity: the COM's mean over this window (its displacement
    #: over the last ``velocity_window`` s, fewer just after a reset, in the torso's heading
    #: frame); 0: the instantaneous velocity. A biped's COM sways sideways at the stride's
    #: period: under the shipped policy at a 0.3 m/s command the instantaneous lateral velocity
    #: has a 0.17 m/s standard deviation, which left the kernel at 0.10 on average where a
    #: 0.6 s mean (about one stride, 3.4 footsteps/s) gives 0.30, and 0.21 against 0.73 for
    #: the controller walking 0.30 m/s: the instantaneous kernel barely tells a slow walk or a
    #: sideways drift from a tracked command. A whole multiple of the control step.
    velocity_window: float = 0.0
    #: [1/s] path hold: the gait controller walks at the lateral command less ``path_gain``
    #: times the COM's offset across the commanded path (``cross_track``), so a sideways drift
    #: (the residual's, a slope's) is walked back by the base controller, as its ZMP tracking
    #: holds the balance; 0: none (configs/ppo.yaml and the shipped policy use 1.0). The offset integrates the COM's
    #: velocity (the simulator's; on Tulip leg odometry, the encoders' kinematics from the
    #: stance foot with the IMU's attitude, would estimate it, with the slip and yaw drift this
    #: exact value leaves out). The sum is limited to the controller's ``COMMAND_RANGE``
    #: (``info["controller_command"]`` reports it)
    path_gain: float = 0.0
    #: the probability that an episode runs without the path hold (its gain 0 for that episode,
    #: drawn at the reset, after the command schedule; the policy is not told). Training with
    #: the hold in every episode lets a sideways bias in the residual go almost free (the hold
    #: walks it back; the shipped network's hold corrects 0.05 m/s at a zero command and
    #: saturates at the -0.1 m/s lateral one), training without it loses the straight walk at
    #: 0.4 m/s and up (docs/walk_v1.md, session 19); 0: the hold in every episode
    path_hold_dropout: float = 0.0
    #: [s] append ``gravity_lowpass``, the IMU's gravity direction (as observed, noise included)
    #: through a first-order low-pass of this time constant, g_f += (dt / tau)(g - g_f), started
    #: at the first reading; 0: none. An MLP has no memory, and the steady lean that tells a
    #: torso COM off its modelled place (+0.023 rad for 2 cm forward at 0.5 m/s) is the size of
    #: one reading's noise (0.02) and of the lean's swing over a stride; the filtered direction
    #: shows it (docs/walk_v1.md, session 16). At least the control step
    gravity_filter: float = 0.0
    #: which torso-frame components of the low-passed gravity ``gravity_lowpass`` holds, in
    #: order ("xyz": all three; "x": the forward one, the sagittal lean, where the randomized
    #: walks' falls come from: the torso COM off forward or back, session 16). An ablation: the
    #: fine-tunes lost one lateral command's direction with "x" alone as with all three
    #: (docs/walk_v1.md, session 17)
    gravity_filter_axes: str = "xyz"

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (math.isfinite(self.gravity_filter) and self.gravity_filter >= 0):
            raise ValueError(f"gravity_filter must be >= 0 [s], got {self.gravity_filter}")
        axes = self.gravity_filter_axes
        if not (isinstance(axes, str) and axes and set(axes) <= set("xyz") and len(set(axes)) == len(axes)):
            raise ValueError(f"gravity_filter_axes must be distinct letters of 'xyz' (the torso-frame components "
                             f"kept), got {axes!r}")
        if not (math.isfinite(self.path_gain) and self.path_gain >= 0):
            raise ValueError(f"path_gain must be >= 0 [1/s], got {self.path_gain}")
        if not 0 <= self.path_hold_dropout <= 1:
            raise ValueError(f"path_hold_dropout must be a probability in [0, 1], got {self.path_hold_dropout}")
        if self.path_hold_dropout and not self.path_gain:
            raise ValueError("path_hold_dropout drops the path hold from episodes, and path_gain is 0 (no hold)")
        if not (math.isfinite(self.velocity_window) and self.velocity_window >= 0):
            raise ValueError(f"velocity_window must be >= 0 [s], got {self.velocity_window}")
        lo, hi = self.resample_interval
        if not 0 < lo <= hi:
            raise ValueError(f"resample_interval must be 0 < lo <= hi [s], got {self.resample_interval}")
        if self.episode_time / lo > MAX_SEGMENTS:
            raise ValueError(f"resample_interval {self.resample_interval} s gives more than {MAX_SEGMENTS} commands "
                             f"in a {self.episode_time} s episode")
        if not 0 <= self.zero_command_prob <= 1:
            raise ValueError(f"zero_command_prob must be in [0, 1], got {self.zero_command_prob}")
        each = _three_floats(self.entry_zero_prob)
        if len(each) != 3 or not all(0 <= v <= 1 for v in each):
            raise ValueError(f"entry_zero_prob must be three probabilities in [0, 1] (vx, vy, yaw rate), "
                             f"got {self.entry_zero_prob!r}")
        object.__setattr__(self, "entry_zero_prob", each)
        for name in ("sigma_velocity", "sigma_yaw_rate", "sigma_zmp", "air_time_target", "sigma_heading",
                     "sigma_cross_track", "sigma_footstep"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if self.command_offset is not None:
            offset = _three_floats(self.command_offset)
            if len(offset) != 3 or not all(math.isfinite(v) and v >= 0 for v in offset):
                raise ValueError(f"command_offset must be three non-negative numbers (dvx [m/s], dvy [m/s], "
                                 f"dyaw [rad/s]), got {self.command_offset!r}")
            object.__setattr__(self, "command_offset", offset)

    @property
    def fixed(self) -> bool:
        """Whether the command is one fixed (vx, vy, yaw_rate) (no schedule)."""
        lo, hi = command_ranges(self.command)
        return bool(np.all(lo == hi))


class JoystickTask(WalkTask):
    """TulipWalk-v1's task (see the module doc): WalkTask's controller, task observation and
    fall test; a command schedule per env and the joystick reward terms; no simulator-only
    quantities in the observation (``privileged_obs = False``)."""

    privileged_obs = False

    def __init__(self, config: JoystickConfig, kernel: TulipKernel, walk_params: WalkParams, batch: int) -> None:
        super().__init__(config, kernel, walk_params, batch)
        if config.observe_heading:
            self.obs_layout = (*self.obs_layout, ("heading_error", 1))
            if sensor_channels(len(kernel.robot.qpos_adr)) > HEADING_CHANNEL:  # the kernel's noise channels
                raise ValueError(f"the heading noise's channel {HEADING_CHANNEL} overlaps the kernel's for "
                                 f"{len(kernel.robot.qpos_adr)} joints")
        if config.gravity_filter:
            if config.gravity_filter < kernel.dt:
                raise ValueError(f"gravity_filter ({config.gravity_filter} s) must be at least the control step "
                                 f"({kernel.dt} s)")
            self.obs_layout = (*self.obs_layout, ("gravity_lowpass", len(config.gravity_filter_axes)))
        #: the components of the filtered gravity the observation shows (``gravity_filter_axes``)
        self._lowpass_axes = np.array(["xyz".index(a) for a in config.gravity_filter_axes])
        #: (B, 3) the low-pass IMU gravity direction (``gravity_filter``); rows of ``_lowpass_fresh``
        #: start at the next reading
        self.gravity_lowpass = np.zeros((batch, 3))
        self._lowpass_fresh = np.ones(batch, dtype=bool)
        n = config.velocity_window / kernel.dt
        if abs(n - round(n)) > 1e-9:
            raise ValueError(f"velocity_window ({config.velocity_window} s) must be a whole multiple of the control "
                             f"step ({kernel.dt} s)")
        #: the control steps of the tracking velocity's window (0: instantaneous)
        self.window_steps = int(round(n))
        #: (B, window_steps + 1, 2) the COM's xy [m] at the last steps, a ring indexed by the
        #: step count (``com_count`` positions since the episode's start)
        self.com_history = np.zeros((batch, self.window_steps + 1, 2))
        self.com_count = np.zeros(batch, dtype=np.int64)
        self._com_xy = np.array([self._com_x, self._com_x + 1])  # the robot_com sensor's x, y
        r = kernel.robot
        self._sole_geom_ids = np.array([r.sole_geom[s] for s in P.SIDES])
        self._gyro = np.arange(r.sensor_slice("torso_gyro").start, r.sensor_slice("torso_gyro").stop)
        z = np.zeros
        #: (B, MAX_SEGMENTS) start times [s] and (B, MAX_SEGMENTS, 3) commands of each env's schedule
        self.schedule_t = np.full((batch, MAX_SEGMENTS), np.inf)
        self.schedule_cmd = z((batch, MAX_SEGMENTS, 3))
        self.segment = z(batch, dtype=np.int64)  #: (B,) the schedule's current segment
        self.air_time = z((batch, 2))  #: (B, 2) each foot's time since it left the ground [s]
        self.was_loaded = np.ones((batch, 2), dtype=bool)
        self.sole_xy = z((batch, 2, 2))  #: (B, 2, 2) the soles' xy after the last step [m]
        self.prev_action = z((batch, kernel.n_action))  #: (B, n_action) the action of the step before
        self.heading_ref = z(batch)  #: (B,) the heading the command asks for [rad] (module doc)
        self.cross_track = z(batch)  #: (B,) the COM's offset across the commanded path [m]
        #: (B,) the path hold's gain [1/s] of each env's episode (``path_gain``, 0 where
        #: ``path_hold_dropout`` dropped the hold)
        self.path_gain = np.full(batch, float(config.path_gain))
        # this step's touchdowns, air time at them, foot-slip sum and action change (set in update)
        self._touchdown = z((batch, 2), dtype=bool)
        self._air_at_touchdown = z((batch, 2))
        self._slip = z(batch)
        self._action_change = z((batch, kernel.n_action))
        #: (B, 3) the policy's offset on the controller's command (``command_offset``; zeros without)
        self.command_delta = z((batch, 3))
        self._imu_local = r.model.site_pos[kernel.imu].copy()  # the IMU site in the torso frame [m]
        #: (B,) squared distance [m^2] of this step's footstep from the plan (NaN: none; :meth:`_footstep_error2`)
        self.footstep_error2 = np.full(batch, np.nan)

    # ------------------------------------------------------------------ the command schedule
    def reset(self, frame: Frame, core: EnvCore, mask: np.ndarray,
              rngs: Sequence[np.random.Generator]) -> tuple[np.ndarray, np.ndarray]:
        """The rows of ``mask`` start with a new schedule: the first command is v0's draw (each
        entry from ``command``'s range), then, after it, the segments' lengths and for each later
        segment whether it is the zero command and its three entries, then with
        ``entry_zero_prob`` whether each entry is set to 0 (per env, in that order); with
        ``path_hold_dropout`` whether the episode runs without the path hold; the feet on the
        ground."""
        self.command_delta = np.where(mask[:, None], 0.0, self.command_delta)
        out = super().reset(frame, core, mask, rngs)
        ids = np.flatnonzero(mask)
        c = self.config
        times = np.full((len(ids), MAX_SEGMENTS), np.inf)
        cmds = np.zeros((len(ids), MAX_SEGMENTS, 3))
        times[:, 0] = 0.0
        cmds[:, 0] = self.command[ids]
        if not c.fixed:
            lo, hi = self.command_range
            gaps = draw_uniform(rngs, ids, *c.resample_interval, size=MAX_SEGMENTS - 1)
            start = np.cumsum(gaps, axis=1)
            times[:, 1:] = np.where(start < c.episode_time, start, np.inf)
            zero = draw_uniform(rngs, ids, 0.0, 1.0, size=MAX_SEGMENTS - 1) < c.zero_command_prob
            for k in range(3):
                drawn = draw_uniform(rngs, ids, lo[k], hi[k], size=MAX_SEGMENTS - 1)
                cmds[:, 1:, k] = np.where(zero, 0.0, drawn)
            for k, p in enumerate(c.entry_zero_prob):
                if p > 0:  # drawn only when asked for, so the default keeps its random stream
                    off = draw_uniform(rngs, ids, 0.0, 1.0, size=MAX_SEGMENTS - 1) < p
                    cmds[:, 1:, k] = np.where(off, 0.0, cmds[:, 1:, k])
        self.schedule_t[ids], self.schedule_cmd[ids] = times, cmds
        if c.path_hold_dropout > 0:  # drawn only when asked for, so the default keeps its random stream
            dropped = draw_uniform(rngs, ids, 0.0, 1.0) < c.path_hold_dropout
            self.path_gain[ids] = np.where(dropped, 0.0, c.path_gain)
        self.segment = np.where(mask, 0, self.segment)
        self.air_time = np.where(mask[:, None], 0.0, self.air_time)
        self.was_loaded = np.where(mask[:, None], True, self.was_loaded)
        self.sole_xy = np.where(mask[:, None, None], frame.geom_xpos[:, self._sole_geom_ids, :2], self.sole_xy)
        self.prev_action = np.where(mask[:, None], 0.0, self.prev_action)
        self.footstep_error2 = np.where(mask, np.nan, self.footstep_error2)
        self._lowpass_fresh = self._lowpass_fresh | mask
        return out

    def task_obs(self, frame: Frame, core: EnvCore) -> np.ndarray:
        """WalkTask's parts, then with ``observe_heading`` the heading error wrap(psi_ref -
        psi) [rad] (psi the torso's yaw, as the IMU's attitude estimate gives it; plus
        ``sensor_noise.heading`` noise, counter channel :data:`HEADING_CHANNEL`), then with
        ``gravity_filter`` the low-passed gravity's ``gravity_filter_axes`` components
        (:meth:`update` filters all three; a row just reset shows its reading)."""
        parts = [super().task_obs(frame, core)]
        if self.config.observe_heading:
            err = wrap_angle(self.heading_ref - self.torso_yaw(frame))
            sd = self.kernel.noise.heading
            if sd > 0:
                err = err + sd * counter_normal(core.noise_key, core.steps, 1, first=HEADING_CHANNEL)[:, 0]
            parts.append(err[:, None])
        if self.config.gravity_filter:
            lowpass = self.gravity_lowpass
            if self._lowpass_fresh.any():  # just reset: the reading itself
                lowpass = np.where(self._lowpass_fresh[:, None], self.kernel.measured_gravity(frame, core), lowpass)
            parts.append(lowpass[:, self._lowpass_axes])
        return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=-1)

    def started(self, frame: Frame, mask: np.ndarray) -> None:
        """v0's start COM; the commanded path starts at the robot's heading and position."""
        super().started(frame, mask)
        self._start_path(frame, mask)
        self.com_count = np.where(mask, 0, self.com_count)
        self._record_com(frame, mask)
        self.com_count = np.where(mask, 1, self.com_count)

    def _record_com(self, frame: Frame, rows: np.ndarray) -> None:
        """Write the COM's xy now into the ring of the rows of ``rows`` (B,) bool."""
        slot = self.com_count % (self.window_steps + 1)
        xy = frame.sensordata[:, self._com_xy]
        self.com_history[self._rows, slot] = np.where(rows[:, None], xy, self.com_history[self._rows, slot])

    def tracked_velocity_error(self, frame: Frame) -> np.ndarray:
        """(B, 2): the velocity the tracking term judges less the command's (vx, vy) [m/s]: the
        COM's mean velocity over the last ``velocity_window`` s (over the steps since the reset
        when fewer, the instantaneous one at the first step; in the torso's heading frame now),
        or v0's :meth:`velocity_error` with a zero window."""
        if self.window_steps == 0:
            return self.velocity_error(frame)
        k = np.minimum(self.com_count - 1, self.window_steps)  # steps back to the oldest slot used
        ring = self.window_steps + 1
        newest = self.com_history[self._rows, (self.com_count - 1) % ring]
        oldest = self.com_history[self._rows, (self.com_count - 1 - k) % ring]
        mean = (newest - oldest) / np.maximum(k, 1)[:, None] / self.kernel.dt
        return self.velocity_error(frame, np.where((k > 0)[:, None], mean, frame.sensordata[:, self._com_vel_xy]))

    def _start_path(self, frame: Frame, mask: np.ndarray) -> None:
        self.heading_ref = np.where(mask, self.torso_yaw(frame), self.heading_ref)
        self.cross_track = np.where(mask, 0.0, self.cross_track)

    def apply_task_action(self, task_action: np.ndarray) -> None:
        """The three command entries a (B, 3) in [-1, 1]: the controller's command offset
        ``a * command_offset`` (only with ``command_offset``), handed to the controller."""
        self.command_delta = task_action * np.asarray(self.config.command_offset)
        self.controller.set_command(self.controller_command())

    def controller_command(self) -> np.ndarray:
        """The task's command plus the policy's offset and the path hold's lateral correction
        ``-path_gain * cross_track`` (the episode's gain: 0 where ``path_hold_dropout`` dropped
        the hold), limited to the controller's ``COMMAND_RANGE`` (the sum can
        reach past it at the ends of the command ranges; ``info["controller_command"]`` reports
        what the controller got)."""
        c = self.config
        if c.command_offset is None and c.path_gain == 0:
            return self.command
        cmd = self.command if c.command_offset is None else self.command + self.command_delta
        if c.path_gain:
            cmd = cmd + np.stack([np.zeros_like(self.cross_track), -self.path_gain * self.cross_track,
                                  np.zeros_like(self.cross_track)], axis=-1)
        return np.clip(cmd, _COMMAND_LO, _COMMAND_HI)

    def reference(self, frame: Frame, core: EnvCore) -> tuple[np.ndarray, np.ndarray]:
        """The schedule's command for the coming step (a row entering a new segment gets its
        command, and its commanded path starts anew where it is), then the gait controller's
        setpoints."""
        seg = (self.schedule_t <= frame.time[:, None] + 1e-9).sum(-1) - 1
        enter = seg != self.segment
        if enter.any():
            self.set_command(self.schedule_cmd[self._rows, seg], enter)
            self.segment = seg
            self._start_path(frame, enter)
        if self.config.path_gain:  # the offset across the path changed (and starts at 0 in a new segment)
            self.controller.set_command(self.controller_command())
        before = self.out
        setpoints = super().reference(frame, core)
        self.footstep_error2 = self._footstep_error2(frame, before)
        return setpoints

    def update(self, frame: Frame, core: EnvCore, live: np.ndarray) -> None:
        """v0's ZMP margin sums; the feet's air time, touchdowns and slip of this step, and the
        action's change since the last step (the reward terms read them)."""
        super().update(frame, core, live)
        loaded = frame.sensordata[:, self._touch] >= self.walk_params.touch_force
        self._touchdown = loaded & ~self.was_loaded
        dt = self.kernel.dt
        xy = frame.geom_xpos[:, self._sole_geom_ids, :2]
        speed2 = ((xy - self.sole_xy) ** 2).sum(-1) / (dt * dt)
        self._slip = np.where(loaded & self.was_loaded, speed2, 0.0).sum(-1)
        self._air_at_touchdown = np.where(self._touchdown, self.air_time + dt, 0.0)
        self.air_time = np.where(loaded, 0.0, self.air_time + dt)
        self.was_loaded = loaded
        self.sole_xy = xy
        self._action_change = core.last_action - self.prev_action
        self.prev_action = core.last_action.copy()
        # the commanded path over the step: heading_ref turns at the yaw-rate command, the COM's
        # velocity across it (normal (-sin, cos)) less the lateral command adds to the offset
        cmd = self.command
        v = frame.sensordata[:, self._com_vel_xy]
        h = self.heading_ref
        across = -np.sin(h) * v[:, 0] + np.cos(h) * v[:, 1]
        self.cross_track = np.where(live, self.cross_track + (across - cmd[:, 1]) * dt, self.cross_track)
        self.heading_ref = np.where(live, h + cmd[:, 2] * dt, h)
        self._record_com(frame, live)
        self.com_count = self.com_count + live
        if self.config.gravity_filter:
            g = self.kernel.measured_gravity(frame, core)
            a = self.kernel.dt / self.config.gravity_filter
            prev = np.where(self._lowpass_fresh[:, None], g, self.gravity_lowpass)  # a fresh row starts at g
            self.gravity_lowpass = np.where(live[:, None], prev + a * (g - prev), self.gravity_lowpass)
            self._lowpass_fresh = self._lowpass_fresh & ~live

    def _footstep_error2(self, frame: Frame, before: WalkOutput) -> np.ndarray:
        """(B,) where the controller has just switched its stance foot (the swing foot's
        touchdown, or the step's time-out): the squared distance [m^2] of the new stance
        foot's ankle in ``frame`` from the plan of the step before (``before.footstep``, the
        heading frame from the torso frame's origin); NaN in the other rows (and at the
        first step from double support)."""
        out = self.out
        landed = (out.stance != before.stance) & (before.stance != STANCE_DOUBLE) & (out.stance != STANCE_DOUBLE)
        side = np.where(out.stance == STANCE_LEFT, 0, 1)  # P.SIDES order: left, right
        rot = frame.site_xmat[:, self.kernel.imu].reshape(-1, 3, 3)  # the torso's orientation
        origin = frame.site_xpos[:, self.kernel.imu] - rot @ self._imu_local
        d = frame.site_xpos[self._rows, self._ankle_site[side]] - origin
        yaw = self.torso_yaw(frame)
        c, s = np.cos(yaw), np.sin(yaw)
        ex = c * d[:, 0] + s * d[:, 1] - before.footstep[:, 0]
        ey = -s * d[:, 0] + c * d[:, 1] - before.footstep[:, 1]
        return np.where(landed, ex * ex + ey * ey, np.nan)

    def evaluate(self, frame: Frame, core: EnvCore) -> tuple[dict[str, np.ndarray], np.ndarray, dict[str, np.ndarray]]:
        terms, fallen, info = super().evaluate(frame, core)
        info["command_segment"] = self.segment.copy()
        info["controller_command"] = self.controller.command.copy()
        info["path_gain"] = self.path_gain.copy()
        stepped = np.isfinite(self.footstep_error2)  # finite values only: Gymnasium compares infos with ==
        info["footstep"] = stepped
        info["footstep_error"] = np.sqrt(np.where(stepped, self.footstep_error2, 0.0))
        return terms, fallen, info

    # ------------------------------------------------------------------ reward terms (unscaled)
    def _term_tracking_lin_vel(self, frame: Frame, core: EnvCore, fallen: np.ndarray, tilt: np.ndarray,
                               zmp: MeasuredZmp) -> np.ndarray:
        err = self.tracked_velocity_error(frame)
        return np.exp(-(err * err).sum(-1) / self.config.sigma_velocity ** 2)

    def _term_tracking_lat_vel(self, frame: Frame, core: EnvCore, fallen: np.ndarray, tilt: np.ndarray,
                               zmp: MeasuredZmp) -> np.ndarray:
        err = self.tracked_velocity_error(frame)[:, 1]
        return np.exp(-err * err / self.config.sigma_velocity ** 2)

    def _term_tracking_ang_vel(self, frame: Frame, core: EnvCore, fallen: np.ndarray, tilt: np.ndarray,
                               zmp: MeasuredZmp) -> np.ndarray:
        # the yaw rate: the gyro (torso frame) projected on the world vertical, R's last row
        up = frame.site_xmat[:, self.kernel.imu, 6:9]
        rate = (up * frame.sensordata[:, self._gyro]).sum(-1)
        return np.exp(-(rate - self.command[:, 2]) ** 2 / self.config.sigma_yaw_rate ** 2)

    def _term_zmp(self, frame: Frame, core: EnvCore, fallen: np.ndarray, tilt: np.ndarray,
                  zmp: MeasuredZmp) -> np.ndarray:
        zx = self._zmp_x(frame)
        err = np.where(np.isfinite(zx), zx - self.out.zmp_ref, 0.0)
        return np.where(np.isfinite(zx), np.exp(-err * err / self.config.sigma_zmp ** 2), 0.0)

    def _term_feet_air_time(self, frame: Frame, core: EnvCore, fallen: np.ndarray, tilt: np.ndarray,
                            zmp: MeasuredZmp) -> np.ndarray:
        moving = np.abs(self.command).sum(-1) > 0
        gain = np.where(self._touchdown, self._air_at_touchdown - self.config.air_time_target, 0.0).sum(-1)
        return np.where(moving, gain, 0.0)

    def _term_heading(self, frame: Frame, core: EnvCore, fallen: np.ndarray, tilt: np.ndarray,
                      zmp: MeasuredZmp) -> np.ndarray:
        err = wrap_angle(self.torso_yaw(frame) - self.heading_ref)
        return np.exp(-err * err / self.config.sigma_heading ** 2)

    def _term_straight(self, frame: Frame, core: EnvCore, fallen: np.ndarray, tilt: np.ndarray,
                       zmp: MeasuredZmp) -> np.ndarray:
        return np.exp(-self.cross_track ** 2 / self.config.sigma_cross_track ** 2)

    def _term_footstep(self, frame: Frame, core: EnvCore, fallen: np.ndarray, tilt: np.ndarray,
                       zmp: MeasuredZmp) -> np.ndarray:
        err2 = self.footstep_error2  # NaN between footsteps: exp(-inf) = 0
        return np.exp(-np.where(np.isfinite(err2), err2, np.inf) / self.config.sigma_footstep ** 2)

    def _term_orientation(self, frame: Frame, core: EnvCore, fallen: np.ndarray, tilt: np.ndarray,
                          zmp: MeasuredZmp) -> np.ndarray:
        g = -frame.site_xmat[:, self.kernel.imu, 6:8]  # gravity's x, y in the torso frame
        return -(g * g).sum(-1)

    def _term_action_rate(self, frame: Frame, core: EnvCore, fallen: np.ndarray, tilt: np.ndarray,
                          zmp: MeasuredZmp) -> np.ndarray:
        d = self._action_change[:, :N_DRIVEN]
        return -(d * d).mean(-1)

    def _term_power(self, frame: Frame, core: EnvCore, fallen: np.ndarray, tilt: np.ndarray,
                    zmp: MeasuredZmp) -> np.ndarray:
        return -core.power

    def _term_foot_slip(self, frame: Frame, core: EnvCore, fallen: np.ndarray, tilt: np.ndarray,
                        zmp: MeasuredZmp) -> np.ndarray:
        return -self._slip


class TulipJoystickEnv(TulipWalkEnv):
    """TulipWalk-v1 (see the module doc). ``config``: a :class:`JoystickConfig`; keywords
    ``w_<term>`` and its field names override it, the rest go to the base env."""

    CONFIG = JoystickConfig

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        if self.config.command_offset is not None and not self.residual:
            raise ValueError("command_offset (the policy's offset on the gait controller's command) needs "
                             "residual=True: from scratch the controller does not drive the joints")

    def _task_action_names(self) -> tuple[str, ...]:
        return () if self.config.command_offset is None else COMMAND_ACTIONS

    @property
    def command_offset(self) -> tuple[float, float, float] | None:
        """The largest command offsets of the policy's command entries (None: no entries)."""
        return self.config.command_offset

    def make_task(self, batch: int = 1) -> JoystickTask:
        return JoystickTask(self.config, self.kernel, self.walk_params, batch)
