"""The MUTAPP ParallelEnv: PettingZoo API, seeding, pickling, rewards, episode end, dynamics and bad input."""

from __future__ import annotations

import inspect
import math
import pickle

import numpy as np
import pytest
from conftest import make_scenario
from pettingzoo.test import api_test, parallel_api_test

from stapp_sb3.envs import mutapp_v0, raw_env
from stapp_sb3.envs.mutapp import current_arguments

# Every constructor keyword with a non-default value, so a pickle round trip that drops one is caught.
NON_DEFAULT_KWARGS = {
    "n_uavs": 4,
    "n_targets": 2,
    "n_threats": 3,
    "sigma": 0.2,
    "max_steps": 7,
    "target_speed": 0.3,
    "max_speed": 1.5,
    "dt": 0.05,
    "action_noise": 0.01,
    "render_mode": "rgb_array",
    "uav_radius": 0.04,
    "target_radius": 0.12,
    "threat_radius": 0.1,
}
STILL = np.zeros(2, dtype=np.float32)


def _still_actions(env):
    return {agent: STILL for agent in env.agents}


def _rollout(env, seed, n_episodes, action_seed=0):
    """Observations, rewards and ends of whole episodes; only the first reset is seeded."""
    action_rng = np.random.default_rng(action_seed)
    record = []
    for episode in range(n_episodes):
        observations, _ = env.reset(seed=seed if episode == 0 else None)
        record.append(np.stack(list(observations.values())))
        while env.agents:
            actions = {agent: action_rng.uniform(-1, 1, 2).astype(np.float32) for agent in env.agents}
            observations, rewards, terminations, truncations, _ = env.step(actions)
            record.append(np.stack(list(observations.values())))
            record.append(np.array([list(rewards.values()), list(terminations.values()), list(truncations.values())]))
    return record


# --- PettingZoo API -------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"n_uavs": 5, "n_targets": 3, "n_threats": 0},
        {"n_uavs": 2, "n_threats": 4, "target_speed": 0.2, "action_noise": 0.02, "max_steps": 5, "sigma": 0.0},
    ],
)
def test_parallel_api(kwargs):
    parallel_api_test(mutapp_v0.parallel_env(**kwargs), num_cycles=200)


def test_aec_api():
    api_test(mutapp_v0.env(), num_cycles=100)


def test_spaces_follow_the_spec():
    env = raw_env(n_uavs=4, n_targets=2, n_threats=3)
    assert env.possible_agents == ["uav_0", "uav_1", "uav_2", "uav_3"]
    # own velocity 2 + own position 2 + 2 * 2 targets + 2 * 3 other UAVs + 2 * 3 threats
    assert env.observation_space("uav_2").shape == (20,)
    assert env.observation_space("uav_2").dtype == np.float32
    action_space = env.action_space("uav_0")
    assert action_space.shape == (2,)
    np.testing.assert_array_equal(action_space.low, [-1, -1])
    np.testing.assert_array_equal(action_space.high, [1, 1])


def test_observation_layout():
    env = raw_env(n_uavs=2, n_targets=1, n_threats=1)
    scenario = make_scenario([[0.1, 0.2], [-0.3, 0.4]], [[0.5, -0.5]], [[0.0, 0.0]])
    observations, _ = env.reset(options={"scenario": scenario})
    # [velocity, position, target - own, other UAV - own, threat - own]
    np.testing.assert_allclose(observations["uav_0"], [0, 0, 0.1, 0.2, 0.4, -0.7, -0.4, 0.2, -0.1, -0.2], atol=1e-7)
    np.testing.assert_allclose(observations["uav_1"], [0, 0, -0.3, 0.4, 0.8, -0.9, 0.4, -0.2, 0.3, -0.4], atol=1e-7)
    observations, *_ = env.step({"uav_0": np.array([0.6, 0.0]), "uav_1": STILL})
    # After the move (UAV 0 at (0.16, 0.2)), with its velocity (0.6, 0).
    np.testing.assert_allclose(observations["uav_0"][:6], [0.6, 0, 0.16, 0.2, 0.34, -0.7], atol=1e-6)
    np.testing.assert_allclose(observations["uav_1"][6:8], [0.46, -0.2], atol=1e-6)


