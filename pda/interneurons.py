"""Interneurons: two per lateral connection, one per direction (1997 paper §5.1).

The interneuron of the directed connection ``a → b`` fires with the flow along it, as a
directional derivative of the activity map, and only near the plant (gated by the plant's
occupancy ``g_a`` of its tail node)::

    x_ab = g_a · [φ_a − φ_b]₊ / ℓ_ab                   (planner on)
    x_ab = g_a · [⟨v, ê_ab⟩]₊                          (planner off: preset from a direction v)

where ``ê_ab`` is the unit vector and ``ℓ_ab`` the length of the connection. The papers make the
firing proportional to the flow ``φ_a − φ_b`` and call it "an approximation of the directional
derivative"; dividing by ``ℓ_ab`` makes it that derivative, so that the √2-longer diagonals of
the 8-neighbour grid do not fire more and bias the direction. Only the
interneurons of gated nodes can fire, so every method also works on a *local* set of
interneurons ``edges (B, S)`` (see :meth:`Interneurons.local`; index ``E`` pads): the same
values at ``S ≪ E`` entries, the fast path the controller uses. The two modes agree
when ``v = −∇φ``. The *readout* ``r(x) = Σ_ab x_ab B_a ê_ab`` with
``B_a = (½ Σ_{a→b} ê_ab ê_abᵀ)⁻¹`` recovers ``v`` from a preset pattern at every node whose
connections come in opposite pairs; it measures the speed a planned pattern encodes.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from pda import checks
from pda.graph import LateralGraph


class Interneurons(nn.Module):
    """The interneuron layer of a lateral graph (``E`` interneurons, one per directed edge).

    Buffers: ``readout_matrix (K, d, d)``, the per-node ``B_a`` (a pseudo-inverse where a node's
    connections do not span the space); ``directions (E, d)`` and ``inverse_lengths (E,)`` of the
    connections (derived from the graph, not saved).

    Example:
        On a chain of three nodes with the plant on the middle one, the direction ``(1, 0)`` fires
        the interneuron of the connection 1 → 2 alone, and the readout gives the direction back.

        >>> import torch
        >>> from pda import LateralGraph
        >>> chain = LateralGraph(torch.tensor([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]), torch.tensor([[0, 1], [1, 2]]))
        >>> cells = Interneurons(chain)
        >>> firing = cells.from_direction(torch.tensor([[1.0, 0.0]]), gate=torch.tensor([[0.0, 1.0, 0.0]]))
        >>> firing, cells.readout(firing)
        (tensor([[0., 1., 0., 0.]]), tensor([[1., 0.]]))
    """

    readout_matrix: Tensor
    directions: Tensor
    lengths: Tensor
    inverse_lengths: Tensor

    def __init__(self, graph: LateralGraph):
        super().__init__()
        self.graph = graph
        e = graph.directions()
        outer = 0.5 * e[:, :, None] * e[:, None, :]
        moments = torch.zeros(graph.num_nodes, graph.dim, graph.dim, dtype=e.dtype).index_add_(0, graph.source, outer)
        self.register_buffer("readout_matrix", torch.linalg.pinv(moments.double()).to(e.dtype))
        self.register_buffer("directions", e, persistent=False)
        self.register_buffer("lengths", graph.lengths(), persistent=False)
        self.register_buffer("inverse_lengths", 1 / self.lengths, persistent=False)
        self.register_load_state_dict_post_hook(Interneurons._rederive)

    @staticmethod
    def _rederive(module: Interneurons, incompatible_keys) -> None:
        """After ``load_state_dict`` the graph may have new positions: derive the connections' geometry again."""
        module.directions, module.lengths = module.graph.directions(), module.graph.lengths()
        module.inverse_lengths = 1 / module.lengths

    @property
    def num_interneurons(self) -> int:
        """``E``, one interneuron per directed edge."""
        return self.graph.num_edges

    def local(self, gate: Tensor) -> Tensor:
        """``(B, S)`` the interneurons leaving the nodes where ``gate (B, K)`` is positive, padded with ``E``."""
        count = max(1, int((gate > 0).sum(1).max()))
        nodes = gate.topk(count, dim=1).indices  # rows with fewer gated nodes pick gate-0 nodes: they stay silent
        return self.leaving(nodes)

    def leaving(self, nodes: Tensor) -> Tensor:
        """``(B, S)`` the interneurons leaving distinct ``nodes (B, k)`` (``S = k D``), padded with ``E``."""
        return self.graph.out_edges.index_select(0, nodes.reshape(-1)).reshape(nodes.shape[0], -1)

    def from_potential(self, potential: Tensor, gate: Tensor, edges: Tensor | None = None) -> Tensor:
        """Firing driven by an activity map ``potential (B, K)``, gated by ``gate (B, K)``.

        Returns ``(B, E)``, or ``(B, S)`` at the interneurons ``edges (B, S)``.
        """
        g = self.graph
        if edges is None:
            # x_ab = g_a · [φ_a − φ_b]₊ / ℓ_ab
            return g.tail(gate) * g.difference(potential).clamp_min(0) / self.lengths
        a, b = g.at_edges(g.source, edges), g.at_edges(g.target, edges)  # padding: a = b = 0, no flow
        drop = (potential.gather(1, a) - potential.gather(1, b)).clamp_min(0)
        return gate.gather(1, a) * drop * g.at_edges(self.inverse_lengths, edges)  # the padding gets 0

    def from_direction(self, direction: Tensor, gate: Tensor, edges: Tensor | None = None) -> Tensor:
        """Firing preset from a desired direction ``(B, d)`` (planner off); ``(B, E)`` or ``(B, S)``."""
        checks.as_batch("direction", direction, self.graph.dim)
        g, direction = self.graph, direction.to(gate.dtype)
        if edges is None:
            # x_ab = g_a · [⟨v, ê_ab⟩]₊
            return g.tail(gate) * (direction @ self.directions.T).clamp_min(0)
        along = (g.at_edges(self.directions, edges) @ direction[:, :, None])[:, :, 0].clamp_min(0)
        return gate.gather(1, g.at_edges(g.source, edges)) * along

    def readout(self, firing: Tensor, edges: Tensor | None = None) -> Tensor:
        """The direction ``(B, d)`` a firing pattern encodes: ``Σ x_ab B_a ê_ab``.

        Args:
            firing: ``(B, E)``, or ``(B, S)`` at the interneurons ``edges (B, S)``.
            edges: local interneuron indices, or None for all.
        """
        g, basis = self.graph, self.basis()
        if edges is None:
            return firing @ basis
        return (firing[:, None, :] @ g.at_edges(basis, edges))[:, 0]

    def basis(self) -> Tensor:
        """``(E, d)`` what each interneuron adds to the readout per unit of firing: ``B_a ê_ab``."""
        return (self.readout_matrix[self.graph.source] @ self.directions[:, :, None])[:, :, 0]

    def extra_repr(self) -> str:
        """The sizes shown in the module's ``repr``."""
        return f"interneurons={self.num_interneurons}"
