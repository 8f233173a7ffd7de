"""The maths of the MUTAPP task: kinematics, reward terms, collisions, coverage and completion.

Functions over numpy arrays of positions and distances, without state. This module is the one owner of these
quantities (the task definition in ``docs/environment.md``): the environment reports them through ``infos``, and
evaluation, training callbacks and MCAP logging read them from there.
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


def cap_speed(actions: np.ndarray, max_speed: float, out: np.ndarray | None = None) -> np.ndarray:
    """Velocity commands of paper eq. 6: ``v = max_speed * a``, scaled down so that ``|v| <= max_speed``.

    :param actions: (n_uavs, 2) actions
    :param out: (n_uavs, 2) float64 array to write the velocities into (a new one if None)
    :return: (n_uavs, 2) velocities
    """
    # v = max_speed * a / max(1, |a|): the same as scaling max_speed * a down to norm max_speed.
    norm = np.hypot(actions[:, 0], actions[:, 1])
    return np.multiply(actions, (max_speed / np.maximum(1.0, norm))[:, None], out=out)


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

    ``r1`` is shared by all UAVs; ``r2``, ``r3`` and the collision counts are lists with one entry per UAV;
    ``covered_by[j]`` is the UAV covering target j (-1 if none), from a one-to-one assignment when one exists.
    """

    r1: float
    r2: list[float]
    r3: list[float]
    uav_collisions: list[int]
    threat_collisions: list[int]
    agent_agent_collisions: int
    agent_threat_collisions: int
    covered_by: np.ndarray
    task_complete: bool


class StepRules:
    """The spec's distance thresholds laid over the columns of a UAV-to-entity distance matrix.

    Row i holds UAV i's distances to ``[targets, the other UAVs (in index order, skipping i), threats]``, the order
    of the observation. Built once per configuration, so that a step costs a handful of whole-matrix operations.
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
        if not sigma >= 0:  # NaN too
            raise ValueError(f"sigma: expected a non-negative number, got {sigma!r}")
        if n_targets < 1:
            raise ValueError(f"n_targets: expected at least one target, got {n_targets}")
        self.n_targets = n_targets
        self.target_radius = target_radius
        n_others = n_uavs - 1
        # Per column: the outer radius of the critical ring and the real-collision distance (eq. 5). -inf marks
        # the target columns, which never count: d - (-inf) = inf, and d < -inf is False.
        self.rings = np.array(
            [-np.inf] * n_targets
            + [2 * uav_radius + sigma] * n_others
            + [uav_radius + threat_radius + sigma] * n_threats
        )
        self.contact_distances = np.array(
            [-np.inf] * n_targets + [2 * uav_radius] * n_others + [uav_radius + threat_radius] * n_threats
        )
        # (n_uavs, n_columns): the rings, plus the target radius on the target columns. No distance below these
        # means a step with no penalty, no collision and no coverage, the common case. As sigma >= 0, real
        # collisions lie inside the rings. (A whole matrix compares faster than a broadcast row.)
        self.attention = np.tile(np.where(np.isinf(self.rings), target_radius, self.rings), (n_uavs, 1))
        # (n_columns, 2) column selector: a product with it sums the UAV columns and the threat columns at once.
        self.by_kind = np.zeros((n_targets + n_others + n_threats, 2))
        self.by_kind[n_targets : n_targets + n_others, 0] = 1
        self.by_kind[n_targets + n_others :, 1] = 1
        self._zeros = np.zeros(n_uavs)
        self._uncovered = np.full(n_targets, -1)

    def terms(self, distances: np.ndarray) -> StepTerms:
        """Reward terms (paper Algorithms 1-3), real collisions (eq. 5) and completion.

        :param distances: (n_uavs, n_columns) centre distances from each UAV to ``[targets, other UAVs, threats]``
        """
        uav_to_target = distances[:, : self.n_targets]
        # ufunc reductions are called directly: ndarray.sum/min add a Python layer that costs more than these sums.
        # Algorithm 1: r1 = -sum_j min_i d(U_i, T_j), shared by all UAVs.
        r1 = -float(np.add.reduce(np.minimum.reduce(uav_to_target, axis=0)))
        if not np.count_nonzero(distances < self.attention):  # nothing inside a ring nor a target: the common case
            zeros = self._zeros.tolist()
            return StepTerms(r1, zeros, zeros, [0] * len(zeros), [0] * len(zeros), 0, 0, self._uncovered.copy(), False)
        # Algorithms 2 and 3: r2_i = -sum_{j != i} max(0, 2 r_U + sigma - d_ij),
        # r3_i = -sum_k max(0, r_U + r_D + sigma - d_ik), as sums of min(0, d - ring):
        # (n_uavs, n_columns) @ (n_columns, 2) -> [r2, r3].
        r2, r3 = (np.minimum(0.0, distances - self.rings) @ self.by_kind).T.tolist()
        uav_collisions, threat_collisions = ((distances < self.contact_distances) @ self.by_kind).T.astype(int).tolist()
        covered_by, task_complete = assign_coverage(uav_to_target < self.target_radius, uav_to_target)
        return StepTerms(
            r1,
            r2,
            r3,
            uav_collisions,
            threat_collisions,
            sum(uav_collisions) // 2,  # each UAV-UAV pair was counted by both UAVs
            sum(threat_collisions),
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
    n_uavs = uav_to_uav.shape[0]
    rules = StepRules(
        n_uavs, uav_to_target.shape[1], uav_to_threat.shape[1], sigma, uav_radius, target_radius, threat_radius
    )
    to_others = uav_to_uav[~np.eye(n_uavs, dtype=bool)].reshape(n_uavs, n_uavs - 1)
    return rules.terms(np.concatenate([uav_to_target, to_others, uav_to_threat], axis=1))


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
