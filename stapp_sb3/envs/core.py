"""The maths of the MUTAPP task: kinematics, reward terms, collisions, coverage and completion.

Pure numpy functions over arrays of positions, vectorized over entities. This module is the one owner of these
quantities (``../shared/spec/mutapp.md``): the environment reports them through ``infos``, and evaluation, training
callbacks and MCAP logging read them from there.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.optimize import linear_sum_assignment

# Entity radii of the spec (world units).
UAV_RADIUS = 0.05
TARGET_RADIUS = 0.10
THREAT_RADIUS = 0.15
# Spawn area half-width; moving targets reflect off its border.
WORLD_HALF_WIDTH = 1.0


def cap_speed(actions: np.ndarray, max_speed: float) -> np.ndarray:
    """Velocity commands of paper eq. 6: ``v = max_speed * a``, scaled down so that ``|v| <= max_speed``.

    :param actions: (n_uavs, 2) actions
    :return: (n_uavs, 2) velocities
    """
    # v = max_speed * a / max(1, |a|): the same as scaling max_speed * a down to norm max_speed.
    norm = np.hypot(actions[:, 0], actions[:, 1])
    return actions * (max_speed / np.maximum(1.0, norm))[:, None]


def move_targets(positions: np.ndarray, velocities: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Constant-velocity targets reflecting off the spawn-area border.

    A component of the velocity is turned inwards when the target is past the border on that axis
    (``|x| > 1`` or ``|y| > 1``), so a target never drifts away.

    :param positions: (n_targets, 2)
    :param velocities: (n_targets, 2)
    :return: new positions and velocities, both (n_targets, 2)
    """
    positions = positions + velocities * dt
    outside = np.abs(positions) > WORLD_HALF_WIDTH
    velocities = np.where(outside, -np.sign(positions) * np.abs(velocities), velocities)
    return positions, velocities


def pair_distances(from_positions: np.ndarray, to_positions: np.ndarray) -> np.ndarray:
    """Euclidean distances, (n_from, 2) x (n_to, 2) -> (n_from, n_to)."""
    delta = to_positions[None, :, :] - from_positions[:, None, :]
    return np.hypot(delta[..., 0], delta[..., 1])


class StepTerms(NamedTuple):
    """Everything the spec defines on the positions of one step.

    ``r1`` is shared by all UAVs; ``r2``, ``r3``, the collision counts are per UAV (n_uavs,);
    ``covered_by[j]`` is the UAV covering target j (-1 if none), from a one-to-one assignment when one exists.
    """

    r1: float
    r2: np.ndarray
    r3: np.ndarray
    uav_collisions: np.ndarray
    threat_collisions: np.ndarray
    agent_agent_collisions: int
    agent_threat_collisions: int
    covered_by: np.ndarray
    task_complete: bool


