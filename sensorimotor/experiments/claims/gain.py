"""Claim 4: a gain that rises while the error is large, against fixed gains (1997 paper §6; SPEC "Gain").

The paper: "A state dependent gain would reduce sensitivity to noise. Another option is to use an
adaptive (time varying) gain; the gain should be increased if the error of tracking is not
sufficient and otherwise it should be decreased." A high fixed ``λ`` absorbs a perturbation fast
(the Theorem's bound is ``O(1/λ)``) but amplifies noise that enters before the integrator (claim 2,
:mod:`sensorimotor.experiments.claims.noise`); a low one the other way round.

The gain here is :class:`sensorimotor.sds.ErrorGain`, ``λ = low + (high − low) ‖D‖² / (‖D‖² + scale²)``
from the current difference ``D``: high while the error is large, low once it is small. It runs
on the point plant ``q̇ = u + b`` with the exact model of ``q̇ = u`` and the set-point field
``v(q) = Λ (0 − q)``, in two batches (fixed gains are ``ErrorGain(λ, λ)``, the same controller):

* **error bound**: the plant rests at the set point when the drift ``b`` jumps (a payload
  grasped, :class:`sensorimotor.plants.Scheduled`); the reading is the largest distance from the
  set point after the jump, ``max ‖q − q*‖`` (noise-free);
* **noise amplification**: the plant without the jump and with white noise before the integrator
  (``integrator_noise``); the reading is the RMS speed-field tracking error ``‖q̇ − v(q)‖`` after
  ``settle`` seconds, over ``replicas`` plants per controller;
* **sensing noise** (not part of the verdict): the same batch with sensing noise instead
  (``sensor_noise``), the same reading. SDS differences the sensed states, so sensing noise of
  standard deviation ``σ`` reaches ``D`` as ``≈ σ √2 / T`` per coordinate (``‖D‖ ≈ 2σ/T``); where
  that exceeds ``scale`` the noise alone holds :class:`~sensorimotor.sds.ErrorGain` near ``high``,
  and the adaptive gain is about as noisy as the high fixed gain (the default ``σ = 0.005``:
  ``2σ/T = 0.2``, four times ``scale``). The verdict's noise is the integrator's only.

Where the adaptive gain lies between the fixed ``low`` and ``high`` is read on a log scale,
``f_bound = log(bound_low / bound) / log(bound_low / bound_high)`` (1: as good as ``high``) and
``f_noise = log(noise_high / noise) / log(noise_high / noise_low)`` (1: as quiet as ``low``). A fixed
gain in between trades one for the other (``f_bound + f_noise ≈ 1`` where both readings are
powers of ``λ``). The claim is reproduced if both are ``≥ close``; partly if only their sum beats
the fixed gains' trade-off (``> 1``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import torch
from torch import Tensor

from sensorimotor.experiments.claims import ClaimResult, Verdict
from sensorimotor.experiments.claims.noise import rms
from sensorimotor.loop import Run, simulate
from sensorimotor.models import AnalyticModel
from sensorimotor.plants import Additive, PointPlant, Scheduled
from sensorimotor.sds import SDS, ErrorGain
from sensorimotor.tasks import Task

if TYPE_CHECKING:
    from matplotlib.figure import Figure


@dataclass
class GainConfig:
    """Settings of the gain claim (the defaults are the documented run).

    Attributes:
        low: the adaptive gain's ``low`` (1/s), one of ``fixed``.
        high: its ``high`` (1/s), one of ``fixed``; ``high · period < 2``.
        scale: its error scale (control units), one of ``scales``.
        fixed: the fixed gains compared, increasing.
        scales: the adaptive gains' scales compared.
        period: the control period ``T``, s.
        field_gain: ``Λ`` of the set-point field (1/s).
        drift: the drift ``b`` before the jump.
        jump: the drift after it.
        switch: when it jumps, s.
        duration: the length of the jump's run, s.
        noise: the standard deviation of the noise before the integrator (control units).
        sensing: the standard deviation of the sensing noise of the sensing batch (state units).
        noise_duration: the length of the noisy runs, s.
        settle: the noise reading starts after this many seconds.
        replicas: plants per controller in the noisy run.
        seed: the noise generator's seed.
        close: how close to the better fixed gain each reading must come (``f ≥ close``).
    """

    low: float = 0.5
    high: float = 10.0
    scale: float = 0.05
    fixed: list[float] = field(default_factory=lambda: [0.5, 1.0, 2.0, 5.0, 10.0])
    scales: list[float] = field(default_factory=lambda: [0.01, 0.02, 0.05, 0.1, 0.2])
    period: float = 0.05
    field_gain: float = 1.0
    drift: list[float] = field(default_factory=lambda: [0.0, 0.0])
    jump: list[float] = field(default_factory=lambda: [0.4, -0.3])
    switch: float = 5.0
    duration: float = 20.0
    noise: float = 0.03
    sensing: float = 0.005
    noise_duration: float = 40.0
    settle: float = 10.0
    replicas: int = 16
    seed: int = 0
    close: float = 0.75

    def __post_init__(self):
        if not 0 < self.low < self.high or self.high * self.period >= 2:
            raise ValueError(f"need 0 < low < high with high · period < 2; got {self.low}, {self.high}, {self.period}")
        if any(b <= a for a, b in zip(self.fixed, self.fixed[1:])) or self.low not in self.fixed:
            raise ValueError(f"fixed must be increasing and hold low and high; got {self.fixed}")
        if self.high not in self.fixed or max(self.fixed) > self.high or min(self.fixed) < self.low:
            raise ValueError(
                f"fixed must lie in [low, high] = [{self.low}, {self.high}] and hold both; got {self.fixed}"
            )
        if self.scale not in self.scales or min(self.scales) <= 0:
            raise ValueError(f"scales must be positive and hold scale = {self.scale}; got {self.scales}")
        if not (0 < self.switch < self.duration and 0 <= self.settle < self.noise_duration):
            raise ValueError(
                f"need 0 < switch < duration and 0 <= settle < noise_duration; got {self.switch}, {self.duration}, "
                f"{self.settle}, {self.noise_duration}"
            )
        if not (0 < self.noise < math.inf and 0 < self.field_gain < math.inf and 0 < self.close <= 1):
            raise ValueError(
                f"need noise > 0, field_gain > 0 and close in (0, 1]; got {self.noise}, {self.field_gain}, {self.close}"
            )
        if not 0 < self.sensing < math.inf:
            raise ValueError(f"the sensing noise must be a positive finite standard deviation, got {self.sensing}")
        if not (isinstance(self.replicas, int) and self.replicas >= 1):
            raise ValueError(f"replicas must be an integer >= 1, got {self.replicas}")

    def gains(self) -> ErrorGain:
        """The compared controllers' gains, one per plant: the fixed gains (``low = high``), then the
        adaptive gain for each scale."""
        n = len(self.scales)
        return ErrorGain(
            low=torch.tensor(self.fixed + [self.low] * n, dtype=torch.float64),
            high=torch.tensor(self.fixed + [self.high] * n, dtype=torch.float64),
            scale=torch.tensor([1.0] * len(self.fixed) + self.scales, dtype=torch.float64),
        )

    def task(self) -> Task:
        """Hold the set point ``0`` along ``v(q) = Λ (0 − q)``."""
        return Task.hold([0.0, 0.0], self.field_gain)


def _controller(config: GainConfig, repeat: int) -> SDS:
    """SDS around the exact model of ``q̇ = u`` with :meth:`GainConfig.gains`, each ``repeat`` times."""
    g = config.gains()
    gains = (torch.as_tensor(x).repeat_interleave(repeat) for x in (g.low, g.high, g.scale))
    return SDS(AnalyticModel(PointPlant()), ErrorGain(*gains))


def jump_run(config: GainConfig, *, progress: bool = False) -> Run:
    """The noise-free batch: at rest at the set point, the drift jumps at ``switch``."""
    b = len(config.fixed) + len(config.scales)
    drift, jump = (Additive(torch.tensor(values)) for values in (config.drift, config.jump))
    plant = Scheduled(PointPlant(), ((0.0, (drift,)), (config.switch, (jump,))))
    return simulate(
        plant, _controller(config, 1), config.task(), torch.zeros(b, 2, dtype=torch.float64),
        duration=config.duration, period=config.period, substeps=1, progress=progress, desc="jump",
    )  # fmt: skip


def noise_run(config: GainConfig, *, sensing: bool = False, progress: bool = False) -> Run:
    """The noisy batch: the drift before the jump, noise before the integrator (``sensing``: sensing
    noise instead), ``replicas`` plants each."""
    b = (len(config.fixed) + len(config.scales)) * config.replicas
    return simulate(
        PointPlant(Additive(torch.tensor(config.drift))), _controller(config, config.replicas), config.task(),
        torch.zeros(b, 2, dtype=torch.float64), duration=config.noise_duration, period=config.period, substeps=1,
        sensor_noise=config.sensing if sensing else 0.0, integrator_noise=0.0 if sensing else config.noise,
        seed=config.seed, progress=progress, desc="sensing noise" if sensing else "noise",
    )  # fmt: skip


def gain_trace(config: GainConfig, run: Run) -> Tensor:
    """``(S, B)`` the gains the controllers of the noise-free ``run`` used at each sample, by replaying
    its states through them (sensed = true states there); NaN at the first sample."""
    controller, task = _controller(config, 1), config.task()
    state, trace = controller.start(run.batch), []
    for q in run.q:
        out = controller(q, config.period, task, state)
        state = out.state
        trace.append(torch.full((run.batch,), math.nan, dtype=q.dtype) if out.gain is None else out.gain)
    return torch.stack(trace)


@dataclass
class GainEntry:
    """One controller's readings.

    Attributes:
        low: its ``low`` gain (1/s).
        high: its ``high`` gain (``= low``: a fixed gain).
        scale: its error scale (None: a fixed gain).
        bound: ``max ‖q − q*‖`` after the jump.
        noise: RMS ``‖q̇ − v(q)‖`` under the noise before the integrator.
        sensing: RMS ``‖q̇ − v(q)‖`` under the sensing noise (not part of the verdict).
    """

    low: float
    high: float
    scale: float | None
    bound: float
    noise: float
    sensing: float

    @property
    def label(self) -> str:
        """``λ = …`` or ``λ ∈ [low, high], scale …``."""
        if self.scale is None:
            return f"fixed λ = {self.low:g}"
        return f"λ ∈ [{self.low:g}, {self.high:g}], scale {self.scale:g}"


@dataclass
class GainResult(ClaimResult):
    """The gain claim's readings and the jump run's traces.

    Attributes:
        config: the settings it ran with.
        fixed: one entry per fixed gain.
        adaptive: one entry per scale of the adaptive gain.
        t: ``(S,)`` the jump run's times, s.
        distance: per controller label of ``low``, ``high`` and the adaptive default, ``‖q(t) − q*‖``.
        adaptive_gain: ``(S,)`` the default adaptive controller's gain at each sample of the jump run.
    """

    key: ClassVar[str] = "gain"
    statement: ClassVar[str] = (
        "a state-dependent (or adaptive) gain, raised while the tracking error is large and lowered "
        "otherwise, reduces the sensitivity to noise"
    )
    source: ClassVar[str] = "000 §6 (after §6.4)"
    config: GainConfig
    fixed: list[GainEntry]
    adaptive: list[GainEntry]
    t: list[float]
    distance: dict[str, list[float]]
    adaptive_gain: list[float]

    def entry(self, gain: float = math.nan, *, scale: float | None = None) -> GainEntry:
        """The fixed gain ``gain``, or the adaptive gain of ``scale`` (both as given in the config)."""
        if scale is not None:
            return self.adaptive[self.config.scales.index(scale)]
        return self.fixed[self.config.fixed.index(gain)]

    def fractions(self) -> tuple[float, float]:
        """``(f_bound, f_noise)`` of the default adaptive gain (see the module docstring)."""
        c = self.config
        low, high, a = self.entry(c.low), self.entry(c.high), self.entry(scale=c.scale)
        f_bound = math.log(low.bound / a.bound) / math.log(low.bound / high.bound)
        f_noise = math.log(high.noise / a.noise) / math.log(high.noise / low.noise)
        return f_bound, f_noise

    def sensing_fraction(self) -> float:
        """``f_noise`` under the sensing noise instead (not part of the verdict): where ``‖D‖ ≈ 2σ/T``
        exceeds ``scale`` the noise alone holds the adaptive gain near ``high``, and this is near 0."""
        c = self.config
        low, high, a = self.entry(c.low), self.entry(c.high), self.entry(scale=c.scale)
        return math.log(high.sensing / a.sensing) / math.log(high.sensing / low.sensing)

    @property
    def verdict(self) -> Verdict:
        """Reproduced if the adaptive gain comes ``close`` to the high gain's bound and to the low gain's
        noise; partly if it beats the fixed gains' trade-off only; else not."""
        f_bound, f_noise = self.fractions()
        if min(f_bound, f_noise) >= self.config.close:
            return Verdict.REPRODUCED
        return Verdict.PARTLY if f_bound + f_noise > 1 else Verdict.NOT

    @property
    def outcome(self) -> str:
        """The bounds and noise of ``low``, ``high`` and the adaptive gain, and the fractions."""
        c = self.config
        low, high, a = self.entry(c.low), self.entry(c.high), self.entry(scale=c.scale)
        f_bound, f_noise = self.fractions()
        return (
            f"largest distance after the jump: fixed λ = {c.low:g} {low.bound:.3f}, λ = {c.high:g} {high.bound:.3f}, "
            f"adaptive {a.bound:.3f}; RMS speed error under integrator noise: {low.noise:.4f}, {high.noise:.4f}, "
            f"{a.noise:.4f}; the adaptive gain gets {f_bound:.0%} of the way to the high gain's bound and "
            f"{f_noise:.0%} of the way to the low gain's noise (needed: {c.close:.0%} each). "
            f"This holds for noise before the integrator only: ErrorGain reads D, which sensing noise σ reaches "
            f"as ≈ σ√2/T per coordinate; with σ = {c.sensing:g} (‖D‖ ≈ 2σ/T = {2 * c.sensing / c.period:.2g}, "
            f"scale {c.scale:g}) the RMS speed error is {low.sensing:.4f}, {high.sensing:.4f}, {a.sensing:.4f} "
            f"(low, high, adaptive), the adaptive gain {self.sensing_fraction():.0%} of the way to the low gain's."
        )

    def to_dict(self) -> dict[str, Any]:
        """The settings, every controller's readings, the fractions and the jump run's traces."""
        f_bound, f_noise = self.fractions()
        return {
            "config": asdict(self.config),
            "fixed": [asdict(e) for e in self.fixed],
            "adaptive": [asdict(e) for e in self.adaptive],
            "f_bound": f_bound,
            "f_noise": f_noise,
            "f_sensing": self.sensing_fraction(),
            "t": self.t,
            "distance": self.distance,
            "adaptive_gain": self.adaptive_gain,
        }

    def figures(self) -> dict[str, Figure]:
        """``gain_jump.png`` (:func:`plot_jump`) and ``gain_tradeoff.png`` (:func:`plot_tradeoff`)."""
        return {"gain_jump.png": plot_jump(self), "gain_tradeoff.png": plot_tradeoff(self)}

    def table(self) -> str:
        """Each controller's bound and noise."""
        c = self.config
        rows = [
            f"{'controller':36s} {'max ‖q − q*‖ after jump':>24s} {'RMS ‖q̇ − v‖ (noise)':>22s} "
            f"{'RMS ‖q̇ − v‖ (sensing)':>24s}"
        ]
        for e in self.fixed + self.adaptive:
            rows.append(f"{e.label:36s} {e.bound:24.4f} {e.noise:22.5f} {e.sensing:24.5f}")
        f_bound, f_noise = self.fractions()
        rows.append(
            f"default adaptive (scale {c.scale:g}): f_bound = {f_bound:.2f}, f_noise = {f_noise:.2f}, "
            f"under sensing noise {self.sensing_fraction():.2f}"
        )
        rows.append(
            f"(noise: σ = {c.noise:g} before the integrator, the verdict's; sensing: σ = {c.sensing:g} on the sensed "
            f"state, reaching D as ≈ σ√2/T per coordinate, ‖D‖ ≈ {2 * c.sensing / c.period:.2g} against scale "
            f"{c.scale:g}: not part of the verdict)"
        )
        return "\n".join(rows)


