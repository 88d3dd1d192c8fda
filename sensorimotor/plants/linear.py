"""The linear plant ``q̇ = A u + B q + c`` of the 1997 paper §3.2, with as many controls as wanted.

``A (n, m)`` has rank ``n`` and ``m ≥ n``: with ``m > n`` the plant is *redundant* (more controls
than state dimensions) and its inverse model is the least-norm one, ``u = A⁺ (q̇ − B q − c)``
(``A⁺`` the Moore–Penrose inverse, §2 of the paper), which equals ``A⁻¹ (…)`` when ``m = n``.
The paper's linear-plant bound (§3.2) is stated for ``q̇ = A u + B q``; ``c`` is a constant drift
(an additive perturbation, §5.3).

Example:
    >>> import torch
    >>> plant = LinearPlant(LinearParams(A=[[1.0, 0.0, -1.0], [0.0, 1.0, -1.0]]))  # three controls
    >>> q, qdot = torch.zeros(1, 2, dtype=torch.float64), torch.tensor([[1.0, 2.0]], dtype=torch.float64)
    >>> plant.dynamics(0.0, q, plant.inverse(q, qdot)).round(decimals=12).tolist()
    [[1.0, 2.0]]
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import torch
from torch import Tensor

from pda import checks
from sensorimotor.plants.base import Plant


def _matrix(name: str, value, rows: int | None = None, cols: int | None = None) -> Tensor:
    t = torch.as_tensor(value, dtype=torch.float64)
    if t.ndim != 2 or (rows is not None and t.shape[0] != rows) or (cols is not None and t.shape[1] != cols):
        want = f"({rows if rows is not None else 'n'}, {cols if cols is not None else 'm'})"
        raise ValueError(f"{name} must be a {want} matrix, got shape {tuple(t.shape)}")
    if not bool(torch.isfinite(t).all()):
        raise ValueError(f"{name} must be finite, got {value}")
    return t


@dataclass(frozen=True)
class LinearParams:
    """The constants of ``q̇ = A u + B q + c``: ``A (n, m)`` of rank ``n`` (``m ≥ n``), ``B (n, n)``
    (default 0) and ``c (n,)`` (default 0), shared by every plant of a batch, kept in float64."""

    A: Tensor
    B: Tensor = None  # type: ignore[assignment]  # None: zeros, filled in by __post_init__
    c: Tensor = None  # type: ignore[assignment]

    def __post_init__(self):
        a = _matrix("A", self.A)
        n, m = a.shape
        if m < n or int(torch.linalg.matrix_rank(a)) < n:
            raise ValueError(f"A (n, m) = {tuple(a.shape)} needs m >= n and rank n (every velocity reachable)")
        b = torch.zeros(n, n, dtype=torch.float64) if self.B is None else _matrix("B", self.B, n, n)
        c = torch.zeros(n, dtype=torch.float64) if self.c is None else torch.as_tensor(self.c, dtype=torch.float64)
        if c.shape != (n,) or not bool(torch.isfinite(c).all()):
            raise ValueError(f"c must be a finite ({n},) vector, got {self.c}")
        for name, value in (("A", a), ("B", b), ("c", c)):
            object.__setattr__(self, name, value)

    @cached_property
    def pinv(self) -> Tensor:
        """``A⁺ (m, n)``, the Moore–Penrose inverse of ``A`` (computed once)."""
        return torch.linalg.pinv(self.A)


class LinearPlant(Plant):
    """``q̇ = A u + B q + c`` on the box ``[low, high]ⁿ``.

    Args:
        params: the constants.
        low: the box's lower bound (every coordinate).
        high: its upper bound.
    """

    def __init__(self, params: LinearParams, *, low: float = -1.0, high: float = 1.0):
        if not isinstance(params, LinearParams):
            raise TypeError(f"params must be LinearParams, got {type(params).__name__}")
        if not low < high:
            raise ValueError(f"need low < high, got [{low}, {high}]")
        self.params = params
        self.state_dim, self.control_dim = params.A.shape
        self.low = torch.full((self.state_dim,), float(low))
        self.high = torch.full((self.state_dim,), float(high))

    def _check(self, params: LinearParams | None, q: Tensor, x: Tensor, name: str, width: int) -> LinearParams:
        p = self.params if params is None else params
        if p.A.shape != self.params.A.shape:
            raise ValueError(f"these constants have A {tuple(p.A.shape)}, the plant {tuple(self.params.A.shape)}")
        checks.as_batch("state q", q, self.state_dim)
        checks.as_batch(name, x, width)
        if x.shape[0] != q.shape[0]:
            raise ValueError(f"{name} has {x.shape[0]} rows, the states {q.shape[0]}")
        return p

    def dynamics(self, t: float, q: Tensor, u: Tensor, params: LinearParams | None = None) -> Tensor:
        """``q̇ (B, n)`` for states ``q (B, n)`` and controls ``u (B, m)``."""
        return self.rates(t, q, u, self._check(params, q, u, "controls u", self.control_dim))

    def rates(self, t: float, q: Tensor, u: Tensor, params: LinearParams | None = None) -> Tensor:
        """:meth:`dynamics` for inputs already checked: ``A u + B q + c``."""
        p = self.params if params is None else params
        return u @ p.A.T.to(u) + q @ p.B.T.to(q) + p.c.to(q)

    def inverse(self, q: Tensor, qdot: Tensor, params: LinearParams | None = None) -> Tensor:
        """The least-norm controls ``u = A⁺ (q̇ − B q − c) (B, m)`` for ``q, qdot (B, n)``."""
        p = self._check(params, q, qdot, "velocity", self.state_dim)
        return (qdot - q @ p.B.T.to(q) - p.c.to(q)) @ p.pinv.T.to(q)

    def __repr__(self) -> str:
        n, m = self.params.A.shape
        return f"LinearPlant(n={n}, m={m})"
