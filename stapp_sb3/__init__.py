"""stapp_sb3: multi-UAV target assignment and path planning (STAPP) with multi-agent RL."""

from stapp_sb3.envs import mutapp_v0
from stapp_sb3.maddpg import MADDPG, MATD3
from stapp_sb3.vec import make_vec_env
from stapp_sb3.version import __version__

__all__ = ["MADDPG", "MATD3", "__version__", "make_vec_env", "mutapp_v0"]
