"""Random joint-space goals on a mechanical plant (a MuJoCo model): SDS beside computed torque.

Each problem starts at rest at a random configuration and asks for another, both drawn uniformly
``margin`` inside every joint's range. The field is the second-order one of chapter §3.2 with the speed
capped, ``s(θ) = (θ_d − θ) min(Λ_p, v / ‖θ_d − θ‖)``, ``a = Λ_a (s − θ̇)``; a run succeeds when
``‖(θ − θ_d, θ̇)‖`` falls below the tolerance within the duration. The controllers:

* ``sds_exact`` — SDS with differencing (the chapter's Theorem 2.4) around the plant's own simplified inverse
  ``φ₀(θ, θ̈) = M(θ) θ̈ + G(θ)`` (``mj_inverse`` at zero speed);
* ``sds_wrong`` — the same around the wrong model's ``φ̂₀``;
* ``sds_map`` — the same around the PDA map learnt by babbling (:class:`~sensorimotor.models.JointMapModel`,
  ``pda train --plant …``), when one is given;
* ``computed_torque_wrong`` — computed torque with the wrong model's full inverse dynamics
  (inertia, Coriolis, gravity, damping), ``u = M̂ a + V̂(θ, θ̇) + D̂ θ̇``, the usual baseline.

The wrong model is :meth:`~sensorimotor.plants.MujocoPlant.perturbed` with ``mass_scale`` (every
body's mass and inertia) and ``armature_scale`` (the rotor inertias, which dominate the joint
inertia of geared robots such as Gymnasium's Reacher).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import Tensor
from tqdm import tqdm

from pda import PDAController, Status
from sensorimotor.loop import simulate
from sensorimotor.models import AnalyticModel, InverseModel, JointMapModel
from sensorimotor.plants import MujocoPlant
from sensorimotor.sds import SDS, computed_torque
from sensorimotor.tasks import Task

if TYPE_CHECKING:
    from matplotlib.figure import Figure

CONTROLLERS = ("sds_exact", "sds_wrong", "sds_map", "computed_torque_wrong")
LABELS = {
    "sds_exact": "SDS, exact model",
    "sds_wrong": "SDS, wrong model",
    "sds_map": "SDS, learnt PDA map",
    "computed_torque_wrong": "computed torque, wrong model",
}


@dataclass(frozen=True)
class GoalsConfig:
    """Settings of the random joint goals (saved with the results).

    Attributes:
        problems: how many start/goal pairs.
        seed: of the draws.
        mass_scale: the wrong model's masses and body inertias relative to the plant's.
        armature_scale: the wrong model's rotor inertias relative to the plant's.
        speed: ``v``, the field's joint-space speed cap, rad/s.
        position_gain: ``Λ_p``, 1/s.
        acceleration_gain: ``Λ_a``, 1/s.
        gain: ``λ`` of SDS's integrator, 1/s.
        differencing: ``Λ_f`` of SDS's differencing feedforward.
        period: control period ``T``, s (None: two model timesteps).
        duration: the longest run, s.
        tolerance: success when ``‖(θ − θ_d, θ̇)‖`` falls below it.
        margin: starts and goals lie this far inside every joint's range (rad or m).
    """

    problems: int = 100
    seed: int = 0
    mass_scale: float = 0.8
    armature_scale: float = 0.8
    speed: float = 4.0
    position_gain: float = 4.0
    acceleration_gain: float = 16.0
    gain: float = 20.0
    differencing: float = 0.3
    period: float | None = None
    duration: float = 4.0
    tolerance: float = 0.05
    margin: float = 0.2

    def __post_init__(self):
        if not (isinstance(self.problems, int) and self.problems >= 1):
            raise ValueError(f"problems must be a positive integer, got {self.problems}")
        for name in ("mass_scale", "armature_scale", "speed", "position_gain", "acceleration_gain", "duration",
                     "tolerance"):  # fmt: skip
            value = getattr(self, name)
            if not (isinstance(value, int | float) and 0 < value < math.inf):
                raise ValueError(f"{name} must be positive and finite, got {value}")
        for name in ("gain", "differencing", "margin"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and 0 <= value < math.inf):
                raise ValueError(f"{name} must be finite and >= 0, got {value}")
        if self.period is not None and not 0 < self.period < math.inf:
            raise ValueError(f"period must be positive (or None: two model timesteps), got {self.period}")


def goal_pairs(plant: MujocoPlant, config: GoalsConfig) -> tuple[Tensor, Tensor]:
    """``(starts, goals)``, each ``(P, n)``: uniform ``margin`` inside every joint's range, from
    a generator seeded with ``config.seed``."""
    n = plant.state_dim // 2
    low, high = plant.low[:n] + config.margin, plant.high[:n] - config.margin
    if bool((low >= high).any()):
        raise ValueError(f"margin {config.margin:g} leaves no room inside the joint ranges {plant.low[:n].tolist()} "
                         f"to {plant.high[:n].tolist()}")  # fmt: skip
    g = torch.Generator().manual_seed(config.seed)
    draw = torch.rand(2, config.problems, n, generator=g, dtype=torch.float64)
    points = low + (high - low) * draw
    return points[0], points[1]


def capped_field(goal: Tensor, config: GoalsConfig):
    """``s(θ) = (θ_d − θ) min(Λ_p, v / ‖θ_d − θ‖)`` towards ``goal (n,)``: proportional near the
    goal, at most ``v`` rad/s far from it."""

    def s(theta: Tensor) -> Tensor:
        d = goal.to(theta) - theta
        scale = (config.speed / d.norm(dim=1, keepdim=True).clamp_min(1e-12)).clamp(max=config.position_gain)
        return d * scale

    return s


def controllers(plant: MujocoPlant, config: GoalsConfig, net: PDAController | None = None) -> dict[str, SDS]:
    """The controllers of the module docstring around ``plant``'s exact and wrong models and ``net``."""
    wrong = plant.perturbed(mass_scale=config.mass_scale, armature_scale=config.armature_scale)
    models: dict[str, InverseModel] = {
        "sds_exact": AnalyticModel(plant, simplified=True),
        "sds_wrong": AnalyticModel(wrong, simplified=True),
    }
    if net is not None:
        n = plant.state_dim // 2
        if net.dim != n or net.control.commands.shape[1] != plant.control_dim:
            raise ValueError(
                f"the map senses {net.dim} joints and drives {net.control.commands.shape[1]} controls; the plant has "
                f"{n} joints and {plant.control_dim} controls (train one with pda train --plant …)"
            )
        models["sds_map"] = JointMapModel(net)
    out = {name: SDS(model, gain=config.gain, differencing=config.differencing) for name, model in models.items()}
    out["computed_torque_wrong"] = computed_torque(AnalyticModel(wrong))
    return out


