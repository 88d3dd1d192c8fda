"""Output files that are either complete or absent: write to a temporary file, then rename."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: str | Path, write: Callable[[str], None]) -> Path:
    """Call ``write(tmp_path)``, then move the finished file to ``path`` (no half-written file)."""
    return atomic_write_all([(path, write)])[0]


def atomic_write_all(files: list[tuple[str | Path, Callable[[str], None]]]) -> list[Path]:
    """Write several files all or none: every ``write(tmp)`` first, then every rename."""
    done: list[tuple[str, Path]] = []
    try:
        for path, write in files:
            path = Path(path)
            if path.is_dir():
                raise IsADirectoryError(f"{path} is a directory, not a file to write")
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
            os.close(fd)
            done.append((tmp, path))
            write(tmp)
            os.chmod(tmp, 0o666 & ~_umask())
    except BaseException:
        for tmp, _ in done:
            os.unlink(tmp)
        raise
    for tmp, path in done:
        os.replace(tmp, path)
    return [path for _, path in done]
