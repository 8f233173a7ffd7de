"""ObservationLayout: its parts are the env's observation as the spec builds it by hand; bad counts are refused."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from stapp_sb3.envs import raw_env
from stapp_sb3.envs.encoding import AssignmentEncoding
from stapp_sb3.envs.layout import ObservationLayout
from stapp_sb3.planners import ClassicalPlanner
from stapp_sb3.safety import SafetyFilter


@pytest.mark.parametrize("counts", [(4, 3, 2), (3, 3, 0), (1, 1, 2)])
def test_parts_are_the_spec_observation_built_by_hand(counts):
    n_uavs, n_targets, n_threats = counts
    env = raw_env(n_uavs=n_uavs, n_targets=n_targets, n_threats=n_threats, target_speed=0.2)
    layout = env.observation_layout
    assert layout == ObservationLayout(*counts)
    assert env.observation_space("uav_0").shape == (layout.obs_dim,)
    env.reset(seed=3)
    actions = {agent: np.array([0.3, -0.2 * i], np.float32) for i, agent in enumerate(env.agents)}
    observations, *_ = env.step(actions)
    rows = np.stack([observations[agent] for agent in env.possible_agents])
    velocities = np.array([actions[agent] for agent in env.possible_agents], np.float64) * env.max_speed
    uavs, targets, threats = env.uav_positions, env.target_positions, env.threat_positions
    for i in range(n_uavs):
        others = np.delete(uavs, i, axis=0)
        by_hand = np.concatenate(
            [velocities[i], uavs[i], *(targets - uavs[i]), *(others - uavs[i]), *(threats - uavs[i])]
        )
        np.testing.assert_array_equal(rows[i], by_hand.astype(np.float32))
        np.testing.assert_array_equal(rows[i, layout.velocity], velocities[i].astype(np.float32))
        np.testing.assert_array_equal(rows[i, layout.position], uavs[i].astype(np.float32))
        np.testing.assert_array_equal(rows[i, layout.own], rows[i, :4])
        np.testing.assert_array_equal(rows[i, layout.relative], rows[i, 4:])
    np.testing.assert_allclose(layout.targets_of(rows), targets[None] - uavs[:, None], atol=1e-6)
    np.testing.assert_allclose(layout.threats_of(rows), threats[None] - uavs[:, None], atol=1e-6)
    others = np.stack([np.delete(uavs, i, axis=0) - uavs[i] for i in range(n_uavs)])
    np.testing.assert_allclose(layout.other_uavs_of(rows), others, atol=1e-6)
    obstacles = np.concatenate([layout.other_uavs_of(rows), layout.threats_of(rows)], axis=1)
    np.testing.assert_array_equal(layout.obstacles_of(rows), obstacles)
    assert layout.targets_of(rows[0]).shape == (n_targets, 2)


def test_the_env_readers_take_the_env_layout():
    env = raw_env(n_uavs=5, n_targets=4, n_threats=3)
    for reader in (AssignmentEncoding.for_env(env), ClassicalPlanner.for_env(env), SafetyFilter.for_env(None, env)):
        assert reader.observation_layout == env.observation_layout


@pytest.mark.parametrize(
    "counts, name",
    [
        ((0, 1, 0), "n_uavs"),
        ((2, 0, 0), "n_targets"),
        ((2, 2, -1), "n_threats"),
        ((True, 1, 0), "n_uavs"),
        ((2, 2.0, 0), "n_targets"),
    ],
)
def test_bad_counts_are_refused_by_name(counts, name):
    with pytest.raises(ValueError, match=f"^{name}: expected an integer"):
        ObservationLayout(*counts)


def test_numpy_counts_are_plain_ints():
    layout = ObservationLayout(np.int64(3), 3, np.int32(2))
    assert layout == ObservationLayout(3, 3, 2) and type(layout.n_uavs) is int and layout.obs_dim == 18


def test_threats_from_the_observation_size():
    assert ObservationLayout.with_threats_from(4 + 2 * (5 + 4 + 3), 5, 5) == ObservationLayout(5, 5, 3)
    for obs_dim in (4 + 2 * (5 + 4) - 2, 4 + 2 * (5 + 4) + 1):
        with pytest.raises(ValueError, match="^obs_dim: "):
            ObservationLayout.with_threats_from(obs_dim, 5, 5)


def test_the_layout_module_is_light():
    code = "import sys, stapp_sb3.envs.layout; print(sorted({'torch', 'pettingzoo'} & set(sys.modules)))"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout == "[]\n"
