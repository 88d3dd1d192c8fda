"""The ``pda`` command line: ``pda <command> [options]``; each command is a module with ``main(argv)``."""

from __future__ import annotations

import sys
from importlib.metadata import version

from tqdm import tqdm

from sensorimotor.cli import demo, goals, navigate, plan, reach, reproduce, sign_proper, train

COMMANDS = {
    "demo": demo,
    "plan": plan,
    "navigate": navigate,
    "train": train,
    "reach": reach,
    "goals": goals,
    "reproduce": reproduce,
    "sign-proper": sign_proper,
}


def main(argv: list[str] | None = None) -> int:
    """Dispatch ``argv`` (default ``sys.argv[1:]``) to a command; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "--version":
        print(f"pda {version('pda-neurocontrol')}")
        return 0
    if not argv or argv[0] in ("-h", "--help"):
        print("usage: pda <command> [options]   (pda <command> --help: its options; pda --version)\n\ncommands:")
        for name, module in COMMANDS.items():
            summary = (module.__doc__ or "").strip().partition("\n")[0]
            print(f"  {name:12s} {summary.replace('``', '')}")
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"pda: error: unknown command {name!r}; choose one of {', '.join(COMMANDS)}", file=sys.stderr)
        return 2
    try:
        return COMMANDS[name].main(rest)
    except SystemExit as stop:  # argparse: --help (0) or a usage error (2)
        return stop.code if isinstance(stop.code, int) else 2
    except KeyboardInterrupt:  # Ctrl-C: the writers have removed their temporary files
        for bar in list(tqdm._instances):  # progress bars end before the message, not after it
            bar.close()
        print(f"pda {name}: interrupted; no output was left half-written", file=sys.stderr)
        return 130
    except (OSError, MemoryError) as err:  # a write that failed after the work, memory that ran out
        why = str(err) or type(err).__name__
        print(f"pda {name}: error: {why}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
