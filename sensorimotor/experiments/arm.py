"""The 3-joint arm experiment of chapter §3.2 (the chapter's Figs. 7 and 8).

Point-to-point motion from ``θ(0) = (0.0332, 0.0125, 1.0529)`` at rest to
``θ_d = (0.1044, 1.1156, 0.6828)``, stopped when ``‖(θ − θ_d, θ̇)‖ < 0.05``. Both controllers use
the same under-estimated model, the simplified inverse dynamics ``φ̂₀`` of the nominal arm with
10 % lighter masses and base (``ArmParams.scaled(0.9)``), and the same field
``s(θ) = Λ_p (θ_d − θ)``, ``a(θ, θ̇) = Λ_a (s(θ) − θ̇)``:

* **SDS** (Theorem 2.4): ``D = φ̂₀(θ, a) − φ̂₀(θ, θ̈)``, ``u = Λ_f D + w``, ``ẇ = λ D``, with ``θ̈``
  measured from the sensed speeds;
* **computed torque**: ``u = φ̂₀(θ, a(θ, θ̇))``, i.e. ``k_v = Λ_a``, ``k_p = Λ_a Λ_p``.

Each runs on the nominal and on the perturbed arm (doubled masses, ``J = 0.75``, ``k = 30``),
with fast (10 ms) and slow (50 ms) control; the plant is integrated by Euler's method at 10 ms.

With ``plant="mujoco"`` (``pda reproduce arm --plant mujoco``) the same runs drive the MJCF arm
(:func:`sensorimotor.plants.mujoco_arm`, stepped by MuJoCo) and the controllers use its
``mj_inverse`` at zero speed as ``φ̂₀``. MuJoCo's joints are relative, ``φ = (θ₁, θ₂, θ₃ − θ₂)``;
the runs see the arm in the chapter's angles (:func:`sensorimotor.plants.in_chapter_angles`), so the
task, the stopping test and the state space are the same as the Lagrangian arm's. MuJoCo's
``"euler"`` is semi-implicit (the speed first, then the angle with the new speed; damping
implicit), not the chapter's explicit Euler; with ``"rk4"`` both plants take the same steps.

Reading the gains: ``Λ_p = 2, Λ_a = 8``; the scan's literal ``a = s − θ̇`` with ``Λ_p = 8`` (``Λ_a = 1``,
:func:`literal_gains`, ``pda reproduce arm --literal-gains``) leaves the arm oscillating for tens of
seconds. ``Λ_f = 0.3``; ``λ = 30 /s``, which adds ``0.3 D`` per 10 ms step
like the chapter's integrator but does not weaken at slow sampling. The chapter's per-step
convention (``0.3 D`` per control step, whatever its length) is run too, as ``sds_per_step``.
Reading the inertia matrix: the Lagrangian one; the papers' printed one runs with
``inertia="printed"`` (``--inertia printed``; :class:`~sensorimotor.plants.arm.Arm`), for the plant and
the model alike.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import torch

from pda import Status
from sensorimotor.experiments import Result
from sensorimotor.loop import Run, simulate
from sensorimotor.models import AnalyticModel
from sensorimotor.plants import Plant, in_chapter_angles, mujoco_arm
from sensorimotor.plants.arm import INERTIA_FORMS, NOMINAL, PERTURBED, Arm, ArmParams
from sensorimotor.sds import SDS, computed_torque
from sensorimotor.tasks import Task

if TYPE_CHECKING:
    from matplotlib.figure import Figure

CONTROLLERS = ("sds", "computed_torque", "sds_per_step")
SAMPLINGS = ("fast", "slow")
SWEEP = (3.0, 10.0, 20.0, 30.0, 50.0, 100.0, 150.0)  # the gains of the λ sweep, 1/s
PLANTS = ("lagrangian", "mujoco")
ARMS = {"nominal": NOMINAL, "perturbed": PERTURBED}
_LABELS = {"sds": "SDS", "computed_torque": "computed torque", "sds_per_step": "SDS, gain per step"}


@dataclass
class ArmConfig:
    """Resolved settings of the reproduction (saved in ``arm.json``).

    Attributes:
        position_gain: ``Λ_p`` of ``s(θ) = Λ_p (θ_d − θ)`` (1/s).
        acceleration_gain: ``Λ_a`` of ``a = Λ_a (s − θ̇)`` (1/s).
        differencing: ``Λ_f`` of the differencing feedforward.
        gain: ``λ`` of SDS's integrator, 1/s.
        step_gain: ``λ`` per control step of the ``sds_per_step`` runs.
        model_scale: the model's masses and base inertia relative to the nominal arm's.
        fast: the fast control period, s.
        slow: the slow control period, s.
        dt: the integration step, s.
        duration: the longest run, s.
        tolerance: the run stops when ``‖(θ − θ_d, θ̇)‖`` falls below it.
        plant: ``"lagrangian"`` (:class:`~sensorimotor.plants.arm.Arm`) or ``"mujoco"`` (the MJCF arm).
        inertia: the Lagrangian arm's inertia matrix, ``"lagrangian"`` or ``"printed"`` (the papers'),
            for the plant and the model.
    """

    theta0: list[float] = field(default_factory=lambda: [0.0332, 0.0125, 1.0529])
    theta_d: list[float] = field(default_factory=lambda: [0.1044, 1.1156, 0.6828])
    position_gain: float = 2.0
    acceleration_gain: float = 8.0
    differencing: float = 0.3
    gain: float = 30.0
    step_gain: float = 0.3
    model_scale: float = 0.9
    fast: float = 0.01
    slow: float = 0.05
    dt: float = 0.01
    integrator: str = "euler"
    duration: float = 10.0
    tolerance: float = 0.05
    plant: str = "lagrangian"
    inertia: str = "lagrangian"

    def __post_init__(self):
        if self.plant not in PLANTS:
            raise ValueError(f"unknown arm plant {self.plant!r}; choose one of {', '.join(PLANTS)}")
        if self.inertia not in INERTIA_FORMS:
            raise ValueError(f"unknown inertia {self.inertia!r}; choose one of {', '.join(INERTIA_FORMS)}")
        if self.plant == "mujoco" and self.inertia != "lagrangian":
            raise ValueError("the MuJoCo arm has its own inertia; the printed inertia needs plant='lagrangian'")
        for period in (self.fast, self.slow):
            if not (0 < self.dt <= period and abs(period / self.dt - round(period / self.dt)) < 1e-9):
                raise ValueError(f"the control period {period} must be a positive multiple of the step dt {self.dt}")
        if not 0 < self.model_scale < math.inf:
            raise ValueError(f"model_scale must be positive, got {self.model_scale}")

    def arm(self, params: ArmParams) -> Plant:
        """The plant with constants ``params``: the Lagrangian arm, or the MJCF arm in the chapter's angles."""
        if self.plant == "mujoco":
            return in_chapter_angles(mujoco_arm(params))
        return Arm(params, inertia_form=self.inertia)

    def task(self) -> Task:
        """The second-order point-to-point task."""
        return Task.reach(
            self.theta_d, tolerance=self.tolerance, gain=self.position_gain, acceleration_gain=self.acceleration_gain
        )


