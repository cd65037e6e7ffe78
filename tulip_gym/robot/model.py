"""Load Tulip's MJCF and look everything up by name.

:class:`TulipModel` turns names into the indices MuJoCo uses (qpos/qvel addresses, control
addresses, sensor slices), once, so that nothing above this module hard-codes an index.
Joint vectors it returns are always in the thesis order :data:`~tulip_gym.robot.params.JOINT_NAMES`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from tulip_gym.robot import params as P
from tulip_gym.robot.mjcf import ROBOT_XML, SCENE_XML

__all__ = ["TulipModel", "load_model", "ROBOT_XML", "SCENE_XML"]

#: Sensor names defined in the MJCF, for discovery (``TulipModel.sensor(data, name)``).
SENSORS: tuple[str, ...] = (
    "torso_quat", "torso_gyro", "torso_accel", "torso_vel",
    "left_ankle_force", "left_ankle_torque", "left_foot_touch",
    "right_ankle_force", "right_ankle_torque", "right_foot_touch",
    "robot_com", "robot_com_vel",
)


def load_model(path: str | Path = SCENE_XML) -> mujoco.MjModel:
    """Compile the scene (robot + floor) or any MJCF file; a missing file names its path."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"Tulip model file not found: {path}")
    return mujoco.MjModel.from_xml_path(str(path))


def geom_reach(kind: int, axis_in_geom: np.ndarray, size: np.ndarray) -> np.ndarray:
    """How far geoms reach from their centres along a world axis: ``axis_in_geom`` (..., k, 3)
    that axis in each geom's frame (a row of its rotation), ``size`` (k, 3) their sizes, for
    geoms of one ``kind`` (sphere, box, ellipsoid): r, sum |a_i| s_i, |a * s|."""
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return np.broadcast_to(size[:, 0], axis_in_geom.shape[:-1])
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return np.vecdot(np.abs(axis_in_geom), size)
    return np.sqrt(((axis_in_geom * size) ** 2).sum(-1))  # ellipsoid


@dataclass(frozen=True)
class _Sensor:
    adr: int
    dim: int