# --- seeding and pickling -------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kwargs", [{}, {"n_uavs": 4, "target_speed": 0.2, "action_noise": 0.05}])
def test_same_seed_same_multi_episode_rollout(kwargs):
    first = _rollout(raw_env(max_steps=20, **kwargs), seed=7, n_episodes=3)
    second = _rollout(raw_env(max_steps=20, **kwargs), seed=7, n_episodes=3)
    assert len(first) == len(second)
    for a, b in zip(first, second):
        np.testing.assert_array_equal(a, b)
    other = _rollout(raw_env(max_steps=20, **kwargs), seed=8, n_episodes=3)
    assert not np.array_equal(first[0], other[0])
    # The later, unseeded episodes continue the seeded stream: they differ from the first one and between seeds.
    later = 1 + 2 * 20
    assert not np.array_equal(first[0], first[later])
    assert not np.array_equal(first[later], other[later])


def test_pickle_keeps_every_constructor_argument():
    parameters = inspect.signature(raw_env.__init__).parameters
    assert set(NON_DEFAULT_KWARGS) == set(parameters) - {"self"}
    for name, value in NON_DEFAULT_KWARGS.items():
        assert value != parameters[name].default, name
    env = raw_env(**NON_DEFAULT_KWARGS)
    copy = pickle.loads(pickle.dumps(env))
    assert copy.config == NON_DEFAULT_KWARGS
    assert (copy.n_uavs, copy.n_targets, copy.n_threats, copy.max_steps) == (4, 2, 3, 7)
    assert (copy.sigma, copy.target_speed, copy.max_speed, copy.dt, copy.action_noise) == (0.2, 0.3, 1.5, 0.05, 0.01)
    assert copy.render_mode == "rgb_array"
    assert copy.sizes == {"agent": 0.04, "target": 0.12, "threat": 0.1}
    assert copy.observation_space("uav_0").shape == (4 + 4 + 6 + 6,)
    copy.reset(seed=0)
    copy.close()


def test_config_rebuilds_the_env():
    env = raw_env(**NON_DEFAULT_KWARGS)
    assert raw_env(**env.config).config == env.config


# --- rewards --------------------------------------------------------------------------------------------------------


def _first_step(env, scenario, actions=None):
    env.reset(options={"scenario": scenario})
    return env.step(actions or _still_actions(env))


def test_r1_reward_on_a_fixed_layout():
    env = raw_env(n_uavs=2, n_threats=1)
    scenario = make_scenario([[-0.5, -0.5], [0.5, -0.5]], [[-0.5, 0.1], [0.5, 0.5]], [[0.0, 0.5]])
    _, rewards, _, _, infos = _first_step(env, scenario)
    # Nearest-UAV distances: 0.6 (target 0, UAV 0) and 1.0 (target 1, UAV 1); no ring is reached.
    assert rewards == pytest.approx({"uav_0": -1.6, "uav_1": -1.6})
    assert infos["uav_0"]["r1"] == pytest.approx(-1.6)
    assert infos["uav_0"]["r2"] == 0 and infos["uav_0"]["r3"] == 0


def test_rewards_use_the_positions_after_the_move():
    env = raw_env(n_uavs=1, n_threats=0, max_steps=5)
    scenario = make_scenario([[0.0, 0.0]], [[0.5, 0.0]])
    _, rewards, *_ = _first_step(env, scenario, {"uav_0": np.array([1.0, 0.0])})
    assert rewards["uav_0"] == pytest.approx(-0.4)


@pytest.mark.parametrize(
    ("sigma", "uav_gap", "threat_gap", "r2", "r3"),
    [
        (0.1, 0.15, 0.25, -0.05, -0.05),  # both inside their rings (0.2 and 0.3)
        (0.1, 0.25, 0.35, 0.0, 0.0),  # both outside
        (0.0, 0.15, 0.25, 0.0, 0.0),  # sigma 0: the rings shrink to the collision distances 0.1 and 0.2
        (0.0, 0.08, 0.18, -0.02, -0.02),  # sigma 0, overlapping
    ],
)
def test_r2_r3_rewards_inside_and_outside_the_critical_ring(sigma, uav_gap, threat_gap, r2, r3):
    env = raw_env(n_uavs=3, n_targets=1, n_threats=1, sigma=sigma)
    # UAVs 0 and 1 at uav_gap; UAV 2 alone at threat_gap below the threat; the target on UAV 2's side, 0.5 away.
    uavs = [[-0.5, 0.0], [-0.5 + uav_gap, 0.0], [0.5, -threat_gap]]
    scenario = make_scenario(uavs, [[0.5, -threat_gap - 0.5]], [[0.5, 0.0]])
    _, rewards, _, _, infos = _first_step(env, scenario)
    assert [infos[a]["r2"] for a in env.possible_agents] == pytest.approx([r2, r2, 0.0], abs=1e-12)
    assert [infos[a]["r3"] for a in env.possible_agents] == pytest.approx([0.0, 0.0, r3], abs=1e-12)
    assert list(rewards.values()) == pytest.approx([-0.5 + r2, -0.5 + r2, -0.5 + r3])


