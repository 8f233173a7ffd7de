"""``render_mode="rgb_array"`` frames with matplotlib (imported lazily, only when a frame is drawn)."""

from __future__ import annotations

from typing import Any

import numpy as np

UAV_COLOURS = (
    "tab:blue",
    "tab:orange",
    "tab:green",
    "tab:red",
    "tab:purple",
    "tab:brown",
    "tab:pink",
    "tab:gray",
    "tab:olive",
    "tab:cyan",
)


def _pyplot() -> Any:
    try:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
    except ImportError as error:
        raise ImportError("rendering needs matplotlib: pip install matplotlib (or pip install stapp_sb3)") from error
    return plt


def uav_colour(index: int) -> str:
    return UAV_COLOURS[index % len(UAV_COLOURS)]


def draw_scene(
    axes: Any,
    uavs: np.ndarray,
    targets: np.ndarray,
    threats: np.ndarray,
    trail: np.ndarray,
    sizes: dict[str, float],
    sigma: float,
    covered_by: np.ndarray | None = None,
) -> None:
    """Draw one step on ``axes``: threats with their critical-area ring of width sigma, targets, UAV paths and UAVs.

    :param trail: (steps + 1, n_uavs, 2) UAV positions so far
    """
    from matplotlib.patches import Circle

    axes.clear()
    axes.set_xlim(-1.1, 1.1)
    axes.set_ylim(-1.1, 1.1)
    axes.set_aspect("equal")
    axes.set_xticks([])
    axes.set_yticks([])
    for centre in threats:
        axes.add_patch(Circle(centre, sizes["threat"] + sigma, color="tab:red", alpha=0.15, lw=0))
        axes.add_patch(Circle(centre, sizes["threat"], color="tab:red", alpha=0.6, lw=0))
    for j, centre in enumerate(targets):
        coverer = -1 if covered_by is None else int(covered_by[j])
        face = uav_colour(coverer) if coverer >= 0 else "none"
        axes.add_patch(Circle(centre, sizes["target"], facecolor=face, edgecolor="black", alpha=0.5, lw=1.5))
    for i in range(uavs.shape[0]):
        axes.plot(trail[:, i, 0], trail[:, i, 1], color=uav_colour(i), lw=1)
        axes.add_patch(Circle(uavs[i], sizes["agent"] + sigma, color=uav_colour(i), alpha=0.15, lw=0))
        axes.add_patch(Circle(uavs[i], sizes["agent"], color=uav_colour(i)))


def figure_to_array(figure: Any) -> np.ndarray:
    figure.canvas.draw()
    return np.asarray(figure.canvas.buffer_rgba())[:, :, :3].copy()


def new_figure(size_inches: float = 4.0) -> Any:
    plt = _pyplot()
    figure, _ = plt.subplots(figsize=(size_inches, size_inches), dpi=100)
    figure.subplots_adjust(0.01, 0.01, 0.99, 0.99)
    return figure


def render_frame(env: Any, figure: Any | None) -> tuple[Any, np.ndarray]:
    """A (H, W, 3) uint8 frame of the env's current step; the figure is reused between calls."""
    figure = figure or new_figure()
    terms = env._last_terms
    draw_scene(
        figure.axes[0],
        env.uav_positions,
        env.target_positions,
        env.threat_positions,
        np.asarray(env._trail),
        env.sizes,
        env.sigma,
        None if terms is None else terms.covered_by,
    )
    return figure, figure_to_array(figure)


def close_figure(figure: Any) -> None:
    _pyplot().close(figure)
