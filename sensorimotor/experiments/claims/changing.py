"""Claim 1: perturbations that change during a run (000 §6.2, nonstationary perturbations).

The 1997 paper's §6.2: if the perturbation changes slowly, a large enough ``λ`` keeps the error
ultimately bounded; fast changes (a robot arm grasping a heavy object) "may make the error signal
very large". Every plant here is a :class:`sensorimotor.plants.Scheduled` one whose parameters
jump during the run, each run as one batch of gains (``λ = 0``: the uncompensated controller):

* **arm** (:mod:`sensorimotor.experiments.arm`'s reach, the under-estimated model, held at the goal):
  the end mass ``M₂`` is multiplied by ``payload`` at ``grasp`` s (mid-motion) and restored at
  ``release`` s; SDS (differencing, Theorem 2.4) at several ``λ`` against computed torque (its own
  batch: the other controller). Error: ``‖θ(t) − θ_ideal(t)‖`` (rad), the perfectly tracked motion.
* **bioreactor** (the chapter's set-point task, the exact model before the step): ``γ`` steps by
  ``gamma_step`` at ``on`` s and back at ``off`` s; SDS at several ``λ`` against the feedforward
  model (``λ = 0``). Error: ``max(|ε₁|, |ε₂|)``, percent of the set point.
* **point plant** (Fig. 4's Track task, the exact model of ``q̇ = u``): the rotation ``F(α)`` is
  switched on at ``on`` s. Errors: the path deviation ``‖q(t) − (q₀ + v t)‖`` and the sampled
  velocity error ``z_k = v − (q_{k+1} − q_k)/T``.

**Closed form for the point plant.** With an exact model, ``u_k = v + w_k``, ``q_{k+1} − q_k = T F u_k``
and ``w_{k+1} = w_k + λT (v − F u_k)`` (:mod:`sensorimotor.sds`); ``w = 0`` until the switch, so
from the first period after it (``z₀ = (E − F) v``)::

    z_{j+1} = (E − λT F) z_j     ‖z_j‖ = ρʲ · 2 sin(α/2) ‖v‖,   ρ = |1 − λT e^{iα}|

The velocity error's peak does not depend on ``λ`` (the first period after the switch is flown
open loop); it falls below a tolerance ``tol`` after ``ln(peak/tol) / −ln ρ ≈ ln(peak/tol) / (λT cos α)``
periods (``−ln ρ ≈ λT cos α`` for ``λT ≪ 1``), i.e. ``ln(peak/tol) / (λ cos α)`` seconds, and the path
deviation it leaves, ``T Σ z_j → 2 sin(α/2) ‖v‖ / λ``, shrinks as ``1/λ``.

Each switch is read as a :class:`Response`: the error's peak in the window after it, the time until
it is back (for good) within the plant's tolerance, and the mean over the window's last seconds.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import torch
from torch import Tensor

from sensorimotor.experiments.arm import ArmConfig, controller, ideal_trajectory
from sensorimotor.experiments.bioreactor import BioreactorConfig, error_percent, schedule, targets
from sensorimotor.experiments.claims import ClaimResult, Verdict, loglog_slope
from sensorimotor.loop import Run, simulate
from sensorimotor.models import AnalyticModel
from sensorimotor.plants import (
    NOMINAL,
    Arm,
    ArmParams,
    Bioreactor,
    BioreactorParams,
    Plant,
    PointPlant,
    Rotation,
    Scheduled,
)
from sensorimotor.sds import SDS
from sensorimotor.tasks import Task

if TYPE_CHECKING:
    from matplotlib.figure import Figure


@dataclass
class ArmChange:
    """The arm's payload: grasped at ``grasp`` s, released at ``release`` s, the end mass × ``payload``."""

    payload: float = 2.0
    grasp: float = 0.5
    release: float = 3.0
    duration: float = 5.5
    gains: list[float] = field(default_factory=lambda: [10.0, 30.0, 100.0])
    tolerance: float = 0.02  # rad
    settle: float = 0.5


