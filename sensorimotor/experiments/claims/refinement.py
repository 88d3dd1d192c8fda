"""Claim 6: the discretised map becomes exact as the grid is refined (1997 paper §5.1–5.2, chapter §4).

For retinas of ``R × R`` pixels (pixel size ``h = 2/R`` on ``[-1, 1]²``) two networks are measured:
the pre-wired (ideal) one, :meth:`pda.PDAController.prewired`, and one learnt from scratch as
``pda train`` does it (:func:`sensorimotor.training.blank_network`, :func:`~sensorimotor.training.train`,
:func:`~sensorimotor.training.calibrate`) with a budget of babbling samples proportional to the nodes
(capped: the 80 × 80 map gets fewer) and babbling moves of the same length in pixels. Readings:

* **per connection** (:func:`sensorimotor.training.quality`): the interior cosine between every command
  ``c_ab`` and the ideal ``c*_ab = Φ*(p_a, ê_ab) − Φ*(p_a, 0)`` (``ê_ab`` for ``q̇ = u``);
* **the map** over the whole state space (positions uniform in ``|q|∞ ≤ region``, directions uniform):
  the two uses SDS makes of it, the planned ``Φ(q, v)`` (interneurons preset from ``v``) and the
  experienced ``Φ(q, q̇)`` (the movement over one control period seen through the retina), against
  the exact inverse ``Φ*(q, v) = v``: ``1 − cos`` and the relative error ``‖Φ − Φ*‖ / ‖Φ*‖``;
* **Fig. 4** with the network of that size as the model (:mod:`sensorimotor.experiments.fig4`'s
  panels (a) and (c), measured by its :class:`~sensorimotor.experiments.fig4.TrackingSummary` and
  :class:`~sensorimotor.experiments.fig4.ReachSummary`): panel (a)'s settled ``w`` against ``−b`` and
  panel (c)'s deviations from the straight path; the exact model's values are the limit.

Each error is fitted against ``h`` on log–log axes (:func:`slope`: the errors above :data:`FLOOR`,
None, "not measured", with fewer than two of them).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import torch
from torch import Tensor
from tqdm import tqdm

from pda import PDAController
from sensorimotor.babbling import Babbling
from sensorimotor.experiments.claims import ClaimResult, Verdict, loglog_slope
from sensorimotor.experiments.fig4 import PEAK, Additive4a, Inhomogeneous4c, ReachSummary, TrackingSummary
from sensorimotor.loop import simulate
from sensorimotor.models import AnalyticModel, InverseModel, PDAModel
from sensorimotor.plants import Additive, Plant, PointPlant, RadialRotation
from sensorimotor.sds import SDS
from sensorimotor.tasks import Task
from sensorimotor.training import blank_network, border_mask, calibrate, cosines, ideal_commands, quality, train

if TYPE_CHECKING:
    from matplotlib.figure import Figure

KINDS = ("pre-wired", "learnt")  #: the two networks measured at every size
FLOOR = 1e-12  #: errors below this are rounding: left out of the log–log fits


@dataclass
class RefinementConfig:
    """The settings of the run (saved in ``claims.json``).

    Attributes:
        sizes: the retina sizes ``R`` (``R × R`` pixels), ascending.
        closed_loop_sizes: the sizes Fig. 4 is run at (a subset of ``sizes``). Beyond 50 × 50 the
            planner is a sparse solve per control step (about 0.1 s), so 80 × 80 is left out by default.
        samples_per_node: babbling samples per node of the learnt map (``pda train``'s 200,000 on
            20 × 20 are 500 per node).
        reduced: sizes whose learnt map gets fewer samples than that, size → samples: at 80 × 80 the
            planner is sparse and a sample costs about 0.75 ms, so the proportional 160,000 would take
            2 minutes; it gets 40,000 (6 per node, 30 s), and its map is budget-limited.
        calibration: babbling samples of the gain fit (:func:`~sensorimotor.training.calibrate`;
            ``pda train`` uses 32,768).
        duration: babbling seconds per sample at 20 × 20; ``duration · 20 / R`` at ``R``, so a move
            spans the same number of pixels at every size.
        region: the map is measured at positions ``|q|∞ ≤ region`` (1: the whole state space).
        points: how many (position, direction) pairs the map is measured at.
        speed: the speed ``‖v‖`` the map is measured at (state units/s).
        period: the control period of the experienced map and of the Fig. 4 runs (s).
        substeps: plant integration steps per period in the Fig. 4 runs.
        duration_fig4: the longest Fig. 4 run (s).
        seed: seed of the babbling and of the sampled positions.
        additive: Fig. 4 panel (a)'s settings.
        inhomogeneous: Fig. 4 panel (c)'s settings (its λ sweep is not run).
    """

    sizes: tuple[int, ...] = (10, 20, 40, 80)
    closed_loop_sizes: tuple[int, ...] = (10, 20, 40)
    samples_per_node: int = 25
    reduced: dict[int, int] = field(default_factory=lambda: {80: 40000})
    calibration: int = 8192
    duration: float = 0.2
    region: float = 1.0
    points: int = 1000
    speed: float = 0.5
    period: float = 0.02
    substeps: int = 2
    duration_fig4: float = 10.0
    seed: int = 0
    additive: Additive4a = field(default_factory=Additive4a)
    inhomogeneous: Inhomogeneous4c = field(default_factory=Inhomogeneous4c)

    def __post_init__(self):
        sizes = tuple(self.sizes)
        if len(sizes) < 2 or list(sizes) != sorted(set(sizes)) or sizes[0] < 8:
            raise ValueError(f"sizes must be at least two distinct ascending retina sizes >= 8, got {self.sizes}")
        if not set(self.closed_loop_sizes) <= set(sizes):
            raise ValueError(f"closed_loop_sizes {self.closed_loop_sizes} must be among sizes {sizes}")
        counts = [self.samples_per_node, self.calibration, self.points, *self.reduced.values()]
        if not all(isinstance(n, int) and n >= 1 for n in counts):
            raise ValueError(
                f"samples_per_node, calibration, points and the reduced sample counts must be positive integers, "
                f"got {self.samples_per_node}, {self.calibration}, {self.points}, {self.reduced}"
            )
        if not 0 < self.region <= 1:
            raise ValueError(f"region must lie in (0, 1] (|q|∞ of the measured positions), got {self.region}")
        for name in ("duration", "speed", "period", "duration_fig4"):
            if not 0 < getattr(self, name) < math.inf:
                raise ValueError(f"{name} must be positive and finite, got {getattr(self, name)}")
        self.sizes, self.closed_loop_sizes = sizes, tuple(self.closed_loop_sizes)

    def samples(self, size: int) -> int:
        """The learnt ``size × size`` map's babbling samples: ``samples_per_node · size²``, or the reduced count."""
        return self.reduced.get(size, self.samples_per_node * size * size)

    def babbling(self, size: int) -> Babbling:
        """Babbling moves of ``duration · 20 / size`` seconds: the same length in pixels at every size."""
        return Babbling(duration=self.duration * 20 / size)


