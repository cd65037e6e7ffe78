"""Record a Tulip episode for the rerun viewer (rerun-sdk 0.41).

    from tulip_gym.viz.rerun_log import record_episode
    record_episode(env, policy, "out/stand.rrd", seed=0)      # then:  rerun out/stand.rrd

What the recording holds (timelines ``step`` (control steps) and ``time`` (simulated seconds)):

* ``world/bodies/<body>``: the body's pose per step (Transform3D); below it each geom as a
  static shape (Boxes3D, Ellipsoids3D for spheres/ellipsoids, Capsules3D, Cylinders3D) at its
  fixed pose in the body; collision geoms (group 3) translucent, visual ones (group 2) solid;
* ``world/com`` (+ ``world/com_ground``, its floor projection), ``world/cop`` (centre of
  pressure of the floor contacts: ``sum(f_z p) / sum(f_z)``), ``world/support_polygon`` (convex
  hull of the floor contact points), ``world/contacts`` (contact forces on the robot as arrows,
  ``force_scale`` metres per newton);
* ``world/zmp`` when the env measures one (TulipWalk's ``zmp_world()``: the force-weighted
  ZMP of the loaded feet, eq. 8);
* ``plots/joints/<joint>/angle`` and ``/setpoint`` [rad], ``plots/torques/<joint>`` [Nm],
  ``plots/rewards/<term>`` and ``plots/rewards/total`` as scalar time series.

The default blueprint puts the 3D view on the left and the three plot panels on the right.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from tulip_gym.control import zmp as Z
from tulip_gym.envs.contacts import floor_contacts
from tulip_gym.policy import EpisodeResult, Policy, run_episode
from tulip_gym.robot import params as P

__all__ = ["record_episode", "blueprint"]

VISUAL_GROUP = 2
COLLISION_GROUP = 3



def blueprint():
    """3D view beside joint, torque and reward plots."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="Tulip", origin="world"),
            rrb.Vertical(
                rrb.TimeSeriesView(name="joint angles and setpoints [rad]", origin="plots/joints"),
                rrb.TimeSeriesView(name="joint torques [Nm]", origin="plots/torques"),
                rrb.TimeSeriesView(name="reward terms", origin="plots/rewards"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=False,
    )


def _quat_xyzw(wxyz: np.ndarray) -> list[float]:
    return [float(wxyz[1]), float(wxyz[2]), float(wxyz[3]), float(wxyz[0])]


def _name(model: mujoco.MjModel, kind: mujoco.mjtObj, i: int, prefix: str) -> str:
    import rerun as rr

    return rr.escape_entity_path_part(mujoco.mj_id2name(model, kind, i) or f"{prefix}{i}")


def _log_geoms(rec: Any, model: mujoco.MjModel) -> list[tuple[int, str]]:
    """Log every body's geoms statically; return (body id, entity path) of the bodies to move."""
    import rerun as rr

    bodies: dict[int, str] = {}
    for g in range(model.ngeom):
        b = int(model.geom_bodyid[g])
        if b == 0:  # the world body: the floor plane, drawn by the 3D view's grid
            continue
        path = bodies.setdefault(b, f"world/bodies/{_name(model, mujoco.mjtObj.mjOBJ_BODY, b, 'body')}")
        group = int(model.geom_group[g])
        kind = "collision" if group == COLLISION_GROUP else "visual"
        gpath = f"{path}/{kind}/{_name(model, mujoco.mjtObj.mjOBJ_GEOM, g, 'geom')}"
        rgba = model.geom_rgba[g].copy()
        if kind == "collision":
            rgba[3] = min(rgba[3], 0.35)
        color = (np.clip(rgba, 0, 1) * 255).astype(np.uint8)
        size = model.geom_size[g]
        t = model.geom_type[g]
        rec.log(gpath, rr.Transform3D(translation=model.geom_pos[g], quaternion=_quat_xyzw(model.geom_quat[g])),
                static=True)
        if t == mujoco.mjtGeom.mjGEOM_BOX:
            shape = rr.Boxes3D(half_sizes=[size], colors=[color], fill_mode="solid")
        elif t == mujoco.mjtGeom.mjGEOM_SPHERE:
            shape = rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=[color], fill_mode="solid")
        elif t == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
            shape = rr.Ellipsoids3D(half_sizes=[size], colors=[color], fill_mode="solid")
        elif t == mujoco.mjtGeom.mjGEOM_CAPSULE:  # MuJoCo: centred on z; rerun: from the origin up z
            shape = rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], translations=[[0, 0, -size[1]]],
                                  colors=[color])
        elif t == mujoco.mjtGeom.mjGEOM_CYLINDER:
            shape = rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=[color], fill_mode="solid")
        else:
            raise ValueError(f"rerun_log: geom {gpath} has unsupported type {mujoco.mjtGeom(t).name}")
        rec.log(gpath, shape, static=True)
    return sorted(bodies.items())


