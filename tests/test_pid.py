"""The sampled PID controller against a plain numpy loop and the closed-form PI closed loop."""

import numpy as np
import pytest
import scipy.linalg
import torch

from sensorimotor.loop import simulate
from sensorimotor.pid import PID
from sensorimotor.plants import LinearParams, LinearPlant
from sensorimotor.tasks import Schedule, Task

T = 0.05


def numpy_pid(a, b, c, *, q0, goals, switch, kp, ki, kd, k, w0, steps, period=T):
    """The module's discrete PID on ``q̇ = A u + B q + c`` held over each period, integrated exactly (ZOH by expm)."""
    n, m = a.shape
    big = np.zeros((n + m + 1, n + m + 1))  # d/dt (q, u, 1) = (B q + A u + c, 0, 0)
    big[:n, :n], big[:n, n : n + m], big[:n, -1] = b, a, c
    step = scipy.linalg.expm(big * period)
    q, w, previous, qs, us = np.array(q0, float), np.array(w0, float), None, [], []
    for i in range(steps):
        goal = np.array(goals[0] if i * period < switch - 1e-9 else goals[1])
        e = goal - q
        rate = np.zeros(n) if previous is None else (q - previous) / period
        w = w + period * ki * (k @ e)
        u = k @ (kp * e - kd * rate) + w
        qs.append(q), us.append(u)
        previous = q
        q = (step @ np.concatenate([q, u, [1.0]]))[:n]
    return np.array(qs), np.array(us)


@pytest.mark.parametrize("m", [2, 3])
def test_a_batch_of_gains_matches_the_numpy_loop_on_a_linear_plant(m):
    """A 2-D plant with drift and a set-point step, B = 3 gain sets in one run; m = 3 through an output matrix."""
    rng = np.random.default_rng(m)
    a = np.eye(2) + 0.3 * rng.normal(size=(2, 2)) if m == 2 else np.array([[1.0, 0.0, -0.5], [0.2, 1.0, -0.6]])
    b, c = np.array([[-0.3, 0.4], [-0.2, 0.1]]), np.array([0.2, -0.1])
    k = np.linalg.pinv(a) if m == 3 else np.eye(2)
    plant = LinearPlant(LinearParams(A=a, B=b, c=c), low=-5, high=5)
    gains = {"kp": [1.0, 3.0, 0.5], "ki": [0.0, 2.0, 1.0], "kd": [0.2, 0.0, 0.5]}
    w0 = np.array([0.1, -0.2, 0.05][:m])
    pid = PID(*(torch.tensor(g) for g in gains.values()), output=None if m == 2 else k, initial=w0)
    task = Schedule(((0.0, Task.hold([0.5, 0.3], 1.0)), (1.0, Task.hold([-0.4, 0.6], 1.0))))
    q0 = np.array([-0.5, -0.2])
    run = simulate(plant, pid, task, torch.tensor(np.stack([q0] * 3)), duration=2.0, period=T, substeps=8)
    steps = len(run.t) - 1  # the last sample's control is not applied
    for j in range(3):
        qs, us = numpy_pid(
            a, b, c, q0=q0, goals=([0.5, 0.3], [-0.4, 0.6]), switch=1.0, k=k, w0=w0, steps=steps,
            **{name: g[j] for name, g in gains.items()},
        )  # fmt: skip
        np.testing.assert_allclose(run.q[:steps, j].numpy(), qs, atol=1e-9)
        np.testing.assert_allclose(run.u[:steps, j].numpy(), us, atol=1e-9)


def test_pi_on_an_integrator_has_the_closed_form_steady_state_and_eigenvalues():
    """q̇ = u + c under PI: q → r, w → −c, and the error obeys the characteristic polynomial
    z² − (2 − T k_p − T² k_i) z + (1 − T k_p), whose roots are fitted back from the run."""
    kp, ki, c, r = 4.0, 6.0, 0.3, 0.4
    plant = LinearPlant(LinearParams(A=[[1.0]], c=[c]))
    run = simulate(
        plant, PID(kp, ki), Task.hold([r], 1.0), torch.tensor([[-0.5]], dtype=torch.float64), duration=12.0, period=T
    )
    x = run.q[:-1, 0, 0].numpy() - r
    np.testing.assert_allclose(x[-1], 0.0, atol=1e-9)
    np.testing.assert_allclose(run.w[-2, 0, 0].item(), -c, atol=1e-9)
    a, c2 = T * kp, T**2 * ki
    closed = np.sort_complex(np.roots([1.0, -(2 - a - c2), 1 - a]))
    # fit x_{k+2} = p₁ x_{k+1} + p₀ x_k on the first samples (before the error reaches rounding)
    rows = np.stack([x[1:40], x[:39]], axis=1)
    (p1, p0), *_ = np.linalg.lstsq(rows, x[2:41], rcond=None)
    fitted = np.sort_complex(np.roots([1.0, -p1, -p0]))
    np.testing.assert_allclose(fitted, closed, atol=1e-8)
    assert np.abs(closed).max() < 1  # a stable pair: the run converged because of them
    # and, as T → 0, the roots approach e^{sT} with s² + k_p s + k_i = 0
    continuous = np.sort_complex(np.exp(np.roots([1.0, kp, ki]) * T))
    np.testing.assert_allclose(closed, continuous, atol=5 * T**2 * kp**2)