@dataclass
class GoalRuns:
    """Outcome of every problem under every controller.

    Attributes:
        plant: the plant's name.
        config: the settings.
        starts, goals: ``(P, n)`` the problems.
        status: controller → ``P`` statuses (:class:`pda.Status`, ``REACHED`` on success).
        time: controller → ``(P,)`` the time each run ended, s.
        peak: controller → ``(P,)`` the largest control magnitude of each run.
    """

    plant: str
    config: GoalsConfig
    starts: np.ndarray
    goals: np.ndarray
    status: dict[str, list[Status]] = field(default_factory=dict)
    time: dict[str, np.ndarray] = field(default_factory=dict)
    peak: dict[str, np.ndarray] = field(default_factory=dict)

    def reached(self, name: str) -> np.ndarray:
        """``(P,)`` True where controller ``name`` reached the goal."""
        return np.array([s == Status.REACHED for s in self.status[name]])

    def rows(self) -> list[dict]:
        """One summary per controller: success rate, mean and median time to reach (successes only),
        and how the other runs ended."""
        out = []
        for name in self.status:
            ok = self.reached(name)
            times = self.time[name][ok]
            others: dict[str, int] = {}
            for s in self.status[name]:
                if s != Status.REACHED:
                    others[s] = others.get(s, 0) + 1
            out.append({
                "controller": name,
                "reached": float(ok.mean()),
                "mean_time": float(times.mean()) if len(times) else None,
                "median_time": float(np.median(times)) if len(times) else None,
                "peak_control": float(self.peak[name].max()),
                "other_endings": others,
            })  # fmt: skip
        return out

    def table(self) -> str:
        """The summary as a text table."""
        head = f"{'controller':30s} {'reached':>8s} {'mean time, s':>12s} {'median, s':>9s}  other endings"
        lines = [f"{self.plant}: {len(self.goals)} random joint goals from random starts at rest", head]
        for r in self.rows():
            mean = "—" if r["mean_time"] is None else f"{r['mean_time']:.2f}"
            median = "—" if r["median_time"] is None else f"{r['median_time']:.2f}"
            other = ", ".join(f"{k}: {v}" for k, v in r["other_endings"].items()) or "none"
            lines.append(f"{LABELS[r['controller']]:30s} {100 * r['reached']:7.0f}% {mean:>12s} {median:>9s}  {other}")
        c = self.config
        lines.append(f"wrong model: masses × {c.mass_scale:g}, rotor inertias × {c.armature_scale:g}")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """JSON-ready: the settings, the summary and every run."""
        return {
            "plant": self.plant,
            "config": asdict(self.config),
            "summary": self.rows(),
            "starts": self.starts.tolist(),
            "goals": self.goals.tolist(),
            "runs": {
                name: {
                    "status": self.status[name],
                    "time": self.time[name].tolist(),
                    "peak_control": self.peak[name].tolist(),
                }
                for name in self.status
            },  # fmt: skip
        }

    def figure(self) -> Figure:
        """The share of goals reached by time ``t``, per controller."""
        from matplotlib.figure import Figure

        fig = Figure(figsize=(7, 4.5), layout="constrained")
        ax = fig.subplots()
        horizon = self.config.duration
        styles = {"sds_exact": "-", "sds_wrong": "-", "sds_map": "--", "computed_torque_wrong": "-"}
        for name in self.status:
            times = np.sort(self.time[name][self.reached(name)])
            share = np.arange(1, len(times) + 1) / len(self.goals)
            ax.step(np.r_[0.0, times, horizon], np.r_[0.0, share, share[-1] if len(share) else 0.0], where="post",
                    ls=styles[name], lw=2.2 if name == "sds_exact" else 1.5,
                    label=f"{LABELS[name]} ({100 * len(times) / len(self.goals):.0f}%)")  # fmt: skip
        ax.set(xlabel="time (s)", ylabel="share of goals reached (fraction)", xlim=(0, horizon), ylim=(0, 1.02),
               title=f"{self.plant}: {len(self.goals)} random joint goals")  # fmt: skip
        ax.legend(loc="lower right", fontsize=8)
        return fig


