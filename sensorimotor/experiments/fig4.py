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
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Generic, TypeVar

import numpy as np
import torch
from torch import Tensor

from pda import PDAController, Status
from sensorimotor.experiments import Result
from sensorimotor.loop import Run, simulate
from sensorimotor.models import AnalyticModel, PDAModel
from sensorimotor.plants import Additive, PointPlant, RadialRotation, Rotation, rotate
from sensorimotor.sds import SDS
from sensorimotor.tasks import Task

INTERIOR = 0.6  # |q|∞ ≤ 0.6: 4 pixels of the 20×20 grid away from the border
PEAK = math.pi / 2  # the largest rotation of panel (c), at the centre

if TYPE_CHECKING:
    from matplotlib.figure import Figure


@dataclass
class Additive4a:
    """Panel (a): drift ``b``, speed field ``v``, gain λ, start position."""

    b: list[float] = field(default_factory=lambda: [0.0, 0.4])
    v: list[float] = field(default_factory=lambda: [0.5, 0.0])
    gain: float = 2.0
    start: list[float] = field(default_factory=lambda: [-0.85, -0.3])

    def params(self) -> dict[str, Any]:
        """The settings as saved in ``fig4.json`` (``lambda``: the gain).

        >>> Additive4a(gain=3.0).params()
        {'b': [0.0, 0.4], 'v': [0.5, 0.0], 'lambda': 3.0, 'start': [-0.85, -0.3]}
        """
        return {"b": self.b, "v": self.v, "lambda": self.gain, "start": self.start}


@dataclass
class Multiplicative4b:
    """Panel (b): rotation ``alpha`` (radians), speed field ``v``, gain λ, start position."""

    alpha: float = math.pi / 4
    v: list[float] = field(default_factory=lambda: [0.5, 0.0])
    gain: float = 4.0
    start: list[float] = field(default_factory=lambda: [-0.85, -0.3])

    def params(self) -> dict[str, Any]:
        """The settings as saved in ``fig4.json`` (``lambda``: the gain)."""
        return {"alpha": self.alpha, "v": self.v, "lambda": self.gain, "start": self.start}


@dataclass
class Inhomogeneous4c:
    """Panel (c): start, goal, speed and goal tolerance, gain λ, and the gains of the λ sweep."""

    start: list[float] = field(default_factory=lambda: [-0.85, -0.85])
    goal: list[float] = field(default_factory=lambda: [0.85, 0.85])
    speed: float = 0.5
    tolerance: float = 0.05
    gain: float = 2.0
    sweep: list[float] = field(default_factory=lambda: [1.0, 2.0, 4.0, 8.0, 16.0])

    def params(self) -> dict[str, Any]:
        """The settings as saved in ``fig4.json`` (``lambda``: the gain, ``peak``: the largest rotation)."""
        return {"start": self.start, "goal": self.goal, "speed": self.speed, "lambda": self.gain, "peak": PEAK}


S = TypeVar("S", Additive4a, Multiplicative4b)  # the settings of panel (a) or (b)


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
        additive: the settings of panel (a).
        multiplicative: the settings of panel (b).
        inhomogeneous: the settings of panel (c) and its λ sweep.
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


def _simulate(config: Fig4Config, plant, task, *, gains, start, progress: bool, desc: str) -> Run:
    """One batch: plant ``b`` runs SDS with gain ``gains[b]``, every plant from ``start``."""
    q0 = _tensor(start).expand(len(gains), 2).clone()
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


def _mean(x: np.ndarray) -> Any:
    """The mean over the first axis as JSON values; None for no samples (valid JSON, unlike NaN)."""
    return x.mean(axis=0).tolist() if len(x) else None


def _nan(x: float | None) -> float:
    return math.nan if x is None else x


def _pair(w: list[float] | None) -> list[float]:
    return [math.nan, math.nan] if w is None else w


