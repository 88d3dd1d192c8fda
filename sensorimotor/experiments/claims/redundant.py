"""Claim 9: redundant plants, and SDS against PD/PID (1997 paper §2 and §6.1).

**(i) A redundant plant.** The papers allow ``n ≤ m`` controls with ``A(q)`` of rank ``n`` and the
inverse dynamics ``p = A⁺(q) (q̇ − b(q))`` (1997 paper §2). Here a 2-D point is driven by
four actuators pulling in different directions, ``q̇ = Â u + c`` with ``Â (2, 4)``; the model is the
nominal plant ``q̇ = A u``, whose least-norm inverse ``A⁺`` SDS uses, while the true plant has one
actuator weaker and one turned, and a drift ``c``. Its perturbation ``D = Â A⁺`` is checked for
sign-properness (:func:`sensorimotor.sign_properness.sign_properness`). SDS follows a set-point
task (the proportional field ``v = Λ (g − q)`` to two set points in turn) for a sweep of ``λ``;
the readings are the mean speed-field tracking error ``‖z‖ = ‖q̇ − v(q)‖`` over the run (the time
integral of a decay at a rate ``∝ λ`` falls like ``1/λ``) against ``λ`` and the feedforward alone
(``λ = 0``), and how the redundant controls are spent: SDS's controls stay in
the row space of ``A`` (every term of ``u = A⁺ v + w`` is an ``A⁺ (…)``), so at rest they are
``u∞ = −Aᵀ (Â Aᵀ)⁻¹ c``, against the least-norm controls ``−Â⁺ c`` that would hold the true plant.

**(ii) SDS against PD/PID.** The 1997 paper §6.1: a conventional feedback controller needs
knowledge of the plant; SDS's feedback "closely fits the controlled plant, so our feedback may well
be faster than a linear feedback controller". Two plants, each with a wrong model:

* the point plant ``q̇ = F(α) u + b`` (a rotation and an additive drift), model ``q̇ = u``; the PID
  maps the error through the identity (``m = n``, as the paper says PID needs);
* the bioreactor of the chapter §3.1 with the wrong ``γ̂`` and its two-set-point task
  (:mod:`sensorimotor.experiments.bioreactor`); its ``A(c)`` is not positive definite, so the PID's
  output matrix is the model's ``A(c*)⁻¹`` at the first set point (``A`` does not depend on ``γ``),
  and its integral starts at the model's equilibrium controls where the reactor starts.

Both controllers run at the same control period with the same integrator. The task is the
speed field; its ideal response is the exact model's feedforward on the true plant (what the
field asks for). Each controller is tuned on the perturbed plant over a small grid by two
measures, the same for both:

* the RMS distance ``‖q(t) − q_ideal(t)‖`` from that response (SDS over ``λ`` with the task's field;
  PID over ``k_p × k_i × k_d``): how closely the perturbed plant is made to move as designed;
* the mean distance ``‖q(t) − g(t)‖`` to the set points, a measure that does not ask for the
  field's speed (SDS over the field gains ``Λ × λ``, PID over the same grid).

The tuned runs are also compared by the time to settle within ``band`` of each step and the error
at the end of each phase. A grid point that leaves the state space (an unstable gain: the sampled
SDS integrator on the rotated point plant needs ``λT < 2 cos α``) is not chosen.

A ratio whose denominator is zero or not finite (the controls' ratios of (i) with no drift ``c``,
say) is None, shown as "not measured", never NaN.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import torch
from torch import Tensor

from sensorimotor.experiments.bioreactor import BioreactorConfig, schedule
from sensorimotor.experiments.bioreactor import simulate_batch as bioreactor_batch
from sensorimotor.experiments.claims import ClaimResult, Verdict, shown
from sensorimotor.experiments.claims.comparison import Comparison, ControllerRun, GainGrid, compare
from sensorimotor.loop import Run, simulate
from sensorimotor.models import AnalyticModel
from sensorimotor.pid import PID
from sensorimotor.plants import (
    Additive,
    Bioreactor,
    BioreactorParams,
    LinearParams,
    LinearPlant,
    Plant,
    PointPlant,
    Rotation,
)
from sensorimotor.sds import SDS, Controller
from sensorimotor.sign_properness import sign_properness
from sensorimotor.tasks import Schedule, Task

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: the box of the 2-D plants: room around the set points for a controller that overshoots
BOX = 2.0


@dataclass
class RedundantConfig:
    """The settings of the claim's runs (defaults: the documented run).

    Attributes:
        start: the 2-D plants' initial state.
        setpoints: their set points, one per phase.
        phase: each phase's length, s.
        field_gain: ``Λ`` of the field ``Λ (g − q)``, 1/s.
        period: the control period of the 2-D plants, s.
        substeps: Runge–Kutta steps per control period.
        angles: the directions the redundant plant's actuators pull in, degrees (``m`` of them).
        strengths: the true actuators' strengths relative to the model's.
        turns: the true actuators' turns against the model's directions, degrees.
        drift: the true redundant plant's ``c`` (the model's is 0).
        gains: SDS's ``λ`` on the redundant plant, 1/s.
        rotation: the point plant's ``α``, degrees.
        additive: the point plant's drift ``b``.
        point: the point plant's gain grids.
        bioreactor: the bioreactor's task, model and sampling (:class:`BioreactorConfig`).
        bioreactor_grid: the bioreactor's gain grids.
        band: a step counts as settled within ``band`` times its size of the set point.
    """

    start: list[float] = field(default_factory=lambda: [-0.5, -0.5])
    setpoints: list[list[float]] = field(default_factory=lambda: [[0.5, 0.3], [-0.4, 0.6]])
    phase: float = 3.0
    field_gain: float = 2.0
    period: float = 0.02
    substeps: int = 4
    angles: list[float] = field(default_factory=lambda: [0.0, 60.0, 150.0, 240.0])
    strengths: list[float] = field(default_factory=lambda: [1.0, 0.4, 1.0, 1.0])
    turns: list[float] = field(default_factory=lambda: [0.0, 0.0, 50.0, 0.0])
    drift: list[float] = field(default_factory=lambda: [0.2, -0.1])
    gains: list[float] = field(default_factory=lambda: [1.0, 3.0, 10.0, 30.0, 90.0])
    rotation: float = 60.0
    additive: list[float] = field(default_factory=lambda: [0.3, -0.2])
    point: GainGrid = field(
        default_factory=lambda: GainGrid(
            sds=[1.0, 3.0, 10.0, 20.0, 40.0, 80.0],
            fields=[4.0, 8.0, 16.0, 32.0],
            kp=[1.0, 2.0, 4.0, 8.0, 16.0, 32.0],
            ki=[0.0, 1.0, 4.0, 16.0, 64.0],
            kd=[0.0, 0.1],
        )
    )
    bioreactor: BioreactorConfig = field(default_factory=BioreactorConfig)
    bioreactor_grid: GainGrid = field(
        default_factory=lambda: GainGrid(
            sds=[0.3, 1.0, 2.0, 4.0],
            fields=[1.0, 3.0],
            kp=[0.3, 1.0, 3.0, 6.0],
            ki=[0.0, 0.1, 0.3, 1.0, 3.0, 10.0],
            kd=[0.0, 0.3],
        )
    )
    band: float = 0.05

    def __post_init__(self):
        for name in ("phase", "field_gain", "period"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"{name} must be positive and finite, got {getattr(self, name)}")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise ValueError(f"substeps must be an integer >= 1, got {self.substeps}")
        points = [self.start, *self.setpoints]
        if not self.setpoints or any(len(p) != 2 or max(map(abs, p)) >= BOX for p in points):
            raise ValueError(f"start and set points must be 2-D points inside (-{BOX}, {BOX})², got {points}")
        m = len(self.angles)
        if m < 2 or len(self.strengths) != m or len(self.turns) != m:
            raise ValueError(
                f"the redundant plant needs >= 2 actuator angles and as many strengths and turns; "
                f"got {m}, {len(self.strengths)}, {len(self.turns)}"
            )
        if min(self.strengths) <= 0 or len(self.drift) != 2 or len(self.additive) != 2:
            raise ValueError("the strengths must be positive, the drift and the additive perturbation 2-D")
        if not self.gains or min(self.gains) <= 0 or max(self.gains) * self.period >= 2:
            raise ValueError(f"the gains λ must be positive with λ·T < 2 (T = {self.period}), got {self.gains}")
        if max(self.point.sds) * self.period >= 2 or max(self.bioreactor_grid.sds) * self.bioreactor.hold >= 2:
            raise ValueError("every SDS gain must keep λ·T < 2 at its plant's control period")
        if not 0 < self.band < 1:
            raise ValueError(f"band must lie in (0, 1), got {self.band}")

    @property
    def duration(self) -> float:
        """The 2-D runs' length, s."""
        return self.phase * len(self.setpoints)

    def task(self) -> Schedule:
        """The 2-D plants' set-point task: ``Task.hold`` each set point for a phase."""
        return Schedule(tuple((i * self.phase, Task.hold(g, self.field_gain)) for i, g in enumerate(self.setpoints)))


