"""Code written once for torch tensors and numpy arrays.

An operation on a few numbers costs torch several microseconds and numpy about one, so small CPU
batches (one plant in a real-time loop) run faster in numpy. The plants' rates
(:mod:`sensorimotor.plants`) and the local pathway (:mod:`pda.local`) are written once, with
:func:`namespace` for the functions both libraries share (``sqrt``, ``where``, ``stack``, …),
indexing, and the helpers below for the few that differ.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
import torch
from torch import Tensor

#: a ``torch.Tensor`` or a ``numpy.ndarray``: the type checker cannot follow code written for both,
#: so it is not checked there
Array = Any

#: the floating dtypes a numpy path keeps (torch's others have no numpy twin)
NUMPY_DTYPES = (torch.float32, torch.float64)


def namespace(x: Array) -> Any:
    """The array library of ``x``, ``torch`` or ``numpy``: the functions (``exp``, ``stack``, ``where``, …)
    that code written for both calls."""
    return torch if isinstance(x, Tensor) else np


def numpy_fits(*tensors: Tensor) -> bool:
    """Whether ``tensors`` can be worked on as numpy arrays: on the CPU, float32/float64 or integer,
    none needing gradients."""
    for t in tensors:
        if not t.is_cpu or t.requires_grad or (t.is_floating_point() and t.dtype not in NUMPY_DTYPES):
            return False
    return True


def along(x: Array, index: Array, axis: int = 1) -> Array:
    """``x`` at ``index`` along ``axis`` (``torch.gather``; ``x (B, N)`` at ``index (B, S)`` row by row:
    ``(B, S)``)."""
    if isinstance(x, Tensor):
        return x.gather(axis, index)
    if axis == 1 and x.ndim == 2:
        return x[np.arange(len(x))[:, None], index]  # a third of take_along_axis's time on a few numbers
    return np.take_along_axis(x, index, axis)


def cast(x: Array, dtype: Any) -> Array:
    """``x`` in ``dtype`` (of its own library), no copy where it already is."""
    return x.to(dtype) if isinstance(x, Tensor) else x.astype(dtype, copy=False)


def clamp(x: Array, low: float | None = None, high: float | None = None) -> Array:
    """``x`` clamped to ``[low, high]`` (either bound None: none); numpy's ``clip`` costs several
    times its ``maximum`` on a few numbers."""
    if isinstance(x, Tensor):
        return x.clamp(low, high)
    if low is not None:
        x = np.maximum(x, low)
    return x if high is None else np.minimum(x, high)


@functools.cache
def tiny(dtype: Any) -> float:
    """The smallest positive normal number of the floating ``dtype`` (torch's or numpy's)."""
    return float((torch.finfo if isinstance(dtype, torch.dtype) else np.finfo)(dtype).tiny)


_COMPLEX = {"f": np.complex64, "d": np.complex128}  # the complex dtype of a pair of reals, by dtype code


def as_complex(v: Array) -> Array:
    """``(B,)`` complex numbers ``x + i y`` of the real pairs ``v (B, 2)`` (a view where ``v`` is contiguous)."""
    if isinstance(v, Tensor):  # a complex view needs its pairs at even offsets in memory
        return torch.view_as_complex(v.contiguous() if v.storage_offset() % 2 == 0 else v.clone())
    return np.ascontiguousarray(v).view(_COMPLEX[v.dtype.char])[:, 0]


def as_real(z: Array) -> Array:
    """``(B, 2)`` the real pairs of complex numbers ``z (B,)`` (a view)."""
    return torch.view_as_real(z) if isinstance(z, Tensor) else z[:, None].view(z.real.dtype)