@dataclass
class BioreactorChange:
    """The bioreactor's ``γ`` steps by ``gamma_step`` (relative) at ``on`` s and back at ``off`` s."""

    gamma_step: float = 0.1
    on: float = 20.0
    off: float = 70.0
    hold: float = 0.05
    dt: float = 0.05
    gains: list[float] = field(default_factory=lambda: [0.3, 1.0, 3.0])
    tolerance: float = 0.5  # percent
    settle: float = 5.0


@dataclass
class PointChange:
    """The point plant's rotation ``F(alpha)`` switched on at ``on`` s, tracking ``v`` from ``start``."""

    alpha: float = math.pi / 4
    on: float = 1.0
    duration: float = 3.0
    v: list[float] = field(default_factory=lambda: [0.5, 0.0])
    start: list[float] = field(default_factory=lambda: [-0.85, -0.3])
    period: float = 0.02
    substeps: int = 2
    gains: list[float] = field(default_factory=lambda: [2.0, 4.0, 8.0, 16.0])
    tolerance: float = 0.01  # of the velocity error, state units/s
    settle: float = 0.5


@dataclass
class ChangingConfig:
    """The three plants' settings (defaults: the documented run)."""

    arm: ArmChange = field(default_factory=ArmChange)
    bioreactor: BioreactorChange = field(default_factory=BioreactorChange)
    point: PointChange = field(default_factory=PointChange)

    def __post_init__(self):
        a, b, p = self.arm, self.bioreactor, self.point
        if not (0 < a.grasp < a.release < a.duration and a.payload > 0):
            raise ValueError(f"need 0 < grasp < release < duration and a positive payload factor, got {a}")
        if not (0 < b.on < b.off < 100 and -1 < b.gamma_step < 10 and 0 < b.dt <= b.hold):
            raise ValueError(f"need 0 < on < off < 100 s, gamma_step in (-1, 10) and 0 < dt <= hold, got {b}")
        if not (0 < p.on < p.duration and p.period > 0):
            raise ValueError(f"need 0 < on < duration and a positive period, got {p}")
        for name, gains in (("arm", a.gains), ("bioreactor", b.gains), ("point", p.gains)):
            if not gains or min(gains) <= 0:
                raise ValueError(f"the {name} gains must be positive (λ = 0 is run anyway), got {gains}")


@dataclass
class Response:
    """How one run took one switch.

    Attributes:
        peak: the error's largest value in the window after the switch.
        recovery: seconds from the switch until the error is within the tolerance for the rest of the
            window (None: not back by the window's end).
        settled: the mean error over the window's last ``settle`` seconds.
    """

    peak: float
    recovery: float | None
    settled: float


def respond(
    t: np.ndarray, error: np.ndarray, *, start: float, stop: float, tolerance: float, settle: float
) -> Response:
    """The :class:`Response` of ``error (S,)`` at times ``t (S,)`` to a switch at ``start``, over ``[start, stop)``."""
    inside = (t >= start - 1e-9) & (t < stop - 1e-9)
    tw, ew = t[inside], error[inside]
    out = ew > tolerance
    recovery = 0.0 if not out.any() else None
    if out.any() and not out[-1]:
        recovery = float(tw[int(np.nonzero(out)[0][-1]) + 1] - start)
    return Response(float(ew.max()), recovery, float(ew[tw >= stop - settle - 1e-9].mean()))