def actuators(angles: list[float], strengths: list[float] | None = None) -> Tensor:
    """``A (2, m)``: column ``j`` pulls in direction ``angles[j]`` (degrees) with ``strengths[j]`` (default 1)."""
    a = torch.tensor(angles, dtype=torch.float64).deg2rad()
    s = torch.ones_like(a) if strengths is None else torch.tensor(strengths, dtype=torch.float64)
    return torch.stack([s * a.cos(), s * a.sin()])


def redundant_plants(config: RedundantConfig) -> tuple[LinearPlant, LinearPlant]:
    """The true redundant plant ``q̇ = Â u + c`` and the model's ``q̇ = A u``."""
    true = actuators([a + t for a, t in zip(config.angles, config.turns)], config.strengths)
    nominal = actuators(config.angles)
    return (
        LinearPlant(LinearParams(A=true, c=torch.tensor(config.drift, dtype=torch.float64)), low=-BOX, high=BOX),
        LinearPlant(LinearParams(A=nominal), low=-BOX, high=BOX),
    )


def point_plant(config: RedundantConfig) -> PointPlant:
    """The perturbed point plant ``q̇ = F(α) u + b``."""
    return PointPlant(
        Rotation(math.radians(config.rotation)),
        Additive(torch.tensor(config.additive, dtype=torch.float64)),
        low=-BOX,
        high=BOX,
    )