def test_retired_arguments_load_at_their_inert_value_only():
    """A recorded env config of an earlier version (reward_mode, uav_penalty_weight) flies the same env when it
    holds the value the env now always has, and is refused, named, otherwise."""
    recorded = {"n_uavs": 4, "sigma": 0.2, "reward_mode": "mixed", "uav_penalty_weight": 1.0}
    assert current_arguments(recorded, "model.zip") == {"n_uavs": 4, "sigma": 0.2}
    assert recorded["reward_mode"] == "mixed"  # the caller's mapping is left as it was
    with pytest.raises(ValueError, match=r"model.zip: env argument 'reward_mode' was retired .* got 'global'"):
        current_arguments({"reward_mode": "global"}, "model.zip")
    with pytest.raises(ValueError, match=r"run/config.yaml: env argument 'uav_penalty_weight' .* got 10"):
        current_arguments({"uav_penalty_weight": 10}, "run/config.yaml")
    with pytest.raises(TypeError, match="reward_mode"):
        raw_env(reward_mode="mixed")  # the constructor itself has no such argument


def test_collision_counts_in_infos():
    env = raw_env(n_uavs=3, n_targets=1, n_threats=1, sigma=0.0)
    uavs = [[-0.5, 0.0], [-0.42, 0.0], [0.5, -0.18]]
    _, _, _, _, infos = _first_step(env, make_scenario(uavs, [[0.5, -0.8]], [[0.5, 0.0]]))
    assert [infos[a]["uav_collisions"] for a in env.possible_agents] == [1, 1, 0]
    assert [infos[a]["threat_collisions"] for a in env.possible_agents] == [0, 0, 1]
    assert infos["uav_0"]["agent_agent_collisions"] == 1
    assert infos["uav_0"]["agent_threat_collisions"] == 1
    assert not any(infos[a]["task_complete"] for a in env.possible_agents)


# --- episode end ----------------------------------------------------------------------------------------------------


def test_one_uav_covering_two_targets_is_not_complete():
    env = raw_env(n_uavs=2, n_threats=0)
    # UAV 0 is 0.05 from target 0 and 0.07 from target 1; UAV 1 is far away.
    scenario = make_scenario([[0.05, 0.0], [-0.8, -0.8]], [[0.0, 0.0], [0.12, 0.0]])
    _, _, terminations, truncations, infos = _first_step(env, scenario)
    assert terminations == {"uav_0": False, "uav_1": False}
    assert not any(truncations.values())
    assert not infos["uav_0"]["task_complete"]
    np.testing.assert_array_equal(infos["uav_0"]["covered_by"], [0, 0])
    assert env.agents == ["uav_0", "uav_1"]


def test_completion_with_distinct_uavs_terminates():
    env = raw_env(n_uavs=2, n_threats=0)
    # UAV 0 covers both targets, UAV 1 only target 0: the one-to-one assignment exists (1 -> 0, 0 -> 1).
    scenario = make_scenario([[0.08, 0.0], [-0.03, 0.0]], [[0.0, 0.0], [0.12, 0.0]])
    _, _, terminations, truncations, infos = _first_step(env, scenario)
    assert terminations == {"uav_0": True, "uav_1": True}
    assert truncations == {"uav_0": False, "uav_1": False}
    assert infos["uav_0"]["task_complete"] and infos["uav_0"]["TimeLimit.truncated"] is False
    np.testing.assert_array_equal(infos["uav_1"]["covered_by"], [1, 0])
    assert env.agents == []


def test_truncation_at_max_steps():
    env = raw_env(n_uavs=2, n_threats=0, max_steps=3)
    env.reset(options={"scenario": make_scenario([[-0.8, -0.8], [0.8, -0.8]], [[0.0, 0.5], [0.5, 0.5]])})
    for _ in range(2):
        _, _, terminations, truncations, infos = env.step(_still_actions(env))
        assert not any(terminations.values()) and not any(truncations.values())
        assert infos["uav_0"]["TimeLimit.truncated"] is False
    _, _, terminations, truncations, infos = env.step(_still_actions(env))
    assert truncations == {"uav_0": True, "uav_1": True}
    assert terminations == {"uav_0": False, "uav_1": False}
    assert all(infos[a]["TimeLimit.truncated"] is True for a in ("uav_0", "uav_1"))
    assert env.agents == [] and env.steps == 3
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})


