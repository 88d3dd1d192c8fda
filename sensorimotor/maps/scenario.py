"""The replanning scenario: a walker, a goal patrolling a track and a block sliding across the way.

A :class:`Scenario` puts on a :class:`~sensorimotor.maps.grid.GridMap` a walker (the plant, one
cell), a goal patrolling back and forth along a track of cells and a square block sliding back and
forth along a row or column; :func:`make_scenario` draws one from a seed, with the block across the
walker's way to the goal. :func:`sensorimotor.maps.replanning.run_replanning` runs it.

>>> from sensorimotor.maps.procedural import make_map
>>> scenario = make_scenario(make_map("rooms", 16, seed=0), seed=0)
>>> scenario.start, scenario.goal_track.shape, scenario.block, scenario.goal_every
((13, 12), (4, 2), 2, 4)
"""

from __future__ import annotations

from dataclasses import KW_ONLY, dataclass

import numpy as np
import torch
from scipy.sparse import csgraph

from pda import checks
from sensorimotor.maps.grid import GridMap, check_path

__all__ = ["Scenario", "make_scenario"]


def _cell(grid: GridMap, what: str, cell) -> tuple[int, int]:
    """``cell`` (any array-like of two integers) as ``(x, y)``, checked free on ``grid`` (errors name ``what``)."""
    return grid.check_cell(what, tuple(int(v) for v in np.asarray(cell).reshape(-1)))


def _covers(corner, side: int, cell) -> bool:
    """Whether a ``side × side`` block with top-left ``corner (x, y)`` covers ``cell (x, y)``."""
    return bool(0 <= cell[0] - corner[0] < side and 0 <= cell[1] - corner[1] < side)


@dataclass(frozen=True, eq=False)
class Scenario:
    """A walker, a goal patrolling a track of cells and a square block patrolling a track of corners.

    Attributes:
        grid: the static map.
        start: the walker's first cell ``(x, y)``.
        goal_track: ``(N, 2)`` cells ``(x, y)`` the goal patrols, 8-adjacent moves without corner
            cutting; the goal starts on ``goal_track[0]``.
        block_track: ``(M, 2)`` top-left corners ``(x, y)`` of the block, consecutive corners one
            cell apart; the block starts on ``block_track[0]``.
        block: the block's side in cells (it covers ``block × block`` cells); keyword-only, like
            the periods.
        goal_every: the goal tries to advance one cell every this many steps.
        block_every: the block tries to advance one cell every this many steps.

    Raises:
        ValueError: a start or goal cell outside the map or in a static obstacle, a goal track
            that is not a valid move sequence, a block that leaves the map, a block track with
            jumps, the first block over the walker or the goal, or periods below 1.
    """

    grid: GridMap
    start: tuple[int, int]
    goal_track: np.ndarray
    block_track: np.ndarray
    _: KW_ONLY
    block: int = 4
    goal_every: int = 4
    block_every: int = 1

    def __post_init__(self):
        grid = self.grid
        object.__setattr__(self, "start", _cell(grid, "walker start", self.start))
        goals = np.asarray(self.goal_track, np.int64).reshape(-1, 2)
        corners = np.asarray(self.block_track, np.int64).reshape(-1, 2)
        if not len(goals) or not len(corners):
            raise ValueError("goal_track and block_track need at least one position each")
        _cell(grid, "goal start", goals[0])
        try:
            check_path(grid, goals)
        except ValueError as err:
            raise ValueError(f"goal_track is not a path of free cells: {err}") from None
        k = checks.count("block (the side in cells)", self.block)
        outside = (corners < 0).any(1) | (corners[:, 0] > grid.width - k) | (corners[:, 1] > grid.height - k)
        if outside.any():
            i = int(np.flatnonzero(outside)[0])
            raise ValueError(
                f"block_track corner {i} {tuple(corners[i].tolist())}: a {k}x{k} block leaves the "
                f"{grid.width}x{grid.height} map (corners x in [0, {grid.width - k}], y in [0, {grid.height - k}])"
            )
        jumps = np.abs(np.diff(corners, axis=0)).max(1, initial=0) > 1
        if jumps.any():
            i = int(np.flatnonzero(jumps)[0])
            raise ValueError(f"block_track jumps from corner {i} to {i + 1}: consecutive corners must be neighbours")
        object.__setattr__(self, "goal_every", checks.count("goal_every", self.goal_every))
        object.__setattr__(self, "block_every", checks.count("block_every", self.block_every))
        goals.setflags(write=False)
        corners.setflags(write=False)
        object.__setattr__(self, "goal_track", goals)
        object.__setattr__(self, "block_track", corners)
        object.__setattr__(self, "block", k)
        for what, cell in (("walker start", self.start), ("goal start", tuple(goals[0].tolist()))):
            if self.covers(corners[0], cell):
                raise ValueError(f"the first block position {tuple(corners[0].tolist())} covers the {what} {cell}")

    def covers(self, corner, cell) -> bool:
        """Whether the block with top-left ``corner (x, y)`` covers ``cell (x, y)``."""
        return _covers(corner, self.block, cell)

    def blocked_nodes(self, corner) -> torch.Tensor:
        """``(K,)`` bool over the map's free cells (its graph's nodes): those the block at ``corner (x, y)`` covers."""
        x, y = (int(v) for v in corner)
        under = self.grid.index[y : y + self.block, x : x + self.block]
        mask = torch.zeros(int(self.grid.free.sum()), dtype=torch.bool)
        mask[torch.as_tensor(under[under >= 0])] = True
        return mask

    def to_dict(self) -> dict:
        """JSON-ready description: map name and size, start, tracks, block size, periods."""
        return {
            "map": self.grid.name,
            "width": self.grid.width,
            "height": self.grid.height,
            "start": list(self.start),
            "goal_track": self.goal_track.tolist(),
            "block_track": self.block_track.tolist(),
            "block": self.block,
            "goal_every": self.goal_every,
            "block_every": self.block_every,
        }