def ratio(a: float, b: float) -> float | None:
    """``a / b``; None (not measured) when ``b`` is zero or either is not finite."""
    if b == 0 or not (math.isfinite(a) and math.isfinite(b)):
        return None
    return a / b


def compare_point(config: RedundantConfig, *, progress: bool = False) -> Comparison:
    """SDS and PID on the point plant ``q̇ = F(α) u + b`` with the model ``q̇ = u`` (a batch per field gain, and one)."""
    plant, grid = point_plant(config), config.point
    g = len(grid.sds)
    alpha = torch.tensor([math.radians(config.rotation)] + [0.0] * (g + 1), dtype=torch.float64)
    drift = torch.zeros(g + 2, 2, dtype=torch.float64)
    drift[0] = torch.tensor(config.additive, dtype=torch.float64)
    exact_first = AnalyticModel(PointPlant(Rotation(alpha), Additive(drift)))  # row 0: exact; the others: q̇ = u
    gains = torch.tensor([0.0, 0.0, *grid.sds], dtype=torch.float64)
    sds_runs = [(config.field_gain, _run_2d(config, plant, SDS(exact_first, gain=gains), g + 2, progress=progress))]
    for field_gain in grid.fields:
        sds = SDS(AnalyticModel(PointPlant()), gain=torch.tensor(grid.sds, dtype=torch.float64))
        sds_runs.append((field_gain, _run_2d(replace(config, field_gain=field_gain), plant, sds, g, progress=progress)))
    kp, ki, kd = grid.pid()
    pid_run = _run_2d(config, plant, PID(kp, ki, kd), len(kp), progress=progress)
    name = f"point q̇ = F({config.rotation:g}°) u + b, b = {tuple(config.additive)}; model q̇ = u"
    return compare(
        plant_name=name, sds_runs=sds_runs, pid_run=pid_run, grid=grid, task=config.task(), start=config.start,
        period=config.period, band=config.band, sign=sign_properness(plant, PointPlant(), samples=200).value,
    )  # fmt: skip


