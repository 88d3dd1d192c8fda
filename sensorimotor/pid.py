"""A sampled PD/PID controller, the conventional baseline SDS is compared with (1997 paper §6.1).

The 1997 paper §6.1 sets SDS against PD/PID stabilisation: a PID controller turns the state error
into controls by a matrix, so it needs as many controls as state dimensions (or a matrix ``K`` that
maps one into the other) and a plant whose ``A(q)`` is positive definite in that matrix's frame.
Here the controller regulates to the goal of a :class:`~sensorimotor.tasks.Reach` task::

    u = K (k_p e − k_d ẏ) + w,    ẇ = k_i K e,    e = r − y

with ``y`` the controlled coordinates and ``r`` their set point: the state ``q`` and the goal for a
first-order task; the configuration ``θ`` (the first half of ``q = (θ, θ̇)``) and ``θ_d`` for a
second-order one, whose goal state is ``(θ_d, 0)``. The derivative acts on the measurement, not on
the error (no derivative kick when the set point jumps). ``K (m, r)`` is the output matrix (the
identity by default, so then ``m = r``); ``k_p, k_i, k_d`` are numbers or ``(B,)``, one per plant,
so a batch can sweep a grid of gains. ``k_i = 0`` is PD control, ``k_d = 0`` PI control.

Sampled time (control period ``T``, zero-order hold), at the ``k``-th control instant::

    e_k = r − y_k
    ẏ_k = (y_k − y_{k−1}) / T      (0 at k = 0; for a second-order task the sensed speed θ̇_k)
    w_k = w_{k−1} + T k_i K e_k    (backward Euler, the current error included; w_{−1} = w₀)
    u_k = K (k_p e_k − k_d ẏ_k) + w_k

``w₀`` (``initial``) is the control the run starts from, e.g. the control that holds the plant at
rest where it starts (a bumpless start). The controller implements
:class:`sensorimotor.sds.Controller`, so :func:`sensorimotor.loop.simulate` runs it as it runs SDS:
the integral is the state's ``w``, the last sample its ``previous`` (``planned`` holds the
proportional and derivative part ``K (k_p e − k_d ẏ)``). It has no feedforward (the output's
``feedforward`` is 0) and no integrator input for the loop's ``integrator_noise``: a
``disturbance`` is refused (use the loop's ``actuator_noise`` or ``sensor_noise``). It knows only
the task's goal, not its speed field nor its obstacles: a task with obstacles, or a
:class:`~sensorimotor.tasks.Track` task (no set point), is refused.

Example:
    >>> import torch
    >>> from sensorimotor.tasks import Task
    >>> pid = PID(kp=2.0, ki=1.0)
    >>> out = pid(torch.zeros(1, 2, dtype=torch.float64), 0.1, Task.hold([1.0, 0.5], gain=1.0))
    >>> out.u.tolist()  # kp e + T ki e
    [[2.1, 1.05]]
"""

from __future__ import annotations

import torch
from torch import Tensor

from pda import Status
from sensorimotor.sds import Sample, SDSOutput, SDSState
from sensorimotor.tasks import Reach, Task, Track


def _gain(name: str, value: float | Tensor) -> Tensor:
    """A gain: a finite number ``>= 0`` or ``(B,)`` of them, as a float64 tensor."""
    t = torch.as_tensor(value, dtype=torch.float64)
    if t.ndim > 1 or t.numel() == 0 or not bool(torch.isfinite(t).all()) or bool((t < 0).any()):
        raise ValueError(f"the gain {name} must be a finite number >= 0 or a (B,) tensor of them, got {value}")
    return t


