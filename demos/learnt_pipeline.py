"""The whole pipeline on a self-organised geometry layer, beside the pre-wired network.

Run: ``python demos/learnt_pipeline.py [--images 320000] [--samples 200000] [--seed 0] [--out DIR]``.
Learns the geometry layer from retinal images, trains its commands by motor babbling, then runs
(1) the Fig. 4c task (reach a goal through the position-dependent rotation, SDS λ = 2) and (2)
the wall map with the goal straight behind the wall, with both networks. Writes
``learnt_pipeline.png`` (the learnt layer, the two tasks' trajectories of both networks) and
``learnt_pipeline.json``.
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

from pda import PDAController, default_dtype  # noqa: E402
from pda.plotting import plot_geometry  # noqa: E402
from pda.retina import Retina  # noqa: E402
from pda.self_organisation import SelfOrganisingLayer  # noqa: E402
from sensorimotor.io import write_outputs  # noqa: E402
from sensorimotor.loop import simulate  # noqa: E402
from sensorimotor.maps.grid import GridMap  # noqa: E402
from sensorimotor.models import PDAModel  # noqa: E402
from sensorimotor.navigation import navigate  # noqa: E402
from sensorimotor.plants import PointPlant, RadialRotation, make_plant  # noqa: E402
from sensorimotor.sds import SDS  # noqa: E402
from sensorimotor.tasks import Task  # noqa: E402
from sensorimotor.training import calibrate, train  # noqa: E402


def learnt_network(images: int, samples: int, seed: int, progress: bool) -> tuple[PDAController, SelfOrganisingLayer]:
    """Self-organise the layer, then train and calibrate its commands on the point plant."""
    layer = SelfOrganisingLayer(Retina(20), 400, seed=seed)
    layer.fit(images, 256, torch.Generator().manual_seed(seed), progress=progress)
    net = PDAController.from_geometry(layer.retina, layer.geometry())
    generator = torch.Generator().manual_seed(seed)
    plant = make_plant("point")
    train(net, plant, samples, generator, progress=progress)
    calibrate(net, plant, generator)
    return net, layer


def fig4c(net: PDAController) -> np.ndarray:
    """Fig. 4c: lower left to upper right through ``α(q) = π/2 (1 − ‖q‖)₊`` with SDS, λ = 2."""
    task = Task.reach([0.85, 0.85], 0.5, 0.05)
    q0 = torch.tensor([[-0.85, -0.85]])
    run = simulate(PointPlant(RadialRotation(torch.tensor([math.pi / 2]))), SDS(PDAModel(net), 2.0), task, q0,
                   duration=10.0, period=0.02, substeps=2)[0]  # fmt: skip
    return run


@default_dtype(torch.float64)  # the run in float64; the caller's default comes back after it
def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", type=int, default=320_000, help="retinal images to self-organise on")
    parser.add_argument("--samples", type=int, default=200_000, help="babbling samples to train the commands")
    parser.add_argument("--seed", type=int, default=0, help="seed of every random draw (default 0)")
    parser.add_argument("--out", type=Path, default=Path("pda-demo"), help="output folder (default pda-demo)")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    learnt, layer = learnt_network(args.images, args.samples, args.seed, not args.no_progress)
    nets = {"pre-wired": PDAController.prewired(), "self-organised": learnt}

    wall = np.ones((20, 20), bool)
    wall[10, 5:15] = False
    fig, axes = plt.subplots(1, 3, figsize=(17, 5.8), layout="constrained")
    plot_geometry(axes[0], layer.graph(), layer.retina, "the self-organised layer", widths=layer.widths())
    summary = {}
    for (name, net), colour in zip(nets.items(), ("tab:blue", "tab:red")):
        run = fig4c(net)
        nav = navigate(GridMap(wall, "wall"), (10, 17), (10, 2), net, duration=15.0)
        q, t = run.q[:, 0].numpy(), nav.run.q[:, 0].numpy()
        axes[1].plot(q[:, 0], q[:, 1], color=colour, label=f"{name}: {run.status[0]}")
        axes[2].plot(t[:, 0], t[:, 1], color=colour, label=f"{name}: {nav.run.status[0]}")
        s = nav.summary()
        summary[name] = {
            "fig4c": {"status": run.status[0], "time": float(run.end[0]),
                      "length": float(np.linalg.norm(np.diff(q, axis=0), axis=1).sum())},
            "wall": {k: s[k] for k in ("status", "seconds", "length", "revisits")},
        }  # fmt: skip
    axes[1].plot([-0.85, 0.85], [-0.85, 0.85], "k:", lw=1, label="straight line")
    axes[1].set(xlim=(-1, 1), ylim=(-1, 1), aspect="equal", title="Fig. 4c: rotation α(q) = π/2 (1 − ‖q‖)₊, λ = 2",
                xlabel="x (state units)", ylabel="y (state units)")  # fmt: skip
    ys, xs = np.nonzero(~wall)
    axes[2].scatter(-1 + (xs + 0.5) * 0.1, 1 - (ys + 0.5) * 0.1, marker="s", s=60, c="black", label="wall")
    axes[2].set(xlim=(-1, 1), ylim=(-1, 1), aspect="equal", title="wall map, goal straight behind it",
                xlabel="x (state units)", ylabel="y (state units)")  # fmt: skip
    for ax in axes[1:]:
        ax.legend(loc="lower right", fontsize=8)
    write_outputs(args.out, {"learnt_pipeline.png": fig}, {"learnt_pipeline.json": summary}, dpi=90)
    for name, s in summary.items():
        print(f"{name:15s} Fig. 4c: {s['fig4c']['status']} in {s['fig4c']['time']:.2f} s; "
              f"wall map: {s['wall']['status']}, {s['wall']['length']:.1f} cells")  # fmt: skip
    print(f"wrote {args.out / 'learnt_pipeline.png'} and learnt_pipeline.json")
    return summary


if __name__ == "__main__":
    main()
