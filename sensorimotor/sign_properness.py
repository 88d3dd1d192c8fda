"""Sign-properness of a perturbation (1997 paper §3 and Appendix C; the chapter's Theorems 2.2–2.4).

The true plant's control matrix ``Â(q)`` and the model's ``A(q)`` (the rows the controls act on:
``q̇`` of a first-order plant, ``θ̈`` of the arm) define the perturbation ``D(q) = Â(q) A(q)⁺``
(``Â = D A``). SDS's theorem needs it *sign-proper*::

    Λ = inf_q λ_min(D(q) + Dᵀ(q)) > 0

(``Λ = 0``: semi-sign-proper). :func:`sign_properness` estimates ``Λ`` over a sampled box of
states, refines the smallest sample by a bounded local search, and reports where the infimum is
attained, together with the smallest real part of the eigenvalues of ``D`` itself.

For the arm, ``D = M_M(θ)⁻¹ M(θ)`` when the end mass becomes ``M`` (the 1997 paper's Appendix C;
:func:`payload_sweep`). The eigenvalues of ``D`` are positive and the smallest falls like ``1/M``,
as the appendix says; but ``D`` is not normal, and ``D + Dᵀ`` is uniformly positive definite only
for end masses in a band around the model's (for the nominal arm, from M₂/9 to 9 M₂, 1.11 to 90 kg):
with the arm stretched (``θ₂ = θ₃``) its smallest eigenvalue turns negative outside the band. The
appendix's step ``inf_{‖z‖=1} zᵀ D z = λ_min(D)`` holds for normal matrices only.

Example:
    >>> import math
    >>> from sensorimotor.plants import PointPlant, Rotation
    >>> r = sign_properness(PointPlant(Rotation(math.pi / 3)), PointPlant(), samples=100)
    >>> round(r.value, 6)  # F + Fᵀ = 2 cos α · E
    1.0
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch
from scipy.optimize import minimize
from torch import Tensor
from tqdm import tqdm

from pda import memory
from sensorimotor.plants import Plant
from sensorimotor.plants.arm import NOMINAL, Arm


@dataclass
class SignProperness:
    """The estimate of ``Λ = inf_q λ_min(D + Dᵀ)``.

    Attributes:
        value: ``Λ``, the smallest eigenvalue found.
        argmin: ``(n,)`` the state where it is attained.
        largest: the largest eigenvalue of ``D + Dᵀ`` over the samples.
        states: ``(N, n)`` the sampled states.
        eigenvalues: ``(N, r)`` the eigenvalues of ``D + Dᵀ`` at each sample, ascending.
        perturbation_smallest: the smallest real part of an eigenvalue of ``D`` over the samples.
    """

    value: float
    argmin: list[float]
    largest: float
    states: Tensor
    eigenvalues: Tensor
    perturbation_smallest: float

    @property
    def tolerance(self) -> float:
        """Values within it of 0 count as 0 (semi-sign-proper): ``10⁻⁶ · max(1, largest)``."""
        return 1e-6 * max(1.0, self.largest)

    @property
    def sign_proper(self) -> bool:
        """``Λ > 0``: SDS's ultimate-boundedness theorem applies."""
        return self.value > self.tolerance

    def verdict(self) -> str:
        """One sentence: is the perturbation sign-proper, and what follows."""
        where = ", ".join(f"{x:.4g}" for x in self.argmin)
        if self.sign_proper:
            return f"sign-proper: Λ = {self.value:.4g} > 0 (at q = ({where})); SDS's theorem applies"
        if self.value >= -self.tolerance:
            return f"semi-sign-proper: Λ = 0 (at q = ({where})); the theorem's bound is not guaranteed"
        return f"not sign-proper: Λ = {self.value:.4g} < 0 at q = ({where}); SDS may diverge"

    def to_dict(self) -> dict:
        """JSON-ready summary (without the samples)."""
        return {
            "value": self.value,
            "argmin": self.argmin,
            "largest": self.largest,
            "perturbation_smallest": self.perturbation_smallest,
            "samples": len(self.states),
            "sign_proper": self.sign_proper,
            "verdict": self.verdict(),
        }


#: the sizes of ``D + Dᵀ``'s eigenvalues a verdict is trusted at: beyond, plant and model differ by
#: more than twelve decades and the rounding of float64 decides the sign
SCALES = (1e-12, 1e12)


def perturbation(plant: Plant, model: Plant, q: Tensor) -> Tensor:
    """``D(q) = Â(q) A(q)⁺ (B, r, r)`` for the true ``plant`` and the ``model`` at states ``q (B, n)``."""
    return plant.control_matrix(q) @ torch.linalg.pinv(model.control_matrix(q))


def _spectra(plant: Plant, model: Plant, q: Tensor) -> tuple[Tensor, Tensor]:
    """The eigenvalues of ``D + Dᵀ`` ``(B, r)``, ascending, and the smallest real part of ``D``'s ``(B,)``."""
    d = perturbation(plant, model, q)
    return torch.linalg.eigvalsh(d + d.transpose(1, 2)), torch.linalg.eigvals(d).real.min(dim=1).values


def _box(plant: Plant) -> tuple[Tensor, Tensor]:
    low, high = plant.low.clone().to(torch.float64), plant.high.clone().to(torch.float64)
    if plant.actuated != slice(None):
        low[plant.actuated] = high[plant.actuated] = 0.0
    return low, high