def literal_gains(config: ArmConfig) -> ArmConfig:
    """``config`` with the scan's literal gains (chapter §3.2): ``s(θ) = Λ_p (θ_d − θ)`` with ``Λ_p = 8``
    and ``a = s − θ̇`` (``Λ_a = 1``).

    >>> c = literal_gains(ArmConfig())
    >>> c.position_gain, c.acceleration_gain
    (8.0, 1.0)
    """
    return replace(config, position_gain=8.0, acceleration_gain=1.0)


def controller(config: ArmConfig, name: str, gain: float | torch.Tensor | None = None) -> SDS:
    """The controller called ``name`` around the under-estimated model.

    Args:
        config: the settings.
        name: one of ``CONTROLLERS``.
        gain: overrides ``λ`` (a number or one per plant).
    """
    model = AnalyticModel(config.arm(NOMINAL.scaled(config.model_scale)), simplified=True)
    if name == "computed_torque":
        return computed_torque(model)
    if name == "sds_per_step":
        return SDS(model, gain=config.step_gain, differencing=config.differencing, per_step=True)
    return SDS(model, gain=config.gain if gain is None else gain, differencing=config.differencing)


def arm_run(
    config: ArmConfig,
    name: str,
    period: float,
    *,
    arms: list[str],
    gains: list[float] | None = None,
    progress: bool = False,
) -> Run:
    """One batch of runs of controller ``name``.

    Args:
        config: the settings.
        name: the controller, one of ``CONTROLLERS``.
        period: the control period, s.
        arms: plant ``b`` is arm ``arms[b]``, ``"nominal"`` or ``"perturbed"`` (one kind per batch
            for MuJoCo: one model each).
        gains: plant ``b`` runs with gain ``gains[b]`` (default: the configured one).
        progress: show a progress bar.
    """
    q0 = torch.tensor([config.theta0 + [0.0, 0.0, 0.0]], dtype=torch.float64).expand(len(arms), 6).contiguous()
    gain = None if gains is None else torch.tensor(gains, dtype=torch.float64)
    if config.plant == "mujoco" and len(set(arms)) != 1:
        raise ValueError(f"a batch of MuJoCo arms holds one kind of arm, got {arms}")
    plant = config.arm(ARMS[arms[0]] if config.plant == "mujoco" else ArmParams.stack([ARMS[a] for a in arms]))
    return simulate(
        plant,
        controller(config, name, gain),
        config.task(),
        q0,
        duration=config.duration,
        period=period,
        substeps=round(period / config.dt),
        integrator=config.integrator,
        progress=progress,
        desc=f"{name}, {period:g} s",
    )


