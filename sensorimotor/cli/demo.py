"""Plan around obstacles on the pre-wired 20×20 network, steer a plant, save a picture."""

from __future__ import annotations

import sys
from pathlib import Path

from sensorimotor.cli._parser import Parser, output_folder
from sensorimotor.obstacle_demo import DemoConfig, run_demo


def main(argv: list[str] | None = None) -> int:
    """``pda demo [--out DIR] [--start X Y] [--goal X Y] [--method direct|spreading] [--max-steps N]``."""
    d = DemoConfig()
    p = Parser(prog="pda demo", description=__doc__)
    p.add_argument("--out", type=output_folder, default="pda-demo", help="output folder (default: pda-demo)")
    p.add_argument(
        "--start", type=float, nargs=2, default=d.start, metavar=("X", "Y"), help="plant position in [-1, 1]²"
    )
    p.add_argument("--goal", type=float, nargs=2, default=d.goal, metavar=("X", "Y"), help="goal position in [-1, 1]²")
    p.add_argument("--method", choices=("direct", "spreading"), default=d.method, help="planner solver")
    p.add_argument("--size", type=int, default=d.size, help="retina and grid size R (default 20)")
    p.add_argument("--max-steps", type=int, default=d.max_steps, help="steering steps at most (default 1000)")
    p.add_argument("--checkpoint", type=Path, help="a trained network (pda train) instead of the pre-wired one")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    args = p.parse_args(argv)
    if args.max_steps < 1 or args.size < 4:
        p.error("--max-steps must be positive and --size at least 4")
    config = DemoConfig(
        start=args.start, goal=args.goal, size=args.size, method=args.method, max_steps=args.max_steps,
        checkpoint=None if args.checkpoint is None else str(args.checkpoint),
    )  # fmt: skip
    try:
        s = run_demo(config, args.out, progress=not args.no_progress)
    except (ValueError, OSError) as err:
        print(f"pda demo: error: {err}", file=sys.stderr)
        return 2
    plan, steer = s["plan"], s["steering"]
    print(
        f"plan:     {plan['status']}, descent path {plan['path_nodes']} nodes, length {plan['path_length']:.3f}, "
        f"residual {plan['residual']:.1e}, {plan['seconds'] * 1e3:.1f} ms"
    )
    print(
        f"steering: {steer['outcome']} after {steer['steps']} steps, final distance {steer['final_distance']:.3f}, "
        f"trajectory length {steer['trajectory_length']:.3f}, {steer['seconds']:.2f} s"
    )
    print(f"wrote {args.out / 'plan.png'} and {args.out / 'plan.json'}")
    return 0
