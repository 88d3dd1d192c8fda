"""Closed-loop steps per second with the PDA network in the loop, and where the time goes.

Each control step senses the plants through the retina, plans twice (the planned use towards
the goal, and the experienced use over the last period), fires the interneurons, reads out the
commands, updates SDS and integrates the plants. The baseline, run in the same process, is the
same loop with the exact analytic inverse model (no network). Task: Fig. 4c, the inhomogeneous
rotation, lower-left → upper-right corner, planner on.

Run: ``python tests/benchmarks/bench_closed_loop.py [--steps N]``.
"""

from __future__ import annotations

import argparse

import torch
from _timing import best_of  # this folder: the scripts run from here

from pda import PDAController
from sensorimotor.loop import simulate
from sensorimotor.models import AnalyticModel, PDAModel
from sensorimotor.plants import PointPlant, RadialRotation
from sensorimotor.sds import SDS
from sensorimotor.tasks import Task


def starts(batch: int, dtype) -> torch.Tensor:
    g = torch.Generator().manual_seed(0)
    return torch.rand(batch, 2, generator=g, dtype=dtype) * 0.3 - 0.95  # near the lower-left corner


def loop_rate(model, batch: int, steps: int, dtype) -> float:
    """Control steps per second (all plants of the batch advance one step)."""
    plant, task = PointPlant(RadialRotation()), Task.reach([0.85, 0.85], speed=0.5, tolerance=1e-3)
    q0 = starts(batch, dtype)
    period = 0.01  # short steps: no plant reaches the goal within the run
    seconds = best_of(
        lambda: simulate(plant, SDS(model, 2.0), task, q0, duration=steps * period, period=period, substeps=2), 3
    )
    return (steps + 1) / seconds


def stages(net: PDAController, batch: int, dtype) -> dict[str, float]:
    """Milliseconds per call of each stage of one control step, at this batch size.

    A step calls the two uses of Φ once each; each use senses (retina, geometry), plans, fires
    and reads out, so the stages above them overlap with them.
    """
    q = starts(batch, dtype) + 0.3
    goal = torch.tensor([[0.85, 0.85]], dtype=dtype).expand(batch, 2)
    image = net.retina(q)
    occ, occ_goal = net.geometry.occupancy(image), net.occupancy(goal)
    plan = net.planner(occ, occ_goal)
    gate = occ / occ.sum(1, keepdim=True)
    edges = net.interneurons.local(gate)
    firing = net.interneurons.from_potential(plan.potential, gate, edges)
    plant = PointPlant(RadialRotation())
    u = torch.zeros_like(q)
    model = PDAModel(net)
    task = Task.reach([0.85, 0.85], speed=0.5)
    parts = {
        "retina": lambda: net.retina(q),
        "geometry (occupancy)": lambda: net.geometry.occupancy(image),
        "planner (direct solve)": lambda: net.planner(occ, occ_goal),
        "interneurons (local firing + readout)": lambda: net.interneurons.readout(
            net.interneurons.from_potential(plan.potential, gate, net.interneurons.local(gate)), edges
        ),
        "control layer": lambda: net.control(firing, edges),
        "Φ(q, v): plan_command": lambda: model.planned(q, task),
        "Φ(q, q̇): displacement_command": lambda: model.experienced(q, q + 0.005, 0.01),
        "plant (2 RK4 substeps)": lambda: [plant.step(0.0, q, u, 0.005) for _ in range(2)],
    }
    reps = max(3, 2000 // batch)
    out = {}
    for name, fn in parts.items():
        fn()
        out[name] = best_of(lambda fn=fn: [fn() for _ in range(reps)], 3) / reps * 1e3
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=40, help="control steps per timed run")
    args = p.parse_args()
    torch.set_num_threads(max(1, torch.get_num_threads()))
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
    for dtype in (torch.float32, torch.float64):
        net = PDAController.prewired().to(dtype)
        rates = {}
        for batch in (1, 1024):
            pda = rates[batch] = loop_rate(PDAModel(net), batch, args.steps, dtype)
            exact = loop_rate(AnalyticModel(PointPlant()), batch, args.steps, dtype)
            print(
                f"{str(dtype):14s} batch {batch:5d}: PDA loop {pda:8.0f} steps/s = {pda * batch:10.0f} plant-steps/s;"
                f" analytic-model loop {exact:8.0f} steps/s; PDA/analytic time ratio {exact / pda:5.1f}×"
            )
        for batch in (1, 1024):
            parts = stages(net, batch, dtype)
            total = 1e3 / rates[batch]
            print(f"  where the time goes, batch {batch} ({total:.3f} ms per closed-loop step):")
            for name, ms in parts.items():
                print(f"    {name:38s} {ms:8.3f} ms  ({100 * ms / total:5.1f}% of a step)")


if __name__ == "__main__":
    main()
