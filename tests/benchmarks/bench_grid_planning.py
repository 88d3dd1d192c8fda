"""Path quality and scenario throughput on Moving AI maps (``python tests/benchmarks/bench_grid_planning.py``).

Prints, side by side in one run:
1. every benchmark map under ``tests/data/movingai``: success rate and ``length / optimal`` (mean,
   worst) of the descent of the papers' unit map (κ = 0) and of the leaky map (κ = 1), with plans/s;
2. the 256×256 map: our scenario throughput (one sparse Cholesky factorisation, batched solves,
   batched descent) against ``scipy.sparse.linalg.spsolve`` once per scenario (same system, same
   descent), as plans per second and their ratio.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import scipy.sparse.linalg as spla
import torch

from pda import descend
from sensorimotor.maps.files import read_map, read_scen, scenario_file
from sensorimotor.maps.planning import GridPlanner, summarise

DATA = Path(__file__).resolve().parents[1] / "data/movingai"


def quality() -> None:
    print("\n1. path quality of the descent: unit map (κ = 0, the papers') and leaky map (κ = 1)")
    print(f"{'map':>18s} {'size':>8s} {'scen':>5s} | {'κ=0 ok':>6s} {'mean':>6s} {'worst':>6s} {'plans/s':>8s} | "
          f"{'κ=1 ok':>6s} {'mean':>6s} {'worst':>6s} {'plans/s':>8s}")  # fmt: skip
    for path in sorted(DATA.glob("*/*.map")):
        grid = read_map(path)
        scenarios = read_scen(scenario_file(path), grid, path)
        cells = [f"{path.stem:>18s} {f'{grid.width}x{grid.height}':>8s} {len(scenarios):5d}"]
        for leak in (0.0, 1.0):
            t0 = time.perf_counter()
            planner = GridPlanner(grid, leak=leak)
            paths = planner.plan([s.start for s in scenarios], [s.goal for s in scenarios])
            s = summarise(paths, [s.optimal for s in scenarios], time.perf_counter() - t0)
            ok, mean, worst = 100 * s["success_rate"], s["mean_length_ratio"], s["worst_length_ratio"]
            cells.append(f"{ok:5.1f}% {mean:6.3f} {worst:6.2f} {s['plans_per_second']:8.0f}")
        print(" | ".join(cells))


def throughput(baseline: int) -> None:
    path = DATA / "LayeredMAPF/Boston_2_256.map"
    grid = read_map(path)
    scenarios = read_scen(scenario_file(path), grid, path)
    starts, goals = [s.start for s in scenarios], [s.goal for s in scenarios]
    print(f"\n2. scenario throughput on {grid.name} ({grid.width}x{grid.height}, {int(grid.free.sum())} free cells, "
          f"{len(scenarios)} scenarios; spsolve on the first {baseline})")  # fmt: skip
    print(f"{'κ':>4s} {'ours plans/s':>13s} {'spsolve plans/s':>16s} {'ratio':>7s}")
    for leak in (0.0, 1.0):
        planner = GridPlanner(grid, leak=leak)
        t0 = time.perf_counter()
        planner.plan(starts, goals)
        ours = len(scenarios) / (time.perf_counter() - t0)  # includes the one factorisation

        graph = planner.graph
        index = grid.index
        t0 = time.perf_counter()
        for s in scenarios[:baseline]:
            a, b = index[s.start[1], s.start[0]], index[s.goal[1], s.goal[0]]
            system, rhs = graph.grounded_laplacian(leak=leak)[0], np.zeros(graph.num_nodes)
            rhs[b] = -1.0
            if not leak:
                rhs[a] = 1.0
            phi = torch.as_tensor(spla.spsolve(system.tocsc(), rhs))[None]
            descend(graph, phi, torch.tensor([a]), relative=leak > 0)  # the same descent as ours
        theirs = baseline / (time.perf_counter() - t0)
        print(f"{leak:4g} {ours:13.0f} {theirs:16.1f} {ours / theirs:6.0f}×")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--baseline", type=int, default=40, help="scenarios solved by spsolve (default 40)")
    args = p.parse_args()
    torch.set_num_threads(2)
    quality()
    throughput(args.baseline)


if __name__ == "__main__":
    main()