@dataclass
class TrackingSummary:
    """What panel (a) or (b) shows, measured on its two runs (None: nothing to measure).

    Attributes:
        uncompensated_heading_deg: the uncompensated plant's mean heading in the interior.
        compensated_initial_heading_deg: the compensated plant's first heading.
        compensated_settled_heading_deg: its mean heading over the settled periods.
        settled_samples: how many periods count as settled.
        w_settled: the mean compensation signal ``w`` over the settled periods.
        w_ideal: the limit of ``w`` Proposition 2 predicts.
        w_relative_error: ``‖w_settled − w_ideal‖ / ‖w_ideal‖`` (None also where ``w_ideal = 0``).
        uncompensated_status: how the uncompensated run ended.
        compensated_status: how the compensated run ended.
    """

    uncompensated_heading_deg: float | None
    compensated_initial_heading_deg: float
    compensated_settled_heading_deg: float | None
    settled_samples: int
    w_settled: list[float] | None
    w_ideal: list[float]
    w_relative_error: float | None
    uncompensated_status: Status
    compensated_status: Status

    @classmethod
    def measure(cls, uncompensated: Run, compensated: Run, *, gain: float, w_ideal: np.ndarray) -> TrackingSummary:
        """Measure a panel's runs.

        Args:
            uncompensated: the run without compensation.
            compensated: the run with SDS at gain ``gain``.
            gain: the compensated run's λ (it has settled after ``3/λ`` seconds).
            w_ideal: the predicted limit of ``w``.
        """
        inside = np.abs(uncompensated.q[:-1, 0].numpy()).max(axis=1) <= INTERIOR
        mask = settled(compensated, gain)
        w = _mean(compensated.w[:-1, 0].numpy()[mask])
        scale = np.linalg.norm(w_ideal)
        return cls(
            uncompensated_heading_deg=_mean(heading(uncompensated)[inside]),
            compensated_initial_heading_deg=float(heading(compensated)[0]),
            compensated_settled_heading_deg=_mean(heading(compensated)[mask]),
            settled_samples=int(mask.sum()),
            w_settled=w,
            w_ideal=w_ideal.tolist(),
            w_relative_error=None if w is None or scale == 0 else float(np.linalg.norm(w - w_ideal) / scale),
            uncompensated_status=uncompensated.status[0],
            compensated_status=compensated.status[0],
        )

    def to_dict(self) -> dict[str, Any]:
        """As saved in ``fig4.json``: the fields, the two statuses as ``status: {run: status}``."""
        out = asdict(self)
        out["status"] = {"uncompensated": out.pop("uncompensated_status"), "compensated": out.pop("compensated_status")}
        return out


@dataclass
class TrackingPanel(Generic[S]):
    """Panel (a) or (b): the plant tracking a constant speed field without and with compensation.

    Attributes:
        settings: the panel's settings.
        uncompensated: the run with ``λ = 0``.
        compensated: the run with the panel's gain.
        summary: what the two runs show.
    """

    settings: S
    uncompensated: Run
    compensated: Run
    summary: TrackingSummary

    def to_dict(self) -> dict[str, Any]:
        """``{"params", "summary", "runs"}``, as saved in ``fig4.json``."""
        runs = {"uncompensated": self.uncompensated.to_dict(), "compensated": self.compensated.to_dict()}
        return {"params": self.settings.params(), "summary": self.summary.to_dict(), "runs": runs}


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


