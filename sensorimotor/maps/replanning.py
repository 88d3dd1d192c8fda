"""On-line replanning on a grid map: the control loop of a scenario and the record of its run.

"For on-line control the map is kept up to date as plant, goal or obstacles move; changes
are small between steps, so relaxation from the previous map is fast." A
:class:`~sensorimotor.maps.scenario.Scenario` (:mod:`sensorimotor.maps.scenario`) puts a walker, a
patrolling goal and a sliding block on a map. :func:`run_replanning` runs its control loop; at
every step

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

The run ends :attr:`~pda.Status.REACHED` (``"reached goal"``) when the walker stands on the goal,
:attr:`~pda.Status.OUT_OF_TIME` after ``steps`` steps; :class:`ReplanningRun` records it and
:mod:`sensorimotor.maps.animation` draws it. The scenario and its generator are in
:mod:`sensorimotor.maps.scenario`.

>>> from sensorimotor.maps.procedural import make_map
>>> from sensorimotor.maps.scenario import make_scenario
>>> run = run_replanning(make_scenario(make_map("rooms", 16, seed=0), seed=0), steps=50, keep_maps=False)
>>> run.status, run.steps, run.action[0]
(<Status.REACHED: 'reached goal'>, 9, 'moved')
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import torch
from torch import Tensor
from tqdm import tqdm

from pda import DiffusionPlanner, LateralGraph, Status, checks, descend
from sensorimotor.maps.grid import octile_length
from sensorimotor.maps.scenario import Scenario

__all__ = ["ReplanningRun", "run_replanning"]

_DIAGONALS = ((-1, -1), (-1, 1), (1, -1), (1, 1))


@dataclass(kw_only=True)
class ReplanningRun:
    """The record of one replanning run of ``T`` steps on a map with ``K`` free cells.

    Attributes:
        scenario: the scenario run.
        status: :attr:`~pda.Status.REACHED` (the walker stands on the goal) or
            :attr:`~pda.Status.OUT_OF_TIME`.
        sweeps: ``(T,)`` spreading sweeps of each step's update, extra sweeps for a stuck walker
            included (0 on unreachable steps).
        retries: ``(T,)`` extra warm-started planner calls of each step.
        seconds: ``(T,)`` wall time of each step's update: planner calls and descent.
        walker: ``(T + 1, 2)`` walker cell ``(x, y)`` before the first step and after every step.
        goal: ``(T, 2)`` goal cell of every step.
        block: ``(T, 4)`` block rectangle ``(x, y, w, h)`` of every step.
        action: ``(T,)`` what the walker did: ``"moved"``, ``"waited"`` (stuck after the extra
            sweeps), :attr:`~pda.Status.UNREACHABLE` (``"unreachable"``) or ``"at goal"``.
        cold_sweeps: sweeps of a cold spreading solve (from zero, same tolerance, no budget) of
            the last problem the run solved (0 if the goal was never reachable).
        cold_seconds: wall time of that cold solve (its blocked set already prepared).
        tol, budget, max_retries, leak: the planner settings.
        potentials: ``(T, K)`` the map ``φ`` after each step's update (for pictures; not in
            :meth:`to_dict`), or None when not kept.
    """

    scenario: Scenario
    status: Status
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
        return self.status == Status.REACHED

    @property
    def solved(self) -> np.ndarray:
        """``(T,)`` bool: the steps that updated the map (every step but the unreachable ones)."""
        return np.asarray(self.action) != Status.UNREACHABLE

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
        return self.action.count(Status.UNREACHABLE)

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
                "status": self.status if t == self.steps - 1 else Status.RUNNING,
            }
            for t in range(self.steps)
        ]
        settings = {"tol": self.tol, "budget": self.budget, "max_retries": self.max_retries, "leak": self.leak}
        return {"scenario": self.scenario.to_dict(), "settings": settings, "summary": self.summary(), "steps": steps}


class _Patrol:
    """A position index walking back and forth over ``n`` track positions (turning at the ends)."""

    def __init__(self, n: int):
        self.n, self.index, self.direction = n, 0, 1

    def next_index(self) -> int:
        """The index the next move goes to (the current one for a track of one position).

        At an end of the track this turns the direction first, whether or not the move is then made.
        """
        if self.n == 1:
            return 0
        if not 0 <= self.index + self.direction < self.n:
            self.direction = -self.direction
        return self.index + self.direction


class _Problem(NamedTuple):
    """One step's spreading problem on the ``K`` free cells of the static map."""

    source: Tensor  # (1, K) the walker's node
    sink: Tensor  # (1, K) the goal's node
    blocked: Tensor  # (K,) bool: the free cells under the block
    corner: np.ndarray  # (2,) the block's top-left corner (x, y)


