"""Comparing two controllers on one plant, each tuned over a grid of gains (the 1997 paper §6.1's
question, SDS against a linear feedback controller).

Every plant of a batch is measured against the task's set points and an ideal response: its RMS
distance ``‖q(t) − q_ideal(t)‖`` from that response, its mean distance ``‖q(t) − g(t)‖`` to the set
point in force, the time each step takes to settle within a band and the error at each phase's end.
:func:`compare` picks, from an SDS grid and a PID grid, the run of each that is closest to the ideal
response and the one closest to the set points, leaving out runs that left the state space.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import asdict, dataclass
from typing import Any, ClassVar

import numpy as np
import torch
from torch import Tensor

from sensorimotor.loop import Run
from sensorimotor.tasks import Reach, Schedule


@dataclass
class GainGrid:
    """The gains each controller is tuned over.

    Attributes:
        sds: SDS's ``λ`` (1/s), each > 0.
        fields: further field gains ``Λ`` (1/s) SDS may use to come close to the set points
            (besides the task's own; the ideal response is the task's).
        kp: the PID's ``k_p``.
        ki: its ``k_i`` (0: PD).
        kd: its ``k_d`` (0: PI); the grid is the product ``kp × ki × kd``.
    """

    sds: list[float]
    fields: list[float]
    kp: list[float]
    ki: list[float]
    kd: list[float]

    def __post_init__(self):
        if not all(math.isfinite(x) and x > 0 for x in self.fields):
            raise ValueError(f"the field gains must be positive and finite, got {self.fields}")
        for name in ("sds", "kp", "ki", "kd"):
            values = getattr(self, name)
            if not values or not all(math.isfinite(x) and x >= 0 for x in values):
                raise ValueError(f"the {name} grid needs finite gains >= 0, got {values}")
        if min(self.sds) <= 0:
            raise ValueError(f"SDS's gains λ must be positive, got {self.sds}")

    def pid(self) -> tuple[Tensor, Tensor, Tensor]:
        """``(k_p, k_i, k_d)``, each ``(G,)``: every combination, one per plant of a batch."""
        rows = list(itertools.product(self.kp, self.ki, self.kd))
        return tuple(torch.tensor([r[i] for r in rows], dtype=torch.float64) for i in range(3))  # type: ignore[return-value]


@dataclass(frozen=True)
class SDSGains:
    """SDS's gains on one plant of a batch.

    Attributes:
        field_gain: ``Λ`` of the task's field ``Λ (g − q)``, 1/s.
        gain: the integrator's ``λ``, 1/s (0: the feedforward alone).
    """

    field_gain: float
    gain: float

    @property
    def label(self) -> str:
        """``SDS Λ = …, λ = …``."""
        return f"SDS Λ = {self.field_gain:g}, λ = {self.gain:g}"


@dataclass(frozen=True)
class PIDGains:
    """A PID's gains on one plant of a batch (see :class:`~sensorimotor.pid.PID`).

    Attributes:
        kp: ``k_p``.
        ki: ``k_i``.
        kd: ``k_d``.
    """

    kp: float
    ki: float
    kd: float

    @property
    def label(self) -> str:
        """``PID kp = …, ki = …, kd = …``."""
        return f"PID kp = {self.kp:g}, ki = {self.ki:g}, kd = {self.kd:g}"


#: one plant's gains, SDS's or a PID's
Gains = SDSGains | PIDGains


@dataclass(frozen=True)
class GridRow:
    """One point of a tuning grid: the gains and how the run scored.

    Attributes:
        settings: the gains.
        deviation: the run's RMS ``‖q(t) − q_ideal(t)‖``.
        mean_distance: its mean ``‖q(t) − g(t)‖``.
        status: how it ended.
    """

    settings: Gains
    deviation: float
    mean_distance: float
    status: str

    def to_dict(self) -> dict[str, Any]:
        """The gains' fields, then the scores, JSON-ready."""
        scores = {"deviation": self.deviation, "mean_distance": self.mean_distance, "status": self.status}
        return {**asdict(self.settings), **scores}


