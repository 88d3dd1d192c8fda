"""The lateral graph: discretisation points and the directed connections between them.

(1997 paper §5.1, chapter §4): neighbouring discretising neurons are joined by lateral
("geometrical") connections; each connection carries two interneurons, one per direction.
A :class:`LateralGraph` stores ``K`` node positions and ``U`` undirected connections as
``E = 2U`` directed edges: edge ``e < U`` runs ``pairs[e, 0] → pairs[e, 1]`` and edge ``e + U``
is its reverse. The same type serves the pre-wired 20×20 retina grid, a learnt
topology-representing graph, the free cells of a map and 3-D configuration-space lattices.
"""

from __future__ import annotations

import itertools

import numpy as np
import scipy.sparse as sp
import torch
from torch import Tensor, nn


def versions(*tensors: Tensor) -> tuple:
    """A key that changes whenever one of ``tensors`` is replaced or written in place: each one's
    identity and version counter (-1 for an inference tensor, which has none)."""
    return tuple((id(t), -1 if t.is_inference() else t._version) for t in tensors)


class LateralGraph(nn.Module):
    """Nodes with positions and directed lateral connections (both directions of each).

    Args:
        positions: ``(K, d)`` node positions in state space.
        pairs: ``(U, 2)`` integer node indices, one row per undirected connection.
        conductance: ``(U,)`` positive connection weights (default all ones); the graph
            Laplacian is ``L = diag(W 1) − W`` with these weights.

    Buffers (move with ``.to()``): ``positions (K, d)``, ``edges (E, 2)`` with
    ``E = 2U``, ``conductance (E,)``, and ``out_edges (K, D)``, the edges leaving each node
    (padded with the index ``E``; not saved in the state dict).

    Example:
        >>> import torch
        >>> g = LateralGraph(torch.tensor([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]), torch.tensor([[0, 1], [1, 2]]))
        >>> g.num_nodes, g.num_edges, g.edges.tolist()  # each connection in both directions
        (3, 4, [[0, 1], [1, 2], [1, 0], [2, 1]])
        >>> LateralGraph.image_grid(3).num_edges  # 3×3, 8 neighbours: (12 axis + 8 diagonal pairs) · 2
        40
    """

    positions: Tensor
    edges: Tensor
    conductance: Tensor
    out_edges: Tensor

    def __init__(self, positions: Tensor, pairs: Tensor, conductance: Tensor | None = None):
        super().__init__()
        positions = torch.as_tensor(positions)
        if positions.ndim != 2 or positions.shape[0] == 0:
            raise ValueError(f"positions must have shape (K, d) with K >= 1, got {tuple(positions.shape)}")
        if not positions.is_floating_point():
            positions = positions.to(torch.get_default_dtype())
        if not bool(torch.isfinite(positions).all()):
            raise ValueError("positions contain NaN or infinite values")
        k = positions.shape[0]
        pairs = torch.as_tensor(pairs, dtype=torch.long).reshape(-1, 2)
        if bool(((pairs < 0) | (pairs >= k)).any()):
            raise ValueError(f"connection indices must lie in [0, {k - 1}]")
        if bool((pairs[:, 0] == pairs[:, 1]).any()):
            raise ValueError("a connection joins a node to itself; self-loops are not allowed")
        key = np.sort(
            (torch.minimum(pairs[:, 0], pairs[:, 1]) * k + torch.maximum(pairs[:, 0], pairs[:, 1])).cpu().numpy()
        )
        if bool((key[1:] == key[:-1]).any()):  # numpy's sort is several times faster than torch.unique here
            raise ValueError("a connection is listed twice; give each undirected connection once")
        if conductance is None:
            conductance = torch.ones(pairs.shape[0], dtype=positions.dtype)
        conductance = torch.as_tensor(conductance, dtype=positions.dtype).reshape(-1)
        if conductance.shape[0] != pairs.shape[0] or not bool((conductance > 0).all()):
            raise ValueError("conductance must hold one positive value per connection")
        self.register_buffer("positions", positions.clone())
        self.register_buffer("edges", torch.cat([pairs, pairs.flip(1)]))
        self.register_buffer("conductance", torch.cat([conductance, conductance]))
        self.register_buffer("out_edges", self._out_edges(self.edges[:, 0], k), persistent=False)
        self.register_load_state_dict_post_hook(LateralGraph._rebuild_out_edges)

    def state(self) -> tuple:
        """A key that changes whenever the positions, edges or conductances change (replaced or
        written in place, as ``load_state_dict`` does): for caches of what is derived from them."""
        buffers = self._buffers  # read directly: an nn.Module attribute lookup costs about a microsecond
        return versions(buffers["positions"], buffers["edges"], buffers["conductance"])  # type: ignore[arg-type]

    @staticmethod
    def _rebuild_out_edges(module: LateralGraph, incompatible_keys) -> None:
        """After ``load_state_dict`` the edges may be new: derive ``out_edges`` from them again."""
        table = LateralGraph._out_edges(module.edges[:, 0].cpu(), module.num_nodes)
        module.out_edges = table.to(module.edges.device)

    @staticmethod
    def _out_edges(source: Tensor, k: int) -> Tensor:
        """``(K, D)`` the edges leaving each node (``D`` the largest out-degree), padded with ``E``."""
        tails = source.cpu().numpy()  # numpy's stable integer sort is several times faster than torch's
        e = tails.shape[0]
        order = np.argsort(tails, kind="stable")
        degree = np.bincount(tails, minlength=k)
        first = np.cumsum(degree) - degree
        table = np.full((k, max(1, int(degree.max()) if e else 1)), e, dtype=np.int64)
        sorted_tails = tails[order]
        table[sorted_tails, np.arange(e) - first[sorted_tails]] = order
        return torch.from_numpy(table).to(source.device)

    # ----------------------------------------------------------------- constructors
    @classmethod
    def lattice(
        cls,
        shape: tuple[int, ...],
        low: float = -1.0,
        high: float = 1.0,
        diagonal: bool = True,
        free: np.ndarray | Tensor | None = None,
        corner_cutting: bool = True,
        dtype: torch.dtype | None = None,
    ) -> LateralGraph:
        """A regular lattice of cell centres on ``[low, high]^d``.

        Node ``n`` is the cell with multi-index ``np.unravel_index(n, shape)``; coordinate ``i``
        of its position grows with index ``i``. With ``diagonal`` every node connects to all
        ``3^d − 1`` neighbours (8 in 2-D, 26 in 3-D), else to the ``2d`` axis neighbours.

        Args:
            shape: cells per axis, each ``>= 2``.
            low: the lower bound of the box on every axis.
            high: its upper bound.
            diagonal: connect the diagonal neighbours too.
            free: optional boolean array of ``shape``; only free cells become nodes
                (the nodes are then the free cells in row-major order).
            corner_cutting: if False, a diagonal connection requires every cell of the unit
                box it crosses to be free (the Moving AI convention).
            dtype: of the positions (default: torch's default dtype).
        """
        shape = tuple(int(s) for s in shape)
        if len(shape) == 0 or min(shape) < 2:
            raise ValueError(f"lattice shape needs at least 2 cells per axis, got {shape}")
        mask = np.ones(shape, bool) if free is None else np.asarray(free, bool)
        if mask.shape != shape:
            raise ValueError(f"free mask has shape {mask.shape}, expected {shape}")
        pairs = lattice_pairs(mask, diagonal, corner_cutting)
        steps = [(high - low) / s for s in shape]
        cells = np.argwhere(mask)
        positions = np.stack([low + (cells[:, i] + 0.5) * steps[i] for i in range(len(shape))], 1)
        return cls(torch.tensor(positions, dtype=dtype or torch.get_default_dtype()), torch.from_numpy(pairs))

    @classmethod
    def image_grid(cls, size: int, low: float = -1.0, high: float = 1.0, diagonal: bool = True) -> LateralGraph:
        """The pre-wired ``size × size`` grid in image order (the retina's pixel order).

        Node ``n = row · size + col`` sits at the centre of pixel ``(row, col)``:
        ``x = low + (col + ½)h``, ``y = high − (row + ½)h`` with ``h = (high − low)/size``
        (row 0 is the top of the picture). ``diagonal`` gives the 8-neighbour grid.
        """
        grid = cls.lattice((size, size), low, high, diagonal)
        rows, cols = grid.positions[:, 0], grid.positions[:, 1]
        grid.positions.copy_(torch.stack([cols, (low + high) - rows], 1))
        return grid

    # ------------------------------------------------------------------ properties
    @property
    def num_nodes(self) -> int:
        """Number of nodes ``K``."""
        return self.positions.shape[0]

    @property
    def num_edges(self) -> int:
        """Number of directed edges ``E`` (twice the number of connections)."""
        return self.edges.shape[0]

    @property
    def dim(self) -> int:
        """Dimension ``d`` of the node positions."""
        return self.positions.shape[1]

    @property
    def source(self) -> Tensor:
        """``(E,)`` tail node of every directed edge."""
        return self.edges[:, 0]

    @property
    def target(self) -> Tensor:
        """``(E,)`` head node of every directed edge."""
        return self.edges[:, 1]

    @staticmethod
    def at_edges(edge_values: Tensor, edges: Tensor) -> Tensor:
        """Per-edge values ``(E, ...)`` looked up at local edge indices ``edges (B, S)`` → ``(B, S, ...)``.

        The padding index ``E`` gives zeros.
        """
        flat = edges.reshape(-1)
        real = flat < edge_values.shape[0]
        picked = edge_values.index_select(0, flat.clamp_max(edge_values.shape[0] - 1))  # no copy of the table
        picked = picked * real.reshape(-1, *[1] * (edge_values.ndim - 1)).to(picked.dtype)
        return picked.reshape(*edges.shape, *edge_values.shape[1:])

    def reverse(self) -> Tensor:
        """``(E,)`` index of the reverse of every directed edge."""
        half = self.num_edges // 2
        return (torch.arange(self.num_edges, device=self.edges.device) + half) % self.num_edges

    def offsets(self) -> Tensor:
        """``(E, d)`` displacement ``p_target − p_source`` along every edge."""
        return self.positions[self.target] - self.positions[self.source]

    def lengths(self) -> Tensor:
        """``(E,)`` Euclidean length of every edge."""
        return self.offsets().norm(dim=1)

    def directions(self) -> Tensor:
        """``(E, d)`` unit vector along every edge."""
        off = self.offsets()
        return off / off.norm(dim=1, keepdim=True)

    def tail(self, values: Tensor) -> Tensor:
        """``(B, E)`` value of each edge's tail node, from node values ``(B, K)``."""
        return values.T.index_select(0, self.source).T

    def difference(self, values: Tensor) -> Tensor:
        """``(B, E)`` drop ``v_a − v_b`` along every edge ``a → b``, from node values ``(B, K)``.

        Computed once per connection: the reverse edge ``e + U`` carries the negated drop.
        """
        half = self.num_edges // 2
        nodes_first = values.T  # gathering whole rows of (K, B) is fast when B is large
        out = torch.empty(self.num_edges, values.shape[0], dtype=values.dtype, device=values.device)
        torch.sub(nodes_first[self.source[:half]], nodes_first[self.target[:half]], out=out[:half])
        torch.neg(out[:half], out=out[half:])
        return out.T

    def divergence(self, edge_values: Tensor) -> Tensor:
        """``(B, K)`` sum over the edges leaving each node of ``edge_values (B, E)``."""
        out = torch.zeros(edge_values.shape[0], self.num_nodes, dtype=edge_values.dtype, device=edge_values.device)
        return out.index_add_(1, self.source, edge_values)

    def nearest_node(self, points: Tensor) -> Tensor:
        """``(B,)`` index of the node nearest to each of ``points (B, d)``."""
        return torch.cdist(points.to(self.positions.dtype), self.positions).argmin(dim=1)

    # ---------------------------------------------------------- free-subgraph algebra
    def free_edges(self, blocked: Tensor) -> Tensor:
        """``(..., E)`` bool: edges whose both ends are free, given ``blocked (..., K)``."""
        free = ~blocked
        return free[..., self.source] & free[..., self.target]

    def laplacian(self, blocked: Tensor | None = None) -> sp.csr_matrix:
        """The weighted Laplacian ``(K, K)`` of the free subgraph, as a scipy CSR matrix (float64).

        Connections of blocked nodes carry nothing (the no-flux boundary).
        """
        keep = np.ones(self.num_edges, bool) if blocked is None else self.free_edges(blocked).cpu().numpy()
        src, dst = self.source.cpu().numpy()[keep], self.target.cpu().numpy()[keep]
        w = self.conductance.detach().cpu().double().numpy()[keep]
        k = self.num_nodes
        adj = sp.csr_matrix((w, (src, dst)), shape=(k, k))
        return (sp.diags(np.asarray(adj.sum(axis=1)).ravel()) - adj).tocsr()

    def components(self, blocked: Tensor | None = None) -> np.ndarray:
        """``(K,)`` connected-component label of every node of the free subgraph.

        Each blocked node is a component of its own.
        """
        adj = self.laplacian(blocked)
        return sp.csgraph.connected_components(adj, directed=False)[1]

    def grounded_laplacian(
        self, blocked: Tensor | None = None, leak: float = 0.0
    ) -> tuple[sp.csc_matrix, np.ndarray, np.ndarray]:
        """The free Laplacian grounded at the first node of every component: ``A = L + Σ_g e_g e_gᵀ``,
        or with ``leak = κ > 0`` the screened ``A = L + κ I`` (positive definite without grounding).

        ``A`` is symmetric positive definite, and ``A φ = s`` with ``s`` summing to zero on each
        component gives ``φ = 0`` at every ground node.

        Returns:
            ``A`` (CSC, float64), the component label ``(K,)`` of every node and the ground node
            of every component.
        """
        lap = self.laplacian(blocked)
        labels = sp.csgraph.connected_components(lap, directed=False)[1]
        _, ground = np.unique(labels, return_index=True)
        if leak:
            shift = np.full(self.num_nodes, float(leak))
        else:
            shift = np.zeros(self.num_nodes)
            shift[ground] = 1.0
        return (lap + sp.diags(shift)).tocsc(), labels, ground

    def neighbours(self) -> list[np.ndarray]:
        """For every node, the array of edge indices leaving it (CPU, for path following)."""
        src = self.source.cpu().numpy()
        order = np.argsort(src, kind="stable")
        bounds = np.searchsorted(src[order], np.arange(self.num_nodes + 1))
        return [order[bounds[n] : bounds[n + 1]] for n in range(self.num_nodes)]

    def extra_repr(self) -> str:
        """The sizes shown in the module's ``repr``."""
        return f"nodes={self.num_nodes}, connections={self.num_edges // 2}, dim={self.dim}"


