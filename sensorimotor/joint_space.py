"""The PDA network in a robot's configuration space: the learnt map of a second-order plant.

chapter §3.2 and §4: for a mechanical plant with state ``q = (θ, θ̇)`` the network discretises the
configuration space ``θ ∈ [low, high]ⁿ`` (an ``Rⁿ`` lattice, the ``n``-D population code of
:class:`pda.Retina`) and its direction input is an **acceleration**: ``Φ(θ, a)`` approximates the
direction part ``M(θ) a`` of the simplified inverse dynamics ``φ₀(θ, a) = M(θ) a + G(θ)``. Gravity,
Coriolis forces and friction are left to SDS's integrator and its differencing feedforward.

**Babbling** (1997 paper §5.1, direct inverse modelling): at random configurations, at rest, the plant
tries two random torques ``u₁, u₂`` for one control period ``T`` each and senses its speeds; the
experienced accelerations are ``a_i = (θ̇_i − θ̇₀) / T``. Their difference ``Δa = a₁ − a₂`` is the
motion the torque difference ``Δu = u₁ − u₂`` caused: gravity and every other torque the state
alone sets cancel, and ``Δu ≈ M(θ) Δa``.

**Learning.** The interneurons are preset from ``Δa`` (the planner-off pathway,
``x_ab = g_a [⟨Δa, ê_ab⟩]₊``) and associated with ``Δu``. The running mean of the point plant is
biased here (see :mod:`pda.least_squares`), so the commands are the least-squares fit that the
delta rule converges to, from the Hebbian co-activity statistics of every node.

**Quality.** The ideal command of connection ``a → b`` is ``M(θ_a) ê_ab``; the report gives the cosine
and the gain of every learnt command against it (:func:`sensorimotor.training.quality`), and the
relative error of the whole map, ``‖Φ(θ, a) − M(θ) a‖ / ‖M(θ) a‖``, at random interior states.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import torch
from torch import Tensor
from tqdm import tqdm

from pda import PDAController
from pda.control import ControlLayer
from pda.least_squares import CommandFit
from sensorimotor.plants import Plant
from sensorimotor.training import BORDER, TrainStats, border_mask, cosines, quality

if TYPE_CHECKING:
    from matplotlib.figure import Figure


#: the default lattice size and babbling samples of ``pda train --plant arm`` (interior cosine 0.994)
DEFAULT_SIZE, DEFAULT_SAMPLES = 24, 400_000
#: the most joints a lattice map covers
MAX_JOINTS = 3
#: ``sizeⁿ`` written out for the lattices there are
SUPERSCRIPTS = {1: "¹", 2: "²", 3: "³"}


def joint_network(plant: Plant, size: int = DEFAULT_SIZE, dtype: torch.dtype = torch.float64) -> PDAController:
    """The lattice network over a mechanical plant's configuration space, every command zero.

    ``sizeⁿ`` nodes on the cube ``[low, high]ⁿ`` that holds the configuration box (the first ``n``
    coordinates of the plant's state box; nodes outside a joint's range are never trained), Gaussian
    filters on the cells, all ``3ⁿ − 1`` neighbours connected, one command ``∈ Rᵐ`` per interneuron.
    The lattice grows as ``sizeⁿ``: 1 to 3 joints.
    """
    n = _configuration_dim(plant)
    if not 1 <= n <= MAX_JOINTS:
        raise ValueError(
            f"the lattice map covers 1 to {MAX_JOINTS} joints ({size}^{n} = {size**n:,} nodes with {3**n - 1} "
            f"neighbours each for {n}); keep {MAX_JOINTS} or fewer joints (joints=[...], pda train --joints)"
        )
    low, high = float(plant.low[:n].min()), float(plant.high[:n].max())
    net = PDAController.prewired(size, dim=n, low=low, high=high, dtype=dtype)
    net.control = ControlLayer.blank(net.geometry.graph, plant.control_dim)
    return net


def babbling_for(plant: Plant, period: float | None = None, torque: float | None = None) -> JointBabbling:
    """How to babble with ``plant`` (``pda train``'s defaults): 10 ms and ±20 N m for the arm; for a
    MuJoCo model two model timesteps per torque and torques inside every actuator's control range
    (around its middle, at most the smallest half-width)."""
    from sensorimotor.plants import MujocoPlant

    if not isinstance(plant, MujocoPlant):
        return JointBabbling(0.01 if period is None else period, 20.0 if torque is None else torque)
    step = float(plant.model.opt.timestep)
    period = 2 * step if period is None else period
    low, high = plant.ctrl_low, plant.ctrl_high
    limited = torch.isfinite(low) & torch.isfinite(high)
    centre = torch.where(limited, (low + high) / 2, torch.zeros_like(low))
    half = torch.where(limited, (high - low) / 2, torch.full_like(low, math.inf))
    if torque is None:
        torque = float(half.min()) if bool(limited.any()) else 20.0
    return JointBabbling(period, torque, substeps=max(1, round(period / step)), centre=tuple(centre.tolist()))


def load_joint_map(path, *, plants: tuple[str, ...], dim: int, joints: tuple[str, ...] | None = None) -> PDAController:
    """The joint-space map saved at ``path`` by ``pda train``, after checking that it is one
    (``kind``), of one of ``plants`` (the ``--plant`` names), over ``dim`` joints and, where the
    file records them and ``joints`` is given, over those joints.

    Raises:
        ValueError: another kind of checkpoint or another plant's map, naming the command that makes one.
    """
    from pda.checkpoint import load, read_info

    info, _ = read_info(path)
    net = load(path)
    recorded = info.get("joints")
    same = joints is None or recorded is None or list(recorded) == list(joints)
    if info.get("kind") != "joint-space map" or info.get("plant") not in plants or net.dim != dim or not same:
        raise ValueError(f"--checkpoint {path} is not a joint-space map of {plants[0]}; make one with "
                         f"pda train --plant {plants[0]} --out map.pt")  # fmt: skip
    return net


def _configuration_dim(plant: Plant) -> int:
    if plant.state_dim % 2 or plant.actuated != slice(plant.state_dim // 2, plant.state_dim):
        raise ValueError(
            f"{type(plant).__name__} is not a mechanical plant with state (θ, θ̇) and torques on θ̈; "
            "the configuration-space map needs one"
        )
    return plant.state_dim // 2


@dataclass
class JointBabbling:
    """How to babble with a mechanical plant.

    Attributes:
        period: ``T``, seconds each torque is held (the speeds are sensed after it).
        torque: torques are drawn from ``centre + [−torque, torque]ᵐ``, N m (or control units).
        substeps: integration steps per period.
        centre: ``(m,)`` the middle of the controls' ranges (empty: 0); only the differences of the
            torques are learnt from, so it keeps one-sided ranges in reach.
    """

    period: float = 0.01
    torque: float = 20.0
    substeps: int = 2
    centre: tuple[float, ...] = ()

    def __post_init__(self):
        if not (0 < self.period < math.inf and 0 < self.torque < math.inf):
            raise ValueError(f"period and torque must be positive and finite, got {self.period}, {self.torque}")
        if not all(math.isfinite(c) for c in self.centre):
            raise ValueError(f"the controls' centre must be finite, got {self.centre}")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise ValueError(f"substeps must be a positive integer, got {self.substeps}")


def babble_pairs(
    plant: Plant, samples: int, generator: torch.Generator, *, batch: int = 4096,
    how: JointBabbling | None = None, dtype: torch.dtype = torch.float64,
) -> Iterator[tuple[Tensor, Tensor, Tensor]]:  # fmt: skip
    """Yield batches ``(θ (b, n), Δu (b, m), Δa (b, n))``, ``samples`` in all (module docstring).

    Configurations are uniform over the plant's configuration box; all draws come from ``generator``.
    """
    if not (isinstance(samples, int) and samples > 0 and isinstance(batch, int) and batch > 0):
        raise ValueError(f"samples and batch must be positive integers, got {samples} and {batch}")
    how = how or JointBabbling()
    n = _configuration_dim(plant)
    low, high = plant.low[:n].to(dtype), plant.high[:n].to(dtype)
    dt = how.period / how.substeps
    done = 0
    while done < samples:
        b = min(batch, samples - done)
        theta = low + (high - low) * torch.rand(b, n, generator=generator, dtype=dtype)
        u = how.torque * (2 * torch.rand(2, b, plant.control_dim, generator=generator, dtype=dtype) - 1)
        if how.centre:
            u = u + torch.tensor(how.centre, dtype=dtype)
        start = torch.cat([theta, torch.zeros_like(theta)], 1).repeat(2, 1)  # both tries from rest
        moved = start
        for s in range(how.substeps):
            moved = plant.step(s * dt, moved, u.reshape(2 * b, -1), dt)
        a = ((moved[:, n:] - start[:, n:]) / how.period).reshape(2, b, n)  # a = (θ̇_k − θ̇_{k−1}) / T
        done += b
        yield theta, u[0] - u[1], a[0] - a[1]


@torch.no_grad()
def train_joint_map(
    net: PDAController, plant: Plant, samples: int, generator: torch.Generator, *, batch: int = 4096,
    how: JointBabbling | None = None, ridge: float = 0.03, progress: bool = False, curve_points: int = 12,
) -> TrainStats:  # fmt: skip
    """Babble ``samples`` torque pairs and fit the commands of ``net`` (its control layer is replaced).

    Args:
        net: the joint-space network (:func:`joint_network`) whose commands are fitted.
        plant: the mechanical plant that babbles.
        samples: how many torque pairs, in all.
        generator: the only source of randomness.
        batch: torque pairs per babbling step.
        how: the babbling settings (default :class:`JointBabbling`).
        ridge: of the least-squares fit (:meth:`pda.least_squares.CommandFit.commands`).
        progress: show a progress bar.
        curve_points: how many times (spread evenly in log samples) the learning curve is taken.

    Returns the training statistics; the learning curve holds the mean interior cosine to
    ``M(θ_a) ê_ab``.
    """
    n = _configuration_dim(plant)
    if net.dim != n or net.control.commands.shape[1] != plant.control_dim:
        raise ValueError(
            f"the network senses {net.dim} coordinates and drives {net.control.commands.shape[1]} controls; "
            f"the plant has {n} joints and {plant.control_dim} controls"
        )
    graph = net.geometry.graph
    fit = CommandFit(graph, plant.control_dim)
    ideal, interior = ideal_joint_commands(net, plant), ~border_mask(net)
    dtype = net.retina.centres.dtype
    marks = {min(samples, math.ceil(samples ** (i / max(curve_points - 1, 1)))) for i in range(curve_points)}
    curve, seen, t0 = [], 0, time.perf_counter()
    bar = tqdm(total=samples, unit="sample", unit_scale=True, desc="babbling", disable=not progress)
    for theta, du, da in babble_pairs(plant, samples, generator, batch=batch, how=how, dtype=dtype):
        nodes = net.support_nodes(theta)
        size = da.norm(dim=1, keepdim=True)  # every sample counts once: (â, Δu / ‖Δa‖), with Δu / ‖Δa‖ ≈ M â
        fit.learn(nodes, net.gate(theta).gather(1, nodes), da / size, du / size)
        before, seen = seen, seen + len(theta)
        if any(before < mark <= seen for mark in marks):
            cos = float(cosines(fit.commands(ridge), ideal)[interior].mean())
            curve.append((seen, cos))
            bar.set_postfix(cos=f"{cos:.4f}")
        bar.update(len(theta))
    bar.close()
    net.control = ControlLayer(fit.commands(ridge).to(dtype), fit.edge_mass().to(dtype))
    seconds = time.perf_counter() - t0
    return TrainStats(seen, seconds, seen / seconds, curve)


def ideal_joint_commands(net: PDAController, plant: Plant) -> Tensor:
    """``(E, m)`` the ideal command ``M(θ_a) ê_ab`` of every connection: the plant's inverse at rest
    at the tail node for the unit acceleration along it, less its inverse for none."""
    g = net.geometry.graph
    tail = g.positions[g.source].to(torch.float64)
    rest = torch.cat([tail, torch.zeros_like(tail)], 1)
    e = g.directions().to(torch.float64)
    zero = torch.zeros_like(e)
    return plant.inverse(rest, torch.cat([zero, e], 1)) - plant.inverse(rest, torch.cat([zero, zero], 1))


def map_error(net: PDAController, plant: Plant, generator: torch.Generator, samples: int = 4096) -> dict:
    """The whole map against ``M(θ) a``: relative error ``‖Φ(θ, a) − M(θ) a‖ / ‖M(θ) a‖`` and the
    cosine between the two, at random interior configurations (``BORDER`` nodes from the lattice's
    edge) and random unit accelerations; mean and 95th percentile of the error, mean and 5th
    percentile of the cosine."""
    n, r = net.dim, net.retina
    dtype = r.centres.dtype
    margin = BORDER * r.spacing
    theta = r.low + margin + (r.high - r.low - 2 * margin) * torch.rand(samples, n, generator=generator, dtype=dtype)
    a = torch.randn(samples, n, generator=generator, dtype=dtype)
    a = a / a.norm(dim=1, keepdim=True)
    phi = net.direction_command(theta, a).to(torch.float64)
    zero = torch.zeros_like(theta)
    rest = torch.cat([theta, zero], 1).to(torch.float64)
    ideal = plant.inverse(rest, torch.cat([zero, a], 1).double()) - plant.inverse(
        rest, torch.cat([zero, zero], 1).double()
    )
    error = (phi - ideal).norm(dim=1) / ideal.norm(dim=1)
    cos = (phi * ideal).sum(1) / (phi.norm(dim=1) * ideal.norm(dim=1)).clamp_min(1e-300)
    return {
        "samples": samples,
        "relative_error_mean": float(error.mean()),
        "relative_error_p95": float(error.quantile(0.95)),
        "cos_mean": float(cos.mean()),
        "cos_p5": float(cos.quantile(0.05)),
    }


def joint_report(net: PDAController, plant: Plant, stats: TrainStats, generator: torch.Generator) -> dict:
    """The quality of a trained map: per-connection cosine and gain against ``M(θ_a) ê_ab``
    (interior and border apart), and the whole map's error (:func:`map_error`)."""
    return {
        "quality": quality(net, ideal_joint_commands(net, plant), border_mask(net)),
        "map_error": map_error(net, plant, generator),
        "curve": [{"samples": n, "cos_mean": c} for n, c in stats.curve],
    }


def plot_joint_training(net: PDAController, plant: Plant, report: dict) -> Figure:
    """The trained map: the angle between learnt and ideal commands per node on the slice ``θ₁ = 0``
    (upper-arm against forearm elevation), and the learning curve."""
    from matplotlib.figure import Figure

    g, r = net.geometry.graph, net.retina
    ideal = ideal_joint_commands(net, plant)
    angle = torch.rad2deg(torch.acos(cosines(net.control.commands, ideal).clamp(-1, 1)))
    per_node = torch.zeros(g.num_nodes, dtype=torch.float64).index_add_(0, g.source, angle)
    per_node = per_node / torch.bincount(g.source, minlength=g.num_nodes).clamp_min(1)
    size, dim = r.size, net.dim
    fig = Figure(figsize=(12, 4.8), layout="constrained")
    ax, ax2 = fig.subplots(1, 2)
    if dim == 3:
        middle = int(net.retina.nearest(torch.zeros(1, dim, dtype=r.centres.dtype))[0]) // size**2
        image = per_node.reshape(size, size, size)[middle].numpy()  # [θ₂, θ₃] at the θ₁ nearest to 0
        title = f"mean angle to M(θ) ê per node at θ₁ = {float(g.positions[middle * size**2, 0]):.2f} rad"
    else:
        image, title = per_node.reshape((size,) * dim + (1,) * (2 - dim)).numpy(), "mean angle to M(θ) ê per node"
    names = plant.joint_names if plant.joint_names is not None else ("base", "upper-arm elevation", "forearm elevation")
    x, y = (1, 2) if dim == 3 else (0, 1)
    im = ax.imshow(image.T, origin="lower", extent=(r.low, r.high, r.low, r.high), cmap="magma_r", vmin=0,
                   aspect="auto")  # fmt: skip
    sub = "₁₂₃"
    ax.set(xlabel=f"θ{sub[x]}, {names[x]} (rad)", ylabel=f"θ{sub[y]}, {names[y]} (rad)" if dim > 1 else "", title=title)
    if dim == 1:  # a single row of nodes: no second joint on the y axis
        ax.set_yticks([])
    fig.colorbar(im, ax=ax, label="mean angle to M(θ) ê (deg)")
    n = [c["samples"] for c in report["curve"]]
    cos = [1 - c["cos_mean"] for c in report["curve"]]
    ax2.loglog(n, cos, "o-", ms=3)
    ax2.axhline(0.01, color="0.5", ls=":", label="cos = 0.99")
    ax2.set(xlabel="babbling samples (torque pairs)", ylabel="1 − mean interior cosine (dimensionless)",
            title="learning curve")  # fmt: skip
    ax2.legend()
    q = report["quality"]["interior"]
    error = 100 * report["map_error"]["relative_error_mean"]
    fig.suptitle(
        f"{report['plant']}: {size}{SUPERSCRIPTS[dim]} lattice, {report['samples']:,} samples; "
        f"interior cos {q['cos_mean']:.4f} "
        f"(5th pct {q['cos_p5']:.4f}), map error {error:.1f}%"
    )
    return fig
