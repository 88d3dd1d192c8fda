"""Training throughput: batched Hebbian learning against the papers' one sample at a time.

Both learn the same samples (babbling with ``q̇ = u`` on the 20×20 network, float32). The batched
run is what ``pda train`` does; the baseline feeds the samples one by one to the same rule, the
way the papers describe it. Also prints the quality reached against samples (the learning curve).

Run: ``python tests/benchmarks/bench_training.py [--samples N]``.
"""

from __future__ import annotations

import argparse
import time

import torch
from _timing import best_of  # this folder: the scripts run from here

from sensorimotor.babbling import babble
from sensorimotor.plants import PointPlant
from sensorimotor.training import blank_network, border_mask, ideal_commands, quality, train


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=200_000, help="samples for the batched run")
    p.add_argument("--baseline", type=int, default=2_000, help="samples for the one-at-a-time run")
    args = p.parse_args()
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
    plant = PointPlant()

    def batched() -> None:
        train(blank_network(), plant, args.samples, torch.Generator().manual_seed(0))

    t_batched = best_of(batched, 3)
    rate = args.samples / t_batched
    print(f"batched (2,048 per step, pda train):  {rate:10,.0f} samples/s  ({args.samples:,} in {t_batched:.2f} s)")

    net = blank_network()
    samples = [torch.cat(x) for x in zip(*babble(plant, args.baseline, torch.Generator().manual_seed(0), 4096))]
    t0 = time.perf_counter()
    for i in range(args.baseline):
        net.learn(samples[0][i : i + 1], samples[1][i : i + 1], samples[2][i : i + 1])
    one = args.baseline / (time.perf_counter() - t0)
    print(f"one sample at a time (the papers):    {one:10,.0f} samples/s")
    print(f"RATIO batched / one at a time = {rate / one:.0f}×   (target: >= 100,000 samples/s batched)")

    print("\nlearning curve (mean interior cosine to the ideal command):")
    net = blank_network()
    ideal, border = ideal_commands(net, plant), border_mask(net)
    g, seen = torch.Generator().manual_seed(0), 0
    for n in (1_000, 3_000, 10_000, 30_000, 100_000, 300_000):
        train(net, plant, n - seen, g)
        seen = n
        q = quality(net, ideal, border)
        inner = q["interior"]
        print(f"  {n:8,d} samples: interior cos {inner['cos_mean']:.4f} (5th pct {inner['cos_p5']:.4f}),"
              f" border {q['border']['cos_mean']:.4f}, untrained {q['untrained']}")  # fmt: skip


if __name__ == "__main__":
    main()
