"""The bioreactor experiment of chapter §3.1 (the chapter's Figs. 5 and 6).

The reactor starts at rest at ``(0.0737, 0.8760)``, is driven for 50 s towards the stable set point
``(0.1287, 0.8688)``, then for 50 s towards ``(0.1737, 0.7978)``, which lies beyond the Hopf point
in the oscillatory regime. The speed field is ``v(c) = Λ (c* − c)`` with ``Λ = 0.3``, so an ideal
controller shrinks the error by ``e`` in ``10/3`` s. First-order SDS (``u = Φ̂(c, v) + w``) runs
with a perfect model and with a wrong ``γ̂``; the wrong model also runs without feedback.
The control is held for 0.3 s; the plant is integrated by Euler's method with ``dt = 0.01`` s.

A second, batched set of runs sweeps ``λ`` (with a 0.05 s hold, so that large gains stay within
the sampled integrator's ``λT < 2``) and measures how far the wrong model's trajectory strays from
the perfect model's, ``max_t ‖c(t) − c_perfect(t)‖``, and how well the speed field is tracked,
RMS ``‖v(c) − ċ‖`` with ``ċ`` the sensed mean velocity over each control period (the
ultimate bound shrinks as ``O(1/λ)``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, cast

import numpy as np
import torch

from sensorimotor.experiments import Result
from sensorimotor.loop import Run, simulate
from sensorimotor.models import AnalyticModel
from sensorimotor.plants.bioreactor import Bioreactor, BioreactorParams, Hopf
from sensorimotor.sds import SDS
from sensorimotor.tasks import Reach, Schedule, Task

if TYPE_CHECKING:
    from matplotlib.figure import Figure

RUNS = ("perfect_feedback", "approx_feedback", "approx_feedforward")
_LABELS = {
    "perfect_feedback": "perfect model + feedback",
    "approx_feedback": "approximate model + feedback",
    "approx_feedforward": "approximate model, no feedback",
}


@dataclass
class BioreactorConfig:
    """Resolved settings of the reproduction (saved in ``bioreactor.json``).

    Attributes:
        gamma_error: relative error of the model's ``γ̂ = γ (1 + gamma_error)``.
        gain: ``λ`` of the feedback runs (1/s).
        field_gain: ``Λ`` of the speed field ``Λ (c* − c)`` (1/s).
        hold: the control period (zero-order hold), s.
        dt: the integration step, s.
        integrator: ``"euler"`` (the chapter's) or ``"rk4"``.
        sweep: the gains of the λ sweep.
        sweep_hold: the control period of the λ sweep, s.
    """

    start: list[float] = field(default_factory=lambda: [0.0737, 0.8760])
    setpoints: list[list[float]] = field(default_factory=lambda: [[0.1287, 0.8688], [0.1737, 0.7978]])
    phase: float = 50.0
    gamma_error: float = -0.1
    gain: float = 1.0
    field_gain: float = 0.3
    hold: float = 0.3
    dt: float = 0.01
    integrator: str = "euler"
    sweep: list[float] = field(default_factory=lambda: [0.1, 0.3, 1.0, 3.0, 10.0])
    sweep_hold: float = 0.05

    def __post_init__(self):
        if not -1 < self.gamma_error < 10:
            raise ValueError(f"gamma_error must lie in (-1, 10), got {self.gamma_error}")
        for hold in (self.hold, self.sweep_hold):
            if not (0 < self.dt <= hold and abs(hold / self.dt - round(hold / self.dt)) < 1e-9):
                raise ValueError(f"the hold {hold} must be a positive multiple of the step dt {self.dt}")
        if not self.sweep or min(self.sweep) <= 0:
            raise ValueError(f"the sweep needs positive gains, got {self.sweep}")
        for name in ("gain", "field_gain", "phase"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")

    @property
    def gamma_model(self) -> float:
        """``γ̂``, the model's (wrong) ``γ``.

        >>> BioreactorConfig(gamma_error=-0.1).gamma_model  # γ = 0.48
        0.432
        """
        return float(BioreactorParams().gamma) * (1 + self.gamma_error)


def schedule(config: BioreactorConfig) -> Schedule:
    """The two-phase set-point task."""
    return Schedule(tuple((i * config.phase, Task.hold(c, config.field_gain)) for i, c in enumerate(config.setpoints)))


def _simulate(
    config: BioreactorConfig, *, gammas: list[float], gains: list[float], hold: float, progress: bool, desc: str
) -> Run:
    """One batch: plant ``b`` runs SDS with gain ``gains[b]`` around a model with ``γ̂ = gammas[b]``."""
    q0 = torch.tensor([config.start], dtype=torch.float64).expand(len(gains), 2).contiguous()
    model = AnalyticModel(Bioreactor(BioreactorParams(gamma=torch.tensor(gammas, dtype=torch.float64))))
    return simulate(
        Bioreactor(),
        SDS(model, gain=torch.tensor(gains, dtype=torch.float64)),
        schedule(config),
        q0,
        duration=config.phase * len(config.setpoints),
        period=hold,
        substeps=round(hold / config.dt),
        integrator=config.integrator,
        progress=progress,
        desc=desc,
    )


def targets(config: BioreactorConfig, t: np.ndarray) -> np.ndarray:
    """``(S, 2)`` the set point in force at each time."""
    task = schedule(config)
    return np.array([cast(Reach, task.at(float(x))).goal.tolist() for x in t])


def error_percent(c: np.ndarray, target: np.ndarray) -> np.ndarray:
    """``100 (cᵢ − cᵢ*) / cᵢ*`` (the chapter's Fig. 5)."""
    return 100 * (c - target) / target


def tracking_error(config: BioreactorConfig, run: Run) -> np.ndarray:
    """``(S − 1, B)`` the speed-field tracking error ``‖v(c_k) − (c_{k+1} − c_k)/T‖``."""
    task = schedule(config)
    v = torch.stack([task.at(float(t)).velocity(run.q[k]) for k, t in enumerate(run.t[:-1])])
    return (v - run.velocity()).norm(dim=2).numpy()


@dataclass
class PhaseSummary:
    """How one phase of a run ended, in percent of the set point.

    Attributes:
        final_error_percent: the error ``(ε₁, ε₂)`` at the phase's end.
        max_error_last_10s_percent: the largest ``(|ε₁|, |ε₂|)`` over its last 10 s.
        final_controls: the controls ``(u, v)`` at its end.
    """

    final_error_percent: list[float]
    max_error_last_10s_percent: list[float]
    final_controls: list[float]


@dataclass
class BioreactorRun:
    """One run of Figs. 5–6 without its last sample (which ends the run: no control is applied from it).

    Attributes:
        name: which run, one of ``RUNS``.
        t: ``(S,)`` the control instants, s.
        c: ``(S, 2)`` the states.
        u: ``(S, 2)`` the controls.
        target: ``(S, 2)`` the set point in force.
        ideal_controls: ``(S, 2)`` the equilibrium controls of that set point.
        phases: how each phase ended.
    """

    name: str
    t: np.ndarray
    c: np.ndarray
    u: np.ndarray
    target: np.ndarray
    ideal_controls: np.ndarray
    phases: list[PhaseSummary]

    @classmethod
    def measure(cls, config: BioreactorConfig, name: str, run: Run) -> BioreactorRun:
        """The samples of a single-plant ``run`` and, per phase, the error at its end and the largest
        error over its last 10 s.

        Args:
            config: the settings it ran with.
            name: which run.
            run: the run.
        """
        t, c, u = run.t.numpy()[:-1], run.q[:-1, 0].numpy(), run.u[:-1, 0].numpy()
        target = targets(config, t)
        ideal = Bioreactor().equilibrium_controls(torch.as_tensor(target)).numpy()
        e, phases = error_percent(c, target), []
        for i in range(len(config.setpoints)):
            start, end = i * config.phase, (i + 1) * config.phase
            inside = (t >= start) & (t < end)
            last = inside & (t >= end - 10)
            phases.append(PhaseSummary(e[inside][-1].tolist(), np.abs(e[last]).max(0).tolist(), u[inside][-1].tolist()))
        return cls(name, t, c, u, target, ideal, phases)

    @property
    def label(self) -> str:
        """What the run is, in words."""
        return _LABELS[self.name]

    def summary(self) -> dict[str, Any]:
        """``{"phase1": …, "phase2": …}``, as saved in ``bioreactor.json``."""
        return {f"phase{i + 1}": asdict(p) for i, p in enumerate(self.phases)}

    def to_dict(self) -> dict[str, Any]:
        """The samples and the summary, as saved in ``bioreactor.json``."""
        return {
            "t": self.t.tolist(),
            "c": self.c.tolist(),
            "u": self.u.tolist(),
            "target": self.target.tolist(),
            "ideal_controls": self.ideal_controls.tolist(),
            "summary": self.summary(),
        }


@dataclass
class BioreactorSweep:
    """The λ sweep: the wrong model's runs against the perfect model's at each gain.

    Attributes:
        gain: the gains λ, 1/s.
        hold: the control period, s.
        max_deviation: ``max_t ‖c(t) − c_perfect(t)‖`` at each gain.
        rms_tracking_error: RMS ``‖v(c) − ċ‖`` of the wrong model's run at each gain, 1/s.
    """

    gain: list[float]
    hold: float
    max_deviation: list[float]
    rms_tracking_error: list[float]


@dataclass
class BioreactorResult(Result):
    """The runs of Figs. 5–6, the λ sweep and the Hopf point (see :class:`sensorimotor.experiments.Result`).

    Attributes:
        config: the settings it ran with.
        perfect_feedback: SDS around the perfect model.
        approx_feedback: SDS around the wrong model.
        approx_feedforward: the wrong model without feedback.
        sweep: the λ sweep.
        hopf: the plant's Hopf point at ``v = 0``.
    """

    name: ClassVar[str] = "bioreactor"
    config: BioreactorConfig
    perfect_feedback: BioreactorRun
    approx_feedback: BioreactorRun
    approx_feedforward: BioreactorRun
    sweep: BioreactorSweep
    hopf: Hopf

    @property
    def gamma(self) -> float:
        """The plant's true ``γ``."""
        return float(BioreactorParams().gamma)

    def runs(self) -> list[BioreactorRun]:
        """The three runs, in the order of ``RUNS``."""
        return [self.perfect_feedback, self.approx_feedback, self.approx_feedforward]

    def _hopf(self) -> dict[str, Any]:
        h = self.hopf
        return {"u": h.u, "v": h.v, "c": list(h.c), "frequency": h.frequency}

    def to_dict(self) -> dict[str, Any]:
        """``bioreactor.json``: the parameters, each run, the λ sweep and the Hopf point."""
        return {
            "parameters": {**asdict(self.config), "gamma": self.gamma, "gamma_model": self.config.gamma_model},
            **{run.name: run.to_dict() for run in self.runs()},
            "lambda_sweep": asdict(self.sweep),
            "hopf": self._hopf(),
        }

    def summary(self) -> dict[str, Any]:
        """Each run's summary, the λ sweep and the Hopf point."""
        return {
            **{run.name: run.summary() for run in self.runs()},
            "lambda_sweep": asdict(self.sweep),
            "hopf": self._hopf(),
        }

    def figures(self) -> dict[str, Figure]:
        """``bioreactor.png`` (:func:`plot_bioreactor`) and ``bioreactor_lambda.png`` (:func:`plot_sweep`)."""
        return {"bioreactor.png": plot_bioreactor(self), "bioreactor_lambda.png": plot_sweep(self)}

    def table(self) -> str:
        """Each run's error per phase, the λ sweep's deviations and the Hopf point."""
        rows = ["run                              phase  final error % (c1, c2)   max |error| % last 10 s"]
        for run in self.runs():
            for i, s in enumerate(run.phases):
                e, m = s.final_error_percent, s.max_error_last_10s_percent
                rows.append(f"{run.label:32s} {i + 1:>5d}  {e[0]:+8.2f} {e[1]:+8.2f}          {m[0]:7.2f} {m[1]:7.2f}")
        sweep = self.sweep
        rows.append(
            "λ sweep, max deviation from the perfect-model run: "
            + ", ".join(f"λ={g:g}: {e:.2e}" for g, e in zip(sweep.gain, sweep.max_deviation))
        )
        h = self.hopf
        rows.append(f"Hopf point (v = 0): u = {h.u:.4f} at c = ({h.c[0]:.4f}, {h.c[1]:.4f})")
        return "\n".join(rows)


def run_bioreactor(config: BioreactorConfig, *, progress: bool = False) -> BioreactorResult:
    """The three runs of Figs. 5–6 (one batch) and the λ sweep (another).

    Args:
        config: the settings.
        progress: show a progress bar per batch.
    """
    gamma = float(BioreactorParams().gamma)
    settings = {
        "perfect_feedback": (gamma, config.gain),
        "approx_feedback": (config.gamma_model, config.gain),
        "approx_feedforward": (config.gamma_model, 0.0),
    }
    gammas, gains = [g for g, _ in settings.values()], [lam for _, lam in settings.values()]
    batch = _simulate(config, gammas=gammas, gains=gains, hold=config.hold, progress=progress, desc="runs")
    runs = [BioreactorRun.measure(config, name, batch[b]) for b, name in enumerate(settings)]
    n = len(config.sweep)
    gammas, gains = [config.gamma_model] * n + [gamma] * n, config.sweep * 2
    both = _simulate(config, gammas=gammas, gains=gains, hold=config.sweep_hold, progress=progress, desc="λ sweep")
    sweep = BioreactorSweep(
        gain=config.sweep,
        hold=config.sweep_hold,
        max_deviation=(both.q[:, :n] - both.q[:, n:]).norm(dim=2).max(0).values.tolist(),
        rms_tracking_error=np.sqrt((tracking_error(config, both)[:, :n] ** 2).mean(0)).tolist(),
    )
    return BioreactorResult(config, runs[0], runs[1], runs[2], sweep=sweep, hopf=Bioreactor().hopf(v=0.0))


def plot_bioreactor(result: BioreactorResult) -> Figure:
    """Figs. 5–6: error percentages (top) and controls against the ideal equilibrium controls (bottom).

    Args:
        result: the runs.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(14.5, 6.5), layout="constrained")
    axes = fig.subplots(2, 3, sharex=True)
    for j, r in enumerate(result.runs()):
        t, e = r.t, error_percent(r.c, r.target)
        ax = axes[0, j]
        ax.plot(t, e[:, 0], label="ε₁ (cell mass)")
        ax.plot(t, e[:, 1], label="ε₂ (substrate)")
        ax.axhline(0, color="k", lw=0.5)
        ax.set(title=r.label, ylabel="error (% of the set point)")
        ax = axes[1, j]
        ax.plot(t, r.u[:, 0], label="u (flow rate)")
        ax.plot(t, r.u[:, 1], label="v (feed)")
        ax.plot(t, r.ideal_controls[:, 0], "k--", lw=1, label="u*, v* (ideal)")
        ax.plot(t, r.ideal_controls[:, 1], "k--", lw=1)
        ax.set(xlabel="time (s)", ylabel="control (1/s)")
    p = result.config
    for ax in axes.flat:
        ax.axvline(p.phase, color="grey", lw=0.8, ls=":")
    for ax in axes[:, -1]:  # right of the last column: the legends hide no curve
        ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=9)
    fig.suptitle(
        f"Bioreactor, the chapter's Figs. 5–6: γ̂ = {p.gamma_model:.3f} (γ = {result.gamma}), λ = {p.gain}, "
        f"hold {p.hold} s"
    )
    return fig


def plot_sweep(result: BioreactorResult) -> Figure:
    """The λ sweep: the wrong model's largest deviation from the perfect model's trajectory, and the
    RMS tracking error of the speed field, against λ (log–log, with a ``1/λ`` reference).

    Args:
        result: the runs.
    """
    from matplotlib.figure import Figure

    s = result.sweep
    gain = np.array(s.gain)
    fig = Figure(figsize=(10, 4), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, values, label in (
        (axes[0], s.max_deviation, "max ‖c(t) − c_perfect(t)‖ (dimensionless)"),
        (axes[1], s.rms_tracking_error, "RMS ‖v(c) − ċ‖ (1/s)"),
    ):
        y = np.array(values)
        ax.loglog(gain, y, "o-", label="SDS, approximate model")
        ax.loglog(gain, y[-1] * gain[-1] / gain, "k:", label="∝ 1/λ")
        ax.set(xlabel="λ (1/s)", ylabel=label)
        ax.legend()
    fig.suptitle(f"Bioreactor: the error shrinks as the gain grows (hold {s.hold} s)")
    return fig
