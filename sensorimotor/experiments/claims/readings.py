"""Claim 8: the scans' uncertain readings made explicit, each run both ways (chapter §3.1–3.2).

**(a) the bioreactor's gain, per second or per step.** The bioreactor experiment reads ``λ = 1`` per
second (``w += λ T D``); the arm's chapter text says faster sampling "corresponds to a higher λ",
i.e. ``w += λ D`` per control step, which at the 0.3 s hold is ``3.3 /s``. Both run (the
:class:`~sensorimotor.experiments.bioreactor.BioreactorConfig` option ``per_step``); the measure is
how close the wrong model comes to the perfect one with feedback, ``max |ε_perfect − ε_approx|``
(percentage points, both components) once the first ``settle`` seconds of each phase have passed,
against the same distance of the run without feedback. The chapter: "almost no difference"
between the perfect and the wrong model with feedback, a large error without. Reproduced when,
under both readings, feedback brings the gap below a tenth of the feedforward's.

**(b) the sign of the γ error.** The scan reads ``γ̂ = 1.1 γ``, the experiment's default is
``γ̂ = 0.9 γ``; both run. The chapter: without feedback "the error remains high", the cell-mass
error larger than 60 %. The sign whose feedforward run keeps the larger cell-mass error, ``|ε₁|`` at
the phases' ends (the error that remains; its peak, just after a set-point change, is mostly the
change itself), is labelled as the chapter's figure; reproduced when its peak ``max |ε₁|`` exceeds
60 %, partly when the remaining error exceeds 30 % (the error stays high, the number falls short),
not otherwise.

**(c) the arm.** The inertia matrix derived from the Lagrangian (the default) beside the one the
papers print (``Arm(inertia_form="printed")``, 002 Appendix and 000 Appendix C; see
:mod:`sensorimotor.plants.arm`), and the gains ``Λ_p = 2, Λ_a = 8`` (the default) beside the scan's
literal ``a = s − θ̇`` with ``Λ_p = 8`` (:func:`~sensorimotor.experiments.arm.literal_gains`). SDS with
fast sampling runs under each reading on the nominal and the perturbed arm; measured are the reach
time, the final angle error and the oscillation (how often a joint crosses its goal angle). The
commanded motion ``ë = −Λ_a Λ_p e − Λ_a ė`` has the damping ratio ``ζ = ½ √(Λ_a / Λ_p)``: 1 for the
default, 0.18 for the literal gains, so even a perfectly tracked literal field rings for seconds
(its settling time is given too). The chapter: SDS reaches θ_d within 2–4 s, nominal or perturbed.
Reproduced when the default reading reaches θ_d within 4 s on both arms.

The overall verdict: reproduced when all three are, not when none is, partly otherwise. A measure
that has no samples (say, no control instant lies ``settle`` s into a phase) or is not finite is
None, shown as "not measured", and does not count as holding.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from pda import Status
from sensorimotor.experiments import arm, bioreactor
from sensorimotor.experiments.claims import ClaimResult, Verdict, shown

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: the arm's readings: name → (inertia, literal gains).
ARM_READINGS = {
    "default": ("lagrangian", False),
    "printed inertia": ("printed", False),
    "literal gains": ("lagrangian", True),
}


@dataclass
class ReadingsConfig:
    """The settings (the defaults are the documented run).

    Attributes:
        phase: the length of each bioreactor phase, s.
        gain: the bioreactor's ``λ``, read per second and per step.
        hold: the bioreactor's control period, s.
        gamma_error: the size of the γ error; ``γ̂ = γ (1 ∓ gamma_error)`` both run.
        settle: the gaps of (a) are taken after the first ``settle`` seconds of each phase, s.
        arm_duration: the arm runs' longest duration, s.
        arm_period: the arm's control period (the chapter's fast sampling), s.
        ideal_horizon: how long the perfectly tracked arm motions are followed for their settling time, s.
    """

    phase: float = 50.0
    gain: float = 1.0
    hold: float = 0.3
    gamma_error: float = 0.1
    settle: float = 10.0
    arm_duration: float = 10.0
    arm_period: float = 0.01
    ideal_horizon: float = 30.0

    def __post_init__(self):
        if not 0 < self.gamma_error < 1:
            raise ValueError(f"gamma_error is the size of the γ error, in (0, 1); got {self.gamma_error}")
        if not 0 <= self.settle < self.phase:
            raise ValueError(f"settle must lie in [0, phase = {self.phase}), got {self.settle}")
        if not self.ideal_horizon > 0:
            raise ValueError(f"ideal_horizon must be positive, got {self.ideal_horizon}")
        self.bioreactor(per_step=True, sign=1)  # checks the bioreactor's settings
        for name in ARM_READINGS:
            self.arm(name)  # and the arm's

    def bioreactor(self, *, per_step: bool, sign: int) -> bioreactor.BioreactorConfig:
        """The bioreactor's settings with the gain read per step or not and ``γ̂ = γ (1 + sign · gamma_error)``."""
        return bioreactor.BioreactorConfig(
            phase=self.phase, gain=self.gain, hold=self.hold, gamma_error=sign * self.gamma_error, per_step=per_step
        )

    def arm(self, reading: str) -> arm.ArmConfig:
        """The arm's settings under ``reading`` (a key of :data:`ARM_READINGS`)."""
        inertia, literal = ARM_READINGS[reading]
        config = arm.ArmConfig(duration=self.arm_duration, fast=self.arm_period, inertia=inertia)
        return arm.literal_gains(config) if literal else config