@dataclass
class ControllerRun:
    """One controller on one plant, measured against the set points and the ideal response.

    Attributes:
        label: what ran.
        settings: its gains.
        status: how the run ended.
        deviation: RMS ``‖q(t) − q_ideal(t)‖`` over the samples (a tuning measure).
        mean_distance: mean ``‖q(t) − g(t)‖``, the distance to the set point in force.
        settling: per phase, the time from its start until ``‖q − g‖`` stays within the band (None: never).
        final_error: per phase, ``‖q − g‖`` at its last sample.
        t: ``(S,)`` the samples' times.
        distance: ``(S,)`` ``‖q − g‖``.
        gap: ``(S,)`` ``‖q − q_ideal‖``.
    """

    label: str
    settings: Gains
    status: str
    deviation: float
    mean_distance: float
    settling: list[float | None]
    final_error: list[float]
    t: np.ndarray
    distance: np.ndarray
    gap: np.ndarray

    @property
    def settled(self) -> bool:
        """Every phase settled and the run was not cut short (it did not leave the state space)."""
        return all(s is not None for s in self.settling) and self.status == "OUT_OF_TIME"

    def summary(self) -> dict[str, Any]:
        """The numbers, JSON-ready (without the samples)."""
        keys = ("label", "status", "deviation", "mean_distance", "settling", "final_error")
        record = {k: getattr(self, k) for k in keys}
        return {"label": record.pop("label"), "settings": asdict(self.settings), **record}


def measure_runs(
    run: Run, task: Schedule, start: list[float], ideal: np.ndarray, *, band: float, labels: list[str],
    settings: list[Gains],
) -> list[ControllerRun]:  # fmt: skip
    """Every plant of a batch ``run`` measured against the set points of ``task`` and ``ideal (S, n)``.

    Args:
        run: the batch.
        task: its set-point schedule (one :class:`~sensorimotor.tasks.Reach` per phase).
        start: the initial state, the reference for the first step's size.
        ideal: the ideal response at the samples.
        band: the settling band, a fraction of each step.
        labels: what each plant ran.
        settings: each plant's gains.
    """
    t, q = run.t.numpy(), run.q.numpy()  # (S,), (S, B, n)
    goals = np.array([_goal(task, float(x)) for x in t])  # (S, n)
    distance, gap = np.linalg.norm(q - goals[:, None], axis=2), np.linalg.norm(q - ideal[:, None], axis=2)
    starts = [s for s, _ in task.phases]
    points = [np.array(start), *(np.array(_goal(task, s)) for s in starts)]
    inside = [(t >= s) & (t < e) for s, e in zip(starts, [*starts[1:], math.inf])]
    out = []
    for b in range(run.batch):
        settling: list[float | None] = []
        for i, phase in enumerate(inside):
            far = distance[phase, b] > band * np.linalg.norm(points[i + 1] - points[i])
            times = t[phase]
            settling.append(
                None if far[-1] else float(times[far.nonzero()[0][-1] + 1] - starts[i]) if far.any() else 0.0
            )
        out.append(
            ControllerRun(
                label=labels[b],
                settings=settings[b],
                status=run.status[b].name,
                deviation=float(np.sqrt((gap[:, b] ** 2).mean())),
                mean_distance=float(distance[:, b].mean()),
                settling=settling,
                final_error=[float(distance[phase, b][-1]) for phase in inside],
                t=t,
                distance=distance[:, b],
                gap=gap[:, b],
            )
        )
    return out


def _goal(task: Schedule, t: float) -> list[float]:
    phase = task.at(t)
    assert isinstance(phase, Reach)  # a set-point schedule
    return phase.goal.tolist()


