"""The 3-joint robot arm (chapter §3.2, its Fig. 6; the 1997 paper's Appendix C).

Joints: base rotation ``θ₁`` about the vertical axis, upper-arm elevation ``θ₂`` and forearm
elevation ``θ₃``, both measured from the horizontal. A point mass ``M₁`` sits at the elbow, ``M₂``
at the end (payload included); the base has inertia ``J``. With the horizontal reach
``r₁ = L₁ cos θ₂`` of the elbow and ``r₂ = L₁ cos θ₂ + L₂ cos θ₃`` of the end, the Lagrangian
``T − P`` is::

    T = ½ (J + M₁ r₁² + M₂ r₂²) θ̇₁² + ½ (M₁ + M₂) L₁² θ̇₂² + M₂ L₁ L₂ cos(θ₂ − θ₃) θ̇₂ θ̇₃ + ½ M₂ L₂² θ̇₃²
    P = g ((M₁ + M₂) L₁ sin θ₂ + M₂ L₂ sin θ₃)

so the inertia matrix is block diagonal, ``M₁₁ = J + M₁ r₁² + M₂ r₂²`` and the elevation block
``[(M₁+M₂) L₁², M₂ L₁ L₂ cos(θ₂ − θ₃); ·, M₂ L₂²]``.

The papers print another matrix (``Arm(inertia_form="printed")``; 002 Appendix, ``a₁ … a₄``, and
000 Appendix C, whose ``det = (M₁ + M₂) M₂ L₁² L₂² − (M₂ L₁ L₂ sin(q₂ + q₃))²`` agrees)::

    M₁₁ = J + (M₁+M₂) L₁² cos²θ₂ + M₂ L₁ L₂ cos θ₂ cos θ₃ + M₂ L₂² cos²θ₃    (a₁: cross term once, not twice)
    M₂₃ = M₃₂ = M₂ L₁ L₂ sin(θ₂ + θ₃)                                       (a₃: as if θ₃ were from the vertical)

with ``M₂₂ = (M₁+M₂) L₁²``, ``M₃₃ = M₂ L₂²`` as above; it is symmetric positive definite too. Its
Coriolis and centripetal terms are the Christoffel terms of that matrix (the printed ``b₁ … b₅`` are
too garbled to use), so energy is still conserved without friction. The equation of motion is::

    u = M(θ) θ̈ + V(θ, θ̇) + k θ̇        V = C(θ, θ̇) θ̇ + G(θ)  (Coriolis, centripetal, gravity)

with viscous friction opposing motion. The state is ``q = (θ, θ̇)``, so as a first-order plant
``q̇ = (θ̇, M⁻¹(u − V − k θ̇))``. The *simplified* inverse dynamics ``φ₀(θ, θ̈) = M(θ) θ̈ + G(θ)``
(chapter §3.2) needs only configuration space; ``V(θ, θ̇) − V(θ, 0) + k θ̇`` is then an additive
perturbation that SDS compensates.

Example:
    >>> import torch
    >>> arm = Arm()
    >>> q = torch.tensor([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]], dtype=torch.float64)
    >>> arm.forward_kinematics(q[:, :3])[0, 1].tolist()  # the end, arm stretched out along x
    [1.4, 0.0, 0.0]
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import ClassVar, NamedTuple

import numpy as np
import torch
from torch import Tensor

from pda import checks
from pda.arrays import namespace
from sensorimotor.plants.base import Plant, constant, needs_grad


class _Derived(NamedTuple):
    """Products of an arm's constants (numbers, or ``(B,)`` each): ``M₂₂ = (M₁ + M₂) L₁²``,
    ``M₃₃ = M₂ L₂²``, ``M₂ L₁ L₂``, gravity's ``g (M₁ + M₂) L₁`` and ``g M₂ L₂``, the Lagrangian
    slopes' ``−2 L₁`` and ``−2 M₂ L₂``."""

    m22: float | Tensor
    m33: float | Tensor
    cross: float | Tensor
    gravity2: float | Tensor
    gravity3: float | Tensor
    elbow_slope: float | Tensor
    end_slope: float | Tensor


