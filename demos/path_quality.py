"""Path quality on a Moving AI map: the papers' unit map against the leaky map, side by side.

Run: ``python demos/path_quality.py [--map FILE.map] [--out DIR]`` (default: the room map in
``tests/data/movingai``). Writes ``path_quality.png``: the scenario where the unit map's descent
is longest against the optimum, planned with both maps, and the distribution of
``length / optimal`` over every scenario for both.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sensorimotor.io import atomic_write  # noqa: E402
from sensorimotor.maps.files import read_map, read_scen, scenario_file  # noqa: E402
from sensorimotor.maps.planning import GridPlanner  # noqa: E402
from sensorimotor.maps.plotting import plot_grid_plan  # noqa: E402

ROOM = Path(__file__).resolve().parents[1] / "tests/data/movingai/LayeredMAPF/room-32-32-4.map"


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--map", type=Path, default=ROOM, help="a Moving AI .map with its .scen beside it")
    parser.add_argument("--leak", type=float, default=1.0, help="κ of the leaky map (default 1)")
    parser.add_argument("--out", type=Path, default=Path("pda-demo"), help="output folder (default pda-demo)")
    args = parser.parse_args(argv)
    grid = read_map(args.map)
    scen = scenario_file(args.map)
    if scen is None:
        parser.error(f"no .scen file next to {args.map}")
    scenarios = read_scen(scen, grid, args.map)
    optimal = np.array([max(s.optimal, 1e-12) for s in scenarios])
    starts, goals = [s.start for s in scenarios], [s.goal for s in scenarios]
    planners = {leak: GridPlanner(grid, leak=leak) for leak in (0.0, args.leak)}
    ratios = {leak: np.array([p.length for p in pl.plan(starts, goals)]) / optimal for leak, pl in planners.items()}
    worst = int(np.argmax(ratios[0.0]))
    fig, axes = plt.subplots(1, 3, figsize=(19, 6), layout="constrained", width_ratios=[1, 1, 0.8])
    for ax, (leak, planner) in zip(axes, planners.items()):
        [path] = planner.plan([starts[worst]], [goals[worst]])
        plan = planner.solve([starts[worst]], [goals[worst]])
        name = "unit map (the papers')" if leak == 0 else f"leaky map, κ = {leak:g}"
        plot_grid_plan(
            ax, grid, plan, 0, path=path.path, title=f"{name}: length {path.length:.1f}, optimal {optimal[worst]:.1f}"
        )
    bins = np.linspace(1, max(r.max() for r in ratios.values()), 40)
    for leak, r in ratios.items():
        label = f"{'unit' if leak == 0 else 'leaky'} map: mean {r.mean():.3f}, worst {r.max():.2f}"
        axes[2].hist(r, bins=bins, alpha=0.6, label=label)
    axes[2].set(xlabel="path length / optimal length (ratio)", ylabel="scenarios (count)", yscale="log",
                title=f"{len(scenarios)} scenarios of {grid.name}")  # fmt: skip
    axes[2].legend()
    target = atomic_write(args.out / "path_quality.png", lambda tmp: fig.savefig(tmp, dpi=90, format="png"))
    plt.close(fig)
    summary = {f"leak={leak:g}": {"mean": float(r.mean()), "worst": float(r.max())} for leak, r in ratios.items()}
    print(f"{grid.name}: {summary}; wrote {target}")
    return summary


if __name__ == "__main__":
    main()