def sign_properness(
    plant: Plant,
    model: Plant,
    samples: int = 10_000,
    low: Tensor | None = None,
    high: Tensor | None = None,
    seed: int = 0,
    batch: int = 4096,
    *,
    progress: bool = False,
) -> SignProperness:
    """Estimate ``Λ`` over ``samples`` states drawn uniformly from ``[low, high]`` by a generator
    seeded with ``seed``, then refine the smallest by L-BFGS-B within the box.

    The default box is the plant's state space; for a mechanical plant (state ``(θ, θ̇)``, controls
    acting on ``θ̈``) the speeds are held at 0, since ``M(θ)⁻¹`` does not depend on them.

    Raises:
        ValueError: ``samples < 1``, a box of the wrong size or empty, plant and model that
            differ in their dimensions, or by more than float64 resolves (``SCALES``).
    """
    if plant.state_dim != model.state_dim or plant.control_dim != model.control_dim:
        raise ValueError(
            f"plant and model differ: states {plant.state_dim} vs {model.state_dim}, "
            f"controls {plant.control_dim} vs {model.control_dim}"
        )
    if not (isinstance(samples, int) and samples >= 1):
        raise ValueError(f"samples must be a positive integer, got {samples}")
    default_low, default_high = _box(plant)
    low = (default_low if low is None else torch.as_tensor(low)).to(torch.float64)
    high = (default_high if high is None else torch.as_tensor(high)).to(torch.float64)
    if low.shape != (plant.state_dim,) or high.shape != low.shape or not bool((low <= high).all()):
        raise ValueError(
            f"the box needs low <= high, both ({plant.state_dim},); got {low.tolist()} and {high.tolist()}"
        )
    n, r = plant.state_dim, plant.control_dim  # the states, their spectra and their batch's matrices
    memory.require(8 * (samples * (2 * n + r + 1) + 16 * batch * r * r), f"{samples:,} sampled states")
    generator = torch.Generator().manual_seed(seed)
    states = low + torch.rand(samples, n, generator=generator, dtype=torch.float64) * (high - low)
    starts = tqdm(range(0, samples, batch), desc="sampling D", unit="batch", disable=not progress, leave=False)
    spectra = [_spectra(plant, model, states[i : i + batch]) for i in starts]
    eig, own = torch.cat([e for e, _ in spectra]), torch.cat([o for _, o in spectra])
    scale = float(eig.abs().max())
    if not (SCALES[0] <= scale <= SCALES[1]):  # NaN fails too
        raise ValueError(
            f"D + Dᵀ has eigenvalues of size {scale:.3g}: plant and model differ by more than float64 can resolve "
            f"(a verdict needs sizes in [{SCALES[0]:g}, {SCALES[1]:g}]); check their parameters ({plant!r} against "
            f"{model!r})"
        )
    best = int(eig[:, 0].argmin())

    def objective(x: np.ndarray) -> float:
        return float(_spectra(plant, model, torch.from_numpy(x)[None])[0][0, 0])

    bounds = list(zip(low.tolist(), high.tolist()))
    found = minimize(objective, states[best].numpy(), method="L-BFGS-B", bounds=bounds)
    value, argmin = float(eig[best, 0]), states[best].tolist()
    if found.fun < value:
        value, argmin = float(found.fun), found.x.tolist()
    return SignProperness(value, argmin, float(eig[:, -1].max()), states, eig, float(own.min()))


def payload_sweep(masses: list[float], samples: int = 4000, seed: int = 0) -> dict:
    """the 1997 paper's Appendix C: the arm picking up or releasing a payload, end mass ``M₂ → M`` against a
    model of the nominal arm. For each ``M``: ``Λ``, the largest eigenvalue, and ``M·Λ``.

    The joint angles are sampled over ``[−π, π]³``."""
    if not masses or min(masses) <= 0:
        raise ValueError(f"payload masses must be positive, got {masses}")
    model, rows = Arm(NOMINAL), []
    for mass in masses:
        r = sign_properness(Arm(replace(NOMINAL, M2=mass)), model, samples, seed=seed)
        rows.append({"mass": mass, **r.to_dict(), "mass_times_smallest": mass * r.perturbation_smallest})
    return {"model_M2": NOMINAL.M2, "rows": rows}


def plot_payload(sweep: dict):
    """Left: ``Λ`` and the largest eigenvalue of ``D + Dᵀ`` against the payload mass; right: the
    smallest eigenvalue of ``D``, which falls like ``1/M``."""
    from matplotlib.figure import Figure

    rows = sweep["rows"]
    mass = np.array([r["mass"] for r in rows])
    fig = Figure(figsize=(10, 4), layout="constrained")
    (left, right) = fig.subplots(1, 2)
    left.semilogx(mass, [r["value"] for r in rows], "o-", label="Λ = min λ(D + Dᵀ)")
    left.semilogx(mass, [r["largest"] for r in rows], "s-", label="max λ(D + Dᵀ)")
    left.axhline(0, color="k", lw=0.6)
    left.set(xlabel="end mass M (kg)", ylabel="eigenvalue of D + Dᵀ (dimensionless)",
             title="the SP matrix: positive only in a band")  # fmt: skip
    own = np.array([r["perturbation_smallest"] for r in rows])
    right.loglog(mass, own, "o-", label="min Re λ(D)")
    right.loglog(mass, own[-1] * mass[-1] / mass, "k:", label="∝ 1/M")
    right.set(xlabel="end mass M (kg)", ylabel="eigenvalue of D (dimensionless)",
              title="D = M_M⁻¹ M: eigenvalues fall like 1/M")  # fmt: skip
    for ax in (left, right):
        ax.axvline(sweep["model_M2"], color="grey", ls="--", lw=0.8, label="model's M₂")
        ax.legend()
    fig.suptitle("The 1997 paper's Appendix C: the arm picking up or releasing a payload")
    return fig
