"""Navigating an obstacle map with the PDA network in closed loop (the sensorimotor path).

The map is rasterised onto the state space ``[-1, 1]²`` (padded to a square with obstacle), the
plant is sensed through the retina, and every control step the network re-plans from where the
plant is. Steering by the raw flow at the plant can stall where flows balance, e.g. in front of
a wall with the goal straight behind it (the unit map is symmetric there), and the unit map,
whose source moves with the plant, can send it back and forth. :class:`PathFollowingModel`
therefore plans the **leaky goal field** (which does not depend on the plant) and **commits** to
its descent path: it tracks the node the plant is at, advances to the next node of the path when
the plant is nearer to it, and asks the network for ``Φ(q, v)`` with ``v`` towards that node.
Along the nodes it visits ``φ`` falls strictly, so no node is visited twice and the plant cannot
oscillate or deadlock while the map stands still.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import torch
from torch import Tensor

from pda import DiffusionPlanner, PDAController, Status, checks
from sensorimotor.loop import Run, simulate
from sensorimotor.maps.grid import GridMap
from sensorimotor.models import PDAModel, PlanMemory
from sensorimotor.plants import PointPlant
from sensorimotor.sds import SDS
from sensorimotor.tasks import Reach, Task


class MapFrame:
    """Where a grid map lies in the state space ``[-1, 1]²``, and what a retina sees of it.

    The map is centred in a square of ``side = max(H, W)`` cells; the extra cells are obstacle.

    Args:
        pixels: the retina's size ``R``: :meth:`obstacles` is seen at that resolution.
    """

    def __init__(self, grid: GridMap, pixels: int = 20):
        self.grid, self.pixels = grid, int(pixels)
        side = max(grid.width, grid.height)
        self.offset = ((side - grid.width) // 2, (side - grid.height) // 2)
        self.side = side

    def obstacles(self) -> Tensor:
        """``(1, R, R)`` occupancy image over the state space: a pixel is an obstacle (1) when any
        map cell it overlaps is one, or lies outside the map (conservative: what the plant avoids
        and what counts as a collision)."""
        image = np.ones((self.side, self.side))
        ox, oy = self.offset
        image[oy : oy + self.grid.height, ox : ox + self.grid.width] = ~self.grid.free
        zoom = -(-self.pixels // self.side)  # whole cells per pixel boundary: at least R a side
        fine = torch.tensor(np.kron(image, np.ones((zoom, zoom)))[None, None], dtype=torch.get_default_dtype())
        return torch.nn.functional.adaptive_max_pool2d(fine, self.pixels)[0]

    def to_state(self, cells) -> Tensor:
        """``(N, 2)`` state-space centres of cells ``(N, 2)`` given as ``(x, y)``."""
        cells = torch.as_tensor(np.asarray(cells, np.float64).reshape(-1, 2))
        h = 2.0 / self.side
        x = -1 + (cells[:, 0] + self.offset[0] + 0.5) * h
        y = 1 - (cells[:, 1] + self.offset[1] + 0.5) * h
        return torch.stack([x, y], 1).to(torch.get_default_dtype())

    def to_cells(self, points: Tensor) -> np.ndarray:
        """``(N, 2)`` fractional cell coordinates ``(x, y)`` of state-space points ``(N, 2)``."""
        p = points.detach().double().cpu().numpy().reshape(-1, 2)
        h = 2.0 / self.side
        return np.stack([(p[:, 0] + 1) / h - 0.5 - self.offset[0], (1 - p[:, 1]) / h - 0.5 - self.offset[1]], 1)


@dataclass(frozen=True)
class FollowMemory(PlanMemory):
    """What the path follower carries between control steps: the plan memory, and

    Attributes:
        node: ``(B,)`` the node each plant is at on its committed path (None before the first step).
        visits: the tracked node at every control step so far, ``(B,)`` each.
    """

    node: Tensor | None = None
    visits: tuple[Tensor, ...] = ()


class PathFollowingModel(PDAModel):
    """The PDA network steering along the committed descent path of the leaky goal field.

    The experienced pathway ``Φ(q, q̇)`` is the network's own (its planner, unchanged).

    Args:
        net: the (pre-wired or trained) network.
        leak: ``κ`` of the leaky goal field planned on the network's graph.
        method: ``"direct"`` or ``"spreading"`` (warm-started from the last map).
    """

    def __init__(self, net: PDAController, leak: float = 1.0, method: str = "direct"):
        super().__init__(net)
        self.planner = DiffusionPlanner(net.geometry.graph, method, leak=leak)
        self._spacing = float(net.geometry.graph.lengths().min())  # a plant farther from its node is lost

    def start(self, batch: int) -> FollowMemory:
        """No map, no node yet: the plant starts at the node nearest to it."""
        return FollowMemory()

    def planned(self, q: Tensor, task: Task, memory: PlanMemory) -> tuple[Tensor, Tensor, FollowMemory]:
        """The network's command towards the next node of the committed path, ``(B, m)``."""
        if not isinstance(memory, FollowMemory):
            raise TypeError(f"the path follower needs the FollowMemory its start() makes, got {type(memory).__name__}")
        if not isinstance(task, Reach):
            u, status, _ = super().planned(q, task, memory)
            return u, status, memory
        goal = task.goal.to(q).expand_as(q)
        obstacles = None if task.obstacles is None else task.obstacles.to(q.device)
        plan = self.net.plan(q, goal, obstacles, memory.potential, task.clearance, planner=self.planner)
        positions = plan.graph.positions.to(q.dtype)
        distance = torch.cdist(q, positions).masked_fill(plan.blocked, torch.inf)  # (B, K)
        nearest = distance.argmin(1)
        node = nearest if memory.node is None else memory.node
        far = distance.gather(1, node[:, None])[:, 0] > 1.5 * self._spacing
        node = torch.where(plan.blocked.gather(1, node[:, None])[:, 0] | far, nearest, node)
        walk = plan.descend(node, max_steps=2)  # (B, ≤ 3): the node, the next and the one after
        ahead = torch.where(walk[:, 1:2] >= 0, walk[:, 1:2], walk[:, :1])[:, 0] if walk.shape[1] > 1 else node
        closer = distance.gather(1, ahead[:, None])[:, 0] < distance.gather(1, node[:, None])[:, 0]
        if walk.shape[1] > 2:  # the plant is past the midpoint: commit to the next node
            beyond = torch.where(walk[:, 2] >= 0, walk[:, 2], ahead)
            node, ahead = torch.where(closer, ahead, node), torch.where(closer, beyond, ahead)
        elif walk.shape[1] > 1:
            node = torch.where(closer, ahead, node)
        at_goal = ahead == node  # the walk ends here: head for the goal itself
        target = torch.where(at_goal[:, None], goal, positions[ahead])
        offset = target - q
        v = task.speed * offset / offset.norm(dim=1, keepdim=True).clamp_min(torch.finfo(q.dtype).tiny)
        u = self.net.direction_command(q, v).to(q.dtype)
        unreachable = plan.status == Status.UNREACHABLE.code
        memory = replace(memory.after(plan.potential, plan.iterations), node=node, visits=(*memory.visits, node))
        return torch.where(unreachable[:, None], 0.0, u), plan.status, memory


