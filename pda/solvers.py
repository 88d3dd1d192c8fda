"""The planner's solvers: one blocked set's graph Poisson problem, prepared once, solved for any goal.

(1997 paper §5.1): with the connections of blocked nodes carrying nothing, the planner solves::

    (L + κ I) φ = s          on the free subgraph (κ = 0: grounded at one node per component)

for a batch of right-hand sides ``s``. Everything that depends on the graph and the blocked set
alone (component labels, ground nodes, free conductances and the solver's operator) is prepared
once in a :class:`Factorisation` (:meth:`pda.DiffusionPlanner.factor`), which serves every plant
and goal. It holds one of three solvers:

* :class:`DenseInverse`: the dense inverse of the grounded system ``A = L_free + Σ_g e_g e_gᵀ``
  (``A = L_free + κ I`` with a leak); a batch is one matrix product ``φ = s A⁻¹``.
* :class:`SparseCholesky`: a sparse Cholesky factor of the same ``A`` (float64): on the CPU
  CHOLMOD's supernodal factor (BLAS-blocked; cvxopt's wheels bundle CHOLMOD), solved many columns
  at a time (:mod:`pda.cholmod`); on CUDA (or where cvxopt's CHOLMOD is out of reach) cholespy's
  simplicial one; a batch is one pair of triangular solves.
* :class:`Spreading`: the papers' iterative activity spreading, damped Jacobi sweeps
  ``φ ← φ + ω D⁻¹ (s − L φ)`` (Chebyshev-accelerated with a leak), warm-started from a previous map.
"""

from __future__ import annotations

import ctypes
import warnings
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np
import scipy.sparse as sp
import torch
from cholespy import CholeskySolverD, MatrixType
from torch import Tensor

try:  # CHOLMOD with BLAS, supernodal: several times faster to factorise than cholespy's simplicial CHOLMOD
    from cvxopt import cholmod, spmatrix
except ImportError:  # no cvxopt wheel for this platform (see pyproject.toml): cholespy factorises on the CPU too
    cholmod = spmatrix = None

from pda.cholmod import ColumnSolver, library
from pda.graph import LateralGraph
from pda.threads import thread_count

#: spreading checks convergence before the first sweep and after every this many
CHECK_EVERY = 8
#: nodes from which CHOLMOD's solves run on torch's thread count at once (``PDA_THREADS`` overrides):
#: two at a time took 0.6–0.8× the time of one at 384²–1024² open grids and 1.1–1.8× at 32²–256²
PARALLEL_NODES = 2**17


class Solution(NamedTuple):
    """A solver's answer for ``B`` right-hand sides on ``K`` nodes.

    Attributes:
        potential: ``(B, K)`` the map ``φ`` (zero at every component's ground node without a leak).
        iterations: ``(B,)`` spreading sweeps until convergence (0 for the direct solvers).
        converged: ``(B,)`` bool: the map meets the tolerance (always true for the direct solvers).
    """

    potential: Tensor
    iterations: Tensor
    converged: Tensor

    @classmethod
    def exact(cls, potential: Tensor) -> Solution:
        """A direct solver's answer: ``potential (B, K)``, no sweeps, converged."""
        b, device = potential.shape[0], potential.device
        return cls(
            potential, torch.zeros(b, dtype=torch.long, device=device), torch.ones(b, dtype=torch.bool, device=device)
        )


class Solver(Protocol):
    """What every solver does for one blocked set: ``(L + κ) φ = s`` for a batch of ``s``."""

    def solve(self, rhs: Tensor, initial: Tensor | None = None) -> Solution:
        """Solve for every row of ``rhs``.

        Args:
            rhs: ``(B, K)`` right-hand sides ``s``, zero on blocked nodes and summing to zero on
                every component without a leak.
            initial: ``(B, K)`` warm start (spreading only; the direct solvers ignore it).
        """
        ...


