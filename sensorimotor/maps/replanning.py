"""On-line replanning on a grid map: a walker chases a moving goal past a moving obstacle.

"For on-line control the map is kept up to date as plant, goal or obstacles move; changes
are small between steps, so relaxation from the previous map is fast." A :class:`Scenario` puts
on a :class:`~sensorimotor.maps.grid.GridMap` a walker (the plant, one cell), a goal patrolling
back and forth along a track of cells and a square block sliding back and forth along a row or
column. :func:`run_replanning` runs the control loop; at every step

1. the goal and the block move (the goal one cell every ``goal_every`` steps, the block one cell
   every ``block_every`` steps). The goal waits while its next cell lies under the block; the
   block is never placed over the walker or the goal: it waits that step and turns back;
2. the leaky goal field ``(L + κ I) φ = −s_goal`` is updated by spreading
   (Chebyshev-accelerated Jacobi sweeps, :class:`pda.DiffusionPlanner`) warm-started from the
   previous map (the first map is solved cold). The planner's graph holds every free cell of the
   static map, so node indices stay fixed; the block is passed as the blocked set;
3. the walker takes one step, to the next node of the map's steepest descent from its node
   (:func:`pda.descend`). The planner blocks nodes, not edges, so the map lets a diagonal pass a
   corner of the block; the walker does not: such a move is left out of its choice, as the static
   map's rule (no corner cutting) leaves it out of the graph.

**Convergence and the far field.** Spreading stops when ``max |s − (L + κ) φ| <= tol`` and the
activity has reached every node of the goal's component. The leaky map falls by decades per
cell, so far from the goal a change leaves residuals below ``tol``: a warm-started map keeps
slightly stale values there (in the benchmark every sampled move still equals the exact map's
first descent step). When the sweep budget cuts a solve short, the walker can stand where the
activity has not arrived, with no way down; the loop then keeps sweeping (more warm-started calls,
at most ``max_retries``), counting those sweeps in the step's total, and otherwise waits this
step. A goal cut off from the walker by the block is *unreachable*: the map is left as it is and
the walker waits.

**Cost.** The map does not depend on the walker. A block move changes it by about ``|φ|`` at
the block, which falls by decades per cell from the goal: away from the goal an update is one
check and 8 sweeps, against some 140 for a cold solve of a 128×128 map (the activity must
travel across the map). A goal move changes the map by O(1) at the goal: 16–40 sweeps.

The run ends ``"reached"`` when the walker stands on the goal, ``"out of time"`` after
``steps`` steps. :mod:`sensorimotor.maps.animation` draws a run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import torch
from scipy.sparse import csgraph
from tqdm import tqdm

from pda import DiffusionPlanner, descend
from sensorimotor.maps.grid import GridMap, check_path, octile_length

__all__ = [
    "ReplanningRun",
    "Scenario",
    "make_scenario",
    "run_replanning",
]


def _count(name: str, value, least: int = 1) -> int:
    """``value`` as an int, refused unless it is an integer ``>= least``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < least:
        raise ValueError(f"{name} must be an integer >= {least}, got {value!r}")
    return int(value)


def _cell(grid: GridMap, what: str, cell) -> tuple[int, int]:
    return grid.check_cell(what, tuple(int(v) for v in np.asarray(cell).reshape(-1)))


class _Patrol:
    """A position index walking back and forth over ``n`` track positions (turning at the ends)."""

    def __init__(self, n: int):
        self.n, self.index, self.direction = n, 0, 1

    def next_index(self) -> int:
        """The index the next move goes to (the current one for a track of one position)."""
        if self.n == 1:
            return 0
        if not 0 <= self.index + self.direction < self.n:
            self.direction = -self.direction
        return self.index + self.direction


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
        block: the block's side in cells (it covers ``block × block`` cells).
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
        k = _count("block (the side in cells)", self.block)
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
        object.__setattr__(self, "goal_every", _count("goal_every", self.goal_every))
        object.__setattr__(self, "block_every", _count("block_every", self.block_every))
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
        return bool(0 <= cell[0] - corner[0] < self.block and 0 <= cell[1] - corner[1] < self.block)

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


