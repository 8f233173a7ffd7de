"""A decentralized safety filter for any policy: each UAV removes from its own velocity command the part that would
take it into a threat disc or into another UAV at the next step, from its own observation (locations only).

It is a one-step discrete-time barrier: with d the centre distance to a threat or UAV, n the unit vector towards it
and R the contact distance (r_U + r_D, or 2 r_U), the command v must satisfy

    d - (v . n) dt >= R + margin        i.e.  v . n <= (d - R - margin) / dt =: c

(for UAV pairs each UAV takes half of the gap, c / 2, since the other filters too). Violated constraints are removed
by projection, all at once and repeated until none is violated (Jacobi iterations, at most ``SWEEPS``); inactive
constraints (v . n <= c) change nothing, so away from obstacles the policy's action passes through untouched (bar
the clip to the speed limit that the env applies anyway). The projected command then gets back the speed that was
asked for and is projected again, so that a UAV steered into a disc slides along its edge rather than stopping at
it.

A UAV keeps the way round a threat it first slid (its turn, remembered per threat until it is one step clear of
that disc): a policy that steers at a threat's centre, its target right behind it, otherwise slides one way and back
the next step and stays there for the rest of the episode (7 of the 9 failures of ``matd3-assign-n3d2`` on 500
generated layouts). A UAV wedged between two discs whose gap it cannot pass turns away from the second disc, round the
pair.
The filter therefore has a state: ``reset`` it at the start of every episode.

``SafetyFilter`` wraps a policy (``stapp evaluate --policy NAME+shield``); ``ShieldedActions`` puts the same filter
inside a parallel env, so that a policy can be trained with it in the loop (``stapp train --shield``): the critic
then learns the values of commands as the filter executes them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from stapp_sb3.envs.action_rows import ActionRowsWrapper
from stapp_sb3.envs.layout import ObservationLayout
from stapp_sb3.policy import Policy

SWEEPS = 10


class SafetyFilter:
    """Wraps ``policy``; ``act`` returns the filtered actions (n_uavs, 2) in [-1, 1]^2 with norm <= 1.

    :param policy: the policy whose actions are filtered (None: only ``filter`` is used)
    :param n_uavs, n_targets, n_threats: the counts of the observation layout (``ObservationLayout``)
    :param sizes: radii ``{"agent", "target", "threat"}``
    :param max_speed: the env's speed limit (action 1 = max_speed)
    :param dt: the env's time step
    :param margin: extra clearance kept beyond contact, in world units
    """

    def __init__(
        self,
        policy: Policy | None,
        n_uavs: int,
        n_targets: int,
        n_threats: int,
        sizes: dict[str, float],
        max_speed: float,
        dt: float,
        margin: float = 0.01,
    ) -> None:
        self.policy = policy
        self.name = "shield" if policy is None else f"{policy.name}+shield"
        self.max_speed = max_speed
        self.dt = dt
        self.observation_layout = ObservationLayout(n_uavs, n_targets, n_threats)
        self._n_others, self._n_threats = n_uavs - 1, n_threats
        # Per constraint column: contact distance + margin, and the share of the gap this UAV may close.
        self._clearance = np.array([2 * sizes["agent"]] * (n_uavs - 1) + [sizes["agent"] + sizes["threat"]] * n_threats)
        self._clearance = self._clearance + margin
        self._share = np.array([0.5] * (n_uavs - 1) + [1.0] * n_threats)
        self._turns: np.ndarray | None = None  # (n_uavs, n_threats): +1 anticlockwise, -1 clockwise, 0 not sliding

    @classmethod
    def for_env(cls, policy: Policy | None, env: Any, margin: float = 0.01) -> SafetyFilter:
        layout = env.observation_layout
        return cls(policy, layout.n_uavs, layout.n_targets, layout.n_threats, env.sizes, env.max_speed, env.dt, margin)

    def reset(self) -> None:
        """Forget the turns (call it at the start of every episode)."""
        self._turns = None
        if self.policy is not None:
            self.policy.reset()

    def act(self, observations: np.ndarray) -> np.ndarray:
        if self.policy is None:
            raise TypeError(
                "SafetyFilter without a policy has no actions of its own: call filter(observations, actions)"
            )
        return self.filter(observations, self.policy.act(observations))

    @staticmethod
    def _project(velocity: np.ndarray, unit: np.ndarray, limit: np.ndarray) -> np.ndarray:
        """Remove the excess of v . n over each limit c, all constraints at once, until none is left (at most
        ``SWEEPS`` times: a UAV wedged between two discs needs several, a free one none)."""
        for _ in range(SWEEPS):
            # v . n per constraint, (n_uavs, n_constraints); batched matmuls, cheaper than einsum at this size
            excess = np.maximum((unit @ velocity[:, :, None])[..., 0] - limit, 0.0)
            if not excess.any():
                break
            velocity = velocity - (excess[:, None, :] @ unit)[:, 0]
        return velocity

    def _keep_turns(
        self,
        turns: np.ndarray,
        slid: np.ndarray,
        asked: np.ndarray,
        commanded: np.ndarray,
        unit: np.ndarray,
        limit: np.ndarray,
        distance: np.ndarray,
    ) -> np.ndarray:
        """``slid`` (M, 2), turned to the remembered side of the threat each UAV's command is blocked by.

        :param turns: (M, n_threats) the turns of these UAVs, updated in place
        :param unit, limit, distance: the threat constraints, (M, n_threats, 2), (M, n_threats) and (M, n_threats)
        """
        n_threats = limit.shape[1]
        if n_threats == 0:
            return slid
        overshoot = (unit @ commanded[:, :, None])[..., 0] - limit  # > 0: the command points into that disc
        order = np.argsort(-overshoot, axis=1)
        rows = np.nonzero(overshoot[np.arange(len(limit)), order[:, 0]] > 0)[0]  # the UAVs at a disc edge
        threats = order[rows, 0]
        normal = unit[rows, threats]
        tangent = np.stack([-normal[:, 1], normal[:, 0]], axis=1)  # anticlockwise round the threat
        # First contact: the side the command leans to (anticlockwise if it points straight at the centre).
        lean = np.where(np.sum(tangent * commanded[rows], axis=1) >= 0, 1, -1).astype(np.int8)
        first = turns[rows, threats] == 0
        turns[rows[first], threats[first]] = lean[first]
        turn = turns[rows, threats]
        # Wedged: a second disc within a step, and the turn heads into it (the gap between two discs is too
        # narrow to pass). Round the pair instead: along the first disc, away from the second.
        wedged = np.zeros(len(rows), bool)
        if n_threats > 1:
            second = order[rows, 1]
            near = distance[rows, second] < self._clearance[self._n_others + second] + self.max_speed * self.dt
            wedged = near & (turn * np.sum(tangent * unit[rows, second], axis=1) > 0)
            turn = np.where(wedged, -turn, turn).astype(np.int8)
            turns[rows, threats] = turn
        tangent *= turn[:, None]
        # The slide would stop or go back the other way, or cannot leave a wedge: go on round instead.
        back = (np.sum(tangent * slid[rows], axis=1) <= 0) | wedged
        slid[rows[back]] = asked[rows[back], None] * tangent[back]
        return slid

    def filter(self, observations: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """``actions`` (n_uavs, 2) made safe for the UAVs whose observations are ``observations``."""
        n_uavs = observations.shape[0]
        # (n_uavs, n_constraints, 2): vectors from each UAV to the other UAVs, then to the threats
        towards = self.observation_layout.obstacles_of(observations).astype(np.float64)
        velocity = self.max_speed * np.asarray(actions, dtype=np.float64)
        asked = np.hypot(velocity[:, 0], velocity[:, 1])
        velocity *= np.minimum(1.0, self.max_speed / np.maximum(asked, 1e-12))[:, None]  # as the env would fly it
        if towards.shape[1] == 0:
            return (velocity / self.max_speed).astype(np.float32)
        distance = np.maximum(np.hypot(towards[..., 0], towards[..., 1]), 1e-9)
        unit = towards / distance[..., None]
        limit = self._share * (distance - self._clearance) / self.dt  # c: the most speed allowed towards each
        if self._turns is None or self._turns.shape != (n_uavs, self._n_threats):
            self._turns = np.zeros((n_uavs, self._n_threats), np.int8)
        elif self._turns.any():  # forget the turns round threats a UAV is a step clear of
            step = self.max_speed * self.dt
            self._turns[distance[:, self._n_others :] > self._clearance[self._n_others :] + step] = 0
        # Each UAV filters on its own observation: only the rows whose command breaks a constraint go on.
        blocked = np.nonzero(((unit @ velocity[:, :, None])[..., 0] > limit).any(axis=1))[0]
        if blocked.size == 0:
            return (velocity / self.max_speed).astype(np.float32)
        unit, limit, distance, commanded = unit[blocked], limit[blocked], distance[blocked], velocity[blocked]
        asked = np.minimum(asked[blocked], self.max_speed)
        projected = self._project(commanded, unit, limit)
        # Slide: give the projected command back the speed asked for, then project again, so a UAV whose command
        # points into a disc moves along its edge instead of stopping there (which deadlocks a policy that insists).
        speed = np.hypot(projected[:, 0], projected[:, 1])
        slid = projected * (asked / np.maximum(speed, 1e-9))[:, None]
        turns = self._turns[blocked]
        threats = slice(self._n_others, None)
        slid = self._keep_turns(
            turns, slid, asked, commanded, unit[:, threats], limit[:, threats], distance[:, threats]
        )
        self._turns[blocked] = turns
        projected = self._project(slid, unit, limit)
        # Where the sweeps have not converged on a UAV pair, shrink the command until its UAV constraints hold
        # (v = 0 satisfies them while the UAVs are apart), so two filtered UAVs never fly into each other. Threat
        # constraints are left to the sliding projection: shrinking there too stops UAVs at disc edges, short of
        # their targets.
        if self._n_others:
            pairs, pair_limit = unit[:, : self._n_others], limit[:, : self._n_others]
            towards_speed = (pairs @ projected[:, :, None])[..., 0]  # v . n, (M, n_uavs - 1)
            room = np.maximum(pair_limit, 0.0) / np.maximum(towards_speed, 1e-12)
            projected *= np.minimum(1.0, np.where(towards_speed > pair_limit, room, 1.0).min(axis=1))[:, None]
        speed = np.hypot(projected[:, 0], projected[:, 1])
        velocity[blocked] = projected * np.minimum(1.0, self.max_speed / np.maximum(speed, 1e-12))[:, None]
        return (velocity / self.max_speed).astype(np.float32)


class ShieldedActions(ActionRowsWrapper):
    """A parallel env that passes every action dict through ``SafetyFilter.filter`` before the wrapped env steps,
    from the observations the UAVs last received. Wrap the MUTAPP env itself (the filter reads its observation
    layout), under any observation encoding."""

    def __init__(self, env: Any, margin: float = 0.01) -> None:
        super().__init__(env)
        self.shield = SafetyFilter.for_env(None, env.unwrapped, margin)

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        self.shield.reset()
        return super().reset(seed=seed, options=options)

    def change(self, actions: np.ndarray, observations: np.ndarray) -> np.ndarray:
        return self.shield.filter(observations, actions)
