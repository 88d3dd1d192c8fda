"""The control layer: one command per interneuron, summed by the control neurons.

Each interneuron ``e`` stores a command ``c_e ∈ Rᵐ`` (its weights onto the ``m`` control
neurons); the control neurons emit::

    u = Σ_e x_e c_e

The commands are buffers ``(E, m)``, one row per
interneuron, so that a Hebbian step on a batch of firing patterns ``x (B, E)`` and commands
``u (B, m)`` is one scatter of the whole batch; they are not optimiser parameters.

**Hebbian learning** (1997 paper §5.1, direct inverse modelling). Each experience sample associates the
command ``u`` that was executed with the interneuron firing ``x`` of the movement it caused::

    c_e ← c_e + η_e x_e (u − c_e)

:meth:`ControlLayer.learn` offers two choices of ``η_e``:

* ``rate=None`` (training from scratch): ``η_e = 1 / W_e`` with ``W_e = Σ x_e`` the firing mass
  seen so far, so ``c_e`` is the running **x-weighted mean** of the commands. It needs no learning
  rate schedule, does not depend on the order of the samples, and a batch gives the same result
  as its samples one at a time; ``W_e`` is kept (buffer ``weight``) so training can resume.
* ``rate=η`` (learning while controlling): a constant rate, an exponential forgetting that keeps
  tracking a plant that changes. Each sample's firing is first normalised to unit sum
  (``x̂ = x / Σ x``), so that ``η`` is the step one sample takes, shared over the interneurons it
  fires, whatever the size of the movement (the firing of a short movement is small). Within a
  batch the step of a command is capped at the way to the batch's firing-weighted mean of ``u``.
  The firing mass ``weight`` is left as it is (it belongs to the running mean).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from pda.graph import LateralGraph


class ControlLayer(nn.Module):
    """Commands ``(E, m)`` of ``E`` interneurons onto ``m`` control neurons.

    Args:
        commands: ``(E, m)`` initial commands.
        weight: ``(E,)`` firing mass behind each command (default 0: nothing learnt yet; the
            running mean then replaces a command with the first sample that fires it).

    Buffers: ``commands (E, m)``, ``weight (E,)``.

    Example:
        >>> import torch
        >>> layer = ControlLayer(torch.tensor([[1.0, 0.0], [0.0, 2.0]]))
        >>> layer(torch.tensor([[0.5, 1.0]]))  # u = 0.5 c_0 + 1.0 c_1
        tensor([[0.5000, 2.0000]])
    """

    commands: Tensor
    weight: Tensor

    def __init__(self, commands: Tensor, weight: Tensor | None = None):
        super().__init__()
        if commands.ndim != 2 or not commands.is_floating_point():
            raise ValueError(f"commands must be a floating tensor of shape (E, m), got {tuple(commands.shape)}")
        weight = torch.zeros(commands.shape[0], dtype=commands.dtype) if weight is None else weight
        if weight.shape != commands.shape[:1] or bool((weight < 0).any()):
            raise ValueError(f"weight must be ({commands.shape[0]},) and non-negative, got {tuple(weight.shape)}")
        self.register_buffer("commands", commands.clone())
        self.register_buffer("weight", weight.to(commands.dtype).clone())

    @classmethod
    def prewired(cls, graph: LateralGraph, gain: float = 1.0) -> ControlLayer:
        """Ideal commands for the plant ``q̇ = u``: ``c_ab = gain · ê_ab``, along each connection."""
        return cls(gain * graph.directions())

    @classmethod
    def blank(cls, graph: LateralGraph, controls: int) -> ControlLayer:
        """All commands zero, nothing learnt: the start of training from scratch."""
        return cls(torch.zeros(graph.num_edges, controls, dtype=graph.positions.dtype))

    def forward(self, firing: Tensor, edges: Tensor | None = None) -> Tensor:
        """Control ``(B, m)`` from interneuron firing.

        Args:
            firing: ``(B, E)``, or ``(B, S)`` at the interneurons ``edges``.
            edges: ``(B, S)`` interneuron indices (``E`` pads), or None for all ``E``.
        """
        firing = self._check(firing, edges).to(self.commands.dtype)
        if edges is None:
            return firing @ self.commands
        # u = Σ_e x_e c_e over the local interneurons; the padding index E has no command
        return (firing[:, None, :] @ LateralGraph.at_edges(self.commands, edges))[:, 0]

    @torch.no_grad()
    def learn(self, firing: Tensor, u: Tensor, edges: Tensor | None = None, rate: float | None = None) -> None:
        """One Hebbian step on a batch: commands ``u (B, m)`` with the firing that moved the plant.

        Args:
            firing: ``(B, E)``, or ``(B, S)`` at the interneurons ``edges (B, S)``.
            u: ``(B, m)`` the commands that were executed (the *total* control under SDS).
            edges: local interneuron indices, or None for all.
            rate: None for the running x-weighted mean, or a constant rate ``η > 0``.

        Raises:
            RuntimeError: the layer is in eval mode.
            ValueError: wrong shapes, NaN, negative firing, a bad rate.
        """
        if not self.training:
            raise RuntimeError("the control layer is in eval mode; call .train() before learning")
        firing = self._check(firing, edges).to(self.commands.dtype)
        e, m = self.commands.shape
        if u.ndim != 2 or u.shape != (firing.shape[0], m) or not bool(torch.isfinite(u).all()):
            raise ValueError(f"u must be finite with shape ({firing.shape[0]}, {m}), got {tuple(u.shape)}")
        if not bool((firing >= 0).all()):  # NaN and −∞ fail too; +∞ is caught in the sums below
            raise ValueError("firing must be finite and non-negative")
        if rate is not None and not 0 < rate < float("inf"):
            raise ValueError(f"rate must be positive and finite, or None for the running mean; got {rate}")
        u = u.to(self.commands.dtype)
        if rate is not None:  # x̂ = x / Σ x: one sample, one step of size η
            firing = firing / firing.sum(1, keepdim=True).clamp_min(torch.finfo(firing.dtype).tiny)
        index = (torch.arange(e, device=firing.device).expand_as(firing) if edges is None else edges).reshape(-1)

        def per_edge(values: Tensor) -> Tensor:  # Σ over the batch, per interneuron and the padding E (a histogram)
            return torch.bincount(index, weights=values.reshape(-1), minlength=e + 1).to(firing.dtype)

        mass = per_edge(firing)  # Σ_b x_be
        if not bool(torch.isfinite(mass).all()):  # an infinite firing survives its sum
            raise ValueError("firing must be finite and non-negative")
        mass = mass[:e]
        pull = torch.stack([per_edge(firing * u[:, j : j + 1])[:e] for j in range(m)], 1)  # Σ_b x_be u_b
        if rate is None:
            total = self.weight + mass
            # c_e ← c_e + Σ_b x_be (u_b − c_e) / W_e   (η_e = 1 / W_e: the running x-weighted mean)
            step = (pull - mass[:, None] * self.commands) / total.clamp_min(torch.finfo(total.dtype).tiny)[:, None]
            self.commands += torch.where(total[:, None] > 0, step, 0.0)
            self.weight.copy_(total)
        else:
            # c_e ← c_e + η Σ_b x̂_be (u_b − c_e), the step capped at the batch's firing-weighted mean of u
            # (η Σ_b x̂_be > 1 when many samples of a batch fire the same interneuron: no overshoot)
            self.commands += rate * (pull - mass[:, None] * self.commands) / (rate * mass).clamp_min(1)[:, None]

    def _check(self, firing: Tensor, edges: Tensor | None) -> Tensor:
        e = self.commands.shape[0]
        if edges is None:
            if firing.ndim != 2 or firing.shape[1] != e:
                raise ValueError(f"firing must have shape (batch, {e}), got {tuple(firing.shape)}")
        elif edges.shape != firing.shape or firing.ndim != 2:
            raise ValueError(f"firing {tuple(firing.shape)} and edges {tuple(edges.shape)} must be the same (B, S)")
        return firing

    def extra_repr(self) -> str:
        """The sizes shown in the module's ``repr``."""
        return f"interneurons={self.commands.shape[0]}, controls={self.commands.shape[1]}"
