"""ArrivalHold: a UAV stops inside its assigned target instead of flying on through it; elsewhere nothing changes."""

from __future__ import annotations

import numpy as np
import pytest

from stapp_sb3 import mutapp_v0
from stapp_sb3.arrival import ArrivalHold
from stapp_sb3.envs.encoding import AssignmentEncoding
from stapp_sb3.policy import ModelPolicy, load_policy
from stapp_sb3.rollout import run_episode


class FullSpeedAtTarget:
    """A stand-in model: every row flies at full speed at its assigned target (columns of the assignment encoding)."""

    observation_encoding = "assignment"

    def __init__(self, arrival_radius: float = 0.0) -> None:
        self.arrival_radius = arrival_radius

    def predict(self, observations: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        towards = observations[:, AssignmentEncoding.TARGET_COLUMNS]
        return (towards / np.maximum(np.linalg.norm(towards, axis=1, keepdims=True), 1e-9)).astype(np.float32), None


def test_cap_stops_each_uav_at_the_radius_and_leaves_far_ones_alone():
    hold = ArrivalHold(0.07, target_radius=0.1, max_speed=1.0, dt=0.1)
    encoded = np.zeros((4, 25), np.float32)
    encoded[:, AssignmentEncoding.HAS_TARGET_COLUMN] = [1, 1, 1, 0]
    encoded[:, 4] = [0.5, 0.12, 0.05, 0.01]  # target 0.5 away, 0.12 away, already inside, none (row 3)
    actions = np.tile(np.array([[1.0, 0.0]], np.float32), (4, 1))
    capped = hold.cap(actions, encoded)
    np.testing.assert_allclose(capped[:, 0], [1.0, 0.5, 0.0, 1.0], atol=1e-6)  # 0.12 - 0.07 = 0.05 = half a step


@pytest.mark.parametrize("radius", [0.0, 0.1, -0.02, float("nan"), True])
def test_radius_outside_the_target_is_refused(radius):
    with pytest.raises(ValueError, match="arrival_radius"):
        ArrivalHold(radius, target_radius=0.1, max_speed=1.0, dt=0.1)


def test_held_uavs_stop_inside_their_targets_and_fly_less():
    env = mutapp_v0.parallel_env(n_uavs=3, n_threats=0)
    scenario = {
        "agents": [[-0.9, -0.9], [0.0, -0.9], [0.9, -0.9]],
        "targets": [[-0.9, -0.5], [0.0, 0.0], [0.9, 0.6]],  # reached after 4, 9 and 15 steps
        "threats": [],
    }
    free = run_episode(env, ModelPolicy.for_env(FullSpeedAtTarget(), "free", env), scenario)
    held = run_episode(env, ModelPolicy.for_env(FullSpeedAtTarget(0.07), "held", env), scenario)
    assert free.completed and held.completed
    final = np.linalg.norm(held.agents[-1] - np.array(scenario["targets"]), axis=1)
    assert np.all(final <= 0.1) and np.all(final >= 0.07 - 1e-6)  # held just inside the edge
    assert held.path_lengths[0] < free.path_lengths[0] - 0.3  # the first to arrive no longer flies on


def test_arrival_radius_of_shipped_policies_and_its_override():
    env = mutapp_v0.raw_env()
    shipped = load_policy("matd3-assign-n3d2", env).policy  # behind the safety filter
    assert shipped.arrival is not None and shipped.arrival.radius == pytest.approx(0.07)
    assert load_policy("matd3-assign-n3d2", env, arrival_radius=0).policy.arrival is None
    assert load_policy("matd3-assign-n3d2", env, arrival_radius=0.05).policy.arrival.radius == pytest.approx(0.05)
    with pytest.raises(ValueError, match="--arrival-radius: applies to trained models only"):
        load_policy("classical", env, arrival_radius=0.05)