@dataclass
class ReachSummary:
    """How a run of panel (c) went.

    Attributes:
        status: how it ended.
        final_distance: its last distance to the goal.
        time: when it ended, s.
        max_left_deviation: its largest distance on the left of the straight start → goal line.
        overcompensation: its largest distance on the right after that (:func:`overcompensation`).
    """

    status: Status
    final_distance: float
    time: float
    max_left_deviation: float
    overcompensation: float

    @classmethod
    def measure(cls, run: Run, start: Sequence[float], goal: Sequence[float]) -> ReachSummary:
        """Measure one plant's run.

        Args:
            run: the run.
            start: the start position.
            goal: the goal position.
        """
        dev = deviation(run, start, goal)
        return cls(
            status=run.status[0],
            final_distance=float(np.linalg.norm(run.q[-1, 0].numpy() - np.asarray(goal))),
            time=float(run.t[-1]),
            max_left_deviation=float(dev.max()),
            overcompensation=overcompensation(run, start, goal),
        )

    def to_dict(self) -> dict[str, Any]:
        """The fields, as saved in ``fig4.json``."""
        return asdict(self)


@dataclass
class ReachRun:
    """One run of panel (c).

    Attributes:
        gain: its λ (0: uncompensated).
        run: the samples.
        summary: how it went.
    """

    gain: float
    run: Run
    summary: ReachSummary


@dataclass
class ReachPanel:
    """Panel (c): reaching the goal across the inhomogeneous perturbation, and the λ sweep.

    Attributes:
        settings: the panel's settings.
        unperturbed: the plant without perturbation, with SDS.
        uncompensated: the perturbed plant without compensation.
        compensated: the perturbed plant with SDS at the panel's gain.
        sweep: the perturbed plant with SDS at each gain of ``settings.sweep``.
    """

    settings: Inhomogeneous4c
    unperturbed: ReachRun
    uncompensated: ReachRun
    compensated: ReachRun
    sweep: list[ReachRun]

    def named(self) -> dict[str, ReachRun]:
        """The three runs of the panel's picture, by name."""
        return {"unperturbed": self.unperturbed, "uncompensated": self.uncompensated, "compensated": self.compensated}

    def to_dict(self) -> dict[str, Any]:
        """``{"params", "summary", "lambda_sweep", "runs"}``, as saved in ``fig4.json``."""
        named = self.named()
        return {
            "params": self.settings.params(),
            "summary": {name: r.summary.to_dict() for name, r in named.items()},
            "lambda_sweep": [
                {"lambda": r.gain, "run": r.run.to_dict(), "summary": r.summary.to_dict()} for r in self.sweep
            ],
            "runs": {name: r.run.to_dict() for name, r in named.items()},
        }


@dataclass
class Fig4Result(Result):
    """The three panels of Fig. 4 (see :class:`sensorimotor.experiments.Result`).

    Attributes:
        config: the settings it ran with.
        additive: panel (a).
        multiplicative: panel (b).
        inhomogeneous: panel (c) and its λ sweep.
    """

    name: ClassVar[str] = "fig4"
    config: Fig4Config
    additive: TrackingPanel[Additive4a]
    multiplicative: TrackingPanel[Multiplicative4b]
    inhomogeneous: ReachPanel

    def to_dict(self) -> dict[str, Any]:
        """``fig4.json``: each panel's params, summary and runs, and the configuration."""
        return {
            "additive": self.additive.to_dict(),
            "multiplicative": self.multiplicative.to_dict(),
            "inhomogeneous": self.inhomogeneous.to_dict(),
            "config": asdict(self.config),
        }

    def summary(self) -> dict[str, Any]:
        """Each panel's summary (panel (c): of its three named runs)."""
        return {
            "additive": self.additive.summary.to_dict(),
            "multiplicative": self.multiplicative.summary.to_dict(),
            "inhomogeneous": {name: r.summary.to_dict() for name, r in self.inhomogeneous.named().items()},
        }

    def figures(self) -> dict[str, Figure]:
        """``fig4.png`` (:func:`plot_fig4`) and ``fig4_lambda.png`` (:func:`plot_lambda_sweep`)."""
        return {"fig4.png": plot_fig4(self), "fig4_lambda.png": plot_lambda_sweep(self)}

    def table(self) -> str:
        """What the panels show, measured against the ideal (``nan``: nothing settled in the interior)."""
        return _table(self)