def test_completion_on_the_last_step_is_a_termination_not_a_truncation():
    env = raw_env(n_uavs=1, n_threats=0, max_steps=1)
    _, _, terminations, truncations, infos = _first_step(env, make_scenario([[0.0, 0.0]], [[0.02, 0.0]]))
    assert terminations == {"uav_0": True} and truncations == {"uav_0": False}
    assert infos["uav_0"]["TimeLimit.truncated"] is False
    assert env.agents == []


# --- dynamics -------------------------------------------------------------------------------------------------------


def test_moving_targets_reflect_at_the_border():
    env = raw_env(n_uavs=2, n_threats=0)
    scenario = make_scenario(
        [[0.0, 0.0], [0.0, -0.5]], [[0.95, 0.0], [-0.95, 0.98]], target_velocities=[[1.0, 0.5], [-1.0, 0.5]]
    )
    _first_step(env, scenario)
    np.testing.assert_allclose(env.target_positions, [[1.05, 0.05], [-1.05, 1.03]])
    np.testing.assert_allclose(env.target_velocities, [[-1.0, 0.5], [1.0, -0.5]])
    env.step(_still_actions(env))
    np.testing.assert_allclose(env.target_positions, [[0.95, 0.1], [-0.95, 0.98]])


def test_random_heading_at_target_speed():
    env = raw_env(target_speed=0.3)
    env.reset(seed=1)
    np.testing.assert_allclose(np.linalg.norm(env.target_velocities, axis=1), [0.3, 0.3, 0.3])
    before = env.target_positions
    env.step(_still_actions(env))
    np.testing.assert_allclose(env.target_positions - before, env.target_velocities * 0.1)
    assert not np.array_equal(env.threat_positions, env.target_positions[:2])


@pytest.mark.parametrize(
    ("max_speed", "action", "velocity"),
    [
        (1.0, [1.0, 1.0], [math.sqrt(0.5), math.sqrt(0.5)]),  # norm sqrt 2 -> 1
        (1.0, [0.3, 0.4], [0.3, 0.4]),  # norm 0.5: unchanged
        (2.0, [0.6, 0.8], [1.2, 1.6]),  # norm exactly max_speed
        (2.0, [-1.0, 1.0], [-math.sqrt(2), math.sqrt(2)]),
    ],
)
def test_speed_cap_is_on_the_norm(max_speed, action, velocity):
    env = raw_env(n_uavs=1, n_threats=0, max_speed=max_speed)
    scenario = make_scenario([[0.0, 0.0]], [[0.5, 0.5]])
    observations, _, _, _, infos = _first_step(env, scenario, {"uav_0": np.array(action, dtype=np.float32)})
    np.testing.assert_allclose(observations["uav_0"][:2], velocity, rtol=1e-6)
    np.testing.assert_allclose(env.uav_positions[0], np.array(velocity) * 0.1, rtol=1e-6)
    assert infos["uav_0"]["path_length"] == pytest.approx(0.1 * math.hypot(*velocity))


def test_action_noise_comes_from_the_seeded_generator():
    scenario = make_scenario([[0.0, 0.0], [0.5, 0.5]], [[0.9, 0.9], [-0.9, 0.9]])
    np.random.seed(123)
    global_state = np.random.get_state()[1].copy()
    env = raw_env(n_uavs=2, n_threats=0, action_noise=0.05)
    env.reset(seed=11, options={"scenario": scenario})
    env.step(_still_actions(env))
    # A scenario reset draws nothing, so the first step's noise is the first draw of a generator seeded with 11.
    expected_noise = np.random.default_rng(11).normal(0.0, 0.05, size=(2, 2))
    np.testing.assert_allclose(env.uav_positions, np.array([[0.0, 0.0], [0.5, 0.5]]) + expected_noise)
    np.testing.assert_array_equal(np.random.get_state()[1], global_state)


def test_no_noise_by_default():
    env = raw_env(n_uavs=1, n_threats=0)
    _first_step(env, make_scenario([[0.2, 0.3]], [[0.9, 0.9]]))
    np.testing.assert_array_equal(env.uav_positions, [[0.2, 0.3]])


