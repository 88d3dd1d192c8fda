"""The local pathway: one control step on the few nodes around the plant (1997 paper §5.1).

A plant's ``3ⁿ``-pixel code reaches only the ``k`` nodes whose filters read those pixels (its
*support*), and only the ``S = k D`` interneurons leaving them can fire. So a control step needs
the occupancy on ``k`` nodes, not ``K``; the map ``φ = s A⁻¹`` from the planner's dense inverse
(:class:`pda.solvers.DenseInverse`) with the right-hand side ``s`` on the plant's and the goal's
support; and the firing, readout and commands of ``S`` interneurons, not ``E``.

What depends on the nearest pixel alone is tabled once (:class:`LocalTables`, rebuilt when the
filters or the graph change): the centres of the code's pixels, the filters' block on them and
the support. A step is then a few dozen tensor operations for a batch of any size, which is what
a real-time loop of one plant needs. The commands equal the full pathway's
(:meth:`pda.PDAController.plan_command`, :meth:`~pda.PDAController.direction_command`) to rounding.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import torch
from torch import Tensor

from pda.planner import Occupancies
from pda.solvers import DenseInverse, Factorisation
from pda.status import Status

if TYPE_CHECKING:
    from pda.controller import PDAController


class Code(NamedTuple):
    """Point objects seen through the retina and the geometry layer, on their support.

    Attributes:
        pixel: ``(B,)`` the nearest pixel of every object.
        nodes: ``(B, k)`` the support nodes (:meth:`pda.PDAController.support_nodes`).
        occupancy: ``(B, k)`` the nodes' occupancy (zero on the nodes that only fill the row).
    """

    pixel: Tensor
    nodes: Tensor
    occupancy: Tensor


@dataclass(frozen=True, eq=False)
class Prepared:
    """A goal and obstacles prepared once for many control steps (:meth:`pda.PDAController.prepare`).

    Attributes:
        images: the obstacle images ``(1, H, W)`` they were prepared from (None: no obstacles).
        clearance: the safety margin in pixels the planner keeps from them.
        solid: ``(K,)`` the nodes the obstacles themselves block (where no plant or goal may be).
        factorisation: the planner's factorisation of the nodes blocked with the clearance.
        unblocked: no node is blocked.
        goal: the goal's code, one row (None: no goal).
    """

    images: Tensor | None
    clearance: int
    solid: Tensor
    factorisation: Factorisation
    unblocked: bool
    goal: Code | None = None


@dataclass(frozen=True)
class LocalTables:
    """What the local pathway needs for a plant on each of the ``P`` pixels (``c = 3ⁿ`` code pixels).

    Attributes:
        centres: ``(P, c, n)`` centres of the code's pixels.
        near: ``(P, c)`` 1 for the code's pixels next to the nearest one, 0 for those shifted in at the border.
        filters: ``(P, k, c)`` the support nodes' filters on the code's pixels.
        support: ``(P, k)`` the support nodes (:meth:`pda.PDAController.support_nodes`).
        heads: ``(E + 1,)`` the head node of every interneuron's connection (0 for the padding ``E``).
        inverse_lengths: ``(E + 1,)`` ``1 / ℓ_ab`` (0 for the padding).
        directions: ``(E + 1, n)`` the unit vectors ``ê_ab`` (0 for the padding).
        basis: ``(E + 1, n)`` the readout's ``B_a ê_ab`` (0 for the padding).
        key: the filters' readers table and graph state the tables were built from.
    """

    centres: Tensor
    near: Tensor
    filters: Tensor
    support: Tensor
    heads: Tensor
    inverse_lengths: Tensor
    directions: Tensor
    basis: Tensor
    key: tuple

    @classmethod
    def of(cls, net: PDAController) -> LocalTables:
        """Build the tables of ``net`` (its pre-wired or learnt filters and graph)."""
        retina = net.retina
        pixels, values = retina.code(retina.centres)  # (P, c): a plant on each pixel's centre
        support = net.support_nodes(retina.centres)  # (P, k)
        readers, weights = net.geometry.readers()  # (P, D)
        filters = torch.zeros(*support.shape, pixels.shape[1], dtype=weights.dtype, device=weights.device)
        for rows in torch.arange(len(pixels), device=pixels.device).split(256):  # (rows, k, c, D) at a time
            match = readers[pixels[rows]][:, None] == support[rows][:, :, None, None]
            filters[rows] = (match * weights[pixels[rows]][:, None]).sum(-1)
        cells = net.interneurons
        graph = cells.graph
        return cls(
            centres=retina.centres[pixels],
            near=(values > 0).to(retina.centres.dtype),
            filters=filters,
            support=support,
            heads=torch.cat([graph.target, graph.target.new_zeros(1)]),
            inverse_lengths=_padded(cells.inverse_lengths),
            directions=_padded(cells.directions),
            basis=_padded(cells.basis()),
            key=_key(net),
        )


def _padded(per_edge: Tensor) -> Tensor:
    """``per_edge (E, …)`` with a row of zeros for the padding index ``E``."""
    return torch.cat([per_edge, per_edge.new_zeros(1, *per_edge.shape[1:])])


def _key(net: PDAController) -> tuple:
    """What the tables depend on: the filters' readers table (the same tensor while they stay) and the graph."""
    readout = net.interneurons.readout_matrix
    version = -1 if readout.is_inference() else readout._version  # an inference tensor has no version counter
    return id(net.geometry.readers()[0]), net.interneurons.graph.state(), id(readout), version


