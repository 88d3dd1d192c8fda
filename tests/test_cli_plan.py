"""The ``pda plan`` command: one plan with a picture, Moving AI scenarios as JSON, clear errors."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import torch

from pda import default_dtype
from sensorimotor.cli import main
from sensorimotor.maps.files import read_map
from sensorimotor.maps.grid import check_path, octile_length
from tests.test_maps import MOVINGAI

ROOM = MOVINGAI / "LayeredMAPF/room-32-32-4.map"
ROOM_SCEN = MOVINGAI / "LayeredMAPF/room-32-32-4-random-1.scen"


def test_one_plan_writes_a_picture_and_a_checkable_json(tmp_path, capsys):
    out, report = tmp_path / "out", tmp_path / "plan.json"
    argv = ["plan", "--map", str(ROOM), "--start", "21", "14", "--goal", "9", "0", "--out", str(out)]
    assert main([*argv, "--json", str(report)]) == 0
    assert "reached" in capsys.readouterr().out
    image = cv2.imread(str(out / "plan.png"))
    assert image is not None and image.shape[0] > 300
    data = json.loads(report.read_text())
    [row] = data["scenarios"]
    assert row["status"] == "reached goal" and row["start"] == [21, 14] and row["goal"] == [9, 0]
    check_path(read_map(ROOM), row["path"])
    assert row["length"] == pytest.approx(octile_length(np.array(row["path"])))
    assert row["length"] == pytest.approx(row["optimal"], rel=0.15)  # Dijkstra's optimum


def test_scenarios_give_the_list_and_the_summary(tmp_path, capsys):
    report = tmp_path / "scen.json"
    assert main(["plan", "--map", str(ROOM), "--scen", str(ROOM_SCEN), "--limit", "40", "--json", str(report),
                 "--no-progress"]) == 0  # fmt: skip
    data = json.loads(report.read_text())
    assert len(data["scenarios"]) == 40
    s = data["summary"]
    assert s["success_rate"] == 1.0 and s["scenarios"] == 40 and s["plans_per_second"] > 0
    ratios = [r["length"] / r["optimal"] for r in data["scenarios"] if r["optimal"] > 0]
    assert s["worst_length_ratio"] == pytest.approx(max(ratios)) and s["mean_length_ratio"] <= 1.15
    for row in data["scenarios"]:
        assert set(row) >= {"start", "goal", "status", "length", "optimal", "path"}
    assert "40 scenarios" in capsys.readouterr().out


def test_the_unit_map_is_one_option_away(tmp_path):
    report = tmp_path / "unit.json"
    assert main(["plan", "--map", str(ROOM), "--scen", str(ROOM_SCEN), "--leak", "0", "--json", str(report),
                 "--no-progress"]) == 0  # fmt: skip
    summary = json.loads(report.read_text())["summary"]
    assert summary["success_rate"] == 1.0 and summary["worst_length_ratio"] > 2  # the detours of SPEC §6


def test_procedural_maps_and_images_plan_too(tmp_path):
    assert main(["plan", "--map", "maze", "--size", "24", "--seed", "3", "--start", "1", "1", "--goal", "19", "20",
                 "--json", str(tmp_path / "m.json")]) == 0  # fmt: skip
    image = np.full((20, 30), 255, np.uint8)
    image[:15, 14:16] = 0
    cv2.imwrite(str(tmp_path / "wall.png"), image)
    assert main(["plan", "--map", str(tmp_path / "wall.png"), "--start", "2", "2", "--goal", "27", "2",
                 "--json", str(tmp_path / "w.json")]) == 0  # fmt: skip
    row = json.loads((tmp_path / "w.json").read_text())["scenarios"][0]
    assert row["status"] == "reached goal" and max(y for _, y in row["path"]) >= 15  # under the wall


def test_an_unreachable_goal_is_a_status_not_an_error(tmp_path):
    image = np.full((10, 10), 255, np.uint8)
    image[:, 5] = 0
    cv2.imwrite(str(tmp_path / "split.png"), image)
    assert main(["plan", "--map", str(tmp_path / "split.png"), "--start", "1", "1", "--goal", "8", "8",
                 "--json", str(tmp_path / "u.json")]) == 0  # fmt: skip
    assert json.loads((tmp_path / "u.json").read_text())["scenarios"][0]["status"] == "unreachable"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--start", "0", "0", "--goal", "9", "0"], "inside an obstacle"),
        (["--start", "40", "3", "--goal", "9", "0"], "outside the 32x32 map"),
        (["--scen", str(MOVINGAI / "LayeredMAPF/maze-32-32-2-random-1.scen")], "maze-32-32-2.map"),
        (["--start", "21", "14"], "give --start X Y and --goal X Y"),
        (["--start", "21", "14", "--goal", "9", "0", "--leak", "-1"], "--leak"),
    ],
)
def test_bad_input_is_a_one_line_error(tmp_path, capsys, argv, message):
    assert main(["plan", "--map", str(ROOM), "--out", str(tmp_path / "o"), *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_a_malformed_map_names_the_line(tmp_path, capsys):
    bad = tmp_path / "bad.map"
    bad.write_text("type octile\nheight 2\nwidth 3\nmap\n...\n.x.\n")
    assert main(["plan", "--map", str(bad), "--start", "0", "0", "--goal", "2", "0"]) == 2
    assert "bad.map:6:" in capsys.readouterr().err


def test_navigate_steers_a_plant_and_draws_it(tmp_path, capsys):
    image = np.full((20, 20), 255, np.uint8)
    image[9:11, 3:17] = 0  # a wall between start and goal
    cv2.imwrite(str(tmp_path / "wall.png"), image)
    out = tmp_path / "r"
    argv = ["navigate", "--map", str(tmp_path / "wall.png"), "--start", "10", "2", "--goal", "10", "17"]
    assert main([*argv, "--out", str(out), "--json", str(tmp_path / "r.json"), "--no-progress"]) == 0
    row = json.loads((tmp_path / "r.json").read_text())["run"]
    assert row["status"] == "reached goal" and row["revisits"] == 0  # the run's own status word
    assert row["length"] < 1.5 * row["optimal"]
    assert cv2.imread(str(out / "navigate.png")) is not None


def test_plan_points_via_retina_at_pda_navigate(capsys):
    assert main(["plan", "--map", "maze", "--start", "1", "1", "--goal", "5", "1", "--via", "retina"]) == 2
    assert "pda navigate" in capsys.readouterr().err


def test_navigate_leaves_the_default_dtype_as_it_found_it(tmp_path):
    """Issue 13, bug 4: the run is in float64, the session's float32 default survives it, also an error."""
    image = np.full((20, 20), 255, np.uint8)
    cv2.imwrite(str(tmp_path / "open.png"), image)
    argv = ["navigate", "--map", str(tmp_path / "open.png"), "--start", "3", "3", "--goal", "15", "15",
            "--no-progress"]  # fmt: skip
    with default_dtype(torch.float32):
        assert main(argv) == 0
        assert torch.get_default_dtype() == torch.float32
        assert main([*argv[:-1], "--checkpoint", str(tmp_path / "missing.pt")]) == 2
        assert torch.get_default_dtype() == torch.float32
