"""Torch's global defaults, set for a block and restored after it, also on error.

Example:
    >>> import torch
    >>> before = torch.get_default_dtype()
    >>> with default_dtype(torch.float64):
    ...     torch.zeros(1).dtype
    torch.float64
    >>> torch.get_default_dtype() == before
    True
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch


@contextmanager
def default_dtype(dtype: torch.dtype) -> Iterator[None]:
    """Make ``dtype`` torch's default floating dtype inside the block; restore the previous one after."""
    previous = torch.get_default_dtype()
    torch.set_default_dtype(dtype)
    try:
        yield
    finally:
        torch.set_default_dtype(previous)
