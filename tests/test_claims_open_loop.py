"""Claim 5, the open-loop reactor (chapter §3.1, Fig. 4): the eigenvalues, the measured decay and
growth against the linearisation, the limit cycle against scipy's solve_ivp, the period near the
Hopf point against 2π/ω."""

import json

import numpy as np
import pytest
import torch
from matplotlib.figure import Figure
from scipy.integrate import solve_ivp

from sensorimotor.experiments import bioreactor
from sensorimotor.experiments.claims import Verdict
from sensorimotor.experiments.claims.open_loop import OpenLoopConfig, reproduce
from sensorimotor.plants.bioreactor import Bioreactor

BETA, GAMMA, S = 0.02, 0.48, 1.0


def eq9(t, c, u, v):
    """The chapter's eq. (9), written out in numpy."""
    c1, c2 = c
    growth = c1 * (1 - c2) * np.exp(c2 / GAMMA)
    return [-c1 * (u + v) + growth, -c2 * (u + v) + S * v + growth * (1 + BETA) / (1 + BETA - c2)]


def fd_jacobian(c, u, h=1e-7):
    return np.stack(
        [(np.array(eq9(0, c + h * e, *u)) - np.array(eq9(0, c - h * e, *u))) / (2 * h) for e in np.eye(2)], axis=1
    )


@pytest.fixture(scope="module")
def default():
    return reproduce()


@pytest.fixture(scope="module")
def rk4():
    return reproduce(OpenLoopConfig(dt=0.05, integrator="rk4"))


def test_the_eigenvalues_are_the_jacobians_and_have_the_chapters_signs(default):
    for run, sign in ((default.stable, -1), (default.oscillating, +1)):
        c, u = np.array(run.setpoint), np.array(run.controls)
        jac = Bioreactor().jacobian(torch.tensor(c[None]), torch.tensor(u[None]))[0].numpy()
        np.testing.assert_allclose(np.sort_complex(run.eigenvalues), np.sort_complex(np.linalg.eigvals(jac)))
        independent = np.linalg.eigvals(fd_jacobian(c, u))  # eq. (9) alone, by finite differences
        assert np.all(np.sign(independent.real) == sign)
        np.testing.assert_allclose(np.sort_complex(run.eigenvalues), np.sort_complex(independent), atol=1e-6)
        assert np.abs(np.array(eq9(0, c, *u))).max() < 1e-12  # held at its equilibrium controls


def test_the_default_run_settles_then_cycles(default):
    assert default.verdict == Verdict.REPRODUCED
    s, o = default.stable, default.oscillating
    assert s.stable and s.settles and not s.limit_cycle
    assert not o.stable and o.limit_cycle and o.final_deviation > 100 * o.initial_deviation
    assert s.controls[0] < default.hopf.u < o.controls[0]
    # the measured decay and growth are the Euler map's: ln|1 + dt λ| / dt, with λ from numpy
    dt = default.config.dt
    for run in (s, o):
        lam = np.linalg.eigvals(fd_jacobian(np.array(run.setpoint), np.array(run.controls)))
        assert run.linear_rate == pytest.approx(np.log(np.abs(1 + dt * lam[0])) / dt, rel=0.05)
    assert s.linear_rate > s.eigenvalues.real.max()  # Euler slows the decay (dt ω²/2 ≈ 0.015 /s)


def test_the_limit_cycle_against_solve_ivp(rk4):
    o = rk4.oscillating
    sol = solve_ivp(
        eq9, (0, 150), np.array(o.setpoint) + 1e-4, args=tuple(o.controls), method="DOP853", rtol=1e-10, atol=1e-12,
        dense_output=True,
    )  # fmt: skip
    t = np.linspace(75, 150, 75001)
    c = sol.sol(t).T
    x, middle = c[:, 0], (c[:, 0].max() + c[:, 0].min()) / 2
    up = np.nonzero((x[:-1] < middle) & (x[1:] >= middle))[0]
    period = np.diff(t[up]).mean()
    assert o.oscillation.period == pytest.approx(period, rel=1e-4)
    np.testing.assert_allclose(o.oscillation.amplitude, np.ptp(c, axis=0) / 2, rtol=1e-3)
    # the cycle stored is one period of it: it closes on itself
    assert np.linalg.norm(o.cycle[0] - o.cycle[-1]) < 0.01 * np.ptp(c, axis=0).max()


def test_the_chapters_euler_lengthens_the_period_by_under_one_percent(default, rk4):
    assert 0 < default.oscillating.oscillation.period / rk4.oscillating.oscillation.period - 1 < 0.01
    assert rk4.stable.linear_rate == pytest.approx(rk4.stable.eigenvalues.real.max(), rel=0.05)  # RK4: Re λ


def test_near_the_hopf_point_the_period_is_two_pi_over_omega():
    plant = Bioreactor()
    hopf = plant.hopf(v=0.0)
    errors = []
    for below in (0.01, 0.001):  # equilibria on the branch past the Hopf point, ever nearer it
        state, u = plant.branch(torch.tensor([hopf.c[1] - below], dtype=torch.float64))
        controls = torch.stack([u, torch.zeros_like(u)], dim=1)
        assert float(u) > hopf.u
        t, c = bioreactor.hold_controls(state + 1e-3, controls, duration=60.0, dt=0.1, integrator="rk4")
        errors.append(bioreactor.oscillation(t, c[:, 0]).period / (2 * np.pi / hopf.frequency) - 1)
    assert abs(errors[1]) < 2e-3 and abs(errors[1]) < abs(errors[0]) / 3


def test_the_result_record_and_picture(default):
    data = json.loads(json.dumps(default.to_dict(), allow_nan=False))
    assert data["oscillating"]["period"] == default.oscillating.oscillation.period
    assert data["stable"]["stable"] is True and data["oscillating"]["limit_cycle"] is True
    figures = default.figures()
    assert list(figures) == ["open_loop_reactor.png"] and isinstance(figures["open_loop_reactor.png"], Figure)
    assert "limit cycle" in default.table() and f"{default.hopf.u:.4f}" in default.outcome


def test_a_run_that_never_leaves_is_not_a_limit_cycle():
    # both set points stable (the first twice): the claim is then only partly reproduced
    twice = [[0.1287, 0.8688], [0.1287, 0.8688]]
    r = reproduce(OpenLoopConfig(setpoints=twice, duration=30.0, dt=0.05, integrator="rk4"))
    assert r.settles and not r.cycles and r.verdict == Verdict.PARTLY
    # Euler at 50 ms grows an oscillation by dt ω²/2 ≈ 0.077 /s, more than the set point's 0.027 /s decay
    euler = reproduce(OpenLoopConfig(setpoints=twice, duration=30.0, dt=0.05))
    assert not euler.settles and euler.verdict == Verdict.NOT


def test_bad_settings():
    with pytest.raises(ValueError, match="two set points"):
        OpenLoopConfig(setpoints=[[0.1287, 0.8688]])
    with pytest.raises(ValueError, match="open_loop_offset"):
        OpenLoopConfig(offset=0.5)
    with pytest.raises(ValueError, match="integrator"):
        OpenLoopConfig(integrator="leapfrog")
