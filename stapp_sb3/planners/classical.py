"""A classical planner for MUTAPP: Hungarian assignment over tangent-graph shortest paths, replanned every step.

The planner sees what a policy sees, the observations of all UAVs (no privileged access to the env): UAV i's own
position, and the targets and threats relative to it (layout in the env card). Every step it

1. rebuilds the world: UAV positions, target positions (and their velocities, from the previous step's
   observation), threat centres;
2. computes shortest paths from every UAV to every target around the threat discs inflated by a safety margin
   (:mod:`stapp_sb3.planners.tangent_graph`), and assigns targets to UAVs one-to-one with minimum total length;
3. moves every UAV one step of length ``max_speed * dt`` along its path (a carrot on the path, so arcs stay arcs);
4. resolves UAV-UAV conflicts of the intended positions by short-range repulsion, then pushes intended positions
   out of the threat discs.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from stapp_sb3.envs.layout import ObservationLayout
from stapp_sb3.planners.tangent_graph import (
    TangentGraph,
    best_assignment,
    build_tangent_graph,
    push_out_of_discs,
    unit,
)

# Edges a carrot may walk in one step (tangent points can coincide, so some edges have zero length).
_MAX_EDGES_PER_STEP = 8


class ClassicalPlanner:
    """The classical baseline; satisfies the :class:`stapp_sb3.policy.Policy` protocol.

    :param n_uavs: number of UAVs
    :param n_targets: number of targets
    :param n_threats: number of threat areas
    :param sizes: radii ``{"agent", "target", "threat"}``
    :param max_speed: the env's speed limit (world units per second)
    :param dt: the env's time step (seconds)
    :param path_margin: clearance added to ``threat + agent`` radius for path planning
    :param threat_margin: clearance added to ``threat + agent`` radius that no intended position may enter
    :param uav_separation: centre distance below which intended UAV positions repel each other
    :param separation_rounds: rounds of pairwise repulsion per step
    :param arrival_radius: a UAV stops this close to its target's centre (inside the target radius)
    :param assignment_bonus: path length by which a new assignment must beat the previous step's to replace it

    After ``act``, ``assignment`` (n_uavs,) holds each UAV's target (-1: none): the next step's incumbent, and the
    label a student learns the assignment from (``stapp_sb3.imitation``).
    """

    def __init__(
        self,
        n_uavs: int,
        n_targets: int,
        n_threats: int,
        sizes: dict[str, float],
        max_speed: float,
        dt: float,
        path_margin: float = 0.03,
        threat_margin: float = 0.005,
        uav_separation: float = 0.12,
        separation_rounds: int = 3,
        arrival_radius: float = 0.08,
        assignment_bonus: float = 0.2,
    ) -> None:
        self.name = "classical"
        self.observation_layout = ObservationLayout(n_uavs, n_targets, n_threats)
        self.n_uavs = n_uavs
        self.n_targets = n_targets
        self.n_threats = n_threats
        self.max_speed = max_speed
        self.dt = dt
        self.step_length = max_speed * dt
        self.path_radius = sizes["threat"] + sizes["agent"] + path_margin
        self.keep_out_radius = sizes["threat"] + sizes["agent"] + threat_margin
        self.uav_separation = uav_separation
        self.separation_rounds = separation_rounds
        self.arrival_radius = arrival_radius
        self.assignment_bonus = assignment_bonus
        self._previous_targets: np.ndarray | None = None
        self.assignment = np.full(n_uavs, -1)

    @classmethod
    def for_env(cls, env: Any, **margins: Any) -> ClassicalPlanner:
        """A planner with the geometry of a MUTAPP env (``raw_env``): counts, radii, speed limit, time step;
        ``margins``: the keyword arguments after ``dt``."""
        layout = env.observation_layout
        return cls(layout.n_uavs, layout.n_targets, layout.n_threats, dict(env.sizes), env.max_speed, env.dt, **margins)

    def reset(self) -> None:
        self._previous_targets = None
        self.assignment = np.full(self.n_uavs, -1)

    def act(self, observations: np.ndarray) -> np.ndarray:
        """(n_uavs, obs_dim) observations -> (n_uavs, 2) actions in the unit disc."""
        observations = np.asarray(observations, dtype=np.float64)
        layout = self.observation_layout
        uavs = observations[:, layout.position]
        targets = uavs[0] + layout.targets_of(observations[0])
        threats = uavs[0] + layout.threats_of(observations[0])
        # Lead moving targets by one step: where they will be when this step's move is made.
        velocities = np.zeros_like(targets) if self._previous_targets is None else targets - self._previous_targets
        self._previous_targets = targets
        goals = push_out_of_discs(targets + velocities, threats, self.path_radius)

        starts = push_out_of_discs(uavs, threats, self.path_radius)
        graph = build_tangent_graph(np.concatenate([starts, goals]), threats, self.path_radius)
        goal_nodes = self.n_uavs + np.arange(self.n_targets)
        distances, next_hops = graph.distances_from(goal_nodes)  # (n_targets, n_nodes) each
        to_goals = distances[:, : self.n_uavs].T  # (n_uavs, n_targets)
        kept = self.assignment[:, None] == np.arange(self.n_targets)
        assigned_uavs, assigned_targets = best_assignment(to_goals - self.assignment_bonus * kept)
        self.assignment = np.full(self.n_uavs, -1)
        self.assignment[assigned_uavs] = assigned_targets

        # Fly one step, or less on the last stretch: stop arrival_radius short of the goal.
        advance = np.clip(to_goals[assigned_uavs, assigned_targets] - self.arrival_radius, 0.0, self.step_length)
        intended = uavs.copy()
        intended[assigned_uavs] = self._carrots(graph, next_hops, assigned_uavs, goal_nodes[assigned_targets], advance)
        intended = self._separate(intended)
        intended = push_out_of_discs(intended, threats, self.keep_out_radius)
        move = intended - uavs
        move_length = np.linalg.norm(move, axis=1, keepdims=True)
        move *= np.minimum(1.0, self.step_length / np.maximum(move_length, 1e-12))
        return (move / self.step_length).astype(np.float32)

    def _carrots(
        self,
        graph: TangentGraph,
        next_hops: np.ndarray,
        uav_nodes: np.ndarray,
        goal_nodes: np.ndarray,
        advance: np.ndarray,
    ) -> np.ndarray:
        """The point ``advance`` (n,) along each UAV's shortest path to its goal (at most the goal itself).

        Walks the path edge by edge (all UAVs at once); ``next_hops`` is (n_goals, n_nodes) from Dijkstra rooted at
        the goals. A goal that cannot be reached is headed for in a straight line.
        """
        goal_rows = goal_nodes - self.n_uavs
        start = graph.nodes[uav_nodes]
        to_goal = graph.nodes[goal_nodes] - start
        carrot = (
            start + to_goal * np.minimum(1.0, advance / np.maximum(np.linalg.norm(to_goal, axis=1), 1e-12))[:, None]
        )
        here, left = uav_nodes, advance
        walking = next_hops[goal_rows, uav_nodes] >= 0
        for _ in range(_MAX_EDGES_PER_STEP):
            walking = walking & (here != goal_nodes)
            if not walking.any():
                break
            after = np.where(walking, next_hops[goal_rows, here], here)
            length = np.where(walking, graph.weights[here, after], 0.0)
            fraction = np.clip(left / np.maximum(length, 1e-12), 0.0, 1.0)
            carrot = np.where(walking[:, None], _along_edge(graph, here, after, fraction), carrot)
            walking = walking & (left > length)
            left = np.where(walking, left - length, left)
            here = np.where(walking, after, here)
        return carrot

    def _separate(self, intended: np.ndarray) -> np.ndarray:
        """Short-range repulsion: pairs of intended positions closer than ``uav_separation`` move apart equally."""
        for _ in range(self.separation_rounds):
            apart = intended[:, None, :] - intended[None, :, :]  # (i, j, 2): from j to i
            distance = np.linalg.norm(apart, axis=-1)
            np.fill_diagonal(distance, np.inf)
            overlap = np.maximum(0.0, self.uav_separation - distance)  # (i, j)
            if not overlap.any():
                break
            direction = apart / np.maximum(distance, 1e-12)[..., None]
            intended = intended + 0.5 * np.einsum("ij,ijk->ik", overlap, direction)
        return intended


def _along_edge(graph: TangentGraph, here: np.ndarray, after: np.ndarray, fraction: np.ndarray) -> np.ndarray:
    """Points (n, 2) at ``fraction`` of each edge here -> after: a straight segment, or an arc of a common disc."""
    on_straight = graph.nodes[here] + fraction[:, None] * (graph.nodes[after] - graph.nodes[here])
    disc = graph.disc[here]
    if not len(graph.centres):
        return on_straight
    is_arc = (disc >= 0) & (disc == graph.disc[after]) & (here != after)
    # The edge is the shorter usable arc; its length says whether it runs counter-clockwise.
    arc_length = np.where(is_arc, graph.weights[here, after], 0.0)
    sweep = (graph.angle[after] - graph.angle[here]) % (2 * np.pi)
    counter_clockwise = np.abs(arc_length - graph.radius * sweep) <= np.abs(
        arc_length - graph.radius * (2 * np.pi - sweep)
    )
    turn = fraction * arc_length / graph.radius
    on_arc = graph.centres[np.maximum(disc, 0)] + graph.radius * unit(
        graph.angle[here] + np.where(counter_clockwise, turn, -turn)
    )
    return np.where(is_arc[:, None], on_arc, on_straight)
