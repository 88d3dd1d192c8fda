"""Fig. 4 of the 1997 paper: SDS on the point plant with the ideal pre-wired 20×20 PDA network.

Three perturbations of ``q̇ = u`` on ``[-1, 1]²``, each run once as a batch of plants:

* **additive** ``q̇ = u + b`` (b north, task west → east, planner off): uncompensated and
  compensated; Proposition 2 predicts ``w → −b``.
* **multiplicative** ``q̇ = F(α) u``: uncompensated and compensated; ``w → (F(α)⁻¹ − E) v``.
* **inhomogeneous** ``q̇ = F(α(q)) u``, ``α(q) = π/2 (1 − ‖q‖)₊``, lower-left → upper-right
  corner with the planner on: unperturbed (with SDS), uncompensated, compensated, and a sweep of
  the gain ``λ`` that shows the over-compensation shrink.

Settled values are judged in the *interior* (at least 4 pixels from the border, where the finite
grid distorts the map, as the paper notes) and after ``3/λ`` seconds (``e⁻³`` of the transient).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from pda import PDAController
from sensorimotor.loop import Run, simulate
from sensorimotor.models import AnalyticModel, PDAModel
from sensorimotor.plants import Additive, PointPlant, RadialRotation, Rotation, rotate
from sensorimotor.sds import SDS
from sensorimotor.tasks import Task

INTERIOR = 0.6  # |q|∞ ≤ 0.6: 4 pixels of the 20×20 grid away from the border


@dataclass
class Additive4a:
    """Panel (a): drift ``b``, speed field ``v``, gain λ, start position."""

    b: list[float] = field(default_factory=lambda: [0.0, 0.4])
    v: list[float] = field(default_factory=lambda: [0.5, 0.0])
    gain: float = 2.0
    start: list[float] = field(default_factory=lambda: [-0.85, -0.3])


@dataclass
class Multiplicative4b:
    """Panel (b): rotation ``alpha`` (radians), speed field ``v``, gain λ, start position."""

    alpha: float = math.pi / 4
    v: list[float] = field(default_factory=lambda: [0.5, 0.0])
    gain: float = 4.0
    start: list[float] = field(default_factory=lambda: [-0.85, -0.3])


@dataclass
class Inhomogeneous4c:
    """Panel (c): start, goal, speed and goal tolerance, gain λ, and the gains of the λ sweep."""

    start: list[float] = field(default_factory=lambda: [-0.85, -0.85])
    goal: list[float] = field(default_factory=lambda: [0.85, 0.85])
    speed: float = 0.5
    tolerance: float = 0.05
    gain: float = 2.0
    sweep: list[float] = field(default_factory=lambda: [1.0, 2.0, 4.0, 8.0, 16.0])


@dataclass
class Fig4Config:
    """Resolved settings of the reproduction (saved in ``fig4.json``).

    Attributes:
        model: ``"pda"`` (the network, sensing through its retina) or ``"analytic"`` (exact Φ).
        period: the control period ``T`` in seconds (``--dt``).
        substeps: plant integration steps per control period.
        duration: the longest run, in seconds.
        noise: standard deviation of sensing noise on positions (0: none).
        seed: seed of the sensing noise.
        checkpoint: a trained network to use instead of the pre-wired one.
    """

    model: str = "pda"
    period: float = 0.02
    substeps: int = 2
    duration: float = 10.0
    noise: float = 0.0
    seed: int = 0
    checkpoint: str | None = None
    additive: Additive4a = field(default_factory=Additive4a)
    multiplicative: Multiplicative4b = field(default_factory=Multiplicative4b)
    inhomogeneous: Inhomogeneous4c = field(default_factory=Inhomogeneous4c)

    def set_gain(self, gain: float) -> None:
        """Use ``gain`` for the compensated runs of all three panels (not the λ sweep)."""
        self.additive.gain = self.multiplicative.gain = self.inhomogeneous.gain = gain


def _model(config: Fig4Config):
    if config.model == "analytic":
        return AnalyticModel(PointPlant())
    if config.model != "pda":
        raise ValueError(f"unknown model {config.model!r}; choose 'pda' or 'analytic'")
    if config.checkpoint is None:
        net = PDAController.prewired()
    else:
        from pda.checkpoint import load_trained

        net = load_trained(config.checkpoint)
        if net.control.commands.shape[1] != 2:
            raise ValueError(
                f"the checkpoint's network has {net.control.commands.shape[1]} controls; the point plant needs 2"
            )
    return PDAModel(net.double())


def _tensor(x) -> Tensor:
    return torch.as_tensor(x, dtype=torch.float64)


def _simulate(config: Fig4Config, plant, gains, task, start, batch: int, progress: bool, desc: str) -> Run:
    q0 = _tensor(start).expand(batch, 2).clone()
    controller = SDS(_model(config), _tensor(gains))
    return simulate(
        plant, controller, task, q0, duration=config.duration, period=config.period, substeps=config.substeps,
        sensor_noise=config.noise, seed=config.seed, progress=progress, desc=desc,
    )  # fmt: skip


def heading(run: Run) -> np.ndarray:
    """Signed angle (degrees) of each period's displacement to the east, ``(S − 1,)``, one plant."""
    v = run.velocity()[:, 0].numpy()
    return np.degrees(np.arctan2(v[:, 1], v[:, 0]))


