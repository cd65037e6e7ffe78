"""Vector envs: N Tulip envs of one task stepped together on ``mujoco.batch.Batch``.

* :mod:`tulip_gym.vector.physics`: the batched physics (substeps, work, divergence, resets);
* :mod:`tulip_gym.vector.env`: :class:`TulipVectorEnv`, a ``gymnasium.vector.VectorEnv``
  running the single env's kernels over the batch (autoreset SAME_STEP);
* :mod:`tulip_gym.vector.sb3`: :class:`SB3VecEnv`, the adapter to Stable-Baselines3's ``VecEnv``.

The tasks with a batched kernel are registered with Gymnasium's vector entry point::

    envs = gym.make_vec("TulipStand-v0", num_envs=64, vectorization_mode="vector_entry_point",
                        nthread=2, push_force=20.0)

See ``docs/vector.md`` for the design and how the other tasks plug in.
"""

import numpy as np

from tulip_gym.envs.getup import TulipGetUpEnv
from tulip_gym.envs.getup_v1 import TulipGetUpV1Env
from tulip_gym.envs.joystick import TulipJoystickEnv
from tulip_gym.envs.stand import TulipStandEnv
from tulip_gym.envs.walk import TulipWalkEnv
from tulip_gym.vector.env import TulipVectorEnv

__all__ = ["TulipVectorEnv", "TulipStandVectorEnv", "TulipGetUpVectorEnv", "TulipGetUpV1VectorEnv", "TulipWalkVectorEnv",
           "TulipJoystickVectorEnv", "SB3VecEnv"]


class TulipStandVectorEnv(TulipVectorEnv):
    """TulipStand-v0 as a vector env (``gym.make_vec("TulipStand-v0", ...)``)."""

    env_class = TulipStandEnv


class TulipGetUpVectorEnv(TulipVectorEnv):
    """TulipGetUp-v0 as a vector env (``gym.make_vec("TulipGetUp-v0", ...)``): the routine's
    state machine per env, its PID gains per simulation."""

    env_class = TulipGetUpEnv


class TulipGetUpV1VectorEnv(TulipVectorEnv):
    """TulipGetUp-v1 as a vector env (``gym.make_vec("TulipGetUp-v1", ...)``): each env's start
    drawn from its generator, the sensing routine per env."""

    env_class = TulipGetUpV1Env


class TulipWalkVectorEnv(TulipVectorEnv):
    """TulipWalk-v0 as a vector env (``gym.make_vec("TulipWalk-v0", ...)``)."""

    env_class = TulipWalkEnv

    @property
    def command(self) -> np.ndarray:
        """Every env's command (vx, vy, yaw_rate) now, (N, 3) [m/s, m/s, rad/s]."""
        return self.task.command.copy()

    def set_command(self, vx: float | np.ndarray, vy: float | np.ndarray = 0.0, yaw_rate: float | np.ndarray = 0.0,
                    mask: np.ndarray | None = None) -> None:
        """Change the command of the envs of ``mask`` (all if None) from the next step on,
        until their next reset; each entry a number or (N,) per env (validated:
        ``COMMAND_RANGE`` of :mod:`tulip_gym.control.walk`)."""
        n = self.num_envs
        cmd = np.stack([np.broadcast_to(np.asarray(c, dtype=float), (n,)) for c in (vx, vy, yaw_rate)], axis=-1)
        if mask is not None:
            mask = np.asarray(mask, dtype=bool)
            if mask.shape != (n,):
                raise ValueError(f"mask must be ({n},) bools, got shape {mask.shape}")
        self.task.set_command(cmd, mask)


class TulipJoystickVectorEnv(TulipWalkVectorEnv):
    """TulipWalk-v1 as a vector env (``gym.make_vec("TulipWalk-v1", ...)``): a command schedule
    per env."""

    env_class = TulipJoystickEnv


def __getattr__(name: str):
    if name == "SB3VecEnv":  # imports stable_baselines3 only when asked for
        from tulip_gym.vector.sb3 import SB3VecEnv

        return SB3VecEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
