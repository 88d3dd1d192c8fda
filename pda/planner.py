"""The diffusion path planner: the equilibrium activity map of unit spreading on the lateral graph.

(1997 paper §5.1): unit total inflow enters at the nodes the plant occupies, unit total outflow
leaves at the nodes the goal occupies, and connections of blocked nodes carry nothing (a no-flux,
Neumann boundary). The settled activity ``φ`` solves the graph Poisson problem on the free
subgraph::

    L φ = s,     s = s_plant − s_goal,     Σ s_plant = Σ s_goal = 1

grounded at one node per connected component (``φ = 0`` there). ``φ`` is harmonic away from
source and sink, so its only maximum is at the plant and its only minimum at the goal: steepest
descent cannot get stuck. The flow along a directed edge ``a → b`` is ``w_ab (φ_a − φ_b)``.

Two solvers give the same map:

* ``"direct"``: an exact solve of the grounded system ``A = L_free + Σ_g e_g e_gᵀ``. The
  factorisation (a dense inverse for small graphs, a sparse Cholesky factor for large ones) is cached per
  blocked set and reused for every right-hand side while graph and obstacles stay the same.
* ``"spreading"``: the papers' iterative activity spreading, damped Jacobi sweeps
  ``φ ← φ + ω D⁻¹ (s − L φ)``, warm-started from a previous map for on-line replanning.

What one blocked set fixes is a :class:`~pda.solvers.Factorisation` (:meth:`DiffusionPlanner.factor`),
holding one solver of :mod:`pda.solvers`; a caller may hold it and plan with it again.

The plant's component is the one holding its most strongly occupied free node. A goal with no
occupancy in that component is **unreachable**: a status, with ``φ = 0`` and no flow.

**Leaky spreading** (``leak = κ > 0``). Activity is lost as it spreads,
the screened Poisson problem of the goal alone::

    (L + κ I) φ = −s_goal

``φ < 0`` on the goal's component and, at every other node, ``(deg_a + κ) φ_a = Σ_b w_ab φ_b``:
each node has a strictly lower neighbour, so descent still cannot get stuck and ends at the goal.
``−log(−φ)/√κ`` approaches the geodesic distance as κ grows (Varadhan's formula), so the descent
follows near-shortest paths instead of the wide detours of the unit map; the price is dynamic
range: ``|φ|`` falls like ``exp(−√(κ/D) d)`` with distance ``d`` (``D`` the lattice's diffusivity).
The map no longer depends on the plant, whose occupancy only decides reachability.
"""

from __future__ import annotations

import functools
from collections import OrderedDict
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch
from torch import Tensor, nn

from pda import checks
from pda.arrays import Array, along, clamp, tiny
from pda.graph import LateralGraph
from pda.solvers import CsrLayout, DenseInverse, Factorisation, Solution, SparseCholesky, Spreading
from pda.status import Status
from pda.threads import threads_for


@dataclass
class Plan:
    """The planner's answer for a batch of ``B`` plans on ``K`` nodes and ``E`` edges.

    Attributes:
        potential: ``(B, K)`` equilibrium activity ``φ`` (zero at each component's ground node
            and on components without plant).
        source: ``(B, K)`` the plant's inflow actually used (free nodes of its component, sums to 1).
        sink: ``(B, K)`` the goal's outflow actually used (sums to 1, or 0 when unreachable).
        blocked: ``(B, K)`` the blocked nodes.
        status: ``(B,)`` :class:`~pda.status.Status` codes: ``OK``, ``UNREACHABLE`` or ``NOT_CONVERGED``.
        iterations: ``(B,)`` spreading sweeps until convergence (0 for the direct solver).
        graph: the lateral graph planned on.
        weight: ``(B, E)`` or ``(1, E)`` conductance of every edge, zero where a node is blocked.
    """

    potential: Tensor
    source: Tensor
    sink: Tensor
    blocked: Tensor
    status: Tensor
    iterations: Tensor
    graph: LateralGraph
    weight: Tensor
    leak: float = 0.0

    @property
    def rhs(self) -> Tensor:
        """``(B, K)`` the right-hand side solved: ``s_plant − s_goal``, or ``−s_goal`` with a leak."""
        rhs = -self.sink if self.leak else self.source - self.sink
        return rhs * self.reachable[:, None]

    @functools.cached_property
    def flow(self) -> Tensor:
        """``(B, E)`` flow ``w_ab (φ_a − φ_b)`` along every directed edge (computed on first use)."""
        return self.graph.difference(self.potential).mul_(self.weight)

    @functools.cached_property
    def residual(self) -> Tensor:
        """``(B,)`` ``max |s − (L + κ) φ|`` over the nodes (computed on first use)."""
        return (self.rhs - self.graph.divergence(self.flow) - self.leak * self.potential).abs().amax(1)

    @property
    def reachable(self) -> Tensor:
        """``(B,)`` bool: the goal can be reached."""
        return self.status != Status.UNREACHABLE.code

    def statuses(self) -> list[Status]:
        """The status of every plan."""
        return Status.decode(self.status)

    def descend(self, start: Tensor, max_steps: int | None = None) -> Tensor:
        """Steepest-descent paths of every map from node ``start (B,)``; see :func:`descend`."""
        return descend(self.graph, self.potential, start, self.blocked, self.leak > 0, max_steps=max_steps)


