"""Replanning rate with a moving obstacle on a 128×128 map (run: ``python tests/benchmarks/bench_replanning.py``).

The on-line loop of :mod:`sensorimotor.maps.replanning` (warm-started leaky spreading, one descent
step, extra sweeps for a stuck walker) on ``rooms`` 128×128: once with a static goal (only the
block and the walker move), once with the goal patrolling too. Target: >= 50 updates/s. Then the
same problems, step by step, solved again as baselines:

* warm spreading alone (no descent), every blocked set already prepared;
* cold spreading from zero (same tolerance, no budget);
* the exact direct solve, ``DiffusionPlanner(graph, backend="sparse", leak=1.0)`` (sparse Cholesky):
  refactorised whenever the blocked set changes (a cache of one factor), and with one cached
  factor per block position (the block revisits its positions).

``agree`` is the share of the walker's moves that are also the first step of the exact map's
descent (ties and the block's corners aside, the warm map is then as good as the exact one).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from pda import DiffusionPlanner, descend
from sensorimotor.maps.procedural import make_map
from sensorimotor.maps.replanning import ReplanningRun, run_replanning
from sensorimotor.maps.scenario import Scenario, make_scenario


def problems(run: ReplanningRun) -> list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]]:
    """``(source (1, K), sink (1, K), blocked (K,))`` of every step that updated the map."""
    grid = run.scenario.grid
    k = int(grid.free.sum())
    index = grid.index
    out = []
    for t in np.flatnonzero(run.solved):
        blocked = run.scenario.blocked_nodes(run.block[t][:2])
        source, sink = torch.zeros(1, k, dtype=torch.float64), torch.zeros(1, k, dtype=torch.float64)
        source[0, index[run.walker[t][1], run.walker[t][0]]] = 1.0
        sink[0, index[run.goal[t][1], run.goal[t][0]]] = 1.0
        out.append((source, sink, blocked))
    return out


def replay(planner: DiffusionPlanner, cases, warm: bool) -> tuple[np.ndarray, np.ndarray]:
    """Sweeps and seconds of every case, warm-started from the previous map or not."""
    sweeps, seconds, phi = [], [], None
    for source, sink, blocked in cases:
        t0 = time.perf_counter()
        plan = planner(source, sink, blocked, initial=phi if warm else None)
        seconds.append(time.perf_counter() - t0)
        sweeps.append(int(plan.iterations[0]))
        phi = plan.potential
    return np.array(sweeps), np.array(seconds)


def agreement(run: ReplanningRun, cases, steps: np.ndarray, exact: DiffusionPlanner) -> float:
    """Share of the walker's moves at ``steps`` (problems ``cases``) that are the exact map's first descent step."""
    grid = run.scenario.grid
    graph = exact.graph
    same = moved = 0
    for (source, sink, blocked), t in zip(cases, steps):
        if run.action[t] != "moved":
            continue
        phi = exact(source, sink, blocked).potential
        path = descend(graph, phi, source.argmax(1), blocked, relative=True)[0]
        moved += 1
        same += int(path[1]) == int(grid.index[run.walker[t + 1][1], run.walker[t + 1][0]])
    return same / max(moved, 1)


def row(name: str, sweeps: np.ndarray | None, seconds: np.ndarray, note: str = "") -> None:
    sw = f"{sweeps.mean():7.1f} {sweeps.max():5d}" if sweeps is not None else f"{'-':>7s} {'-':>5s}"
    print(
        f"  {name:52s} {sw} {seconds.mean() * 1e3:8.2f} {np.median(seconds) * 1e3:8.2f} "
        f"{len(seconds) / seconds.sum():9.0f}  {note}"
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--size", type=int, default=128)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=400)
    p.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's choice)")
    p.add_argument("--every", type=int, default=4, help="baselines solve every this many steps' problem")
    args = p.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    grid = make_map("rooms", args.size, args.seed)
    base = make_scenario(grid, args.seed)
    still = Scenario(grid, base.start, base.goal_track[:1], base.block_track, block=base.block)
    print(
        f"{grid!r}, block {base.block}x{base.block} over {len(base.block_track)} positions, "
        f"torch {torch.__version__}, {torch.get_num_threads()} threads"
    )
    header = f"  {'':52s} {'sweeps/update':>13s} {'ms/update':>8s} {'median':>8s} {'updates/s':>9s}"
    print(header.replace("sweeps/update", " mean   max   ").rstrip())

    runs = {}
    for name, scenario in (("moving block, static goal", still), ("moving block and patrolling goal", base)):
        run = run_replanning(scenario, steps=args.steps, keep_maps=False)
        runs[name] = run
        s = run.summary()
        row(
            f"on-line loop, {name}",
            run.warm_sweeps,
            run.seconds[1:],
            f"{s['status']} in {s['steps']} steps; retries {s['retries']}, waits {s['waits']}, "
            f"unreachable {s['unreachable_steps']}; first map {s['first_sweeps']} sweeps",
        )

    run = runs["moving block, static goal"]
    cases = problems(run)
    graph = grid.graph()
    positions = len(still.block_track) + 1
    spread = DiffusionPlanner(graph, method="spreading", leak=1.0, tol=run.tol, cache_size=positions)
    t0 = time.perf_counter()
    for _, _, blocked in cases:  # each blocked set prepared once (components, conductances, CSR)
        spread.factor(blocked)
    prep = (time.perf_counter() - t0) / len({blocked.numpy().tobytes() for _, _, blocked in cases})
    sweeps, seconds = replay(spread, cases, warm=True)
    row("warm spreading alone, static goal", sweeps[1:], seconds[1:], f"(+ {prep * 1e3:.1f} ms per new blocked set)")
    sample = cases[:: args.every]
    cold_sweeps, cold_seconds = replay(spread, sample, warm=False)
    row("cold spreading from zero, static goal", cold_sweeps, cold_seconds, f"every {args.every}th step")
    direct = DiffusionPlanner(graph, backend="sparse", leak=1.0, cache_size=1)
    _, direct_seconds = replay(direct, sample, warm=False)
    row("direct sparse Cholesky, refactorised per blocked set", None, direct_seconds, f"every {args.every}th step")
    cached = DiffusionPlanner(graph, backend="sparse", leak=1.0, cache_size=positions)
    for _, _, blocked in cases:
        cached.factor(blocked)
    _, cached_seconds = replay(cached, cases, warm=False)
    row("direct sparse Cholesky, one cached factor per position", None, cached_seconds)
    agree = agreement(run, sample, np.flatnonzero(run.solved)[:: args.every], cached)
    shortest = grid.distances(still.start)[tuple(still.goal_track[0][::-1])]
    print(
        f"  static goal: {agree:.1%} of the sampled moves are the exact map's first descent step; walker path "
        f"{run.path_length:.1f} cells, octile shortest path (static map) {shortest:.1f}"
    )
    block, both = (runs[name].updates_per_second for name in runs)
    print(
        f"  on-line updates/s (steps / total update time, first cold map included): moving block {block:.0f} "
        f"(target >= 50: {'met' if block >= 50 else 'NOT met'}), moving block and goal {both:.0f}"
    )


if __name__ == "__main__":
    main()