def _shortest_path(grid: GridMap, a: tuple[int, int], b: tuple[int, int]) -> np.ndarray:
    """``(N, 2)`` an octile-shortest cell path from ``a`` to ``b`` (Dijkstra), ``a`` first."""
    index = grid.index
    _, pred = csgraph.dijkstra(grid.lengths_matrix(), indices=int(index[a[1], a[0]]), return_predecessors=True)
    node, nodes = int(index[b[1], b[0]]), []
    while node >= 0:
        nodes.append(node)
        node = int(pred[node])
    return grid.cells(nodes[::-1])


def make_scenario(
    grid: GridMap,
    seed: int | np.random.Generator = 0,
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
    k = max(2, size // 16) if block is None else _count("block", block)
    patrol = max(2, size // 4) if patrol is None else _count("patrol", patrol)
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

    def clear(c) -> bool:
        return not any(0 <= p[0] - c[0] < k and 0 <= p[1] - c[1] < k for p in (start, goal))

    if not clear(corners[0]):
        corners = corners[::-1]
    ok = np.flatnonzero([clear(c) for c in corners])
    if not len(ok):
        raise ValueError(f"every position of the {k}x{k} block covers the walker or the goal on map {grid.name!r}")
    return Scenario(grid, start, goal_track, corners[int(ok[0]) :], k, goal_every, block_every)


@dataclass
class ReplanningRun:
    """The record of one replanning run of ``T`` steps on a map with ``K`` free cells.

    Attributes:
        scenario: the scenario run.
        status: ``"reached"`` (the walker stands on the goal) or ``"out of time"``.
        sweeps: ``(T,)`` spreading sweeps of each step's update, extra sweeps for a stuck walker
            included (0 on unreachable steps).
        retries: ``(T,)`` extra warm-started planner calls of each step.
        seconds: ``(T,)`` wall time of each step's update: planner calls and descent.
        walker: ``(T + 1, 2)`` walker cell ``(x, y)`` before the first step and after every step.
        goal: ``(T, 2)`` goal cell of every step.
        block: ``(T, 4)`` block rectangle ``(x, y, w, h)`` of every step.
        action: ``(T,)`` what the walker did: ``"moved"``, ``"waited"`` (stuck after the extra
            sweeps), ``"unreachable"`` or ``"at goal"``.
        cold_sweeps: sweeps of a cold spreading solve (from zero, same tolerance, no budget) of
            the last problem the run solved (0 if the goal was never reachable).
        cold_seconds: wall time of that cold solve (its blocked set already prepared).
        tol, budget, max_retries, leak: the planner settings.
        potentials: ``(T, K)`` the map ``φ`` after each step's update (for pictures; not in
            :meth:`to_dict`), or None when not kept.
    """

    scenario: Scenario
    status: str
    sweeps: np.ndarray
    retries: np.ndarray
    seconds: np.ndarray
    walker: np.ndarray
    goal: np.ndarray
    block: np.ndarray
    action: list[str]
    cold_sweeps: int
    cold_seconds: float
    tol: float
    budget: int
    max_retries: int
    leak: float
    potentials: np.ndarray | None = field(default=None, repr=False)

    @property
    def steps(self) -> int:
        """Number of steps run ``T``."""
        return len(self.sweeps)

    @property
    def reached(self) -> bool:
        """Whether the walker reached the goal."""
        return self.status == "reached"

    @property
    def solved(self) -> np.ndarray:
        """``(T,)`` bool: the steps that updated the map (every step but the unreachable ones)."""
        return np.asarray(self.action) != "unreachable"

    @property
    def warm_sweeps(self) -> np.ndarray:
        """``(T',)`` sweeps of the warm-started updates: every solved step after the first (the cold one)."""
        return self.sweeps[self.solved][1:]

    @property
    def waits(self) -> int:
        """Steps the walker stayed stuck on a spurious extremum after the extra sweeps."""
        return self.action.count("waited")

    @property
    def unreachable_steps(self) -> int:
        """Steps the block cut the goal off from the walker."""
        return self.action.count("unreachable")

    @property
    def updates_per_second(self) -> float:
        """``T`` over the total update time."""
        return self.steps / float(self.seconds.sum())

    @property
    def path_length(self) -> float:
        """Octile length of the walker's trajectory."""
        return octile_length(self.walker)

    def summary(self) -> dict:
        """Summary numbers (JSON-ready).

        ``first_sweeps`` is the cold first map's, the sweep statistics are over :attr:`warm_sweeps`
        (None where there are none), ``updates_per_second`` is over every step.
        """
        warm = self.warm_sweeps
        stats = (float(warm.mean()), float(np.median(warm)), int(warm.max())) if len(warm) else (None,) * 3
        return {
            "status": self.status,
            "steps": self.steps,
            "reached": self.reached,
            "first_sweeps": int(self.sweeps[self.solved][0]) if self.solved.any() else None,
            "sweeps_mean": stats[0],
            "sweeps_median": stats[1],
            "sweeps_max": stats[2],
            "cold_sweeps": self.cold_sweeps,
            "cold_seconds": self.cold_seconds,
            "updates_per_second": self.updates_per_second,
            "waits": self.waits,
            "unreachable_steps": self.unreachable_steps,
            "retries": int(self.retries.sum()),
            "path_length": self.path_length,
        }

    def to_dict(self) -> dict:
        """JSON-ready dict: ``scenario``, ``settings``, ``summary`` and one record per step."""
        steps = [
            {
                "step": t,
                "sweeps": int(self.sweeps[t]),
                "retries": int(self.retries[t]),
                "seconds": float(self.seconds[t]),
                "walker": self.walker[t + 1].tolist(),
                "goal": self.goal[t].tolist(),
                "block": self.block[t].tolist(),
                "action": self.action[t],
                "status": self.status if t == self.steps - 1 else "running",
            }
            for t in range(self.steps)
        ]
        settings = {"tol": self.tol, "budget": self.budget, "max_retries": self.max_retries, "leak": self.leak}
        return {"scenario": self.scenario.to_dict(), "settings": settings, "summary": self.summary(), "steps": steps}


def run_replanning(
    scenario: Scenario,
    *,
    steps: int = 400,
    tol: float = 1e-9,
    budget: int = 256,
    max_retries: int = 32,
    leak: float = 1.0,
    keep_maps: bool = True,
    progress: bool = False,
) -> ReplanningRun:
    """Run the control loop of ``scenario`` (see the module docstring) for at most ``steps`` steps.

    Args:
        scenario: walker, goal and block.
        steps: the step limit (then the status is ``"out of time"``).
        tol: the spreading tolerance on ``max |s − (L + κ) φ|``.
        budget: the planner's ``max_sweeps`` per call.
        max_retries: at most this many extra warm-started calls per step for a stuck walker.
        leak: ``κ > 0`` of the leaky goal field.
        keep_maps: keep every step's map in :attr:`ReplanningRun.potentials` (for pictures).
        progress: show a tqdm progress bar.

    Raises:
        ValueError: ``steps`` or ``budget`` below 1, ``max_retries`` below 0, ``tol`` or ``leak`` not
            a positive number.
    """
    steps, budget, max_retries = _count("steps", steps), _count("budget", budget), _count("max_retries", max_retries, 0)
    if not 0 < tol < float("inf"):
        raise ValueError(f"tol must be a finite number > 0, got {tol}")
    if not leak > 0:
        raise ValueError(f"leak must be > 0 (the walker descends the leaky goal field), got {leak}")
    grid, k = scenario.grid, scenario.block
    graph = grid.graph()
    index = grid.index  # (H, W) node of every free cell, −1 on obstacles
    cells = grid.cells(np.arange(graph.num_nodes))
    corners = scenario.block_track
    # every block position keeps its blocked set prepared: the block revisits them all
    planner = DiffusionPlanner(
        graph, method="spreading", leak=leak, tol=tol, max_sweeps=budget, cache_size=len(corners) + 1
    )
    source = torch.zeros(1, graph.num_nodes, dtype=graph.positions.dtype)
    sink = torch.zeros_like(source)

    def blocked_at(corner) -> torch.Tensor:
        x, y = (int(v) for v in corner)
        under = index[y : y + k, x : x + k]
        mask = torch.zeros(graph.num_nodes, dtype=torch.bool)
        mask[torch.as_tensor(under[under >= 0])] = True
        return mask

    def first_step(potential: torch.Tensor, n: int, blocked: torch.Tensor, corner) -> int | None:
        # One step of the descent. The planner blocks nodes, not edges: a diagonal move past a
        # corner of the block is refused here by blocking the diagonal neighbour for this step.
        mask = blocked.clone()
        x, y = cells[n]
        for dx, dy in ((-1, -1), (-1, 1), (1, -1), (1, 1)):
            if scenario.covers(corner, (x + dx, y)) or scenario.covers(corner, (x, y + dy)):
                if 0 <= x + dx < grid.width and 0 <= y + dy < grid.height and index[y + dy, x + dx] >= 0:
                    mask[int(index[y + dy, x + dx])] = True
        path = descend(graph, potential, torch.tensor([n]), mask, relative=True, max_steps=1)[0]
        return int(path[1]) if len(path) > 1 and path[1] >= 0 else None

    def node(cell) -> int:
        return int(index[cell[1], cell[0]])

    walker, goal = node(scenario.start), node(scenario.goal_track[0])
    goals, blocks = _Patrol(len(scenario.goal_track)), _Patrol(len(corners))
    phi = last = None
    record: dict[str, list] = {key: [] for key in ("sweeps", "retries", "seconds", "goal", "block", "action", "maps")}
    trail = [cells[walker]]
    status = "out of time"
    for t in tqdm(range(steps), desc="replanning", unit="step", disable=not progress, leave=False):
        if t and t % scenario.goal_every == 0:  # (1) the goal, then the block, move
            nxt = goals.next_index()
            if not scenario.covers(corners[blocks.index], scenario.goal_track[nxt]):
                goals.index = nxt
                goal = node(scenario.goal_track[nxt])
        if t and t % scenario.block_every == 0:
            nxt = blocks.next_index()
            if any(scenario.covers(corners[nxt], cells[n]) for n in (walker, goal)):
                blocks.direction = -blocks.direction  # wait, and turn back
            else:
                blocks.index = nxt
        corner = corners[blocks.index]
        blocked = blocked_at(corner)
        source.zero_()[0, walker] = 1.0
        sink.zero_()[0, goal] = 1.0

        t0 = time.perf_counter()
        sweeps = retries = 0
        labels = planner.factor(blocked).labels
        if labels[walker] != labels[goal]:
            action = "unreachable"  # the map stays as it was for the next warm start
        else:
            plan = planner(source, sink, blocked, initial=phi)  # (2) warm-started spreading (cold at first)
            sweeps = int(plan.iterations[0])
            nxt = first_step(plan.potential, walker, blocked, corner)
            while nxt is None and walker != goal and retries < max_retries:  # stuck: sweep on
                plan = planner(source, sink, blocked, initial=plan.potential)
                sweeps, retries = sweeps + int(plan.iterations[0]), retries + 1
                nxt = first_step(plan.potential, walker, blocked, corner)
            phi, last = plan.potential, (source.clone(), sink.clone(), blocked)
            if walker == goal:
                action = "at goal"
            elif nxt is not None:  # (3) one step down the map
                walker, action = nxt, "moved"
            else:
                action = "waited"
        record["seconds"].append(time.perf_counter() - t0)
        record["sweeps"].append(sweeps)
        record["retries"].append(retries)
        record["goal"].append(cells[goal])
        record["block"].append([int(corner[0]), int(corner[1]), k, k])
        record["action"].append(action)
        if keep_maps:
            record["maps"].append(np.zeros(graph.num_nodes) if phi is None else phi[0].numpy().copy())
        trail.append(cells[walker])
        if walker == goal:
            status = "reached"
            break

    cold_sweeps, cold_seconds = 0, 0.0
    if last is not None:  # the last map updated, solved again from zero without the budget
        cold = DiffusionPlanner(graph, method="spreading", leak=leak, tol=tol, cache_size=1)
        cold.factor(last[2])
        t0 = time.perf_counter()
        cold_sweeps = int(cold(*last).iterations[0])
        cold_seconds = time.perf_counter() - t0
    return ReplanningRun(
        scenario=scenario,
        status=status,
        sweeps=np.array(record["sweeps"], np.int64),
        retries=np.array(record["retries"], np.int64),
        seconds=np.array(record["seconds"]),
        walker=np.array(trail, np.int64),
        goal=np.array(record["goal"], np.int64),
        block=np.array(record["block"], np.int64),
        action=record["action"],
        cold_sweeps=cold_sweeps,
        cold_seconds=cold_seconds,
        tol=float(tol),
        budget=int(budget),
        max_retries=int(max_retries),
        leak=float(leak),
        potentials=np.stack(record["maps"]) if keep_maps else None,
    )
