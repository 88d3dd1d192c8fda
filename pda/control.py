"""The control layer: one command per interneuron, summed by the control neurons (SPEC §4).

Each interneuron ``e`` stores a command ``c_e ∈ Rᵐ`` (its weights onto the ``m`` control
neurons); the control neurons emit::

    u = Σ_e x_e c_e

The commands are buffers ``(E, m)``, one row per interneuron, so that a Hebbian step on a batch
of firing patterns ``x (B, E)`` and commands ``u (B, m)`` is one broadcast update of the whole
table; they are not optimiser parameters.
"""

from __future__ import annotations

from torch import Tensor, nn

from pda.graph import LateralGraph


class ControlLayer(nn.Module):
    """Commands ``(E, m)`` of ``E`` interneurons onto ``m`` control neurons."""

    commands: Tensor

    def __init__(self, commands: Tensor):
        super().__init__()
        if commands.ndim != 2 or not commands.is_floating_point():
            raise ValueError(f"commands must be a floating tensor of shape (E, m), got {tuple(commands.shape)}")
        self.register_buffer("commands", commands.clone())

    @classmethod
    def prewired(cls, graph: LateralGraph, gain: float = 1.0) -> ControlLayer:
        """Ideal commands for the plant ``q̇ = u``: ``c_ab = gain · ê_ab``, along each connection."""
        return cls(gain * graph.directions())

    def forward(self, firing: Tensor, edges: Tensor | None = None) -> Tensor:
        """Control ``(B, m)`` from interneuron firing.

        Args:
            firing: ``(B, E)``, or ``(B, S)`` at the interneurons ``edges``.
            edges: ``(B, S)`` interneuron indices (``E`` pads), or None for all ``E``.
        """
        e = self.commands.shape[0]
        firing = firing.to(self.commands.dtype)
        if edges is None:
            if firing.ndim != 2 or firing.shape[1] != e:
                raise ValueError(f"firing must have shape (batch, {e}), got {tuple(firing.shape)}")
            return firing @ self.commands
        if edges.shape != firing.shape or firing.ndim != 2:
            raise ValueError(f"firing {tuple(firing.shape)} and edges {tuple(edges.shape)} must be the same (B, S)")
        # u = Σ_e x_e c_e over the local interneurons; the padding index E has no command
        return (firing[:, None, :] @ LateralGraph.padded(self.commands)[edges])[:, 0]

    def extra_repr(self) -> str:
        return f"interneurons={self.commands.shape[0]}, controls={self.commands.shape[1]}"