@dataclass
class PathwayError:
    """One use of the map against the exact inverse over the sampled (position, direction) pairs.

    Attributes:
        one_minus_cos: ``1 −`` the mean cosine between ``Φ`` and ``Φ*``.
        relative: the mean of ``‖Φ − Φ*‖ / ‖Φ*‖``.
        relative_max: its largest value.
    """

    one_minus_cos: float
    relative: float
    relative_max: float

    @classmethod
    def measure(cls, commands: Tensor, ideal: Tensor) -> PathwayError:
        """From the map's ``commands (N, m)`` and the exact ``ideal (N, m)``."""
        c = commands.to(ideal.dtype)
        rel = (c - ideal).norm(dim=1) / ideal.norm(dim=1)
        return cls(float(1 - cosines(c, ideal).mean()), float(rel.mean()), float(rel.max()))


@dataclass
class MapError:
    """The two uses of the map (module docstring): ``planned`` ``Φ(q, v)`` and ``experienced`` ``Φ(q, q̇)``."""

    planned: PathwayError
    experienced: PathwayError


def sample_pairs(n: int, *, region: float, speed: float, generator: torch.Generator) -> tuple[Tensor, Tensor]:
    """``n`` positions uniform in ``|q|∞ ≤ region`` and velocities of length ``speed`` in uniform
    directions, ``(n, 2)`` each, float64."""
    q = region * (2 * torch.rand(n, 2, generator=generator, dtype=torch.float64) - 1)
    angle = 2 * math.pi * torch.rand(n, generator=generator, dtype=torch.float64)
    return q, speed * torch.stack([angle.cos(), angle.sin()], 1)


