"""Classical planning for MUTAPP: the classical planner and the distance optimum shared with evaluation."""

from stapp_sb3.planners.classical import ClassicalPlanner
from stapp_sb3.planners.tangent_graph import (
    TangentGraph,
    best_assignment,
    build_tangent_graph,
    geodesic_distances,
    optimal_total_distance,
    push_out_of_discs,
    segments_clear,
)

__all__ = [
    "ClassicalPlanner",
    "TangentGraph",
    "best_assignment",
    "build_tangent_graph",
    "geodesic_distances",
    "optimal_total_distance",
    "push_out_of_discs",
    "segments_clear",
]
