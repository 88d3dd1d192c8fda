"""On-line replanning: a walker chases a moving goal past a moving block, the map relaxed from the last one.

Run: ``python demos/replanning.py [--size 64] [--seed 0] [--steps 400] [--map rooms] [--out DIR]
[--format gif|mp4] [--no-progress]``. Writes ``replanning.gif`` (or ``.mp4``: each frame the leaky
goal field as ``log10(−φ)``, static obstacles black, the moving block red, walker, trail and goal),
``replanning.png`` (the whole run and the sweeps and time of every update) and ``replanning.json``
(scenario, settings, summary, every step), and prints the summary. Every step the goal and the block
move, the map is updated by warm-started spreading and the walker takes one step down it
(:mod:`sensorimotor.maps.scenario`, :mod:`sensorimotor.maps.replanning`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sensorimotor.io import write_json
from sensorimotor.maps.animation import plot_summary, render_animation
from sensorimotor.maps.procedural import MAPS, make_map
from sensorimotor.maps.replanning import run_replanning
from sensorimotor.maps.scenario import make_scenario


def main(argv: list[str] | None = None) -> dict:
    """Run the demo; returns the run's summary (also printed and written to ``replanning.json``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=64, help="map side in cells (default 64)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the map and the scenario (default 0)")
    parser.add_argument("--steps", type=int, default=400, help="step limit (default 400)")
    parser.add_argument("--map", choices=sorted(MAPS), default="rooms", help="procedural map kind (default rooms)")
    parser.add_argument("--out", type=Path, default=Path("pda-demo"), help="output folder (default pda-demo)")
    parser.add_argument("--format", choices=("gif", "mp4"), default="gif", help="animation format (default gif)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)

    grid = make_map(args.map, args.size, args.seed)
    run = run_replanning(make_scenario(grid, args.seed), steps=args.steps, progress=not args.no_progress)
    animation = render_animation(run, args.out / f"replanning.{args.format}")
    picture = plot_summary(run, args.out / "replanning.png")
    report = write_json(args.out / "replanning.json", run.to_dict())

    s = run.summary()
    warm = "none" if s["sweeps_mean"] is None else f"mean {s['sweeps_mean']:.1f}, max {s['sweeps_max']}"
    print(f"{grid!r}: {s['status']} after {s['steps']} steps (reached: {s['reached']}), path {s['path_length']:.1f}")
    print(f"sweeps per warm update: {warm}; cold solve of the final problem: {s['cold_sweeps']}")
    print(
        f"{s['updates_per_second']:.0f} updates/s; walker waits {s['waits']}, "
        f"goal unreachable {s['unreachable_steps']} steps"
    )
    print(f"wrote {animation}, {picture}, {report}")
    return s


if __name__ == "__main__":
    main()
