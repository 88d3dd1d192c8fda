"""Claim 7: Theorem 1's quantities measured (1997 paper §3.1–3.2, Proposition 2, Appendix B).

With the tracking error ``z = q̇ − v(q)`` (000 eq. 11–12: ``q̇ = v + z``, ``ẇ = −λ A⁻¹ z``), Theorem 1
says that for a sign-proper perturbation (``Λ = inf λ_min(D + Dᵀ) > 0``) ``z`` is uniformly
ultimately bounded: the bound shrinks like ``1/λ``, the absorption time is ``T ∝ ‖z(0)‖/λ``, for
initial errors in the region ``‖z(0)‖ < K λ``. Four batched sweeps (each one ``simulate`` call, the
gain a ``(B,)`` tensor) with the exact inverse of the nominal plant as the model:

* **ultimate bound**: ``q̇ = F(α(q)) u`` (:class:`~sensorimotor.plants.RadialRotation`, peak below
  ``π/2``: sign-proper) tracking a constant field across the perturbed disc, started with the ideal
  compensation (``z(0) = 0``): ``sup_t ‖z‖`` against ``λ``;
* **absorption time**: ``q̇ = F(α) u`` (a constant rotation: Proposition 2's case, ``ż = −λ D z``) in a
  large box, started with ``w(0)`` off by a chosen ``z(0)``; the first time ``‖z‖ < ε`` against
  ``‖z(0)‖/λ``. In sampled time (period ``T_s``) ``z_k = (E − λ T_s F)^k z(0)``, so the absorption
  step is ``⌈ln(‖z(0)‖/ε) / −ln ρ⌉`` with ``ρ = |1 − λ T_s e^{iα}|`` (:func:`absorption_steps`);
* **region of attraction**: the same runs in the ``[-1, 1]²`` box: which initial errors are absorbed
  before the plant leaves the state space, and the largest such ``‖z(0)‖`` against ``λ``. This
  measures the box, not Theorem 1's ``K``: holding still (``v = 0``) the plant moves
  ``T Σ z_k = z(0) / (λ e^{iα})``, i.e. ``‖z(0)‖/λ``, before ``z`` is absorbed, so it leaves the box
  first where ``‖z(0)‖/λ`` exceeds the distance to the edge (1), and the largest absorbed ``‖z(0)‖``
  grows as ``λ`` (slope ≈ 1) whatever ``K`` is. The Theorem's ``K`` bounds the initial errors for
  which the plant stays where the perturbation is sign-proper; the constant rotation is sign-proper
  everywhere, so it does not limit these runs;
* **the linear plant** ``q̇ = Â u + B̂ q`` with a model ``A``, ``B`` (§3.2): ``z`` settles at
  ``z* = (λ D − B̂ + D B)⁻¹ (B̂ − D B) v`` (``D = Â A⁻¹``). The paper's bound (OCR garbled; read as
  ``‖z‖ ≤ max(2 ‖B̂ − B‖ v̄ / (λΛ), …)``, the second term illegible) is, from its own Liapunov argument
  (``V = ‖z‖²``, ``V̇ ≤ −λΛ‖z‖² + 2‖B̂ − DB‖ ‖z‖ (‖z‖ + v̄)``), ``2 ‖B̂ − DB‖ v̄ / (λΛ − 2 ‖B̂ − DB‖)``:
  :func:`linear_bound`; its leading term is the paper's ``2 ‖B̂ − B‖ v̄ / (λΛ)`` for ``Â = A``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import torch
from torch import Tensor

from pda import Status
from sensorimotor.experiments.claims import ClaimResult, Verdict, loglog_slope, shown
from sensorimotor.loop import Run, simulate
from sensorimotor.models import AnalyticModel, InverseModel
from sensorimotor.plants import LinearParams, LinearPlant, PointPlant, RadialRotation, Rotation, rotate
from sensorimotor.sds import SDS, SDSState
from sensorimotor.sign_properness import sign_properness
from sensorimotor.tasks import Task

if TYPE_CHECKING:
    from matplotlib.figure import Figure

SLOPE_TOLERANCE = 0.25  #: a log–log slope within this of the predicted one counts as the predicted scaling


class PresetSDS(SDS):
    """SDS started from a given compensation ``w(0) = w0 (B, m)`` instead of 0 (the first control
    is ``u = Φ(q, v) + w0``).

    Args:
        model: the inverse model.
        gain: ``λ``, a number or ``(B,)``.
        w0: ``(B, m)`` the initial compensation.
    """

    def __init__(self, model: InverseModel, gain: float | Tensor, w0: Tensor):
        super().__init__(model, gain)
        self.w0 = w0

    def start(self, batch: int) -> SDSState:
        """:meth:`SDS.start` with ``w = w0``."""
        if len(self.w0) != batch:
            raise ValueError(f"w0 is given for {len(self.w0)} plants, the run has {batch}")
        return replace(super().start(batch), w=self.w0.clone())


def _tensor(x: float | Sequence[float] | Sequence[Sequence[float]] | Tensor) -> Tensor:
    return torch.as_tensor(x, dtype=torch.float64)


def error_norms(run: Run, task: Task) -> Tensor:
    """``‖z_k‖ = ‖(q_{k+1} − q_k)/T − v(q_k)‖ (S − 1, B)``, NaN for the periods after a plant ended."""
    s = run.q.shape[0]
    z = run.field_error(task).norm(dim=2)
    valid = torch.arange(s - 1)[:, None] < (run.length - 1)[None, :]
    return torch.where(valid, z, math.nan)


def absorption_steps(z0: float, *, gain: float, alpha: float, period: float, epsilon: float) -> int:
    """The first ``k`` with ``‖z_k‖ < ε`` for ``z_k = (E − λ T F(α))^k z(0)`` (SDS with the exact model of
    ``q̇ = u`` on ``q̇ = F(α) u`` and a constant field, sampled at ``T``; module docstring)."""
    rho = abs(1 - gain * period * complex(math.cos(alpha), math.sin(alpha)))
    if z0 < epsilon:
        return 0
    if not rho < 1:
        raise ValueError(f"λT = {gain * period:g} with α = {alpha:g} does not contract (ρ = {rho:g} >= 1)")
    return math.floor(math.log(z0 / epsilon) / -math.log(rho)) + 1


def linear_bound(delta: float, *, speed: float, gain: float, sign: float) -> float:
    """``2 δ v̄ / (λΛ − 2 δ)`` with ``δ = ‖B̂ − D B‖`` (module docstring); inf where ``λΛ ≤ 2δ``."""
    margin = gain * sign - 2 * delta
    return 2 * delta * speed / margin if margin > 0 else math.inf


def _mean_slope(slopes: list[float | None]) -> float | None:
    """The mean of the measured slopes (None: none was measured)."""
    measured = [x for x in slopes if x is not None]
    return float(np.mean(measured)) if measured else None


def _slope_ok(value: float | None, predicted: float) -> bool:
    """A measured slope within :data:`SLOPE_TOLERANCE` of ``predicted`` (not measured: False)."""
    return value is not None and abs(value - predicted) <= SLOPE_TOLERANCE


@dataclass
class TheoremConfig:
    """The settings (saved in ``claims.json``).

    Attributes:
        period: the control period ``T_s`` (s).
        substeps: plant integration steps per period.
        v: the constant speed field (state units/s).
        epsilon: ``ε``: ``z`` is absorbed once ``‖z‖ < ε`` (state units/s).
        peak: the inhomogeneous rotation's peak (radians, below ``π/2``: sign-proper).
        bound_start: where the ultimate-bound runs start (they cross the perturbed disc).
        bound_gains: the gains of the ultimate-bound sweep.
        bound_duration: its length (s).
        alpha: the constant rotation of the absorption and region runs (radians).
        gains: the gains of the absorption and region sweeps.
        initial_errors: the ``‖z(0)‖`` of those sweeps (z(0) points north).
        box: the half-width of the absorption runs' state space (large: nothing leaves).
        region_v: the speed field of the region runs in ``[−1, 1]²`` (0: hold still, so that only
            the initial error moves the plant).
        duration: the absorption and region runs' length (s).
        linear_a: the model's (and the nominal plant's) ``A``.
        linear_b: the model's ``B``.
        linear_b_true: the true plant's ``B̂``.
        linear_rotations: the true plant's ``Â = F(θ) A``, one linear sweep per ``θ`` (radians).
        linear_gains: the gains of the linear sweeps.
        linear_duration: their length (s); the bound is read over the second half.
    """

    period: float = 0.02
    substeps: int = 2
    v: list[float] = field(default_factory=lambda: [0.5, 0.0])
    epsilon: float = 0.01
    peak: float = math.pi / 3
    bound_start: list[float] = field(default_factory=lambda: [-0.9, -0.1])
    bound_gains: list[float] = field(default_factory=lambda: [1.0, 2.0, 4.0, 8.0, 16.0, 32.0])
    bound_duration: float = 4.0
    alpha: float = math.pi / 4
    gains: list[float] = field(default_factory=lambda: [0.5, 1.0, 2.0, 4.0, 8.0])
    initial_errors: list[float] = field(default_factory=lambda: np.geomspace(0.1, 30.0, 10).round(4).tolist())
    box: float = 100.0
    region_v: list[float] = field(default_factory=lambda: [0.0, 0.0])
    duration: float = 25.0
    linear_a: list[list[float]] = field(default_factory=lambda: [[1.0, 0.2], [0.0, 0.8]])
    linear_b: list[list[float]] = field(default_factory=lambda: [[-0.5, 0.0], [0.0, -0.5]])
    linear_b_true: list[list[float]] = field(default_factory=lambda: [[-0.2, -0.2], [0.1, -0.3]])
    linear_rotations: list[float] = field(default_factory=lambda: [0.0, math.pi / 6])
    linear_gains: list[float] = field(default_factory=lambda: [2.0, 4.0, 8.0, 16.0, 32.0])
    linear_duration: float = 10.0

    def __post_init__(self):
        for name in ("period", "epsilon", "bound_duration", "box", "duration", "linear_duration"):
            if not 0 < getattr(self, name) < math.inf:
                raise ValueError(f"{name} must be positive and finite, got {getattr(self, name)}")
        for name in ("bound_gains", "gains", "initial_errors", "linear_gains"):
            values = getattr(self, name)
            if len(values) < 2 or min(values) <= 0:
                raise ValueError(f"{name} needs at least two positive values, got {values}")
        gains = self.bound_gains + self.gains + self.linear_gains
        if max(gains) * self.period >= 2:
            raise ValueError(
                f"every λT must be below 2 (the sampled integrator); λ up to {max(gains)}, T = {self.period}"
            )
        if not 0 < self.peak < math.pi / 2 or not 0 <= self.alpha < math.pi / 2:
            raise ValueError(
                f"peak must lie in (0, π/2) and alpha in [0, π/2) (sign-proper); got {self.peak}, {self.alpha}"
            )
        if not self.linear_rotations or max(abs(r) for r in self.linear_rotations) >= math.pi / 2:
            raise ValueError(f"linear_rotations need values in (−π/2, π/2), got {self.linear_rotations}")


@dataclass
class BoundSweep:
    """The ultimate bound against ``λ`` (inhomogeneous rotation, ``z(0) = 0``).

    Attributes:
        sign_properness: ``Λ`` of the perturbation.
        gains: ``λ`` per run.
        bound: ``sup_t ‖z‖`` per run.
        status: how each run ended.
    """

    sign_properness: float
    gains: list[float]
    bound: list[float]
    status: list[Status]

    @property
    def slope(self) -> float | None:
        """The log–log slope of the bound against ``λ`` (Theorem 1: −1; None: not measured)."""
        return loglog_slope(self.gains, self.bound)


@dataclass
class AbsorptionSweep:
    """The absorption (or region) runs: every gain with every initial error, ``(G, E)`` lists.

    Attributes:
        box: the state space's half-width.
        gains: ``λ`` ``(G,)``.
        initial_errors: ``‖z(0)‖`` ``(E,)``.
        time: the first time ``‖z‖ < ε``, NaN if never (the plant left or time ran out).
        predicted: the sampled recurrence's absorption time (:func:`absorption_steps`).
        w_final: ``w`` at each run's end (``(G, E, 2)``).
        left: which plants left the state space.
    """

    box: float
    gains: list[float]
    initial_errors: list[float]
    time: list[list[float]]
    predicted: list[list[float]]
    w_final: list[list[list[float]]]
    left: list[list[bool]]

    def absorbed(self) -> np.ndarray:
        """``(G, E)`` True where ``z`` was absorbed."""
        return np.isfinite(np.asarray(self.time))

    def largest_absorbed(self) -> list[float]:
        """Per gain the largest ``‖z(0)‖`` absorbed (NaN: none)."""
        ok, e = self.absorbed(), np.asarray(self.initial_errors)
        return [float(e[row].max()) if row.any() else math.nan for row in ok]

    def gain_slope(self) -> float | None:
        """The log–log slope of the absorption time against ``λ``, averaged over the initial errors whose
        slope was measured (−1 predicted; None: at no initial error were two gains absorbed)."""
        t = np.asarray(self.time)
        return _mean_slope([loglog_slope(self.gains, t[:, j]) for j in range(t.shape[1])])

    def error_slope(self) -> float | None:
        """The log–log slope of ``λ ×`` the absorption time against ``‖z(0)‖``, averaged over the gains whose
        slope was measured (the paper's ``T ∝ ‖z(0)‖/λ``: 1; None: at no gain were two errors absorbed)."""
        t = np.asarray(self.time) * np.asarray(self.gains)[:, None]
        return _mean_slope([loglog_slope(self.initial_errors, row) for row in t])

    def worst_mismatch(self) -> float | None:
        """The largest ``|time − predicted|`` over the absorbed runs (s; None: none was absorbed)."""
        t, p = np.asarray(self.time), np.asarray(self.predicted)
        ok = self.absorbed()
        return float(np.abs(t - p)[ok].max()) if ok.any() else None


@dataclass
class LinearSweep:
    """The linear plant with a wrong ``B̂`` (and ``Â = F(θ) A``) against the bound.

    Attributes:
        rotation: ``θ``.
        sign_properness: ``Λ`` of ``D = Â A⁻¹`` (:func:`~sensorimotor.sign_properness.sign_properness`).
        delta: ``‖B̂ − D B‖``.
        gains: ``λ`` per run.
        measured: ``sup ‖z‖`` over the second half of each run.
        steady: the continuous-time steady state ``‖z*‖``.
        paper: the paper's term ``2 ‖B̂ − D B‖ v̄ / (λΛ)``.
        bound: the Liapunov bound :func:`linear_bound`.
    """

    rotation: float
    sign_properness: float
    delta: float
    gains: list[float]
    measured: list[float]
    steady: list[float]
    paper: list[float]
    bound: list[float]

    @property
    def below(self) -> bool:
        """Every measured bound below the Liapunov bound."""
        return all(m <= b for m, b in zip(self.measured, self.bound))


def bound_sweep(config: TheoremConfig) -> BoundSweep:
    """The ultimate-bound sweep: one batch over ``bound_gains``, each started with ``z(0) = 0``."""
    plant, nominal = PointPlant(RadialRotation(config.peak)), PointPlant()
    gains = _tensor(config.bound_gains)
    q0 = _tensor(config.bound_start).expand(len(gains), 2).clone()
    v = _tensor(config.v).expand_as(q0)
    w0 = plant.inverse(q0, v) - v  # the ideal compensation at the start: z(0) = 0
    task = Task.track(config.v)
    run = simulate(plant, PresetSDS(AnalyticModel(nominal), gains, w0), task, q0, duration=config.bound_duration,
                   period=config.period, substeps=config.substeps)  # fmt: skip
    z = error_norms(run, task)
    lam = sign_properness(plant, nominal, samples=2000).value
    return BoundSweep(lam, config.bound_gains, torch.nan_to_num(z, nan=0.0).amax(0).tolist(), run.status)


def absorption_sweep(config: TheoremConfig, box: float, field: list[float]) -> AbsorptionSweep:
    """Every gain with every initial error ``z(0)`` (pointing north) in one batch, in ``[−box, box]²``,
    tracking the constant ``field``."""
    g, e = len(config.gains), len(config.initial_errors)
    plant = PointPlant(Rotation(config.alpha), low=-box, high=box)
    gains = _tensor(config.gains).repeat_interleave(e)
    z0 = torch.stack([torch.zeros(g * e), _tensor(config.initial_errors).repeat(g)], 1).double()
    q0 = torch.zeros(g * e, 2, dtype=torch.float64)
    v = _tensor(field).expand_as(q0)
    w0 = rotate(v + z0, -config.alpha) - v  # F(α)(v + w0) − v = z(0)
    task = Task.track(field)
    run = simulate(plant, PresetSDS(AnalyticModel(PointPlant(low=-box, high=box)), gains, w0), task, q0,
                   duration=config.duration, period=config.period, substeps=config.substeps)  # fmt: skip
    below = error_norms(run, task) < config.epsilon  # NaN compares False
    first = torch.where(below.any(0), below.float().argmax(0).double() * config.period, math.nan)
    predicted = [
        absorption_steps(r, gain=lam, alpha=config.alpha, period=config.period, epsilon=config.epsilon) * config.period
        for lam in config.gains
        for r in config.initial_errors
    ]
    last = (run.length - 1).clamp_min(0)
    w_final = run.w[last, torch.arange(g * e)]
    left = torch.tensor([s == Status.LEFT for s in run.status])
    return AbsorptionSweep(
        box, config.gains, config.initial_errors, first.reshape(g, e).tolist(),
        np.asarray(predicted).reshape(g, e).tolist(), w_final.reshape(g, e, 2).tolist(), left.reshape(g, e).tolist(),
    )  # fmt: skip


def linear_sweep(config: TheoremConfig, rotation: float) -> LinearSweep:
    """The linear plant ``q̇ = F(θ) A u + B̂ q`` under SDS with the model ``(A, B)``: one batch over the gains."""
    a, b, b_true = (_tensor(x) for x in (config.linear_a, config.linear_b, config.linear_b_true))
    f = rotate(torch.eye(2, dtype=torch.float64).T.contiguous(), rotation).T  # F(θ), columns rotated
    box = 2 * config.linear_duration * (float(np.linalg.norm(config.v)) + 1)  # the drift stays inside
    nominal = LinearPlant(LinearParams(A=a, B=b), low=-box, high=box)
    plant = LinearPlant(LinearParams(A=f @ a, B=b_true), low=-box, high=box)
    gains = _tensor(config.linear_gains)
    q0 = torch.zeros(len(gains), 2, dtype=torch.float64)
    task = Task.track(config.v)
    run = simulate(plant, SDS(AnalyticModel(nominal), gains), task, q0, duration=config.linear_duration,
                   period=config.period, substeps=config.substeps)  # fmt: skip
    z = error_norms(run, task)
    measured = z[z.shape[0] // 2 :].nan_to_num(nan=0.0).amax(0).tolist()
    lam = sign_properness(plant, nominal, samples=200).value
    d = f  # D = Â A⁻¹ = F(θ)
    coupling = b_true - d @ b
    delta = float(torch.linalg.matrix_norm(coupling, ord=2))
    v, speed = _tensor(config.v), float(np.linalg.norm(config.v))
    steady = [float(torch.linalg.solve(g * d - coupling, coupling @ v).norm()) for g in config.linear_gains]
    return LinearSweep(
        rotation, lam, delta, config.linear_gains, measured, steady,
        [2 * delta * speed / (g * lam) for g in config.linear_gains],
        [linear_bound(delta, speed=speed, gain=g, sign=lam) for g in config.linear_gains],
    )  # fmt: skip


@dataclass(frozen=True)
class TheoremChecks:
    """Each part of the theorem against the measurement (a slope not measured fails its check).

    Attributes:
        bound_slope_ok: the ultimate bound's slope against ``λ`` is within :data:`SLOPE_TOLERANCE` of −1.
        absorption_gain_slope_ok: the absorption time's slope against ``λ`` is within it of −1.
        absorption_error_slope_ok: ``λ ×`` the absorption time's slope against ``‖z(0)‖`` is within it of 1.
        region_slope_ok: the largest absorbed ``‖z(0)‖``'s slope against ``λ`` in ``[−1, 1]²`` is within it
            of 1 (a slope the box's size gives: :class:`TheoremResult`).
        linear_below_bound: every linear sweep's measured bound lies below the Liapunov bound.
    """

    bound_slope_ok: bool
    absorption_gain_slope_ok: bool
    absorption_error_slope_ok: bool
    region_slope_ok: bool
    linear_below_bound: bool

    #: each check as the outcome names it.
    LABELS: ClassVar[dict[str, str]] = {
        "bound_slope_ok": "bound ∝ 1/λ",
        "absorption_gain_slope_ok": "absorption time ∝ 1/λ",
        "absorption_error_slope_ok": "absorption time ∝ ‖z(0)‖",
        "region_slope_ok": "largest absorbed ‖z(0)‖ ∝ λ in [−1, 1]²",
        "linear_below_bound": "linear plant below the bound",
    }

    def failing(self) -> list[str]:
        """The checks that fail, as the outcome names them."""
        return [label for name, label in self.LABELS.items() if not getattr(self, name)]


@dataclass
class TheoremResult(ClaimResult):
    """The four sweeps.

    The region sweep does not measure Theorem 1's ``K`` of ``‖z(0)‖ < Kλ``: in the ``[−1, 1]²`` box with
    ``v = 0`` the plant moves ``‖z(0)‖/λ`` before its error is absorbed, so the largest absorbed ``‖z(0)‖``
    is about ``λ`` × the distance to the edge (1) and its slope against ``λ`` is about 1 whatever ``K``
    is (``K`` bounds where the plant stays sign-proper; the constant rotation is sign-proper everywhere).

    Attributes:
        config: the settings.
        bound: the ultimate bound against ``λ``.
        absorption: the absorption runs in the large box.
        region: the same runs in the ``[−1, 1]²`` box.
        linear: one linear-plant sweep per rotation of ``Â``.
    """

    key: ClassVar[str] = "theorem"
    statement: ClassVar[str] = (
        "for a sign-proper perturbation the tracking error is uniformly ultimately bounded, with bound ∝ 1/λ, "
        "absorption time ∝ ‖z(0)‖/λ and region of attraction ‖z(0)‖ < Kλ; for the linear plant with a wrong B̂ "
        "the bound is a term in ‖B̂ − B‖ v̄/(λΛ)"
    )
    source: ClassVar[str] = "000 §3.1 Theorem 1, Proposition 2, §3.2, Appendix B"
    config: TheoremConfig
    bound: BoundSweep
    absorption: AbsorptionSweep
    region: AbsorptionSweep
    linear: list[LinearSweep]

    def checks(self) -> TheoremChecks:
        """Each part of the theorem against the measurement."""
        return TheoremChecks(
            bound_slope_ok=_slope_ok(self.bound.slope, -1),
            absorption_gain_slope_ok=_slope_ok(self.absorption.gain_slope(), -1),
            absorption_error_slope_ok=_slope_ok(self.absorption.error_slope(), 1),
            region_slope_ok=_slope_ok(self.region_slope(), 1),
            linear_below_bound=all(s.below for s in self.linear),
        )

    def region_slope(self) -> float | None:
        """The log–log slope of the largest absorbed ``‖z(0)‖`` against ``λ`` in the ``[−1, 1]²`` box (1: the
        box's size, see the class docstring; None: fewer than two gains absorbed any)."""
        return loglog_slope(self.region.gains, self.region.largest_absorbed())

    def region_reach(self) -> list[float]:
        """Per gain the largest absorbed ``‖z(0)‖ / λ``: how far the plant moved before absorbing it (NaN: none)."""
        return [e / g for g, e in zip(self.region.gains, self.region.largest_absorbed())]

    @property
    def verdict(self) -> Verdict:
        """Reproduced if every check holds; partly if the bound and the linear plant's bound do; else not."""
        c = self.checks()
        if not c.failing():
            return Verdict.REPRODUCED
        if c.bound_slope_ok and c.linear_below_bound:
            return Verdict.PARTLY
        return Verdict.NOT

    @property
    def outcome(self) -> str:
        """The slopes, what the region's slope measures and the linear plant's margin."""
        failing = self.checks().failing()
        ratio = max(m / b for s in self.linear for m, b in zip(s.measured, s.bound))
        mismatch = self.absorption.worst_mismatch()
        matched = "no run absorbed" if mismatch is None else f"matched within {mismatch:.3g} s"
        reach = [x for x in self.region_reach() if math.isfinite(x)]
        moved = (
            f"the largest absorbed ‖z(0)‖/λ is {min(reach):.2g}–{max(reach):.2g}" if reach else "nothing was absorbed"
        )
        return (
            f"Log–log slopes: ultimate bound against λ {shown(self.bound.slope, '.2f')} (−1 predicted); absorption "
            f"time against λ {shown(self.absorption.gain_slope(), '.2f')} (−1), λ·time against ‖z(0)‖ "
            f"{shown(self.absorption.error_slope(), '.2f')} (the paper's 1; the sampled recurrence gives "
            f"ln(‖z(0)‖/ε), {matched}); largest absorbed ‖z(0)‖ against λ in [−1, 1]² "
            f"{shown(self.region_slope(), '.2f')} (1), but that is the box's size, not Theorem 1's K: holding still, "
            f"the plant moves ‖z(0)‖/λ before z is absorbed and leaves the box first where that exceeds the "
            f"distance to its edge, 1 ({moved}). "
            f"The linear plant's measured bound is at most {ratio:.2f} of the Liapunov bound. "
            + ("Every check holds." if not failing else f"Not as stated: {'; '.join(failing)}.")
        )

    def to_dict(self) -> dict[str, Any]:
        """The settings, the sweeps, the slopes and the checks."""
        return {
            "config": asdict(self.config),
            "bound": {**asdict(self.bound), "slope": self.bound.slope},
            "absorption": {
                **asdict(self.absorption),
                "gain_slope": self.absorption.gain_slope(),
                "error_slope": self.absorption.error_slope(),
            },  # fmt: skip
            "region": {
                **asdict(self.region),
                "largest_absorbed": self.region.largest_absorbed(),
                "slope": self.region_slope(),
            },  # fmt: skip
            "linear": [asdict(s) for s in self.linear],
            "checks": asdict(self.checks()),
        }

    def figures(self) -> dict[str, Figure]:
        """``theorem_sweeps.png``: the four sweeps."""
        return {"theorem_sweeps.png": plot_theorem(self)}

    def table(self) -> str:
        """The sweeps' numbers."""
        b, a = self.bound, self.absorption
        rows = [f"ultimate bound (Λ = {b.sign_properness:.3f}): λ → sup ‖z‖"]
        rows += [f"  {g:6g}  {z:.4g}" for g, z in zip(b.gains, b.bound)]
        rows.append(f"absorption time (s) to ‖z‖ < {self.config.epsilon:g}, measured / sampled recurrence; rows λ, "
                    f"columns ‖z(0)‖ = {', '.join(f'{e:g}' for e in a.initial_errors)}")  # fmt: skip
        for g, t, p in zip(a.gains, a.time, a.predicted):
            rows.append(f"  {g:4g}  " + " ".join(f"{x:5.2f}/{y:5.2f}" for x, y in zip(t, p)))
        rows.append("region in [−1, 1]², v = 0: λ → largest absorbed ‖z(0)‖ (/λ: how far the plant moved, ≈ the "
                    "distance to the edge, 1; the box's size, not Theorem 1's K)")  # fmt: skip
        rows += [f"  {g:4g}  {e:.3g} ({e / g:.3g})" for g, e in zip(self.region.gains, self.region.largest_absorbed())]
        for s in self.linear:
            rows.append(f"linear plant, Â = F({math.degrees(s.rotation):.0f}°) A: Λ = {s.sign_properness:.3f}, "
                        f"‖B̂ − D B‖ = {s.delta:.3f}; λ, measured, steady ‖z*‖, paper's term, bound")  # fmt: skip
            rows += [f"  {g:4g}  {m:.4g}  {z:.4g}  {p:.4g}  {q:.4g}"
                     for g, m, z, p, q in zip(s.gains, s.measured, s.steady, s.paper, s.bound)]  # fmt: skip
        return "\n".join(rows)


def plot_theorem(result: TheoremResult) -> Figure:
    """Four panels: the ultimate bound against λ, the absorption time against ``‖z(0)‖/λ``, the region of
    attraction, the linear plant against its bound."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 9), layout="constrained")
    (ax_b, ax_t), (ax_r, ax_l) = fig.subplots(2, 2)
    b = result.bound
    ax_b.loglog(b.gains, b.bound, "o-", label="sup ‖z‖, measured")
    ax_b.loglog(b.gains, b.bound[-1] * b.gains[-1] / np.asarray(b.gains), "k:", label="∝ 1/λ")
    ax_b.set(xlabel="λ (1/s)", ylabel="sup ‖z‖ (state units/s)",
             title=f"(a) ultimate bound, q̇ = F(α(q)) u, peak {math.degrees(result.config.peak):.0f}°")  # fmt: skip
    ax_b.legend(fontsize=8)
    a = result.absorption
    x = np.asarray(a.initial_errors)[None, :] / np.asarray(a.gains)[:, None]
    for i, g in enumerate(a.gains):
        ax_t.loglog(x[i], a.time[i], "o", color=f"C{i}", label=f"λ = {g:g}, measured")
        ax_t.loglog(x[i], a.predicted[i], "-", color=f"C{i}", lw=0.8)
    ax_t.loglog(x.ravel(), x.ravel(), "k:", label="‖z(0)‖/λ (the paper's form)")
    ax_t.set(xlabel="‖z(0)‖/λ (state units)", ylabel=f"time to ‖z‖ < {result.config.epsilon:g} (s)",
             title=f"(b) absorption, q̇ = F({math.degrees(result.config.alpha):.0f}°) u; "
                   "lines: sampled recurrence")  # fmt: skip
    ax_t.legend(fontsize=7)
    r = result.region
    gg, ee = np.meshgrid(r.gains, r.initial_errors, indexing="ij")
    ok = r.absorbed()
    ax_r.loglog(gg[ok], ee[ok], "o", color="tab:green", label="absorbed")
    ax_r.loglog(gg[~ok], ee[~ok], "x", color="tab:red", label="left [−1, 1]² first")
    ax_r.loglog(r.gains, r.largest_absorbed(), "k-", lw=0.8, label="largest absorbed")
    ax_r.set(
        xlabel="λ (1/s)",
        ylabel="‖z(0)‖ (state units/s)",
        title="(c) absorbed before leaving [−1, 1]²: the box's size, not K",
    )
    ax_r.legend(fontsize=8, loc="lower right")
    for i, s in enumerate(result.linear):
        name = f"Â = F({math.degrees(s.rotation):.0f}°) A"
        ax_l.loglog(s.gains, s.measured, "o", color=f"C{i}", label=f"{name}: measured")
        ax_l.loglog(s.gains, s.bound, "-", color=f"C{i}", label=f"{name}: Liapunov bound")
        ax_l.loglog(s.gains, s.paper, ":", color=f"C{i}", label=f"{name}: 2‖B̂ − DB‖ v̄/(λΛ)")
    ax_l.set(
        xlabel="λ (1/s)", ylabel="ultimate ‖z‖ (state units/s)", title="(d) linear plant q̇ = Â u + B̂ q, model (A, B)"
    )
    ax_l.legend(fontsize=7)
    for ax, gains in ((ax_r, r.gains), (ax_l, result.linear[0].gains)):  # the swept gains, no crowded minor labels
        ax.set_xticks(list(gains), [f"{g:g}" for g in gains])
        ax.minorticks_off()
    fig.suptitle("Theorem 1 of the 1997 paper, measured")
    return fig


def reproduce(config: TheoremConfig | None = None, *, progress: bool = False) -> TheoremResult:
    """Run the four sweeps (module docstring); ``progress`` is accepted for the registry (the runs are short)."""
    config = config or TheoremConfig()
    return TheoremResult(
        config,
        bound_sweep(config),
        absorption_sweep(config, config.box, config.v),
        absorption_sweep(config, 1.0, config.region_v),
        [linear_sweep(config, r) for r in config.linear_rotations],
    )


__all__ = ["PresetSDS", "TheoremConfig", "TheoremResult", "absorption_steps", "linear_bound", "reproduce"]