def reproduce(config: GainConfig | None = None, *, progress: bool = False) -> GainResult:
    """Run the gain claim: the jump batch and the noisy batch of every compared controller."""
    config = GainConfig() if config is None else config
    jump, noisy = jump_run(config, progress=progress), noise_run(config, progress=progress)
    sensed = noise_run(config, sensing=True, progress=progress)
    after = jump.t >= config.switch
    bounds = jump.q[after].norm(dim=2).amax(dim=0).tolist()
    noise, sensing = (
        rms(run.field_error(config.task()), run.t[:-1], start=config.settle, replicas=config.replicas)
        for run in (noisy, sensed)
    )
    n = len(config.fixed)
    fixed = [GainEntry(g, g, None, *x) for g, *x in zip(config.fixed, bounds[:n], noise[:n], sensing[:n])]
    adaptive = [
        GainEntry(config.low, config.high, s, *x) for s, *x in zip(config.scales, bounds[n:], noise[n:], sensing[n:])
    ]
    default = n + config.scales.index(config.scale)
    picks = {
        f"fixed λ = {config.low:g}": config.fixed.index(config.low),
        f"fixed λ = {config.high:g}": config.fixed.index(config.high),
        adaptive[config.scales.index(config.scale)].label: default,
    }
    distance = {label: jump.q[:, b].norm(dim=1).tolist() for label, b in picks.items()}
    trace = gain_trace(config, jump)[:, default].tolist()
    return GainResult(config, fixed, adaptive, jump.t.tolist(), distance, trace)


