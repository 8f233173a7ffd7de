"""Versioned entry point of the MUTAPP environment, shaped like MPE2's ``simple_spread_v3``."""

from pettingzoo.utils.conversions import parallel_to_aec_wrapper

from stapp_sb3.envs.mutapp import raw_env

__all__ = ["env", "parallel_env", "raw_env"]


def parallel_env(**kwargs):
    """The MUTAPP ``ParallelEnv``; keywords as ``raw_env``."""
    return raw_env(**kwargs)


def env(**kwargs):
    """The AEC version of the environment, through PettingZoo's parallel-to-AEC converter."""
    return parallel_to_aec_wrapper(raw_env(**kwargs))
