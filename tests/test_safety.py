"""SafetyFilter: no UAV enters a threat disc or another UAV, whatever the policy asks; free actions pass untouched."""

from __future__ import annotations

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from stapp_sb3 import mutapp_v0
from stapp_sb3.envs import load_scenarios
from stapp_sb3.policy import RandomPolicy, load_policy
from stapp_sb3.rollout import run_episode
from stapp_sb3.safety import SafetyFilter, ShieldedActions


class TowardsFirstThreat:
    """Flies every UAV at full speed straight into threat 0 (the worst case for the filter)."""

    name = "kamikaze"

    def __init__(self, threat_column: int) -> None:
        self.threat_column = threat_column

    def reset(self) -> None:
        pass

    def act(self, observations: np.ndarray) -> np.ndarray:
        towards = observations[:, self.threat_column : self.threat_column + 2]
        return towards / np.linalg.norm(towards, axis=1, keepdims=True)


def test_no_collision_even_when_the_policy_aims_at_a_threat(public_scenario_files):
    scenarios = load_scenarios(next(path for path in public_scenario_files if path.name == "public-n5d4.json"))
    env = mutapp_v0.parallel_env(n_uavs=5, n_threats=4)
    threat_column = 4 + 2 * 5 + 2 * 4
    raw = [run_episode(env, TowardsFirstThreat(threat_column), layout) for layout in scenarios.layouts[:10]]
    assert sum(record.agent_threat_collisions.sum() for record in raw) > 0  # the unfiltered policy does collide
    shielded = SafetyFilter.for_env(TowardsFirstThreat(threat_column), env)
    for layout in scenarios.layouts[:10]:
        record = run_episode(env, shielded, layout)
        assert record.agent_threat_collisions.sum() == 0 and record.agent_agent_collisions.sum() == 0


def test_random_policy_collides_less_with_the_filter():
    env = mutapp_v0.parallel_env(n_uavs=5, n_threats=4)
    shielded = SafetyFilter.for_env(RandomPolicy(0), env)
    for seed in range(5):
        record = run_episode(env, shielded, seed=seed)
        assert record.agent_threat_collisions.sum() == 0 and record.agent_agent_collisions.sum() == 0


def test_free_actions_pass_unchanged():
    env = mutapp_v0.parallel_env(n_uavs=2, n_targets=1, n_threats=1)
    scenario = {"agents": [[-0.8, -0.8], [0.8, 0.8]], "targets": [[0.0, 0.5]], "threats": [[0.5, -0.5]]}
    observations, _ = env.reset(options={"scenario": scenario})
    stacked = np.stack([observations[agent] for agent in env.agents])
    actions = np.array([[0.6, 0.0], [0.0, -0.6]], dtype=np.float32)

    class Fixed:
        name = "fixed"

        def reset(self) -> None:
            pass

        def act(self, observations: np.ndarray) -> np.ndarray:
            return actions

    np.testing.assert_allclose(SafetyFilter.for_env(Fixed(), env).act(stacked), actions, atol=1e-6)


def test_shield_suffix_in_policy_specs():
    env = mutapp_v0.parallel_env()
    policy = load_policy("random+shield", env)
    assert isinstance(policy, SafetyFilter) and policy.name == "random+shield"
    with pytest.raises(ValueError, match="no such model file"):
        load_policy("nothing-here.zip+shield", env)


def test_shielded_env_executes_what_the_filtered_policy_would():
    threat_column = 4 + 2 * 5 + 2 * 4
    policy = TowardsFirstThreat(threat_column)
    env = mutapp_v0.parallel_env(n_uavs=5, n_threats=4)
    expected = run_episode(env, SafetyFilter.for_env(policy, env), seed=3)
    shielded_env = ShieldedActions(mutapp_v0.parallel_env(n_uavs=5, n_threats=4))
    parallel_api_test(ShieldedActions(mutapp_v0.parallel_env()), num_cycles=60)
    observations, _ = shielded_env.reset(seed=3)
    positions = [shielded_env.unwrapped.uav_positions.copy()]
    while shielded_env.agents:
        actions = policy.act(np.stack([observations[agent] for agent in shielded_env.agents]))
        observations, *_ = shielded_env.step(dict(zip(shielded_env.agents, actions)))
        positions.append(shielded_env.unwrapped.uav_positions.copy())
    np.testing.assert_allclose(np.stack(positions), expected.agents, atol=1e-6)
    assert expected.agent_threat_collisions.sum() == 0


def test_shielded_env_keeps_the_env_errors():
    env = ShieldedActions(mutapp_v0.parallel_env())
    env.reset(seed=0)
    with pytest.raises(ValueError, match="uav_0"):
        env.step({"uav_0": np.array([np.nan, 0.0]), "uav_1": np.zeros(2), "uav_2": np.zeros(2)})
    with pytest.raises(ValueError, match=r"uav_1.*\(3,\)"):
        env.step({"uav_0": np.zeros(2), "uav_1": np.zeros(3), "uav_2": np.zeros(2)})


def test_shield_suffix_on_a_policy_already_behind_the_filter_adds_nothing():
    policy = load_policy("matd3-assign-n3d2+shield", mutapp_v0.parallel_env())
    assert isinstance(policy, SafetyFilter) and not isinstance(policy.policy, SafetyFilter)


def test_a_uav_steered_into_a_threat_slides_along_its_edge():
    env = mutapp_v0.parallel_env(n_uavs=1, n_targets=1, n_threats=1)
    scenario = {"agents": [[0.0, -0.2105]], "targets": [[0.0, 0.6]], "threats": [[0.0, 0.0]]}  # at the filter's edge
    observations, _ = env.reset(options={"scenario": scenario})
    into_the_threat = np.array([[0.05, 1.0]], dtype=np.float32) / np.hypot(0.05, 1.0)  # almost straight at its centre
    filtered = SafetyFilter.for_env(None, env).filter(observations["uav_0"][None], into_the_threat)
    assert np.hypot(*filtered[0]) > 0.99  # about the speed asked for, not a stop
    assert filtered[0, 0] > 0.9  # mostly along the edge, to the side the command leaned to
    next_position = np.array([0.0, -0.2105]) + filtered[0] * env.unwrapped.max_speed * env.unwrapped.dt
    assert np.hypot(*next_position) >= 0.05 + 0.15


class TowardsTarget:
    """Flies every UAV at full speed straight at target 0, whatever lies between."""

    name = "straight"

    def reset(self) -> None:
        pass

    def act(self, observations: np.ndarray) -> np.ndarray:
        towards = observations[:, 4:6]
        return towards / np.linalg.norm(towards, axis=1, keepdims=True)


@pytest.mark.parametrize("offset", [0.0, 0.003, -0.003])
def test_a_uav_whose_target_is_behind_a_threat_goes_round_it(offset):
    # Straight at the centre (offset 0) or leaning a little either way: sliding back and forth, or stopping, would
    # hold the UAV at the disc edge for the rest of the episode.
    env = mutapp_v0.parallel_env(n_uavs=1, n_targets=1, n_threats=1)
    scenario = {"agents": [[offset, -0.5]], "targets": [[0.0, 0.5]], "threats": [[0.0, 0.0]]}
    record = run_episode(env, SafetyFilter.for_env(TowardsTarget(), env), scenario)
    assert record.completed and record.agent_threat_collisions.sum() == 0
