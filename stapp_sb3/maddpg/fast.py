"""Opt-in speed-ups of MADDPG/MATD3, each tested against the plain path it stands in for.

``NumpyActor``: ``predict`` for an ``MlpPolicy`` actor on the CPU, the actor's layers in numpy. Deciding for a
handful of agents is a few small matmuls, where torch's fixed cost per operation (dispatch, autograd bookkeeping,
tensor wrapping) is most of the time and numpy's is smaller. Use it where decisions are timed::

    from stapp_sb3.maddpg.fast import NumpyActor

    actions, _ = NumpyActor(model).predict(rows)  # as model.predict(rows, deterministic=True)

``NumpyEntityActor``: the entity policy's actor (``stapp_sb3.maddpg.entity.EntityActor``) in numpy, for the same
reason: one decision is some two hundred operations on arrays of a few hundred numbers each::

    from stapp_sb3.maddpg.fast import NumpyEntityActor

    actions = NumpyEntityActor(model.policy.actor).rows(rows, layout)  # as actor.rows(th.as_tensor(rows), layout)

The default ``MADDPG.predict`` stays SB3's torch path; ``stapp_sb3.policy`` (``stapp evaluate``, ``record``,
``load_policy``) flies MLP actors through ``NumpyActor`` and entity actors through ``NumpyEntityActor`` on the CPU.
``docs/benchmarks.md`` ("Decision time of learned policies", "The learned joint policy's decision") times both.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from torch import nn

from stapp_sb3.maddpg.entity import EntityActor, EntityLayout
from stapp_sb3.maddpg.policies import MultiAgentActor

_ACTIVATIONS: dict[type[nn.Module], Callable[[np.ndarray], np.ndarray]] = {
    nn.ReLU: lambda x: np.maximum(x, 0.0, out=x),
    nn.Tanh: lambda x: np.tanh(x, out=x),
}


class NumpyActor:
    """``model.predict`` on VecEnv rows through the actor's layers in numpy.

    The layers are numpy views of the parameters' own memory, so the optimizers' and polyak's in-place updates and
    ``load_state_dict`` show through; a new parameter tensor (``.to()``, another policy) is picked up at the next call.

    :param model: a MADDPG or MATD3 whose policy is an ``MlpPolicy`` (``MultiAgentActor``) with a ReLU or tanh
        activation, on the CPU
    """

    def __init__(self, model: Any) -> None:
        actor = model.policy.actor
        if not isinstance(actor, MultiAgentActor):
            raise ValueError(f"NumpyActor: needs an MlpPolicy's MultiAgentActor, the policy's actor is {type(actor)}")
        activation = _ACTIVATIONS.get(type(actor.net.activation))
        if activation is None:
            raise ValueError(f"NumpyActor: activation {type(actor.net.activation).__name__} is not ReLU or Tanh")
        self.activation: Callable[[np.ndarray], np.ndarray] = activation
        self.model = model
        self._views: tuple[int, list[tuple[np.ndarray, np.ndarray]]] | None = None

    def layers(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """(weight, bias) of each layer as numpy views, rebuilt when the parameter tensors are new ones."""
        net = self.model.policy.actor.net
        first = net.weights[0]
        if first.device.type != "cpu":
            raise ValueError(f"NumpyActor: the actor is on {first.device}, numpy reads CPU memory only")
        if self._views is None or self._views[0] != first.data_ptr():
            views = [(w.detach().numpy(), b.detach().numpy()) for w, b in zip(net.weights, net.biases)]
            self._views = (first.data_ptr(), views)
        return self._views[1]

    def forward(self, observations: np.ndarray) -> np.ndarray:
        """``MultiAgentActor.forward`` in numpy: (batch, group, obs_dim) -> (batch, group, action_dim) in [-1, 1]."""
        actor = self.model.policy.actor
        layers = self.layers()
        obs_dim = observations.shape[-1]
        weight, bias = layers[0]
        if actor.shared and not actor.indexed:
            hidden = observations.reshape(1, -1, obs_dim) @ weight + bias
        elif actor.shared:
            # The one-hot input adds row i of the first layer's index block: (batch, n, obs) @ W[:obs] + (W[obs:] + b)
            hidden = (observations @ weight[0, :obs_dim] + (weight[0, obs_dim:] + bias[0])).reshape(
                1, -1, bias.shape[-1]
            )
        else:
            hidden = np.matmul(observations.transpose(1, 0, 2), weight) + bias  # (agents, batch, hidden)
        last = len(layers) - 1
        self.activation(hidden)
        for layer in range(1, last + 1):
            weight, bias = layers[layer]
            hidden = np.matmul(hidden, weight) + bias
            hidden = self.activation(hidden) if layer < last else np.tanh(hidden, out=hidden)
        if actor.shared:
            return hidden.reshape(*observations.shape[:-1], -1)
        return hidden.transpose(1, 0, 2)

    def predict(
        self,
        observation: np.ndarray,
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """Actions in the env's bounds for VecEnv rows (rows, obs_dim), as ``model.predict`` gives them."""
        policy = self.model.policy
        rows = self.model.check_rows(observation)  # as model.predict refuses them
        group = policy._agents_per_group(rows.shape[0])
        joint = np.ascontiguousarray(rows, dtype=np.float32).reshape(rows.shape[0] // group, group, -1)
        actions = self.forward(joint).reshape(rows.shape[0], -1)
        return policy.unscale_action(actions), state  # from the tanh's [-1, 1], as SB3's predict


def _linear_layers(sequential: nn.Sequential) -> list[tuple[np.ndarray, np.ndarray]]:
    """(weight.T, bias) numpy views of an ``_mlp``'s Linear layers, ReLU between them."""
    return [
        (layer.weight.detach().numpy().T, layer.bias.detach().numpy())
        for layer in sequential
        if isinstance(layer, nn.Linear)
    ]


def _mlp(layers: list[tuple[np.ndarray, np.ndarray]], inputs: np.ndarray) -> np.ndarray:
    hidden = inputs
    for index, (weight, bias) in enumerate(layers):
        hidden = hidden @ weight + bias
        if index < len(layers) - 1:
            np.maximum(hidden, 0.0, out=hidden)
    return hidden


def _with_norm(offsets: np.ndarray) -> np.ndarray:
    return np.concatenate([offsets, np.sqrt((offsets * offsets).sum(-1, keepdims=True))], axis=-1)


def _segment_clearance(starts: np.ndarray, ends: np.ndarray, points: np.ndarray) -> np.ndarray:
    along = ends - starts
    fraction = ((points - starts) * along).sum(-1, keepdims=True) / np.maximum(
        (along * along).sum(-1, keepdims=True), 1e-8
    )
    offset = points - (starts + np.clip(fraction, 0.0, 1.0) * along)
    return np.sqrt((offset * offset).sum(-1, keepdims=True))


def _pool(encoded: np.ndarray) -> np.ndarray:
    """Mean and max over axis 1 (zeros for an empty set): (B, n, E) -> (B, 2E)."""
    if encoded.shape[1] == 0:
        return np.zeros((encoded.shape[0], 2 * encoded.shape[2]), encoded.dtype)
    return np.concatenate([encoded.mean(1), encoded.max(1)], axis=-1)


class NumpyEntityActor:
    """``EntityActor.rows`` in numpy, for deciding on the CPU (see ``EntityActor.decide`` for the maths; the same
    steps here, without the assignment's log-likelihood). The Sinkhorn normalisation runs on exp(logits) in float64,
    where the torch actor normalises log-probabilities in float32: the same plan, to float32 rounding.

    The layers are numpy views of the parameters' memory (training and ``load_state_dict`` show through).

    :param actor: the entity actor, on the CPU
    """

    def __init__(self, actor: EntityActor) -> None:
        if not isinstance(actor, EntityActor):
            raise ValueError(f"NumpyEntityActor: needs an EntityActor, got {type(actor)}")
        if actor.log_temperature.device.type != "cpu":
            raise ValueError(
                f"NumpyEntityActor: the actor is on {actor.log_temperature.device}, numpy reads CPU memory"
            )
        self.actor = actor
        self.cost_head = _linear_layers(actor.cost_head)
        self.obstacle_encoder = _linear_layers(actor.obstacle_encoder)
        self.teammate_encoder = _linear_layers(actor.teammate_encoder)
        self.head = _linear_layers(actor.head)
        self.centres = actor.detour_centres.numpy()

    def rows(self, observations: np.ndarray, layout: EntityLayout | None = None) -> np.ndarray:
        """Actions (rows, 2) in the unit disc for observation rows (rows, obs_dim) laid out as ``layout``."""
        actor = self.actor
        layout = layout or actor.layout
        observations = np.asarray(observations, dtype=np.float32)
        if observations.ndim != 2 or observations.shape[1] != layout.obs_dim:
            raise ValueError(
                f"observation: rows of shape {observations.shape}; the entity layout {layout} reads "
                f"{layout.obs_dim} columns"
            )
        rows = observations.shape[0]
        own, goals, teammates, obstacles = layout.split(observations)  # slicing and reshapes: numpy's too
        n_goals = goals.shape[1]
        agents = np.concatenate([np.zeros((rows, 1, 2), np.float32), teammates], axis=1)  # (B, U, 2)
        n_agents = agents.shape[1]
        if n_goals > n_agents:
            raise ValueError(f"entity layout {layout}: more goals than agents ({n_goals} > {n_agents})")
        starts, ends = agents[:, :, None, :], goals[:, None, :, :]
        offsets = ends - starts
        lengths = np.sqrt((offsets * offsets).sum(-1, keepdims=True))  # (B, U, G, 1)
        if layout.n_obstacles:
            clearances = _segment_clearance(starts[:, :, :, None], ends[:, :, :, None], obstacles[:, None, None])
            basis = np.maximum(1.0 - np.abs(clearances - self.centres) / actor.detour_width, 0.0)
            detour = basis.sum(3, dtype=np.float32)  # (B, U, G, D)
        else:
            detour = np.zeros((*lengths.shape[:-1], len(self.centres)), np.float32)
        cost = lengths[..., 0] + _mlp(self.cost_head, np.concatenate([lengths, detour], axis=-1))[..., 0]
        if n_agents > n_goals:
            unmatched = np.full((rows, n_agents, n_agents - n_goals), float(actor.unmatched_cost.detach()), np.float32)
            cost = np.concatenate([cost, unmatched], axis=2)
        # Sinkhorn on exp(-cost / tau): columns then rows normalised, rows last (EntityActor's log_sinkhorn)
        logits = -cost.astype(np.float64) / float(actor.log_temperature.detach().exp())
        plan = np.exp(logits - logits.max(axis=(1, 2), keepdims=True))
        for _ in range(actor.sinkhorn_iterations):
            plan /= plan.sum(axis=1, keepdims=True)
            plan /= plan.sum(axis=2, keepdims=True)
        shares = plan[:, :, :n_goals].astype(np.float32)
        destinations = shares @ goals  # (B, U, 2)
        goal = destinations[:, 0]
        distance = np.sqrt((goal * goal).sum(-1, keepdims=True))
        forward = goal / np.maximum(distance, 1e-6)
        frame = np.stack([forward, np.stack([-forward[:, 1], forward[:, 0]], axis=-1)], axis=1)  # (B, 2, 2)
        to_frame = frame.transpose(0, 2, 1)
        parts = [(own[:, None, :2] @ to_frame)[:, 0], distance]
        if layout.n_obstacles:
            obstacle_features = np.concatenate(
                [
                    _with_norm(obstacles @ to_frame),
                    _with_norm((goal[:, None] - obstacles) @ to_frame),
                    _segment_clearance(np.zeros((rows, 1, 2), np.float32), goal[:, None], obstacles),
                ],
                axis=-1,
            )
            seen_obstacles = _mlp(self.obstacle_encoder, obstacle_features)
        else:
            seen_obstacles = np.zeros((rows, 0, actor.embed_dim), np.float32)
        mates_goals = destinations[:, 1:]
        teammate_features = np.concatenate(
            [
                _with_norm(teammates @ to_frame),
                (mates_goals - teammates) @ to_frame,
                _with_norm((mates_goals - goal[:, None]) @ to_frame),
            ],
            axis=-1,
        )  # (B, M, 8)
        parts += [_pool(seen_obstacles), _pool(_mlp(self.teammate_encoder, teammate_features))]
        k = actor.nearest_teammates
        if k:
            present = min(k, teammate_features.shape[1])
            order = np.argsort(teammate_features[..., 2], axis=1, kind="stable")[:, :present]
            nearest = np.take_along_axis(teammate_features, order[..., None], axis=1)
            slots = np.zeros((rows, k, teammate_features.shape[-1] + 1), np.float32)
            slots[:, :present, :-1] = nearest
            slots[:, :present, -1] = 1.0
            parts.append(slots.reshape(rows, -1))
        local = np.tanh(_mlp(self.head, np.concatenate(parts, axis=-1)))
        actions = (local[:, None] @ frame)[:, 0]
        return actions / np.maximum(np.sqrt((actions * actions).sum(-1, keepdims=True)), 1.0)