@dataclass(frozen=True)
class ArmParams:
    """Physical constants of the arm (chapter §3.2): numbers, or ``(B,)`` tensors, one per
    plant of a batch (:meth:`stack`)."""

    J: float | Tensor = 0.5  # base inertia, kg m²
    M1: float | Tensor = 10.0  # elbow mass, kg
    M2: float | Tensor = 10.0  # end mass with payload, kg
    L1: float | Tensor = 0.6  # upper-arm length, m
    L2: float | Tensor = 0.8  # forearm length, m
    k: float | Tensor = 20.0  # viscous friction, kg m²/s (the scan is uncertain)
    g: float | Tensor = 9.81  # gravity, m/s²

    def __post_init__(self):
        for f in fields(self):
            object.__setattr__(self, f.name, constant(f.name, getattr(self, f.name), zero=f.name in ("k", "g")))

    #: what :func:`~sensorimotor.plants.base.constants_like` drops from a copy on another device or dtype
    CACHED: ClassVar[tuple[str, ...]] = ("_derived",)

    def derived(self) -> _Derived:
        """The products of constants the equation of motion uses, computed once per parameters
        (not kept where a constant needs gradients: each backward pass needs its own)."""
        cached = self.__dict__.get("_derived")
        if cached is not None:
            return cached
        m22, m33 = (self.M1 + self.M2) * self.L1**2, self.M2 * self.L2**2
        derived = _Derived(
            m22, m33, self.M2 * self.L1 * self.L2, self.g * (self.M1 + self.M2) * self.L1, self.g * self.M2 * self.L2,
            -2 * self.L1, -2 * self.M2 * self.L2,
        )  # fmt: skip
        if not needs_grad(self):
            self.__dict__["_derived"] = derived
        return derived

    @staticmethod
    def stack(arms: list[ArmParams]) -> ArmParams:
        """One batch of arms: every constant becomes a ``(B,)`` tensor."""
        return ArmParams(
            **{f.name: torch.tensor([getattr(a, f.name) for a in arms], dtype=torch.float64) for f in fields(ArmParams)}
        )

    def scaled(self, factor: float) -> ArmParams:
        """The same arm with the inertial parameters ``J, M₁, M₂`` times ``factor``: ``φ₀`` scales by it,
        so ``factor < 1`` is an under-estimated model."""
        return replace(self, J=self.J * factor, M1=self.M1 * factor, M2=self.M2 * factor)


#: The inertia matrices :class:`Arm` offers: derived from the Lagrangian, or as the papers print it.
INERTIA_FORMS = ("lagrangian", "printed")

#: The chapter's nominal arm and its perturbation (doubled masses, heavier base, more friction).
NOMINAL = ArmParams()
PERTURBED = ArmParams(J=0.75, M1=20.0, M2=20.0, k=30.0)


def _per_row(x: float | Tensor) -> float | Tensor:
    """A constant ready to multiply ``(B, 3)`` rows."""
    return x[:, None] if isinstance(x, Tensor | np.ndarray) else x