def test_derivative_acts_on_the_measurement_not_the_error():
    """A set-point jump r₁ → r₂ of a still plant changes u by k_p Δr + T k_i r₂ (the integral adds
    the new error): no k_d Δr / T kick."""
    kp, ki, kd = 2.0, 1.0, 5.0
    pid, q = PID(kp, ki, kd), torch.zeros(1, 1, dtype=torch.float64)
    first = pid(q, T, Task.hold([0.2], 1.0))
    second = pid(q, T, Task.hold([0.7], 1.0), first.state)  # the plant did not move, the goal jumped
    np.testing.assert_allclose((second.u - first.u).item(), kp * 0.5 + T * ki * 0.7, atol=1e-12)


def test_second_order_task_uses_the_configuration_and_the_sensed_speed():
    """For q = (θ, θ̇) and goal θ_d: u = K (k_p (θ_d − θ) − k_d θ̇) + T k_i K (θ_d − θ) at the first step."""
    rng = np.random.default_rng(0)
    q, k, goal = rng.normal(size=(4, 4)), rng.normal(size=(3, 2)), np.array([0.3, -0.2])
    task = Task.reach(goal, gain=1.0, acceleration_gain=2.0, tolerance=None)
    out = PID(1.5, 0.5, 0.7, output=k)(torch.tensor(q), T, task)
    e, speed = goal - q[:, :2], q[:, 2:]
    expected = (1.5 * e - 0.7 * speed) @ k.T + T * 0.5 * e @ k.T
    np.testing.assert_allclose(out.u.numpy(), expected, atol=1e-12)
    np.testing.assert_allclose(out.w.numpy(), T * 0.5 * e @ k.T, atol=1e-12)


def test_per_plant_output_matrices_and_a_bumpless_start():
    """(B, m, r) output matrices act plant by plant; at rest on the set point u = w₀, and PD keeps it."""
    k = torch.tensor([[[1.0, 0.0], [0.0, 2.0]], [[0.0, 1.0], [1.0, 0.0]]], dtype=torch.float64)
    w0 = torch.tensor([[0.3, -0.1], [0.2, 0.4]], dtype=torch.float64)
    task = Task.hold([0.5, 0.5], 1.0)
    pid = PID(1.0, 0.0, 0.5, output=k, initial=w0)
    at_goal = torch.full((2, 2), 0.5, dtype=torch.float64)
    out = pid(at_goal, T, task)
    out = pid(at_goal, T, task, out.state)
    torch.testing.assert_close(out.u, w0)
    q = torch.tensor([[0.0, 0.5], [0.5, 0.0]], dtype=torch.float64)
    moved = pid(q, T, task)
    torch.testing.assert_close(moved.u - w0, torch.einsum("bmr,br->bm", k, 0.5 - q))


@pytest.mark.parametrize(
    ("make", "call", "match"),
    [
        (lambda: PID(-1.0), None, "gain kp"),
        (lambda: PID(1.0, float("nan")), None, "gain ki"),
        (lambda: PID(torch.ones(2, 2)), None, "gain kp"),
        (lambda: PID(1.0, output=[1.0, 2.0]), None, "output matrix"),
        (lambda: PID(1.0, output=torch.eye(2), initial=[0.0, 0.0, 0.0]), None, "w₀ has 3"),
        (lambda: PID(1.0), lambda p: p(torch.zeros(1, 2), T, Task.track([1.0, 0.0])), "Track task"),
        (
            lambda: PID(1.0),
            lambda p: p(torch.zeros(1, 2), T, Task.reach([0.5, 0.5], obstacles=torch.zeros(8, 8))),
            "obstacles",
        ),
        (lambda: PID(1.0), lambda p: p(torch.zeros(1, 2), 0.0, Task.hold([0.5, 0.5], 1.0)), "period"),
        (lambda: PID(1.0), lambda p: p(torch.zeros(1, 3), T, Task.hold([0.5, 0.5], 1.0)), "goal has 2"),
        (
            lambda: PID(1.0, output=torch.ones(3, 3)),
            lambda p: p(torch.zeros(1, 2), T, Task.hold([0.5, 0.5], 1.0)),
            "3 columns",
        ),
        (lambda: PID(torch.ones(3)), lambda p: p.start(2), "3 values of the kp"),
        (lambda: PID(1.0), lambda p: p(torch.zeros(2, 2), T, Task.hold([0.5, 0.5], 1.0), p.start(3)), "made for 3"),
    ],
)
def test_refusals(make, call, match):
    with pytest.raises(ValueError, match=match):
        pid = make()
        call(pid)


def test_integrator_noise_is_refused_not_dropped():
    """PID has no SDS integrator: the loop's integrator_noise must not pass silently as a noise-free run."""
    plant = LinearPlant(LinearParams(A=torch.eye(2, dtype=torch.float64)))
    q0 = torch.zeros(1, 2, dtype=torch.float64)
    task = Task.hold([0.5, 0.5], 1.0)
    with pytest.raises(ValueError, match="PID has no SDS integrator: integrator_noise does not apply"):
        simulate(plant, PID(2.0, 1.0), task, q0, duration=0.5, period=T, integrator_noise=0.1)
    with pytest.raises(ValueError, match="use actuator_noise or sensor_noise"):
        PID(2.0)(q0, T, task, disturbance=torch.zeros(1, 2, dtype=torch.float64))
    noisy = simulate(plant, PID(2.0, 1.0), task, q0, duration=0.5, period=T, actuator_noise=0.1)
    quiet = simulate(plant, PID(2.0, 1.0), task, q0, duration=0.5, period=T)
    assert not torch.equal(noisy.q, quiet.q)  # the noises that do apply still reach the run
