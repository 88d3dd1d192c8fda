"""The 3-joint arm: dynamics against a symbolic Euler–Lagrange derivation, energy, structure, inverse;
the papers' printed inertia matrix against its own Euler–Lagrange derivation."""

import math

import numpy as np
import pytest
import sympy as sp
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from sensorimotor.plants.arm import NOMINAL, PERTURBED, Arm, ArmParams

angles = st.floats(-math.pi, math.pi)
speeds = st.floats(-5, 5)
states = st.lists(angles, min_size=3, max_size=3).flatmap(
    lambda a: st.lists(speeds, min_size=3, max_size=3).map(lambda w: a + w)
)


def lagrangian_oracle(p: ArmParams):
    """``(M(θ), V(θ, θ̇))`` as numpy functions, derived by sympy from the point-mass Lagrangian."""
    th = sp.symbols("t1 t2 t3")
    w = sp.symbols("w1 w2 w3")
    t = sp.Symbol("t")
    q = [sp.Function(f"q{i}")(t) for i in range(3)]
    r1, z1 = p.L1 * sp.cos(q[1]), p.L1 * sp.sin(q[1])
    r2, z2 = r1 + p.L2 * sp.cos(q[2]), z1 + p.L2 * sp.sin(q[2])

    def kinetic(m, r, z):  # a point mass at radius r, height z on the rotating base
        x, y = r * sp.cos(q[0]), r * sp.sin(q[0])
        return m / 2 * (sp.diff(x, t) ** 2 + sp.diff(y, t) ** 2 + sp.diff(z, t) ** 2)

    lagrangian = p.J / 2 * sp.diff(q[0], t) ** 2 + kinetic(p.M1, r1, z1) + kinetic(p.M2, r2, z2)
    lagrangian -= p.g * (p.M1 * z1 + p.M2 * z2)
    eqs = [sp.diff(sp.diff(lagrangian, sp.diff(qi, t)), t) - sp.diff(lagrangian, qi) for qi in q]
    acc = sp.symbols("a1 a2 a3")
    subs = {}
    for i in range(3):
        subs[sp.diff(q[i], t, 2)] = acc[i]
    for i in range(3):
        subs[sp.diff(q[i], t)] = w[i]
    for i in range(3):
        subs[q[i]] = th[i]
    eqs = [sp.expand(e.subs(subs)) for e in eqs]
    inertia = sp.Matrix([[sp.diff(e, a) for a in acc] for e in eqs])
    bias = sp.Matrix([e.subs(dict.fromkeys(acc, 0)) for e in eqs])
    return sp.lambdify([th], inertia, "numpy"), sp.lambdify([th, w], bias, "numpy")


@pytest.fixture(scope="module")
def oracle():
    return {name: lagrangian_oracle(p) for name, p in (("nominal", NOMINAL), ("perturbed", PERTURBED))}


@pytest.mark.parametrize("name", ["nominal", "perturbed"])
@settings(max_examples=40, deadline=None)
@given(q=states)
def test_inertia_and_bias_match_the_euler_lagrange_equations(oracle, name, q):
    arm = Arm(NOMINAL if name == "nominal" else PERTURBED)
    x = torch.tensor([q], dtype=torch.float64)
    inertia, bias = oracle[name]
    np.testing.assert_allclose(arm.inertia(x[:, :3])[0].numpy(), np.array(inertia(q[:3]), dtype=float), atol=1e-10)
    np.testing.assert_allclose(
        arm.bias(x[:, :3], x[:, 3:])[0].numpy(), np.array(bias(q[:3], q[3:]), float)[:, 0], atol=1e-9
    )


