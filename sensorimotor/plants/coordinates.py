"""A mechanical plant in other joint coordinates: ``θ = C φ`` for a constant invertible ``C``.

The wrapped plant has state ``(φ, φ̇)``; the wrapper's is ``(θ, θ̇) = (C φ, C φ̇)``, with the same
controls, so every query is the plant's in its own coordinates, mapped: ``q̇`` and ``q̈`` by ``C``,
``∂θ̈/∂u = C ∂φ̈/∂u``. The state space is a box in the new coordinates. The chapter's arm as an MJCF
model (relative joints) in the chapter's absolute elevations is
:func:`sensorimotor.plants.in_chapter_angles`.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import Tensor

from sensorimotor.plants.base import Plant, SupportsSimplifiedInverse


class LinearCoordinates(Plant):
    """``plant`` (state ``(φ, φ̇) (B, 2n)``) seen in the coordinates ``θ = matrix · φ``.

    Args:
        plant: a mechanical plant (controls acting on the accelerations).
        matrix: ``C (n, n)``, invertible.
        low: ``(2n,)`` the state space's lower corner in the new coordinates.
        high: ``(2n,)`` its upper corner.
    """

    def __init__(self, plant: Plant, matrix: Tensor, low: Tensor, high: Tensor):
        n = plant.state_dim // 2
        matrix = torch.as_tensor(matrix, dtype=torch.float64)
        if plant.state_dim % 2 or plant.actuated != slice(n, 2 * n):
            raise ValueError(f"{type(plant).__name__} is not a mechanical plant with state (φ, φ̇)")
        if matrix.shape != (n, n) or abs(float(torch.linalg.det(matrix))) < 1e-12:
            raise ValueError(
                f"the coordinate change must be an invertible ({n}, {n}) matrix, got {tuple(matrix.shape)}"
            )
        low, high = torch.as_tensor(low, dtype=torch.float64), torch.as_tensor(high, dtype=torch.float64)
        if low.shape != (2 * n,) or high.shape != low.shape or not bool((low < high).all()):
            raise ValueError(f"the state space needs low < high, both ({2 * n},)")
        self.plant, self.matrix, self.inverse_matrix = plant, matrix, torch.linalg.inv(matrix)
        self.state_dim, self.control_dim, self.actuated = plant.state_dim, plant.control_dim, plant.actuated
        self.low, self.high, self.params = low, high, plant.params

    def inner(self, q: Tensor) -> Tensor:
        """States or rates ``(B, 2n)`` in the plant's own coordinates: ``φ = C⁻¹ θ`` blockwise."""
        return self._map(q, self.inverse_matrix)

    def outer(self, x: Tensor) -> Tensor:
        """The plant's states or rates ``(B, 2n)`` in the new coordinates: ``θ = C φ`` blockwise."""
        return self._map(x, self.matrix)

    def _map(self, x: Tensor, matrix: Tensor) -> Tensor:
        n, m = self.state_dim // 2, matrix.to(x)
        return torch.cat([x[:, :n] @ m.T, x[:, n:] @ m.T], dim=1)

    def dynamics(self, t: float, q: Tensor, u: Tensor, params: Any = None) -> Tensor:
        """The plant's ``q̇ (B, 2n)`` in the new coordinates."""
        return self.outer(self.plant.dynamics(t, self.inner(q), u, params))

    def inverse(self, q: Tensor, qdot: Tensor, params: Any = None) -> Tensor:
        """The plant's inverse ``u (B, m)`` at ``q, qdot (B, 2n)`` of the new coordinates."""
        return self.plant.inverse(self.inner(q), self.inner(qdot), params)

    def simplified_inverse(self, q: Tensor, qdot: Tensor, params: Any = None) -> Tensor:
        """The plant's ``φ₀`` at ``q (B, 2n)`` for the accelerations ``qdot[:, n:]`` of the new coordinates."""
        plant = self.plant
        if not isinstance(plant, SupportsSimplifiedInverse):
            raise AttributeError(f"{type(plant).__name__} has no simplified inverse dynamics")
        return plant.simplified_inverse(self.inner(q), self.inner(qdot), params)

    def control_matrix(self, q: Tensor, params: Any = None) -> Tensor:
        """``∂θ̈/∂u = C ∂φ̈/∂u (B, n, m)``."""
        return self.matrix.to(q) @ self.plant.control_matrix(self.inner(q), params)

    def step(self, t: float, q: Tensor, u: Tensor, dt: float, params: Any = None, method: str | None = None) -> Tensor:
        """The plant's own step (for a MuJoCo plant, MuJoCo's), in the new coordinates."""
        return self.outer(self.plant.step(t, self.inner(q), u, dt, params, method))

    def __repr__(self) -> str:
        return f"LinearCoordinates({self.plant!r}, C = {self.matrix.tolist()})"
