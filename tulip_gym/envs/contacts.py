"""Reading the floor contacts and the soles of a Tulip MuJoCo model (the one contact reader).

The geometry itself (COP, sole corners, hulls, margins) is plain math in
:mod:`tulip_gym.control.zmp`; this module only takes it out of ``MjData``.
"""

from __future__ import annotations

from collections.abc import Iterable

import mujoco
import numpy as np

from tulip_gym.control import zmp as Z

__all__ = ["floor_contacts", "contact_cop", "sole_corners_world"]


def floor_contacts(model: mujoco.MjModel, data: mujoco.MjData, floor_geom: int,
                   geoms: Iterable[int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Positions (N, 3) and world forces on the robot (N, 3) [N] of the floor contacts
    (of ``geoms`` only, when given).

    ``mj_contactForce`` gives the force in the contact frame (rows of ``contact.frame``: normal
    from geom1 to geom2, two tangents), acting on geom2; it is flipped when the robot is geom1.
    """
    keep = None if geoms is None else {int(g) for g in geoms}
    pos, force = [], []
    f6 = np.zeros(6)
    for i in range(data.ncon):
        c = data.contact[i]
        if floor_geom not in (c.geom1, c.geom2):
            continue
        other = c.geom1 if c.geom2 == floor_geom else c.geom2
        if keep is not None and int(other) not in keep:
            continue
        mujoco.mj_contactForce(model, data, i, f6)
        f = c.frame.reshape(3, 3).T @ f6[:3]
        pos.append(c.pos.copy())
        force.append(f if c.geom2 != floor_geom else -f)
    return np.array(pos).reshape(-1, 3), np.array(force).reshape(-1, 3)


def contact_cop(model: mujoco.MjModel, data: mujoco.MjData, geoms: Iterable[int],
                floor_geom: int) -> tuple[np.ndarray, float]:
    """World COP (x, y, z) and total normal force of the contacts between ``geoms`` and the
    (horizontal) floor; ``(nan, 0)`` when there is none."""
    pos, force = floor_contacts(model, data, floor_geom, geoms)
    fz = np.maximum(force[:, 2], 0.0)  # normal forces on a floor plane are >= 0 up to rounding
    if fz.sum() <= 0:
        return np.full(3, np.nan), 0.0
    return Z.cop(pos, fz), float(fz.sum())


def sole_corners_world(model: mujoco.MjModel, data: mujoco.MjData, geom: int) -> np.ndarray:
    """World corners (x, y) of a box sole geom, (4, 2) (:func:`tulip_gym.control.zmp.sole_corners_xy`)."""
    return Z.sole_corners_xy(data.geom_xpos[geom], data.geom_xmat[geom], model.geom_size[geom])
