"""Closed loops: a plant, an SDS controller and a task, in sampled time.

The plant is integrated at ``dt = period / substeps`` (Runge–Kutta); the controller runs every
control ``period`` on the sensed positions (zero-order hold in between). With the PDA network as
model, sensing goes through its retina and geometry layer, and the planner is re-run every
control step when the task has a goal. :func:`simulate` returns a :class:`Run`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor
from tqdm import tqdm

from pda import Status, checks
from pda.arrays import Array, along, cast, clamp, namespace, numpy_fits
from pda.threads import threads_for
from sensorimotor.io import write_json
from sensorimotor.plants import Plant
from sensorimotor.plants.base import Scheduled, needs_grad
from sensorimotor.sds import Controller, SDSState
from sensorimotor.tasks import Reach, Schedule, Task

_RUNNING, _REACHED, _LEFT, _COLLISION, _OUT_OF_TIME, _UNREACHABLE, _NOT_CONVERGED = (
    s.code
    for s in (
        Status.RUNNING,
        Status.REACHED,
        Status.LEFT,
        Status.COLLISION,
        Status.OUT_OF_TIME,
        Status.UNREACHABLE,
        Status.NOT_CONVERGED,
    )
)


@dataclass
class Run:
    """The samples of a closed-loop run of ``B`` plants, one per control instant.

    A plant's last sample is taken when it ends: where its path reached the goal, left the state
    space or hit an obstacle (between control instants), at the time ``end``.

    Attributes:
        t: ``(S,)`` control instants ``k T``.
        q: ``(S, B, n)`` true plant states at the samples.
        u: ``(S, B, m)`` the controller's controls from each sample on (before any actuator noise).
        w: ``(S, B, m)`` compensation signal at each sample.
        plan_status: ``(S, B)`` planner status (:attr:`pda.Status.code`) at each sample.
        status: ``B`` termination statuses: ``REACHED``, ``LEFT``, ``COLLISION``, ``OUT_OF_TIME``,
            ``UNREACHABLE`` or ``NOT_CONVERGED``.
        length: ``(B,)`` valid samples per plant: plant ``b`` ended at sample ``length[b] − 1``
            (later samples repeat it).
        end: ``(B,)`` the time each plant ended, the time of its last sample.
        low: ``(n,)`` lower corner of the plant's state space.
        high: ``(n,)`` upper corner of the plant's state space.
        controller_state: the controller's state after the run's last step, for the whole batch
            (None for one plant cut out of a batch of several by ``run[b]``).
    """

    t: Tensor
    q: Tensor
    u: Tensor
    w: Tensor
    plan_status: Tensor
    status: list[Status]
    length: Tensor
    end: Tensor
    low: Tensor
    high: Tensor
    controller_state: SDSState | None = None

    @property
    def batch(self) -> int:
        """``B``, the number of plants."""
        return self.q.shape[1]

    def __getitem__(self, b: int) -> Run:
        """Plant ``b`` alone (negative indices count from the end), cut at its last valid sample."""
        b = range(self.batch)[b]  # IndexError outside the batch
        n = int(self.length[b])
        return Run(
            self.times()[:n, b],
            self.q[:n, b : b + 1],
            self.u[:n, b : b + 1],
            self.w[:n, b : b + 1],
            self.plan_status[:n, b : b + 1],
            [self.status[b]],
            self.length[b : b + 1].clone(),
            self.end[b : b + 1].clone(),
            self.low,
            self.high,
            self.controller_state if self.batch == 1 else None,
        )

    def times(self) -> Tensor:
        """``(S, B)`` the time of every plant's samples (its last one at ``end``, repeated after)."""
        s, b = self.q.shape[:2]
        last = (self.length - 1).clamp_min(0)
        after = torch.arange(s, device=self.t.device)[:, None] >= last[None, :]
        return torch.where(after, self.end[None, :], self.t[:, None].expand(s, b))

    def velocity(self) -> Tensor:
        """``(S − 1, B, n)`` mean velocity between samples (0 once a plant has ended)."""
        dt = self.times().diff(dim=0)[:, :, None]
        return torch.where(dt > 0, self.q.diff(dim=0) / dt.clamp_min(torch.finfo(dt.dtype).tiny), 0.0)

    def field_error(self, task: Task | Schedule) -> Tensor:
        """``(S − 1, B, n)`` the speed-field tracking error ``z_k = q̇_k − v(q_k)``: the mean velocity over
        each control period (:meth:`velocity`) less the field of the task in force at its start."""
        v = torch.stack([task.at(float(t)).velocity(self.q[k]) for k, t in enumerate(self.t[:-1])])
        return self.velocity() - v

    def to_dict(self) -> dict:
        """JSON-ready ``{"t", "q", "u", "w", "plan_status", "status"}`` of a single-plant run."""
        if self.batch != 1:
            raise ValueError(f"to_dict needs a single-plant run; this one has {self.batch}: use run[b]")
        return {
            "t": self.t.tolist(),
            "q": self.q[:, 0].tolist(),
            "u": self.u[:, 0].tolist(),
            "w": self.w[:, 0].tolist(),
            "plan_status": Status.decode(self.plan_status[:, 0]),
            "status": self.status[0],
        }

    def save_json(self, path) -> None:
        """Write :meth:`to_dict` of every plant (a list if ``B > 1``) to ``path``, atomically."""
        runs = [self[b].to_dict() for b in range(self.batch)]
        write_json(path, runs[0] if self.batch == 1 else runs)

    def to_json(self) -> str:
        """:meth:`to_dict` as a JSON string."""
        return json.dumps(self.to_dict())

    def grid(self, size: int = 20) -> Tensor:
        """States ``(S, B, n)`` in grid units ``0 … size`` of a ``size × size`` retina (y up)."""
        return (self.q - self.low) / (self.high - self.low) * size

    def plot(self, ax=None, size: int = 20, **style):
        """Draw every plant's trajectory in grid units on ``ax`` (a new figure if None); returns ``ax``."""
        if ax is None:
            from matplotlib.figure import Figure

            ax = Figure(figsize=(5, 5)).subplots()
        g = self.grid(size).cpu()
        for b in range(self.batch):
            n = int(self.length[b])
            ax.plot(g[:n, b, 0], g[:n, b, 1], **style)
            style.pop("label", None)
        ax.set(xlim=(0, size), ylim=(0, size), aspect="equal")
        return ax