def test_n50_runs():
    env = raw_env(n_uavs=50, n_threats=4)
    observations, _ = env.reset(seed=0)
    assert observations["uav_49"].shape == (4 + 100 + 98 + 8,)
    _, rewards, *_ = env.step({agent: np.ones(2, dtype=np.float32) for agent in env.agents})
    assert len(rewards) == 50 and all(np.isfinite(list(rewards.values())))


# --- bad input ------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_uavs": 0}, "n_uavs"),
        ({"n_uavs": -2}, "n_uavs"),
        ({"n_uavs": 2.0}, "n_uavs"),
        ({"n_uavs": True}, "n_uavs"),
        ({"n_targets": 0}, "n_targets"),
        ({"n_targets": False}, "n_targets"),
        ({"n_uavs": 2, "n_targets": 3}, "n_targets"),
        ({"n_threats": -1}, "n_threats"),
        ({"n_threats": True}, "n_threats"),
        ({"n_threats": "2"}, "n_threats"),
        ({"sigma": -0.1}, "sigma"),
        ({"sigma": float("nan")}, "sigma"),
        ({"sigma": "0.1"}, "sigma"),
        ({"max_steps": 0}, "max_steps"),
        ({"max_steps": True}, "max_steps"),
        ({"max_steps": 10.5}, "max_steps"),
        ({"target_speed": -0.1}, "target_speed"),
        ({"target_speed": float("inf")}, "target_speed"),
        ({"max_speed": 0.0}, "max_speed"),
        ({"max_speed": -1.0}, "max_speed"),
        ({"max_speed": float("inf")}, "max_speed"),
        ({"dt": 0.0}, "dt"),
        ({"dt": float("nan")}, "dt"),
        ({"action_noise": -0.01}, "action_noise"),
        ({"action_noise": np.float64("nan")}, "action_noise"),
        ({"uav_radius": -0.05}, "uav_radius"),
        ({"uav_radius": 0.0}, "uav_radius"),
        ({"target_radius": -0.1}, "target_radius"),
        ({"threat_radius": float("-inf")}, "threat_radius"),
        ({"threat_radius": True}, "threat_radius"),
        ({"render_mode": "human"}, "render_mode"),
    ],
)
def test_invalid_constructor_values(kwargs, match):
    with pytest.raises(ValueError, match=match):
        raw_env(**kwargs)


def test_numpy_integers_are_counts():
    env = raw_env(n_uavs=np.int64(4), n_targets=np.int32(2), max_steps=np.int64(9))
    assert (env.n_uavs, env.n_targets, env.max_steps) == (4, 2, 9)


@pytest.mark.parametrize(
    ("actions", "match"),
    [
        ({"uav_0": np.zeros(3), "uav_1": STILL}, "actions"),
        ({"uav_0": np.zeros((1, 2)), "uav_1": np.zeros((1, 2))}, "actions"),
        ({"uav_0": 0.5, "uav_1": 0.5}, "actions"),
        ({"uav_0": [0.1, 0.2, 0.3], "uav_1": STILL}, "actions"),
        ({"uav_0": "up", "uav_1": STILL}, "actions"),
        ({"uav_0": STILL}, "uav_1"),
        ({"uav_0": STILL, "uav_1": np.array([np.nan, 0.0])}, r"actions\['uav_1'\]: non-finite"),
        ({"uav_0": np.array([0.0, np.inf]), "uav_1": STILL}, r"actions\['uav_0'\]: non-finite"),
    ],
)
def test_invalid_actions(actions, match):
    env = raw_env(n_uavs=2)
    env.reset(seed=0)
    before = env.uav_positions
    with pytest.raises(ValueError, match=match):
        env.step(actions)
    np.testing.assert_array_equal(env.uav_positions, before)
    assert env.steps == 0


@pytest.mark.parametrize(
    ("actions", "match"),
    [
        ({"uav_0": STILL, "uav_1": np.zeros(3)}, r"actions\['uav_1'\]: expected shape \(2,\), got \(3,\)"),
        ({"uav_0": np.zeros((1, 2)), "uav_1": np.zeros((1, 2))}, r"actions\['uav_0'\]: expected shape \(2,\)"),
        ({"uav_0": STILL, "uav_1": "up"}, r"actions\['uav_1'\]"),
    ],
)
def test_invalid_action_names_the_agent(actions, match):
    env = raw_env(n_uavs=2)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(actions)


