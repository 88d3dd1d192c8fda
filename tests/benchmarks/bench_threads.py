"""One intra-op thread against two on the library's small-batch paths, idle and beside a busy core.

Times three paths of the 20×20 network (float32) at batch sizes ``B`` with
``torch.set_num_threads(1)`` and ``(2)``: a batch-``B`` closed loop (:func:`sensorimotor.loop.simulate`
with ``PDAModel(PDAController.prewired(20))``, the task of ``bench_closed_loop.py``), the planner
``net.planner(occupancy, occupancy_goal)`` on ``B`` plans, and ``net.learn`` on ``B`` babbling samples.
Each is timed "idle" (no competitor of the script's own) and with one competing CPU-bound process
(a Python busy loop the script starts). The two thread counts alternate within every round (best
of ``--repeat`` rounds each, fewer past ``--budget`` seconds), so both see the same background;
``noise`` is the slowest round over the fastest, and ``background`` the cores that other
processes (not this one, nor the competitor) kept busy meanwhile: how far from idle the machine
was. The baseline of every ratio is the 1-thread time in the same process. The summary gives, per
path and mode, the crossover: the smallest ``B`` from which 2 threads win by more than 10% at
every larger ``B``, the size below which :data:`pda.threads.SMALL_WORK` has 1 thread.

Run: ``python tests/benchmarks/bench_threads.py [--mode both|idle|loaded] [--only PATH] [--sizes B ...]``
(``--help`` for the rest).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from collections.abc import Callable

import torch

from pda import PDAController
from sensorimotor.babbling import babble
from sensorimotor.loop import simulate
from sensorimotor.models import PDAModel
from sensorimotor.plants import PointPlant, RadialRotation
from sensorimotor.sds import SDS
from sensorimotor.tasks import Task
from sensorimotor.training import blank_network

SIZES = (1, 16, 64, 256, 1024, 4096, 16384)
LOOP_SIZES = 1024  # the closed loop stops here (its runs are long)
WIN = 1.1  # 2 threads "win" when 1 thread takes more than 10% longer


def paths(steps: int) -> dict[str, Callable[[int], Callable[[], object]]]:
    """For each path, ``B ↦`` a call that runs it once on a batch of ``B``."""
    net = PDAController.prewired(20)
    learner = blank_network()  # learn changes its network: keep the loop's apart
    plant, task = PointPlant(RadialRotation()), Task.reach([0.85, 0.85], speed=0.5, tolerance=1e-3)
    period = 0.01  # short steps: no plant reaches the goal within the run

    def loop(batch: int) -> Callable[[], object]:
        g = torch.Generator().manual_seed(0)
        q0 = torch.rand(batch, 2, generator=g) * 0.3 - 0.95  # near the lower-left corner
        return lambda: simulate(plant, SDS(PDAModel(net), 2.0), task, q0, duration=steps * period, period=period,
                                substeps=2)  # fmt: skip

    def planner(batch: int) -> Callable[[], object]:
        g = torch.Generator().manual_seed(1)
        start, goal = (torch.rand(batch, 2, generator=g) * 1.6 - 0.8 for _ in range(2))
        occ, occ_goal = net.occupancy(start), net.occupancy(goal)
        return lambda: net.planner(occ, occ_goal)

    def learn(batch: int) -> Callable[[], object]:
        q, u, moved = next(iter(babble(PointPlant(), batch, torch.Generator().manual_seed(2), batch)))
        return lambda: learner.learn(q, u, moved)

    return {f"closed loop ({steps + 1} steps)": loop, "planner": planner, "learn": learn}


def sizes(name: str, batches: tuple[int, ...]) -> tuple[int, ...]:
    return tuple(b for b in batches if b <= LOOP_SIZES or not name.startswith("closed loop"))


def _force(threads: int) -> None:
    """Run on ``threads`` threads, the library's own choice (``pda.threads``) overridden by ``PDA_THREADS``."""
    os.environ["PDA_THREADS"] = str(threads)
    torch.set_num_threads(threads)


def race(fn: Callable[[], object], repeat: int, budget: float) -> dict[int, list[float]]:
    """Seconds per call in each round with 1 and with 2 threads, the order alternating.

    A round repeats the call until it has taken 20 ms (short calls are timed in bulk); rounds stop
    after ``repeat``, or after two once the measurement has spent ``budget`` seconds.
    """
    calls = {}
    for threads in (1, 2):  # warm up (factorisations, caches, the thread pool), and size the rounds
        _force(threads)
        fn()
        t0 = time.perf_counter()
        fn()
        calls[threads] = max(1, min(200, round(0.02 / max(time.perf_counter() - t0, 1e-6))))
    n = min(calls.values())  # the same work for both
    times: dict[int, list[float]] = {1: [], 2: []}
    start = time.perf_counter()
    for r in range(repeat):
        if r >= 2 and time.perf_counter() - start > budget:
            break
        for threads in (1, 2) if r % 2 == 0 else (2, 1):
            _force(threads)
            t0 = time.perf_counter()
            for _ in range(n):
                fn()
            times[threads].append((time.perf_counter() - t0) / n)
    return times


