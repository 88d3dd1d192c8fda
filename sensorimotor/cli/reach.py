"""Reach among obstacles with the 3-joint arm: the PDA map + SDS beside OMPL + computed torque.

``pda reach --scene FILE.json --start θ1 θ2 θ3 --goal θ1 θ2 θ3 --out DIR`` runs both controllers on
the nominal, perturbed and grasping arms and writes ``reach.png`` (the arm among the obstacles),
``joint_space.png`` (the paths on the joint-space lattice), ``reach.gif`` and ``reach.json``.
``--random N --seed S`` runs N random solvable scenes instead and writes ``summary.png`` and
``reach.json`` with every run and a summary table. Without ``--scene`` the shipped scene with three
obstacles between start and goal is used; without ``--checkpoint`` a map is trained first (as
``pda train --plant arm`` does; about a minute on an idle machine) and saved as ``DIR/arm-map.pt``.

``--plant mujoco:FILE.xml`` (``mujoco:arm``: the shipped MJCF arm) reaches with any MuJoCo model of
3 joints (``--joints`` picks them; the default keeps the actuated ones): its capsule geoms are the
links, MuJoCo steps it, computed torque uses its ``mj_inverse``; the map is ``pda train --plant
mujoco:FILE.xml``'s. Angles are the model's own joint coordinates (relative for the MJCF arm). The
lattice map covers up to 3 joints; for 2-joint models such as Reacher use ``pda goals``.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict, fields
from importlib import resources
from pathlib import Path

import torch

from pda.checkpoint import save_to
from sensorimotor.cli._parser import Parser, output_file, output_folder, within
from sensorimotor.io import atomic_write_all, dump_json
from sensorimotor.joint_space import (
    DEFAULT_SAMPLES,
    DEFAULT_SIZE,
    babbling_for,
    joint_network,
    load_joint_map,
    train_joint_map,
)
from sensorimotor.plants import MujocoPlant, relative
from sensorimotor.reach import JointSpace, ReachConfig, ReachSummary, random_problems, reach
from sensorimotor.robot import ARMS, Robot, chapter_arm, mujoco_robot
from sensorimotor.scene import Scene

SHIPPED_SCENE = "three_obstacles.json"
#: start and goal of the shipped scene: swinging the base by 2.4 rad past a pole, a ball and a crate
DEFAULT_START, DEFAULT_GOAL = [-1.2, 0.3, 0.0], [1.2, 0.3, 0.0]
SETTINGS = {
    "speed": "joint-space speed of the field, rad/s",
    "position_gain": "Λ_p of the final approach, 1/s",
    "acceleration_gain": "Λ_a of a = Λ_a (s − θ̇), 1/s",
    "lookahead": "how far along the path the field heads, rad",
    "gain": "λ of SDS's integrator, 1/s",
    "differencing": "Λ_f of SDS's differencing feedforward",
    "period": "control period, s",
    "substeps": "integration steps per period (collisions are checked at each)",
    "duration": "the longest run, s",
    "tolerance": "reached when ‖(θ − θ_d, θ̇)‖ falls below it",
    "margin": "metres added to the link radius when planning",
    "cell_samples": "configurations per axis checked in each lattice cell (1 or 3)",
    "leak": "κ of the leaky map",
    "grasp_time": "when the grasp arm picks up its payload, s",
    "grasp_mass": "its end mass from then on, kg (the Lagrangian arm; a MuJoCo model's last body doubles its mass)",
    "ompl_time": "RRT-Connect's time limit per query, s",
}


def shipped_scene() -> Scene:
    """The scene shipped with the package (three obstacles between the default start and goal)."""
    text = (resources.files("sensorimotor") / "data" / "scenes" / SHIPPED_SCENE).read_text()
    return Scene.from_dict(json.loads(text), source=SHIPPED_SCENE)


def main(argv: list[str] | None = None) -> int:
    """``pda reach [--scene F] [--start θ…] [--goal θ…] [--random N] [--checkpoint F] [--arm A …] --out DIR``."""
    p = Parser(prog="pda reach", description=__doc__)
    p.add_argument("--scene", type=Path, help="scene JSON (metres, base frame; default: the shipped scene)")
    p.add_argument(
        "--start", type=float, nargs="+", metavar="θ", help=f"start joint angles, rad (default {DEFAULT_START})"
    )
    p.add_argument(
        "--goal", type=float, nargs="+", metavar="θ", help=f"goal joint angles, rad (default {DEFAULT_GOAL})"
    )
    p.add_argument("--plant", default="arm", help="arm (the Lagrangian arm, default), mujoco:FILE.xml, mujoco:arm or "
                   "gym:ENV_ID (a MuJoCo model with 3 joints)")  # fmt: skip
    p.add_argument("--joints", help="MuJoCo plants: the joints to keep, comma-separated (default: the actuated ones)")
    p.add_argument("--random", type=within(1, 10_000), metavar="N", help="run N random solvable scenes instead")
    p.add_argument(
        "--seed", type=within(0, 2**31 - 1), default=0, help="seed of the random scenes and of OMPL (default 0)"
    )
    p.add_argument("--checkpoint", type=Path, help="joint-space map (pda train --plant P); default: train one")
    p.add_argument("--arm", choices=ARMS, action="append", help="arm(s) to run (repeatable; default all three)")
    p.add_argument("--out", type=output_folder, default="pda-reach", help="folder for pictures and reach.json")
    p.add_argument("--json", type=output_file, help="also write the results here")
    p.add_argument("--no-gif", action="store_true", help="skip the animation")
    p.add_argument("--no-progress", action="store_true", help="hide progress bars")
    for f in fields(ReachConfig):
        if f.name != "seed":
            p.add_argument(f"--{f.name.replace('_', '-')}", type=type(f.default), default=None,
                           help=f"{SETTINGS[f.name]} (default {f.default})")  # fmt: skip
    args = p.parse_args(argv)
    if args.random is not None and (args.scene or args.start or args.goal):
        p.error("--random draws its own scenes, starts and goals: drop --scene, --start and --goal")
    try:
        overrides = {
            f.name: getattr(args, f.name) for f in fields(ReachConfig) if getattr(args, f.name, None) is not None
        }
        robot = _robot(args)
        if isinstance(robot.nominal, MujocoPlant) and args.substeps is None:  # steps of the model's timestep
            period = overrides.get("period", ReachConfig.period)
            overrides["substeps"] = max(1, round(period / float(robot.nominal.model.opt.timestep)))
        config = ReachConfig(**overrides)  # --seed is one of them
        return run(args, config, robot)
    except (ValueError, OSError, ImportError) as err:
        print(f"pda reach: error: {err}", file=sys.stderr)
        return 2


def _robot(args: argparse.Namespace) -> Robot:
    if args.plant == "arm":
        if args.joints is not None:
            raise ValueError("--joints selects the joints of a MuJoCo plant (--plant mujoco:FILE.xml)")
        return chapter_arm()
    joints = [j.strip() for j in args.joints.split(",")] if args.joints else "actuated"
    plant = MujocoPlant.from_name(args.plant, joints=joints)
    if plant.state_dim != 6:
        raise ValueError(
            f"pda reach drives 3-joint models; {args.plant} has {plant.state_dim // 2} joints "
            "(pick 3 with --joints, or use pda goals for free-space goals)"
        )
    return mujoco_robot(plant)


def _default_angles(args: argparse.Namespace, angles: list[float] | None, shipped: list[float]) -> list[float]:
    """The given angles, or the shipped scene's (converted for the MJCF arm)."""
    if angles is not None:
        return angles
    if args.plant == "arm":
        return shipped
    if args.plant == "mujoco:arm":
        return relative(torch.tensor([shipped + [0.0] * 3], dtype=torch.float64))[0, :3].tolist()
    raise ValueError(f"give --start and --goal for {args.plant} (the defaults are the chapter arm's)")


