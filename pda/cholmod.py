"""CHOLMOD's multi-column solve on cvxopt's factor, called through ctypes.

cvxopt exposes CHOLMOD's factorisation but solves one column at a time (``cholmod.solve``) or
four (``cholmod.spsolve``), which leaves the supernodal factor's BLAS-3 blocks unused.
:class:`ColumnSolver` calls CHOLMOD's own ``cholmod_l_solve2`` on the factor cvxopt made, with
many right-hand sides at once, from a few threads at a time (each with its own CHOLMOD
workspace; the factor is only read), into the caller's array. The library is the one cvxopt's
extension module is linked to, so the factor and the solve come from the same build.

A right-hand side with few non-zeros (a planner's goal) needs little of the forward solve
``L y = P b``: ``y`` is non-zero only on the supernodes that the non-zeros' supernodes lead to in
the elimination tree (their *reach*, about 2 % of a grid's nodes and 20 % of ``L`` for a block of
8 one-hot columns). Where the factor's layout is known (CHOLMOD 3, cvxopt's wheels) the forward
solve runs on the reach alone (:class:`Supernodes`, with the BLAS CHOLMOD itself calls), CHOLMOD
solves ``Lᵀ z = y`` (``sys = Lt``), and ``x = Pᵀ z`` is a gather.

:func:`library` returns None where that library or its symbols cannot be reached (a cvxopt
built another way): the caller then uses another factor.
"""

from __future__ import annotations

import ctypes
import functools
import threading
import weakref
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

#: CHOLMOD's ``sys`` for ``A x = b`` and ``Lᵀ x = b``, and its ``xtype`` for real values
_SOLVE_A, _SOLVE_LT, _REAL = 0, 5, 1
#: the CHOLMOD major version whose ``cholmod_factor`` layout :class:`_Factor` spells out
_LAYOUT_VERSION = 3
#: a right-hand side whose non-zeros lead through more supernodes than this (summed over them) is
#: solved whole (``sys = A``): the forward solve on the reach makes two BLAS calls per supernode
REACH_SUPERNODES = 1024
#: bytes reserved for a ``cholmod_common`` (about 2.5 KiB in CHOLMOD 3–5): room to spare
_COMMON_BYTES = 1 << 16


class _Dense(ctypes.Structure):
    """CHOLMOD's ``cholmod_dense``: a column-major ``nrow × ncol`` array with leading dimension ``d``."""

    _fields_ = [
        ("nrow", ctypes.c_size_t),
        ("ncol", ctypes.c_size_t),
        ("nzmax", ctypes.c_size_t),
        ("d", ctypes.c_size_t),
        ("x", ctypes.c_void_p),
        ("z", ctypes.c_void_p),
        ("xtype", ctypes.c_int),
        ("dtype", ctypes.c_int),
    ]


class _Factor(ctypes.Structure):
    """The head of CHOLMOD 3's ``cholmod_factor`` (``cholmod_core.h``), through the flags."""

    _fields_ = [
        *((name, ctypes.c_size_t) for name in ("n", "minor")),
        *((name, ctypes.c_void_p) for name in ("Perm", "ColCount", "IPerm")),
        ("nzmax", ctypes.c_size_t),
        *((name, ctypes.c_void_p) for name in ("p", "i", "x", "z", "nz", "next", "prev")),
        *((name, ctypes.c_size_t) for name in ("nsuper", "ssize", "xsize", "maxcsize", "maxesize")),
        *((name, ctypes.c_void_p) for name in ("super", "pi", "px", "s")),
        *((name, ctypes.c_int) for name in ("ordering", "is_ll", "is_super", "is_monotonic", "itype", "xtype")),
        ("dtype", ctypes.c_int),
    ]


_DensePointer = ctypes.POINTER(_Dense)
_Handle = ctypes.POINTER(_DensePointer)
_void = ctypes.c_void_p
#: the CHOLMOD functions used, with their arguments (all return an int: true on success)
_SIGNATURES = {
    "cholmod_l_start": [_void],
    "cholmod_l_finish": [_void],
    "cholmod_l_free_dense": [_Handle, _void],
    # sys, L, B, Bset, &X, &Xset, &Y, &E, Common
    "cholmod_l_solve2": [ctypes.c_int, _void, _DensePointer, _void, _Handle, _void, _Handle, _Handle, _void],
}
_int = ctypes.POINTER(ctypes.c_int)
_double = ctypes.POINTER(ctypes.c_double)
_char = ctypes.c_char_p
#: what the forward solve on the reach needs besides (each returns nothing; Fortran BLAS)
_OPTIONAL = {
    "cholmod_l_version": (ctypes.c_int, [ctypes.POINTER(ctypes.c_int * 3)]),
    # side, uplo, transa, diag, m, n, alpha, A, lda, B, ldb
    "dtrsm_": (None, [_char, _char, _char, _char, _int, _int, _double, _void, _int, _void, _int]),
    # transa, transb, m, n, k, alpha, A, lda, B, ldb, beta, C, ldc
    "dgemm_": (None, [_char, _char, _int, _int, _int, _double, _void, _int, _void, _int, _double, _void, _int]),
}


