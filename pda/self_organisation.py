"""The self-organising geometry-discretising layer (1997 paper §5.2, chapter §4).

Instead of pre-wiring, the layer learns from retinal images of objects at random positions:

* **filters** by winner-take-all competitive learning with a rank neighbourhood (the neural gas
  of the topology-representing network, Martinetz & Schulten 1994). For an image ``x`` the
  neurons are ranked by similarity, best first (``r_k = 0`` for the winner), and move towards it::

      w_k ← w_k + ε(t) · h_k · (x − w_k),      h_k = exp(−r_k / λ(t))

* **lateral connections** by competitive Hebbian learning: the best- and second-best-matching
  neurons are joined (the connection's age is set to 0); every connection of the winner ages by
  one; connections older than ``T(t)`` are pruned.

``ε``, ``λ`` and ``T`` decay exponentially from a start to an end value over training
(:func:`exponential_decay`). A step processes a batch of ``B`` images against the weights at its
start: neuron ``k`` moves to the ``h``-weighted mean ``x̄_k`` of the batch by the rate of
``Σ_b h_bk`` single steps, ``w_k ← w_k + (1 − (1 − ε)^{Σ_b h_bk}) (x̄_k − w_k)`` (exact for
repeated steps towards one image); each win ages the winner's connections by one, then the
batch's best/second-best pairs are joined (age 0), then old connections are pruned.

**Similarity.** On the sparse 9-pixel images of point objects, Euclidean matching
``−‖x − w‖`` favours weak, diffuse filters: a far-away neuron that barely overlaps the image can be
the second-best match and make a long connection. The default, ``"cosine"``, ranks by
``⟨x, w⟩ / ‖w‖`` (the image norm is common to all neurons), so only filters that overlap the
image compete.

A filter's **centre** is its weight-weighted mean pixel position and its **width** the RMS
distance of its weight from the centre per axis; the learnt layer's nodes sit at the centres.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
import torch
from torch import Tensor, nn
from tqdm import tqdm

from pda import checks, memory
from pda.geometry import GeometryLayer
from pda.graph import LateralGraph
from pda.retina import Retina

SIMILARITIES = ("cosine", "euclidean")
DENSITIES = ("uniform", "right")


def exponential_decay(start: float, end: float, progress: float) -> float:
    """``start · (end / start)^progress``: ``start`` at progress 0, ``end`` at 1."""
    if not 0 <= progress <= 1:
        raise ValueError(f"progress must lie in [0, 1], got {progress}")
    return start * (end / start) ** progress


def neighbourhood(ranks: Tensor, width: float) -> Tensor:
    """Rank neighbourhood ``h = exp(−r / λ)`` of ranks ``(B, K)`` (0 = best match), cut to 0 below
    ``e^−30 ≈ 1e-13`` (denormal numbers would slow every later product many times over)."""
    x = ranks / width
    return torch.where(x < 30, torch.exp(-x.clamp(max=30)), 0.0)


def sample_positions(n: int, generator: torch.Generator, density: str = "uniform", low=-1.0, high=1.0) -> Tensor:
    """``(n, 2)`` object positions: ``"uniform"`` over the box, or ``"right"`` (3× denser where x > mid)."""
    checks.choice("density", density, DENSITIES)
    u = torch.rand(n, 2, generator=generator, dtype=torch.float64)
    if density == "right":  # x: density 1 on the left half, 3 on the right half (CDF inverted)
        x = u[:, 0]
        u[:, 0] = torch.where(x < 0.25, 2 * x, 0.5 + (x - 0.25) * 2 / 3)
    return (low + (high - low) * u).to(torch.get_default_dtype())


class SelfOrganisingLayer(nn.Module):
    """A geometry layer that learns its filters and connections (see the module docstring).

    Args:
        retina: the retina whose images it learns from.
        num_neurons: ``K``.
        similarity: ``"cosine"`` (default) or ``"euclidean"``.
        rate: ``(ε start, ε end)``.
        width: ``(λ start, λ end)`` of the rank neighbourhood (default ``(K/20, 0.01)``).
        lifetime: ``(T start, T end)`` the age (in wins of its two neurons) at which a connection is
            pruned (default ``(20, 100)``: a neuron has about 8 neighbours, so a true connection is
            refreshed every dozen or so wins).
        seed: seeds the initial filters (images of objects at random positions).

    Buffers: ``weights (K, P)``, ``age (K, K)`` (int; −1 where there is no connection), ``steps``.
    """

    weights: Tensor
    age: Tensor

    def __init__(
        self,
        retina: Retina,
        num_neurons: int = 400,
        similarity: str = "cosine",
        rate: tuple[float, float] = (0.5, 0.005),
        width: tuple[float, float] | None = None,
        lifetime: tuple[float, float] | None = None,
        seed: int = 0,
    ):
        super().__init__()
        if num_neurons < 3:
            raise ValueError(f"num_neurons must be at least 3, got {num_neurons}")
        self.retina = retina
        self.similarity_name = checks.choice("similarity", similarity, SIMILARITIES)
        k = int(num_neurons)
        # the connections' ages (K, K) with their temporaries, and the filters (K, P)
        memory.require(4 * k * (8 * k + retina.num_pixels * retina.centres.element_size()),
                       f"a self-organising layer of {k:,} neurons", "use fewer neurons")  # fmt: skip
        self.rate = self._schedule("rate", rate, upper=1.0)
        self.width = self._schedule("width", width or (k / 20, 0.01))
        self.lifetime = self._schedule("lifetime", lifetime or (20.0, 100.0))
        generator = torch.Generator().manual_seed(int(seed))
        start = sample_positions(k, generator, low=retina.low, high=retina.high).to(retina.centres.dtype)
        self.register_buffer("weights", retina(start).flatten(1))
        self.register_buffer("age", torch.full((k, k), -1, dtype=torch.int64))

    @staticmethod
    def _schedule(name: str, pair, upper: float = math.inf) -> tuple[float, float]:
        try:
            start, end = (float(v) for v in pair)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a pair (start, end), got {pair!r}") from None
        if not (0 < start <= upper and 0 < end <= upper):
            raise ValueError(f"{name} values must lie in (0, {upper:g}], got {pair!r}")
        return start, end

    @property
    def num_neurons(self) -> int:
        """``K``."""
        return self.weights.shape[0]

    # ---------------------------------------------------------------------- matching
    def similarity(self, images: Tensor) -> Tensor:
        """``(B, K)`` similarity of every neuron to images ``(B, P)`` (larger is better)."""
        images = images.flatten(1).to(self.weights.dtype)
        if self.similarity_name == "cosine":
            return (images @ self.weights.T) / self.weights.norm(dim=1).clamp_min(torch.finfo(images.dtype).tiny)
        return -torch.cdist(images, self.weights)

    def winners(self, images: Tensor) -> tuple[Tensor, Tensor]:
        """Best- and second-best-matching neurons ``(B,)`` each for images ``(B, P)``."""
        top = self.similarity(images).topk(2, dim=1).indices
        return top[:, 0], top[:, 1]

    def ranks(self, images: Tensor) -> Tensor:
        """``(B, K)`` rank of every neuron for each image (0 = best match)."""
        return self._ranked(images)[0]

    def _ranked(self, images: Tensor) -> tuple[Tensor, Tensor]:
        """Ranks ``(B, K)`` and the neurons in order of match ``(B, K)``."""
        order = self.similarity(images).argsort(dim=1, descending=True)
        ranks = torch.empty_like(order)
        ranks.scatter_(1, order, torch.arange(order.shape[1], device=order.device).expand_as(order))
        return ranks.to(self.weights.dtype), order

    # ---------------------------------------------------------------------- learning
    @torch.no_grad()
    def update(self, images: Tensor, progress: float) -> None:
        """One batched learning step on images ``(B, P)`` at training ``progress`` in [0, 1]."""
        if not self.training:
            raise RuntimeError("the layer is in eval mode: call .train() before learning")
        images = images.flatten(1).to(self.weights.dtype)
        eps, width = exponential_decay(*self.rate, progress), exponential_decay(*self.width, progress)
        k = self.num_neurons
        reach = min(k, math.ceil(30 * width) + 2)  # ranks beyond this have h = 0
        if reach > k // 4:  # a wide neighbourhood: every neuron moves
            ranks, order = self._ranked(images)  # against the weights at the start of the step
            h = neighbourhood(ranks, width)  # (B, K)
            mass, weighted = h.sum(0), h.T @ images  # (K,), (K, P)
        else:  # only the best `reach` neurons of each image move: their h depends on the rank alone
            order = self.similarity(images).topk(reach, dim=1).indices  # (B, reach), best first
            h = neighbourhood(torch.arange(reach, dtype=images.dtype, device=images.device), width)
            rows = order.reshape(-1)
            mass = torch.zeros(k, dtype=images.dtype, device=images.device).index_add_(0, rows, h.repeat(len(order)))
            weighted = torch.zeros_like(self.weights).index_add_(
                0, rows, (h[None, :, None] * images[:, None]).flatten(0, 1)
            )
        target = weighted / mass.clamp_min(torch.finfo(images.dtype).tiny)[:, None]
        # w_k ← w_k + (1 − (1 − ε)^{Σ_b h_bk}) (x̄_k − w_k)      (Σ_b h_bk online steps towards x̄_k)
        step = 1 - (1 - eps) ** mass
        self.weights += step[:, None] * (target - self.weights)
        self._connect(order[:, 0], order[:, 1], exponential_decay(*self.lifetime, progress))

    def _connect(self, best: Tensor, second: Tensor, lifetime: float) -> None:
        """Competitive Hebbian learning: age the winners' connections, join the pairs, prune."""
        k = self.num_neurons
        wins = torch.bincount(best, minlength=k)
        exists = self.age >= 0
        # each win ages every connection of the winner by one
        self.age += torch.where(exists, wins[:, None] + wins[None, :], 0)
        self.age[best, second] = 0
        self.age[second, best] = 0
        self.age[self.age > lifetime] = -1

    def fit(
        self,
        samples: int,
        batch: int = 256,
        generator: torch.Generator | None = None,
        density: str = "uniform",
        progress: bool = False,
        callback: Callable[[int, float], None] | None = None,
    ) -> SelfOrganisingLayer:
        """Learn from ``samples`` retinal images of point objects at random positions.

        Args:
            samples: how many images, in all.
            batch: images per step.
            generator: the source of every random position (default seeded with 0).
            density: where objects appear: ``"uniform"`` or ``"right"`` (3× denser in the right half).
            progress: show a progress bar.
            callback: called as ``callback(step, progress)`` after every step.
        """
        if samples < 1 or batch < 1:
            raise ValueError(f"samples and batch must be positive, got {samples} and {batch}")
        checks.choice("density", density, DENSITIES)
        generator = torch.Generator().manual_seed(0) if generator is None else generator
        steps = math.ceil(samples / batch)
        r = self.retina
        for step in tqdm(range(steps), desc="self-organising", unit="step", disable=not progress, leave=False):
            n = min(batch, samples - step * batch)
            positions = sample_positions(n, generator, density, r.low, r.high).to(self.weights.dtype)
            done = step / max(1, steps - 1)
            self.update(r(positions).flatten(1), done)
            if callback is not None:
                callback(step, done)
        return self

    # ---------------------------------------------------------------------- the layer
    def connections(self) -> Tensor:
        """``(U, 2)`` the learnt connections ``i < j``."""
        return torch.nonzero(torch.triu(self.age >= 0, diagonal=1))

    def centres(self) -> Tensor:
        """``(K, 2)`` filter centres: the weight-weighted mean of the pixel centres."""
        w = self.weights.clamp_min(0)
        return (w @ self.retina.centres.to(w.dtype)) / w.sum(1, keepdim=True)

    def widths(self) -> Tensor:
        """``(K,)`` filter widths: RMS distance of the weight from the centre, per axis."""
        w = self.weights.clamp_min(0)
        d2 = torch.cdist(self.centres(), self.retina.centres.to(w.dtype)) ** 2
        return ((w * d2).sum(1) / (2 * w.sum(1))).sqrt()

    def graph(self) -> LateralGraph:
        """The learnt lateral graph: nodes at the filter centres, the learnt connections."""
        return LateralGraph(self.centres(), self.connections())

    def geometry(self, cutoff: float = 1e-3) -> GeometryLayer:
        """The learnt layer as a :class:`~pda.geometry.GeometryLayer` (weights below ``cutoff`` of a
        filter's peak are zeroed, so that filters stay local)."""
        w = self.weights.clamp_min(0)
        w = w * (w >= cutoff * w.amax(1, keepdim=True))
        return GeometryLayer(w, self.graph())

    def is_connected(self) -> bool:
        """Whether the learnt connections join every neuron."""
        pairs = self.connections().cpu().numpy()
        k = self.num_neurons
        adj = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(k, k))
        return sp.csgraph.connected_components(adj, directed=False)[0] == 1

    # ---------------------------------------------------------------------- quality
    def quantisation_error(self, images: Tensor) -> float:
        """Mean Euclidean distance (not squared) between each image ``(B, P)`` and its best match."""
        images = images.flatten(1).to(self.weights.dtype)
        best, _ = self.winners(images)
        return float((images - self.weights[best]).norm(dim=1).mean())

    def topographic_error(self, images: Tensor) -> float:
        """Fraction of images whose best and second-best matches are not joined by a learnt connection."""
        best, second = self.winners(images.flatten(1).to(self.weights.dtype))
        return float((self.age[best, second] < 0).double().mean())

    def against_grid(self) -> dict:
        """The learnt layer against the ideal one (filters on the pixels, the 8-neighbour grid).

        Distances are in pixel spacings. Each neuron is assigned the pixel nearest its centre;
        a learnt connection is *in the grid* if it joins neurons on 8-adjacent pixels.

        Returns:
            ``precision`` (learnt connections in the grid), ``recall`` (grid connections between
            pixels that both hold a neuron, covered by a learnt one), the share of connections
            shorter than 1.5 spacings, the longest, the centre displacement (mean, 95th
            percentile, max), ``adjacent_pixels`` (share of 4-adjacent pixel pairs whose best
            neurons are the same or connected) and ``connected``.
        """
        r = self.retina
        h = r.spacing
        centres = self.centres()
        pix = torch.cdist(centres, r.centres.to(centres.dtype)).argmin(1)
        row, col = pix // r.size, pix % r.size
        pairs = self.connections()
        a, b = pairs[:, 0], pairs[:, 1]
        length = (centres[a] - centres[b]).norm(dim=1) / h
        step = torch.maximum((row[a] - row[b]).abs(), (col[a] - col[b]).abs())
        in_grid = step == 1
        held = torch.zeros(r.size * r.size, dtype=torch.bool)
        held[pix] = True
        grid = LateralGraph.image_grid(r.size)
        gp = grid.edges[: grid.num_edges // 2]
        both = held[gp[:, 0]] & held[gp[:, 1]]
        covered = torch.zeros(r.size * r.size, r.size * r.size, dtype=torch.bool)
        covered[pix[a[in_grid]], pix[b[in_grid]]] = True
        covered |= covered.T.clone()
        recall = covered[gp[both, 0], gp[both, 1]].double().mean() if bool(both.any()) else torch.tensor(0.0)
        displacement = (centres - r.centres.to(centres.dtype)[pix]).norm(dim=1) / h
        best_at = self.winners(r(r.centres.to(self.weights.dtype)).flatten(1))[0]  # (P,) best neuron per pixel
        across = torch.tensor([[p, p + 1] for p in range(r.size * r.size) if (p + 1) % r.size]
                              + [[p, p + r.size] for p in range(r.size * (r.size - 1))])  # fmt: skip
        na, nb = best_at[across[:, 0]], best_at[across[:, 1]]
        adjacent = ((na == nb) | (self.age[na, nb] >= 0)).double().mean()
        return {
            "connections": len(pairs),
            "precision": float(in_grid.double().mean()) if len(pairs) else 0.0,
            "recall": float(recall),
            "share_within_1_5": float((length <= 1.5).double().mean()) if len(pairs) else 0.0,
            "longest": float(length.max()) if len(pairs) else 0.0,
            "displacement_mean": float(displacement.mean()),
            "displacement_p95": float(displacement.quantile(0.95)),
            "displacement_max": float(displacement.max()),
            "adjacent_pixels": float(adjacent),
            "connected": self.is_connected(),
        }

    def extra_repr(self) -> str:
        """The sizes shown in the module's ``repr``."""
        return f"neurons={self.num_neurons}, similarity={self.similarity_name}, connections={len(self.connections())}"