def descend(
    graph: LateralGraph,
    potential: Tensor,
    start: Tensor,
    blocked: Tensor | None = None,
    relative: bool = False,
    *,
    max_steps: int | None = None,
) -> Tensor:
    """Follow the steepest descent of each map ``φ`` along free edges, all maps at once.

    Each step moves to the free neighbour with the largest drop ``(φ_a − φ_b) / ℓ_ab`` (ties go to
    the first edge). A walk ends at a node with no neighbour lower by more than ``1e-9`` of the
    map's range (the goal of a converged unit map: flow-free dead ends beside it hold its value up
    to rounding) or, with ``relative`` (leaky maps, whose values span many decades), by more than
    ``1e-9 |φ_a|``. Values fall strictly along a walk, so it ends within ``K`` steps.

    Args:
        graph: the lateral graph of the maps (``K`` nodes).
        potential: ``(B, K)`` activity maps.
        start: ``(B,)`` start node of each walk.
        blocked: ``(B, K)`` or ``(K,)`` bool blocked nodes (default none).
        relative: stop on drops below ``1e-9 |φ_a|`` instead of ``1e-9`` of the range (leaky maps).
        max_steps: stop every walk after this many steps (default ``K``: the whole descent).

    Returns:
        ``(B, T)`` visited nodes, ``start`` first, padded with ``−1`` after each walk's end.
    """
    phi = potential.detach()
    b, k = phi.shape
    device = phi.device
    e = graph.num_edges
    out = graph.out_edges  # (K, D), padded with E
    head = torch.cat([graph.target, graph.target.new_zeros(1)])
    positions = graph.positions.to(phi.dtype)
    free = None if blocked is None else ~blocked.to(device).expand(b, k)
    rows = torch.arange(b, device=device)[:, None]
    tol = None if relative else 1e-9 * (phi.amax(1) - phi.amin(1))
    node = start.to(device=device, dtype=torch.long).reshape(b)
    walking = torch.ones(b, dtype=torch.bool, device=device)
    steps = [node]
    for _ in range(k if max_steps is None else max_steps):
        edges = out[node]  # (B, D)
        heads = head[edges]
        length = (positions[heads] - positions[node][:, None]).norm(dim=2)  # (B, D); padding: 0, masked below
        valid = edges < e
        if free is not None:
            valid &= free[rows, heads]
        here = phi[rows[:, 0], node]
        drop = here[:, None] - phi.gather(1, heads)
        best = torch.where(valid, drop / length.clamp_min(torch.finfo(phi.dtype).tiny), -torch.inf).argmax(1, True)
        limit = 1e-9 * here.abs() if tol is None else tol  # tol is None exactly when relative
        walking &= valid.gather(1, best)[:, 0] & (drop.gather(1, best)[:, 0] > limit)
        if not bool(walking.any()):
            break
        node = torch.where(walking, heads.gather(1, best)[:, 0], node)
        steps.append(torch.where(walking, node, -1))
    return torch.stack(steps, 1)


def steepest_descent(graph: LateralGraph, potential: Tensor, start: int, blocked: Tensor | None = None) -> list[int]:
    """One descent path of the map ``potential (K,)`` from node ``start``, as a list of node indices."""
    nodes = descend(graph, potential[None], torch.tensor([int(start)]), None if blocked is None else blocked[None])
    return [int(n) for n in nodes[0] if n >= 0]