def measure(mode: str, args: argparse.Namespace, competing: int | None = None) -> dict:
    """Print the table of one mode; returns ``(path, B) ↦ (1-thread, 2-thread)`` best seconds.

    ``competing``: the competitor's process id (its CPU time is not counted as background).
    """
    head = f"{'path':24s} {'B':>5s} {'1 thread':>10s} {'2 threads':>10s} {'2 / 1':>7s} {'noise 1, 2':>12s}"
    print(f"\n{mode}: {head} {'background':>10s}")
    out = {}
    for name, make in paths(args.steps).items():
        if not name.startswith(args.only):
            continue
        for batch in sizes(name, args.sizes):
            with Background(competing) as background:
                times = race(make(batch), args.repeat, args.budget)
            one, two = min(times[1]), min(times[2])
            noise = [max(times[n]) / min(times[n]) for n in (1, 2)]
            out[name, batch] = one, two
            print(
                f"{'':{len(mode) + 1}s} {name:24s} {batch:5d} {one * 1e3:8.2f}ms {two * 1e3:8.2f}ms {two / one:6.2f}× "
                f"{noise[0]:5.2f} {noise[1]:5.2f} {background.cores:6.2f} cores",
                flush=True,
            )
    return out


def busy_seconds(pid: int | None = None) -> float:
    """CPU seconds used so far: by the whole machine (``pid`` None, from /proc/stat) or by process ``pid``."""
    tick = os.sysconf("SC_CLK_TCK")
    if pid is not None:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / tick  # utime, stime
    with open("/proc/stat") as f:
        ticks = [int(x) for x in f.readline().split()[1:]]
    return (sum(ticks[:8]) - ticks[3] - ticks[4]) / tick  # all but idle and iowait


class Background:
    """The cores other processes (not this one, nor ``competitor``) kept busy while the block ran."""

    def __init__(self, competitor: int | None = None):
        self.competitor, self.cores = competitor, float("nan")

    def _now(self) -> tuple[float, float, float]:
        own = sum(os.times()[:2])
        other = busy_seconds(self.competitor) if self.competitor else 0.0
        return time.perf_counter(), busy_seconds() - own - other, own

    def __enter__(self) -> Background:
        self._start = self._now()
        return self

    def __exit__(self, *exc) -> None:
        end = self._now()
        self.cores = (end[1] - self._start[1]) / (end[0] - self._start[0])


def competitor() -> subprocess.Popen:
    """One CPU-bound process (a Python busy loop), running until terminated."""
    proc = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    time.sleep(0.5)  # let it reach its loop and the scheduler see it
    return proc


def summary(results: dict[str, dict[tuple[str, int], tuple[float, float]]], batches: tuple[int, ...]) -> None:
    print(f"\nthe crossover: the smallest B from which 2 threads win by > {WIN - 1:.0%} at every larger B measured")
    print("(none: 1 thread is as fast, within 10%, or faster at the largest B)")
    for mode, table in results.items():
        for name in dict.fromkeys(n for n, _ in table):
            measured = sizes(name, batches)
            wins = [table[name, b][0] > WIN * table[name, b][1] for b in measured]
            cross = next((b for i, b in enumerate(measured) if all(wins[i:])), "none")
            ratios = [table[name, b][1] / table[name, b][0] for b in measured]
            print(f"   {mode:7s} {name:24s} {cross:>5}   (2 / 1 time from {min(ratios):.2f}× to {max(ratios):.2f}×)")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--mode", choices=("both", "idle", "loaded"), default="both")
    p.add_argument("--repeat", type=int, default=5, help="rounds per measurement (best of)")
    p.add_argument("--steps", type=int, default=5, help="control steps per closed-loop run")
    p.add_argument("--budget", type=float, default=2.0, help="seconds after which a measurement stops at 2 rounds")
    p.add_argument("--only", default="", help="only the paths whose names start with this (closed, planner, learn)")
    p.add_argument("--sizes", type=int, nargs="+", default=SIZES, help="batch sizes B")
    args = p.parse_args()
    args.sizes = tuple(args.sizes)
    before = torch.get_num_threads()
    print(f"torch {torch.__version__}, {os.cpu_count()} CPUs, {before} threads by default; load average "
          f"{os.getloadavg()[0]:.2f} at the start")  # fmt: skip
    results = {}
    try:
        if args.mode in ("both", "idle"):
            results["idle"] = measure("idle", args)
        if args.mode in ("both", "loaded"):
            proc = competitor()
            try:
                results["loaded"] = measure("loaded", args, proc.pid)
            finally:
                proc.terminate()
                proc.wait()
    finally:
        torch.set_num_threads(before)
    print(f"load average {os.getloadavg()[0]:.2f} at the end")
    summary(results, args.sizes)


if __name__ == "__main__":
    main()
