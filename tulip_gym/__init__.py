"""tulip_gym: Gymnasium environments for the Tulip humanoid (Daemen 2008).

``import tulip_gym`` registers the environments, e.g. ``gymnasium.make("TulipStand-v0")``.
"""

from tulip_gym.envs import ENV_IDS  # noqa: F401  (registers the environments)

__version__ = "0.1.0"
