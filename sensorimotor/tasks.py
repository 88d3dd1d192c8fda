"""Control tasks: a speed field to track, or a goal to reach.

A :class:`Task` gives the speed field ``v(q)`` that the analytic inverse model follows. With a
goal, the PDA network plans its own field instead (the planner's descent); the task's
explicit field is then one of

* the straight line to the goal at constant ``speed``, ``v(q) = speed · (goal − q)/‖goal − q‖``
  (1997 paper §5.5);
* with ``gain=Λ``, the proportional field ``v(q) = Λ (goal − q)`` (the bioreactor's, chapter §3.1);
* with ``acceleration_gain=Λ_a`` as well, a second-order task for a plant with state
  ``q = (θ, θ̇)`` and a configuration ``goal = θ_d``: the configuration-space speed field
  ``s(θ) = Λ (θ_d − θ)`` and the acceleration field ``a(θ, θ̇) = Λ_a (s(θ) − θ̇)`` make the
  state-space field ``v(q) = (s, a)`` (chapter §3.2). The goal state is ``(θ_d, 0)``.
  A planned ``field`` ``s(θ)`` (e.g. around obstacles, :mod:`sensorimotor.reach`) may take the
  place of ``Λ (θ_d − θ)``.

Obstacles are an occupancy image over a 2-D state space, or, for any plant, a ``collision`` test
of states (a robot's links against a scene).

A :class:`Schedule` switches between tasks at given times (set-point changes).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor

from pda import checks


@dataclass(frozen=True)
class Task:
    """What the plant should do.

    Attributes:
        velocity_field: ``(n,)`` constant speed field, or None for a goal task.
        goal: ``(n,)`` goal position, or None for a speed-field task.
        speed: the speed of the straight field towards the goal.
        tolerance: the goal counts as reached within this distance of the goal state (None: never;
            a set point to hold).
        obstacles: ``(1, H, W)`` occupancy image over the state space (1 = obstacle), or None.
        clearance: safety margin around obstacles, in retina pixels, for the planner.
        gain: ``Λ`` of the proportional field ``Λ (goal − q)`` (None: the straight field).
        acceleration_gain: ``Λ_a`` of a second-order task (None: first order).
        field: the configuration-space speed field ``s(θ) (B, n)`` of a second-order task, for
            configurations ``θ (B, n)``, instead of ``gain · (goal − θ)``.
        collision: ``(B,)`` True for states ``q (B, state_dim)`` in collision, or None (then the
            obstacle image, if any, decides).
    """

    velocity_field: Tensor | None = None
    goal: Tensor | None = None
    speed: float = 1.0
    tolerance: float | None = 0.05
    obstacles: Tensor | None = None
    clearance: int = 0
    gain: float | None = None
    acceleration_gain: float | None = None
    field: Callable[[Tensor], Tensor] | None = None
    collision: Callable[[Tensor], Tensor] | None = None

    def __post_init__(self):
        if (self.velocity_field is None) == (self.goal is None):
            raise ValueError("a task has either a constant velocity field or a goal, not both or neither")
        for name in ("velocity_field", "goal"):
            value = getattr(self, name)
            if value is not None:
                value = torch.as_tensor(value, dtype=torch.float64)  # kept exact; cast to the states' dtype in use
                checks.as_batch(name, value.reshape(1, -1))
                object.__setattr__(self, name, value.reshape(-1))
        if not (0 < self.speed < math.inf and (self.tolerance is None or 0 < self.tolerance < math.inf)):
            raise ValueError(
                f"speed and tolerance must be positive and finite (tolerance may be None), "
                f"got {self.speed} and {self.tolerance}"
            )
        for name in ("gain", "acceleration_gain"):
            value = getattr(self, name)
            if value is not None and not (self.goal is not None and 0 < value < math.inf):
                raise ValueError(f"{name} must be positive and finite, and needs a goal; got {value}")
        if self.acceleration_gain is not None and self.gain is None and self.field is None:
            raise ValueError("a second-order task (acceleration_gain) needs the position gain `gain` or a `field`")
        if self.field is not None and self.acceleration_gain is None:
            raise ValueError("a configuration-space field drives a second-order task: give acceleration_gain too")
        if self.collision is not None and self.obstacles is not None:
            raise ValueError("give an obstacle image or a collision test, not both")
        if self.obstacles is not None:
            obstacles = torch.as_tensor(self.obstacles, dtype=torch.get_default_dtype())
            if obstacles.ndim == 2:
                obstacles = obstacles[None]
            if obstacles.ndim != 3 or obstacles.shape[0] != 1:
                raise ValueError(f"obstacles must be one (H, W) image, got shape {tuple(obstacles.shape)}")
            object.__setattr__(self, "obstacles", obstacles)
        if self.clearance < 0:
            raise ValueError(f"clearance must be a non-negative number of pixels, got {self.clearance}")

    @classmethod
    def track(cls, velocity: Tensor | list[float]) -> Task:
        """Track the constant speed field ``v(q) = velocity`` (1997 paper §5.3–5.4)."""
        return cls(velocity_field=torch.as_tensor(velocity, dtype=torch.float64))

    @classmethod
    def reach(cls, goal: Tensor | list[float], speed: float = 1.0, tolerance: float | None = 0.05, **kwargs) -> Task:
        """Move to ``goal`` at ``speed`` (1997 paper §5.5), optionally around ``obstacles``; ``gain`` and
        ``acceleration_gain`` choose the proportional or the second-order field instead."""
        goal = torch.as_tensor(goal, dtype=torch.float64)
        return cls(goal=goal, speed=speed, tolerance=tolerance, **kwargs)

    @classmethod
    def hold(cls, setpoint: Tensor | list[float], gain: float) -> Task:
        """Drive to and hold ``setpoint`` along ``v(q) = gain · (setpoint − q)``; never ends."""
        return cls.reach(setpoint, tolerance=None, gain=gain)

    @property
    def order(self) -> int:
        """1, or 2 for a second-order task."""
        return 1 if self.acceleration_gain is None else 2

    def at(self, t: float) -> Task:
        """The task in force at time ``t``: this one (a :class:`Schedule` switches)."""
        return self

    @property
    def phases(self) -> tuple[tuple[float, Task], ...]:
        """``((0, self),)``: a task is a schedule of one phase."""
        return ((0.0, self),)

    def goal_state(self, q: Tensor) -> Tensor:
        """``(n,)`` the goal in state space: the goal, or ``(θ_d, 0)`` for a second-order task."""
        goal = self.goal.to(q)
        if self.order == 2:
            goal = torch.cat([goal, torch.zeros_like(goal)])
        if goal.shape[0] != q.shape[1]:
            raise ValueError(f"the task's goal state has {goal.shape[0]} components, the states have {q.shape[1]}")
        return goal

    def velocity(self, q: Tensor) -> Tensor:
        """The explicit speed field ``v(q) (B, n)`` at ``q (B, n)`` (zero on the goal)."""
        if self.goal is None:
            if self.velocity_field.shape[0] != q.shape[1]:
                raise ValueError(
                    f"the task's velocity field has {self.velocity_field.shape[0]} components, "
                    f"the states have {q.shape[1]}"
                )
            return self.velocity_field.to(q).expand_as(q)
        goal = self.goal_state(q)
        if self.order == 2:
            n = self.goal.shape[0]
            # s(θ) = Λ (θ_d − θ), or the planned field
            s = self.gain * (goal[:n] - q[:, :n]) if self.field is None else self.field(q[:, :n])
            return torch.cat([s, self.acceleration_gain * (s - q[:, n:])], dim=1)  # a = Λ_a (s − θ̇)
        d = goal - q
        if self.gain is not None:
            return self.gain * d
        return self.speed * d / d.norm(dim=1, keepdim=True).clamp_min(torch.finfo(q.dtype).tiny)

    def reached(self, q: Tensor) -> Tensor:
        """``(B,)`` True where ``q (B, n)`` is within ``tolerance`` of the goal state (never for a
        field task or a set point)."""
        if self.goal is None or self.tolerance is None:
            return torch.zeros(q.shape[0], dtype=torch.bool, device=q.device)
        return (q - self.goal_state(q)).norm(dim=1) <= self.tolerance

    def arrival(self, before: Tensor, after: Tensor) -> Tensor:
        """``(B,)`` fraction ``s ∈ [0, 1]`` of the straight segment ``before → after (B, n)`` at which
        it first comes within ``tolerance`` of the goal, ``inf`` where it does not (so a fast plant
        cannot jump over the goal between samples)."""
        never = torch.full((before.shape[0],), math.inf, dtype=before.dtype, device=before.device)
        if self.goal is None or self.tolerance is None:
            return never
        # |d + s·δ|² = tol²  with  d = before − goal, δ = after − before: the smaller root
        d, step = before - self.goal_state(before), after - before
        a, b, c = (step * step).sum(1), 2 * (d * step).sum(1), (d * d).sum(1) - self.tolerance**2
        disc = b * b - 4 * a * c
        root = (-b - disc.clamp_min(0).sqrt()) / (2 * a).clamp_min(torch.finfo(d.dtype).tiny)
        s = torch.where(c <= 0, 0.0, root)
        return torch.where((c <= 0) | ((disc >= 0) & (s >= 0) & (s <= 1) & (a > 0)), s, never)

    def collides(self, q: Tensor, low: Tensor, high: Tensor) -> Tensor:
        """``(B,)`` True where ``q (B, n)`` is in collision: the task's ``collision`` test, or
        (``n = 2``) an obstacle cell of the image over ``[low, high]``."""
        if self.collision is not None:
            return self.collision(q)
        if self.obstacles is None:
            return torch.zeros(q.shape[0], dtype=torch.bool, device=q.device)
        image = self.obstacles[0].to(q.device)
        h, w = image.shape
        low, high = low.to(q), high.to(q)
        frac = (q - low) / (high - low)
        col = (frac[:, 0] * w).long().clamp(0, w - 1)
        row = ((1 - frac[:, 1]) * h).long().clamp(0, h - 1)  # row 0 is the top, as on the retina
        return image[row, col] >= 0.5


@dataclass(frozen=True)
class Schedule:
    """Tasks that take over at given times: ``Schedule(((0, a), (50, b)))`` runs ``a`` until
    ``t = 50``, then ``b`` (set-point changes, chapter §3.1).

    Attributes:
        phases: ``(start, task)`` pairs, the first starting at 0, starts increasing.
    """

    phases: tuple[tuple[float, Task], ...]

    def __post_init__(self):
        starts = [start for start, _ in self.phases]
        if not starts or starts[0] != 0 or any(b <= a for a, b in zip(starts, starts[1:])):
            raise ValueError(f"a schedule needs phases starting at 0 with increasing start times, got {starts}")
        if not all(isinstance(task, Task) for _, task in self.phases):
            raise TypeError("every phase of a schedule must be a Task")

    def at(self, t: float) -> Task:
        """The task in force at time ``t``."""
        return [task for start, task in self.phases if start <= t + 1e-9][-1]
