"""Control on MuJoCo models: the arm reproduction on the MJCF arm, random joint goals on Reacher,
the map learnt by babbling with MuJoCo, sign-properness of a MuJoCo perturbation (command lines)."""

import json

import numpy as np
import pytest
import torch

from sensorimotor.cli import main
from sensorimotor.experiments import arm
from sensorimotor.joint_goals import GoalsConfig, capped_field, goal_pairs, run_goals
from sensorimotor.joint_space import babble_pairs, babbling_for
from sensorimotor.plants import MujocoPlant

pytestmark = pytest.mark.usefixtures("float64")  # float64 oracles


def test_arm_reproduction_on_the_mujoco_plant_matches_the_lagrangian_one():
    """With RK4 on both, SDS's λ sweep on the perturbed MJCF arm deviates from the ideal motion
    exactly as on the Lagrangian arm: the controller and the plant are the same in other coordinates."""
    gains = [20.0, 100.0]
    lagrangian = arm.run_sweep(arm.ArmConfig(integrator="rk4", duration=3.0), gains)
    mujoco = arm.run_sweep(arm.ArmConfig(integrator="rk4", duration=3.0, plant="mujoco"), gains)
    np.testing.assert_allclose(mujoco.max_deviation, lagrangian.max_deviation, rtol=1e-6)
    assert mujoco.status == lagrangian.status and mujoco.gain == lagrangian.gain == gains
    with pytest.raises(ValueError, match="unknown arm plant 'bullet'"):
        arm.ArmConfig(plant="bullet")


def test_arm_runs_on_the_mujoco_plant_in_the_chapters_angles():
    config = arm.ArmConfig(integrator="rk4", duration=0.5, plant="mujoco")
    run = arm.arm_run(config, "sds", config.fast, arms=["nominal"])
    lagrangian = arm.arm_run(arm.ArmConfig(integrator="rk4", duration=0.5), "sds", config.fast, arms=["nominal"])
    assert torch.allclose(run.q[0, 0, :3], torch.tensor(config.theta0, dtype=torch.float64))
    torch.testing.assert_close(run.q, lagrangian.q, atol=1e-8, rtol=0)  # the same steps in other coordinates
    with pytest.raises(ValueError, match="one kind of arm"):
        arm.arm_run(config, "sds", config.fast, arms=["nominal", "perturbed"])


REACHER = MujocoPlant.from_name("gym:Reacher-v5", joints="actuated")


def test_goal_pairs_lie_inside_the_joint_ranges_and_are_seeded():
    config = GoalsConfig(problems=50, margin=0.3)
    starts, goals = goal_pairs(REACHER, config)
    for x in (starts, goals):
        assert bool((x >= REACHER.low[:2] + 0.3).all()) and bool((x <= REACHER.high[:2] - 0.3).all())
    again = goal_pairs(REACHER, config)
    assert torch.equal(starts, again[0]) and torch.equal(goals, again[1])
    with pytest.raises(ValueError, match="leaves no room"):
        goal_pairs(REACHER, GoalsConfig(margin=4.0))


def test_capped_field_is_proportional_near_the_goal_and_capped_far_away():
    config = GoalsConfig(speed=2.0, position_gain=4.0)
    field = capped_field(torch.zeros(2, dtype=torch.float64), config)
    near, far = torch.tensor([[0.1, 0.0]], dtype=torch.float64), torch.tensor([[3.0, 4.0]], dtype=torch.float64)
    assert torch.allclose(field(near), -4.0 * near)
    assert float(field(far).norm()) == pytest.approx(2.0)


def test_random_goals_on_reacher(tmp_path):
    """Every controller reaches the Reacher's random goals (its joint inertia is mostly rotor inertia,
    so a 20 % error is mild); the learnt map, trained by pda train --plant gym:Reacher-v5, too."""
    map_ = tmp_path / "map.pt"
    report = tmp_path / "map.json"
    assert main(["train", "--plant", "gym:Reacher-v5", "--samples", "20000", "--grid", "16", "--out", str(map_),
                 "--json", str(report), "--no-progress"]) == 0  # fmt: skip
    learnt = json.loads(report.read_text())
    assert learnt["joints"] == ["joint0", "joint1"] and learnt["map_error"]["relative_error_mean"] < 0.05
    out = tmp_path / "goals"
    assert main(["goals", "--checkpoint", str(map_), "--problems", "4", "--out", str(out), "--no-progress"]) == 0
    data = json.loads((out / "goals.json").read_text())
    rows = {r["controller"]: r for r in data["summary"]}
    assert set(rows) == {"sds_exact", "sds_wrong", "sds_map", "computed_torque_wrong"}
    assert all(r["reached"] == 1.0 for r in rows.values()), rows
    assert (out / "goals.png").stat().st_size > 10_000
    assert main(["goals", "--checkpoint", str(report), "--out", str(out)]) == 2  # not a checkpoint
    assert main(["goals", "--checkpoint", str(map_), "--joints", "joint0", "--out", str(out)]) == 2  # other joints


def test_sds_on_the_wrong_model_beats_computed_torque_when_the_error_is_large():
    """With the inertia at 30 % (masses and rotor inertias × 0.3) SDS reaches every goal sooner than
    computed torque, whose gains the error scales down (measured: 1.68 s against 1.99 s on 10 goals)."""
    result = run_goals(REACHER, GoalsConfig(problems=3, mass_scale=0.3, armature_scale=0.3))
    assert result.reached("sds_wrong").all() and result.reached("computed_torque_wrong").all()
    assert float(result.time["sds_wrong"].mean()) < float(result.time["computed_torque_wrong"].mean())


def test_sign_proper_on_a_mujoco_model(capsys):
    assert main(["sign-proper", "mujoco:arm", "--true", "mass_scale=1.5", "--samples", "300", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["sign_proper"] and data["value"] == pytest.approx(2 / 1.5, rel=1e-6)  # D = M⁻¹ M / 1.5 = E / 1.5
    assert main(["sign-proper", "mujoco:arm", "--true", "payload.hand=1"]) == 2
    assert main(["sign-proper", "mujoco:arm", "--true", "mass=2"]) == 2
    assert "payload.BODY" in capsys.readouterr().err


def test_babbling_stays_inside_one_sided_control_ranges():
    """A motor with ctrlrange 0…1: babbling draws around the middle, at most the half-width, so no
    control is clipped and the torque differences are what the plant felt."""
    xml = """<mujoco><option timestep="0.01"/><worldbody><body><joint name="a" axis="0 1 0" range="-1 1"/>
    <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.05"/></body><body pos="0 1 0"><joint name="b" axis="0 1 0"
    range="-1 1"/><geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.05"/></body></worldbody><actuator>
    <motor joint="a" ctrllimited="true" ctrlrange="0 1"/><motor joint="b" ctrllimited="true" ctrlrange="-2 2"/>
    </actuator></mujoco>"""
    plant = MujocoPlant.from_xml(xml)
    how = babbling_for(plant)
    assert how.centre == (0.5, 0.0) and how.torque == 0.5 and how.period == 0.02 and how.substeps == 2
    g = torch.Generator().manual_seed(0)
    for _, du, _ in babble_pairs(plant, 500, g, how=how):
        assert bool((du.abs() <= 1.0 + 1e-12).all())  # |u₁ − u₂| within the 0…1 range of actuator a
