"""Opt-in speed-ups of MADDPG/MATD3, each tested against the plain path it stands in for.

``NumpyActor``: ``predict`` for an ``MlpPolicy`` actor on the CPU, the actor's layers in numpy. Deciding for a
handful of agents is a few small matmuls, where torch's fixed cost per operation (dispatch, autograd bookkeeping,
tensor wrapping) is most of the time and numpy's is smaller. Use it where decisions are timed::

    from stapp_sb3.maddpg.fast import NumpyActor

    actions, _ = NumpyActor(model).predict(rows)  # as model.predict(rows, deterministic=True)

The default ``MADDPG.predict`` stays SB3's torch path; ``docs/benchmarks.md`` ("Decision time of learned policies")
times both.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from torch import nn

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
