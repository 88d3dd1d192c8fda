"""Inverse models that SDS uses twice: ``Φ(q, v(q))`` and ``Φ(q, q̇)``.

Any object with the two methods of :class:`InverseModel` works. Three are provided:

* :class:`AnalyticModel` — the exact inverse of a (nominal) plant, ``u = Φ*(q, q̇)``, or its
  simplified inverse dynamics ``φ₀(θ, θ̈)`` for a second-order plant (chapter §3.2).
* :class:`PDAModel` — the PDA network. The planned use is the planner's descent to the task's
  goal (planner on) or the interneurons preset from ``v(q)`` (planner off, 1997 paper §5.3–5.4). The
  experienced use senses the plant through the retina twice, at the start and end of the last
  control period, and plans from the first image to the second (the pathway of 1997 paper §5.1).
* :class:`JointMapModel` — the PDA network over a robot's configuration space, ``Φ(θ, a) ≈ M(θ) a``.

A model keeps no run-time state of its own: what it carries from one control step to the next
(the PDA model's last activity map, to warm-start spreading) is the ``memory`` that ``start``
makes and ``planned`` takes and returns; SDS threads it in its :class:`~sensorimotor.sds.SDSState`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Protocol, Self, runtime_checkable

import torch
from torch import Tensor

from pda import PDAController, Status
from pda.local import Prepared
from sensorimotor.plants import Plant, SupportsSimplifiedInverse
from sensorimotor.tasks import Reach, Task


class InverseModel(Protocol):
    """The interface SDS needs from an inverse model."""

    def start(self, batch: int) -> Any:
        """The model's memory at the start of a run of ``batch`` plants (None if it keeps none)."""
        ...

    def planned(self, q: Tensor, task: Task, memory: Any) -> tuple[Tensor, Tensor, Any]:
        """``Φ(q, v(q))``: controls ``(B, m)`` for the task's speed field at ``q (B, n)``, the
        planner status ``(B,)`` (:attr:`pda.Status.code`) and the memory for the next step."""
        ...

    def experienced(self, before: Tensor, after: Tensor, period: float) -> Tensor:
        """``Φ(q, q̇)`` at ``q = before (B, n)`` for the velocity ``q̇ = (after − before) / period``."""
        ...


@runtime_checkable
class LearningModel(InverseModel, Protocol):
    """An inverse model that also learns while it controls (SDS's ``learning_rate``)."""

    def learn(self, before: Tensor, after: Tensor, command: Tensor, rate: float) -> None:
        """Associate ``command (B, m)`` with the movement ``before → after (B, n)`` at ``rate``."""
        ...


class Stateless:
    """A model that carries nothing from one control step to the next."""

    def start(self, batch: int) -> None:
        """No memory."""
        return None


def _ok(q: Tensor) -> Tensor:
    return torch.full((q.shape[0],), Status.OK.code, dtype=torch.long, device=q.device)


class AnalyticModel(Stateless):
    """The inverse model of ``plant`` (usually the nominal, unperturbed plant).

    Args:
        plant: the plant whose inverse is the model.
        simplified: use ``plant.simplified_inverse`` (``φ₀(θ, θ̈) = M(θ) θ̈ + V(θ, 0)`` for the arm)
            instead of the exact inverse.

    For a state ``q = (θ, θ̇)`` the experienced velocity ``(q_k − q_{k−1}) / T`` holds the
    accelerations measured from the sensed speeds, ``(θ̇_k − θ̇_{k−1}) / T``.
    """

    def __init__(self, plant: Plant, simplified: bool = False):
        self.plant = plant
        self.inverse = plant.inverse
        if simplified:
            if not isinstance(plant, SupportsSimplifiedInverse):
                raise ValueError(f"{type(plant).__name__} has no simplified inverse dynamics")
            self.inverse = plant.simplified_inverse

    def planned(self, q: Tensor, task: Task, memory: None = None) -> tuple[Tensor, Tensor, None]:
        """The inverse at the task's field, ``Φ*(q, v(q)) (B, m)``; always ``OK``."""
        return self.inverse(q, task.velocity(q)), _ok(q), None

    def experienced(self, before: Tensor, after: Tensor, period: float) -> Tensor:
        """The inverse at the measured velocity, ``Φ*(q, (after − before) / T) (B, m)``."""
        return self.inverse(before, (after - before) / period)


