"""SafetyFilter: no UAV enters a threat disc or another UAV, whatever the policy asks; free actions pass untouched."""

from __future__ import annotations

import numpy as np
import pytest

from stapp_sb3 import mutapp_v0
from stapp_sb3.envs import load_scenarios
from stapp_sb3.policy import RandomPolicy, load_policy
from stapp_sb3.rollout import run_episode
from stapp_sb3.safety import SafetyFilter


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