@dataclass
class Switched:
    """One plant's batch: each run's error over time and its response to each switch.

    Attributes:
        plant: ``"arm"``, ``"bioreactor"`` or ``"point"``.
        error_name: what the error is, with its unit.
        switches: the switch times, s.
        gains: each run's ``λ`` (0: the uncompensated controller).
        t: ``(S,)`` the sample times, s.
        error: ``(S, R)`` each run's error.
        responses: ``responses[r][s]``, run ``r``'s response to switch ``s``.
    """

    plant: str
    error_name: str
    switches: list[float]
    gains: list[float]
    t: np.ndarray
    error: np.ndarray
    responses: list[list[Response]]

    def compensated(self) -> list[int]:
        """The runs with ``λ > 0``, by increasing gain."""
        return sorted((r for r, g in enumerate(self.gains) if g > 0), key=lambda r: self.gains[r])

    def slope(self, switch: int = 0) -> float | None:
        """The log–log slope of the peak against ``λ`` over the SDS runs (−1: ``∝ 1/λ``;
        :func:`~sensorimotor.experiments.claims.loglog_slope`, None: fewer than two positive peaks)."""
        runs = self.compensated()
        return loglog_slope([self.gains[r] for r in runs], [self.responses[r][switch].peak for r in runs])

    def recovery_falls(self, switch: int = 0) -> bool:
        """Whether the SDS runs' recovery time does not grow with ``λ`` (a run not back counts as ∞)."""
        times = [self.responses[r][switch].recovery for r in self.compensated()]
        values = [math.inf if x is None else x for x in times]
        return all(b <= a + 1e-9 for a, b in zip(values, values[1:])) and math.isfinite(values[-1])

    def beats_uncompensated(self, switch: int = 0) -> bool:
        """Whether the strongest SDS run settles with less error than the uncompensated one."""
        zero = [r for r, g in enumerate(self.gains) if g == 0][0]
        return self.responses[self.compensated()[-1]][switch].settled < self.responses[zero][switch].settled

    def to_dict(self) -> dict[str, Any]:
        """The responses per run and switch, the peak's slope against λ (None: not measured)."""
        return {
            "error": self.error_name,
            "switches": self.switches,
            "runs": [{"lambda": g, "responses": [asdict(x) for x in rs]} for g, rs in zip(self.gains, self.responses)],
            "peak_slope": [self.slope(s) for s in range(len(self.switches))],
        }


def _measure(
    plant: str, error_name: str, switches: list[float], gains: list[float], t: np.ndarray, error: np.ndarray,
    *, ends: list[float], tolerance: float, settle: float,
) -> Switched:  # fmt: skip
    """The responses of every run of ``error (S, R)`` to each switch, each switch's window ending at ``ends``."""
    responses = [
        [respond(t, error[:, r], start=s, stop=e, tolerance=tolerance, settle=settle) for s, e in zip(switches, ends)]
        for r in range(error.shape[1])
    ]
    return Switched(plant, error_name, switches, gains, t, error, responses)


def arm_plant(change: ArmChange, batch: int) -> Scheduled:
    """The nominal arm that grasps the payload and releases it, ``batch`` copies."""
    grasped = replace(NOMINAL, M2=float(NOMINAL.M2) * change.payload)
    stack = [ArmParams.stack([p] * batch) for p in (NOMINAL, grasped, NOMINAL)]
    return Scheduled(Arm(), ((0.0, stack[0]), (change.grasp, stack[1]), (change.release, stack[2])))


def arm_batch(change: ArmChange, plant_for: Callable[[ArmChange, int], Plant] = arm_plant) -> Switched:
    """Computed torque (λ = 0) and SDS at each gain on the grasping arm, holding the goal."""
    config = ArmConfig()
    task = Task.reach(config.theta_d, tolerance=None, gain=config.position_gain,
                      acceleration_gain=config.acceleration_gain)  # fmt: skip
    runs = []
    for name, gains in (("computed_torque", [0.0]), ("sds", change.gains)):
        q0 = torch.tensor([config.theta0 + [0.0] * 3], dtype=torch.float64).expand(len(gains), 6).contiguous()
        sds = controller(config, name, torch.tensor(gains, dtype=torch.float64))
        runs.append(simulate(plant_for(change, len(gains)), sds, task, q0, duration=change.duration,
                             period=config.fast, substeps=round(config.fast / config.dt),
                             integrator=config.integrator))  # fmt: skip
    t = runs[0].t.numpy()
    ideal = ideal_trajectory(config, t)
    error = np.concatenate([np.linalg.norm(r.q[:, :, :3].numpy() - ideal[:, None], axis=2) for r in runs], 1)
    switches, ends = [change.grasp, change.release], [change.release, change.duration]
    return _measure("arm", "‖θ − θ_ideal‖ (rad)", switches, [0.0] + change.gains, t, error, ends=ends,
                    tolerance=change.tolerance, settle=change.settle)  # fmt: skip


def bioreactor_plant(change: BioreactorChange) -> Scheduled:
    """The reactor whose ``γ`` steps at ``on`` and back at ``off``."""
    gamma = float(BioreactorParams().gamma)
    stepped = BioreactorParams(gamma=gamma * (1 + change.gamma_step))
    return Scheduled(Bioreactor(), ((0.0, BioreactorParams()), (change.on, stepped), (change.off, BioreactorParams())))


