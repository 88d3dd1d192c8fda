"""Inverse models that SDS uses twice: ``Φ(q, v(q))`` and ``Φ(q, q̇)``.

Any object with the two methods of :class:`InverseModel` works. Three are provided:

* :class:`AnalyticModel` — the exact inverse of a (nominal) plant, ``u = Φ*(q, q̇)``, or its
  simplified inverse dynamics ``φ₀(θ, θ̈)`` for a second-order plant (chapter §3.2).
* :class:`PDAModel` — the PDA network. The planned use is the planner's descent to the task's
  goal (planner on) or the interneurons preset from ``v(q)`` (planner off, 1997 paper §5.3–5.4). The
  experienced use senses the plant through the retina twice, at the start and end of the last
  control period, and plans from the first image to the second (the pathway of 1997 paper §5.1).
* :class:`JointMapModel` — the PDA network over a robot's configuration space, ``Φ(θ, a) ≈ M(θ) a``.

A model may also work out a control step's two uses at once (:class:`BothUsesModel`), which SDS
then asks for: the PDA model's are one batch of the network.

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


class BothUsesModel(InverseModel, Protocol):
    """An inverse model that can also work out a control step's two uses at once (faster than one
    after the other; the same to rounding): SDS calls it where it needs both."""

    def both_uses(
        self, q: Tensor, task: Task, memory: Any, before: Tensor, period: float
    ) -> tuple[Tensor, Tensor, Any, Tensor]:
        """:meth:`planned` at ``q (B, n)`` and :meth:`experienced` for ``before (B, n) → q``: the planned
        controls ``(B, m)``, their status ``(B,)``, the memory for the next step and the experienced
        controls ``(B, m)``."""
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


def _speed(q: Tensor, task: Reach) -> Tensor:
    """``(B, 1)`` the task's speed for states ``q (B, n)``."""
    return torch.full((len(q), 1), task.speed, dtype=q.dtype, device=q.device)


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
        memory = self._prepared(task, memory)
        if memory.prepared is not None:  # the local pathway
            u, status = self.net.steer(q, _speed(q, task), memory.prepared)
            return u.to(q.dtype), status, replace(memory, plans=memory.plans + len(q))
        goal = task.goal.to(q).expand_as(q)
        obstacles = None if task.obstacles is None else task.obstacles.to(q.device)
        u, plan = self.net.plan_command(q, goal, task.speed, obstacles, memory.potential, task.clearance)
        return u.to(q.dtype), plan.status, memory.after(plan.potential, plan.iterations)

    def experienced(self, before: Tensor, after: Tensor, period: float) -> Tensor:
        """The network's command for the movement ``before → after`` seen through the retina, ``(B, m)``."""
        return self.net.displacement_command(before, (after - before) / period, period).to(before.dtype)

    def both_uses(
        self, q: Tensor, task: Task, memory: PlanMemory, before: Tensor, period: float
    ) -> tuple[Tensor, Tensor, PlanMemory, Tensor]:
        """:meth:`planned` at ``q`` and :meth:`experienced` for ``before → q``: with the planner on a
        goal and the local pathway, one call of the network (:meth:`pda.PDAController.control_step`);
        one after the other where a subclass (the path follower) or the instance has uses of its own."""
        if isinstance(task, Reach) and self.plan and self._own_uses():
            memory = self._prepared(task, memory)
            if memory.prepared is not None:
                u, status, felt = self.net.control_step(q, _speed(q, task), memory.prepared, before, period)
                return u.to(q.dtype), status, replace(memory, plans=memory.plans + len(q)), felt.to(q.dtype)
        return (*self.planned(q, task, memory), self.experienced(before, q, period))

    def _own_uses(self) -> bool:
        """Whether :meth:`planned` and :meth:`experienced` are this class's, neither replaced."""
        kind = type(self)
        return (
            kind.planned is PDAModel.planned and kind.experienced is PDAModel.experienced
            and "planned" not in vars(self) and "experienced" not in vars(self)
        )  # fmt: skip

    def _prepared(self, task: Reach, memory: PlanMemory) -> PlanMemory:
        """``memory`` with the task's goal and obstacles prepared (once per task)."""
        if memory.task is task:
            return memory
        return replace(memory, task=task, prepared=self.net.prepare(task.goal, task.obstacles, task.clearance))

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

    With ``bias=True`` every node ``a`` also carries a torque ``b_a (m,)``, read out through the
    plant's gate, ``Φ(θ, a) = Σ_e x_e c_e + Σ_a g_a(θ) b_a``: a learnt gravity term ``≈ G(θ)``
    (0 until :meth:`learn` sets it; it cancels in SDS's difference ``D``).

    **Learning while controlling** (1997 paper §4: the *total* control with the actual movement;
    chapter Corollary 2.5: any adaptation mechanism). :meth:`learn` takes one step of the delta rule
    (error-correcting Hebbian learning, whose fixed point :class:`pda.least_squares.CommandFit` solves
    for babbling) on the network's own preset firing ``x_e = g_a [⟨θ̈, ê_e⟩]₊`` of the measured
    acceleration, each part normalised by its own features::

        ε = u − Φ(θ, θ̈),    c_e ← c_e + s η x_e ε / Σ_f x_f²,    b_a ← b_a + η g_a ε / Σ_c g_c²

    so one sample removes the fraction ``(s + 1) η`` of its error (``s η`` without the bias), which
    must lie in ``(0, 2)`` for the rule to be stable. The bias is thus not starved where ``‖θ̈‖`` is large;
    ``s`` (``map_share``) scales the commands' rate, and ``s = 0`` learns the gravity term alone,
    which leaves ``D`` (where the bias cancels) and so SDS's feedback as they were. On-line the
    error holds the Coriolis and friction torques too, which the map cannot hold and the delta rule
    then spreads over the commands.

    Args:
        net: a configuration-space network (``net.dim = n`` joints, ``m`` torques).
        bias: learn a torque per node as well (a gravity term).
        period: the control period ``T`` of the runs it learns from (s), to measure ``θ̈`` in
            :meth:`learn` (None: the model does not learn).
        map_share: ``s``, the commands' rate relative to the bias's (0: only the bias learns).
    """

    def __init__(self, net: PDAController, *, bias: bool = False, period: float | None = None, map_share: float = 1.0):
        if period is not None and not 0 < period < float("inf"):
            raise ValueError(f"the control period must be positive and finite (or None), got {period}")
        if not 0 <= map_share < float("inf"):
            raise ValueError(f"map_share must be a finite number >= 0, got {map_share}")
        if map_share == 0 and not bias:
            raise ValueError("with map_share=0 and no bias nothing would learn: set bias=True or map_share > 0")
        self.net, self.period, self.map_share = net, period, map_share
        commands = net.control.commands
        self.bias = commands.new_zeros(net.geometry.num_nodes, commands.shape[1]) if bias else None

    def planned(self, q: Tensor, task: Task, memory: None = None) -> tuple[Tensor, Tensor, None]:
        """The map's torques for the acceleration part ``a`` of the task's field, ``(B, m)``."""
        n = self.net.dim
        if task.order != 2:
            raise ValueError(
                "the configuration-space map drives second-order tasks (Task.reach with acceleration_gain)"
            )
        return self.torque(q[:, :n], task.velocity(q)[:, n:]), _ok(q), None

    def experienced(self, before: Tensor, after: Tensor, period: float) -> Tensor:
        """The map's torques for the acceleration measured from the sensed speeds, ``(B, m)``."""
        n = self.net.dim
        acceleration = (after[:, n:] - before[:, n:]) / period  # θ̈ = (θ̇_k − θ̇_{k−1}) / T
        return self.torque(before[:, :n], acceleration)

    def torque(self, theta: Tensor, acceleration: Tensor) -> Tensor:
        """``Φ(θ, a) (B, m)`` at configurations ``theta (B, n)`` for accelerations ``(B, n)``, the bias included."""
        u = self.net.direction_command(theta, acceleration).to(theta.dtype)
        if self.bias is not None:
            u = u + self.net.gate(theta).to(self.bias.dtype) @ self.bias
        return u

    def firing(self, theta: Tensor, acceleration: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """The preset pathway's activity at ``theta (B, n)`` for ``acceleration (B, n)``: the nodes
        ``(B, k)`` the plant can occupy and their gate ``(B, k)``, the interneurons leaving them
        ``(B, S)`` (``E`` pads) and their firing ``x_e = g_a [⟨a, ê_e⟩]₊ (B, S)`` (0 at the padding)."""
        graph = self.net.geometry.graph
        nodes = self.net.support_nodes(theta)
        gate = self.net.gate(theta).gather(1, nodes)
        edges = self.net.interneurons.leaving(nodes)
        directions = torch.cat([graph.directions(), graph.directions().new_zeros(1, self.net.dim)])  # E: padding
        along = (directions[edges] * acceleration[:, None, :].to(directions.dtype)).sum(2).clamp_min(0)
        fan = edges.shape[1] // nodes.shape[1]  # interneurons per node (out_edges' width)
        return nodes, gate, edges, gate.repeat_interleave(fan, dim=1).to(along.dtype) * along

    @torch.no_grad()
    def learn(self, before: Tensor, after: Tensor, command: Tensor, rate: float) -> None:
        """One delta-rule step (class docstring): the total torques ``command (B, m)`` applied over the
        period ``before → after (B, 2n)`` with the acceleration it produced.

        Raises:
            ValueError: the model has no control period, or a step ``(s + 1) η`` (``s η`` without the
                bias) outside ``(0, 2)`` (unstable).
        """
        if self.period is None:
            raise ValueError("this JointMapModel has no control period: build it with period=T to learn")
        removed = rate * (self.map_share + (self.bias is not None))  # the fraction of ε one sample removes
        if not (rate > 0 and 0 < removed < 2):
            raise ValueError(
                f"the delta rule removes (map_share + bias) · rate = {removed:g} of a sample's error; it must lie in "
                f"(0, 2) for the rule to be stable, with rate > 0 (got rate {rate}, map_share {self.map_share})"
            )
        n = self.net.dim
        theta, acceleration = before[:, :n], (after[:, n:] - before[:, n:]) / self.period
        nodes, gate, edges, x = self.firing(theta, acceleration)
        commands = self.net.control.commands
        error = command.to(commands.dtype) - self.torque(theta, acceleration).to(commands.dtype)  # ε = u − Φ(θ, θ̈)
        tiny = torch.finfo(commands.dtype).tiny
        step = self.map_share * rate * error / (x * x).sum(1, keepdim=True).clamp_min(tiny)  # (B, m): η ε / Σ x²
        live = edges < commands.shape[0]
        update = (x * live)[:, :, None].to(commands.dtype) * step[:, None, :]  # (B, S, m)
        commands.index_add_(0, edges.clamp_max(commands.shape[0] - 1).reshape(-1), update.reshape(-1, update.shape[2]))
        if self.bias is not None:
            step = rate * error / (gate * gate).sum(1, keepdim=True).clamp_min(tiny)  # η ε / Σ g²
            self.bias.index_add_(0, nodes.reshape(-1), (gate[:, :, None] * step[:, None, :]).reshape(-1, step.shape[1]))
