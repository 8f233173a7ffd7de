"""A decentralized safety filter for any policy: each UAV removes from its own velocity command the part that would
take it into a threat disc or into another UAV at the next step, from its own observation (locations only).

It is a one-step discrete-time barrier: with d the centre distance to a threat or UAV, n the unit vector towards it
and R the contact distance (r_U + r_D, or 2 r_U), the command v must satisfy

    d - (v . n) dt >= R + margin        i.e.  v . n <= (d - R - margin) / dt =: c

(for UAV pairs each UAV takes half of the gap, c / 2, since the other filters too). Violated constraints are removed
by projection, all at once and repeated a few sweeps (Jacobi iterations); inactive constraints (v . n <= c) change
nothing, so away from obstacles the policy's action passes through untouched.
"""

from __future__ import annotations

import numpy as np

from stapp_sb3.policy import Policy

SWEEPS = 3


class SafetyFilter:
    """Wraps ``policy``; ``act`` returns the filtered actions (n_uavs, 2) in [-1, 1]^2 with norm <= 1.

    :param policy: the policy whose actions are filtered
    :param n_uavs, n_targets, n_threats: the observation layout (``stapp_sb3.envs.mutapp`` card)
    :param sizes: radii ``{"agent", "target", "threat"}``
    :param max_speed: the env's speed limit (action 1 = max_speed)
    :param dt: the env's time step
    :param margin: extra clearance kept beyond contact, in world units
    """

    def __init__(
        self,
        policy: Policy,
        n_uavs: int,
        n_targets: int,
        n_threats: int,
        sizes: dict[str, float],
        max_speed: float,
        dt: float,
        margin: float = 0.01,
    ) -> None:
        self.policy = policy
        self.name = f"{policy.name}+shield"
        self.max_speed = max_speed
        self.dt = dt
        start = 4 + 2 * n_targets
        self._others = slice(start, start + 2 * (n_uavs - 1))
        self._threats = slice(start + 2 * (n_uavs - 1), start + 2 * (n_uavs - 1) + 2 * n_threats)
        # Per constraint column: contact distance + margin, and the share of the gap this UAV may close.
        self._clearance = np.array([2 * sizes["agent"]] * (n_uavs - 1) + [sizes["agent"] + sizes["threat"]] * n_threats)
        self._clearance = self._clearance + margin
        self._share = np.array([0.5] * (n_uavs - 1) + [1.0] * n_threats)

    @classmethod
    def for_env(cls, policy: Policy, env: object, margin: float = 0.01) -> SafetyFilter:
        return cls(policy, env.n_uavs, env.n_targets, env.n_threats, env.sizes, env.max_speed, env.dt, margin)  # type: ignore[attr-defined]

    def reset(self) -> None:
        self.policy.reset()

    def act(self, observations: np.ndarray) -> np.ndarray:
        actions = np.asarray(self.policy.act(observations), dtype=np.float64)
        n_uavs = observations.shape[0]
        # (n_uavs, n_constraints, 2): vectors from each UAV to the other UAVs, then to the threats
        towards = np.concatenate(
            [
                observations[:, self._others].reshape(n_uavs, -1, 2),
                observations[:, self._threats].reshape(n_uavs, -1, 2),
            ],
            axis=1,
        ).astype(np.float64)
        if towards.shape[1] == 0:
            return actions.astype(np.float32)
        distance = np.maximum(np.hypot(towards[..., 0], towards[..., 1]), 1e-9)
        unit = towards / distance[..., None]
        limit = self._share * (distance - self._clearance) / self.dt  # c: the most speed allowed towards each
        velocity = self.max_speed * actions
        for _ in range(SWEEPS):
            excess = np.maximum(np.einsum("ij,ikj->ik", velocity, unit) - limit, 0.0)  # (n_uavs, n_constraints)
            velocity = velocity - np.einsum("ik,ikj->ij", excess, unit)
        speed = np.hypot(velocity[:, 0], velocity[:, 1])
        velocity *= np.minimum(1.0, self.max_speed / np.maximum(speed, 1e-12))[:, None]
        return (velocity / self.max_speed).astype(np.float32)
