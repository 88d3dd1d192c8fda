"""Train the PDA map by motor babbling and Hebbian learning: ``pda train --samples N --out FILE``.

``--stage geometry`` learns the geometry-discretising layer itself (self-organisation on retinal
images); ``--geometry FILE`` then trains the commands on that learnt layer. ``--plant arm`` (or
``arm-perturbed``) learns the 3-joint arm's joint-space map, ``Φ(θ, a) ≈ M(θ) a``, on an R³
lattice over [−π, π]³ (default R = 24, 400,000 torque pairs) for ``pda reach``. ``--plant
mujoco:FILE.xml`` (``mujoco:arm``: the shipped MJCF arm) or ``--plant gym:ENV_ID`` learns the same map
of a MuJoCo model (1 to 3 joints; ``--joints`` picks them), babbling with MuJoCo's own steps.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch

from pda.atomic import atomic_write_all
from pda.checkpoint import load, read_info, save_to
from pda.control import ControlLayer
from pda.controller import PDAController
from pda.defaults import default_dtype
from pda.retina import Retina
from pda.self_organisation import DENSITIES, SIMILARITIES, SelfOrganisingLayer, sample_positions
from sensorimotor.babbling import Babbling
from sensorimotor.cli._parser import Parser, output_file, output_folder, within
from sensorimotor.io import dump_json
from sensorimotor.joint_space import (
    DEFAULT_SAMPLES,
    DEFAULT_SIZE,
    SUPERSCRIPTS,
    babbling_for,
    joint_network,
    joint_report,
    plot_joint_training,
    train_joint_map,
)
from sensorimotor.plants import NOMINAL, PERTURBED, PLANTS, Arm, MujocoPlant, Plant, make_plant
from sensorimotor.training import (
    blank_network,
    border_mask,
    calibrate,
    ideal_commands,
    plot_training,
    quality,
    train,
)

#: the mechanical plants whose joint-space map ``pda train --plant`` learns
JOINT_PLANTS = {"arm": NOMINAL, "arm-perturbed": PERTURBED}


_POSITIVE = within(1, 2**62)


def _plant(text: str) -> str:
    if text in PLANTS or text in JOINT_PLANTS or text.startswith(("mujoco:", "gym:")):
        return text
    raise argparse.ArgumentTypeError(
        f"invalid choice: {text!r} (choose from {', '.join((*PLANTS, *JOINT_PLANTS))}, mujoco:FILE.xml, mujoco:arm, "
        "gym:ENV_ID)"
    )


def is_joint_plant(name: str | None) -> bool:
    """Whether ``pda train --plant name`` learns a joint-space map (the arm, or a MuJoCo model)."""
    return name is not None and (name in JOINT_PLANTS or name.startswith(("mujoco:", "gym:")))


def joint_plant(name: str, joints: list[str] | None = None) -> Plant:
    """The mechanical plant ``pda train --plant name [--joints …]`` babbles with."""
    if name in JOINT_PLANTS:
        if joints:
            raise ValueError(f"--joints applies to MuJoCo plants, not to --plant {name}")
        return Arm(JOINT_PLANTS[name])
    return MujocoPlant.from_name(name, joints=joints or "actuated")


def _joints(text: str) -> list[str]:
    return [j.strip() for j in text.split(",") if j.strip()]


def main(argv: list[str] | None = None) -> int:
    """``pda train [--samples N] [--seed S] [--out FILE] [--plant P] [--grid R] [--json FILE] [--plot DIR]``."""
    p = Parser(prog="pda train", description=__doc__)
    p.add_argument(
        "--stage", choices=("commands", "geometry"), default="commands",
        help="commands (Hebbian, default) or geometry (self-organise the filters and connections)",
    )  # fmt: skip
    p.add_argument("--samples", type=_POSITIVE, help="samples (default 200000 babbling, 320000 images)")
    p.add_argument("--seed", type=within(0, 2**63 - 1), default=None, help="seed of the babbling generator (default 0)")
    p.add_argument("--out", type=output_file, default="pda-map.pt", help="checkpoint to write (default pda-map.pt)")
    p.add_argument(
        "--plant",
        type=_plant,
        default=None,
        help="plant to babble with: point (default), point-rotated, point-inhomogeneous; arm, arm-perturbed "
        "(the 3-joint arm's joint-space map); mujoco:FILE.xml, mujoco:arm or gym:ENV_ID (a MuJoCo model's)",
    )
    p.add_argument("--joints", type=_joints, help="MuJoCo plants: the joints to keep, comma-separated (default: the "
                   "actuated ones)")  # fmt: skip
    p.add_argument(
        "--grid",
        type=within(8, 200),
        default=None,
        help="retina and grid size R (default 20; at least 8: an interior beyond the 2-node border)",
    )
    p.add_argument("--resume", type=Path, help="continue training this checkpoint (same plant and grid)")
    p.add_argument("--geometry", type=Path, help="train the commands on this learnt layer (pda train --stage geometry)")
    p.add_argument("--batch", type=_POSITIVE, help="samples per step (default 2048 babbling, 256 images)")
    p.add_argument("--neurons", type=_POSITIVE, help="geometry: discretising neurons K (default R²)")
    p.add_argument("--similarity", choices=SIMILARITIES, default="cosine", help="geometry: matching (default cosine)")
    p.add_argument("--density", choices=DENSITIES, default="uniform",
                   help="geometry: where objects appear (uniform, or right: 3x denser in the right half)")  # fmt: skip
    p.add_argument("--duration", type=float, default=0.2, help="seconds of motion per sample (default 0.2)")
    p.add_argument("--control", type=float, default=1.0, help="commands drawn from [-c, c]² (default 1)")
    p.add_argument("--walk", action="store_true", help="babble along random walks instead of fresh positions")
    p.add_argument("--no-calibrate", action="store_true", help="skip fitting the overall gain from experience")
    p.add_argument("--torque", type=float, help="joint maps: torques drawn from [-τ, τ]^m, N m (default 20; MuJoCo: "
                   "the actuators' smallest control bound)")  # fmt: skip
    p.add_argument("--period", type=float, help="joint maps: seconds each torque is held (default 0.01; MuJoCo: two "
                   "model timesteps)")  # fmt: skip
    p.add_argument("--ridge", type=float, default=0.03, help="arm: ridge of the least-squares fit (default 0.03)")
    p.add_argument("--json", type=output_file, help="write the quality report here")
    p.add_argument("--plot", type=output_folder, help="write commands.png and learning_curve.png to this folder")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    args = p.parse_args(argv)
    _check_options(p, args)
    try:
        if is_joint_plant(args.plant):
            return _report_joint(run_joint(args), args)
        if args.stage == "geometry":
            return _report_geometry(run_geometry(args), args)
        how = Babbling(args.duration, args.control, args.walk)
        report = run(args, how)
    except (ValueError, OSError, ImportError) as err:
        print(f"pda train: error: {err}", file=sys.stderr)
        return 2
    return _report_commands(report, args)


def _check_options(p: Parser, args: argparse.Namespace) -> None:
    """Refuse (``p.error``: usage, exit 2) options that do not go together or do not apply to the plant."""
    changed = {"--neurons": args.neurons is not None, "--similarity": args.similarity != "cosine",
               "--density": args.density != "uniform"}  # fmt: skip
    if args.stage == "commands" and any(changed.values()):
        p.error(f"{next(o for o, v in changed.items() if v)} needs --stage geometry")
    if args.stage == "geometry" and (args.resume or args.geometry or args.plant or args.walk):
        p.error("--stage geometry learns from retinal images: --resume, --geometry, --plant and --walk do not apply")
    if args.geometry is not None and (args.resume is not None or args.grid is not None):
        p.error("--geometry brings its own retina and layer: drop --resume and --grid")
    if args.resume is not None and args.seed is not None:
        p.error("--seed cannot be given with --resume: a resumed run continues its stored random stream")
    joint = is_joint_plant(args.plant)
    if args.joints is not None and not (joint and args.plant not in JOINT_PLANTS):
        p.error("--joints selects the joints of a MuJoCo plant (--plant mujoco:FILE.xml or gym:ENV_ID)")
    if not joint and (args.torque is not None or args.period is not None):
        p.error("--torque and --period are babbling settings of joint-space maps (--plant arm or a MuJoCo plant)")
    if joint and (args.resume or args.geometry or args.walk or args.stage != "commands"):
        p.error(
            f"--plant {args.plant} learns a fresh joint-space map: "
            "--resume, --geometry, --walk and --stage do not apply"
        )
    if joint and args.grid is not None and not 8 <= args.grid <= 40:
        p.error(f"--grid for a joint-space lattice must lie in [8, 40] (40³ = 64,000 nodes), got {args.grid}")


def _report_commands(report: dict, args: argparse.Namespace) -> int:
    i, b = report["quality"]["interior"], report["quality"]["border"]
    print(
        f"trained {report['samples_total']:,} samples ({report['samples']:,} now) on {report['plant']} "
        f"in {report['seconds']:.2f} s: {report['samples_per_second']:,.0f} samples/s"
    )
    for name, s in (("interior", i), ("border", b)):
        print(
            f"  {name:8s} ({s['connections']:4d} connections): cos mean {s['cos_mean']:.4f}, 5th percentile "
            f"{s['cos_p5']:.4f}; gain {s['gain_mean']:.3f} ± {100 * s['gain_spread']:.1f}%"
        )
    if report["gain_calibration"] is not None:
        print(f"  overall gain fitted from experience: κ = {report['gain_calibration']:.4f}")
    print(f"wrote {args.out}" + "".join(f", {x}" for x in report["files"]))
    return 0


def run(args: argparse.Namespace, how: Babbling) -> dict:
    """Train as ``args`` say; write the checkpoint, the report and the pictures (all or none)."""
    generator = torch.Generator()
    if args.resume is not None:
        info, state = read_info(args.resume)
        net = load(args.resume)
        if "plant" not in info:
            raise ValueError(f"--resume {args.resume} was not written by pda train (no plant in its metadata)")
        for key, asked, have in (("plant", args.plant, info["plant"]), ("grid", args.grid, net.retina.size)):
            if asked is not None and asked != have:
                raise ValueError(f"--resume {args.resume} holds a network for {key} {have!r}, not {asked!r}")
        plant_name, seed, before = info["plant"], info.get("seed", 0), int(info.get("samples_total", 0))
        if info.get("gain_calibration"):  # back to the running mean itself before it goes on
            net.control.commands.div_(float(info["gain_calibration"]))
        try:
            generator.set_state(state) if state is not None else generator.manual_seed(seed)
        except RuntimeError as err:
            raise ValueError(f"--resume {args.resume}: the stored random generator state is unusable ({err})") from None
    else:
        plant_name, seed, before = args.plant or "point", 0 if args.seed is None else args.seed, 0
        if args.geometry is None:
            net = blank_network(args.grid or 20)
        else:  # the learnt layer, every command zero
            net = load(args.geometry)
            net.control = ControlLayer.blank(net.geometry.graph, 2).to(net.retina.centres.dtype)
        generator.manual_seed(seed)
    plant = make_plant(plant_name)
    samples, batch = args.samples or 200_000, args.batch or 2048
    stats = train(net, plant, samples, generator, batch=batch, how=how, progress=not args.no_progress)
    kappa = None if args.no_calibrate else calibrate(net, plant, generator, how)
    report = {
        "plant": plant_name,
        "grid": net.retina.size,
        "seed": seed,
        "samples": stats.samples,
        "samples_total": before + stats.samples,
        "seconds": stats.seconds,
        "samples_per_second": stats.samples_per_second,
        "geometry": "pre-wired" if args.geometry is None else str(args.geometry),
        "babbling": {"duration": how.duration, "control": how.control, "walk": how.walk, "batch": batch},
        "gain_calibration": kappa,
        "quality": quality(net, ideal_commands(net, plant), border_mask(net)),
        "curve": [{"samples": before + n, "cos_mean": c} for n, c in stats.curve],
        "files": [],
    }
    figures = plot_training(net, plant, report, args.plot) if args.plot is not None else []
    report["files"] = [str(path) for path, _ in figures] + ([str(args.json)] if args.json is not None else [])
    metadata = {k: v for k, v in report.items() if k not in ("curve", "files")}
    files = [(args.out, lambda tmp: save_to(net, tmp, metadata, generator)), *figures]
    if args.json is not None:
        files.append((args.json, lambda tmp: dump_json(tmp, report)))
    atomic_write_all(files)
    return report


def run_geometry(args: argparse.Namespace) -> dict:
    """Self-organise the geometry layer as ``args`` say; write the checkpoint (every command zero),
    the report and the picture (all or none)."""
    seed = 0 if args.seed is None else args.seed
    size = args.grid or 20
    with default_dtype(torch.float64):  # the same seed gives the same layer whatever the session's dtype
        retina = Retina(size)
        layer = SelfOrganisingLayer(retina, args.neurons or size * size, args.similarity, seed=seed)
        samples, batch = args.samples or 320_000, args.batch or 256
        t0 = time.perf_counter()
        layer.fit(samples, batch, torch.Generator().manual_seed(seed), args.density, progress=not args.no_progress)
        seconds = time.perf_counter() - t0
        held_out = retina(sample_positions(5000, torch.Generator().manual_seed(seed + 1), args.density)).flatten(1)
        net = PDAController.from_geometry(retina, layer.geometry())
    report = {
        "stage": "geometry",
        "grid": size,
        "neurons": layer.num_neurons,
        "seed": seed,
        "samples": samples,
        "batch": batch,
        "similarity": args.similarity,
        "density": args.density,
        "seconds": seconds,
        "samples_per_second": samples / seconds,
        "quantisation_error": layer.quantisation_error(held_out),
        "topographic_error": layer.topographic_error(held_out),
        "width_mean": float(layer.widths().mean() / retina.spacing),
        "against_grid": layer.against_grid(),
        "files": [],
    }
    figures = []
    if args.plot is not None:
        figures.append((args.plot / "geometry.png", _geometry_picture(layer, report)))
    report["files"] = [str(path) for path, _ in figures] + ([str(args.json)] if args.json is not None else [])
    metadata = {k: v for k, v in report.items() if k != "files"}
    files = [(args.out, lambda tmp: save_to(net, tmp, metadata)), *figures]
    if args.json is not None:
        files.append((args.json, lambda tmp: dump_json(tmp, report)))
    atomic_write_all(files)
    return report


def _geometry_picture(layer: SelfOrganisingLayer, report: dict):
    from matplotlib.figure import Figure

    from pda.plotting import plot_geometry

    g = report["against_grid"]
    fig = Figure(figsize=(6.5, 6.8), layout="constrained")
    ax = fig.subplots()
    title = (f"self-organised layer: {report['neurons']} filters, {g['connections']} connections\n"
             f"{100 * g['share_within_1_5']:.1f}% within 1.5 spacings, longest {g['longest']:.2f}; "
             f"topographic error {report['topographic_error']:.4f}")  # fmt: skip
    plot_geometry(ax, layer.graph(), layer.retina, title, widths=layer.widths())
    fig.legend(loc="outside lower center", ncols=3, fontsize=8)  # below the map: it hides none of it

    def write(tmp: str) -> None:
        fig.savefig(tmp, dpi=110, format="png")

    return write


def _report_geometry(report: dict, args: argparse.Namespace) -> int:
    g = report["against_grid"]
    print(
        f"self-organised {report['neurons']} neurons from {report['samples']:,} images in {report['seconds']:.1f} s "
        f"({report['samples_per_second']:,.0f} images/s)"
    )
    print(
        f"  quantisation error {report['quantisation_error']:.4f} (mean distance), topographic error "
        f"{report['topographic_error']:.4f}; {g['connections']} connections, {100 * g['share_within_1_5']:.1f}% "
        f"within 1.5 spacings, longest {g['longest']:.2f}, connected: {g['connected']}"
    )
    print(
        f"  against the 8-neighbour grid: precision {g['precision']:.3f}, recall {g['recall']:.3f}; 4-adjacent "
        f"pixels joined {100 * g['adjacent_pixels']:.1f}%; centre displacement mean {g['displacement_mean']:.3f}, "
        f"max {g['displacement_max']:.3f} spacings"
    )
    print(f"wrote {args.out}" + "".join(f", {x}" for x in report["files"]))
    return 0


def run_joint(args: argparse.Namespace) -> dict:
    """Learn the arm's joint-space map as ``args`` say; write the checkpoint, the report and the
    picture (all or none)."""
    seed = 0 if args.seed is None else args.seed
    plant = joint_plant(args.plant, args.joints)
    how = babbling_for(plant, args.period, args.torque)
    net = joint_network(plant, args.grid or DEFAULT_SIZE)
    generator = torch.Generator().manual_seed(seed)
    samples, batch = args.samples or DEFAULT_SAMPLES, args.batch or 4096
    stats = train_joint_map(net, plant, samples, generator, batch=batch, how=how, ridge=args.ridge,
                            progress=not args.no_progress)  # fmt: skip
    report = {
        "plant": args.plant,
        "kind": "joint-space map",
        "grid": net.retina.size,
        "seed": seed,
        "samples": stats.samples,
        "samples_total": stats.samples,
        "seconds": stats.seconds,
        "samples_per_second": stats.samples_per_second,
        "joints": list(plant.joint_names if plant.joint_names is not None else ("base", "shoulder", "elbow")),
        "babbling": {"period": how.period, "torque": how.torque, "substeps": how.substeps, "batch": batch},
        "ridge": args.ridge,
        **joint_report(net, plant, stats, torch.Generator().manual_seed(seed + 1)),
        "files": [],
    }
    figures = []
    if args.plot is not None:
        fig = plot_joint_training(net, plant, report)
        figures.append((args.plot / "joint_map.png", lambda tmp: fig.savefig(tmp, dpi=110, format="png")))
    report["files"] = [str(path) for path, _ in figures] + ([str(args.json)] if args.json is not None else [])
    metadata = {k: v for k, v in report.items() if k not in ("curve", "files")}
    files = [(args.out, lambda tmp: save_to(net, tmp, metadata)), *figures]
    if args.json is not None:
        files.append((args.json, lambda tmp: dump_json(tmp, report)))
    atomic_write_all(files)
    return report


def _report_joint(report: dict, args: argparse.Namespace) -> int:
    q, e = report["quality"], report["map_error"]
    lattice = f"{report['grid']}{SUPERSCRIPTS[len(report['joints'])]}"
    print(
        f"learnt the {report['plant']} joint-space map ({lattice} lattice) from "
        f"{report['samples']:,} torque pairs in {report['seconds']:.1f} s: "
        f"{report['samples_per_second']:,.0f} samples/s"
    )
    for name in ("interior", "border"):
        s = q[name]
        print(
            f"  {name:8s} ({s['connections']:6d} connections): cos to M(θ)ê mean {s['cos_mean']:.4f}, 5th percentile "
            f"{s['cos_p5']:.4f}; gain {s['gain_mean']:.3f} ± {100 * s['gain_spread']:.1f}%"
        )
    print(
        f"  the map Φ(θ, a) against M(θ) a at {e['samples']} interior states: relative error "
        f"{100 * e['relative_error_mean']:.1f}% (95th percentile {100 * e['relative_error_p95']:.1f}%), "
        f"cos {e['cos_mean']:.4f}"
    )
    print(f"wrote {args.out}" + "".join(f", {x}" for x in report["files"]))
    return 0
