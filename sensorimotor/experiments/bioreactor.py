"""The bioreactor experiment of chapter §3.1 (the chapter's Figs. 4, 5 and 6).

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

The open loop (the chapter's Fig. 4): the controls are held at each set point's equilibrium controls
from a ``10⁻⁴`` neighbourhood of it (``c* + 10⁻⁴ (1, 1)``), integrated like the closed loop. The
first set point is stable and the reactor settles there; the second lies past the Hopf point
(:meth:`~sensorimotor.plants.bioreactor.Bioreactor.hopf`, ``u ≈ 0.829``) and the reactor spirals
out onto a limit cycle, whose period and amplitude are measured (:func:`run_open_loop`).

Reading the gain: ``λ`` is per second (``w += λ T D``); ``per_step=True`` (``pda reproduce
bioreactor --per-step``) reads it per control step as the arm's integrator did (``w += λ D``, so
``λ = 1`` at a 0.3 s hold is ``3.3 /s``). The λ sweep is per second either way.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, cast

import numpy as np
import torch
from tqdm import tqdm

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
        per_step: ``gain`` is per control step (``w += λ D``), not per second (``w += λ T D``).
        open_loop_duration: how long the controls are held in the open-loop runs, s.
        open_loop_offset: the open-loop runs start at ``c* + offset (1, 1)``.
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
    per_step: bool = False
    open_loop_duration: float = 150.0
    open_loop_offset: float = 1e-4

    def __post_init__(self):
        if not -1 < self.gamma_error < 10:
            raise ValueError(f"gamma_error must lie in (-1, 10), got {self.gamma_error}")
        for hold in (self.hold, self.sweep_hold):
            if not (0 < self.dt <= hold and abs(hold / self.dt - round(hold / self.dt)) < 1e-9):
                raise ValueError(f"the hold {hold} must be a positive multiple of the step dt {self.dt}")
        if not self.sweep or min(self.sweep) <= 0:
            raise ValueError(f"the sweep needs positive gains, got {self.sweep}")
        for name in ("gain", "field_gain", "phase", "open_loop_duration"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if self.effective_gain * self.hold >= 2:
            raise ValueError(
                f"λ = {self.gain} per {'step' if self.per_step else 'second'} at the hold {self.hold} s adds "
                f"{self.effective_gain * self.hold:g} D per period: the sampled integrator needs less than 2"
            )
        if not 0 < self.open_loop_offset <= 0.01:
            raise ValueError(f"open_loop_offset must lie in (0, 0.01], got {self.open_loop_offset}")

    @property
    def effective_gain(self) -> float:
        """``λ`` per second: ``gain``, or ``gain / hold`` when it is per step.

        >>> round(BioreactorConfig(per_step=True).effective_gain, 3)  # λ = 1 per 0.3 s step
        3.333
        """
        return self.gain / self.hold if self.per_step else self.gain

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


def simulate_batch(
    config: BioreactorConfig, *, gammas: list[float], gains: list[float], hold: float, per_step: bool, progress: bool,
    desc: str,
) -> Run:  # fmt: skip
    """One batch: plant ``b`` runs SDS with gain ``gains[b]`` (per step if ``per_step``) around a model
    with ``γ̂ = gammas[b]``."""
    q0 = torch.tensor([config.start], dtype=torch.float64).expand(len(gains), 2).contiguous()
    model = AnalyticModel(Bioreactor(BioreactorParams(gamma=torch.tensor(gammas, dtype=torch.float64))))
    return simulate(
        Bioreactor(),
        SDS(model, gain=torch.tensor(gains, dtype=torch.float64), per_step=per_step),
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
    return run.field_error(schedule(config)).norm(dim=2).numpy()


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


def hold_controls(
    c0: torch.Tensor, controls: torch.Tensor, *, duration: float, dt: float, integrator: str, progress: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """The open loop: the reactor integrated from ``c0 (B, 2)`` with the controls ``(B, 2)`` held.

    Args:
        c0: ``(B, 2)`` the starting states.
        controls: ``(B, 2)`` the controls ``(u, v)``, held throughout.
        duration: how long, s.
        dt: the integration step, s.
        integrator: ``"euler"`` or ``"rk4"``.
        progress: show a progress bar.

    Returns:
        The times ``(S,)`` and the states ``(S, B, 2)``, one per step, the first at ``c0``.
    """
    plant, steps = Bioreactor(), round(duration / dt)
    q = plant.check_state("open-loop start c0", c0)
    plant.dynamics(0.0, q, controls)  # checks the controls
    chunk = max(1, steps // 100)  # the progress bar's step
    states = [q[None]]
    for lo in tqdm(range(0, steps, chunk), desc="open loop", unit="chunk", disable=not progress, leave=False):
        held = plant.hold(lo * dt, states[-1][-1], controls, dt=dt, steps=min(chunk, steps - lo), method=integrator)
        states.append(held[1:])  # its first state is the last chunk's last
    return dt * np.arange(steps + 1), torch.cat(states).numpy()


def sampled_rate(eigenvalue: complex, dt: float, integrator: str) -> float:
    """How fast the integrator's linearised motion near an equilibrium grows, 1/s: ``ln|R(dt λ)| / dt``
    for the Jacobian's eigenvalue ``λ``, with ``R(z) = 1 + z`` (Euler) or ``1 + z + z²/2 + z³/6 + z⁴/24``
    (RK4); ``Re λ`` as ``dt → 0``.

    >>> round(sampled_rate(-0.0267 + 1.7578j, 0.01, "euler"), 4)  # Euler adds dt |λ|² / 2 ≈ 0.015 /s
    -0.0112
    """
    z = dt * eigenvalue
    amplification = 1 + z if integrator == "euler" else 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24
    return float(np.log(abs(amplification)) / dt)


@dataclass
class Oscillation:
    """An oscillation measured from samples (:func:`oscillation`).

    Attributes:
        period: the mean time between upward crossings of ``c₁`` through the middle of its range, s
            (None: fewer than two crossings).
        period_spread: ``(max − min) / mean`` of those times (None: fewer than three crossings); near 0
            on a limit cycle.
        amplitude: half the range ``(max − min) / 2`` of ``(c₁, c₂)``.
    """

    period: float | None
    period_spread: float | None
    amplitude: list[float]


def oscillation(t: np.ndarray, c: np.ndarray) -> Oscillation:
    """The period (crossing times interpolated linearly) and the amplitude of samples ``c (S, 2)``
    at times ``t (S,)``."""
    x = c[:, 0]
    middle = (x.max() + x.min()) / 2
    i = np.nonzero((x[:-1] < middle) & (x[1:] >= middle))[0]
    crossings = t[i] + (middle - x[i]) / (x[i + 1] - x[i]) * (t[i + 1] - t[i])
    gaps = np.diff(crossings)
    period = float(gaps.mean()) if len(gaps) else None
    spread = float(np.ptp(gaps) / gaps.mean()) if len(gaps) >= 2 else None
    return Oscillation(period, spread, (np.ptp(c, axis=0) / 2).tolist())


@dataclass
class OpenLoopRun:
    """The reactor held at a set point's equilibrium controls (the chapter's Fig. 4).

    Attributes:
        setpoint: ``c*``, the set point.
        controls: ``(u*, v*)``, its equilibrium controls (held).
        eigenvalues: ``(2,)`` complex, the Jacobian's at ``c*``.
        t: ``(S,)`` the stored sample times (every 0.1 s), s.
        c: ``(S, 2)`` the states there.
        initial_deviation: ``‖c(0) − c*‖``.
        final_deviation: ``‖c(end) − c*‖``.
        linear_rate: the least-squares slope of ``ln ‖c − c*‖`` while it is within 100× its start, 1/s.
        predicted_rate: that slope for the integrator's linearised motion (:func:`sampled_rate`), 1/s.
        oscillation: the oscillation over the run's second half (every step).
        cycle: ``(K, 2)`` the states of every step over the last period (empty without a period).
    """

    setpoint: list[float]
    controls: list[float]
    eigenvalues: np.ndarray
    t: np.ndarray
    c: np.ndarray
    initial_deviation: float
    final_deviation: float
    linear_rate: float
    predicted_rate: float
    oscillation: Oscillation
    cycle: np.ndarray

    @classmethod
    def measure(
        cls, config: BioreactorConfig, *, setpoint: np.ndarray, controls: np.ndarray, eigenvalues: np.ndarray,
        t: np.ndarray, c: np.ndarray,
    ) -> OpenLoopRun:  # fmt: skip
        """Measure one open-loop run.

        Args:
            config: the settings it ran with.
            setpoint: ``(2,)`` the set point.
            controls: ``(2,)`` the held controls.
            eigenvalues: ``(2,)`` the Jacobian's eigenvalues there.
            t: ``(S,)`` the times of every step, s.
            c: ``(S, 2)`` the states.
        """
        deviation = np.linalg.norm(c - setpoint, axis=1)
        far = np.nonzero(deviation > 100 * deviation[0])[0]
        linear = slice(0, far[0] if len(far) else len(t))
        rate = float(np.polyfit(t[linear], np.log(deviation[linear]), 1)[0])
        growing = eigenvalues[np.argmax(eigenvalues.real)]
        every = max(1, round(0.1 / config.dt))
        late = oscillation(t[t >= t[-1] / 2], c[t >= t[-1] / 2])
        last = t >= t[-1] - (late.period if late.period is not None else np.inf)
        return cls(
            setpoint=setpoint.tolist(),
            controls=controls.tolist(),
            eigenvalues=eigenvalues,
            t=t[::every],
            c=c[::every],
            initial_deviation=float(deviation[0]),
            final_deviation=float(deviation[-1]),
            linear_rate=rate,
            predicted_rate=sampled_rate(complex(growing), config.dt, config.integrator),
            oscillation=late,
            cycle=c[last],
        )

    @property
    def stable(self) -> bool:
        """Every eigenvalue of the Jacobian has a negative real part."""
        return bool((self.eigenvalues.real < 0).all())

    @property
    def settles(self) -> bool:
        """The reactor ends nearer the set point than it started."""
        return self.final_deviation < self.initial_deviation

    @property
    def limit_cycle(self) -> bool:
        """It ends on a limit cycle: an amplitude over 100× the starting offset, periods equal to 1 %."""
        o = self.oscillation
        return (
            min(o.amplitude) > 100 * self.initial_deviation and o.period_spread is not None and o.period_spread < 0.01
        )

    def summary(self) -> dict[str, Any]:
        """The measures, as saved in ``bioreactor.json``."""
        return {
            "setpoint": self.setpoint,
            "controls": self.controls,
            "eigenvalues": [[z.real, z.imag] for z in self.eigenvalues.tolist()],
            "stable": self.stable,
            "initial_deviation": self.initial_deviation,
            "final_deviation": self.final_deviation,
            "linear_rate": self.linear_rate,
            "predicted_rate": self.predicted_rate,
            "limit_cycle": self.limit_cycle,
            **asdict(self.oscillation),
        }

    def to_dict(self) -> dict[str, Any]:
        """The samples and the measures, as saved in ``bioreactor.json``."""
        return {"t": self.t.tolist(), "c": self.c.tolist(), "cycle": self.cycle.tolist(), **self.summary()}


def run_open_loop(config: BioreactorConfig, *, progress: bool = False) -> list[OpenLoopRun]:
    """The chapter's Fig. 4: the reactor held at each set point's equilibrium controls from
    ``c* + open_loop_offset (1, 1)`` for ``open_loop_duration`` (one batch), with ``dt`` and the integrator
    of the closed loop.

    Args:
        config: the settings.
        progress: show a progress bar.
    """
    plant = Bioreactor()
    setpoints = torch.tensor(config.setpoints, dtype=torch.float64)
    controls = plant.equilibrium_controls(setpoints)
    eigenvalues = torch.linalg.eigvals(plant.jacobian(setpoints, controls)).numpy()
    t, c = hold_controls(
        setpoints + config.open_loop_offset, controls, duration=config.open_loop_duration, dt=config.dt,
        integrator=config.integrator, progress=progress,
    )  # fmt: skip
    return [
        OpenLoopRun.measure(
            config,
            setpoint=setpoints[b].numpy(),
            controls=controls[b].numpy(),
            eigenvalues=eigenvalues[b],
            t=t,
            c=c[:, b],
        )  # fmt: skip
        for b in range(len(setpoints))
    ]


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
        open_loop: the open-loop runs of Fig. 4, one per set point.
    """

    name: ClassVar[str] = "bioreactor"
    config: BioreactorConfig
    perfect_feedback: BioreactorRun
    approx_feedback: BioreactorRun
    approx_feedforward: BioreactorRun
    sweep: BioreactorSweep
    hopf: Hopf
    open_loop: list[OpenLoopRun]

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
        """``bioreactor.json``: the parameters, each run, the λ sweep, the Hopf point and the open loop."""
        return {
            "parameters": {**asdict(self.config), "gamma": self.gamma, "gamma_model": self.config.gamma_model},
            **{run.name: run.to_dict() for run in self.runs()},
            "lambda_sweep": asdict(self.sweep),
            "hopf": self._hopf(),
            "open_loop": [run.to_dict() for run in self.open_loop],
        }

    def summary(self) -> dict[str, Any]:
        """Each run's summary, the λ sweep, the Hopf point and the open loop's measures."""
        return {
            **{run.name: run.summary() for run in self.runs()},
            "lambda_sweep": asdict(self.sweep),
            "hopf": self._hopf(),
            "open_loop": [run.summary() for run in self.open_loop],
        }

    def figures(self) -> dict[str, Figure]:
        """``bioreactor.png`` (:func:`plot_bioreactor`), ``bioreactor_lambda.png`` (:func:`plot_sweep`) and
        ``bioreactor_open_loop.png`` (:func:`plot_open_loop`)."""
        return {
            "bioreactor.png": plot_bioreactor(self),
            "bioreactor_lambda.png": plot_sweep(self),
            "bioreactor_open_loop.png": plot_open_loop(self.open_loop, hopf=self.hopf),
        }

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
        rows.append(open_loop_table(self.open_loop))
        return "\n".join(rows)