def state_error(config: ArmConfig, q: np.ndarray) -> np.ndarray:
    """``‖(θ − θ_d, θ̇)‖`` for states ``q (..., 6)``."""
    goal = np.array(config.theta_d + [0.0, 0.0, 0.0])
    return np.linalg.norm(q - goal, axis=-1)


@dataclass
class ArmRun:
    """One run of Figs. 7–8: a controller, a sampling rate and an arm.

    Attributes:
        controller: one of ``CONTROLLERS``.
        sampling: ``"fast"`` or ``"slow"`` (``SAMPLINGS``).
        arm: ``"nominal"`` or ``"perturbed"`` (a key of ``ARMS``).
        t: ``(S,)`` the sample times, s.
        theta: ``(S, 3)`` the joint angles.
        status: how it ended.
        end: when it ended, s.
        final_angle_error: ``‖θ − θ_d‖`` at its end.
        final_state_error: ``‖(θ − θ_d, θ̇)‖`` at its end.
        peak_torque: the largest ``|u|``, N m.
    """

    controller: str
    sampling: str
    arm: str
    t: np.ndarray
    theta: np.ndarray
    status: Status
    end: float
    final_angle_error: float
    final_state_error: float
    peak_torque: float

    @classmethod
    def measure(cls, config: ArmConfig, key: tuple[str, str, str], run: Run) -> ArmRun:
        """Measure a single-plant run.

        Args:
            config: the settings it ran with.
            key: ``(controller, sampling, arm)``.
            run: the run.
        """
        q = run.q[:, 0].numpy()
        return cls(
            *key,
            t=run.t.numpy(),
            theta=q[:, :3],
            status=run.status[0],
            end=float(run.end[0]),
            final_angle_error=float(np.linalg.norm(q[-1, :3] - config.theta_d)),
            final_state_error=float(state_error(config, q[-1])),
            peak_torque=float(np.abs(run.u[:, 0].numpy()).max()),
        )

    @property
    def label(self) -> str:
        """The controller, in words."""
        return _LABELS[self.controller]

    def summary(self) -> dict[str, Any]:
        """``{"status", "end", "final_theta"}`` (what ``pda reproduce arm --json`` prints)."""
        return {"status": self.status, "end": self.end, "final_theta": self.theta[-1].tolist()}

    def to_dict(self) -> dict[str, Any]:
        """The samples and the measures, as saved in ``arm.json``."""
        return {
            "t": self.t.tolist(),
            "theta": self.theta.tolist(),
            "status": self.status,
            "end": self.end,
            "final_theta": self.theta[-1].tolist(),
            "final_angle_error": self.final_angle_error,
            "final_state_error": self.final_state_error,
            "peak_torque": self.peak_torque,
        }