def compare_bioreactor(config: RedundantConfig, *, progress: bool = False) -> Comparison:
    """SDS and PID on the bioreactor with the wrong ``γ̂`` and the chapter's two-set-point task."""
    bio, grid = config.bioreactor, config.bioreactor_grid
    gamma = float(BioreactorParams().gamma)
    g = len(grid.sds)
    sds_runs = [
        (
            bio.field_gain,
            bioreactor_batch(
                bio, gammas=[gamma] + [bio.gamma_model] * (g + 1), gains=[0.0, 0.0, *grid.sds], hold=bio.hold,
                per_step=False, progress=progress, desc="bioreactor, SDS",
            ),
        )
    ]  # fmt: skip
    for field_gain in grid.fields:
        run = bioreactor_batch(
            replace(bio, field_gain=field_gain), gammas=[bio.gamma_model] * g, gains=grid.sds, hold=bio.hold,
            per_step=False, progress=progress, desc=f"bioreactor, SDS Λ = {field_gain:g}",
        )  # fmt: skip
        sds_runs.append((field_gain, run))
    model = Bioreactor(BioreactorParams(gamma=bio.gamma_model))
    start = torch.tensor([bio.start], dtype=torch.float64)
    output = torch.linalg.inv(model.control_matrix(torch.tensor([bio.setpoints[0]], dtype=torch.float64))[0])
    kp, ki, kd = grid.pid()
    pid = PID(kp, ki, kd, output=output, initial=model.equilibrium_controls(start)[0])
    pid_run = simulate(
        Bioreactor(), pid, schedule(bio), start.expand(len(kp), 2).contiguous(),
        duration=bio.phase * len(bio.setpoints), period=bio.hold, substeps=round(bio.hold / bio.dt),
        integrator=bio.integrator, progress=progress, desc="bioreactor, PID",
    )  # fmt: skip
    name = f"bioreactor, γ̂ = {bio.gamma_model:.3f} (γ = {gamma:g}); PID K = A(c₁*)⁻¹"
    return compare(
        plant_name=name, sds_runs=sds_runs, pid_run=pid_run, grid=grid, task=schedule(bio), start=bio.start,
        period=bio.hold, band=config.band, sign=sign_properness(Bioreactor(), model, samples=200).value,
    )  # fmt: skip


def _run_2d(config: RedundantConfig, plant: Plant, controller: Controller, batch: int, *, progress: bool) -> Run:
    """``batch`` copies of a 2-D plant from ``config.start`` under ``controller`` on the set-point task."""
    q0 = torch.tensor([config.start], dtype=torch.float64).expand(batch, 2).contiguous()
    return simulate(
        plant, controller, config.task(), q0, duration=config.duration, period=config.period,
        substeps=config.substeps, progress=progress, desc=f"{plant!r}, {type(controller).__name__}",
    )  # fmt: skip


