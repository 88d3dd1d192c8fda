"""The point plant and its perturbations: analytic dynamics, exact inverses, integration."""

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from sensorimotor.plants import ARM_XML, Additive, MujocoPlant, PointPlant, RadialRotation, Rotation, rotate
from sensorimotor.plants.arm import PERTURBED, Arm
from sensorimotor.plants.bioreactor import Bioreactor

coords = st.floats(-1.0, 1.0, allow_nan=False)
vectors = st.tuples(st.floats(-2, 2), st.floats(-2, 2))
pieces = st.one_of(
    vectors.map(lambda b: Additive(list(b))),
    st.floats(-3, 3).map(Rotation),
    st.floats(-3, 3).map(lambda p: RadialRotation(peak=p)),
)


pytestmark = pytest.mark.usefixtures("float64")  # float64 oracles


@settings(max_examples=60, deadline=None)
@given(
    st.lists(pieces, max_size=3), st.lists(st.tuples(coords, coords, *([st.floats(-2, 2)] * 2)), min_size=1, max_size=5)
)
def test_inverse_model_is_exact_for_any_composition(perturbations, rows):
    plant = PointPlant(*perturbations)
    x = torch.tensor(rows)
    q, u = x[:, :2], x[:, 2:]
    qdot = plant.dynamics(0.0, q, u)
    assert torch.allclose(plant.inverse(q, qdot), u, atol=1e-9)


def test_rotation_matches_the_rotation_matrix():
    rng = np.random.default_rng(0)
    u = rng.normal(size=(6, 2))
    alpha = rng.uniform(-3, 3, size=6)
    plant = PointPlant(Rotation(torch.tensor(alpha)))  # one angle per plant
    got = plant.dynamics(0.0, torch.zeros(6, 2), torch.tensor(u)).numpy()
    want = [np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]) @ ui for a, ui in zip(alpha, u)]
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_additive_and_composition_order():
    b = torch.tensor([0.0, 0.5])
    u = torch.tensor([[1.0, 0.0]])
    q = torch.zeros(1, 2)
    # F(π/2)(u + b) against F(π/2)u + b: the order of the pieces is the order of application
    first_add = PointPlant(Additive(b), Rotation(math.pi / 2)).dynamics(0, q, u)
    first_rot = PointPlant(Rotation(math.pi / 2), Additive(b)).dynamics(0, q, u)
    assert torch.allclose(first_add, torch.tensor([[-0.5, 1.0]]), atol=1e-12)
    assert torch.allclose(first_rot, torch.tensor([[0.0, 1.5]]), atol=1e-12)


def test_radial_rotation_angle_follows_equation_21():
    p = RadialRotation()
    q = torch.tensor([[0.0, 0.0], [0.5, 0.0], [0.0, -0.75], [0.8, 0.8], [1.0, 0.0]])
    want = [math.pi / 2, math.pi / 4, math.pi / 8, 0.0, 0.0]  # π/2 (1 − ‖q‖)₊
    assert torch.allclose(p.angle(q), torch.tensor(want), atol=1e-12)


def test_runge_kutta_step_matches_scipy_on_the_inhomogeneous_plant():
    plant = PointPlant(RadialRotation())
    q0, u = torch.tensor([[-0.4, -0.3]]), torch.tensor([[0.7, 0.6]])

    def rhs(t, y):
        return plant.dynamics(t, torch.tensor(y)[None], u)[0].numpy()

    ref = solve_ivp(rhs, (0, 0.2), q0[0].numpy(), rtol=1e-12, atol=1e-12).y[:, -1]
    q = q0
    for _ in range(20):
        q = plant.step(0.0, q, u, 0.01)
    np.testing.assert_allclose(q[0].numpy(), ref, atol=1e-9)