def make_scenario(
    grid: GridMap,
    seed: int | np.random.Generator = 0,
    *,
    block: int | None = None,
    patrol: int | None = None,
    goal_every: int = 4,
    block_every: int = 1,
) -> Scenario:
    """A seeded scenario on ``grid``: a far goal patrolling near its start, a block across the way.

    The walker starts on a random free cell, the goal on a random cell at least 60 % of the
    largest distance away; the goal patrols an octile-shortest path to a random cell
    ``patrol / 2 … patrol`` away. The block slides across the walker's shortest path to the goal
    at its midpoint: along a column where the path runs mostly horizontally, along a row
    otherwise, ``max(2 block, size / 6)`` cells either side (over walls too: it blocks only free
    cells), trimmed so that its first position covers neither walker nor goal.

    Args:
        grid: the static map.
        seed: an integer seed or a ``np.random.Generator``: every draw comes from it.
        block: the block's side (default ``max(2, min(W, H) // 16)``).
        patrol: the goal track's length scale in cells (default ``max(2, min(W, H) // 4)``).
        goal_every: the goal advances one cell every this many steps.
        block_every: the block advances one cell every this many steps.

    Raises:
        ValueError: a map whose free cells cannot hold such a scenario (fewer than two free cells
            or no room for the block's track).
    """
    rng = np.random.default_rng(seed)
    size = min(grid.width, grid.height)
    k = max(2, size // 16) if block is None else checks.count("block", block)
    patrol = max(2, size // 4) if patrol is None else checks.count("patrol", patrol)
    ys, xs = np.nonzero(grid.free)
    if len(xs) < 2:
        raise ValueError(f"map {grid.name!r} has {len(xs)} free cell; a scenario needs at least two")
    i = int(rng.integers(len(xs)))
    start = (int(xs[i]), int(ys[i]))
    dist = grid.distances(start)[ys, xs]
    far = np.flatnonzero(dist >= 0.6 * dist[np.isfinite(dist)].max())
    j = int(far[rng.integers(len(far))])
    goal = (int(xs[j]), int(ys[j]))
    around = grid.distances(goal)[ys, xs]
    near = np.flatnonzero((around >= patrol / 2) & (around <= patrol))
    if len(near):
        m = int(near[rng.integers(len(near))])
        goal_track = _shortest_path(grid, goal, (int(xs[m]), int(ys[m])))
    else:
        goal_track = np.array([goal])
    corners = _block_track(grid, start, goal, k)
    return Scenario(grid, start, goal_track, corners, block=k, goal_every=goal_every, block_every=block_every)


def _shortest_path(grid: GridMap, a: tuple[int, int], b: tuple[int, int]) -> np.ndarray:
    """``(N, 2)`` an octile-shortest cell path from ``a`` to ``b`` (Dijkstra), ``a`` first."""
    index = grid.index
    _, pred = csgraph.dijkstra(grid.lengths_matrix(), indices=int(index[a[1], a[0]]), return_predecessors=True)
    node, nodes = int(index[b[1], b[0]]), []
    while node >= 0:
        nodes.append(node)
        node = int(pred[node])
    return grid.cells(nodes[::-1])


def _block_track(grid: GridMap, start: tuple[int, int], goal: tuple[int, int], k: int) -> np.ndarray:
    """``(M, 2)`` corners of a ``k × k`` block sliding across the shortest way from ``start`` to ``goal``.

    The track (see :func:`make_scenario`) is trimmed so that its first corner covers neither cell.
    """
    size = min(grid.width, grid.height)
    way = _shortest_path(grid, start, goal)
    mid = len(way) // 2
    dx, dy = np.abs(way[min(len(way) - 1, mid + 3)] - way[max(0, mid - 3)])
    axis = 1 if dx >= dy else 0  # the coordinate the block slides along: across the way
    extent = (grid.width, grid.height)
    if extent[axis] - k < 1 or extent[1 - axis] < k:
        raise ValueError(f"a {k}x{k} block has no room to slide on the {grid.width}x{grid.height} map {grid.name!r}")
    reach = max(2 * k, size // 6)
    centre = way[mid]
    fixed = int(np.clip(centre[1 - axis] - k // 2, 0, extent[1 - axis] - k))
    lo = int(np.clip(centre[axis] - reach, 0, extent[axis] - k - 1))
    hi = int(np.clip(centre[axis] + reach - k + 1, lo + 1, extent[axis] - k))
    slide = np.arange(lo, hi + 1)
    corners = np.stack([slide, np.full_like(slide, fixed)] if axis == 0 else [np.full_like(slide, fixed), slide], 1)
    clear = np.array([not (_covers(c, k, start) or _covers(c, k, goal)) for c in corners])
    if not clear[0]:
        corners, clear = corners[::-1], clear[::-1]
    ok = np.flatnonzero(clear)
    if not len(ok):
        raise ValueError(f"every position of the {k}x{k} block covers the walker or the goal on map {grid.name!r}")
    return corners[int(ok[0]) :]