def navigate(
    grid: GridMap,
    start: Sequence[int],
    goal: Sequence[int],
    net: PDAController | None = None,
    *,
    leak: float = 1.0,
    clearance: int = 1,
    speed: float = 1.0,
    duration: float = 20.0,
    period: float = 0.02,
    steering: str = "path",
    progress: bool = False,
) -> Navigation:
    """Steer a point plant from cell ``start`` to cell ``goal`` of ``grid`` with the PDA network.

    The map is rasterised onto the state space (:class:`MapFrame`), the plant ``q̇ = u`` is sensed
    through the retina and steered by :class:`PathFollowingModel` (feedforward, λ = 0).

    Args:
        grid: the map.
        start: the start cell ``(x, y)``.
        goal: the goal cell ``(x, y)``.
        net: the network (default: the pre-wired 20×20 one).
        leak: ``κ`` of the leaky goal field the path follower descends.
        clearance: safety margin in retina pixels around obstacles (1 keeps the continuous plant
            off the corners that the 8-neighbour retina graph cuts).
        steering: ``"path"`` (:class:`PathFollowingModel`) or ``"flow"``: the papers' command,
            the interneurons firing with the unit map's flow at the plant (:class:`PDAModel`).
        speed: the plant's speed along the path, state units per second.
        duration: the time limit in seconds.
        period: the control period in seconds.
        progress: show a progress bar.

    Returns:
        A :class:`Navigation`.
    """
    net = PDAController.prewired() if net is None else net
    frame = MapFrame(grid, net.retina.size)
    cells = [grid.check_cell(what, cell) for what, cell in (("start", start), ("goal", goal))]
    q0, target = frame.to_state(cells).unbind(0)
    tolerance = net.retina.spacing / 2
    task = Task.reach(target, speed, tolerance, obstacles=frame.obstacles(), clearance=clearance)
    path = checks.choice("steering", steering, ("path", "flow")) == "path"
    model = PathFollowingModel(net, leak) if path else PDAModel(net)
    run = simulate(PointPlant(), SDS(model, gain=0.0), task, q0[None], duration=duration, period=period, substeps=1,
                   progress=progress, desc="navigating")  # fmt: skip
    return Navigation(run[0], model, frame, task, cells[0], cells[1])


