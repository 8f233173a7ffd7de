"""The numpy maths of ``stapp_sb3.envs.core`` against numbers computed by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stapp_sb3.envs.core import StepRules, assign_coverage, cap_speed, move_targets, pair_distances, step_terms


def test_cap_speed_scales_by_the_norm_not_per_component():
    actions = np.array([[1.0, 1.0], [0.3, 0.4], [0.0, 0.0], [-1.0, 0.0]])
    velocities = cap_speed(actions, max_speed=2.0)
    # (2, 2) has norm 2 sqrt 2 -> scaled to norm 2; (0.6, 0.8) has norm 1 < 2 -> unchanged.
    np.testing.assert_allclose(velocities, [[math.sqrt(2), math.sqrt(2)], [0.6, 0.8], [0.0, 0.0], [-2.0, 0.0]])


def test_move_targets_reflects_at_the_border():
    positions = np.array([[0.95, 0.0], [-0.95, 0.98], [0.0, 0.0]])
    velocities = np.array([[1.0, 0.5], [-1.0, 0.5], [0.2, -0.1]])
    moved, reflected = move_targets(positions, velocities, dt=0.1)
    np.testing.assert_allclose(moved, [[1.05, 0.05], [-1.05, 1.03], [0.02, -0.01]])
    np.testing.assert_allclose(reflected, [[-1.0, 0.5], [1.0, -0.5], [0.2, -0.1]])
    # Still outside on the next step: the velocity stays pointed inwards (no flip-flop).
    moved, reflected = move_targets(np.array([[1.2, 0.0]]), np.array([[-0.5, 0.0]]), dt=0.1)
    np.testing.assert_allclose(moved, [[1.15, 0.0]])
    np.testing.assert_allclose(reflected, [[-0.5, 0.0]])


def test_pair_distances():
    distances = pair_distances(np.array([[0.0, 0.0], [1.0, 1.0]]), np.array([[3.0, 4.0], [1.0, 0.0], [1.0, 1.0]]))
    np.testing.assert_allclose(distances, [[5.0, 1.0, math.sqrt(2)], [math.sqrt(13), 1.0, 0.0]])


def _terms(uavs, targets, threats, sigma):
    uavs, targets, threats = (np.asarray(points, dtype=float).reshape(-1, 2) for points in (uavs, targets, threats))
    return step_terms(pair_distances(uavs, targets), pair_distances(uavs, uavs), pair_distances(uavs, threats), sigma)


def test_r1_sums_the_nearest_uav_distance_of_each_target():
    # Target 0 is 0.6 from UAV 0 (1.17 from UAV 1), target 1 is 1.0 from UAV 1 (1.41 from UAV 0); no ring reached.
    terms = _terms([[-0.5, -0.5], [0.5, -0.5]], [[-0.5, 0.1], [0.5, 0.5]], [[0.0, 0.5]], sigma=0.1)
    assert terms.r1 == pytest.approx(-1.6)
    np.testing.assert_array_equal(terms.r2, [0.0, 0.0])
    np.testing.assert_array_equal(terms.r3, [0.0, 0.0])


@pytest.mark.parametrize(
    ("gap", "sigma", "penalty", "collisions"),
    [
        (0.15, 0.1, 0.05, 0),  # inside the ring 0.05 + 0.05 + 0.1 = 0.2, no real collision
        (0.25, 0.1, 0.0, 0),  # outside the ring
        (0.15, 0.0, 0.0, 0),  # sigma 0: the ring is the collision distance 0.1
        (0.08, 0.0, 0.02, 1),  # sigma 0, overlapping: 0.1 - 0.08, and a real collision
        (0.08, 0.1, 0.12, 1),
    ],
)
def test_r2_uav_uav_critical_ring(gap, sigma, penalty, collisions):
    terms = _terms([[0.0, 0.0], [gap, 0.0], [0.0, 0.9]], [[0.5, 0.9]], [], sigma)
    np.testing.assert_allclose(terms.r2, [-penalty, -penalty, 0.0], atol=1e-12)
    np.testing.assert_array_equal(terms.uav_collisions, [collisions, collisions, 0])
    assert terms.agent_agent_collisions == collisions


@pytest.mark.parametrize(
    ("gap", "sigma", "penalty", "collisions"),
    [
        (0.25, 0.1, 0.05, 0),  # inside the ring 0.05 + 0.15 + 0.1 = 0.3
        (0.35, 0.1, 0.0, 0),
        (0.25, 0.0, 0.0, 0),  # sigma 0: the ring is the collision distance 0.2
        (0.18, 0.0, 0.02, 1),
        (0.18, 0.1, 0.12, 1),
    ],
)
def test_r3_uav_threat_critical_ring(gap, sigma, penalty, collisions):
    # Two threats on either side of UAV 0, at the same gap: both count.
    terms = _terms([[0.0, 0.0], [0.0, 0.9]], [[0.5, 0.9]], [[gap, 0.0], [-gap, 0.0]], sigma)
    np.testing.assert_allclose(terms.r3, [-2 * penalty, 0.0], atol=1e-12)
    np.testing.assert_array_equal(terms.threat_collisions, [2 * collisions, 0])
    assert terms.agent_threat_collisions == 2 * collisions


def test_one_uav_on_two_targets_is_not_complete():
    covers = np.array([[True, True], [False, False]])
    distances = np.array([[0.05, 0.07], [0.9, 0.9]])
    covered_by, complete = assign_coverage(covers, distances)
    np.testing.assert_array_equal(covered_by, [0, 0])
    assert not complete


def test_completion_finds_the_one_to_one_assignment():
    # UAV 0 covers both targets (nearer to target 0), UAV 1 only target 0: the assignment must be 1 -> 0, 0 -> 1.
    covers = np.array([[True, True], [True, False]])
    distances = np.array([[0.02, 0.08], [0.05, 0.5]])
    covered_by, complete = assign_coverage(covers, distances)
    np.testing.assert_array_equal(covered_by, [1, 0])
    assert complete


def test_uncovered_target_reports_minus_one():
    covers = np.array([[True, False], [False, False], [False, False]])
    covered_by, complete = assign_coverage(covers, np.array([[0.01, 0.5], [0.7, 0.8], [0.9, 0.9]]))
    np.testing.assert_array_equal(covered_by, [0, -1])
    assert not complete


def test_fewer_targets_than_uavs_complete_with_spare_uavs():
    terms = _terms([[0.0, 0.0], [0.5, 0.5], [-0.5, 0.5]], [[0.03, 0.04]], [], sigma=0.1)
    assert terms.task_complete
    np.testing.assert_array_equal(terms.covered_by, [0])
    assert terms.r1 == pytest.approx(-0.05)


def _reference_terms(uavs, targets, threats, sigma, r_u=0.05, r_t=0.10, r_d=0.15):
    """The spec's formulas written out pair by pair, to check the vectorized form against."""
    r1 = -sum(min(math.dist(u, t) for u in uavs) for t in targets)
    r2 = [
        -sum(max(0.0, 2 * r_u + sigma - math.dist(u, v)) for j, v in enumerate(uavs) if j != i)
        for i, u in enumerate(uavs)
    ]
    r3 = [-sum(max(0.0, r_u + r_d + sigma - math.dist(u, d)) for d in threats) for u in uavs]
    uav_hits = [sum(math.dist(u, v) < 2 * r_u for j, v in enumerate(uavs) if j != i) for i, u in enumerate(uavs)]
    threat_hits = [sum(math.dist(u, d) < r_u + r_d for d in threats) for u in uavs]
    return r1, r2, r3, uav_hits, threat_hits


