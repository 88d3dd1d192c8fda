"""The plant interface shared by every plant.

A plant is a first-order system ``q̇ = f(t, q, u, params)`` on a box ``[low, high]`` of states.
Following python-control, dynamics take ``(t, q, u, params)`` and are pure: a plant object only
holds its default ``params``. Every plant also offers its exact inverse model
``u = Φ*(q, q̇)`` (the main value of the inverse dynamics), so SDS can be run with the
analytic model as well as with the PDA network.
"""

from __future__ import annotations

import copy
from abc import ABC, abstractmethod
from dataclasses import fields, is_dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
import torch
from torch import Tensor

from pda import checks
from pda.arrays import namespace, numpy_fits

#: a CPU batch of at most this many plants that can (:attr:`Plant.numpy_rates`) integrates in numpy:
#: on 2 cores a bioreactor's Euler step took 17–560 µs against torch's 64–730 µs from 10 to 16,000
#: plants, an arm's RK4 step 0.4–15 ms against 0.9–19 ms; larger batches were not measured
NUMPY_ROWS = 16_384


def constant(name: str, value, zero: bool = False) -> float | Tensor:
    """A plant constant: a number, or ``(B,)`` one per plant; finite and positive (or 0 if ``zero``).

    Returns a float, or a float64 tensor ``(B,)``.
    """
    t = torch.as_tensor(value, dtype=torch.float64)
    ok = t.ndim <= 1 and t.numel() > 0 and bool(torch.isfinite(t).all()) and bool(((t > 0) | (zero & (t == 0))).all())
    if not ok:
        allowed = "finite and >= 0" if zero else "finite and positive"
        raise ValueError(f"plant constant {name} must be {allowed}, a number or (B,) one per plant; got {value}")
    return float(t) if t.ndim == 0 else t


def constants_like(params, like: Tensor | np.ndarray):
    """``params`` (a dataclass of constants) with its per-plant tensors on ``like``'s device and
    dtype (numpy arrays of its dtype for a numpy ``like``), after checking that they have one value
    per row of ``like (B, ·)``; ``params`` itself when nothing needs moving (the integrator's stages
    call this on every evaluation), or when it is no dataclass (the point plant's perturbations,
    which cast their own: :meth:`sensorimotor.plants.point.Additive.value`)."""
    if not is_dataclass(params):
        return params
    moved = params
    for name in _field_names(type(params)):
        value = getattr(params, name)
        if isinstance(value, Tensor | np.ndarray):
            if value.shape[0] != like.shape[0]:
                raise ValueError(f"{name} is given for {value.shape[0]} plants, the states for {like.shape[0]}")
            if type(value) is type(like) and value.dtype == like.dtype and _same_device(value, like):
                continue
            if moved is params:
                moved = copy.copy(params)  # already checked: no second validation
                for key in getattr(params, "CACHED", ()):
                    vars(moved).pop(key, None)  # derived from the constants before the move
            if isinstance(like, Tensor):
                object.__setattr__(moved, name, torch.as_tensor(value).to(like))
            else:
                object.__setattr__(moved, name, torch.as_tensor(value).detach().cpu().numpy().astype(like.dtype))
    return moved


def _same_device(value: Tensor | np.ndarray, like: Tensor | np.ndarray) -> bool:
    """Whether two tensors share a device (numpy arrays of the same type: always)."""
    return not isinstance(value, Tensor) or value.device == like.device


def needs_grad(params) -> bool:
    """Whether any constant of ``params`` (a dataclass of constants or a tuple of them; anything else:
    no) is a tensor that needs gradients."""
    if isinstance(params, tuple):
        return any(needs_grad(p) for p in params)
    names = _field_names(type(params)) if is_dataclass(params) else ()
    return any(isinstance(v := getattr(params, name), Tensor) and v.requires_grad for name in names)


_FIELD_NAMES: dict[type, tuple[str, ...]] = {}


def _field_names(kind: type) -> tuple[str, ...]:
    """The field names of the dataclass ``kind`` (read once per class)."""
    if kind not in _FIELD_NAMES:
        _FIELD_NAMES[kind] = tuple(f.name for f in fields(kind))
    return _FIELD_NAMES[kind]