def simulate(
    plant: Plant,
    controller: Controller,
    task: Task | Schedule,
    q0: Tensor,
    *,
    duration: float,
    period: float = 0.02,
    substeps: int = 4,
    sensor_noise: float = 0.0,
    actuator_noise: float = 0.0,
    integrator_noise: float = 0.0,
    seed: int = 0,
    progress: bool = False,
    desc: str = "closed loop",
    integrator: str | None = None,
) -> Run:
    """Run ``B`` plants from ``q0 (B, n)`` under ``controller`` for ``ceil(duration / period)`` periods.

    Args:
        plant: the plant (its true dynamics, perturbations included).
        controller: the SDS controller (or another :class:`~sensorimotor.sds.Controller`); its state
            starts afresh (``controller.start``) and is threaded through the run.
        task: the task, or a schedule of tasks.
        q0: ``(B, n)`` initial states, inside the state space and outside obstacles.
        duration: the run's length in seconds.
        period: the control period ``T`` (zero-order hold).
        substeps: plant integration steps per control period.
        integrator: ``"rk4"`` (Runge–Kutta) or ``"euler"`` (the chapter's, chapter §3); None: the
            plant's own (Runge–Kutta, or a MuJoCo model's integrator).
        sensor_noise: standard deviation of Gaussian noise on the sensed positions (state units),
            drawn from a generator seeded with ``seed``. A reading outside the state space is
            clipped to it; a reading inside an obstacle is rejected and the last one kept.
        actuator_noise: standard deviation of Gaussian noise added to the controls at the
            controller's output, one draw per control period held over it (control units; the
            plant gets ``u + n``, the run records the controller's ``u``).
        integrator_noise: standard deviation of Gaussian noise ``n`` entering just before SDS's
            integrator, ``ẇ = λ (D + n)`` (control units, one draw per control period).
        seed: the seed of the noise generator (the three noises are drawn from it in this order:
            sensing, integrator, actuator; a noise that is 0 draws nothing).
        progress: show a progress bar.
        desc: the progress bar's label.

    With a :class:`~sensorimotor.tasks.Schedule` the task in force at each control instant is
    used. A plant ends when it reaches the goal (its path passes within ``task.tolerance``), leaves the
    state space, hits an obstacle, when the planner reports its goal unreachable (or fails to
    converge), or when time runs out. Ended plants are sensed at their last reading (their
    outputs are not used), so one plant's end never disturbs the others.

    Raises:
        ValueError: bad settings, ``q0`` outside the state space or inside an obstacle, a goal
            outside the state space.
    """
    if not (
        math.isfinite(duration) and duration > 0 and math.isfinite(period) and period > 0
        and isinstance(substeps, int) and substeps >= 1
    ):  # fmt: skip
        raise ValueError(
            "need a finite duration > 0 and period > 0 and an integer substeps >= 1; "
            f"got {duration}, {period}, {substeps}"
        )
    noises = {"sensor_noise": sensor_noise, "actuator_noise": actuator_noise, "integrator_noise": integrator_noise}
    for name, std in noises.items():
        if not (math.isfinite(std) and std >= 0):
            raise ValueError(f"{name} must be a finite standard deviation >= 0, got {std}")
    if integrator not in (None, "rk4", "euler"):
        raise ValueError(f"unknown integrator {integrator!r}; choose 'rk4', 'euler' or None (the plant's own)")
    q = _initial_state(plant, task, q0)
    with threads_for(q.shape[0]):  # one thread for a small batch (pda.threads)
        return _run(
            plant,
            controller,
            task,
            q,
            duration=duration,
            period=period,
            substeps=substeps,
            noise=_Noise(sensor_noise, integrator_noise, actuator_noise),
            seed=seed,
            progress=progress,
            desc=desc,
            integrator=integrator,
        )


