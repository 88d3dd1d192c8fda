"""Reproduce a figure of the papers: ``pda reproduce fig4|bioreactor|arm|claims --out DIR``."""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from sensorimotor.cli._parser import Parser, output_folder
from sensorimotor.experiments import Result, arm, bioreactor, claims, fig4
from sensorimotor.plants.arm import INERTIA_FORMS

FIGURES = {
    "fig4": "Fig. 4 of the 1997 paper: SDS on the point plant with the PDA network",
    "bioreactor": "the chapter's Figs. 5–6: first-order SDS on the bioreactor with a wrong model",
    "arm": "the chapter's Figs. 7–8: SDS against computed torque on the 3-joint arm",
    "claims": "the papers' further claims, each with a verdict: changing perturbations, noise, adaptation, …",
}


def _common(p: Parser, figure: str) -> None:
    p.add_argument("--out", type=output_folder, default=f"pda-{figure}", help=f"output folder (default: pda-{figure})")
    p.add_argument("--json", action="store_true", help="print the summaries as JSON instead of the table")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bars")


def _parser() -> Parser:
    p = Parser(prog="pda reproduce", description=__doc__)
    sub = p.add_subparsers(dest="figure", required=True, metavar="FIGURE", parser_class=Parser)

    d = fig4.Fig4Config()
    f = sub.add_parser("fig4", help=FIGURES["fig4"], description=FIGURES["fig4"])
    _common(f, "fig4")
    f.add_argument("--lambda", dest="gain", type=float, help="SDS gain λ of the compensated runs of all panels")
    f.add_argument("--dt", type=float, default=d.period, help=f"control period in seconds (default {d.period})")
    f.add_argument("--seed", type=int, default=d.seed, help="seed of the sensing noise (default 0)")
    f.add_argument("--noise", type=float, default=d.noise, help="sensing noise std in state units (default 0)")
    f.add_argument("--model", choices=("pda", "analytic"), default=d.model, help="inverse model (default pda)")
    f.add_argument("--checkpoint", type=Path, help="a trained network instead of the pre-wired one")

    b = bioreactor.BioreactorConfig()
    f = sub.add_parser("bioreactor", help=FIGURES["bioreactor"], description=FIGURES["bioreactor"])
    _common(f, "bioreactor")
    f.add_argument(
        "--gamma-error", type=float, default=b.gamma_error, help=f"model's γ̂ = γ (1 + E) (default {b.gamma_error})"
    )
    f.add_argument("--lambda", dest="gain", type=float, default=b.gain, help=f"SDS gain λ, 1/s (default {b.gain})")
    f.add_argument("--hold", type=float, default=b.hold, help=f"control period (zero-order hold), s (default {b.hold})")
    f.add_argument(
        "--field-gain", type=float, default=b.field_gain, help=f"Λ of the speed field (default {b.field_gain})"
    )
    f.add_argument(
        "--integrator", choices=("euler", "rk4"), default=b.integrator, help="plant integrator (default euler)"
    )
    f.add_argument(
        "--per-step", action="store_true",
        help="read λ per control step (w += λ D, as the chapter's integrator) instead of per second (w += λ T D)",
    )  # fmt: skip

    a = arm.ArmConfig()
    f = sub.add_parser("arm", help=FIGURES["arm"], description=FIGURES["arm"])
    _common(f, "arm")
    f.add_argument("--lambda", dest="gain", type=float, default=a.gain, help=f"SDS gain λ, 1/s (default {a.gain})")
    f.add_argument(
        "--model-scale", type=float, default=a.model_scale, help=f"model masses / true (default {a.model_scale})"
    )
    f.add_argument("--fast", type=float, default=a.fast, help=f"fast control period, s (default {a.fast})")
    f.add_argument("--slow", type=float, default=a.slow, help=f"slow control period, s (default {a.slow})")
    f.add_argument(
        "--integrator", choices=("euler", "rk4"), default=a.integrator, help="plant integrator (default euler)"
    )
    f.add_argument(
        "--plant", choices=arm.PLANTS, default=a.plant,
        help="the Lagrangian arm, or the same arm as an MJCF model stepped by MuJoCo (default lagrangian)",
    )  # fmt: skip
    f.add_argument(
        "--inertia", choices=INERTIA_FORMS, default=a.inertia,
        help="the inertia matrix derived from the Lagrangian, or as the papers print it (default lagrangian)",
    )  # fmt: skip
    f.add_argument(
        "--literal-gains", action="store_true",
        help=f"the scan's literal gains, a = s − θ̇ with Λ_p = {arm.literal_gains(a).position_gain:g} "
        f"(default Λ_p = {a.position_gain:g}, Λ_a = {a.acceleration_gain:g})",
    )  # fmt: skip

    f = sub.add_parser("claims", help=FIGURES["claims"], description=FIGURES["claims"])
    _common(f, "claims")
    f.add_argument(
        "keys", nargs="*", metavar="CLAIM",
        help="the claims to run (default: all): " + ", ".join(claims.CLAIMS),
    )  # fmt: skip
    return p


