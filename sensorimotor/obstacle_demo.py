"""The main demo: plan around obstacles on the pre-wired 20×20 PDA network and steer a plant.

The plant is the ideal point plant ``q̇ = u`` driven by the feedforward controller
``u = Φ(q, v)`` with the planner on (:func:`sensorimotor.loop.simulate` with ``λ = 0``); the
network re-plans from the plant's position every step (the factorisation of the fixed obstacle
map is reused, so each re-plan is one matrix product).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from pda import DiffusionPlanner, PDAController, steepest_descent
from sensorimotor.loop import simulate
from sensorimotor.models import PDAModel, PlanMemory
from sensorimotor.plants import PointPlant
from sensorimotor.sds import SDS
from sensorimotor.tasks import Task


def wall_and_shelf(size: int = 20) -> torch.Tensor:
    """The built-in obstacle map ``(1, size, size)``: a wall hanging from the top edge between
    plant and goal (the straight line is blocked), and a shelf under the goal."""
    img = torch.zeros(1, size, size)
    c = size // 2
    img[0, : (7 * size) // 10, c - 1 : c + 1] = 1.0  # the wall; the way round is at the bottom
    img[0, (7 * size) // 20, c + 3 : c + 7] = 1.0  # the shelf
    return img


@dataclass
class DemoConfig:
    """Resolved settings of the demo (saved beside its outputs)."""

    start: list[float] = field(default_factory=lambda: [-0.6, 0.6])
    goal: list[float] = field(default_factory=lambda: [0.6, 0.6])
    size: int = 20
    method: str = "direct"
    speed: float = 1.0
    dt: float = 0.02
    max_steps: int = 1000
    clearance: int = 1
    checkpoint: str | None = None


def run_demo(config: DemoConfig, out: Path, progress: bool = True) -> dict:
    """Plan, follow the plan with the network's commands, save ``plan.png`` and ``plan.json``.

    Returns:
        The summary written to ``plan.json``.
    """
    from matplotlib.figure import Figure

    from pda.plotting import plot_plan
    from sensorimotor.io import atomic_write, write_json

    if config.checkpoint is None:
        net = PDAController.prewired(config.size, method=config.method)
    else:
        from pda.checkpoint import load_trained

        net = load_trained(config.checkpoint)
        if net.retina.size != config.size:
            raise ValueError(f"the checkpoint holds a {net.retina.size}×{net.retina.size} network, not {config.size}")
        net.planner = DiffusionPlanner(net.geometry.graph, config.method)
    obstacles = wall_and_shelf(config.size)
    start, goal = torch.tensor([config.start]), torch.tensor([config.goal])
    graph = net.geometry.graph
    solid = net.blocked(obstacles)

    t0 = time.perf_counter()
    plan = net.plan(start, goal, obstacles, clearance=config.clearance)
    plan_seconds = time.perf_counter() - t0
    status = plan.statuses()[0]
    nodes = steepest_descent(graph, plan.potential[0], int(plan.source[0].argmax()), plan.blocked[0])
    path = graph.positions[nodes].double().numpy()
    path_length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    reached_node = bool(plan.sink[0, nodes[-1]] > 0)

    model = PDAModel(net)
    tolerance = net.retina.spacing / 2
    task = Task.reach(goal[0], config.speed, tolerance, obstacles=obstacles, clearance=config.clearance)
    t0 = time.perf_counter()
    run = simulate(
        PointPlant(), SDS(model, gain=0.0), task, start, duration=config.max_steps * config.dt, period=config.dt,
        substeps=1, progress=progress, desc="steering",
    )[0]  # fmt: skip
    steer_seconds = time.perf_counter() - t0
    memory = run.controller_state.memory if run.controller_state is not None else PlanMemory()
    trajectory = run.q[:, 0].double().numpy()
    outcome = run.status[0]

    fig = Figure(figsize=(7.5, 7.2), layout="constrained")
    ax = fig.subplots()
    plot_plan(
        ax,
        graph,
        plan.potential[0],
        plan.flow[0],
        blocked=plan.blocked[0],
        path=path,
        trajectory=trajectory,
        start=config.start,
        goal=config.goal,
        solid=solid[0],
        title=f"PDA network {config.size}×{config.size}: activity map, flow and path",
    )
    fig.legend(loc="outside lower center", ncols=3, fontsize=8)  # below the map: it hides none of it
    atomic_write(out / "plan.png", lambda tmp: fig.savefig(tmp, dpi=120, format="png"))

    summary = {
        "config": asdict(config),
        "plan": {
            "status": status,
            "descent_reaches_goal": reached_node,
            "path_nodes": len(nodes),
            "path_length": path_length,
            "residual": float(plan.residual[0]),
            "seconds": plan_seconds,
        },
        "steering": {
            "outcome": outcome,
            "steps": len(trajectory) - 1,
            "final_distance": float(np.linalg.norm(trajectory[-1] - np.array(config.goal))),
            "trajectory_length": float(np.linalg.norm(np.diff(trajectory, axis=0), axis=1).sum()),
            "mean_sweeps_per_step": memory.sweeps / max(memory.plans, 1),
            "seconds": steer_seconds,
        },
    }
    write_json(out / "plan.json", summary)
    return summary
