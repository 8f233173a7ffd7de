"""``ActionRowsWrapper``: a parallel env that changes the UAVs' commands, as one array of rows, before each step."""

from __future__ import annotations

from typing import Any

import numpy as np
from pettingzoo.utils.wrappers import BaseParallelWrapper


class ActionRowsWrapper(BaseParallelWrapper):
    """Passes every well-formed action dict through ``change(actions, observations)``, both (N, ·) in agent order,
    the observations those the wrapper last returned, before the wrapped env steps. Malformed action dicts go to the
    env unchanged, whose checks name the agent and what is wrong."""

    def __init__(self, env: Any) -> None:
        super().__init__(env)
        self._observations: dict[str, np.ndarray] = {}

    def change(self, actions: np.ndarray, observations: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        self._observations, infos = self.env.reset(seed=seed, options=options)
        return self._observations, infos

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        agents = self.env.agents
        if all(agent in actions and np.shape(actions[agent]) == (2,) for agent in agents):
            rows = np.stack([np.asarray(actions[agent], dtype=np.float32) for agent in agents])
            if np.isfinite(rows).all():
                observations = np.stack([self._observations[agent] for agent in agents])
                actions = dict(zip(agents, self.change(rows, observations)))
        self._observations, *rest = self.env.step(actions)
        return (self._observations, *rest)  # type: ignore[return-value]
