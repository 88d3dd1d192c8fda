"""Planner speed and scale, side by side with scipy (run: ``python tests/benchmarks/bench_planner.py``).

Prints measured ratios against baselines run in the same process:
1. 20×20 network, fixed obstacles, a batch of 4,096 plans, against ``scipy.sparse.linalg.spsolve``
   once per plan (target: >= 200,000 plans/s and >= 20× spsolve);
2. one plan at a time with a new obstacle map each call, against spsolve;
3. 64², 128², 256² grids: our exact solver against scipy's direct solver, fresh and pre-factorised
   (target: within 2× of the pre-factorised scipy solve);
4. peak memory of the 256² solve (in a fresh subprocess).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import torch
from _timing import best_of  # this folder: the scripts run from here

from pda import DiffusionPlanner, LateralGraph, PDAController


def grounded(graph: LateralGraph, blocked: torch.Tensor) -> sp.csc_matrix:
    """The grounded system scipy solves (the same system our exact solver factorises)."""
    return graph.grounded_laplacian(blocked)[0]


def random_blocked(rng: np.random.Generator, size: int, density: float) -> torch.Tensor:
    return torch.as_tensor(rng.random(size * size) < density)


def point_problems(rng, k: int, blocked: torch.Tensor, n: int) -> tuple[torch.Tensor, torch.Tensor]:
    free = np.flatnonzero(~blocked.numpy())
    src, snk = torch.zeros(n, k), torch.zeros(n, k)
    src[torch.arange(n), torch.as_tensor(rng.choice(free, n))] = 1.0
    snk[torch.arange(n), torch.as_tensor(rng.choice(free, n))] = 1.0
    return src, snk


def batch_throughput(rng) -> None:
    print("\n1. 20×20 network, fixed obstacles, batch of 4,096 plans")
    obstacles = torch.zeros(1, 20, 20)
    obstacles[0, :14, 9:11] = 1.0
    obstacles[0, 7, 13:17] = 1.0
    for dtype in (torch.float32, torch.float64):
        net = PDAController.prewired().to(dtype)
        blocked = net.blocked(obstacles.to(dtype))[0]
        free = np.flatnonzero(~blocked.numpy())
        plant = net.geometry.graph.positions[torch.as_tensor(rng.choice(free, 4096))] + 0.03
        goal = net.geometry.graph.positions[torch.as_tensor(rng.choice(free, 4096))] - 0.03
        source, sink = net.occupancy(plant), net.occupancy(goal)
        net.planner(source[:1], sink[:1], blocked)  # factorise once
        t = best_of(lambda: net.planner(source, sink, blocked), 9)
        t_flow = best_of(lambda: net.planner(source, sink, blocked).flow, 9)
        t_full = best_of(lambda: net.plan_command(plant, goal, 1.0, obstacles.to(dtype)), 5)
        print(
            f"   {str(dtype):14s} planner φ + status: {4096 / t:10,.0f} plans/s   "
            f"φ + every edge flow: {4096 / t_flow:10,.0f} plans/s   "
            f"whole network (positions → u): {4096 / t_full:10,.0f} plans/s"
        )
        if dtype == torch.float32:
            ours = 4096 / t
    a = grounded(net.geometry.graph, blocked)
    rhs = (source - sink).double().numpy()
    n = 300
    t = best_of(lambda: [spla.spsolve(a, rhs[i]) for i in range(n)], 3)
    print(f"   scipy spsolve, one call per plan:             {n / t:12,.0f} plans/s")
    print(f"   RATIO batched float32 / spsolve = {ours / (n / t):.0f}×   (target >= 20×; >= 200,000 plans/s)")


def new_map_each_call(rng) -> None:
    print("\n2. one plan at a time, a new random obstacle map (15%) each call, 20×20 grid")
    graph = LateralGraph.image_grid(20)
    maps = [random_blocked(rng, 20, 0.15) for _ in range(200)]
    problems = [point_problems(rng, 400, m, 1) for m in maps]
    results = {}
    for backend in ("dense", "sparse"):
        planner = DiffusionPlanner(graph, backend=backend, cache_size=1)
        t0 = time.perf_counter()
        for m, (s, g) in zip(maps, problems):
            planner(s, g, m).flow  # noqa: B018 -- materialise the edge flows too
        results[backend] = len(maps) / (time.perf_counter() - t0)
    t0 = time.perf_counter()
    for m, (s, g) in zip(maps, problems):
        spla.spsolve(grounded(graph, m), (s - g)[0].double().numpy())
    scipy_rate = len(maps) / (time.perf_counter() - t0)
    for backend, rate in results.items():
        print(f"   ours, {backend:6s} backend (factorise + solve + flows): {rate:8,.0f} plans/s")
    print(f"   scipy: build grounded Laplacian + spsolve:           {scipy_rate:8,.0f} plans/s")
    print(
        f"   RATIO sparse / scipy = {results['sparse'] / scipy_rate:.2f}×, "
        f"dense / scipy = {results['dense'] / scipy_rate:.2f}×"
    )


def scaling(rng) -> None:
    print("\n3. scaling: one plan (φ and status) on an n×n grid with 10% obstacles (float64, sparse Cholesky)")
    print(
        f"   {'grid':>8s} {'ours 1st':>10s} {'ours cached':>12s} {'spsolve':>10s} "
        f"{'scipy splu.solve':>17s} {'ratio':>7s}"
    )
    for size in (64, 128, 256):
        graph = LateralGraph.image_grid(size).to(torch.float64)
        blocked = random_blocked(rng, size, 0.1)
        s, g = point_problems(rng, size * size, blocked, 1)
        planner = DiffusionPlanner(graph, backend="sparse")
        t0 = time.perf_counter()
        planner(s, g, blocked)
        first = time.perf_counter() - t0
        cached = best_of(lambda: planner(s, g, blocked))
        a = grounded(graph, blocked)
        b = (s - g)[0].numpy()
        t_spsolve = best_of(lambda: spla.spsolve(a, b), 3)
        lu = spla.splu(a)
        t_pre = best_of(lambda: lu.solve(b))
        print(
            f"   {size:>4d}²   {first * 1e3:8.1f}ms {cached * 1e3:10.2f}ms {t_spsolve * 1e3:8.1f}ms "
            f"{t_pre * 1e3:15.2f}ms {cached / t_pre:6.2f}×"
        )
    print("   RATIO column: ours (factorisation reused) / scipy pre-factorised solve (target <= 2×)")


def status_kib(field: str) -> float:
    """A field of /proc/self/status in KiB (VmRSS: resident now, VmHWM: peak resident)."""
    with open("/proc/self/status") as f:
        return float(next(line.split()[1] for line in f if line.startswith(field + ":")))


def peak_memory_child() -> None:
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")  # reset the peak-resident mark to the current resident size
    base = status_kib("VmRSS")
    rng = np.random.default_rng(0)
    graph = LateralGraph.image_grid(256).to(torch.float64)
    blocked = random_blocked(rng, 256, 0.1)
    s, g = point_problems(rng, 256 * 256, blocked, 1)
    planner = DiffusionPlanner(graph)
    planner(s, g, blocked)
    peak = status_kib("VmHWM")
    print(f"{base / 1024:.1f} {peak / 1024:.1f}")


def peak_memory() -> None:
    print("\n4. peak memory of the 256² solve (fresh process, peak resident set size, Linux)")
    out = subprocess.run([sys.executable, __file__, "--child-memory"], capture_output=True, text=True, check=True)
    base, peak = map(float, out.stdout.split())
    print(f"   after imports {base:.0f} MiB, peak {peak:.0f} MiB: the solve adds {peak - base:.0f} MiB")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--child-memory", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child_memory:
        peak_memory_child()
        return
    rng = np.random.default_rng(args.seed)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, scipy {sp.__name__.split('.')[0]}")
    batch_throughput(rng)
    new_map_each_call(rng)
    scaling(rng)
    peak_memory()


if __name__ == "__main__":
    main()
