"""TulipStand-v0: hold the standing pose, optionally against random pushes.

The baseline is the standing posture ``stand_pose`` held by the PID servos (straight legs
abducted 7 deg so the passive ankles rest at their spring's rest angle with flat soles, arms
down); a zero action keeps it. Reward per step, ``scale x term`` (:class:`StandConfig`):

* ``alive``    1 while not fallen
* ``height``   tolerance(torso height, [height_fraction h0, inf), margin ``height_margin``)
* ``upright``  tolerance(tilt, [0, 0], margin ``upright_margin``)
* ``posture``  - mean squared setpoint offset from the stand pose [rad^2]
* ``energy``   - mean sum |tau qd| over the step [W]
* ``action``   - mean squared action

A fall (torso below ``fall_height`` or tilted past ``fall_tilt``) terminates; the episode is
truncated after ``episode_time`` (10 s). ``info["survived"]`` says whether the robot is still up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tulip_gym.envs.base import N_DRIVEN, TulipEnv
from tulip_gym.envs.config import TaskConfig, split_config
from tulip_gym.envs.rewards import tolerance
from tulip_gym.robot import params as P

__all__ = ["TulipStandEnv", "StandConfig"]


@dataclass(frozen=True)
class StandConfig(TaskConfig):
    """TulipStand-v0's task settings (defaults here only; see the module doc)."""

    episode_time: float = P.STAND_EPISODE_TIME.value
    reward_scales: dict[str, float] = field(default_factory=lambda: dict(
        alive=1.0, height=1.0, upright=1.0, posture=0.5, energy=0.002, action=0.05))
    upright_margin: float = math.radians(20)  #: [rad] tilt where ``upright`` is 0.1
    height_margin: float = 0.1  #: [m] below the band where ``height`` is 0.1
    height_fraction: float = 0.95  #: the band starts at this fraction of the standing height


class TulipStandEnv(TulipEnv):
    """Stand still, optionally against the base env's random pushes (``push_force`` > 0).

    ``config``: a :class:`StandConfig`; keywords ``w_<term>`` and config field names override
    it, the rest go to :class:`~tulip_gym.envs.base.TulipEnv`."""

    def __init__(self, *, config: StandConfig | None = None, **kwargs: Any) -> None:
        self.config, kwargs = split_config(StandConfig(), config, kwargs)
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

    # ------------------------------------------------------------------ reward terms
    def _reward_alive(self) -> float:
        return float(not self.fallen())

    def _reward_height(self) -> float:
        c = self.config
        return tolerance(self.robot.torso_height(self.data), (c.height_fraction * self.stand_height, math.inf),
                         margin=c.height_margin)

    def _reward_upright(self) -> float:
        return tolerance(self.tilt(), (0.0, 0.0), margin=self.config.upright_margin)

    def _reward_posture(self) -> float:
        offset = self._q_set - self._stand_q
        return -float(offset @ offset) / N_DRIVEN

    def _reward_energy(self) -> float:
        return -self.power()

    def _reward_action(self) -> float:
        a = self._last_action
        return -float(a @ a) / N_DRIVEN

    def _step_info(self) -> dict[str, Any]:
        info = super()._step_info()
        info["survived"] = not self.fallen()
        info["pushes"] = self._pushes
        return info

    def _episode_metrics(self) -> dict[str, float]:
        return {"survived": float(not self.fallen()), "pushes": float(self._pushes)}
