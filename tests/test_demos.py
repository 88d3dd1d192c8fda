"""The demo scripts run headless (small sizes) so they cannot go stale."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import cv2

DEMOS = Path(__file__).resolve().parents[1] / "demos"


def load_demo(name: str):
    spec = importlib.util.spec_from_file_location(f"demo_{name}", DEMOS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_navigation_demo(tmp_path):
    summary = load_demo("navigation").main(["--maps", "2", "--out", str(tmp_path), "--no-progress"])
    assert summary["flow_steering_at_the_wall"]["status"] != "reached goal"  # the balanced flows stall it
    assert all(r["status"] == "reached goal" and r["revisits"] == 0 for r in summary["committed_path"])
    assert json.loads((tmp_path / "navigation.json").read_text()) == summary
    assert cv2.imread(str(tmp_path / "navigation.png")) is not None


def test_path_quality_demo(tmp_path):
    summary = load_demo("path_quality").main(["--out", str(tmp_path)])
    assert summary["leak=1"]["worst"] < 1.15 < summary["leak=0"]["worst"]
    assert cv2.imread(str(tmp_path / "path_quality.png")) is not None


def test_command_field_demo(tmp_path):
    load_demo("command_field").main(["--out", str(tmp_path)])
    assert cv2.imread(str(tmp_path / "command_field.png")) is not None


def test_learnt_pipeline_demo(tmp_path):
    summary = load_demo("learnt_pipeline").main(["--images", "20000", "--samples", "20000", "--out", str(tmp_path),
                                                  "--no-progress"])  # fmt: skip
    assert set(summary) == {"pre-wired", "self-organised"}
    assert summary["pre-wired"]["fig4c"]["status"] == "reached goal"
    assert json.loads((tmp_path / "learnt_pipeline.json").read_text()) == summary
    assert cv2.imread(str(tmp_path / "learnt_pipeline.png")) is not None


def test_self_organisation_demo(tmp_path):
    summary = load_demo("self_organisation").main(["--samples", "20000", "--out", str(tmp_path), "--no-progress"])
    assert json.loads((tmp_path / "self_organisation.json").read_text()) == summary
    assert cv2.imread(str(tmp_path / "self_organisation.png")) is not None
