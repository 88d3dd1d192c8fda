"""One intra-op thread for small work: torch's thread count for a block, restored after it.

On small batches a second thread gains little when the machine is idle and costs several times
over when it is not: every OpenMP region waits for the thread that lost its core
(``tests/benchmarks/bench_threads.py``). :func:`threads_for` runs a block of work on ``rows``
rows (plans, plants, samples) on one thread below :data:`SMALL_WORK` rows and leaves the count
alone otherwise; either way the previous count is back after the block, also on error.

Override: the environment variable ``PDA_THREADS``, read on entry to every block. Unset, empty or
``auto``: the rule above; ``off``: never change the count; a positive integer ``n``: ``n``
threads in every block, whatever its size.

Example:
    >>> import torch
    >>> before = torch.get_num_threads()
    >>> with threads_for(16):
    ...     torch.get_num_threads()
    1
    >>> torch.get_num_threads() == before
    True
"""

from __future__ import annotations

import operator
import os
from collections.abc import Iterator
from contextlib import contextmanager

import torch

#: Rows below which a block runs on one thread, measured by ``tests/benchmarks/bench_threads.py``
#: (2 cores, 20×20 network, float32; time with 2 threads over time with 1, best of 5). Idle, a
#: second thread pays from about 1,024 rows (closed loop 0.76×, learn 0.89×, planner 0.67× there;
#: the planner from 256 rows, 0.81×) and gains nothing below (0.9–1.0×). Beside one busy process
#: it costs several times over below 1,024 rows (closed loop 4–13× at B = 16–256, planner 1.2–38×
#: at B = 64–256, learn 4–16×). So one thread below 1,024 rows; from there torch's own count
#: (more cores, more gain), which a busy machine may want to cap with ``PDA_THREADS=1``.
SMALL_WORK = 1024

ENVIRONMENT = "PDA_THREADS"  #: the environment variable of the override (module docstring)


def override() -> int | str | None:
    """What ``PDA_THREADS`` asks for: a thread count, ``"off"``, or None for the measured rule.

    Raises:
        ValueError: ``PDA_THREADS`` is not empty, ``auto``, ``off`` or a positive integer.
    """
    raw = os.environ.get(ENVIRONMENT, "")
    value = raw.strip().lower()
    if value in ("", "auto"):
        return None
    if value == "off":
        return "off"
    if value.isascii() and value.isdigit() and int(value) >= 1:
        return int(value)
    raise ValueError(
        f"{ENVIRONMENT} must be 'auto' (or unset), 'off' or a positive integer number of threads; got {raw!r}"
    )


def thread_count(rows: int) -> int | None:
    """The thread count :func:`threads_for` sets for work on ``rows`` rows; None: left as it is.

    Raises:
        ValueError: ``rows`` is negative, or ``PDA_THREADS`` is bad (:func:`override`).
        TypeError: ``rows`` is not an integer.
    """
    rows = operator.index(rows)
    if rows < 0:
        raise ValueError(f"rows must be >= 0; got {rows}")
    forced = override()
    if forced == "off":
        return None
    if isinstance(forced, int):
        return forced
    return 1 if rows < SMALL_WORK else None


@contextmanager
def threads_for(rows: int) -> Iterator[None]:
    """Run the block on the thread count :func:`thread_count` picks for ``rows`` rows of work.

    Args:
        rows: the batch size of the work in the block (plans, plants, samples).

    The previous count is restored on exit, also on error (and if the block changed it), so
    blocks nest: an inner block that leaves the count alone runs on the outer block's.
    """
    threads = thread_count(rows)
    previous = torch.get_num_threads()
    if threads is not None and threads != previous:
        torch.set_num_threads(threads)
    try:
        yield
    finally:
        if torch.get_num_threads() != previous:
            torch.set_num_threads(previous)