@dataclass(frozen=True)
class _Terms:
    """The configuration-dependent terms of the equation of motion at a batch of ``θ``, each
    ``(B,)`` (``M₂₂, M₃₃``: constants): the non-zero inertia entries ``M₁₁, M₂₂, M₂₃ = M₃₂, M₃₃``
    (``M₁₂ = M₁₃ = 0``: the base turns about the vertical, the links move in its plane), their slopes
    ``∂M₁₁/∂θ₂, ∂M₁₁/∂θ₃, ∂M₂₃/∂θ₂, ∂M₂₃/∂θ₃`` (zeros where not asked for), and gravity ``G₂, G₃``
    (``G₁ = 0``)."""

    m11: Tensor
    m22: float | Tensor
    m23: Tensor
    m33: float | Tensor
    dm11_2: Tensor
    dm11_3: Tensor
    dm23_2: Tensor
    dm23_3: Tensor
    g2: Tensor
    g3: Tensor

    def gravity(self) -> Tensor:
        """``G(θ) (B, 3)``."""
        xp = namespace(self.g2)
        return xp.stack([xp.zeros_like(self.g2), self.g2, self.g3], 1)

    def inertia_times(self, a: Tensor, *, gravity: bool) -> Tensor:
        """``M(θ) a (B, 3)`` for ``a (B, 3)``, plus ``G(θ)`` if ``gravity``."""
        a1, a2, a3 = a[:, 0], a[:, 1], a[:, 2]
        rows = [self.m22 * a2 + self.m23 * a3, self.m23 * a2 + self.m33 * a3]
        if gravity:
            rows = [rows[0] + self.g2, rows[1] + self.g3]
        return namespace(a).stack([self.m11 * a1, *rows], 1)

    def bias(self, omega: Tensor) -> Tensor:
        """``V(θ, θ̇) = C(θ, θ̇) θ̇ + G(θ) (B, 3)`` for speeds ``omega (B, 3)``: ``Ṁ θ̇ − ½ ∂(θ̇ᵀ M θ̇)/∂θ`` + ``G``."""
        w1, w2, w3 = omega[:, 0], omega[:, 1], omega[:, 2]
        half = w1 * w1 / 2
        rows = [
            (self.dm11_2 * w2 + self.dm11_3 * w3) * w1,
            self.dm23_3 * w3 * w3 - self.dm11_2 * half + self.g2,
            self.dm23_2 * w2 * w2 - self.dm11_3 * half + self.g3,
        ]
        return namespace(omega).stack(rows, 1)


