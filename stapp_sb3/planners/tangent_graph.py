"""Shortest paths in the plane around discs (the tangent visibility graph), and the spec's distance optimum.

The obstacles are discs of one radius R (threat radius + UAV radius, so that the UAV centre stays out; the planner
adds a safety margin), which may overlap. A shortest path between two free points is made of straight segments
tangent to the discs and of arcs of their boundaries, so the graph has as nodes the free points and the tangent
points:

- from a free point p to disc k: the two points at angles ``beta +- alpha`` on the disc,
  ``beta = angle(p - c_k)``, ``alpha = acos(R / |p - c_k|)``;
- for two discs k, m (equal radii), ``theta = angle(c_m - c_k)``, ``d = |c_m - c_k|``: the outer bitangents touch
  both discs at ``theta +- pi/2``; the inner ones (only if ``d > 2R``) touch k at ``theta +- phi`` and m at
  ``theta +- phi + pi``, ``phi = acos(2R / d)``.

Edges are the segments that stay out of every disc, and the arcs between angularly consecutive tangent points of one
disc that no overlapping disc cuts. Tangent points inside another disc are dropped, so disc m cuts the arc of disc k
between two consecutive kept points exactly when the direction ``angle(c_m - c_k)`` lies in that arc. Dijkstra over
this graph gives exact geodesic distances.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

TWO_PI = 2 * np.pi
# Relative tolerance of "touching a disc": tangent segments and tangent points lie exactly on the boundary.
_TOUCH_TOLERANCE = 1e-9
# Shortest edge weight (csgraph treats a zero weight as no edge).
_MIN_EDGE = 1e-12


@dataclass
class TangentGraph:
    """Nodes and edge lengths of the tangent graph; rows ``0 .. n_points-1`` are the free points, in given order.

    :param nodes: (n_nodes, 2) positions
    :param disc: (n_nodes,) disc of a tangent point, -1 for a free point
    :param angle: (n_nodes,) angle of a tangent point on its disc (0 for free points)
    :param weights: (n_nodes, n_nodes) symmetric edge lengths, inf where there is no edge
    :param centres: (n_discs, 2) disc centres
    :param radius: the discs' radius
    :param n_points: how many free points lead the node list
    """

    nodes: np.ndarray
    disc: np.ndarray
    angle: np.ndarray
    weights: np.ndarray
    centres: np.ndarray
    radius: float
    n_points: int

    def distances_from(self, sources: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Dijkstra from node indices ``sources``: distances and predecessors, both (n_sources, n_nodes).

        ``predecessors[s, v]`` is the node after v on the shortest path from v to source s (-9999 if none).
        """
        finite = np.isfinite(self.weights)
        row_starts = np.concatenate([[0], np.cumsum(finite.sum(axis=1))])
        edges = csr_matrix((self.weights[finite], np.nonzero(finite)[1], row_starts), shape=self.weights.shape)
        return dijkstra(edges, indices=sources, return_predecessors=True)


def unit(angles: np.ndarray) -> np.ndarray:
    """(...,) angles -> (..., 2) unit vectors."""
    return np.stack([np.cos(angles), np.sin(angles)], axis=-1)


def push_out_of_discs(points: np.ndarray, centres: np.ndarray, radius: float, rounds: int = 3) -> np.ndarray:
    """Move points that lie inside a disc radially onto its boundary (repeated, as discs may overlap).

    :param points: (n, 2); returns a new (n, 2) array
    """
    points = np.array(points, dtype=np.float64)
    if not len(centres):
        return points
    for _ in range(rounds):
        offset = points[:, None, :] - centres[None, :, :]  # (n, n_discs, 2)
        distance = np.linalg.norm(offset, axis=-1)
        deepest = distance.argmin(axis=1)
        rows = np.arange(len(points))
        inside = distance[rows, deepest] < radius
        if not inside.any():
            break
        direction = offset[rows, deepest] / np.maximum(distance[rows, deepest], 1e-12)[:, None]
        points[inside] = centres[deepest[inside]] + radius * direction[inside]
    return points


