"""The bioreactor: equations, equilibria, the Hopf point, the inverse model."""

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from sensorimotor.plants.bioreactor import Bioreactor, BioreactorParams

BETA, GAMMA, S = 0.02, 0.48, 1.0


def reference(c, u):
    """the chapter's eq. (9), written out in numpy."""
    (c1, c2), (flow, feed) = c, u
    growth = c1 * (1 - c2) * np.exp(c2 / GAMMA)
    return np.array(
        [-c1 * (flow + feed) + growth, -c2 * (flow + feed) + S * feed + growth * (1 + BETA) / (1 + BETA - c2)]
    )


def fd_jacobian(c, u, h=1e-7):
    return np.stack([(reference(c + h * e, u) - reference(c - h * e, u)) / (2 * h) for e in np.eye(2)], axis=1)


concentrations = st.tuples(st.floats(0.01, 1.0), st.floats(0.0, 0.95))
controls = st.tuples(st.floats(0.0, 3.0), st.floats(0.0, 1.0))


@settings(max_examples=80, deadline=None)
@given(c=concentrations, u=controls)
def test_dynamics_jacobian_and_inverse_against_the_equations(c, u):
    plant = Bioreactor()
    ct, ut = torch.tensor([c], dtype=torch.float64), torch.tensor([u], dtype=torch.float64)
    np.testing.assert_allclose(
        plant.dynamics(0.0, ct, ut)[0].numpy(), reference(np.array(c), u), rtol=1e-12, atol=1e-14
    )
    np.testing.assert_allclose(plant.jacobian(ct, ut)[0].numpy(), fd_jacobian(np.array(c), u), rtol=1e-6, atol=1e-6)
    torch.testing.assert_close(plant.inverse(ct, plant.dynamics(0.0, ct, ut)), ut, atol=1e-9, rtol=1e-9)


def test_equilibrium_controls_at_the_chapters_set_points():
    plant = Bioreactor()
    c = torch.tensor([[0.1287, 0.8688], [0.1737, 0.7978]], dtype=torch.float64)
    u = plant.equilibrium_controls(c)
    assert u[:, 0].tolist() == pytest.approx([0.8012, 1.0652], abs=1e-4)  # as chapter §3.1 states
    for ci, ui in zip(c.numpy(), u.numpy()):  # the feed from eq. (9) solved in numpy (the scan reads 0.0001, 0.0004)
        a = np.array([[-ci[0], -ci[0]], [-ci[1], S - ci[1]]])
        np.testing.assert_allclose(ui, np.linalg.solve(a, -reference(ci, (0.0, 0.0))), rtol=1e-10)
    assert float(plant.dynamics(0.0, c, u).abs().max()) < 1e-14


@pytest.mark.parametrize("v", [0.0, 0.0004])
def test_the_branch_is_at_rest_and_the_hopf_point_against_an_independent_search(v):
    plant = Bioreactor()
    c2 = torch.linspace(0.3, 0.95, 40, dtype=torch.float64)
    states, u = plant.branch(c2, v)
    controls = torch.stack([u, torch.full_like(u, v)], dim=1)
    assert float(plant.dynamics(0.0, states, controls).abs().max()) < 1e-13

    def trace(x):  # the branch and the Jacobian's trace from eq. (9) alone, by finite differences
        g = (1 - x) * np.exp(x / GAMMA)
        c = np.array([(x * g - S * v) * (1 + BETA - x) / (g * (1 + BETA)), x])
        return np.trace(fd_jacobian(c, (g - v, v), h=1e-6))

    c2_hopf = brentq(trace, 0.8, 0.9)
    hopf = plant.hopf(v)
    assert hopf.c[1] == pytest.approx(c2_hopf, abs=1e-6)
    assert hopf.u == pytest.approx(0.829, abs=1e-3)  # chapter §3.1: u = 0.829
    c, u = torch.tensor([hopf.c], dtype=torch.float64), torch.tensor([[hopf.u, v]], dtype=torch.float64)
    eig = torch.linalg.eigvals(plant.jacobian(c, u))[0]
    assert eig.real.abs().max() < 1e-9 and eig.imag.abs().tolist() == pytest.approx([hopf.frequency] * 2)


def test_the_first_set_point_is_stable_and_the_second_oscillatory():
    plant = Bioreactor()
    c = torch.tensor([[0.1287, 0.8688], [0.1737, 0.7978]], dtype=torch.float64)
    real = torch.linalg.eigvals(plant.jacobian(c, plant.equilibrium_controls(c))).real
    assert bool((real[0] < 0).all()) and bool((real[1] > 0).all())
    # held at the second set point's controls, a nearby start drifts off onto a limit cycle
    u = plant.equilibrium_controls(c[1:])
    q = c[1:] + 1e-4
    for i in range(2000):  # 100 s of RK4
        q = plant.step(i * 0.05, q, u, 0.05)
    assert float((q - c[1:]).norm()) > 1e-2


def test_gamma_enters_only_the_drift():
    c = torch.tensor([[0.2, 0.7]], dtype=torch.float64)
    wrong = Bioreactor(BioreactorParams(gamma=0.432))
    torch.testing.assert_close(wrong.control_matrix(c), Bioreactor().control_matrix(c))
    assert not torch.allclose(wrong.drift(c), Bioreactor().drift(c))


def test_bad_input():
    with pytest.raises(ValueError, match="gamma must be finite and positive"):
        BioreactorParams(gamma=0.0)
    with pytest.raises(TypeError, match="BioreactorParams"):
        Bioreactor(0.48)
    with pytest.raises(ValueError, match="finite"):
        Bioreactor().dynamics(0.0, torch.tensor([[float("nan"), 0.5]]), torch.zeros(1, 2))
    with pytest.raises(ValueError, match="no Hopf bifurcation"):
        Bioreactor().hopf(v=0.5)