def map_error(net: PDAController, plant: Plant, q: Tensor, v: Tensor, period: float) -> MapError:
    """The map's two uses at positions ``q (N, 2)`` and velocities ``v (N, 2)`` against the linear
    part of ``plant``'s exact inverse, ``Φ*(q, v) − Φ*(q, 0)`` (1997 paper §5.1, the PDA map)."""
    net = net.double()
    ideal = plant.inverse(q, v) - plant.inverse(q, torch.zeros_like(v))
    planned = PathwayError.measure(net.direction_command(q, v), ideal)
    experienced = PathwayError.measure(net.displacement_command(q, v, period), ideal)
    return MapError(planned, experienced)


@dataclass
class Fig4Errors:
    """Fig. 4's readings with one model.

    Attributes:
        additive: panel (a)'s summary (``w_relative_error``: settled ``w`` against ``−b``).
        inhomogeneous: panel (c)'s compensated run.
    """

    additive: TrackingSummary
    inhomogeneous: ReachSummary

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {"additive": self.additive.to_dict(), "inhomogeneous": self.inhomogeneous.to_dict()}


def fig4_errors(model: InverseModel, config: RefinementConfig) -> Fig4Errors:
    """Panels (a) (one batch: uncompensated and compensated) and (c) (the compensated run) of Fig. 4
    with ``model`` (1997 paper §5.5, Fig. 4)."""
    a, c = config.additive, config.inhomogeneous
    run = dict(duration=config.duration_fig4, period=config.period, substeps=config.substeps)
    b = torch.tensor(a.b, dtype=torch.float64)
    start = torch.tensor([a.start, a.start], dtype=torch.float64)
    gains = torch.tensor([0.0, a.gain], dtype=torch.float64)
    tracked = simulate(PointPlant(Additive(b)), SDS(model, gains), Task.track(a.v), start, **run)  # type: ignore[arg-type]
    additive = TrackingSummary.measure(tracked[0], tracked[1], gain=a.gain, w_ideal=-b.numpy())
    reach = Task.reach(c.goal, c.speed, c.tolerance)
    start = torch.tensor([c.start], dtype=torch.float64)
    reached = simulate(PointPlant(RadialRotation(PEAK)), SDS(model, c.gain), reach, start, **run)  # type: ignore[arg-type]
    return Fig4Errors(additive, ReachSummary.measure(reached[0], c.start, c.goal))


@dataclass
class SizeResult:
    """One network at one retina size.

    Attributes:
        size: ``R``.
        kind: ``"pre-wired"`` or ``"learnt"``.
        samples: babbling samples learnt (0: pre-wired).
        seconds: the time to build (and train) it.
        gain_calibration: the learnt map's fitted overall gain ``κ`` (None: pre-wired).
        interior_cos: the mean interior cosine of the commands per connection (:func:`quality`).
        interior_cos_p5: its 5th percentile.
        map: the map's two uses against the exact inverse.
        fig4: Fig. 4's readings with this network (None: not run at this size).
    """

    size: int
    kind: str
    samples: int
    seconds: float
    gain_calibration: float | None
    interior_cos: float
    interior_cos_p5: float
    map: MapError
    fig4: Fig4Errors | None

    @property
    def pixel(self) -> float:
        """The pixel size ``h = 2 / R`` (state units)."""
        return 2 / self.size

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        out = asdict(self)
        out["fig4"] = None if self.fig4 is None else self.fig4.to_dict()
        return out


def network(size: int, kind: str, config: RefinementConfig, plant: Plant) -> tuple[PDAController, int, float | None]:
    """The ``kind`` network of ``size`` for ``plant``: pre-wired, or learnt as ``pda train`` does
    (train, then calibrate) with :meth:`RefinementConfig.samples` samples. Returns it, its samples and ``κ``."""
    if kind == "pre-wired":
        return PDAController.prewired(size), 0, None
    if kind != "learnt":
        raise ValueError(f"unknown network kind {kind!r}; choose from {', '.join(KINDS)}")
    net, how = blank_network(size), config.babbling(size)
    generator = torch.Generator().manual_seed(config.seed)
    samples = config.samples(size)
    train(net, plant, samples, generator, how=how)
    return net, samples, calibrate(net, plant, generator, how, samples=config.calibration)


