"""Plan paths on an obstacle map's own grid: one start and goal (a picture), or every scenario of a .scen file.

``pda navigate`` steers a plant through the map with the PDA network instead.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from pda import Status
from sensorimotor.cli._maps import add_map_options, is_procedural, load
from sensorimotor.cli._parser import Parser, output_file, output_folder
from sensorimotor.io import atomic_write, write_json
from sensorimotor.maps.files import read_scen
from sensorimotor.maps.grid import GridMap
from sensorimotor.maps.planning import GridPath, GridPlanner, require_memory, summarise
from sensorimotor.maps.procedural import MAPS

#: maps with more cells than this report each phase of the work (progress on)
LARGE = 250_000


def _phase(args, cells: int, text: str) -> None:
    if not args.no_progress and cells > LARGE:
        print(f"pda plan: {text}", file=sys.stderr, flush=True)


def _picture(out: Path, grid: GridMap, planner: GridPlanner, path, title: str) -> Path:
    from matplotlib.figure import Figure

    from sensorimotor.maps.plotting import plot_grid_plan

    plan = planner.solve([path.start], [path.goal], path.leak)
    side = 7.5 * max(grid.width / grid.height, 0.6)
    fig = Figure(figsize=(side, 7.0), layout="constrained")
    ax = fig.subplots()
    plot_grid_plan(ax, grid, plan, 0, path=path.path, title=title)
    target = atomic_write(out / "plan.png", lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    return target


def main(argv: list[str] | None = None) -> int:
    """``pda plan --map FILE (--start X Y --goal X Y | --scen FILE [--limit N]) [--out DIR] [--json FILE]``."""
    p = Parser(prog="pda plan", description=__doc__)
    add_map_options(p)
    p.add_argument("--start", type=int, nargs=2, metavar=("X", "Y"), help="start cell (x = column, y = row)")
    p.add_argument("--goal", type=int, nargs=2, metavar=("X", "Y"), help="goal cell (x = column, y = row)")
    p.add_argument("--scen", type=Path, help="a Moving AI .scen file: plan every scenario on the map's grid")
    p.add_argument("--limit", type=int, help="only the first N scenarios")
    p.add_argument("--leak", type=float, default=1.0, help="κ of the leaky map (default 1; 0: the papers' unit map)")
    p.add_argument("--out", type=output_folder, help="folder for plan.png (the plan, or the worst scenario)")
    p.add_argument("--json", type=output_file, help="write scenarios (start, goal, status, length, path) and a summary")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    if argv and any(a == "--via" or a.startswith("--via=") for a in argv):
        p.error("--via retina is now its own command: pda navigate (the same map, start, goal and retina options)")
    args = p.parse_args(argv)
    _check_options(p, args)
    try:
        if is_procedural(args.map):  # refuse what cannot fit before making the map
            require_memory(args.size**2, 1, f"planning on a {args.size}×{args.size} map")
            _phase(args, args.size**2, f"making the {args.size}×{args.size} {args.map} map")
        grid = load(args.map, args.size, args.seed, args.threshold)
        scenarios, known = _scenarios(args, grid)
        cells = int(grid.free.sum())
        require_memory(cells, len(scenarios), f"planning {len(scenarios)} paths on {grid.name!r}")
        t0 = time.perf_counter()
        _phase(args, cells, f"building the graph of {cells:,} free cells and factorising its diffusion map")
        planner = GridPlanner(grid, leak=args.leak)
        starts, goals = np.array([s for s, _ in scenarios]), np.array([g for _, g in scenarios])
        _phase(args, cells, f"planning {len(scenarios):,} path{'s' if len(scenarios) > 1 else ''}")
        paths = planner.plan(starts, goals, progress=not args.no_progress and len(scenarios) > 64)
        seconds = time.perf_counter() - t0
    except (ValueError, OSError) as err:
        print(f"pda plan: error: {err}", file=sys.stderr)
        return 2
    if known is None:  # one plan: compare with Dijkstra's shortest octile path
        _phase(args, cells, "the shortest path by Dijkstra's algorithm, for comparison")
        shortest = float(grid.distances(paths[0].goal)[paths[0].start[1], paths[0].start[0]])
        optimal = [shortest if np.isfinite(shortest) else 0.0]
    else:
        optimal = known
    _report(args, grid, planner, paths, optimal, seconds)
    return 0


def _check_options(p: Parser, args: argparse.Namespace) -> None:
    """Refuse (``p.error``: usage, exit 2) options that do not go together."""
    if args.scen is None and (args.start is None or args.goal is None):
        p.error("give --start X Y and --goal X Y, or --scen FILE")
    if args.scen is not None and (args.start is not None or args.goal is not None):
        p.error("--scen plans its own starts and goals: drop --start and --goal")
    if args.limit is not None and (args.scen is None or args.limit < 1):
        p.error("--limit needs --scen and a positive number")
    if not 0 <= args.leak < float("inf") or args.size < 8:
        p.error("--leak must be a finite number >= 0 and --size at least 8")


def _scenarios(
    args: argparse.Namespace, grid: GridMap
) -> tuple[list[tuple[tuple[int, int], tuple[int, int]]], list[float] | None]:
    """The ``(start, goal)`` cells to plan, and their optimal lengths from the ``.scen`` file (None for
    ``--start`` and ``--goal``, checked to be free cells of ``grid``)."""
    if args.scen is None:
        start, goal = tuple(args.start), tuple(args.goal)
        for what, cell in (("start", start), ("goal", goal)):
            grid.check_cell(what, cell)
        return [(start, goal)], None
    found = read_scen(args.scen, grid, None if args.map in MAPS else args.map)[: args.limit]
    return [(s.start, s.goal) for s in found], [s.optimal for s in found]


def _report(
    args: argparse.Namespace, grid: GridMap, planner: GridPlanner, paths: list[GridPath], optimal: list[float],
    seconds: float,
) -> None:  # fmt: skip
    """Write the ``--json`` report and the ``--out`` picture, and print the result (one plan, or a summary)."""
    summary = summarise(paths, optimal, seconds) | {"map": args.map, "leak": args.leak}
    if args.json is not None:
        rows = [p.to_dict() | {"optimal": o} for p, o in zip(paths, optimal)]
        write_json(args.json, {"scenarios": rows, "summary": summary})
    if len(paths) == 1:
        one = paths[0]
        ratio = f", shortest {optimal[0]:.3f} (ratio {one.length / optimal[0]:.4f})" if optimal[0] > 0 else ""
        print(f"{one.status}: length {one.length:.3f} over {len(one.path)} cells{ratio}, {seconds * 1e3:.1f} ms")
    else:
        print(
            f"{summary['scenarios']} scenarios on {grid.name} ({grid.width}x{grid.height}, leak {args.leak:g}): "
            f"{100 * summary['success_rate']:.1f}% reached, length/optimal mean {summary['mean_length_ratio']:.4f} "
            f"worst {summary['worst_length_ratio']:.4f}, {summary['plans_per_second']:.0f} plans/s ({seconds:.2f} s)"
        )
    if args.out is not None:
        ratios = [p.length / o if o > 0 and p.status == Status.REACHED else -1 for p, o in zip(paths, optimal)]
        worst = paths[int(np.argmax(ratios))]
        kind = "plan" if len(paths) == 1 else "worst scenario"
        title = f"{grid.name}: {kind}, {worst.status}, length {worst.length:.1f}"
        print(f"wrote {_picture(args.out, grid, planner, worst, title)}")
    if args.json is not None:
        print(f"wrote {args.json}")
