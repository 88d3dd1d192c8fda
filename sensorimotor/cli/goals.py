"""Random joint goals on a MuJoCo model: SDS (exact, wrong model, learnt map) beside computed torque.

``pda goals --plant gym:Reacher-v5 --problems 100 --checkpoint MAP --out DIR`` draws random starts
and goals inside the joint ranges, runs each controller on each, and prints the success rate and the
mean time to reach; DIR gets goals.png (share reached against time) and goals.json (every run).
The map comes from ``pda train --plant gym:Reacher-v5``; without ``--checkpoint`` the learnt-map
row is left out. The wrong model scales the masses and the rotor inertias (``--mass-scale``,
``--armature-scale``, default 0.8: 20 % light).
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import fields
from pathlib import Path

from sensorimotor.cli._parser import Parser, output_folder
from sensorimotor.joint_goals import GoalsConfig, run_goals
from sensorimotor.joint_space import load_joint_map
from sensorimotor.plants import MujocoPlant

_HELP = {
    "problems": "start/goal pairs",
    "seed": "seed of the draws",
    "mass_scale": "the wrong model's masses / the plant's",
    "armature_scale": "the wrong model's rotor inertias / the plant's",
    "speed": "the field's speed cap, rad/s",
    "position_gain": "Λ_p, 1/s",
    "acceleration_gain": "Λ_a, 1/s",
    "gain": "SDS's λ, 1/s",
    "differencing": "SDS's Λ_f",
    "duration": "the longest run, s",
    "tolerance": "success when ‖(θ − θ_d, θ̇)‖ falls below it",
    "margin": "starts and goals lie this far inside the joint ranges",
}


def main(argv: list[str] | None = None) -> int:
    """``pda goals [--plant P] [--joints J,…] [--checkpoint MAP] [--problems N] [--out DIR] [--json]``."""
    p = Parser(prog="pda goals", description=__doc__)
    p.add_argument("--plant", default="gym:Reacher-v5",
                   help="mujoco:FILE.xml, mujoco:arm or gym:ENV_ID (default gym:Reacher-v5)")  # fmt: skip
    p.add_argument("--joints", help="the joints to keep, comma-separated (default: the actuated ones)")
    p.add_argument("--checkpoint", type=Path, help="the plant's learnt map (pda train --plant P)")
    p.add_argument("--out", type=output_folder, default="pda-goals", help="output folder (default pda-goals)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON instead of the table")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    d = GoalsConfig()
    for f in fields(GoalsConfig):
        if f.name == "period":
            continue
        kind = int if f.name in ("problems", "seed") else float
        p.add_argument(f"--{f.name.replace('_', '-')}", type=kind, default=getattr(d, f.name),
                       help=f"{_HELP[f.name]} (default {getattr(d, f.name)})")  # fmt: skip
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    try:
        config = GoalsConfig(**{f.name: getattr(args, f.name) for f in fields(GoalsConfig) if f.name != "period"})
        joints = [j.strip() for j in args.joints.split(",")] if args.joints else "actuated"
        plant = MujocoPlant.from_name(args.plant, joints=joints)
        net = None
        if args.checkpoint is not None:
            dim = plant.state_dim // 2
            net = load_joint_map(args.checkpoint, plants=(args.plant,), dim=dim, joints=plant.joint_names)
        result = run_goals(plant, config, net=net, progress=not args.no_progress)
        from sensorimotor.io import write_outputs

        write_outputs(args.out, {"goals.png": result.figure()}, {"goals.json": result.to_dict()})
    except (ValueError, OSError, ImportError) as err:
        print(f"pda goals: error: {' '.join(str(err).split())}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result.rows(), indent=2))
    else:
        print(result.table())
        print(f"{time.perf_counter() - t0:.1f} s; wrote {args.out / 'goals.png'}, goals.json")
    return 0