def measure_size(size: int, kind: str, config: RefinementConfig) -> SizeResult:
    """Build the ``kind`` network of ``size`` and take every reading of the module docstring."""
    plant = PointPlant()
    t0 = time.perf_counter()
    net, samples, kappa = network(size, kind, config, plant)
    seconds = time.perf_counter() - t0
    interior = quality(net, ideal_commands(net, plant), border_mask(net))["interior"]
    q, v = sample_pairs(
        config.points, region=config.region, speed=config.speed, generator=torch.Generator().manual_seed(config.seed)
    )
    closed = fig4_errors(PDAModel(net.double()), config) if size in config.closed_loop_sizes else None
    return SizeResult(
        size, kind, samples, seconds, kappa, interior["cos_mean"], interior["cos_p5"],
        map_error(net, plant, q, v, config.period), closed,
    )  # fmt: skip


def slope(pixel: list[float], error: list[float]) -> float | None:
    """The log–log slope of ``error`` against ``pixel`` (:func:`~sensorimotor.experiments.claims.loglog_slope`)
    over the errors above :data:`FLOOR` (below it: rounding); None ("not measured") with fewer than two.
    1: the error falls in proportion to the pixel size."""
    e = np.asarray(error, dtype=float)
    return loglog_slope(pixel, np.where(e > FLOOR, e, math.nan))


def _decreasing(x: list[float]) -> bool:
    """Each value below the one before (values under :data:`FLOOR` count as equal to it)."""
    y = np.maximum(np.asarray(x, dtype=float), FLOOR)
    return bool(len(y) >= 2 and np.all((np.diff(y) < 0) | (y[1:] == FLOOR)))


def _nan(x: float | None) -> float:
    return math.nan if x is None else x


def _fig4(r: SizeResult) -> Fig4Errors:
    if r.fig4 is None:
        raise ValueError(f"the {r.kind} {r.size} × {r.size} map has no Fig. 4 runs")
    return r.fig4


@dataclass(frozen=True)
class Reading:
    """One error fitted against the pixel size.

    Attributes:
        name: its field in :class:`RefinementSlopes` and :class:`RefinementTrends`.
        label: what it is, for the table and the picture.
        closed_loop: a Fig. 4 reading (only the sizes in ``closed_loop_sizes`` have it).
        take: the error of one :class:`SizeResult`, given the exact model's Fig. 4 readings (the Fig. 4
            errors are the distance from the exact model's value).
    """

    name: str
    label: str
    closed_loop: bool
    take: Callable[[SizeResult, Fig4Errors], float]


#: the readings fitted against the pixel size, in the order of the table.
READINGS = (
    Reading("connection", "1 − interior cos per connection", False, lambda r, a: 1 - r.interior_cos),
    Reading("planned", "planned map Φ(q, v): relative error", False, lambda r, a: r.map.planned.relative),
    Reading("experienced", "experienced map Φ(q, q̇): relative error", False, lambda r, a: r.map.experienced.relative),
    Reading(
        "fig4a",
        "Fig. 4a: |w error − exact model's|",
        True,
        lambda r, a: abs(_nan(_fig4(r).additive.w_relative_error) - _nan(a.additive.w_relative_error)),
    ),  # fmt: skip
    Reading(
        "fig4c",
        "Fig. 4c: |largest deviation − exact model's|",
        True,
        lambda r, a: abs(_fig4(r).inhomogeneous.max_left_deviation - a.inhomogeneous.max_left_deviation),
    ),  # fmt: skip
)


@dataclass(frozen=True)
class RefinementSlopes:
    """One network kind's log–log slopes of each error against the pixel size (:func:`slope`; None: not
    measured, fewer than two sizes with an error above :data:`FLOOR`). The fields are :data:`READINGS`.

    Attributes:
        connection: ``1 −`` the interior cosine per connection.
        planned: the planned map ``Φ(q, v)``'s relative error.
        experienced: the experienced map ``Φ(q, q̇)``'s relative error.
        fig4a: Fig. 4a's ``|w error − exact model's|``.
        fig4c: Fig. 4c's ``|largest deviation − exact model's|``.
    """

    connection: float | None
    planned: float | None
    experienced: float | None
    fig4a: float | None
    fig4c: float | None