def _tracking(
    config: Fig4Config, settings: S, plant, *, w_ideal: np.ndarray, progress: bool, desc: str
) -> TrackingPanel[S]:
    """Panel (a) or (b): one batch of the plant without and with compensation."""
    gains = [0.0, settings.gain]
    run = _simulate(
        config, plant, Task.track(settings.v), gains=gains, start=settings.start, progress=progress, desc=desc
    )
    un, co = run[0], run[1]
    return TrackingPanel(settings, un, co, TrackingSummary.measure(un, co, gain=settings.gain, w_ideal=w_ideal))


def _reaching(config: Fig4Config, progress: bool) -> ReachPanel:
    """Panel (c): one batch of the unperturbed, uncompensated, compensated and λ-sweep runs."""
    c = config.inhomogeneous
    peaks = [0.0, PEAK, PEAK] + [PEAK] * len(c.sweep)
    gains = [c.gain, 0.0, c.gain] + list(c.sweep)
    plant = PointPlant(RadialRotation(_tensor(peaks)))
    task = Task.reach(c.goal, c.speed, c.tolerance)
    run = _simulate(config, plant, task, gains=gains, start=c.start, progress=progress, desc="4c")
    reach = [ReachRun(g, run[i], ReachSummary.measure(run[i], c.start, c.goal)) for i, g in enumerate(gains)]
    return ReachPanel(c, reach[0], reach[1], reach[2], sweep=reach[3:])


def run_fig4(config: Fig4Config, *, progress: bool = False) -> Fig4Result:
    """Run the three panels, each as one batch of plants.

    Args:
        config: the settings.
        progress: show a progress bar per panel.
    """
    a, m = config.additive, config.multiplicative
    plant = PointPlant(Additive(_tensor(a.b)))
    additive = _tracking(config, a, plant, w_ideal=-np.asarray(a.b), progress=progress, desc="4a")
    v = _tensor([m.v])
    ideal = (rotate(v, -m.alpha) - v)[0].numpy()  # (F(α)⁻¹ − E) v
    plant = PointPlant(Rotation(m.alpha))
    multiplicative = _tracking(config, m, plant, w_ideal=ideal, progress=progress, desc="4b")
    return Fig4Result(config, additive, multiplicative, _reaching(config, progress))


# --------------------------------------------------------------------------------- pictures
def _grid(ax, size: int = 20) -> None:
    ax.set(xlim=(0, size), ylim=(0, size), aspect="equal", xticks=range(0, size + 1, 5), yticks=range(0, size + 1, 5))
    ax.set_xticks(range(size + 1), minor=True)
    ax.set_yticks(range(size + 1), minor=True)
    ax.grid(which="minor", color="0.92", lw=0.5)
    ax.grid(which="major", color="0.85", lw=0.6)
    ax.add_patch(__import__("matplotlib.patches", fromlist=["Rectangle"]).Rectangle(
        (4, 4), size - 8, size - 8, fill=False, ls=":", lw=0.8, ec="0.6"))  # fmt: skip


def _trajectory(ax, run: Run, *, marker: str, label: str, color: str, every: int = 4) -> None:
    g = run.grid(20)[:, 0].numpy()
    ax.plot(g[:, 0], g[:, 1], color=color, lw=0.8, marker=marker, ms=4, markevery=every, mfc="none", label=label)


