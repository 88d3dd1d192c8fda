"""The self-organising geometry layer: learnt from uniform positions and from positions denser on the right.

Run: ``python demos/self_organisation.py [--samples 320000] [--seed 0] [--out DIR] [--no-progress]``.
Learns the 400-neuron layer on the 20×20 retina twice, as ``pda train --stage geometry`` does
(float64, batch 256): once from objects at uniform positions and once with objects 3× as frequent
in the right half (``density="right"``). Writes

* ``self_organisation.png``: both layers (filter centres sized by their width, the learnt
  connections) and the number of filter centres per column band for both: the filters gather
  where objects are frequent;
* ``layer.png``: the uniform layer alone;
* ``self_organisation.json``: the metrics of both layers (``against_grid()``, quantisation and
  topographic errors on 5,000 held-out images from the layer's own density, seconds, the share of
  centres in the right half).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from pda.atomic import atomic_write_all  # noqa: E402
from pda.defaults import default_dtype  # noqa: E402
from pda.plotting import plot_geometry  # noqa: E402
from pda.retina import Retina  # noqa: E402
from pda.self_organisation import SelfOrganisingLayer, sample_positions  # noqa: E402
from sensorimotor.io import dump_json  # noqa: E402

DENSITIES = {"uniform": "uniform positions", "right": "3× denser in the right half"}
BANDS = 10  # column bands of the centre histogram (2 pixel columns each on the 20×20 retina)


#: wall-clock seconds of the default run on an idle 2-core machine (docs/reliability.md)
MEASURED_SECONDS = 40


def learn(density: str, args: argparse.Namespace, retina: Retina) -> tuple[SelfOrganisingLayer, dict]:
    """One layer learnt from ``args.samples`` images of ``density`` and its metrics."""
    layer = SelfOrganisingLayer(retina, args.neurons, seed=args.seed)
    t0 = time.perf_counter()
    layer.fit(args.samples, args.batch, torch.Generator().manual_seed(args.seed), density, not args.no_progress)
    seconds = time.perf_counter() - t0
    held_out = retina(sample_positions(5000, torch.Generator().manual_seed(args.seed + 1), density)).flatten(1)
    centres = layer.centres()
    mid = (retina.low + retina.high) / 2
    return layer, {
        "density": density,
        "seconds": seconds,
        "samples_per_second": args.samples / seconds,
        "quantisation_error": layer.quantisation_error(held_out),
        "topographic_error": layer.topographic_error(held_out),
        "width_mean": float(layer.widths().mean() / retina.spacing),
        "share_right": float((centres[:, 0] > mid).double().mean()),
        "against_grid": layer.against_grid(),
    }


def layer_title(name: str, m: dict) -> str:
    g = m["against_grid"]
    return (f"{name}: {g['connections']} connections\n{100 * g['share_within_1_5']:.1f}% within 1.5 spacings, "
            f"longest {g['longest']:.2f}; topographic error {m['topographic_error']:.4f}")  # fmt: skip


def picture(layers: dict, metrics: dict, retina: Retina):
    """Both layers and the centres per column band."""
    fig, axes = plt.subplots(1, 3, figsize=(17, 6.2), layout="constrained", width_ratios=[1, 1, 0.75])
    for ax, (density, layer) in zip(axes, layers.items()):
        plot_geometry(
            ax, layer.graph(), retina, layer_title(DENSITIES[density], metrics[density]), widths=layer.widths()
        )
    axes[0].legend(loc="lower left", fontsize=7, framealpha=0.9)
    edges = np.linspace(retina.low, retina.high, BANDS + 1)
    width = (edges[1] - edges[0]) / 2.4
    for i, (density, layer) in enumerate(layers.items()):
        counts, _ = np.histogram(layer.centres()[:, 0].cpu().numpy(), bins=edges)
        share = 100 * metrics[density]["share_right"]
        axes[2].bar(edges[:-1] + width * (0.7 + i), counts, width, label=f"{density}: {share:.1f}% on the right")
    axes[2].axhline(layers["uniform"].num_neurons / BANDS, color="0.4", ls="--", lw=0.8, label="K / bands")
    axes[2].axvline((retina.low + retina.high) / 2, color="0.4", lw=0.8)
    shares = ", ".join(f"{100 * metrics[d]['share_right']:.1f}% ({d})" for d in layers)
    axes[2].set(xlabel="centre x (state units)", ylabel="filter centres (count)", xlim=(retina.low, retina.high),
                title=f"filter centres per column band\nin the right half: {shares}")  # fmt: skip
    axes[2].legend(fontsize=8, loc="upper left")
    return fig


def single(layer: SelfOrganisingLayer, m: dict, retina: Retina):
    """The uniform layer alone."""
    fig, ax = plt.subplots(figsize=(6.5, 6.8), layout="constrained")
    title = f"self-organised layer, {layer.num_neurons} filters"
    plot_geometry(ax, layer.graph(), retina, layer_title(title, m), widths=layer.widths())
    ax.legend(loc="lower left", fontsize=7, framealpha=0.9)
    return fig


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=320_000, help="images per layer (default 320,000)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the positions and initial filters (default 0)")
    parser.add_argument("--neurons", type=int, default=400, help="K (default 400)")
    parser.add_argument("--batch", type=int, default=256, help="images per learning step (default 256)")
    parser.add_argument("--out", type=Path, default=Path("pda-demo"), help="output folder (default pda-demo)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    if args.samples < 1 or args.neurons < 3 or args.batch < 1:
        parser.error("--samples and --batch must be positive and --neurons at least 3")
    print(
        f"learning two {args.neurons}-neuron layers from {args.samples:,} images each; with the defaults this "
        f"takes about {MEASURED_SECONDS} s on an idle 2-core machine (each layer is one pda train --stage geometry)",
        file=sys.stderr,
    )
    with default_dtype(torch.float64):  # as pda train --stage geometry: the same seed gives the same layer
        retina = Retina(20)
        layers, metrics = {}, {}
        for density in DENSITIES:
            layers[density], metrics[density] = learn(density, args, retina)
    summary = {"samples": args.samples, "seed": args.seed, "neurons": args.neurons, "batch": args.batch} | metrics
    figures = [picture(layers, metrics, retina), single(layers["uniform"], metrics["uniform"], retina)]
    atomic_write_all([
        (args.out / "self_organisation.png", lambda tmp: figures[0].savefig(tmp, dpi=90, format="png")),
        (args.out / "layer.png", lambda tmp: figures[1].savefig(tmp, dpi=110, format="png")),
        (args.out / "self_organisation.json", lambda tmp: dump_json(tmp, summary)),
    ])  # fmt: skip
    for fig in figures:
        plt.close(fig)
    for density, m in metrics.items():
        g = m["against_grid"]
        print(f"{density:>7s}: {args.samples:,} images in {m['seconds']:.1f} s; quantisation error "
              f"{m['quantisation_error']:.4f}, topographic error {m['topographic_error']:.4f}; {g['connections']} "
              f"connections, {100 * g['share_within_1_5']:.1f}% within 1.5 spacings, longest {g['longest']:.2f}, "
              f"precision {g['precision']:.3f}, recall {g['recall']:.3f}, connected {g['connected']}; "
              f"{100 * m['share_right']:.1f}% of the centres in the right half")  # fmt: skip
    print(f"wrote {args.out / 'self_organisation.png'}, layer.png and self_organisation.json")
    return summary


if __name__ == "__main__":
    main()
