"""The 12 native PID servos of a Tulip MuJoCo model: gains and switches at run time.

Each driven joint is a MuJoCo ``pid`` actuator (see :mod:`tulip_gym.control.pid` for the
control law and its relation to the thesis' eq. 2.13). Gains are written into
``MjModel.actuator_biasprm`` / ``gainprm`` at run time (the get-up state machine sets them per
state), each times a per-joint scale (``set_scale``: the episode's domain randomization of
kp and kv, 1 by default), so that the gains a task sets and the randomization compose.
Switching a joint off zeroes its output without touching the other joints or the
gains it will get back; the integral state is frozen meanwhile.
"""

from __future__ import annotations

from typing import Iterable

import mujoco
import numpy as np

from tulip_gym.control.pid import PidGains
from tulip_gym.robot.model import TulipModel

__all__ = ["ServoBank"]


class ServoBank:
    """The 12 native PID servos of one MuJoCo model: gains and on/off switches by name."""

    def __init__(self, robot: TulipModel, gains: PidGains | None = None) -> None:
        self.robot = robot
        self._names = list(robot.driven_names)
        self._on = np.ones(len(self._names), dtype=bool)
        self._gains = gains or PidGains.stand()
        n = len(self._names)
        self._kp_scale, self._kv_scale = np.ones(n), np.ones(n)
        self._write()

    @property
    def gains(self) -> PidGains:
        return self._gains

    @property
    def enabled(self) -> dict[str, bool]:
        return dict(zip(self._names, self._on.tolist()))

    def set_gains(self, gains: PidGains) -> None:
        self._gains = gains
        self._write()

    def set_scale(self, kp_scale: np.ndarray, kv_scale: np.ndarray) -> None:
        """Scale kp and kv of every joint ((12,) each, thesis order) on top of the gains set,
        now and for every later ``set_gains``, until the next ``set_scale``."""
        self._kp_scale = np.asarray(kp_scale, dtype=float).copy()
        self._kv_scale = np.asarray(kv_scale, dtype=float).copy()
        self._write()

    def set_joint_gains(self, name: str, kp: float, ki: float, kv: float) -> None:
        i = self._index(name)
        g = self._gains
        kps, kis, kvs = g.kp.copy(), g.ki.copy(), g.kv.copy()
        kps[i], kis[i], kvs[i] = kp, ki, kv
        self.set_gains(PidGains(kps, kis, kvs))

    def enable(self, names: str | Iterable[str], on: bool = True) -> None:
        """Switch joints' servos on or off (the thesis' ``on`` vector) without resetting them."""
        for name in [names] if isinstance(names, str) else names:
            self._on[self._index(name)] = on
        self._write()

    def reset(self, data: mujoco.MjData) -> None:
        """Zero the integral states (start of an episode)."""
        m = self.robot.model
        for aid in self.robot.actuator_ids:
            adr, num = m.actuator_actadr[aid], m.actuator_actnum[aid]
            if num:
                data.act[adr : adr + num] = 0.0

    def _index(self, name: str) -> int:
        try:
            return self._names.index(name)
        except ValueError:
            raise KeyError(f"no driven joint {name!r}; driven joints are {self._names}") from None

    def _write(self) -> None:
        m = self.robot.model
        on = self._on.astype(float)
        ids = self.robot.actuator_ids
        m.actuator_biasprm[ids, 1] = -(self._gains.kp * self._kp_scale) * on
        m.actuator_biasprm[ids, 2] = -(self._gains.kv * self._kv_scale) * on
        m.actuator_gainprm[ids, 0] = self._gains.ki * on
