"""Start-up time of the ``pda`` command line: ``pda --help`` and each ``pda <command> --help``.

Each is timed in a fresh subprocess (best of ``--repeat`` runs) and printed in seconds and as a
ratio to ``python -c pass``, the interpreter's own start, timed the same way. The top-level help
imports neither torch nor the library (target: ≤ 1 s on an idle machine).

Run: ``python tests/benchmarks/bench_cli.py [--repeat N]``
"""

from __future__ import annotations

import argparse
import subprocess
import sys

from _timing import best_of  # this folder: the scripts run from here

from sensorimotor.cli import COMMANDS

CODE = "import sys; from sensorimotor.cli import main; sys.exit(main(sys.argv[1:]))"  # what the pda script runs


def run(*args: str) -> None:
    """Run ``pda *args`` in a fresh interpreter (``python -c pass`` when ``args`` is empty)."""
    command = [sys.executable, "-c", CODE, *args] if args else [sys.executable, "-c", "pass"]
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--repeat", type=int, default=5, help="runs of each command; the fastest counts (default 5)")
    repeat = p.parse_args().repeat
    base = best_of(run, repeat)
    print(f"{'command':28s} {'seconds':>8s} {'× python -c pass':>17s}")
    print(f"{'python -c pass':28s} {base:8.3f} {1.0:17.1f}")
    for args in [("--help",), *((name, "--help") for name in COMMANDS)]:
        t = best_of(lambda: run(*args), repeat)
        print(f"{'pda ' + ' '.join(args):28s} {t:8.3f} {t / base:17.1f}")


if __name__ == "__main__":
    main()
