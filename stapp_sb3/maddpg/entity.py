"""A policy over sets of entities: one actor that flies any number of agents, goals and obstacles.

The observation of agent i is read as entities (``EntityLayout``): its own state (velocity, position), then goals,
teammates and obstacles, each a position relative to i. The actor decides in two stages, both learned:

1. **Assignment.** A learned cost c(u, t) for every agent u (i itself and each teammate, all as i sees them) and
   goal t, from their distance and the obstacles' clearances from the segment between them, is turned into a soft
   one-to-one assignment by Sinkhorn normalisation (Mena et al. 2018, "Learning latent permutations with Gumbel-Sinkhorn
   networks"): rows and columns of exp(-c / tau) are normalised in turn, which tends to the assignment of least
   total cost as tau falls. Row i is i's distribution alpha over goals; its log, the second output of ``decide``,
   is what an imitation loss supervises (``stapp_sb3.imitation``).
2. **Flight.** The goal g = sum_t alpha_t G_t; the obstacles and the teammates (with the goals their rows point at),
   in g's frame (x towards g), are pooled by permutation-invariant encoders (mean and max, as Deep Sets / PIC pool)
   into one vector; the ``nearest_teammates`` nearest teammates' features also enter one by one, nearest first (as
   Muthusamy et al.'s policies read their k nearest robots: a pooled set blurs where the one about to collide is).
   An MLP maps these with i's velocity and |g| to a velocity in g's frame, turned back to the world's axes and kept
   in the unit disc. The action is a planar velocity command (2 columns, the observation's
   axes).

Nothing in the weights depends on the counts, so the same parameters fly N = 3 or 10 (``EntityLayout`` only says
where the columns are); swapping two teammates, goals or obstacles in the observation leaves the action alone, and
turning the whole scene turns the action with it.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import Schedule
from torch import nn

from stapp_sb3.maddpg.policies import MADDPGPolicy

OWN_COLUMNS = 4  # velocity (2), position (2)
ENTITY_COLUMNS = 2  # a position relative to the agent
ACTION_COLUMNS = 2  # a velocity command in the observation's axes
Rows = TypeVar("Rows", th.Tensor, np.ndarray)  # observation rows in torch or numpy
DETOUR_WIDTH = 16  # encoding of one obstacle's clearance from a segment (the assignment's costs)
NEAREST_COLUMNS = 9  # one of the nearest teammates for the flight head: its 8 features and a presence flag


@dataclasses.dataclass(frozen=True)
class EntityLayout:
    """Where the entities sit in one agent's flat observation:
    ``[own velocity 2, own position 2, goals 2 n_goals, teammates 2 n_teammates, obstacles 2 n_obstacles, ignored]``,
    every entity a position relative to the agent. MUTAPP's observation is this with goals = targets, teammates =
    the other UAVs and obstacles = threat centres; MPE2 ``simple_spread_v3``'s is this with goals = landmarks,
    obstacles 0, and its communication columns ``ignored``."""

    n_goals: int
    n_teammates: int
    n_obstacles: int
    n_ignored: int = 0

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                raise ValueError(f"entity_layout: {field.name} must be an integer >= 0, got {value!r}")
        if self.n_goals < 1:
            raise ValueError("entity_layout: n_goals must be >= 1 (the actor assigns goals)")

    @property
    def obs_dim(self) -> int:
        return OWN_COLUMNS + ENTITY_COLUMNS * (self.n_goals + self.n_teammates + self.n_obstacles) + self.n_ignored

    @classmethod
    def of(cls, value: EntityLayout | dict[str, int] | list[int] | tuple[int, ...]) -> EntityLayout:
        """From a layout, a dict of its fields, or ``[n_goals, n_teammates, n_obstacles(, n_ignored)]``."""
        if isinstance(value, EntityLayout):
            return value
        if isinstance(value, dict):
            unknown = set(value) - {field.name for field in dataclasses.fields(cls)}
            if unknown:
                raise ValueError(f"entity_layout: unknown keys {sorted(unknown)}")
            return cls(**value)
        if isinstance(value, (list, tuple)) and len(value) in (3, 4):
            return cls(*value)
        raise ValueError(f"entity_layout: expected [n_goals, n_teammates, n_obstacles(, n_ignored)], got {value!r}")

    def split(self, observations: Rows) -> tuple[Rows, Rows, Rows, Rows]:
        """(rows, obs_dim) -> own (rows, 4), goals (rows, G, 2), teammates (rows, M, 2), obstacles (rows, O, 2);
        views of a torch tensor or a numpy array alike."""
        rows = observations.shape[0]
        bounds = [OWN_COLUMNS]
        for count in (self.n_goals, self.n_teammates, self.n_obstacles):
            bounds.append(bounds[-1] + ENTITY_COLUMNS * count)
        own = observations[:, :OWN_COLUMNS]
        goals, teammates, obstacles = (
            observations[:, start:stop].reshape(rows, -1, ENTITY_COLUMNS) for start, stop in zip(bounds, bounds[1:])
        )
        return own, goals, teammates, obstacles


def _mlp(sizes: list[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(fan_in, fan_out), nn.ReLU()]
    return nn.Sequential(*layers[:-1])


def _with_norm(offsets: th.Tensor) -> th.Tensor:
    """(..., 2) offsets -> (..., 3): the offset and its length."""
    return th.cat([offsets, offsets.norm(dim=-1, keepdim=True)], dim=-1)


def _segment_clearance(starts: th.Tensor, ends: th.Tensor, points: th.Tensor) -> th.Tensor:
    """Distance from each point to the segment start -> end; broadcast shapes (..., 2) -> (..., 1)."""
    along = ends - starts
    fraction = ((points - starts) * along).sum(-1, keepdim=True) / along.square().sum(-1, keepdim=True).clamp_min(1e-8)
    closest = starts + fraction.clamp(0.0, 1.0) * along
    return (points - closest).norm(dim=-1, keepdim=True)


def _pool(encoded: th.Tensor, dim: int) -> th.Tensor:
    """Mean and max over ``dim`` (a set; zeros for an empty one): (..., n, E, ...) -> (..., 2E)."""
    if encoded.shape[dim] == 0:
        shape = list(encoded.shape)
        del shape[dim]
        shape[-1] *= 2
        return encoded.new_zeros(shape)
    return th.cat([encoded.mean(dim), encoded.amax(dim)], dim=-1)


def log_sinkhorn(logits: th.Tensor, iterations: int) -> th.Tensor:
    """Sinkhorn normalisation in the log domain: (B, n, n) -> (B, n, n), rows and columns normalised in turn,
    rows last (so every row is a distribution)."""
    for _ in range(iterations):
        logits = logits - logits.logsumexp(dim=1, keepdim=True)  # columns sum to 1
        logits = logits - logits.logsumexp(dim=2, keepdim=True)  # rows sum to 1
    return logits


class EntityActor(nn.Module):
    """Deterministic actor mu(o_i) shared by all agents: (batch, n_agents, obs_dim) -> (batch, n_agents, action_dim)
    in [-1, 1], or rows (rows, obs_dim) -> (rows, action_dim) through ``rows``. See the module docstring.

    :param layout: where the entities sit in the observation (any counts can be given to ``rows`` instead)
    :param action_dim: action size
    :param embed_dim: width of the entity encoders
    :param net_arch: hidden sizes of the flight head
    :param sinkhorn_iterations: row-column normalisation rounds of the assignment
    :param detour_range: the obstacle clearances (from the segment between an agent and a goal) that the assignment's
        costs tell apart, from 0 to this (MUTAPP: a UAV touches a threat at 0.2)
    :param nearest_teammates: how many of the nearest teammates the flight head reads one by one (0: the pooled set
        only); fewer teammates than this fill their slots with zeros, flagged absent
    """

    detour_centres: th.Tensor
    shared = True  # one network for every agent, reading no agent index: any number of agents
    indexed = False

    def __init__(
        self,
        layout: EntityLayout,
        action_dim: int,
        embed_dim: int = 64,
        net_arch: list[int] | None = None,
        sinkhorn_iterations: int = 10,
        detour_range: float = 0.5,
        nearest_teammates: int = 0,
    ) -> None:
        super().__init__()
        if not isinstance(nearest_teammates, int) or nearest_teammates < 0:
            raise ValueError(f"nearest_teammates: expected an integer >= 0, got {nearest_teammates!r}")
        if action_dim != ACTION_COLUMNS:
            raise ValueError(
                f"action_space: the entity actor commands a planar velocity (2 columns, the observation's axes), the "
                f"env's actions have {action_dim}"
            )
        self.layout = layout
        self.embed_dim = embed_dim
        self.sinkhorn_iterations = sinkhorn_iterations
        self.nearest_teammates = nearest_teammates
        # Cost of agent u reaching goal t: the straight distance plus a learned correction, from that distance and,
        # summed over the obstacles, each one's clearance from the segment u -> t in a basis of hat functions at
        # DETOUR_WIDTH centres over [0, detour_range] (as SchNet expands distances in radial basis functions; turning
        # the scene changes neither). No network runs per (u, t, obstacle) triple: at N = 10, 400 of them a row.
        self.register_buffer("detour_centres", th.linspace(0.0, detour_range, DETOUR_WIDTH), persistent=False)
        self.detour_width = detour_range / (DETOUR_WIDTH - 1)
        self.cost_head = _mlp([1 + DETOUR_WIDTH, 2 * DETOUR_WIDTH, 1])
        self.log_temperature = nn.Parameter(th.tensor(math.log(0.05)))
        self.unmatched_cost = nn.Parameter(th.tensor(1.0))  # the cost of an agent left without a goal (M + 1 > G)
        # Flight: obstacles seen from i and from its goal (7), teammates with the goals their rows point at (8)
        self.obstacle_encoder = _mlp([7, embed_dim, embed_dim])
        self.teammate_encoder = _mlp([8, embed_dim, embed_dim])
        hidden = list(net_arch) if net_arch is not None else [128, 128]
        nearest_width = NEAREST_COLUMNS * nearest_teammates
        self.head = _mlp([2 + 1 + 4 * embed_dim + nearest_width, *hidden, ACTION_COLUMNS])

    def forward(self, observations: th.Tensor) -> th.Tensor:
        rows = observations.reshape(-1, observations.shape[-1])
        return self.rows(rows).reshape(*observations.shape[:-1], -1)

    def rows(self, observations: th.Tensor, layout: EntityLayout | None = None) -> th.Tensor:
        """Actions for observation rows (rows, obs_dim) laid out as ``layout`` (None: the actor's own)."""
        return self.decide(observations, layout)[0]

    def decide(self, observations: th.Tensor, layout: EntityLayout | None = None) -> tuple[th.Tensor, th.Tensor]:
        """(actions (rows, action_dim), log alpha (rows, n_goals)) for observation rows (rows, obs_dim)."""
        layout = layout or self.layout
        if observations.shape[-1] != layout.obs_dim:
            raise ValueError(
                f"observation: rows of size {observations.shape[-1]}, but the entity layout {layout} reads "
                f"{layout.obs_dim} columns"
            )
        own, goals, teammates, obstacles = layout.split(observations)
        rows, n_goals = goals.shape[:2]
        # Agents as i sees them: itself at the origin, then its teammates. (B, U, 2), U = M + 1
        agents = th.cat([own.new_zeros(rows, 1, 2), teammates], dim=1)
        n_agents = agents.shape[1]
        starts, ends = agents[:, :, None, :], goals[:, None, :, :]  # (B, U, 1, 2), (B, 1, G, 2)

        # 1. Assignment: cost (B, U, G)
        lengths = (ends - starts).norm(dim=-1, keepdim=True)  # (B, U, G, 1)
        if layout.n_obstacles:
            clearances = _segment_clearance(  # (B, U, G, O, 1)
                starts[:, :, :, None, :], ends[:, :, :, None, :], obstacles[:, None, None, :, :]
            )
            # hat functions: 1 at a centre, 0 from the next centre on (linear interpolation between centres)
            basis = (clearances - self.detour_centres).abs_().div_(-self.detour_width).add_(1.0).relu_()  # (B,U,G,O,D)
            detour = basis.sum(dim=3)  # (B, U, G, D)
        else:
            detour = lengths.new_zeros(*lengths.shape[:-1], DETOUR_WIDTH)
        cost = lengths[..., 0] + self.cost_head(th.cat([lengths, detour], dim=-1))[..., 0]
        if n_agents > n_goals:  # columns for the agents left without a goal, at a learned cost
            cost = th.cat([cost, self.unmatched_cost.expand(rows, n_agents, n_agents - n_goals)], dim=2)
        elif n_goals > n_agents:
            raise ValueError(f"entity layout {layout}: more goals than agents ({n_goals} > {n_agents})")
        plan = log_sinkhorn(-cost / self.log_temperature.exp(), self.sinkhorn_iterations)[:, :, :n_goals]
        log_alpha = plan[:, 0].log_softmax(dim=-1)  # row i over the real goals, (B, G)
        shares = plan.exp()  # (B, U, G)
        destinations = shares @ goals  # (B, U, 2): where each agent's row points
        goal = destinations[:, 0]  # (B, 2)

        # 2. Flight, in the goal's frame: x towards the goal, y to its left. Going round an obstacle on one side or
        # the other then turns on the sign of the obstacle's y, a step a ReLU network draws sharply (in world axes
        # it is the sign of a cross product, which it blurs into flying straight at the obstacle).
        distance = goal.norm(dim=-1, keepdim=True)  # (B, 1)
        forward = goal / distance.clamp_min(1e-6)
        frame = th.stack([forward, th.stack([-forward[:, 1], forward[:, 0]], dim=-1)], dim=1)  # (B, 2, 2) rows x, y

        def in_frame(offsets: th.Tensor) -> th.Tensor:  # (B, n, 2) -> (B, n, 2)
            return offsets @ frame.transpose(1, 2)

        if layout.n_obstacles:
            obstacle_features = th.cat(
                [
                    _with_norm(in_frame(obstacles)),
                    _with_norm(in_frame(goal[:, None] - obstacles)),
                    _segment_clearance(own.new_zeros(rows, 1, 2), goal[:, None], obstacles),
                ],
                dim=-1,
            )  # (B, O, 7)
            seen_obstacles = self.obstacle_encoder(obstacle_features)
        else:
            seen_obstacles = own.new_zeros(rows, 0, self.embed_dim)
        mates_goals = destinations[:, 1:]  # (B, M, 2)
        teammate_features = th.cat(
            [
                _with_norm(in_frame(teammates)),
                in_frame(mates_goals - teammates),
                _with_norm(in_frame(mates_goals - goal[:, None])),
            ],
            dim=-1,
        )  # (B, M, 8)
        seen_teammates = self.teammate_encoder(teammate_features)
        velocity = in_frame(own[:, None, :2])[:, 0]
        inputs = th.cat(
            [velocity, distance, _pool(seen_obstacles, 1), _pool(seen_teammates, 1), *self._nearest(teammate_features)],
            dim=-1,
        )
        local = th.tanh(self.head(inputs))  # (B, 2) in the goal's frame
        actions = (local[:, None] @ frame)[:, 0]  # back to the world's axes
        return actions / actions.norm(dim=-1, keepdim=True).clamp_min(1.0), log_alpha  # in the unit disc

    def _nearest(self, teammate_features: th.Tensor) -> list[th.Tensor]:
        """The features (B, M, 8) of the ``nearest_teammates`` nearest teammates (column 2 is the distance), nearest
        first, each with a presence flag: [(B, k * 9)], or [] for k = 0."""
        k = self.nearest_teammates
        if k == 0:
            return []
        rows, n_teammates = teammate_features.shape[:2]
        present = min(k, n_teammates)
        order = teammate_features[..., 2].topk(present, dim=1, largest=False).indices  # (B, present)
        nearest = teammate_features.gather(1, order[..., None].expand(-1, -1, teammate_features.shape[-1]))
        slots = th.cat([nearest, nearest.new_ones(rows, present, 1)], dim=-1)  # (B, present, 9)
        if present < k:
            slots = th.cat([slots, slots.new_zeros(rows, k - present, NEAREST_COLUMNS)], dim=1)
        return [slots.reshape(rows, -1)]


class EntityPolicy(MADDPGPolicy):
    """MADDPG/MATD3's policy with an :class:`EntityActor` (one actor for all agents, any counts); the critics are
    ``MlpPolicy``'s centralized ones.

    :param entity_layout: ``[n_goals, n_teammates, n_obstacles(, n_ignored)]`` of the observation (see
        ``EntityLayout``); None: MUTAPP's for the observation size and ``n_agents`` (goals = teammates + 1)
    :param embed_dim: width of the entity encoders
    :param sinkhorn_iterations: normalisation rounds of the assignment
    :param nearest_teammates: teammates the flight head reads one by one, nearest first (0: the pooled set only)
    Other arguments as :class:`MADDPGPolicy`; ``net_arch`` (or its ``"pi"``) sizes the actor's flight head.
    """

    actor: EntityActor  # type: ignore[assignment]

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        n_agents: int = 1,
        entity_layout: list[int] | dict[str, int] | None = None,
        embed_dim: int = 64,
        sinkhorn_iterations: int = 10,
        nearest_teammates: int = 0,
        **kwargs: Any,
    ) -> None:
        obs_dim = int(observation_space.shape[0]) if observation_space.shape else 0
        self.entity_layout = (
            mutapp_layout(obs_dim, n_agents) if entity_layout is None else EntityLayout.of(entity_layout)
        )
        if self.entity_layout.obs_dim != obs_dim:
            raise ValueError(
                f"entity_layout: {self.entity_layout} reads observations of size {self.entity_layout.obs_dim}, the "
                f"observation space has {obs_dim}"
            )
        self.embed_dim = embed_dim
        self.sinkhorn_iterations = sinkhorn_iterations
        self.nearest_teammates = nearest_teammates
        super().__init__(observation_space, action_space, lr_schedule, n_agents, **kwargs)

    def make_actors(self, action_dim: int, actor_arch: list[int]) -> tuple[Any, Any]:
        def actor() -> EntityActor:
            return EntityActor(
                self.entity_layout,
                action_dim,
                self.embed_dim,
                actor_arch,
                self.sinkhorn_iterations,
                nearest_teammates=self.nearest_teammates,
            )

        return actor(), actor()

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            entity_layout=dataclasses.asdict(self.entity_layout),
            embed_dim=self.embed_dim,
            sinkhorn_iterations=self.sinkhorn_iterations,
            nearest_teammates=self.nearest_teammates,
        )
        return data


def mutapp_layout(obs_dim: int, n_agents: int, n_targets: int | None = None) -> EntityLayout:
    """MUTAPP's layout (``stapp_sb3.envs.layout.ObservationLayout``) for ``n_agents`` UAVs (``n_targets``: None = as
    many): the threats fill what is left."""
    from stapp_sb3.envs.layout import ObservationLayout  # here only: the rest of maddpg/ knows nothing of MUTAPP

    n_targets = n_agents if n_targets is None else n_targets
    try:
        layout = ObservationLayout.with_threats_from(obs_dim, n_agents, n_targets)
    except ValueError as error:
        raise ValueError(f"entity_layout: {error}; give entity_layout=[n_goals, n_teammates, n_obstacles]") from None
    return EntityLayout(layout.n_targets, layout.n_uavs - 1, layout.n_threats)
