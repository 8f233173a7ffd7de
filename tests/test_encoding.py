import itertools

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from stapp_sb3 import mutapp_v0
from stapp_sb3.envs.encoding import AssignmentEncoding, EncodedObservations, make_encoding
from stapp_sb3.vec import make_vec_env


def observations_of(env, seed):
    observations, _ = env.reset(seed=seed)
    return np.stack([observations[agent] for agent in env.agents])


def brute_force_assignment(env):
    """Target of each UAV in the assignment of least total distance, over every injective map."""
    distances = np.linalg.norm(env.uav_positions[:, None] - env.target_positions[None], axis=-1)
    best, best_cost = None, np.inf
    for uavs in itertools.permutations(range(env.n_uavs), env.n_targets):  # uavs[j] covers target j
        cost = distances[list(uavs), range(env.n_targets)].sum()
        if cost < best_cost:
            best, best_cost = uavs, cost
    assigned = np.full(env.n_uavs, -1)
    assigned[list(best)] = range(env.n_targets)
    return assigned


@pytest.mark.parametrize("n_uavs,n_targets,n_threats", [(3, 3, 2), (5, 5, 4), (5, 3, 4), (2, 2, 1)])
def test_each_uav_finds_the_optimal_assignment_from_its_own_observation(n_uavs, n_targets, n_threats):
    env = mutapp_v0.raw_env(n_uavs=n_uavs, n_targets=n_targets, n_threats=n_threats)
    encoding = AssignmentEncoding.for_env(env)
    for seed in range(20):
        rows = observations_of(env, seed)
        np.testing.assert_array_equal(encoding.assigned_targets(rows), brute_force_assignment(env))


def test_encoded_fields():
    env = mutapp_v0.raw_env(n_uavs=2, n_targets=1, n_threats=1)
    encoding = AssignmentEncoding.for_env(env)
    rows = observations_of(env, 4)
    encoded = encoding.encode(rows)
    assert encoded.shape == (2, encoding.size) == (2, 4 + 3 + 3 * 3 + 3 * 3)
    assert encoded.dtype == np.float32
    np.testing.assert_array_equal(encoded[:, :4], rows[:, :4])
    assigned = brute_force_assignment(env)
    for uav in range(2):
        target, other, threats = encoded[uav, 4:7], encoded[uav, 7:16].reshape(3, 3), encoded[uav, 16:25].reshape(3, 3)
        if assigned[uav] == 0:
            np.testing.assert_allclose(target, [*(env.target_positions[0] - env.uav_positions[uav]), 1], atol=1e-6)
        else:
            np.testing.assert_array_equal(target, [0, 0, 0])  # one target for two UAVs: the other has none
        np.testing.assert_allclose(other[0], [*(env.uav_positions[1 - uav] - env.uav_positions[uav]), 1], atol=1e-6)
        np.testing.assert_array_equal(other[1:], 0)  # absent UAVs
        np.testing.assert_allclose(threats[0], [*(env.threat_positions[0] - env.uav_positions[uav]), 1], atol=1e-6)
        np.testing.assert_array_equal(threats[1:], 0)
    assert sorted(encoded[:, 6]) == [0, 1]


def test_nearest_entities_come_first():
    env = mutapp_v0.raw_env(n_uavs=6, n_threats=5)
    encoding = AssignmentEncoding.for_env(env)
    encoded = encoding.encode(observations_of(env, 11))
    for start in (7, 16):
        block = encoded[:, start : start + 9].reshape(-1, 3, 3)
        np.testing.assert_array_equal(block[..., 2], 1)
        distances = np.linalg.norm(block[..., :2], axis=-1)
        assert np.all(np.diff(distances, axis=1) >= 0)
    # The nearest threat is the nearest of all five.
    threat_distances = np.linalg.norm(env.threat_positions[None] - env.uav_positions[:, None], axis=-1)
    np.testing.assert_allclose(np.linalg.norm(encoded[:, 16:18], axis=1), threat_distances.min(axis=1), atol=1e-6)


def test_wrong_observation_shape_is_an_error():
    encoding = AssignmentEncoding(3, 3, 2)
    with pytest.raises(ValueError, match=r"observations: expected shape \(M, 18\)"):
        encoding.encode(np.zeros((3, 17), np.float32))
    with pytest.raises(ValueError, match="observation_encoding: expected one of spec, assignment"):
        make_encoding("sorted", mutapp_v0.raw_env())


def test_wrapper_is_a_parallel_env():
    env = EncodedObservations(mutapp_v0.parallel_env(), AssignmentEncoding(3, 3, 2))
    parallel_api_test(env, num_cycles=60)
    observations, _ = env.reset(seed=0)
    assert all(env.observation_space(agent).contains(observations[agent]) for agent in env.agents)


def test_vec_env_rows_are_the_encoded_observations_of_the_same_layouts():
    encoded_vec = make_vec_env(n_envs=2, seed=9, observation_encoding="assignment", n_uavs=4, n_threats=3)
    spec_vec = make_vec_env(n_envs=2, seed=9, n_uavs=4, n_threats=3)
    encoded, spec = encoded_vec.reset(), spec_vec.reset()
    assert encoded.shape == (8, AssignmentEncoding(4, 4, 3).size)
    np.testing.assert_array_equal(encoded, AssignmentEncoding(4, 4, 3).encode(spec))
    actions = np.random.default_rng(0).uniform(-1, 1, (8, 2)).astype(np.float32)
    np.testing.assert_array_equal(
        encoded_vec.step(actions)[0], AssignmentEncoding(4, 4, 3).encode(spec_vec.step(actions)[0])
    )
    assert encoded_vec.get_attr("n_uavs") == [4] * 8


def test_worker_processes_give_the_same_encoded_and_shielded_rows():
    rows = {}
    for num_cpus in (0, 2):
        vec_env = make_vec_env(
            4, num_cpus, seed=3, observation_encoding="assignment", shield=True, n_uavs=4, n_threats=3
        )
        actions = np.random.default_rng(0).uniform(-1, 1, (16, 2)).astype(np.float32)
        rows[num_cpus] = (vec_env.reset(), vec_env.step(actions)[0])
        vec_env.close()
    for first, second in zip(rows[0], rows[2]):
        np.testing.assert_array_equal(first, second)