class Arm(Plant):
    """The 3-joint arm as a first-order plant on ``q = (θ, θ̇)``, torques ``u (B, 3)``.

    Args:
        params: the physical constants (default :data:`NOMINAL`).
        max_speed: the state space's bound on every joint speed, rad/s (angles lie in ``[−π, π]``).
        inertia_form: ``"lagrangian"`` (derived from the Lagrangian, the default) or ``"printed"`` (the
            papers' appendices; see the module docstring), one of :data:`INERTIA_FORMS`.
    """

    state_dim = 6
    control_dim = 3
    actuated = slice(3, 6)  # the torques act on the accelerations
    numpy_rates = True

    def __init__(self, params: ArmParams = NOMINAL, max_speed: float = 20.0, *, inertia_form: str = "lagrangian"):
        if not isinstance(params, ArmParams):
            raise TypeError(f"params must be ArmParams, got {type(params).__name__}")
        if not 0 < max_speed < math.inf:
            raise ValueError(f"max_speed must be positive and finite, got {max_speed}")
        if inertia_form not in INERTIA_FORMS:
            raise ValueError(f"unknown inertia_form {inertia_form!r}; choose one of {', '.join(INERTIA_FORMS)}")
        self.params, self.inertia_form = params, inertia_form
        self.low = torch.tensor([-math.pi] * 3 + [-max_speed] * 3)
        self.high = -self.low

    def inertia(self, theta: Tensor, params: ArmParams | None = None) -> Tensor:
        """``M(θ) (B, 3, 3)``, symmetric positive definite, for ``theta (B, 3)``."""
        t = self._terms(theta, self._constants(params, theta), slopes=False)
        zero = torch.zeros_like(t.m11)
        return torch.stack([t.m11, zero, zero, zero, zero + t.m22, t.m23, zero, t.m23, zero + t.m33], 1).view(-1, 3, 3)

    def _terms(self, theta: Tensor, p: ArmParams, *, slopes: bool) -> _Terms:
        """The configuration's terms at ``theta (B, 3)`` (a tensor, or a numpy array): each sine and
        cosine once, shared by the inertia entries, their slopes (if ``slopes``) and gravity."""
        xp, d = namespace(theta), p.derived()
        m22, m33, cross = d.m22, d.m33, d.cross
        elevations = theta[:, 1:]
        cosines = xp.cos(elevations)
        c2, c3 = cosines[:, 0], cosines[:, 1]
        g2, g3 = d.gravity2 * c2, d.gravity3 * c3  # G = ∂P/∂θ
        if self.inertia_form == "printed":  # 002 Appendix a₁, a₃ (000 Appendix C's d₁₁ and det)
            m11 = p.J + m22 * c2 * c2 + cross * c2 * c3 + m33 * c3 * c3
            both = elevations.sum(1)  # θ₂ + θ₃
            m23 = cross * xp.sin(both)
        else:
            elbow = p.L1 * c2  # the horizontal reach of the elbow, then of the end
            reach = elbow + p.L2 * c3
            m11 = p.J + p.M1 * elbow * elbow + p.M2 * reach * reach
            difference = theta[:, 1] - theta[:, 2]
            m23 = cross * xp.cos(difference)
        if not slopes:
            zero = xp.zeros_like(c2)
            return _Terms(m11, m22, m23, m33, zero, zero, zero, zero, g2, g3)
        sines = xp.sin(elevations)
        s2, s3 = sines[:, 0], sines[:, 1]
        if self.inertia_form == "printed":
            dm23 = cross * xp.cos(both)
            dm11_2, dm11_3 = -s2 * (2 * m22 * c2 + cross * c3), -s3 * (cross * c2 + 2 * m33 * c3)
            return _Terms(m11, m22, m23, m33, dm11_2, dm11_3, dm23, dm23, g2, g3)
        h = cross * xp.sin(difference)  # −∂M₂₃/∂θ₂ = ∂M₂₃/∂θ₃
        dm11_2 = d.elbow_slope * s2 * (p.M1 * elbow + p.M2 * reach)
        dm11_3 = d.end_slope * s3 * reach
        return _Terms(m11, m22, m23, m33, dm11_2, dm11_3, -h, h, g2, g3)

    def inertia_slopes(self, theta: Tensor, params: ArmParams | None = None) -> tuple[Tensor, ...]:
        """The inertia matrix's non-zero slopes ``(∂M₁₁/∂θ₂, ∂M₁₁/∂θ₃, ∂M₂₃/∂θ₂, ∂M₂₃/∂θ₃)``, each ``(B,)``."""
        t = self._terms(theta, self._constants(params, theta), slopes=True)
        return t.dm11_2, t.dm11_3, t.dm23_2, t.dm23_3

    def gravity(self, theta: Tensor, params: ArmParams | None = None) -> Tensor:
        """``G(θ) = ∂P/∂θ (B, 3)``."""
        return self._terms(theta, self._constants(params, theta), slopes=False).gravity()

    def bias(self, theta: Tensor, omega: Tensor, params: ArmParams | None = None) -> Tensor:
        """``V(θ, θ̇) = C(θ, θ̇) θ̇ + G(θ) (B, 3)``: Coriolis and centripetal terms, ``Ṁ θ̇ − ½ ∂(θ̇ᵀ M θ̇)/∂θ``
        (of the matrix :meth:`inertia` gives), and gravity."""
        return self._terms(theta, self._constants(params, theta), slopes=True).bias(omega)

    def simplified_inverse(self, q: Tensor, qdot: Tensor, params: ArmParams | None = None) -> Tensor:
        """``φ₀(θ, θ̈) = M(θ) θ̈ + V(θ, 0)``: torques ``(B, 3)`` from ``θ = q[:, :3]`` and the
        accelerations ``θ̈ = qdot[:, 3:]`` (``q, qdot (B, 6)``); the speeds are ignored."""
        self._check(q, qdot, "qdot")
        t = self._terms(q[:, :3], self._constants(params, q), slopes=False)
        return t.inertia_times(qdot[:, 3:], gravity=True)

    def dynamics(self, t: float, q: Tensor, u: Tensor, params: ArmParams | None = None) -> Tensor:
        """``q̇ = (θ̇, M⁻¹(u − V(θ, θ̇) − k θ̇)) (B, 6)`` for ``q (B, 6)``, torques ``u (B, 3)``."""
        self._check(q, u, "torques u")
        return self.rates(t, q, u, params)

    def rates(self, t: float, q: Tensor, u: Tensor, params: ArmParams | None = None) -> Tensor:
        """:meth:`dynamics` for inputs already checked (tensors, or numpy arrays)."""
        p = self._constants(params, q)
        omega = q[:, 3:]
        terms = self._terms(q[:, :3], p, slopes=True)
        r = u - terms.bias(omega) - _per_row(p.k) * omega
        r1, r2, r3 = r[:, 0], r[:, 1], r[:, 2]
        # θ̈ = M⁻¹ r, block by block: M₁₁ alone, then the 2×2 block of the links by Cramer's rule
        m22, m23, m33 = terms.m22, terms.m23, terms.m33
        det = m22 * m33 - m23 * m23
        accelerations = [r1 / terms.m11, (m33 * r2 - m23 * r3) / det, (m22 * r3 - m23 * r2) / det]
        xp = namespace(q)
        return xp.concatenate([omega, xp.stack(accelerations, 1)], 1)

    def inverse(self, q: Tensor, qdot: Tensor, params: ArmParams | None = None) -> Tensor:
        """The exact inverse ``u = M θ̈ + V(θ, θ̇) + k θ̇ (B, 3)``; ``θ̈ = qdot[:, 3:]``, ``θ̇ = q[:, 3:]``."""
        self._check(q, qdot, "qdot")
        p = self._constants(params, q)
        omega = q[:, 3:]
        terms = self._terms(q[:, :3], p, slopes=True)
        return terms.inertia_times(qdot[:, 3:], gravity=False) + terms.bias(omega) + _per_row(p.k) * omega

    def control_matrix(self, q: Tensor, params: ArmParams | None = None) -> Tensor:
        """``∂θ̈/∂u = M(θ)⁻¹ (B, 3, 3)``."""
        return torch.linalg.inv(self.inertia(q[:, :3], params))

    def energy(self, q: Tensor, params: ArmParams | None = None) -> Tensor:
        """``T + P (B,)``, kinetic plus potential energy in joules."""
        p = self._constants(params, q)
        theta, omega = q[:, :3], q[:, 3:]
        kinetic = 0.5 * (omega[:, None, :] @ self.inertia(theta, p) @ omega[:, :, None])[:, 0, 0]
        height = (p.M1 + p.M2) * p.L1 * theta[:, 1].sin() + p.M2 * p.L2 * theta[:, 2].sin()
        return kinetic + p.g * height

    def forward_kinematics(self, theta: Tensor, params: ArmParams | None = None) -> Tensor:
        """Cartesian positions ``(B, 2, 3)`` of the elbow and the end, base pivot at the origin, z up."""
        p = self._constants(params, theta)
        r1, z1 = p.L1 * theta[:, 1].cos(), p.L1 * theta[:, 1].sin()
        r2, z2 = r1 + p.L2 * theta[:, 2].cos(), z1 + p.L2 * theta[:, 2].sin()
        c1, s1 = theta[:, 0].cos(), theta[:, 0].sin()
        elbow = torch.stack([r1 * c1, r1 * s1, z1], dim=1)
        end = torch.stack([r2 * c1, r2 * s1, z2], dim=1)
        return torch.stack([elbow, end], dim=1)

    def _check(self, q: Tensor, x: Tensor, name: str) -> None:
        checks.as_batch("state q", q, 6)
        if x.shape[0] != q.shape[0]:
            raise ValueError(f"{name} has {x.shape[0]} rows, the states {q.shape[0]}")

    def __repr__(self) -> str:
        form = "" if self.inertia_form == "lagrangian" else f", inertia_form={self.inertia_form!r}"
        return f"Arm({self.params}{form})"


def relative(q: Tensor) -> Tensor:
    """The chapter's states ``(θ, θ̇) (B, 6)`` (absolute elevations) in the relative joint angles of
    the MJCF arm (:data:`sensorimotor.plants.ARM_XML`): ``φ = (θ₁, θ₂, θ₃ − θ₂)``, speeds alike.
    The torques are the same in both (the MJCF drives ``θ₃`` through a tendon)."""
    checks.as_batch("arm states q", q, 6)
    phi = q.clone()
    phi[:, 2], phi[:, 5] = q[:, 2] - q[:, 1], q[:, 5] - q[:, 4]
    return phi


def absolute(q: Tensor) -> Tensor:
    """The inverse of :func:`relative`: ``θ = (φ₁, φ₂, φ₂ + φ₃)`` from MJCF arm states ``(B, 6)``."""
    checks.as_batch("arm states q", q, 6)
    theta = q.clone()
    theta[:, 2], theta[:, 5] = q[:, 1] + q[:, 2], q[:, 4] + q[:, 5]
    return theta
