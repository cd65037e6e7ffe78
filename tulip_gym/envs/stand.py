"""TulipStand-v0: hold the standing pose, optionally against random pushes.

The baseline is the standing posture ``stand_pose`` held by the PID servos (straight legs
abducted 7 deg so the passive ankles rest at their spring's rest angle with flat soles, arms
down); a zero action keeps it. Reward per step:

* ``alive``    +w_alive while not fallen
* ``height``   w_height * tolerance(torso height, [0.95 h0, inf), margin ``height_margin``)
* ``upright``  w_upright * tolerance(tilt, [0, 0], margin ``upright_margin``)
* ``posture``  -w_posture * mean squared setpoint offset from the stand pose [rad^2]
* ``energy``   -w_energy * sum |tau qd| [W]
* ``action``   -w_action * mean squared action

A fall (torso below ``fall_height`` or tilted past ``fall_tilt``) terminates; the episode is
truncated after ``episode_time`` (10 s). ``info["survived"]`` says whether the robot is still up.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from tulip_gym.envs.base import N_DRIVEN, TulipEnv
from tulip_gym.envs.rewards import tolerance
from tulip_gym.robot import params as P

__all__ = ["TulipStandEnv"]


class TulipStandEnv(TulipEnv):
    """Stand still, optionally against the base env's random pushes (``push_force`` > 0)."""

    def __init__(
        self,
        *,
        w_alive: float = 1.0,
        w_height: float = 1.0,
        w_upright: float = 1.0,
        w_posture: float = 0.5,
        w_energy: float = 0.002,
        w_action: float = 0.05,
        upright_margin: float = math.radians(20),
        height_margin: float = 0.1,
        episode_time: float = P.STAND_EPISODE_TIME.value,
        **kwargs: Any,
    ) -> None:
        self.weights = dict(alive=w_alive, height=w_height, upright=w_upright,
                            posture=w_posture, energy=w_energy, action=w_action)
        self.upright_margin = float(upright_margin)
        self.height_margin = float(height_margin)
        super().__init__(episode_time=episode_time, **kwargs)
        self.stand_height = self._standing_height()
        self._stand_q = self._initial_qpos()[:N_DRIVEN]

    def _standing_height(self) -> float:
        """Torso height at the stand pose on the floor (no noise) [m]."""
        data = self.data
        qpos, qvel = data.qpos.copy(), data.qvel.copy()
        self.robot.set_qpos(data, self._initial_qpos())
        self.robot.place_on_floor(data)
        h = self.robot.torso_height(data)
        data.qpos[:], data.qvel[:] = qpos, qvel
        return h

    def _reward_terms(self, action: np.ndarray) -> dict[str, float]:
        w = self.weights
        h = self.robot.torso_height(self.data)
        offset = self._q_set - self._stand_q
        return {
            "alive": w["alive"] * float(not self.fallen()),
            "height": w["height"] * tolerance(h, (0.95 * self.stand_height, math.inf), margin=self.height_margin),
            "upright": w["upright"] * tolerance(self.tilt(), (0.0, 0.0), margin=self.upright_margin),
            "posture": -w["posture"] * float(offset @ offset) / N_DRIVEN,
            "energy": -w["energy"] * self.power(),
            "action": -w["action"] * float(action @ action) / N_DRIVEN,
        }

    def _step_info(self) -> dict[str, Any]:
        info = super()._step_info()
        info["survived"] = not self.fallen()
        info["pushes"] = self._pushes
        return info

    def _episode_metrics(self) -> dict[str, float]:
        return {"survived": float(not self.fallen()), "pushes": float(self._pushes)}