@dataclass
class Comparison:
    """SDS against PID on one plant.

    Each controller is tuned over its grid twice: by the RMS distance from the ideal response (SDS
    over ``λ`` with the task's field) and by the mean distance to the set points (SDS over the field
    gains ``Λ`` and ``λ``, PID over the same grid as before).

    Attributes:
        plant: the plant and its perturbation, in words.
        period: the control period, s.
        sign_properness: ``Λ = inf λ_min(D + Dᵀ)`` of the perturbation of the controls.
        ideal: the exact model's feedforward on the true plant (the response the field asks for).
        uncompensated: the wrong model's feedforward (``λ = 0``).
        sds: SDS closest to the ideal response.
        pid: the PID closest to the ideal response.
        sds_closest: SDS with the smallest mean distance to the set points.
        pid_closest: the PID with the smallest mean distance to the set points.
        sds_grid: every SDS run's gains (:class:`SDSGains`) and scores.
        pid_grid: every PID run's gains (:class:`PIDGains`) and scores.
    """

    plant: str
    period: float
    sign_properness: float
    ideal: ControllerRun
    uncompensated: ControllerRun
    sds: ControllerRun
    pid: ControllerRun
    sds_closest: ControllerRun
    pid_closest: ControllerRun
    sds_grid: list[GridRow]
    pid_grid: list[GridRow]

    #: the names of :meth:`runs`, in order
    NAMES: ClassVar[tuple[str, ...]] = ("ideal", "uncompensated", "sds", "pid", "sds_closest", "pid_closest")

    @property
    def follows_better(self) -> bool:
        """SDS follows the ideal response more closely than the PID tuned for it, and settles."""
        return self.sds.settled and self.sds.deviation < self.pid.deviation

    @property
    def regulates_better(self) -> bool:
        """SDS tuned for the set points comes closer to them on average than the PID tuned for them."""
        return self.sds_closest.mean_distance < self.pid_closest.mean_distance

    def runs(self) -> list[ControllerRun]:
        """The reported runs, in the order of :attr:`NAMES`."""
        return [getattr(self, name) for name in self.NAMES]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "plant": self.plant,
            "period": self.period,
            "sign_properness": self.sign_properness,
            "follows_better": self.follows_better,
            "regulates_better": self.regulates_better,
            **{name: r.summary() for name, r in zip(self.NAMES, self.runs())},
            "sds_grid": [r.to_dict() for r in self.sds_grid],
            "pid_grid": [r.to_dict() for r in self.pid_grid],
        }


def _grid_rows(runs: list[ControllerRun]) -> list[GridRow]:
    return [GridRow(r.settings, r.deviation, r.mean_distance, r.status) for r in runs]


def _best(runs: list[ControllerRun], key: str) -> ControllerRun:
    """The run with the smallest ``key`` among those that did not leave the state space."""
    kept = [r for r in runs if r.status == "OUT_OF_TIME" and math.isfinite(getattr(r, key))] or runs
    return min(kept, key=lambda r: getattr(r, key))


def compare(
    *, plant_name: str, sds_runs: list[tuple[float, Run]], pid_run: Run, grid: GainGrid, task: Schedule,
    start: list[float], period: float, band: float, sign: float,
) -> Comparison:  # fmt: skip
    """The comparison from SDS batches and a PID batch.

    Args:
        plant_name: the plant, in words.
        sds_runs: ``(field gain, batch)`` pairs: first the task's field, its batch the ideal, the
            uncompensated and then ``grid.sds``; then each of ``grid.fields``, its batch ``grid.sds``.
        pid_run: the PID batch over ``grid.pid()``.
        grid: the gains.
        task: the set-point task (the first batch's).
        start: the initial state.
        period: the control period.
        band: the settling band.
        sign: the perturbation's ``Λ``.
    """
    (field_gain, first), others = sds_runs[0], sds_runs[1:]
    ideal = first.q[:, 0].numpy()

    def sds(run: Run, field: float, rows: list[float]) -> list[ControllerRun]:
        settings: list[Gains] = [SDSGains(field, g) for g in rows]
        return measure_runs(run, task, start, ideal, band=band, labels=[s.label for s in settings], settings=settings)

    reference = sds(first, field_gain, [0.0, 0.0, *grid.sds])
    reference[0].label, reference[1].label = "ideal (exact model, feedforward)", "wrong model, no feedback"
    swept = reference[2:] + [r for field, run in others for r in sds(run, field, grid.sds)]
    kp, ki, kd = grid.pid()
    settings: list[Gains] = [PIDGains(float(p), float(i), float(d)) for p, i, d in zip(kp, ki, kd)]
    pid = measure_runs(pid_run, task, start, ideal, band=band, settings=settings, labels=[s.label for s in settings])
    return Comparison(
        plant=plant_name,
        period=period,
        sign_properness=sign,
        ideal=reference[0],
        uncompensated=reference[1],
        sds=_best(reference[2:], "deviation"),
        pid=_best(pid, "deviation"),
        sds_closest=_best(swept, "mean_distance"),
        pid_closest=_best(pid, "mean_distance"),
        sds_grid=_grid_rows(swept),
        pid_grid=_grid_rows(pid),
    )
