"""Is a perturbation sign-proper? Estimate ``Λ = inf λ_min(D + Dᵀ)`` for a plant against a model.

The plant families: ``point``, ``bioreactor``, ``arm``, and any MuJoCo model, ``mujoco:FILE.xml``
(``mujoco:arm``: the shipped arm) or ``gym:ENV_ID``, whose true plant and model are the model
with ``mass_scale``, ``armature_scale``, ``damping_scale`` and ``payload.BODY=KG`` changed
(:meth:`sensorimotor.plants.MujocoPlant.perturbed`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import fields, replace

import torch

from sensorimotor.cli._parser import Parser, output_folder
from sensorimotor.plants import Additive, MujocoPlant, PointPlant, RadialRotation, Rotation
from sensorimotor.plants.arm import NOMINAL, Arm, ArmParams
from sensorimotor.plants.bioreactor import Bioreactor, BioreactorParams
from sensorimotor.plants.point import Perturbation
from sensorimotor.sign_properness import payload_sweep, plot_payload, sign_properness

KEYS = {
    "point": ("alpha", "radial", "bx", "by"),
    "bioreactor": tuple(f.name for f in fields(BioreactorParams)),
    "arm": tuple(f.name for f in fields(ArmParams)),
}


#: the settings of a MuJoCo plant's perturbation (and ``payload.BODY``)
MUJOCO_KEYS = ("mass_scale", "armature_scale", "damping_scale")


def is_mujoco(plant: str) -> bool:
    """Whether ``plant`` names a MuJoCo model (``mujoco:FILE.xml`` or ``gym:ENV_ID``)."""
    return plant.startswith(("mujoco:", "gym:"))


def _plant(text: str) -> str:
    if text in KEYS or is_mujoco(text):
        return text
    raise argparse.ArgumentTypeError(
        f"invalid choice: {text!r} (choose from {', '.join(KEYS)}, mujoco:FILE.xml, gym:ENV_ID)"
    )


def parse_settings(plant: str, items: list[str]) -> dict[str, float]:
    """``["K=V", …]`` → ``{K: V}``, checking every key against the plant's parameters."""
    settings = {}
    for item in items:
        key, sep, value = item.partition("=")
        known = (key in MUJOCO_KEYS or key.startswith("payload.")) if is_mujoco(plant) else key in KEYS[plant]
        if not sep or not known:
            names = ", ".join((*MUJOCO_KEYS, "payload.BODY")) if is_mujoco(plant) else ", ".join(KEYS[plant])
            raise ValueError(f"{item!r}: expected K=V with K one of {names} for the {plant} plant")
        try:
            settings[key] = float(value)
        except ValueError:
            raise ValueError(f"{item!r}: {value!r} is not a number") from None
        if not math.isfinite(settings[key]):
            raise ValueError(f"{item!r}: the value must be finite")
    return settings


def build(plant: str, settings: dict[str, float]):
    """The plant called ``plant`` with ``settings`` (see ``KEYS``) changed from the nominal one."""
    if is_mujoco(plant):
        payload = {k.removeprefix("payload."): v for k, v in settings.items() if k.startswith("payload.")}
        scales = {k: v for k, v in settings.items() if k in MUJOCO_KEYS}
        base = MujocoPlant.from_name(plant, joints="actuated")
        return base.perturbed(**scales, payload=payload) if settings else base
    if plant == "bioreactor":
        return Bioreactor(BioreactorParams(**settings))
    if plant == "arm":
        return Arm(replace(NOMINAL, **settings))
    pieces: list[Perturbation] = []
    if "bx" in settings or "by" in settings:
        pieces.append(Additive(torch.tensor([settings.get("bx", 0.0), settings.get("by", 0.0)], dtype=torch.float64)))
    if "alpha" in settings:
        pieces.append(Rotation(settings["alpha"]))
    if "radial" in settings:
        pieces.append(RadialRotation(settings["radial"]))
    return PointPlant(*pieces)


def _keys_help() -> str:
    lines = ["the keys of --true and --model, per plant family:"]
    lines += [f"  {plant:12s} {', '.join(keys)}" for plant, keys in KEYS.items()]
    lines += [
        f"  {'mujoco:/gym:':12s} {', '.join(MUJOCO_KEYS)} (factors), payload.BODY (kg at BODY's centre of mass)",
        "point: alpha rotates the controls by α rad; radial by α(q) = radial · (1 − ‖q‖)₊ rad; bx, by add a drift.",
        "example: pda sign-proper arm --true M2=40",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``pda sign-proper PLANT [--true K=V …] [--model K=V …] [--samples N] [--seed S] [--payload M …] [--out DIR]``."""
    p = Parser(prog="pda sign-proper", description=__doc__, epilog=_keys_help())
    p.add_argument("plant", type=_plant, help="the plant family: point, bioreactor, arm, mujoco:FILE.xml or gym:ENV_ID")
    p.add_argument(
        "--true", nargs="*", default=[], metavar="K=V", help="parameters of the true plant (default: nominal)"
    )
    p.add_argument("--model", nargs="*", default=[], metavar="K=V", help="parameters of the model (default: nominal)")
    p.add_argument("--samples", type=int, default=10_000, help="sampled states (default 10000)")
    p.add_argument("--seed", type=int, default=0, help="seed of the sampled states (default 0)")
    p.add_argument(
        "--payload",
        type=float,
        nargs="+",
        metavar="M",
        help="arm only: sweep the end mass M₂ (the 1997 paper's Appendix C)",
    )
    p.add_argument("--out", type=output_folder, help="write sign_proper.json (and sign_proper_payload.png) here")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    args = p.parse_args(argv)
    if args.samples < 1:
        p.error(f"--samples must be positive, got {args.samples}")
    if args.payload is not None and args.plant != "arm":
        p.error("--payload needs the arm plant")
    try:
        if args.payload is not None:
            result = payload_sweep(args.payload, args.samples, args.seed)
            lines = ["end mass, kg   Λ = min λ(D + Dᵀ)   max λ(D + Dᵀ)   min Re λ(D)   M · min Re λ(D)   verdict"]
            lines += [
                f"{r['mass']:12g}   {r['value']:17.4f}   {r['largest']:13.4f}   {r['perturbation_smallest']:11.4f}"
                f"   {r['mass_times_smallest']:15.4f}   {r['verdict'].split(':')[0]}"
                for r in result["rows"]
            ]
            figures = {"sign_proper_payload.png": plot_payload(result)}
        else:
            plant = build(args.plant, parse_settings(args.plant, args.true))
            model = build(args.plant, parse_settings(args.plant, args.model))
            r = sign_properness(plant, model, args.samples, seed=args.seed, progress=not args.no_progress)
            result = {"plant": repr(plant), "model": repr(model), **r.to_dict()}
            lines = [f"plant {plant!r} against model {model!r}", r.verdict(), f"largest eigenvalue {r.largest:.4g}"]
            figures = {}
        if args.out is not None:
            from sensorimotor.io import write_outputs

            write_outputs(args.out, figures, {"sign_proper.json": result})
    except (ValueError, TypeError, OSError, ImportError) as err:
        print(f"pda sign-proper: error: {err}", file=sys.stderr)
        return 2
    print(json.dumps(result, indent=2) if args.json else "\n".join(lines))
    return 0
