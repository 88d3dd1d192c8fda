"""Planning on a map's own grid: every free cell a node, the diffusion planner, descent paths.

The planner is :class:`pda.DiffusionPlanner` on the map's 8-neighbour graph (no corner cutting,
conductance ``1/ℓ``), solved exactly with one sparse factorisation reused for every scenario.
A path is the steepest descent of the equilibrium map from start to goal along 8-neighbour moves:
the papers' method, which cannot get stuck. With ``leak = 0`` the map is the papers'
unit source/sink map; with ``leak > 0`` it is the leaky goal field, whose descent
follows near-shortest paths.

The leaky map falls by a constant factor per cell of distance (about e^−0.64 per cell for
κ = 1 on an open grid), so it spans hundreds of decades. Its right-hand side is scaled by a
power of two, ``−2^S e_goal`` (exact: the descent is the same), so that the map uses the
whole exponent range of its dtype: float64 trusts ``|φ|`` down to about 1e-250 from about
1e305 at the goal, some 2,000 cells of open grid. A start farther still descends a chain of
maps through the same factorisation: the next map is sourced on the *front* of the previous
one's trusted region (its trusted cells beside untrusted ones, weighted by ``|φ|``); every
cell off a map's source has a strictly lower neighbour, so the descent from the start ends
on the front, and continues on the inner map, down to the goal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor
from tqdm import tqdm

from pda import DiffusionPlanner, Factorisation, Plan, Status, descend, memory
from sensorimotor.maps.grid import SQRT2, GridMap, octile_length

#: the smallest trusted |φ| is the dtype's smallest normal number to this power (float64: about 1e-250)
TRUSTED = 13 / 16
#: measured peak bytes per free cell: the graph with its factorisation, and each map of a batch
BYTES_PER_CELL, BYTES_PER_CELL_AND_PLAN = 1_700, 16
#: at most this many maps are solved at once by :meth:`GridPlanner.plan` ...
BATCH = 64
#: ... and no more than this many bytes of them (a 1024² map: 16 at a time)
BATCH_BYTES = 256 * 2**20


def require_memory(cells: int, scenarios: int, what: str) -> None:
    """Refuse, before any work, planning ``scenarios`` paths on a map of ``cells`` free cells that
    the available memory cannot hold (:func:`pda.memory.require`)."""
    nbytes = cells * (BYTES_PER_CELL + BYTES_PER_CELL_AND_PLAN * min(max(scenarios, 1), batch_size(cells)))
    memory.require(nbytes, what, "use a smaller map")


def batch_size(cells: int) -> int:
    """Maps solved at once on a map of ``cells`` free cells: ``BATCH``, fewer where they would
    exceed ``BATCH_BYTES``."""
    return max(1, min(BATCH, BATCH_BYTES // (BYTES_PER_CELL_AND_PLAN * max(cells, 1))))


@dataclass
class GridPath:
    """One planned path on a grid map.

    Attributes:
        start, goal: cells ``(x, y)``.
        status: ``REACHED``, ``UNREACHABLE`` (no free path joins them) or ``STUCK`` (the
            descent ended elsewhere: never seen for a converged map, reported if it happens).
        path: ``(N, 2)`` cells ``(x, y)`` from start (to goal when reached), 8-adjacent.
        length: octile length of ``path``.
        leak: the leak of the map this path descends.
        maps: the chained maps it descends: 1, more for a start beyond the goal map's range.
    """

    start: tuple[int, int]
    goal: tuple[int, int]
    status: Status
    path: np.ndarray
    length: float
    leak: float
    maps: int = 1

    def to_dict(self) -> dict:
        """JSON-ready dict: ``start``, ``goal``, ``status``, ``length``, ``leak``, ``maps`` and ``path`` (lists)."""
        return {
            "start": list(self.start),
            "goal": list(self.goal),
            "status": self.status,
            "length": self.length,
            "leak": self.leak,
            "maps": self.maps,
            "path": self.path.tolist(),
        }


class GridPlanner:
    """The diffusion planner on a grid map's free cells.

    Args:
        grid: the map.
        leak: ``κ >= 0`` of the leaky goal field (0: the papers' unit source/sink map).
        dtype: float64 by default: the leaky map spans many decades.

    Example:
        >>> import numpy as np
        >>> from sensorimotor.maps.grid import GridMap
        >>> free = np.ones((5, 7), bool); free[:4, 3] = False  # a wall open at the bottom
        >>> [p] = GridPlanner(GridMap(free)).plan([(0, 0)], [(6, 0)])
        >>> str(p.status), round(p.length, 3)
        ('reached goal', 11.657)
    """

    def __init__(self, grid: GridMap, leak: float = 1.0, dtype: torch.dtype = torch.float64):
        self.grid = grid
        require_memory(int(grid.free.sum()), 1, f"planning on the {grid.width}×{grid.height} map {grid.name!r}")
        self.graph = grid.graph(dtype)
        self.leak = float(leak)
        self._planners: dict[float, DiffusionPlanner] = {}
        self.planner(self.leak)  # validates the leak
        info = torch.finfo(dtype)
        #: the leaky map's right-hand side ``2^S``: ``|φ| <= 2^S / κ`` (``‖(L + κ)⁻¹‖ <= 1/κ``), and the
        #: triangular solves' partial sums stay within ``√(deg + κ)`` of their results: 2^8 to spare
        self.scale = 2.0 ** (math.floor(math.log2(float(info.max) * min(1.0, self.leak))) - 8) if self.leak else 1.0
        #: the smallest ``|φ|`` a descent of the leaky map trusts at its start
        self.trusted = float(info.tiny) ** TRUSTED

    def planner(self, leak: float) -> DiffusionPlanner:
        """The (cached) sparse direct planner with this leak."""
        if leak not in self._planners:
            self._planners[leak] = DiffusionPlanner(self.graph, backend="sparse", leak=leak, cache_size=1)
        return self._planners[leak]

    def solve(self, starts, goals, leak: float | None = None) -> Plan:
        """The equilibrium maps for cells ``starts, goals (B, 2)`` (checked): a :class:`~pda.Plan`."""
        starts, goals = self._nodes(starts, goals)
        k, b = self.graph.num_nodes, len(starts)
        dtype = self.graph.positions.dtype
        source, sink = torch.zeros(b, k, dtype=dtype), torch.zeros(b, k, dtype=dtype)
        rows = torch.arange(b)
        source[rows, starts], sink[rows, goals] = 1.0, 1.0
        return self.planner(self.leak if leak is None else leak)(source, sink)

    def _nodes(self, starts, goals) -> tuple[Tensor, Tensor]:
        """The nodes ``(B,)`` of cells ``starts, goals (B, 2)``, checked (free cells inside the map)."""
        starts, goals = np.asarray(starts).reshape(-1, 2), np.asarray(goals).reshape(-1, 2)
        if len(starts) != len(goals):
            raise ValueError(f"got {len(starts)} starts but {len(goals)} goals")
        return torch.as_tensor(self.grid.nodes(starts, "start")), torch.as_tensor(self.grid.nodes(goals, "goal"))

    def plan(self, starts, goals, batch: int | None = None, progress: bool = False) -> list[GridPath]:
        """Plan every ``starts[i] → goals[i]`` (cells ``(x, y)``), ``batch`` maps per solve
        (default :func:`batch_size`); every cell is checked before any solve.

        The scenarios are solved in the order of their octile distances, so that each batch's
        descents, which step together until the longest ends, have similar lengths; the paths come
        back in the order given."""
        start_nodes, goal_nodes = self._nodes(starts, goals)
        batch = batch_size(self.graph.num_nodes) if batch is None else batch
        factorisation = self.planner(self.leak).factor(torch.zeros(self.graph.num_nodes, dtype=torch.bool))
        offsets = np.abs(self.grid.cells(start_nodes) - self.grid.cells(goal_nodes))  # cells (x, y), checked
        order = np.argsort(offsets.max(1) + (SQRT2 - 1) * offsets.min(1), kind="stable")
        paths: dict[int, GridPath] = {}
        bar = tqdm(total=len(start_nodes), desc="planning", unit="plan", disable=not progress, leave=False)
        for lo in range(0, len(order), batch):
            which = torch.from_numpy(order[lo : lo + batch])
            s, g = start_nodes[which], goal_nodes[which]
            reachable = factorisation.labels[s] == factorisation.labels[g]
            walks = self._walks(factorisation, s, g, reachable)
            for i, (walk, maps), goal, ok in zip(which.tolist(), walks, g.tolist(), reachable):
                cells = self.grid.cells(walk)
                if not ok:
                    state = Status.UNREACHABLE
                else:
                    state = Status.REACHED if walk[-1] == goal else Status.STUCK
                (x, y), (gx, gy) = cells[0], self.grid.cells([goal])[0]
                paths[i] = GridPath(
                    (int(x), int(y)), (int(gx), int(gy)), state, cells, octile_length(cells), self.leak, maps
                )
            bar.update(len(s))
        bar.close()
        return [paths[i] for i in range(len(order))]

    def _walks(
        self, f: Factorisation, starts: Tensor, goals: Tensor, reachable: Tensor
    ) -> list[tuple[np.ndarray, int]]:
        """The descent of every goal's map from its start (``(B,)`` nodes each): the visited nodes and
        the number of chained maps, with the maps of the batch alone in memory."""
        b, k = len(starts), self.graph.num_nodes
        rows = torch.arange(b)
        rhs = torch.zeros(b, k, dtype=self.graph.positions.dtype)
        if self.leak:
            rhs[rows, goals] = -self.scale
        else:
            rhs[rows, starts] += 1.0
            rhs[rows, goals] -= 1.0
        rhs[~reachable] = 0.0
        maps = f.solve(rhs).potential
        del rhs
        walks = descend(self.graph, maps, starts, relative=self.leak > 0)
        far = reachable & (maps[rows, starts].abs() < self.trusted) if self.leak else torch.zeros(b, dtype=torch.bool)
        return [
            self._chain(f, maps[i], int(starts[i])) if far[i] else (walk[walk >= 0].numpy(), 1)
            for i, walk in enumerate(walks)
        ]

    def _chain(self, f: Factorisation, goal_map: Tensor, start: int) -> tuple[np.ndarray, int]:
        """The descent from a ``start`` beyond the trusted range of ``goal_map (K,)`` through chained maps
        (see the module docstring): the visited nodes and the number of maps.

        Only the fronts are kept while the chain grows outwards; the inner maps are solved again,
        outermost first, as the descent reaches them: ``2m − 1`` solves for ``m`` maps beyond the goal's.
        """
        fronts, current = [], goal_map
        while float(current[start].abs()) < self.trusted:
            fronts.append(self._front(current))
            current = self._sourced(f, fronts[-1])
        pieces: list[Tensor] = []
        node = start
        for m in range(len(fronts), -1, -1):  # the outermost map first, the goal's map last
            phi = current if m == len(fronts) else goal_map if m == 0 else self._sourced(f, fronts[m - 1])
            walk = descend(self.graph, phi[None], torch.tensor([node]), relative=True)[0]
            walk = walk[walk >= 0]
            pieces.append(walk if not pieces else walk[1:])
            node = int(walk[-1])
        return torch.cat(pieces).numpy(), len(fronts) + 1

    def _front(self, phi: Tensor) -> tuple[Tensor, Tensor]:
        """The front of the trusted region of a leaky map ``phi (K,)``: its trusted nodes beside an
        untrusted one ``(F,)``, and their weights ``|φ|`` scaled to at most ``2^S`` ``(F,)``."""
        g = self.graph
        untrusted = (phi.abs() < self.trusted).to(phi.dtype)
        beside = g.divergence(untrusted[g.target][None])[0] > 0  # an untrusted neighbour
        nodes = ((untrusted == 0) & beside).nonzero()[:, 0]
        weights = phi[nodes].abs()
        return nodes, weights / weights.max() * self.scale

    def _sourced(self, f: Factorisation, front: tuple[Tensor, Tensor]) -> Tensor:
        """The leaky map ``(K,)`` of the outflow ``front`` (nodes and weights)."""
        nodes, weights = front
        rhs = torch.zeros(1, self.graph.num_nodes, dtype=weights.dtype)
        rhs[0, nodes] = -weights
        return f.solve(rhs).potential[0]


def summarise(paths: list[GridPath], optimal: list[float], seconds: float) -> dict:
    """Success rate, ``length / optimal`` (mean and worst over reached scenarios) and plans per second.

    A scenario with ``optimal == 0`` (start on the goal) counts as ratio 1.
    """
    reached = [p for p in paths if p.status == Status.REACHED]
    ratios = [p.length / o if o > 0 else 1.0 for p, o in zip(paths, optimal) if p.status == Status.REACHED]
    return {
        "scenarios": len(paths),
        "reached": len(reached),
        "unreachable": sum(p.status == Status.UNREACHABLE for p in paths),
        "success_rate": len(reached) / len(paths) if paths else 0.0,
        "mean_length_ratio": float(np.mean(ratios)) if ratios else None,
        "worst_length_ratio": float(np.max(ratios)) if ratios else None,
        "seconds": seconds,
        "plans_per_second": len(paths) / seconds if seconds > 0 else None,
    }