@settings(max_examples=60, deadline=None)
@given(q=states)
def test_inertia_is_symmetric_positive_definite_and_block_diagonal(q):
    p, arm = PERTURBED, Arm(PERTURBED)
    m = arm.inertia(torch.tensor([q[:3]], dtype=torch.float64))[0]
    assert torch.equal(m, m.T)
    assert float(torch.linalg.eigvalsh(m).min()) > 0
    assert m[0, 1] == m[0, 2] == 0
    c2, c3 = math.cos(q[1]), math.cos(q[2])
    base = (
        p.J + (p.M1 + p.M2) * p.L1**2 * c2**2 + 2 * p.M2 * p.L1 * p.L2 * c2 * c3 + p.M2 * p.L2**2 * c3**2
    )  # SPEC §5.3
    assert float(m[0, 0]) == pytest.approx(base, rel=1e-12)
    block = [[(p.M1 + p.M2) * p.L1**2, p.M2 * p.L1 * p.L2 * math.cos(q[1] - q[2])], [0, p.M2 * p.L2**2]]
    block[1][0] = block[0][1]
    np.testing.assert_allclose(m[1:, 1:].numpy(), block, rtol=1e-12)


@settings(max_examples=60, deadline=None)
@given(q=states, u=st.lists(st.floats(-300, 300), min_size=3, max_size=3))
def test_inverse_returns_the_torque_the_forward_dynamics_needed(q, u):
    arm = Arm(PERTURBED)
    x, torque = torch.tensor([q], dtype=torch.float64), torch.tensor([u], dtype=torch.float64)
    qdot = arm.dynamics(0.0, x, torque)
    torch.testing.assert_close(qdot[:, :3], x[:, 3:])
    torch.testing.assert_close(arm.inverse(x, qdot), torque, atol=1e-9, rtol=1e-12)
    # the simplified inverse dynamics misses exactly the speed terms: V(θ, θ̇) − V(θ, 0) + k θ̇
    missing = arm.bias(x[:, :3], x[:, 3:]) - arm.gravity(x[:, :3]) + PERTURBED.k * x[:, 3:]
    torch.testing.assert_close(arm.simplified_inverse(x, qdot) + missing, torque, atol=1e-9, rtol=1e-12)


def test_energy_is_conserved_without_friction_and_torque():
    arm = Arm(ArmParams(k=0.0))
    q = torch.tensor([[0.3, 0.9, -0.4, 2.0, -1.5, 3.0], [0.0, -1.0, 2.0, -0.5, 0.5, 0.0]], dtype=torch.float64)
    e0 = arm.energy(q)
    for i in range(1000):  # 1 s of RK4 at 1 ms
        q = arm.step(i * 1e-3, q, torch.zeros(2, 3, dtype=torch.float64), 1e-3)
    assert float(((arm.energy(q) - e0) / e0.abs()).abs().max()) < 1e-9


def test_friction_dissipates_exactly_k_times_speed_squared():
    arm = Arm(PERTURBED)
    q = torch.tensor([[0.3, 0.9, -0.4, 2.0, -1.5, 3.0]], dtype=torch.float64, requires_grad=True)
    power = torch.autograd.grad(arm.energy(q).sum(), q)[0] @ arm.dynamics(0.0, q, torch.zeros(1, 3)).detach()[0]
    speed = q.detach()[0, 3:]
    assert float(power) == pytest.approx(-PERTURBED.k * float((speed**2).sum()), rel=1e-10)


def test_forward_kinematics_and_potential_energy():
    arm, g = Arm(), torch.Generator().manual_seed(0)
    theta = (torch.rand(50, 3, generator=g, dtype=torch.float64) * 2 - 1) * math.pi
    elbow, end = arm.forward_kinematics(theta).unbind(dim=1)
    torch.testing.assert_close(elbow.norm(dim=1), torch.full((50,), NOMINAL.L1, dtype=torch.float64))
    torch.testing.assert_close((end - elbow).norm(dim=1), torch.full((50,), NOMINAL.L2, dtype=torch.float64))
    still = torch.cat([theta, torch.zeros_like(theta)], dim=1)
    height = NOMINAL.M1 * elbow[:, 2] + NOMINAL.M2 * end[:, 2]
    torch.testing.assert_close(arm.energy(still), NOMINAL.g * height)


