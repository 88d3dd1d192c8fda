"""Training the PDA map by motor babbling and Hebbian association (1997 paper §5.1).

:func:`train` feeds babbling samples ``(q, u, q′)`` of a plant to :meth:`pda.PDAController.learn`
in batches; :func:`quality` compares every learnt command with the ideal one for its connection,
the linear part of the plant's exact inverse along the connection at its tail node::

    c*_ab = Φ*(p_a, ê_ab) − Φ*(p_a, 0)

(for ``q̇ = F(α) u`` that is ``F(−α) ê_ab``). The PDA map only has to be *proportional* to the
inverse dynamics, so quality is the cosine between ``c_ab`` and ``c*_ab``, and the
gain ``⟨c_ab, c*_ab⟩ / ‖c*_ab‖²`` is reported with its spread.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor
from tqdm import tqdm

from pda import PDAController, default_dtype
from pda.control import ControlLayer
from pda.threads import threads_for
from sensorimotor.babbling import Babbling, babble
from sensorimotor.plants import Plant

BORDER = 2  #: connections whose tail node lies within this many nodes of the grid's edge are "border"


def blank_network(size: int = 20, dtype: torch.dtype = torch.float32) -> PDAController:
    """The pre-wired ``size × size`` network with every command zero: the start of training from scratch.

    Built in float64 and then cast, so that the same seed gives the same map bit for bit whatever
    the default dtype of the session.
    """
    with default_dtype(torch.float64):
        net = PDAController.prewired(size)
    net.control = ControlLayer.blank(net.geometry.graph, 2)
    return net.to(dtype)


def ideal_commands(net: PDAController, plant: Plant) -> Tensor:
    """``(E, m)`` the ideal command of every connection for ``plant`` (module docstring)."""
    g = net.geometry.graph
    tail = g.positions[g.source].to(torch.float64)
    e = g.directions().to(torch.float64)
    return plant.inverse(tail, e) - plant.inverse(tail, torch.zeros_like(e))


def border_mask(net: PDAController) -> Tensor:
    """``(E,)`` True for connections whose tail node lies within ``BORDER`` nodes of the border."""
    g, r = net.geometry.graph, net.retina
    tail = g.positions[g.source]
    margin = r.low + BORDER * r.spacing, r.high - BORDER * r.spacing
    return ((tail < margin[0]) | (tail > margin[1])).any(1)


def cosines(commands: Tensor, ideal: Tensor) -> Tensor:
    """``(E,)`` cosine between every command ``(E, m)`` and its ideal command ``(E, m)``."""
    c = commands.to(ideal.dtype)
    return (c * ideal).sum(1) / (c.norm(dim=1) * ideal.norm(dim=1)).clamp_min(1e-300)


def quality(net: PDAController, ideal: Tensor, border: Tensor) -> dict:
    """Cosine and gain of the learnt commands against ``ideal (E, m)``, interior and border apart."""
    c = net.control.commands.to(torch.float64)
    cos = cosines(c, ideal)
    gain = (c * ideal).sum(1) / (ideal * ideal).sum(1).clamp_min(1e-300)
    out: dict[str, int | dict[str, float]] = {"untrained": int((net.control.weight == 0).sum())}
    for name, mask in (("interior", ~border), ("border", border)):
        g = gain[mask]
        out[name] = {
            "connections": int(mask.sum()),
            "cos_mean": float(cos[mask].mean()),
            "cos_p5": float(cos[mask].quantile(0.05)),
            "gain_mean": float(g.mean()),
            "gain_spread": float(g.std() / g.mean().abs().clamp_min(1e-300)),  # coefficient of variation
        }
    return out


@torch.no_grad()
def calibrate(net: PDAController, plant: Plant, generator: torch.Generator, how: Babbling | None = None,
              samples: int = 32768) -> float:  # fmt: skip
    """Fit one overall gain ``κ`` of the commands from experience, and apply it.

    The running mean learns each command up to a gain that depends on how the babbling commands
    are spread. ``κ = Σ ‖u‖² / Σ ⟨Φ(q, q̇), u⟩`` over fresh babbling samples in the interior, with
    ``Φ(q, q̇)`` the planner-off pathway at the experienced velocity: the map's command then has,
    on average, the length of the command that made the movement along it (``Φ(q, v) ≈ v`` for
    ``q̇ = u``). (The least-squares fit ``κ Φ ≈ u`` would shrink ``κ`` by the map's scatter.)

    Returns:
        ``κ``; the commands have been multiplied by it.
    """
    how = how or Babbling()
    dtype = net.retina.centres.dtype
    inner = net.retina.high - BORDER * net.retina.spacing
    phi_parts, u_parts = [], []
    with threads_for(min(8192, samples)):
        for q, u, moved in babble(plant, samples, generator, 8192, how, dtype):
            # an index, not a mask: boolean indexing waits for every thread
            keep = ((q.abs().amax(1) <= inner) & (moved.abs().amax(1) <= inner)).nonzero().squeeze(1)
            if not len(keep):
                continue
            q, u, moved = (x.index_select(0, keep) for x in (q, u, moved))
            phi_parts.append(net.direction_command(q, (moved - q) / how.duration))
            u_parts.append(u)
    if not phi_parts:
        raise ValueError("no babbling sample fell in the interior: the gain cannot be fitted")
    phi, u_all = torch.cat(phi_parts).double(), torch.cat(u_parts).double()
    kappa = float((u_all * u_all).sum() / (phi * u_all).sum())
    if not 0 < kappa < float("inf"):
        raise ValueError(f"the gain fit failed (κ = {kappa}): the map does not move the plant the way it was driven")
    net.control.commands.mul_(kappa)
    return kappa


@dataclass
class TrainStats:
    """What a training run did: samples, seconds, throughput, and the learning curve."""

    samples: int
    seconds: float
    samples_per_second: float
    curve: list[tuple[int, float]]  # (samples seen, mean interior cosine)


def train(
    net: PDAController,
    plant: Plant,
    samples: int,
    generator: torch.Generator,
    *,
    batch: int = 2048,
    how: Babbling | None = None,
    progress: bool = False,
    on_batch: Callable[[int], None] | None = None,
) -> TrainStats:
    """Babble ``samples`` movements of ``plant`` and learn them (running x-weighted mean).

    Args:
        net: the network to train (its control layer learns).
        plant: the plant that babbles (2 states, as many controls as the network has inputs).
        samples: how many babbling movements to learn, in all.
        generator: the only source of randomness; the same state gives the same network.
        batch: samples per Hebbian step (the result does not depend on it beyond rounding).
        how: babbling settings.
        progress: show a progress bar with samples/s and the current mean interior cosine.
        on_batch: called with the number of samples seen after every batch.

    Returns:
        The samples learnt, the time taken and the learning curve.
    """
    if plant.state_dim != 2 or plant.control_dim != net.control.commands.shape[1]:
        raise ValueError(
            f"the network controls {net.control.commands.shape[1]} inputs of a 2-D plant; this plant has "
            f"{plant.control_dim} controls and {plant.state_dim} states"
        )
    ideal, interior = ideal_commands(net, plant), (~border_mask(net)).nonzero().squeeze(1)
    dtype = net.retina.centres.dtype
    curve, seen, t0 = [], 0, time.perf_counter()
    bar = tqdm(total=samples, unit="sample", unit_scale=True, desc="babbling", disable=not progress)
    with threads_for(min(batch, samples)):  # babbling and learning a batch: one thread for small work
        for q, u, moved in babble(plant, samples, generator, batch, how, dtype):
            net.learn(q, u, moved)
            seen += len(q)
            cos = float(cosines(net.control.commands, ideal).index_select(0, interior).mean())
            curve.append((seen, cos))
            bar.set_postfix(cos=f"{cos:.4f}")
            bar.update(len(q))
            if on_batch is not None:
                on_batch(seen)
    bar.close()
    seconds = time.perf_counter() - t0
    return TrainStats(seen, seconds, seen / seconds, curve)


def node_error(net: PDAController, ideal: Tensor) -> Tensor:
    """``(K,)`` mean angle (degrees) between learnt and ideal commands over each node's connections."""
    g = net.geometry.graph
    angle = torch.rad2deg(torch.acos(cosines(net.control.commands, ideal).clamp(-1, 1)))
    total = torch.zeros(g.num_nodes, dtype=torch.float64).index_add_(0, g.source, angle)
    return total / torch.bincount(g.source, minlength=g.num_nodes).clamp_min(1)


def plot_training(net: PDAController, plant: Plant, report: dict, out) -> list:
    """The pictures ``commands.png`` (learnt commands per node, per-node error) and
    ``learning_curve.png`` in folder ``out``, as ``(path, write)`` pairs: ``write(file)`` saves one."""
    from pathlib import Path

    import numpy as np
    from matplotlib.figure import Figure

    out = Path(out)
    g, r = net.geometry.graph, net.retina
    ideal = ideal_commands(net, plant)
    c = net.control.commands.to(torch.float64)
    tail = g.positions[g.source].to(torch.float64).numpy()
    scale = 0.45 * r.spacing / float(c.norm(dim=1).max().clamp_min(1e-12))
    error = node_error(net, ideal).numpy().reshape(r.size, r.size)  # image_grid: row 0 at the top

    fig = Figure(figsize=(13, 6.2), layout="constrained")

    (ax, ax2) = fig.subplots(1, 2)
    ax.quiver(tail[:, 0], tail[:, 1], scale * c[:, 0].numpy(), scale * c[:, 1].numpy(), angles="xy",
              scale_units="xy", scale=1, width=0.0016, color="tab:blue")  # fmt: skip
    ax.set(xlim=(r.low, r.high), ylim=(r.low, r.high), aspect="equal", xlabel="x (state units)",
           ylabel="y (state units)",
           title=f"learnt commands c_ab, drawn from each node a ({report['plant']})")  # fmt: skip
    im = ax2.imshow(error, extent=(r.low, r.high, r.low, r.high), cmap="magma_r", vmin=0)
    ax2.set(xlabel="x (state units)", ylabel="y (state units)", title="mean angle to the ideal command per node")
    fig.colorbar(im, ax=ax2, shrink=0.85, label="mean angle to the ideal command (deg)")
    q = report["quality"]
    fig.suptitle(
        f"{report['samples_total']:,} samples: interior cos {q['interior']['cos_mean']:.4f} "
        f"(5th pct {q['interior']['cos_p5']:.4f}), border cos {q['border']['cos_mean']:.4f}"
    )
    figures = [fig]

    fig = Figure(figsize=(6.5, 4.2), layout="constrained")
    ax = fig.subplots()
    n = np.array([p["samples"] for p in report["curve"]])
    cos = np.array([p["cos_mean"] for p in report["curve"]])
    ax.loglog(n, 1 - cos, "o-", ms=3)
    ax.axhline(0.01, color="0.5", ls=":", label="cos = 0.99")
    ax.set(xlabel="babbling samples (count)", ylabel="1 − mean interior cosine (dimensionless)", title="learning curve")
    ax.legend()
    figures.append(fig)

    def writer(figure):
        def write(file: str) -> None:
            figure.savefig(file, dpi=110, format="png")

        return write

    return [(out / name, writer(f)) for name, f in zip(("commands.png", "learning_curve.png"), figures)]
