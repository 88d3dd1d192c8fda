"""Pictures of plans: the activity map, the flow field, obstacles and paths (headless matplotlib)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, cast

import numpy as np
from torch import Tensor

from pda.graph import LateralGraph

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


def arrow_legend_entry(ax: Axes, label: str = "planned direction (net flow at each node)") -> None:
    """Give the white flow arrows a legend entry: an empty stand-in line whose marker is a white
    arrow outlined in dark grey (readable on a white legend), picked up by ``ax.legend()``."""
    ax.plot([], [], ls="none", marker=r"$\rightarrow$", ms=13, mfc="white", mec="0.25", mew=0.6, label=label)


def node_flow(graph: LateralGraph, flow: Tensor) -> Tensor:
    """Net flow vector ``(K, d)`` at every node: ``Σ_{a→b} [f_ab]₊ ê_ab``."""
    vec = flow.clamp_min(0)[:, None] * graph.directions()  # (E, d)
    return graph.divergence(vec.T).T


def plot_plan(
    ax: Axes,
    graph: LateralGraph,
    potential: Tensor,
    flow: Tensor,
    *,
    blocked: Tensor | None = None,
    path: np.ndarray | None = None,
    trajectory: np.ndarray | None = None,
    start: Sequence[float] | None = None,
    goal: Sequence[float] | None = None,
    title: str | None = None,
    solid: Tensor | None = None,
    label: str = "activity φ",
    units: str = "state units",
) -> None:
    """Draw one plan of a 2-D graph on a matplotlib axis.

    Args:
        ax: the axis to draw on.
        graph: the 2-D graph the plan was made on.
        potential: ``(K,)`` activity map (colour, clipped to its 2nd–98th percentile).
        flow: ``(E,)`` edge flows (arrows: direction of the net outflow at each node).
        blocked: ``(K,)`` bool nodes the planner treated as blocked (grey).
        solid: ``(K,)`` bool obstacle nodes (black; default ``blocked``).
        path: ``(n, 2)`` positions of a node path (white line).
        trajectory: ``(n, 2)`` positions of a plant trajectory (red line).
        start: the plant's position, marked with a circle.
        goal: the goal's position, marked with a star.
        title: the axis title.
        label: the colour bar's label (e.g. when ``potential`` is ``log10 |φ|`` of a leaky map).
        units: the unit of the node positions, for the axis labels.

    Every drawn element has a legend label (the arrows through an empty stand-in line), so
    ``ax.legend()`` explains the picture.
    """
    pos = graph.positions.detach().cpu().double().numpy()
    phi = potential.detach().cpu().double().numpy()
    shut = np.zeros(len(pos), bool) if blocked is None else blocked.detach().cpu().numpy()
    wall = shut if solid is None else solid.detach().cpu().numpy()
    spacing = float(graph.lengths().min())
    free = ~shut
    low, high = np.percentile(phi[free], [2, 98])
    size = (72 * spacing * cast("Figure", ax.figure).get_figwidth() / 2.6) ** 2 / 2.0  # drawn on a Figure
    art = ax.scatter(
        pos[free, 0], pos[free, 1], c=phi[free], s=size, marker="s", cmap="viridis", vmin=low, vmax=high, linewidths=0
    )
    margin = shut & ~wall
    # the cells are drawn as large squares; their legend entries are small squares (stand-in lines)
    if margin.any():
        ax.scatter(pos[margin, 0], pos[margin, 1], c="0.45", s=size, marker="s", linewidths=0)
        ax.plot([], [], ls="none", marker="s", ms=9, color="0.45", label="clearance")
    ax.scatter(pos[wall, 0], pos[wall, 1], c="black", s=size, marker="s", linewidths=0)
    ax.plot([], [], ls="none", marker="s", ms=9, color="black", label="obstacle")
    vec = node_flow(graph, flow).detach().cpu().double().numpy()
    norm = np.linalg.norm(vec, axis=1)
    show = free & (norm > 0)
    unit = vec[show] / norm[show, None]
    ax.quiver(
        pos[show, 0],
        pos[show, 1],
        unit[:, 0],
        unit[:, 1],
        color="white",
        alpha=0.7,
        scale=1.6 / spacing,
        width=0.004,
        pivot="middle",
    )
    arrow_legend_entry(ax)
    if path is not None:
        ax.plot(path[:, 0], path[:, 1], color="orange", lw=2, label="steepest descent of φ")
    if trajectory is not None:
        ax.plot(trajectory[:, 0], trajectory[:, 1], color="red", lw=2, label="plant steered by the network")
    if start is not None:
        ax.plot(*start, "o", color="red", ms=10, mec="white", label="plant")
    if goal is not None:
        ax.plot(*goal, "*", color="gold", ms=16, mec="black", label="goal")
    ax.set_aspect("equal")
    ax.set_xlim(pos[:, 0].min() - spacing / 2, pos[:, 0].max() + spacing / 2)
    ax.set_ylim(pos[:, 1].min() - spacing / 2, pos[:, 1].max() + spacing / 2)
    ax.set(xlabel=f"x ({units})", ylabel=f"y ({units})")
    ax.figure.colorbar(art, ax=ax, label=label)
    if title:
        ax.set_title(title)


def plot_geometry(
    ax: Axes,
    graph: LateralGraph,
    retina,
    title: str | None = None,
    *,
    widths: Tensor | None = None,
    units: str = "state units",
):
    """Draw a geometry layer: filter centres (dots, sized by ``widths (K,)`` if given), the lateral
    connections between them, and the retina's pixel centres (faint crosses) for reference; axes
    labelled in ``units``."""
    pos = graph.positions.detach().cpu().double().numpy()
    pairs = graph.edges[: graph.num_edges // 2].cpu().numpy()
    pixels = retina.centres.detach().cpu().double().numpy()
    ax.plot(pixels[:, 0], pixels[:, 1], "+", color="0.75", ms=4, label="pixel centres")
    segments = np.stack([pos[pairs[:, 0]], pos[pairs[:, 1]]], 1)
    from matplotlib.collections import LineCollection

    ax.add_collection(LineCollection(list(segments), colors="tab:blue", linewidths=0.8, alpha=0.8, label="connections"))
    size = 12 if widths is None else 40 * (widths.detach().cpu().double().numpy() / retina.spacing) ** 2
    ax.scatter(pos[:, 0], pos[:, 1], s=size, color="tab:red", zorder=3, label="filter centres")
    ax.set(xlim=(retina.low, retina.high), ylim=(retina.low, retina.high), aspect="equal",
           xlabel=f"x ({units})", ylabel=f"y ({units})")  # fmt: skip
    if title:
        ax.set_title(title)