def settled(run: Run, gain: float) -> np.ndarray:
    """``(S − 1,)`` True for the periods that start in the interior after ``3/λ`` seconds."""
    q, t = run.q[:-1, 0].numpy(), run.t[:-1].numpy()
    return (np.abs(q).max(axis=1) <= INTERIOR) & (t >= 3.0 / gain)


def _mean(x: np.ndarray) -> float | list[float] | None:
    """The mean over the first axis as JSON values; None for no samples (valid JSON, unlike NaN)."""
    return x.mean(axis=0).tolist() if len(x) else None


def _tracking_summary(runs: dict[str, Run], gain: float, w_ideal: np.ndarray) -> dict:
    un, co = runs["uncompensated"], runs["compensated"]
    inside = np.abs(un.q[:-1, 0].numpy()).max(axis=1) <= INTERIOR
    mask = settled(co, gain)
    w = _mean(co.w[:-1, 0].numpy()[mask])
    scale = np.linalg.norm(w_ideal)
    return {
        "uncompensated_heading_deg": _mean(heading(un)[inside]),
        "compensated_initial_heading_deg": float(heading(co)[0]),
        "compensated_settled_heading_deg": _mean(heading(co)[mask]),
        "settled_samples": int(mask.sum()),
        "w_settled": w,
        "w_ideal": w_ideal.tolist(),
        "w_relative_error": None if w is None or scale == 0 else float(np.linalg.norm(w - w_ideal) / scale),
        "status": {name: run.status[0] for name, run in runs.items()},
    }


def deviation(run: Run, start, goal) -> np.ndarray:
    """Signed distance ``(S,)`` of one plant from the straight start → goal line (+: left of it)."""
    start, goal = np.asarray(start), np.asarray(goal)
    d = (goal - start) / np.linalg.norm(goal - start)
    r = run.q[:, 0].numpy() - start
    return d[0] * r[:, 1] - d[1] * r[:, 0]


def overcompensation(run: Run, start, goal) -> float:
    """How far a plant crosses to the right of the straight path after its largest left excursion."""
    dev = deviation(run, start, goal)
    return float(max(0.0, -dev[int(dev.argmax()) :].min()))


def _reach_summary(run: Run, start, goal) -> dict:
    dev = deviation(run, start, goal)
    return {
        "status": run.status[0],
        "final_distance": float(np.linalg.norm(run.q[-1, 0].numpy() - np.asarray(goal))),
        "time": float(run.t[-1]),
        "max_left_deviation": float(dev.max()),
        "overcompensation": overcompensation(run, start, goal),
    }


