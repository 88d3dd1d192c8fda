"""The argument parser every ``pda`` command uses, and its value types.

``type=int`` and ``type=float`` in a :class:`Parser` read numbers the way people write them
(``1e6`` and ``200_000`` are whole numbers; NaN and infinity are refused), with errors that say
what was expected. :func:`output_file` and :func:`output_folder` check an output location while the
options are read, before any work.
"""

from __future__ import annotations

import argparse
import math
import re
from collections.abc import Callable
from pathlib import Path


def integer(text: str) -> int:
    """A whole number: ``12``, ``200_000`` or ``1e6``."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if not (math.isfinite(value) and value.is_integer() and abs(value) < 2**63):
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}")
    return int(value)


def number(text: str) -> float:
    """A finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def within(low: int, high: int) -> Callable[[str], int]:
    """A whole number in ``[low, high]``."""

    def parse(text: str) -> int:
        value = integer(text)
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must lie in [{low:,}, {high:,}], got {value:,}")
        return value

    return parse


def _output(text: str, folder: bool) -> Path:
    from pda.atomic import check_writable  # here, not above: importing pda loads torch

    try:
        return check_writable(text, folder=folder)
    except OSError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def output_file(text: str) -> Path:
    """A file the command will write (checked now: not a folder, in a folder that takes new files)."""
    return _output(text, folder=False)


def output_folder(text: str) -> Path:
    """A folder the command will write into (checked now: not a file, accepts new files)."""
    return _output(text, folder=True)


#: the width of every command's ``--help``, whatever the terminal: the stored help (``stored_help``) is the same text
HELP_WIDTH = 100


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """The descriptions as written, the options wrapped at :data:`HELP_WIDTH` columns."""

    def __init__(self, prog: str):
        super().__init__(prog, width=HELP_WIDTH)


class Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line: ``pda <command>: error: …`` (exit 2)."""

    def __init__(self, *args, **kwargs):
        if kwargs.get("description"):  # docstrings' reST literals read as plain text in --help
            kwargs["description"] = re.sub(r":\w+:`~?([^`]+)`", r"\1", kwargs["description"]).replace("``", "")
        kwargs.setdefault("formatter_class", _Formatter)
        super().__init__(*args, **kwargs)
        self.register("type", int, integer)
        self.register("type", float, number)

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")