class LocalPathway:
    """The PDA network's two uses of ``Φ`` worked out on the local nodes (module docstring).

    Positions are not checked here: they must be finite and inside the retina's box (the
    network's public methods check them before they come here).

    Args:
        net: the network; its filters, graph, commands and planner are read at every call, and
            the tables are rebuilt when the filters or the graph change.
    """

    def __init__(self, net: PDAController):
        self.net = net
        self._tables: LocalTables | None = None

    @property
    def tables(self) -> LocalTables:
        """The tables of the network as it is now."""
        if self._tables is None or self._tables.key != _key(self.net):
            self._tables = LocalTables.of(self.net)
        return self._tables

    def code(self, positions: Tensor) -> Code:
        """The code of point objects at ``positions (B, n)`` on their support nodes."""
        r, t = self.net.retina, self.tables
        pixel = r.nearest(positions)
        distance = (t.centres.index_select(0, pixel) - positions[:, None, :]).norm(dim=-1)  # (B, c)
        rho = r.radius * r.spacing
        # x_k = min(1, ρ / ‖c_k − p‖)   (1997 paper §5.2), 0 beyond the nearest pixel's neighbours
        values = (rho / distance.clamp_min(rho)) * t.near.index_select(0, pixel)
        occupancy = torch.bmm(t.filters.index_select(0, pixel), values[:, :, None].to(t.filters.dtype))[
            :, :, 0
        ]  # o = F x
        return Code(pixel, t.support.index_select(0, pixel), occupancy)

    def plan_command(self, plant: Code, goal: Code, speed: Tensor, prepared: Prepared) -> tuple[Tensor, Tensor]:
        """``Φ(q, v)`` with the planner on: control ``(B, m)`` towards the goal at ``speed (B, 1)``, and
        the status ``(B,)`` (``OK`` or ``UNREACHABLE``), planned with the prepared dense inverse.

        The gate is the plant's whole occupancy, as :meth:`pda.PDAController.plan_command` gates.

        Raises:
            ValueError: a plant or goal occupies only blocked nodes.
        """
        edges, firing, reachable = self._firing(
            plant, goal, prepared, gate=plant.occupancy / plant.occupancy.sum(1, keepdim=True)
        )
        encoded = (
            (firing[:, :, None] * _at(self.tables.basis, edges)).sum(1).norm(dim=1, keepdim=True)
        )  # the readout's speed
        tiny = torch.finfo(firing.dtype).tiny
        scale = torch.where(encoded > 0, speed.to(firing.dtype) / encoded.clamp_min(tiny), 0.0)
        status = torch.where(reachable, Status.OK.code, Status.UNREACHABLE.code)
        return self._command(firing * scale, edges), status

    def direction_command(self, plant: Code, direction: Tensor) -> Tensor:
        """``Φ(q, v)`` with the planner off: control ``(B, m)`` for desired velocities ``direction (B, n)``."""
        edges = self.net.interneurons.leaving(plant.nodes)
        d = edges.shape[1] // plant.nodes.shape[1]
        # x_ab = g_a · [⟨v, ê_ab⟩]₊   (pda.interneurons)
        along = (_at(self.tables.directions, edges) * direction[:, None, :].to(plant.occupancy.dtype)).sum(2)
        gate = plant.occupancy / plant.occupancy.sum(1, keepdim=True)
        return self._command(gate.repeat_interleave(d, dim=1) * along.clamp_min(0), edges)

    def firing(self, plant: Code, goal: Code, prepared: Prepared) -> tuple[Tensor, Tensor]:
        """The firing of movements from ``plant`` to ``goal`` (Hebbian learning, 1997 paper §5.1): the
        local interneurons ``edges (B, S)`` (``E`` pads) and their ``firing (B, S)``, as the full
        planner's map and gate give them (:meth:`pda.PDAController.experience`): the gate is the
        plant's inflow ``s_plant``.

        Raises:
            ValueError: a plant or goal occupies only blocked nodes.
        """
        edges, firing, _ = self._firing(plant, goal, prepared)
        return edges, firing

    def _firing(
        self, plant: Code, goal: Code, prepared: Prepared, gate: Tensor | None = None
    ) -> tuple[Tensor, Tensor, Tensor]:
        """The local interneurons ``edges (B, S)``, their firing ``(B, S)`` along the prepared map from
        ``plant`` to ``goal``, gated by ``gate (B, k)`` (None: the plant's inflow), and whether each
        goal is reachable ``(B,)``.

        ``φ = s A⁻¹`` is the sum of the ``2k`` rows of the prepared dense inverse at the plant's and
        the goal's support, weighted by ``s`` (one fused gather-and-sum, ``2k K`` products per row
        instead of the ``K²`` of a dense product).
        """
        f = prepared.factorisation
        assert isinstance(f.solver, DenseInverse), "prepared by PDAController.prepare: a direct, dense planner"
        free = None if prepared.unblocked else (~f.blocked[plant.nodes], ~f.blocked[goal.nodes])
        labels = None if f.connected else (f.labels[plant.nodes], f.labels[goal.nodes])
        source, sink, reachable = Occupancies.of(plant.occupancy, goal.occupancy).restricted(free, labels).normalised()
        inverse = f.solver.inverse
        inflow = torch.zeros_like(source) if self.net.planner.leak else source * reachable[:, None]
        # φ = Σ_i s_i A⁻¹_i over the support nodes i, s = s_plant − s_goal (sink is 0 when unreachable);
        # A⁻¹ is symmetric: its rows are its columns, whichever layout it has
        rows = inverse.T if inverse.T.is_contiguous() else inverse
        potential = torch.nn.functional.embedding_bag(
            torch.cat([plant.nodes, goal.nodes], 1), rows,
            per_sample_weights=torch.cat([inflow, -sink], 1).to(inverse.dtype), mode="sum",
        )  # fmt: skip
        edges = self.net.interneurons.leaving(plant.nodes)  # (B, S): D per support node
        d = edges.shape[1] // plant.nodes.shape[1]
        t = self.tables
        drop = potential.gather(1, plant.nodes).repeat_interleave(d, dim=1) - potential.gather(1, _at(t.heads, edges))
        gate = source if gate is None else gate
        # x_ab = g_a · [φ_a − φ_b]₊ / ℓ_ab   (pda.interneurons)
        firing = gate.repeat_interleave(d, dim=1) * drop.clamp_min(0) * _at(t.inverse_lengths, edges)
        return edges, firing, reachable

    def _command(self, firing: Tensor, edges: Tensor) -> Tensor:
        """``u = Σ_e x_e c_e (B, m)`` over the local interneurons (``pda.control``); ``x`` is 0 at the padding."""
        commands = self.net.control.commands
        picked = _at(commands, edges.clamp_max(commands.shape[0] - 1))  # (B, S, m)
        return (firing[:, :, None].to(commands.dtype) * picked).sum(1)


def _at(table: Tensor, index: Tensor) -> Tensor:
    """``table (N, …)`` at ``index (B, S)``: ``(B, S, …)`` (``index_select``, faster than indexing)."""
    return table.index_select(0, index.reshape(-1)).view(*index.shape, *table.shape[1:])