@dataclass
class ArmSweep:
    """SDS on the perturbed arm with fast control at each gain (:func:`run_sweep`).

    Attributes:
        gain: the gains λ, 1/s.
        max_deviation: ``max_t ‖θ(t) − θ_ideal(t)‖`` at each gain, rad.
        status: how each run ended.
        end: when each run ended, s.
    """

    gain: list[float]
    max_deviation: list[float]
    status: list[Status]
    end: list[float]

    def to_dict(self) -> dict[str, Any]:
        """The fields, as saved in ``arm.json`` (a status is its word there).

        >>> import json
        >>> json.dumps(ArmSweep([3.0], [2.0], [Status.LEFT], [1.25]).to_dict())
        '{"gain": [3.0], "max_deviation": [2.0], "status": ["left the state space"], "end": [1.25]}'
        """
        return asdict(self)


@dataclass
class ArmResult(Result):
    """The runs of Figs. 7–8 and the λ sweep (see :class:`sensorimotor.experiments.Result`).

    Attributes:
        config: the settings it ran with.
        runs: every controller × sampling × arm, in the order of ``CONTROLLERS``, ``SAMPLINGS``, ``ARMS``.
        sweep: the λ sweep (None: not run; then there is no ``arm_lambda.png``).
    """

    name: ClassVar[str] = "arm"
    config: ArmConfig
    runs: list[ArmRun]
    sweep: ArmSweep | None = None

    def run(self, controller: str, sampling: str, arm: str) -> ArmRun:
        """The run of ``controller`` with ``sampling`` on ``arm``.

        Args:
            controller: one of ``CONTROLLERS``.
            sampling: ``"fast"`` or ``"slow"``.
            arm: ``"nominal"`` or ``"perturbed"``.

        Raises:
            KeyError: no such run.
        """
        for r in self.runs:
            if (r.controller, r.sampling, r.arm) == (controller, sampling, arm):
                return r
        raise KeyError(f"no run of {controller!r} with {sampling!r} sampling on the {arm!r} arm")

    def _nested(self, entry: Callable[[ArmRun], dict[str, Any]]) -> dict[str, Any]:
        """``{controller: {sampling: {arm: entry(run)}}}``."""
        out: dict[str, Any] = {}
        for r in self.runs:
            out.setdefault(r.controller, {}).setdefault(r.sampling, {})[r.arm] = entry(r)
        return out

    def _swept(self) -> dict[str, Any]:
        """``{"lambda_sweep": …}``, or nothing without a sweep."""
        return {} if self.sweep is None else {"lambda_sweep": self.sweep.to_dict()}

    def to_dict(self) -> dict[str, Any]:
        """``arm.json``: the parameters, ``theta_d``, every run and the λ sweep (if run)."""
        runs = self._nested(ArmRun.to_dict)
        return {"parameters": asdict(self.config), "theta_d": self.config.theta_d, "runs": runs, **self._swept()}

    def summary(self) -> dict[str, Any]:
        """Each run's status, end and final angles, and the λ sweep (if run)."""
        return {**self._nested(ArmRun.summary), **self._swept()}

    def figures(self) -> dict[str, Figure]:
        """``arm.png`` (:func:`plot_arm`), ``arm_poses.png`` (:func:`plot_poses`) and, with a sweep,
        ``arm_lambda.png`` (:func:`plot_sweep`)."""
        figures = {"arm.png": plot_arm(self), "arm_poses.png": plot_poses(self)}
        if self.sweep is not None:
            figures["arm_lambda.png"] = plot_sweep(self.sweep)
        return figures

    def table(self) -> str:
        """Each run's status, time, final error and peak torque, and the λ sweep (if run)."""
        rows = ["controller           sampling  arm        status          time, s  final ‖θ − θ_d‖  peak |u|, N m"]
        for r in self.runs:
            rows.append(
                f"{r.label:20s} {r.sampling:9s} {r.arm:10s} {r.status:15s} {r.end:7.2f}"
                f"  {r.final_angle_error:15.4f}  {r.peak_torque:12.1f}"
            )
        if self.sweep is not None:
            s = self.sweep
            rows.append(
                "λ sweep, max ‖θ − θ_ideal‖: "
                + ", ".join(f"λ={g:g}: {e:.3f} ({st})" for g, e, st in zip(s.gain, s.max_deviation, s.status))
            )
        return "\n".join(rows)


