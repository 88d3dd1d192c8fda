"""Reproductions of the papers' figures; each module has a config, a ``run`` and its pictures.

Each ``run_*`` returns a :class:`Result`: typed panels and runs, the resolved ``config``, and

* ``to_dict()``: the JSON-ready record saved as ``<name>.json``;
* ``summary()``: its short part (what ``pda reproduce FIGURE --json`` prints);
* ``figures()``: the pictures, file name → :class:`matplotlib.figure.Figure`;
* ``table()``: the text table ``pda reproduce`` prints;
* ``write(out)``: the JSON and the pictures written into the folder ``out``, all or none.
"""

from __future__ import annotations

import abc
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["Result"]


class Result(abc.ABC):
    """What a reproduction returns; ``name`` names its JSON file (``fig4`` → ``fig4.json``)."""

    name: ClassVar[str]

    @abc.abstractmethod
    def to_dict(self) -> dict[str, Any]:
        """The JSON-ready record of every run, its summary and the settings."""

    @abc.abstractmethod
    def summary(self) -> dict[str, Any]:
        """The summaries alone, JSON-ready (no sampled trajectories)."""

    @abc.abstractmethod
    def figures(self) -> dict[str, Figure]:
        """The pictures, by the file name they are saved as."""

    @abc.abstractmethod
    def table(self) -> str:
        """The outcome as a short text table."""

    def write(self, out: str | Path, *, dpi: int = 110) -> list[Path]:
        """Write the pictures (PNG) and ``<name>.json`` into the folder ``out``, all or none.

        Args:
            out: the folder (made if missing).
            dpi: the pictures' resolution.

        Returns:
            The paths written, the pictures first.
        """
        from sensorimotor.io import write_outputs

        return write_outputs(out, self.figures(), {f"{self.name}.json": self.to_dict()}, dpi=dpi)
