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
from pathlib import Path

import numpy as np
import torch

from sensorimotor.loop import Run, simulate
from sensorimotor.models import AnalyticModel
from sensorimotor.plants.bioreactor import Bioreactor, BioreactorParams
from sensorimotor.sds import SDS
from sensorimotor.tasks import Schedule, Task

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
        """``γ̂``, the model's (wrong) ``γ``."""
        return BioreactorParams().gamma * (1 + self.gamma_error)


def schedule(config: BioreactorConfig) -> Schedule:
    """The two-phase set-point task."""
    return Schedule(tuple((i * config.phase, Task.hold(c, config.field_gain)) for i, c in enumerate(config.setpoints)))


def _simulate(config: BioreactorConfig, gammas: list[float], gains: list[float], progress: bool, desc: str, hold=None):
    """One batch: plant ``b`` runs SDS with gain ``gains[b]`` around a model with ``γ̂ = gammas[b]``."""
    hold = config.hold if hold is None else hold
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
    return np.array([task.at(float(x)).goal.tolist() for x in t])


def error_percent(c: np.ndarray, target: np.ndarray) -> np.ndarray:
    """``100 (cᵢ − cᵢ*) / cᵢ*`` (the chapter's Fig. 5)."""
    return 100 * (c - target) / target


def tracking_error(config: BioreactorConfig, run: Run) -> np.ndarray:
    """``(S − 1, B)`` the speed-field tracking error ``‖v(c_k) − (c_{k+1} − c_k)/T‖``."""
    task = schedule(config)
    v = torch.stack([task.at(float(t)).velocity(run.q[k]) for k, t in enumerate(run.t[:-1])])
    return (v - run.velocity()).norm(dim=2).numpy()


def _summary(config: BioreactorConfig, t: np.ndarray, c: np.ndarray, u: np.ndarray, target: np.ndarray) -> dict:
    """Per phase: the error at its end and the largest error over its last 10 s, in percent."""
    e, out = error_percent(c, target), {}
    for i in range(len(config.setpoints)):
        start, end = i * config.phase, (i + 1) * config.phase
        inside = (t >= start) & (t < end)
        last = inside & (t >= end - 10)
        out[f"phase{i + 1}"] = {
            "final_error_percent": e[inside][-1].tolist(),
            "max_error_last_10s_percent": np.abs(e[last]).max(0).tolist(),
            "final_controls": u[inside][-1].tolist(),
        }
    return out


def run_bioreactor(config: BioreactorConfig, progress: bool = False) -> dict:
    """The three runs of Figs. 5–6 and the λ sweep, as a JSON-ready dict."""
    gamma = BioreactorParams().gamma
    settings = {
        "perfect_feedback": (gamma, config.gain),
        "approx_feedback": (config.gamma_model, config.gain),
        "approx_feedforward": (config.gamma_model, 0.0),
    }
    plant, results = Bioreactor(), {"parameters": {**asdict(config), "gamma": gamma, "gamma_model": config.gamma_model}}
    batch = _simulate(
        config, [g for g, _ in settings.values()], [lam for _, lam in settings.values()], progress, "runs"
    )
    for b, name in enumerate(settings):
        run = batch[b]
        # the last sample ends the run: no control is applied from it
        t, c, u = run.t.numpy()[:-1], run.q[:-1, 0].numpy(), run.u[:-1, 0].numpy()
        target = targets(config, t)
        ideal = plant.equilibrium_controls(torch.as_tensor(target)).numpy()
        results[name] = {
            "t": t.tolist(),
            "c": c.tolist(),
            "u": u.tolist(),
            "target": target.tolist(),
            "ideal_controls": ideal.tolist(),
            "summary": _summary(config, t, c, u, target),
        }
    n = len(config.sweep)
    both = _simulate(
        config, [config.gamma_model] * n + [gamma] * n, config.sweep * 2, progress, "λ sweep", config.sweep_hold
    )
    results["lambda_sweep"] = {
        "gain": config.sweep,
        "hold": config.sweep_hold,
        "max_deviation": (both.q[:, :n] - both.q[:, n:]).norm(dim=2).max(0).values.tolist(),
        "rms_tracking_error": np.sqrt((tracking_error(config, both)[:, :n] ** 2).mean(0)).tolist(),
    }
    hopf = plant.hopf(v=0.0)
    results["hopf"] = {"u": hopf.u, "v": hopf.v, "c": list(hopf.c), "frequency": hopf.frequency}
    return results