def bioreactor_run(change: BioreactorChange, plant: Plant) -> Run:
    """The feedforward model (λ = 0) and SDS at each gain around the exact model, one batch on ``plant``."""
    bio = BioreactorConfig()
    gains = [0.0] + change.gains
    q0 = torch.tensor([bio.start], dtype=torch.float64).expand(len(gains), 2).contiguous()
    sds = SDS(AnalyticModel(Bioreactor()), gain=torch.tensor(gains, dtype=torch.float64))
    return simulate(plant, sds, schedule(bio), q0, duration=bio.phase * len(bio.setpoints), period=change.hold,
                    substeps=max(1, round(change.hold / change.dt)), integrator="euler")  # fmt: skip


def bioreactor_batch(change: BioreactorChange) -> Switched:
    """The bioreactor's batch on the stepped plant, measured."""
    bio = BioreactorConfig()
    run = bioreactor_run(change, bioreactor_plant(change))
    t = run.t.numpy()
    target = targets(bio, t)
    error = np.abs(error_percent(run.q.numpy(), target[:, None])).max(2)
    ends = [bio.phase, bio.phase * len(bio.setpoints)]
    return _measure("bioreactor", "max |ε| (% of the set point)", [change.on, change.off], [0.0] + change.gains, t,
                    error, ends=ends, tolerance=change.tolerance, settle=change.settle)  # fmt: skip


def point_plant(change: PointChange) -> Scheduled:
    """``q̇ = u`` until ``on``, then ``q̇ = F(α) u``."""
    return Scheduled(PointPlant(), ((0.0, ()), (change.on, (Rotation(change.alpha),))))


def point_run(change: PointChange, plant: Plant, start: Sequence[float] | Tensor, duration: float) -> Run:
    """SDS around the exact model of ``q̇ = u`` at ``λ = 0`` and each gain, tracking ``v``; one batch on ``plant``."""
    gains = [0.0] + change.gains
    q0 = torch.as_tensor(start, dtype=torch.float64).reshape(-1, 2).expand(len(gains), 2).contiguous()
    sds = SDS(AnalyticModel(PointPlant()), gain=torch.tensor(gains, dtype=torch.float64))
    return simulate(plant, sds, Task.track(change.v), q0, duration=duration, period=change.period,
                    substeps=change.substeps)  # fmt: skip


def velocity_error(change: PointChange, run: Run) -> np.ndarray:
    """``(S − 1, R)`` the sampled velocity error ``‖v − (q_{k+1} − q_k)/T‖``."""
    return np.linalg.norm(np.asarray(change.v) - run.velocity().numpy(), axis=2)


def point_closed_form(change: PointChange, gain: float, periods: int) -> np.ndarray:
    """``‖z_j‖ (periods,)`` of the closed form (module docstring): ``ρʲ · 2 sin(α/2) ‖v‖``."""
    rho = abs(1 - gain * change.period * complex(math.cos(change.alpha), math.sin(change.alpha)))
    return rho ** np.arange(periods) * 2 * math.sin(change.alpha / 2) * float(np.linalg.norm(change.v))


@dataclass
class PointSwitched:
    """The point plant's batch: the path deviation, the velocity error, and the closed form's peak and rates.

    Attributes:
        deviation: the path deviation's responses.
        velocity: the velocity error's responses.
        predicted_peak: ``2 sin(α/2) ‖v‖``, the closed form's velocity-error peak.
        predicted_offset: ``2 sin(α/2) ‖v‖ / λ`` per run (λ = 0: None, it grows without bound).
    """

    deviation: Switched
    velocity: Switched
    predicted_peak: float
    predicted_offset: list[float | None]

    def to_dict(self) -> dict[str, Any]:
        """Both errors' responses and the closed form's numbers."""
        return {
            "deviation": self.deviation.to_dict(),
            "velocity_error": self.velocity.to_dict(),
            "predicted_velocity_peak": self.predicted_peak,
            "predicted_offset": self.predicted_offset,
        }