class DiffusionPlanner(nn.Module):
    """Batched diffusion planner on a lateral graph.

    Args:
        graph: the lateral graph (``K`` nodes, ``E`` directed edges).
        method: ``"direct"`` (exact, cached factorisation) or ``"spreading"`` (iterative).
        backend: for ``"direct"``: ``"dense"`` (cached ``A⁻¹``, one matrix product per batch, any
            device), ``"sparse"`` (cached sparse Cholesky factor, float64, CPU or CUDA) or ``"auto"`` (dense up to
            ``dense_limit`` nodes). Dense pays off when one blocked set serves many plans; for a
            new obstacle map at every call, sparse factorises faster.
        tol: convergence tolerance of spreading on ``max |s − (L + κ) φ|``; with a leak, spreading
            also goes on until the activity has reached every node of the goal's component (its
            far values are tiny, far below any absolute tolerance). Default
            ``max(1e-9, 1000 eps)`` of the dtype: 1.2e-4 in float32, 1e-9 in float64.
        max_sweeps: spreading stops here with status ``NOT_CONVERGED``.
        relaxation: Jacobi damping ``ω`` in (0, 1].
        cache_size: how many blocked sets keep their factorisation.
        leak: ``κ >= 0``; above zero the planner solves the leaky map ``(L + κ) φ = −s_goal``
            (see the module docstring).

    Example:
        A chain of three nodes, the plant on the first and the goal on the last: the unit of flow
        runs along both connections, so the map falls by one per connection and the descent
        reaches the goal.

        >>> import torch
        >>> from pda import LateralGraph
        >>> chain = LateralGraph(torch.tensor([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]), torch.tensor([[0, 1], [1, 2]]))
        >>> plan = DiffusionPlanner(chain)(torch.tensor([[1.0, 0.0, 0.0]]), torch.tensor([[0.0, 0.0, 1.0]]))
        >>> plan.potential.tolist(), plan.flow.tolist(), plan.statuses() == ["ok"]
        ([[0.0, -1.0, -2.0]], [[1.0, 1.0, -1.0, -1.0]], True)
        >>> plan.descend(torch.tensor([0])).tolist()
        [[0, 1, 2]]
    """

    METHODS = ("direct", "spreading")
    BACKENDS = ("auto", "dense", "sparse")
    #: the constructor's settings besides the graph, in order: what a checkpoint saves (:meth:`settings`)
    SETTINGS = ("method", "backend", "tol", "max_sweeps", "relaxation", "dense_limit", "cache_size", "leak")

    def __init__(
        self,
        graph: LateralGraph,
        method: str = "direct",
        backend: str = "auto",
        tol: float | None = None,
        max_sweeps: int = 100_000,
        relaxation: float = 0.9,
        dense_limit: int = 2500,
        cache_size: int = 32,
        leak: float = 0.0,
    ):
        super().__init__()
        self.graph = graph
        self.method = checks.choice("method", method, self.METHODS)
        self.backend = checks.choice("backend", backend, self.BACKENDS)
        if not 0 < relaxation <= 1:
            raise ValueError(f"relaxation must lie in (0, 1], got {relaxation}")
        if max_sweeps < 1:
            raise ValueError(f"max_sweeps must be positive, got {max_sweeps}")
        self.tol, self.max_sweeps, self.relaxation = tol, int(max_sweeps), float(relaxation)
        self.dense_limit, self.cache_size = int(dense_limit), int(cache_size)
        if not 0 <= leak < float("inf"):
            raise ValueError(f"leak must be a finite number >= 0, got {leak}")
        self.leak = float(leak)
        self._cache: OrderedDict[tuple, Factorisation] = OrderedDict()
        self._pattern: tuple[tuple, CsrLayout] | None = None  # graph state, CSR layout

    def settings(self) -> dict:
        """The constructor's settings (``SETTINGS``): ``DiffusionPlanner(graph, **p.settings())`` is ``p`` again."""
        return {name: getattr(self, name) for name in self.SETTINGS}

    def _apply(self, fn, recurse=True):  # buffers move or change dtype: factorisations are stale
        self._cache.clear()
        self._pattern = None
        return super()._apply(fn, recurse)

    @property
    def dense(self) -> bool:
        """Whether the direct solver uses the dense inverse."""
        return self.backend == "dense" or (self.backend == "auto" and self.graph.num_nodes <= self.dense_limit)

    def _key(self, blocked: Tensor) -> tuple:
        """The cache key of ``blocked (K,)``: blocked set, solver settings, dtype, device and graph state."""
        g = self.graph
        if self.method == "spreading":
            solver: tuple = ("spreading", self.relaxation, self.tol, self.max_sweeps)
        else:
            solver = ("dense" if self.dense else "sparse",)
        key = (blocked.cpu().numpy().tobytes(), solver, self.leak, g.positions.dtype, g.positions.device)
        return key + (g.state(),)  # new conductances or edges (load_state_dict): a new key

    # ------------------------------------------------------------------ factorisation
    def factor(self, blocked: Tensor) -> Factorisation:
        """The prepared solver of the blocked set ``blocked (K,)``, cached while graph and settings stay.

        Args:
            blocked: ``(K,)`` bool blocked nodes.

        Returns:
            The :class:`~pda.solvers.Factorisation` (components, free conductances and the dense
            inverse, sparse Cholesky factor or spreading operator); ``planner(source, sink,
            factorisation=f)`` plans with it.
        """
        key = self._key(blocked)
        if key in self._cache:
            self._cache.move_to_end(key)
            return self._cache[key]
        entry = self._prepare(blocked.to(self.graph.positions.device, copy=True), key)
        self._cache[key] = entry
        if len(self._cache) > self.cache_size:
            self._cache.popitem(last=False)
        return entry

    def _prepare(self, blocked: Tensor, key: tuple) -> Factorisation:
        """Build the factorisation of ``blocked (K,)`` (on the graph's device) under ``key``."""
        g = self.graph
        weight = g.conductance * g.free_edges(blocked)
        labels, ground_of, solver = self._spreading(weight) if self.method == "spreading" else self._direct(blocked)
        return Factorisation(
            key=key,
            blocked=blocked,
            weight=weight,
            labels=torch.as_tensor(labels, device=blocked.device),
            ground_of=ground_of,
            connected=len(np.unique(labels[~blocked.cpu().numpy()])) <= 1,
            solver=solver,
        )

    def _direct(self, blocked: Tensor) -> tuple[np.ndarray, Tensor, DenseInverse | SparseCholesky]:
        """Component labels ``(K,)``, ground nodes ``(K,)`` and the factorised grounded system of ``blocked``."""
        g = self.graph
        a, labels, ground = g.grounded_laplacian(blocked, self.leak)
        solver = (DenseInverse if self.dense else SparseCholesky).factorise(a, g.positions)
        return labels, torch.as_tensor(ground[labels], device=blocked.device), solver

    def _spreading(self, weight: Tensor) -> tuple[np.ndarray, Tensor, Spreading]:
        """Component labels ``(K,)``, ground nodes ``(K,)`` and the sweep operator of the free ``weight (E,)``."""
        adjacency, labels = self._layout().adjacency(weight)
        ground_of = torch.as_tensor(np.unique(labels, return_index=True)[1][labels], device=weight.device)
        degree = self.graph.divergence(weight[None]).T  # (K, 1)
        tol = self._tolerance(self.graph.positions.dtype)
        spreading = Spreading(
            adjacency=adjacency,
            degree=degree,
            ground_of=ground_of,
            leak=self.leak,
            relaxation=self.relaxation,
            tol=tol,
            max_sweeps=self.max_sweeps,
        )
        return labels, ground_of, spreading

    def _layout(self) -> CsrLayout:
        """The CSR layout of the graph's edges, built once per graph state (each blocked set fills in values)."""
        state = self.graph.state()
        if self._pattern is None or self._pattern[0] != state:
            self._pattern = state, CsrLayout.of(self.graph)
        return self._pattern[1]

    def _tolerance(self, dtype: torch.dtype) -> float:
        """Spreading's tolerance: ``tol``, or by default ``max(1e-9, 1000 eps)`` of ``dtype``."""
        return self.tol if self.tol is not None else max(1e-9, 1000 * float(torch.finfo(dtype).eps))

    # ------------------------------------------------------------------------ solving
    def forward(
        self,
        source: Tensor,
        sink: Tensor,
        blocked: Tensor | None = None,
        initial: Tensor | None = None,
        *,
        factorisation: Factorisation | None = None,
    ) -> Plan:
        """Plan from plant occupancy to goal occupancy.

        Args:
            source: ``(B, K)`` non-negative plant occupancy (normalised here to unit inflow).
            sink: ``(B, K)`` non-negative goal occupancy (normalised to unit outflow).
            blocked: ``(B, K)`` or ``(K,)`` bool blocked nodes (default none).
            initial: ``(B, K)`` warm start for ``"spreading"`` (e.g. the previous map).
            factorisation: a factorisation from :meth:`factor` to plan with (its blocked set for
                every plan), instead of ``blocked``.

        Raises:
            ValueError: wrong shapes, NaN or negative occupancies, a plant or goal whose
                occupancy falls only on blocked nodes, both ``blocked`` and ``factorisation``, or
                a factorisation this planner would not make now (other settings or graph state).
        """
        g = self.graph
        occupancy = self._occupancy(source, sink)
        with threads_for(occupancy.source.shape[0]):
            batch = self._batch(blocked, occupancy.source.shape[0], factorisation)
            free = ~batch.per_plan(batch.masks)  # (B, K) or (1, K)
            labels = None
            if len(batch.factors) > 1 or not batch.factors[0].connected:
                labels = batch.per_plan(torch.stack([f.labels for f in batch.factors])).expand_as(occupancy.source)
            source, sink, reachable = occupancy.restricted(
                (free, free), None if labels is None else (labels, labels)
            ).normalised()
            rhs = -sink if self.leak else source - sink
            rhs = rhs * reachable[:, None] if not bool(reachable.all()) else rhs
            if initial is not None:
                initial = checks.as_batch("initial", initial, g.num_nodes).to(rhs.dtype).expand_as(rhs)
            solution = batch.solve(rhs, initial)
            status = _status(solution, reachable)
            weight = batch.per_plan(torch.stack([f.weight for f in batch.factors]))  # (B, E) or (1, E)
            return Plan(
                solution.potential, source, sink, batch.blocked, status, solution.iterations, g, weight, self.leak
            )

    def _occupancy(self, source: Tensor, sink: Tensor) -> Occupancies:
        """Plant and goal occupancies ``(B, K)`` checked and in the graph's dtype, with their totals."""
        g = self.graph
        k, dtype = g.num_nodes, g.positions.dtype
        source, sink = checks.shaped("source", source, k).to(dtype), checks.shaped("sink", sink, k).to(dtype)
        if sink.shape[0] != source.shape[0]:
            raise ValueError(f"source and sink batch sizes differ ({source.shape[0]} and {sink.shape[0]})")
        occupancy = Occupancies.of(source, sink)  # one pass each: checks and normalisation
        for name, occ, total in (("source", source, occupancy.plant), ("sink", sink, occupancy.goal)):
            if not bool(torch.isfinite(total).all()):  # NaN and ±inf survive a sum
                raise ValueError(f"{name} contains NaN or infinite values")
            if float(occ.amin()) < 0:
                raise ValueError("occupancies must be non-negative")
        return occupancy

    def _batch(self, blocked: Tensor | None, b: int, factorisation: Factorisation | None) -> _Batch:
        """The factorisations of ``b`` plans: one per distinct blocked set, or the caller's."""
        g = self.graph
        k, device = g.num_nodes, g.positions.device
        first = torch.zeros(b, dtype=torch.long, device=device)
        if factorisation is not None:
            if blocked is not None:
                raise ValueError("give blocked or factorisation, not both")
            if factorisation.key != self._key(factorisation.blocked):
                raise ValueError("the factorisation is stale: other planner settings or graph; call factor() again")
            return _Batch([factorisation], factorisation.blocked[None], first, factorisation.blocked.expand(b, k))
        blocked = self._blocked(blocked, b)
        if blocked.ndim == 1:  # one blocked set for the whole batch: one factorisation
            masks, which = blocked[None], first
        else:
            masks, which = torch.unique(blocked, dim=0, return_inverse=True)
        return _Batch([self.factor(m) for m in masks], masks, which, blocked.expand(b, k))

    def _blocked(self, blocked: Tensor | None, b: int) -> Tensor:
        """``blocked`` checked, on the graph's device: ``(K,)`` when one set serves all ``b`` plans, else ``(B, K)``."""
        g = self.graph
        k, device = g.num_nodes, g.positions.device
        if blocked is None:
            return torch.zeros(k, dtype=torch.bool, device=device)
        if blocked.dtype != torch.bool or blocked.shape not in ((k,), (b, k)):
            raise ValueError(
                f"blocked must be a bool tensor of shape ({k},) or ({b}, {k}), "
                f"got {blocked.dtype} {tuple(blocked.shape)}"
            )
        blocked = blocked.to(device)
        if blocked.ndim == 2 and bool((blocked == blocked[0]).all()):
            blocked = blocked[0]
        return blocked

    def extra_repr(self) -> str:
        """The method and, for ``"direct"``, the backend in use."""
        backend = ("dense" if self.dense else "sparse") if self.method == "direct" else "-"
        return f"method={self.method}, backend={backend}"


