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

A fall (torso below ``fall_height`` or tilted past ``fall_tilt``) terminates; the time limit
truncates. ``info["survived"]`` says whether the robot is still up.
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
    """Stand still; pushes of ``push_force`` N for ``push_duration`` s every ``push_interval`` s."""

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
        push_force: float = 0.0,
        push_interval: tuple[float, float] = (2.0, 4.0),
        push_duration: float = 0.1,
        **kwargs: Any,
    ) -> None:
        if push_force < 0 or push_duration < 0 or not 0 < push_interval[0] <= push_interval[1]:
            raise ValueError(
                f"pushes need force >= 0, duration >= 0 and 0 < interval min <= max; got "
                f"{push_force}, {push_duration}, {push_interval}"
            )
        self.weights = dict(alive=w_alive, height=w_height, upright=w_upright,
                            posture=w_posture, energy=w_energy, action=w_action)
        self.upright_margin = float(upright_margin)
        self.height_margin = float(height_margin)
        self.push_force = float(push_force)
        self.push_interval = (float(push_interval[0]), float(push_interval[1]))
        self.push_duration = float(push_duration)
        self._next_push = np.inf
        self._push_vec = np.zeros(3)
        super().__init__(**kwargs)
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

    def _on_reset(self) -> None:
        self._pushes = 0
        self._next_push = self._draw_push_time() if self.push_force > 0 else np.inf

    def _draw_push_time(self) -> float:
        return self.time + float(self.np_random.uniform(*self.push_interval))

    def _apply_disturbance(self) -> None:
        super()._apply_disturbance()
        if self.time >= self._next_push:
            angle = self.np_random.uniform(0, 2 * np.pi)
            self._push_vec = self.push_force * np.array([np.cos(angle), np.sin(angle), 0.0])
            self._push_until = self.time + self.push_duration
            self._next_push = self._draw_push_time()
            self._pushes += 1
        if self.time < self._push_until:
            self.data.xfrc_applied[self.robot.torso_id, :3] = self._push_vec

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