def settled(t: np.ndarray, phase: float, settle: float) -> np.ndarray:
    """``(S,)`` True for the times ``t (S,)`` at least ``settle`` s into their phase."""
    return (t % phase) >= settle - 1e-9


def largest(values: np.ndarray) -> float | None:
    """The largest of ``values``; None (not measured) when there are none or one is not finite."""
    if values.size == 0 or not bool(np.isfinite(values).all()):
        return None
    return float(values.max())


def gap(a: bioreactor.BioreactorRun, b: bioreactor.BioreactorRun) -> np.ndarray:
    """``(S,)`` ``max_i |ε_i(a) − ε_i(b)|``, percentage points, of two runs with the same samples."""
    e = bioreactor.error_percent
    return np.abs(e(a.c, a.target) - e(b.c, b.target)).max(axis=1)


@dataclass
class GainReading:
    """(a) One reading of the bioreactor's gain.

    Attributes:
        per_step: the gain is per control step.
        effective_gain: ``λ`` per second.
        t: ``(S,)`` the control instants, s.
        feedback_gap: ``(S,)`` ``max_i |ε_i(perfect) − ε_i(wrong)|`` with feedback, percentage points.
        feedforward_gap: ``(S,)`` the same against the wrong model without feedback.
        settled_feedback_gap: the largest feedback gap after the first ``settle`` s of each phase
            (None: not measured, no samples there or a gap not finite).
        settled_feedforward_gap: the largest feedforward gap there (likewise).
        max_feedback_gap: the largest feedback gap over the whole run (None: not finite).
    """

    per_step: bool
    effective_gain: float
    t: np.ndarray
    feedback_gap: np.ndarray
    feedforward_gap: np.ndarray
    settled_feedback_gap: float | None
    settled_feedforward_gap: float | None
    max_feedback_gap: float | None

    @classmethod
    def measure(
        cls, config: ReadingsConfig, reactor: bioreactor.BioreactorConfig, runs: list[bioreactor.BioreactorRun]
    ) -> GainReading:
        """Measure the three runs (``bioreactor.RUNS``) of one reading.

        Args:
            config: the claim's settings.
            reactor: the bioreactor's settings they ran with.
            runs: the perfect-model, wrong-model and feedforward runs.
        """
        perfect, approx, feedforward = runs
        inside = settled(perfect.t, config.phase, config.settle)
        fb, ff = gap(perfect, approx), gap(perfect, feedforward)
        return cls(
            per_step=reactor.per_step,
            effective_gain=reactor.effective_gain,
            t=perfect.t,
            feedback_gap=fb,
            feedforward_gap=ff,
            settled_feedback_gap=largest(fb[inside]),
            settled_feedforward_gap=largest(ff[inside]),
            max_feedback_gap=largest(fb),
        )

    @property
    def label(self) -> str:
        """The reading in words."""
        return f"λ per {'step' if self.per_step else 'second'} ({self.effective_gain:.3g} /s)"

    @property
    def closes(self) -> bool:
        """Feedback brings the gap below a tenth of the feedforward's (after the first seconds of each phase);
        False when either is not measured."""
        fb, ff = self.settled_feedback_gap, self.settled_feedforward_gap
        return fb is not None and ff is not None and fb < 0.1 * ff

    def summary(self) -> dict[str, Any]:
        """The measures."""
        keys = ("per_step", "effective_gain", "settled_feedback_gap", "settled_feedforward_gap", "max_feedback_gap")
        return {k: getattr(self, k) for k in keys}