def run_arm(config: ArmConfig, *, sweep: Sequence[float] | None = SWEEP, progress: bool = False) -> ArmResult:
    """All runs of Figs. 7–8 (and the per-step SDS), then the λ sweep.

    Args:
        config: the settings.
        sweep: the gains of the λ sweep (:func:`run_sweep`; None: no sweep).
        progress: show a progress bar per batch.
    """
    runs = []
    for name in CONTROLLERS:
        for sampling in SAMPLINGS:
            period = config.fast if sampling == "fast" else config.slow
            if config.plant == "mujoco":  # one model per arm
                batches = [arm_run(config, name, period, arms=[arm], progress=progress)[0] for arm in ARMS]
            else:
                batch = arm_run(config, name, period, arms=list(ARMS), progress=progress)
                batches = [batch[b] for b in range(len(ARMS))]
            runs += [ArmRun.measure(config, (name, sampling, arm), r) for arm, r in zip(ARMS, batches)]
    return ArmResult(config, runs, None if sweep is None else run_sweep(config, sweep, progress=progress))


def ideal_trajectory(config: ArmConfig, t: np.ndarray) -> np.ndarray:
    """``θ(t) (S, 3)`` of a perfectly tracked field, ``θ̈ = a(θ, θ̇)``, from ``θ(0)`` at rest: each
    joint's error ``e = θ − θ_d`` obeys ``ë = −Λ_a Λ_p e − Λ_a ė`` (solved by the matrix exponential)."""
    from scipy.linalg import expm

    a, p = config.acceleration_gain, config.position_gain
    system = np.array([[0.0, 1.0], [-a * p, -a]])
    e0 = np.array(config.theta0) - np.array(config.theta_d)
    first = np.array([expm(system * x)[0, 0] for x in t])  # e(t) = [expm(At)]₀₀ e(0) when ė(0) = 0
    return np.array(config.theta_d) + first[:, None] * e0


def run_sweep(config: ArmConfig, gains: Sequence[float], *, progress: bool = False) -> ArmSweep:
    """SDS on the perturbed arm with fast control for each ``λ`` in ``gains`` (one batch): the
    largest distance ``max_t ‖θ(t) − θ_ideal(t)‖`` from the perfectly tracked motion (over the run;
    a plant that ended keeps its last state), the status and the time each run ended.

    Args:
        config: the settings.
        gains: the gains λ, 1/s.
        progress: show a progress bar.
    """
    gains = list(gains)
    run = arm_run(config, "sds", config.fast, arms=["perturbed"] * len(gains), gains=gains, progress=progress)
    ideal = ideal_trajectory(config, run.t.numpy())
    deviation = np.linalg.norm(run.q[:, :, :3].numpy() - ideal[:, None], axis=2)
    return ArmSweep(gain=gains, max_deviation=deviation.max(0).tolist(), status=run.status, end=run.end.tolist())