def point_batch(change: PointChange) -> PointSwitched:
    """The point plant's batch, measured against the closed form."""
    run = point_run(change, point_plant(change), change.start, change.duration)
    t = run.t.numpy()
    ideal = np.asarray(change.start) + t[:, None] * np.asarray(change.v)
    deviation = np.linalg.norm(run.q.numpy() - ideal[:, None], axis=2)
    gains = [0.0] + change.gains
    ends, settle = [change.duration + change.period], change.settle
    dev = _measure("point", "‖q − (q₀ + v t)‖ (state units)", [change.on], gains, t, deviation, ends=ends,
                   tolerance=math.inf, settle=settle)  # fmt: skip
    vel = _measure("point", "‖v − q̇‖ (state units/s)", [change.on], gains, t[:-1], velocity_error(change, run),
                   ends=ends, tolerance=change.tolerance, settle=settle)  # fmt: skip
    peak = 2 * math.sin(change.alpha / 2) * float(np.linalg.norm(change.v))
    return PointSwitched(dev, vel, peak, [None if g == 0 else peak / g for g in gains])


@dataclass(frozen=True)
class ChangingChecks:
    """Whether each plant shows the claim (:meth:`ChangingResult.passes`).

    Attributes:
        arm: the grasping arm.
        bioreactor: the stepped bioreactor.
        point: the point plant with the rotation switched on (its path deviation's peak, its velocity
            error's recovery).
    """

    arm: bool
    bioreactor: bool
    point: bool


@dataclass
class ChangingResult(ClaimResult):
    """Claim 1's three batches.

    Attributes:
        config: the settings.
        arm: the grasping arm.
        bioreactor: the stepped bioreactor.
        point: the point plant with the rotation switched on.
    """

    key: ClassVar[str] = "changing"
    statement: ClassVar[str] = (
        "a perturbation that changes during the run is compensated for large λ, the error after a fast change "
        "(a payload grasped) large but shrinking with λ"
    )
    source: ClassVar[str] = "000 §6.2"
    config: ChangingConfig
    arm: Switched
    bioreactor: Switched
    point: PointSwitched

    def plants(self) -> list[Switched]:
        """The batches read for the verdict: the arm, the bioreactor, the point plant's path deviation."""
        return [self.arm, self.bioreactor, self.point.deviation]

    def passes(self, s: Switched) -> bool:
        """Whether the batch ``s`` (one of :meth:`plants`) shows the claim: the peak shrinks about as
        ``1/λ`` (slope measured and in ``[−1.5, −0.5]``), the recovery time does not grow with λ, and
        the strongest SDS settles below the uncompensated controller."""
        slope = s.slope(0)
        slope_ok = slope is not None and -1.5 <= slope <= -0.5
        # the point plant's deviation is an offset that stays (no position feedback): its velocity error recovers
        recovery_ok = (self.point.velocity if s is self.point.deviation else s).recovery_falls(0)
        return slope_ok and recovery_ok and s.beats_uncompensated(0)

    def checks(self) -> ChangingChecks:
        """Per plant whether it passes (:meth:`passes`)."""
        return ChangingChecks(
            arm=self.passes(self.arm),
            bioreactor=self.passes(self.bioreactor),
            point=self.passes(self.point.deviation),
        )

    @property
    def verdict(self) -> Verdict:
        """Reproduced if every plant passes :meth:`checks`, partly if some do, otherwise not."""
        passed = list(asdict(self.checks()).values())
        return Verdict.REPRODUCED if all(passed) else Verdict.PARTLY if any(passed) else Verdict.NOT

    @property
    def outcome(self) -> str:
        """The peaks' slopes against λ and the uncompensated controllers' peaks."""

        def zero(s: Switched) -> Response:
            return s.responses[[r for r, g in enumerate(s.gains) if g == 0][0]][0]

        parts = []
        for s in self.plants():
            top = s.responses[s.compensated()[-1]][0]
            slope = s.slope(0)
            scaling = "peak's slope against λ not measured" if slope is None else f"peak ∝ λ^{slope:.2f}"
            parts.append(
                f"{s.plant}: {scaling}, at λ = {s.gains[s.compensated()[-1]]:g} {top.peak:.3g} vs "
                f"{zero(s).peak:.3g} uncompensated"
            )
        failed = [k for k, ok in asdict(self.checks()).items() if not ok]
        why = (
            "every plant's peak shrinks ~1/λ and it recovers faster" if not failed else f"fails on {', '.join(failed)}"
        )
        return "; ".join(parts) + f" ({why})."

    def to_dict(self) -> dict[str, Any]:
        """The settings and each plant's responses."""
        return {
            "config": asdict(self.config),
            "arm": self.arm.to_dict(),
            "bioreactor": self.bioreactor.to_dict(),
            "point": self.point.to_dict(),
            "checks": asdict(self.checks()),
        }

    def figures(self) -> dict[str, Figure]:
        """``changing_errors.png`` (:func:`plot_changing`)."""
        return {"changing_errors.png": plot_changing(self)}

    def table(self) -> str:
        """Per plant, run and switch: peak, recovery time, settled error."""
        rows = ["plant       λ        switch at  peak        recovery, s  settled"]
        for s in [*self.plants(), self.point.velocity]:
            rows.append(f"-- {s.plant}: {s.error_name}")
            for g, rs in zip(s.gains, s.responses):
                for at, x in zip(s.switches, rs):
                    rec = "not back" if x.recovery is None else f"{x.recovery:.3g}"
                    rec = "—" if s is self.point.deviation else rec  # an offset that stays: no tolerance
                    rows.append(f"{s.plant:11s} {g:<8g} {at:9g}  {x.peak:<10.4g}  {rec:11s}  {x.settled:.4g}")
        rows.append(f"point closed form: velocity-error peak {self.point.predicted_peak:.4g}, offset 2 sin(α/2)‖v‖/λ")
        return "\n".join(rows)


