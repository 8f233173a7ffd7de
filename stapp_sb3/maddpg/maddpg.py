"""MADDPG (Lowe et al. 2017; the STAPP paper's eqs. 2-4, Algorithm 4) as a Stable-Baselines3 off-policy algorithm,
and MATD3 (twin critics, target policy smoothing, delayed actor updates) as its configuration."""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import FloatSchedule, polyak_update, update_learning_rate
from threadpoolctl import ThreadpoolController
from torch.nn import functional as F

from stapp_sb3.maddpg.buffers import JointReplayBuffer, JointReplayBufferSamples
from stapp_sb3.maddpg.entity import EntityPolicy
from stapp_sb3.maddpg.policies import (
    CentralizedCritic,
    MADDPGPolicy,
    MlpPolicy,
    MultiAgentActor,
    clip_grad_norm_per_member,
)

SelfMADDPG = TypeVar("SelfMADDPG", bound="MADDPG")

POLICY_GRADIENTS = ("replayed", "joint")


class MADDPG(OffPolicyAlgorithm):
    """
    Multi-Agent DDPG with centralized critics and decentralized actors, on a VecEnv whose rows are the agents of
    its sub-envs (``stapp_sb3.make_vec_env(env_fn=...)`` builds one of any PettingZoo ``ParallelEnv``: row
    ``k * n_agents + i`` = sub-env k, agent i). The rows are regrouped into joint transitions
    (``JointReplayBuffer``); actor i sees only o_i, critic i sees all observations and actions. Actions are the
    env's own: a Box of any bounds, which the actors' tanh outputs in [-1, 1] are rescaled to (as SB3's TD3 does);
    the buffer, the exploration noise and the target smoothing work in [-1, 1].

    Assumptions: every agent has the same observation and action space (``make_vec_env`` refuses others and says
    how to pad them), and all agents of a sub-env end their episodes together. ``policy_gradient="joint"`` (MATD3's
    default) assumes a cooperative game: every actor ascends the sum of all agents' Q-values. For mixed or
    competitive games use ``"replayed"`` (eq. 4, MADDPG's default), where actor i ascends only its own Q_i,
    and ``share_critic=False`` so that each agent's critic fits only its own reward.

    :param policy: "MlpPolicy" or a ``MADDPGPolicy`` class
    :param env: the VecEnv; its ``n_agents`` attribute (``make_vec_env`` sets it) gives the agents of one sub-env
    :param learning_rate: actor learning rate (a schedule is allowed); also the critics' unless
        ``critic_learning_rate`` is set
    :param critic_learning_rate: critic learning rate (None: ``learning_rate``)
    :param buffer_size: replay capacity in VecEnv-row transitions, as SB3 counts it
    :param learning_starts: timesteps of uniform random actions before learning
    :param batch_size: joint transitions per minibatch (S of eq. 4)
    :param tau: polyak coefficient of the target networks
    :param gamma: discount factor
    :param train_freq: update the model every ``train_freq`` steps
    :param gradient_steps: gradient steps per update
    :param action_noise: exploration noise (N_t of Algorithm 4), one sample per row
    :param share_actor: one actor for all agents (``policy_kwargs["actor_agent_index"]``: with a one-hot agent-index
        input, MADDPG's default, or without, MATD3's)
    :param share_critic: one critic trunk for all agents, with a Q head per agent (else one critic per agent)
    :param n_critics: critics per agent; MATD3 takes the minimum of 2 in the target
    :param reward_term_head: None: one critic output per Q-value. ``(info_key, s)`` with s > 0: each Q-value is
        the sum of two heads, Q = Q_rest + Q_term / s, fitted on their own TD targets: the return of the reward less
        one of its terms (read from every step's ``infos[row][info_key]``) and that of s times the term. The
        objective stays the reward's return; a small term is fitted s times larger (``CriticHeads``)
    :param max_grad_norm: clip each network's gradient to this norm before its step, every agent's network on its
        own as Lowe et al.'s code does (0.5 there); None: no clipping
    :param policy_delay: critic updates per actor and target update (MATD3: 2)
    :param target_policy_noise: std of the noise added to target actions (MATD3's smoothing; 0: none)
    :param target_noise_clip: clip of that noise
    :param policy_gradient: what the actors ascend. "replayed" (eq. 4, Lowe et al.): actor i ascends its critic
        Q_i at a_i = mu_i(o_i), the other agents' actions from the buffer. "joint" (FACMAC's centralised policy
        gradient, Peng et al. 2021): every actor ascends sum_i Q_i at the current joint action, so an agent's actor
        also learns how its action changes the other agents' returns
    :param n_agents: agents per sub-env (None: the VecEnv's ``n_agents``; given, it must agree with it)
    :param stats_window_size: episodes averaged in the rollout logs
    :param tensorboard_log: tensorboard folder (None: none)
    :param policy_kwargs: keyword arguments of the policy (``net_arch``, ``activation_fn``, ...)
    :param verbose: 0 none, 1 info, 2 debug
    :param seed: seed of the random generators
    :param device: torch device
    :param _init_setup_model: build the networks now
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy, "EntityPolicy": EntityPolicy}
    policy: MADDPGPolicy
    actor: MultiAgentActor
    actor_target: MultiAgentActor
    critic: CentralizedCritic
    critic_target: CentralizedCritic

    def __init__(
        self,
        policy: str | type[MADDPGPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 1e-3,
        critic_learning_rate: float | Schedule | None = None,
        buffer_size: int = 1_000_000,
        learning_starts: int = 5_000,
        batch_size: int = 256,
        tau: float = 0.01,
        gamma: float = 0.95,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        action_noise: ActionNoise | None = None,
        share_actor: bool = True,
        share_critic: bool = True,
        n_critics: int = 1,
        reward_term_head: tuple[str, float] | None = None,
        max_grad_norm: float | None = None,
        policy_delay: int = 1,
        target_policy_noise: float = 0.0,
        target_noise_clip: float = 0.0,
        policy_gradient: str = "replayed",
        n_agents: int | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        super().__init__(
            policy,
            env,
            learning_rate,
            buffer_size,
            learning_starts,
            batch_size,
            tau,
            gamma,
            train_freq,
            gradient_steps,
            action_noise=action_noise,
            replay_buffer_class=JointReplayBuffer,
            policy_kwargs=dict(policy_kwargs or {}),
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            sde_support=False,
            supported_action_spaces=(spaces.Box,),
            support_multi_env=True,
        )
        if _init_setup_model:  # load() restores n_agents from the zip
            n_agents = self._n_agents_of_env(n_agents)
        for name, value in (("n_critics", n_critics), ("policy_delay", policy_delay)):
            if value < 1:
                raise ValueError(f"{name}: expected an integer >= 1, got {value!r}")
        if policy_gradient not in POLICY_GRADIENTS:
            raise ValueError(f"policy_gradient: expected one of {POLICY_GRADIENTS}, got {policy_gradient!r}")
        if reward_term_head is not None:
            key, scale = reward_term_head
            if not isinstance(key, str) or not 0 < scale < np.inf:
                raise ValueError(f"reward_term_head: expected (info key, finite scale > 0), got {reward_term_head!r}")
        if max_grad_norm is not None and not 0 < max_grad_norm < np.inf:
            raise ValueError(f"max_grad_norm: expected None or a finite number > 0, got {max_grad_norm!r}")
        self.max_grad_norm = max_grad_norm
        self.n_agents = n_agents or 1
        self.critic_learning_rate = critic_learning_rate
        self.share_actor = share_actor
        self.share_critic = share_critic
        self.n_critics = n_critics
        self.reward_term_head = reward_term_head
        self.policy_delay = policy_delay
        self.target_policy_noise = target_policy_noise
        self.target_noise_clip = target_noise_clip
        self.policy_gradient = policy_gradient
        if _init_setup_model:
            self._setup_model()

    def _n_agents_of_env(self, n_agents: int | None) -> int:
        """``n_agents`` as the VecEnv gives it, checked against the argument."""
        env_agents = None if self.env is None else getattr(self.env, "n_agents", None)
        if env_agents is None and self.env is not None and type(self.env.unwrapped).__module__.startswith("supersuit"):
            raise ValueError(
                "env: SuperSuit's own VecEnv stack cannot be seeded, stores time limits as terminals and does not "
                "say how many agents a sub-env has; build it with stapp_sb3.make_vec_env(env_fn=..., n_envs=...)"
            )
        if n_agents is None and env_agents is None:
            raise ValueError(
                "n_agents: the env does not say how many agents a sub-env has (a VecEnv attribute n_agents, as "
                "stapp_sb3.make_vec_env sets it); pass n_agents"
            )
        n_agents = env_agents if n_agents is None else n_agents
        if isinstance(n_agents, bool) or not isinstance(n_agents, int) or n_agents < 1:
            raise ValueError(f"n_agents: expected an integer >= 1, got {n_agents!r}")
        return n_agents

    def _setup_model(self) -> None:
        env_agents = None if self.env is None else getattr(self.env, "n_agents", None)
        if env_agents is not None and env_agents != self.n_agents:
            raise ValueError(f"n_agents: {self.n_agents}, but the env's sub-envs have {env_agents} agents each")
        if self.n_envs % self.n_agents:
            raise ValueError(f"env: {self.n_envs} VecEnv rows is not a multiple of n_agents={self.n_agents}")
        if self.reward_term_head is not None:  # a list once loaded from the zip's JSON
            self.reward_term_head = (str(self.reward_term_head[0]), float(self.reward_term_head[1]))
        reward_term_key = None if self.reward_term_head is None else self.reward_term_head[0]
        self.replay_buffer_kwargs = {"n_agents": self.n_agents, "reward_term_key": reward_term_key}
        self.critic_lr_schedule = FloatSchedule(
            self.learning_rate if self.critic_learning_rate is None else self.critic_learning_rate
        )
        self.policy_kwargs.update(
            n_agents=self.n_agents,
            share_actor=self.share_actor,
            share_critic=self.share_critic,
            n_critics=self.n_critics,
            reward_term_scale=None if self.reward_term_head is None else float(self.reward_term_head[1]),
            critic_lr_schedule=self.critic_lr_schedule,
        )
        super()._setup_model()
        low, high = self.action_space.low, self.action_space.high  # type: ignore[attr-defined]
        self._rescale_actions = bool((low != -1).any() or (high != 1).any())  # the actors' tanh to the env's Box
        self.actor = self.policy.actor
        self.actor_target = self.policy.actor_target
        self.critic = self.policy.critic
        self.critic_target = self.policy.critic_target
        self._actor_parameters: list[th.Tensor] = list(self.actor.parameters())
        self._critic_parameters: list[th.Tensor] = list(self.critic.parameters())
        self._target_parameters: list[th.Tensor] = [*self.critic_target.parameters(), *self.actor_target.parameters()]
        self._online_parameters = self._critic_parameters + self._actor_parameters

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        self.policy.set_training_mode(True)
        progress = self._current_progress_remaining
        update_learning_rate(self.actor.optimizer, self.lr_schedule(progress))
        update_learning_rate(self.critic.optimizer, self.critic_lr_schedule(progress))
        self.logger.record("train/learning_rate", self.lr_schedule(progress))
        actor_losses, critic_losses = [], []

        for _ in range(gradient_steps):
            self._n_updates += 1
            replay: JointReplayBufferSamples = self.replay_buffer.sample(batch_size)  # type: ignore[union-attr,assignment]
            # Shapes: observations (B, N, obs), actions (B, N, act), rewards (B, N), dones (B, 1); K heads per Q
            # (1, or 2 with reward_term_head).
            with th.no_grad():
                next_actions = self.actor_target(replay.next_observations)  # a'_j = mu'_j(o'_j), (B, N, act)
                if self.target_policy_noise > 0:  # MATD3: target policy smoothing
                    noise = th.randn_like(next_actions).mul_(self.target_policy_noise)
                    noise.clamp_(-self.target_noise_clip, self.target_noise_clip)
                    next_actions = next_actions.add_(noise).clamp_(-1, 1)
                next_heads = self.critic_target.outputs(replay.next_observations, next_actions)  # (n_critics, B, N, K)
                # The heads of the critic with the least Q (MATD3's clipped double Q): (1, B, N, K)
                if next_heads.shape[-1] == 1:
                    next_heads = next_heads.min(dim=0, keepdim=True).values
                else:
                    least = self.critic.combine(next_heads).argmin(dim=0, keepdim=True)  # (1, B, N)
                    next_heads = next_heads.gather(0, least.unsqueeze(-1).expand_as(next_heads[:1]))
                rewards = self.critic.head_rewards(replay.rewards, replay.reward_terms)  # (B, N, K)
                # y of eq. 3 for every head: r + gamma (1 - d) Q', (B, N, K)
                target_q = th.addcmul(rewards, (1 - replay.dones).unsqueeze(-1), next_heads[0], value=self.gamma)

            current_q = self.critic.outputs(replay.observations, replay.actions)  # (n_critics, B, N, K)
            # Eq. 3 for every agent i, critic and head: mean over the batch, summed over the rest.
            critic_loss = F.mse_loss(current_q, target_q.expand_as(current_q), reduction="sum") / batch_size
            critic_losses.append(critic_loss.item())
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            if self.max_grad_norm is not None:
                clip_grad_norm_per_member(self._critic_parameters, self.max_grad_norm)
            self.critic.optimizer.step()

            if self._n_updates % self.policy_delay == 0:
                # Mean over the batch of the Q-values ascended, summed over agents
                actor_loss = self.policy_objective(replay.observations, replay.actions).sum() / -batch_size
                actor_losses.append(actor_loss.item())
                self.actor.optimizer.zero_grad()
                actor_loss.backward(inputs=self._actor_parameters)  # no gradients for the critic here
                if self.max_grad_norm is not None:
                    clip_grad_norm_per_member(self._actor_parameters, self.max_grad_norm)
                self.actor.optimizer.step()
                # theta' <- (1 - tau) theta' + tau theta
                polyak_update(self._online_parameters, self._target_parameters, self.tau)

        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        if actor_losses:
            self.logger.record("train/actor_loss", np.mean(actor_losses))
        if critic_losses:  # none for gradient_steps=0
            self.logger.record("train/critic_loss", np.mean(critic_losses))

    def policy_objective(self, observations: th.Tensor, stored_actions: th.Tensor) -> th.Tensor:
        """The first critic's Q_i that the actors ascend, (B, N), from observations (B, N, obs) and the buffer's
        actions (B, N, act). "replayed", eq. 4: Q_i(x, a_1, .., mu_i(o_i), .., a_N), only Q_i reaching actor i;
        "joint": Q_i(x, mu_1(o_1), .., mu_N(o_N)), every Q_i reaching every actor."""
        policy_actions = self.actor(observations)  # (B, N, act)
        if self.policy_gradient == "joint":
            return self.critic(observations, policy_actions, first_critic_only=True)[0]
        return self.critic.q_with_own_actions(observations, stored_actions, policy_actions)

    def predict(  # type: ignore[override]  # a dict of observations gives a dict of actions
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray | dict[str, np.ndarray], tuple[np.ndarray, ...] | None]:
        """Actions in the env's bounds for VecEnv rows (``n_envs * n_agents``, obs_dim), or for a PettingZoo
        observation dict (agent name -> observation, in agent order), which gives a dict of actions back. The actors
        are deterministic: ``deterministic`` changes nothing (exploration noise is added by ``learn``)."""
        if isinstance(observation, dict):
            agents = list(observation)
            rows = np.stack([observation[agent] for agent in agents])
            actions, state = self.predict(rows, state, episode_start, deterministic)
            return dict(zip(agents, actions)), state  # type: ignore[arg-type]
        return super().predict(self.check_rows(observation), state, episode_start, deterministic)

    def check_rows(self, observation: np.ndarray) -> np.ndarray:
        """``observation`` as VecEnv rows (rows, obs_dim), or a ValueError that says what the model reads."""
        rows = np.asarray(observation)
        obs_dim = int(np.prod(self.observation_space.shape or ()))  # type: ignore[union-attr]
        if rows.ndim != 2:
            raise ValueError(f"observation: expected rows (rows, obs_dim), got shape {rows.shape}")
        if rows.shape[1] != obs_dim:
            raise ValueError(
                f"observation: rows of size {rows.shape[1]}, but the model reads observations of size {obs_dim} "
                "(is it trained on an observation encoding?)"
            )
        return rows

    def learn(
        self: SelfMADDPG,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "MADDPG",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfMADDPG:
        # numpy's OpenBLAS (or BLIS) on one thread while learning: its threads, started by numpy matmuls between
        # torch's operations (an env's or a callback's), would spin beside torch's OpenMP threads and slow both.
        # MKL is left alone: torch may share it.
        with ThreadpoolController().select(internal_api=["openblas", "blis"]).limit(limits=1):
            return super().learn(
                total_timesteps=total_timesteps,
                callback=callback,
                log_interval=log_interval,
                tb_log_name=tb_log_name,
                reset_num_timesteps=reset_num_timesteps,
                progress_bar=progress_bar,
            )

    def _excluded_save_params(self) -> list[str]:
        networks = ["actor", "critic", "actor_target", "critic_target"]
        parameter_lists = ["_actor_parameters", "_critic_parameters", "_target_parameters", "_online_parameters"]
        return [*super()._excluded_save_params(), *networks, *parameter_lists]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "actor.optimizer", "critic.optimizer"], []


class MATD3(MADDPG):
    """MADDPG configured as TD3 is over DDPG: twin critics (minimum in the target), target policy smoothing and
    delayed actor updates. Arguments as :class:`MADDPG`, with the TD3 defaults, by default the joint policy
    gradient (``policy_gradient="joint"``; ``"replayed"`` is eq. 4, MADDPG's default) and a shared actor that reads
    no agent index (``policy_kwargs={"actor_agent_index": False}``, as parameter-shared TD3's actor; ``True`` adds the
    one-hot index, MADDPG's default). A zip whose ``policy_kwargs`` have no ``actor_agent_index`` (every zip saved
    before the option, the shipped ``maddpg-*`` included) loads as it was trained, with the index."""

    def __init__(
        self,
        policy: str | type[MADDPGPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 1e-3,
        critic_learning_rate: float | Schedule | None = None,
        buffer_size: int = 1_000_000,
        learning_starts: int = 5_000,
        batch_size: int = 256,
        tau: float = 0.01,
        gamma: float = 0.95,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        action_noise: ActionNoise | None = None,
        share_actor: bool = True,
        share_critic: bool = True,
        n_critics: int = 2,
        reward_term_head: tuple[str, float] | None = None,
        max_grad_norm: float | None = None,
        policy_delay: int = 2,
        target_policy_noise: float = 0.2,
        target_noise_clip: float = 0.5,
        policy_gradient: str = "joint",
        n_agents: int | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        super().__init__(
            policy,
            env,
            learning_rate,
            critic_learning_rate,
            buffer_size,
            learning_starts,
            batch_size,
            tau,
            gamma,
            train_freq,
            gradient_steps,
            action_noise,
            share_actor,
            share_critic,
            n_critics,
            reward_term_head,
            max_grad_norm,
            policy_delay,
            target_policy_noise,
            target_noise_clip,
            policy_gradient,
            n_agents,
            stats_window_size,
            tensorboard_log,
            {"actor_agent_index": False, **(policy_kwargs or {})},  # the policy's own default is the index
            verbose,
            seed,
            device,
            _init_setup_model,
        )

    def learn(
        self: SelfMADDPG,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "MATD3",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfMADDPG:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
