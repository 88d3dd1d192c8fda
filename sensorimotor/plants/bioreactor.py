"""The bioreactor (chapter §3.1, its Figs. 4–6): a continuous-flow stirred-tank reactor.

Cell mass ``c₁`` and substrate conversion ``c₂`` (dimensionless), controls ``u`` (flow rate) and
``v`` (the feed that raises the substrate concentration)::

    ċ₁ = −c₁ (u + v) + c₁ (1 − c₂) e^{c₂/γ}
    ċ₂ = −c₂ (u + v) + S v + c₁ (1 − c₂) e^{c₂/γ} (1 + β) / (1 + β − c₂)

With ``v = 0`` this is Ungar's benchmark. As a control-affine plant ``ċ = b(c) + A(c) (u, v)``
with ``A(c) = [[−c₁, −c₁], [−c₂, S − c₂]]``, ``det A = −S c₁``: invertible wherever there are
cells, so the inverse model is exact there. ``γ`` enters only ``b``: a model with a wrong ``γ̂`` is
an *additive* perturbation of the inverse dynamics (chapter §3.1), which SDS compensates.

Equilibria: with ``g(c₂) = (1 − c₂) e^{c₂/γ}``, a state with cells is at rest iff ``u + v = g(c₂)``
and ``c₁ = (c₂ g − S v)(1 + β − c₂) / (g (1 + β))``. Along this branch (for fixed ``v``) the
Jacobian's trace changes sign at a Hopf bifurcation; :meth:`Bioreactor.hopf` finds it.

Example:
    >>> import torch
    >>> reactor = Bioreactor()
    >>> u = reactor.equilibrium_controls(torch.tensor([[0.1287, 0.8688]], dtype=torch.float64))
    >>> [round(x, 4) for x in u[0].tolist()]  # the first set point: u* = 0.8012, v* = 0.00047 (chapter: 0.0004)
    [0.8012, 0.0005]
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from scipy.optimize import brentq
from torch import Tensor

from pda import checks
from pda.arrays import namespace
from sensorimotor.plants.base import Plant, constant


@dataclass(frozen=True)
class BioreactorParams:
    """The constants of the chapter's eq. (9): growth ``β``, nutrient consumption ``γ``, feed concentration ``S``;
    numbers, or ``(B,)`` tensors, one per plant of a batch."""

    beta: float | Tensor = 0.02
    gamma: float | Tensor = 0.48
    S: float | Tensor = 1.0

    def __post_init__(self):
        for name in ("beta", "gamma", "S"):
            object.__setattr__(self, name, constant(name, getattr(self, name)))


@dataclass(frozen=True)
class Hopf:
    """A Hopf point on the equilibrium branch: controls ``(u, v)``, state ``c = (c₁, c₂)``, and the
    angular frequency ``ω`` of the oscillation born there (rad/s)."""

    u: float
    v: float
    c: tuple[float, float]
    frequency: float


def _growth(c1, c2, p: BioreactorParams) -> tuple:
    """The drift's two rows ``(B,)`` at ``c = (c1, c2)`` (tensors, or numpy arrays): growth
    ``g = c₁ (1 − c₂) e^{c₂/γ}`` and ``g (1 + β) / (1 + β − c₂)``."""
    growth = c1 * (1 - c2) * namespace(c2).exp(c2 / p.gamma)
    return growth, growth * (1 + p.beta) / (1 + p.beta - c2)


class Bioreactor(Plant):
    """The bioreactor on ``c ∈ [0.001, 1] × [0, 1]``, controls ``(u, v) (B, 2)``.

    Args:
        params: the constants (default: ``β = 0.02, γ = 0.48, S = 1``).
    """

    state_dim = 2
    control_dim = 2
    numpy_rates = True

    def __init__(self, params: BioreactorParams | None = None):
        self.params = BioreactorParams() if params is None else params
        if not isinstance(self.params, BioreactorParams):
            raise TypeError(f"params must be BioreactorParams, got {type(self.params).__name__}")
        self.low, self.high = torch.tensor([1e-3, 0.0]), torch.tensor([1.0, 1.0])

    def drift(self, c: Tensor, params: BioreactorParams | None = None) -> Tensor:
        """``b(c) (B, 2)``: growth and consumption with no flow."""
        c1, c2 = c.unbind(1)
        return torch.stack(_growth(c1, c2, self._constants(params, c)), dim=1)

    def control_matrix(self, c: Tensor, params: BioreactorParams | None = None) -> Tensor:
        """``A(c) (B, 2, 2)``, the effect of the controls on ``ċ``."""
        p = self._constants(params, c)
        c1, c2 = c[:, 0], c[:, 1]
        return torch.stack([torch.stack([-c1, -c1], 1), torch.stack([-c2, p.S - c2], 1)], dim=1)

    def dynamics(self, t: float, q: Tensor, u: Tensor, params: BioreactorParams | None = None) -> Tensor:
        """``ċ (B, 2)`` for states ``q = c (B, 2)`` and controls ``u = (u, v) (B, 2)``."""
        self._check(q, u, "controls u")
        return self.rates(t, q, u, params)

    def rates(self, t: float, q: Tensor, u: Tensor, params: BioreactorParams | None = None) -> Tensor:
        """:meth:`dynamics` for inputs already checked: ``ċ = b(c) + A(c) u``, written out (the
        integrator's every stage evaluates it); tensors, or numpy arrays."""
        p = self._constants(params, q)
        c1, c2 = q[:, 0], q[:, 1]
        growth, consumption = _growth(c1, c2, p)
        flow = u.sum(1)
        # ċ₁ = g − c₁ (u + v),  ċ₂ = g (1 + β) / (1 + β − c₂) − c₂ (u + v) + S v        (chapter eq. 9)
        return namespace(q).stack([growth - c1 * flow, consumption - c2 * flow + p.S * u[:, 1]], 1)

    def inverse(self, q: Tensor, qdot: Tensor, params: BioreactorParams | None = None) -> Tensor:
        """The controls ``(B, 2)`` that give ``ċ = qdot`` at ``c = q``: ``A(c)⁻¹ (ċ − b(c))``."""
        self._check(q, qdot, "velocity")
        p = self._constants(params, q)
        c1, c2 = q.unbind(1)
        growth, consumption = _growth(c1, c2, p)
        # A(c) (u, v) = ċ − b(c) = r:  −c₁ (u + v) = r₁,  −c₂ (u + v) + S v = r₂  (det A = −S c₁)
        flow = (growth - qdot[:, 0]) / c1
        v = torch.addcmul(qdot[:, 1] - consumption, c2, flow) / p.S
        return torch.stack([flow - v, v], dim=1)

    def equilibrium_controls(self, c: Tensor, params: BioreactorParams | None = None) -> Tensor:
        """``(u*, v*) (B, 2)`` that hold the reactor at rest at ``c (B, 2)``."""
        return self.inverse(c, torch.zeros_like(c), params)

    def jacobian(self, c: Tensor, u: Tensor, params: BioreactorParams | None = None) -> Tensor:
        """``∂ċ/∂c (B, 2, 2)`` at states ``c`` and controls ``u (B, 2)``."""
        self._check(c, u, "controls u")
        p = self._constants(params, c)
        c1, c2 = c[:, 0], c[:, 1]
        # ċ₁ = g − c₁ (u + v),  ċ₂ = g h − c₂ u + (S − c₂) v  with  g = c₁ (1 − c₂) e^{c₂/γ},  h = (1 + β)/(1 + β − c₂)
        e = torch.exp(c2 / p.gamma)
        g, g1, g2 = c1 * (1 - c2) * e, (1 - c2) * e, c1 * e * ((1 - c2) / p.gamma - 1)  # g, ∂g/∂c₁, ∂g/∂c₂
        h = (1 + p.beta) / (1 + p.beta - c2)
        flow = u[:, 0] + u[:, 1]
        rows = [torch.stack([g1 - flow, g2], 1), torch.stack([h * g1, h * g2 + g * h / (1 + p.beta - c2) - flow], 1)]
        return torch.stack(rows, dim=1)

    def branch(self, c2: Tensor, v: float = 0.0, params: BioreactorParams | None = None) -> tuple[Tensor, Tensor]:
        """The equilibria with cells at substrate conversions ``c2 (N,)`` for feed ``v``: states
        ``(N, 2)`` and flow rates ``u (N,)`` (chapter §3.1; see the module docstring); shared constants only."""
        p = self._scalar(params)
        g = (1 - c2) * torch.exp(c2 / p.gamma)
        c1 = (c2 * g - p.S * v) * (1 + p.beta - c2) / (g * (1 + p.beta))
        return torch.stack([c1, c2], dim=1), g - v

    def hopf(self, v: float = 0.0, params: BioreactorParams | None = None) -> Hopf:
        """The Hopf bifurcation on the equilibrium branch for feed ``v``: where the Jacobian's trace
        crosses zero with a positive determinant, found by Brent's method in float64.

        Raises:
            ValueError: the branch has no such point for this ``v``, or the constants are per plant.
        """
        p = self._scalar(params)

        def at(c2: Tensor) -> tuple[Tensor, Tensor, Tensor]:
            state, u = self.branch(c2, v, p)
            return state, u, self.jacobian(state, torch.stack([u, torch.full_like(u, v)], dim=1), p)

        grid = torch.linspace(1e-3, 1 - 1e-3, 2001, dtype=torch.float64)
        states, _, jac = at(grid)
        trace, det = jac.diagonal(dim1=1, dim2=2).sum(1), torch.linalg.det(jac)
        crossing = (trace[:-1] * trace[1:] < 0) & (det[:-1] > 0) & (states[:-1, 0] > 0) & (states[1:, 0] > 0)
        if bool(crossing.any()):
            i = int(crossing.nonzero()[0])
            c2 = brentq(lambda x: float(at(torch.tensor([x], dtype=torch.float64))[2][0].trace()), grid[i], grid[i + 1])
            state, u, jac = at(torch.tensor([c2], dtype=torch.float64))
            return Hopf(float(u), v, tuple(state[0].tolist()), math.sqrt(float(torch.linalg.det(jac[0]))))
        raise ValueError(f"no Hopf bifurcation on the equilibrium branch with v = {v} for {p}")

    def _scalar(self, params: BioreactorParams | None) -> BioreactorParams:
        p = self.params if params is None else params
        if any(isinstance(getattr(p, n), Tensor) for n in ("beta", "gamma", "S")):
            raise ValueError("equilibrium branches and Hopf points need shared constants, not one per plant")
        return p

    def _check(self, q: Tensor, x: Tensor, name: str) -> None:
        checks.as_batch("state c", q, 2)
        checks.as_batch(name, x, 2)
        if x.shape[0] != q.shape[0]:
            raise ValueError(f"{name} has {x.shape[0]} rows, the states {q.shape[0]}")

    def __repr__(self) -> str:
        return f"Bioreactor({self.params})"