def _features(ax_f, panel: TrackingPanel[Additive4a]) -> None:
    """Panel (a′): the compensated run's |heading| and ‖w‖ against time."""
    co, b = panel.compensated, float(np.linalg.norm(panel.settings.b))
    t = co.t[:-1].numpy()
    ax_f.plot(t, np.abs(heading(co)), "k--", lw=1, label="|angle to the horizontal| (left axis)")
    ax_f2 = ax_f.twinx()
    ax_f2.plot(co.t.numpy(), co.w[:, 0].norm(dim=1).numpy(), "k-", lw=1.2, label="‖w‖ (right axis)")
    ax_f2.axhline(b, color="tab:green", ls=":", label="‖b‖ (right axis; ideal: w → −b)")
    ax_f.set(xlabel="time (s)", ylabel="|angle to the horizontal| (deg)", title="(a′) features of compensation in (a)")
    ax_f2.set_ylabel("‖w‖ (state units/s)")
    ax_f2.set_ylim(0, 1.6 * b)
    lines = ax_f.get_legend_handles_labels(), ax_f2.get_legend_handles_labels()
    ax_f.legend(lines[0][0] + lines[1][0], lines[0][1] + lines[1][1], fontsize=8, loc="center right")


def _inhomogeneous(ax_c, panel: ReachPanel) -> None:
    """Panel (c): the three named runs on the grid, the straight path and the goal."""
    _grid(ax_c)
    ax_c.set(xlabel="x (retina grid units)", ylabel="y (retina grid units)")
    theta = np.linspace(0, 2 * np.pi, 200)
    ax_c.plot(10 + 10 * np.cos(theta), 10 + 10 * np.sin(theta), color="0.6", lw=0.8, ls="--")
    pc = panel.settings
    s, g = (np.asarray(x) * 10 + 10 for x in (pc.start, pc.goal))
    ax_c.plot(*zip(s, g), color="0.5", lw=0.8, ls=":")
    _trajectory(ax_c, panel.unperturbed.run, marker="D", label="unperturbed", color="tab:green")
    _trajectory(ax_c, panel.uncompensated.run, marker="+", label="without compensation", color="tab:red")
    _trajectory(ax_c, panel.compensated.run, marker="s", label="with compensation", color="tab:blue")
    ax_c.plot(*g, "k*", ms=10, label="goal")
    ax_c.set_title(f"(c) inhomogeneous α(q) = π/2 (1 − ‖q‖)₊, λ = {pc.gain:g}", fontsize=10)
    ax_c.legend(loc="lower right", fontsize=8)


