"""The ``pda`` command line: ``pda <command> [options]``; each command is a module with ``main(argv)``.

A command's module is imported only when it runs, so ``pda --help`` loads neither torch nor the library,
and ``pda <command> --help`` prints the command's stored help (``stored_help.py``) without loading it.
"""

from __future__ import annotations

import importlib
import sys

#: command → (its module, the first line of the module's docstring: the summary ``pda --help`` prints)
COMMANDS = {
    "demo": (
        "sensorimotor.cli.demo",
        "Plan around obstacles on the pre-wired 20×20 network, steer a plant, save a picture.",
    ),
    "plan": (
        "sensorimotor.cli.plan",
        "Plan paths on an obstacle map's own grid: one start and goal (a picture), or every scenario of a .scen file.",
    ),
    "navigate": (
        "sensorimotor.cli.navigate",
        "Steer a point plant through an obstacle map with the PDA network, sensing it through the retina.",
    ),
    "train": (
        "sensorimotor.cli.train",
        "Train the PDA map by motor babbling and Hebbian learning: ``pda train --samples N --out FILE``.",
    ),
    "reach": (
        "sensorimotor.cli.reach",
        "Reach among obstacles with the 3-joint arm: the PDA map + SDS beside OMPL + computed torque.",
    ),
    "goals": (
        "sensorimotor.cli.goals",
        "Random joint goals on a MuJoCo model: SDS (exact, wrong model, learnt map) beside computed torque.",
    ),
    "reproduce": (
        "sensorimotor.cli.reproduce",
        "Reproduce a figure of the papers: ``pda reproduce fig4|bioreactor|arm|claims --out DIR``.",
    ),
    "sign-proper": (
        "sensorimotor.cli.sign_proper",
        "Is a perturbation sign-proper? Estimate ``Λ = inf λ_min(D + Dᵀ)`` for a plant against a model.",
    ),
}


def main(argv: list[str] | None = None) -> int:
    """Dispatch ``argv`` (default ``sys.argv[1:]``) to a command; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "--version":
        from importlib.metadata import version

        print(f"pda {version('pda-neurocontrol')}")
        return 0
    if not argv or argv[0] in ("-h", "--help"):
        print("usage: pda <command> [options]   (pda <command> --help: its options; pda --version)\n\ncommands:")
        for name, (_, summary) in COMMANDS.items():
            print(f"  {name:12s} {summary.replace('``', '')}")
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"pda: error: unknown command {name!r}; choose one of {', '.join(COMMANDS)}", file=sys.stderr)
        return 2
    if rest and rest[-1] in ("-h", "--help") and not any(w.startswith("-") for w in rest[:-1]):
        from sensorimotor.cli.stored_help import stored  # the stored text: no torch, no command module

        text = stored(" ".join([name, *rest[:-1]]))
        if text is not None:
            print(text, end="")
            return 0
    try:
        return importlib.import_module(COMMANDS[name][0]).main(rest)
    except SystemExit as stop:  # argparse: --help (0) or a usage error (2)
        return stop.code if isinstance(stop.code, int) else 2
    except KeyboardInterrupt:  # Ctrl-C: the writers have removed their temporary files
        from tqdm import tqdm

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