#: Python's capsule accessors, typed here (not on ``ctypes.pythonapi``'s shared functions)
_capsule_name = ctypes.PYFUNCTYPE(ctypes.c_char_p, ctypes.py_object)(("PyCapsule_GetName", ctypes.pythonapi))
_capsule_pointer = ctypes.PYFUNCTYPE(ctypes.c_void_p, ctypes.py_object, ctypes.c_char_p)(
    ("PyCapsule_GetPointer", ctypes.pythonapi)
)


class _Workspace:
    """One thread's CHOLMOD state: its ``cholmod_common`` and the solve's reusable ``Y, E``."""

    def __init__(self, lib: ctypes.CDLL):
        self.common = ctypes.create_string_buffer(_COMMON_BYTES)
        if not lib.cholmod_l_start(self.common):
            raise OSError("cholmod_l_start failed")
        self.handles = [_DensePointer(), _DensePointer()]  # Y, E: CHOLMOD allocates, reuses and frees them
        self._buffers: tuple[np.ndarray, np.ndarray] | None = None
        weakref.finalize(self, _Workspace._free, lib, self.common, self.handles)

    def buffers(self, order: int, scratch: int) -> tuple[np.ndarray, np.ndarray]:
        """A ``(order,)`` row and ``scratch`` values for the forward solve, kept for the next call."""
        if self._buffers is None or self._buffers[0].size < order or self._buffers[1].size < scratch:
            self._buffers = np.empty(order), np.empty(scratch)
        return self._buffers[0][:order], self._buffers[1][:scratch]

    @staticmethod
    def _free(lib: ctypes.CDLL, common: ctypes.Array, handles: list) -> None:
        for handle in handles:
            lib.cholmod_l_free_dense(ctypes.byref(handle), common)
        lib.cholmod_l_finish(common)


def _dense(rows: np.ndarray) -> _Dense:
    """A row-major float64 ``(b, K)`` array as CHOLMOD's column-major ``K × b`` (its memory, not a copy)."""
    b, k = rows.shape
    return _Dense(k, b, b * k, k, rows.ctypes.data, None, _REAL, 0)


def _view(address: int, count: int, kind: Any) -> np.ndarray:
    """``count`` values of the ctypes type ``kind`` at ``address``, as a read-only numpy view (not a copy)."""
    view = np.ctypeslib.as_array((kind * count).from_address(address))
    view.setflags(write=False)
    return view