@dataclass(eq=False)
class DenseInverse:
    """The direct solver with the dense inverse of the grounded system: ``φ = s A⁻¹`` (any device).

    Attributes:
        inverse: ``(K, K)`` the symmetric ``A⁻¹``, in the graph's dtype.
    """

    inverse: Tensor

    @classmethod
    def factorise(cls, a: sp.spmatrix, like: Tensor) -> DenseInverse:
        """Invert the grounded system ``a (K, K)`` through its Cholesky factor in float64.

        Args:
            a: the symmetric positive definite grounded system (scipy sparse).
            like: a tensor of the graph: ``A⁻¹`` takes its dtype and device.
        """
        dense = torch.tensor(a.toarray(), dtype=torch.float64, device=like.device)
        return cls(torch.cholesky_inverse(torch.linalg.cholesky(dense)).to(like.dtype))

    def solve(self, rhs: Tensor, initial: Tensor | None = None) -> Solution:
        """``φ = s A⁻¹ (B, K)`` for ``rhs (B, K)`` (see :meth:`Solver.solve`).

        Args:
            rhs: ``(B, K)`` right-hand sides.
            initial: ignored (an exact solve needs no start).
        """
        return Solution.exact(rhs @ self.inverse)  # A⁻¹ is symmetric


class _Supernodal:
    """CHOLMOD's supernodal factor ``P A Pᵀ = R Rᵀ`` of ``a (K, K)`` (CPU), factorised by cvxopt and
    solved by CHOLMOD many columns at a time (:class:`pda.cholmod.ColumnSolver`).

    Args:
        a: the symmetric positive definite system (scipy sparse).
        lib: the CHOLMOD that cvxopt links (:func:`pda.cholmod.library`).
        workers: threads solving at once.
    """

    #: right-hand sides per CHOLMOD call: 8–16 fill the BLAS-3 blocks (``bench_grid_planning.py``)
    COLUMNS = 8

    def __init__(self, a: sp.spmatrix, lib: ctypes.CDLL, workers: int):
        lower = sp.tril(a, format="coo")
        matrix = spmatrix(lower.data, lower.row.astype(np.int64), lower.col.astype(np.int64), a.shape)
        del lower  # CHOLMOD's analysis copies the matrix again: keep one copy at the peak
        self.factor = cholmod.symbolic(matrix, uplo="L")
        cholmod.numeric(matrix, self.factor)
        self.solver = ColumnSolver(lib, self.factor, columns=self.COLUMNS, workers=workers)

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """``(B, K)`` solutions of the float64 right-hand sides ``rhs (B, K)``."""
        return self.solver.solve(rhs)


def _cholmod() -> ctypes.CDLL | None:
    """CHOLMOD as cvxopt links it, or None: no cvxopt, or its CHOLMOD out of ctypes' reach."""
    return None if cholmod is None else library(cholmod.__file__)


class _Simplicial:
    """cholespy's simplicial factor of ``a (K, K)``, on the device of ``like`` (CPU or CUDA)."""

    def __init__(self, a: sp.spmatrix, like: Tensor):
        coo = a.tocoo()
        ij = [torch.as_tensor(v.astype(np.int64), device=like.device) for v in (coo.row, coo.col)]
        values = torch.as_tensor(coo.data, dtype=torch.float64, device=like.device)
        self.factor = CholeskySolverD(a.shape[0], *ij, values, MatrixType.COO)

    def solve(self, rhs: Tensor) -> Tensor:
        """``(B, K)`` solutions of the float64 right-hand sides ``rhs (B, K)``, on their device."""
        columns = rhs.T.contiguous()  # (K, B)
        solved = torch.zeros_like(columns)
        self.factor.solve(columns, solved)
        return solved.T


@dataclass(eq=False)
class SparseCholesky:
    """The direct solver with a sparse Cholesky factor ``P A Pᵀ = R Rᵀ`` of the grounded system (float64).

    On the CPU the factor is CHOLMOD's supernodal one (cvxopt), else cholespy's simplicial one
    (CUDA, or a platform without cvxopt): the same solutions to rounding.

    Attributes:
        factor: the prepared factor, on the graph's device.
    """

    factor: _Supernodal | _Simplicial

    @classmethod
    def factorise(cls, a: sp.spmatrix, like: Tensor) -> SparseCholesky:
        """Factorise the grounded system ``a (K, K)``.

        Args:
            a: the symmetric positive definite grounded system (scipy sparse).
            like: a tensor of the graph: the factor lives on its device.
        """
        lib = _cholmod() if like.device.type == "cpu" else None
        if lib is None:
            return cls(_Simplicial(a, like))
        k = a.shape[0]
        return cls(
            _Supernodal(a, lib, workers=thread_count(k) or (torch.get_num_threads() if k >= PARALLEL_NODES else 1))
        )

    def solve(self, rhs: Tensor, initial: Tensor | None = None) -> Solution:
        """``φ (B, K)`` by two triangular solves per row of ``rhs (B, K)``, in float64.

        Args:
            rhs: ``(B, K)`` right-hand sides.
            initial: ignored (an exact solve needs no start).
        """
        s = rhs.detach().to(torch.float64)
        if isinstance(self.factor, _Supernodal):
            solved = torch.from_numpy(self.factor.solve(s.numpy()))
        else:
            solved = self.factor.solve(s)
        return Solution.exact(solved.to(rhs.dtype))


