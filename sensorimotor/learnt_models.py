"""A learnt inverse model over a plant's state space: Gaussian basis functions with a drift term.

The PDA map is linear in the direction, ``Φ(q, v) = Σ_e x_e(q, v) c_e`` with ``x`` positively
homogeneous in ``v``, so it cannot hold the drift of a plant such as the bioreactor, whose inverse
``u = A(c)⁻¹ (ċ − b(c))`` is not zero at ``ċ = 0``. :class:`BasisModel` is the plainest learnt
model that can: normalised Gaussians ``g_i(q)`` on a grid of centres, each with a local linear
inverse::

    Φ(q, q̇) = Σ_i g_i(q) (P_i q̇ + u0_i)        g_i = exp(−½ ‖(q − q_i) / σ‖²) / Σ_j exp(…)

On-line learning (1997 paper §4: the *total* control with the movement it caused; chapter
Corollary 2.5: the model may be adapted by any mechanism) is the normalised delta rule on the
features ``f = g ⊗ (q̇, 1)``::

    ε = u − Φ(q, q̇),    (P_i, u0_i) ← (P_i, u0_i) + η g_i ε (q̇, 1)ᵀ / ‖f‖²

It starts from a given inverse model (:meth:`BasisModel.from_inverse`: that model's linear part at
every centre, exact there for a control-affine plant) or from zero.

The model computes in float64 on the device of its centres, and follows the states it is given:
a call with ``q`` on another device first moves the centres, widths and weights there
(:meth:`BasisModel.to`), and its controls come back in ``q``'s dtype.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
from torch import Tensor

from pda import Status, checks
from sensorimotor.models import Stateless
from sensorimotor.tasks import Task


class BasisModel(Stateless):
    """The Gaussian-basis inverse model (module docstring); a :class:`~sensorimotor.models.LearningModel`.

    Args:
        centres: ``(K, n)`` the basis functions' centres ``q_i``.
        width: ``σ (n,)`` their widths per state coordinate (or one number for all).
        controls: ``m``, the number of controls.
        period: the control period ``T`` of the runs it learns from (s), to measure ``q̇`` in :meth:`learn`.

    Attributes:
        weights: ``(K, n + 1, m)``: row ``i`` holds ``P_iᵀ`` (its first ``n`` rows) and ``u0_i``
            (the last), all zero at first.
    """

    def __init__(self, centres: Tensor, width: float | Sequence[float], controls: int, *, period: float):
        centres = torch.as_tensor(centres, dtype=torch.float64)
        if centres.ndim != 2 or len(centres) == 0 or not bool(torch.isfinite(centres).all()):
            raise ValueError(f"centres must be a finite (K, n) tensor, got shape {tuple(centres.shape)}")
        width_t = torch.as_tensor(width, dtype=torch.float64).expand(centres.shape[1]).clone()
        if not bool(((width_t > 0) & torch.isfinite(width_t)).all()):
            raise ValueError(f"the widths must be positive and finite, got {width}")
        if not (isinstance(controls, int) and controls >= 1):
            raise ValueError(f"controls must be a positive integer, got {controls}")
        if not 0 < period < float("inf"):
            raise ValueError(f"the control period must be positive and finite, got {period}")
        self.centres, self.width, self.period = centres, width_t.to(centres.device), period
        self.weights = torch.zeros(
            len(centres), centres.shape[1] + 1, controls, dtype=torch.float64, device=centres.device
        )

    @property
    def device(self) -> torch.device:
        """Where the centres, widths and weights are (and the model computes)."""
        return self.centres.device

    def to(self, device: torch.device | str) -> BasisModel:
        """Move the centres, widths and weights to ``device`` (a no-op when they are there). Returns the model."""
        device = torch.device(device)
        if self.centres.device != device:
            self.centres, self.width = self.centres.to(device), self.width.to(device)
            self.weights = self.weights.to(device)
        return self

    @classmethod
    def grid(
        cls, low: Sequence[float], high: Sequence[float], size: int, controls: int, *, period: float
    ) -> BasisModel:
        """``size`` centres per coordinate on the box ``[low, high]`` (``sizeⁿ`` in all), each as wide
        as the grid's spacing."""
        low_t, high_t = torch.tensor(low, dtype=torch.float64), torch.tensor(high, dtype=torch.float64)
        if low_t.shape != high_t.shape or low_t.ndim != 1 or not bool((low_t < high_t).all()):
            raise ValueError(f"need a box with low < high in every coordinate, got {list(low)} and {list(high)}")
        if not (isinstance(size, int) and size >= 2):
            raise ValueError(f"size must be an integer >= 2, got {size}")
        axes = [torch.linspace(float(a), float(b), size, dtype=torch.float64) for a, b in zip(low_t, high_t)]
        centres = torch.cartesian_prod(*axes).reshape(-1, len(axes))
        return cls(centres, ((high_t - low_t) / (size - 1)).tolist(), controls, period=period)

    def from_inverse(self, inverse: Callable[[Tensor, Tensor], Tensor]) -> BasisModel:
        """Set every centre's local inverse to the linear part of ``inverse(q, q̇) (B, m)`` there:
        ``u0_i = Φ(q_i, 0)``, ``P_i e_j = Φ(q_i, e_j) − Φ(q_i, 0)``. Returns the model itself."""
        k, n = self.centres.shape
        zero = inverse(self.centres, torch.zeros_like(self.centres)).to(self.weights)  # (K, m)
        for j in range(n):
            e = torch.zeros_like(self.centres)
            e[:, j] = 1.0
            self.weights[:, j] = inverse(self.centres, e).to(self.weights) - zero
        self.weights[:, n] = zero
        return self

    def basis(self, q: Tensor) -> Tensor:
        """``g (B, K)``, the normalised Gaussians at states ``q (B, n)`` (each row sums to 1)."""
        checks.as_batch("state q", q, self.centres.shape[1])
        self.to(q.device)
        z = (q.to(torch.float64)[:, None, :] - self.centres) / self.width  # (B, K, n)
        return torch.softmax(-0.5 * (z * z).sum(2), dim=1)

    def features(self, q: Tensor, qdot: Tensor) -> Tensor:
        """``f = g ⊗ (q̇, 1)``, ``(B, K, n + 1)``."""
        checks.as_batch("velocity", qdot, self.centres.shape[1])
        g = self.basis(q)  # moves the model to q's device
        qdot = qdot.to(self.device, torch.float64)
        extended = torch.cat([qdot, qdot.new_ones(len(qdot), 1)], 1)
        return g[:, :, None] * extended[:, None, :]

    def inverse(self, q: Tensor, qdot: Tensor) -> Tensor:
        """``Φ(q, q̇) = Σ_i g_i (P_i q̇ + u0_i)``, ``(B, m)``."""
        return torch.einsum("bki,kim->bm", self.features(q, qdot), self.weights).to(q.dtype)

    def planned(self, q: Tensor, task: Task, memory: None = None) -> tuple[Tensor, Tensor, None]:
        """``Φ(q, v(q)) (B, m)`` for the task's field; always ``OK``."""
        ok = torch.full((len(q),), Status.OK.code, dtype=torch.long, device=q.device)
        return self.inverse(q, task.velocity(q)), ok, None

    def experienced(self, before: Tensor, after: Tensor, period: float) -> Tensor:
        """``Φ(q, (after − before) / T) (B, m)`` at ``q = before``."""
        return self.inverse(before, (after - before) / period)

    @torch.no_grad()
    def learn(self, before: Tensor, after: Tensor, command: Tensor, rate: float) -> None:
        """One normalised delta-rule step (module docstring) on the controls ``command (B, m)`` applied
        over the period ``before → after (B, n)``; the samples of a batch add their steps.

        Raises:
            ValueError: a rate outside ``(0, 2)`` (the normalised rule is unstable beyond).
        """
        if not 0 < rate < 2:
            raise ValueError(f"the delta rule's normalised rate must lie in (0, 2), got {rate}")
        f = self.features(before, (after - before) / self.period)  # (B, K, n + 1)
        error = command.to(self.weights) - torch.einsum("bki,kim->bm", f, self.weights)  # ε = u − Φ(q, q̇)
        norm = (f * f).sum((1, 2)).clamp_min(torch.finfo(torch.float64).tiny)  # ‖f‖²
        self.weights += torch.einsum("bki,bm->kim", f, rate * error / norm[:, None])