def test_state_is_entity_positions_then_velocities():
    env = raw_env(n_uavs=2, n_targets=1, n_threats=1)
    env.reset(options={"scenario": make_scenario([[0.1, 0.2], [-0.3, 0.4]], [[0.5, -0.5]], [[0.0, 0.0]])})
    env.step({"uav_0": np.array([0.6, 0.0]), "uav_1": STILL})
    state = env.state()
    assert state.dtype == np.float32 and state.shape == env.state_space.shape
    # [target, UAV 0 (moved by 0.06), UAV 1, threat], then the velocities of UAV 0 and UAV 1.
    np.testing.assert_allclose(state, [0.5, -0.5, 0.16, 0.2, -0.3, 0.4, 0, 0, 0.6, 0, 0, 0], atol=1e-7)


def test_later_steps_leave_kept_observations_and_infos_alone():
    env = raw_env(n_uavs=3, max_steps=30)
    observations, _ = env.reset(seed=3)
    kept = [observations]
    copies = [{agent: observation.copy() for agent, observation in observations.items()}]
    kept_covered, copied_covered = [], []
    action_rng = np.random.default_rng(0)
    while env.agents:
        actions = {agent: action_rng.uniform(-1, 1, 2).astype(np.float32) for agent in env.agents}
        observations, _, _, _, infos = env.step(actions)
        kept.append(observations)
        copies.append({agent: observation.copy() for agent, observation in observations.items()})
        kept_covered.append(infos["uav_0"]["covered_by"])
        copied_covered.append(infos["uav_0"]["covered_by"].copy())
    for observations, copied in zip(kept, copies):
        for agent in observations:
            np.testing.assert_array_equal(observations[agent], copied[agent])
    for covered_by, copied in zip(kept_covered, copied_covered):
        np.testing.assert_array_equal(covered_by, copied)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"agents": [[0.0, 0.0], [0.5, 0.5], [-0.5, 0.5], [0.1, 0.1]]}, r"options\['scenario'\]\.agents: 4 entries"),
        ({"threats": []}, r"options\['scenario'\]\.threats: 0 entries"),
        ({"targets": [[0.0, 0.0], [0.5, 0.5], [0.1, 0.1], [0.2, 0.2]]}, r"options\['scenario'\]\.targets: 4 targets"),
        ({"agents": [[0.0, 0.0, 0.0], [0.5, 0.5], [0.1, 0.1]]}, r"options\['scenario'\]\.agents"),
        ({"agents": [[0.0, "NaN"], [0.5, 0.5], [0.1, 0.1]]}, r"options\['scenario'\]\.agents"),
        ({"agents": [[0.0, float("nan")], [0.5, 0.5], [0.1, 0.1]]}, r"options\['scenario'\]\.agents: non-finite"),
        ({"target_velocities": [[0.1, 0.0]]}, r"options\['scenario'\]\.target_velocities"),
        ({"id": 3}, r"options\['scenario'\]\.id"),
        ({"colour": "red"}, r"options\['scenario'\]\.colour: unknown field"),
    ],
)
def test_malformed_reset_scenario(change, match):
    env = raw_env()
    scenario = make_scenario(
        [[0.0, 0.0], [0.5, 0.5], [-0.5, 0.5]], [[0.9, 0.9], [-0.9, 0.9], [0.9, -0.9]], [[0.0, 0.5], [0.5, 0.0]]
    )
    with pytest.raises(ValueError, match=match):
        env.reset(options={"scenario": {**scenario, **change}})


def test_reset_scenario_missing_field():
    env = raw_env(n_uavs=1, n_threats=0)
    with pytest.raises(ValueError, match=r"options\['scenario'\]\.targets: missing"):
        env.reset(options={"scenario": {"agents": [[0.0, 0.0]], "threats": []}})


# --- rendering ------------------------------------------------------------------------------------------------------


def test_rgb_array_frame():
    env = raw_env(render_mode="rgb_array")
    env.reset(seed=0)
    env.step(_still_actions(env))
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    assert frame.shape[0] > 100 and frame.shape[1] > 100
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 2
    env.close()


def test_no_render_mode_renders_nothing():
    env = raw_env()
    env.reset(seed=0)
    assert env.render() is None


def test_actions_that_are_not_a_dict_of_the_agents_are_refused_by_name():
    env = raw_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="actions: expected a dict of agent name -> action, got ndarray"):
        env.step(np.zeros((3, 2)))
    actions = {agent: np.zeros(2) for agent in env.agents}
    with pytest.raises(ValueError, match=r"actions: unknown agent 'uav_9' \(the env's agents: uav_0, uav_1, uav_2\)"):
        env.step({**actions, "uav_9": np.zeros(2)})