@dataclass
class Navigation:
    """A closed-loop run on a grid map: the run (its controller state holds the follower's ``visits``),
    the model, frame and task."""

    run: Run
    model: PDAModel
    frame: MapFrame
    task: Reach
    start: tuple[int, int]
    goal: tuple[int, int]

    @property
    def nodes(self) -> Tensor | None:
        """``(n,)`` the retina-graph nodes the plant committed to, in order (repeats removed);
        None when steered by the flow."""
        state = self.run.controller_state
        if state is None or not isinstance(state.memory, FollowMemory) or not state.memory.visits:
            return None
        nodes = torch.stack(state.memory.visits)[:, 0]
        return nodes[torch.cat([torch.ones(1, dtype=torch.bool, device=nodes.device), nodes[1:] != nodes[:-1]])]

    def summary(self) -> dict:
        """Status, length of the trajectory in map cells, and whether a node was visited twice."""
        cells = self.frame.to_cells(self.run.q[:, 0])
        nodes = [] if self.nodes is None else self.nodes.tolist()
        return {
            "start": list(self.start),
            "goal": list(self.goal),
            "status": self.run.status[0],
            "seconds": float(self.run.end[0]),
            "length": float(np.linalg.norm(np.diff(cells, axis=0), axis=1).sum()),
            "nodes_visited": len(nodes),
            "revisits": len(nodes) - len(set(nodes)) if self.nodes is not None else None,
            "trajectory": cells.round(3).tolist(),
        }

    def plot(self, ax, title: str | None = None) -> None:
        """Draw the leaky map at the start (decades), flows, obstacles, committed path and trajectory."""
        from pda.plotting import plot_plan

        net, obstacles = self.model.net, self.task.obstacles
        assert obstacles is not None  # navigate() always passes the map
        q0 = self.run.q[0, :1]
        planner = self.model.planner if isinstance(self.model, PathFollowingModel) else net.planner
        plan = net.plan(q0, self.task.goal.to(q0)[None], obstacles, clearance=self.task.clearance, planner=planner)
        colour, label = plan.potential[0], "activity φ (unit map, plant → goal)"
        if planner.leak:  # decades; nodes the goal's activity never reaches take the lowest value seen
            reached = colour != 0
            colour = colour.abs().clamp_min(torch.finfo(colour.dtype).tiny).log10()
            colour = torch.where(reached, colour, colour[reached].min() if bool(reached.any()) else 0.0)
            label = f"log10 |φ| (leaky map, κ = {planner.leak:g})"
        path = None if self.nodes is None else plan.graph.positions[self.nodes].double().numpy()
        plot_plan(ax, plan.graph, colour, plan.flow[0], blocked=plan.blocked[0], path=path,
                  trajectory=self.run.q[:, 0].double().numpy(), start=q0[0].tolist(), goal=self.task.goal.tolist(),
                  title=title, solid=net.blocked(obstacles)[0], label=label)  # fmt: skip