def plot_jump(result: GainResult) -> Figure:
    """The jump run: the distance from the set point of the low, high and adaptive gains (top) and
    the adaptive gain over time (bottom)."""
    from matplotlib.figure import Figure

    c = result.config
    fig = Figure(figsize=(9, 6), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    for label, d in result.distance.items():
        top.semilogy(result.t, np.maximum(d, 1e-6), label=label)
    title = f"drift jumps from {tuple(c.drift)} to {tuple(c.jump)} at t = {c.switch:g} s"
    top.set(ylabel="‖q − q*‖ (floor 10⁻⁶)", title=title)
    top.legend(fontsize=8)
    bottom.plot(result.t, result.adaptive_gain, color="C2")
    bottom.axhline(c.low, color="C0", ls=":", lw=1, label=f"low = {c.low:g}")
    bottom.axhline(c.high, color="C1", ls=":", lw=1, label=f"high = {c.high:g}")
    bottom.set(xlabel="time (s)", ylabel="adaptive λ (1/s)")
    bottom.legend(fontsize=8)
    for ax in (top, bottom):
        ax.axvline(c.switch, color="grey", lw=0.8, ls="--")
    fig.suptitle(f"Point plant, set point held along Λ (0 − q), Λ = {c.field_gain:g}, T = {c.period} s")
    return fig


def plot_tradeoff(result: GainResult) -> Figure:
    """Noise (RMS speed error under integrator noise) against the error bound after the jump, for the
    fixed gains (a curve) and the adaptive gain at each scale (log–log)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, 5.5), layout="constrained")
    ax = fig.subplots()
    ax.loglog([e.bound for e in result.fixed], [e.noise for e in result.fixed], "o-", color="C0", label="fixed λ")
    for e in result.fixed:
        ax.annotate(f"λ = {e.low:g}", (e.bound, e.noise), textcoords="offset points", xytext=(5, 5), fontsize=8)
    ax.loglog(
        [e.bound for e in result.adaptive], [e.noise for e in result.adaptive], "s--", color="C2",
        label=f"adaptive, λ ∈ [{result.config.low:g}, {result.config.high:g}] (labels: its scale)",
    )  # fmt: skip
    for i, e in enumerate(result.adaptive):  # labels alternately below and above: the points lie close
        ax.annotate(
            f"{e.scale:g}",
            (e.bound, e.noise),
            textcoords="offset points",
            xytext=(5, 6 if i % 2 else -12),
            fontsize=8,
        )
    ax.set(
        xlabel="max ‖q − q*‖ after the jump", ylabel="RMS ‖q̇ − v(q)‖ under integrator noise",
        title=f"{result.verdict.value}: lower left is better",
    )  # fmt: skip
    ax.margins(0.12)
    ax.legend(fontsize=8)
    return fig
