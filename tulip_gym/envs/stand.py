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

The task's math is :class:`StandTask`, array functions over a leading batch axis, shared by
this single env (a batch of one) and the vector env (``gym.make_vec("TulipStand-v0", ...)``,
:mod:`tulip_gym.vector`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tulip_gym.envs.base import N_DRIVEN, TulipEnv
from tulip_gym.envs.config import TaskConfig, scaled_terms, split_config
from tulip_gym.envs.kernels import BatchedTask, EnvCore, Frame, TulipKernel
from tulip_gym.envs.rewards import Tolerance
from tulip_gym.robot import params as P

__all__ = ["TulipStandEnv", "StandConfig", "StandTask"]


@dataclass(frozen=True)
class StandConfig(TaskConfig):
    """TulipStand-v0's task settings (defaults here only; see the module doc)."""

    episode_time: float = P.STAND_EPISODE_TIME.value
    reward_scales: dict[str, float] = field(default_factory=lambda: dict(
        alive=1.0, height=1.0, upright=1.0, posture=0.5, energy=0.002, action=0.05))
    upright_margin: float = math.radians(20)  #: [rad] tilt where ``upright`` is 0.1
    height_margin: float = 0.1  #: [m] below the band where ``height`` is 0.1
    height_fraction: float = 0.95  #: the band starts at this fraction of the standing height


class StandTask(BatchedTask):
    """TulipStand-v0's task as array functions over a leading batch axis: the single env
    calls them with a batch of one, the vector env (:mod:`tulip_gym.vector`) with N.

    Stand keeps no task state of its own (the base :class:`~tulip_gym.envs.kernels.EnvCore`
    holds all it reads): :class:`~tulip_gym.envs.kernels.BatchedTask`'s defaults serve its
    reset, task action, state update and observation parts (none)."""

    def __init__(self, config: StandConfig, kernel: TulipKernel, stand_q: np.ndarray, stand_height: float) -> None:
        self.config = config
        self.kernel = kernel
        self.stand_q = np.asarray(stand_q, dtype=float)  # (12,) the standing pose's setpoints
        self.stand_height = float(stand_height)
        self.term_names = list(config.reward_scales)
        self._height = Tolerance((config.height_fraction * self.stand_height, math.inf), margin=config.height_margin)
        # tolerance(tilt, [0, 0]); a tilt is >= 0, so the band's lower side never acts
        self._upright = Tolerance((-math.inf, 0.0), margin=config.upright_margin)
        self._ref: tuple[np.ndarray, np.ndarray] | None = None
        missing = [n for n in self.term_names if not hasattr(self, f"_term_{n}")]
        if missing:
            raise NotImplementedError(f"StandTask has no reward term {missing}")

    def reference(self, frame: Frame, core: EnvCore) -> tuple[np.ndarray, np.ndarray]:
        """(q_ref, qd_ref), (B, 12): hold the standing pose (the same read-only arrays every
        step: the kernels never write into their inputs)."""
        batch = core.q_ref.shape[0]
        if self._ref is None or self._ref[0].shape[0] != batch:
            q, qd = np.broadcast_to(self.stand_q, (batch, N_DRIVEN)), np.zeros((batch, N_DRIVEN))
            qd.flags.writeable = False
            self._ref = (q, qd)
        return self._ref

    def evaluate(self, frame: Frame, core: EnvCore) -> tuple[dict[str, np.ndarray], np.ndarray, dict[str, np.ndarray]]:
        """The step's scaled reward terms, termination and info (reward terms first, then the
        base entries, then ``survived`` and ``pushes``), each (B,)."""
        k = self.kernel
        tilt = k.tilt(frame)
        fallen = k.fallen(frame, core, tilt)
        scales = self.config.reward_scales
        terms = scaled_terms(self, self.term_names, scales, len(fallen), frame, core, fallen, tilt)
        info = {f"reward_{n}": v for n, v in terms.items()}
        info.update(k.step_info(frame, core, fallen, tilt))
        info["survived"] = ~fallen
        info["pushes"] = core.push.count
        return terms, fallen, info

    def episode_metrics(self, frame: Frame, core: EnvCore) -> dict[str, np.ndarray]:
        """The task's episode metrics, (B,) each: ``survived`` and ``pushes``."""
        fallen = self.kernel.fallen(frame, core)
        return {"survived": np.where(fallen, 0.0, 1.0), "pushes": 1.0 * core.push.count}

    # ------------------------------------------------------------------ reward terms (unscaled)
    # each (frame, core, fallen, tilt) -> (B,); fallen and tilt are the step's, computed once
    def _term_alive(self, frame: Frame, core: EnvCore, fallen: np.ndarray, tilt: np.ndarray) -> np.ndarray:
        return np.where(fallen, 0.0, 1.0)

    def _term_height(self, frame: Frame, core: EnvCore, fallen: np.ndarray, tilt: np.ndarray) -> np.ndarray:
        return self._height(self.kernel.torso_height(frame))

    def _term_upright(self, frame: Frame, core: EnvCore, fallen: np.ndarray, tilt: np.ndarray) -> np.ndarray:
        return self._upright(tilt)

    def _term_posture(self, frame: Frame, core: EnvCore, fallen: np.ndarray, tilt: np.ndarray) -> np.ndarray:
        offset = core.q_set - self.stand_q
        return -np.vecdot(offset, offset) / N_DRIVEN

    def _term_energy(self, frame: Frame, core: EnvCore, fallen: np.ndarray, tilt: np.ndarray) -> np.ndarray:
        return -core.power

    def _term_action(self, frame: Frame, core: EnvCore, fallen: np.ndarray, tilt: np.ndarray) -> np.ndarray:
        a = core.last_action
        return -np.vecdot(a, a) / N_DRIVEN


class TulipStandEnv(TulipEnv):
    """Stand still, optionally against the base env's random pushes (``push_force`` > 0).

    ``config``: a :class:`StandConfig`; keywords ``w_<term>`` and config field names override
    it, the rest go to :class:`~tulip_gym.envs.base.TulipEnv`. The task's math is
    :class:`StandTask` (``self.task``), over this env as a batch of one."""

    def __init__(self, *, config: StandConfig | None = None, **kwargs: Any) -> None:
        self.config, kwargs = split_config(StandConfig(), config, kwargs)
        super().__init__(**kwargs)

    def _on_model_loaded(self) -> None:
        self.stand_height = self._standing_height()
        self._stand_q = self._initial_qpos()[:N_DRIVEN]

    def make_task(self, batch: int = 1) -> StandTask:
        return StandTask(self.config, self.kernel, self._stand_q, self.stand_height)

    def _standing_height(self) -> float:
        """Torso height at the stand pose on the floor (no noise) [m]."""
        data = self.data
        qpos, qvel = data.qpos.copy(), data.qvel.copy()
        self.robot.set_qpos(data, self._initial_qpos())
        self.robot.place_on_floor(data)
        h = self.robot.torso_height(data)
        data.qpos[:], data.qvel[:] = qpos, qvel
        return h
