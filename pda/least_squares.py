"""Least-squares commands from Hebbian co-activity statistics, one small problem per node.

The running x-weighted mean of :meth:`pda.control.ControlLayer.learn` gives every interneuron the
mean command among the samples that fired it. When the plant moves far more easily in some
directions than in others (the arm: ``θ̈ = M(θ)⁻¹ u`` with ``M`` up to ~200 times stronger along
one axis than another), the movements that fire an interneuron are not centred on its connection
but pulled towards the easy directions, and so is that mean (the cosine to the ideal command fell
to 0.53–0.91 at the arm configurations we measured).

The delta rule ``c_e ← c_e + η x_e (u − Σ_f x_f c_f)`` (error-correcting Hebbian learning) has no
such bias: it converges to the least-squares fit of the commands. Its fixed point is computed here
in closed form, per node ``a``, from two Hebbian statistics of the samples ``s`` that gate it with
occupancy ``g_sa > 0``: the co-activity of its interneurons and their correlation with the command.
With the tuning ``r_sa = x_sa / g_sa`` (the firing of node ``a``'s interneurons per unit of gate)::

    G_a = Σ_s g_sa r_sa r_saᵀ = Σ_s x_sa x_saᵀ / g_sa       (D × D)
    H_a = Σ_s g_sa r_sa u_sᵀ = Σ_s x_sa u_sᵀ               (D × m)
    C_a = (G_a + ε ḡ_a I)⁺ H_a                             (the commands of node a's interneurons)

that is, each node's own population, weighted by how strongly the samples occupy it, reproduces the
commands ``u_s``: ``min Σ_s g_sa ‖C_aᵀ r_sa − u_s‖²``. ``⁺`` is the pseudo-inverse, so directions no
sample excited keep zero commands (the minimum-norm solution the delta rule reaches from zero); the
small ridge ``ε`` (relative to ``G_a``'s mean eigenvalue ``ḡ_a``) damps the directions few samples
excited, where the samples' spread over the node's neighbourhood (the plant differs there) shows as
noise.
For a plant with ``u = M(θ) θ̈`` and the preset tuning ``r_e = [⟨θ̈, ê_e⟩]₊`` the exact solution is
``c_e ∝ M(θ_a) ê_e``: the ideal command along each connection.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from pda.graph import LateralGraph


class CommandFit(nn.Module):
    """Co-activity statistics of every node's interneurons, and the least-squares commands they give.

    For the preset (planner-off) pathway, ``x_ab = g_a [⟨d, ê_ab⟩]₊``: the tuning ``r = [⟨d, ê⟩]₊`` of
    a sample depends only on the direction ``d`` and the connection's direction, so on a lattice,
    whose connections take a few directions ``ê_j`` (``3ⁿ − 1``), every node shares the tuning
    ``r_j = [⟨d, ê_j⟩]₊`` and ``G = Wᵀ (r rᵀ)``, ``H = Wᵀ (r uᵀ)`` are two sparse products with the
    gate matrix ``W (B, K)``. A node lacking a direction (at the border) has no interneuron for it,
    and its fit leaves that slot out.

    Args:
        graph: the lateral graph, whose connections take at most ``max_directions`` directions.
        controls: ``m``, the number of control neurons.
        dtype: of the statistics (float64 by default: they are sums over many samples).
        max_directions: the most distinct connection directions accepted.

    Buffers: ``gram (K, D, D)``, ``cross (K, D, m)`` and ``mass (K,)`` (the total gate each node has
    seen), over the ``D`` directions ``directions (D, n)``; ``slots (K, D)`` the interneuron of each
    node along each direction (``E`` where it has none).
    """

    gram: Tensor
    cross: Tensor
    mass: Tensor
    directions: Tensor
    slots: Tensor

    def __init__(
        self, graph: LateralGraph, controls: int, dtype: torch.dtype = torch.float64, max_directions: int = 80
    ):
        super().__init__()
        if not (isinstance(controls, int) and controls >= 1):
            raise ValueError(f"controls must be a positive integer, got {controls}")
        self.graph = graph
        unit = graph.directions().to(torch.float64)
        directions, which = torch.unique((unit * 1e9).round(), dim=0, return_inverse=True)
        d, k, e = len(directions), graph.num_nodes, graph.num_edges
        if d > max_directions:
            raise ValueError(
                f"the graph's connections take {d} distinct directions; the least-squares fit shares the tuning "
                f"over at most {max_directions} (a lattice has 3ⁿ − 1)"
            )
        slots = torch.full((k, d), e, dtype=torch.long, device=graph.edges.device)
        slots[graph.source, which] = torch.arange(e, device=graph.edges.device)
        device = graph.positions.device
        self.register_buffer("directions", (directions / directions.norm(dim=1, keepdim=True)).to(dtype))
        self.register_buffer("slots", slots)
        self.register_buffer("gram", torch.zeros(k, d, d, dtype=dtype, device=device))
        self.register_buffer("cross", torch.zeros(k, d, controls, dtype=dtype, device=device))
        self.register_buffer("mass", torch.zeros(k, dtype=dtype, device=device))

    def tuning(self, direction: Tensor) -> Tensor:
        """``(B, D)`` the firing per unit gate, ``r_j = [⟨d, ê_j⟩]₊``, of directions ``(B, n)``."""
        return (direction.to(self.directions.dtype) @ self.directions.T).clamp_min(0)

    @torch.no_grad()
    def learn(self, nodes: Tensor, gate: Tensor, direction: Tensor, u: Tensor) -> None:
        """Add a batch of samples to the statistics.

        Args:
            nodes: ``(B, k)`` the nodes each sample can occupy (distinct in a row).
            gate: ``(B, k)`` their occupancy ``g_sa >= 0`` (0: the node takes no part).
            direction: ``(B, n)`` the direction that presets the interneurons.
            u: ``(B, m)`` the commands the samples executed.
        """
        if not self.training:
            raise RuntimeError("the command fit is in eval mode; call .train() before learning")
        b, k = nodes.shape
        d, m = self.gram.shape[1], self.cross.shape[2]
        n = self.directions.shape[1]
        if gate.shape != (b, k) or direction.shape != (b, n) or u.shape != (b, m):
            raise ValueError(
                f"need nodes and gate (B, k), direction (B, {n}) and u (B, {m}); got {tuple(nodes.shape)}, "
                f"{tuple(gate.shape)}, {tuple(direction.shape)}, {tuple(u.shape)}"
            )
        for name, x in (("gate", gate), ("direction", direction), ("u", u)):
            if not bool(torch.isfinite(x).all()):
                raise ValueError(f"{name} contains NaN or infinite values")
        if bool((gate < 0).any()):
            raise ValueError("the gate must be non-negative")
        dtype = self.gram.dtype
        r = self.tuning(direction)
        rows = torch.arange(b, device=nodes.device)[:, None].expand(b, k)
        # Wᵀ (K, B): the gate of every sample at every node
        w_t = torch.sparse_coo_tensor(
            torch.stack([nodes.reshape(-1), rows.reshape(-1)]),
            gate.to(dtype).reshape(-1),
            (self.gram.shape[0], b),
            check_invariants=False,
        ).coalesce()
        # G_a += Σ_s g_sa r_s r_sᵀ,   H_a += Σ_s g_sa r_s u_sᵀ,   W_a += Σ_s g_sa
        self.gram += torch.sparse.mm(w_t, (r[:, :, None] * r[:, None, :]).reshape(b, d * d)).reshape(-1, d, d)
        self.cross += torch.sparse.mm(w_t, (r[:, :, None] * u.to(dtype)[:, None, :]).reshape(b, d * m)).reshape(
            -1, d, m
        )
        self.mass += torch.sparse.sum(w_t, 1).to_dense()

    def commands(self, ridge: float = 0.03, rcond: float = 1e-10) -> Tensor:
        """``(E, m)`` the least-squares commands ``C_a = (G_a + ε ḡ_a I)⁺ H_a``, one row per interneuron.

        Args:
            ridge: ``ε``, relative to the mean eigenvalue ``ḡ_a`` of ``G_a``: shrinks the commands along
                co-activity directions that few samples excited (0: plain least squares).
            rcond: eigenvalues of ``G_a`` below ``rcond`` times its largest are taken as zero (the
                null space that no firing pattern can reach).
        """
        if not 0 <= ridge < math.inf:
            raise ValueError(f"ridge must be finite and >= 0, got {ridge}")
        e = self.graph.num_edges
        present = (self.slots < e).to(self.gram.dtype)  # (K, D): the node has an interneuron along ê_j
        gram = self.gram * present[:, :, None] * present[:, None, :]
        values, vectors = torch.linalg.eigh(gram)  # (K, D), (K, D, D)
        tiny = torch.finfo(values.dtype).tiny
        keep = values > rcond * values.amax(1, keepdim=True).clamp_min(tiny)
        mean = values.clamp_min(0).sum(1, keepdim=True) / present.sum(1, keepdim=True).clamp_min(1)
        inverse = torch.where(keep, 1 / (values + ridge * mean).clamp_min(tiny), 0.0)
        cross = self.cross * present[:, :, None]
        solved = vectors @ (inverse[:, :, None] * (vectors.transpose(1, 2) @ cross))  # (K, D, m)
        out = solved.new_zeros(e + 1, solved.shape[2])
        out[self.slots.reshape(-1)] = solved.reshape(-1, solved.shape[2])
        return out[:e]

    def edge_mass(self) -> Tensor:
        """``(E,)`` the gate each interneuron's node has seen (0: never trained)."""
        return self.mass[self.graph.source]

    def extra_repr(self) -> str:
        """The sizes shown in the module's ``repr``."""
        k, d, m = self.cross.shape
        return f"nodes={k}, directions={d}, controls={m}"