def plot_fig4(result: Fig4Result) -> Figure:
    """The four panels of Fig. 4 (grid units 0…20).

    Args:
        result: the runs.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 10.5), layout="constrained")
    axes = fig.subplots(2, 2)
    (ax_a, ax_f), (ax_b, ax_c) = axes
    pa, pm = result.additive.settings, result.multiplicative.settings
    panels: tuple[tuple[Any, TrackingPanel[Any], str], ...] = (
        (ax_a, result.additive, f"(a) additive: b = {tuple(pa.b)}, v = {tuple(pa.v)}, λ = {pa.gain:g}"),
        (ax_b, result.multiplicative, f"(b) multiplicative: α = {math.degrees(pm.alpha):.0f}°, λ = {pm.gain:g}"),
    )
    for ax, panel, title in panels:
        _grid(ax)
        ax.set(xlabel="x (retina grid units)", ylabel="y (retina grid units)")
        _trajectory(ax, panel.uncompensated, marker="+", label="without compensation", color="tab:red")
        _trajectory(ax, panel.compensated, marker="D", label="with compensation", color="tab:blue")
        ax.set_title(title, fontsize=10)
        ax.legend(loc="lower right", fontsize=8)
    _features(ax_f, result.additive)
    _inhomogeneous(ax_c, result.inhomogeneous)
    fig.suptitle(
        f"Fig. 4 of Szepesvári & Lőrincz (1997), reproduced — model: {result.config.model},"
        f" T = {result.config.period} s"
    )
    return fig


def plot_lambda_sweep(result: Fig4Result) -> Figure:
    """Deviation from the straight path along the way, one curve per λ, and over-compensation vs λ.

    Args:
        result: the runs.
    """
    from matplotlib.figure import Figure

    panel = result.inhomogeneous
    start, goal = np.asarray(panel.settings.start), np.asarray(panel.settings.goal)
    fig = Figure(figsize=(11, 4.2), layout="constrained")
    (ax, ax2) = fig.subplots(1, 2)
    d = (goal - start) / np.linalg.norm(goal - start)
    for entry in panel.sweep:
        along = (entry.run.q[:, 0].numpy() - start) @ d
        ax.plot(along, deviation(entry.run, start, goal), lw=1.2, label=f"λ = {entry.gain:g}")
    un = panel.uncompensated.run
    ax.plot((un.q[:, 0].numpy() - start) @ d, deviation(un, start, goal), "k:", lw=1, label="uncompensated")
    ax.axhline(0, color="0.5", lw=0.6)
    ax.set(xlabel="distance along the straight path (state units)", ylabel="deviation (state units, +: left)",
           title="(c) the deviation changes sign as the perturbation fades")  # fmt: skip
    ax.legend(fontsize=8)
    lam = [e.gain for e in panel.sweep]
    over = [e.summary.overcompensation for e in panel.sweep]
    left = [e.summary.max_left_deviation for e in panel.sweep]
    ax2.loglog(lam, over, "o-", label="over-compensation (right of the path)")
    ax2.loglog(lam, left, "s-", label="largest deviation (left of the path)")
    ax2.loglog(lam, left[0] * lam[0] / np.asarray(lam), "k--", lw=0.8, label="∝ 1/λ")
    ax2.set(xlabel="λ (1/s)", ylabel="distance (state units)", title="both shrink as λ grows")
    ax2.legend(fontsize=8)
    return fig


def _table(result: Fig4Result) -> str:
    """A short text table of what the panels show (``nan``: nothing settled in the interior)."""
    a, m = result.additive.summary, result.multiplicative.summary
    pa, wa, wm = result.additive.settings, _pair(a.w_settled), _pair(m.w_settled)
    rows = [
        "panel            quantity                              measured         ideal",
        f"(a) additive     uncompensated heading (deg)           {_nan(a.uncompensated_heading_deg):8.2f}"
        f"   {math.degrees(math.atan2(np.linalg.norm(pa.b), np.linalg.norm(pa.v))):8.2f}",
        f"                 compensated: initial / settled (deg)  {a.compensated_initial_heading_deg:6.2f} /"
        f" {_nan(a.compensated_settled_heading_deg):5.2f}       0.00",
        f"                 ‖w‖ settled vs ‖b‖                    {np.linalg.norm(wa):8.3f}"
        f"   {np.linalg.norm(pa.b):8.3f}",
        f"                 w settled (rel. error to −b)          ({wa[0]:+.3f}, {wa[1]:+.3f})"
        f"  {100 * _nan(a.w_relative_error):.1f}%",
        f"                 uncompensated plant: {a.uncompensated_status}",
        f"(b) multiplic.   uncompensated heading (deg)           {_nan(m.uncompensated_heading_deg):8.2f}"
        f"   {math.degrees(result.multiplicative.settings.alpha):8.2f}",
        f"                 compensated: initial / settled (deg)  {m.compensated_initial_heading_deg:6.2f} /"
        f" {_nan(m.compensated_settled_heading_deg):5.2f}       0.00",
        f"                 w settled vs (F⁻¹ − E) v              ({wm[0]:+.3f}, {wm[1]:+.3f})"
        f"  ({m.w_ideal[0]:+.3f}, {m.w_ideal[1]:+.3f})  {100 * _nan(m.w_relative_error):.1f}%",
        "(c) inhomog.     run               status         final dist.  left dev.  over-comp.",
    ]
    inh = result.inhomogeneous
    entries = list(inh.named().items()) + [(f"λ = {e.gain:g}", e) for e in inh.sweep]
    for name, entry in entries:
        s = entry.summary
        rows.append(
            f"                 {name:17s} {s.status:14s} {s.final_distance:9.3f}  {s.max_left_deviation:9.3f}"
            f"  {s.overcompensation:9.3f}"
        )
    return "\n".join(rows)
