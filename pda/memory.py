"""Memory checked before a big allocation: what cannot fit is refused with the estimate and the limit.

The estimates are measured peaks (tables and their temporaries), rounded up; the limit is the memory
available now (``MemAvailable``, or the process's cgroup limit when that is lower).
"""

from __future__ import annotations

import os
from pathlib import Path


def available_bytes() -> int:
    """Memory this process may still allocate, in bytes (Linux: ``MemAvailable`` and the cgroup
    limit; elsewhere the physical memory)."""
    limits = []
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                limits.append(int(line.split()[1]) * 1024)
    except OSError:
        pass
    try:
        text = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if text.isdigit():
            used = int(Path("/sys/fs/cgroup/memory.current").read_text())
            limits.append(int(text) - used)
    except (OSError, ValueError):
        pass
    if not limits:
        limits.append(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    return max(0, min(limits))


def size_text(nbytes: float) -> str:
    """``nbytes`` as ``"1.2 GiB"``."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(nbytes) < 1024 or unit == "PiB":
            return f"{nbytes:.1f} {unit}" if unit != "B" else f"{nbytes:.0f} B"
        nbytes /= 1024
    raise AssertionError("unreachable")


def require(nbytes: float, what: str, hint: str = "") -> None:
    """Refuse, before allocating, a request of about ``nbytes`` bytes that the available memory
    cannot hold.

    Raises:
        ValueError: ``what`` needs more than is available; the message gives both numbers and ``hint``.
    """
    limit = available_bytes()
    if nbytes > limit:
        raise ValueError(
            f"{what} would need about {size_text(nbytes)} of memory, and {size_text(limit)} is available"
            + (f" ({hint})" if hint else "")
        )