def lattice_pairs(free: np.ndarray, diagonal: bool = True, corner_cutting: bool = True) -> np.ndarray:
    """The connections of a lattice's free cells, without building a graph.

    Node ``n`` is the ``n``-th free cell of ``free`` in row-major order (as in
    :meth:`LateralGraph.lattice`).

    Args:
        free: ``(s_1, …, s_d)`` bool mask of the cells that become nodes.
        diagonal: connect all ``3^d − 1`` neighbours, else only the ``2d`` axis neighbours.
        corner_cutting: if False, a diagonal connection needs every cell of the unit box it
            crosses to be free (the Moving AI convention).

    Returns:
        ``(U, 2)`` int64 node pairs, one row per undirected connection.

    Raises:
        ValueError: the mask has no free cell.
    """
    mask = np.asarray(free, bool)
    shape = mask.shape
    index = -np.ones(shape, np.int64)
    index[mask] = np.arange(int(mask.sum()))
    if index.max() < 0:
        raise ValueError("the free mask has no free cell")
    offsets = [o for o in itertools.product((-1, 0, 1), repeat=len(shape)) if o > (0,) * len(shape)]
    if not diagonal:
        offsets = [o for o in offsets if sum(map(abs, o)) == 1]
    pairs = []
    for off in offsets:
        lo = [max(0, -o) for o in off]
        hi = [s - max(0, o) for s, o in zip(shape, off)]
        src = tuple(slice(a, b) for a, b in zip(lo, hi))
        ok = mask[src].copy()
        for sub in itertools.product(*[(0, o) if o else (0,) for o in off]):
            if corner_cutting and sub != off:
                continue
            ok &= mask[tuple(slice(a + s, b + s) for a, b, s in zip(lo, hi, sub))]
        dst = tuple(slice(a + o, b + o) for a, b, o in zip(lo, hi, off))
        pairs.append(np.stack([index[src][ok], index[dst][ok]], 1))
    return np.concatenate(pairs)
