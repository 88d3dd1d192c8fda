"""Closed-loop control steps per second with the PDA network in the loop, against the essential work.

Task: Fig. 4c, the inhomogeneous rotation ``q̇ = F(α(q)) u``, from the lower-left corner towards
the upper-right one, planner on, SDS with ``λ = 2``, period 0.01 s, two Runge–Kutta substeps.
Each control step senses the plant through the retina, plans twice (the planned use towards
the goal, and the experienced use over the last period: the library works the two out as one batch,
``PDAController.control_step``), fires the interneurons, reads out the commands, updates SDS and
integrates the plant. One more run puts a wall beside the path (the experienced use then plans
on the open space's inverse in the same batch).

Three loops run in the same process on the same plant:

* the library: ``sensorimotor.loop.simulate`` with ``PDAModel`` (B plants);
* the **essential work** of one plant, in numpy and plain Python: the 3×3 retina code, the
  occupancy of the support nodes, ``φ = s A⁻¹`` with the cached inverse, the firing of the ~200
  local interneurons, readout, commands, SDS and RK4, nothing else (no checks, no statuses, no
  recording but the states); its trajectory is compared with the library's;
* the baseline a user would pick without the network: the same loop with the exact analytic
  inverse model (``AnalyticModel``).

Times are CPU seconds (best of 3), steadier than wall time on a shared machine; ``PDA_THREADS``
forces each thread count (the library itself picks one thread for these batch sizes, ``pda.threads``).
Batches of up to 32 plants run the network's local pathway in numpy, the loop's bookkeeping and
the plant's substeps too (``pda.arrays``); the larger ones run the network in torch.

Run: ``python tests/benchmarks/bench_closed_loop.py [--steps N] [--threads 1 2]``.
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np
import torch

from pda import PDAController
from sensorimotor.loop import simulate
from sensorimotor.models import AnalyticModel, PDAModel
from sensorimotor.plants import PointPlant, RadialRotation
from sensorimotor.sds import SDS
from sensorimotor.tasks import Task

GOAL, SPEED, GAIN, PERIOD, SUBSTEPS = (0.85, 0.85), 0.5, 2.0, 0.01, 2


def starts(batch: int, dtype) -> torch.Tensor:
    g = torch.Generator().manual_seed(0)
    return torch.rand(batch, 2, generator=g, dtype=dtype) * 0.3 - 0.95  # near the lower-left corner


class Essential:
    """One plant's closed loop doing only the essential work, in numpy (float64)."""

    def __init__(self, net: PDAController):
        t, r = net.pathway.tables, net.retina
        self.centres, self.near = t.centres.double().numpy(), t.near.double().numpy()
        self.filters, self.support = t.filters.double().numpy(), t.support.numpy()
        self.heads, self.commanded = t.heads.numpy(), t.commanded.numpy()  # per pixel, (P, S)
        self.inverse_lengths, self.basis = t.inverse_lengths.double().numpy(), t.basis.double().numpy()
        self.commands = net.control.commands.detach().double().numpy()
        prepared = net.prepare()
        assert prepared is not None
        self.inverse = prepared.factorisation.solver.inverse.double().numpy()  # type: ignore[attr-defined]
        self.low, self.high, self.h, self.size = r.low, r.high, r.spacing, r.size
        self.rho = r.radius * r.spacing

    def code(self, p: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
        """Nearest pixel, support nodes and their occupancy for a plant at ``p (2,)``."""
        row = min(max(math.floor((self.high - p[1]) / self.h), 0), self.size - 1)  # pixel row 0 at the top
        col = min(max(math.floor((p[0] - self.low) / self.h), 0), self.size - 1)
        pixel = row * self.size + col
        d = np.sqrt(((self.centres[pixel] - p) ** 2).sum(1))
        values = self.rho / np.maximum(d, self.rho) * self.near[pixel]
        return pixel, self.support[pixel], self.filters[pixel] @ values

    def command(self, a: np.ndarray, b: np.ndarray, speed: float) -> np.ndarray:
        """The command planned from ``a`` to ``b`` at ``speed``."""
        pixel, nodes_a, occ_a = self.code(a)
        _, nodes_b, occ_b = self.code(b)
        source, sink = occ_a / occ_a.sum(), occ_b / occ_b.sum()
        rhs = np.zeros(len(self.inverse))
        np.add.at(rhs, nodes_a, source)
        np.add.at(rhs, nodes_b, -sink)
        phi = rhs @ self.inverse
        heads = self.heads[pixel]
        per = len(heads) // len(nodes_a)
        drop = np.repeat(phi[nodes_a], per) - phi[heads]
        x = np.repeat(source, per) * np.maximum(drop, 0) * self.inverse_lengths[pixel]
        encoded = math.sqrt(((x @ self.basis[pixel]) ** 2).sum())
        return (x * (speed / encoded if encoded > 0 else 0.0)) @ self.commands[self.commanded[pixel]]

    def run(self, q0: np.ndarray, steps: int) -> np.ndarray:
        """States ``(S, 2)`` of ``steps`` control periods from ``q0``."""
        goal, dt = np.array(GOAL), PERIOD / SUBSTEPS
        q, w, previous, out = q0.copy(), np.zeros(2), None, [q0.copy()]
        for _ in range(steps):
            planned = self.command(q, goal, SPEED)
            if previous is not None:  # w ← w + T λ (Φ(q⁻, v) − Φ(q⁻, q̇))
                before, planned_before = previous
                moved = np.clip(q, self.low, self.high)
                speed = math.sqrt(((q - before) ** 2).sum()) / PERIOD
                w = w + PERIOD * GAIN * (planned_before - self.command(before, moved, speed))
            previous, u = (q, planned), planned + w
            for _ in range(SUBSTEPS):  # RK4 of q̇ = F(α(q)) u
                k1 = _rotated(q, u)
                k2 = _rotated(q + dt / 2 * k1, u)
                k3 = _rotated(q + dt / 2 * k2, u)
                k4 = _rotated(q + dt * k3, u)
                q = q + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
                if math.sqrt(((q - goal) ** 2).sum()) <= 1e-3:
                    break
            out.append(q)
        return np.array(out)


def _rotated(q: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``F(α(q)) u`` with ``α(q) = π/2 (1 − ‖q‖)₊`` (1997 paper eq. 21)."""
    alpha = math.pi / 2 * max(1 - math.sqrt(q[0] ** 2 + q[1] ** 2), 0.0)
    c, s = math.cos(alpha), math.sin(alpha)
    return np.array([c * u[0] - s * u[1], s * u[0] + c * u[1]])


def library(model, q0: torch.Tensor, steps: int, obstacles: torch.Tensor | None = None):
    plant = PointPlant(RadialRotation())
    clearance = 0 if obstacles is None else 1
    task = Task.reach(list(GOAL), speed=SPEED, tolerance=1e-3, obstacles=obstacles, clearance=clearance)
    return simulate(plant, SDS(model, GAIN), task, q0, duration=steps * PERIOD, period=PERIOD, substeps=SUBSTEPS)


def wall() -> torch.Tensor:
    """A short wall on the 20×20 retina beside the path (the plant ends at it, a collision, after ~300 steps)."""
    image = torch.zeros(1, 20, 20)
    image[0, 3:9, 13] = 1
    return image


def rate(fn, steps: int, repeat: int = 3) -> float:
    """Best steps per second of ``fn()`` (``steps`` control steps), in CPU time (robust on a busy machine)."""
    best = math.inf
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return steps / best


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=300, help="control steps per timed run")
    p.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="torch intra-op thread counts to try")
    args = p.parse_args()
    print(f"torch {torch.__version__}; CPU seconds, best of 3")
    net64 = PDAController.prewired().double()
    essential = Essential(net64)
    q0 = starts(1, torch.float64)
    reference = essential.run(q0[0].numpy(), args.steps)
    ours = library(PDAModel(net64), q0, args.steps).q[:, 0].numpy()
    n = min(len(ours), len(reference))
    gap = np.abs(ours[:n] - reference[:n]).max()
    print(f"trajectories (float64, {n} samples): library − essential max |Δq| = {gap:.2e}")
    net = PDAController.prewired()
    essential32 = Essential(net)
    start = starts(1, torch.float32)
    for threads in args.threads:
        os.environ["PDA_THREADS"] = str(threads)  # the library's own choice is 1 thread for these sizes (pda.threads)
        torch.set_num_threads(threads)
        ours_rate = rate(lambda: library(PDAModel(net), start, args.steps), args.steps)
        ref_rate = rate(lambda: essential32.run(start[0].double().numpy(), args.steps), args.steps)
        exact = rate(lambda: library(AnalyticModel(PointPlant(RadialRotation())), start, args.steps), args.steps)
        print(
            f"{threads} thread(s), batch 1: library {ours_rate:7.0f} steps/s, essential work {ref_rate:7.0f} steps/s "
            f"(library {ref_rate / ours_rate:4.2f}× its time), analytic-model loop {exact:7.0f} steps/s"
        )
        n = len(library(PDAModel(net), start, args.steps, wall()).t) - 1
        r = rate(lambda: library(PDAModel(net), start, args.steps, wall()), n)
        print(f"    batch     1 with a wall (clearance 1): library {r:7.0f} steps/s")
        for batch in (16, 256, 1024):
            q = starts(batch, torch.float32)
            r = rate(lambda q=q: library(PDAModel(net), q, 50), 50)
            print(f"    batch {batch:5d}: library {r:7.0f} steps/s = {r * batch:9.0f} plant-steps/s")


if __name__ == "__main__":
    main()