def _zmp_state(base: Any) -> dict[str, Any]:
    """``{"zmp": (x, y)}`` from the env's ``zmp_world()`` (``(zmp_xy, normal force,
    margin)``, NaN when unloaded) where it has one and the feet are loaded; else nothing."""
    zmp_world = getattr(base, "zmp_world", None)
    if callable(zmp_world):
        out = zmp_world()
        zmp = np.asarray(out[0] if isinstance(out, tuple) else out, dtype=float)
        if zmp.size in (2, 3) and np.all(np.isfinite(zmp)):
            return {"zmp": zmp}
    return {}


def _as_points(x: Any) -> np.ndarray:
    """(N, 2) or (N, 3) -> (N, 3) on the floor when 2D."""
    a = np.asarray(x, dtype=float)
    a = a.reshape(-1, a.shape[-1])
    return np.hstack([a, np.zeros((len(a), 1))]) if a.shape[1] == 2 else a


def record_episode(env: Any, policy: Policy | None, path: str | Path, seed: int = 0,
                   max_steps: int | None = None, force_scale: float = 0.005,
                   application_id: str = "tulip_gym") -> EpisodeResult:
    """Run one episode (``policy=None``: the baseline) and save it as a rerun recording.

    ``force_scale`` [m/N] sets the drawn length of the contact force arrows. Returns the
    episode's :class:`~tulip_gym.policy.EpisodeResult`.
    """
    import rerun as rr

    if force_scale <= 0:
        raise ValueError(f"force_scale must be positive, got {force_scale}")
    base = env.unwrapped
    model, data, robot = base.model, base.data, base.robot
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    env_id = env.spec.id if env.spec is not None else type(base).__name__
    rec = rr.RecordingStream(application_id, recording_id=f"{env_id}-seed{seed}")
    rec.save(path, default_blueprint=blueprint())
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    bodies = _log_geoms(rec, model)
    series: dict[str, list[float]] = {}
    steps: list[int] = []
    times: list[float] = []

    def scalar(entity: str, value: float) -> None:
        series.setdefault(entity, [np.nan] * (len(steps) - 1)).append(float(value))

    def on_step(env: Any, action: np.ndarray, reward: float, info: dict[str, Any]) -> None:
        k = len(steps)
        steps.append(k)
        times.append(float(data.time))
        rec.set_time("step", sequence=k)
        rec.set_time("time", duration=float(data.time))
        for b, entity in bodies:
            rec.log(entity, rr.Transform3D(translation=data.xpos[b], quaternion=_quat_xyzw(data.xquat[b])))
        com = robot.com(data)
        rec.log("world/com", rr.Points3D([com], radii=0.012, colors=[[255, 200, 0]], labels=["COM"]))
        rec.log("world/com_ground", rr.Points3D([[com[0], com[1], 0.0]], radii=0.008, colors=[[255, 200, 0]]))
        pos, force = floor_contacts(model, data, robot.floor_geom)
        rec.log("world/contacts", rr.Arrows3D(origins=pos, vectors=force * force_scale, colors=[[220, 40, 40]]))
        state = _zmp_state(base)
        fz = np.maximum(force[:, 2], 0.0)  # floor normal forces are >= 0 up to rounding
        cop = Z.cop(pos, fz) if fz.sum() > 0 else None
        if cop is not None:
            rec.log("world/cop", rr.Points3D(_as_points(cop), radii=0.01, colors=[[0, 120, 255]], labels=["COP"]))
        else:
            rec.log("world/cop", rr.Clear(recursive=False))
        polygon = None
        if len(np.unique(pos[:, :2].round(9), axis=0)) >= 3:
            polygon = np.array(Z.convex_hull_xy(pos[:, :2].tolist()))
        if polygon is not None and len(polygon) >= 2:
            ring = _as_points(polygon)
            rec.log("world/support_polygon", rr.LineStrips3D([np.vstack([ring, ring[:1]])], colors=[[0, 180, 0]]))
        else:
            rec.log("world/support_polygon", rr.Clear(recursive=False))
        if state.get("zmp") is not None:
            rec.log("world/zmp", rr.Points3D(_as_points(state["zmp"]), radii=0.01, colors=[[255, 0, 255]],
                                             labels=["ZMP"]))
        q = robot.qpos(data)
        q_set, _ = robot.setpoints(data)
        tau = robot.actuator_torque(data)
        for i, joint in enumerate(P.JOINT_NAMES):
            scalar(f"plots/joints/{joint}/angle", q[i])
        for i, joint in enumerate(P.DRIVEN_JOINTS):
            scalar(f"plots/joints/{joint}/setpoint", q_set[i])
            scalar(f"plots/torques/{joint}", tau[i])
        for key, value in info.items():
            if key.startswith("reward_"):
                scalar(f"plots/rewards/{key[7:]}", value)
        scalar("plots/rewards/total", reward)

    try:
        result = run_episode(env, policy, seed, max_steps=max_steps, on_step=on_step)
        index = [rr.TimeColumn("step", sequence=steps), rr.TimeColumn("time", duration=times)]
        for entity, values in series.items():
            values = values + [np.nan] * (len(steps) - len(values))
            rec.send_columns(entity, indexes=index, columns=rr.Scalars.columns(scalars=values))
    finally:
        rec.flush()
        rec.disconnect()
    return result
