"""What a new user meets first: outputs written to what they name, the right kind of checkpoint, output
locations checked before the work, memory estimated before it is allocated, Ctrl-C, messages and help."""

import fnmatch
import json
import os
import re
import signal
import socket
import stat
import subprocess
import sys
import threading
import time
from importlib.metadata import version
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from pda import PDAController
from pda.atomic import atomic_write, atomic_write_all
from pda.checkpoint import save
from sensorimotor.cli import COMMANDS, main

ROOT = Path(__file__).resolve().parents[1]


def _text(content: str):
    return lambda tmp: Path(tmp).write_text(content)


def _one_line_error(err: str, *words: str) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    for word in words:
        assert word in lines[0], lines[0]


# ------------------------------------------------------------------- 1. outputs are written, not replaced
def test_a_symlink_is_followed_and_kept(tmp_path):
    real = tmp_path / "real.json"
    real.write_text("old")
    real.chmod(0o640)
    (tmp_path / "link.json").symlink_to(real)
    atomic_write(tmp_path / "link.json", _text("new"))
    assert (tmp_path / "link.json").is_symlink() and real.read_text() == "new"
    assert stat.S_IMODE(real.stat().st_mode) == 0o640  # the target keeps its permissions
    (tmp_path / "dangling.json").symlink_to(tmp_path / "made" / "here.json")
    atomic_write(tmp_path / "dangling.json", _text("x"))
    assert (tmp_path / "dangling.json").is_symlink() and (tmp_path / "made" / "here.json").read_text() == "x"


def _device(folder: Path, name: str, minor: int) -> Path:
    """A character device of its own (``/dev/null`` is 1, 3; ``/dev/full`` 1, 7) where this user may
    make one, so that a writer that replaces devices destroys only that; else the system's, which only
    root could replace."""
    path = folder / name
    try:
        os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, minor))
    except PermissionError:
        return Path("/dev") / name
    return path


def test_a_device_is_written_through_not_replaced(tmp_path, capsys):
    null = _device(tmp_path, "null", 3)
    before = os.stat(null)
    assert main(["plan", "--map", "maze", "--size", "16", "--start", "1", "1", "--goal", "5", "1",
                 "--json", str(null)]) == 0  # fmt: skip
    after = os.stat(null)
    assert stat.S_ISCHR(after.st_mode) and after.st_rdev == before.st_rdev and after.st_ino == before.st_ino
    assert f"wrote {null}" in capsys.readouterr().out


