"""Networks of MADDPG/MATD3: decentralized actors and centralized critics, batched over agents.

Every network family is one ``StackedMLP``: the weights of all its members (agents, and twin critics) are stacked
on a leading axis and each layer is one batched matmul, so no Python loop over agents runs on the training path.
With ``share_actor`` there is one actor whose input carries the agent's one-hot index (or, with
``actor_agent_index=False``, only the agent's observation, as parameter-shared TD3's actor); with ``share_critic`` one
critic trunk whose N output heads are the agents' Q-values.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

# Whether torch has Adam's fused implementation (one kernel per parameter tensor) for CPU tensors.
FUSED_ADAM = tuple(int(part) for part in th.__version__.split(".")[:2]) >= (2, 4)


def clip_grad_norm_per_member(parameters: list[th.Tensor], max_norm: float) -> None:
    """``torch.nn.utils.clip_grad_norm_`` for every member of stacked networks on its own: the parameters of one
    ``StackedMLP`` are (members, ...), and member m's gradient norm is taken over its slices of all of them."""
    grads = [parameter.grad for parameter in parameters if parameter.grad is not None]
    if not grads:
        return
    norms = th.stack([grad.square().flatten(1).sum(1) for grad in grads]).sum(0).sqrt_()  # (members,)
    scale = (max_norm / (norms + 1e-6)).clamp_(max=1.0)
    for grad in grads:
        grad.mul_(scale.view(-1, *[1] * (grad.dim() - 1)))


class StackedMLP(nn.Module):
    """``n_members`` MLPs of one shape evaluated together: (n_members, batch, in) -> (n_members, batch, out)."""

    def __init__(
        self,
        n_members: int,
        in_dim: int,
        hidden: list[int],
        out_dim: int,
        activation_fn: type[nn.Module],
        squash_output: bool,
    ) -> None:
        super().__init__()
        sizes = [in_dim, *hidden, out_dim]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            bound = 1.0 / math.sqrt(fan_in)  # nn.Linear's default initialization, per member
            self.weights.append(nn.Parameter(th.empty(n_members, fan_in, fan_out).uniform_(-bound, bound)))
            self.biases.append(nn.Parameter(th.empty(n_members, 1, fan_out).uniform_(-bound, bound)))
        self.activation = activation_fn()
        self.squash_output = squash_output

    def forward(
        self, inputs: th.Tensor, members: slice = slice(None), start: int = 0, stop: int | None = None
    ) -> th.Tensor:
        """Run ``members`` through layers ``start`` up to ``stop`` (None: the output layer). Hidden layers' outputs
        are activated: ``start=1`` takes first-layer outputs, ``stop=-1`` gives the last hidden layer's."""
        hidden = inputs
        every = members == slice(None)  # the parameters themselves: a slice of all of them adds a backward copy
        last = len(self.weights) - 1
        for layer in range(last + 1)[start:stop]:
            weight, bias = self.weights[layer], self.biases[layer]
            if not every:
                bias, weight = bias[members], weight[members]
            hidden = th.baddbmm(bias, hidden, weight)  # (members, batch, fan_in) @ (members, fan_in, fan_out)
            if layer < last:
                hidden = self.activation(hidden)
        return th.tanh(hidden) if self.squash_output and stop is None else hidden