class Plant(ABC):
    """A batched first-order plant.

    Attributes:
        state_dim: ``n``, the length of ``q``.
        control_dim: ``m``, the length of ``u``.
        low: ``(n,)`` lower corner of the state space.
        high: ``(n,)`` upper corner of the state space.
        params: the default parameters passed to :meth:`dynamics` and :meth:`inverse`.
        joint_names: the joints' names, one per joint in state order, where the plant names them
            (a MuJoCo model's); None otherwise.
    """

    state_dim: int
    control_dim: int
    low: Tensor
    high: Tensor
    params: Any
    joint_names: tuple[str, ...] | None = None
    #: :meth:`rates` takes numpy arrays too (written with :func:`pda.arrays.namespace`, its constants a dataclass):
    #: :meth:`hold` integrates a small CPU batch in numpy, where an operation on a few numbers costs a
    #: fifth of torch's. A subclass whose ``rates`` is torch's alone sets it back to False.
    numpy_rates: bool = False

    @abstractmethod
    def dynamics(self, t: float, q: Tensor, u: Tensor, params: Any = None) -> Tensor:
        """``q̇ (B, n)`` at time ``t`` for states ``q (B, n)`` and controls ``u (B, m)``."""

    @abstractmethod
    def inverse(self, q: Tensor, qdot: Tensor, params: Any = None) -> Tensor:
        """The exact inverse model: controls ``u (B, m)`` that give velocities ``qdot (B, n)`` at ``q (B, n)``."""

    def rates(self, t: float, q: Tensor, u: Tensor, params: Any = None) -> Tensor:
        """:meth:`dynamics` for inputs already checked (the integrator's later stages); a plant may
        make it cheaper than :meth:`dynamics`, never different."""
        return self.dynamics(t, q, u, params)

    def _constants(self, params: Any, like: Tensor) -> Any:
        """``params`` (default: the plant's own) with per-plant constants checked against and moved to ``like``."""
        return constants_like(self.params if params is None else params, like)

    def contains(self, q: Tensor) -> Tensor:
        """``(B,)`` True where ``q (B, n)`` (a tensor, or a numpy array) lies in the state space."""
        if isinstance(q, Tensor):
            low, high = self.low.to(q), self.high.to(q)
        else:
            low, high = self.low.numpy().astype(q.dtype), self.high.numpy().astype(q.dtype)
        return ((q >= low) & (q <= high)).all(1)

    def check_state(self, name: str, q: Tensor) -> Tensor:
        """Validate states ``(B, n)``: shape, finiteness, inside the state space."""
        checks.as_batch(name, q, self.state_dim)
        inside = self.contains(q)
        if not bool(inside.all()):
            row = int((~inside).nonzero()[0])
            box = " × ".join(f"[{lo:g}, {hi:g}]" for lo, hi in zip(self.low.tolist(), self.high.tolist()))
            raise ValueError(f"{name} row {row} = {q[row].tolist()} lies outside the state space {box}")
        return q

    #: The rows of ``q̇`` the controls act on: all of them for a first-order plant; the
    #: accelerations for a mechanical one whose state is ``(θ, θ̇)``.
    actuated: slice = slice(None)

    def control_matrix(self, q: Tensor, params: Any = None) -> Tensor:
        """``A(q) = ∂q̇_actuated/∂u (B, r, m)``, the effect of the controls on the actuated rows
        (for a control-affine plant it does not depend on ``u``; taken at ``u = 0``)."""

        u = q.new_zeros(q.shape[0], self.control_dim, requires_grad=True)
        with torch.enable_grad():
            rows = self.dynamics(0.0, q.detach(), u, params)[:, self.actuated]
            grads = [torch.autograd.grad(rows[:, i].sum(), u, retain_graph=True)[0] for i in range(rows.shape[1])]
        return torch.stack(grads, dim=1)  # rows of different plants do not mix, so the sums separate

    def step(self, t: float, q: Tensor, u: Tensor, dt: float, params: Any = None, method: str | None = None) -> Tensor:
        """One integration step of length ``dt`` with ``u (B, m)`` held (zero-order hold):
        classical Runge–Kutta (``"rk4"``, or None) or forward Euler (``"euler"``, the chapter's chapter §3)."""
        if method not in (None, "rk4", "euler"):
            raise ValueError(f"unknown integration method {method!r}; choose 'rk4' or 'euler'")
        return self._integrate(t, q, u, dt, params, method, self.dynamics(t, q, u, params))  # checks the inputs

    def advance(
        self, t: float, q: Tensor, u: Tensor, dt: float, params: Any = None, method: str | None = None
    ) -> Tensor:
        """:meth:`step` for inputs already checked (a closed loop's substeps): the same result, without
        checking ``q`` and ``u`` again. A plant with an integrator of its own (its own ``step``) uses that."""
        if type(self).step is not Plant.step:
            return self.step(t, q, u, dt, params, method)
        return self._integrate(t, q, u, dt, params, method, self.rates(t, q, u, params))

    def hold(
        self, t: float, q: Tensor, u: Tensor, *, dt: float, steps: int, method: str | None,
        stopped: Tensor | None = None,
    ) -> Tensor:  # fmt: skip
        """``(steps + 1, B, n)`` the states of ``steps`` :meth:`advance` steps from ``q (B, n)`` with
        ``u (B, m)`` held (inputs already checked), ``q`` first; the rows ``stopped (B, 1)`` stay where
        they are. A float32 or float64 CPU batch of up to :data:`NUMPY_ROWS` plants whose rates take
        numpy arrays (:attr:`numpy_rates`, the base class's integrator) integrates in numpy, in its
        dtype, equal to torch's to rounding; where anything needs gradients, in torch."""
        if not self._in_numpy(q, u):
            return torch.stack(self._held(t, q, u, dt=dt, steps=steps, method=method, stopped=stopped, params=None))
        array = q.numpy()
        with np.errstate(all="ignore"):  # as torch's: a plant that left its state space may overflow
            states = self._held(
                t, array, u.numpy(), dt=dt, steps=steps, method=method,
                stopped=None if stopped is None else stopped.numpy(), params=constants_like(self.params, array),
            )  # fmt: skip
        return torch.from_numpy(np.array(states))  # np.stack's checks cost 4× np.array's copy on a few numbers

    def _in_numpy(self, q: Tensor, u: Tensor) -> bool:
        """Whether :meth:`hold` integrates ``q (B, n)`` under ``u`` in numpy."""
        return (
            self.numpy_rates and type(self).step is Plant.step and u.dtype == q.dtype and len(q) <= NUMPY_ROWS
            and numpy_fits(q, u) and not needs_grad(self.params)
        )  # fmt: skip

    def _held(
        self, t: float, q, u, *, dt: float, steps: int, method: str | None, stopped, params: Any
    ) -> list:  # fmt: skip
        """:meth:`hold`'s states, tensors or numpy arrays alike."""
        xp, states = namespace(q), [q]
        for s in range(steps):
            moved = self.advance(t + s * dt, states[-1], u, dt, params, method)
            states.append(moved if stopped is None else xp.where(stopped, states[-1], moved))
        return states

    def _integrate(self, t: float, q: Tensor, u: Tensor, dt: float, params: Any, method: str | None, k1: Tensor):
        """The step from ``q`` whose first stage ``k1 = q̇(t, q, u)`` is known; the later stages use
        :meth:`rates` (tensors, or numpy arrays for a plant with :attr:`numpy_rates`)."""
        if method == "euler":
            return q + dt * k1
        f = self.rates
        k2 = f(t + dt / 2, q + dt / 2 * k1, u, params)
        k3 = f(t + dt / 2, q + dt / 2 * k2, u, params)
        k4 = f(t + dt, q + dt * k3, u, params)
        return q + dt / 6 * (k1 + 2 * (k2 + k3) + k4)


