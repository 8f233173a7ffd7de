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
    velocities = max_speed * actions
    speed = np.sqrt(np.einsum("ij,ij->i", velocities, velocities))
    scale = np.minimum(1.0, max_speed / np.maximum(speed, 1e-12))
    return velocities * scale[:, None]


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
    return np.sqrt(np.einsum("ijk,ijk->ij", delta, delta))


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


def step_terms(
    uav_to_target: np.ndarray,
    uav_to_uav: np.ndarray,
    uav_to_threat: np.ndarray,
    sigma: float,
    uav_radius: float = UAV_RADIUS,
    target_radius: float = TARGET_RADIUS,
    threat_radius: float = THREAT_RADIUS,
) -> StepTerms:
    """Reward terms (paper Algorithms 1-3), real collisions (eq. 5) and completion, from distance matrices.

    :param uav_to_target: (n_uavs, n_targets) centre distances
    :param uav_to_uav: (n_uavs, n_uavs) centre distances (diagonal ignored)
    :param uav_to_threat: (n_uavs, n_threats) centre distances
    :param sigma: critical-area width
    """
    n_uavs = uav_to_uav.shape[0]
    # Algorithm 1: r1 = -sum_j min_i d(U_i, T_j), shared by all UAVs.
    r1 = -float(uav_to_target.min(axis=0).sum()) if uav_to_target.size else 0.0
    # Algorithm 2: r2_i = -sum_{j != i} max(0, 2 r_U + sigma - d_ij). The diagonal is pushed out of range.
    others = uav_to_uav + np.diag(np.full(n_uavs, np.inf))
    r2 = -np.maximum(0.0, 2 * uav_radius + sigma - others).sum(axis=1)
    # Algorithm 3: r3_i = -sum_k max(0, r_U + r_D + sigma - d_ik).
    r3 = -np.maximum(0.0, uav_radius + threat_radius + sigma - uav_to_threat).sum(axis=1)

    uav_collisions = (others < 2 * uav_radius).sum(axis=1)
    threat_collisions = (uav_to_threat < uav_radius + threat_radius).sum(axis=1)
    covered_by, task_complete = assign_coverage(uav_to_target < target_radius, uav_to_target)
    return StepTerms(
        r1=r1,
        r2=r2,
        r3=r3,
        uav_collisions=uav_collisions,
        threat_collisions=threat_collisions,
        agent_agent_collisions=int(uav_collisions.sum()) // 2,
        agent_threat_collisions=int(threat_collisions.sum()),
        covered_by=covered_by,
        task_complete=task_complete,
    )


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