def feedback_runs(config: BioreactorConfig, *, progress: bool = False) -> list[BioreactorRun]:
    """The three runs of Figs. 5–6 (one batch), in the order of ``RUNS``.

    Args:
        config: the settings.
        progress: show a progress bar.
    """
    gamma = float(BioreactorParams().gamma)
    settings = {
        "perfect_feedback": (gamma, config.gain),
        "approx_feedback": (config.gamma_model, config.gain),
        "approx_feedforward": (config.gamma_model, 0.0),
    }
    gammas, gains = [g for g, _ in settings.values()], [lam for _, lam in settings.values()]
    batch = simulate_batch(
        config, gammas=gammas, gains=gains, hold=config.hold, per_step=config.per_step, progress=progress, desc="runs"
    )
    return [BioreactorRun.measure(config, name, batch[b]) for b, name in enumerate(settings)]


def run_bioreactor(config: BioreactorConfig, *, progress: bool = False) -> BioreactorResult:
    """The three runs of Figs. 5–6 (one batch), the λ sweep (another) and the open loop of Fig. 4 (a third).

    Args:
        config: the settings.
        progress: show a progress bar per batch.
    """
    runs = feedback_runs(config, progress=progress)
    gamma, n = float(BioreactorParams().gamma), len(config.sweep)
    gammas, gains = [config.gamma_model] * n + [gamma] * n, config.sweep * 2
    both = simulate_batch(
        config, gammas=gammas, gains=gains, hold=config.sweep_hold, per_step=False, progress=progress, desc="λ sweep"
    )
    sweep = BioreactorSweep(
        gain=config.sweep,
        hold=config.sweep_hold,
        max_deviation=(both.q[:, :n] - both.q[:, n:]).norm(dim=2).max(0).values.tolist(),
        rms_tracking_error=np.sqrt((tracking_error(config, both)[:, :n] ** 2).mean(0)).tolist(),
    )
    hopf = Bioreactor().hopf(v=0.0)
    return BioreactorResult(
        config, runs[0], runs[1], runs[2], sweep=sweep, hopf=hopf, open_loop=run_open_loop(config, progress=progress)
    )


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


