"""Training throughput: batched Hebbian learning against the papers' one sample at a time and
against the essential work.

All learn the same samples (babbling with ``q̇ = u`` on the 20×20 network, float32). The batched
run is what ``pda train`` does; the baseline feeds the samples one by one to the same rule, the
way the papers describe it. The **essential work** is a lean torch loop over the same babbling
batches, with its own tables built from the network's layers, doing per sample only: the two
9-pixel codes, the occupancy of the plant's ~25 support nodes, ``φ = s A⁻¹`` as the sum of the
18 rows of ``Fᵀ A⁻¹`` at the two codes' pixels (read at the ~49 local nodes), the firing of the
~200 local interneurons and one running-mean scatter; no checks, no statuses. Library and
essential work are timed in CPU seconds (robust on a busy machine), alternately in the same
process, best of ``--repeat``, and their commands are compared. Also prints the quality reached
against samples (the learning curve).

Run: ``python tests/benchmarks/bench_training.py [--samples N] [--threads 1 2]``.
"""

from __future__ import annotations

import argparse
import time

import torch
from _timing import best_of  # this folder: the scripts run from here

from pda import PDAController
from pda.threads import thread_count
from sensorimotor.babbling import babble
from sensorimotor.plants import PointPlant
from sensorimotor.training import blank_network, border_mask, ideal_commands, quality, train

BATCH = 2048  #: what ``train`` and ``pda train`` learn per step


