"""Steer a point plant through an obstacle map with the PDA network, sensing it through the retina.

``pda navigate --map FILE --start X Y --goal X Y [--out DIR] [--json FILE]`` resamples the map onto
the network's retina, plans on its lateral graph at every control step (the leaky map) and steers
the plant ``q̇ = u`` along the flow. It prints the run and compares the trajectory with the map's
shortest grid path; DIR gets navigate.png. ``pda plan`` plans on the map's own grid instead.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from sensorimotor.cli._maps import add_map_options, load
from sensorimotor.cli._parser import Parser, output_file, output_folder, within


def main(argv: list[str] | None = None) -> int:
    """``pda navigate --map FILE --start X Y --goal X Y [--checkpoint F] [--retina R] [--out DIR] [--json F]``."""
    p = Parser(prog="pda navigate", description=__doc__)
    add_map_options(p)
    p.add_argument("--start", type=int, nargs=2, required=True, metavar=("X", "Y"), help="start cell (x = column)")
    p.add_argument("--goal", type=int, nargs=2, required=True, metavar=("X", "Y"), help="goal cell (x = column)")
    p.add_argument("--leak", type=float, default=1.0, help="κ > 0 of the leaky map (default 1)")
    p.add_argument("--checkpoint", type=Path, help="a trained network (pda train) instead of the pre-wired one")
    p.add_argument("--clearance", type=within(0, 100), default=1, help="margin around obstacles in pixels (1)")
    p.add_argument("--retina", type=within(4, 10_000), default=20, help="size R of the pre-wired network (20)")
    p.add_argument("--out", type=output_folder, help="folder for navigate.png")
    p.add_argument("--json", type=output_file, help="write the run (status, length, nodes visited) and a summary")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    args = p.parse_args(argv)
    if not 0 < args.leak < float("inf") or args.size < 8:
        p.error("--leak must be a finite number > 0 (the plant follows the leaky goal field) and --size at least 8")
    if args.checkpoint is not None and args.retina != 20:
        p.error("--checkpoint brings its own retina: drop --retina")
    return _run(args)


def _run(args) -> int:
    import numpy as np
    import torch
    from matplotlib.figure import Figure

    from pda.checkpoint import load_trained
    from pda.controller import PDAController
    from pda.defaults import default_dtype
    from sensorimotor.io import atomic_write, write_json
    from sensorimotor.navigation import navigate

    try:
        with default_dtype(torch.float64):  # the run in float64; the session's default is left as it was
            grid = load(args.map, args.size, args.seed, args.threshold)
            net = PDAController.prewired(args.retina) if args.checkpoint is None else load_trained(args.checkpoint)
            t0 = time.perf_counter()
            nav = navigate(grid, tuple(args.start), tuple(args.goal), net, leak=args.leak,
                           clearance=args.clearance, progress=not args.no_progress)  # fmt: skip
            seconds = time.perf_counter() - t0
    except (ValueError, OSError) as err:
        print(f"pda navigate: error: {err}", file=sys.stderr)
        return 2
    result = nav.summary()
    shortest = float(grid.distances(nav.goal)[nav.start[1], nav.start[0]])
    result["optimal"] = shortest if np.isfinite(shortest) else None
    ratio = f", shortest grid path {shortest:.3f}" if np.isfinite(shortest) else ""
    if result["status"] == "unreachable" and np.isfinite(shortest):
        print(f"note: the map's doors close on the {net.retina.size}x{net.retina.size} retina with clearance "
              f"{args.clearance}; try a larger --retina or --clearance 0")  # fmt: skip
    print(
        f"{result['status']}: trajectory {result['length']:.3f} cells in {result['seconds']:.2f} s of plant time, "
        f"{result['nodes_visited']} retina nodes, {result['revisits']} revisited{ratio}; {seconds:.1f} s"
    )
    if args.json is not None:
        summary = {"map": args.map, "retina": net.retina.size, "leak": args.leak, "seconds": seconds}
        write_json(args.json, {"run": result, "summary": summary})
        print(f"wrote {args.json}")
    if args.out is not None:
        fig = Figure(figsize=(7.5, 6.8), layout="constrained")
        ax = fig.subplots()
        nav.plot(ax, f"{grid.name} on the {net.retina.size}×{net.retina.size} retina: {result['status']}")
        fig.legend(loc="outside lower center", ncols=3, fontsize=8)  # below the map: it hides none of it
        target = atomic_write(args.out / "navigate.png", lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
        print(f"wrote {target}")
    return 0