class TulipModel:
    """Name-to-index maps for one compiled Tulip model, plus readers for joint-space state."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.joint_names = P.JOINT_NAMES
        self.driven_names = P.DRIVEN_JOINTS
        self.passive_names = P.PASSIVE_JOINTS
        jid = [self._id(mujoco.mjtObj.mjOBJ_JOINT, n) for n in self.joint_names]
        self.joint_ids = np.array(jid)
        self.qpos_adr = model.jnt_qposadr[self.joint_ids].copy()
        self.dof_adr = model.jnt_dofadr[self.joint_ids].copy()
        self.actuator_ids = np.array(
            [self._id(mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in self.driven_names]
        )
        for aid, name in zip(self.actuator_ids, self.driven_names):
            target = model.actuator_trnid[aid, 0]
            if model.joint(target).name != name:
                raise ValueError(f"actuator {name!r} drives joint {model.joint(target).name!r}")
        for name in self.passive_names:
            jnt = self._id(mujoco.mjtObj.mjOBJ_JOINT, name)
            if np.any(model.actuator_trnid[:, 0] == jnt):
                raise ValueError(f"passive joint {name!r} has an actuator")
        # With the pid actuator's default input "pos vel", each actuator reads two controls.
        self.ctrl_pos_adr = model.actuator_ctrladr[self.actuator_ids].copy()
        if np.any(model.actuator_ctrlnum[self.actuator_ids] != 2):
            raise ValueError("every driven actuator must be a pid with inputs 'pos vel'")
        self.ctrl_vel_adr = self.ctrl_pos_adr + 1
        self.torque_limit = np.array([P.TORQUE_LIMIT.value[n] for n in self.driven_names])
        root = self._id(mujoco.mjtObj.mjOBJ_JOINT, "root")
        self.root_qpos_adr = int(model.jnt_qposadr[root])
        self.root_dof_adr = int(model.jnt_dofadr[root])
        self.torso_id = self._id(mujoco.mjtObj.mjOBJ_BODY, "torso")
        self.imu_site = self._id(mujoco.mjtObj.mjOBJ_SITE, "imu")
        self.foot_body = {s: self._id(mujoco.mjtObj.mjOBJ_BODY, f"{s}_foot") for s in P.SIDES}
        self.sole_geom = {s: self._id(mujoco.mjtObj.mjOBJ_GEOM, f"{s}_sole") for s in P.SIDES}
        self.ankle_site = {s: self._id(mujoco.mjtObj.mjOBJ_SITE, f"{s}_ankle") for s in P.SIDES}
        self.floor_geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self._sensors = {
            n: _Sensor(int(model.sensor_adr[i]), int(model.sensor_dim[i]))
            for n in SENSORS
            for i in [self._id(mujoco.mjtObj.mjOBJ_SENSOR, n)]
        }
        self.collision_geoms = np.array(
            [g for g in range(model.ngeom) if model.geom_contype[g] and g != self.floor_geom]
        )
        kinds = tuple(int(k) for k in (mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_BOX,
                                       mujoco.mjtGeom.mjGEOM_ELLIPSOID))
        bad = [int(model.geom_type[g]) for g in self.collision_geoms if int(model.geom_type[g]) not in kinds]
        if bad:
            raise ValueError(f"lowest_point: unsupported collision geom types {sorted(set(bad))}")
        #: collision geoms by type: (type, geom ids, their sizes), for lowest_points
        self.collision_groups = [
            (kind, ids, model.geom_size[ids].copy())
            for kind in kinds
            for ids in [self.collision_geoms[model.geom_type[self.collision_geoms] == kind]]
            if ids.size
        ]
        # Joint ranges in thesis order; unlimited joints get (-inf, inf).
        lim = model.jnt_limited[self.joint_ids].astype(bool)
        rng = model.jnt_range[self.joint_ids].copy()
        rng[~lim] = (-np.inf, np.inf)
        self.joint_range = rng

    def _id(self, kind: mujoco.mjtObj, name: str) -> int:
        i = mujoco.mj_name2id(self.model, kind, name)
        if i < 0:
            raise KeyError(f"Tulip model has no {kind.name[6:].lower()} named {name!r}")
        return i

    # -- joint space ------------------------------------------------------------------
    def qpos(self, data: mujoco.MjData) -> np.ndarray:
        """The 14 joint angles in thesis order [rad]."""
        return data.qpos[self.qpos_adr].copy()

    def qvel(self, data: mujoco.MjData) -> np.ndarray:
        """The 14 joint speeds in thesis order [rad/s]."""
        return data.qvel[self.dof_adr].copy()

    def set_qpos(self, data: mujoco.MjData, q: np.ndarray) -> None:
        data.qpos[self.qpos_adr] = q

    def actuator_torque(self, data: mujoco.MjData) -> np.ndarray:
        """The 12 driven joints' motor torques after the torque limit [Nm]."""
        return data.actuator_force[self.actuator_ids].copy()

    def passive_torque(self, data: mujoco.MjData) -> np.ndarray:
        """Spring + damper torque on the two passive ankles [Nm]."""
        return data.qfrc_passive[self.dof_adr[len(self.driven_names):]].copy()

    def set_setpoints(self, data: mujoco.MjData, q_set: np.ndarray, qd_set: np.ndarray) -> None:
        """Write the 12 driven joints' position and velocity setpoints into ``data.ctrl``."""
        data.ctrl[self.ctrl_pos_adr] = q_set
        data.ctrl[self.ctrl_vel_adr] = qd_set

    def setpoints(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        return data.ctrl[self.ctrl_pos_adr].copy(), data.ctrl[self.ctrl_vel_adr].copy()

    # -- sensors and bodies ------------------------------------------------------------
    def sensor(self, data: mujoco.MjData, name: str) -> np.ndarray:
        s = self._sensor_entry(name)
        return data.sensordata[s.adr : s.adr + s.dim].copy()

    def sensor_slice(self, name: str) -> slice:
        """Where sensor ``name`` lies in ``data.sensordata`` (for code that reads many per step)."""
        s = self._sensor_entry(name)
        return slice(s.adr, s.adr + s.dim)

    def _sensor_entry(self, name: str) -> _Sensor:
        try:
            return self._sensors[name]
        except KeyError:
            raise KeyError(f"no sensor {name!r}; sensors are {sorted(self._sensors)}") from None

    def torso_height(self, data: mujoco.MjData) -> float:
        """Height of the torso COM above the floor [m]."""
        return float(data.site_xpos[self.imu_site, 2])

    def torso_up(self, data: mujoco.MjData) -> np.ndarray:
        """The torso's z axis in world coordinates (1 in z when upright)."""
        return data.site_xmat[self.imu_site].reshape(3, 3)[:, 2].copy()

    def com(self, data: mujoco.MjData) -> np.ndarray:
        """Whole-robot centre of mass [m] (the torso's subtree = the robot)."""
        return data.subtree_com[self.torso_id].copy()

    def com_vel(self, data: mujoco.MjData) -> np.ndarray:
        """Whole-robot COM linear velocity [m/s]: the ``robot_com_vel`` sensor (subtreelinvel
        of the torso), computed with every ``mj_step``/``mj_forward`` of the state."""
        return self.sensor(data, "robot_com_vel")

    def lowest_point(self, data: mujoco.MjData) -> float:
        """Lowest z of any collision geom (sphere, box, ellipsoid) at the current pose [m]."""
        return float(self.lowest_points(data.geom_xpos[None], data.geom_xmat[None])[0])

    def lowest_points(self, geom_xpos: np.ndarray, geom_xmat: np.ndarray) -> np.ndarray:
        """:meth:`lowest_point` of a batch of poses: ``geom_xpos`` (B, ngeom, 3) and
        ``geom_xmat`` (B, ngeom, 9) in, (B,) out (array operations only)."""
        low = np.full(geom_xpos.shape[0], np.inf)
        for kind, ids, size in self.collision_groups:
            z = np.take(geom_xpos[:, :, 2], ids, axis=1)  # (B, k)
            r2 = np.take(geom_xmat, ids, axis=1)[:, :, 6:9]  # row 2 of each geom's rotation
            low = np.minimum(low, (z - geom_reach(kind, r2, size)).min(-1))
        return low

    def place_on_floor(self, data: mujoco.MjData, clearance: float = 0.0) -> None:
        """Shift the root vertically so the lowest collision point is ``clearance`` above z=0."""
        mujoco.mj_kinematics(self.model, data)
        data.qpos[self.root_qpos_adr + 2] -= self.lowest_point(data) - clearance
        mujoco.mj_kinematics(self.model, data)