@dataclass(frozen=True)
class PlanMemory:
    """What the PDA model carries between control steps.

    Attributes:
        potential: ``(B, K)`` the last activity map, to warm-start ``"spreading"`` (None: none yet).
        plans: planned commands so far (one per plant and step).
        sweeps: the spreading sweeps they took.
        task: the task the plans are for.
        prepared: its goal and obstacles prepared for the local pathway (:meth:`pda.PDAController.prepare`;
            None where the planner is iterative or sparse).
    """

    potential: Tensor | None = None
    plans: int = 0
    sweeps: int = 0
    task: Task | None = None
    prepared: Prepared | None = None

    def after(self, potential: Tensor, iterations: Tensor) -> Self:
        """The memory after a plan with ``potential (B, K)`` that took ``iterations (B,)`` sweeps."""
        return replace(
            self, potential=potential, plans=self.plans + len(potential), sweeps=self.sweeps + int(iterations.sum())
        )


class PDAModel:
    """The PDA network as an inverse model of a 2-D plant.

    Args:
        net: the network.
        plan: with a goal task, plan the field with the diffusion planner (re-run every call);
            if False, or for a speed-field task, preset the interneurons from ``v(q)``.
    """

    def __init__(self, net: PDAController, plan: bool = True):
        self.net, self.plan = net, plan

    def start(self, batch: int) -> PlanMemory:
        """No map yet: the first plan is solved cold."""
        return PlanMemory()

    def planned(self, q: Tensor, task: Task, memory: PlanMemory) -> tuple[Tensor, Tensor, PlanMemory]:
        """The planner's command towards the task's goal (or the preset field), ``(B, m)``."""
        if not isinstance(task, Reach) or not self.plan:
            return self.net.direction_command(q, task.velocity(q)).to(q.dtype), _ok(q), memory
        if memory.task is not task:  # a new task (or the first): its goal and obstacles, prepared once
            memory = replace(memory, task=task, prepared=self.net.prepare(task.goal, task.obstacles, task.clearance))
        if memory.prepared is not None:  # the local pathway
            speed = torch.full((len(q), 1), task.speed, dtype=q.dtype, device=q.device)
            u, status = self.net.steer(q, speed, memory.prepared)
            return u.to(q.dtype), status, replace(memory, plans=memory.plans + len(q))
        goal = task.goal.to(q).expand_as(q)
        obstacles = None if task.obstacles is None else task.obstacles.to(q.device)
        u, plan = self.net.plan_command(q, goal, task.speed, obstacles, memory.potential, task.clearance)
        return u.to(q.dtype), plan.status, memory.after(plan.potential, plan.iterations)

    def experienced(self, before: Tensor, after: Tensor, period: float) -> Tensor:
        """The network's command for the movement ``before → after`` seen through the retina, ``(B, m)``."""
        return self.net.displacement_command(before, (after - before) / period, period).to(before.dtype)

    def learn(self, before: Tensor, after: Tensor, command: Tensor, rate: float) -> None:
        """Associate ``command (B, m)`` with the movement ``before → after (B, 2)`` (constant rate)."""
        self.net.learn(before, command, after, rate)


class JointMapModel(Stateless):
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

    def planned(self, q: Tensor, task: Task, memory: None = None) -> tuple[Tensor, Tensor, None]:
        """The map's torques for the acceleration part ``a`` of the task's field, ``(B, m)``."""
        n = self.net.dim
        if task.order != 2:
            raise ValueError(
                "the configuration-space map drives second-order tasks (Task.reach with acceleration_gain)"
            )
        return self.net.direction_command(q[:, :n], task.velocity(q)[:, n:]).to(q.dtype), _ok(q), None

    def experienced(self, before: Tensor, after: Tensor, period: float) -> Tensor:
        """The map's torques for the acceleration measured from the sensed speeds, ``(B, m)``."""
        n = self.net.dim
        acceleration = (after[:, n:] - before[:, n:]) / period  # θ̈ = (θ̇_k − θ̇_{k−1}) / T
        return self.net.direction_command(before[:, :n], acceleration).to(before.dtype)
