"""Sign-properness: analytic cases, the arm's payload (the 1997 paper's Appendix C) against numpy, the CLI."""

import json
import math
from dataclasses import replace

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from sensorimotor.cli import main
from sensorimotor.plants import PointPlant, RadialRotation, Rotation
from sensorimotor.plants.arm import NOMINAL, Arm
from sensorimotor.plants.bioreactor import Bioreactor, BioreactorParams
from sensorimotor.sign_properness import payload_sweep, perturbation, sign_properness


@settings(max_examples=20, deadline=None)
@given(alpha=st.floats(-3.0, 3.0))
def test_a_rotation_gives_two_cos_alpha(alpha):
    r = sign_properness(PointPlant(Rotation(alpha)), PointPlant(), samples=50)
    assert r.value == pytest.approx(2 * math.cos(alpha), abs=1e-9)  # F + Fᵀ = 2 cos α · E
    assert r.sign_proper == (2 * math.cos(alpha) > r.tolerance)


def test_the_radial_rotation_is_semi_sign_proper_at_the_centre():
    r = sign_properness(PointPlant(RadialRotation()), PointPlant(), samples=2000)
    assert abs(r.value) <= r.tolerance and not r.sign_proper
    assert np.linalg.norm(r.argmin) < 1e-3  # α = π/2 at the centre
    assert r.verdict().startswith("semi-sign-proper")


def test_a_wrong_gamma_is_an_additive_perturbation():
    r = sign_properness(Bioreactor(), Bioreactor(BioreactorParams(gamma=0.432)), samples=500)
    assert r.value == pytest.approx(2.0) and r.largest == pytest.approx(2.0)  # D = E


def elevation_inertia(m2, c):
    """The arm's elevation block  with end mass ``m2`` and ``c = cos(θ₂ − θ₃)``."""
    p = NOMINAL
    return np.array([[(p.M1 + m2) * p.L1**2, m2 * p.L1 * p.L2 * c], [m2 * p.L1 * p.L2 * c, m2 * p.L2**2]])


@pytest.mark.parametrize("mass", [2.0, 5.0, 20.0, 50.0, 100.0, 1000.0])
def test_payload_against_numpy_on_the_stretched_arm(mass):
    """The worst case is the stretched arm, θ₂ = θ₃: there D + Dᵀ loses definiteness outside
    M₂/9 < M < 9 M₂, while the eigenvalues of D stay positive, the smallest 10/M for M > 10."""
    d = np.linalg.solve(elevation_inertia(mass, 1.0), elevation_inertia(NOMINAL.M2, 1.0))
    numpy_smallest = np.linalg.eigvalsh(d + d.T).min()
    sweep = payload_sweep([mass], samples=2000)["rows"][0]
    assert sweep["value"] == pytest.approx(min(numpy_smallest, 2.0), abs=1e-6)
    assert (sweep["value"] > 0) == (NOMINAL.M2 / 9 < mass < 9 * NOMINAL.M2)
    assert sweep["perturbation_smallest"] == pytest.approx(min(1.0, NOMINAL.M2 / mass), rel=1e-6)
    assert np.linalg.eigvals(d).real.min() > 0


def test_perturbation_matrix_of_the_arm_is_the_inertia_ratio():
    """``Â = D A`` with ``A = M⁻¹``: ``D = M_M⁻¹ M`` (a payload change, so the two do not commute)."""
    q = torch.tensor([[0.1, 0.4, 0.9, 0.0, 0.0, 0.0]], dtype=torch.float64)
    heavy = Arm(replace(NOMINAL, M2=40.0))
    expected = torch.linalg.solve(heavy.inertia(q[:, :3]), Arm(NOMINAL).inertia(q[:, :3]))
    d = perturbation(heavy, Arm(NOMINAL), q)
    torch.testing.assert_close(d, expected)
    torch.testing.assert_close(d @ Arm(NOMINAL).control_matrix(q), heavy.control_matrix(q))  # Â = D A
    assert not torch.allclose(d, d.transpose(1, 2))


def test_sampling_is_seeded_and_bad_input_is_refused():
    a = sign_properness(PointPlant(RadialRotation(1.0)), PointPlant(), samples=100, seed=3)
    b = sign_properness(PointPlant(RadialRotation(1.0)), PointPlant(), samples=100, seed=3)
    assert torch.equal(a.states, b.states) and a.value == b.value
    with pytest.raises(ValueError, match="plant and model differ"):
        sign_properness(Arm(), PointPlant())
    with pytest.raises(ValueError, match="samples must be a positive integer"):
        sign_properness(PointPlant(), PointPlant(), samples=0)
    with pytest.raises(ValueError, match="low <= high"):
        sign_properness(PointPlant(), PointPlant(), low=torch.tensor([1.0, 1.0]), high=torch.tensor([0.0, 0.0]))
    with pytest.raises(ValueError, match="payload masses must be positive"):
        payload_sweep([0.0])


def test_cli(tmp_path, capsys):
    assert main(["sign-proper", "arm", "--true", "M1=20", "M2=20", "J=0.75", "k=30", "--samples", "500", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["sign_proper"] and out["value"] > 0
    assert main(["sign-proper", "arm", "--payload", "5", "10", "200", "--samples", "500", "--out", str(tmp_path)]) == 0
    assert "not sign-proper" in capsys.readouterr().out
    saved = json.loads((tmp_path / "sign_proper.json").read_text())
    assert [r["sign_proper"] for r in saved["rows"]] == [True, True, False]
    assert (tmp_path / "sign_proper_payload.png").stat().st_size > 10_000
    assert main(["sign-proper", "point", "--true", "alpha=2"]) == 0
    assert "not sign-proper" in capsys.readouterr().out
    assert main(["sign-proper", "arm", "--true", "mass=3"]) == 2
    assert "K one of J, M1, M2" in capsys.readouterr().err
    assert main(["sign-proper", "point", "--payload", "3"]) == 2
    assert main(["sign-proper", "bioreactor", "--model", "gamma=zero"]) == 2
    assert "is not a number" in capsys.readouterr().err
