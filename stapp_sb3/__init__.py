"""stapp_sb3: multi-UAV target assignment and path planning (STAPP) with multi-agent RL."""

from stapp_sb3.envs import mutapp_v0
from stapp_sb3.version import __version__

__all__ = ["__version__", "mutapp_v0"]
