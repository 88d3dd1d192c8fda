"""CHOLMOD's multi-column solve on cvxopt's factor, called through ctypes.

cvxopt exposes CHOLMOD's factorisation but solves one column at a time (``cholmod.solve``) or
four (``cholmod.spsolve``), which leaves the supernodal factor's BLAS-3 blocks unused.
:class:`ColumnSolver` calls CHOLMOD's own ``cholmod_l_solve2`` on the factor cvxopt made, with
many right-hand sides at once, from a few threads at a time (each with its own CHOLMOD
workspace; the factor is only read), into the caller's array. The library is the one cvxopt's
extension module is linked to, so the factor and the solve come from the same build.

:func:`library` returns None where that library or its symbols cannot be reached (a cvxopt
built another way): the caller then uses another factor.
"""

from __future__ import annotations

import ctypes
import functools
import weakref
from concurrent.futures import ThreadPoolExecutor

import numpy as np

#: CHOLMOD's ``sys`` for ``A x = b`` and its ``xtype`` for real values
_SOLVE_A, _REAL = 0, 1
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
        weakref.finalize(self, _Workspace._free, lib, self.common, self.handles)

    @staticmethod
    def _free(lib: ctypes.CDLL, common: ctypes.Array, handles: list) -> None:
        for handle in handles:
            lib.cholmod_l_free_dense(ctypes.byref(handle), common)
        lib.cholmod_l_finish(common)


def _dense(rows: np.ndarray) -> _Dense:
    """A row-major float64 ``(b, K)`` array as CHOLMOD's column-major ``K × b`` (its memory, not a copy)."""
    b, k = rows.shape
    return _Dense(k, b, b * k, k, rows.ctypes.data, None, _REAL, 0)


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
        count = -(-len(rhs) // self.columns)  # blocks of at most ``columns``, as equal as can be
        bounds = np.linspace(0, len(rhs), count + 1).round().astype(int)
        blocks = list(zip(bounds[:-1], bounds[1:]))
        workers = min(len(self.workspaces), len(blocks))
        if workers <= 1:
            self._blocks(rhs, out, blocks, self.workspaces[0])
            return out
        with ThreadPoolExecutor(workers) as pool:  # each thread its own workspace; CHOLMOD frees the GIL
            jobs = [pool.submit(self._blocks, rhs, out, blocks[i::workers], self.workspaces[i]) for i in range(workers)]
            for job in jobs:
                job.result()
        return out

    def _blocks(self, rhs: np.ndarray, out: np.ndarray, blocks: list, workspace: _Workspace) -> None:
        """Solve the row blocks ``[(lo, hi), …]`` of ``rhs`` into the same rows of ``out``."""
        y, e = (ctypes.byref(h) for h in workspace.handles)
        for lo, hi in blocks:
            b, x = _dense(rhs[lo:hi]), _dense(out[lo:hi])
            handle = _DensePointer(x)  # X of the right shape: CHOLMOD solves into it, nothing to free
            ok = self.lib.cholmod_l_solve2(
                _SOLVE_A, self.pointer, ctypes.byref(b), None, ctypes.byref(handle), None, y, e, workspace.common
            )
            if not ok or ctypes.addressof(handle.contents) != ctypes.addressof(x):
                raise RuntimeError(f"CHOLMOD could not solve {hi - lo} right-hand sides of order {x.nrow}")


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
    return lib
