"""Claim 2: where noise enters decides whether SDS compensates it (1997 paper §6.2, "Sensitivity to noise").

The paper: noise at the controller's **output** (the actuator) is an additive perturbation of the
plant and is compensated "with high enough λ values"; noise at its **inputs** (the sensed state) is
a bounded perturbation of the inverse model and is compensated too; noise entering **just before
the integrator**, ``ẇ = λ (D + n)``, adds ``λ ∫ n dt`` to the plant, so its effect grows with
``λ``.

Each noise kind (the loop's ``sensor_noise``, ``actuator_noise``, ``integrator_noise``, white,
one draw per control period, seeded) runs as one batch over a grid of ``λ`` (``replicas`` plants
per gain, independent draws) on two plants, each with a model error and a set-point task:

* the point plant ``q̇ = u + b`` with the exact model of ``q̇ = u`` (the drift ``b`` is the
  perturbation SDS absorbs) and the field ``v(q) = Λ (0 − q)``;
* the bioreactor of chapter §3.1 with the wrong ``γ̂`` and the chapter's two set points
  (:mod:`sensorimotor.experiments.bioreactor`).

A noise-free batch gives the reference path at each gain. The readings, over the samples after
``settle`` seconds, are the RMS of the noise's effect on

* the speed-field tracking error ``z = q̇ − v(q)`` (the Theorem's ``z``, with ``q̇`` the true mean
  velocity over each period): ``‖z − z_clean‖``;
* the state: ``‖q − q_clean‖``, the distance from the noise-free path.

Each is fitted by a power of ``λ`` over the gains ``≥ slope_from`` (log–log slope,
:func:`~sensorimotor.experiments.claims.loglog_slope`; None, "not measured", where fewer than two of
those readings are positive). Noise is *compensated* where the speed error does not grow (slope
``≤ bounded_slope``) and the distance from the noise-free path falls (slope ``< 0``); *amplified*
where the speed error grows (slope ``≥ amplified_slope``); a slope not measured makes neither.

In sampled time SDS measures ``q̇`` by differencing sensed states, ``(q_k − q_{k−1}) / T``: sensing
noise of standard deviation ``σ`` reaches ``D`` as velocity noise of about ``σ √2 / T``, i.e. it
enters before the integrator. For the point plant the closed loop is linear. Under sensing noise
``e_k`` the speed error is ``z_k = −(Λ + λ) e_k + λ (1 − a) Σ_{j≥1} a^{j−1} e_{k−j}`` (``a = 1 − λT``):
the field's ``−Λ e_k`` and SDS's ``−λ e_k`` come from the same draw, so their variances do not
add, and ``E‖z‖² = 2 σ² [(Λ + λ)² + λ³T / (2 − λT)] = 2 σ² [2 λ² / (2 − λT) + 2 λΛ + Λ²]`` over
the two coordinates. Under integrator noise ``E‖z‖² = 2 σ² λT / (2 − λT)`` (``∝ λ`` for ``λT ≪ 1``:
RMS ``∝ √λ``; white noise, so only the part of it below the loop's bandwidth ``λ`` reaches the
plant). Both are the discrete Lyapunov solution that ``tests/test_claims_noise.py`` checks the
runs against.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import torch
from torch import Tensor

from sensorimotor.experiments.bioreactor import BioreactorConfig, schedule
from sensorimotor.experiments.claims import ClaimResult, Verdict, loglog_slope, shown
from sensorimotor.loop import Run, simulate
from sensorimotor.models import AnalyticModel
from sensorimotor.plants import Additive, Bioreactor, BioreactorParams, PointPlant
from sensorimotor.sds import SDS
from sensorimotor.tasks import Schedule, Task

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: where the noise enters: the sensed state, the integrator's input, the controls.
NOISES = ("sensor", "integrator", "actuator")
#: the plants, in the order of the result.
PLANTS = ("point", "bioreactor")
_LABELS = {
    "sensor": "sensing (state units)",
    "integrator": "before the integrator (control units)",
    "actuator": "actuator (control units)",
}


@dataclass
class NoiseLevels:
    """The standard deviations of the three noises on one plant (each run alone, the others 0).

    Attributes:
        sensor: on the sensed state (state units).
        integrator: on ``D`` just before the integrator (control units).
        actuator: on the controls (control units).
    """

    sensor: float
    integrator: float
    actuator: float

    def __post_init__(self):
        for name in NOISES:
            if not 0 < getattr(self, name) < math.inf:
                raise ValueError(
                    f"the {name} noise must be a positive finite standard deviation, got {getattr(self, name)}"
                )


@dataclass
class NoiseConfig:
    """Settings of the noise claim (the defaults are the documented run).

    Attributes:
        gains: the grid of ``λ`` (1/s), increasing; ``λ T < 2`` for all.
        period: the control period ``T`` (s) of both plants; a multiple of the bioreactor's ``dt``.
        replicas: plants per gain (independent noise draws, the RMS is over all of them).
        seed: the noise generator's seed.
        settle: the readings start after this many seconds (the start's transient).
        slope_from: the slopes are fitted over the gains ``≥ slope_from`` (at least two).
        bounded_slope: the largest slope of the speed error that counts as "does not grow".
        amplified_slope: the smallest slope that counts as "amplified by λ".
        point_duration: the point plant's run, s.
        point_start: its initial state.
        point_drift: its additive perturbation ``b`` (the model is ``q̇ = u``).
        point_field_gain: ``Λ`` of its field ``Λ (0 − q)`` (1/s).
        point_noise: its noises.
        bioreactor: the bioreactor's settings (its set points, phase length, ``γ̂`` error, ``dt``, integrator).
        bioreactor_noise: its noises.
    """

    gains: list[float] = field(default_factory=lambda: [0.1, 0.3, 1.0, 3.0, 10.0])
    period: float = 0.05
    replicas: int = 4
    seed: int = 0
    settle: float = 10.0
    slope_from: float = 1.0
    bounded_slope: float = 0.2
    amplified_slope: float = 0.4
    point_duration: float = 40.0
    point_start: list[float] = field(default_factory=lambda: [0.5, -0.3])
    point_drift: list[float] = field(default_factory=lambda: [0.2, -0.1])
    point_field_gain: float = 1.0
    point_noise: NoiseLevels = field(default_factory=lambda: NoiseLevels(sensor=2e-3, integrator=2e-2, actuator=2e-2))
    bioreactor: BioreactorConfig = field(default_factory=lambda: BioreactorConfig(phase=30.0))
    bioreactor_noise: NoiseLevels = field(
        default_factory=lambda: NoiseLevels(sensor=5e-4, integrator=5e-3, actuator=5e-3)
    )

    def __post_init__(self):
        gains = self.gains
        if not gains or gains[0] <= 0 or any(b <= a for a, b in zip(gains, gains[1:])):
            raise ValueError(f"gains must be positive and increasing, got {gains}")
        if not 0 < gains[-1] * self.period < 2:
            raise ValueError(f"the sampled integrator needs λT < 2: λ = {gains[-1]} with T = {self.period}")
        if sum(g >= self.slope_from for g in gains) < 2:
            raise ValueError(f"the slopes need at least two gains >= slope_from = {self.slope_from}, got {gains}")
        dt = self.bioreactor.dt
        if not (dt <= self.period and abs(self.period / dt - round(self.period / dt)) < 1e-9):
            raise ValueError(f"the period {self.period} must be a multiple of the bioreactor's dt {dt}")
        if not (isinstance(self.replicas, int) and self.replicas >= 1):
            raise ValueError(f"replicas must be an integer >= 1, got {self.replicas}")
        shortest = min(self.point_duration, self.bioreactor.phase * len(self.bioreactor.setpoints))
        if not 0 <= self.settle < shortest:
            raise ValueError(f"settle must lie in [0, {shortest}) s (the shorter run), got {self.settle}")
        if not self.bounded_slope < self.amplified_slope:
            raise ValueError(f"need bounded_slope < amplified_slope, got {self.bounded_slope}, {self.amplified_slope}")
        if not 0 < self.point_field_gain < math.inf:
            raise ValueError(f"point_field_gain must be positive, got {self.point_field_gain}")


@dataclass(frozen=True)
class Setting:
    """One plant's closed loop, ready to run over the gain grid.

    Attributes:
        plant: the true plant.
        model: the controller's inverse model.
        task: the task (or schedule).
        q0: ``(B, n)`` initial states, one row per gain and replica.
        gain: ``(B,)`` the gains ``λ``, each repeated ``replicas`` times.
        duration: the run's length, s.
        substeps: integration steps per control period.
        integrator: the plant's integrator (None: its own).
        noise: its noise levels.
    """

    plant: PointPlant | Bioreactor
    model: AnalyticModel
    task: Task | Schedule
    q0: Tensor
    gain: Tensor
    duration: float
    substeps: int
    integrator: str | None
    noise: NoiseLevels


def setting(config: NoiseConfig, plant: str) -> Setting:
    """The point plant's or the bioreactor's closed loop (``plant`` in :data:`PLANTS`)."""
    gain = torch.tensor(config.gains, dtype=torch.float64).repeat_interleave(config.replicas)
    if plant == "point":
        q0 = torch.tensor([config.point_start], dtype=torch.float64).expand(len(gain), 2).contiguous()
        return Setting(
            PointPlant(Additive(torch.tensor(config.point_drift))), AnalyticModel(PointPlant()),
            Task.hold([0.0, 0.0], config.point_field_gain), q0, gain, config.point_duration, 1, None,
            config.point_noise,
        )  # fmt: skip
    if plant == "bioreactor":
        b = config.bioreactor
        q0 = torch.tensor([b.start], dtype=torch.float64).expand(len(gain), 2).contiguous()
        return Setting(
            Bioreactor(), AnalyticModel(Bioreactor(BioreactorParams(gamma=b.gamma_model))), schedule(b), q0, gain,
            b.phase * len(b.setpoints), round(config.period / b.dt), b.integrator, config.bioreactor_noise,
        )  # fmt: skip
    raise ValueError(f"unknown plant {plant!r}; choose from {', '.join(PLANTS)}")


def run_setting(config: NoiseConfig, s: Setting, noise: str | None, *, progress: bool = False) -> Run:
    """One batch over the gain grid with one noise (None: noise-free), from the seeded generator."""
    stds = {f"{kind}_noise": getattr(s.noise, kind) if kind == noise else 0.0 for kind in NOISES}
    return simulate(
        s.plant, SDS(s.model, s.gain), s.task, s.q0, duration=s.duration, period=config.period,
        substeps=s.substeps, integrator=s.integrator, seed=config.seed, progress=progress,
        desc=f"noise {noise or 'free'}", **stds,
    )  # fmt: skip


def rms(x: Tensor, t: Tensor, *, start: float, replicas: int) -> list[float]:
    """RMS of ``‖x‖`` over the samples at ``t ≥ start`` and the replicas of each gain.

    Args:
        x: ``(S, B, n)`` samples, plant ``b`` = gain ``b // replicas``.
        t: ``(S,)`` their times.
        start: the first time counted.
        replicas: plants per gain.

    Returns:
        One RMS per gain.
    """
    energy = x[t >= start - 1e-9].square().sum(dim=2)  # (S', B)
    return energy.reshape(len(energy), -1, replicas).mean(dim=(0, 2)).sqrt().tolist()


def slope(gains: list[float], values: list[float], *, start: float) -> float | None:
    """The log–log slope of ``values`` against ``gains`` over the gains ``≥ start``
    (:func:`~sensorimotor.experiments.claims.loglog_slope`: None where fewer than two positive values)."""
    g, y = np.array(gains), np.array(values)
    keep = g >= start
    return loglog_slope(g[keep], y[keep])


@dataclass
class NoiseSweep:
    """One noise on one plant over the gain grid.

    Attributes:
        plant: which plant (:data:`PLANTS`).
        noise: which noise (:data:`NOISES`).
        std: its standard deviation.
        gain: the gains ``λ``, 1/s.
        speed_error: RMS ``‖z − z_clean‖`` at each gain (state units / s).
        deviation: RMS ``‖q − q_clean‖``, the distance from the noise-free path, at each gain.
        speed_slope: the log–log slope of ``speed_error`` over the gains ``≥ slope_from`` (None: not
            measured, fewer than two positive readings).
        deviation_slope: that of ``deviation``.
    """

    plant: str
    noise: str
    std: float
    gain: list[float]
    speed_error: list[float]
    deviation: list[float]
    speed_slope: float | None
    deviation_slope: float | None


@dataclass(frozen=True)
class NoiseParts:
    """The claim's three parts and whether each came out on every plant.

    Attributes:
        sensing_compensated: the sensing noise is compensated (:meth:`NoiseResult.compensated`).
        actuator_compensated: the actuator noise is compensated.
        integrator_amplified: the noise before the integrator is amplified by λ (:meth:`NoiseResult.amplified`).
    """

    sensing_compensated: bool
    actuator_compensated: bool
    integrator_amplified: bool

    #: each part as the outcome names it.
    LABELS: ClassVar[dict[str, str]] = {
        "sensing_compensated": "sensing noise compensated",
        "actuator_compensated": "actuator noise compensated",
        "integrator_amplified": "integrator noise amplified",
    }

    def failed(self) -> list[str]:
        """The parts that did not come out, as the outcome names them."""
        return [label for name, label in self.LABELS.items() if not getattr(self, name)]

    @property
    def verdict(self) -> Verdict:
        """Reproduced if all three parts hold, not if none does, else partly."""
        held = sum(getattr(self, name) for name in self.LABELS)
        return Verdict.REPRODUCED if held == 3 else Verdict.NOT if held == 0 else Verdict.PARTLY


def measure(config: NoiseConfig, s: Setting, noise: str, run: Run, clean: Run, *, plant: str) -> NoiseSweep:
    """The readings of one noisy batch against the noise-free one."""
    rep, start = config.replicas, config.settle
    speed = rms(run.field_error(s.task) - clean.field_error(s.task), run.t[:-1], start=start, replicas=rep)
    deviation = rms(run.q - clean.q, run.t, start=start, replicas=rep)
    return NoiseSweep(
        plant=plant, noise=noise, std=getattr(s.noise, noise), gain=list(config.gains), speed_error=speed,
        deviation=deviation, speed_slope=slope(config.gains, speed, start=config.slope_from),
        deviation_slope=slope(config.gains, deviation, start=config.slope_from),
    )  # fmt: skip


@dataclass
class NoiseResult(ClaimResult):
    """The noise claim's sweeps.

    Attributes:
        config: the settings it ran with.
        sweeps: one per plant and noise, in the order of :data:`PLANTS` and :data:`NOISES`.
    """

    key: ClassVar[str] = "noise"
    statement: ClassVar[str] = (
        "noise at the controller's input (sensing) and output (actuator) is compensated by SDS; noise "
        "entering just before the integrator is amplified by λ"
    )
    source: ClassVar[str] = "000 §6.2"
    config: NoiseConfig
    sweeps: list[NoiseSweep]

    def sweep(self, plant: str, noise: str) -> NoiseSweep:
        """The sweep of ``noise`` on ``plant``."""
        for s in self.sweeps:
            if (s.plant, s.noise) == (plant, noise):
                return s
        raise KeyError(f"no sweep of {noise!r} noise on {plant!r}")

    def compensated(self, noise: str) -> bool:
        """On every plant the speed error does not grow with λ and the distance from the noise-free path
        falls (a slope not measured: not compensated)."""
        c = self.config
        return all(
            s.speed_slope is not None
            and s.deviation_slope is not None
            and s.speed_slope <= c.bounded_slope
            and s.deviation_slope < 0
            for s in self.sweeps
            if s.noise == noise
        )

    def amplified(self, noise: str) -> bool:
        """On every plant the speed error grows with λ (a slope not measured: not amplified)."""
        return all(
            s.speed_slope is not None and s.speed_slope >= self.config.amplified_slope
            for s in self.sweeps
            if s.noise == noise
        )

    def parts(self) -> NoiseParts:
        """The claim's three parts and whether each came out."""
        return NoiseParts(
            sensing_compensated=self.compensated("sensor"),
            actuator_compensated=self.compensated("actuator"),
            integrator_amplified=self.amplified("integrator"),
        )

    @property
    def verdict(self) -> Verdict:
        """Reproduced if all three parts hold on both plants, not if none does, else partly (:class:`NoiseParts`)."""
        return self.parts().verdict

    @property
    def outcome(self) -> str:
        """The slopes of the speed error (point / bioreactor) per noise and which parts held."""

        def slopes(noise: str, reading: str) -> str:
            return " / ".join(shown(getattr(self.sweep(p, noise), reading), "+.2f") for p in PLANTS)

        parts = self.parts()
        failed = parts.failed()
        why = "all three parts hold" if not failed else "not: " + "; ".join(failed)
        if not parts.sensing_compensated:
            why += " (SDS differences the sensed states, so sensing noise reaches D before the integrator)"
        return (
            f"RMS speed error ∝ λ^slope over λ ≥ {self.config.slope_from:g} (point / bioreactor): "
            f"integrator noise {slopes('integrator', 'speed_slope')}, actuator {slopes('actuator', 'speed_slope')} "
            f"(distance from the noise-free path {slopes('actuator', 'deviation_slope')}), "
            f"sensing {slopes('sensor', 'speed_slope')} (distance {slopes('sensor', 'deviation_slope')}); "
            f"{why}."
        )

    def to_dict(self) -> dict[str, Any]:
        """The settings, every sweep and the parts of the verdict."""
        return {
            "config": asdict(self.config),
            "sweeps": [asdict(s) for s in self.sweeps],
            "parts": asdict(self.parts()),
        }

    def figures(self) -> dict[str, Figure]:
        """``noise_lambda.png`` (:func:`plot_noise`)."""
        return {"noise_lambda.png": plot_noise(self)}

    def table(self) -> str:
        """Per plant and noise: the standard deviation, the slopes and the readings per gain."""
        gains = self.config.gains
        rows = [
            f"{'plant':10s} {'noise':10s} {'std':>7s} {'slope z':>8s} {'slope q':>8s}  "
            + "  ".join(f"{'λ=' + format(g, 'g'):15s}" for g in gains)
            + "   (RMS ‖z − z_clean‖ / RMS ‖q − q_clean‖)"
        ]
        for s in self.sweeps:
            cells = "  ".join(f"{z:.1e}/{q:.1e}" for z, q in zip(s.speed_error, s.deviation))
            slopes = " ".join(
                f"{'—' if x is None else format(x, '+.2f'):>8s}" for x in (s.speed_slope, s.deviation_slope)
            )
            rows.append(f"{s.plant:10s} {s.noise:10s} {s.std:7.0e} {slopes}  {cells}")
        return "\n".join(rows)


def reproduce(config: NoiseConfig | None = None, *, progress: bool = False) -> NoiseResult:
    """Run the noise claim: per plant a noise-free batch and one batch per noise over the gain grid."""
    config = NoiseConfig() if config is None else config
    sweeps = []
    for plant in PLANTS:
        s = setting(config, plant)
        clean = run_setting(config, s, None, progress=progress)
        for noise in NOISES:
            run = run_setting(config, s, noise, progress=progress)
            sweeps.append(measure(config, s, noise, run, clean, plant=plant))
    return NoiseResult(config, sweeps)


def plot_noise(result: NoiseResult) -> Figure:
    """Per plant (rows): the RMS speed error and the distance from the noise-free path, per unit of
    noise, against λ for each noise (log–log, with ``∝ √λ`` and ``∝ λ`` references)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 7.5), layout="constrained")
    axes = fig.subplots(len(PLANTS), 2)
    for row, plant in zip(axes, PLANTS):
        for ax, title, label in (
            (row[0], "speed tracking error", "RMS ‖z − z_clean‖ / σ"),
            (row[1], "distance from the noise-free path", "RMS ‖q − q_clean‖ / σ"),
        ):
            reading = "speed_error" if ax is row[0] else "deviation"
            for noise in NOISES:
                s = result.sweep(plant, noise)
                y = np.array(getattr(s, reading)) / s.std
                ax.loglog(s.gain, y, "o-", label=f"{_LABELS[noise]}, σ = {s.std:g}")
            if reading == "speed_error":
                s = result.sweep(plant, "integrator")
                g = np.array(s.gain)
                anchor = s.speed_error[-1] / s.std
                ax.loglog(g, anchor * np.sqrt(g / g[-1]), "k:", lw=1, label="∝ √λ")
                ax.loglog(g, anchor * g / g[-1], "k--", lw=0.8, label="∝ λ")
            ax.set(xlabel="λ (1/s)", ylabel=label, title=f"{plant}: {title}")
        row[1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)
        handles, labels = row[0].get_legend_handles_labels()
        row[0].legend(handles[-2:], labels[-2:], fontsize=8, loc="lower right")  # the references
    fig.suptitle(
        f"Noise against the gain (T = {result.config.period} s, after {result.config.settle:g} s): "
        f"{result.verdict.value}"
    )
    return fig
