"""Output files that are either complete or absent (see :func:`pda._files.atomic_write`)."""

from __future__ import annotations

import json
from pathlib import Path

from pda._files import atomic_write

__all__ = ["atomic_write", "dump_json", "write_json"]


def dump_json(file: str, data) -> None:
    """Write ``data`` as indented JSON to ``file`` (NaN is not JSON: refused)."""
    with open(file, "w") as f:
        json.dump(data, f, indent=2, allow_nan=False)
        f.write("\n")


def write_json(path: str | Path, data) -> Path:
    """Write ``data`` as indented JSON, atomically."""
    return atomic_write(path, lambda tmp: dump_json(tmp, data))