class StepRules:
    """The spec's distance thresholds laid over the columns of a UAV-to-entity distance matrix.

    Columns are the stacked entities ``[targets, UAVs, threats]``, rows the UAVs. Built once per configuration,
    so that a step costs a handful of whole-matrix operations.
    """

    def __init__(
        self,
        n_uavs: int,
        n_targets: int,
        n_threats: int,
        sigma: float,
        uav_radius: float = UAV_RADIUS,
        target_radius: float = TARGET_RADIUS,
        threat_radius: float = THREAT_RADIUS,
    ) -> None:
        if not sigma >= 0:
            raise ValueError(f"sigma: expected a non-negative number, got {sigma!r}")
        if n_targets < 1:
            raise ValueError(f"n_targets: expected at least one target, got {n_targets}")
        self.n_targets = n_targets
        self.target_radius = target_radius
        n_entities = n_targets + n_uavs + n_threats
        uav_columns = slice(n_targets, n_targets + n_uavs)
        threat_columns = slice(n_targets + n_uavs, n_entities)
        own_column = (np.arange(n_uavs), n_targets + np.arange(n_uavs))
        # (n_uavs, n_entities) outer radius of each critical ring and each real-collision distance. -inf marks
        # a pair that never counts (targets, and each UAV's own column): d - (-inf) = inf, and d < -inf is False.
        self.rings = np.full((n_uavs, n_entities), -np.inf)
        self.rings[:, uav_columns] = 2 * uav_radius + sigma
        self.rings[:, threat_columns] = uav_radius + threat_radius + sigma
        self.rings[own_column] = -np.inf
        self.contact_distances = np.full((n_uavs, n_entities), -np.inf)
        self.contact_distances[:, uav_columns] = 2 * uav_radius
        self.contact_distances[:, threat_columns] = uav_radius + threat_radius
        self.contact_distances[own_column] = -np.inf
        # The rings, plus the target radius on the target columns: no distance below these means a step with no
        # penalty, no collision and no coverage, the common case.
        self.attention = self.rings.copy()
        self.attention[:, :n_targets] = target_radius
        # (n_entities, 2) column selector: a product with it sums the UAV columns and the threat columns at once.
        self.by_kind = np.zeros((n_entities, 2), dtype=np.int64)
        self.by_kind[uav_columns, 0] = 1
        self.by_kind[threat_columns, 1] = 1
        self._uncovered = np.full(n_targets, -1)

    def terms(self, distances: np.ndarray) -> StepTerms:
        """Reward terms (paper Algorithms 1-3), real collisions (eq. 5) and completion.

        :param distances: (n_uavs, n_entities) centre distances from each UAV to ``[targets, UAVs, threats]``
        """
        uav_to_target = distances[:, : self.n_targets]
        # ufunc reductions are called directly: ndarray.sum/min add a Python layer that costs more than these sums.
        # Algorithm 1: r1 = -sum_j min_i d(U_i, T_j), shared by all UAVs.
        nearest = np.minimum.reduce(uav_to_target, axis=0)
        r1 = -float(np.add.reduce(nearest))
        if np.count_nonzero(distances < self.attention):
            # Algorithms 2 and 3: r2_i = -sum_{j != i} max(0, 2 r_U + sigma - d_ij), r3_i = -sum_k max(0, r_U + r_D
            # + sigma - d_ik), as sums of min(0, d - ring): (n_uavs, n_entities) @ (n_entities, 2) -> [r2, r3].
            r2_r3 = np.minimum(0.0, distances - self.rings) @ self.by_kind
            collisions = (distances < self.contact_distances) @ self.by_kind  # (n_uavs, 2): UAV-UAV, UAV-threat
            agent_agent_collisions, agent_threat_collisions = np.add.reduce(collisions, axis=0).tolist()
            covered_by, task_complete = assign_coverage(uav_to_target < self.target_radius, uav_to_target)
        else:
            # Nothing inside a ring (real collisions are inside too, as sigma >= 0) nor a target: the common case.
            r2_r3 = np.zeros((len(distances), 2))
            collisions = np.zeros((len(distances), 2), dtype=np.int64)
            agent_agent_collisions = agent_threat_collisions = 0
            covered_by, task_complete = self._uncovered.copy(), False
        return StepTerms(
            r1,
            r2_r3[:, 0],
            r2_r3[:, 1],
            collisions[:, 0],
            collisions[:, 1],
            agent_agent_collisions // 2,  # each UAV-UAV pair was counted by both UAVs
            agent_threat_collisions,
            covered_by,
            task_complete,
        )


def step_terms(
    uav_to_target: np.ndarray,
    uav_to_uav: np.ndarray,
    uav_to_threat: np.ndarray,
    sigma: float,
    uav_radius: float = UAV_RADIUS,
    target_radius: float = TARGET_RADIUS,
    threat_radius: float = THREAT_RADIUS,
) -> StepTerms:
    """``StepRules.terms`` from the three distance matrices (for one-off use; an env keeps its ``StepRules``).

    :param uav_to_target: (n_uavs, n_targets) centre distances
    :param uav_to_uav: (n_uavs, n_uavs) centre distances (diagonal ignored)
    :param uav_to_threat: (n_uavs, n_threats) centre distances
    :param sigma: critical-area width
    """
    rules = StepRules(
        uav_to_uav.shape[0],
        uav_to_target.shape[1],
        uav_to_threat.shape[1],
        sigma,
        uav_radius,
        target_radius,
        threat_radius,
    )
    return rules.terms(np.concatenate([uav_to_target, uav_to_uav, uav_to_threat], axis=1))


def assign_coverage(covers: np.ndarray, uav_to_target: np.ndarray) -> tuple[np.ndarray, bool]:
    """Which UAV covers each target, and whether every target is covered by a *distinct* UAV.

    :param covers: (n_uavs, n_targets) bool, UAV centre within the target radius
    :param uav_to_target: (n_uavs, n_targets) distances, to name the nearest covering UAV
    :return: ``covered_by`` (n_targets,) int, -1 where no UAV covers; and the completion flag
    """
    nearest = np.where(covers, uav_to_target, np.inf).argmin(axis=0)
    covered_by = np.where(covers.any(axis=0), nearest, -1)
    if (covered_by < 0).any():
        return covered_by, False
    # Every target has some coverer: completion needs a one-to-one assignment (maximum bipartite matching).
    uav_index, target_index = linear_sum_assignment(covers.T, maximize=True)[::-1]
    if not covers[uav_index, target_index].all():
        return covered_by, False
    covered_by = np.empty(covers.shape[1], dtype=np.int64)
    covered_by[target_index] = uav_index
    return covered_by, True