def segments_clear(starts: np.ndarray, ends: np.ndarray, centres: np.ndarray, radius: float) -> np.ndarray:
    """Whether each segment start->end keeps out of every disc (touching allowed).

    :param starts: (n, 2); ``ends`` (n, 2); returns (n,) bool
    """
    if not len(centres):
        return np.ones(len(starts), dtype=bool)
    along = ends - starts  # (n, 2)
    to_centre = centres[None, :, :] - starts[:, None, :]  # (n, n_discs, 2)
    length_sq = np.maximum(np.einsum("ij,ij->i", along, along), 1e-24)
    # Closest point of the segment to each centre: start + t (end - start), t clipped to [0, 1].
    t = np.clip(np.einsum("ikj,ij->ik", to_centre, along) / length_sq[:, None], 0.0, 1.0)
    gap = to_centre - t[..., None] * along[:, None, :]
    return (np.linalg.norm(gap, axis=-1) >= radius * (1 - _TOUCH_TOLERANCE)).all(axis=1)


def _tangent_angles(points: np.ndarray, centres: np.ndarray, radius: float) -> np.ndarray:
    """(n_points, n_discs, 2) angles of the tangent points from each point to each disc (one point if on it)."""
    offset = points[:, None, :] - centres[None, :, :]
    beta = np.arctan2(offset[..., 1], offset[..., 0])
    alpha = np.arccos(np.minimum(1.0, radius / np.maximum(np.linalg.norm(offset, axis=-1), 1e-12)))
    return beta[..., None] + np.array([1.0, -1.0]) * alpha[..., None]