def run_goals(
    plant: MujocoPlant, config: GoalsConfig | None = None, *, net: PDAController | None = None, progress: bool = False
) -> GoalRuns:
    """Every problem of ``config`` under every controller (``sds_map`` only with ``net``)."""
    config = config or GoalsConfig()
    period = config.period or 2 * float(plant.model.opt.timestep)
    substeps = max(1, round(period / float(plant.model.opt.timestep)))
    starts, goals = goal_pairs(plant, config)
    sds = controllers(plant, config, net)
    result = GoalRuns(plant.name, config, starts.numpy(), goals.numpy())
    ends: dict[str, list[float]] = {name: [] for name in sds}
    statuses: dict[str, list[Status]] = {name: [] for name in sds}
    peaks: dict[str, list[float]] = {name: [] for name in sds}
    bar = tqdm(total=config.problems * len(sds), desc="joint goals", unit="run", disable=not progress)
    for start, goal in zip(starts, goals):
        task = Task.reach(goal, tolerance=config.tolerance, acceleration_gain=config.acceleration_gain,
                          field=capped_field(goal, config))  # fmt: skip
        q0 = torch.cat([start, torch.zeros_like(start)])[None]
        for name, controller in sds.items():
            run = simulate(plant, controller, task, q0, duration=config.duration, period=period, substeps=substeps)
            statuses[name].append(run.status[0])
            ends[name].append(float(run.end[0]))
            peaks[name].append(float(run.u[: int(run.length[0]), 0].abs().max()))
            bar.update()
    bar.close()
    result.status = statuses
    result.time = {name: np.array(v) for name, v in ends.items()}
    result.peak = {name: np.array(v) for name, v in peaks.items()}
    return result