def open_loop_table(runs: list[OpenLoopRun]) -> str:
    """The open-loop runs' measures, a row each."""
    rows = ["open loop, controls held   max Re λ   start → end ‖c − c*‖   period, s  amplitude (c1, c2)  limit cycle"]
    for r in runs:
        o = r.oscillation
        period = "—" if o.period is None else f"{o.period:.3f}"
        rows.append(
            f"u = ({r.controls[0]:.4f}, {r.controls[1]:.5f})  {r.eigenvalues.real.max():+8.4f}   "
            f"{r.initial_deviation:.1e} → {r.final_deviation:.1e}   {period:>9s}  "
            f"{o.amplitude[0]:.4f} {o.amplitude[1]:.4f}     {'yes' if r.limit_cycle else 'no'}"
        )
    return "\n".join(rows)


def plot_open_loop(runs: list[OpenLoopRun], *, hopf: Hopf) -> Figure:
    """The chapter's Fig. 4: the reactor with its controls held at each set point's equilibrium controls;
    the states against time, the distance from the set point (log, with the linearised rate dashed), and
    the phase plane ``(c₁, c₂)`` with the equilibria, the trajectories and the limit cycle.

    Args:
        runs: the open-loop runs.
        hopf: the Hopf point, marked in the phase plane.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(17, 4.8), layout="constrained")
    axes = fig.subplots(1, 3)
    for i, r in enumerate(runs):
        color, kind = f"C{i}", "stable" if r.stable else "unstable"
        label = f"u = {r.controls[0]:.4f} ({kind})"
        axes[0].plot(r.t, r.c[:, 0], color=color, label=f"c₁, {label}")
        axes[0].plot(r.t, r.c[:, 1], color=color, ls="--", label=f"c₂, {label}")
        deviation = np.linalg.norm(r.c - np.array(r.setpoint), axis=1)
        axes[1].semilogy(r.t, deviation, color=color, label=label)
        axes[1].semilogy(r.t, r.initial_deviation * np.exp(r.predicted_rate * r.t), color=color, ls=":", lw=1)
        axes[2].plot(r.c[:, 0], r.c[:, 1], color=color, lw=0.6, alpha=0.6)
        if r.limit_cycle:
            axes[2].plot(
                r.cycle[:, 0],
                r.cycle[:, 1],
                color=color,
                lw=2.5,
                label=f"limit cycle, period {r.oscillation.period:.2f} s",
            )
        axes[2].plot(
            *r.setpoint,
            "o",
            color=color,
            mec="k",
            ms=8,
            label=f"equilibrium ({r.setpoint[0]}, {r.setpoint[1]}), {kind}",
        )
    axes[2].plot(*hopf.c, "kx", ms=8, label=f"Hopf point (u = {hopf.u:.3f}, v = 0)")
    reached = np.concatenate([np.linalg.norm(r.c - np.array(r.setpoint), axis=1) for r in runs])
    axes[1].set_ylim(reached.min() / 2, reached.max() * 5)  # the linearised rates grow past the cycle
    axes[0].set(xlabel="time (s)", ylabel="c₁, c₂", title="the states")
    axes[1].set(xlabel="time (s)", ylabel="‖c − c*‖", title="distance from the set point (dotted: linearised)")
    axes[2].set(xlabel="c₁ (cell mass)", ylabel="c₂ (substrate conversion)", title="phase plane")
    axes[0].legend(fontsize=8)
    axes[1].legend(fontsize=8)
    axes[2].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    fig.suptitle("Bioreactor, the chapter's Fig. 4: the controls held at each set point's equilibrium controls")
    return fig
