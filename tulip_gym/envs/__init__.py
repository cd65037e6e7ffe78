"""Tulip environments and their Gymnasium registration."""

from gymnasium.envs.registration import register

from tulip_gym.envs.base import TulipEnv

__all__ = ["TulipEnv", "ENV_IDS", "RESIDUAL_ONLY_KWARGS"]

#: Every registered Tulip environment id (tests and tools iterate over this).
ENV_IDS: list[str] = []

#: Constructor arguments that act on the baseline under a residual policy and so have no
#: meaning from scratch (``residual=False``); ``train/ppo.py --from-scratch`` drops them
#: from a config's env_kwargs (saying so) instead of failing.
RESIDUAL_ONLY_KWARGS: frozenset[str] = frozenset({"tempo_range"})


def _register(env_id: str, entry_point: str, **kwargs) -> None:
    """Register a Tulip env. No ``max_episode_steps``: each env truncates its own episodes
    after ``episode_time / control_dt`` steps, so the limit follows its constructor arguments
    (a TimeLimit fixed here would cut a 0.01 s control step's episode at half its time)."""
    register(id=env_id, entry_point=entry_point, kwargs=kwargs)
    ENV_IDS.append(env_id)


_register("TulipStand-v0", "tulip_gym.envs.stand:TulipStandEnv")
_register("TulipGetUp-v0", "tulip_gym.envs.getup:TulipGetUpEnv")
_register("TulipWalk-v0", "tulip_gym.envs.walk:TulipWalkEnv")