def test_control_matrix_is_the_inverse_inertia_and_matches_autograd():
    arm = Arm()
    q = torch.tensor([[0.1, 0.5, 1.0, 0.3, -0.2, 0.1]], dtype=torch.float64)
    torch.testing.assert_close(arm.control_matrix(q), torch.linalg.inv(arm.inertia(q[:, :3])))
    from sensorimotor.plants.base import Plant

    torch.testing.assert_close(Plant.control_matrix(arm, q), arm.control_matrix(q))


def test_scaled_params_scale_the_simplified_inverse():
    q = torch.tensor([[0.1, 0.5, 1.0, 0.3, -0.2, 0.1]], dtype=torch.float64)
    acc = torch.tensor([[0.0, 0.0, 0.0, 1.0, -2.0, 0.5]], dtype=torch.float64)
    full, light = Arm().simplified_inverse(q, acc), Arm(NOMINAL.scaled(0.9)).simplified_inverse(q, acc)
    torch.testing.assert_close(light, 0.9 * full)


def test_bad_parameters_and_shapes():
    with pytest.raises(ValueError, match="M1 must be finite and positive"):
        ArmParams(M1=-1.0)
    with pytest.raises(ValueError, match="k must be"):
        ArmParams(k=float("nan"))
    with pytest.raises(TypeError, match="ArmParams"):
        Arm({"M1": 1.0})
    with pytest.raises(ValueError, match=r"\(batch, 6\)"):
        Arm().dynamics(0.0, torch.zeros(2, 3), torch.zeros(2, 3))
    with pytest.raises(ValueError, match="3 rows"):
        Arm().dynamics(0.0, torch.zeros(2, 6), torch.zeros(3, 3))


def printed_oracle(p: ArmParams):
    """``(M(θ), V(θ, θ̇))`` of the papers' printed inertia matrix (002 Appendix a₁…a₄) as numpy functions:
    sympy's Euler–Lagrange equations of ``T = ½ θ̇ᵀ M θ̇`` with the point masses' potential energy."""
    th, w, acc = sp.symbols("t1 t2 t3"), sp.symbols("w1 w2 w3"), sp.symbols("a1 a2 a3")
    t = sp.Symbol("t")
    q = [sp.Function(f"q{i}")(t) for i in range(3)]
    c2, c3 = sp.cos(q[1]), sp.cos(q[2])
    a1 = (p.M1 + p.M2) * p.L1**2 * c2**2 + p.M2 * p.L1 * p.L2 * c2 * c3 + p.M2 * p.L2**2 * c3**2 + p.J
    a3 = p.M2 * p.L1 * p.L2 * sp.sin(q[1] + q[2])
    m = sp.Matrix([[a1, 0, 0], [0, (p.M1 + p.M2) * p.L1**2, a3], [0, a3, p.M2 * p.L2**2]])
    qd = sp.Matrix([sp.diff(x, t) for x in q])
    lagrangian = (qd.T * m * qd)[0] / 2 - p.g * ((p.M1 + p.M2) * p.L1 * sp.sin(q[1]) + p.M2 * p.L2 * sp.sin(q[2]))
    eqs = [sp.diff(sp.diff(lagrangian, sp.diff(qi, t)), t) - sp.diff(lagrangian, qi) for qi in q]
    subs = {sp.diff(q[i], t, 2): acc[i] for i in range(3)}
    eqs = [e.subs(subs).subs({sp.diff(q[i], t): w[i] for i in range(3)}).subs(dict(zip(q, th))) for e in eqs]
    eqs = [sp.expand(e) for e in eqs]
    inertia = sp.Matrix([[sp.diff(e, a) for a in acc] for e in eqs])
    bias = sp.Matrix([e.subs(dict.fromkeys(acc, 0)) for e in eqs])
    return sp.lambdify([th], inertia, "numpy"), sp.lambdify([th, w], bias, "numpy")


@pytest.fixture(scope="module")
def printed():
    return printed_oracle(PERTURBED)


