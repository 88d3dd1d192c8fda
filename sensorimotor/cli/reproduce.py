"""Reproduce a figure of the papers: ``pda reproduce fig4 --out DIR``."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from sensorimotor.cli._parser import Parser
from sensorimotor.experiments.fig4 import Fig4Config, reproduce, table

FIGURES = ("fig4",)


def main(argv: list[str] | None = None) -> int:
    """``pda reproduce fig4 [--out DIR] [--lambda L] [--dt T] [--seed S] [--checkpoint FILE] [--model M]``."""
    d = Fig4Config()
    p = Parser(prog="pda reproduce", description=__doc__)
    p.add_argument("figure", choices=FIGURES, help="the figure to reproduce (fig4: 000 Fig. 4, SDS on the point plant)")
    p.add_argument("--out", type=Path, default=Path("pda-fig4"), help="output folder (default: pda-fig4)")
    p.add_argument("--lambda", dest="gain", type=float, help="SDS gain λ of the compensated runs of all panels")
    p.add_argument("--dt", type=float, default=d.period, help=f"control period in seconds (default {d.period})")
    p.add_argument("--seed", type=int, default=d.seed, help="seed of the sensing noise (default 0)")
    p.add_argument("--noise", type=float, default=d.noise, help="sensing noise std in state units (default 0)")
    p.add_argument("--model", choices=("pda", "analytic"), default=d.model, help="inverse model (default pda)")
    p.add_argument("--checkpoint", type=Path, help="a trained network instead of the pre-wired one")
    p.add_argument("--json", action="store_true", help="print the summaries as JSON instead of the table")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    args = p.parse_args(argv)
    if args.gain is not None and not args.gain > 0:
        p.error(f"--lambda must be positive, got {args.gain}")
    if not 0 < args.dt <= 0.2:
        p.error(f"--dt must lie in (0, 0.2] seconds, got {args.dt}")
    if args.noise < 0:
        p.error(f"--noise must be non-negative, got {args.noise}")
    if args.checkpoint is not None and args.model != "pda":
        p.error("--checkpoint needs --model pda")
    config = Fig4Config(
        model=args.model,
        period=args.dt,
        noise=args.noise,
        seed=args.seed,
        checkpoint=None if args.checkpoint is None else str(args.checkpoint),
    )
    if args.gain is not None:
        config.set_gain(args.gain)
    t0 = time.perf_counter()
    try:
        results = reproduce(config, args.out, progress=not args.no_progress)
    except (ValueError, OSError) as err:
        print(f"pda reproduce: error: {err}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps({k: results[k]["summary"] for k in ("additive", "multiplicative", "inhomogeneous")}, indent=2))
    else:
        print(table(results))
        print(f"{time.perf_counter() - t0:.1f} s; wrote {args.out / 'fig4.png'}, fig4_lambda.png and fig4.json")
    return 0
