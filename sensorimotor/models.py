"""Inverse models that SDS uses twice: ``Φ(q, v(q))`` and ``Φ(q, q̇)``.

Any object with the two methods of :class:`InverseModel` works. Three are provided:

* :class:`AnalyticModel` — the exact inverse of a (nominal) plant, ``u = Φ*(q, q̇)``, or its
  simplified inverse dynamics ``φ₀(θ, θ̈)`` for a second-order plant (chapter §3.2).
* :class:`PDAModel` — the PDA network. The planned use is the planner's descent to the task's
  goal (planner on) or the interneurons preset from ``v(q)`` (planner off, 1997 paper §5.3–5.4). The
  experienced use senses the plant through the retina twice, at the start and end of the last
  control period, and plans from the first image to the second (the pathway of 1997 paper §5.1).
* :class:`JointMapModel` — the PDA network over a robot's configuration space, ``Φ(θ, a) ≈ M(θ) a``.
"""

from __future__ import annotations

from typing import Protocol

import torch
from torch import Tensor

from pda import PDAController, Status
from sensorimotor.plants import Plant
from sensorimotor.tasks import Task


class InverseModel(Protocol):
    """The interface SDS needs from an inverse model."""

    def planned(self, q: Tensor, task: Task) -> tuple[Tensor, Tensor]:
        """``Φ(q, v(q))``: controls ``(B, m)`` for the task's speed field at ``q (B, n)``, and the
        planner status ``(B,)`` (:class:`pda.Status`)."""
        ...

    def experienced(self, before: Tensor, after: Tensor, period: float) -> Tensor:
        """``Φ(q, q̇)`` at ``q = before (B, n)`` for the velocity ``q̇ = (after − before) / period``."""
        ...

    def reset(self) -> None:
        """Forget any state kept between calls."""
        ...


def _ok(q: Tensor) -> Tensor:
    return torch.full((q.shape[0],), Status.OK.code, dtype=torch.long, device=q.device)


class AnalyticModel:
    """The inverse model of ``plant`` (usually the nominal, unperturbed plant).

    Args:
        plant: the plant whose inverse is the model.
        simplified: use ``plant.simplified_inverse`` (``φ₀(θ, θ̈) = M(θ) θ̈ + V(θ, 0)`` for the arm)
            instead of the exact inverse.

    For a state ``q = (θ, θ̇)`` the experienced velocity ``(q_k − q_{k−1}) / T`` holds the
    accelerations measured from the sensed speeds, ``(θ̇_k − θ̇_{k−1}) / T``.
    """

    def __init__(self, plant: Plant, simplified: bool = False):
        if simplified and not hasattr(plant, "simplified_inverse"):
            raise ValueError(f"{type(plant).__name__} has no simplified inverse dynamics")
        self.plant = plant
        self.inverse = plant.simplified_inverse if simplified else plant.inverse

    def planned(self, q: Tensor, task: Task) -> tuple[Tensor, Tensor]:
        return self.inverse(q, task.velocity(q)), _ok(q)

    def experienced(self, before: Tensor, after: Tensor, period: float) -> Tensor:
        return self.inverse(before, (after - before) / period)

    def reset(self) -> None:
        pass


class PDAModel:
    """The PDA network as an inverse model of a 2-D plant.

    Args:
        net: the network.
        plan: with a goal task, plan the field with the diffusion planner (re-run every call);
            if False, or for a speed-field task, preset the interneurons from ``v(q)``.
    """

    def __init__(self, net: PDAController, plan: bool = True):
        self.net, self.plan = net, plan
        self.reset()

    def planned(self, q: Tensor, task: Task) -> tuple[Tensor, Tensor]:
        if task.goal is None or not self.plan:
            return self.net.direction_command(q, task.velocity(q)).to(q.dtype), _ok(q)
        goal = task.goal.to(q).expand_as(q)
        initial = self._potential if self._potential is not None and len(self._potential) == len(q) else None
        obstacles = None if task.obstacles is None else task.obstacles.to(q.device)
        u, plan = self.net.plan_command(q, goal, task.speed, obstacles, initial, task.clearance)
        self._potential = plan.potential
        self.plans, self.sweeps = self.plans + len(q), self.sweeps + int(plan.iterations.sum())
        return u.to(q.dtype), plan.status

    def experienced(self, before: Tensor, after: Tensor, period: float) -> Tensor:
        return self.net.displacement_command(before, (after - before) / period, period).to(before.dtype)

    def learn(self, before: Tensor, after: Tensor, command: Tensor, rate: float) -> None:
        """Associate ``command (B, m)`` with the movement ``before → after (B, 2)`` (constant rate)."""
        self.net.learn(before, command, after, rate)

    def reset(self) -> None:
        self._potential: Tensor | None = None  # the last activity map, to warm-start "spreading"
        self.plans = self.sweeps = 0  # planned commands so far, and the spreading sweeps they took


class JointMapModel:
    """The PDA network as the simplified inverse dynamics of a mechanical plant (chapter §3.2, §4).

    The network senses the configuration ``θ = q[:, :n]`` (its retina covers the configuration
    space) and its interneurons are preset from an acceleration: ``Φ(θ, a) ≈ M(θ) a``, learnt by
    :func:`sensorimotor.joint_space.train_joint_map`. The planned use takes the acceleration part
    ``a`` of a second-order task's field ``v(q) = (s, a)``; the experienced use the acceleration
    measured from the sensed speeds, ``(θ̇_k − θ̇_{k−1}) / T``. Gravity, Coriolis forces and friction
    are not in the map: SDS's integrator and differencing absorb them.

    Args:
        net: a configuration-space network (``net.dim = n`` joints, ``m`` torques).
    """

    def __init__(self, net: PDAController):
        self.net = net

    def planned(self, q: Tensor, task: Task) -> tuple[Tensor, Tensor]:
        n = self.net.dim
        if task.order != 2:
            raise ValueError(
                "the configuration-space map drives second-order tasks (Task.reach with acceleration_gain)"
            )
        return self.net.direction_command(q[:, :n], task.velocity(q)[:, n:]).to(q.dtype), _ok(q)

    def experienced(self, before: Tensor, after: Tensor, period: float) -> Tensor:
        n = self.net.dim
        acceleration = (after[:, n:] - before[:, n:]) / period  # θ̈ = (θ̇_k − θ̇_{k−1}) / T
        return self.net.direction_command(before[:, :n], acceleration).to(before.dtype)

    def reset(self) -> None:
        pass
