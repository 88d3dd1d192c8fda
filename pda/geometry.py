"""The geometry-discretising layer: spatial filters over the retina and their lateral graph.

(1997 paper §5.2): each of the ``K`` discretising neurons has a feed-forward weight vector over
the retina, a localised Gaussian spatial filter; neighbouring neurons are joined by lateral
connections (a :class:`~pda.graph.LateralGraph`). An object's retinal image activates several
neurons — its coarse-coded **occupancy** of the discretisation points::

    o_k = Σ_p F_kp · x_p          (filter response of neuron k to the image x)

Obstacles block a neuron when the filter-weighted fraction of its receptive field they cover,
``o_k / Σ_p F_kp``, reaches a threshold (½ by default).

The filters ``F (K, P)`` are a dense tensor (the 2-D retina, and learnt layers) or a sparse COO
one: on an ``n``-D lattice a dense ``(Rⁿ, Rⁿ)`` matrix would not fit (24³ nodes: 1.5 GB), while
each truncated Gaussian touches only ``3ⁿ``-odd pixels. Both work through one table, the nodes
that read each pixel (:meth:`GeometryLayer.readers`), so the occupancy of a point object's
``3ⁿ``-pixel code costs ``3ⁿ`` table rows, whatever ``K``.
"""

from __future__ import annotations

import itertools
import math

import torch
from torch import Tensor, nn

from pda import memory
from pda.graph import LateralGraph
from pda.retina import Retina