def test_bounds_and_errors():
    plant = PointPlant()
    assert plant.contains(torch.tensor([[1.0, -1.0], [1.01, 0.0]])).tolist() == [True, False]
    with pytest.raises(ValueError, match="outside the state space"):
        plant.check_state("q0", torch.tensor([[0.0, 1.5]]))
    with pytest.raises(ValueError, match="NaN"):
        plant.check_state("q0", torch.tensor([[0.0, float("nan")]]))
    with pytest.raises(ValueError, match=r"shape \(batch, 2\)"):
        plant.dynamics(0.0, torch.zeros(1, 2), torch.zeros(1, 3))
    with pytest.raises(ValueError, match="b must be"):
        Additive([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="radius"):
        RadialRotation(radius=0.0)
    with pytest.raises(TypeError, match="perturbation must be"):
        PointPlant("rotation")
    with pytest.raises(ValueError, match="low < high"):
        PointPlant(low=1.0, high=1.0)


PLANTS = {
    "point": PointPlant(),
    "additive": PointPlant(Additive([0.0, 0.4])),
    "rotation": PointPlant(Rotation(math.pi / 4)),
    "inhomogeneous": PointPlant(RadialRotation()),
    "per-plant": PointPlant(
        Additive(torch.tensor([[0.1, 0.0], [0.0, 0.2], [0.3, 0.3]])), Rotation(torch.tensor([0.1, 0.2, 0.3]))
    ),
    "bioreactor": Bioreactor(),
    "arm": Arm(PERTURBED),
    "mujoco-arm": MujocoPlant.from_xml(ARM_XML).perturbed(mass_scale=2.0),
    "mujoco-reacher": MujocoPlant.from_gymnasium("Reacher-v5", joints=("joint0", "joint1")),
}


@pytest.mark.parametrize("name", PLANTS)
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_plant_conformance(name, dtype):
    """Every plant: shapes, dtype kept, pure dynamics, the inverse undoes the dynamics."""
    plant = PLANTS[name]
    g = torch.Generator().manual_seed(0)
    low, high = plant.low.to(dtype), plant.high.to(dtype)
    q = low + (0.05 + 0.9 * torch.rand(3, plant.state_dim, generator=g, dtype=dtype)) * (high - low)
    u = torch.randn(3, plant.control_dim, generator=g, dtype=dtype)
    if isinstance(plant, MujocoPlant):  # MuJoCo clips the controls to the actuators' ranges
        u = u.clamp(plant.ctrl_low.to(dtype), plant.ctrl_high.to(dtype))
    qdot = plant.dynamics(0.0, q, u)
    assert qdot.shape == (3, plant.state_dim) and qdot.dtype == dtype
    assert torch.equal(plant.dynamics(0.0, q, u), qdot)  # no hidden state
    assert plant.step(0.0, q, u, 0.01).dtype == dtype
    # float32: the arm's inverse sums terms of about 10³ N m (M θ̈ with θ̈ up to ~200 rad/s²), so its
    # rounding is about 10³ · 6e-8 ≈ 1e-4 N m
    tol = 1e-3 if dtype == torch.float32 else 1e-10
    assert torch.allclose(plant.inverse(q, qdot), u, atol=tol, rtol=tol)
    assert bool(plant.contains(q).all())


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from(["euler", "rk4"]), st.sampled_from([torch.float64, torch.float32]))
def test_a_small_batch_integrates_in_numpy_as_torch_does(seed, method, dtype):
    """``Plant.hold`` in numpy (a small CPU batch of a plant whose rates take arrays) against the same
    steps in torch (``NUMPY_ROWS = 0``): per-plant constants, stopped rows, dtype kept."""
    from sensorimotor.plants import base
    from sensorimotor.plants.arm import ArmParams
    from sensorimotor.plants.bioreactor import BioreactorParams

    g = torch.Generator().manual_seed(seed)
    b = 5
    plants = [
        Bioreactor(BioreactorParams(gamma=torch.rand(b, generator=g, dtype=torch.float64) * 0.2 + 0.4)),
        Arm(ArmParams.stack([PERTURBED if i % 2 else ArmParams() for i in range(b)])),
        Arm(PERTURBED, inertia_form="printed"),
        PointPlant(  # every perturbation, each given per plant
            Additive(torch.randn(b, 2, generator=g, dtype=torch.float64) * 0.2),
            Rotation(torch.rand(b, generator=g, dtype=torch.float64) * 2 - 1),
            RadialRotation(peak=torch.rand(b, generator=g, dtype=torch.float64), radius=0.8, centre=(0.1, -0.2)),
        ),
        PointPlant(RadialRotation(), Rotation(0.3)),  # shared: numbers, not arrays
    ]
    stopped = torch.rand(b, 1, generator=g) < 0.3
    for plant in plants:
        low, high = plant.low.to(dtype), plant.high.to(dtype)
        q = low + (high - low) * (0.25 + 0.5 * torch.rand(b, plant.state_dim, generator=g, dtype=dtype))
        u = torch.randn(b, plant.control_dim, generator=g, dtype=dtype) * 0.1
        rates, seen = plant.rates, set()
        plant.rates = lambda t, q, u, params=None, rates=rates, seen=seen: seen.add(type(q)) or rates(t, q, u, params)
        fast = plant.hold(0.0, q, u, dt=0.01, steps=7, method=method, stopped=stopped)
        assert seen == {np.ndarray}, f"{plant} did not integrate in numpy"
        kept, base.NUMPY_ROWS = base.NUMPY_ROWS, 0
        try:
            slow = plant.hold(0.0, q, u, dt=0.01, steps=7, method=method, stopped=stopped)
        finally:
            base.NUMPY_ROWS = kept
        assert fast.dtype == slow.dtype == dtype and fast.shape == (8, b, plant.state_dim)
        tol = 1e-12 if dtype == torch.float64 else 1e-5
        torch.testing.assert_close(fast, slow, rtol=tol, atol=tol)
        assert torch.equal(fast[:, stopped[:, 0]], q[stopped[:, 0]].expand(8, -1, -1))
        single = plant.step(0.0, q, u, 0.01, method=method)  # one checked step, in torch
        torch.testing.assert_close(fast[1][~stopped[:, 0]], single[~stopped[:, 0]], rtol=tol, atol=tol)


