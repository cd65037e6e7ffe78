"""Compare the native MuJoCo PID servo with the thesis' PID (eq. 2.13) on one Tulip joint.

The robot hangs with its torso fixed in the air (free joint removed) and one joint follows
a jerk-limited sine setpoint. Run A drives that joint with MuJoCo's ``pid`` actuator (what
the environments use); run B switches that servo off and applies the torque of
:class:`~tulip_gym.control.pid.ThesisPid` through ``qfrc_applied``, computed in Python at
every physics step: the plain reference. Both clip at the same torque limit. The
difference is the derivative: the thesis filters the derivative of K e (tameness beta),
the native servo uses the unfiltered velocity error. As beta -> 0 the two must agree.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from tulip_gym.control.pid import PidGains, ThesisPid
from tulip_gym.robot import params as P
from tulip_gym.robot.model import SCENE_XML

__all__ = ["PidComparison", "compare_with_reference"]


@dataclass(frozen=True)
class PidComparison:
    joint: str
    beta: float
    max_angle_diff: float  # rad
    rms_angle_diff: float  # rad
    max_torque_diff: float  # Nm
    rms_tracking_error: float  # rad, native servo vs setpoint


def _hanging_model() -> mujoco.MjModel:
    spec = mujoco.MjSpec.from_file(str(SCENE_XML))
    torso = spec.body("torso")
    for j in list(torso.joints):
        spec.delete(j)
    torso.pos = [0, 0, 1.0]
    for key in list(spec.keys):  # the keyframes hold the free joint's qpos
        spec.delete(key)
    return spec.compile()


def compare_with_reference(
    joint: str = "left_knee", beta: float = P.PID_TAMENESS.value, duration: float = 3.0,
    amplitude: float = 0.6, period: float = 1.5,
) -> PidComparison:
    """Track q_set(t) = amplitude (1 - cos(2 pi t / period)) / 2 on ``joint`` both ways."""
    if joint not in P.DRIVEN_JOINTS:
        raise KeyError(f"no driven joint {joint!r}; driven joints are {P.DRIVEN_JOINTS}")
    model = _hanging_model()
    idx = P.DRIVEN_JOINTS.index(joint)
    jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint)
    aid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, joint)
    qadr, dadr = model.jnt_qposadr[jid], model.jnt_dofadr[jid]
    cadr = model.actuator_ctrladr[aid]
    gains = PidGains.stand()
    kp, ki, kv = gains.kp[idx], gains.ki[idx], gains.kv[idx]
    limit = P.TORQUE_LIMIT.value[joint]
    steps = int(round(duration / model.opt.timestep))
    dt = model.opt.timestep

    def setpoint(t: float) -> tuple[float, float]:
        w = 2 * np.pi / period
        return amplitude * (1 - np.cos(w * t)) / 2, amplitude * w * np.sin(w * t) / 2

    def run(native: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        data = mujoco.MjData(model)
        # Every other driven joint holds zero with its native servo (gains from the MJCF).
        m = model
        ref = ThesisPid(kp, ki, kv, beta=beta, limit=limit)
        m.actuator_biasprm[aid, 1:3] = (-kp, -kv) if native else (0.0, 0.0)
        m.actuator_gainprm[aid, 0] = ki if native else 0.0
        q, tau, qs = np.zeros(steps), np.zeros(steps), np.zeros(steps)
        for k in range(steps):
            q_set, qd_set = setpoint(data.time)
            data.ctrl[cadr], data.ctrl[cadr + 1] = q_set, qd_set
            if not native:
                data.qfrc_applied[dadr] = ref(np.array([q_set - data.qpos[qadr]]), dt)[0]
            mujoco.mj_step(m, data)
            q[k], qs[k] = data.qpos[qadr], q_set
            tau[k] = data.actuator_force[aid] if native else data.qfrc_applied[dadr]
        return q, tau, qs

    qa, ta, qs = run(native=True)
    qb, tb, _ = run(native=False)
    return PidComparison(
        joint=joint, beta=beta,
        max_angle_diff=float(np.max(np.abs(qa - qb))),
        rms_angle_diff=float(np.sqrt(np.mean((qa - qb) ** 2))),
        max_torque_diff=float(np.max(np.abs(ta - tb))),
        rms_tracking_error=float(np.sqrt(np.mean((qa - qs) ** 2))),
    )
