"""The self-organising geometry layer against MiniSom (``python tests/benchmarks/bench_self_organisation.py``).

Learns the 400-neuron layer on the 20×20 retina as ``pda train --stage geometry`` does (320,000
images, batch 256, seed 0, float64) and, side by side in the same run, a 20×20 MiniSom on the same
images: the positions our layer draws (:func:`~pda.self_organisation.sample_positions`, the same
generator seed and batches), imaged once by the same retina and fed in the same order, one image
per update (``MiniSom.train(data, num_iteration)`` with sequential order). MiniSom's per-sample
loop is slow, so by default it learns from the first ``--som-updates`` images and its time for
every image is extrapolated from its rate; ``--som-updates 320000`` feeds it all of them.

Both are scored on the same 5,000 held-out images (seed + 1):

* quantisation error: the mean Euclidean distance (not squared) between an image and its best
  match. Ours matches by cosine similarity (:meth:`~pda.self_organisation.SelfOrganisingLayer.quantisation_error`);
  MiniSom's ``quantization_error`` is ``mean ‖x − w_bmu‖`` with the Euclidean-nearest unit. The
  column "QE nearest" takes the Euclidean-nearest filter for both.
* topographic error: the share of images whose best and second-best matches are not adjacent.
  Ours: not joined by a learnt connection. MiniSom's (rectangular topology): the two units lie
  more than 1.42 apart on its grid, i.e. are not 8-neighbours.
"""

from __future__ import annotations

import argparse
import math
import time
from importlib import metadata

import numpy as np
import torch

from pda.retina import Retina
from pda.self_organisation import SelfOrganisingLayer, sample_positions

SOM_DECAYS = ("inverse_decay_to_zero", "linear_decay_to_zero", "asymptotic_decay")
SOM_SIGMA_DECAYS = ("asymptotic_decay", "inverse_decay_to_one", "linear_decay_to_one")


def positions_as_fit(samples: int, batch: int, seed: int, density: str, retina: Retina) -> torch.Tensor:
    """``(samples, 2)``: the positions ``SelfOrganisingLayer.fit`` draws, batch by batch, in order."""
    generator = torch.Generator().manual_seed(seed)
    sizes = [min(batch, samples - start) for start in range(0, samples, batch)]
    return torch.cat([sample_positions(n, generator, density, retina.low, retina.high) for n in sizes])


def nearest_error(images: np.ndarray, weights: np.ndarray) -> float:
    """Mean Euclidean distance from each image ``(B, P)`` to its nearest filter ``(K, P)``."""
    distances = torch.cdist(torch.as_tensor(images), torch.as_tensor(weights))
    return float(distances.min(1).values.mean())


def ours(args: argparse.Namespace, retina: Retina, held_out: torch.Tensor) -> dict:
    layer = SelfOrganisingLayer(retina, args.neurons, seed=args.seed)
    generator = torch.Generator().manual_seed(args.seed)
    t0 = time.perf_counter()
    layer.fit(args.samples, args.batch, generator, args.density)
    seconds = time.perf_counter() - t0
    grid = layer.against_grid()
    return {
        "updates": args.samples,
        "seconds": seconds,
        "qe": layer.quantisation_error(held_out),
        "qe_nearest": nearest_error(held_out.numpy(), layer.weights.numpy()),
        "te": layer.topographic_error(held_out),
        "note": f"learnt connections ({grid['connections']}, {100 * grid['share_within_1_5']:.1f}% within 1.5)",
    }


