"""The 2-D point plant ``q̇ = u`` on ``[-1, 1]²`` and its perturbations (1997 paper §5.3–5.5).

Perturbations are composable pieces, applied to the control in the order given::

    PointPlant()                                  q̇ = u                       (18)
    PointPlant(Additive(b))                       q̇ = u + b                   (19)
    PointPlant(Rotation(alpha))                   q̇ = F(α) u                  (20)
    PointPlant(RadialRotation())                  q̇ = F(α(q)) u,  α(q) = π/2 · (1 − ‖q‖)₊   (21)

``F(α)`` is the counter-clockwise rotation by ``α``. Each piece is invertible, so the composite
has the exact inverse model ``u = Φ*(q, q̇)``, applied piece by piece in reverse order.

Example:
    >>> import torch
    >>> plant = PointPlant(Rotation(torch.pi / 2))
    >>> plant.dynamics(0.0, torch.zeros(1, 2), torch.tensor([[1.0, 0.0]])).round(decimals=6) + 0.0
    tensor([[0., 1.]])
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from pda import checks
from pda.arrays import Array, as_complex, as_real, clamp, namespace
from sensorimotor.plants.base import Plant


def rotate(v: Array, alpha: Array | float) -> Array:
    """``F(α) v`` for vectors ``v (B, 2)`` and angles ``alpha`` (scalar or ``(B,)``); tensors, or
    numpy arrays (both ``v`` and ``alpha``)."""
    turn = cmath.exp(1j * alpha) if isinstance(alpha, float | int) else namespace(v).exp(1j * alpha)  # cos α + i sin α
    return as_real(as_complex(v) * turn)  # (x + i y)(cos α + i sin α)


class _PerPlant:
    """A perturbation whose parameter ``_param`` may be shared or given per plant (one more axis)."""

    _param: str
    _shared_ndim: int

    def __post_init__(self):
        object.__setattr__(self, "_cast", {})

    @property
    def batch(self) -> int | None:
        """The number of plants the parameter is given for (None: shared by all)."""
        value = getattr(self, self._param)
        return value.shape[0] if value.ndim > self._shared_ndim else None

    def value(self, like: Array) -> Array | float:
        """The parameter in ``like``'s library, dtype and device (a float where it is one number),
        cast once per kind of ``like`` and again after the parameter is written in place."""
        value, cast = getattr(self, self._param), self.__dict__["_cast"]  # a float64 tensor since __post_init__
        if value.requires_grad:
            return value.to(like)  # a new graph node each time
        version = -1 if value.is_inference() else value._version
        key = (type(like), like.dtype, like.device if isinstance(like, Tensor) else None)
        if cast.get(key, (None,))[0] != version:
            if value.ndim == 0:
                cast[key] = version, float(value)
            elif isinstance(like, Tensor):
                cast[key] = version, value.to(like)
            else:
                cast[key] = version, value.numpy().astype(like.dtype)
        return cast[key][1]


@dataclass(frozen=True)
class Additive(_PerPlant):
    """``v ↦ v + b``: a constant drift ``b`` (``(2,)``, or ``(B, 2)`` one per plant)."""

    b: Tensor
    _param, _shared_ndim = "b", 1

    def __post_init__(self):
        b = torch.as_tensor(self.b, dtype=torch.float64)  # kept exact; cast to the states' dtype in use
        if b.shape[-1:] != (2,) or b.ndim > 2 or not bool(torch.isfinite(b).all()):
            raise ValueError(f"b must be a finite vector (2,) or (B, 2), got {tuple(b.shape)}")
        object.__setattr__(self, "b", b)
        super().__post_init__()

    def apply(self, q: Array, v: Array) -> Array:
        """``v + b``, ``(B, 2)``."""
        return v + self.value(v)

    def invert(self, q: Array, qdot: Array) -> Array:
        """``q̇ − b``, ``(B, 2)``."""
        return qdot - self.value(qdot)


@dataclass(frozen=True)
class Rotation(_PerPlant):
    """``v ↦ F(α) v``: a constant rotation by ``alpha`` radians (scalar, or ``(B,)`` one per plant).

    Sign-proper (``F + Fᵀ = 2 cos α · E`` positive definite) iff ``|α| < π/2``.
    """

    alpha: Tensor | float
    _param, _shared_ndim = "alpha", 0

    def __post_init__(self):
        alpha = torch.as_tensor(self.alpha, dtype=torch.float64)
        if alpha.ndim > 1 or not bool(torch.isfinite(alpha).all()):
            raise ValueError(f"alpha must be a finite scalar or (B,) tensor of radians, got {alpha}")
        object.__setattr__(self, "alpha", alpha)
        super().__post_init__()

    def apply(self, q: Array, v: Array) -> Array:
        """``F(α) v``, ``(B, 2)``."""
        return rotate(v, self.value(v))

    def invert(self, q: Array, qdot: Array) -> Array:
        """``F(−α) q̇``, ``(B, 2)``."""
        return rotate(qdot, -self.value(qdot))


@dataclass(frozen=True)
class RadialRotation(_PerPlant):
    """``v ↦ F(α(q)) v`` with ``α(q) = peak · (1 − ‖q − centre‖ / radius)`` where positive, else 0.

    The defaults are the 1997 paper's eq. (21): strongest (``π/2``, semi-sign-proper) at the centre, zero
    outside the unit circle, not differentiable on it. ``peak`` may be ``(B,)``, one per plant
    (0: unperturbed).
    """

    peak: Tensor | float = math.pi / 2
    radius: float = 1.0
    centre: tuple[float, float] = (0.0, 0.0)
    _param, _shared_ndim = "peak", 0

    def __post_init__(self):
        peak = torch.as_tensor(self.peak, dtype=torch.float64)
        if peak.ndim > 1 or not bool(torch.isfinite(peak).all()) or not self.radius > 0 or len(self.centre) != 2:
            raise ValueError(
                f"need a finite peak (scalar or (B,)), a positive radius and a 2-D centre, "
                f"got {self.peak}, {self.radius}, {self.centre}"
            )
        object.__setattr__(self, "peak", peak)
        super().__post_init__()

    def angle(self, q: Array) -> Array:
        """``α(q)``, ``(B,)`` radians."""
        distance = namespace(q).abs(as_complex(q) - complex(*self.centre))  # ‖q − centre‖
        return clamp(1 - distance / self.radius, 0) * self.value(q)

    def apply(self, q: Array, v: Array) -> Array:
        """``F(α(q)) v``, ``(B, 2)``."""
        return rotate(v, self.angle(q))

    def invert(self, q: Array, qdot: Array) -> Array:
        """``F(−α(q)) q̇``, ``(B, 2)``."""
        return rotate(qdot, -self.angle(q))


Perturbation = Additive | Rotation | RadialRotation


class PointPlant(Plant):
    """The point plant ``q̇ = P_k(… P_1(u))`` on ``[low, high]²``; no perturbations: ``q̇ = u``.

    Args:
        *perturbations: pieces applied to the control in order.
        low: lower bound of the square state space.
        high: upper bound of the square state space.

    ``params`` is the tuple of pieces; :meth:`dynamics` and :meth:`inverse` take another tuple
    to run the same plant with other perturbations.
    """

    state_dim = 2
    control_dim = 2
    numpy_rates = True

    def __init__(self, *perturbations: Perturbation, low: float = -1.0, high: float = 1.0):
        if not low < high:
            raise ValueError(f"need low < high, got [{low}, {high}]")
        self.params = self._check_params(perturbations)
        self.low, self.high = torch.tensor([low, low]), torch.tensor([high, high])

    @staticmethod
    def _check_params(params: Sequence[Perturbation]) -> tuple[Perturbation, ...]:
        for p in params:
            if not isinstance(p, Additive | Rotation | RadialRotation):
                raise TypeError(f"a perturbation must be Additive, Rotation or RadialRotation, got {type(p).__name__}")
        return tuple(params)

    def _params(self, params, q: Tensor, x: Tensor, name: str):
        params = self.params if params is None else self._check_params(params)
        checks.as_batch(name, x, 2)
        if q.shape != x.shape:
            raise ValueError(f"states {tuple(q.shape)} and {name} {tuple(x.shape)} must both be (B, 2)")
        for p in params:
            if p.batch is not None and p.batch != q.shape[0]:
                raise ValueError(f"{type(p).__name__} is given for {p.batch} plants, the states for {q.shape[0]}")
        return params

    def dynamics(self, t: float, q: Tensor, u: Tensor, params: Sequence[Perturbation] | None = None) -> Tensor:
        """``q̇ (B, 2)`` for states ``q (B, 2)`` and controls ``u (B, 2)``."""
        return self.rates(t, q, u, self._params(params, q, u, "control u"))

    def rates(self, t: float, q: Array, u: Array, params: Sequence[Perturbation] | None = None) -> Array:
        """:meth:`dynamics` for inputs already checked, tensors or numpy arrays."""
        v = u
        for p in self.params if params is None else params:
            v = p.apply(q, v)
        return v

    def inverse(self, q: Tensor, qdot: Tensor, params: Sequence[Perturbation] | None = None) -> Tensor:
        """Controls ``u (B, 2)`` with ``dynamics(t, q, u) = qdot`` for ``q, qdot (B, 2)``."""
        u = qdot
        for p in reversed(self._params(params, q, qdot, "velocity")):
            u = p.invert(q, u)
        return u

    def __repr__(self) -> str:
        return f"PointPlant({', '.join(map(repr, self.params))})"