@runtime_checkable
class SupportsSimplifiedInverse(Protocol):
    """A mechanical plant with state ``q = (θ, θ̇)`` that also has the simplified inverse dynamics
    ``φ₀(θ, θ̈) = M(θ) θ̈ + G(θ)`` (chapter §3.2): :class:`~sensorimotor.plants.arm.Arm`,
    :class:`~sensorimotor.plants.mujoco.MujocoPlant`, :class:`~sensorimotor.plants.coordinates.LinearCoordinates`."""

    def simplified_inverse(self, q: Tensor, qdot: Tensor, params: Any = None) -> Tensor:
        """``φ₀ (B, m)`` at the configurations of ``q (B, 2n)`` for the accelerations ``qdot[:, n:]``."""
        ...


class Scheduled(Plant):
    """A plant whose parameters change during a run: ``phases = ((0, p₀), (t₁, p₁), …)`` uses ``p₀``
    until ``t₁``, then ``p₁`` (a payload grasped, a parameter that jumps).

    The dynamics at time ``t`` are those of ``plant`` with the parameters in force at ``t``; the
    inverse model (which has no time) uses the first phase's. Other queries (kinematics, inertia)
    are the plant's own: ask ``scheduled.plant``.

    Args:
        plant: the plant (its own ``params`` are not used).
        phases: ``(start, params)`` pairs, the first starting at 0, starts increasing; each params
            value is one the plant's ``dynamics`` accepts (per-plant tensors included).
    """

    def __init__(self, plant: Plant, phases: tuple[tuple[float, Any], ...]):
        starts = [float(start) for start, _ in phases]
        if not starts or starts[0] != 0 or any(b <= a for a, b in zip(starts, starts[1:])):
            raise ValueError(
                f"a parameter schedule needs phases starting at 0 with increasing start times, got {starts}"
            )
        self.plant, self.phases = plant, tuple((float(t), p) for t, p in phases)
        self.state_dim, self.control_dim, self.actuated = plant.state_dim, plant.control_dim, plant.actuated
        self.low, self.high = plant.low, plant.high
        self.params = self.phases[0][1]

    def params_at(self, t: float) -> Any:
        """The parameters in force at time ``t``."""
        return [p for start, p in self.phases if start <= t + 1e-12][-1]

    def dynamics(self, t: float, q: Tensor, u: Tensor, params: Any = None) -> Tensor:
        """The plant's ``q̇ (B, n)`` with the parameters in force at ``t``."""
        return self.plant.dynamics(t, q, u, self.params_at(t) if params is None else params)

    def inverse(self, q: Tensor, qdot: Tensor, params: Any = None) -> Tensor:
        """The plant's inverse ``u (B, m)`` with the first phase's parameters."""
        return self.plant.inverse(q, qdot, self.params if params is None else params)

    def step(self, t: float, q: Tensor, u: Tensor, dt: float, params: Any = None, method: str | None = None) -> Tensor:
        """The plant's own step (for a MuJoCo plant, MuJoCo's) with the parameters in force at ``t``,
        held over the step."""
        return self.plant.step(t, q, u, dt, self.params_at(t) if params is None else params, method)

    def __repr__(self) -> str:
        return f"Scheduled({self.plant!r}, switches at {[t for t, _ in self.phases[1:]]} s)"