def plot_arm(result: ArmResult) -> Figure:
    """Figs. 7 (SDS) and 8 (computed torque): joint angles against time; rows fast/slow sampling,
    columns nominal/perturbed arm. The per-step SDS is dotted in the SDS panels.

    Args:
        result: the runs.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(16, 6.5), layout="constrained")
    axes = fig.subplots(2, 4, sharex=True, sharey=True)
    p, colors = result.config, ("C0", "C1", "C2")
    for i, sampling in enumerate(SAMPLINGS):
        for j, (name, arm) in enumerate((c, a) for c in ("sds", "computed_torque") for a in ARMS):
            ax, r = axes[i, j], result.run(name, sampling, arm)
            for k in range(3):
                ax.plot(r.t, r.theta[:, k], color=colors[k], label=f"θ{'₁₂₃'[k]}")
                ax.axhline(p.theta_d[k], color=colors[k], ls="--", lw=0.8)
            if name == "sds":
                other = result.run("sds_per_step", sampling, arm)
                for k, row in enumerate(other.theta.T):
                    ax.plot(other.t, row, color=colors[k], ls=":", lw=1)
            period = p.fast if sampling == "fast" else p.slow
            ax.set_title(f"{r.label}, {arm}, T = {period * 1000:g} ms\n{r.status}, error {r.final_angle_error:.3f}")
            if i == 1:
                ax.set_xlabel("time (s)")
            if j == 0:
                ax.set_ylabel("joint angle (rad)")
    axes[0, 0].legend(loc="center right")
    fig.suptitle(
        "3-joint arm, the chapter's Figs. 7 (SDS, dotted: gain per step) and 8 (computed torque); dashed: θ_d; "
        f"model masses × {p.model_scale}" + ("; MuJoCo plant" if p.plant == "mujoco" else "")
    )
    return fig


def plot_poses(result: ArmResult, *, sampling: str = "fast", every: float = 0.25) -> Figure:
    """The arm in its vertical plane (horizontal reach against height), every ``every`` seconds of the
    first 2.5 s, under SDS and computed torque, nominal and perturbed; the goal pose dashed.

    Args:
        result: the runs.
        sampling: ``"fast"`` or ``"slow"``.
        every: the time between poses, s.
    """
    from matplotlib import colormaps
    from matplotlib.figure import Figure

    arm = Arm()  # the lengths are the same for every parameter set

    def links(theta):
        points = arm.forward_kinematics(torch.as_tensor(theta, dtype=torch.float64)).numpy()
        reach = np.hypot(points[..., 0], points[..., 1])
        return np.stack([np.zeros(len(points)), reach[:, 0], reach[:, 1]], 1), np.concatenate(
            [np.zeros((len(points), 1)), points[..., 2]], 1
        )

    fig = Figure(figsize=(16, 4.8), layout="constrained")
    axes = fig.subplots(1, 4, sharex=True, sharey=True)
    goal_r, goal_z = links([result.config.theta_d])
    for ax, (name, plant) in zip(axes, ((c, a) for c in ("sds", "computed_torque") for a in ARMS)):
        r = result.run(name, sampling, plant)
        keep = [int(np.argmin(np.abs(r.t - x))) for x in np.arange(0, min(r.t[-1], 2.5) + 1e-9, every)]
        rs, zs = links(r.theta[keep])
        for i, (x, z) in enumerate(zip(rs, zs)):
            ax.plot(x, z, "o-", color=colormaps["viridis"](i / max(len(keep) - 1, 1)), lw=1.5, ms=3)
        ax.plot(goal_r[0], goal_z[0], "k--", lw=1, label="goal pose θ_d")
        ax.set(title=f"{r.label}, {plant}", xlabel="horizontal reach (m)", aspect="equal")
    axes[0].set_ylabel("height (m)")
    axes[0].legend(loc="lower left")
    fig.suptitle(f"The arm every {every:g} s of its first 2.5 s (dark → light), {sampling} sampling")
    return fig


def plot_sweep(sweep: ArmSweep) -> Figure:
    """The λ sweep: the largest distance of SDS on the perturbed arm from the perfectly tracked
    motion, against λ; runs that did not reach ``θ_d`` are marked by their status.

    Args:
        sweep: the sweep.
    """
    from matplotlib.figure import Figure

    gain, error = np.array(sweep.gain), np.array(sweep.max_deviation)
    fig = Figure(figsize=(6, 4.2), layout="constrained")
    ax = fig.subplots()
    ax.loglog(gain, error, "o-", label="SDS, perturbed arm, T = 10 ms")
    for g, e, status in zip(gain, error, sweep.status):
        if status != Status.REACHED:
            ax.annotate(status, (g, e), textcoords="offset points", xytext=(4, 4), fontsize=8, color="C3")
    ax.loglog(gain, error[-1] * gain[-1] / gain, "k:", label="∝ 1/λ")
    ax.set(xlabel="λ (1/s)", ylabel="max ‖θ(t) − θ_ideal(t)‖ (rad)", title="Arm: the error shrinks as the gain grows")
    ax.legend()
    return fig