class GeometryLayer(nn.Module):
    """Spatial filters ``(K, P)`` over a retina of ``P = Rⁿ`` pixels, with their lateral graph.

    Args:
        filters: ``(K, P)`` non-negative filter weights, one row per neuron (dense or sparse COO).
        graph: the lateral connections between the ``K`` neurons (positions in state space).

    Example:
        The pre-wired layer has one filter per pixel: an obstacle on pixel (row 2, column 7) of a
        10×10 retina blocks node 27.

        >>> import torch
        >>> from pda import Retina
        >>> layer = GeometryLayer.prewired(Retina(10))
        >>> image = torch.zeros(1, 10, 10)
        >>> image[0, 2, 7] = 1.0
        >>> layer.blocked(image).nonzero().tolist(), layer.num_nodes
        ([[0, 27]], 100)
    """

    filters: Tensor

    def __init__(self, filters: Tensor, graph: LateralGraph):
        super().__init__()
        if filters.ndim != 2 or filters.shape[0] != graph.num_nodes:
            raise ValueError(
                f"filters must have shape (K, P) with K = {graph.num_nodes} graph nodes, got {tuple(filters.shape)}"
            )
        if filters.is_sparse:
            filters = filters.coalesce()
        values = filters.values() if filters.is_sparse else filters
        if bool((values < 0).any()) or not bool((self._row_mass(filters) > 0).all()):
            raise ValueError("filters must be non-negative with at least one positive weight per neuron")
        self.register_buffer("filters", filters.clone())
        self.graph = graph
        self._readers_key: tuple | None = None

    @classmethod
    def prewired(cls, retina: Retina, width: float = 0.5, truncate: float = 3.0) -> GeometryLayer:
        """Ideal layer (1997 paper §5.2): one Gaussian filter centred on each pixel, the lattice of all
        ``3ⁿ − 1`` neighbours (the 8-neighbour grid in 2-D).

        Args:
            retina: the retina the filters read.
            width: Gaussian σ in pixel spacings.
            truncate: weights beyond ``truncate · σ`` are set to zero (localised filters).

        In ``n ≠ 2`` dimensions the filters are sparse, and node ``k`` is pixel ``k`` (the lattice order).
        """
        centres = retina.centres
        sigma = width * retina.spacing
        if retina.dim == 2:
            k = retina.num_pixels  # the filters (K, P) and three temporaries of that size
            memory.require(4 * k * k * centres.element_size(), f"a {retina.size}×{retina.size} retina's dense filters "
                           f"({k:,} × {k:,})", "use a smaller retina")  # fmt: skip
            dist = torch.cdist(centres, centres)
            filters = torch.exp(-0.5 * (dist / sigma) ** 2) * (dist <= truncate * sigma)
            graph = LateralGraph.image_grid(retina.size, retina.low, retina.high).to(centres.dtype)
            return cls(filters, graph)
        n, size = retina.dim, retina.size
        reach = math.floor(truncate * width)  # pixels a filter reaches along an axis
        cells = torch.cartesian_prod(*[torch.arange(size)] * n).reshape(-1, n)  # (P, n), C order
        rows, cols, values = [], [], []
        for offset in itertools.product(range(-reach, reach + 1), repeat=n):
            d = math.sqrt(sum(o * o for o in offset)) * retina.spacing
            if d > truncate * sigma:
                continue
            other = cells + torch.tensor(offset)
            inside = ((other >= 0) & (other < size)).all(1)
            rows.append(torch.nonzero(inside)[:, 0])
            cols.append(retina._flat(other[inside]))
            values.append(torch.full((int(inside.sum()),), math.exp(-0.5 * (d / sigma) ** 2), dtype=centres.dtype))
        index = torch.stack([torch.cat(rows), torch.cat(cols)])
        filters = torch.sparse_coo_tensor(index, torch.cat(values), (len(cells), len(cells)), check_invariants=True)
        graph = LateralGraph.lattice((size,) * n, retina.low, retina.high, dtype=centres.dtype)
        return cls(filters, graph)

    @property
    def num_nodes(self) -> int:
        """Number of discretising neurons ``K``."""
        return self.filters.shape[0]

    @staticmethod
    def _row_mass(filters: Tensor) -> Tensor:
        """``(K,)`` total weight of every filter."""
        return torch.sparse.sum(filters, 1).to_dense() if filters.is_sparse else filters.sum(1)

    def readers(self) -> tuple[Tensor, Tensor]:
        """The nodes that read each pixel: ``nodes (P, D)`` (padded with ``K``) and their filter
        ``weights (P, D)`` (0 at the padding), nodes increasing along every row. Rebuilt when the
        filters change."""
        f = self.filters
        key = None if f.is_inference() else (f._version, f.device, f.dtype, id(f))
        if key is None or key != self._readers_key:
            k, p = f.shape
            coo = f.coalesce() if f.is_sparse else f.to_sparse()
            node, pixel = coo.indices()
            weight = coo.values()
            order = torch.argsort(pixel * k + node)  # by pixel, then node
            node, pixel, weight = node[order], pixel[order], weight[order]
            count = torch.bincount(pixel, minlength=p)
            first = torch.cumsum(count, 0) - count
            slot = torch.arange(len(pixel), device=pixel.device) - first[pixel]
            width = max(1, int(count.max()) if len(pixel) else 1)
            nodes = torch.full((p, width), k, dtype=torch.long, device=f.device)
            weights = torch.zeros(p, width, dtype=f.dtype, device=f.device)
            nodes[pixel, slot], weights[pixel, slot] = node, weight
            self._readers, self._readers_key = (nodes, weights), key
        return self._readers

    def code_occupancy(self, pixels: Tensor, values: Tensor) -> Tensor:
        """Filter responses ``(B, K)`` to sparse images given as a retina code: ``pixels (B, S)``
        and ``values (B, S)`` (:meth:`pda.retina.Retina.code`)."""
        nodes, weights = self.readers()
        b, k = pixels.shape[0], self.num_nodes
        reached = nodes[pixels].reshape(b, -1)  # (B, S·D)
        # o_k = Σ_p F_kp x_p over the S pixels of the code
        contribution = (weights[pixels] * values.to(weights.dtype)[:, :, None]).reshape(b, -1)
        return weights.new_zeros(b, k + 1).scatter_add_(1, reached, contribution)[:, :k]

    def occupancy(self, images: Tensor) -> Tensor:
        """Filter responses ``(B, K)`` to retinal images ``(B, R, …, R)``, or ``(B, P)`` sparse CSR ones.

        A sparse image (:meth:`pda.retina.Retina.sparse`, ``3ⁿ`` pixels per point object) costs
        ``3ⁿ K`` products per row instead of ``P K``.
        """
        if self.filters.is_sparse:
            flat = images.to_dense() if images.layout == torch.sparse_csr else images.flatten(1)
            return torch.sparse.mm(self.filters, flat.to(self.filters.dtype).T).T
        if images.layout == torch.sparse_csr:
            return images.to(self.filters.dtype) @ self.filters.T
        return images.flatten(1).to(self.filters.dtype) @ self.filters.T

    def coverage(self, images: Tensor) -> Tensor:
        """Fraction ``(B, K)`` in [0, 1] of each receptive field covered by occupancy images."""
        return self.occupancy(images) / self._row_mass(self.filters)

    def blocked(self, images: Tensor, threshold: float = 0.5) -> Tensor:
        """``(B, K)`` bool: neurons whose receptive fields obstacles cover by ``>= threshold``."""
        if not 0 < threshold <= 1:
            raise ValueError(f"threshold must lie in (0, 1], got {threshold}")
        return self.coverage(images) >= threshold

    def extra_repr(self) -> str:
        """The sizes shown in the module's ``repr``."""
        kind = ", sparse" if self.filters.is_sparse else ""
        return f"neurons={self.num_nodes}, pixels={self.filters.shape[1]}{kind}"