@settings(max_examples=30, deadline=None)
@given(q=states)
def test_the_printed_inertia_and_its_coriolis_terms_match_their_euler_lagrange_equations(printed, q):
    arm = Arm(PERTURBED, inertia_form="printed")
    x = torch.tensor([q], dtype=torch.float64)
    inertia, bias = printed
    np.testing.assert_allclose(arm.inertia(x[:, :3])[0].numpy(), np.array(inertia(q[:3]), dtype=float), atol=1e-10)
    np.testing.assert_allclose(
        arm.bias(x[:, :3], x[:, 3:])[0].numpy(), np.array(bias(q[:3], q[3:]), float)[:, 0], atol=1e-9
    )
    m = arm.inertia(x[:, :3])[0]
    assert torch.equal(m, m.T) and float(torch.linalg.eigvalsh(m).min()) > 0  # SPD: det ≥ M₁ M₂ L₁² L₂² > 0
    torch.testing.assert_close(
        arm.inverse(x, arm.dynamics(0.0, x, torch.ones(1, 3, dtype=torch.float64))),
        torch.ones(1, 3, dtype=torch.float64),
    )


def test_the_printed_arm_conserves_energy_and_differs_from_the_lagrangian():
    arm = Arm(ArmParams(k=0.0), inertia_form="printed")
    q = torch.tensor([[0.3, 0.9, -0.4, 2.0, -1.5, 3.0]], dtype=torch.float64)
    e0 = arm.energy(q)
    for i in range(1000):  # 1 s of RK4 at 1 ms; the forearm whips through 15 rad/s on the way
        q = arm.step(i * 1e-3, q, torch.zeros(1, 3, dtype=torch.float64), 1e-3)
    assert float(((arm.energy(q) - e0) / e0.abs()).abs().max()) < 1e-7
    theta = torch.tensor([[0.1, 0.5, 1.0]], dtype=torch.float64)
    assert not torch.allclose(arm.inertia(theta), Arm().inertia(theta))
    assert "printed" in repr(arm) and "printed" not in repr(Arm())
    with pytest.raises(ValueError, match="unknown inertia_form"):
        Arm(inertia_form="scanned")


@settings(max_examples=25, deadline=None)
@given(st.lists(states, min_size=2, max_size=4), st.sampled_from(["lagrangian", "printed"]), st.integers(0, 2**31 - 1))
def test_a_batch_of_different_arms_is_each_arm_on_its_own(rows, form, seed):
    """Per-plant constants (``ArmParams.stack``) against a plain loop over the arms with number constants."""
    g = torch.Generator().manual_seed(seed)
    arms = [ArmParams(*(float(v) for v in torch.rand(7, generator=g, dtype=torch.float64) + 0.5)) for _ in rows]
    q = torch.tensor(rows, dtype=torch.float64)
    u, qdot = (torch.randn(len(rows), k, generator=g, dtype=torch.float64) for k in (3, 6))
    batch = Arm(ArmParams.stack(arms), inertia_form=form)
    singles = [Arm(a, inertia_form=form) for a in arms]
    for name, call in {
        "dynamics": lambda arm, x, y, z: arm.dynamics(0.0, x, y),
        "inverse": lambda arm, x, y, z: arm.inverse(x, z),
        "simplified_inverse": lambda arm, x, y, z: arm.simplified_inverse(x, z),
        "inertia": lambda arm, x, y, z: arm.inertia(x[:, :3]),
        "bias": lambda arm, x, y, z: arm.bias(x[:, :3], x[:, 3:]),
        "gravity": lambda arm, x, y, z: arm.gravity(x[:, :3]),
    }.items():
        want = torch.cat([call(arm, q[b : b + 1], u[b : b + 1], qdot[b : b + 1]) for b, arm in enumerate(singles)])
        torch.testing.assert_close(call(batch, q, u, qdot), want, rtol=1e-12, atol=1e-12, msg=name)
