"""Checkpoints: a round trip keeps every output; malformed files give clear errors, never code."""

import json
import math
import os
import pickle

import pytest
import torch

from pda import PDAController
from pda.checkpoint import load, save
from sensorimotor.cli import main

Q = torch.tensor([[-0.33, 0.22], [0.52, -0.61]])
V = torch.tensor([[1.0, 0.0], [0.3, 0.4]])


def test_round_trip_keeps_the_network(tmp_path):
    net = PDAController.prewired(12, method="spreading", tol=1e-8)
    net.control.commands.mul_(1.7)  # as if learnt
    path = save(net, tmp_path / "net.pt", metadata={"note": "test"})
    back = load(path)
    assert back.planner.method == "spreading" and back.planner.tol == 1e-8
    for name in ("filters",):
        assert torch.equal(getattr(back.geometry, name), getattr(net.geometry, name))
    assert torch.equal(back.geometry.graph.edges, net.geometry.graph.edges)
    assert torch.equal(back.direction_command(Q, V), net.direction_command(Q, V))
    assert torch.allclose(back.displacement_command(Q, V, 0.2), net.displacement_command(Q, V, 0.2))
    assert torch.load(path, weights_only=True)["metadata"] == {"note": "test"}


def test_malformed_checkpoints_are_refused(tmp_path):
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        load(tmp_path / "missing.pt")
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a checkpoint at all")
    with pytest.raises(ValueError, match="not a readable PDA checkpoint"):
        load(garbage)

    class Evil:
        def __reduce__(self):
            return (print, ("code ran",))

    evil = tmp_path / "evil.pt"
    evil.write_bytes(pickle.dumps({"format": "pda-checkpoint", "payload": Evil()}, protocol=2))
    with pytest.raises(ValueError, match="not a readable PDA checkpoint"):
        load(evil)  # weights_only loading refuses to run the pickled call

    net = PDAController.prewired(6)
    good = torch.load(save(net, tmp_path / "good.pt"), weights_only=True)
    cases = {
        "other format": ({**good, "format": "x"}, "not a PDA checkpoint"),
        "version": ({**good, "version": 99}, "version 99"),
        "no tensors": ({k: v for k, v in good.items() if k != "tensors"}, "'tensors' is missing"),
        "lacks commands": (
            {**good, "tensors": {k: v for k, v in good["tensors"].items() if k != "commands"}},
            "lacks the tensors commands",
        ),  # fmt: skip
        "nan": (
            {**good, "tensors": {**good["tensors"], "commands": good["tensors"]["commands"] * float("nan")}},
            "finite",
        ),  # fmt: skip
        "shape": (
            {**good, "tensors": {**good["tensors"], "commands": good["tensors"]["commands"][:5]}},
            "malformed checkpoint",
        ),  # fmt: skip
    }
    for name, (data, message) in cases.items():
        path = tmp_path / f"{name}.pt"
        torch.save(data, path)
        with pytest.raises(ValueError, match=message):
            load(path)


def test_reproduce_runs_with_a_checkpoint(tmp_path):
    net = PDAController.prewired()
    net.control.commands.mul_(0.5)  # a network that moves the plant at half the planned speed
    path = save(net, tmp_path / "net.pt")
    out = tmp_path / "out"
    assert main(["reproduce", "fig4", "--out", str(out), "--checkpoint", str(path), "--no-progress", "--json"]) == 0
    data = json.loads((out / "fig4.json").read_text())
    assert data["config"]["checkpoint"] == str(path)
    p = data["additive"]["params"]
    # uncompensated q̇ = v/2 + b: the heading the halved commands give, not the pre-wired atan(|b|/|v|)
    want = math.degrees(math.atan2(p["b"][1], p["v"][0] / 2))
    assert data["additive"]["summary"]["uncompensated_heading_deg"] == pytest.approx(want, abs=1.0)


def test_metadata_must_be_json_and_files_get_the_usual_permissions(tmp_path):
    net = PDAController.prewired(6)
    with pytest.raises(ValueError, match="plain JSON"):
        save(net, tmp_path / "bad.pt", metadata={"where": tmp_path})
    assert not (tmp_path / "bad.pt").exists()
    mask = os.umask(0)
    os.umask(mask)
    assert save(net, tmp_path / "ok.pt").stat().st_mode & 0o777 == 0o666 & ~mask


def test_group_writes_are_all_or_none(tmp_path):
    from pda.atomic import atomic_write_all

    def fail(tmp):
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        atomic_write_all([(tmp_path / "a.txt", lambda tmp: open(tmp, "w").write("a")), (tmp_path / "b.txt", fail)])
    assert list(tmp_path.iterdir()) == []  # neither file, and no temporary left behind


def test_a_network_made_in_inference_mode_still_works():
    with torch.inference_mode():
        net = PDAController.prewired(8)
        u = net.direction_command(torch.tensor([[0.1, 0.2]]), torch.tensor([[1.0, 0.0]]))
    assert torch.isfinite(u).all() and float(u[0, 0]) > 0


def test_every_planner_setting_survives_a_checkpoint(tmp_path):
    """Issue 13, bug 1: the leak came back as 0. The saved settings are the constructor's own."""
    import inspect

    from pda import DiffusionPlanner

    parameters = list(inspect.signature(DiffusionPlanner.__init__).parameters)[2:]  # after self, graph
    assert list(DiffusionPlanner.SETTINGS) == parameters  # a new option cannot be forgotten
    net = PDAController.prewired()
    net.planner = DiffusionPlanner(net.geometry.graph, "spreading", tol=1e-7, max_sweeps=500, relaxation=0.8,
                                   dense_limit=100, cache_size=4, leak=1.0)  # fmt: skip
    save(net, tmp_path / "leaky.pt")
    assert load(tmp_path / "leaky.pt").planner.settings() == net.planner.settings()
