"""Tulip environments and their Gymnasium registration."""

from gymnasium.envs.registration import register

from tulip_gym.envs.base import TulipEnv

__all__ = ["TulipEnv", "ENV_IDS", "VECTOR_ENV_IDS", "RESIDUAL_ONLY_KWARGS"]

#: Every registered Tulip environment id (tests and tools iterate over this).
ENV_IDS: list[str] = []

#: Constructor arguments that act on the baseline under a residual policy and so have no
#: meaning from scratch (``residual=False``); ``train/ppo.py --from-scratch`` drops them
#: from a config's env_kwargs (saying so) instead of failing.
RESIDUAL_ONLY_KWARGS: frozenset[str] = frozenset({"tempo_range", "command_offset"})


#: The registered ids that also have a vector env (``gym.make_vec(id, num_envs=N,
#: vectorization_mode="vector_entry_point")``: :mod:`tulip_gym.vector`).
VECTOR_ENV_IDS: list[str] = []


def _register(env_id: str, entry_point: str, vector_entry_point: str | None = None, **kwargs) -> None:
    """Register a Tulip env. No ``max_episode_steps``: each env truncates its own episodes
    after ``episode_time / control_dt`` steps, so the limit follows its constructor arguments
    (a TimeLimit fixed here would cut a 0.01 s control step's episode at half its time)."""
    register(id=env_id, entry_point=entry_point, vector_entry_point=vector_entry_point, kwargs=kwargs)
    ENV_IDS.append(env_id)
    if vector_entry_point is not None:
        VECTOR_ENV_IDS.append(env_id)


_register("TulipStand-v0", "tulip_gym.envs.stand:TulipStandEnv",
          vector_entry_point="tulip_gym.vector:TulipStandVectorEnv")
_register("TulipGetUp-v0", "tulip_gym.envs.getup:TulipGetUpEnv",
          vector_entry_point="tulip_gym.vector:TulipGetUpVectorEnv")
_register("TulipGetUp-v1", "tulip_gym.envs.getup_v1:TulipGetUpV1Env",
          vector_entry_point="tulip_gym.vector:TulipGetUpV1VectorEnv")
_register("TulipWalk-v0", "tulip_gym.envs.walk:TulipWalkEnv",
          vector_entry_point="tulip_gym.vector:TulipWalkVectorEnv")
_register("TulipWalk-v1", "tulip_gym.envs.joystick:TulipJoystickEnv",
          vector_entry_point="tulip_gym.vector:TulipJoystickVectorEnv")
