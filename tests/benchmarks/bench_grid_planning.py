"""Path quality and scenario throughput on Moving AI maps (``python tests/benchmarks/bench_grid_planning.py``).

Prints, side by side in one run:
1. every benchmark map under ``tests/data/movingai``: success rate and ``length / optimal`` (mean,
   worst) of the descent of the papers' unit map (κ = 0) and of the leaky map (κ = 1), with plans/s;
2. the 256×256 map: our scenario throughput (one sparse Cholesky factorisation, batched solves,
   batched descent) against ``scipy.sparse.linalg.spsolve`` once per scenario (same system, same
   descent), as plans per second and their ratio;
3. open 512² and 1024² maps: factorising the library's own grounded system and solving it for
   16 goals, ours (:class:`pda.solvers.SparseCholesky`, and the same factor with every goal solved
   whole, as before the forward solve on the reach) against what a user would pick: CHOLMOD's
   supernodal factor through scikit-sparse (when installed: it needs SuiteSparse's headers),
   cvxopt's CHOLMOD called directly (a dense solve per column) and cholespy's simplicial CHOLMOD;
4. ``GridPlanner.plan`` on the open 1024² map with ``--scenarios`` random scenarios, in a fresh
   process (seconds, peak resident memory), against scipy's Dijkstra per scenario (the path
   from its predecessors), extrapolated from ``--baseline`` scenarios.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import torch
from cholespy import CholeskySolverD, MatrixType
from cvxopt import cholmod, matrix, spmatrix
from scipy.sparse import csgraph

from pda import cholmod as pda_cholmod
from pda import descend
from pda.solvers import SparseCholesky
from sensorimotor.maps.files import read_map, read_scen, scenario_file
from sensorimotor.maps.grid import GridMap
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


def sksparse_cholmod(a: sp.csc_matrix):
    """CHOLMOD's supernodal factor through scikit-sparse, or None where it is not installed."""
    try:
        from sksparse.cholmod import cholesky
    except ImportError:
        return None
    factor = cholesky(a, mode="supernodal")
    return lambda rhs: factor(rhs.T).T


def cvxopt_cholmod(a: sp.csc_matrix):
    """cvxopt's CHOLMOD as its documentation shows it: ``cholmod.linsolve``'s factor, a dense solve per column."""
    lower = sp.tril(a, format="coo")
    m = spmatrix(lower.data, lower.row.astype(np.int64), lower.col.astype(np.int64), a.shape)
    factor = cholmod.symbolic(m)
    cholmod.numeric(m, factor)

    def solve(rhs: np.ndarray) -> np.ndarray:
        x = matrix(rhs.T.copy())  # (K, B), column-major
        cholmod.solve(factor, x)
        return np.array(x).T

    return solve


def cholespy_simplicial(a: sp.csc_matrix):
    """cholespy's simplicial CHOLMOD (the library's factor before, and its CUDA path)."""
    coo = a.tocoo()
    ij = [torch.as_tensor(v.astype(np.int64)) for v in (coo.row, coo.col)]
    factor = CholeskySolverD(a.shape[0], *ij, torch.as_tensor(coo.data), MatrixType.COO)

    def solve(rhs: np.ndarray) -> np.ndarray:
        x = np.zeros((a.shape[0], rhs.shape[0]))
        factor.solve(np.ascontiguousarray(rhs.T), x)
        return x.T

    return solve


def whole_solves(a: sp.csc_matrix, positions: torch.Tensor):
    """Ours with every goal solved whole (CHOLMOD's ``sys = A``), not by the forward solve on its reach."""
    factor = SparseCholesky.factorise(a, positions)

    def solve(rhs: np.ndarray) -> np.ndarray:
        kept, pda_cholmod.REACH_SUPERNODES = pda_cholmod.REACH_SUPERNODES, -1
        try:
            return factor.solve(torch.as_tensor(rhs)).potential.numpy()
        finally:
            pda_cholmod.REACH_SUPERNODES = kept

    return solve