@dataclass(frozen=True)
class _Noise:
    """The standard deviations of the loop's three noises (sensing, before the integrator, actuator)."""

    sensor: float
    integrator: float
    actuator: float


#: a CPU batch of at most this many plants keeps the loop's own arrays (states, statuses, end
#: times) in numpy between the controller's and the plant's calls, where nothing needs gradients:
#: a few dozen operations every control period, each a fraction of torch's cost on a few numbers.
#: On 2 cores a step of the analytic-model loop (Fig. 4c) took 701 µs against 918 µs in torch for
#: one plant, 877 against 1,091 for 256 and 3,384 against 3,649 for 4,096
NUMPY_ROWS = 4096


def _in_numpy(plant: Plant, task: Task | Schedule, q: Tensor) -> bool:
    """Whether :func:`simulate` keeps its arrays in numpy for the checked states ``q (B, n)``: a small
    CPU batch, nothing that needs gradients, the library's own state-space and task tests."""
    params = [p for _, p in plant.phases] if isinstance(plant, Scheduled) else [plant.params]
    return (
        len(q) <= NUMPY_ROWS and numpy_fits(q, plant.low) and not any(needs_grad(p) for p in params)
        and type(plant).contains is Plant.contains and all(phase.takes_arrays for _, phase in task.phases)
    )  # fmt: skip