class Occupancies(NamedTuple):
    """Plant and goal occupancies ``(B, ·)`` and their totals ``(B,)``: on all ``K`` nodes, or
    each on nodes of its own (the plant's and the goal's support, :mod:`pda.local`); tensors, or
    numpy arrays (:mod:`pda.arrays`)."""

    source: Array
    sink: Array
    plant: Array
    goal: Array

    @classmethod
    def of(cls, source: Array, sink: Array) -> Occupancies:
        """The occupancies ``source, sink`` with their totals."""
        return cls(source, sink, source.sum(1), sink.sum(1))

    def masked(self, source: Array, sink: Array) -> Occupancies:
        """The occupancies on the nodes kept by the bool masks ``source`` and ``sink`` only."""
        return Occupancies.of(self.source * source, self.sink * sink)

    def restricted(self, free: tuple[Array, Array] | None, labels: tuple[Array, Array] | None) -> Occupancies:
        """The occupancies on the free nodes of the plant's component (holding its most occupied free node).

        Args:
            free: bool masks of the free nodes among the plant's and the goal's nodes (None: none is blocked).
            labels: the component labels of those nodes (None: the free nodes form one component).

        Raises:
            ValueError: a plant or goal occupies only blocked nodes.
        """
        occupancy = self if free is None or all(bool(mask.all()) for mask in free) else self.masked(*free)
        for name, total in (("plant", occupancy.plant), ("goal", occupancy.goal)):
            empty = total <= 0
            if bool(empty.any()):
                raise ValueError(
                    f"plan {int(empty.nonzero()[0][0])}: the {name} occupies only blocked nodes "
                    "(it lies inside an obstacle)"
                )
        if labels is None:
            return occupancy
        plant = along(labels[0], occupancy.source.argmax(1)[:, None])
        return occupancy.masked(labels[0] == plant, labels[1] == plant)

    def normalised(self) -> tuple[Array, Array, Array]:
        """Unit plant inflow and unit goal outflow ``(B, ·)`` (zero when the goal is off the plant's
        component), and whether each goal is reachable ``(B,)``."""
        reachable = self.goal > 0
        source = self.source * (1 / self.plant)[:, None]  # a product with the reciprocal is faster than a quotient
        sink = self.sink * (1 / clamp(self.goal, tiny(self.sink.dtype)))[:, None]
        return source, sink, reachable


