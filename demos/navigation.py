"""The PDA network steering a plant through obstacle maps in closed loop, re-planning every step.

Run: ``python demos/navigation.py [--maps 6] [--seed 0] [--checkpoint FILE] [--out DIR]``. Writes
``navigation.png`` and ``navigation.json``: first the symmetric wall with the goal straight behind
it, steered by the flow at the plant (the flows balance: it stalls or crashes) and by the
committed descent path of the leaky map (it goes round); then random rooms and block maps, each
rasterised onto the 20×20 retina and navigated from a random start to a random goal.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from scipy import ndimage  # noqa: E402
from tqdm import tqdm  # noqa: E402

from pda import PDAController, default_dtype  # noqa: E402
from pda.checkpoint import load_trained  # noqa: E402
from sensorimotor.io import write_outputs  # noqa: E402
from sensorimotor.maps.grid import GridMap  # noqa: E402
from sensorimotor.maps.procedural import make_map  # noqa: E402
from sensorimotor.navigation import navigate  # noqa: E402


def random_case(trial: int, size: int, rng: np.random.Generator) -> tuple[GridMap, tuple, tuple]:
    """A rooms or blocks map and a start and goal clear of the one-pixel margin."""
    if trial % 2:
        grid = make_map("rooms", size, seed=int(rng.integers(1 << 30)), room=6, door=4)
    else:
        grid = make_map("blocks", size, seed=int(rng.integers(1 << 30)), density=0.12, block=2)
    ys, xs = np.nonzero(ndimage.binary_erosion(grid.free, np.ones((3, 3))))
    for _ in range(50):  # prefer pairs at least half the map apart
        i, j = rng.choice(len(xs), 2, replace=False)
        start, goal = (int(xs[i]), int(ys[i])), (int(xs[j]), int(ys[j]))
        if grid.distances(goal)[start[1], start[0]] >= size / 2:
            break
    return grid, start, goal


@default_dtype(torch.float64)  # the run in float64; the caller's default comes back after it
def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps", type=int, default=6, help="random maps to navigate (default 6)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the maps, starts and goals")
    parser.add_argument("--checkpoint", type=Path, help="a trained network (pda train) instead of the pre-wired")
    parser.add_argument("--out", type=Path, default=Path("pda-demo"), help="output folder (default pda-demo)")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    net = PDAController.prewired() if args.checkpoint is None else load_trained(args.checkpoint)
    size = net.retina.size
    rng = np.random.default_rng(args.seed)

    wall = np.ones((size, size), bool)
    wall[size // 2, size // 4 : size - size // 4] = False
    cases = [(GridMap(wall, "wall"), (size // 2, size - 3), (size // 2, 2))]
    cases += [random_case(t, size, rng) for t in range(args.maps)]
    runs = []
    for grid, start, goal in tqdm(cases, desc="navigating", disable=args.no_progress):
        runs.append(navigate(grid, start, goal, net, duration=15.0))

    # the symmetric wall once more, steered by the unit map's flow at the plant (the papers' command)
    flow = navigate(*cases[0], net, duration=15.0, steering="flow")

    panels = [(flow, "wall: steered by the flow at the plant")] + [
        (r, f"{'wall' if i == 0 else r.frame.grid.name}: committed descent path") for i, r in enumerate(runs)
    ]
    cols = 3
    rows = math.ceil(len(panels) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 4.8 * rows), layout="constrained", squeeze=False)
    for ax, (run, title) in zip(axes.flat, panels):
        s = run.summary()
        revisits = "" if s["revisits"] is None else f", {s['revisits']} nodes revisited"
        run.plot(ax, f"{title}\n{s['status']}, {s['length']:.1f} cells{revisits}")
        ax.title.set_fontsize(9)  # the maps' names are long: the titles stay within their panels
    for ax in axes.flat[len(panels) :]:
        ax.axis("off")
    entries = {}  # every panel's legend entries once (the flow panel has no committed path)
    for ax in axes.flat[: len(panels)]:
        entries.update(zip(*reversed(ax.get_legend_handles_labels())))
    if len(panels) < rows * cols:  # in an empty slot, off the maps
        axes.flat[len(panels)].legend(entries.values(), entries.keys(), loc="center", fontsize=9)
    else:
        fig.legend(entries.values(), entries.keys(), loc="outside lower center", ncols=4, fontsize=8)
    summary = {
        "flow_steering_at_the_wall": _short(flow.summary()),
        "committed_path": [_short(r.summary()) | {"map": r.frame.grid.name} for r in runs],
    }
    write_outputs(args.out, {"navigation.png": fig}, {"navigation.json": summary}, dpi=90)
    reached = sum(r["status"] == "reached goal" for r in summary["committed_path"])
    print(f"flow steering at the wall: {summary['flow_steering_at_the_wall']['status']}")
    revisits = [r["revisits"] for r in summary["committed_path"]]
    print(f"committed path: {reached}/{len(runs)} reached, nodes revisited per run {revisits}")
    print(f"wrote {args.out / 'navigation.png'} and navigation.json")
    return summary


def _short(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k != "trajectory"}


if __name__ == "__main__":
    main()
