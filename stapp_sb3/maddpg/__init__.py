from stapp_sb3.maddpg.buffers import JointReplayBuffer
from stapp_sb3.maddpg.entity import EntityActor, EntityLayout, EntityPolicy
from stapp_sb3.maddpg.maddpg import MADDPG, MATD3
from stapp_sb3.maddpg.policies import MADDPGPolicy, MlpPolicy

__all__ = [
    "MADDPG",
    "MATD3",
    "JointReplayBuffer",
    "MADDPGPolicy",
    "MlpPolicy",
    "EntityActor",
    "EntityLayout",
    "EntityPolicy",
]