@dataclass
class SignReading:
    """(b) One sign of the γ error.

    Attributes:
        gamma_error: ``γ̂ = γ (1 + gamma_error)``.
        gamma_model: ``γ̂``.
        t: ``(S,)`` the control instants, s.
        feedforward_cell_error: ``(S,)`` ``ε₁`` of the run without feedback, percent.
        peak_cell_error: ``max |ε₁|`` without feedback, percent.
        final_cell_error: ``|ε₁|`` at each phase's end without feedback, percent.
        remaining_cell_error: the larger of those, percent.
        feedback_final_error: ``max_i |ε_i|`` at each phase's end with feedback, percent.
    """

    gamma_error: float
    gamma_model: float
    t: np.ndarray
    feedforward_cell_error: np.ndarray
    peak_cell_error: float
    final_cell_error: list[float]
    remaining_cell_error: float
    feedback_final_error: list[float]

    @classmethod
    def measure(cls, reactor: bioreactor.BioreactorConfig, runs: list[bioreactor.BioreactorRun]) -> SignReading:
        """Measure the three runs (``bioreactor.RUNS``) with one sign of the γ error."""
        _, approx, feedforward = runs
        e1 = bioreactor.error_percent(feedforward.c, feedforward.target)[:, 0]
        final = [abs(p.final_error_percent[0]) for p in feedforward.phases]
        return cls(
            gamma_error=reactor.gamma_error,
            gamma_model=reactor.gamma_model,
            t=feedforward.t,
            feedforward_cell_error=e1,
            peak_cell_error=float(np.abs(e1).max()),
            final_cell_error=final,
            remaining_cell_error=max(final),
            feedback_final_error=[float(np.abs(p.final_error_percent).max()) for p in approx.phases],
        )

    @property
    def verdict(self) -> Verdict:
        """Against the chapter's "over 60 %": reproduced when the peak exceeds it, partly when the remaining
        error exceeds 30 %, not otherwise."""
        if self.peak_cell_error > 60:
            return Verdict.REPRODUCED
        return Verdict.PARTLY if self.remaining_cell_error > 30 else Verdict.NOT

    @property
    def label(self) -> str:
        """``γ̂ = 0.9 γ`` and the like."""
        return f"γ̂ = {1 + self.gamma_error:g} γ"

    def summary(self) -> dict[str, Any]:
        """The measures."""
        keys = "gamma_error gamma_model peak_cell_error final_cell_error remaining_cell_error feedback_final_error"
        return {k: getattr(self, k) for k in keys.split()}


def goal_crossings(theta: np.ndarray, goal: list[float]) -> int:
    """The most times one joint of ``theta (S, 3)`` crosses its goal angle."""
    sign = np.sign(theta - np.array(goal))
    return int((np.diff(sign, axis=0) != 0).sum(axis=0).max())


def ideal_settling(config: arm.ArmConfig, horizon: float) -> float:
    """The last time (within ``horizon`` s, every 0.05 s) the perfectly tracked motion
    (:func:`~sensorimotor.experiments.arm.ideal_trajectory`) is ``tolerance`` or more from ``θ_d``, s."""
    t = np.arange(0.0, horizon + 1e-9, 0.05)
    off = np.linalg.norm(arm.ideal_trajectory(config, t) - np.array(config.theta_d), axis=1) >= config.tolerance
    return float(t[off][-1]) if off.any() else 0.0


@dataclass
class ArmReading:
    """(c) SDS with fast sampling on the nominal and the perturbed arm under one reading.

    Attributes:
        name: a key of :data:`ARM_READINGS`.
        inertia: ``"lagrangian"`` or ``"printed"``.
        position_gain: ``Λ_p``.
        acceleration_gain: ``Λ_a``.
        damping: ``ζ = ½ √(Λ_a / Λ_p)`` of the commanded motion.
        ideal_settling: when the perfectly tracked motion last was ``tolerance`` or more from ``θ_d``, s.
        runs: the nominal and the perturbed arm's runs.
        crossings: per run, the most times one joint crossed its goal angle.
    """

    name: str
    inertia: str
    position_gain: float
    acceleration_gain: float
    damping: float
    ideal_settling: float
    runs: list[arm.ArmRun]
    crossings: list[int]

    def reaches_within(self, seconds: float) -> bool:
        """Every arm reached ``θ_d`` within ``seconds``."""
        return all(r.status == Status.REACHED and r.end <= seconds for r in self.runs)

    def summary(self) -> dict[str, Any]:
        """The reading and, per arm, its status, end, final error and crossings."""
        runs = {
            r.arm: {"status": r.status, "end": r.end, "final_angle_error": r.final_angle_error, "crossings": n}
            for r, n in zip(self.runs, self.crossings)
        }
        keys = ("name", "inertia", "position_gain", "acceleration_gain", "damping", "ideal_settling")
        return {**{k: getattr(self, k) for k in keys}, "runs": runs}