@dataclass
class RedundantSweep:
    """SDS on the redundant plant: the λ sweep, the exact model, and the controls spent.

    Attributes:
        true_matrix: ``Â (2, m)``.
        model_matrix: ``A (2, m)``.
        perturbation: ``D = Â A⁺ (2, 2)``.
        sign_properness: ``Λ = λ_min(D + Dᵀ)``.
        gains: the λ of the sweep, 1/s.
        mean_error: the mean ``‖z‖`` over the periods per λ, 1/s.
        uncompensated_mean: the mean ``‖z‖`` of the feedforward alone (λ = 0).
        final_error: ``‖q − g‖`` at the end per λ.
        uncompensated_final: the same for λ = 0.
        control_ratio: per λ, ``‖u‖ / ‖u*‖`` over the last period: SDS's controls against the least-norm
            ``u* = Â⁺ (q̇ − c)`` that makes the same movement on the true plant (None: not measured,
            ``u* = 0``).
        rest_ratio: the closed form at rest, ``‖Aᵀ (Â Aᵀ)⁻¹ c‖ / ‖Â⁺ c‖`` (None: not measured, ``c = 0``).
        exact_error: the exact model's largest ``‖z‖``.
        exact_least_norm: the exact model's largest ``‖u − A⁺ (v − c)‖``.
        t: ``(S − 1,)`` the periods' start times.
        z: ``(S − 1, len(gains) + 1)`` ``‖z‖`` of λ = 0 and each λ.
        paths: ``(S, len(gains) + 1, 2)`` the states.
    """

    true_matrix: list[list[float]]
    model_matrix: list[list[float]]
    perturbation: list[list[float]]
    sign_properness: float
    gains: list[float]
    mean_error: list[float]
    uncompensated_mean: float
    final_error: list[float]
    uncompensated_final: float
    control_ratio: list[float | None]
    rest_ratio: float | None
    exact_error: float
    exact_least_norm: float
    t: np.ndarray
    z: np.ndarray
    paths: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (without the samples)."""
        skip = ("t", "z", "paths")
        return {k: v for k, v in asdict(self).items() if k not in skip}


def sweep_redundant(config: RedundantConfig, *, progress: bool = False) -> RedundantSweep:
    """SDS around the least-norm model on the redundant plant (one batch over λ) and around the exact model."""
    true, nominal = redundant_plants(config)
    task = config.task()
    gains = torch.tensor([0.0, *config.gains], dtype=torch.float64)
    run = _run_2d(config, true, SDS(AnalyticModel(nominal), gain=gains), len(gains), progress=progress)
    exact = _run_2d(config, true, SDS(AnalyticModel(true), gain=config.gains[-1]), 1, progress=progress)
    z = run.field_error(task).norm(dim=2).numpy()
    a_hat, a, c = true.params.A, nominal.params.A, true.params.c
    d = a_hat @ torch.linalg.pinv(a)
    moved = (run.q[-1] - run.q[-2]) / config.period  # the last period's movement, (B, 2)
    least = (moved - c) @ torch.linalg.pinv(a_hat).T  # the least-norm controls for it
    at_rest = a.T @ torch.linalg.solve(a_hat @ a.T, c)
    goal = torch.tensor(config.setpoints[-1], dtype=torch.float64)
    v = torch.stack([task.at(float(t)).velocity(exact.q[k]) for k, t in enumerate(exact.t[:-1])])[:, 0]
    return RedundantSweep(
        true_matrix=a_hat.tolist(),
        model_matrix=a.tolist(),
        perturbation=d.tolist(),
        sign_properness=sign_properness(true, nominal, samples=200).value,
        gains=list(config.gains),
        mean_error=z[:, 1:].mean(0).tolist(),
        uncompensated_mean=float(z[:, 0].mean()),
        final_error=(run.q[-1, 1:] - goal).norm(dim=1).tolist(),
        uncompensated_final=float((run.q[-1, 0] - goal).norm()),
        control_ratio=[ratio(a, b) for a, b in zip(run.u[-2, 1:].norm(dim=1).tolist(), least[1:].norm(dim=1).tolist())],
        rest_ratio=ratio(float(at_rest.norm()), float((torch.linalg.pinv(a_hat) @ c).norm())),
        exact_error=float(exact.field_error(task).norm(dim=2).max()),
        exact_least_norm=float((exact.u[:-1, 0] - (v - c) @ torch.linalg.pinv(a_hat).T).norm(dim=1).max()),
        t=run.t[:-1].numpy(),
        z=z,
        paths=run.q.numpy(),
    )


@dataclass
class RedundantResult(ClaimResult):
    """The claim's runs (see :class:`~sensorimotor.experiments.claims.ClaimResult`).

    Attributes:
        config: the settings.
        redundant: SDS on the redundant plant.
        point: SDS against PID on the point plant.
        bioreactor: SDS against PID on the bioreactor.
    """

    key: ClassVar[str] = "redundant"
    statement: ClassVar[str] = (
        "SDS controls plants with more controls than states through the least-norm inverse A⁺, and, since "
        "its feedback closely fits the plant, it may be faster than a linear (PD/PID) feedback controller"
    )
    source: ClassVar[str] = "000 §2, §6.1"
    config: RedundantConfig
    redundant: RedundantSweep
    point: Comparison
    bioreactor: Comparison

    @property
    def redundant_ok(self) -> bool:
        """Sign-proper, the error falls as λ grows, and at the largest λ it is under a tenth of the feedforward's."""
        r = self.redundant
        falling = all(b < a for a, b in zip(r.mean_error, r.mean_error[1:]))
        return r.sign_properness > 0 and falling and r.mean_error[-1] < 0.1 * r.uncompensated_mean

    def findings(self) -> dict[str, bool]:
        """What the verdict is made of: the redundant plant, and per plant SDS against PID by each measure."""
        return {
            "redundant plant controlled": self.redundant_ok,
            **{
                f"{name}: SDS {what}": getattr(c, attr)
                for name, c in (("point", self.point), ("bioreactor", self.bioreactor))
                for what, attr in (
                    ("follows the ideal response better", "follows_better"),
                    ("comes closer to the set points", "regulates_better"),
                )
            },
        }

    @property
    def verdict(self) -> Verdict:
        """Reproduced if every finding holds, not if none does, partly otherwise."""
        found = list(self.findings().values())
        return Verdict.REPRODUCED if all(found) else Verdict.NOT if not any(found) else Verdict.PARTLY

    @property
    def outcome(self) -> str:
        """The numbers and why the verdict."""
        r = self.redundant
        last = r.control_ratio[-1]
        spent = "‖u‖ against the least-norm not measured" if last is None else f"‖u‖ ends at {last:.2f}× the least-norm"
        parts = [
            f"redundant plant (m = {len(self.config.angles)}, Λ = {r.sign_properness:.2f}): mean ‖z‖ "
            f"{r.uncompensated_mean:.3g} without feedback, {r.mean_error[0]:.3g} → {r.mean_error[-1]:.3g} for "
            f"λ = {r.gains[0]:g} → {r.gains[-1]:g}; {spent} (closed form at rest {shown(r.rest_ratio, '.2f')})"
        ]
        for c, name in ((self.point, "point"), (self.bioreactor, "bioreactor")):
            parts.append(
                f"{name}: distance from the ideal SDS {c.sds.deviation:.2g} against PID {c.pid.deviation:.2g}, "
                f"mean distance to the set points SDS {c.sds_closest.mean_distance:.3g} "
                f"({c.sds_closest.label}) against PID {c.pid_closest.mean_distance:.3g} ({c.pid_closest.label})"
            )
        failed = [k for k, v in self.findings().items() if not v]
        why = "every finding holds" if not failed else "not: " + "; ".join(failed)
        return "; ".join(parts) + f" — {why}."

    def to_dict(self) -> dict[str, Any]:
        """The settings and every number."""
        return {
            "config": asdict(self.config),
            "findings": self.findings(),
            "redundant": self.redundant.to_dict(),
            "point": self.point.to_dict(),
            "bioreactor": self.bioreactor.to_dict(),
        }

    def figures(self) -> dict[str, Figure]:
        """``redundant_plant.png`` (:func:`plot_redundant`) and ``redundant_pid.png`` (:func:`plot_comparison`)."""
        return {"redundant_plant.png": plot_redundant(self), "redundant_pid.png": plot_comparison(self)}

    def table(self) -> str:
        """The λ sweep, then per plant the reported runs."""
        r = self.redundant

        def row(name: str, first: str, values: list[float] | list[float | None], form: str) -> str:
            return f"  {name:24s} {first:>9s}  " + "  ".join(shown(x, form) for x in values)

        rows = [
            row("redundant plant, λ (1/s)", "0", r.gains, "8g"),
            row("mean ‖z‖ (1/s)", f"{r.uncompensated_mean:.3g}", r.mean_error, "8.2e"),
            row("‖q − g‖ at the end", f"{r.uncompensated_final:.3g}", r.final_error, "8.2e"),
            row("‖u‖ / ‖u*‖ at the end", "", r.control_ratio, "8.3f"),
            f"  ‖u‖ / ‖u*‖ at rest, closed form {shown(r.rest_ratio, '.3f')}; exact model: max ‖z‖ "
            f"{r.exact_error:.1e}, max ‖u − Â⁺(v − c)‖ {r.exact_least_norm:.1e}",
        ]
        head = ("controller", "RMS ‖q − q_ideal‖", "mean ‖q − g‖", "settling (s)", "error at the ends")
        for c in (self.point, self.bioreactor):
            rows.append(f"{c.plant} (T = {c.period:g} s, Λ = {c.sign_properness:.2f})")
            rows.append(f"  {head[0]:36s} {head[1]:>17s} {head[2]:>12s} {head[3]:>13s} {head[4]:>18s}")
            for run in c.runs():
                end = ", ".join(f"{e:.1e}" for e in run.final_error)
                rows.append(
                    f"  {run.label:36s} {run.deviation:17.3e} {run.mean_distance:12.3e} {_settle(run):>13s} {end:>18s}"
                )
        return "\n".join(rows)


