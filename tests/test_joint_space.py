"""The arm's joint-space map: babbling against the arm's own inertia, the ideal commands, training, CLI."""

import json
import re

import pytest
import torch

from pda.checkpoint import load, read_info
from sensorimotor.cli import main
from sensorimotor.joint_space import (
    JointBabbling,
    babble_pairs,
    ideal_joint_commands,
    joint_network,
    map_error,
    train_joint_map,
)
from sensorimotor.plants import Arm, PointPlant
from sensorimotor.training import border_mask, quality


@pytest.mark.parametrize("period, bound", [(0.01, 0.04), (0.001, 0.004)])
def test_babbled_torque_differences_are_the_inertia_times_the_acceleration_differences(period, bound):
    """Gravity, Coriolis and friction cancel in Δu: Δu ≈ M(θ) Δa, up to the finite difference over T
    (friction slows the arm within the period: about k T / 2M ≈ 2 % at 10 ms, ten times less at 1 ms)."""
    arm = Arm()
    how = JointBabbling(period=period)
    theta, du, da = next(babble_pairs(arm, 2000, torch.Generator().manual_seed(0), how=how))
    predicted = (arm.inertia(theta) @ da[:, :, None])[:, :, 0]
    error = (predicted - du).norm(dim=1) / du.norm(dim=1)
    assert float(error.median()) < bound


def test_ideal_commands_are_the_inertia_along_each_connection():
    arm = Arm()
    net = joint_network(arm, 6)
    g = net.geometry.graph
    expected = (arm.inertia(g.positions[g.source]) @ g.directions()[:, :, None])[:, :, 0]
    torch.testing.assert_close(ideal_joint_commands(net, arm), expected, rtol=1e-12, atol=1e-12)


def test_a_small_map_learns_the_direction_part_of_the_inverse_dynamics():
    arm = Arm()
    net = joint_network(arm, 12)
    stats = train_joint_map(net, arm, 20_000, torch.Generator().manual_seed(0))
    q = quality(net, ideal_joint_commands(net, arm), border_mask(net))
    assert q["interior"]["cos_mean"] > 0.93 and q["untrained"] == 0
    assert map_error(net, arm, torch.Generator().manual_seed(1))["cos_mean"] > 0.95
    assert [c for _, c in stats.curve] == sorted(c for _, c in stats.curve)  # more samples, a better map
    again = joint_network(arm, 12)
    train_joint_map(again, arm, 20_000, torch.Generator().manual_seed(0))
    assert torch.equal(again.control.commands, net.control.commands)  # same seed, same map


def test_the_map_needs_a_mechanical_plant():
    with pytest.raises(ValueError, match="mechanical plant"):
        joint_network(PointPlant())


def test_pda_train_plant_arm(tmp_path):
    out, report = tmp_path / "arm.pt", tmp_path / "arm.json"
    code = main(["train", "--plant", "arm", "--grid", "10", "--samples", "8000", "--out", str(out), "--json",
                 str(report), "--plot", str(tmp_path / "plots"), "--no-progress"])  # fmt: skip
    assert code == 0 and (tmp_path / "plots" / "joint_map.png").stat().st_size > 10_000
    data = json.loads(report.read_text())
    assert data["plant"] == "arm" and data["grid"] == 10 and data["samples"] == 8000
    assert 0 < data["quality"]["interior"]["cos_mean"] <= 1 and data["map_error"]["samples"] > 0
    net = load(out)
    assert net.dim == 3 and net.geometry.num_nodes == 1000 and read_info(out)[0]["kind"] == "joint-space map"


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--resume", "x.pt"], "fresh joint-space map"),
        (["--grid", "50"], r"\[8, 40\]"),
    ],
)
def test_pda_train_plant_arm_refuses_what_does_not_apply(extra, message, capsys, tmp_path):
    assert main(["train", "--plant", "arm", "--out", str(tmp_path / "a.pt"), *extra]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and re.search(message, err)
