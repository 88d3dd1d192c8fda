"""MuJoCo stepping: the batched step of MujocoPlant against a plain per-arm loop, and the thread choice.

Printed in one run, for the shipped MJCF arm (RK4 at 10 ms) and batches of ``B`` arms with random
states and torques, ten steps per call:

1. **Plain loop**: one ``MjData``, ``mj_step`` arm after arm in Python (the essential work plus the
   least Python a user would write);
2. **MujocoPlant.step**: the library's path from torch tensors: a loop below 8 arms,
   ``mujoco.rollout`` on one thread from 8, on every thread from 64;
3. **rollout, 1 and 2 threads**: the same call forced onto one or two ``MjData``, to show where the
   threshold sits on this machine;
4. **Lagrangian arm**: :class:`sensorimotor.plants.Arm`'s batched torch RK4 for the same steps.

arm-steps per second and the ratios against the plain loop.

Run: ``python tests/benchmarks/bench_mujoco.py [--batches 1 16 256 4096]``
"""

from __future__ import annotations

import argparse

import mujoco
import numpy as np
import torch
from _timing import best_of  # this folder: the scripts run from here
from mujoco import rollout

from sensorimotor.plants import ARM_XML, Arm, MujocoPlant, absolute

STEPS = 10


def plain_loop(model, data, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    out = np.empty_like(x)
    for b in range(len(x)):
        data.qpos[:], data.qvel[:], data.ctrl[:] = x[b, :3], x[b, 3:], u[b]
        for _ in range(STEPS):
            mujoco.mj_step(model, data)
        out[b, :3], out[b, 3:] = data.qpos, data.qvel
    return out


def forced_rollout(model, datas, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    state = np.zeros((len(x), 7))
    state[:, 1:] = x
    out, _ = rollout.rollout(model, datas, state, np.repeat(u[:, None], STEPS, axis=1))
    return out[:, -1, 1:]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batches", type=int, nargs="+", default=[1, 16, 256, 4096])
    args = p.parse_args()
    torch.set_num_threads(1)
    plant, lagrange = MujocoPlant.from_xml(ARM_XML), Arm()
    model = plant.model
    datas = [mujoco.MjData(model) for _ in range(2)]
    g = torch.Generator().manual_seed(0)
    print(f"{'B':>6s} {'plain loop':>12s} {'MujocoPlant':>12s} {'rollout×1':>12s} {'rollout×2':>12s} "
          f"{'Arm (torch)':>12s}   arm-steps/s; ratio to the plain loop")  # fmt: skip
    for b in args.batches:
        q = torch.cat(
            [torch.rand(b, 3, generator=g, dtype=torch.float64) * 2 - 1, torch.zeros(b, 3, dtype=torch.float64)], 1
        )
        u = 50 * torch.randn(b, 3, generator=g, dtype=torch.float64)
        x, c = q.numpy(), u.numpy()
        repeat = 3 if b >= 1024 else 7
        reference = plain_loop(model, datas[0], x, c)
        got = plant.step(0.0, q, u, STEPS * 0.01).numpy()
        assert np.array_equal(got, reference), "the batched step must be mj_step, bit for bit"
        theta = absolute(q)

        def lagrangian():
            y = theta
            for _ in range(STEPS):
                y = lagrange.step(0.0, y, u, 0.01)

        times = {
            "loop": best_of(lambda: plain_loop(model, datas[0], x, c), repeat),
            "plant": best_of(lambda: plant.step(0.0, q, u, STEPS * 0.01), repeat),
            "one": best_of(lambda: forced_rollout(model, datas[:1], x, c), repeat),
            "two": best_of(lambda: forced_rollout(model, datas, x, c), repeat),
            "torch": best_of(lagrangian, repeat),
        }
        rate = {k: b * STEPS / v for k, v in times.items()}
        cells = " ".join(f"{rate[k]:12,.0f}" for k in ("loop", "plant", "one", "two", "torch"))
        ratios = ", ".join(f"{k} {rate[k] / rate['loop']:.2f}×" for k in ("plant", "one", "two", "torch"))
        print(f"{b:6d} {cells}   {ratios}")


if __name__ == "__main__":
    main()
