"""Reaching among obstacles: re-planning on the joint-space lattice against OMPL, and batched reaches.

Printed in one run, on the shipped three-obstacle scene:

1. **Re-planning per control step**: one evaluation of the network's field — the descent of the
   leaky map from the free node nearest to the arm, pursued — against one OMPL RRT-Connect query
   (with simplification) from the same configuration to the same goal, with the same collision
   checker (ratio). Also a **new scene**: blocking the lattice, factorising and solving the leaky
   map afresh, against the same query.
2. **Batched reaches**: ``B`` arms (nominal, from random free starts to random free goals in the
   scene) under the PDA map + SDS in one ``simulate`` call, against the same reaches one arm at a
   time; arm-steps per second and the ratio.

Run: ``python tests/benchmarks/bench_reach.py [--checkpoint MAP] [--batch B] [--threads T]``
(without a checkpoint a 16³ map is trained first).
"""

from __future__ import annotations

import argparse
import time

import torch
from _timing import best_of  # this folder: the scripts run from here

from pda.checkpoint import load
from sensorimotor.cli.reach import DEFAULT_GOAL, DEFAULT_START, shipped_scene
from sensorimotor.joint_space import joint_network, train_joint_map
from sensorimotor.loop import simulate
from sensorimotor.models import JointMapModel
from sensorimotor.plants import Arm
from sensorimotor.reach import JointSpace, LatticeField, ReachConfig, free_pair
from sensorimotor.sds import SDS
from sensorimotor.tasks import Task


def batched_reaches(space: JointSpace, starts: torch.Tensor, goals: torch.Tensor, duration: float) -> int:
    """Run the reaches of ``starts``/``goals (B, 3)`` in one batch; returns the arm-steps taken."""
    c = space.config
    field = LatticeField(space, goals, starts)
    sds = SDS(JointMapModel(space.net), gain=c.gain, differencing=c.differencing)
    # one task per batch: each arm has its own goal in the field; the tolerance test uses the first
    task = Task.reach(goals[0], tolerance=None, acceleration_gain=c.acceleration_gain, field=field,
                      collision=space.collision_test)  # fmt: skip
    q0 = torch.cat([starts, torch.zeros_like(starts)], 1)
    run = simulate(Arm(), sds, task, q0, duration=duration, period=c.period, substeps=c.substeps)
    return int(run.length.sum()) * c.substeps


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint", help="joint-space map (pda train --plant arm); default: train a 16³ one")
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--duration", type=float, default=1.0, help="seconds of motion per batched reach")
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    arm = Arm()
    if args.checkpoint:
        net = load(args.checkpoint)
    else:
        net = joint_network(arm, 16)
        train_joint_map(net, arm, 60_000, torch.Generator().manual_seed(0))
    config = ReachConfig()
    scene = shipped_scene()
    t0 = time.perf_counter()
    space = JointSpace(net, scene, config)
    new_scene = time.perf_counter() - t0
    start, goal = space.check("start", DEFAULT_START), space.check("goal", DEFAULT_GOAL)
    t0 = time.perf_counter()
    field = LatticeField(space, goal, start)
    new_scene += time.perf_counter() - t0
    step = best_of(lambda: field(start), repeat=50)
    query = [space.rrt_connect(start, goal).seconds for _ in range(5)]
    ompl = sorted(query)[len(query) // 2]
    k = net.geometry.num_nodes
    print(f"{round(k ** (1 / 3))}³ lattice ({k} nodes, {int(space.blocked.sum())} blocked), {args.threads} thread(s)")
    print(f"re-planning per control step (descent + pursuit): {1000 * step:8.2f} ms")
    print(f"new scene (block nodes, factorise, solve):        {1000 * new_scene:8.1f} ms")
    print(f"one OMPL RRT-Connect query (median of 5):         {1000 * ompl:8.1f} ms")
    print(
        f"  ratio OMPL query / per-step re-plan: {ompl / step:.0f}x;  OMPL query / new scene: {ompl / new_scene:.2f}x"
    )

    generator = torch.Generator().manual_seed(0)
    pairs = [free_pair(space, generator) for _ in range(args.batch)]
    starts = torch.cat([s for s, _ in pairs if s is not None])
    goals = torch.cat([g for p_ in pairs if p_ is not None for g in p_[1:]])
    t0 = time.perf_counter()
    steps = batched_reaches(space, starts, goals, args.duration)
    batched = time.perf_counter() - t0
    few = min(8, len(starts))
    t0 = time.perf_counter()
    single_steps = sum(batched_reaches(space, starts[i : i + 1], goals[i : i + 1], args.duration) for i in range(few))
    single = (time.perf_counter() - t0) / few * len(starts)  # one arm at a time, scaled to the batch
    print(f"\n{len(starts)} reaches for {args.duration:g} s of motion, PDA map + SDS, control every {config.period} s")
    print(f"batched:       {steps / batched:10,.0f} arm-steps/s ({batched:.1f} s)")
    rate = single_steps / few * len(starts) / single
    print(f"one at a time: {rate:10,.0f} arm-steps/s ({single:.1f} s, from {few} arms)")
    print(f"  ratio: {single / batched:.1f}x")


if __name__ == "__main__":
    main()
