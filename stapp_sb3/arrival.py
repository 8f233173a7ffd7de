"""Arrival hold: a UAV does not fly on through the target it has reached.

The paper's reward pulls every UAV to the centre of its target (``r1`` sums centre distances), while the task is
done when each target has a UAV within its radius (0.10). A policy trained on it therefore keeps flying after it
has covered its target, on to the centre and around it, until the last UAV arrives: at N = 3 that was 6% of the
distance flown (``matd3-assign-n3d2``, 40 public layouts), and the full-speed last step carries a UAV up to 0.1 past
the edge. Both count in the distance ratio (measurements in ``docs/maddpg.md``).

``ArrivalHold`` caps each UAV's speed so that its next step ends no closer than ``radius`` to the centre of its
assigned target (the target of the assignment encoding, which each UAV computes from its own observation):

    |v_i| <= max(0, d_i - radius) / dt

so a UAV slows into the disc, stops ``target_radius - radius`` inside its edge and holds there. The direction of the
policy's command is kept; only its length is cut, and away from the target (d_i - radius >= max_speed dt) nothing
changes. A target that moves at speed u is followed at the distance ``radius + u dt``, so ``radius`` must leave that
much room inside the target radius (0.07 with targets at speed 0.1: followed at 0.08). The safety filter, where a
model flies behind it, filters the held command.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from stapp_sb3.envs.encoding import AssignmentEncoding


class ArrivalHold:
    """Caps actions (M, 2) by the distance of each row's assigned target, read from assignment-encoded rows.

    :param radius: distance from the target centre at which a UAV stops, world units, in ``(0, target_radius)``
    :param target_radius: the env's target radius
    :param max_speed: the env's speed limit (action 1 = max_speed)
    :param dt: the env's time step
    """

    def __init__(self, radius: float, target_radius: float, max_speed: float, dt: float) -> None:
        if isinstance(radius, bool) or not isinstance(radius, (int, float)) or not math.isfinite(radius):
            raise ValueError(f"arrival_radius: expected a number, got {radius!r}")
        if not 0.0 < radius < target_radius:
            raise ValueError(
                f"arrival_radius: expected 0 < radius < the target radius {target_radius} (0 turns the hold off), "
                f"got {radius}"
            )
        self.radius = float(radius)
        self._action_per_distance = 1.0 / (max_speed * dt)  # action length that moves a UAV one unit in one step

    @classmethod
    def for_env(cls, radius: float, env: Any) -> ArrivalHold:
        return cls(radius, env.sizes["target"], env.max_speed, env.dt)

    def cap(self, actions: np.ndarray, encoded: np.ndarray) -> np.ndarray:
        """``actions`` (M, 2) of the UAVs whose assignment-encoded observations are ``encoded`` (M, size)."""
        actions = np.asarray(actions, dtype=np.float32)
        offsets = encoded[:, AssignmentEncoding.TARGET_COLUMNS]
        distance = np.hypot(offsets[:, 0], offsets[:, 1])
        # The longest action allowed, |a| <= (d - radius) / (max_speed dt); UAVs without a target are not capped.
        room = np.where(
            encoded[:, AssignmentEncoding.HAS_TARGET_COLUMN] > 0,
            np.maximum(distance - self.radius, 0.0) * self._action_per_distance,
            np.inf,
        )
        length = np.hypot(actions[:, 0], actions[:, 1])
        return actions * np.minimum(1.0, room / np.maximum(length, 1e-12))[:, None].astype(np.float32)
