"""Compute seconds of the three reproductions, ``pda reproduce fig4|bioreactor|arm`` (their runs, not
the pictures), against the same runs with every substep in torch and the bioreactor's essential work.

Printed side by side, in CPU seconds (best of ``--repeat``, steadier than wall time on a shared machine):

* the library: ``run_fig4``, ``run_bioreactor`` and ``run_arm`` with their default settings, which
  keep a small CPU batch in numpy: the plants' substeps (:data:`sensorimotor.plants.base.NUMPY_ROWS`),
  the closed loop's arrays (:data:`sensorimotor.loop.NUMPY_ROWS`) and the network's local pathway
  (:data:`pda.local.NUMPY_ROWS`);
* the same all in torch (every ``NUMPY_ROWS = 0``), the library before those paths;
* for the bioreactor, the **essential work** in numpy: its three batches (the runs of Figs. 5–6,
  the λ sweep and the open loop) as plain vectorised loops, Euler substeps, SDS around the
  written-out inverse, the set-point fields, nothing else (no checks, no statuses, no records
  but the states); its states are compared with the library's.

Run: ``python tests/benchmarks/bench_reproductions.py [--repeat N]``.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
import torch

import pda.local
import sensorimotor.loop
from sensorimotor.experiments.arm import ArmConfig, run_arm
from sensorimotor.experiments.bioreactor import BioreactorConfig, feedback_runs, run_bioreactor, run_open_loop
from sensorimotor.experiments.fig4 import Fig4Config, run_fig4
from sensorimotor.plants import base
from sensorimotor.plants.bioreactor import Bioreactor, BioreactorParams

BETA, GAMMA = float(BioreactorParams().beta), float(BioreactorParams().gamma)  # S = 1

#: the modules whose small-batch numpy paths the all-torch timing switches off
NUMPY_PATHS = (base, sensorimotor.loop, pda.local)


def cpu_seconds(fn, repeat: int) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


def growth(c: np.ndarray, gamma) -> tuple[np.ndarray, np.ndarray]:
    g = c[:, 0] * (1 - c[:, 1]) * np.exp(c[:, 1] / gamma)
    return g, g * (1 + BETA) / (1 + BETA - c[:, 1])


def rates(c: np.ndarray, u: np.ndarray) -> np.ndarray:
    g, h = growth(c, GAMMA)
    flow = u.sum(1)
    return np.stack([g - c[:, 0] * flow, h - c[:, 1] * flow + u[:, 1]], 1)


def inverse(c: np.ndarray, v: np.ndarray, gamma: np.ndarray) -> np.ndarray:
    g, h = growth(c, gamma)
    flow = (g - v[:, 0]) / c[:, 0]
    feed = v[:, 1] - h + c[:, 1] * flow
    return np.stack([flow - feed, feed], 1)


def sds(config: BioreactorConfig, gammas: list[float], gains: list[float], hold: float) -> np.ndarray:
    """``(S, B, 2)`` the states of SDS around the model ``γ̂ = gammas[b]`` with gain ``gains[b]``."""
    gamma, gain = np.array(gammas), np.array(gains)[:, None]
    c = np.tile(config.start, (len(gammas), 1))
    w, previous, states = np.zeros_like(c), None, [c]
    steps, substeps = math.ceil(config.phase * len(config.setpoints) / hold - 1e-9), round(hold / config.dt)
    for k in range(steps + 1):
        target = np.array(config.setpoints[min(int(k * hold / config.phase + 1e-9), len(config.setpoints) - 1)])
        planned = inverse(c, config.field_gain * (target - c), gamma)
        if previous is not None:  # w ← w + T λ (Φ̂(c⁻, v) − Φ̂(c⁻, (c − c⁻)/T))
            before, planned_before = previous
            w = w + hold * gain * (planned_before - inverse(before, (c - before) / hold, gamma))
        previous, u = (c, planned), planned + w
        if k == steps:
            break
        for _ in range(substeps):
            c = c + config.dt * rates(c, u)
        states.append(c)
    return np.stack(states)


def essential(config: BioreactorConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The bioreactor's three batches in plain numpy: the runs, the λ sweep, the open loop."""
    runs = sds(config, [GAMMA, config.gamma_model, config.gamma_model], [config.gain, config.gain, 0.0], config.hold)
    n = len(config.sweep)
    sweep = sds(config, [config.gamma_model] * n + [GAMMA] * n, config.sweep * 2, config.sweep_hold)
    setpoints = np.array(config.setpoints)
    controls = Bioreactor().equilibrium_controls(torch.tensor(setpoints, dtype=torch.float64)).numpy()
    c, states = setpoints + config.open_loop_offset, []
    for _ in range(round(config.open_loop_duration / config.dt)):
        c = c + config.dt * rates(c, controls)
        states.append(c)
    return runs, sweep, np.stack(states)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=3, help="runs per timing, the best counts (default 3)")
    args = p.parse_args()
    torch.set_num_threads(1)  # the library's own choice for these batches (pda.threads)
    print(f"torch {torch.__version__}; CPU seconds, best of {args.repeat}")
    config = BioreactorConfig()
    ours = np.stack([run.c for run in feedback_runs(config)], 1)
    runs, _, open_loop = essential(config)
    theirs = run_open_loop(config)
    every = len(open_loop) // (len(theirs[0].c) - 1)  # the open loop's runs keep one state in so many
    gap = max(
        np.abs(ours - runs[: len(ours)]).max(),
        max(np.abs(r.c[1:] - open_loop[every - 1 :: every, b]).max() for b, r in enumerate(theirs)),
    )
    print(f"bioreactor states, library − essential work: max |Δc| = {gap:.1e}")
    print(f"{'reproduction':>12s} {'library':>9s} {'all torch':>10s} {'essential':>10s}")
    for name, run, make in (
        ("fig4", run_fig4, Fig4Config),
        ("bioreactor", run_bioreactor, BioreactorConfig),
        ("arm", run_arm, ArmConfig),
    ):
        library = cpu_seconds(lambda: run(make()), args.repeat)
        kept = [module.NUMPY_ROWS for module in NUMPY_PATHS]
        for module in NUMPY_PATHS:
            module.NUMPY_ROWS = 0
        try:
            torch_only = cpu_seconds(lambda: run(make()), args.repeat)
        finally:
            for module, rows in zip(NUMPY_PATHS, kept):
                module.NUMPY_ROWS = rows
        reference = f"{cpu_seconds(lambda: essential(config), args.repeat):9.2f}s" if name == "bioreactor" else "–"
        print(f"{name:>12s} {library:8.2f}s {torch_only:9.2f}s {reference:>10s}")
    print("   the goal is 3 s each")


if __name__ == "__main__":
    main()
