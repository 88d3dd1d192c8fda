"""The geometry-discretising layer: spatial filters over the retina and their lateral graph.

SPEC §4 (000 §5.2): each of the ``K`` discretising neurons has a feed-forward weight vector over
the retina, a localised Gaussian spatial filter; neighbouring neurons are joined by lateral
connections (a :class:`~pda.graph.LateralGraph`). An object's retinal image activates several
neurons — its coarse-coded **occupancy** of the discretisation points::

    o_k = Σ_p F_kp · x_p          (filter response of neuron k to the image x)

Obstacles block a neuron when the filter-weighted fraction of its receptive field they cover,
``o_k / Σ_p F_kp``, reaches a threshold (½ by default).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from pda.graph import LateralGraph
from pda.retina import Retina


class GeometryLayer(nn.Module):
    """Spatial filters ``(K, P)`` over a retina of ``P = R²`` pixels, with their lateral graph.

    Args:
        filters: ``(K, P)`` non-negative filter weights, one row per neuron.
        graph: the lateral connections between the ``K`` neurons (positions in state space).
    """

    filters: Tensor

    def __init__(self, filters: Tensor, graph: LateralGraph):
        super().__init__()
        if filters.ndim != 2 or filters.shape[0] != graph.num_nodes:
            raise ValueError(
                f"filters must have shape (K, P) with K = {graph.num_nodes} graph nodes, got {tuple(filters.shape)}"
            )
        if bool((filters < 0).any()) or not bool((filters.sum(1) > 0).all()):
            raise ValueError("filters must be non-negative with at least one positive weight per neuron")
        self.register_buffer("filters", filters.clone())
        self.graph = graph

    @classmethod
    def prewired(cls, retina: Retina, width: float = 0.5, truncate: float = 3.0) -> GeometryLayer:
        """Ideal layer (000 §5.2): one Gaussian filter centred on each pixel, 8-neighbour grid.

        Args:
            retina: the retina the filters read.
            width: Gaussian σ in pixel spacings.
            truncate: weights beyond ``truncate · σ`` are set to zero (localised filters).
        """
        centres = retina.centres
        sigma = width * retina.spacing
        dist = torch.cdist(centres, centres)
        filters = torch.exp(-0.5 * (dist / sigma) ** 2) * (dist <= truncate * sigma)
        graph = LateralGraph.image_grid(retina.size, retina.low, retina.high).to(centres.dtype)
        return cls(filters, graph)

    @property
    def num_nodes(self) -> int:
        """Number of discretising neurons ``K``."""
        return self.filters.shape[0]

    def occupancy(self, images: Tensor) -> Tensor:
        """Filter responses ``(B, K)`` to retinal images ``(B, R, R)``, or ``(B, P)`` sparse CSR ones.

        A sparse image (:meth:`pda.retina.Retina.sparse`, 9 pixels per point object) costs
        ``9 K`` products per row instead of ``P K``.
        """
        if images.layout == torch.sparse_csr:
            return images.to(self.filters.dtype) @ self.filters.T
        return images.flatten(1).to(self.filters.dtype) @ self.filters.T

    def coverage(self, images: Tensor) -> Tensor:
        """Fraction ``(B, K)`` in [0, 1] of each receptive field covered by occupancy images."""
        return self.occupancy(images) / self.filters.sum(1)

    def blocked(self, images: Tensor, threshold: float = 0.5) -> Tensor:
        """``(B, K)`` bool: neurons whose receptive fields obstacles cover by ``>= threshold``."""
        if not 0 < threshold <= 1:
            raise ValueError(f"threshold must lie in (0, 1], got {threshold}")
        return self.coverage(images) >= threshold

    def extra_repr(self) -> str:
        return f"neurons={self.num_nodes}, pixels={self.filters.shape[1]}"
