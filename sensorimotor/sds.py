"""Static and dynamic state feedback (SDS, 1997 paper §3, Fig. 1; chapter §2, Figs. 1–3).

One inverse model ``Φ`` is used twice, at the planned and at the experienced speed, and the
difference ``D = Φ(q, v(q)) − Φ(q, q̇)`` is integrated into the compensatory signal ``w``::

    u = u_f + w,    ẇ = λ D − σ w,    ‖w‖ ≤ w_max

The feedforward ``u_f`` is the model at the planned speed, ``u_f = Φ(q, v(q))`` (first-order
plants, the chapter's Theorem 2.3, Fig. 2), or, with ``differencing=Λ_f``, the difference itself,
``u_f = Λ_f D`` (plants of any order, the chapter's Theorem 2.4, Fig. 3: no estimate of the drift is
needed). For a second-order plant with state ``q = (θ, θ̇)`` the task's field is ``v(q) = (s, a)``
and the model is the simplified inverse dynamics ``φ₀(θ, θ̈)``, so ``D = φ₀(θ, a) − φ₀(θ, θ̈)``
with ``θ̈`` measured from the sensed speeds. Non-adaptive computed torque is the same object
with the feedback off (:func:`computed_torque`).

With ``learning_rate=η`` the model also learns while it controls: every period the
movement ``q_{k-1} → q_k`` is associated with the **total** control ``u_{k-1}`` (feedforward plus
compensation) that produced it, so the feedforward map absorbs what ``w`` had to make up for.

``σ`` (a leaky integrator) and ``w_max`` (projection onto a ball) are the open directions the
papers name for keeping ``w`` bounded under fast changes; both are off by default. With gain
``λ = 0`` (feedback off) the same object is the feedforward controller ``u = Φ(q, v(q))``; the
gain may differ from plant to plant in a batch.

In sampled time (control period ``T``, zero-order hold) the difference is formed at the previous
sample ``q_{k-1}``: what was planned there against what the inverse model says the motion
``q_{k-1} → q_k`` took, and held over the period::

    w_k = w_{k-1} + T (λ [Φ(q_{k-1}, v(q_{k-1})) − Φ(q_{k-1}, (q_k − q_{k-1}) / T)] − σ w_{k-1})

For constant fields and an exact model this gives Proposition 2's limits for ``0 < λT < 2``.
The differencing feedforward uses the latest difference, ``u_k = Λ_f D_k + w_k`` (0 in the first
period, before anything was sensed).

The controller holds no run-time state: ``w``, the previous sample and the model's own memory (a
warm-start map, a follower's node) are an explicit :class:`SDSState`, passed in and returned::

    state = controller.start(batch)
    out = controller(q, period, task, state)   # out.u, out.w, out.state

Two conventions for the gain: a continuous-time ``λ`` (1/s) adds ``λ T D`` per control
period, so the controller does not change with the sampling rate; ``per_step=True`` adds ``λ D``
per control step, as the chapter's integrator did, so faster sampling means a stronger controller.

The gain may also depend on the error (:class:`ErrorGain`, the 1997 paper §6's "state dependent
gain"): high while the difference ``D`` is large, low once it is small, so that a large error is
absorbed fast while small noise is not amplified by the high gain.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import torch
from torch import Tensor

from sensorimotor.models import InverseModel, LearningModel
from sensorimotor.tasks import Task


@dataclass(frozen=True)
class Sample:
    """What SDS keeps of the last control instant: the sensed ``q (B, n)``, the planned
    ``Φ(q, v(q)) (B, m)`` there, and the control ``u (B, m)`` applied from it."""

    q: Tensor
    planned: Tensor
    applied: Tensor


@dataclass(frozen=True)
class SDSState:
    """The run-time state of an SDS controller over a batch of ``batch`` plants.

    Attributes:
        batch: the number of plants this state was made for; another batch is refused.
        w: ``(B, m)`` compensation signal (None before the first control step).
        previous: the last control instant (None before the first).
        memory: the model's own run-time state, as its ``start``/``planned`` return it.
    """

    batch: int
    w: Tensor | None = None
    previous: Sample | None = None
    memory: Any = None


@dataclass
class SDSOutput:
    """One control step: control ``u (B, m)``, compensation ``w (B, m)``, feedforward ``(B, m)``,
    planner status ``(B,)`` (:attr:`pda.Status.code`), the state to pass to the next step and the
    gains ``λ (B,)`` the integrator used in this step (None where it did not run: the first step, or
    the feedback off)."""

    u: Tensor
    w: Tensor
    feedforward: Tensor
    status: Tensor
    state: SDSState
    gain: Tensor | None = None


def _gains(name: str, value: float | Tensor, *, positive: bool = False) -> Tensor:
    """``value`` as a tensor of gains: a finite number >= 0 (> 0 if ``positive``) or ``(B,)`` of them."""
    gain = torch.as_tensor(value, dtype=torch.float64)  # exact; cast to the states' dtype in use
    low_ok = bool((gain > 0).all()) if positive else bool((gain >= 0).all())
    if gain.ndim > 1 or not bool(torch.isfinite(gain).all()) or not low_ok:
        allowed = "> 0" if positive else ">= 0"
        raise ValueError(f"{name} must be a finite number {allowed} or a (B,) tensor of them, got {value}")
    return gain


@dataclass(frozen=True)
class ErrorGain:
    """A gain that rises while the error is large (1997 paper §6: "a state dependent gain would
    reduce sensitivity to noise"), from the current difference ``D (B, m)`` of each plant::

        λ = low + (high − low) · ‖D‖² / (‖D‖² + scale²)

    ``λ ≈ low`` while ``‖D‖ ≪ scale`` (noise is integrated at the low gain), ``λ → high`` while
    ``‖D‖ ≫ scale`` (a large error is absorbed at the high gain). No hidden state: the gain is a
    function of this step's ``D``. ``low = high`` is the fixed gain.

    Attributes:
        low: the gain at ``D = 0``: a number >= 0, or ``(B,)`` one per plant.
        high: the gain as ``‖D‖ → ∞``: ``>= low``, a number or ``(B,)``.
        scale: ``‖D‖`` (control units) at which the gain is half way: a number > 0, or ``(B,)``.
    """

    low: float | Tensor
    high: float | Tensor
    scale: float | Tensor

    def __post_init__(self):
        values = {
            "low": _gains("the low gain", self.low),
            "high": _gains("the high gain", self.high),
            "scale": _gains("the error scale", self.scale, positive=True),
        }
        sizes = {name: len(v) for name, v in values.items() if v.ndim}
        if len(set(sizes.values())) > 1:
            raise ValueError(f"low, high and scale are given for different numbers of plants: {sizes}")
        if bool((values["high"] < values["low"]).any()):
            raise ValueError(f"the high gain must be >= the low gain, got low = {self.low}, high = {self.high}")
        for name, value in values.items():
            object.__setattr__(self, name, value)

    @property
    def batch(self) -> int | None:
        """The number of plants the gains are given for (None: shared by all)."""
        sizes = [len(v) for v in map(torch.as_tensor, (self.low, self.high, self.scale)) if v.ndim]
        return sizes[0] if sizes else None

    @property
    def peak(self) -> float:
        """The largest gain it can give, ``max high``."""
        return float(torch.as_tensor(self.high).max())

    def __call__(self, difference: Tensor) -> Tensor:
        """The gains ``λ (B,)`` for the differences ``D (B, m)``."""
        low, high, scale = (torch.as_tensor(x).to(difference) for x in (self.low, self.high, self.scale))
        energy = difference.square().sum(dim=1)
        return low + (high - low) * (energy / (energy + scale.square()))


class Controller(Protocol):
    """What a closed loop (:func:`sensorimotor.loop.simulate`) needs of a controller: SDS, or a
    baseline such as PID, with its run-time state explicit."""

    def start(self, batch: int) -> SDSState:
        """The state at the start of a run of ``batch`` plants."""
        ...

    def __call__(
        self, q: Tensor, period: float, task: Task, state: SDSState | None = None, *, disturbance: Tensor | None = None
    ) -> SDSOutput:
        """The control for sensed states ``q (B, n)``, held for ``period`` seconds; ``disturbance (B, m)``
        is noise entering just before the controller's integrator (ignored by one without)."""
        ...


class SDS:
    """The SDS controller around an inverse model.

    Args:
        model: the inverse model ``Φ`` (see :class:`sensorimotor.models.InverseModel`).
        gain: ``λ ≥ 0``, the gain of the dynamic feedback: a number, or ``(B,)`` one per plant;
            0 switches the feedback off (the feedforward controller alone, ``w = 0``); or an
            :class:`ErrorGain`, a gain that rises while the error is large.
        leak: ``σ ≥ 0``, the leak of the integrator.
        bound: ``w_max``; ``w`` is projected onto the ball of this radius (None: unbounded).
        learning_rate: ``η`` of on-line Hebbian learning (None: the model does not learn); the
            model must be a :class:`sensorimotor.models.LearningModel`.
        differencing: ``Λ_f`` of the differencing feedforward ``u_f = Λ_f D`` (None: ``u_f = Φ(q, v)``).
        per_step: the gain is per control step (dimensionless) rather than per second.
    """

    def __init__(
        self,
        model: InverseModel,
        gain: float | Tensor | ErrorGain = 1.0,
        *,
        leak: float = 0.0,
        bound: float | None = None,
        learning_rate: float | None = None,
        differencing: float | None = None,
        per_step: bool = False,
    ):
        gain = gain if isinstance(gain, ErrorGain) else _gains("the gain λ", gain)
        if not leak >= 0:
            raise ValueError(f"the leak σ must be non-negative, got {leak}")
        if bound is not None and not bound > 0:
            raise ValueError(f"the bound on w must be positive or None, got {bound}")
        if learning_rate is not None and not (0 < learning_rate < float("inf") and isinstance(model, LearningModel)):
            raise ValueError(
                f"learning_rate must be positive and finite with a model that learns; got {learning_rate} "
                f"for {type(model).__name__}"
            )
        if differencing is not None and not 0 <= differencing < float("inf"):
            raise ValueError(f"the differencing gain Λ_f must be a finite number >= 0 or None, got {differencing}")
        self.model, self.gain, self.leak, self.bound = model, gain, leak, bound
        self.differencing, self.per_step = differencing, per_step
        self.learning_rate = learning_rate
        self.peak = gain.peak if isinstance(gain, ErrorGain) else float(gain.max())  # the largest λ it may use
        self.feedback = self.peak > 0 or differencing is not None  # False: Φ(q, q̇) not needed

    def start(self, batch: int) -> SDSState:
        """The state at the start of a run of ``batch`` plants: ``w = 0``, no previous sample."""
        given = self.gain.batch if isinstance(self.gain, ErrorGain) else len(self.gain) if self.gain.ndim else None
        if given is not None and given != batch:
            raise ValueError(f"{given} gains were given for a batch of {batch} plants")
        return SDSState(batch, memory=self.model.start(batch))

    def __call__(
        self, q: Tensor, period: float, task: Task, state: SDSState | None = None, *, disturbance: Tensor | None = None
    ) -> SDSOutput:
        """The control for sensed states ``q (B, n)``, held for ``period`` seconds.

        Args:
            q: ``(B, n)`` sensed states.
            period: the control period ``T`` in seconds.
            task: the task in force.
            state: the state returned by the last step (None: :meth:`start` a run of ``B`` plants).
            disturbance: ``n (B, m)``, noise entering just before the integrator, ``ẇ = λ (D + n)``
                (1997 paper §6.2: amplified by ``λ``); None: none. An :class:`ErrorGain` sees ``D`` alone.

        Raises:
            ValueError: a state made for another batch, a disturbance not ``(B, m)``, an unstable gain.
        """
        state = self.start(len(q)) if state is None else state
        if state.batch != len(q):
            raise ValueError(
                f"this SDS state was made for {state.batch} plants; got a batch of shape {tuple(q.shape)}: "
                "start(batch) a new state for another batch"
            )
        step = self._step(period)
        previous = state.previous
        if self.learning_rate is not None and previous is not None:
            assert isinstance(self.model, LearningModel)  # checked in __init__
            self.model.learn(previous.q, q, previous.applied, self.learning_rate)  # the total control, its movement
        before = previous.q if self.feedback and previous is not None else None  # D needs Φ(q⁻, q̇), q⁻ = before
        both_uses = getattr(self.model, "both_uses", None)  # a BothUsesModel's (an isinstance check is slow)
        if before is not None and both_uses is not None:  # the two uses of this step at once
            planned_here, status, memory, experienced = both_uses(q, task, state.memory, before, period)
        else:
            planned_here, status, memory = self.model.planned(q, task, state.memory)
            experienced = None if before is None else self.model.experienced(before, q, period)
        if disturbance is not None and disturbance.shape != planned_here.shape:
            raise ValueError(
                f"the disturbance before the integrator must be (B, m) = {tuple(planned_here.shape)}, like the "
                f"controls; got {tuple(disturbance.shape)}"
            )
        w = torch.zeros_like(planned_here) if state.w is None else state.w
        difference = torch.zeros_like(planned_here)  # D is 0 before the first period was sensed
        gain = None
        if previous is not None and experienced is not None:
            # D = Φ(q⁻, v(q⁻)) − Φ(q⁻, q̇) over the last period; ẇ = λ D − σ w, held over the period
            difference = previous.planned - experienced
            gain = self.gain(difference) if isinstance(self.gain, ErrorGain) else self.gain.to(q).expand(len(q))
            driven = difference if disturbance is None else difference + disturbance
            change = step * gain[:, None] * driven
            w = w + change - period * self.leak * w if self.leak else w + change
            if self.bound is not None:
                norm = w.norm(dim=1, keepdim=True)
                w = w * (self.bound / norm.clamp_min(self.bound))
        feedforward = planned_here if self.differencing is None else self.differencing * difference
        u = feedforward + w
        state = SDSState(state.batch, w, Sample(q, planned_here, u), memory)
        return SDSOutput(u, w, feedforward, status, state, gain)

    def _step(self, period: float) -> float:
        """What the integrator multiplies ``λ D`` by: 1 per step or ``period``; refuses unstable gains
        (the largest an :class:`ErrorGain` may give, its ``high``)."""
        if not period > 0:
            raise ValueError(f"the control period must be positive, got {period}")
        step = 1.0 if self.per_step else period
        if self.peak * step >= 2:
            unit = "λ" if self.per_step else f"λ·T = {self.peak:g} · {period:g}"
            raise ValueError(
                f"{unit} >= 2: the sampled integrator is unstable (it needs 0 <= λT < 2, or λ < 2 per step); "
                "lower the gain or the control period"
            )
        return step


def computed_torque(model: InverseModel) -> SDS:
    """Non-adaptive computed torque ``u = Φ̂(q, v(q))`` (chapter §3.2), the baseline of SDS.

    For a second-order task ``v = (s, a)`` with ``s = Λ_p (θ_d − θ)`` and ``a = Λ_a (s − θ̇)`` this is
    ``u = φ̂₀(θ, k_v (0 − θ̇) + k_p (θ_d − θ))`` with ``k_v = Λ_a`` and ``k_p = Λ_a Λ_p``: SDS's own
    feedforward with the feedback off, so both controllers share the model and the field. An
    under-estimated model is the simplified inverse of a lighter arm, ``ArmParams.scaled(f < 1)``.
    """
    return SDS(model, gain=0.0)
