"""stapp_sb3: multi-UAV target assignment and path planning (STAPP) with multi-agent RL.

The names below load on first use (PEP 562), so that ``import stapp_sb3`` and the command line's ``--help`` do not
pay for torch and Stable-Baselines3.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from stapp_sb3.lazy_imports import lazy_getattr
from stapp_sb3.version import __version__

if TYPE_CHECKING:
    from stapp_sb3.envs import mutapp_v0
    from stapp_sb3.maddpg import MADDPG, MATD3
    from stapp_sb3.vec import make_vec_env

_LAZY = {
    "MADDPG": "stapp_sb3.maddpg",
    "MATD3": "stapp_sb3.maddpg",
    "make_vec_env": "stapp_sb3.vec",
    "mutapp_v0": "stapp_sb3.envs.mutapp_v0",
}
__all__ = ["MADDPG", "MATD3", "__version__", "make_vec_env", "mutapp_v0"]


__getattr__ = lazy_getattr(__name__, _LAZY)
