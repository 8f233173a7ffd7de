"""The algorithm a ``TrainConfig`` describes: its class, every constructor keyword explicit, and the model built
on a VecEnv with its ``ModelRecord``."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
from stable_baselines3 import DDPG, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.vec_env import VecEnv

from stapp_sb3.model_record import ModelRecord
from stapp_sb3.training.config import POLICIES, TrainConfig


def algorithm_class(algo: str) -> type[BaseAlgorithm]:
    if algo == "td3":
        return TD3
    if algo == "ddpg":
        return DDPG
    from stapp_sb3.maddpg import MADDPG, MATD3

    return {"maddpg": MADDPG, "matd3": MATD3}[algo]


# Hyperparameters a resumed run takes from its (possibly overridden) config rather than from the checkpoint; the
# others fix the networks' or the replay buffer's shape.
RESUMABLE = (
    "learning_rate",
    "critic_learning_rate",
    "learning_starts",
    "batch_size",
    "tau",
    "gamma",
    "train_freq",
    "gradient_steps",
    "action_noise",
    "policy_delay",
    "target_policy_noise",
    "target_noise_clip",
    "policy_gradient",
    "max_grad_norm",
)


# stapp train's uav_penalty_head where the config leaves it None: the UAV-UAV collisions of MATD3 at N = 3 halve
# with it (docs/results/learning_n3d2.md, first section); MADDPG stays the paper's algorithm.
UAV_PENALTY_HEADS = {"matd3": 30.0}


def reward_term_head(config: TrainConfig) -> tuple[str, float] | None:
    """The multi-agent algorithms' ``reward_term_head``: MUTAPP's UAV-UAV penalty, reported as ``infos["r2"]``, at
    the config's ``uav_penalty_head`` scale, else the algorithm's own; 0 is none."""
    scale = UAV_PENALTY_HEADS.get(config.algo, 0.0) if config.uav_penalty_head is None else config.uav_penalty_head
    return ("r2", float(scale)) if scale else None


def policy_net_arch(config: TrainConfig) -> list[int] | dict[str, list[int]]:
    """``net_arch`` of the policy: one list for actors and critics, or SB3's ``{"pi": ..., "qf": ...}``."""
    if config.critic_net_arch is None:
        return list(config.net_arch)
    return {"pi": list(config.net_arch), "qf": list(config.critic_net_arch)}


def policy_kwargs(config: TrainConfig) -> dict[str, Any]:
    """The policy's keyword arguments: ``net_arch``, and the entity policy's options that the config sets."""
    keywords: dict[str, Any] = {"net_arch": policy_net_arch(config)}
    for name in ("sinkhorn_iterations", "nearest_teammates"):
        if getattr(config, name) is not None:  # None: the policy's own default
            keywords[name] = getattr(config, name)
    return keywords


def algorithm_keywords(config: TrainConfig) -> dict[str, Any]:
    """The keyword arguments of ``config.algo``'s constructor, every hyperparameter explicit."""
    common: dict[str, Any] = dict(
        learning_rate=config.learning_rate,
        buffer_size=config.buffer_size,
        learning_starts=config.learning_starts,
        batch_size=config.batch_size,
        tau=config.tau,
        gamma=config.gamma,
        train_freq=(config.train_freq, "step"),
        gradient_steps=config.gradient_steps,
        action_noise=NormalActionNoise(np.zeros(2), config.exploration_noise * np.ones(2)),
        policy_kwargs=policy_kwargs(config),
        verbose=config.verbose,
        seed=config.seed,
        device=config.device,
    )
    smoothing: dict[str, Any] = dict(
        policy_delay=config.policy_delay,
        target_policy_noise=config.target_policy_noise,
        target_noise_clip=config.target_noise_clip,
    )
    multi_agent: dict[str, Any] = dict(
        critic_learning_rate=config.critic_learning_rate,
        share_actor=config.share_actor,
        share_critic=config.share_critic,
        reward_term_head=reward_term_head(config),
        max_grad_norm=config.max_grad_norm,
    )
    if config.policy_gradient is not None:  # None: the algorithm's own default (a resumed run keeps its own)
        multi_agent.update(policy_gradient=config.policy_gradient)
    return {
        "td3": {**common, **smoothing},
        "ddpg": common,
        "matd3": {**common, **smoothing, **multi_agent},
        "maddpg": {**common, **multi_agent},
    }[config.algo]


def build_model(config: TrainConfig, env: VecEnv) -> BaseAlgorithm:
    """The algorithm of ``config.algo`` on ``env``; its replay buffer no larger than the budget needs."""
    if 0 < config.total_timesteps <= config.learning_starts:
        warnings.warn(
            f"total_timesteps {config.total_timesteps} <= learning_starts {config.learning_starts}: the run takes"
            " random actions only and learns nothing (lower --learning-starts or raise --total-timesteps)",
            stacklevel=2,
        )
    keywords = algorithm_keywords(config)
    keywords["buffer_size"] = max(min(config.buffer_size, config.total_timesteps), 1)  # never more than it will hold
    model = algorithm_class(config.algo)(POLICIES[config.policy], env, **keywords)
    ModelRecord(config.env_kwargs, config.observation_encoding, config.arrival_radius, config.shield).attach(model)
    return model
