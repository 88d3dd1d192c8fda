"""Pictures of plans on a grid map: activity map, flow directions, obstacles, start, goal, path."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from torch import Tensor

from pda.plotting import arrow_legend_entry, node_flow
from sensorimotor.maps.grid import GridMap

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from pda import Plan


def activity_image(grid: GridMap, potential: Tensor, leak: float) -> np.ndarray:
    """``(H, W)`` image of one map: ``φ`` (unit map) or ``log10 |φ|`` (leaky map); NaN on obstacles."""
    phi = potential.detach().cpu().double().numpy()
    if leak:
        phi = np.log10(np.maximum(np.abs(phi), np.finfo(float).tiny))
    image = np.full(grid.free.shape, np.nan)
    image[grid.free] = phi
    return image


def plot_grid_plan(
    ax: Axes, grid: GridMap, plan: Plan, row: int, *, path: np.ndarray | None = None, title: str | None = None
) -> None:
    """Draw plan ``row`` of ``plan`` (planned on ``grid.graph()``) with its descent ``path (N, 2)``.

    The activity map is the colour (decades of ``|φ|`` for a leaky map), white arrows the flow
    direction at a subsample of cells, black the obstacles, a circle the start, a star the goal;
    the legend, which explains each of them, lies below the map.
    """
    import matplotlib as mpl

    image = activity_image(grid, plan.potential[row], plan.leak)
    cmap = mpl.colormaps["viridis"].with_extremes(bad="black")
    free = np.isfinite(image)
    low, high = np.percentile(image[free], [1, 99.5]) if free.any() else (0, 1)
    art = ax.imshow(image, cmap=cmap, vmin=low, vmax=high, interpolation="nearest", origin="upper")
    label = f"log10 |φ| (leaky map, κ = {plan.leak:g})" if plan.leak else "activity φ (unit source/sink map)"
    ax.figure.colorbar(art, ax=ax, fraction=0.046, pad=0.04, label=label)

    vec = node_flow(plan.graph, plan.flow[row]).detach().cpu().double().numpy()
    cells = grid.cells(np.arange(len(vec)))
    stride = max(1, max(grid.width, grid.height) // 32)
    show = (cells[:, 0] % stride == stride // 2) & (cells[:, 1] % stride == stride // 2)
    norm = np.linalg.norm(vec, axis=1)
    show &= norm > 0
    unit = vec[show] / norm[show, None]
    # image rows grow downwards while the graph's y (= row) grows too: arrows in data coordinates
    ax.quiver(cells[show, 0], cells[show, 1], unit[:, 0], unit[:, 1], color="white", alpha=0.8,
              angles="xy", scale_units="xy", scale=1.25 / stride, width=0.003, pivot="middle")  # fmt: skip
    arrow_legend_entry(ax, "planned direction (flow)")
    ax.plot([], [], ls="none", marker="s", ms=9, color="black", label="obstacle")
    if path is not None and len(path):
        ax.plot(path[:, 0], path[:, 1], color="orange", lw=2, label="descent path")
        ax.plot(*path[0], "o", color="red", ms=9, mec="white", label="start")
    goal = grid.cells([int(plan.sink[row].argmax())])[0]
    ax.plot(*goal, "*", color="gold", ms=15, mec="black", label="goal")
    ax.set_xlim(-0.5, grid.width - 0.5)
    ax.set_ylim(grid.height - 0.5, -0.5)
    ax.set_xlabel("x (column, cells)")
    ax.set_ylabel("y (row, cells)")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), ncols=3, fontsize=8)  # below: it hides no cells
    if title:
        ax.set_title(title)