@dataclass(frozen=True)
class RefinementTrends:
    """Whether each of the pre-wired network's errors falls at every refinement (the fields are
    :data:`READINGS`; a reading with fewer than two sizes does not fall).

    Attributes:
        connection: ``1 −`` the interior cosine per connection.
        planned: the planned map ``Φ(q, v)``'s relative error.
        experienced: the experienced map ``Φ(q, q̇)``'s relative error.
        fig4a: Fig. 4a's ``|w error − exact model's|``.
        fig4c: Fig. 4c's ``|largest deviation − exact model's|``.
    """

    connection: bool
    planned: bool
    experienced: bool
    fig4a: bool
    fig4c: bool

    def failing(self) -> list[str]:
        """The readings that do not fall, by their labels."""
        return [r.label for r in READINGS if not getattr(self, r.name)]


@dataclass
class RefinementResult(ClaimResult):
    """The readings at every size for both networks, and the exact model's Fig. 4 values.

    Attributes:
        config: the settings.
        sizes: one entry per (kind, size), pre-wired first, ascending sizes.
        analytic: Fig. 4's readings with the exact inverse model (the limit).
    """

    key: ClassVar[str] = "refinement"
    statement: ClassVar[str] = (
        "the discretised PDA map approximates the inverse dynamics the better, the finer the grid: "
        "it becomes exact as the grid is refined"
    )
    source: ClassVar[str] = "000 §5.1–5.2, 002 §4"
    config: RefinementConfig
    sizes: list[SizeResult]
    analytic: Fig4Errors

    def of(self, kind: str, *, closed_loop: bool = False) -> list[SizeResult]:
        """The ``kind`` network's results, ascending sizes (``closed_loop``: those with Fig. 4 runs)."""
        return [r for r in self.sizes if r.kind == kind and (r.fig4 is not None or not closed_loop)]

    def errors(self, kind: str, reading: Reading) -> tuple[list[float], list[float]]:
        """The pixel sizes and the ``reading`` (one of :data:`READINGS`) of the ``kind`` network."""
        rows = self.of(kind, closed_loop=reading.closed_loop)
        return [r.pixel for r in rows], [float(reading.take(r, self.analytic)) for r in rows]

    def slopes(self, kind: str) -> RefinementSlopes:
        """The ``kind`` network's log–log slope of each error against the pixel size."""
        return RefinementSlopes(**{r.name: slope(*self.errors(kind, r)) for r in READINGS})

    def trends(self) -> RefinementTrends:
        """Which of the pre-wired network's errors fall at every refinement."""
        return RefinementTrends(**{r.name: _decreasing(self.errors("pre-wired", r)[1]) for r in READINGS})

    @property
    def verdict(self) -> Verdict:
        """Reproduced if every pre-wired error falls with the pixel size; partly if the planned map's
        does but not all; not if even that does not."""
        trends = self.trends()
        if not trends.failing():
            return Verdict.REPRODUCED
        if trends.planned:
            return Verdict.PARTLY
        return Verdict.NOT

    @property
    def outcome(self) -> str:
        """The planned and experienced map errors at the smallest and largest size, and the Fig. 4 trend."""
        pre, learnt = self.of("pre-wired"), self.of("learnt")
        first, last = pre[0], pre[-1]
        planned = self.slopes("pre-wired").planned
        planned_slope = "not measured" if planned is None else f"{planned:.2f}"
        failing = self.trends().failing()
        return (
            f"Pre-wired, {first.size}→{last.size} pixels: the planned map's error over |q|∞ ≤ {self.config.region:g} "
            f"falls {first.map.planned.relative:.2g} → {last.map.planned.relative:.2g} (the border strip "
            f"shrinks; log–log slope {planned_slope}), but the "
            f"experienced map Φ(q, q̇) that feeds SDS's integrator stays at {first.map.experienced.relative:.2g} → "
            f"{last.map.experienced.relative:.2g}; the learnt maps' interior cosine is {learnt[0].interior_cos:.4f} → "
            f"{learnt[-1].interior_cos:.4f}. "
            + ("Every error falls." if not failing else f"Not falling: {'; '.join(failing)}.")
        )

    def to_dict(self) -> dict[str, Any]:
        """The settings, every size's readings, the exact model's, the slopes and trends."""
        return {
            "config": asdict(self.config),
            "sizes": [r.to_dict() for r in self.sizes],
            "analytic": self.analytic.to_dict(),
            "slopes": {kind: asdict(self.slopes(kind)) for kind in KINDS},
            "falling": asdict(self.trends()),
        }

    def figures(self) -> dict[str, Figure]:
        """``refinement_errors.png``: every reading against the pixel size, both networks."""
        return {"refinement_errors.png": plot_refinement(self)}

    def table(self) -> str:
        """One row per (kind, size)."""
        rows = [
            "kind       R   samples   int.cos   planned rel  exper. rel   4a w err  4c left dev  4c overcomp",
        ]
        for r in self.sizes:
            f4 = r.fig4
            w = "       -" if f4 is None else f"{100 * _nan(f4.additive.w_relative_error):7.2f}%"
            dev = "          -" if f4 is None else f"{f4.inhomogeneous.max_left_deviation:11.4f}"
            over = "          -" if f4 is None else f"{f4.inhomogeneous.overcompensation:11.4f}"
            rows.append(
                f"{r.kind:9s} {r.size:3d} {r.samples:8d}  {r.interior_cos:8.5f}  {r.map.planned.relative:11.3g}"
                f"  {r.map.experienced.relative:10.3g}  {w}  {dev}  {over}"
            )
        a = self.analytic
        rows.append(
            f"{'exact':9s}   -        -         -            0           0  "
            f"{100 * _nan(a.additive.w_relative_error):7.2f}%"
            f"  {a.inhomogeneous.max_left_deviation:11.4f}  {a.inhomogeneous.overcompensation:11.4f}"
        )
        rows.append("log–log slope of the error against the pixel size (pre-wired / learnt; —: not measured):")
        slopes = [asdict(self.slopes(kind)) for kind in KINDS]
        for reading in READINGS:
            pair = " / ".join(
                f"{'—' if s[reading.name] is None else format(s[reading.name], '.2f'):>6s}" for s in slopes
            )
            rows.append(f"  {reading.label:46s} {pair}")
        return "\n".join(rows)