def _fig4(args, p: Parser) -> fig4.Fig4Result:
    if args.gain is not None and not args.gain > 0:
        p.error(f"--lambda must be positive, got {args.gain}")
    if not 0 < args.dt <= 0.2:
        p.error(f"--dt must lie in (0, 0.2] seconds, got {args.dt}")
    if args.noise < 0:
        p.error(f"--noise must be non-negative, got {args.noise}")
    if args.checkpoint is not None and args.model != "pda":
        p.error("--checkpoint needs --model pda")
    config = fig4.Fig4Config(
        model=args.model,
        period=args.dt,
        noise=args.noise,
        seed=args.seed,
        checkpoint=None if args.checkpoint is None else str(args.checkpoint),
    )
    if args.gain is not None:
        config.set_gain(args.gain)
    return fig4.run_fig4(config, progress=not args.no_progress)


def _bioreactor(args, p: Parser) -> bioreactor.BioreactorResult:
    config = bioreactor.BioreactorConfig(
        gamma_error=args.gamma_error,
        gain=args.gain,
        hold=args.hold,
        field_gain=args.field_gain,
        integrator=args.integrator,
        per_step=args.per_step,
    )
    return bioreactor.run_bioreactor(config, progress=not args.no_progress)


def _arm(args, p: Parser) -> arm.ArmResult:
    config = arm.ArmConfig(
        gain=args.gain, model_scale=args.model_scale, fast=args.fast, slow=args.slow, integrator=args.integrator,
        plant=args.plant, inertia=args.inertia,
    )  # fmt: skip
    if args.literal_gains:
        config = arm.literal_gains(config)
    return arm.run_arm(config, progress=not args.no_progress)


def _claims(args, p: Parser) -> claims.ClaimsResult:
    return claims.run_claims(args.keys or None, progress=not args.no_progress)


_RUNNERS: dict[str, Callable[[Any, Parser], Result]] = {
    "fig4": _fig4,
    "bioreactor": _bioreactor,
    "arm": _arm,
    "claims": _claims,
}


def main(argv: list[str] | None = None) -> int:
    """``pda reproduce FIGURE [--out DIR] [--json] [figure options]``; ``pda reproduce FIGURE --help`` lists them.

    Runs the reproduction, prints its table (with ``--json``: its summaries as JSON), then writes its
    JSON and pictures into ``--out``.

    Args:
        argv: the arguments after ``pda reproduce`` (default: the command line's).

    Returns:
        The exit status: 0, or 2 for an error (one line on stderr).
    """
    p = _parser()
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    try:
        result = _RUNNERS[args.figure](args, p)
        print(json.dumps(result.summary(), indent=2) if args.json else result.table())
        files = result.write(args.out)
    except (ValueError, OSError) as err:
        print(f"pda reproduce {args.figure}: error: {err}", file=sys.stderr)
        return 2
    if not args.json:
        print(f"{time.perf_counter() - t0:.1f} s; wrote {files[0]}, {', '.join(f.name for f in files[1:])}")
    return 0
