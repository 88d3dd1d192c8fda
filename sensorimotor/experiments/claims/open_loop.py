"""Claim 5: the open-loop reactor, a stable set point and a limit cycle (chapter §3.1, its Fig. 4).

The chapter holds the controls at each set point's equilibrium controls, ``(u, v) = (0.8012, v*)``
and ``(1.0652, v*)`` with v* = 0.00047 from eq. (9) (the chapter prints 0.0004), from a ``10⁻⁴``
neighbourhood of the equilibrium: the first equilibrium is stable, the second unstable, and the
reactor approaches a limit cycle; a Hopf bifurcation lies at ``u = 0.829`` (``v = 0``). This is
:func:`sensorimotor.experiments.bioreactor.run_open_loop` (also part of ``pda reproduce
bioreactor``), integrated like the chapter's closed loop (Euler, 10 ms).

Verdict: reproduced when the first set point's Jacobian has eigenvalues with negative real parts
and the reactor ends nearer it than it started, the second's has positive real parts and the
reactor ends on a limit cycle (amplitude over 100× the starting offset, equal periods to 1 %), and
the Hopf point's flow rate lies between the two; partly when only one set point behaves so.

Euler's method at ``dt`` grows an oscillation of angular frequency ``ω`` by about ``dt ω² / 2`` per
second more than the flow does (:func:`~sensorimotor.experiments.bioreactor.sampled_rate`): at the
chapter's 10 ms the first set point's decay slows from ``0.027`` to ``0.011 /s``, and the limit
cycle's period comes out 0.7 % longer than the flow's (``integrator="rk4"`` removes both).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

from sensorimotor.experiments.bioreactor import (
    BioreactorConfig,
    OpenLoopRun,
    open_loop_table,
    plot_open_loop,
    run_open_loop,
)
from sensorimotor.experiments.claims import ClaimResult, Verdict
from sensorimotor.plants.bioreactor import Bioreactor, Hopf

if TYPE_CHECKING:
    from matplotlib.figure import Figure


@dataclass
class OpenLoopConfig:
    """The settings of the open-loop runs (the defaults are the chapter's).

    Attributes:
        setpoints: the set points whose equilibrium controls are held.
        duration: how long the controls are held, s.
        offset: each run starts at ``c* + offset (1, 1)``.
        dt: the integration step, s.
        integrator: ``"euler"`` (the chapter's) or ``"rk4"``.
    """

    setpoints: list[list[float]] = field(default_factory=lambda: [[0.1287, 0.8688], [0.1737, 0.7978]])
    duration: float = 150.0
    offset: float = 1e-4
    dt: float = 0.01
    integrator: str = "euler"

    def __post_init__(self):
        if len(self.setpoints) != 2:
            raise ValueError(f"the claim compares two set points (stable, then oscillatory), got {self.setpoints}")
        if self.integrator not in ("euler", "rk4"):
            raise ValueError(f"unknown integrator {self.integrator!r}; choose 'euler' or 'rk4'")
        self.bioreactor()  # checks the rest

    def bioreactor(self) -> BioreactorConfig:
        """The bioreactor experiment's settings with these (the open loop uses no control hold)."""
        return BioreactorConfig(
            setpoints=self.setpoints,
            dt=self.dt,
            hold=self.dt,
            sweep_hold=self.dt,
            integrator=self.integrator,
            open_loop_duration=self.duration,
            open_loop_offset=self.offset,
        )


@dataclass
class OpenLoopResult(ClaimResult):
    """The open-loop runs (see :class:`~sensorimotor.experiments.claims.ClaimResult`).

    Attributes:
        config: the settings.
        stable: the run at the first set point's equilibrium controls.
        oscillating: the run at the second's.
        hopf: the Hopf point on the equilibrium branch at ``v = 0``.
    """

    key: ClassVar[str] = "open_loop"
    statement: ClassVar[str] = (
        "With the controls held at the first set point's equilibrium controls the reactor settles there; held at "
        "the second's, past the Hopf bifurcation at u = 0.829, it leaves the equilibrium onto a limit cycle."
    )
    source: ClassVar[str] = "002 §3.1, Fig. 4"
    config: OpenLoopConfig
    stable: OpenLoopRun
    oscillating: OpenLoopRun
    hopf: Hopf

    @property
    def settles(self) -> bool:
        """The first set point is stable and the reactor ends nearer it than it started."""
        return self.stable.stable and self.stable.settles

    @property
    def cycles(self) -> bool:
        """The second set point is unstable and the reactor ends on a limit cycle."""
        return not self.oscillating.stable and self.oscillating.limit_cycle

    @property
    def hopf_between(self) -> bool:
        """The Hopf point's flow rate lies between the two set points' flow rates."""
        return self.stable.controls[0] < self.hopf.u < self.oscillating.controls[0]

    @property
    def verdict(self) -> Verdict:
        """Reproduced when both set points behave as the chapter says and the Hopf point lies between."""
        if self.settles and self.cycles and self.hopf_between:
            return Verdict.REPRODUCED
        return Verdict.PARTLY if self.settles or self.cycles else Verdict.NOT

    @property
    def outcome(self) -> str:
        """The two runs' numbers."""
        s, o = self.stable, self.oscillating
        cycle = o.oscillation
        a1, a2 = cycle.amplitude
        ends = (
            f"a limit cycle of period {cycle.period:.2f} s, amplitude ({a1:.3f}, {a2:.3f})"
            if self.cycles and cycle.period is not None
            else f"no limit cycle (‖c − c*‖ {o.initial_deviation:.1e} → {o.final_deviation:.1e})"
        )
        return (
            f"Held at u = {s.controls[0]:.4f} (max Re λ = {s.eigenvalues.real.max():+.3f}) the distance from the set "
            f"point goes {s.initial_deviation:.1e} → {s.final_deviation:.1e} in {self.config.duration:g} s; held at "
            f"u = {o.controls[0]:.4f} (Re λ = {o.eigenvalues.real.max():+.3f}), past the Hopf point u = "
            f"{self.hopf.u:.4f}, the reactor leaves the equilibrium for {ends}."
        )

    def to_dict(self) -> dict[str, Any]:
        """The settings, the Hopf point and each run's measures."""
        return {
            "config": asdict(self.config),
            "hopf": {**asdict(self.hopf), "c": list(self.hopf.c)},
            "stable": self.stable.summary(),
            "oscillating": self.oscillating.summary(),
        }

    def figures(self) -> dict[str, Figure]:
        """``open_loop_reactor.png``: the states, the distance from the set point and the phase plane."""
        return {"open_loop_reactor.png": plot_open_loop([self.stable, self.oscillating], hopf=self.hopf)}

    def table(self) -> str:
        """A row per run, and the Hopf point."""
        h = self.hopf
        hopf = f"Hopf point (v = 0): u = {h.u:.4f} at c = ({h.c[0]:.4f}, {h.c[1]:.4f}), ω = {h.frequency:.4f} rad/s"
        return open_loop_table([self.stable, self.oscillating]) + "\n" + hopf


def reproduce(config: OpenLoopConfig | None = None, *, progress: bool = False) -> OpenLoopResult:
    """Hold the controls at each set point's equilibrium controls (one batch) and measure.

    Args:
        config: the settings (default :class:`OpenLoopConfig`).
        progress: show a progress bar.
    """
    config = OpenLoopConfig() if config is None else config
    stable, oscillating = run_open_loop(config.bioreactor(), progress=progress)
    return OpenLoopResult(config, stable, oscillating, Bioreactor().hopf(v=0.0))