def reproduce(config: ChangingConfig | None = None, *, progress: bool = False) -> ChangingResult:
    """The three batches (module docstring)."""
    config = ChangingConfig() if config is None else config
    return ChangingResult(config, arm_batch(config.arm), bioreactor_batch(config.bioreactor), point_batch(config.point))


def plot_changing(result: ChangingResult) -> Figure:
    """Each plant's error against time, one curve per λ (black: uncompensated), the switches dotted;
    right column: the peak after the first switch against λ with a ``1/λ`` reference."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(13, 10), layout="constrained")
    axes = fig.subplots(3, 2, width_ratios=[2.2, 1])
    for i, s in enumerate(result.plants()):
        ax = axes[i, 0]
        for r, g in enumerate(s.gains):
            style = {"color": "k", "ls": "--", "lw": 1} if g == 0 else {"lw": 1.2}
            ax.plot(s.t, s.error[:, r], label="uncompensated" if g == 0 else f"SDS, λ = {g:g}", **style)
        for x in s.switches:
            ax.axvline(x, color="0.5", ls=":")
        ax.set(xlabel="time (s)", ylabel=s.error_name, yscale="log", title=s.plant)
        ax.set_ylim(bottom=1e-5 * float(s.error.max()))  # rounding-level errors before a switch: off the scale
        ax.legend(fontsize=8)
        ax = axes[i, 1]
        runs = s.compensated()
        lam = np.array([s.gains[r] for r in runs])
        peak = np.array([s.responses[r][0].peak for r in runs])
        ax.loglog(lam, peak, "o-", label=f"peak after the switch at {s.switches[0]:g} s")
        ax.loglog(lam, peak[0] * lam[0] / lam, "k:", label="∝ 1/λ")
        ax.set_xticks(list(lam), [f"{g:g}" for g in lam])  # the swept gains, no crowded minor labels
        ax.minorticks_off()
        ax.set(xlabel="λ (1/s)", ylabel=s.error_name)
        ax.legend(fontsize=8)
    c = result.config
    fig.suptitle(
        "Perturbations that change during the run:\n"
        f"arm payload × {c.arm.payload:g} at {c.arm.grasp:g} s "
        f"(released {c.arm.release:g} s), bioreactor γ × {1 + c.bioreactor.gamma_step:g} at {c.bioreactor.on:g} s "
        f"(back {c.bioreactor.off:g} s), point plant F({math.degrees(c.point.alpha):.0f}°) at {c.point.on:g} s"
    )
    return fig