@dataclass
class _Batch:
    """The factorisations serving a batch of ``B`` plans: one per distinct blocked set.

    Attributes:
        factors: the factorisations.
        masks: ``(M, K)`` their blocked sets.
        which: ``(B,)`` the factorisation of every plan.
        blocked: ``(B, K)`` every plan's blocked nodes.
    """

    factors: list[Factorisation]
    masks: Tensor
    which: Tensor
    blocked: Tensor

    def per_plan(self, rows: Tensor) -> Tensor:
        """``rows (M, ·)``, one per factorisation, as ``(B, ·)``, or ``(1, ·)`` when one serves all."""
        return rows[self.which] if len(self.factors) > 1 else rows

    def solve(self, rhs: Tensor, initial: Tensor | None) -> Solution:
        """Solve every plan's ``(L + κ) φ = s`` (``rhs (B, K)``) with its own factorisation."""
        if len(self.factors) == 1:
            return self.factors[0].solve(rhs, initial)
        b, device = rhs.shape[0], rhs.device
        potential = torch.empty_like(rhs)
        iterations = torch.zeros(b, dtype=torch.long, device=device)
        converged = torch.ones(b, dtype=torch.bool, device=device)
        for m, f in enumerate(self.factors):
            rows = (self.which == m).nonzero().squeeze(1)
            potential[rows], iterations[rows], converged[rows] = f.solve(
                rhs[rows], None if initial is None else initial[rows]
            )
        return Solution(potential, iterations, converged)


def _status(solution: Solution, reachable: Tensor) -> Tensor:
    """``(B,)`` status codes: ``OK``, ``NOT_CONVERGED`` or (first of all) ``UNREACHABLE``."""
    status = torch.full_like(solution.iterations, Status.OK.code)
    status[~solution.converged] = Status.NOT_CONVERGED.code
    status[~reachable] = Status.UNREACHABLE.code
    return status
