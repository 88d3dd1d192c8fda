"""Claim 3: on-line adaptation while controlling, run after run, on the bioreactor and on the arm.

The chapter's Corollary 2.5 (002 §2) lets the model be adapted on-line by any mechanism, and the
1997 paper (000 §4) says how to train it: associate the **total** control (feedforward plus
compensation) with the movement it caused; then "at the end of learning the compensatory control
signal becomes small: it has to compensate only the structural approximation error". SDS's
``learning_rate`` does this every control period (:class:`sensorimotor.sds.SDS`). Here the same
task is run ``episodes`` times with the model kept between runs (``w`` starts from 0 each run), and
the compensation needed, the mean ``‖w‖`` over a run, is read off run after run:

* **bioreactor** (the chapter's set-point task, :func:`sensorimotor.experiments.bioreactor.schedule`):
  first-order SDS ``u = Φ̂(c, v) + w`` around :class:`sensorimotor.learnt_models.BasisModel`
  (Gaussian basis functions of ``c`` with a drift term), started from the wrong-``γ̂`` model (its
  inverse linearised at every centre) and learnt by the delta rule;
* **arm** (the chapter's reach, :mod:`sensorimotor.experiments.arm`): first-order SDS
  ``u = Φ(θ, a) + w`` around the joint-space PDA map (:class:`sensorimotor.models.JointMapModel`),
  learnt by motor babbling (:func:`sensorimotor.joint_space.train_joint_map`) on a lighter arm
  (masses × ``map_scale``), so that the map is both learnt and wrong, and a gravity term per node
  learnt on-line. The map holds ``M(θ) a``
  and the learnt ``G(θ)``; the friction and Coriolis torques and the map's own mass error remain,
  so ``‖w‖`` falls to them, not to 0. The first-order form is used because with the differencing
  feedforward (``u = Λ_f D + w``, Theorem 2.4) ``w`` carries the whole torque however good the model.

A run with ``learning_rate`` off is the reference: it is the same run after run.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import torch
from tqdm import tqdm

from sensorimotor.experiments.arm import ArmConfig, ideal_trajectory
from sensorimotor.experiments.bioreactor import BioreactorConfig, schedule, tracking_error
from sensorimotor.experiments.claims import ClaimResult, Verdict
from sensorimotor.joint_space import ideal_joint_commands, joint_network, train_joint_map
from sensorimotor.learnt_models import BasisModel
from sensorimotor.loop import Run, simulate
from sensorimotor.models import InverseModel, JointMapModel
from sensorimotor.plants import NOMINAL, Arm, Bioreactor, BioreactorParams
from sensorimotor.sds import SDS

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: a run's mean ‖w‖ may exceed the one before by this factor and still count as falling
SLACK = 1.02


@dataclass
class AdaptationConfig:
    """The settings (defaults: the documented run).

    Attributes:
        episodes: how many runs of the same task with learning on, the model kept between them.
        bio_rate: ``η`` of the bioreactor model's delta rule (per control period).
        bio_gain: ``λ`` of the bioreactor's SDS, 1/s.
        bio_hold: the bioreactor's control period, s.
        bio_dt: its integration step (Euler), s.
        basis_low: the lower corner of the basis functions' grid in ``c``.
        basis_high: its upper corner.
        basis_size: centres per coordinate.
        arm_rate: ``η`` of the arm's gravity term (per control period).
        map_share: the map commands' rate relative to ``arm_rate`` (0: the gravity term alone learns).
        arm_gain: ``λ`` of the arm's SDS, 1/s.
        arm_duration: the longest arm run, s (it ends at the goal).
        lattice: nodes per joint of the joint-space map (``lattice³`` in all).
        map_scale: the masses of the arm the map is learnt on, relative to the nominal arm's.
        babbling: torque pairs babbled on that arm to learn the map (0: the map is preset to that
            arm's ideal commands instead, what babbling converges to).
        seed: the seed of the babbling.
    """

    episodes: int = 6
    bio_rate: float = 0.01
    bio_gain: float = 1.0
    bio_hold: float = 0.3
    bio_dt: float = 0.02
    basis_low: list[float] = field(default_factory=lambda: [0.04, 0.76])
    basis_high: list[float] = field(default_factory=lambda: [0.22, 0.9])
    basis_size: int = 6
    arm_rate: float = 0.01
    map_share: float = 0.0
    arm_gain: float = 30.0
    arm_duration: float = 6.0
    lattice: int = 10
    map_scale: float = 0.5
    babbling: int = 10000
    seed: int = 0

    def __post_init__(self):
        if not (isinstance(self.episodes, int) and self.episodes >= 2):
            raise ValueError(f"episodes must be an integer >= 2 (a trend needs two runs), got {self.episodes}")
        for name in ("bio_rate", "arm_rate"):
            if not 0 < getattr(self, name) < 1:
                raise ValueError(f"{name} must lie in (0, 1), got {getattr(self, name)}")
        for name in ("bio_gain", "arm_gain", "arm_duration", "map_scale"):
            if not 0 < getattr(self, name) < float("inf"):
                raise ValueError(f"{name} must be positive and finite, got {getattr(self, name)}")
        if not 0 <= self.map_share < float("inf"):
            raise ValueError(f"map_share must be finite and >= 0, got {self.map_share}")
        if not (
            0 < self.bio_dt <= self.bio_hold
            and abs(self.bio_hold / self.bio_dt - round(self.bio_hold / self.bio_dt)) < 1e-9
        ):
            raise ValueError(f"the hold {self.bio_hold} must be a positive multiple of the step {self.bio_dt}")
        if not (isinstance(self.lattice, int) and self.lattice >= 4):
            raise ValueError(f"lattice must be an integer >= 4, got {self.lattice}")
        if not (isinstance(self.babbling, int) and self.babbling >= 0):
            raise ValueError(f"babbling must be an integer >= 0 (0: a preset map), got {self.babbling}")


@dataclass
class Episode:
    """One run of a series.

    Attributes:
        mean_w: the mean ``‖w‖`` over the run (control units).
        final_w: ``‖w‖`` at its last control instant.
        error: the tracking error (bioreactor: RMS ``‖v(c) − ċ‖``, 1/s; arm: ``max_t ‖θ − θ_ideal‖``, rad).
        status: how it ended.
        end: when it ended, s.
    """

    mean_w: float
    final_w: float
    error: float
    status: str
    end: float


@dataclass
class Series:
    """One plant's runs: the reference without learning and the learning runs, in order.

    Attributes:
        plant: ``"bioreactor"`` or ``"arm"``.
        reference: the run with learning off.
        episodes: the runs with learning on.
        t_first: ``(S,)`` the first learning run's times, s; ``w_first`` its ``‖w(t)‖``.
        t_last: the last learning run's times; ``w_last`` its ``‖w(t)‖``.
        t_reference: the reference run's times; ``w_reference`` its ``‖w(t)‖``.
    """

    plant: str
    reference: Episode
    episodes: list[Episode]
    t_first: np.ndarray
    w_first: np.ndarray
    t_last: np.ndarray
    w_last: np.ndarray
    t_reference: np.ndarray
    w_reference: np.ndarray

    @property
    def falling(self) -> bool:
        """Whether the mean ``‖w‖`` falls run after run (each at most ``SLACK`` times the one before)."""
        w = [e.mean_w for e in self.episodes]
        return all(b <= SLACK * a for a, b in zip(w, w[1:]))

    @property
    def ratio(self) -> float:
        """The last run's mean ``‖w‖`` over the reference's."""
        return self.episodes[-1].mean_w / self.reference.mean_w

    @property
    def bounded(self) -> bool:
        """Whether every learning run kept its tracking error within twice the reference's and ended well."""
        return all(e.error <= 2 * self.reference.error and e.status in GOOD for e in self.episodes)

    def to_dict(self) -> dict[str, Any]:
        """The reference and the runs' numbers."""
        return {
            "reference": asdict(self.reference),
            "episodes": [asdict(e) for e in self.episodes],
            "falling": self.falling,
            "ratio_last_to_reference": self.ratio,
            "bounded": self.bounded,
        }


GOOD = ("reached goal", "out of time")  # how a run may end: the arm at its goal, the bioreactor at its time


def episode(run: Run, error: float) -> Episode:
    """The numbers of a single-plant ``run`` whose tracking error is ``error``."""
    w = run.w[:-1, 0].norm(dim=1)
    return Episode(float(w.mean()), float(w[-1]), error, str(run.status[0]), float(run.end[0]))


def _series(plant: str, runs: list[Run], errors: list[float]) -> Series:
    """The reference ``runs[0]`` and the learning runs ``runs[1:]`` as a :class:`Series`."""
    eps = [episode(r, e) for r, e in zip(runs, errors)]

    def norm(r: Run) -> np.ndarray:
        return r.w[:-1, 0].norm(dim=1).numpy()

    return Series(
        plant, eps[0], eps[1:], runs[1].t[:-1].numpy(), norm(runs[1]), runs[-1].t[:-1].numpy(), norm(runs[-1]),
        runs[0].t[:-1].numpy(), norm(runs[0]),
    )  # fmt: skip


def bioreactor_model(config: AdaptationConfig) -> BasisModel:
    """The basis model started from the wrong-``γ̂`` model of the chapter's bioreactor run."""
    wrong = Bioreactor(BioreactorParams(gamma=BioreactorConfig().gamma_model))
    basis = BasisModel.grid(config.basis_low, config.basis_high, config.basis_size, 2, period=config.bio_hold)
    return basis.from_inverse(wrong.inverse)


def arm_model(config: AdaptationConfig, period: float) -> JointMapModel:
    """The joint-space map of a lighter arm, learnt by babbling on it (or preset to its ideal commands,
    ``babbling=0``), with a gravity term (zero) to learn."""
    net = joint_network(Arm(), config.lattice)
    lighter = Arm(NOMINAL.scaled(config.map_scale))
    if config.babbling:
        train_joint_map(net, lighter, config.babbling, torch.Generator().manual_seed(config.seed))
    else:
        net.control.commands.copy_(ideal_joint_commands(net, lighter))
    return JointMapModel(net, bias=True, period=period, map_share=config.map_share)


def bioreactor_runs(
    config: AdaptationConfig, model: InverseModel, *, rate: float | None, episodes: int, progress: bool = False
) -> list[Run]:
    """``episodes`` runs of the chapter's set-point task with SDS around ``model`` (kept between runs)."""
    bio = BioreactorConfig()
    q0 = torch.tensor([bio.start], dtype=torch.float64)
    controller = SDS(model, gain=config.bio_gain, learning_rate=rate)
    return [
        simulate(
            Bioreactor(),
            controller,
            schedule(bio),
            q0,
            duration=bio.phase * len(bio.setpoints),
            period=config.bio_hold,
            substeps=round(config.bio_hold / config.bio_dt),
            integrator="euler",
        )  # fmt: skip
        for _ in tqdm(range(episodes), desc="bioreactor", disable=not progress, leave=False)
    ]


def arm_runs(
    config: AdaptationConfig, model: InverseModel, *, rate: float | None, episodes: int, progress: bool = False
) -> list[Run]:
    """``episodes`` runs of the chapter's reach with first-order SDS around ``model`` (kept between runs)."""
    arm = ArmConfig()
    q0 = torch.tensor([arm.theta0 + [0.0, 0.0, 0.0]], dtype=torch.float64)
    controller = SDS(model, gain=config.arm_gain, learning_rate=rate)
    return [
        simulate(
            Arm(),
            controller,
            arm.task(),
            q0,
            duration=config.arm_duration,
            period=arm.fast,
            substeps=round(arm.fast / arm.dt),
            integrator=arm.integrator,
        )  # fmt: skip
        for _ in tqdm(range(episodes), desc="arm", disable=not progress, leave=False)
    ]


def arm_error(run: Run) -> float:
    """``max_t ‖θ(t) − θ_ideal(t)‖`` of a single-plant arm run, rad."""
    ideal = ideal_trajectory(ArmConfig(), run.t.numpy())
    return float(np.linalg.norm(run.q[:, 0, :3].numpy() - ideal, axis=1).max())


def bioreactor_error(run: Run) -> float:
    """RMS ``‖v(c) − ċ‖`` of a single-plant bioreactor run, 1/s."""
    return float(np.sqrt((tracking_error(BioreactorConfig(), run)[:, 0] ** 2).mean()))


@dataclass
class AdaptationResult(ClaimResult):
    """Claim 3's runs.

    Attributes:
        config: the settings.
        bioreactor: the bioreactor's series.
        arm: the arm's series.
    """

    key: ClassVar[str] = "adaptation"
    statement: ClassVar[str] = (
        "the inverse model may be adapted on-line by any mechanism while SDS controls (the training signal "
        "the total control with the actual movement), and the compensation then shrinks to the structural error"
    )
    source: ClassVar[str] = "002 Theorem 2.2, Corollary 2.5; 000 §4"
    config: AdaptationConfig
    bioreactor: Series
    arm: Series

    def series(self) -> list[Series]:
        """Both series."""
        return [self.bioreactor, self.arm]

    @property
    def verdict(self) -> Verdict:
        """Reproduced if on both plants ``‖w‖`` falls run after run to under half the reference's with
        the tracking error bounded; partly if it falls on one of them; otherwise not."""
        good = [s.falling and s.ratio < 0.5 and s.bounded for s in self.series()]
        if all(good):
            return Verdict.REPRODUCED
        return Verdict.PARTLY if any(good) else Verdict.NOT

    @property
    def outcome(self) -> str:
        """The mean ‖w‖ of the first and last runs against the reference, per plant."""
        parts = [
            f"{s.plant}: mean ‖w‖ {s.reference.mean_w:.3g} without learning, {s.episodes[0].mean_w:.3g} → "
            f"{s.episodes[-1].mean_w:.3g} over {len(s.episodes)} learning runs "
            f"({'falling' if s.falling else 'not monotone'}, tracking error "
            f"{'bounded' if s.bounded else 'NOT bounded'}: ≤ {max(e.error for e in s.episodes):.3g} vs "
            f"{s.reference.error:.3g})"
            for s in self.series()
        ]
        return "; ".join(parts) + f" — {self.verdict.value}."

    def to_dict(self) -> dict[str, Any]:
        """The settings and both series' numbers."""
        return {"config": asdict(self.config), **{s.plant: s.to_dict() for s in self.series()}}

    def figures(self) -> dict[str, Figure]:
        """``adaptation_episodes.png`` (:func:`plot_adaptation`)."""
        return {"adaptation_episodes.png": plot_adaptation(self)}

    def table(self) -> str:
        """Per plant and run: mean and final ‖w‖, tracking error, status."""
        rows = ["plant       run          mean ‖w‖   final ‖w‖   tracking error  status"]
        for s in self.series():
            named = [("no learning", s.reference)] + [(f"learning {i + 1}", e) for i, e in enumerate(s.episodes)]
            for name, e in named:
                rows.append(f"{s.plant:11s} {name:12s} {e.mean_w:9.4g}  {e.final_w:10.4g}  {e.error:14.4g}  {e.status}")
        return "\n".join(rows)


def reproduce(config: AdaptationConfig | None = None, *, progress: bool = False) -> AdaptationResult:
    """Run both series (module docstring)."""
    config = AdaptationConfig() if config is None else config
    n = config.episodes
    bio = bioreactor_runs(config, bioreactor_model(config), rate=None, episodes=1, progress=progress)
    bio += bioreactor_runs(config, bioreactor_model(config), rate=config.bio_rate, episodes=n, progress=progress)
    period = ArmConfig().fast
    arm = arm_runs(config, arm_model(config, period), rate=None, episodes=1, progress=progress)
    arm += arm_runs(config, arm_model(config, period), rate=config.arm_rate, episodes=n, progress=progress)
    return AdaptationResult(
        config,
        _series("bioreactor", bio, [bioreactor_error(r) for r in bio]),
        _series("arm", arm, [arm_error(r) for r in arm]),
    )


def plot_adaptation(result: AdaptationResult) -> Figure:
    """Top: the mean ‖w‖ per run (dashed: without learning) and the tracking error; bottom: ‖w(t)‖ of
    the first and last learning runs and of the reference."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 7.5), layout="constrained")
    axes = fig.subplots(2, 2)
    units = {"bioreactor": ("1/s", "RMS ‖v − ċ‖ (1/s)"), "arm": ("N m", "max ‖θ − θ_ideal‖ (rad)")}
    for j, s in enumerate(result.series()):
        unit, error_label = units[s.plant]
        ax = axes[0, j]
        k = np.arange(1, len(s.episodes) + 1)
        ax.semilogy(k, [e.mean_w for e in s.episodes], "o-", label="mean ‖w‖, learning")
        ax.axhline(s.reference.mean_w, color="k", ls="--", lw=1, label="mean ‖w‖, no learning")
        ax.set(xlabel="run (the model kept between runs)", ylabel=f"mean ‖w‖ ({unit})", title=s.plant)
        ax2 = ax.twinx()
        ax2.plot(k, [e.error for e in s.episodes], "s:", color="C3", label="tracking error (right axis)")
        ax2.axhline(s.reference.error, color="C3", lw=0.8, ls="--")
        ax2.set_ylabel(error_label)
        ax2.set_ylim(0, 2.2 * max(s.reference.error, max(e.error for e in s.episodes)))
        lines = ax.get_legend_handles_labels(), ax2.get_legend_handles_labels()
        ax.legend(lines[0][0] + lines[1][0], lines[0][1] + lines[1][1], fontsize=8, loc="upper right")
        ax = axes[1, j]
        ax.plot(s.t_reference, s.w_reference, "k--", lw=1, label="no learning")
        ax.plot(s.t_first, s.w_first, label="learning, run 1")
        ax.plot(s.t_last, s.w_last, label=f"learning, run {len(s.episodes)}")
        ax.set(xlabel="time (s)", ylabel=f"‖w‖ ({unit})")
        ax.legend(fontsize=8)
    c = result.config
    fig.suptitle(
        f"On-line learning with the total control: bioreactor (basis model from γ̂, η = {c.bio_rate:g}, "
        f"λ = {c.bio_gain:g}),\narm (joint map of masses × {c.map_scale:g} + learnt gravity, η = {c.arm_rate:g}, "
        f"λ = {c.arm_gain:g})"
    )
    return fig