def plot_bioreactor(results: dict):
    """Figs. 5–6: error percentages (top) and controls against the ideal equilibrium controls (bottom)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(14.5, 6.5), layout="constrained")
    axes = fig.subplots(2, 3, sharex=True)
    for j, name in enumerate(RUNS):
        r = results[name]
        t, e = np.array(r["t"]), error_percent(np.array(r["c"]), np.array(r["target"]))
        ax = axes[0, j]
        ax.plot(t, e[:, 0], label="ε₁ (cell mass)")
        ax.plot(t, e[:, 1], label="ε₂ (substrate)")
        ax.axhline(0, color="k", lw=0.5)
        ax.set(title=_LABELS[name], ylabel="error (% of the set point)")
        ax = axes[1, j]
        u, ideal = np.array(r["u"]), np.array(r["ideal_controls"])
        ax.plot(t, u[:, 0], label="u (flow rate)")
        ax.plot(t, u[:, 1], label="v (feed)")
        ax.plot(t, ideal[:, 0], "k--", lw=1, label="u*, v* (ideal)")
        ax.plot(t, ideal[:, 1], "k--", lw=1)
        ax.set(xlabel="time (s)", ylabel="control (1/s)")
    for ax in axes.flat:
        ax.axvline(results["parameters"]["phase"], color="grey", lw=0.8, ls=":")
    for ax in axes[:, -1]:  # right of the last column: the legends hide no curve
        ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=9)
    p = results["parameters"]
    fig.suptitle(
        f"Bioreactor, the chapter's Figs. 5–6: γ̂ = {p['gamma_model']:.3f} (γ = {p['gamma']}), λ = {p['gain']}, "
        f"hold {p['hold']} s"
    )
    return fig


def plot_sweep(results: dict):
    """The λ sweep: the wrong model's largest deviation from the perfect model's trajectory, and the
    RMS tracking error of the speed field, against λ (log–log, with a ``1/λ`` reference)."""
    from matplotlib.figure import Figure

    s = results["lambda_sweep"]
    gain = np.array(s["gain"])
    fig = Figure(figsize=(10, 4), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, key, label in (
        (axes[0], "max_deviation", "max ‖c(t) − c_perfect(t)‖ (dimensionless)"),
        (axes[1], "rms_tracking_error", "RMS ‖v(c) − ċ‖ (1/s)"),
    ):
        y = np.array(s[key])
        ax.loglog(gain, y, "o-", label="SDS, approximate model")
        ax.loglog(gain, y[-1] * gain[-1] / gain, "k:", label="∝ 1/λ")
        ax.set(xlabel="λ (1/s)", ylabel=label)
        ax.legend()
    fig.suptitle(f"Bioreactor: the error shrinks as the gain grows (hold {s['hold']} s)")
    return fig


def table(results: dict) -> str:
    """The outcome as a short text table."""
    rows = ["run                              phase  final error % (c1, c2)   max |error| % last 10 s"]
    for name in RUNS:
        for phase, s in results[name]["summary"].items():
            e, m = s["final_error_percent"], s["max_error_last_10s_percent"]
            rows.append(
                f"{_LABELS[name]:32s} {phase[-1]:>5s}  {e[0]:+8.2f} {e[1]:+8.2f}          {m[0]:7.2f} {m[1]:7.2f}"
            )
    s = results["lambda_sweep"]
    rows.append(
        "λ sweep, max deviation from the perfect-model run: "
        + ", ".join(f"λ={g:g}: {e:.2e}" for g, e in zip(s["gain"], s["max_deviation"]))
    )
    h = results["hopf"]
    rows.append(f"Hopf point (v = 0): u = {h['u']:.4f} at c = ({h['c'][0]:.4f}, {h['c'][1]:.4f})")
    return "\n".join(rows)


def reproduce(config: BioreactorConfig, out: Path, progress: bool = True) -> dict:
    """Run, then write ``bioreactor.png``, ``bioreactor_lambda.png`` and ``bioreactor.json`` to ``out``."""
    from sensorimotor.io import write_outputs

    results = run_bioreactor(config, progress)
    figures = {"bioreactor.png": plot_bioreactor(results), "bioreactor_lambda.png": plot_sweep(results)}
    write_outputs(out, figures, {"bioreactor.json": results})
    return results