def factorisations(sizes: list[int], goals: int) -> None:
    print(f"\n3. open maps: factorise the library's grounded system (κ = 1), solve it for {goals} goals")
    print(f"{'map':>6s} {'solver':>30s} {'factorise s':>12s} {'solve ms/goal':>14s} {'vs ours':>18s}")
    for size in sizes:
        graph = GridMap(np.ones((size, size), bool)).graph()
        a = graph.grounded_laplacian(leak=1.0)[0]
        rhs = np.zeros((goals, a.shape[0]))
        rhs[np.arange(goals), np.random.default_rng(size).choice(a.shape[0], goals, replace=False)] = -1.0
        rows = []
        for name, make in [
            ("ours: SparseCholesky", lambda: SparseCholesky.factorise(a, graph.positions)),
            ("ours, every goal solved whole", lambda: whole_solves(a, graph.positions)),
            ("CHOLMOD supernodal, scikit-sparse", lambda: sksparse_cholmod(a)),
            ("cvxopt CHOLMOD, column solves", lambda: cvxopt_cholmod(a)),
            ("cholespy, simplicial", lambda: cholespy_simplicial(a)),
        ]:
            t0 = time.perf_counter()
            solver = make()
            factorise = time.perf_counter() - t0
            if solver is None:
                print(f"{size:5d}² {name:>30s}   not installed (pip install scikit-sparse, with SuiteSparse)")
                continue
            solve = (lambda r: solver.solve(torch.as_tensor(r)).potential.numpy()) if rows == [] else solver
            t0 = time.perf_counter()
            phi = solve(rhs)
            per_goal = (time.perf_counter() - t0) / goals
            assert np.abs(a @ phi.T - rhs.T).max() < 1e-9, name  # the same system, solved
            rows.append((factorise, per_goal))
            (f0, s0), ratio = rows[0], ""
            if len(rows) > 1:
                ratio = f"{factorise / f0:5.1f}× {per_goal / s0:5.1f}×"
            print(f"{size:5d}² {name:>30s} {factorise:12.2f} {per_goal * 1e3:14.1f} {ratio:>18s}")
    print("   'vs ours': the baseline's factorisation time and solve time per goal over ours")


def status_kib(field: str) -> float:
    """A field of /proc/self/status in KiB (VmRSS: resident now, VmHWM: peak resident)."""
    with open("/proc/self/status") as f:
        return float(next(line.split()[1] for line in f if line.startswith(field + ":")))


def scenarios(size: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(size)
    return rng.integers(0, size, (n, 2)), rng.integers(0, size, (n, 2))


def planning_child(size: int, n: int) -> None:
    grid = GridMap(np.ones((size, size), bool))
    starts, goals = scenarios(size, n)
    t0 = time.perf_counter()
    paths = GridPlanner(grid, leak=1.0).plan(starts, goals, progress=True)
    seconds = time.perf_counter() - t0
    chained = sum(p.maps > 1 for p in paths)
    print(f"{seconds:.2f} {status_kib('VmHWM') / 2**20:.2f} {chained} {sum(p.status == 'reached goal' for p in paths)}")


def planning(size: int, n: int, baseline: int) -> None:
    print(f"\n4. GridPlanner.plan on the open {size}² map, {n} random scenarios (κ = 1), against scipy's Dijkstra")
    command = [sys.executable, __file__, "--child-plan", str(size), str(n)]
    seconds, peak, chained, reached = map(
        float, subprocess.run(command, capture_output=True, text=True, check=True).stdout.split()
    )
    print(f"   ours: {seconds:.1f} s (graph, factorisation, solves, descents), peak resident {peak:.2f} GiB, "
          f"{reached:.0f} reached, {chained:.0f} through chained maps")  # fmt: skip
    grid = GridMap(np.ones((size, size), bool))
    starts, goals = scenarios(size, baseline)
    t0 = time.perf_counter()
    lengths = grid.lengths_matrix()
    for (sx, sy), (gx, gy) in zip(starts, goals):
        _, before = csgraph.dijkstra(lengths, indices=int(grid.index[gy, gx]), return_predecessors=True)
        node, path = int(grid.index[sy, sx]), []
        while node >= 0:
            path.append(node)
            node = int(before[node])
    theirs = (time.perf_counter() - t0) / baseline * n
    print(f"   scipy Dijkstra, one search per scenario: {theirs:.1f} s for {n} (from {baseline}); ours / Dijkstra = "
          f"{seconds / theirs:.2f}×")  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--baseline", type=int, default=40, help="scenarios solved by spsolve and Dijkstra (default 40)")
    p.add_argument(
        "--sizes", type=int, nargs="+", default=[512, 1024], help="open maps of section 3 (default 512 1024)"
    )
    p.add_argument("--scenarios", type=int, default=1000, help="scenarios of section 4 (default 1000)")
    p.add_argument("--child-plan", type=int, nargs=2, help=argparse.SUPPRESS)
    args = p.parse_args()
    torch.set_num_threads(2)
    if args.child_plan:
        planning_child(*args.child_plan)
        return
    quality()
    throughput(args.baseline)
    factorisations(args.sizes, 16)
    planning(1024, args.scenarios, args.baseline)


if __name__ == "__main__":
    main()