def _settle(run: ControllerRun) -> str:
    return "/".join("never" if s is None else f"{s:.2f}" for s in run.settling)


def reproduce(config: RedundantConfig | None = None, *, progress: bool = False) -> RedundantResult:
    """The claim's runs: the redundant plant's λ sweep, then SDS against PID on the point plant and the bioreactor.

    Args:
        config: the settings (None: the defaults, the documented run).
        progress: show a progress bar per batch.
    """
    config = RedundantConfig() if config is None else config
    return RedundantResult(
        config,
        sweep_redundant(config, progress=progress),
        compare_point(config, progress=progress),
        compare_bioreactor(config, progress=progress),
    )


def plot_redundant(result: RedundantResult) -> Figure:
    """The redundant plant: the mean ‖z‖ against λ (with ``1/λ``), ‖z(t)‖, and the paths in the plane."""
    from matplotlib.figure import Figure

    r, config = result.redundant, result.config
    fig = Figure(figsize=(15, 4.8), layout="constrained")
    left, middle, right = fig.subplots(1, 3)
    gain = np.array(r.gains)
    left.loglog(gain, r.mean_error, "o-", label="SDS, least-norm model A⁺")
    left.loglog(gain, r.mean_error[-1] * gain[-1] / gain, "k:", label="∝ 1/λ")
    left.axhline(r.uncompensated_mean, color="C3", ls="--", label="no feedback (λ = 0)")
    left.set(xlabel="λ (1/s)", ylabel="mean ‖q̇ − v(q)‖ (1/s)", title=f"tracking error, Λ = {r.sign_properness:.2f}")
    labels = ["λ = 0", *(f"λ = {g:g}" for g in r.gains)]
    for j in (0, 1, len(r.gains)):
        middle.semilogy(r.t, np.maximum(r.z[:, j], 1e-12), label=labels[j])
        right.plot(r.paths[:, j, 0], r.paths[:, j, 1], label=labels[j])
    middle.set(xlabel="time (s)", ylabel="‖q̇ − v(q)‖ (1/s)", title="tracking error over the run")
    goals = np.array(config.setpoints)
    right.plot(goals[:, 0], goals[:, 1], "k*", ms=12, label="set points")
    right.plot(*config.start, "ko", label="start")
    right.set(xlabel="q₁", ylabel="q₂", aspect="equal", title="paths")
    for ax in (left, middle, right):
        ax.legend(fontsize=8)
    fig.suptitle(
        f"A 2-D point driven by {len(config.angles)} actuators, one weaker ({min(config.strengths):g}×), one turned "
        f"({max(config.turns, key=abs):g}°), drift c = {tuple(config.drift)}: SDS around the nominal A⁺"
    )
    return fig