def run_arm_reading(config: ReadingsConfig, name: str, *, progress: bool = False) -> ArmReading:
    """SDS with fast sampling on both arms (one batch) under the reading ``name``.

    Args:
        config: the settings.
        name: a key of :data:`ARM_READINGS`.
        progress: show a progress bar.
    """
    a = config.arm(name)
    batch = arm.arm_run(a, "sds", a.fast, arms=list(arm.ARMS), progress=progress)
    runs = [arm.ArmRun.measure(a, ("sds", "fast", plant), batch[b]) for b, plant in enumerate(arm.ARMS)]
    return ArmReading(
        name=name,
        inertia=a.inertia,
        position_gain=a.position_gain,
        acceleration_gain=a.acceleration_gain,
        damping=0.5 * math.sqrt(a.acceleration_gain / a.position_gain),
        ideal_settling=ideal_settling(a, config.ideal_horizon),
        runs=runs,
        crossings=[goal_crossings(r.theta, a.theta_d) for r in runs],
    )


@dataclass(frozen=True)
class ReadingVerdicts:
    """The three readings' verdicts.

    Attributes:
        gain: (a) the bioreactor's gain per second or per step.
        gamma_sign: (b) the sign of the γ error.
        arm: (c) the arm.
    """

    gain: Verdict
    gamma_sign: Verdict
    arm: Verdict

    @property
    def overall(self) -> Verdict:
        """Reproduced when every reading is, not when none is, partly otherwise."""
        verdicts = {self.gain, self.gamma_sign, self.arm}
        if verdicts == {Verdict.REPRODUCED}:
            return Verdict.REPRODUCED
        return Verdict.NOT if verdicts == {Verdict.NOT} else Verdict.PARTLY