class PID:
    """The sampled PID controller ``u = K (k_p e − k_d ẏ) + w``, ``ẇ = k_i K e`` (see the module).

    Args:
        kp: the proportional gain ``k_p`` (1/s for a first-order plant ``q̇ = u``): a number or ``(B,)``.
        ki: the integral gain ``k_i`` (1/s², likewise); 0 (the default) is PD control.
        kd: the derivative gain ``k_d`` (dimensionless, likewise), on the measurement.
        output: ``K``, ``(m, r)`` or ``(B, m, r)`` one per plant, mapping the ``r`` controlled
            coordinates' errors into ``m`` controls (None: the identity, ``m = r``).
        initial: ``w₀``, the integral's value before the first step, ``(m,)`` or ``(B, m)``
            (None: 0).
    """

    def __init__(
        self,
        kp: float | Tensor,
        ki: float | Tensor = 0.0,
        kd: float | Tensor = 0.0,
        *,
        output: Tensor | list | None = None,
        initial: Tensor | list | None = None,
    ):
        self.kp, self.ki, self.kd = _gain("kp", kp), _gain("ki", ki), _gain("kd", kd)
        self.output = None if output is None else torch.as_tensor(output, dtype=torch.float64)
        if self.output is not None and (
            self.output.ndim not in (2, 3) or self.output.numel() == 0 or not bool(torch.isfinite(self.output).all())
        ):
            raise ValueError(f"the output matrix K must be a finite (m, r) or (B, m, r) tensor, got {output}")
        self.initial = None if initial is None else torch.as_tensor(initial, dtype=torch.float64)
        if self.initial is not None and (
            self.initial.ndim not in (1, 2) or not bool(torch.isfinite(self.initial).all())
        ):
            raise ValueError(f"the initial integral w₀ must be a finite (m,) or (B, m) tensor, got {initial}")
        if self.output is not None and self.initial is not None and self.initial.shape[-1] != self.output.shape[-2]:
            raise ValueError(
                f"w₀ has {self.initial.shape[-1]} controls, the output matrix K {self.output.shape[-2]} rows"
            )

    def start(self, batch: int) -> SDSState:
        """The state at the start of a run of ``batch`` plants: ``w = w₀`` (set at the first step).

        Raises:
            ValueError: per-plant gains, ``K`` or ``w₀`` given for another number of plants.
        """
        for name, value, shared in (
            ("kp", self.kp, 0),
            ("ki", self.ki, 0),
            ("kd", self.kd, 0),
            ("output matrix K", self.output, 2),
            ("initial integral w₀", self.initial, 1),
        ):
            if value is not None and value.ndim > shared and value.shape[0] != batch:
                raise ValueError(f"{value.shape[0]} values of the {name} were given for a batch of {batch} plants")
        return SDSState(batch)

    def __call__(
        self, q: Tensor, period: float, task: Task, state: SDSState | None = None, *, disturbance: Tensor | None = None
    ) -> SDSOutput:
        """The control for sensed states ``q (B, n)``, held for ``period`` seconds.

        Args:
            q: ``(B, n)`` sensed states.
            period: the control period ``T`` in seconds.
            task: a :class:`~sensorimotor.tasks.Reach` task (its goal is the set point).
            state: the state returned by the last step (None: :meth:`start` a run of ``B`` plants).
            disturbance: must be None: PID has no SDS integrator input for the loop's ``integrator_noise``.

        Raises:
            ValueError: a disturbance (the loop's ``integrator_noise``), a task without a set point or
                with obstacles, a goal or ``K`` of the wrong size, a state made for another batch, a
                period that is not positive.
        """
        if disturbance is not None:
            raise ValueError(
                "PID has no SDS integrator: integrator_noise does not apply; use actuator_noise or sensor_noise"
            )
        if not period > 0:
            raise ValueError(f"the control period must be positive, got {period}")
        state = self.start(len(q)) if state is None else state
        if state.batch != len(q):
            raise ValueError(
                f"this PID state was made for {state.batch} plants; got a batch of shape {tuple(q.shape)}: "
                "start(batch) a new state for another batch"
            )
        y, speed, goal = self._measured(q, task)
        previous = state.previous
        if speed is None:  # first order: the backward difference of the measurement (0 before a period was sensed)
            speed = torch.zeros_like(y) if previous is None else (y - previous.q) / period
        error = goal - y
        kp, ki, kd = (k.to(q).reshape(-1, 1) for k in (self.kp, self.ki, self.kd))
        proportional = self._output(kp * error - kd * speed)
        w = self._initial(proportional) if state.w is None else state.w
        w = w + period * self._output(ki * error)
        u = proportional + w
        status = torch.full((len(q),), Status.OK.code, dtype=torch.long, device=q.device)
        return SDSOutput(u, w, torch.zeros_like(u), status, SDSState(state.batch, w, Sample(q, proportional, u)))

    def _measured(self, q: Tensor, task: Task) -> tuple[Tensor, Tensor | None, Tensor]:
        """The controlled coordinates ``y (B, r)``, their sensed speed (None: to difference), the set point ``r``."""
        if isinstance(task, Track):
            raise ValueError(
                "PID regulates to a set point; a Track task (a speed field with no goal) has none: "
                "give a Reach task (Task.reach or Task.hold)"
            )
        if not isinstance(task, Reach):
            raise ValueError(f"PID needs a Reach task with a goal, got {type(task).__name__}")
        if task.obstacles is not None or task.collision is not None:
            raise ValueError("PID steers straight at its set point and knows no obstacles: give a task without them")
        goal = task.goal.to(q)
        if task.order == 2:
            r = goal.shape[0]
            if q.shape[1] != 2 * r:
                raise ValueError(
                    f"a second-order goal of {r} coordinates needs states (θ, θ̇) of {2 * r}, got {q.shape[1]}"
                )
            return q[:, :r], q[:, r:], goal
        if goal.shape[0] != q.shape[1]:
            raise ValueError(f"the task's goal has {goal.shape[0]} components, the states have {q.shape[1]}")
        return q, None, goal

    def _output(self, x: Tensor) -> Tensor:
        """``K x (B, m)`` for ``x (B, r)``."""
        if self.output is None:
            return x
        k = self.output.to(x)
        if k.shape[-1] != x.shape[1]:
            raise ValueError(f"the output matrix K has {k.shape[-1]} columns, the error {x.shape[1]} components")
        return x @ k.T if k.ndim == 2 else torch.einsum("bmr,br->bm", k, x)

    def _initial(self, like: Tensor) -> Tensor:
        """``w₀`` as ``(B, m)`` like the controls ``like``."""
        if self.initial is None:
            return torch.zeros_like(like)
        w0 = self.initial.to(like)
        if w0.shape[-1] != like.shape[1]:
            raise ValueError(f"w₀ has {w0.shape[-1]} controls, the controller makes {like.shape[1]}")
        return w0.expand_as(like).clone()

    def __repr__(self) -> str:
        def show(k: Tensor) -> str:
            return f"{float(k):g}" if k.ndim == 0 else f"({len(k)},)"

        shape = "I" if self.output is None else f"{tuple(self.output.shape)}"
        return f"PID(kp={show(self.kp)}, ki={show(self.ki)}, kd={show(self.kd)}, K={shape})"
