import importlib
import json
import subprocess
import sys

import numpy as np
import pytest

from sensorimotor.cli import COMMANDS, main, stored_help


def test_demo_plans_around_the_obstacles_and_reaches_the_goal(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--no-progress"]) == 0
    summary = json.loads((tmp_path / "plan.json").read_text())
    assert summary["plan"]["status"] == "ok" and summary["plan"]["descent_reaches_goal"]
    assert summary["steering"]["outcome"] == "reached goal"
    # the wall blocks the straight line: the path must be far longer than the 1.2 between the points
    assert summary["plan"]["path_length"] > 2.0
    assert summary["steering"]["final_distance"] <= 0.05 + 1e-6  # stops where its path enters the goal circle
    png = (tmp_path / "plan.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert "reached goal" in capsys.readouterr().out


def test_demo_with_spreading_solver_matches(tmp_path):
    assert main(["demo", "--out", str(tmp_path / "a"), "--no-progress", "--max-steps", "3"]) == 0
    assert (
        main(["demo", "--out", str(tmp_path / "b"), "--no-progress", "--max-steps", "3", "--method", "spreading"]) == 0
    )
    a, b = (json.loads((tmp_path / d / "plan.json").read_text()) for d in "ab")
    assert a["plan"]["path_nodes"] == b["plan"]["path_nodes"]
    assert np.isclose(a["plan"]["path_length"], b["plan"]["path_length"])
    assert b["steering"]["mean_sweeps_per_step"] > 0 and a["steering"]["mean_sweeps_per_step"] == 0


def test_goal_inside_an_obstacle_is_a_clear_error_and_writes_nothing(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--goal", "0.0", "0.5", "--no-progress"]) == 2
    assert "inside an obstacle" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_unknown_command_and_help(capsys):
    assert main(["fly"]) == 2
    assert "unknown command 'fly'" in capsys.readouterr().err
    assert main(["--help"]) == 0
    assert "demo" in capsys.readouterr().out


#: what ``pda --help`` must not load: the numerical stack and the library
HEAVY = ("torch", "numpy", "scipy", "matplotlib", "cv2", "pda")


@pytest.mark.parametrize(
    ("args", "code", "loaded"),
    [
        (["--help"], 0, {"sensorimotor", "sensorimotor.cli"}),
        ([], 2, {"sensorimotor", "sensorimotor.cli"}),
        (["--version"], 0, {"sensorimotor", "sensorimotor.cli"}),
        (["fly"], 2, {"sensorimotor", "sensorimotor.cli"}),
        (["navigate", "--help"], 0, None),
        (["train", "--help"], 0, {"sensorimotor", "sensorimotor.cli", "sensorimotor.cli.stored_help"}),
        (["reproduce", "arm", "-h"], 0, {"sensorimotor", "sensorimotor.cli", "sensorimotor.cli.stored_help"}),
    ],
    ids=["help", "no-args", "version", "unknown", "navigate-help", "train-help", "reproduce-arm-help"],
)
def test_help_and_version_load_neither_torch_nor_the_commands(args, code, loaded):
    """A fresh interpreter: the modules a test session has loaded already would hide an import."""
    child = (
        "import json, sys; from sensorimotor.cli import main; code = main(sys.argv[1:]); "
        "print(json.dumps(sorted(sys.modules)), file=sys.stderr); sys.exit(code)"
    )
    proc = subprocess.run([sys.executable, "-c", child, *args], capture_output=True, text=True, timeout=60)
    assert proc.returncode == code, proc.stderr
    modules = json.loads(proc.stderr.strip().splitlines()[-1])
    assert not [m for m in modules if m.split(".")[0] in HEAVY]
    if loaded is not None:  # no command's module either
        assert {m for m in modules if m.split(".")[0] == "sensorimotor"} == loaded


def test_the_stored_help_is_what_each_parser_prints(capsys):
    """``pda <command> --help`` prints the stored text without loading the command: it must be the
    parser's own, for every command and every figure of ``pda reproduce``."""
    for name in stored_help.names():
        assert stored_help.stored(name) == stored_help.render(name), (
            f"the stored --help of 'pda {name}' is stale: run python -m sensorimotor.cli.stored_help"
        )
        command, *words = name.split()
        assert main([command, *words, "--help"]) == 0
        assert capsys.readouterr().out == stored_help.render(name)
    assert stored_help.stored("no such command") is None


@pytest.mark.parametrize("name", list(COMMANDS))
def test_each_commands_summary_is_the_first_line_of_its_modules_docstring(name):
    path, summary = COMMANDS[name]
    module = importlib.import_module(path)
    assert (module.__doc__ or "").strip().partition("\n")[0] == summary
    assert callable(module.main)


def test_commands_leave_matplotlibs_backend_and_pyplot_alone(tmp_path):
    """Issue 13, bug 4: library code drew through pyplot after matplotlib.use("Agg"); it now draws on
    Figure objects, so a session's backend and its open figures are as they were."""
    import matplotlib
    import matplotlib.pyplot as plt

    from sensorimotor.cli import main

    before, open_before = matplotlib.get_backend(), plt.get_fignums()  # other tests' figures are theirs
    matplotlib.use("svg")
    try:
        assert (
            main(["sign-proper", "arm", "--payload", "1", "10", "--samples", "50", "--out", str(tmp_path / "sp")]) == 0
        )
        assert main(["reproduce", "bioreactor", "--out", str(tmp_path / "bio"), "--no-progress"]) == 0
        assert matplotlib.get_backend() == "svg" and plt.get_fignums() == open_before
        assert (tmp_path / "sp" / "sign_proper_payload.png").stat().st_size > 10_000
    finally:
        matplotlib.use(before)


def test_the_main_api_is_exported_from_sensorimotor():
    import sensorimotor
    from sensorimotor.plants import MujocoPlant
    from sensorimotor.sds import SDS

    assert sensorimotor.SDS is SDS and sensorimotor.MujocoPlant is MujocoPlant
    for name in sensorimotor.__all__:
        assert getattr(sensorimotor, name) is not None, name
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        sensorimotor.nope  # noqa: B018