@dataclass(frozen=True, eq=False)
class _World:
    """What stays fixed during a run: the scenario, the static map's graph and the planner."""

    scenario: Scenario
    graph: LateralGraph  # every free cell of the static map, node indices fixed
    index: np.ndarray  # (H, W) node of every free cell, −1 on obstacles
    cells: np.ndarray  # (K, 2) cell (x, y) of every node
    planner: DiffusionPlanner

    @classmethod
    def build(cls, scenario: Scenario, *, leak: float, tol: float, budget: int) -> _World:
        """The static map's graph and a spreading planner of ``budget`` sweeps a call."""
        graph = scenario.grid.graph()
        # every block position keeps its blocked set prepared: the block revisits them all
        planner = DiffusionPlanner(
            graph, method="spreading", leak=leak, tol=tol, max_sweeps=budget, cache_size=len(scenario.block_track) + 1
        )
        return cls(scenario, graph, scenario.grid.index, scenario.grid.cells(np.arange(graph.num_nodes)), planner)

    def node(self, cell) -> int:
        """The node of ``cell (x, y)``."""
        return int(self.index[cell[1], cell[0]])

    def problem(self, walker: int, goal: int, corner: np.ndarray) -> _Problem:
        """The problem of walker and goal on nodes ``walker`` and ``goal``, the block at ``corner``."""
        source = torch.zeros(1, self.graph.num_nodes, dtype=self.graph.positions.dtype)
        sink = torch.zeros_like(source)
        source[0, walker], sink[0, goal] = 1.0, 1.0
        return _Problem(source, sink, self.scenario.blocked_nodes(corner), corner)

    def corner_cuts(self, n: int, corner: np.ndarray) -> list[int]:
        """The diagonal neighbours of node ``n`` a move to which would pass a corner of the block at ``corner``."""
        x, y = self.cells[n]
        grid, covers = self.scenario.grid, self.scenario.covers
        cuts = []
        for dx, dy in _DIAGONALS:
            if covers(corner, (x + dx, y)) or covers(corner, (x, y + dy)):
                if 0 <= x + dx < grid.width and 0 <= y + dy < grid.height and self.index[y + dy, x + dx] >= 0:
                    cuts.append(int(self.index[y + dy, x + dx]))
        return cuts

    def first_step(self, potential: Tensor, n: int, problem: _Problem) -> int | None:
        """The node one step down the ``(1, K)`` map ``potential`` from node ``n``, or None where there is no way down.

        The planner blocks nodes, not edges: a diagonal move past a corner of the block is refused
        by blocking the diagonal neighbour for this step.
        """
        mask = problem.blocked.clone()
        mask[self.corner_cuts(n, problem.corner)] = True
        path = descend(self.graph, potential, torch.tensor([n]), mask, relative=True, max_steps=1)[0]
        return int(path[1]) if len(path) > 1 and path[1] >= 0 else None


@dataclass
class _State:
    """The loop's run-time state: walker and goal, both patrols, the last map and its problem."""

    walker: int  # the walker's node
    goal: int  # the goal's node
    goals: _Patrol  # the goal's position on the scenario's goal track
    blocks: _Patrol  # the block's position on the scenario's block track
    phi: Tensor | None = None  # (1, K) the last map, the next warm start
    last: _Problem | None = None  # the problem of the last map

    @classmethod
    def start(cls, world: _World) -> _State:
        """Walker, goal and block on their first cells, no map yet."""
        scenario = world.scenario
        goals, blocks = _Patrol(len(scenario.goal_track)), _Patrol(len(scenario.block_track))
        return cls(world.node(scenario.start), world.node(scenario.goal_track[0]), goals, blocks)

    def map_values(self, k: int) -> np.ndarray:
        """``(K,)`` a copy of the last map, zeros before the first (``k`` the number of nodes ``K``)."""
        return np.zeros(k) if self.phi is None else self.phi[0].numpy().copy()


@dataclass(frozen=True)
class _Step:
    """The record of one control step."""

    sweeps: int  # spreading sweeps, the extra ones included
    retries: int  # extra warm-started planner calls
    seconds: float  # wall time of the update
    goal: np.ndarray  # (2,) the goal's cell (x, y)
    corner: np.ndarray  # (2,) the block's top-left corner (x, y)
    action: str  # what the walker did
    potential: np.ndarray | None  # (K,) the map after the update, or None when maps are not kept


def _move_goal_and_block(world: _World, state: _State, t: int) -> None:
    """Step (1) of step ``t``: the goal, then the block, advance when their period comes round.

    The goal waits while its next cell lies under the block; the block waits and turns back where
    it would cover the walker or the goal.
    """
    scenario = world.scenario
    corners = scenario.block_track
    if t and t % scenario.goal_every == 0:
        nxt = state.goals.next_index()
        if not scenario.covers(corners[state.blocks.index], scenario.goal_track[nxt]):
            state.goals.index = nxt
            state.goal = world.node(scenario.goal_track[nxt])
    if t and t % scenario.block_every == 0:
        nxt = state.blocks.next_index()
        if any(scenario.covers(corners[nxt], world.cells[n]) for n in (state.walker, state.goal)):
            state.blocks.direction = -state.blocks.direction  # wait, and turn back
        else:
            state.blocks.index = nxt


