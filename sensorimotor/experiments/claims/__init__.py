"""The papers' further claims, each a run, a picture, a number and a verdict (``pda reproduce claims``).

Each module reproduces one claim (or one group of claims) of the 1997 paper (000), the 1997
conference paper (001) or the book chapter (002) and returns a :class:`ClaimResult`; the
registry :data:`CLAIMS` names them in the order of the docs' table. ``reproduce(config=None, *,
progress=False)`` in each module runs it with its default settings (the module's ``…Config``
dataclass; a test passes a smaller one).

:func:`run_claims` runs several and gathers them in a :class:`ClaimsResult`, whose ``write(out)``
writes ``claims.json`` and every claim's pictures (named ``<key>_….png``).
"""

from __future__ import annotations

import abc
import enum
import importlib
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from tqdm import tqdm

from sensorimotor.experiments import Result

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["CLAIMS", "ClaimResult", "ClaimsResult", "Verdict", "finite", "loglog_slope", "run_claims", "shown"]

#: key → (module, what it reproduces), in the order of the docs' table.
CLAIMS: dict[str, tuple[str, str]] = {
    "changing": ("changing", "perturbations that change during a run (a payload, a step in γ, a rotation)"),
    "noise": ("noise", "noise at the controller's input and output is compensated, before the integrator amplified"),
    "adaptation": ("adaptation", "on-line learning while controlling the bioreactor and the arm"),
    "gain": ("gain", "a gain that rises while the error is large, against a fixed gain"),
    "open_loop": ("open_loop", "the open-loop reactor: a stable set point and a limit cycle"),
    "refinement": ("refinement", "the map becomes exact as the grid is refined"),
    "theorem": ("theorem", "Theorem 1: absorption time, region of attraction, the linear-plant bound"),
    "readings": ("readings", "readings of the scans made explicit: λ per step, the sign of the γ error, the arm"),
    "redundant": ("redundant", "redundant plants, and SDS against PD/PID"),
}


class Verdict(enum.Enum):
    """How a claim came out."""

    REPRODUCED = "reproduced"
    PARTLY = "partly reproduced"
    NOT = "not reproduced"


class ClaimResult(abc.ABC):
    """What a claim's ``reproduce`` returns.

    Attributes:
        key: the claim's key in :data:`CLAIMS` (its pictures are named ``<key>_….png``).
        statement: what the paper says, in a sentence.
        source: where it says it (paper, section, figure), e.g. ``"000 §6.2"``.
    """

    key: ClassVar[str]
    statement: ClassVar[str]
    source: ClassVar[str]

    @property
    @abc.abstractmethod
    def verdict(self) -> Verdict:
        """Reproduced, partly or not, from the measured numbers."""

    @property
    @abc.abstractmethod
    def outcome(self) -> str:
        """The measured outcome in one or two sentences, with its numbers, and why the verdict."""

    @abc.abstractmethod
    def to_dict(self) -> dict[str, Any]:
        """The settings and the measured numbers, JSON-ready."""

    @abc.abstractmethod
    def figures(self) -> dict[str, Figure]:
        """The pictures, by file name (each starting with ``<key>_``)."""

    @abc.abstractmethod
    def table(self) -> str:
        """The measured numbers as a short text table."""


@dataclass
class ClaimsResult(Result):
    """Several claims' results (see :class:`sensorimotor.experiments.Result`).

    Attributes:
        claims: the results, in the order they ran.
    """

    name: ClassVar[str] = "claims"
    claims: list[ClaimResult]

    def __getitem__(self, key: str) -> ClaimResult:
        """The result of the claim ``key``."""
        for claim in self.claims:
            if claim.key == key:
                return claim
        raise KeyError(f"no claim {key!r} in this result; it has {', '.join(c.key for c in self.claims)}")

    def _entry(self, claim: ClaimResult) -> dict[str, Any]:
        return {
            "statement": claim.statement,
            "source": claim.source,
            "verdict": claim.verdict.value,
            "outcome": claim.outcome,
        }

    def to_dict(self) -> dict[str, Any]:
        """``claims.json``: per claim its statement, source, verdict, outcome and numbers (a number
        that was not measured, NaN, as null)."""
        return {c.key: {**self._entry(c), "measured": finite(c.to_dict())} for c in self.claims}

    def summary(self) -> dict[str, Any]:
        """Per claim its statement, source, verdict and outcome."""
        return {c.key: self._entry(c) for c in self.claims}

    def figures(self) -> dict[str, Figure]:
        """Every claim's pictures."""
        return {name: fig for c in self.claims for name, fig in c.figures().items()}

    def table(self) -> str:
        """Claim by claim: the source and verdict, the outcome, then its own table."""
        blocks = []
        for c in self.claims:
            blocks.append(f"[{c.key}] {c.source}: {c.statement}\n  → {c.verdict.value}: {c.outcome}\n{c.table()}")
        return "\n\n".join(blocks)


def shown(x: float | None, form: str) -> str:
    """``x`` formatted as ``form`` (e.g. ``"+.2f"``), or "not measured" for None."""
    return "not measured" if x is None else format(x, form)


def finite(record: Any) -> Any:
    """``record`` (JSON-ready lists, dicts and numbers) with every NaN or infinite float as None."""
    if isinstance(record, dict):
        return {k: finite(v) for k, v in record.items()}
    if isinstance(record, list | tuple):
        return [finite(v) for v in record]
    if isinstance(record, float) and not math.isfinite(record):
        return None
    return record


def loglog_slope(x: Any, y: Any) -> float | None:
    """The least-squares slope of ``log y`` against ``log x``: the ``p`` of the best fit ``y ∝ x^p``.

    Only the pairs where both ``x`` and ``y`` are finite and positive are fitted (a zero, a NaN or
    an infinite reading is left out, not turned into ``log 0``).

    Args:
        x: the abscissae, a sequence of numbers.
        y: the readings, as many.

    Returns:
        The slope ``p``, or None ("not measured") where fewer than two such pairs remain (or they
        all share one ``x``).
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.shape != y.shape:
        raise ValueError(f"x and y must have the same shape, got {x.shape} and {y.shape}")
    keep = np.isfinite(x) & (x > 0) & np.isfinite(y) & (y > 0)
    if np.unique(x[keep]).size < 2:
        return None
    return float(np.polyfit(np.log(x[keep]), np.log(y[keep]), 1)[0])


def run_claims(keys: Sequence[str] | None = None, *, progress: bool = False) -> ClaimsResult:
    """Reproduce the claims ``keys`` (None: all of :data:`CLAIMS`) with their default settings.

    Raises:
        ValueError: an unknown key.
    """
    keys = list(CLAIMS) if keys is None else list(keys)
    unknown = [k for k in keys if k not in CLAIMS]
    if unknown:
        raise ValueError(f"unknown claim {', '.join(map(repr, unknown))}; choose from {', '.join(CLAIMS)}")
    results = []
    for key in tqdm(keys, desc="claims", unit="claim", disable=not progress, leave=False):
        module = importlib.import_module(f"{__name__}.{CLAIMS[key][0]}")
        results.append(module.reproduce(progress=progress))
    return ClaimsResult(results)
