"""SDS for plants of any order (chapter §2, Theorem 2.4): the differencing scheme on the arm, the
gain conventions, computed torque, second-order tasks and schedules."""

import math

import numpy as np
import pytest
import torch

from sensorimotor.loop import simulate
from sensorimotor.models import AnalyticModel
from sensorimotor.plants.arm import NOMINAL, PERTURBED, Arm
from sensorimotor.sds import SDS, computed_torque
from sensorimotor.tasks import Schedule, Task

THETA0, THETA_D = [0.0332, 0.0125, 1.0529], [0.1044, 1.1156, 0.6828]


pytestmark = pytest.mark.usefixtures("float64")  # float64 oracles


def second_order_task() -> Task:  # built inside the tests, under the float64 default of conftest
    return Task.reach(THETA_D, tolerance=0.05, gain=2.0, acceleration_gain=8.0)


def phi0(theta, acc, scale=0.9):
    """φ̂₀(θ, θ̈) = M(θ) θ̈ + G(θ) of the nominal arm with masses × scale, from SPEC §5.3 in numpy."""
    J, M1, M2 = NOMINAL.J * scale, NOMINAL.M1 * scale, NOMINAL.M2 * scale
    L1, L2, g = NOMINAL.L1, NOMINAL.L2, NOMINAL.g
    c2, c3 = math.cos(theta[1]), math.cos(theta[2])
    m = np.array(
        [
            [J + (M1 + M2) * L1**2 * c2**2 + 2 * M2 * L1 * L2 * c2 * c3 + M2 * L2**2 * c3**2, 0, 0],
            [0, (M1 + M2) * L1**2, M2 * L1 * L2 * math.cos(theta[1] - theta[2])],
            [0, M2 * L1 * L2 * math.cos(theta[1] - theta[2]), M2 * L2**2],
        ]
    )
    return m @ acc + np.array([0, g * (M1 + M2) * L1 * c2, g * M2 * L2 * c3])


def plain_loop(period, gain, differencing, steps, per_step=False, dt=0.01):
    """The differencing SDS written out: D_k = φ̂₀(θ_{k−1}, a_{k−1}) − φ̂₀(θ_{k−1}, (θ̇_k − θ̇_{k−1})/T),
    w_k = w_{k−1} + λT D_k (λ D_k per step), u_k = Λ_f D_k + w_k; Euler on the perturbed arm."""
    arm, x = Arm(PERTURBED), np.array(THETA0 + [0.0, 0.0, 0.0])
    w, d, previous, out = np.zeros(3), np.zeros(3), None, [x.copy()]
    field = lambda x: 8.0 * (2.0 * (np.array(THETA_D) - x[:3]) - x[3:])  # noqa: E731
    for _ in range(steps):
        if previous is not None:
            xp = previous
            d = phi0(xp[:3], field(xp)) - phi0(xp[:3], (x[3:] - xp[3:]) / period)
            w = w + (gain if per_step else gain * period) * d
        previous = x.copy()
        u = torch.from_numpy(differencing * d + w)[None]
        for _ in range(round(period / dt)):
            q = torch.from_numpy(x)[None]
            x = (q + dt * arm.dynamics(0.0, q, u)).numpy()[0]
        out.append(x.copy())
    return np.array(out)


def model():
    return AnalyticModel(Arm(NOMINAL.scaled(0.9)), simplified=True)


@pytest.mark.parametrize("period", [0.01, 0.05])
def test_differencing_sds_matches_a_plain_loop(period):
    steps = round(1.0 / period)
    run = simulate(
        Arm(PERTURBED),
        SDS(model(), gain=30.0, differencing=0.3),
        second_order_task(),
        torch.tensor([THETA0 + [0.0, 0.0, 0.0]], dtype=torch.float64),
        duration=1.0,
        period=period,
        substeps=round(period / 0.01),
        integrator="euler",
    )
    reference = plain_loop(period, 30.0, 0.3, steps)
    np.testing.assert_allclose(run.q[:, 0].numpy(), reference[: len(run.q)], atol=1e-9)


def test_a_per_step_gain_is_the_continuous_gain_times_the_period():
    q0 = torch.tensor([THETA0 + [0.0, 0.0, 0.0]], dtype=torch.float64)
    runs = [
        simulate(Arm(PERTURBED), c, second_order_task(), q0, duration=1.0, period=0.05, substeps=5, integrator="euler")
        for c in (SDS(model(), gain=6.0, differencing=0.3), SDS(model(), gain=0.3, differencing=0.3, per_step=True))
    ]
    torch.testing.assert_close(runs[0].q, runs[1].q)
    np.testing.assert_allclose(runs[1].q[:, 0].numpy(), plain_loop(0.05, 0.3, 0.3, 20, per_step=True), atol=1e-9)
    with pytest.raises(ValueError, match="λ >= 2"):
        SDS(model(), gain=2.0, per_step=True)(q0, 0.01, second_order_task())