def _relax(world: _World, state: _State, problem: _Problem, max_retries: int) -> tuple[Tensor, int | None, int, int]:
    """Step (2): the map of ``problem`` warm-started from the last one (cold at first).

    While the walker has no way down (the sweep budget cut the solve short), the planner is called
    again from the new map, at most ``max_retries`` times.

    Returns:
        The ``(1, K)`` map, the walker's next node on it (None: no way down), the sweeps of all
        calls and the number of extra calls.
    """
    plan = world.planner(problem.source, problem.sink, problem.blocked, initial=state.phi)
    sweeps, retries = int(plan.iterations[0]), 0
    nxt = world.first_step(plan.potential, state.walker, problem)
    while nxt is None and state.walker != state.goal and retries < max_retries:  # stuck: sweep on
        plan = world.planner(problem.source, problem.sink, problem.blocked, initial=plan.potential)
        sweeps, retries = sweeps + int(plan.iterations[0]), retries + 1
        nxt = world.first_step(plan.potential, state.walker, problem)
    return plan.potential, nxt, sweeps, retries


def _update(world: _World, state: _State, problem: _Problem, max_retries: int) -> tuple[int, int, str]:
    """Steps (2) and (3): update the map unless the goal is cut off, then the walker moves or waits.

    Returns:
        The step's sweeps, extra planner calls and action.
    """
    labels = world.planner.factor(problem.blocked).labels
    if labels[state.walker] != labels[state.goal]:
        return 0, 0, Status.UNREACHABLE  # the map stays as it was for the next warm start
    state.phi, nxt, sweeps, retries = _relax(world, state, problem, max_retries)
    state.last = problem
    if state.walker == state.goal:
        return sweeps, retries, "at goal"
    if nxt is None:
        return sweeps, retries, "waited"
    state.walker = nxt  # (3) one step down the map
    return sweeps, retries, "moved"


def _cold_solve(world: _World, problem: _Problem | None) -> tuple[int, float]:
    """Sweeps and seconds of a cold spreading solve of ``problem`` (from zero, no budget); 0 without one.

    The blocked set is prepared before the clock starts.
    """
    if problem is None:
        return 0, 0.0
    cold = DiffusionPlanner(
        world.graph, method="spreading", leak=world.planner.leak, tol=world.planner.tol, cache_size=1
    )
    cold.factor(problem.blocked)
    t0 = time.perf_counter()
    sweeps = int(cold(problem.source, problem.sink, problem.blocked).iterations[0])
    return sweeps, time.perf_counter() - t0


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
        steps: the step limit (then the status is :attr:`~pda.Status.OUT_OF_TIME`).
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
    steps, budget, max_retries = (
        checks.count("steps", steps),
        checks.count("budget", budget),
        checks.count("max_retries", max_retries, 0),
    )
    if not 0 < tol < float("inf"):
        raise ValueError(f"tol must be a finite number > 0, got {tol}")
    if not leak > 0:
        raise ValueError(f"leak must be > 0 (the walker descends the leaky goal field), got {leak}")
    world = _World.build(scenario, leak=leak, tol=tol, budget=budget)
    state = _State.start(world)
    trail, log = [world.cells[state.walker]], []
    status = Status.OUT_OF_TIME
    for t in tqdm(range(steps), desc="replanning", unit="step", disable=not progress, leave=False):
        _move_goal_and_block(world, state, t)
        problem = world.problem(state.walker, state.goal, scenario.block_track[state.blocks.index])
        t0 = time.perf_counter()
        sweeps, retries, action = _update(world, state, problem, max_retries)
        seconds = time.perf_counter() - t0
        potential = state.map_values(world.graph.num_nodes) if keep_maps else None
        log.append(_Step(sweeps, retries, seconds, world.cells[state.goal], problem.corner, action, potential))
        trail.append(world.cells[state.walker])
        if state.walker == state.goal:
            status = Status.REACHED
            break
    settings = {"tol": float(tol), "budget": budget, "max_retries": max_retries, "leak": float(leak)}
    return _record(scenario, status, log, trail=trail, cold=_cold_solve(world, state.last), settings=settings)


def _record(
    scenario: Scenario, status: Status, log: list[_Step], *, trail: list, cold: tuple[int, float], settings: dict
) -> ReplanningRun:
    """The :class:`ReplanningRun` of the steps ``log``: ``trail`` the walker's cells, ``cold`` the cold solve."""
    maps = [s.potential for s in log if s.potential is not None]
    return ReplanningRun(
        scenario=scenario,
        status=status,
        sweeps=np.array([s.sweeps for s in log], np.int64),
        retries=np.array([s.retries for s in log], np.int64),
        seconds=np.array([s.seconds for s in log]),
        walker=np.array(trail, np.int64),
        goal=np.array([s.goal for s in log], np.int64),
        block=np.array([[*s.corner, scenario.block, scenario.block] for s in log], np.int64),
        action=[s.action for s in log],
        cold_sweeps=cold[0],
        cold_seconds=cold[1],
        potentials=np.stack(maps) if maps else None,
        **settings,
    )
