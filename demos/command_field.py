"""The PDA network's command field around obstacles: one batched call plans for every position.

Run: ``python demos/command_field.py [--out DIR]``. Writes ``command_field.png``: for a plant at
each of the 400 grid positions, the command ``u = Φ(q, v)`` the pre-wired network emits towards
one goal (planner on), with the obstacles of the main demo. All 400 plans share one cached
factorisation and run as one batch.
"""

import argparse
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402

from pda import PDAController  # noqa: E402
from sensorimotor.io import atomic_write  # noqa: E402
from sensorimotor.obstacle_demo import wall_and_shelf  # noqa: E402


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("pda-demo"))
    args = parser.parse_args(argv)

    net = PDAController.prewired()
    obstacles = wall_and_shelf()
    blocked = net.blocked(obstacles)[0]
    positions = net.geometry.graph.positions[~blocked] + 0.013  # off the pixel boundaries
    goal = torch.tensor([[0.6, 0.6]]).expand(len(positions), 2)

    t0 = time.perf_counter()
    u, plan = net.plan_command(positions, goal, speed=1.0, obstacles=obstacles)
    seconds = time.perf_counter() - t0
    ok = plan.status == 0

    fig, ax = plt.subplots(figsize=(6.5, 6.5), layout="constrained")
    pos = net.geometry.graph.positions
    ax.scatter(pos[blocked, 0], pos[blocked, 1], marker="s", s=260, c="black")
    q, c = positions[ok].numpy(), u[ok].numpy()
    ax.quiver(q[:, 0], q[:, 1], c[:, 0], c[:, 1], color="tab:blue", scale=25, width=0.004)
    # legend entries of a legend's size: a small square for the obstacle pixels, an arrow for the commands
    ax.plot([], [], ls="none", marker="s", ms=9, color="black", label="obstacle")
    ax.plot([], [], ls="none", marker=r"$\rightarrow$", ms=13, color="tab:blue", label="command u = Φ(q, v)")
    ax.plot(0.6, 0.6, "*", ms=18, color="gold", mec="black", label="goal")
    ax.set(
        xlim=(-1, 1),
        ylim=(-1, 1),
        aspect="equal",
        xlabel="x (state units)",
        ylabel="y (state units)",
        title=f"Φ(q, v) for {len(positions)} plants in one batch ({seconds * 1e3:.0f} ms)",
    )
    ax.legend(loc="lower left", fontsize=8)
    path = atomic_write(args.out / "command_field.png", lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    print(f"{int(ok.sum())}/{len(positions)} plans ok in {seconds * 1e3:.1f} ms; wrote {path}")


if __name__ == "__main__":
    main()
