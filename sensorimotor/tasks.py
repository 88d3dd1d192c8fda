"""Control tasks: a speed field to track, or a goal to reach (SPEC §1).

A :class:`Task` gives the speed field ``v(q)`` that the analytic inverse model follows. With a
goal, the PDA network plans its own field instead (the planner's descent, SPEC §4); the task's
explicit field is then the straight line to the goal, ``v(q) ∝ goal − q`` (000 §5.5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from pda import _checks


@dataclass(frozen=True)
class Task:
    """What the plant should do.

    Attributes:
        velocity_field: ``(n,)`` constant speed field, or None for a goal task.
        goal: ``(n,)`` goal position, or None for a speed-field task.
        speed: the speed of the field towards the goal.
        tolerance: the goal counts as reached within this distance.
        obstacles: ``(1, H, W)`` occupancy image over the state space (1 = obstacle), or None.
        clearance: safety margin around obstacles, in retina pixels, for the planner.
    """

    velocity_field: Tensor | None = None
    goal: Tensor | None = None
    speed: float = 1.0
    tolerance: float = 0.05
    obstacles: Tensor | None = None
    clearance: int = 0

    def __post_init__(self):
        if (self.velocity_field is None) == (self.goal is None):
            raise ValueError("a task has either a constant velocity field or a goal, not both or neither")
        for name in ("velocity_field", "goal"):
            value = getattr(self, name)
            if value is not None:
                value = torch.as_tensor(value, dtype=torch.get_default_dtype())
                _checks.as_batch(name, value.reshape(1, -1))
                object.__setattr__(self, name, value.reshape(-1))
        if not (0 < self.speed < math.inf and 0 < self.tolerance < math.inf):
            raise ValueError(f"speed and tolerance must be positive and finite, got {self.speed} and {self.tolerance}")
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
        """Track the constant speed field ``v(q) = velocity`` (000 §5.3–5.4)."""
        return cls(velocity_field=torch.as_tensor(velocity, dtype=torch.get_default_dtype()))

    @classmethod
    def reach(cls, goal: Tensor | list[float], speed: float = 1.0, tolerance: float = 0.05, **kwargs) -> Task:
        """Move to ``goal`` at ``speed`` (000 §5.5), optionally around ``obstacles``."""
        goal = torch.as_tensor(goal, dtype=torch.get_default_dtype())
        return cls(goal=goal, speed=speed, tolerance=tolerance, **kwargs)

    def velocity(self, q: Tensor) -> Tensor:
        """The explicit speed field ``v(q) (B, n)`` at ``q (B, n)`` (zero on the goal)."""
        target = self.velocity_field if self.goal is None else self.goal
        if target.shape[0] != q.shape[1]:
            kind = "velocity field" if self.goal is None else "goal"
            raise ValueError(f"the task's {kind} has {target.shape[0]} components, the states have {q.shape[1]}")
        if self.goal is None:
            return self.velocity_field.to(q).expand_as(q)
        d = self.goal.to(q) - q
        return self.speed * d / d.norm(dim=1, keepdim=True).clamp_min(torch.finfo(q.dtype).tiny)

    def reached(self, q: Tensor) -> Tensor:
        """``(B,)`` True where ``q (B, n)`` is within ``tolerance`` of the goal (never for a field task)."""
        if self.goal is None:
            return torch.zeros(q.shape[0], dtype=torch.bool, device=q.device)
        return (q - self.goal.to(q)).norm(dim=1) <= self.tolerance

    def arrival(self, before: Tensor, after: Tensor) -> Tensor:
        """``(B,)`` fraction ``s ∈ [0, 1]`` of the straight segment ``before → after (B, n)`` at which
        it first comes within ``tolerance`` of the goal, ``inf`` where it does not (so a fast plant
        cannot jump over the goal between samples)."""
        never = torch.full((before.shape[0],), math.inf, dtype=before.dtype, device=before.device)
        if self.goal is None:
            return never
        # |d + s·δ|² = tol²  with  d = before − goal, δ = after − before: the smaller root
        d, step = before - self.goal.to(before), after - before
        a, b, c = (step * step).sum(1), 2 * (d * step).sum(1), (d * d).sum(1) - self.tolerance**2
        disc = b * b - 4 * a * c
        root = (-b - disc.clamp_min(0).sqrt()) / (2 * a).clamp_min(torch.finfo(d.dtype).tiny)
        s = torch.where(c <= 0, 0.0, root)
        return torch.where((c <= 0) | ((disc >= 0) & (s >= 0) & (s <= 1) & (a > 0)), s, never)

    def collides(self, q: Tensor, low: Tensor, high: Tensor) -> Tensor:
        """``(B,)`` True where ``q (B, 2)`` lies in an obstacle cell of the image over ``[low, high]``."""
        if self.obstacles is None:
            return torch.zeros(q.shape[0], dtype=torch.bool, device=q.device)
        image = self.obstacles[0].to(q.device)
        h, w = image.shape
        low, high = low.to(q), high.to(q)
        frac = (q - low) / (high - low)
        col = (frac[:, 0] * w).long().clamp(0, w - 1)
        row = ((1 - frac[:, 1]) * h).long().clamp(0, h - 1)  # row 0 is the top, as on the retina
        return image[row, col] >= 0.5