def _network(args: argparse.Namespace, robot: Robot, files: list):
    name = "arm" if args.plant == "arm" else args.plant
    if args.checkpoint is not None:
        if args.plant == "arm":
            return load_joint_map(args.checkpoint, plants=("arm", "arm-perturbed"), dim=robot.dim)
        return load_joint_map(args.checkpoint, plants=(args.plant,), dim=robot.dim, joints=robot.joint_names)
    print(
        f"no --checkpoint: training a {DEFAULT_SIZE}³ joint-space map on {DEFAULT_SAMPLES:,} babbling samples "
        f"(pda train --plant {name} does the same; it is saved as {args.out / 'arm-map.pt'})",
        file=sys.stderr,
    )
    plant = robot.nominal
    net = joint_network(plant, DEFAULT_SIZE)
    generator = torch.Generator().manual_seed(0)
    stats = train_joint_map(net, plant, DEFAULT_SAMPLES, generator, how=babbling_for(plant),
                            progress=not args.no_progress)  # fmt: skip
    metadata = {"plant": name, "grid": DEFAULT_SIZE, "samples": stats.samples, "seed": 0, "kind": "joint-space map"}
    files.append((args.out / "arm-map.pt", lambda tmp: save_to(net, tmp, metadata)))
    return net


def run(args: argparse.Namespace, config: ReachConfig, robot: Robot) -> int:
    """Run as ``args`` say and write the outputs (all or none)."""
    from sensorimotor.reach_pictures import animation, plot_joint_space, plot_summary, plot_workspace, write_gif

    files: list = []
    net = _network(args, robot, files)
    progress = not args.no_progress
    if args.random is not None:
        reaches = []
        for space, start_t, goal_t, ompl in random_problems(net, args.random, config=config, progress=progress,
                                                            robot=robot):  # fmt: skip
            reaches.append(
                reach(net, space.scene, start_t[0], goal_t[0], arms=args.arm, config=config, space=space, ompl=ompl)
            )
        summary = ReachSummary.of(reaches)
        print(summary.table())
        data = {"config": asdict(config), "summary": summary.to_dict(), "scenes": [r.to_dict() for r in reaches]}
        figures = {"summary.png": plot_summary(summary)}
    else:
        scene = Scene.load(args.scene) if args.scene is not None else shipped_scene()
        start = _default_angles(args, args.start, DEFAULT_START)
        goal = _default_angles(args, args.goal, DEFAULT_GOAL)
        space = JointSpace(net, scene, config, robot)
        result = reach(net, scene, start, goal, arms=args.arm, config=config, space=space, progress=progress)
        print(result.table())
        print(f"lattice optimum {result.optimal_joint_length:.3f} rad; OMPL path "
              f"{result.ompl.length if result.ompl else float('nan'):.3f} rad")  # fmt: skip
        data = result.to_dict()
        figures = {"reach.png": plot_workspace(result, "grasp" if "grasp" in (args.arm or ARMS) else None),
                   "joint_space.png": plot_joint_space(result, space)}  # fmt: skip
        if not args.no_gif:
            frames = animation(result, "grasp" if "grasp" in (args.arm or ARMS) else None)
            if frames:
                files.append((args.out / "reach.gif", lambda tmp: write_gif(tmp, frames)))
    files += [
        (args.out / name, lambda tmp, fig=fig: fig.savefig(tmp, dpi=100, format="png")) for name, fig in figures.items()
    ]
    files.append((args.out / "reach.json", lambda tmp: dump_json(tmp, data)))
    if args.json is not None:
        files.append((args.json, lambda tmp: dump_json(tmp, data)))
    written = atomic_write_all(files)
    print("wrote " + ", ".join(str(x) for x in written))
    return 0
