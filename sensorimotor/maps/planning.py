"""Planning on a map's own grid: every free cell a node, the diffusion planner, descent paths.

The planner is :class:`pda.DiffusionPlanner` on the map's 8-neighbour graph (no corner cutting,
conductance ``1/ℓ``), solved exactly with one sparse factorisation reused for every scenario.
A path is the steepest descent of the equilibrium map from start to goal along 8-neighbour moves:
the papers' method, which cannot get stuck. With ``leak = 0`` the map is the papers'
unit source/sink map; with ``leak > 0`` it is the leaky goal field, whose descent
follows near-shortest paths.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from tqdm import tqdm

from pda import DiffusionPlanner, Plan, Status, memory
from sensorimotor.maps.grid import GridMap, octile_length

#: smallest |φ| at the start that the leaky map's descent trusts; below it the leak is reduced
UNDERFLOW = 1e-250
#: measured peak bytes per free cell: the graph with its factorisation, and each map of a batch
BYTES_PER_CELL, BYTES_PER_CELL_AND_PLAN = 1_600, 80
#: maps solved at once by :meth:`GridPlanner.plan`
BATCH = 64


def require_memory(cells: int, scenarios: int, what: str) -> None:
    """Refuse, before any work, planning ``scenarios`` paths on a map of ``cells`` free cells that
    the available memory cannot hold (:func:`pda.memory.require`)."""
    nbytes = cells * (BYTES_PER_CELL + BYTES_PER_CELL_AND_PLAN * min(max(scenarios, 1), BATCH))
    memory.require(nbytes, what, "use a smaller map")


@dataclass
class GridPath:
    """One planned path on a grid map.

    Attributes:
        start, goal: cells ``(x, y)``.
        status: ``REACHED``, ``UNREACHABLE`` (no free path joins them) or ``STUCK`` (the
            descent ended elsewhere: never seen for a converged map, reported if it happens).
        path: ``(N, 2)`` cells ``(x, y)`` from start (to goal when reached), 8-adjacent.
        length: octile length of ``path``.
        leak: the leak of the map this path descends (lower than asked if the map underflowed).
    """

    start: tuple[int, int]
    goal: tuple[int, int]
    status: Status
    path: np.ndarray
    length: float
    leak: float

    def to_dict(self) -> dict:
        """JSON-ready dict: ``start``, ``goal``, ``status``, ``length``, ``leak`` and ``path`` (lists)."""
        return {
            "start": list(self.start),
            "goal": list(self.goal),
            "status": self.status,
            "length": self.length,
            "leak": self.leak,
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

    def planner(self, leak: float) -> DiffusionPlanner:
        """The (cached) sparse direct planner with this leak."""
        if leak not in self._planners:
            self._planners[leak] = DiffusionPlanner(self.graph, backend="sparse", leak=leak, cache_size=1)
        return self._planners[leak]

    def solve(self, starts, goals, leak: float | None = None) -> Plan:
        """The equilibrium maps for cells ``starts, goals (B, 2)`` (checked): a :class:`~pda.Plan`."""
        starts, goals = np.asarray(starts).reshape(-1, 2), np.asarray(goals).reshape(-1, 2)
        if len(starts) != len(goals):
            raise ValueError(f"got {len(starts)} starts but {len(goals)} goals")
        k, b = self.graph.num_nodes, len(starts)
        dtype = self.graph.positions.dtype
        source, sink = torch.zeros(b, k, dtype=dtype), torch.zeros(b, k, dtype=dtype)
        rows = torch.arange(b)
        for name, cells, occupancy in (("start", starts, source), ("goal", goals, sink)):
            occupancy[rows, torch.as_tensor(self.grid.nodes(cells, name))] = 1.0
        return self.planner(self.leak if leak is None else leak)(source, sink)

    def plan(self, starts, goals, batch: int = BATCH, progress: bool = False) -> list[GridPath]:
        """Plan every ``starts[i] → goals[i]`` (cells ``(x, y)``), ``batch`` maps per solve.

        A leaky map whose value at the start underflows (``|φ| < 1e-250``: a start very far from
        the goal) is solved again with a quarter of the leak until it does not (below 1e-4 the
        unit map, which never underflows, takes over).
        """
        starts, goals = np.asarray(starts).reshape(-1, 2), np.asarray(goals).reshape(-1, 2)
        out: list[GridPath] = []
        bar = tqdm(total=len(starts), desc="planning", unit="plan", disable=not progress, leave=False)
        for lo in range(0, len(starts), batch):
            out += self._plan_batch(starts[lo : lo + batch], goals[lo : lo + batch], self.leak)
            bar.update(min(batch, len(starts) - lo))
        bar.close()
        return out

    def _plan_batch(self, starts: np.ndarray, goals: np.ndarray, leak: float) -> list[GridPath]:
        plan = self.solve(starts, goals, leak)
        start_nodes = plan.source.argmax(1)
        at_start = plan.potential.gather(1, start_nodes[:, None])[:, 0].abs()
        low = plan.reachable & (at_start < UNDERFLOW) & (leak > 0)  # the leaky map underflowed at the start
        walks = plan.descend(start_nodes)
        goal_nodes = plan.sink.argmax(1)
        paths = []
        for i, (walk, status) in enumerate(zip(walks, plan.status.tolist())):
            if bool(low[i]):
                smaller = leak / 4 if leak / 4 >= 1e-4 else 0.0  # the unit map never underflows
                paths += self._plan_batch(starts[i : i + 1], goals[i : i + 1], smaller)
                continue
            nodes = walk[walk >= 0].numpy()
            cells = self.grid.cells(nodes)
            if status == Status.UNREACHABLE.code:
                state = Status.UNREACHABLE
            else:
                state = Status.REACHED if nodes[-1] == int(goal_nodes[i]) else Status.STUCK
            start, goal = (int(starts[i, 0]), int(starts[i, 1])), (int(goals[i, 0]), int(goals[i, 1]))
            paths.append(GridPath(start, goal, state, cells, octile_length(cells), leak))
        return paths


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