def _bitangent_angles(centres: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Bitangents of disc pairs k < m: disc indices and angles of both ends, (n_pairs * 4,) each, and which exist."""
    first, second = np.triu_indices(len(centres), 1)
    between = centres[second] - centres[first]
    theta = np.arctan2(between[:, 1], between[:, 0])
    gap = np.linalg.norm(between, axis=1)
    phi = np.arccos(np.minimum(1.0, 2 * radius / np.maximum(gap, 1e-12)))
    half_pi = np.full_like(theta, np.pi / 2)
    # Columns: two outer lines (same angle on both discs), two inner lines (opposite angles).
    on_first = theta[:, None] + np.stack([half_pi, -half_pi, phi, -phi], axis=1)
    on_second = on_first + np.array([0.0, 0.0, np.pi, np.pi])
    exists = np.stack([np.ones_like(gap, bool)] * 2 + [gap > 2 * radius] * 2, axis=1)
    pairs_first = np.repeat(first, 4)
    pairs_second = np.repeat(second, 4)
    return pairs_first, pairs_second, np.stack([on_first.ravel(), on_second.ravel()]), exists.ravel()


def build_tangent_graph(points: np.ndarray, centres: np.ndarray, radius: float) -> TangentGraph:
    """The tangent graph of free ``points`` (n_points, 2) among discs ``centres`` (n_discs, 2) of ``radius``.

    Free points are taken as given: move them out of the discs first (:func:`push_out_of_discs`).
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    centres = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
    n_points, n_discs = len(points), len(centres)
    point_angles = _tangent_angles(points, centres, radius)  # (P, D, 2)
    point_discs = np.broadcast_to(np.arange(n_discs)[None, :, None], point_angles.shape)
    first, second, line_angles, line_exists = _bitangent_angles(centres, radius)
    n_lines = len(first)

    disc = np.concatenate([np.full(n_points, -1), point_discs.ravel(), first, second])
    angle = np.concatenate([np.zeros(n_points), point_angles.ravel(), line_angles[0], line_angles[1]]) % TWO_PI
    tangent = disc >= 0
    nodes = points
    if n_discs:
        nodes = np.concatenate([points, centres[disc[tangent]] + radius * unit(angle[tangent])])
    n_nodes = len(nodes)
    # A tangent point is kept if it is outside every disc and (for a bitangent) the line exists.
    kept = np.ones(n_nodes, dtype=bool)
    if n_discs:
        to_centres = np.linalg.norm(nodes[:, None, :] - centres[None, :, :], axis=-1)
        kept = (to_centres >= radius * (1 - _TOUCH_TOLERANCE)).all(axis=1) | ~tangent
    line_start = n_points + point_angles.size
    kept[line_start:] &= np.tile(line_exists, 2)

    # Straight candidate edges: point-point, point to its own tangent points, bitangent lines.
    point_a, point_b = np.triu_indices(n_points, 1)
    owner = np.repeat(np.arange(n_points), 2 * n_discs)
    line_a = line_start + np.arange(n_lines)
    edge_a = np.concatenate([point_a, owner, line_a])
    edge_b = np.concatenate([point_b, n_points + np.arange(point_angles.size), line_a + n_lines])
    usable = kept[edge_a] & kept[edge_b]
    usable[usable] = segments_clear(nodes[edge_a[usable]], nodes[edge_b[usable]], centres, radius)
    edge_a, edge_b = edge_a[usable], edge_b[usable]
    lengths = np.linalg.norm(nodes[edge_b] - nodes[edge_a], axis=1)

    arc_a, arc_b, arc_lengths = _arc_edges(disc, angle, kept & tangent, centres, radius)
    weights = np.full((n_nodes, n_nodes), np.inf)
    rows = np.concatenate([edge_a, arc_a])
    columns = np.concatenate([edge_b, arc_b])
    np.minimum.at(weights, (rows, columns), np.maximum(np.concatenate([lengths, arc_lengths]), _MIN_EDGE))
    weights = np.minimum(weights, weights.T)
    return TangentGraph(nodes, disc, angle, weights, centres, float(radius), n_points)


def _arc_edges(
    disc: np.ndarray, angle: np.ndarray, on_boundary: np.ndarray, centres: np.ndarray, radius: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Arcs from each kept tangent point counter-clockwise to the next one on its disc, unless another disc cuts it."""
    candidates = np.flatnonzero(on_boundary)
    order = candidates[np.lexsort((angle[candidates], disc[candidates]))]
    sorted_disc = disc[order]
    following = np.arange(1, len(order) + 1)
    # The last point of a disc wraps around to the first point of the same disc.
    wraps = (following == len(order)) | (sorted_disc[np.minimum(following, len(order) - 1)] != sorted_disc)
    following[wraps] = np.searchsorted(sorted_disc, sorted_disc[wraps], side="left")
    start, end = order, order[following]
    sweep = (angle[end] - angle[start]) % TWO_PI  # counter-clockwise angle of the arc
    usable = start != end
    # Disc m cuts disc k's arc when the two overlap and angle(c_m - c_k) lies inside the arc's sweep.
    between = centres[None, :, :] - centres[:, None, :]  # (k, m, 2)
    overlap = np.linalg.norm(between, axis=-1) < 2 * radius
    np.fill_diagonal(overlap, False)
    direction = np.arctan2(between[..., 1], between[..., 0])  # (k, m)
    k = disc[start]
    cut = overlap[k] & ((direction[k] - angle[start][:, None]) % TWO_PI < sweep[:, None])
    usable &= ~cut.any(axis=1)
    return start[usable], end[usable], radius * sweep[usable]


def geodesic_distances(starts: np.ndarray, goals: np.ndarray, centres: np.ndarray, radius: float) -> np.ndarray:
    """Shortest obstacle-avoiding distances (n_starts, n_goals) around discs of ``radius`` (inf if unreachable).

    Points inside a disc are first moved onto its boundary.
    """
    starts = push_out_of_discs(np.asarray(starts, dtype=np.float64).reshape(-1, 2), centres, radius)
    goals = push_out_of_discs(np.asarray(goals, dtype=np.float64).reshape(-1, 2), centres, radius)
    graph = build_tangent_graph(np.concatenate([starts, goals]), centres, radius)
    distances, _ = graph.distances_from(len(starts) + np.arange(len(goals)))
    return distances[:, : len(starts)].T


def best_assignment(costs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hungarian assignment of rows (UAVs) to columns (targets), each target to one distinct UAV.

    Infinite costs (unreachable) are allowed: they are only chosen when nothing else is possible.
    :return: row indices and column indices of the assigned pairs
    """
    finite = np.isfinite(costs)
    ceiling = 1.0 + 2 * costs.shape[1] * (costs[finite].max() if finite.any() else 1.0)
    return linear_sum_assignment(np.where(finite, costs, ceiling))


def optimal_total_distance(
    agents: np.ndarray, targets: np.ndarray, threats: np.ndarray, sizes: dict[str, float]
) -> float:
    """The spec's distance optimum: best one-to-one assignment of UAVs to targets over the shortest paths that keep
    the UAV centre out of the threat discs (radius ``threat + agent``), each path ending within the target radius of
    its target; UAV-UAV conflicts ignored. UAVs left without a target fly nowhere.

    The target disc is free of threats on the spec's layouts, so the shortest path to within ``r_T`` of a target is
    the shortest path to its centre minus ``r_T`` (triangle inequality of the geodesic metric).

    :param agents: (n_uavs, 2) start positions; ``targets`` (n_targets, 2); ``threats`` (n_threats, 2)
    :param sizes: radii ``{"agent", "target", "threat"}``
    :return: the optimal total path length (inf if some target cannot be reached)
    """
    distances = geodesic_distances(agents, targets, threats, sizes["threat"] + sizes["agent"])
    costs = np.maximum(0.0, distances - sizes["target"])
    rows, columns = best_assignment(costs)
    return float(costs[rows, columns].sum())