def minisom(args: argparse.Namespace, retina: Retina, held_out: torch.Tensor, som_class) -> dict:
    side = math.isqrt(args.neurons)
    positions = positions_as_fit(args.samples, args.batch, args.seed, args.density, retina)[: args.som_updates]
    data = retina(positions).flatten(1).numpy()  # float64, (updates, 400), made once
    som = som_class(side, side, data.shape[1], sigma=args.som_sigma, learning_rate=args.som_rate,
                    decay_function=args.som_decay, sigma_decay_function=args.som_sigma_decay,
                    neighborhood_function="gaussian", random_seed=args.seed)  # fmt: skip
    som.random_weights_init(data)  # each unit starts as a random training image
    t0 = time.perf_counter()
    som.train(data, len(data))  # sequential: image t is update t, as in our stream
    seconds = time.perf_counter() - t0
    held = held_out.numpy()
    return {
        "updates": len(data),
        "seconds": seconds,
        "qe": float(som.quantization_error(held)),
        "qe_nearest": nearest_error(held, som.get_weights().reshape(-1, data.shape[1])),
        "te": float(som.topographic_error(held)),
        "note": "its grid (8-neighbours)",
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=320_000, help="images for our layer (default 320,000)")
    p.add_argument("--batch", type=int, default=256, help="our images per step (default 256)")
    p.add_argument("--seed", type=int, default=0, help="seed of the positions and initial filters (default 0)")
    p.add_argument("--neurons", type=int, default=400, help="K (a square, for MiniSom's map; default 400)")
    p.add_argument("--density", choices=("uniform", "right"), default="uniform", help="where objects appear")
    p.add_argument("--held-out", type=int, default=5_000, help="held-out images for the errors (default 5,000)")
    p.add_argument("--som-updates", type=int, default=32_000,
                   help="images MiniSom learns from (default 32,000; its rate extrapolated to --samples)")  # fmt: skip
    p.add_argument("--som-sigma", type=float, default=3.0, help="MiniSom's initial neighbourhood σ (default 3)")
    p.add_argument("--som-rate", type=float, default=0.5, help="MiniSom's initial learning rate (default 0.5)")
    p.add_argument("--som-decay", choices=SOM_DECAYS, default=SOM_DECAYS[0],
                   help="MiniSom's rate decay (default inverse_decay_to_zero: 0.5 → 0.005, as our ε)")  # fmt: skip
    p.add_argument("--som-sigma-decay", choices=SOM_SIGMA_DECAYS, default=SOM_SIGMA_DECAYS[0],
                   help="MiniSom's σ decay (default asymptotic_decay: σ → σ/3)")  # fmt: skip
    args = p.parse_args()
    if math.isqrt(args.neurons) ** 2 != args.neurons:
        p.error(f"--neurons must be a square for MiniSom's map, got {args.neurons}")
    args.som_updates = min(args.som_updates, args.samples)
    try:
        from minisom import MiniSom
    except ImportError:
        print("MiniSom is not installed: pip install minisom (e.g. /work/venv/bin/pip install minisom); skipped")
        return
    torch.set_num_threads(2)
    torch.set_default_dtype(torch.float64)  # as pda train --stage geometry (MiniSom's weights are float64 too)
    retina = Retina(math.isqrt(args.neurons))
    held_out = retina(sample_positions(args.held_out, torch.Generator().manual_seed(args.seed + 1), args.density))
    held_out = held_out.flatten(1)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads; numpy {np.__version__}; "
          f"MiniSom {metadata.version('minisom')}")  # fmt: skip
    print(f"{args.neurons} neurons on the {retina.size}x{retina.size} retina, {args.density} positions, "
          f"seed {args.seed}; errors on {args.held_out:,} held-out images (seed {args.seed + 1})")  # fmt: skip
    print(f"ours: neural gas (cosine) + competitive Hebbian connections, {args.samples:,} images in batches of "
          f"{args.batch}")  # fmt: skip
    print(f"MiniSom: {retina.size}x{retina.size} map, gaussian, σ {args.som_sigma:g} ({args.som_sigma_decay}), "
          f"rate {args.som_rate:g} ({args.som_decay}), random_weights_init, one image per update, "
          f"the first {args.som_updates:,} of the same images")  # fmt: skip
    rows = {"ours": ours(args, retina, held_out), "MiniSom": minisom(args, retina, held_out, MiniSom)}

    rate = {name: r["updates"] / r["seconds"] for name, r in rows.items()}
    print(f"\n{'':8s} {'updates':>9s} {'seconds':>8s} {'images/s':>9s} {'QE':>7s} {'QE nearest':>10s} "
          f"{'TE':>7s}  topographic error against")  # fmt: skip
    for name, r in rows.items():
        print(f"{name:8s} {r['updates']:9,d} {r['seconds']:8.1f} {rate[name]:9,.0f} "
              f"{r['qe']:7.4f} {r['qe_nearest']:10.4f} {r['te']:7.4f}  {r['note']}")  # fmt: skip
    som_all = rows["MiniSom"]["seconds"] * args.samples / rows["MiniSom"]["updates"]
    extrapolated = " (extrapolated from its rate)" if rows["MiniSom"]["updates"] < args.samples else ""
    print(f"\nours: {args.samples:,} images in {rows['ours']['seconds']:.1f} s (target ≤ 30 s); MiniSom on all "
          f"{args.samples:,}: {som_all:.0f} s{extrapolated}")  # fmt: skip
    print(f"speed ratio, ours / MiniSom (images per second): {rate['ours'] / rate['MiniSom']:.0f}×")


if __name__ == "__main__":
    main()