@dataclass
class ReadingsResult(ClaimResult):
    """The three readings (see :class:`~sensorimotor.experiments.claims.ClaimResult`).

    Attributes:
        config: the settings.
        gains: (a) the gain per second, then per step.
        signs: (b) ``γ̂ = γ (1 − gamma_error)``, then ``γ (1 + gamma_error)``.
        arms: (c) the arm's readings, in the order of :data:`ARM_READINGS`.
    """

    key: ClassVar[str] = "readings"
    statement: ClassVar[str] = (
        "Read the scans' way, the chapter's outcomes hold: with feedback the wrong model comes close to the perfect "
        "one, without it the cell-mass error exceeds 60 %, and SDS brings the arm to θ_d within 2–4 s."
    )
    source: ClassVar[str] = "002 §3.1–3.2, Figs. 5–7, Appendix; 000 Appendix C"
    config: ReadingsConfig
    gains: list[GainReading]
    signs: list[SignReading]
    arms: list[ArmReading]

    @property
    def chapters_sign(self) -> SignReading:
        """The sign whose feedforward run keeps the larger cell-mass error: the chapter's figure."""
        return max(self.signs, key=lambda s: s.remaining_cell_error)

    def arm_reading(self, name: str) -> ArmReading:
        """The arm's reading ``name``."""
        return next(r for r in self.arms if r.name == name)

    @property
    def verdicts(self) -> ReadingVerdicts:
        """Per reading: (a) ``gain``, (b) ``gamma_sign``, (c) ``arm``."""
        return ReadingVerdicts(
            gain=Verdict.REPRODUCED if all(g.closes for g in self.gains) else Verdict.NOT,
            gamma_sign=self.chapters_sign.verdict,
            arm=Verdict.REPRODUCED if self.arm_reading("default").reaches_within(4.0) else Verdict.NOT,
        )

    @property
    def verdict(self) -> Verdict:
        """Reproduced when every reading is, not when none is, partly otherwise (:attr:`ReadingVerdicts.overall`)."""
        return self.verdicts.overall

    @property
    def outcome(self) -> str:
        """One clause per reading."""
        (sec, step), v = self.gains, self.verdicts
        sign, other = self.chapters_sign, next(s for s in self.signs if s is not self.chapters_sign)
        default, literal = self.arm_reading("default"), self.arm_reading("literal gains")
        printed = self.arm_reading("printed inertia")

        def ends(r: ArmReading) -> str:
            return "/".join(f"{x.end:.1f} s" if x.status == Status.REACHED else str(x.status) for x in r.runs)

        return (
            f"(a) {v.gain.value}: with feedback the wrong model stays within {shown(sec.settled_feedback_gap, '.2f')} "
            f"(λ per second) and {shown(step.settled_feedback_gap, '.2f')} points (per step, "
            f"{step.effective_gain:.2f} /s) of the perfect one, against {shown(sec.settled_feedforward_gap, '.0f')} "
            f"without; "
            f"(b) {v.gamma_sign.value}: {sign.label} is the chapter's figure, its feedforward cell-mass error "
            f"stays at {sign.remaining_cell_error:.0f} % and peaks at {sign.peak_cell_error:.0f} % (the chapter: over "
            f"60 %), {other.label}'s stays at {other.remaining_cell_error:.1f} %; "
            f"(c) {v.arm.value}: the default reaches θ_d in {ends(default)} (nominal/perturbed), the printed "
            f"inertia in {ends(printed)}, the literal gains {ends(literal)} with up to {max(literal.crossings)} "
            f"goal crossings (ζ = {literal.damping:.2f})."
        )

    def to_dict(self) -> dict[str, Any]:
        """The settings, each reading's measures and verdict."""
        v = self.verdicts
        return {
            "config": asdict(self.config),
            "gain": {"verdict": v.gain.value, "readings": [g.summary() for g in self.gains]},
            "gamma_sign": {
                "verdict": v.gamma_sign.value,
                "chapters_figure": self.chapters_sign.gamma_error,
                "readings": [s.summary() for s in self.signs],
            },
            "arm": {"verdict": v.arm.value, "readings": [r.summary() for r in self.arms]},
        }

    def figures(self) -> dict[str, Figure]:
        """``readings_bioreactor.png`` (:func:`plot_bioreactor_readings`) and ``readings_arm.png``
        (:func:`plot_arm_readings`)."""
        return {"readings_bioreactor.png": plot_bioreactor_readings(self), "readings_arm.png": plot_arm_readings(self)}

    def table(self) -> str:
        """A row per reading."""
        rows = ["(a) gain reading          λ, 1/s   gap with feedback (settled, all)   gap without feedback"]
        for g in self.gains:
            rows.append(
                f"    λ per {'step  ' if g.per_step else 'second'}          {g.effective_gain:6.3f}   "
                f"{shown(g.settled_feedback_gap, '8.3f')} {shown(g.max_feedback_gap, '8.3f')}"
                f"               {shown(g.settled_feedforward_gap, '8.2f')}"
            )
        rows.append("(b) γ error      peak |ε₁| no feedback %   |ε₁| at phase ends %   with feedback %")
        for s in self.signs:
            mark = "  ← the chapter's figure" if s is self.chapters_sign else ""
            ends = ", ".join(f"{x:.1f}" for x in s.final_cell_error)
            fb = ", ".join(f"{x:.3f}" for x in s.feedback_final_error)
            rows.append(f"    {s.label:12s} {s.peak_cell_error:12.1f}            {ends:>16s}       {fb}{mark}")
        rows.append(
            "(c) arm reading     Λ_p  Λ_a   ζ   ideal settles, s   arm        status          time, s  error  crossings"
        )
        for r in self.arms:
            for x, n in zip(r.runs, r.crossings):
                rows.append(
                    f"    {r.name:16s} {r.position_gain:3g}  {r.acceleration_gain:3g}  {r.damping:.2f}  "
                    f"{r.ideal_settling:10.2f}       {x.arm:10s} {x.status:15s} {x.end:6.2f}  "
                    f"{x.final_angle_error:.3f}  {n:5d}"
                )
        return "\n".join(rows)