class CsrLayout(NamedTuple):
    """The CSR layout of a graph's ``(K, K)`` edge matrix: built once per graph, filled per blocked set.

    Attributes:
        order: ``(E,)`` the edges in row-major order.
        crow: ``(K + 1,)`` where each row starts.
        col: ``(E,)`` the column (head node) of every stored edge.
    """

    order: Tensor
    crow: Tensor
    col: Tensor

    @classmethod
    def of(cls, graph: LateralGraph) -> CsrLayout:
        """The layout of ``graph``'s edges, on its device.

        Args:
            graph: the lateral graph.
        """
        k = graph.num_nodes
        order = torch.argsort(graph.source * k + graph.target)
        crow = torch.zeros(k + 1, dtype=torch.long, device=graph.source.device)
        crow[1:] = torch.cumsum(torch.bincount(graph.source, minlength=k), 0)
        return cls(order, crow, graph.target[order])

    def adjacency(self, weight: Tensor) -> tuple[Tensor, np.ndarray]:
        """The ``(K, K)`` CSR matrix of edge conductances ``weight (E,)`` and its component labels ``(K,)``.

        Args:
            weight: ``(E,)`` conductance of every edge, zero where a node is blocked.
        """
        k = self.crow.shape[0] - 1
        values = weight[self.order]
        with warnings.catch_warnings():  # "sparse CSR support is in beta": the product used here is stable
            warnings.simplefilter("ignore", UserWarning)
            adjacency = torch.sparse_csr_tensor(self.crow, self.col, values, (k, k))
        live = sp.csr_matrix(
            ((values > 0).cpu().numpy(), self.col.cpu().numpy(), self.crow.cpu().numpy()), shape=(k, k)
        )
        live.eliminate_zeros()
        return adjacency, sp.csgraph.connected_components(live, directed=False)[1]


