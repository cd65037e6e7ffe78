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


def _register(env_id: str, entry_point: str, max_episode_steps: int, **kwargs) -> None:
    register(id=env_id, entry_point=entry_point, max_episode_steps=max_episode_steps, kwargs=kwargs)
    ENV_IDS.append(env_id)


# 10 s at the default 50 Hz control rate.
_register("TulipStand-v0", "tulip_gym.envs.stand:TulipStandEnv", max_episode_steps=500)
# 20 s (params.GETUP_EPISODE_TIME) at 50 Hz.
_register("TulipGetUp-v0", "tulip_gym.envs.getup:TulipGetUpEnv", max_episode_steps=1000)
# 20 s (params.WALK_EPISODE_TIME) at 50 Hz.
_register("TulipWalk-v0", "tulip_gym.envs.walk:TulipWalkEnv", max_episode_steps=1000)