def test_computed_torque_is_the_pd_law_through_the_model():
    g = torch.Generator().manual_seed(1)
    q = torch.rand(5, 6, generator=g, dtype=torch.float64) - 0.5
    out = computed_torque(model())(q, 0.01, second_order_task())
    k_v, k_p = 8.0, 16.0  # Λ_a and Λ_a Λ_p
    for row, u in zip(q.numpy(), out.u.numpy()):
        acc = k_v * (0 - row[3:]) + k_p * (np.array(THETA_D) - row[:3])
        np.testing.assert_allclose(u, phi0(row[:3], acc), rtol=1e-12)
    assert torch.equal(out.w, torch.zeros_like(out.w))


def test_the_experienced_acceleration_comes_from_the_sensed_speeds():
    m = model()
    before = torch.tensor([[0.1, 0.5, 0.9, 1.0, -1.0, 0.5]], dtype=torch.float64)
    after = before + torch.tensor([[0.01, -0.01, 0.005, 0.2, 0.4, -0.6]], dtype=torch.float64)
    acc = np.array([0.2, 0.4, -0.6]) / 0.01
    np.testing.assert_allclose(m.experienced(before, after, 0.01)[0].numpy(), phi0([0.1, 0.5, 0.9], acc), rtol=1e-12)


def test_second_order_task_field_and_goal():
    q = torch.tensor([[0.0, 1.0, 0.5, 0.1, -0.2, 0.3]], dtype=torch.float64)
    v = second_order_task().velocity(q)[0].numpy()
    s = 2.0 * (np.array(THETA_D) - q[0, :3].numpy())
    np.testing.assert_allclose(v, np.concatenate([s, 8.0 * (s - q[0, 3:].numpy())]))
    at_goal = torch.tensor([THETA_D + [0.03, 0.0, 0.0]], dtype=torch.float64)
    assert second_order_task().reached(at_goal).tolist() == [True]  # ‖(θ − θ_d, θ̇)‖ = 0.03 < 0.05
    assert second_order_task().reached(at_goal + torch.tensor([[0.0] * 5 + [0.05]])).tolist() == [False]
    hold = Task.hold([0.5, 0.5], gain=0.3)
    torch.testing.assert_close(hold.velocity(torch.tensor([[0.1, 0.9]])), torch.tensor([[0.12, -0.12]]))
    assert hold.reached(torch.tensor([[0.5, 0.5]])).tolist() == [False]  # a set point is held, never "reached"
    with pytest.raises(ValueError, match="needs the position gain"):
        Task.reach([0.0, 0.0], acceleration_gain=8.0)
    with pytest.raises(ValueError, match="gain must be positive"):
        Task.hold([0.0, 0.0], gain=-1.0)
    with pytest.raises(ValueError, match="goal state has 6 components, the states have 2"):
        second_order_task().velocity(torch.zeros(1, 2))


def test_schedule_switches_tasks():
    a, b = Task.hold([0.2, 0.8], 0.3), Task.hold([0.1, 0.7], 0.3)
    schedule = Schedule(((0.0, a), (50.0, b)))
    assert schedule.at(0.0) is a and schedule.at(49.9) is a and schedule.at(50.0) is b and schedule.at(1e9) is b
    with pytest.raises(ValueError, match="starting at 0"):
        Schedule(((1.0, a),))
    with pytest.raises(ValueError, match="increasing"):
        Schedule(((0.0, a), (0.0, b)))
    with pytest.raises(TypeError, match="must be a Task"):
        Schedule(((0.0, "a"),))


def test_euler_integration_is_one_step_of_the_dynamics():
    arm = Arm()
    q = torch.tensor([[0.1, 0.5, 0.9, 1.0, -1.0, 0.5]], dtype=torch.float64)
    u = torch.tensor([[1.0, 50.0, 20.0]], dtype=torch.float64)
    torch.testing.assert_close(arm.step(0.0, q, u, 0.01, method="euler"), q + 0.01 * arm.dynamics(0.0, q, u))
    with pytest.raises(ValueError, match="unknown integration method"):
        arm.step(0.0, q, u, 0.01, method="midpoint")


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_arm_and_bioreactor_runs_on_cuda_match_the_cpu():
    from sensorimotor.plants.arm import ArmParams
    from sensorimotor.plants.bioreactor import Bioreactor, BioreactorParams

    q0 = torch.tensor([THETA0 + [0.0, 0.0, 0.0]] * 2, dtype=torch.float64)
    arms = Arm(ArmParams.stack([NOMINAL, PERTURBED]))
    runs = [
        simulate(
            arms,
            SDS(model(), gain=30.0, differencing=0.3),
            second_order_task(),
            q0.to(d),
            duration=0.5,
            period=0.01,
            substeps=1,
        )
        for d in ("cpu", "cuda")
    ]
    torch.testing.assert_close(runs[1].q.cpu(), runs[0].q)
    reactor_model = AnalyticModel(Bioreactor(BioreactorParams(gamma=torch.tensor([0.48, 0.432]))))
    c0 = torch.tensor([[0.0737, 0.8760]] * 2, dtype=torch.float64)
    task = Task.hold([0.1287, 0.8688], 0.3)
    runs = [
        simulate(Bioreactor(), SDS(reactor_model, 1.0), task, c0.to(d), duration=3.0, period=0.3, substeps=30)
        for d in ("cpu", "cuda")
    ]
    torch.testing.assert_close(runs[1].q.cpu(), runs[0].q)
