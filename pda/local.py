"""The local pathway: one control step on the few nodes around the plant (1997 paper §5.1).

A plant's ``3ⁿ``-pixel code reaches only the ``k`` nodes whose filters read those pixels (its
*support*), and only the ``S = k D`` interneurons leaving them can fire. So a control step needs
the occupancy on ``k`` nodes, not ``K``; the map ``φ = s A⁻¹`` from the planner's dense inverse
(:class:`pda.solvers.DenseInverse`) with the right-hand side ``s`` on the plant's and the goal's
support; and the firing, readout and commands of ``S`` interneurons, not ``E``.

What depends on the nearest pixel alone is tabled once (:class:`LocalTables`, rebuilt when the
filters or the graph change): the centres of the code's pixels, the filters' block on them and
the support. A step is then a few dozen array operations for a batch of any size, which is what
a real-time loop of one plant needs. The operations are written once for torch and numpy
(:mod:`pda.arrays`): a CPU batch of up to :data:`NUMPY_ROWS` rows where nothing needs gradients
runs in numpy, on views of the same tables, and comes back as tensors. The commands equal the full
pathway's (:meth:`pda.PDAController.plan_command`, :meth:`~pda.PDAController.direction_command`)
to rounding, in either library.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import torch
from torch import Tensor

from pda.arrays import Array, along, cast, clamp, namespace, numpy_fits, tiny
from pda.graph import versions
from pda.planner import Occupancies
from pda.solvers import DenseInverse, Factorisation
from pda.status import Status

if TYPE_CHECKING:
    from pda.controller import PDAController


#: a CPU batch of at most this many rows runs in numpy (:mod:`pda.arrays`), where nothing needs
#: gradients: on 2 cores, 1 thread, :meth:`pda.PDAController.steer` took 284 µs in numpy against
#: 651 µs in torch for one plant, 603 against 917 for 16, 940 against 1,131 for 32, the same for 48
#: and 2,918 against 1,968 for 64 (numpy gathers ``A⁻¹``'s rows where torch sums them in place)
NUMPY_ROWS = 32


class Code(NamedTuple):
    """Point objects seen through the retina and the geometry layer, on their support (tensors, or
    numpy arrays).

    Attributes:
        pixel: ``(B,)`` the nearest pixel of every object.
        nodes: ``(B, k)`` the support nodes (:meth:`pda.PDAController.support_nodes`).
        occupancy: ``(B, k)`` the nodes' occupancy (zero on the nodes that only fill the row).
    """

    pixel: Array
    nodes: Array
    occupancy: Array

    def numpy(self) -> Code:
        """The same code as numpy arrays (views of CPU tensors)."""
        return Code(*(x.numpy() for x in self))

    def rows(self, b: int) -> Code:
        """A one-row code repeated for ``b`` rows (views)."""
        if b == 1:
            return self
        xp = namespace(self.nodes)
        return Code(*(xp.broadcast_to(x, (b, *x.shape[1:])) for x in self))

    def head(self, b: int) -> Code:
        """The first ``b`` rows (views)."""
        return Code(*(x[:b] for x in self))

    def then(self, other: Code) -> Code:
        """This code's rows followed by ``other``'s (one library)."""
        xp = namespace(self.nodes)
        return Code(*(xp.concatenate([x, y]) for x, y in zip(self, other)))


class Planning(NamedTuple):
    """What a prepared goal gives a control step, in one library: the goal's code (None: no goal),
    the dense inverse ``A⁻¹ (K, K)`` with its rows contiguous (it is symmetric), the blocked nodes
    ``(K,)`` and their component labels ``(K,)``."""

    goal: Code | None
    rows: Array
    blocked: Array
    labels: Array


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

    @functools.cached_property
    def tensors(self) -> Planning:
        """What a control step needs, as tensors."""
        f = self.factorisation
        assert isinstance(f.solver, DenseInverse), "prepared by PDAController.prepare: a direct, dense planner"
        inverse = f.solver.inverse
        return Planning(self.goal, inverse.T if inverse.T.is_contiguous() else inverse, f.blocked, f.labels)

    @functools.cached_property
    def numpy_fits(self) -> bool:
        """Whether :attr:`tensors` can be numpy arrays (on the CPU, none needing gradients)."""
        t = self.tensors
        return numpy_fits(t.rows, t.blocked, t.labels, *(() if t.goal is None else t.goal))

    @functools.cached_property
    def arrays(self) -> Planning:
        """:attr:`tensors` as numpy arrays (views of CPU tensors)."""
        t = self.tensors
        return Planning(None if t.goal is None else t.goal.numpy(), t.rows.numpy(), t.blocked.numpy(), t.labels.numpy())


@dataclass(frozen=True)
class LocalTables:
    """What the local pathway needs for a plant on each of the ``P`` pixels (``c = 3ⁿ`` code pixels),
    tensors, or numpy arrays (:meth:`numpy`).

    Attributes:
        centres: ``(P, c, n)`` centres of the code's pixels.
        near: ``(P, c)`` 1 for the code's pixels next to the nearest one, 0 for those shifted in at the border.
        filters: ``(P, k, c)`` the support nodes' filters on the code's pixels.
        support: ``(P, k)`` the support nodes (:meth:`pda.PDAController.support_nodes`).
        edges: ``(P, S)`` the ``S = k D`` interneurons leaving the support, ``D`` per node (``E`` pads).
        commanded: ``(P, S)`` the same, with ``E − 1`` for the padding (a row of the commands; it
            never fires).
        heads: ``(P, S)`` the head node of every interneuron's connection (0 for the padding).
        inverse_lengths: ``(P, S)`` ``1 / ℓ_ab`` (0 for the padding).
        directions: ``(P, S, n)`` the unit vectors ``ê_ab`` (0 for the padding).
        basis: ``(P, S, n)`` the readout's ``B_a ê_ab`` (0 for the padding).
        key: the versions of the filters, the graph and the readout the tables were built from.
    """

    centres: Array
    near: Array
    filters: Array
    support: Array
    edges: Array
    commanded: Array
    heads: Array
    inverse_lengths: Array
    directions: Array
    basis: Array
    key: tuple

    @classmethod
    def of(cls, net: PDAController, key: tuple) -> LocalTables:
        """Build the tables of ``net`` (its pre-wired or learnt filters and graph) under ``key``."""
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
        edges = net.interneurons.leaving(support)  # (P, S)

        def at_edges(per_edge: Tensor) -> Tensor:  # (E, …) at the edges, 0 at the padding
            return torch.cat([per_edge, per_edge.new_zeros(1, *per_edge.shape[1:])])[edges]

        return cls(
            centres=retina.centres[pixels],
            near=(values > 0).to(retina.centres.dtype),
            filters=filters,
            support=support,
            edges=edges,
            commanded=edges.clamp_max(cells.num_interneurons - 1),
            heads=at_edges(graph.target),
            inverse_lengths=at_edges(cells.inverse_lengths),
            directions=at_edges(cells.directions),
            basis=at_edges(cells.basis()),
            key=key,
        )

    def tensors(self) -> tuple[Tensor, ...]:
        """The tables (tensors)."""
        return tuple(getattr(self, name) for name in _TABLES)

    def numpy(self) -> LocalTables:
        """The same tables as numpy arrays (views: CPU tensors that need no gradients)."""
        return LocalTables(**{name: getattr(self, name).numpy() for name in _TABLES}, key=self.key)


_TABLES = tuple(name for name in LocalTables.__dataclass_fields__ if name != "key")


class LocalPathway:
    """The PDA network's two uses of ``Φ`` worked out on the local nodes (module docstring).

    Positions are not checked here: they must be finite and inside the retina's box (the
    network's public methods check them before they come here). Every method takes and returns
    tensors; a small CPU batch is worked out in numpy in between.

    Args:
        net: the network; its filters, graph, commands and planner are read at every call, and
            the tables are rebuilt when the filters or the graph change.
    """

    def __init__(self, net: PDAController):
        self.net = net
        self._tables: LocalTables | None = None
        self._arrays: LocalTables | None = None  # the tables' numpy views, where they can have them

    def _key(self) -> tuple:
        """What the tables depend on: the filters, the graph and the readout (replaced or written in place;
        the network's parts may be replaced too)."""
        net = self.net
        cells = net.interneurons
        key = cells.graph.state() + versions(net.geometry.filters, cells.readout_matrix)
        # an inference tensor has no version counter to show it was written: then no key matches another
        return (object(),) if any(version == -1 for _, version in key) else key

    @property
    def commands(self) -> Tensor:
        """``(E, m)`` the control layer's commands, as they are now."""
        return self.net.control.commands

    @property
    def tables(self) -> LocalTables:
        """The tables of the network as it is now."""
        key = self._key()
        if self._tables is None or self._tables.key != key:
            self._tables = LocalTables.of(self.net, key)
            self._arrays = self._tables.numpy() if numpy_fits(*self._tables.tensors()) else None
        return self._tables

    def _library(self, *inputs: Tensor, prepared: Prepared | None = None) -> LocalTables:
        """The tables to work with on ``inputs`` (``(B, ·)`` tensors) and ``prepared``: their numpy views
        for a CPU batch of up to :data:`NUMPY_ROWS` rows where nothing needs gradients."""
        tables, arrays = self.tables, self._arrays
        if arrays is None or len(inputs[0]) > NUMPY_ROWS or (prepared is not None and not prepared.numpy_fits):
            return tables
        return arrays if numpy_fits(*inputs, self.commands) else tables

    def code(self, positions: Tensor) -> Code:
        """The code of point objects at ``positions (B, n)`` on their support nodes (tensors)."""
        return self._code(self.tables, positions)

    def _code(self, t: LocalTables, positions: Array) -> Code:
        """:meth:`code` with the tables ``t``, in their library (``positions`` in it)."""
        r, xp = self.net.retina, namespace(t.centres)
        pixel = r.nearest(positions)
        offset = t.centres[pixel] - positions[:, None, :]
        distance = xp.sqrt((offset * offset).sum(-1))  # (B, c)
        rho = r.radius * r.spacing
        # x_k = min(1, ρ / ‖c_k − p‖)   (1997 paper §5.2), 0 beyond the nearest pixel's neighbours
        values = (rho / clamp(distance, rho)) * t.near[pixel]
        occupancy = (t.filters[pixel] @ cast(values, t.filters.dtype)[:, :, None])[:, :, 0]  # o = F x
        return Code(pixel, t.support[pixel], occupancy)

    def steer(self, plant: Tensor, speed: Tensor, prepared: Prepared) -> tuple[Tensor, Tensor]:
        """``Φ(q, v)`` with the planner on towards the prepared goal: control ``(B, m)`` for plants at
        ``plant (B, n)`` at ``speed (B, 1)``, and the status ``(B,)`` (``OK`` or ``UNREACHABLE``)."""
        t = self._library(plant, speed, prepared=prepared)
        goal = _planning(t, prepared).goal
        assert goal is not None, "steer needs a prepared goal"
        u, status = self._plan_command(t, self._code(t, _in(t, plant)), goal.rows(len(plant)), _in(t, speed), prepared)
        return _out(u), _out(status)

    def displacement_command(self, plant: Tensor, velocity: Tensor, dt: float, prepared: Prepared) -> Tensor:
        """``Φ(q, q̇)`` (:meth:`pda.PDAController.displacement_command`): control ``(B, m)`` planned from
        plants at ``plant (B, n)`` to ``q + q̇ Δt`` (clipped to the box) for ``velocity (B, n)``, at the
        speed ``‖q̇‖``, with the prepared obstacles."""
        t, r = self._library(plant, velocity, prepared=prepared), self.net.retina
        x, v = _in(t, plant), _in(t, cast(velocity, plant.dtype))
        xp = namespace(x)
        goal = clamp(x + v * dt, r.low, r.high)
        u, _ = self._plan_command(t, self._code(t, x), self._code(t, goal), xp.sqrt((v * v).sum(1))[:, None], prepared)
        return _out(u)

    def control_step(
        self, plant: Tensor, speed: Tensor, prepared: Prepared, before: Tensor, dt: float, open_space: Prepared
    ) -> tuple[Tensor, Tensor, Tensor]:
        """:meth:`steer` at ``plant (B, n)`` and the experienced use of the movement ``before (B, n) → plant``
        seen over ``dt`` in the open space (``open_space``, :meth:`pda.PDAController.prepare` of nothing:
        ``prepared`` itself where that blocks nothing, else one connected component), as one batch of
        ``2B`` rows (:meth:`pda.PDAController.control_step`): the plant's code is the plant of the first
        ``B`` and the goal of the last ``B``. Returns the controls ``(B, m)``, the status ``(B,)`` and the
        experienced controls ``(B, m)``."""
        t = self._library(plant, speed, before, prepared=prepared)
        goal = _planning(t, prepared).goal
        assert goal is not None, "control_step needs a prepared goal"
        x, b, n = _in(t, plant), _in(t, cast(before, plant.dtype)), len(plant)
        xp = namespace(x)
        plants = self._code(t, xp.concatenate([x, b]))  # the plant now, then where it was
        moved = (x - b) / dt
        speeds = xp.concatenate([_in(t, speed), xp.sqrt((moved * moved).sum(1))[:, None]])
        opened = None if open_space.factorisation is prepared.factorisation else (open_space, n)
        u, status = self._plan_command(t, plants, goal.rows(n).then(plants.head(n)), speeds, prepared, opened)
        return _out(u[:n]), _out(status[:n]), _out(u[n:])

    def _plan_command(
        self, t: LocalTables, plant: Code, goal: Code, speed: Array, prepared: Prepared,
        opened: tuple[Prepared, int] | None = None,
    ) -> tuple[Array, Array]:  # fmt: skip
        """:meth:`steer` and :meth:`displacement_command` on codes, in the tables' library (``opened``:
        as :meth:`_firing`).

        The gate is the plant's whole occupancy, as :meth:`pda.PDAController.plan_command` gates.

        Raises:
            ValueError: a plant or goal occupies only blocked nodes.
        """
        xp = namespace(t.centres)
        occupancy = plant.occupancy
        gate = occupancy / occupancy.sum(1)[:, None]
        firing, reachable = self._firing(t, plant, goal, prepared, gate=gate, opened=opened)
        readout = (firing[:, None, :] @ t.basis[plant.pixel])[:, 0]
        encoded = xp.sqrt((readout * readout).sum(1))[:, None]  # the readout's speed
        fires = encoded > 0  # where nothing fires the command is 0 (and no speed / tiny overflows)
        encoded = clamp(xp.where(fires, encoded, 1.0), tiny(firing.dtype))
        scale = xp.where(fires, cast(speed, firing.dtype) / encoded, 0.0)
        status = xp.where(reachable, Status.OK.code, Status.UNREACHABLE.code)
        return self._command(t, plant.pixel, firing * scale), status

    def direction_command(self, plant: Tensor, direction: Tensor) -> Tensor:
        """``Φ(q, v)`` with the planner off: control ``(B, m)`` for plants at ``plant (B, n)`` and
        desired velocities ``direction (B, n)``."""
        t = self._library(plant, direction)
        code, direction = self._code(t, _in(t, plant)), _in(t, direction)
        b, k = code.nodes.shape
        # x_ab = g_a · [⟨v, ê_ab⟩]₊   (pda.interneurons)
        along_v = (t.directions[code.pixel] @ cast(direction, code.occupancy.dtype)[:, :, None])[:, :, 0]
        gate = code.occupancy / code.occupancy.sum(1)[:, None]
        firing = gate[:, :, None] * clamp(along_v.reshape(b, k, -1), 0)
        return _out(self._command(t, code.pixel, firing.reshape(b, -1)))

    def firing(self, plant: Tensor, goal: Tensor, prepared: Prepared) -> tuple[Tensor, Tensor]:
        """The firing of movements from ``plant`` to ``goal`` (``(B, n)`` positions; Hebbian learning,
        1997 paper §5.1): the local interneurons ``edges (B, S)`` (``E`` pads) and their ``firing (B, S)``,
        as the full planner's map and gate give them (:meth:`pda.PDAController.experience`): the gate
        is the plant's inflow ``s_plant``.

        Raises:
            ValueError: a plant or goal occupies only blocked nodes.
        """
        t = self._library(plant, goal, prepared=prepared)
        code = self._code(t, _in(t, plant))
        firing, _ = self._firing(t, code, self._code(t, _in(t, goal)), prepared)
        return _out(t.edges[code.pixel]), _out(firing)

    def _firing(
        self, t: LocalTables, plant: Code, goal: Code, prepared: Prepared, gate: Array | None = None,
        opened: tuple[Prepared, int] | None = None,
    ) -> tuple[Array, Array]:  # fmt: skip
        """The firing ``(B, S)`` of the local interneurons (:attr:`LocalTables.edges`) along the prepared
        map from ``plant`` to ``goal``, gated by ``gate (B, k)`` (None: the plant's inflow), and whether
        each goal is reachable ``(B,)``. ``opened = (open_space, r)``: the last ``r`` rows plan in the
        open space instead, one connected component (:meth:`control_step`'s experienced use, where
        ``prepared`` has obstacles).

        ``φ = s A⁻¹`` is the sum of the ``2k`` rows of the prepared dense inverse at the plant's and
        the goal's support, weighted by ``s`` (in torch one fused gather-and-sum, ``2k K`` products per
        row instead of the ``K²`` of a dense product).
        """
        xp, p = namespace(t.centres), _planning(t, prepared)
        free = None if prepared.unblocked else (~p.blocked[plant.nodes], ~p.blocked[goal.nodes])
        labels = None if prepared.factorisation.connected else (p.labels[plant.nodes], p.labels[goal.nodes])
        if opened is not None:  # the open space's rows: nothing blocked, one component
            for mask in (free or ()) + (labels or ()):
                mask[-opened[1] :] = 1  # True, or the one label 1
        source, sink, reachable = Occupancies.of(plant.occupancy, goal.occupancy).restricted(free, labels).normalised()
        inflow = xp.zeros_like(source) if self.net.planner.leak else source * reachable[:, None]
        # φ = Σ_i s_i A⁻¹_i over the support nodes i, s = s_plant − s_goal (sink is 0 when unreachable);
        # A⁻¹ is symmetric: its rows are its columns, whichever layout it has
        nodes = xp.concatenate([plant.nodes, goal.nodes], 1)
        weights = cast(xp.concatenate([inflow, -sink], 1), p.rows.dtype)
        if opened is None:
            potential = _potential(nodes, weights, p.rows)
        else:
            cut, rows = len(nodes) - opened[1], _planning(t, opened[0]).rows
            first, last = _potential(nodes[:cut], weights[:cut], p.rows), _potential(nodes[cut:], weights[cut:], rows)
            potential = xp.concatenate([first, last])
        b, k = plant.nodes.shape
        heads = along(potential, t.heads[plant.pixel]).reshape(b, k, -1)  # φ_b, D per support node
        gate = source if gate is None else gate
        # x_ab = g_a · [φ_a − φ_b]₊ / ℓ_ab   (pda.interneurons)
        drop = along(potential, plant.nodes)[:, :, None] - heads
        firing = (gate[:, :, None] * clamp(drop, 0)).reshape(b, -1) * t.inverse_lengths[plant.pixel]
        return firing, reachable

    def _command(self, t: LocalTables, pixel: Array, firing: Array) -> Array:
        """``u = Σ_e x_e c_e (B, m)`` over the local interneurons of plants on ``pixel (B,)``
        (``pda.control``); ``x`` is 0 at the padding."""
        commands = _in_library(firing, self.commands)
        picked = commands[t.commanded[pixel]]  # (B, S, m)
        return (cast(firing, commands.dtype)[:, None, :] @ picked)[:, 0]


def _potential(nodes: Array, weights: Array, rows: Array) -> Array:
    """``φ (B, K)``: the sums of the rows ``rows (K, K)`` at ``nodes (B, j)`` weighted by ``weights (B, j)``."""
    if isinstance(rows, Tensor):
        return torch.nn.functional.embedding_bag(nodes, rows, per_sample_weights=weights, mode="sum")
    return (weights[:, None, :] @ rows[nodes])[:, 0]


def _planning(t: LocalTables, prepared: Prepared) -> Planning:
    """What ``prepared`` gives a control step, in the library of the tables ``t``."""
    return prepared.tensors if isinstance(t.centres, Tensor) else prepared.arrays


def _in(t: LocalTables, x: Tensor) -> Array:
    """``x`` in the library of the tables ``t``."""
    return _in_library(t.centres, x)


def _in_library(like: Array, x: Tensor) -> Array:
    """``x`` in the library of ``like`` (a numpy view of a CPU tensor)."""
    return x if isinstance(like, Tensor) else x.numpy()


def _out(x: Array) -> Tensor:
    """``x`` as a tensor (a numpy array wrapped without a copy)."""
    return torch.from_numpy(np.ascontiguousarray(x)) if isinstance(x, np.ndarray) else x