class MultiAgentActor(nn.Module):
    """Deterministic actors mu_i(o_i): (batch, n_agents, obs_dim) -> (batch, n_agents, action_dim) in [-1, 1]."""

    optimizer: th.optim.Optimizer

    def __init__(
        self,
        n_agents: int,
        obs_dim: int,
        action_dim: int,
        net_arch: list[int],
        activation_fn: type[nn.Module],
        shared: bool,
        agent_index: bool = True,
    ) -> None:
        super().__init__()
        self.n_agents = n_agents
        self.shared = shared
        self.indexed = shared and agent_index  # the shared actor's input carries the one-hot agent index
        in_dim = obs_dim + (n_agents if self.indexed else 0)
        self.net = StackedMLP(1 if shared else n_agents, in_dim, net_arch, action_dim, activation_fn, True)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        batch, obs_dim = observations.shape[0], observations.shape[-1]
        if self.shared and not self.indexed:  # any number of agents: one row each
            return self.net(observations.reshape(1, -1, obs_dim)).reshape(*observations.shape[:-1], -1)
        if self.shared:
            # The one-hot input adds row i of the first layer's index block: o_i @ W[:obs] + (W[obs:][i] + b).
            weight, bias = self.net.weights[0][0], self.net.biases[0][0]
            hidden = th.matmul(observations, weight[:obs_dim]) + (weight[obs_dim:] + bias)  # (batch, n_agents, H)
            hidden = self.net.activation(hidden).reshape(1, batch * self.n_agents, -1)
            return self.net(hidden, start=1).reshape(batch, self.n_agents, -1)
        return self.net(observations.transpose(0, 1)).transpose(0, 1)  # (agents, batch, .) per member


class CriticHeads(nn.Module):
    """The critic's Q-values as heads: one per Q-value, or, with ``reward_term_scale``, the sum of two.

    With ``reward_term_scale = s`` every Q-value is Q = Q_rest + Q_term / s: head 0 learns the return of the reward
    less one of its terms, head 1 the return of s times that term, each on its own TD target. The sum is the return
    of the reward itself, so the actors ascend the same objective; what changes is the fit: a term that is a tiny
    share of the return, which one head fits within the error it has on the rest, gets a head of its own that fits
    it s times larger (MUTAPP's UAV-UAV penalty, ``docs/maddpg.md``).
    """

    head_weights: th.Tensor

    def __init__(self, reward_term_scale: float | None) -> None:
        super().__init__()
        self.reward_term_scale = reward_term_scale
        self.n_heads = 1 if reward_term_scale is None else 2
        weights = [1.0] if reward_term_scale is None else [1.0, 1.0 / reward_term_scale]
        # Q = outputs @ head_weights; derived from the constructor argument, so not saved in the state dict
        self.register_buffer("head_weights", th.tensor(weights), persistent=False)

    def combine(self, outputs: th.Tensor) -> th.Tensor:
        """Q-values (...) from head outputs (..., n_heads)."""
        return outputs[..., 0] if self.n_heads == 1 else outputs @ self.head_weights

    def head_rewards(self, rewards: th.Tensor, reward_terms: th.Tensor | None) -> th.Tensor:
        """Each head's reward (batch, N, n_heads) from the rewards and the term of head 1 (batch, N)."""
        if self.reward_term_scale is None:
            return rewards.unsqueeze(-1)
        if reward_terms is None:
            raise ValueError("reward_term_head: the replay buffer holds no reward terms (reward_term_key)")
        return th.stack([rewards - reward_terms, reward_terms * self.reward_term_scale], dim=-1)

    def outputs(self, observations: th.Tensor, actions: th.Tensor, first_critic_only: bool = False) -> th.Tensor:
        """Head outputs (n_critics or 1, batch, N, n_heads)."""
        raise NotImplementedError

    def forward(self, observations: th.Tensor, actions: th.Tensor, first_critic_only: bool = False) -> th.Tensor:
        """(n_critics, batch, N), or (1, batch, N) with ``first_critic_only`` (the critic an actor ascends)."""
        return self.combine(self.outputs(observations, actions, first_critic_only))


