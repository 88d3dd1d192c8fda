"""Input validation shared by the layers: every error says what was wrong and what is allowed."""

from __future__ import annotations

import math
import numbers

import numpy as np
import torch
from torch import Tensor

from pda.arrays import NUMPY_DTYPES, Array

#: a CPU tensor of at most this many entries is checked through a numpy view, where a comparison of
#: a few numbers costs about a microsecond against torch's several
NUMPY_CHECKS = 4096


def _values(x: Tensor) -> Array:
    """``x``, or a numpy view of it where it is small and on the CPU (:data:`NUMPY_CHECKS`)."""
    if x.device.type == "cpu" and x.dtype in NUMPY_DTYPES and x.numel() <= NUMPY_CHECKS:
        return x.detach().numpy()
    return x


def shaped(name: str, x: Tensor, width: int | None = None) -> Tensor:
    """Check that ``x`` is a floating tensor of shape ``(batch, width)`` (values not checked).

    Raises:
        TypeError: ``x`` is not a floating tensor.
        ValueError: wrong shape or empty batch.
    """
    if not isinstance(x, Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    if x.ndim != 2 or (width is not None and x.shape[1] != width):
        want = f"(batch, {width})" if width is not None else "(batch, n)"
        raise ValueError(f"{name} must have shape {want}, got {tuple(x.shape)}")
    if x.shape[0] == 0:
        raise ValueError(f"{name} has an empty batch: at least one row is needed")
    if not x.is_floating_point():
        raise TypeError(f"{name} must be a floating-point tensor, got {x.dtype}")
    return x


def as_batch(name: str, x: Tensor, width: int | None = None) -> Tensor:
    """Check that ``x`` is a finite floating tensor of shape ``(batch, width)``.

    Raises:
        TypeError: ``x`` is not a tensor.
        ValueError: wrong shape, empty batch, or NaN / infinite entries.
    """
    shaped(name, x, width)
    values = _values(x)
    if isinstance(values, np.ndarray) and bool(np.isfinite(values).all()):
        return x
    if isinstance(values, Tensor) and math.isfinite(values.sum().item()):  # one reduction and one sync
        return x
    finite = torch.isfinite(x).all(dim=1)  # the sum may also have overflowed
    if not bool(finite.all()):
        row = int((~finite).nonzero()[0])
        raise ValueError(f"{name} contains NaN or infinite values (first in row {row}: {x[row].tolist()})")
    return x


def in_box(name: str, x: Tensor, low: float, high: float, width: int | None = None) -> Tensor:
    """Check that ``x`` is ``(batch, width)`` and every row lies in the box ``[low, high]^width``."""
    shaped(name, x, width)
    values = _values(x)
    if bool(((values >= low) & (values <= high)).all()):  # NaN fails both comparisons
        return x
    as_batch(name, x, width)  # NaN or infinite values: their own message
    outside = ((x < low) | (x > high)).any(dim=1)
    if bool(outside.any()):
        row = int(outside.nonzero()[0])
        raise ValueError(
            f"{name} row {row} = {x[row].tolist()} lies outside the state space [{low:g}, {high:g}]^{x.shape[1]}"
        )
    return x


def images(name: str, x: Tensor, min_size: int) -> Tensor:
    """Check an image batch ``(batch, H, W)`` with ``H, W >= min_size`` and values in [0, 1]."""
    if not isinstance(x, Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    if x.ndim != 3:
        raise ValueError(f"{name} must have shape (batch, H, W), got {tuple(x.shape)}")
    if x.shape[0] == 0:
        raise ValueError(f"{name} has an empty batch: at least one image is needed")
    if x.shape[1] < min_size or x.shape[2] < min_size:
        raise ValueError(
            f"{name} of size {x.shape[1]}x{x.shape[2]} is smaller than the retina "
            f"({min_size}x{min_size}); give an image at retina resolution or larger"
        )
    x = x.to(torch.get_default_dtype()) if not x.is_floating_point() else x
    if not bool(torch.isfinite(x).all()):
        raise ValueError(f"{name} contains NaN or infinite values")
    if bool((x < 0).any()) or bool((x > 1).any()):
        raise ValueError(f"{name} values must lie in [0, 1] (0 free, 1 occupied)")
    return x


def choice(name: str, value: str, allowed: tuple[str, ...]) -> str:
    """Check that ``value`` is one of ``allowed``."""
    if value not in allowed:
        raise ValueError(f"unknown {name} {value!r}; choose one of {', '.join(map(repr, allowed))}")
    return value


def count(name: str, value, least: int = 1) -> int:
    """``value`` as an ``int``, refused unless it is an integer (not a bool) ``>= least``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < least:
        raise ValueError(f"{name} must be an integer >= {least}, got {value!r}")
    return int(value)
