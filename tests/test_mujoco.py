"""MuJoCo plants: the shipped arm against the Lagrangian arm, the batched step against mj_step,
the inverse against the dynamics, the perturbations against MuJoCo's own compiler, bad input."""

from dataclasses import replace

import mujoco
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from sensorimotor.plants import (
    ARM_XML,
    NOMINAL,
    Arm,
    ArmParams,
    LinearCoordinates,
    MujocoPlant,
    Scheduled,
    in_chapter_angles,
    mujoco_arm,
)
from sensorimotor.plants.arm import absolute, relative
from sensorimotor.robot import end_body
from sensorimotor.sign_properness import sign_properness

pytestmark = pytest.mark.usefixtures("float64")  # float64 oracles

ARM = MujocoPlant.from_xml(ARM_XML)
REACHER = MujocoPlant.from_gymnasium("Reacher-v5", joints=("joint0", "joint1"))


def random_states(plant, count: int, seed: int = 0, speed: float = 3.0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    n = plant.state_dim // 2
    low, high = plant.low[:n], plant.high[:n]
    theta = low + (0.05 + 0.9 * torch.rand(count, n, generator=g, dtype=torch.float64)) * (high - low)
    return torch.cat([theta, speed * (2 * torch.rand(count, n, generator=g, dtype=torch.float64) - 1)], 1)


def cross_check(params: ArmParams) -> dict[str, float]:
    """The largest differences between the shipped MJCF arm and ``Arm(params)`` in the arm's absolute
    joint angles: inertia matrix, bias ``V(θ, θ̇)``, and the state after 2 s of RK4 at 10 ms under
    varying torques (both from the same random start)."""
    lagrange = Arm(params)
    q = absolute(random_states(ARM, 64, seed=1))
    phi = relative(q)
    # generalised forces: u = Tᵀ τ for θ = T⁻¹ φ, so M_φ = T⁻ᵀ M_θ T⁻¹ and V_φ = T⁻ᵀ V_θ
    t_inv = absolute(torch.eye(6, dtype=torch.float64))[:3, :3].T  # θ̇ = T⁻¹ φ̇
    inertia = t_inv.T @ lagrange.inertia(q[:, :3]) @ t_inv
    bias = lagrange.bias(q[:, :3], q[:, 3:]) @ t_inv
    g = torch.Generator().manual_seed(2)
    start = absolute(random_states(ARM, 4, seed=3, speed=1.0))
    x, y = start, relative(start)
    for k in range(200):
        u = 80 * torch.randn(4, 3, generator=g, dtype=torch.float64) * (1 + np.sin(k / 20))
        x, y = lagrange.step(0.0, x, u, 0.01), ARM.step(0.0, y, u, 0.01)
    return {
        "inertia": float((ARM.inertia(phi) - inertia).abs().max()),
        "bias": float((ARM.bias(phi) - bias).abs().max()),
        "trajectory": float((absolute(y) - x).abs().max()),
    }


def test_shipped_arm_agrees_with_the_lagrangian_arm():
    gaps = cross_check(NOMINAL)
    assert gaps["inertia"] < 1e-9 and gaps["bias"] < 1e-9, gaps  # the point masses' 1e-12 kg m² inertia
    assert gaps["trajectory"] < 1e-8, gaps  # RK4 commutes with the linear change of coordinates


@pytest.mark.parametrize(
    "change", [{"M1": 10.1}, {"M2": 10.1}, {"J": 0.505}, {"L1": 0.606}, {"L2": 0.808}, {"k": 20.2}]
)
def test_cross_check_fails_when_a_mass_or_length_changes(change):
    gaps = cross_check(replace(NOMINAL, **change))
    assert max(gaps.values()) > 1e-4, gaps


def test_coordinate_change_round_trip():
    q = random_states(ARM, 10)
    assert torch.allclose(absolute(relative(q)), q, atol=1e-15)
    theta = torch.tensor([[0.1, 0.4, 1.0, 0.0, 0.3, -0.2]], dtype=torch.float64)
    assert torch.allclose(relative(theta), torch.tensor([[0.1, 0.4, 0.6, 0.0, 0.3, -0.5]], dtype=torch.float64))


@pytest.mark.parametrize("plant", [ARM, REACHER], ids=["arm", "reacher"])
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_inverse_undoes_the_dynamics(plant, seed):
    q = random_states(plant, 3, seed)
    g = torch.Generator().manual_seed(seed)
    u = (2 * torch.rand(3, plant.control_dim, generator=g, dtype=torch.float64) - 1) * 0.9  # inside ctrlrange
    qdot = plant.dynamics(0.0, q, u)
    assert torch.allclose(plant.inverse(q, qdot), u, atol=1e-9)


def test_simplified_inverse_is_inertia_times_acceleration_plus_gravity():
    q = random_states(ARM, 6)
    g = torch.Generator().manual_seed(4)
    acc = torch.randn(6, 3, generator=g, dtype=torch.float64)
    qdot = torch.cat([q[:, 3:], acc], 1)
    theta = absolute(q)
    lagrange = Arm().simplified_inverse(theta, absolute(qdot))  # the chapter's φ₀ in absolute angles
    assert torch.allclose(ARM.simplified_inverse(q, qdot), lagrange, atol=1e-9)


@pytest.mark.parametrize("plant", [ARM, REACHER], ids=["arm", "reacher"])
def test_control_matrix_matches_finite_differences(plant):
    q = random_states(plant, 4)
    u = torch.zeros(4, plant.control_dim, dtype=torch.float64)
    eps = 1e-6
    base = plant.dynamics(0.0, q, u)[:, plant.actuated]
    columns = [
        (plant.dynamics(0.0, q, u + eps * e)[:, plant.actuated] - base) / eps
        for e in torch.eye(plant.control_dim, dtype=torch.float64)
    ]
    assert torch.allclose(plant.control_matrix(q), torch.stack(columns, 2), rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("rows", [3, 1100])  # the loop, and the threaded rollout
def test_batched_step_is_mj_step_row_by_row(rows):
    q = random_states(ARM, rows)
    g = torch.Generator().manual_seed(5)
    u = 50 * torch.randn(rows, 3, generator=g, dtype=torch.float64)
    got = ARM.step(0.0, q, u, 0.03).numpy()
    data = mujoco.MjData(ARM.model)
    for b in range(0, rows, max(1, rows // 7)):
        data.qpos[:], data.qvel[:], data.ctrl[:] = q[b, :3].numpy(), q[b, 3:].numpy(), u[b].numpy()
        for _ in range(3):
            mujoco.mj_step(ARM.model, data)
        np.testing.assert_array_equal(got[b], np.r_[data.qpos, data.qvel])


def test_controls_are_clipped_to_the_actuator_range():
    q = random_states(REACHER, 2)
    big = torch.tensor([[5.0, -7.0], [1.0, -1.0]], dtype=torch.float64)
    assert torch.equal(REACHER.step(0.0, q, big, 0.02), REACHER.step(0.0, q, big.clamp(-1, 1), 0.02))
    assert REACHER.ctrl_low.tolist() == [-1.0, -1.0] and REACHER.ctrl_high.tolist() == [1.0, 1.0]


def test_integrator_override_and_timestep_multiples():
    q = random_states(ARM, 2)
    u = torch.zeros(2, 3, dtype=torch.float64)
    euler = ARM.step(0.0, q, u, 0.01, method="euler")
    assert not torch.equal(euler, ARM.step(0.0, q, u, 0.01)) and int(ARM.model.opt.integrator) == int(
        mujoco.mjtIntegrator.mjINT_RK4
    )
    with pytest.raises(ValueError, match="whole multiple of the model's timestep 0.01"):
        ARM.step(0.0, q, u, 0.015)
    with pytest.raises(ValueError, match="unknown integrator 'leapfrog'"):
        ARM.step(0.0, q, u, 0.01, method="leapfrog")


def test_mass_scale_and_payload_match_the_lagrangian_arm():
    q = random_states(ARM, 8)
    t_inv = absolute(torch.eye(6, dtype=torch.float64))[:3, :3].T
    for plant, params in ((ARM.perturbed(mass_scale=0.9), NOMINAL.scaled(0.9)),
                          (ARM.perturbed(payload={"forearm": 10.0}), replace(NOMINAL, M2=20.0))):  # fmt: skip
        want = t_inv.T @ Arm(params).inertia(absolute(q)[:, :3]) @ t_inv
        assert torch.allclose(plant.inertia(q), want, atol=1e-9)
    assert torch.equal(ARM.inertia(q), ARM.perturbed().inertia(q))  # the original is untouched


def test_offset_payload_matches_an_extra_body_compiled_by_mujoco():
    """A point mass at (0.3, 0.1, −0.2) of the forearm's frame, added by ``perturbed``, against the
    same mass as a welded child body that MuJoCo's compiler combines itself."""
    text = ARM_XML.read_text().replace(
        '<site name="end"',
        '<body pos="0.3 0.1 -0.2"><inertial pos="0 0 0" mass="4" diaginertia="1e-12 1e-12 1e-12"/></body>\n'
        '<site name="end"',
    )
    compiled = MujocoPlant.from_xml(text)
    edited = ARM.perturbed(payload={"forearm": (4.0, (0.3, 0.1, -0.2))})
    q = random_states(ARM, 8)
    assert torch.allclose(edited.inertia(q), compiled.inertia(q), atol=1e-9)
    assert torch.allclose(edited.bias(q), compiled.bias(q), atol=1e-9)


def test_sign_properness_of_a_payload_is_coordinate_free():
    """The eigenvalues of ``D = Â A⁻¹`` do not depend on the coordinates (``D_φ = T D_θ T⁻¹``): the
    MuJoCo arm's smallest real part equals the Lagrangian arm's for the same payload."""
    heavy = ARM.perturbed(payload={"forearm": 30.0})
    mj = sign_properness(heavy, ARM, samples=400, seed=0)
    lag = sign_properness(Arm(replace(NOMINAL, M2=40.0)), Arm(), samples=4000, seed=0)
    assert mj.perturbation_smallest == pytest.approx(lag.perturbation_smallest, rel=0.05)
    assert mj.perturbation_smallest > 0


def test_bad_models_give_one_line_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="no MJCF file at"):
        MujocoPlant.from_xml(tmp_path / "missing.xml")
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body></mujoco>")
    with pytest.raises(ValueError, match="bad.xml: .*XML") as err:
        MujocoPlant.from_xml(bad)
    assert "\n" not in str(err.value)
    bare = "<mujoco><worldbody><body><joint type='hinge'/><geom size='0.1'/></body></worldbody></mujoco>"
    with pytest.raises(ValueError, match="no actuators"):
        MujocoPlant.from_xml(bare)
    for kind in ("ball", "free"):
        text = f"<mujoco><worldbody><body><joint name='j' type='{kind}'/><geom size='0.1'/></body></worldbody>" \
               "<actuator><motor joint='j'/></actuator></mujoco>" if kind == "ball" else \
               "<mujoco><worldbody><body><freejoint name='j'/><geom size='0.1'/></body><body><joint name='h'/>" \
               "<geom size='0.1'/></body></worldbody><actuator><motor joint='h'/></actuator></mujoco>"  # fmt: skip
        with pytest.raises(ValueError, match=f"joint 'j' is a {kind} joint; MujocoPlant supports hinge and slide"):
            MujocoPlant.from_xml(text)
    slide = "<mujoco><worldbody><body><joint name='s' type='slide'/><geom size='0.1'/></body></worldbody>" \
            "<actuator><motor joint='s'/></actuator></mujoco>"  # fmt: skip
    with pytest.raises(ValueError, match="slide joint 's' has no range"):
        MujocoPlant.from_xml(slide)
    with pytest.raises(ValueError, match="joints must be a list of some of the model's joints"):
        MujocoPlant.from_gymnasium("Reacher-v5", joints=("elbow",))
    with pytest.raises(ValueError, match="Gymnasium has no environment"):
        MujocoPlant.from_gymnasium("NoSuchEnv-v0")


def test_bad_inputs_and_perturbations():
    q = random_states(ARM, 2)
    with pytest.raises(ValueError, match=r"controls u must have shape \(batch, 3\)"):
        ARM.step(0.0, q, torch.zeros(2, 2, dtype=torch.float64), 0.01)
    with pytest.raises(ValueError, match="NaN"):
        ARM.inverse(q * torch.nan, q)
    with pytest.raises(ValueError, match="mass_scale must be a positive finite number"):
        ARM.perturbed(mass_scale=0.0)
    with pytest.raises(ValueError, match="no body 'hand' to carry a payload"):
        ARM.perturbed(payload={"hand": 1.0})
    with pytest.raises(ValueError, match="payload of 'forearm' must be a finite mass"):
        ARM.perturbed(payload={"forearm": -1.0})


def test_state_space_from_joint_ranges():
    assert REACHER.low[:2].tolist() == pytest.approx([-np.pi, -3.0]) and REACHER.high[:2].tolist() == pytest.approx(
        [np.pi, 3.0]
    )
    assert REACHER.joint_names == ("joint0", "joint1") and REACHER.state_dim == 4
    outside = torch.tensor([[0.0, 3.1, 0.0, 0.0]], dtype=torch.float64)
    with pytest.raises(ValueError, match="outside the state space"):
        REACHER.check_state("q", outside)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_cuda_tensors_come_back_on_cuda():
    q = random_states(ARM, 3).cuda()
    out = ARM.step(0.0, q, torch.zeros(3, 3, dtype=torch.float64, device="cuda"), 0.01)
    assert out.device.type == "cuda"
    assert torch.equal(out.cpu(), ARM.step(0.0, q.cpu(), torch.zeros(3, 3, dtype=torch.float64), 0.01))


@settings(max_examples=10, deadline=None)
@given(
    st.floats(0.2, 2.0),
    st.floats(1.0, 30.0),
    st.floats(1.0, 30.0),
    st.floats(0.3, 1.0),
    st.floats(0.3, 1.0),
    st.floats(0.0, 40.0),
)
def test_mujoco_arm_of_any_constants_agrees_with_the_lagrangian_arm(J, M1, M2, L1, L2, k):
    params = ArmParams(J=J, M1=M1, M2=M2, L1=L1, L2=L2, k=k)
    plant = mujoco_arm(params)
    q = random_states(plant, 4, seed=7)
    g = torch.Generator().manual_seed(8)
    u = 30 * torch.randn(4, 3, generator=g, dtype=torch.float64)
    want = Arm(params).dynamics(0.0, absolute(q), u)
    assert torch.allclose(absolute(plant.dynamics(0.0, q, u)), want, atol=1e-7, rtol=1e-7)


def test_mujoco_arm_of_the_nominal_constants_is_the_shipped_file():
    q = random_states(ARM, 5)
    u = torch.ones(5, 3, dtype=torch.float64)
    assert torch.allclose(mujoco_arm(NOMINAL).dynamics(0.0, q, u), ARM.dynamics(0.0, q, u), atol=1e-12)
    with pytest.raises(ValueError, match="one ArmParams of numbers"):
        mujoco_arm(ArmParams.stack([NOMINAL, NOMINAL]))


def test_the_mjcf_arm_in_the_chapters_angles_is_the_lagrangian_arm():
    plant, lagrange = in_chapter_angles(ARM), Arm()
    q = absolute(random_states(ARM, 6, seed=9))
    g = torch.Generator().manual_seed(10)
    u = 40 * torch.randn(6, 3, generator=g, dtype=torch.float64)
    qdot = lagrange.dynamics(0.0, q, u)
    torch.testing.assert_close(plant.dynamics(0.0, q, u), qdot, atol=1e-9, rtol=0)
    torch.testing.assert_close(plant.inverse(q, qdot), u, atol=1e-9, rtol=0)
    torch.testing.assert_close(
        plant.simplified_inverse(q, qdot), lagrange.simplified_inverse(q, qdot), atol=1e-9, rtol=0
    )
    torch.testing.assert_close(plant.control_matrix(q), lagrange.control_matrix(q), atol=1e-9, rtol=0)
    torch.testing.assert_close(plant.step(0.0, q, u, 0.02), lagrange.step(0.0, lagrange.step(0.0, q, u, 0.01), u, 0.01),
                               atol=1e-10, rtol=0)  # fmt: skip
    assert torch.equal(plant.low, lagrange.low) and torch.equal(plant.high, lagrange.high)
    with pytest.raises(ValueError, match="takes the MJCF arm"):
        in_chapter_angles(REACHER)
    with pytest.raises(ValueError, match="invertible"):
        LinearCoordinates(ARM, torch.zeros(3, 3), plant.low, plant.high)


def test_params_must_be_a_model_of_the_same_robot():
    q = random_states(ARM, 1)
    u = torch.zeros(1, 3, dtype=torch.float64)
    heavy = ARM.perturbed(mass_scale=2.0)
    torch.testing.assert_close(ARM.dynamics(0.0, q, u, heavy.model), heavy.dynamics(0.0, q, u))
    with pytest.raises(ValueError, match="params has 2 joints and 2 actuators, the plant 3 and 3"):
        ARM.dynamics(0.0, q, u, REACHER.model)
    with pytest.raises(TypeError, match="must be a mujoco.MjModel"):
        ARM.step(0.0, q, u, 0.01, params=NOMINAL)


def test_an_underactuated_model_gets_least_squares_controls():
    """Reacher with its target's two free slide joints: 4 joints, 2 actuators. Where the target does
    what it would do anyway the least-squares controls are exact; asking the target to accelerate
    too does not change them (no actuator reaches it)."""
    full = MujocoPlant.from_gymnasium("Reacher-v5")
    assert full.state_dim == 8 and full.control_dim == 2
    q = random_states(full, 3, speed=0.5)
    u = torch.tensor([[0.3, -0.2], [0.0, 0.5], [-0.4, 0.1]], dtype=torch.float64)
    qdot = full.dynamics(0.0, q, u)
    assert torch.allclose(full.inverse(q, qdot), u, atol=1e-9)
    pushed = qdot.clone()
    pushed[:, 6:] += 1.0  # the target cannot be pushed by the arm's motors
    assert torch.allclose(full.inverse(q, pushed), u, atol=1e-9)


def test_joints_removes_the_actuators_of_removed_joints_and_refuses_tendons_over_them():
    two = MujocoPlant.from_xml(ARM_XML, joints=["shoulder", "elbow"])  # the base motor goes, the tendon stays
    assert two.joint_names == ("shoulder", "elbow") and two.actuator_names == ("shoulder", "forearm_elevation")
    one = MujocoPlant.from_gymnasium("Reacher-v5", joints=("joint0",))
    assert one.state_dim == 2 and one.control_dim == 1
    with pytest.raises(ValueError, match="tendon 'forearm_elevation' runs over joint 'elbow'"):
        MujocoPlant.from_xml(ARM_XML, joints=["base", "shoulder"])
    with pytest.raises(ValueError, match="joints must be a list of some of the model's joints"):
        MujocoPlant.from_xml(ARM_XML, joints="elbow")
    with pytest.raises(FileNotFoundError, match="no MJCF file at"):
        MujocoPlant.from_xml("x" * 5000)


def test_a_scheduled_mujoco_plant_is_stepped_by_mujoco_with_the_phase_model():
    """A grasp on a model with MuJoCo's semi-implicit Euler: before the switch the steps are the
    plant's own, after it the heavy model's (not a Runge–Kutta of mj_forward)."""
    euler = MujocoPlant.from_xml(ARM_XML.read_text().replace('integrator="RK4"', 'integrator="Euler"'))
    heavy = euler.perturbed(payload={end_body(euler): 10.0})
    grasp = Scheduled(euler, ((0.0, euler.model), (1.0, heavy.model)))
    q, u = random_states(euler, 2), torch.ones(2, 3, dtype=torch.float64)
    assert torch.equal(grasp.step(0.5, q, u, 0.01), euler.step(0.5, q, u, 0.01))
    assert torch.equal(grasp.step(1.5, q, u, 0.01), heavy.step(1.5, q, u, 0.01))
    assert not torch.equal(heavy.step(0.0, q, u, 0.01), euler.step(0.0, q, u, 0.01))
    assert end_body(MujocoPlant.from_gymnasium("Reacher-v5")) == "fingertip"  # not the target, welded to the world


def test_every_stepping_path_is_mj_step_and_the_integrator_override_is_the_models():
    euler_model = ARM.model.__copy__()
    euler_model.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    data = mujoco.MjData(euler_model)
    for rows in (3, 20, 70):  # the loop, one rollout thread, every thread
        q = random_states(ARM, rows, seed=rows)
        u = 30 * torch.randn(rows, 3, generator=torch.Generator().manual_seed(rows), dtype=torch.float64)
        got = ARM.step(0.0, q, u, 0.02, method="euler").numpy()
        for b in (0, rows // 2, rows - 1):
            mujoco.mj_resetData(euler_model, data)
            data.qpos[:], data.qvel[:], data.ctrl[:] = q[b, :3].numpy(), q[b, 3:].numpy(), u[b].numpy()
            mujoco.mj_step(euler_model, data)
            mujoco.mj_step(euler_model, data)
            np.testing.assert_array_equal(got[b], np.r_[data.qpos, data.qvel])


@pytest.mark.parametrize("load", ["1kg", None, (1.0,), (1.0, (0.0, 0.0)), True, -1.0, (1.0, (0, 0, float("nan")))])
def test_bad_payloads_are_one_line_errors(load):
    with pytest.raises(ValueError, match="payload of 'forearm' must be a finite mass"):
        ARM.perturbed(payload={"forearm": load})


def test_numpy_numbers_are_payloads_and_factors():
    a = ARM.perturbed(mass_scale=np.float32(2.0), payload={"forearm": np.float64(5.0)})
    b = ARM.perturbed(mass_scale=2.0, payload={"forearm": 5.0})
    q = random_states(ARM, 2)
    assert torch.equal(a.inertia(q), b.inertia(q))
    with pytest.raises(ValueError, match="threads must be a positive integer"):
        MujocoPlant(ARM.model, threads=0)
    with pytest.raises(ValueError, match="dt must be a positive number"):
        ARM.step(0.0, q, torch.zeros(2, 3, dtype=torch.float64), float("nan"))
