"""Gymnasium environments of the plants (needs ``pip install 'pda-neurocontrol[gym]'``).

Importing this module registers them::

    import gymnasium, sensorimotor.environments
    env = gymnasium.make("sensorimotor/Bioreactor-v0")   # or "sensorimotor/Arm3-v0"

Each holds the control for one period (zero-order hold) while the plant is integrated in
``substeps`` steps; actions outside the action space are clipped to it. Randomness comes only
from ``reset(seed=…)``.

===========  =====================================================  ==================================
             Bioreactor-v0                                          Arm3-v0
===========  =====================================================  ==================================
state        ``(c₁, c₂)`` in ``[0.001, 1] × [0, 1]``               ``(θ, θ̇)``, ``|θ| ≤ π``, ``|θ̇| ≤ 20``
action       ``(u, v)`` in ``[0, 3] × [0, 1]``                      torques in ``[−600, 600]³`` N m
start        ``(0.0737, 0.8760)`` ± 0.002                           ``θ(0)`` of chapter §3.2 ± 0.01, at rest
reward       ``−Σᵢ |cᵢ − cᵢ*| / cᵢ*`` per step                       ``−‖(θ − θ_d, θ̇)‖`` per step
terminated   leaving the state space                                reaching ``‖(θ − θ_d, θ̇)‖ < 0.05``,
                                                                    or leaving the state space
truncated    after ``max_steps`` (default 334: 100 s at 0.3 s)      after ``max_steps`` (1000: 10 s)
===========  =====================================================  ==================================
"""

from __future__ import annotations

import gymnasium
import numpy as np
import torch
from gymnasium import spaces

from sensorimotor.plants import Plant
from sensorimotor.plants.arm import NOMINAL, Arm, ArmParams
from sensorimotor.plants.bioreactor import Bioreactor, BioreactorParams


class PlantEnv(gymnasium.Env):
    """A plant as a Gymnasium environment; subclasses give the task (reward and termination).

    Args:
        plant: the plant.
        start: ``(n,)`` the nominal initial state; ``reset`` adds uniform noise of ``±start_noise``
            (only to the first ``noisy`` components).
        action_low: ``(m,)`` lower bounds of the controls.
        action_high: ``(m,)`` upper bounds of the controls.
        period: the control period, s.
        substeps: integration steps per period.
        integrator: ``"rk4"`` or ``"euler"``.
        max_steps: the episode is truncated after this many steps.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        plant: Plant,
        start: list[float],
        start_noise: float,
        noisy: int,
        action_low: list[float],
        action_high: list[float],
        period: float,
        substeps: int,
        integrator: str,
        max_steps: int,
    ):
        if not (period > 0 and substeps >= 1 and max_steps >= 1 and integrator in ("rk4", "euler")):
            raise ValueError(
                f"need period > 0, substeps >= 1, max_steps >= 1 and integrator 'rk4'|'euler'; "
                f"got {period}, {substeps}, {max_steps}, {integrator!r}"
            )
        self.plant, self.period, self.substeps, self.integrator = plant, period, substeps, integrator
        self.start, self.start_noise, self.noisy, self.max_steps = np.array(start), start_noise, noisy, max_steps
        self.observation_space = spaces.Box(plant.low.double().numpy(), plant.high.double().numpy(), dtype=np.float64)
        self.action_space = spaces.Box(
            np.array(action_low, dtype=np.float64), np.array(action_high, dtype=np.float64), dtype=np.float64
        )
        self.state = torch.tensor(self.start, dtype=torch.float64)[None]
        self.steps = 0

    def reward(self, q: np.ndarray) -> float:
        """The reward for arriving at state ``q (n,)``."""
        raise NotImplementedError

    def done(self, q: np.ndarray) -> bool:
        """Whether the task ends at state ``q (n,)`` (besides leaving the state space)."""
        return False

    def _observation(self) -> np.ndarray:
        return self.state[0].numpy().copy()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start a new episode near the start state (noise from the environment's seeded generator)."""
        super().reset(seed=seed)
        noise = np.zeros_like(self.start)
        noise[: self.noisy] = self.np_random.uniform(-self.start_noise, self.start_noise, self.noisy)
        self.state = torch.tensor(self.start + noise, dtype=torch.float64)[None]
        self.steps = 0
        return self._observation(), {}

    def step(self, action):
        """Hold ``action`` (physical units) for one control period; returns Gymnasium's five-tuple."""
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {action.shape}")
        if not np.isfinite(action).all():
            raise ValueError(f"action contains NaN or infinite values: {action.tolist()}")
        u = np.clip(action, self.action_space.low, self.action_space.high)
        u = torch.from_numpy(u)[None]
        dt = self.period / self.substeps
        for s in range(self.substeps):
            self.state = self.plant.step(self.steps * self.period + s * dt, self.state, u, dt, method=self.integrator)
            if not bool(self.plant.contains(self.state).all()):
                break
        self.steps += 1
        inside = bool(self.plant.contains(self.state).all())
        q = self._observation()
        if not inside:  # the observation must lie in the observation space
            q = np.clip(q, self.observation_space.low, self.observation_space.high)
        terminated = not inside or self.done(q)
        return q, self.reward(q), terminated, self.steps >= self.max_steps, {"left_state_space": not inside}