def reproduce(config: ReadingsConfig | None = None, *, progress: bool = False) -> ReadingsResult:
    """Run every reading: three bioreactor batches (per second and per step with ``γ̂ = γ (1 − E)``, per
    second with ``γ (1 + E)``) and three arm batches.

    Args:
        config: the settings (default :class:`ReadingsConfig`).
        progress: show a progress bar per batch.
    """
    config = ReadingsConfig() if config is None else config
    reactors = {
        (False, -1): config.bioreactor(per_step=False, sign=-1),
        (True, -1): config.bioreactor(per_step=True, sign=-1),
        (False, 1): config.bioreactor(per_step=False, sign=1),
    }
    runs = {key: bioreactor.feedback_runs(c, progress=progress) for key, c in reactors.items()}
    gains = [GainReading.measure(config, reactors[(step, -1)], runs[(step, -1)]) for step in (False, True)]
    signs = [SignReading.measure(reactors[(False, sign)], runs[(False, sign)]) for sign in (-1, 1)]
    arms = [run_arm_reading(config, name, progress=progress) for name in ARM_READINGS]
    return ReadingsResult(config, gains, signs, arms)


def plot_bioreactor_readings(result: ReadingsResult) -> Figure:
    """(a) the gap between the perfect and the wrong model, with and without feedback, under both gain
    readings (log scale); (b) the feedforward cell-mass error under both signs of the γ error, with
    the chapter's 60 %.

    Args:
        result: the readings.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(14, 4.6), layout="constrained")
    axes = fig.subplots(1, 2)
    floor = 1e-4  # the gaps reach 0 at the start
    for i, g in enumerate(result.gains):
        axes[0].semilogy(g.t, np.maximum(g.feedback_gap, floor), color=f"C{i}", label=f"with feedback, {g.label}")
    g = result.gains[0]
    axes[0].semilogy(g.t, np.maximum(g.feedforward_gap, floor), color="k", lw=1, label="without feedback")
    phase, settle = result.config.phase, result.config.settle
    for start in np.arange(0, g.t[-1], phase):
        axes[0].axvspan(start, start + settle, color="grey", alpha=0.15, lw=0)
    axes[0].set(
        xlabel="time (s)",
        ylabel="max |ε(perfect) − ε(wrong)|, percentage points",
        title="(a) the wrong model against the perfect one (grey: the first seconds of each phase)",
        ylim=(floor, None),
    )
    for i, s in enumerate(result.signs):
        mark = " — the chapter's figure" if s is result.chapters_sign else ""
        axes[1].plot(
            s.t, s.feedforward_cell_error, color=f"C{i + 2}", label=f"{s.label} (γ̂ = {s.gamma_model:.3f}){mark}"
        )
    for y in (-60, 60):
        axes[1].axhline(y, color="k", ls="--", lw=0.8)
    axes[1].set(xlabel="time (s)", ylabel="ε₁ without feedback (%)", title="(b) the sign of the γ error; dashed: ±60 %")
    for ax in axes:
        ax.axvline(phase, color="grey", lw=0.8, ls=":")
        ax.legend(fontsize=8)
    fig.suptitle("Bioreactor readings: λ per second or per step, and the sign of the γ error")
    return fig


def plot_arm_readings(result: ReadingsResult) -> Figure:
    """(c) the joint angles under SDS with fast sampling: a column per reading, a row per arm.

    Args:
        result: the readings.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(15, 6.5), layout="constrained")
    axes = fig.subplots(len(arm.ARMS), len(result.arms), sharex=True, sharey=True, squeeze=False)
    theta_d = result.config.arm("default").theta_d
    for j, r in enumerate(result.arms):
        settings = result.config.arm(r.name)
        t = np.arange(0.0, settings.duration + 1e-9, 0.05)
        ideal = arm.ideal_trajectory(settings, t)
        for i, (x, n) in enumerate(zip(r.runs, r.crossings)):
            ax = axes[i, j]
            for k in range(3):
                ax.plot(x.t, x.theta[:, k], color=f"C{k}", label=f"θ{'₁₂₃'[k]}")
                ax.plot(t, ideal[:, k], color=f"C{k}", ls=":", lw=1)
                ax.axhline(theta_d[k], color=f"C{k}", ls="--", lw=0.8)
            ax.set_title(
                f"{r.name} ({r.inertia} M, Λ_p = {r.position_gain:g}, Λ_a = {r.acceleration_gain:g}), {x.arm}\n"
                f"{x.status} at {x.end:.2f} s, error {x.final_angle_error:.3f}, {n} goal crossings",
                fontsize=9,
            )
            if i == len(arm.ARMS) - 1:
                ax.set_xlabel("time (s)")
            if j == 0:
                ax.set_ylabel("joint angle (rad)")
    axes[0, 0].legend(loc="center right")
    fig.suptitle("Arm readings: SDS with fast sampling; dotted: the field tracked perfectly; dashed: θ_d")
    return fig