class Supernodes:
    """The supernodal structure of a CHOLMOD 3 factor ``P A Pᵀ = L Lᵀ``, read in place, and the
    forward solve ``L y = P b`` on the reach of ``b``'s non-zeros.

    Supernode ``s`` holds the columns ``first[s] … first[s + 1] − 1`` of ``L``; its rows are
    ``rows[row_start[s] … row_start[s + 1] − 1]`` (its own columns first), its values a column-major
    block of that many rows at ``value_start[s]``. Supernodes are numbered children first.

    Attributes:
        order: ``K``.
        first, row_start, value_start: ``(S + 1,)`` each (CHOLMOD's ``super``, ``pi``, ``px``).
        rows: the row indices of every supernode (``s``).
        parent: ``(S,)`` each supernode's parent in the elimination tree, −1 at a root.
        supernode: ``(K,)`` the supernode of each permuted column.
        position: ``(K,)`` where each node lies in the permuted order (``P``'s inverse).
    """

    def __init__(self, factor: _Factor, owner: object):
        k, count = factor.n, factor.nsuper
        self.owner = owner  # the factor's memory lives as long as its owner (cvxopt's capsule)
        self.order, self.values = k, factor.x
        self.first, self.row_start, self.value_start = (
            _view(address, count + 1, ctypes.c_int64) for address in (factor.super, factor.pi, factor.px)
        )
        self.rows = _view(factor.s, factor.ssize, ctypes.c_int64)
        self.position = np.empty(k, np.int64)
        self.position[_view(factor.Perm, k, ctypes.c_int64)] = np.arange(k)
        width, height = np.diff(self.first), np.diff(self.row_start)
        self.supernode = np.repeat(np.arange(count), width)
        self.parent = np.full(count, -1)
        below = height > width  # the parent holds the first row below the diagonal block
        self.parent[below] = self.supernode[self.rows[self.row_start[:-1][below] + width[below]]]
        self.width, self.below = width, height - width
        self.depth = np.ones(count, np.int64)  # supernodes from each to its root, itself included
        for child in range(count - 1, -1, -1):  # parents come after their children
            if self.parent[child] >= 0:
                self.depth[child] += self.depth[self.parent[child]]

    @classmethod
    def read(cls, lib: ctypes.CDLL, pointer: int, owner: object) -> Supernodes | None:
        """The structure of the factor at ``pointer``, which ``owner`` keeps alive; None unless the
        library is CHOLMOD 3 with the BLAS symbols (:data:`_OPTIONAL`) and the factor a real
        supernodal ``L Lᵀ`` with 64-bit indices."""
        version = (ctypes.c_int * 3)()
        if not all(hasattr(lib, symbol) for symbol in _OPTIONAL):  # typed by :func:`library` when all are there
            return None
        if lib.cholmod_l_version(ctypes.byref(version)) // 1000 != _LAYOUT_VERSION:
            return None
        factor = _Factor.from_address(pointer)
        if (factor.is_super, factor.is_ll, factor.itype, factor.xtype, factor.dtype) != (1, 1, 2, _REAL, 0):
            return None
        return cls(factor, owner)

    def reach(self, nodes: np.ndarray) -> np.ndarray:
        """The supernodes on the elimination-tree paths from those of ``nodes`` to a root, ascending."""
        seen: set[int] = set()
        for s in np.unique(self.supernode[self.position[nodes]]).tolist():
            while s >= 0 and s not in seen:
                seen.add(s)
                s = int(self.parent[s])
        return np.array(sorted(seen), dtype=np.int64)

    def path_lengths(self, nonzeros: list[np.ndarray | None]) -> np.ndarray:
        """``(B,)`` for right-hand sides with non-zeros at ``nonzeros`` (nodes, one array each; None:
        too many to count): the supernodes on the paths from each one's non-zeros to a root, summed
        (a bound on its reach, shared supernodes counted once per path)."""
        return np.array(
            [np.inf if nodes is None else self.depth[self.supernode[self.position[nodes]]].sum() for nodes in nonzeros]
        )

    def forward(self, lib: ctypes.CDLL, y: np.ndarray, reach: np.ndarray, scratch: np.ndarray) -> None:
        """``y ← L⁻¹ y`` for ``y (b, K)`` (rows: the permuted right-hand sides) that is zero outside
        the supernodes ``reach``; ``scratch`` holds ``b`` times the most rows below a diagonal block."""
        need = y.shape[0] * int(self.below.max(initial=0)) if y.ndim == 2 else 0
        if y.ndim != 2 or y.shape[1] != self.order or y.dtype != np.float64 or not y.flags.c_contiguous:
            raise ValueError(f"y must be a C-contiguous float64 (b, {self.order}) array; got {y.dtype} {y.shape}")
        if scratch.dtype != np.float64 or scratch.size < need:
            raise ValueError(f"scratch must hold {need} float64 values; got {scratch.size} {scratch.dtype}")
        b, k = y.shape
        one, zero = ctypes.byref(ctypes.c_double(1.0)), ctypes.byref(ctypes.c_double(0.0))
        columns, lead = ctypes.byref(ctypes.c_int(b)), ctypes.byref(ctypes.c_int(k))
        for s in reach.tolist():
            width, below, height = int(self.width[s]), int(self.below[s]), int(self.width[s] + self.below[s])
            block, part = self.values + 8 * int(self.value_start[s]), y.ctypes.data + 8 * int(self.first[s])
            rows = ctypes.byref(ctypes.c_int(height))
            # y₁ ← L₁₁⁻¹ y₁ on the supernode's own columns, then y₂ ← y₂ − L₂₁ y₁ on the rows below
            lib.dtrsm_(b"L", b"L", b"N", b"N", ctypes.byref(ctypes.c_int(width)), columns, one, block, rows, part, lead)
            if below:
                m, w, t = ctypes.byref(ctypes.c_int(below)), ctypes.byref(ctypes.c_int(width)), scratch.ctypes.data
                lib.dgemm_(b"N", b"N", m, columns, w, one, block + 8 * width, rows, part, lead, zero, t, m)
                start = int(self.row_start[s]) + width
                y[:, self.rows[start : start + below]] -= scratch[: b * below].reshape(b, below)