def plot_comparison(result: RedundantResult) -> Figure:
    """Per plant (rows): the distance to the set point of every reported run, and from the ideal response of
    the runs tuned to it, over time."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(14, 8.5), layout="constrained")
    axes = fig.subplots(2, 2)
    styles = (("k", "--"), ("C3", ":"), ("C0", "-"), ("C1", "-"), ("C0", "-."), ("C1", "-."))
    notes = ("", "", " (closest to the ideal)", " (closest to the ideal)", " (closest to g)", " (closest to g)")
    for row, (c, name) in enumerate(((result.point, "point plant"), (result.bioreactor, "bioreactor"))):
        for j, run in enumerate(c.runs()):
            (color, ls), label = styles[j], run.label + notes[j]
            axes[row, 0].plot(run.t, run.distance, color=color, ls=ls, label=label)
            if 0 < j < 4:  # the runs tuned to the ideal response (and the feedforward)
                axes[row, 1].semilogy(run.t, np.maximum(run.gap, 1e-9), color=color, ls=ls, label=label)
        axes[row, 0].set(xlabel="time (s)", ylabel="‖q − g‖ (state units)", title=f"{name}: distance to the set point")
        axes[row, 1].set(
            xlabel="time (s)", ylabel="‖q − q_ideal‖ (state units)", title=f"{name}: distance from the ideal response"
        )
        axes[row, 0].legend(fontsize=7, loc="upper right")
    fig.suptitle("SDS against PID: each tuned over its gain grid, by the distance from the ideal response or to g")
    return fig
