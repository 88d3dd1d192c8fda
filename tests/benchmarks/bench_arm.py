"""Batched SDS on the 3-joint arm against a plain per-arm loop, in the same process.

Both run the chapter's controller (chapter §3.2): the differencing SDS, ``λ = 30 /s``, ``Λ_f = 0.3``,
around the 10 %-light simplified inverse dynamics, on perturbed arms from random starts, Euler at
10 ms, control every 10 ms, for 2 s. The library advances all ``B`` arms in one ``simulate`` call;
the baseline is the same controller written as a plain numpy loop, one arm at a time (what one
would write without a batched library), timed on a few arms and scaled to ``B``. A check that the
two agree runs first.

Run: ``python tests/benchmarks/bench_arm.py [--batch B]``.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
import torch
from _timing import best_of  # this folder: the scripts run from here

from sensorimotor.loop import simulate
from sensorimotor.models import AnalyticModel
from sensorimotor.plants.arm import NOMINAL, PERTURBED, Arm
from sensorimotor.sds import SDS
from sensorimotor.tasks import Task

THETA_D = np.array([0.1044, 1.1156, 0.6828])
PERIOD, DURATION = 0.01, 2.0


def numpy_arm(p):
    """``M(θ)``, ``V(θ, θ̇)`` and ``G(θ)`` of the arm with constants ``p``, in numpy ."""

    def inertia(th):
        c2, c3 = math.cos(th[1]), math.cos(th[2])
        m23 = p.M2 * p.L1 * p.L2 * math.cos(th[1] - th[2])
        m11 = p.J + p.M1 * (p.L1 * c2) ** 2 + p.M2 * (p.L1 * c2 + p.L2 * c3) ** 2
        return np.array([[m11, 0, 0], [0, (p.M1 + p.M2) * p.L1**2, m23], [0, m23, p.M2 * p.L2**2]])

    def gravity(th):
        return np.array([0.0, p.g * (p.M1 + p.M2) * p.L1 * math.cos(th[1]), p.g * p.M2 * p.L2 * math.cos(th[2])])

    def bias(th, w):
        s2, c2, s3, c3 = math.sin(th[1]), math.cos(th[1]), math.sin(th[2]), math.cos(th[2])
        reach = p.L1 * c2 + p.L2 * c3
        d2 = -2 * p.L1 * s2 * (p.M1 * p.L1 * c2 + p.M2 * reach)
        d3 = -2 * p.M2 * p.L2 * s3 * reach
        h = p.M2 * p.L1 * p.L2 * math.sin(th[1] - th[2])
        coriolis = [
            (d2 * w[1] + d3 * w[2]) * w[0],
            h * w[2] ** 2 - d2 * w[0] ** 2 / 2,
            -h * w[1] ** 2 - d3 * w[0] ** 2 / 2,
        ]
        return np.array(coriolis) + gravity(th)

    return inertia, bias, gravity


def plain_loop(x0: np.ndarray) -> np.ndarray:
    """One arm, the whole run; returns the states ``(S, 6)``."""
    inertia, bias, _ = numpy_arm(PERTURBED)
    m_hat, _, g_hat = numpy_arm(NOMINAL.scaled(0.9))
    x, w, d, previous, out = x0.copy(), np.zeros(3), np.zeros(3), None, [x0.copy()]
    for _ in range(round(DURATION / PERIOD)):
        if previous is not None:
            th = previous[:3]
            field = 8.0 * (2.0 * (THETA_D - th) - previous[3:])
            d = m_hat(th) @ (field - (x[3:] - previous[3:]) / PERIOD)  # φ̂₀(θ, a) − φ̂₀(θ, θ̈): G cancels
            w = w + 30.0 * PERIOD * d
        previous = x.copy()
        u = 0.3 * d + w
        acc = np.linalg.solve(inertia(x[:3]), u - bias(x[:3], x[3:]) - PERTURBED.k * x[3:])
        x = x + PERIOD * np.concatenate([x[3:], acc])
        out.append(x.copy())
    return np.array(out)


def starts(batch: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(0)
    theta = torch.tensor([0.0332, 0.0125, 1.0529]) + 0.2 * (torch.rand(batch, 3, generator=g) - 0.5)
    return torch.cat([theta, torch.zeros(batch, 3)], dim=1).double()


def batched(q0: torch.Tensor):
    task = Task.reach(THETA_D.tolist(), tolerance=1e-6, gain=2.0, acceleration_gain=8.0)  # nobody stops early
    model = AnalyticModel(Arm(NOMINAL.scaled(0.9)), simplified=True)
    return simulate(
        Arm(PERTURBED),
        SDS(model, 30.0, differencing=0.3),
        task,
        q0,
        duration=DURATION,
        period=PERIOD,
        substeps=1,
        integrator="euler",
    )


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batch", type=int, default=1024)
    p.add_argument("--baseline-arms", type=int, default=4, help="arms the plain loop is timed on")
    args = p.parse_args(argv)
    torch.set_default_dtype(torch.float64)
    q0 = starts(args.batch)
    run = batched(q0)
    check = np.abs(run.q[:, :2].numpy().transpose(1, 0, 2) - np.stack([plain_loop(x) for x in q0[:2].numpy()]))
    print(f"agreement with the plain loop on 2 arms: max |Δq| = {check.max():.1e}")
    steps = round(DURATION / PERIOD)
    ours = best_of(lambda: batched(q0), 3)
    t0 = time.perf_counter()
    for x in q0[: args.baseline_arms].numpy():
        plain_loop(x)
    plain = (time.perf_counter() - t0) / args.baseline_arms * args.batch
    rate = lambda seconds: args.batch * steps / seconds  # noqa: E731
    print(f"{args.batch} perturbed arms × {steps} control steps (Euler at 10 ms, SDS every step)")
    print(f"  batched simulate:        {ours:7.2f} s   {rate(ours):10,.0f} arm-steps/s")
    print(
        f"  plain numpy loop per arm: {plain:7.2f} s   {rate(plain):10,.0f} arm-steps/s (timed on {args.baseline_arms})"
    )
    print(f"  ratio: {plain / ours:.1f}× faster batched")


if __name__ == "__main__":
    main()