def _run(rows: np.ndarray) -> slice | None:
    """``rows`` (ascending) as a slice where they are consecutive, else None."""
    return slice(int(rows[0]), int(rows[-1]) + 1) if rows[-1] - rows[0] + 1 == len(rows) else None


def _nonzeros(rhs: np.ndarray, *, limit: int) -> tuple[np.ndarray, np.ndarray] | None:
    """``np.nonzero(rhs)`` for ``rhs (B, K)``, row by row, fast where non-zeros are few: the 8-byte
    words of the mask ``rhs ≠ 0`` are scanned first (``np.nonzero`` takes 7× as long on a one-hot
    batch); None, before any large array is made, where more than ``limit`` words hold non-zeros."""
    flat = (rhs != 0).reshape(-1)
    whole = flat.size - flat.size % 8
    words = np.flatnonzero(flat[:whole].view(np.uint64))
    if len(words) > limit:
        return None
    candidates = np.concatenate([(words[:, None] * 8 + np.arange(8)).reshape(-1), np.arange(whole, flat.size)])
    return np.divmod(candidates[flat[candidates]], rhs.shape[1])


def _row_nonzeros(rhs: np.ndarray) -> list[np.ndarray | None]:
    """The non-zeros (nodes) of each row of ``rhs (B, K)``; None for a row with more than
    :data:`REACH_SUPERNODES` of them, which is solved whole."""
    found = _nonzeros(rhs, limit=len(rhs) * REACH_SUPERNODES)  # more: some row has more than that
    if found is None:
        counts = np.count_nonzero(rhs, axis=1)
        return [np.flatnonzero(row) if count <= REACH_SUPERNODES else None for row, count in zip(rhs, counts)]
    rows, nodes = found
    return list(np.split(nodes, np.searchsorted(rows, np.arange(1, len(rhs))))) if len(rhs) else []