@dataclass(eq=False, kw_only=True)
class Spreading:
    """The papers' activity spreading on the free subgraph, from zero or a warm start.

    Without a leak, damped Jacobi sweeps ``φ ← φ + ω D⁻¹ (s − L φ)`` (1997 paper §5.1: activity
    spreads along the free connections), grounded afterwards at every component's ground node.
    With a leak the Jacobi operator ``(D + κ)⁻¹ W`` has spectral radius at most
    ``ρ = max deg / (deg + κ) < 1``, and the sweeps are Chebyshev-accelerated with that bound
    (about √ of the sweeps). One sweep is one sparse product with the free conductances.

    Attributes:
        adjacency: ``(K, K)`` sparse CSR conductances ``W`` of the free edges.
        degree: ``(K, 1)`` total free conductance ``D`` of every node.
        ground_of: ``(K,)`` the ground node of every node's component.
        leak: ``κ >= 0``.
        relaxation: the Jacobi damping ``ω`` in (0, 1] (without a leak).
        tol: convergence tolerance on ``max |s − (L + κ) φ|``; with a leak, spreading also goes
            on until the activity has reached every node of the goal's component.
        max_sweeps: the sweeps after which a plan stops unconverged.
    """

    adjacency: Tensor
    degree: Tensor
    ground_of: Tensor
    leak: float
    relaxation: float
    tol: float
    max_sweeps: int

    def solve(self, rhs: Tensor, initial: Tensor | None = None) -> Solution:
        """Sweep until every map converged (checked first and every ``CHECK_EVERY`` sweeps) or ``max_sweeps``.

        Args:
            rhs: ``(B, K)`` right-hand sides ``s``.
            initial: ``(B, K)`` warm start (default zero); blocked nodes start at zero.
        """
        s = rhs.T  # (K, B): the sparse product wants nodes first
        phi = torch.zeros_like(s) if initial is None else initial.T * (self.degree.to(rhs.dtype) > 0)
        phi, iterations, converged = self._sweeps(s, phi)
        potential = phi.T
        if not self.leak:  # the unit map is fixed up to a constant per component
            potential = potential - potential.gather(1, self.ground_of.expand_as(potential))
        return Solution(potential, iterations, converged)

    def _sweeps(self, s: Tensor, phi: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Sweeps from ``phi (K, B)`` for ``s (K, B)``: the map ``(K, B)``, sweeps and convergence ``(B,)``."""
        adjacency, tiny = self.adjacency, torch.finfo(s.dtype).tiny
        connected = self.degree.to(s.dtype)  # (K, 1) free conductance per node
        degree = connected + self.leak
        inverse = 1 / degree.clamp_min(tiny) * (degree > 0)
        rho2 = float((connected / degree.clamp_min(tiny)).max()) ** 2 if self.leak else 0.0

        def residual(phi: Tensor) -> Tensor:  # s + W φ − (D + κ) φ
            return s + adjacency @ phi - degree * phi

        def error(phi: Tensor) -> Tensor:  # (B,) max |r|; with a leak, inf while activity has not reached a node
            r = residual(phi).abs()
            if self.leak:  # φ = 0 beside activity (values deep in the underflow range are left alone)
                r = torch.where((phi == 0) & (r > torch.finfo(phi.dtype).tiny * 1e12), torch.inf, r)
            return r.amax(0)

        previous, omega = phi, 1.0
        iterations = torch.zeros(s.shape[1], dtype=torch.long, device=s.device)
        done = torch.zeros(s.shape[1], dtype=torch.bool, device=s.device)
        sweeps = 0
        while True:
            now = (error(phi) <= self.tol) & ~done
            iterations[now] = sweeps
            done |= now
            if sweeps >= self.max_sweeps or bool(done.all()):
                break
            for _ in range(CHECK_EVERY):
                if self.leak:
                    # φ⁺ = φ⁻ + ω (φ + (D + κ)⁻¹ r − φ⁻),  ω ← 1 / (1 − ρ² ω / 4)      (Chebyshev semi-iteration)
                    omega = 1.0 if sweeps == 0 else 1 / (1 - rho2 / 2) if sweeps == 1 else 1 / (1 - rho2 * omega / 4)
                    phi, previous = previous + omega * (phi + inverse * residual(phi) - previous), phi
                else:
                    # φ ← φ + ω D⁻¹ (s − L φ)       (1997 paper §5.1: activity spreads along free connections)
                    phi = phi + self.relaxation * inverse * residual(phi)
                sweeps += 1
        iterations[~done] = sweeps
        return phi, iterations, done


@dataclass(eq=False, kw_only=True)
class Factorisation:
    """What one blocked set fixes: its components, free conductances and a prepared solver.

    :meth:`pda.DiffusionPlanner.factor` makes (and caches) one; hold it and pass it back as
    ``planner(source, sink, factorisation=f)`` to plan on its blocked set, or call :meth:`solve`.

    Attributes:
        key: the planner's cache key: blocked set, solver settings, dtype, device and graph state.
        blocked: ``(K,)`` bool blocked nodes.
        weight: ``(E,)`` conductance of every edge, zero where a node is blocked.
        labels: ``(K,)`` component label of every node (each blocked node is a component of its own).
        ground_of: ``(K,)`` the ground node of every node's component (its first node).
        connected: the free nodes form a single component.
        solver: the prepared :class:`DenseInverse`, :class:`SparseCholesky` or :class:`Spreading`.

    Example:
        A 3×3 grid with its centre blocked: the held factorisation plans as the blocked set does.

        >>> import torch
        >>> from pda import DiffusionPlanner, LateralGraph
        >>> planner = DiffusionPlanner(LateralGraph.image_grid(3))
        >>> held = planner.factor(torch.arange(9) == 4)
        >>> type(held.solver).__name__, held.connected
        ('DenseInverse', True)
        >>> source, sink = torch.eye(9)[[0]], torch.eye(9)[[8]]
        >>> plan = planner(source, sink, factorisation=held)
        >>> torch.equal(plan.potential, planner(source, sink, torch.arange(9) == 4).potential)
        True
    """

    key: tuple
    blocked: Tensor
    weight: Tensor
    labels: Tensor
    ground_of: Tensor
    connected: bool
    solver: Solver

    def solve(self, rhs: Tensor, initial: Tensor | None = None) -> Solution:
        """Solve ``(L + κ) φ = s`` on the free subgraph with the prepared solver.

        Args:
            rhs: ``(B, K)`` right-hand sides ``s``, zero on blocked nodes and summing to zero on
                every component without a leak.
            initial: ``(B, K)`` warm start (spreading only).
        """
        return self.solver.solve(rhs, initial)
