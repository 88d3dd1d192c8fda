"""Output files that are either complete or absent (see :func:`pda._files.atomic_write`)."""

from __future__ import annotations

import json
from pathlib import Path

from pda._files import atomic_write

__all__ = ["atomic_write", "write_json"]


def write_json(path: str | Path, data) -> Path:
    """Write ``data`` as indented JSON, atomically."""

    def dump(tmp: str) -> None:
        with open(tmp, "w") as f:
            json.dump(data, f, indent=2, allow_nan=False)  # NaN is not JSON: refuse it
            f.write("\n")

    return atomic_write(path, dump)