class CentralizedCritic(CriticHeads):
    """Critics Q_i(x, a_1..a_N) of eq. 3, ``n_critics`` per agent (twin critics for MATD3).

    Every critic takes the joint observation x = (o_1..o_N) and the joint action in agent order. Shared: one
    network whose N outputs are Q_1..Q_N (one head per agent on a common trunk, ``n_heads`` outputs per agent),
    so a minibatch passes the trunk once for all agents. Separate: N networks with ``n_heads`` outputs each.
    Input: observations (batch, N, obs_dim), actions (batch, N, action_dim). Output: (n_critics, batch, N).
    """

    optimizer: th.optim.Optimizer

    def __init__(
        self,
        n_agents: int,
        obs_dim: int,
        action_dim: int,
        net_arch: list[int],
        activation_fn: type[nn.Module],
        shared: bool,
        n_critics: int,
        reward_term_scale: float | None = None,
    ) -> None:
        super().__init__(reward_term_scale)
        self.n_agents = n_agents
        self.n_critics = n_critics
        self.shared = shared
        in_dim = n_agents * (obs_dim + action_dim)
        members, out_dim = (n_critics, n_agents * self.n_heads) if shared else (n_critics * n_agents, self.n_heads)
        self.net = StackedMLP(members, in_dim, net_arch, out_dim, activation_fn, False)

    def outputs(self, observations: th.Tensor, actions: th.Tensor, first_critic_only: bool = False) -> th.Tensor:
        batch, n = observations.shape[0], self.n_agents
        n_used = 1 if first_critic_only else self.n_critics
        members = slice(0, 1 if self.shared else n) if first_critic_only else slice(None)  # critic-major order
        inputs = th.cat([observations.reshape(batch, -1), actions.reshape(batch, -1)], dim=-1)  # (batch, in)
        outputs = self.net(inputs.expand(n_used * (1 if self.shared else n), -1, -1), members)
        if self.shared:
            return outputs.reshape(n_used, batch, n, self.n_heads)  # outputs are (agent, head) pairs
        # (n_used * N, batch, heads) -> (n_used, batch, N, heads)
        return outputs.reshape(n_used, n, batch, self.n_heads).transpose(1, 2)

    def q_with_own_actions(
        self, observations: th.Tensor, stored_actions: th.Tensor, own_actions: th.Tensor
    ) -> th.Tensor:
        """First critic's Q_i(x, a_1, .., a_i = own_i, .., a_N) for every agent i at once (eq. 4): the others'
        actions stay as stored. Critic i's input differs from the stored joint input only in a_i's columns, so
        the first layer is computed once and corrected per agent: h1_i = W x_stored + b + W_{a_i} (own_i - a_i).

        :param observations: (batch, N, obs_dim)
        :param stored_actions: (batch, N, action_dim), from the replay buffer
        :param own_actions: (batch, N, action_dim), mu_i(o_i)
        :return: (batch, N)
        """
        batch, n = observations.shape[0], self.n_agents
        members = slice(0, 1) if self.shared else slice(0, n)  # the first critic of each agent
        weight, bias = self.net.weights[0][members], self.net.biases[0][members]  # (M, in, H), (M, 1, H)
        inputs = th.cat([observations.reshape(batch, -1), stored_actions.reshape(batch, -1)], dim=-1)
        base = th.baddbmm(bias, inputs.expand(weight.shape[0], -1, -1), weight)  # (M, batch, H)
        action_dim = stored_actions.shape[-1]
        action_rows = weight[:, weight.shape[1] - n * action_dim :].reshape(weight.shape[0], n, action_dim, -1)
        change = own_actions - stored_actions  # (batch, N, action_dim)
        variants_first = change.transpose(0, 1)  # (N, batch, action_dim)
        if self.shared:
            # Variant i of every sample, variants first so that no layout copy is needed: (i, batch, H)
            hidden = self.net.activation(th.baddbmm(base, variants_first, action_rows[0]))
            # The trunk's hidden layers on all variants in one pass: (1, i * batch, H) -> (i, batch, H)
            hidden = self.net(hidden.reshape(1, n * batch, -1), members, start=1, stop=-1).reshape(n, batch, -1)
            # Only Q_i of variant i is used. The output layer is linear, so Q_i's weights are its heads' combined:
            # (H, N * heads) -> (H, N); then (i, batch, H) @ (i, H, 1) + b_i -> (batch, N)
            head_weights, head_biases = self.net.weights[-1][0], self.net.biases[-1][0]
            q_weights = self.combine(head_weights.reshape(-1, n, self.n_heads))  # (H, N)
            q_biases = self.combine(head_biases.reshape(n, self.n_heads))  # (N,)
            q_own = th.baddbmm(q_biases.reshape(n, 1, 1), hidden, q_weights.t().unsqueeze(-1))
            return q_own[..., 0].t()
        # Member i is agent i's critic and sees only its own variant: (N, batch, H)
        own_rows = action_rows[th.arange(n), th.arange(n)]  # (N, action_dim, H)
        hidden = self.net.activation(th.baddbmm(base, variants_first, own_rows))
        return self.combine(self.net(hidden, members, start=1)).transpose(0, 1)  # (N, batch, heads) -> (batch, N)