class Essential:
    """The essential work of Hebbian training (module docstring), on tables of ``net``'s layers."""

    def __init__(self, net: PDAController):
        r, g, cells = net.retina, net.geometry.graph, net.interneurons
        prepared = net.prepare()
        assert prepared is not None and prepared.factorisation.connected and not net.planner.leak
        inverse = prepared.factorisation.solver.inverse.double()  # type: ignore[attr-defined]
        filters = net.geometry.filters.double()  # (K, P)
        self.retina, self.edges = r, g.num_edges
        self.rho = r.radius * r.spacing
        pixels, values = r.code(r.centres)  # (P, 9): the code of a plant on each pixel
        self.pixels, self.near = pixels, (values > 0).to(r.centres.dtype)
        self.centres = r.centres[pixels]  # (P, 9, 2)
        reach = (filters.T[pixels] > 0).any(1)  # (P, K): the nodes reading the code's pixels
        width = int(reach.sum(1).max())
        self.support = reach.to(torch.int8).argsort(dim=1, descending=True, stable=True)[:, :width]  # then gate-0 nodes
        self.block = filters[self.support[:, :, None], pixels[:, None, :]].float()  # (P, k, 9)
        self.mass = filters.sum(0).float()  # (P,) Σ_i F_ip: a pixel's total occupancy
        self.rows = (filters.T @ inverse).float()  # (P, K) Fᵀ A⁻¹: φ of one pixel's image
        out = g.out_edges[self.support].flatten(1)  # (P, S), E pads
        self.out, self.per = out, g.out_edges.shape[1]
        self.heads = torch.cat([g.target, g.target.new_zeros(1)])[out]
        self.inverse_lengths = torch.cat([cells.inverse_lengths, cells.inverse_lengths.new_zeros(1)])[out]

    def code(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(B,)`` nearest pixels and ``(B, 9)`` the code's values ``min(1, ρ / ‖c − q‖)`` (1997 paper §5.2)."""
        p = self.retina.nearest(q)
        d = (self.centres.index_select(0, p) - q[:, None, :]).norm(dim=2)
        return p, self.rho / d.clamp_min(self.rho) * self.near.index_select(0, p)

    def train(self, samples: int, generator: torch.Generator) -> torch.Tensor:
        """``(E, 2)`` the commands learnt from ``samples`` babbling movements (batches of ``BATCH``)."""
        commands, weight, e = torch.zeros(self.edges, 2), torch.zeros(self.edges), self.edges
        for q, u, moved in babble(PointPlant(), samples, generator, BATCH):
            (p, x), (p2, x2) = self.code(q), self.code(moved)
            pixels, pixels2 = self.pixels.index_select(0, p), self.pixels.index_select(0, p2)
            occupancy = torch.bmm(self.block.index_select(0, p), x[:, :, None])[:, :, 0]  # (B, k) on the support
            total = occupancy.sum(1, keepdim=True)
            total2 = (self.mass[pixels2] * x2).sum(1, keepdim=True)
            weights = torch.cat([x / total, -x2 / total2], 1)  # s = s_plant − s_goal, through Fᵀ
            phi = torch.nn.functional.embedding_bag(
                torch.cat([pixels, pixels2], 1), self.rows, per_sample_weights=weights, mode="sum"
            )  # (B, K)
            support, heads, inverse_lengths = (
                t.index_select(0, p) for t in (self.support, self.heads, self.inverse_lengths)
            )
            drop = phi.gather(1, support).repeat_interleave(self.per, 1) - phi.gather(1, heads)
            firing = (occupancy / total).repeat_interleave(self.per, 1) * drop.clamp_min(0) * inverse_lengths
            index = self.out.index_select(0, p).reshape(-1)
            mass, pull0, pull1 = (
                torch.bincount(index, weights=w.reshape(-1), minlength=e + 1)[:e]
                for w in (firing, firing * u[:, :1], firing * u[:, 1:])
            )
            total_mass = weight + mass
            step = (torch.stack([pull0, pull1], 1) - mass[:, None] * commands) / total_mass.clamp_min(1e-30)[:, None]
            commands += torch.where(total_mass[:, None] > 0, step, 0.0)
            weight = total_mass
        return commands


def cpu_rate(fn, samples: int) -> float:
    """Samples per CPU second of ``fn()``, which handles ``samples`` samples."""
    t0 = time.process_time()
    fn()
    return samples / (time.process_time() - t0)


def essential_against_library(samples: int, threads: list[int], repeat: int) -> None:
    """Samples per CPU second of ``train``, of the essential work and of babbling alone, and the
    commands of library and essential work compared."""
    plant = PointPlant()

    def library() -> torch.Tensor:
        net = blank_network()
        train(net, plant, samples, torch.Generator().manual_seed(0))
        return net.control.commands

    def essential() -> torch.Tensor:
        return Essential(blank_network()).train(samples, torch.Generator().manual_seed(0))

    def babbling() -> None:
        for _ in babble(plant, samples, torch.Generator().manual_seed(0), BATCH):
            pass

    ours, reference = library(), essential()
    gap = float((ours - reference).norm(dim=1).max() / reference.norm(dim=1).max())
    print(f"\nessential work against the library, {samples:,} samples, CPU time, best of {repeat}, alternately:")
    print(f"  commands: max |Δc| / max |c| = {gap:.1e}")
    if not gap <= 1e-5:
        raise SystemExit("the essential work and the library learnt different commands")
    for n in threads:
        torch.set_num_threads(n)
        best = dict.fromkeys(("library", "essential", "babbling"), 0.0)
        for _ in range(repeat):  # in turn: all see the same background load
            for name, fn in (("library", library), ("essential", essential), ("babbling", babbling)):
                best[name] = max(best[name], cpu_rate(fn, samples))
        lib, ref = best["library"], best["essential"]
        print(f"  {n} thread(s), the library's learn on {thread_count(BATCH) or n}: library {lib:9,.0f} samples/CPU-s, "
              f"essential work {ref:9,.0f}, RATIO library time / essential = {ref / lib:4.2f}×  (target: <= 2); "
              f"babbling alone {best['babbling']:,.0f} samples/CPU-s")  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=200_000, help="samples for the batched run")
    p.add_argument("--baseline", type=int, default=2_000, help="samples for the one-at-a-time run")
    p.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="torch intra-op thread counts to try")
    p.add_argument("--repeat", type=int, default=3, help="timed runs of each, library and essential work")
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

    threads = torch.get_num_threads()
    essential_against_library(args.samples, args.threads, args.repeat)
    torch.set_num_threads(threads)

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