class ColumnSolver:
    """``A⁻¹ B`` for the CHOLMOD factor ``F`` of ``A`` that cvxopt's ``cholmod.numeric`` made.

    Args:
        lib: the CHOLMOD library cvxopt uses (:func:`library`).
        factor: cvxopt's factor (a capsule); it is kept alive here and only read.
        columns: right-hand sides per CHOLMOD call, at most.
        workers: threads solving blocks at once.
    """

    def __init__(self, lib: ctypes.CDLL, factor: object, *, columns: int, workers: int):
        name = _capsule_name(factor)
        if name != b"CHOLMOD FACTOR D L":
            raise TypeError(f"expected cvxopt's real CHOLMOD factor; got a capsule named {name!r}")
        self.factor, self.pointer = factor, _capsule_pointer(factor, name)
        self.order = ctypes.c_size_t.from_address(self.pointer).value  # a cholmod_factor's first field: n
        self.lib, self.columns = lib, columns
        self.workspaces = [_Workspace(lib) for _ in range(workers)]
        self.supernodes = Supernodes.read(lib, self.pointer, factor)  # None: every block solved whole
        self._lock = threading.Lock()  # one solve at a time: the workspaces are shared

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """``(B, K)`` solutions ``x_b = A⁻¹ r_b`` of the right-hand sides ``rhs (B, K)`` (float64).

        Raises:
            ValueError: ``rhs`` is not ``(B, K)`` for the factor's order ``K``.
            RuntimeError: CHOLMOD could not solve (out of memory).
        """
        if np.ndim(rhs) != 2 or np.shape(rhs)[1] != self.order:
            raise ValueError(f"right-hand sides must be (B, {self.order}) for this factor; got {np.shape(rhs)}")
        rhs = np.ascontiguousarray(rhs, dtype=np.float64)
        out = np.empty_like(rhs)
        tree = self.supernodes
        nonzeros: list[np.ndarray | None] = [None] * len(rhs) if tree is None else _row_nonzeros(rhs)
        reached = np.zeros(len(rhs), bool) if tree is None else tree.path_lengths(nonzeros) <= REACH_SUPERNODES
        blocks = [(rows, kind) for kind in (True, False) for rows in self._split(np.flatnonzero(reached == kind))]
        workers = min(len(self.workspaces), len(blocks))
        with self._lock:
            if workers <= 1:
                self._blocks(rhs, out, blocks=blocks, nonzeros=nonzeros, workspace=self.workspaces[0])
                return out
            with ThreadPoolExecutor(workers) as pool:  # each thread its own workspace; CHOLMOD frees the GIL
                jobs = [
                    pool.submit(
                        self._blocks, rhs, out, blocks=blocks[i::workers], nonzeros=nonzeros, workspace=workspace
                    )
                    for i, workspace in enumerate(self.workspaces[:workers])
                ]
                for job in jobs:
                    job.result()
        return out

    def _split(self, rows: np.ndarray) -> list[np.ndarray]:
        """``rows`` in blocks of at most ``columns``, as equal as can be."""
        return np.array_split(rows, -(-len(rows) // self.columns)) if len(rows) else []

    def _blocks(self, rhs: np.ndarray, out: np.ndarray, *, blocks: list, nonzeros: list, workspace: _Workspace) -> None:
        """Solve the blocks ``[(rows, on_reach), …]`` of ``rhs`` into the same rows of ``out``: the way
        a row is solved depends on that row alone (its values agree with any other way to rounding)."""
        for rows, on_reach in blocks:
            if on_reach:
                self._on_reach(rhs, out, rows=rows, nonzeros=[nonzeros[i] for i in rows], workspace=workspace)
            elif (run := _run(rows)) is not None:  # consecutive rows: CHOLMOD reads and writes in place
                self._call(_SOLVE_A, rhs[run], out[run], workspace)
            else:
                solved = np.empty((len(rows), self.order))
                self._call(_SOLVE_A, rhs[rows], solved, workspace)
                out[rows] = solved

    def _on_reach(
        self, rhs: np.ndarray, out: np.ndarray, *, rows: np.ndarray, nonzeros: list[np.ndarray], workspace: _Workspace
    ) -> None:
        """Solve the ``rows`` of ``rhs (B, K)``, non-zero at ``nonzeros``, into those of ``out``: the
        forward solve on their reach, CHOLMOD's ``Lᵀ`` in place, and ``x = Pᵀ z``."""
        tree = self.supernodes
        assert tree is not None  # only rows with a reach come here
        run = _run(rows)
        z = out[run] if run is not None else np.empty((len(rows), self.order))  # solved in place
        z.fill(0.0)
        for j, (i, nodes) in enumerate(zip(rows, nonzeros)):
            z[j, tree.position[nodes]] = rhs[i, nodes]  # P b
        row, scratch = workspace.buffers(self.order, self.columns * int(tree.below.max(initial=0)))
        tree.forward(self.lib, z, tree.reach(np.concatenate(nonzeros)), scratch)
        self._call(_SOLVE_LT, z, z, workspace)  # in place: CHOLMOD solves on its own copy
        for j, i in enumerate(rows):
            np.take(z[j], tree.position, out=row, mode="clip")  # x = Pᵀ z (every index is in range)
            out[i] = row

    def _call(self, system: int, rhs: np.ndarray, out: np.ndarray, workspace: _Workspace) -> None:
        """One ``cholmod_l_solve2`` of ``system`` for ``rhs (b, K)`` into ``out`` (the same array for ``Lt``)."""
        y, e = (ctypes.byref(h) for h in workspace.handles)
        b, x = _dense(rhs), _dense(out)
        handle = _DensePointer(x)  # X of the right shape: CHOLMOD solves into it, nothing to free
        ok = self.lib.cholmod_l_solve2(
            system, self.pointer, ctypes.byref(b), None, ctypes.byref(handle), None, y, e, workspace.common
        )
        if not ok or ctypes.addressof(handle.contents) != ctypes.addressof(x):
            raise RuntimeError(f"CHOLMOD could not solve {len(rhs)} right-hand sides of order {x.nrow}")


@functools.cache
def library(path: str) -> ctypes.CDLL | None:
    """The CHOLMOD that the extension module at ``path`` (cvxopt's ``cholmod``) links, its functions
    typed; None where the library or its symbols cannot be reached."""
    try:
        lib = ctypes.CDLL(path)  # its CHOLMOD is among the libraries it needs: dlsym finds it there
        for symbol, arguments in _SIGNATURES.items():
            function = getattr(lib, symbol)
            function.restype, function.argtypes = ctypes.c_int, arguments
    except (OSError, AttributeError):
        return None
    if all(hasattr(lib, symbol) for symbol in _OPTIONAL):  # else no forward solve on the reach
        for symbol, (result, arguments) in _OPTIONAL.items():
            function = getattr(lib, symbol)
            function.restype, function.argtypes = result, arguments
    return lib