class BioreactorEnv(PlantEnv):
    """The bioreactor (chapter §3.1) holding a set point (see the module docstring).

    Args:
        setpoint: ``(c₁*, c₂*)``, the chapter's first set point by default.
        params: the reactor's constants.
    """

    def __init__(
        self,
        setpoint: tuple[float, float] = (0.1287, 0.8688),
        params: BioreactorParams | None = None,
        period: float = 0.3,
        substeps: int = 30,
        integrator: str = "euler",
        max_steps: int = 334,
    ):
        super().__init__(
            Bioreactor(params),
            [0.0737, 0.8760],
            0.002,
            2,
            [0.0, 0.0],
            [3.0, 1.0],
            period,
            substeps,
            integrator,
            max_steps,
        )
        self.setpoint = np.array(setpoint)

    def reward(self, q: np.ndarray) -> float:
        """Minus the summed relative deviation from the set point."""
        return -float(np.abs((q - self.setpoint) / self.setpoint).sum())


class ArmEnv(PlantEnv):
    """The 3-joint arm (chapter §3.2) moving to ``theta_d`` (see the module docstring).

    Args:
        theta_d: the goal configuration.
        params: the arm's constants (``sensorimotor.plants.arm.PERTURBED`` for the heavy arm).
        tolerance: the episode ends when ``‖(θ − θ_d, θ̇)‖`` falls below it.
    """

    def __init__(
        self,
        theta_d: tuple[float, float, float] = (0.1044, 1.1156, 0.6828),
        params: ArmParams = NOMINAL,
        tolerance: float = 0.05,
        period: float = 0.01,
        substeps: int = 1,
        integrator: str = "euler",
        max_steps: int = 1000,
    ):
        start = [0.0332, 0.0125, 1.0529, 0.0, 0.0, 0.0]
        super().__init__(
            Arm(params), start, 0.01, 3, [-600.0] * 3, [600.0] * 3, period, substeps, integrator, max_steps
        )
        self.goal, self.tolerance = np.array([*theta_d, 0.0, 0.0, 0.0]), tolerance

    def reward(self, q: np.ndarray) -> float:
        """Minus the distance to the goal state ``(θ_d, 0)``."""
        return -float(np.linalg.norm(q - self.goal))

    def done(self, q: np.ndarray) -> bool:
        """Whether the state is within the tolerance of the goal state."""
        return float(np.linalg.norm(q - self.goal)) < self.tolerance


for _name, _entry in (("Bioreactor-v0", "BioreactorEnv"), ("Arm3-v0", "ArmEnv")):
    if f"sensorimotor/{_name}" not in gymnasium.registry:
        gymnasium.register(id=f"sensorimotor/{_name}", entry_point=f"sensorimotor.environments:{_entry}")