@pytest.mark.parametrize("sigma", [0.0, 0.1, 0.3])
def test_vectorized_terms_match_the_pairwise_formulas(sigma):
    rng = np.random.default_rng(1)
    for trial in range(200):
        # Half cramped (rings, collisions, coverage all happen), half spread out (mostly nothing happens).
        half_width = 0.4 if trial % 2 else 1.0
        uavs, targets, threats = (rng.uniform(-half_width, half_width, (count, 2)) for count in (4, 3, 2))
        terms = _terms(uavs, targets, threats, sigma)
        r1, r2, r3, uav_hits, threat_hits = _reference_terms(uavs, targets, threats, sigma)
        assert terms.r1 == pytest.approx(r1, abs=1e-12)
        np.testing.assert_allclose(terms.r2, r2, atol=1e-12)
        np.testing.assert_allclose(terms.r3, r3, atol=1e-12)
        np.testing.assert_array_equal(terms.uav_collisions, uav_hits)
        np.testing.assert_array_equal(terms.threat_collisions, threat_hits)
        assert terms.agent_agent_collisions == sum(uav_hits) // 2
        assert terms.agent_threat_collisions == sum(threat_hits)


def test_step_rules_reject_a_negative_sigma():
    with pytest.raises(ValueError, match="sigma"):
        StepRules(3, 3, 2, sigma=-0.1)


def test_coverage_names_the_nearest_coverer_and_the_lowest_index_on_a_tie():
    # Target 0: UAV 1 (0.05) is nearer than UAV 0 (0.08). Target 1: UAVs 2 and 3 both at 0.0625. Target 2: nobody.
    uavs = [[0.08, 0.0], [-0.05, 0.0], [0.5, 0.5625], [0.5, 0.4375]]
    terms = _terms(uavs, [[0.0, 0.0], [0.5, 0.5], [-0.5, -0.5]], [], sigma=0.1)
    np.testing.assert_array_equal(terms.covered_by, [1, 2, -1])
    assert not terms.task_complete


def test_coverage_matches_assign_coverage_on_random_layouts():
    rng = np.random.default_rng(2)
    completions = 0
    for _ in range(300):
        # A box this small covers some targets most of the time, and all of them one time in five.
        uavs, targets = rng.uniform(-0.2, 0.2, (4, 2)), rng.uniform(-0.2, 0.2, (3, 2))
        terms = _terms(uavs, targets, [], sigma=0.1)
        uav_to_target = pair_distances(uavs, targets)
        covered_by, complete = assign_coverage(uav_to_target < 0.1, uav_to_target)
        np.testing.assert_array_equal(terms.covered_by, covered_by)
        assert terms.task_complete == complete
        completions += complete
    assert completions > 10


def test_step_rules_columns_skip_the_own_uav():
    # Row i: [targets, the other UAVs, threats]. UAV 0 is 0.15 from UAV 1 (inside the ring 0.2) and far from UAV 2.
    rules = StepRules(3, 1, 1, sigma=0.1)
    distances = np.array([[1.0, 0.15, 0.9, 1.0], [1.0, 0.15, 0.8, 1.0], [1.0, 0.9, 0.8, 1.0]])
    terms = rules.terms(distances)
    np.testing.assert_allclose(terms.r2, [-0.05, -0.05, 0.0], atol=1e-12)
    np.testing.assert_array_equal(terms.r3, [0.0, 0.0, 0.0])
    assert terms.r1 == -1.0
