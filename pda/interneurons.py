"""Interneurons: two per lateral connection, one per direction (SPEC §4; 000 §5.1).

The interneuron of the directed connection ``a → b`` fires with the flow along it, as a
directional derivative of the activity map, and only near the plant (gated by the plant's
occupancy ``g_a`` of its tail node)::

    x_ab = g_a · [φ_a − φ_b]₊ / ℓ_ab                   (planner on)
    x_ab = g_a · [⟨v, ê_ab⟩]₊                          (planner off: preset from a direction v)

where ``ê_ab`` is the unit vector and ``ℓ_ab`` the length of the connection. The two modes agree
when ``v = −∇φ``. The *readout* ``r(x) = Σ_ab x_ab B_a ê_ab`` with
``B_a = (½ Σ_{a→b} ê_ab ê_abᵀ)⁻¹`` recovers ``v`` from a preset pattern at every node whose
connections come in opposite pairs; it measures the speed a planned pattern encodes.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from pda import _checks
from pda.graph import LateralGraph


class Interneurons(nn.Module):
    """The interneuron layer of a lateral graph (``E`` interneurons, one per directed edge).

    Buffers: ``readout_matrix (K, d, d)``, the per-node ``B_a`` (a pseudo-inverse where a node's
    connections do not span the space).
    """

    readout_matrix: Tensor

    def __init__(self, graph: LateralGraph):
        super().__init__()
        self.graph = graph
        e = graph.directions()
        outer = 0.5 * e[:, :, None] * e[:, None, :]
        moments = torch.zeros(graph.num_nodes, graph.dim, graph.dim, dtype=e.dtype).index_add_(0, graph.source, outer)
        self.register_buffer("readout_matrix", torch.linalg.pinv(moments.double()).to(e.dtype))

    @property
    def num_interneurons(self) -> int:
        """``E``, one interneuron per directed edge."""
        return self.graph.num_edges

    def from_potential(self, potential: Tensor, gate: Tensor) -> Tensor:
        """Firing ``(B, E)`` driven by an activity map ``potential (B, K)``, gated by ``gate (B, K)``."""
        g = self.graph
        # x_ab = g_a · [φ_a − φ_b]₊ / ℓ_ab
        return g.tail(gate) * g.difference(potential).clamp_min(0) / g.lengths()

    def from_direction(self, direction: Tensor, gate: Tensor) -> Tensor:
        """Firing ``(B, E)`` preset from a desired direction ``(B, d)`` (planner off)."""
        _checks.as_batch("direction", direction, self.graph.dim)
        # x_ab = g_a · [⟨v, ê_ab⟩]₊
        along = (direction.to(gate.dtype) @ self.graph.directions().T).clamp_min(0)
        return self.graph.tail(gate) * along

    def readout(self, firing: Tensor) -> Tensor:
        """The direction ``(B, d)`` a firing pattern ``(B, E)`` encodes: ``Σ x_ab B_a ê_ab``."""
        g = self.graph
        basis = (self.readout_matrix[g.source] @ g.directions()[:, :, None])[:, :, 0]  # (E, d)
        return firing @ basis

    def extra_repr(self) -> str:
        return f"interneurons={self.num_interneurons}"