def _run(
    plant: Plant, controller: Controller, task: Task | Schedule, q: Tensor, *, duration: float, period: float,
    substeps: int, noise: _Noise, seed: int, progress: bool, desc: str, integrator: str | None,
) -> Run:  # fmt: skip
    """:func:`simulate` from the checked initial states ``q (B, n)``: the loop's arrays are tensors,
    or numpy arrays for a small batch (:data:`NUMPY_ROWS`); the controller and the plant get tensors."""
    low, high = plant.low.to(q), plant.high.to(q)
    dtype, generator = q.dtype, torch.Generator(device=q.device).manual_seed(seed)
    steps, dt = math.ceil(duration / period - 1e-9), period / substeps
    status = torch.full((q.shape[0],), _RUNNING, dtype=torch.long, device=q.device)
    length = torch.zeros_like(status)
    end = torch.full_like(q[:, 0], math.nan)
    state = controller.start(q.shape[0])
    u = w = q.new_zeros(q.shape[0], plant.control_dim)
    plan_status = torch.full_like(status, Status.OK.code)
    arrays: list[Array] = [q, low, high, status, length, end, u, w, plan_status]
    if _in_numpy(plant, task, q):
        arrays = [x.numpy() for x in arrays]
    q, low, high, status, length, end, u, w, plan_status = arrays
    xp = namespace(q)
    reading = q  # the last accepted reading of each plant
    rows: list[tuple] = []

    def draw(std: float, width: int) -> Array:
        z = std * torch.randn((q.shape[0], width), generator=generator, device=generator.device, dtype=dtype)
        return z if xp is torch else z.numpy()

    for k in tqdm(range(steps + 1), desc=desc, unit="step", disable=not progress, leave=False):
        t = k * period
        active = task.at(t)
        status = xp.where((status == _RUNNING) & active.reached(q), _REACHED, status)
        running = status == _RUNNING
        if bool(running.any()):
            sensed = q
            if noise.sensor:
                sensed = xp.minimum(xp.maximum(q + draw(noise.sensor, q.shape[1]), low), high)
            accept = running & ~active.collides(sensed, low, high) if active.has_obstacles else running
            reading = xp.where(accept[:, None], sensed, reading)
            disturbance = draw(noise.integrator, plant.control_dim) if noise.integrator else None
            out = controller(_tensor(reading), period, active, state, disturbance=_tensor(disturbance))
            state = out.state
            if xp is np and (out.u.requires_grad or out.w.requires_grad):  # gradients from here on: tensors
                kept = (q, low, high, status, running, reading, length, end, u, w, plan_status)
                xp, (q, low, high, status, running, reading, length, end, u, w, plan_status) = torch, _tensors(kept)
                rows = [_tensors(row) for row in rows]
            planned, integrated, planned_status = _like(q, out.u), _like(q, out.w), _like(q, out.status)
            # the planner's UNREACHABLE or NOT_CONVERGED end a plant; the others go on, or run out of time
            failed = running & ((planned_status == _UNREACHABLE) | (planned_status == _NOT_CONVERGED))
            status = xp.where(failed, planned_status, status)
            if k == steps:
                status = xp.where(status == _RUNNING, _OUT_OF_TIME, status)
            w = xp.where(running[:, None], integrated, w)  # updated at a plant's last sample too
            plan_status = xp.where(running, planned_status, plan_status)
            running = status == _RUNNING
            u = xp.where(running[:, None], planned, 0.0)
            checks.as_batch("the controller's controls u", _tensor(u), plant.control_dim)
        else:
            u = xp.zeros_like(u)
        ended = (status != _RUNNING) & (length == 0)
        end = xp.where(ended & xp.isnan(end), t, end)  # ended at this control instant
        length = xp.where(ended, k + 1, length)
        rows.append((q, u, w, plan_status))
        if not bool(running.any()):
            break
        applied = u + draw(noise.actuator, plant.control_dim) if noise.actuator else u
        q, running, status, end = _period(
            plant, active, q, applied, running, status, end, t=t, dt=dt, substeps=substeps, method=integrator,
            low=low, high=high,
        )  # fmt: skip
    q_s, u_s, w_s, p_s = _tensors(tuple(xp.stack(x) for x in zip(*rows)))
    return Run(
        t=torch.arange(len(rows), dtype=q_s.dtype, device=q_s.device) * period,
        q=q_s,
        u=u_s,
        w=w_s,
        plan_status=p_s,
        status=Status.decode(_tensor(status)),
        length=_tensor(length),
        end=_tensor(end),
        low=_tensor(low),
        high=_tensor(high),
        controller_state=state,
    )


def _tensor(x):
    """``x`` as a tensor (a numpy array wrapped without a copy; None stays None)."""
    return torch.from_numpy(x) if isinstance(x, np.ndarray) else x


def _tensors(arrays: tuple) -> tuple:
    """``arrays`` as tensors (numpy arrays wrapped without a copy)."""
    return tuple(_tensor(x) for x in arrays)


