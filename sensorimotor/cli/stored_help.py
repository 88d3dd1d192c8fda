"""Every command's ``--help``, stored, so that ``pda <command> --help`` loads neither torch nor the command.

A command's parser takes its defaults from the library's settings, which import torch (about
3 s). ``pda <command> --help`` and ``pda reproduce <figure> --help`` (the option last, after
words alone) print the stored text instead: the same text,
since every parser wraps at a fixed width (``_parser.HELP_WIDTH``), and a test checks it against
the parsers. After changing a command's options, store them again::

    python -m sensorimotor.cli.stored_help
"""

from __future__ import annotations

import contextlib
import importlib
import io
import json
from importlib import resources
from pathlib import Path

from sensorimotor.cli import COMMANDS

#: the stored texts, command → its ``--help``, in the package's data
FILE = "data/cli_help.json"


def stored(name: str) -> str | None:
    """The stored ``--help`` of the command ``name`` (``"plan"``, or ``"reproduce fig4"`` for a
    subcommand); None if none is stored."""
    try:
        texts = json.loads((resources.files("sensorimotor") / FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    text = texts.get(name) if isinstance(texts, dict) else None
    return text if isinstance(text, str) else None


def render(name: str) -> str:
    """The ``--help`` that the parser of the command ``name`` (as :func:`stored` names it) prints now
    (imports the command)."""
    command, *words = name.split()
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):
        importlib.import_module(COMMANDS[command][0]).main([*words, "--help"])
    return out.getvalue()


def names() -> list[str]:
    """Every command, and every figure of ``pda reproduce``: the help texts stored."""
    from sensorimotor.cli.reproduce import FIGURES

    return [*COMMANDS, *(f"reproduce {figure}" for figure in FIGURES)]


def write() -> None:
    """Store every command's ``--help`` (a development step, after changing a parser)."""
    from pda.atomic import atomic_write

    target = Path(str(resources.files("sensorimotor") / FILE))
    texts = {name: render(name) for name in names()}
    text = json.dumps(texts, indent=1, ensure_ascii=False) + "\n"

    def save(tmp: str) -> None:
        Path(tmp).write_text(text, encoding="utf-8")

    atomic_write(target, save)
    print(f"stored {len(texts)} --help texts in {target}")


if __name__ == "__main__":
    write()
