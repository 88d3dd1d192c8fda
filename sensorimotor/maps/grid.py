"""Occupancy-grid maps: free cells, their 8-neighbour graph and octile distances.

Cells are addressed as ``(x, y)`` = (column, row), row 0 at the top, as in the Moving AI grid
benchmarks. Moves go to the 8 neighbours without corner cutting: a diagonal move needs both
cells it squeezes past to be free. The octile metric gives axis moves length 1 and diagonal
moves length √2.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import torch
from scipy.sparse import csgraph

from pda.graph import LateralGraph, lattice_pairs

SQRT2 = math.sqrt(2.0)


@dataclass(frozen=True, eq=False)
class GridMap:
    """A 2-D occupancy grid.

    Attributes:
        free: ``(H, W)`` bool array, True where a cell is free (row = y, column = x).
        name: a label for pictures and reports.
    """

    free: np.ndarray
    name: str = "map"

    def __post_init__(self):
        free = np.asarray(self.free)
        if free.ndim != 2 or min(free.shape) < 2:
            raise ValueError(f"a map needs shape (H, W) with H, W >= 2, got {free.shape}")
        if free.dtype != bool:
            raise ValueError(f"a map's free mask must be a bool array, got {free.dtype}")
        if not free.any():
            raise ValueError(f"map {self.name!r} has no free cell")
        free = free.copy()
        free.setflags(write=False)
        object.__setattr__(self, "free", free)

    @property
    def height(self) -> int:
        """Rows ``H``."""
        return self.free.shape[0]

    @property
    def width(self) -> int:
        """Columns ``W``."""
        return self.free.shape[1]

    def __repr__(self) -> str:
        return f"GridMap({self.name!r}, {self.width}x{self.height}, {int(self.free.sum())} free cells)"

    # ------------------------------------------------------------------ cells
    def check_cell(self, what: str, cell) -> tuple[int, int]:
        """Validate one cell ``(x, y)``: integer, inside the map, free.

        Raises:
            ValueError: naming ``what`` (e.g. ``"start"``), the cell and what is allowed.
        """
        try:
            x, y = (int(c) for c in cell)
        except (TypeError, ValueError):
            raise ValueError(f"{what} must be two integers x y, got {cell!r}") from None
        if (x, y) != tuple(cell):
            raise ValueError(f"{what} must be two integers x y, got {cell!r}")
        if not (0 <= x < self.width and 0 <= y < self.height):
            raise ValueError(
                f"{what} ({x}, {y}) lies outside the {self.width}x{self.height} map "
                f"(x in [0, {self.width - 1}], y in [0, {self.height - 1}])"
            )
        if not self.free[y, x]:
            raise ValueError(f"{what} ({x}, {y}) lies inside an obstacle of map {self.name!r}")
        return x, y

    @functools.cached_property
    def index(self) -> np.ndarray:
        """``(H, W)`` node index of every free cell (row-major), −1 on obstacles (read-only)."""
        index = -np.ones(self.free.shape, np.int64)
        index[self.free] = np.arange(int(self.free.sum()))
        index.setflags(write=False)
        return index

    @functools.cached_property
    def _cells(self) -> np.ndarray:
        ys, xs = np.nonzero(self.free)
        return np.stack([xs, ys], 1)

    def nodes(self, cells, what: str = "cell") -> np.ndarray:
        """``(N,)`` node index of cells ``(N, 2)`` given as ``(x, y)``, each checked (errors name ``what``)."""
        cells = [self.check_cell(what, c) for c in np.asarray(cells).reshape(-1, 2).tolist()]
        return self.index[[y for _, y in cells], [x for x, _ in cells]]

    def cells(self, nodes) -> np.ndarray:
        """``(N, 2)`` cell ``(x, y)`` of node indices ``(N,)``."""
        return self._cells[np.asarray(nodes, np.int64)]

    # ------------------------------------------------------------------ graph
    def graph(self, dtype: torch.dtype = torch.float64) -> LateralGraph:
        """The free cells as a :class:`~pda.graph.LateralGraph` (built anew at every call).

        Node ``n`` is the ``n``-th free cell in row-major order at position ``(x, y)`` (cell
        units); 8 neighbours without corner cutting; conductance ``1/ℓ`` (1 for axis moves,
        1/√2 for diagonals), which makes the leaky map's descent follow octile-short paths.
        """
        pairs, moves = self._connections()
        return LateralGraph(
            torch.as_tensor(self._cells, dtype=dtype), torch.from_numpy(pairs), torch.from_numpy(1 / moves)
        )

    def _connections(self) -> tuple[np.ndarray, np.ndarray]:
        """``(U, 2)`` the 8-neighbour connections of the free cells (no corner cutting) and ``(U,)``
        their octile lengths, 1 or √2."""
        pairs = lattice_pairs(self.free, corner_cutting=False)
        a, b = self._cells[pairs[:, 0]], self._cells[pairs[:, 1]]
        return pairs, np.where((a != b).all(1), SQRT2, 1.0)

    def lengths_matrix(self) -> sp.csr_matrix:
        """``(K, K)`` sparse matrix of octile move lengths between adjacent free cells (cached)."""
        return self._lengths

    @functools.cached_property
    def _lengths(self) -> sp.csr_matrix:
        pairs, moves = self._connections()
        tails, heads = np.r_[pairs[:, 0], pairs[:, 1]], np.r_[pairs[:, 1], pairs[:, 0]]  # both directions
        k = len(self._cells)
        return sp.csr_matrix((np.r_[moves, moves], (tails, heads)), shape=(k, k))

    def distances(self, goal) -> np.ndarray:
        """``(H, W)`` octile shortest-path distance of every cell to ``goal (x, y)`` (Dijkstra).

        ``inf`` on obstacles and on cells that cannot reach the goal.
        """
        x, y = self.check_cell("goal", goal)
        d = csgraph.dijkstra(self.lengths_matrix(), indices=int(self.index[y, x]))
        out = np.full(self.free.shape, np.inf)
        out[self.free] = d
        return out


def octile_length(path: np.ndarray) -> float:
    """Length of a cell path ``(N, 2)`` in the octile metric (consecutive cells 8-adjacent)."""
    steps = np.abs(np.diff(np.asarray(path, np.int64), axis=0))
    diagonal = np.minimum(steps[:, 0], steps[:, 1])
    return float((steps.max(1) - diagonal).sum() + SQRT2 * diagonal.sum()) if len(steps) else 0.0


def check_path(grid: GridMap, path) -> None:
    """Check that a cell path ``(N, 2)`` is a valid move sequence on ``grid``.

    Raises:
        ValueError: a cell outside the map or in an obstacle, a step that is not one of the 8
            moves, or a diagonal step that cuts a corner.
    """
    path = np.asarray(path, np.int64).reshape(-1, 2)
    for i, (x, y) in enumerate(path):
        grid.check_cell(f"path cell {i}", (int(x), int(y)))
    for i, (a, b) in enumerate(zip(path[:-1], path[1:])):
        dx, dy = (int(v) for v in b - a)
        if max(abs(dx), abs(dy)) != 1:
            raise ValueError(f"path step {i}: {tuple(a)} -> {tuple(b)} is not a move to one of the 8 neighbours")
        if dx and dy and not (grid.free[a[1], a[0] + dx] and grid.free[a[1] + dy, a[0]]):
            raise ValueError(f"path step {i}: {tuple(a)} -> {tuple(b)} cuts the corner of an obstacle")