def plot_refinement(result: RefinementResult) -> Figure:
    """Left: the map's errors against the pixel size (log–log); right: Fig. 4's readings against the
    pixel size, with the exact model's values as lines."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 4.6), layout="constrained")
    left, right = fig.subplots(1, 2)
    styles = {"pre-wired": "-", "learnt": "--"}
    open_loop = [r for r in READINGS if not r.closed_loop]
    for i, reading in enumerate(open_loop):
        for kind in KINDS:
            h, e = result.errors(kind, reading)
            if max(e) <= FLOOR:  # exact to rounding (the pre-wired connections' own directions): nothing to draw
                continue
            left.loglog(
                h, np.maximum(e, FLOOR), styles[kind], marker="os^"[i], color=f"C{i}",
                label=f"{reading.label} ({kind})",
            )  # fmt: skip
    left.set(xlabel="pixel size h = 2/R (state units)", ylabel="error (dimensionless)",
             title="the map against the exact inverse Φ*(q, v) = v")  # fmt: skip
    left.legend(fontsize=7)
    for kind in KINDS:
        rows = result.of(kind, closed_loop=True)
        h = [r.pixel for r in rows]
        assert all(r.fig4 is not None for r in rows)
        w = [100 * _nan(r.fig4.additive.w_relative_error) for r in rows if r.fig4 is not None]
        dev = [r.fig4.inhomogeneous.max_left_deviation for r in rows if r.fig4 is not None]
        right.semilogx(h, w, styles[kind], marker="o", color="C0", label=f"4a: w error vs −b, % ({kind})")
        right.semilogx(h, [100 * d for d in dev], styles[kind], marker="s", color="C1",
                       label=f"4c: largest deviation, 10⁻² state units ({kind})")  # fmt: skip
    a = result.analytic
    right.axhline(100 * _nan(a.additive.w_relative_error), color="C0", ls=":", label="4a: exact model")
    right.axhline(100 * a.inhomogeneous.max_left_deviation, color="C1", ls=":", label="4c: exact model")
    right.set(xlabel="pixel size h = 2/R (state units)", ylabel="value (see legend)",
              title="Fig. 4 with the network of that size")  # fmt: skip
    right.legend(fontsize=7)
    fig.suptitle("Refining the grid: the map's errors against the pixel size")
    return fig


def reproduce(config: RefinementConfig | None = None, *, progress: bool = False) -> RefinementResult:
    """Measure both networks at every size, and Fig. 4 with the exact model (module docstring)."""
    config = config or RefinementConfig()
    jobs = [(kind, size) for kind in KINDS for size in config.sizes]
    sizes = [
        measure_size(size, kind, config)
        for kind, size in tqdm(jobs, desc="refinement", unit="map", disable=not progress, leave=False)
    ]
    return RefinementResult(config, sizes, fig4_errors(AnalyticModel(PointPlant()), config))
