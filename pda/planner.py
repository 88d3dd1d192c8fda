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
import warnings
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import torch
from cholespy import CholeskySolverD, MatrixType
from torch import Tensor, nn

from pda import checks
from pda.graph import LateralGraph
from pda.status import Status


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
        return descend(self.graph, self.potential, start, self.blocked, self.leak > 0, max_steps)


@dataclass
class _Factor:
    """What one blocked set fixes: components, ground nodes and the factorised grounded system."""

    labels: Tensor  # (K,) component label per node
    ground_of: Tensor  # (K,) ground node of each node's component
    connected: bool  # the free nodes form a single component
    weight: Tensor  # (E,) conductance of every edge, zero where a node is blocked
    inverse: Tensor | None  # (K, K) dense A⁻¹, or None
    cholesky: CholeskySolverD | None  # sparse Cholesky factor of A (float64), or None
    adjacency: Tensor | None  # (K, K) sparse CSR conductances of the free edges, for spreading
    degree: Tensor | None  # (K, 1) total free conductance of every node, for spreading


def descend(
    graph: LateralGraph,
    potential: Tensor,
    start: Tensor,
    blocked: Tensor | None = None,
    relative: bool = False,
    max_steps: int | None = None,
) -> Tensor:
    """Follow the steepest descent of each map ``φ`` along free edges, all maps at once.

    Each step moves to the free neighbour with the largest drop ``(φ_a − φ_b) / ℓ_ab`` (ties go to
    the first edge). A walk ends at a node with no neighbour lower by more than ``1e-9`` of the
    map's range (the goal of a converged unit map: flow-free dead ends beside it hold its value up
    to rounding) or, with ``relative`` (leaky maps, whose values span many decades), by more than
    ``1e-9 |φ_a|``. Values fall strictly along a walk, so it ends within ``K`` steps.

    Args:
        potential: ``(B, K)`` activity maps.
        start: ``(B,)`` start node of each walk.
        blocked: ``(B, K)`` or ``(K,)`` bool blocked nodes (default none).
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
        self._cache: OrderedDict[tuple, _Factor] = OrderedDict()
        self._pattern: tuple[tuple, tuple[Tensor, Tensor, Tensor]] | None = None  # graph state, CSR layout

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

    # ------------------------------------------------------------------ factorisation
    def factor(self, blocked: Tensor) -> _Factor:
        """Components and (for ``"direct"``) the factorised grounded system for ``blocked (K,)``."""
        g = self.graph
        key: tuple = (blocked.cpu().numpy().tobytes(), self.method, self.dense, self.leak, g.positions.dtype)
        key += (g.positions.device, g.state())  # new conductances or edges (load_state_dict): a new key
        if key in self._cache:
            self._cache.move_to_end(key)
            return self._cache[key]
        inverse = cholesky = adjacency = degree = None
        device = g.positions.device
        weight = g.conductance * g.free_edges(blocked.to(device))
        if self.method == "spreading":
            adjacency, labels = self._adjacency(weight)
            first = np.unique(labels, return_index=True)[1]
            degree = g.divergence(weight[None]).T
        else:
            a, labels, first = g.grounded_laplacian(blocked, self.leak)
            if self.dense:
                a_dense = torch.tensor(a.toarray(), dtype=torch.float64, device=g.positions.device)
                inverse = torch.cholesky_inverse(torch.linalg.cholesky(a_dense)).to(g.positions.dtype)
            else:
                coo = a.tocoo()
                ij = [torch.as_tensor(v.astype(np.int64), device=g.positions.device) for v in (coo.row, coo.col)]
                values = torch.as_tensor(coo.data, dtype=torch.float64, device=g.positions.device)
                cholesky = CholeskySolverD(g.num_nodes, *ij, values, MatrixType.COO)
        entry = _Factor(
            labels=torch.as_tensor(labels, device=device),
            ground_of=torch.as_tensor(first[labels], device=device),
            connected=len(np.unique(labels[~blocked.cpu().numpy()])) <= 1,
            weight=weight,
            inverse=inverse,
            cholesky=cholesky,
            adjacency=adjacency,
            degree=degree,
        )
        self._cache[key] = entry
        if len(self._cache) > self.cache_size:
            self._cache.popitem(last=False)
        return entry

    def _adjacency(self, weight: Tensor) -> tuple[Tensor, np.ndarray]:
        """The ``(K, K)`` CSR matrix of edge conductances ``weight (E,)`` and its component labels.

        The CSR layout of the graph is built once; each blocked set only fills in its values.
        """
        g, k = self.graph, self.graph.num_nodes
        if self._pattern is None or self._pattern[0] != g.state():
            order = torch.argsort(g.source * k + g.target)
            crow = torch.zeros(k + 1, dtype=torch.long, device=weight.device)
            crow[1:] = torch.cumsum(torch.bincount(g.source, minlength=k), 0)
            self._pattern = g.state(), (order, crow, g.target[order])
        order, crow, col = self._pattern[1]
        values = weight[order]
        with warnings.catch_warnings():  # "sparse CSR support is in beta": the product used here is stable
            warnings.simplefilter("ignore", UserWarning)
            adjacency = torch.sparse_csr_tensor(crow, col, values, (k, k))
        live = sp.csr_matrix(((values > 0).cpu().numpy(), col.cpu().numpy(), crow.cpu().numpy()), shape=(k, k))
        live.eliminate_zeros()
        return adjacency, sp.csgraph.connected_components(live, directed=False)[1]

    # ------------------------------------------------------------------------ solving
    def forward(
        self, source: Tensor, sink: Tensor, blocked: Tensor | None = None, initial: Tensor | None = None
    ) -> Plan:
        """Plan from plant occupancy to goal occupancy.

        Args:
            source: ``(B, K)`` non-negative plant occupancy (normalised here to unit inflow).
            sink: ``(B, K)`` non-negative goal occupancy (normalised to unit outflow).
            blocked: ``(B, K)`` or ``(K,)`` bool blocked nodes (default none).
            initial: ``(B, K)`` warm start for ``"spreading"`` (e.g. the previous map).

        Raises:
            ValueError: wrong shapes, NaN or negative occupancies, a plant or goal whose
                occupancy falls only on blocked nodes.
        """
        g = self.graph
        k, dtype, device = g.num_nodes, g.positions.dtype, g.positions.device
        source, sink = checks.shaped("source", source, k).to(dtype), checks.shaped("sink", sink, k).to(dtype)
        b = source.shape[0]
        if sink.shape[0] != b:
            raise ValueError(f"source and sink batch sizes differ ({b} and {sink.shape[0]})")
        totals = source.sum(1), sink.sum(1)  # one pass each: finiteness, emptiness and normalisation
        for name, occ, total in (("source", source, totals[0]), ("sink", sink, totals[1])):
            if not bool(torch.isfinite(total).all()):  # NaN and ±inf survive a sum
                raise ValueError(f"{name} contains NaN or infinite values")
            if float(occ.amin()) < 0:
                raise ValueError("occupancies must be non-negative")
        if blocked is None:
            blocked = torch.zeros(k, dtype=torch.bool, device=device)
        if blocked.dtype != torch.bool or blocked.shape not in ((k,), (b, k)):
            raise ValueError(
                f"blocked must be a bool tensor of shape ({k},) or ({b}, {k}), "
                f"got {blocked.dtype} {tuple(blocked.shape)}"
            )
        blocked = blocked.to(device)
        if blocked.ndim == 2 and bool((blocked == blocked[0]).all()):
            blocked = blocked[0]
        if blocked.ndim == 1:  # one blocked set for the whole batch: one factorisation
            masks, which = blocked[None], torch.zeros(b, dtype=torch.long, device=device)
        else:
            masks, which = torch.unique(blocked, dim=0, return_inverse=True)
        factors = [self.factor(m) for m in masks]

        def per_plan(rows: Tensor) -> Tensor:  # one row per blocked set → (B, ·), or (1, ·) if shared
            return rows[which] if len(factors) > 1 else rows

        free = ~per_plan(masks)  # (B, K) or (1, K)
        if not bool(free.all()):
            source, sink = source * free, sink * free
            totals = source.sum(1), sink.sum(1)
        for name, total in (("plant", totals[0]), ("goal", totals[1])):
            empty = total <= 0
            if bool(empty.any()):
                raise ValueError(
                    f"plan {int(empty.nonzero()[0])}: the {name} occupies only blocked nodes "
                    "(it lies inside an obstacle)"
                )
        if len(factors) > 1 or not factors[0].connected:  # keep the plant's component only
            labels = per_plan(torch.stack([f.labels for f in factors]))
            same = labels == labels.expand(b, k).gather(1, source.argmax(1, keepdim=True))
            source, sink = source * same, sink * same
            totals = source.sum(1), sink.sum(1)
        reachable = totals[1] > 0
        source = source * (1 / totals[0])[:, None]  # a product with the reciprocal is faster than a quotient
        sink = sink * (1 / totals[1].clamp_min(torch.finfo(dtype).tiny))[:, None]
        rhs = -sink if self.leak else source - sink
        rhs = rhs * reachable[:, None] if not bool(reachable.all()) else rhs
        weight = per_plan(torch.stack([f.weight for f in factors]))  # (B, E) or (1, E)

        if initial is not None:
            initial = checks.as_batch("initial", initial, k).to(dtype).expand(b, k)
        potential, iterations, converged = self._solve(rhs, factors, which, initial)
        if self.method == "spreading" and not self.leak:
            ground_of = per_plan(torch.stack([f.ground_of for f in factors])).expand(b, k)
            potential = potential - potential.gather(1, ground_of)
        status = torch.full((b,), Status.OK.code, dtype=torch.long, device=device)
        status[~converged] = Status.NOT_CONVERGED.code
        status[~reachable] = Status.UNREACHABLE.code
        return Plan(potential, source, sink, blocked.expand(b, k), status, iterations, g, weight, self.leak)

    def _solve(
        self, rhs: Tensor, factors: list[_Factor], which: Tensor, initial: Tensor | None
    ) -> tuple[Tensor, Tensor, Tensor]:
        """Solve ``(L + κ) φ = s`` with each blocked set's cached factor: ``φ (B, K)``, sweeps and
        convergence per plan ``(B,)``."""
        solve = self._exact if self.method == "direct" else self._spread
        if len(factors) == 1:
            return solve(rhs, factors[0], initial)
        potential = torch.empty_like(rhs)
        iterations = torch.zeros(rhs.shape[0], dtype=torch.long, device=rhs.device)
        converged = torch.ones(rhs.shape[0], dtype=torch.bool, device=rhs.device)
        for m, f in enumerate(factors):
            rows = (which == m).nonzero().squeeze(1)
            potential[rows], iterations[rows], converged[rows] = solve(
                rhs[rows], f, None if initial is None else initial[rows]
            )
        return potential, iterations, converged

    @staticmethod
    def _exact(rhs: Tensor, f: _Factor, initial: Tensor | None) -> tuple[Tensor, Tensor, Tensor]:
        b = rhs.shape[0]
        done = torch.zeros(b, dtype=torch.long, device=rhs.device), torch.ones(b, dtype=torch.bool, device=rhs.device)
        if f.inverse is not None:
            return rhs @ f.inverse, *done  # A⁻¹ is symmetric
        assert f.cholesky is not None  # a direct factor holds A⁻¹ or its Cholesky factor
        columns = rhs.detach().T.to(torch.float64).contiguous()  # (K, B)
        solved = torch.zeros_like(columns)
        f.cholesky.solve(columns, solved)
        return solved.T.to(rhs.dtype), *done

    def _tolerance(self, dtype: torch.dtype) -> float:
        return self.tol if self.tol is not None else max(1e-9, 1000 * float(torch.finfo(dtype).eps))

    def _spread(self, rhs: Tensor, f: _Factor, initial: Tensor | None) -> tuple[Tensor, Tensor, Tensor]:
        """Spreading sweeps from ``initial`` (or zero), convergence checked first and every 8 sweeps.

        Without a leak, damped Jacobi ``φ ← φ + ω D⁻¹ (s − L φ)``. With a leak the Jacobi
        operator ``(D + κ)⁻¹ W`` has spectral radius at most ``ρ = max deg / (deg + κ) < 1``, and
        the sweeps are Chebyshev-accelerated with that bound (about √ of the sweeps). One sweep is
        one sparse product with the free conductances. Returns the (ungrounded) map ``(B, K)``,
        the sweeps per plan ``(B,)`` and whether each plan converged ``(B,)``.
        """
        assert f.degree is not None and f.adjacency is not None  # a spreading factor holds both
        adjacency = f.adjacency
        b = rhs.shape[0]
        s = rhs.T  # (K, B): the sparse product wants nodes first
        connected = f.degree.to(rhs.dtype)  # (K, 1) free conductance per node
        degree = connected + self.leak
        inverse = 1 / degree.clamp_min(torch.finfo(rhs.dtype).tiny) * (degree > 0)
        rho2 = float((connected / degree.clamp_min(torch.finfo(rhs.dtype).tiny)).max()) ** 2 if self.leak else 0.0

        def residual(phi: Tensor) -> Tensor:  # s + W φ − (D + κ) φ
            return s + adjacency @ phi - degree * phi

        def error(phi: Tensor) -> Tensor:  # (B,) max |r|; with a leak, inf while activity has not reached a node
            r = residual(phi).abs()
            if self.leak:  # φ = 0 beside activity (values deep in the underflow range are left alone)
                r = torch.where((phi == 0) & (r > torch.finfo(phi.dtype).tiny * 1e12), torch.inf, r)
            return r.amax(0)

        phi = torch.zeros_like(s) if initial is None else initial.T * (connected > 0)  # blocked nodes hold nothing
        previous, omega = phi, 1.0
        tol = self._tolerance(rhs.dtype)
        iterations = torch.zeros(b, dtype=torch.long, device=rhs.device)
        done = torch.zeros(b, dtype=torch.bool, device=rhs.device)
        sweeps = 0
        while True:
            now = (error(phi) <= tol) & ~done
            iterations[now] = sweeps
            done |= now
            if sweeps >= self.max_sweeps or bool(done.all()):
                break
            for _ in range(8):
                if self.leak:
                    # φ⁺ = φ⁻ + ω (φ + (D + κ)⁻¹ r − φ⁻),  ω ← 1 / (1 − ρ² ω / 4)      (Chebyshev semi-iteration)
                    omega = 1.0 if sweeps == 0 else 1 / (1 - rho2 / 2) if sweeps == 1 else 1 / (1 - rho2 * omega / 4)
                    phi, previous = previous + omega * (phi + inverse * residual(phi) - previous), phi
                else:
                    # φ ← φ + ω D⁻¹ (s − L φ)       (1997 paper §5.1: activity spreads along free connections)
                    phi = phi + self.relaxation * inverse * residual(phi)
                sweeps += 1
        iterations[~done] = sweeps
        return phi.T, iterations, done

    def extra_repr(self) -> str:
        backend = ("dense" if self.dense else "sparse") if self.method == "direct" else "-"
        return f"method={self.method}, backend={backend}"
