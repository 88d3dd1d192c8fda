"""Output files that are either complete or absent (see :func:`pda.atomic.atomic_write`)."""

from __future__ import annotations

import json
from collections.abc import Callable
from functools import partial
from pathlib import Path

from pda.atomic import atomic_write, atomic_write_all

__all__ = ["atomic_write", "dump_json", "write_json", "write_outputs"]


def dump_json(file: str, data) -> None:
    """Write ``data`` as indented JSON to ``file`` (NaN is not JSON: refused)."""
    with open(file, "w") as f:
        json.dump(data, f, indent=2, allow_nan=False)
        f.write("\n")


def write_json(path: str | Path, data) -> Path:
    """Write ``data`` as indented JSON, atomically."""
    return atomic_write(path, lambda tmp: dump_json(tmp, data))


def write_outputs(out: str | Path, figures: dict, data: dict, dpi: int = 110) -> list[Path]:
    """Write matplotlib ``figures`` (``Figure`` objects) as PNG (at ``dpi``) and ``data`` as JSON into
    ``out``, all or none. Keys are file names; a value that is not JSON fails before anything is
    written."""
    for value in data.values():
        json.dumps(value, allow_nan=False)
    out = Path(out)
    files: list[tuple[str | Path, Callable[[str], None]]] = [
        (out / name, partial(fig.savefig, dpi=dpi, format="png")) for name, fig in figures.items()
    ]
    files += [(out / name, partial(dump_json, data=value)) for name, value in data.items()]
    return atomic_write_all(files)