def test_what_needs_gradients_is_integrated_in_torch():
    """A constant, a state or a control that needs gradients keeps ``hold`` in torch, twice over."""
    from sensorimotor.plants.arm import ArmParams
    from sensorimotor.plants.bioreactor import BioreactorParams

    gamma = torch.full((2,), 0.45, dtype=torch.float64, requires_grad=True)
    reactor = Bioreactor(BioreactorParams(gamma=gamma))
    q = torch.tensor([[0.12, 0.86], [0.17, 0.79]], dtype=torch.float64)
    u = torch.full((2, 2), 0.4, dtype=torch.float64)
    path = reactor.hold(0.0, q, u, dt=0.01, steps=3, method="euler")
    (grad,) = torch.autograd.grad(path[-1].sum(), gamma)
    assert bool((grad != 0).all())
    masses = torch.tensor([10.0, 12.0], dtype=torch.float64, requires_grad=True)
    arm = Arm(ArmParams(J=torch.full((2,), 0.5, dtype=torch.float64), M1=masses))
    x = torch.zeros(2, 6, dtype=torch.float64)
    for _ in range(2):  # each backward pass its own graph: the arm's derived constants are not kept
        (g,) = torch.autograd.grad(arm.hold(0.0, x, torch.ones(2, 3, dtype=torch.float64), dt=0.01, steps=2,
                                            method="rk4")[-1].sum(), masses)  # fmt: skip
        assert torch.isfinite(g).all()
    for turn in (
        Rotation(torch.tensor(0.3, requires_grad=True)),
        RadialRotation(torch.tensor([1.0, 1.5], requires_grad=True)),
    ):
        point = PointPlant(turn)
        for _ in range(2):  # a cast of a constant that needs gradients is not kept either
            path = point.hold(0.0, torch.full((2, 2), 0.2, dtype=torch.float64), u, dt=0.01, steps=2, method="rk4")
            (g,) = torch.autograd.grad(path[-1].sum(), turn.alpha if isinstance(turn, Rotation) else turn.peak)
            assert bool((g != 0).all())
    drift = torch.tensor([1.0, 0.0], dtype=torch.float64)
    pushed = PointPlant(Additive(drift))
    still = torch.zeros(1, 2, dtype=torch.float32)
    assert pushed.dynamics(0.0, still, still).tolist() == [[1.0, 0.0]]
    pushed.params[0].b.fill_(5)  # written in place after a float32 cast: cast again
    assert pushed.dynamics(0.0, still, still).tolist() == [[5.0, 5.0]]
    odd = torch.zeros(5, dtype=torch.float64)[1:].view(2, 2)  # pairs at odd offsets: no complex view
    torch.testing.assert_close(PointPlant(RadialRotation()).dynamics(0.0, odd, odd + 1), rotate(odd + 1, math.pi / 2))
    speed = torch.zeros(2, 6, dtype=torch.float64, requires_grad=True)
    assert Arm().hold(0.0, speed, torch.ones(2, 3, dtype=torch.float64), dt=0.01, steps=1, method="euler").requires_grad
