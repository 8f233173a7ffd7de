"""Observation encodings: what a policy network reads, computed by each UAV from its own observation.

The env's observation (the spec's layout, ``mutapp`` card) lists every entity in index order, so its size grows
with N and a network has to learn the target assignment from raw coordinates, a permutation problem that gets
harder with every UAV. ``AssignmentEncoding`` turns one UAV's observation into a fixed-size, ordered input:

    [own velocity (2), own position (2),
     assigned target relative to me (2), has a target (1),
     the k_uavs nearest other UAVs relative to me, nearest first (2 each), present (1 each),
     the k_threats nearest threat centres relative to me, nearest first (2 each), present (1 each)]

The assigned target is this UAV's column of the Hungarian assignment (``scipy.optimize.linear_sum_assignment``)
that minimizes the total straight-line distance from UAVs to targets. Each UAV solves it on its own observation,
which holds every UAV and target relative to itself; the cost matrix is translation-invariant, so all UAVs find
the same assignment (up to exact ties) and execution stays decentralized, from locations only. Missing entities
(fewer than k UAVs or threats, or no target left when N_T < N_U) are zeros with present = 0.

The env is not changed: ``EncodedObservations`` wraps a parallel env for training, and a model trained on it
records its encoding so that ``stapp_sb3.policy.load_policy`` encodes the env's observations the same way.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo.utils.wrappers import BaseParallelWrapper
from scipy.optimize import linear_sum_assignment

from stapp_sb3.envs.layout import ObservationLayout

ENCODINGS = ("spec", "assignment")


class AssignmentEncoding:
    """Encodes rows of spec observations, (M, ``observation_layout.obs_dim``), into (M, ``size``) float32.

    :param n_uavs, n_targets, n_threats: the counts of the observation layout (``ObservationLayout``)
    :param k_uavs: nearest other UAVs kept
    :param k_threats: nearest threats kept
    """

    name = "assignment"
    TARGET_COLUMNS = slice(4, 6)  # the assigned target relative to the UAV
    HAS_TARGET_COLUMN = 6

    def __init__(self, n_uavs: int, n_targets: int, n_threats: int, k_uavs: int = 3, k_threats: int = 3) -> None:
        self.observation_layout = ObservationLayout(n_uavs, n_targets, n_threats)
        self.n_uavs, self.n_targets, self.n_threats = n_uavs, n_targets, n_threats
        self.k_uavs, self.k_threats = k_uavs, k_threats
        self.input_size = self.observation_layout.obs_dim
        self.size = 4 + 3 + 3 * k_uavs + 3 * k_threats
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.size,), np.float32)
        # The first k of each group, nearest first, go into their (x, y) columns of the encoding.
        self._n_others = n_others = n_uavs - 1
        kept_others, kept_threats = min(k_uavs, n_others), min(k_threats, n_threats)
        self._kept_others, self._kept_threats = kept_others, kept_threats
        x_columns = np.r_[7 + 3 * np.arange(kept_others), 7 + 3 * k_uavs + 3 * np.arange(kept_threats)]
        self._xy_columns = np.stack([x_columns, x_columns + 1], axis=1).ravel()
        self._template = np.zeros(self.size, np.float32)
        self._template[x_columns + 2] = 1.0  # present: how many exist depends on the layout only

    @classmethod
    def for_env(cls, env: Any) -> AssignmentEncoding:
        layout = env.observation_layout
        return cls(layout.n_uavs, layout.n_targets, layout.n_threats)

    def assigned_targets(self, observations: np.ndarray) -> np.ndarray:
        """(M,) index of each row's assigned target, -1 for none."""
        m = observations.shape[0]
        targets = self.observation_layout.targets_of(observations)[:, None]  # (M, 1, N_T, 2)
        others = self.observation_layout.other_uavs_of(observations)
        uavs = np.concatenate([np.zeros((m, 1, 2), np.float32), others], axis=1)  # row 0 = me
        offsets = uavs[:, :, None, :] - targets
        cost = np.hypot(offsets[..., 0], offsets[..., 1])  # (M, N_U, N_T) distances
        assigned = [-1] * m
        for row in range(m):
            uav_rows, target_cols = linear_sum_assignment(cost[row])
            if uav_rows[0] == 0:  # rows come back sorted: UAV 0 (me) is first if it got a target
                assigned[row] = int(target_cols[0])
        return np.array(assigned)

    def encode(self, observations: np.ndarray) -> np.ndarray:
        observations = np.asarray(observations, dtype=np.float32)
        if observations.ndim != 2 or observations.shape[1] != self.input_size:
            raise ValueError(
                f"observations: expected shape (M, {self.input_size}) for {self.n_uavs} UAVs, {self.n_targets} "
                f"targets and {self.n_threats} threats, got {observations.shape}"
            )
        m = observations.shape[0]
        encoded = np.empty((m, self.size), np.float32)
        encoded[:] = self._template
        encoded[:, :4] = observations[:, self.observation_layout.own]
        assigned = self.assigned_targets(observations)
        has_target = assigned >= 0
        targets = self.observation_layout.targets_of(observations)
        rows = np.arange(m)
        encoded[:, self.TARGET_COLUMNS] = targets[rows, np.maximum(assigned, 0)] * has_target[:, None]
        encoded[:, self.HAS_TARGET_COLUMN] = has_target
        relative = self.observation_layout.obstacles_of(observations)  # (M, N_U - 1 + N_D, 2): UAVs, then threats
        squared = relative[..., 0] ** 2 + relative[..., 1] ** 2
        others = np.argsort(squared[:, : self._n_others], axis=1)[:, : self._kept_others]
        threats = self._n_others + np.argsort(squared[:, self._n_others :], axis=1)[:, : self._kept_threats]
        nearest = relative[rows[:, None], np.concatenate([others, threats], axis=1)]
        encoded[:, self._xy_columns] = nearest.reshape(m, -1)  # (M, kept UAVs + kept threats, 2) flattened
        return encoded


def make_encoding(name: str, env: Any) -> AssignmentEncoding | None:
    """The encoding called ``name`` for ``env``'s layout; None for "spec" (the env's own observations)."""
    if name == "spec":
        return None
    if name == "assignment":
        return AssignmentEncoding.for_env(env.unwrapped)
    raise ValueError(f"observation_encoding: expected one of {', '.join(ENCODINGS)}, got {name!r}")


class EncodedObservations(BaseParallelWrapper):
    """A parallel env whose observations are ``encoding.encode`` of the wrapped env's, all UAVs at once."""

    def __init__(self, env: Any, encoding: AssignmentEncoding) -> None:
        super().__init__(env)
        self.encoding = encoding
        self.observation_spaces = dict.fromkeys(env.possible_agents, encoding.observation_space)

    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def _encoded(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        if not observations:
            return observations
        agents = list(observations)
        return dict(zip(agents, self.encoding.encode(np.stack([observations[a] for a in agents]))))

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        observations, infos = self.env.reset(seed=seed, options=options)
        return self._encoded(observations), infos

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        observations, rewards, terminations, truncations, infos = self.env.step(actions)
        return self._encoded(observations), rewards, terminations, truncations, infos