class MADDPGPolicy(BasePolicy):
    """Actors, centralized critics and their targets, for agents whose observations arrive as VecEnv rows.

    ``predict`` takes rows laid out as ``make_vec_env`` lays them (row ``k * n_agents + i`` = sub-env k, agent i),
    so the number of rows must be a multiple of ``n_agents``.

    :param observation_space: one agent's observation space
    :param action_space: one agent's action space (Box in [-1, 1])
    :param lr_schedule: actor learning rate schedule
    :param n_agents: agents per sub-env
    :param net_arch: hidden layer sizes of actors and critics, or, as SB3's TD3 takes it,
        ``{"pi": actor sizes, "qf": critic sizes}``
    :param activation_fn: activation between hidden layers
    :param share_actor: one actor for all agents (else one per agent)
    :param actor_agent_index: the shared actor also reads the agent's one-hot index (False: only its observation,
        as parameter-shared TD3's actor, so the agents act alike wherever their observations are alike)
    :param share_critic: one critic trunk with a Q head per agent (else one critic per agent)
    :param n_critics: critics per agent (2 for MATD3's clipped double Q)
    :param reward_term_scale: None: one output per Q-value. A number s > 0: two, the return less a reward term's
        and s times the term's, summed as Q = Q_rest + Q_term / s (``CriticHeads``; the algorithm's
        ``reward_term_head`` sets it)
    :param critic_lr_schedule: critic learning rate schedule (None: ``lr_schedule``)
    :param optimizer_class: optimizer of actors and critics
    :param optimizer_kwargs: its extra keyword arguments (None: ``fused=True`` for Adam where torch has it, one
        kernel per parameter tensor instead of ~10 operations; ``{}`` for the plain one)
    """

    actor: MultiAgentActor
    critic: CentralizedCritic

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        n_agents: int = 1,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        share_actor: bool = True,
        actor_agent_index: bool = True,
        share_critic: bool = True,
        n_critics: int = 1,
        reward_term_scale: float | None = None,
        critic_lr_schedule: Schedule | None = None,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ) -> None:
        if optimizer_kwargs is None and optimizer_class is th.optim.Adam and FUSED_ADAM:
            optimizer_kwargs = {"fused": True}
        super().__init__(
            observation_space,
            action_space,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            squash_output=True,
        )
        if not isinstance(observation_space, spaces.Box) or len(observation_space.shape) != 1:
            raise ValueError(f"observation_space: MADDPG needs a flat Box, got {observation_space}")
        if not isinstance(action_space, spaces.Box) or len(action_space.shape) != 1:
            raise ValueError(f"action_space: MADDPG needs a flat Box, got {action_space}")
        self.n_agents = n_agents
        if reward_term_scale is not None and not 0 < reward_term_scale < math.inf:
            raise ValueError(f"reward_term_scale: expected None or a finite number > 0, got {reward_term_scale!r}")
        self.reward_term_scale = reward_term_scale
        if isinstance(net_arch, dict):  # SB3's TD3 form
            if set(net_arch) != {"pi", "qf"}:
                raise ValueError(f"net_arch: expected a dict with the keys 'pi' and 'qf', got {net_arch!r}")
            actor_arch, critic_arch = list(net_arch["pi"]), list(net_arch["qf"])
            self.net_arch: list[int] | dict[str, list[int]] = {"pi": actor_arch, "qf": critic_arch}
            names = ("net_arch['pi']", "net_arch['qf']")
        else:
            actor_arch = critic_arch = list(net_arch) if net_arch is not None else [128, 128]
            self.net_arch = actor_arch
            names = ("net_arch", "net_arch")
        for name, arch in zip(names, (actor_arch, critic_arch)):
            if not arch or any(not isinstance(size, int) or size < 1 for size in arch):
                # eq. 4's first-layer correction and the shared actor's index block need a hidden layer
                raise ValueError(f"{name}: expected one or more hidden layer sizes >= 1, got {arch!r}")
        self.activation_fn = activation_fn
        self.share_actor = share_actor
        self.actor_agent_index = actor_agent_index
        self.share_critic = share_critic
        self.n_critics = n_critics
        self.critic_lr_schedule = critic_lr_schedule
        obs_dim, action_dim = observation_space.shape[0], action_space.shape[0]
        critic_args = (
            n_agents,
            obs_dim,
            action_dim,
            critic_arch,
            activation_fn,
            share_critic,
            n_critics,
            reward_term_scale,
        )
        self.actor, self.actor_target = self.make_actors(action_dim, actor_arch)
        self.actor_target.load_state_dict(self.actor.state_dict())
        self.critic = CentralizedCritic(*critic_args)
        self.critic_target = CentralizedCritic(*critic_args)
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.actor_target.requires_grad_(False)
        self.critic_target.requires_grad_(False)
        self.actor.optimizer = self.optimizer_class(  # type: ignore[call-arg]
            self.actor.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
        )
        self.critic.optimizer = self.optimizer_class(  # type: ignore[call-arg]
            self.critic.parameters(), lr=(critic_lr_schedule or lr_schedule)(1), **self.optimizer_kwargs
        )
        self.set_training_mode(False)

    def make_actors(self, action_dim: int, actor_arch: list[int]) -> tuple[Any, Any]:
        """The actor and its target (weights copied after): ``MultiAgentActor``; other policies build others."""
        obs_dim = int(np.prod(self.observation_space.shape or ()))
        args = (self.n_agents, obs_dim, action_dim, actor_arch, self.activation_fn, self.share_actor)
        return MultiAgentActor(*args, self.actor_agent_index), MultiAgentActor(*args, self.actor_agent_index)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            n_agents=self.n_agents,
            net_arch=self.net_arch,
            activation_fn=self.activation_fn,
            share_actor=self.share_actor,
            actor_agent_index=self.actor_agent_index,
            share_critic=self.share_critic,
            n_critics=self.n_critics,
            reward_term_scale=self.reward_term_scale,
            critic_lr_schedule=self.critic_lr_schedule,
            lr_schedule=self._dummy_schedule,
            optimizer_class=self.optimizer_class,
            optimizer_kwargs=self.optimizer_kwargs,
        )
        return data

    def forward(self, observation: th.Tensor, deterministic: bool = True) -> th.Tensor:
        return self._predict(observation, deterministic)

    @property
    def any_number_of_agents(self) -> bool:
        """Whether the actor flies any number of agents: one shared actor that reads no agent index."""
        return self.actor.shared and not self.actor.indexed

    def _agents_per_group(self, rows: int) -> int:
        """The rows are (sub-env, agent) groups of ``n_agents``, or single rows for an index-free shared actor."""
        if self.any_number_of_agents:
            return 1
        if rows % self.n_agents:
            raise ValueError(f"observation: {rows} rows is not a multiple of n_agents={self.n_agents}")
        return self.n_agents

    def _predict(self, observation: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        rows = observation.shape[0]  # type: ignore[union-attr]
        group = self._agents_per_group(rows)
        return self.actor(observation.reshape(rows // group, group, -1)).reshape(rows, -1)  # type: ignore[union-attr]

    def set_training_mode(self, mode: bool) -> None:
        self.actor.train(mode)
        self.critic.train(mode)
        self.training = mode


MlpPolicy = MADDPGPolicy