def _like(like, x: Tensor):
    """The tensor ``x`` in the library of ``like`` (a numpy view where ``like`` is a numpy array).

    Raises:
        ValueError: ``x`` needs gradients but the loop runs in numpy (a plant of one's own whose
            states need gradients although its initial states and parameters do not).
    """
    if isinstance(like, Tensor):
        return x
    if x.requires_grad:
        raise ValueError(
            "the plant's states need gradients: give initial states that need them too "
            "(q0.requires_grad_()), so the closed loop keeps its states as tensors"
        )
    return x.numpy()


def _initial_state(plant: Plant, task: Task | Schedule, q0: Tensor) -> Tensor:
    """A copy of ``q0 (B, n)``, refused outside the state space or inside an obstacle; the goals are
    checked too."""
    q = plant.check_state("initial state q0", q0).clone()
    plant.dynamics(0.0, q, q.new_zeros(q.shape[0], plant.control_dim))  # its parameters against the batch, once
    for _, phase in task.phases:
        if isinstance(phase, Reach):
            plant.check_state("goal", phase.goal_state(q)[None])
    inside = task.at(0.0).collides(q, plant.low, plant.high)
    if bool(inside.any()):
        row = int(inside.nonzero()[0])
        raise ValueError(f"initial state q0 row {row} = {q[row].tolist()} lies inside an obstacle")
    return q


def _period(
    plant: Plant, task: Task, q, u, running, status, end, *,
    t: float, dt: float, substeps: int, method: str | None, low, high,
) -> tuple:  # fmt: skip
    """The control period from ``t``: ``substeps`` integration steps of the running plants at ``q (B, n)``
    (the loop's arrays: tensors, or numpy arrays; the plant integrates tensors).

    A plant whose path reaches the goal stops where it does, at the time it does; one that leaves
    the state space or hits an obstacle ends there (the first of these events in the period counts;
    the steps after it are not used). Returns the new states, which plants still run, their
    statuses ``(B,)`` and end times ``(B,)``.
    """
    xp = namespace(q)
    stopped = None if bool(running.all()) else _tensor(~running[:, None])  # the plants that stay where they are
    path = plant.hold(t, _tensor(q), _tensor(u), dt=dt, steps=substeps, method=method, stopped=stopped)
    path = _like(q, path)  # (substeps + 1, B, n)
    b, n = q.shape
    before, after = path[:-1].reshape(-1, n), path[1:].reshape(-1, n)  # every step's segment, (substeps · B, n)
    with np.errstate(all="ignore"):  # as torch's: a plant that diverged meets inf − inf and casts of NaN
        arrival = task.arrival(before, after).reshape(substeps, b)
        hit = task.collides(after, low, high).reshape(substeps, b) if task.has_obstacles else None
    reached = arrival <= 1
    left = ~plant.contains(after).reshape(substeps, b)
    event = reached | left if hit is None else reached | left | hit
    if stopped is not None:
        event &= running
    if not bool(event.any()):
        return path[-1], running, status, end
    left &= ~reached  # the first of them counts: the goal, then leaving, then a collision
    hit = xp.zeros_like(left) if hit is None else hit & ~reached & ~left
    ended = event.any(0)
    steps = xp.arange(substeps)[:, None] if xp is np else torch.arange(substeps, device=q.device)[:, None]
    first = clamp(xp.amin(xp.where(event, steps, substeps), 0), high=substeps - 1)  # the step of each plant's event
    at = first[None, :]
    reached, left, hit = (along(x, at, axis=0)[0] & ended for x in (reached, left, hit))
    fraction = clamp(along(arrival, at, axis=0)[0], high=1)
    rows = xp.broadcast_to(at[:, :, None], (1, b, n))
    start, stop = along(path, rows, axis=0)[0], along(path, rows + 1, axis=0)[0]
    q = xp.where(ended[:, None], xp.where(reached[:, None], start + fraction[:, None] * (stop - start), stop), path[-1])
    status = xp.where(reached, _REACHED, xp.where(left, _LEFT, xp.where(hit, _COLLISION, status)))
    first = cast(first, end.dtype)
    end = xp.where(reached, t + (first + fraction) * dt, end)
    end = xp.where(left | hit, t + (first + 1) * dt, end)
    return q, running & ~ended, status, end
