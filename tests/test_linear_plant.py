"""The linear plant ``q̇ = A u + B q + c`` with as many controls as wanted (1997 paper §3.2)."""

import numpy as np
import pytest
import scipy.linalg
import torch

from sensorimotor.plants import LinearParams, LinearPlant

RNG = np.random.default_rng(7)
A3 = np.array([[1.0, 0.5, -1.0], [0.0, 1.0, -0.8]])  # two states, three controls
B2 = np.array([[-0.4, 0.3], [-0.1, 0.2]])
C2 = np.array([0.2, -0.3])


def plant(a=A3, b=B2, c=C2) -> LinearPlant:
    return LinearPlant(LinearParams(A=a, B=b, c=c), low=-3, high=3)


def test_dynamics_are_a_u_plus_b_q_plus_c():
    q, u = RNG.normal(size=(5, 2)), RNG.normal(size=(5, 3))
    got = plant().dynamics(0.0, torch.tensor(q), torch.tensor(u)).numpy()
    np.testing.assert_allclose(got, u @ A3.T + q @ B2.T + C2, atol=1e-14)


def test_the_inverse_is_the_least_norm_solution():
    """``inverse`` solves ``A u = q̇ − B q − c`` with the smallest ``‖u‖`` (numpy's lstsq), orthogonal to ker A."""
    q, qdot = RNG.normal(size=(6, 2)), RNG.normal(size=(6, 2))
    p = plant()
    u = p.inverse(torch.tensor(q), torch.tensor(qdot)).numpy()
    for row in range(6):
        least, *_ = np.linalg.lstsq(A3, qdot[row] - B2 @ q[row] - C2, rcond=None)
        np.testing.assert_allclose(u[row], least, atol=1e-12)
    kernel = scipy.linalg.null_space(A3)[:, 0]
    np.testing.assert_allclose(u @ kernel, 0.0, atol=1e-12)
    np.testing.assert_allclose(p.dynamics(0.0, torch.tensor(q), torch.tensor(u)).numpy(), qdot, atol=1e-12)


def test_square_plants_invert_exactly():
    a = np.array([[2.0, 1.0], [0.5, 1.5]])
    q, qdot = RNG.normal(size=(4, 2)), RNG.normal(size=(4, 2))
    u = plant(a).inverse(torch.tensor(q), torch.tensor(qdot)).numpy()
    np.testing.assert_allclose(u, np.linalg.solve(a, (qdot - q @ B2.T - C2).T).T, atol=1e-12)


def test_control_matrix_and_a_step_against_the_matrix_exponential():
    """The generic autograd ``control_matrix`` is ``A``; an RK4 step with ``u`` held matches ``expm``."""
    p, q, u = plant(), RNG.normal(size=(3, 2)), RNG.normal(size=(3, 3))
    np.testing.assert_allclose(p.control_matrix(torch.tensor(q)).numpy(), np.broadcast_to(A3, (3, 2, 3)), atol=1e-14)
    dt = 0.05
    big = np.zeros((6, 6))
    big[:2, :2], big[:2, 2:5], big[:2, 5] = B2, A3, C2
    exact = np.array([(scipy.linalg.expm(big * dt) @ np.concatenate([qi, ui, [1.0]]))[:2] for qi, ui in zip(q, u)])
    stepped = p.step(0.0, torch.tensor(q), torch.tensor(u), dt).numpy()
    np.testing.assert_allclose(stepped, exact, atol=1e-9)


def test_other_constants_can_be_passed_and_float32_is_served():
    p, other = plant(), LinearParams(A=2 * A3)
    q, u = torch.zeros(2, 2), torch.ones(2, 3)
    np.testing.assert_allclose(p.dynamics(0.0, q, u, other).numpy(), np.ones((2, 3)) @ (2 * A3).T, rtol=1e-6)
    assert p.dynamics(0.0, q, u).dtype == torch.float32
    assert (p.state_dim, p.control_dim) == (2, 3) and repr(p) == "LinearPlant(n=2, m=3)"
    np.testing.assert_allclose(LinearParams(A=A3).pinv.numpy(), np.linalg.pinv(A3), atol=1e-14)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: LinearParams(A=[[1.0, 2.0], [2.0, 4.0]]), "rank n"),
        (lambda: LinearParams(A=[[1.0], [0.0]]), "m >= n"),
        (lambda: LinearParams(A=[1.0, 2.0]), "matrix"),
        (lambda: LinearParams(A=[[1.0, float("inf")], [0.0, 1.0]]), "finite"),
        (lambda: LinearParams(A=np.eye(2), B=np.eye(3)), "B must be a"),
        (lambda: LinearParams(A=np.eye(2), c=[1.0, 2.0, 3.0]), "c must be"),
        (lambda: LinearPlant(LinearParams(A=np.eye(2)), low=1.0, high=1.0), "low < high"),
        (lambda: LinearPlant(np.eye(2)), "LinearParams"),
        (lambda: plant().dynamics(0.0, torch.zeros(1, 2), torch.zeros(1, 3), LinearParams(A=np.eye(2))), "these"),
        (lambda: plant().dynamics(0.0, torch.zeros(2, 2), torch.zeros(1, 3)), "rows"),
        (lambda: plant().inverse(torch.zeros(1, 2), torch.zeros(1, 3)), "velocity"),
    ],
)
def test_refusals(make, match):
    with pytest.raises((ValueError, TypeError), match=match):
        make()