def test_a_fifo_is_written_through_to_its_reader(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_text()))
    reader.start()
    for _ in range(200):  # until the reader has opened its end
        try:
            atomic_write(fifo, _text('{"a": 1}'))
            break
        except OSError as err:
            assert "no process is reading" in str(err)
            time.sleep(0.01)
    reader.join(5)
    assert got == ['{"a": 1}'] and stat.S_ISFIFO(fifo.stat().st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pipe"]


def test_a_fifo_nobody_reads_is_refused_at_once_and_nothing_is_written(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(OSError, match="FIFO that no process is reading"):
        atomic_write_all([(tmp_path / "a.json", _text("a")), (fifo, _text("b"))])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pipe"]  # all or none: a.json is not there
    assert stat.S_ISFIFO(fifo.stat().st_mode)


def test_a_socket_is_refused(tmp_path):
    from pda.atomic import check_writable

    path = tmp_path / "s"
    with socket.socket(socket.AF_UNIX) as s:
        s.bind(str(path))
        with pytest.raises(OSError, match="socket or block device"):
            atomic_write(path, _text("x"))
        with pytest.raises(OSError, match="socket or block device"):
            check_writable(path)
        assert stat.S_ISSOCK(path.stat().st_mode)


def test_a_full_device_is_a_one_line_error(tmp_path, capsys):
    full = _device(tmp_path, "full", 7)
    assert main(["train", "--samples", "2048", "--grid", "8", "--no-progress", "--out", str(full)]) == 2
    _one_line_error(capsys.readouterr().err, f"could not write {full}", "No space left")
    assert stat.S_ISCHR(os.stat(full).st_mode)


def test_a_full_disk_says_so_instead_of_torchs_stream_error(tmp_path, monkeypatch):
    def torch_on_a_full_disk(tmp):
        Path(tmp).write_bytes(b"partial")
        raise RuntimeError("[enforce fail at inline_container.cc:672] . unexpected pos 576 vs 534")

    monkeypatch.setattr("shutil.disk_usage", lambda path: SimpleNamespace(total=1, used=1, free=0))
    with pytest.raises(OSError, match=r"could not write .*m\.pt: its disk is full \(0\.0 MiB free\)"):
        atomic_write(tmp_path / "m.pt", torch_on_a_full_disk)
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------- 2. the right kind of checkpoint
@pytest.fixture(scope="module")
def geometry_only(tmp_path_factory):
    path = tmp_path_factory.mktemp("geometry") / "geometry.pt"
    out = tmp_path_factory.mktemp("geometry-out")
    assert main(["train", "--stage", "geometry", "--samples", "2000", "--grid", "8", "--no-progress",
                 "--out", str(path), "--json", str(out / "report.json")]) == 0  # fmt: skip
    return path


def test_checkpoints_say_what_they_hold(geometry_only, tmp_path):
    from pda.checkpoint import holds

    assert torch.load(geometry_only, weights_only=True)["holds"] == ["retina", "geometry", "graph", "planner"]
    net = PDAController.prewired(6)
    assert holds(net)[-1] == "commands"
    assert torch.load(save(net, tmp_path / "full.pt"), weights_only=True)["holds"][-1] == "commands"


@pytest.mark.parametrize(
    "command",
    [
        ["demo", "--size", "8", "--max-steps", "3"],
        ["reproduce", "fig4"],
        ["navigate", "--map", "maze", "--size", "16", "--start", "1", "1", "--goal", "5", "1"],
    ],
    ids=["demo", "reproduce-fig4", "navigate"],
)
def test_a_geometry_only_checkpoint_is_refused_naming_the_next_step(command, geometry_only, tmp_path, capsys):
    out = tmp_path / "out"
    args = [*command, "--checkpoint", str(geometry_only), "--no-progress"]
    args += ["--out", str(out)]
    assert main(args) == 2
    _one_line_error(capsys.readouterr().err, "without trained commands", f"pda train --geometry {geometry_only}")
    assert not out.exists()


def test_a_joint_space_network_is_refused_by_a_2d_command(tmp_path):
    from pda.checkpoint import load_trained

    path = save(PDAController.prewired(4, dim=3), tmp_path / "joints.pt")
    with pytest.raises(ValueError, match="over 3 dimensions"):
        load_trained(path)
    assert load_trained(save(PDAController.prewired(6), tmp_path / "plane.pt")).dim == 2


# ------------------------------------------------------------------- 3. output locations checked first
@pytest.fixture
def read_only_folder(tmp_path):
    """A folder that accepts no new files even for root (sysfs), or a mode-555 folder for other users."""
    if os.geteuid() != 0:
        folder = tmp_path / "locked"
        folder.mkdir(mode=0o555)
        yield folder
        folder.chmod(0o755)
    else:
        yield Path("/sys")


def _no_work(monkeypatch):
    """Make the commands' work fail loudly, so that a check that comes after it is noticed."""

    def work(*args, **kwargs):
        raise AssertionError("the work started before the output location was checked")

    for target in ("sensorimotor.cli.train.train", "sensorimotor.cli.demo.run_demo",
                   "sensorimotor.cli.plan.GridPlanner", "sensorimotor.cli.reproduce.fig4.run_fig4",
                   "sensorimotor.cli.goals.run_goals", "sensorimotor.cli.reach.run",
                   "sensorimotor.cli.sign_proper.sign_properness"):  # fmt: skip
        monkeypatch.setattr(target, work)


PLAN = ["plan", "--map", "maze", "--size", "16", "--start", "1", "1", "--goal", "5", "1"]


def _cases(folder: Path, file: Path):
    return [
        (["demo", "--out", str(folder)], "--out"),
        ([*PLAN, "--out", str(folder)], "--out"),
        ([*PLAN, "--json", str(folder / "plan.json")], "--json"),
        (["train", "--out", str(folder / "m.pt")], "--out"),
        (["train", "--plot", str(folder)], "--plot"),
        (["reproduce", "fig4", "--out", str(folder)], "--out"),
        (["reach", "--out", str(folder)], "--out"),
        (["goals", "--out", str(folder)], "--out"),
        (["sign-proper", "arm", "--out", str(folder)], "--out"),
    ]


def test_a_read_only_output_folder_is_a_one_line_error_before_any_work(read_only_folder, monkeypatch, capsys):
    _no_work(monkeypatch)
    for args, option in _cases(read_only_folder / "out", read_only_folder):
        assert main(args) == 2, args
        _one_line_error(capsys.readouterr().err, f"argument {option}", "does not accept new files")


def test_a_file_for_a_folder_and_a_folder_for_a_file_are_refused_before_any_work(tmp_path, monkeypatch, capsys):
    _no_work(monkeypatch)
    file = tmp_path / "a-file"
    file.write_text("")
    for args, option in [
        (["demo", "--out", str(file)], "--out"),
        ([*PLAN, "--json", str(tmp_path)], "--json"),
        ([*PLAN, "--out", str(file)], "--out"),
        (["train", "--out", str(tmp_path)], "--out"),
        (["train", "--json", str(tmp_path)], "--json"),
        (["reproduce", "arm", "--out", str(file)], "--out"),
        (["reach", "--json", str(tmp_path)], "--json"),
        (["goals", "--out", str(file / "below")], "--out"),
    ]:
        assert main(args) == 2, args
        _one_line_error(capsys.readouterr().err, f"argument {option}")
    assert file.read_text() == "" and sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]


# ------------------------------------------------------------------- 4. memory estimated before it is allocated
@pytest.mark.parametrize(
    ("args", "what"),
    [
        (["plan", "--map", "rooms", "--size", "100000", "--start", "1", "1", "--goal", "5", "1"], "100000×100000 map"),
        (["navigate", "--map", "maze", "--retina", "500", "--start", "1", "1", "--goal", "5", "1"],
         "500×500 retina's dense filters"),
        (["train", "--stage", "geometry", "--neurons", "100000"], "100,000 neurons"),
        (["demo", "--size", "2000"], "2000×2000 retina"),
        (["sign-proper", "arm", "--samples", "1e9"], "1,000,000,000 sampled states"),
    ],
    ids=["map", "retina", "neurons", "demo", "sign-proper"],
)  # fmt: skip
def test_an_oversize_request_is_refused_with_its_estimate(args, what, tmp_path, capsys):
    assert main([*args, "--no-progress"]) == 2
    err = capsys.readouterr().err
    _one_line_error(err, what, "of memory, and", "is available")
    needed, limit = re.findall(r"about ([\d.]+ \w+) of memory, and ([\d.]+ \w+) is available", err)[0]
    units = {"KiB": 2**10, "MiB": 2**20, "GiB": 2**30, "TiB": 2**40, "PiB": 2**50}
    assert float(needed.split()[0]) * units[needed.split()[1]] > float(limit.split()[0]) * units[limit.split()[1]]


def test_the_estimate_is_what_is_compared_with_the_limit(monkeypatch):
    from pda import memory

    k = 12 * 12  # a 12×12 retina: dense filters (144, 144) of float32 and three temporaries
    need = 4 * k * k * 4
    monkeypatch.setattr(memory, "available_bytes", lambda: need - 1)
    with pytest.raises(ValueError, match=r"12×12 retina's dense filters \(144 × 144\) would need about 324\.0 KiB"):
        PDAController.prewired(12)
    monkeypatch.setattr(memory, "available_bytes", lambda: need)
    assert PDAController.prewired(12).retina.size == 12


def test_available_memory_is_read_from_the_system():
    from pda import memory

    with open("/proc/meminfo") as f:
        total = int(next(line for line in f if line.startswith("MemTotal:")).split()[1]) * 1024
    assert 0 < memory.available_bytes() <= total


def test_a_large_map_reports_each_phase(monkeypatch, capsys):
    monkeypatch.setattr("sensorimotor.cli.plan.LARGE", 10)
    assert main(PLAN) == 0
    err = capsys.readouterr().err
    for phase in ("making the 16×16 maze map", "building the graph", "planning 1 path", "Dijkstra"):
        assert phase in err
    assert main([*PLAN, "--no-progress"]) == 0 and capsys.readouterr().err == ""


# ------------------------------------------------------------------- 5. Ctrl-C
def test_ctrl_c_exits_130_with_one_line_and_leaves_nothing(tmp_path):
    code = "import sys; from sensorimotor.cli import main; sys.exit(main())"
    args = ["train", "--samples", "100000000", "--grid", "8", "--out", str(tmp_path / "m.pt"), "--json",
            str(tmp_path / "r.json")]  # fmt: skip
    proc = subprocess.Popen([sys.executable, "-c", code, *args], stderr=subprocess.PIPE, cwd=tmp_path)
    started = b""
    while b"babbling" not in started:  # the progress bar: the work is under way
        chunk = proc.stderr.read1(4096)
        assert chunk, f"the command ended before its work started: {started!r}"
        started += chunk
    proc.send_signal(signal.SIGINT)
    rest = proc.stderr.read().decode()
    assert proc.wait(60) == 130
    last = rest.replace("\r", "\n").strip().splitlines()[-1]
    assert last == "pda train: interrupted; no output was left half-written" and "Traceback" not in rest
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------- 7. messages and help
def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"pda {version('pda-neurocontrol')}"


def test_help_texts_are_plain_and_name_the_papers(capsys):
    assert main(["--help"]) == 0
    texts = [capsys.readouterr().out]
    for name in COMMANDS:
        assert main([name, "--help"]) == 0
        texts.append(capsys.readouterr().out)
    for figure in ("fig4", "bioreactor", "arm"):
        assert main(["reproduce", figure, "--help"]) == 0
        texts.append(capsys.readouterr().out)
    for text in texts:
        assert "``" not in text and not re.search(r":(func|class|meth|mod):", text), text
        assert not re.search(r"(?<![\d,.])00[0-2]\b", text), text
    assert "the 1997 paper" in texts[-3] and "the chapter" in texts[-1]


def test_sign_proper_help_lists_the_keys_of_every_plant(capsys):
    from dataclasses import fields

    from sensorimotor.plants.arm import ArmParams
    from sensorimotor.plants.bioreactor import BioreactorParams

    assert main(["sign-proper", "--help"]) == 0
    out = capsys.readouterr().out
    for plant, params in (("arm", ArmParams), ("bioreactor", BioreactorParams)):
        line = next(line for line in out.splitlines() if line.split()[:1] == [plant])
        assert line.split(None, 1)[1].split(", ") == [f.name for f in fields(params)]
    assert "alpha, radial, bx, by" in out and "payload.BODY" in out


@pytest.mark.parametrize("text", ["abc", "1.5", "nan", "1e400"])
def test_bad_numbers_name_what_was_expected_not_a_function(text, capsys):
    assert main(["train", "--samples", text]) == 2
    err = capsys.readouterr().err
    _one_line_error(err, "argument --samples: expected a whole number", repr(text))
    assert "_" not in err.split("error:")[1].split("(see")[0].replace("--", "")


def test_numbers_are_read_as_people_write_them(capsys):
    from sensorimotor.cli._parser import integer, number

    assert integer("1e6") == 1_000_000 and integer("200_000") == 200_000 and integer("-3") == -3
    assert number("2.5e-3") == 0.0025
    assert main(["reproduce", "fig4", "--dt", "inf"]) == 2
    assert "expected a finite number, got 'inf'" in capsys.readouterr().err


def test_the_readmes_commands_write_where_git_status_stays_clean():
    readme = (ROOT / "README.md").read_text()
    patterns = [p for p in (ROOT / ".gitignore").read_text().split() if not p.startswith("#")]
    outputs = set(re.findall(r"--(?:out|json|plot) ([^\s`)]+)", readme)) - {"DIR", "FILE"}  # blocks and inline code
    assert {"pda-demo", "pda-map.pt", "den.json"} <= outputs, "the README's commands name their outputs"
    for path in outputs:
        top = path.split("/")[0]
        assert any(fnmatch.fnmatch(top, p.rstrip("/")) for p in patterns), f"{path} is not ignored by .gitignore"


# ------------------------------------------------------------------- 8. edges
def test_a_wrong_length_speed_and_a_fractional_clearance_are_clear_errors():
    net = PDAController.prewired()
    q, goal = torch.tensor([[-0.6, 0.6]]), torch.tensor([[0.6, 0.6]])
    wall = torch.zeros(1, 20, 20)
    with pytest.raises(ValueError, match=r"speed must be a number or a \(B,\) = \(1,\) tensor, got shape \(3,\)"):
        net.plan_command(q, goal, speed=torch.ones(3))
    with pytest.raises(ValueError, match="clearance must be a whole number of pixels >= 0, got 1.5"):
        net.plan_command(q, goal, obstacles=wall, clearance=1.5)
    u, _ = net.plan_command(q, goal, speed=torch.ones(1), obstacles=wall, clearance=np.int64(1))
    assert u.shape == (1, 2)
    with pytest.raises(ValueError, match=r"retina size must be a whole number, at least 3 .*, got 3.5"):
        PDAController.prewired(3.5)


def test_sign_proper_refuses_a_verdict_float64_cannot_resolve(capsys):
    assert main(["sign-proper", "arm", "--true", "M2=1e308", "--samples", "64", "--no-progress"]) == 2
    _one_line_error(capsys.readouterr().err, "more than float64 can resolve")
    assert main(["sign-proper", "arm", "--true", "M2=40", "--samples", "64"]) == 0


@pytest.mark.parametrize("env_id", ["sensorimotor/Arm3-v0", "sensorimotor/Bioreactor-v0"])
def test_the_environments_agree_on_a_nan_action(env_id):
    import gymnasium as gym

    import sensorimotor.environments  # noqa: F401  (registers them)

    env = gym.make(env_id).unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action contains NaN or infinite values"):
        env.step(np.full(env.action_space.shape, np.nan))
    with pytest.raises(ValueError, match="action must have shape"):
        env.step(np.zeros(7))
    assert json.dumps(env.step(np.zeros(env.action_space.shape))[1])  # a finite reward after the refusals