def run_fig4(config: Fig4Config, progress: bool = False) -> tuple[dict, dict[str, dict[str, Run]]]:
    """Run the three panels; returns the JSON-ready results and the runs themselves."""
    a, m, c = config.additive, config.multiplicative, config.inhomogeneous
    results, runs = {}, {}

    run = _simulate(config, PointPlant(Additive(a.b)), [0.0, a.gain], Task.track(a.v), a.start, 2, progress, "4a")
    runs["additive"] = {"uncompensated": run[0], "compensated": run[1]}
    results["additive"] = {
        "params": {"b": a.b, "v": a.v, "lambda": a.gain, "start": a.start},
        "summary": _tracking_summary(runs["additive"], a.gain, -np.asarray(a.b)),
    }

    plant = PointPlant(Rotation(m.alpha))
    run = _simulate(config, plant, [0.0, m.gain], Task.track(m.v), m.start, 2, progress, "4b")
    runs["multiplicative"] = {"uncompensated": run[0], "compensated": run[1]}
    v = _tensor([m.v])
    ideal = (rotate(v, -m.alpha) - v)[0].numpy()  # (F(α)⁻¹ − E) v
    results["multiplicative"] = {
        "params": {"alpha": m.alpha, "v": m.v, "lambda": m.gain, "start": m.start},
        "summary": _tracking_summary(runs["multiplicative"], m.gain, ideal),
    }

    peak = math.pi / 2
    peaks = [0.0, peak, peak] + [peak] * len(c.sweep)
    gains = [c.gain, 0.0, c.gain] + list(c.sweep)
    task = Task.reach(c.goal, c.speed, c.tolerance)
    plant = PointPlant(RadialRotation(_tensor(peaks)))
    run = _simulate(config, plant, gains, task, c.start, len(gains), progress, "4c")
    names = ["unperturbed", "uncompensated", "compensated"]
    runs["inhomogeneous"] = {name: run[i] for i, name in enumerate(names)}
    sweep = [run[3 + i] for i in range(len(c.sweep))]
    runs["inhomogeneous"].update({f"lambda={g:g}": r for g, r in zip(c.sweep, sweep)})
    results["inhomogeneous"] = {
        "params": {"start": c.start, "goal": c.goal, "speed": c.speed, "lambda": c.gain, "peak": peak},
        "summary": {name: _reach_summary(run[i], c.start, c.goal) for i, name in enumerate(names)},
        "lambda_sweep": [
            {"lambda": g, "run": r.to_dict(), "summary": _reach_summary(r, c.start, c.goal)}
            for g, r in zip(c.sweep, sweep)
        ],
    }
    for panel in ("additive", "multiplicative", "inhomogeneous"):
        results[panel]["runs"] = {
            name: r.to_dict() for name, r in runs[panel].items() if not name.startswith("lambda=")
        }
    results["config"] = asdict(config)
    return results, runs


# --------------------------------------------------------------------------------- pictures
def _grid(ax, size: int = 20) -> None:
    ax.set(xlim=(0, size), ylim=(0, size), aspect="equal", xticks=range(0, size + 1, 5), yticks=range(0, size + 1, 5))
    ax.set_xticks(range(size + 1), minor=True)
    ax.set_yticks(range(size + 1), minor=True)
    ax.grid(which="minor", color="0.92", lw=0.5)
    ax.grid(which="major", color="0.85", lw=0.6)
    ax.add_patch(__import__("matplotlib.patches", fromlist=["Rectangle"]).Rectangle(
        (4, 4), size - 8, size - 8, fill=False, ls=":", lw=0.8, ec="0.6"))  # fmt: skip


def _trajectory(ax, run: Run, marker: str, label: str, color: str, every: int = 4) -> None:
    g = run.grid(20)[:, 0].numpy()
    ax.plot(g[:, 0], g[:, 1], color=color, lw=0.8, marker=marker, ms=4, markevery=every, mfc="none", label=label)


