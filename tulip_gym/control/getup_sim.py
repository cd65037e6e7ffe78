"""Run the scripted get-up routine on a bare MuJoCo model (no Gymnasium environment).

This is the "plain controller run": the reference the ``TulipGetUp-v0`` environment must
reproduce with a zero residual, the source of the thesis-style figures (app. D) and of the
baseline table. It uses exactly the environment's conventions: start pose from
``params.GETUP_PRONE_POSE`` with the root pitched +90 deg about y, uniform reset noise of
``noise`` on the 14 joint angles and speeds (drawn in that order from a generator seeded
like Gymnasium's ``np_random``), :meth:`TulipModel.place_on_floor`, setpoints and gains
written every ``control_dt`` and MuJoCo's native PID servos at every physics step.

Energy is defined as in the environment: E = integral of sum_i |tau_i qd_i| dt over the 12
driven joints, integrated at the physics rate by the same
:class:`~tulip_gym.robot.physics.PhysicsStepper` (mechanical work, both signs counted, since
the motors cannot recover energy).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from tulip_gym.control.getup import GetUpCommand, GetUpRoutine, StandCriterion, StandTimer, posture_vector
from tulip_gym.control.pid import ServoBank
from tulip_gym.robot import params as P
from tulip_gym.robot.model import SCENE_XML, TulipModel, load_model
from tulip_gym.robot.physics import PhysicsStepper

__all__ = [
    "PRONE_ROOT_QUAT",
    "prone_qpos",
    "GetUpMeasure",
    "measure",
    "reset_prone",
    "GetUpTrace",
    "GetUpSim",
]

N_DRIVEN = len(P.DRIVEN_JOINTS)
N_JOINTS = len(P.JOINT_NAMES)

#: Root orientation of the prone start: +90 deg about y puts the torso front (+x) down and
#: the head (+z) forward along world +x.
PRONE_ROOT_QUAT = np.array([np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0])


def prone_qpos() -> np.ndarray:
    """The 14 joint angles of the prone start (driven from params, passive ankles 0)."""
    return np.concatenate([posture_vector(P.GETUP_PRONE_POSE.value), np.zeros(N_JOINTS - N_DRIVEN)])


def reset_prone(model: mujoco.MjModel, data: mujoco.MjData, robot: TulipModel,
                rng: np.random.Generator, noise: float) -> None:
    """Put the robot in the prone start with reset noise, on the floor (as ``TulipEnv``)."""
    mujoco.mj_resetData(model, data)
    data.qpos[:] = model.qpos0
    adr = robot.root_qpos_adr
    data.qpos[adr + 3 : adr + 7] = PRONE_ROOT_QUAT
    robot.set_qpos(data, prone_qpos() + rng.uniform(-noise, noise, N_JOINTS))
    qvel = np.zeros(model.nv)
    qvel[robot.dof_adr] = rng.uniform(-noise, noise, N_JOINTS)
    data.qvel[:] = qvel
    robot.place_on_floor(data)


@dataclass(frozen=True)
class GetUpMeasure:
    """The quantities of the standing criterion, measured in the simulation."""

    tilt: float  #: torso axis from vertical [rad]
    height: float  #: torso COM height [m]
    sole_tilts: tuple[float, float]  #: each sole's normal from vertical [rad] (left, right)
    sole_forces: tuple[float, float]  #: touch sensor of each sole [N] (left, right)


def measure(robot: TulipModel, data: mujoco.MjData) -> GetUpMeasure:
    """Measure tilt, height and sole state (needs kinematics and sensors up to date)."""
    up = robot.torso_up(data)
    tilts = tuple(
        float(np.arccos(np.clip(data.geom_xmat[robot.sole_geom[s]].reshape(3, 3)[2, 2], -1, 1)))
        for s in P.SIDES
    )
    forces = tuple(float(robot.sensor(data, f"{s}_foot_touch")[0]) for s in P.SIDES)
    return GetUpMeasure(tilt=float(np.arccos(np.clip(up[2], -1.0, 1.0))),
                        height=robot.torso_height(data), sole_tilts=tilts,  # type: ignore[arg-type]
                        sole_forces=forces)  # type: ignore[arg-type]


@dataclass
class GetUpTrace:
    """Samples at the control rate (one row per control step, taken after the step)."""

    t: list[float] = field(default_factory=list)
    q: list[np.ndarray] = field(default_factory=list)  #: 14 joint angles [rad]
    q_set: list[np.ndarray] = field(default_factory=list)  #: 12 setpoints [rad]
    tau: list[np.ndarray] = field(default_factory=list)  #: 12 motor torques [Nm]
    power: list[float] = field(default_factory=list)  #: sum |tau qd| [W]
    state: list[int] = field(default_factory=list)
    height: list[float] = field(default_factory=list)
    tilt: list[float] = field(default_factory=list)
    standing: list[bool] = field(default_factory=list)
    qpos: list[np.ndarray] = field(default_factory=list)  #: full MuJoCo qpos (for rendering)

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v) for k, v in self.__dict__.items()}


class GetUpSim:
    """The routine driving MuJoCo's PID servos, at the environment's control rate."""

    def __init__(self, routine: GetUpRoutine | None = None, *,
                 criterion: StandCriterion | None = None,
                 control_dt: float = P.CONTROL_DT.value,
                 reset_noise_scale: float = 0.01,
                 model_path: str = str(SCENE_XML)) -> None:
        self.model = load_model(model_path)
        self.data = mujoco.MjData(self.model)
        self.robot = TulipModel(self.model)
        self.routine = routine or GetUpRoutine()
        self.servos = ServoBank(self.robot, self.routine.gains[0])
        self.criterion = criterion or StandCriterion()
        self.timer = StandTimer(self.criterion)
        self.frame_skip = int(round(control_dt / self.model.opt.timestep))
        if self.frame_skip < 1 or abs(self.frame_skip * self.model.opt.timestep - control_dt) > 1e-9:
            raise ValueError(f"control_dt {control_dt} must be a whole multiple of the timestep")
        self.control_dt = control_dt
        self.stepper = PhysicsStepper(self.model, self.data, self.robot.actuator_ids,
                                      self.robot.torque_limit, self.frame_skip)
        if reset_noise_scale < 0:
            raise ValueError(f"reset_noise_scale must be >= 0, got {reset_noise_scale}")
        self.noise = reset_noise_scale
        self.energy = 0.0
        self.peak_ratio = 0.0
        self.command: GetUpCommand | None = None

    def reset(self, seed: int | None = None) -> None:
        reset_prone(self.model, self.data, self.robot, np.random.default_rng(seed), self.noise)
        self.servos.reset(self.data)
        self.timer.reset()
        self.energy, self.peak_ratio = 0.0, 0.0
        q = self.robot.qpos(self.data)[:N_DRIVEN]
        self._apply(self.routine.reset(self.data.time, q))
        mujoco.mj_forward(self.model, self.data)

    def _apply(self, cmd: GetUpCommand) -> None:
        self.command = cmd
        self.servos.set_gains(cmd.gains)
        self.robot.set_setpoints(self.data, cmd.q_set, cmd.qd_set)

    def step(self) -> bool:
        """One control step; returns True once the standing hold is complete."""
        q = self.robot.qpos(self.data)[:N_DRIVEN]
        self._apply(self.routine.step(self.data.time, q))
        physics = self.stepper.step()
        if physics.diverged:
            raise RuntimeError(f"the get-up simulation diverged at t = {self.data.time:.3f} s "
                               f"({physics.divergence})")
        self.energy += physics.work
        self.peak_ratio = max(self.peak_ratio, physics.peak_torque_ratio)
        m = measure(self.robot, self.data)
        return self.timer.update(self.data.time, self.criterion.standing(
            m.tilt, m.height, m.sole_tilts, m.sole_forces))

    def run(self, seed: int | None = None, t_max: float = P.GETUP_EPISODE_TIME.value,
            stop_on_success: bool = True, trace: GetUpTrace | None = None) -> dict[str, float]:
        """Reset and run until success (if ``stop_on_success``) or ``t_max``; returns the
        episode metrics, and fills ``trace`` when given."""
        self.reset(seed)
        success = False
        n_steps = int(round(t_max / self.control_dt))
        for _ in range(n_steps):
            done = self.step()
            success = success or done
            if trace is not None:
                self._record(trace)
            if done and stop_on_success:
                break
        return self.metrics(success)

    def _record(self, trace: GetUpTrace) -> None:
        d, r = self.data, self.robot
        assert self.command is not None
        m = measure(r, d)
        tau = r.actuator_torque(d)
        trace.t.append(float(d.time))
        trace.q.append(r.qpos(d))
        trace.q_set.append(self.command.q_set.copy())
        trace.tau.append(tau)
        trace.power.append(float(np.abs(tau * r.qvel(d)[:N_DRIVEN]).sum()))
        trace.state.append(self.command.state)
        trace.height.append(m.height)
        trace.tilt.append(m.tilt)
        trace.standing.append(self.criterion.standing(m.tilt, m.height, m.sole_tilts, m.sole_forces))
        trace.qpos.append(d.qpos.copy())

    def metrics(self, success: bool) -> dict[str, float]:
        stand = self.timer.first_success
        return {
            "success": float(success),
            "time_to_stand": float("nan") if stand is None else stand - self.criterion.hold_time,
            "energy": self.energy,
            "peak_torque_ratio": self.peak_ratio,
            "duration": float(self.data.time),
            "final_state": float(self.routine.state),
        }
