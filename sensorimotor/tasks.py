"""Control tasks: a speed field to track, or a goal to reach.

A :class:`Task` gives the speed field ``v(q)`` that the analytic inverse model follows. It is one of
two kinds: a :class:`Track` task (``Task.track``), a constant field, or a :class:`Reach` task
(``Task.reach``, ``Task.hold``) with a goal. With a goal, the PDA network plans its own field
instead (the planner's descent); the task's explicit field is then one of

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

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor

from pda import checks
from pda.arrays import Array, cast, clamp, namespace, tiny


@dataclass(frozen=True, kw_only=True)
class Task:
    """What the plant should do: a :class:`Track` or a :class:`Reach` task (made by
    :meth:`track`, :meth:`reach` or :meth:`hold`), with what both kinds share.

    Attributes:
        obstacles: ``(1, H, W)`` occupancy image over the state space (1 = obstacle), or None.
        clearance: safety margin around obstacles, in retina pixels, for the planner.
        collision: ``(B,)`` True for states ``q (B, state_dim)`` in collision, or None (then the
            obstacle image, if any, decides).
    """

    obstacles: Tensor | None = None
    clearance: int = 0
    collision: Callable[[Tensor], Tensor] | None = None

    def __post_init__(self):
        if type(self) is Task:
            raise TypeError("a Task is either a Track (Task.track: a constant velocity field) or a Reach (Task.reach)")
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

    @staticmethod
    def track(velocity: Tensor | list[float], **kwargs) -> Track:
        """Track the constant speed field ``v(q) = velocity`` (1997 paper §5.3–5.4)."""
        return Track(velocity_field=torch.as_tensor(velocity, dtype=torch.float64), **kwargs)

    @staticmethod
    def reach(goal: Tensor | list[float], speed: float = 1.0, tolerance: float | None = 0.05, **kwargs) -> Reach:
        """Move to ``goal`` at ``speed`` (1997 paper §5.5), optionally around ``obstacles``; ``gain`` and
        ``acceleration_gain`` choose the proportional or the second-order field instead."""
        return Reach(goal=torch.as_tensor(goal, dtype=torch.float64), speed=speed, tolerance=tolerance, **kwargs)

    @staticmethod
    def hold(setpoint: Tensor | list[float], gain: float) -> Reach:
        """Drive to and hold ``setpoint`` along ``v(q) = gain · (setpoint − q)``; never ends."""
        return Task.reach(setpoint, tolerance=None, gain=gain)

    @property
    def order(self) -> int:
        """1, or 2 for a second-order task."""
        return 1

    def at(self, t: float) -> Task:
        """The task in force at time ``t``: this one (a :class:`Schedule` switches)."""
        return self

    @property
    def phases(self) -> tuple[tuple[float, Task], ...]:
        """``((0, self),)``: a task is a schedule of one phase."""
        return ((0.0, self),)

    def velocity(self, q: Tensor) -> Tensor:
        """The explicit speed field ``v(q) (B, n)`` at ``q (B, n)``."""
        raise NotImplementedError

    def reached(self, q: Tensor) -> Tensor:
        """``(B,)`` True where ``q (B, n)`` has reached the goal: never, but for a :class:`Reach` task.

        This, :meth:`arrival` and :meth:`collides` take numpy arrays too (the closed loop's small
        batches, :mod:`pda.arrays`)."""
        return namespace(q).zeros_like(q[:, 0], dtype=bool)

    def arrival(self, before: Tensor, after: Tensor) -> Tensor:
        """``(B,)`` fraction of the segment ``before → after (B, n)`` at which it reaches the goal:
        ``inf`` (never), but for a :class:`Reach` task."""
        return namespace(before).full_like(before[:, 0], math.inf)

    @property
    def takes_arrays(self) -> bool:
        """Whether :meth:`reached`, :meth:`arrival` and :meth:`collides` (and a goal's ``goal_state``)
        are the library's own, which take numpy arrays too (a subclass that overrides one may not)."""
        names = ("reached", "arrival", "collides", "goal_state")
        own = {getattr(kind, name) for kind in (Task, Reach) for name in names if hasattr(kind, name)}
        return all(getattr(type(self), name, None) in own | {None} for name in names)

    @property
    def has_obstacles(self) -> bool:
        """Whether anything can collide: an obstacle image or a collision test (else :meth:`collides`
        is all False, and the closed loop skips it; a subclass that overrides one overrides both)."""
        return self.collision is not None or self.obstacles is not None

    def collides(self, q: Tensor, low: Tensor, high: Tensor) -> Tensor:
        """``(B,)`` True where ``q (B, n)`` is in collision: the task's ``collision`` test, or
        (``n = 2``) an obstacle cell of the image over ``[low, high]``."""
        if self.collision is not None:  # a test written for tensors
            return self.collision(q) if isinstance(q, Tensor) else self.collision(torch.from_numpy(q)).numpy()
        xp = namespace(q)
        if self.obstacles is None:
            return xp.zeros_like(q[:, 0], dtype=bool)
        image: Array = self.obstacles[0]
        if xp is torch:
            image, low, high = image.to(q.device), low.to(q), high.to(q)
        else:
            image = image.numpy()
        h, w = image.shape
        frac = (q - low) / (high - low)
        col = clamp(cast(frac[:, 0] * w, xp.int64), 0, w - 1)
        row = clamp(cast((1 - frac[:, 1]) * h, xp.int64), 0, h - 1)  # row 0 is the top, as on the retina
        return image[row, col] >= 0.5


def _vector(name: str, value) -> Tensor:
    """``(n,)`` float64 copy of a finite vector (kept exact; cast to the states' dtype in use)."""
    value = torch.as_tensor(value, dtype=torch.float64).clone()  # never the caller's own tensor
    checks.as_batch(name, value.reshape(1, -1))
    return value.reshape(-1)


@dataclass(frozen=True, kw_only=True)
class Track(Task):
    """Track a constant speed field (1997 paper §5.3–5.4); never ends.

    Attributes:
        velocity_field: ``(n,)`` the speed field ``v(q)``, the same everywhere.
    """

    velocity_field: Tensor

    def __post_init__(self):
        super().__post_init__()
        object.__setattr__(self, "velocity_field", _vector("velocity_field", self.velocity_field))

    def velocity(self, q: Tensor) -> Tensor:
        """The constant field, ``(B, n)``."""
        if self.velocity_field.shape[0] != q.shape[1]:
            raise ValueError(
                f"the task's velocity field has {self.velocity_field.shape[0]} components, the states have {q.shape[1]}"
            )
        return self.velocity_field.to(q).expand_as(q)


@dataclass(frozen=True, kw_only=True)
class Reach(Task):
    """Reach (or hold) a goal.

    Attributes:
        goal: ``(n,)`` goal position (a configuration ``θ_d`` for a second-order task).
        speed: the speed of the straight field towards the goal.
        tolerance: the goal counts as reached within this distance of the goal state (None: never;
            a set point to hold).
        gain: ``Λ`` of the proportional field ``Λ (goal − q)`` (None: the straight field).
        acceleration_gain: ``Λ_a`` of a second-order task (None: first order).
        field: the configuration-space speed field ``s(θ) (B, n)`` of a second-order task, for
            configurations ``θ (B, n)``, instead of ``gain · (goal − θ)``.
    """

    goal: Tensor
    speed: float = 1.0
    tolerance: float | None = 0.05
    gain: float | None = None
    acceleration_gain: float | None = None
    field: Callable[[Tensor], Tensor] | None = None
    _goal_states: dict = dataclasses.field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self):
        super().__post_init__()
        object.__setattr__(self, "goal", _vector("goal", self.goal))
        if not (0 < self.speed < math.inf and (self.tolerance is None or 0 < self.tolerance < math.inf)):
            raise ValueError(
                f"speed and tolerance must be positive and finite (tolerance may be None), "
                f"got {self.speed} and {self.tolerance}"
            )
        for name, value in (("gain", self.gain), ("acceleration_gain", self.acceleration_gain)):
            if value is not None and not 0 < value < math.inf:
                raise ValueError(f"{name} must be positive and finite; got {value}")
        if self.acceleration_gain is not None and self.gain is None and self.field is None:
            raise ValueError("a second-order task (acceleration_gain) needs the position gain `gain` or a `field`")
        if self.field is not None and self.acceleration_gain is None:
            raise ValueError("a configuration-space field drives a second-order task: give acceleration_gain too")

    @property
    def order(self) -> int:
        """1, or 2 for a second-order task."""
        return 1 if self.acceleration_gain is None else 2

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_goal_states": {}}  # pickles and copies make their goal states when used

    def goal_state(self, q: Tensor) -> Tensor:
        """``(n,)`` the goal in state space: the goal, or ``(θ_d, 0)`` for a second-order task (made
        once per dtype and device of ``q``)."""
        key = (type(q), q.dtype, q.device if isinstance(q, Tensor) else None)
        goal = self._goal_states.get(key)
        if goal is None:
            goal = self.goal.to(q) if isinstance(q, Tensor) else self.goal.numpy().astype(q.dtype)
            if self.order == 2:
                goal = namespace(q).concatenate([goal, namespace(q).zeros_like(goal)])
            self._goal_states[key] = goal
        if goal.shape[0] != q.shape[1]:
            raise ValueError(f"the task's goal state has {goal.shape[0]} components, the states have {q.shape[1]}")
        return goal

    def velocity(self, q: Tensor) -> Tensor:
        """The explicit speed field ``v(q) (B, n)`` at ``q (B, n)`` (zero on the goal)."""
        goal = self.goal_state(q)
        if self.acceleration_gain is not None:
            n = self.goal.shape[0]
            # s(θ) = Λ (θ_d − θ), or the planned field
            if self.field is not None:
                s = self.field(q[:, :n])
            else:
                assert self.gain is not None  # __post_init__: a second-order task has a gain or a field
                s = self.gain * (goal[:n] - q[:, :n])
            return torch.cat([s, self.acceleration_gain * (s - q[:, n:])], dim=1)  # a = Λ_a (s − θ̇)
        d = goal - q
        if self.gain is not None:
            return self.gain * d
        return self.speed * d / d.norm(dim=1, keepdim=True).clamp_min(torch.finfo(q.dtype).tiny)

    def reached(self, q: Tensor) -> Tensor:
        """``(B,)`` True where ``q (B, n)`` is within ``tolerance`` of the goal state (never for a set point)."""
        if self.tolerance is None:
            return super().reached(q)
        d = q - self.goal_state(q)
        return namespace(q).sqrt((d * d).sum(1)) <= self.tolerance

    def arrival(self, before: Tensor, after: Tensor) -> Tensor:
        """``(B,)`` fraction ``s ∈ [0, 1]`` of the straight segment ``before → after (B, n)`` at which
        it first comes within ``tolerance`` of the goal, ``inf`` where it does not (so a fast plant
        cannot jump over the goal between samples)."""
        never = super().arrival(before, after)
        if self.tolerance is None:
            return never
        # |d + s·δ|² = tol²  with  d = before − goal, δ = after − before: the smaller root
        xp = namespace(before)
        d, step = before - self.goal_state(before), after - before
        a, dd = (step * step).sum(1), (d * d).sum(1)
        if not bool((dd <= (self.tolerance + xp.sqrt(a)) ** 2).any()):  # |d| − |δ| > tol: no segment comes near
            return never
        b, c = 2 * (d * step).sum(1), dd - self.tolerance**2
        disc = b * b - 4 * a * c
        root = (-b - xp.sqrt(clamp(disc, 0))) / clamp(2 * a, tiny(d.dtype))
        s = xp.where(c <= 0, 0.0, root)
        return xp.where((c <= 0) | ((disc >= 0) & (s >= 0) & (s <= 1) & (a > 0)), s, never)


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