def plot_fig4(results: dict, runs: dict[str, dict[str, Run]]):
    """The four panels of Fig. 4 (grid units 0…20); returns the matplotlib figure."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 10.5), layout="constrained")
    axes = fig.subplots(2, 2)
    (ax_a, ax_f), (ax_b, ax_c) = axes
    add, mul, inh = (runs[k] for k in ("additive", "multiplicative", "inhomogeneous"))
    pa, pm = results["additive"]["params"], results["multiplicative"]["params"]

    for ax, panel, title in (
        (ax_a, add, f"(a) additive: b = {tuple(pa['b'])}, v = {tuple(pa['v'])}, λ = {pa['lambda']:g}"),
        (ax_b, mul, f"(b) multiplicative: α = {math.degrees(pm['alpha']):.0f}°, λ = {pm['lambda']:g}"),
    ):
        _grid(ax)
        ax.set(xlabel="x (retina grid units)", ylabel="y (retina grid units)")
        _trajectory(ax, panel["uncompensated"], "+", "without compensation", "tab:red")
        _trajectory(ax, panel["compensated"], "D", "with compensation", "tab:blue")
        ax.set_title(title, fontsize=10)
        ax.legend(loc="lower right", fontsize=8)

    co = add["compensated"]
    t = co.t[:-1].numpy()
    ax_f.plot(t, np.abs(heading(co)), "k--", lw=1, label="|angle to the horizontal| (left axis)")
    ax_f2 = ax_f.twinx()
    ax_f2.plot(co.t.numpy(), co.w[:, 0].norm(dim=1).numpy(), "k-", lw=1.2, label="‖w‖ (right axis)")
    ax_f2.axhline(float(np.linalg.norm(pa["b"])), color="tab:green", ls=":", label="‖b‖ (right axis; ideal: w → −b)")
    ax_f.set(xlabel="time (s)", ylabel="|angle to the horizontal| (deg)", title="(a′) features of compensation in (a)")
    ax_f2.set_ylabel("‖w‖ (state units/s)")
    ax_f2.set_ylim(0, 1.6 * float(np.linalg.norm(pa["b"])))
    lines = ax_f.get_legend_handles_labels(), ax_f2.get_legend_handles_labels()
    ax_f.legend(lines[0][0] + lines[1][0], lines[0][1] + lines[1][1], fontsize=8, loc="center right")

    _grid(ax_c)
    ax_c.set(xlabel="x (retina grid units)", ylabel="y (retina grid units)")
    theta = np.linspace(0, 2 * np.pi, 200)
    ax_c.plot(10 + 10 * np.cos(theta), 10 + 10 * np.sin(theta), color="0.6", lw=0.8, ls="--")
    pc = results["inhomogeneous"]["params"]
    s, g = (np.asarray(pc[k]) * 10 + 10 for k in ("start", "goal"))
    ax_c.plot(*zip(s, g), color="0.5", lw=0.8, ls=":")
    _trajectory(ax_c, inh["unperturbed"], "D", "unperturbed", "tab:green")
    _trajectory(ax_c, inh["uncompensated"], "+", "without compensation", "tab:red")
    _trajectory(ax_c, inh["compensated"], "s", "with compensation", "tab:blue")
    ax_c.plot(*g, "k*", ms=10, label="goal")
    ax_c.set_title(f"(c) inhomogeneous α(q) = π/2 (1 − ‖q‖)₊, λ = {pc['lambda']:g}", fontsize=10)
    ax_c.legend(loc="lower right", fontsize=8)
    model = results["config"]["model"]
    fig.suptitle(
        f"Fig. 4 of Szepesvári & Lőrincz (1997), reproduced — model: {model}, T = {results['config']['period']} s"
    )
    return fig


def plot_lambda_sweep(results: dict, runs: dict[str, dict[str, Run]]):
    """Deviation from the straight path along the way, one curve per λ, and over-compensation vs λ."""
    from matplotlib.figure import Figure

    pc = results["inhomogeneous"]["params"]
    start, goal = np.asarray(pc["start"]), np.asarray(pc["goal"])
    fig = Figure(figsize=(11, 4.2), layout="constrained")
    (ax, ax2) = fig.subplots(1, 2)
    d = (goal - start) / np.linalg.norm(goal - start)
    for entry in results["inhomogeneous"]["lambda_sweep"]:
        run = runs["inhomogeneous"][f"lambda={entry['lambda']:g}"]
        along = (run.q[:, 0].numpy() - start) @ d
        ax.plot(along, deviation(run, start, goal), lw=1.2, label=f"λ = {entry['lambda']:g}")
    un = runs["inhomogeneous"]["uncompensated"]
    ax.plot((un.q[:, 0].numpy() - start) @ d, deviation(un, start, goal), "k:", lw=1, label="uncompensated")
    ax.axhline(0, color="0.5", lw=0.6)
    ax.set(xlabel="distance along the straight path (state units)", ylabel="deviation (state units, +: left)",
           title="(c) the deviation changes sign as the perturbation fades")  # fmt: skip
    ax.legend(fontsize=8)
    lam = [e["lambda"] for e in results["inhomogeneous"]["lambda_sweep"]]
    over = [e["summary"]["overcompensation"] for e in results["inhomogeneous"]["lambda_sweep"]]
    left = [e["summary"]["max_left_deviation"] for e in results["inhomogeneous"]["lambda_sweep"]]
    ax2.loglog(lam, over, "o-", label="over-compensation (right of the path)")
    ax2.loglog(lam, left, "s-", label="largest deviation (left of the path)")
    ax2.loglog(lam, left[0] * lam[0] / np.asarray(lam), "k--", lw=0.8, label="∝ 1/λ")
    ax2.set(xlabel="λ (1/s)", ylabel="distance (state units)", title="both shrink as λ grows")
    ax2.legend(fontsize=8)
    return fig


def _filled(summary: dict) -> dict:
    """``summary`` with NaN in place of values that could not be measured (for printing)."""
    out = {k: (math.nan if v is None else v) for k, v in summary.items()}
    for key in ("w_settled", "w_ideal"):
        out[key] = [math.nan, math.nan] if summary[key] is None else summary[key]
    out["w_relative_error"] = math.nan if summary["w_relative_error"] is None else summary["w_relative_error"]
    return out


def table(results: dict) -> str:
    """A short text table of what the panels show (``nan``: nothing settled in the interior)."""
    a, m = (_filled(results[k]["summary"]) for k in ("additive", "multiplicative"))
    pa = results["additive"]["params"]
    rows = [
        "panel            quantity                              measured         ideal",
        f"(a) additive     uncompensated heading (deg)           {a['uncompensated_heading_deg']:8.2f}"
        f"   {math.degrees(math.atan2(np.linalg.norm(pa['b']), np.linalg.norm(pa['v']))):8.2f}",
        f"                 compensated: initial / settled (deg)  {a['compensated_initial_heading_deg']:6.2f} /"
        f" {a['compensated_settled_heading_deg']:5.2f}       0.00",
        f"                 ‖w‖ settled vs ‖b‖                    {np.linalg.norm(a['w_settled']):8.3f}"
        f"   {np.linalg.norm(pa['b']):8.3f}",
        f"                 w settled (rel. error to −b)          ({a['w_settled'][0]:+.3f}, {a['w_settled'][1]:+.3f})"
        f"  {100 * a['w_relative_error']:.1f}%",
        f"                 uncompensated plant: {a['status']['uncompensated']}",
        f"(b) multiplic.   uncompensated heading (deg)           {m['uncompensated_heading_deg']:8.2f}"
        f"   {math.degrees(results['multiplicative']['params']['alpha']):8.2f}",
        f"                 compensated: initial / settled (deg)  {m['compensated_initial_heading_deg']:6.2f} /"
        f" {m['compensated_settled_heading_deg']:5.2f}       0.00",
        f"                 w settled vs (F⁻¹ − E) v              ({m['w_settled'][0]:+.3f}, {m['w_settled'][1]:+.3f})"
        f"  ({m['w_ideal'][0]:+.3f}, {m['w_ideal'][1]:+.3f})  {100 * m['w_relative_error']:.1f}%",
        "(c) inhomog.     run               status         final dist.  left dev.  over-comp.",
    ]
    inh = results["inhomogeneous"]
    entries = list(inh["summary"].items()) + [(f"λ = {e['lambda']:g}", e["summary"]) for e in inh["lambda_sweep"]]
    for name, s in entries:
        rows.append(
            f"                 {name:17s} {s['status']:14s} {s['final_distance']:9.3f}  {s['max_left_deviation']:9.3f}"
            f"  {s['overcompensation']:9.3f}"
        )
    return "\n".join(rows)


def reproduce(config: Fig4Config, out: Path, progress: bool = True) -> dict:
    """Run, then write ``fig4.png``, ``fig4_lambda.png`` and ``fig4.json`` to ``out``."""
    from sensorimotor.io import write_outputs

    results, runs = run_fig4(config, progress)
    figures = {"fig4.png": plot_fig4(results, runs), "fig4_lambda.png": plot_lambda_sweep(results, runs)}
    write_outputs(out, figures, {"fig4.json": results})
    return results
