"""Claim 8, the scans' readings made explicit: λ per step against per second (they agree where they
must), both signs of the γ error against a plain numpy loop, the printed inertia in the arm's
dynamics and model, the literal gains' field."""

import json
import math
from dataclasses import replace

import numpy as np
import pytest
import torch
from matplotlib.figure import Figure

from pda import Status
from sensorimotor.experiments import arm, bioreactor
from sensorimotor.experiments.claims import Verdict
from sensorimotor.experiments.claims.readings import (
    GainReading,
    ReadingsConfig,
    ReadingsResult,
    ReadingVerdicts,
    reproduce,
)
from sensorimotor.plants.arm import NOMINAL

BETA, GAMMA, S = 0.02, 0.48, 1.0
SETPOINTS = np.array([[0.1287, 0.8688], [0.1737, 0.7978]])
SMALL = ReadingsConfig(phase=20.0, settle=5.0, arm_duration=5.0, ideal_horizon=10.0)


@pytest.fixture(scope="module")
def small() -> ReadingsResult:
    return reproduce(SMALL)


def feedforward_cell_error(gamma_model: float, *, phase: float, hold=0.3, dt=0.01, field_gain=0.3) -> np.ndarray:
    """``ε₁ (K,)`` at the control instants of the feedforward controller ``u = Â(c)⁻¹ (Λ (c* − c) − b̂(c))``
    (chapter §3.1; the model's ``γ̂``) on eq. (9) with the true ``γ``, by Euler's method, in numpy."""

    def drift(c, gamma):
        g = c[0] * (1 - c[1]) * np.exp(c[1] / gamma)
        return np.array([g, g * (1 + BETA) / (1 + BETA - c[1])])

    def matrix(c):
        return np.array([[-c[0], -c[0]], [-c[1], S - c[1]]])

    c, errors = np.array([0.0737, 0.8760]), []
    for k in range(math.ceil(2 * phase / hold - 1e-9)):
        target = SETPOINTS[1] if k * hold >= phase - 1e-9 else SETPOINTS[0]
        errors.append(100 * (c[0] - target[0]) / target[0])
        u = np.linalg.solve(matrix(c), field_gain * (target - c) - drift(c, gamma_model))
        for _ in range(round(hold / dt)):
            c = c + dt * (drift(c, GAMMA) + matrix(c) @ u)
    return np.array(errors)


def test_lambda_per_step_at_hold_t_is_lambda_over_t_per_second():
    # 0.75 per 0.3 s step is 2.5 /s; both are exact in float32, the gains' dtype, and 0.3 · 2.5 rounds to 0.75
    per_step = bioreactor.feedback_runs(bioreactor.BioreactorConfig(phase=10.0, gain=0.75, per_step=True))
    per_second = bioreactor.feedback_runs(bioreactor.BioreactorConfig(phase=10.0, gain=2.5))
    for a, b in zip(per_step, per_second):
        assert np.array_equal(a.c, b.c) and np.array_equal(a.u, b.u)
    # the same number read both ways is not the same controller
    other = bioreactor.feedback_runs(bioreactor.BioreactorConfig(phase=10.0, gain=0.75))
    assert np.abs(other[1].c - per_step[1].c).max() > 1e-4
    assert bioreactor.BioreactorConfig(gain=0.75, per_step=True).effective_gain == 2.5


def test_both_gain_readings_bring_the_wrong_model_close(small):
    per_second, per_step = small.gains
    assert not per_second.per_step and per_step.per_step
    assert per_step.effective_gain == pytest.approx(SMALL.gain / SMALL.hold)
    # the stronger per-step controller keeps the wrong model closer (the bound shrinks like 1/λ)
    assert per_step.settled_feedback_gap < per_second.settled_feedback_gap
    assert small.verdicts.gain is (Verdict.REPRODUCED if all(g.closes for g in small.gains) else Verdict.NOT)


def test_a_gain_reading_closes_below_a_tenth_of_the_feedforward_gap(small):
    g = small.gains[0]
    assert replace(g, settled_feedback_gap=0.9, settled_feedforward_gap=10.0).closes
    assert not replace(g, settled_feedback_gap=1.1, settled_feedforward_gap=10.0).closes
    assert not replace(g, settled_feedback_gap=None).closes  # not measured: does not hold


def test_a_gap_without_settled_samples_is_not_measured():
    """No control instant lies 9.95 s into a 10 s phase (they are 0.3 s apart): None and "not measured", no NaN."""
    config = ReadingsConfig(phase=10.0, settle=9.95)
    reactor = config.bioreactor(per_step=False, sign=-1)
    g = GainReading.measure(config, reactor, bioreactor.feedback_runs(reactor))
    assert g.settled_feedback_gap is None and g.settled_feedforward_gap is None and not g.closes
    assert g.max_feedback_gap is not None and g.max_feedback_gap > 0
    json.dumps(g.summary(), allow_nan=False)


def test_both_signs_run_and_the_label_follows_the_cell_mass_error(small):
    assert [s.gamma_error for s in small.signs] == [-SMALL.gamma_error, SMALL.gamma_error]
    remaining = {}
    for s in small.signs:
        e1 = feedforward_cell_error(GAMMA * (1 + s.gamma_error), phase=SMALL.phase)
        np.testing.assert_allclose(s.feedforward_cell_error, e1, rtol=1e-9, atol=1e-9)
        ends = [abs(e1[int(np.ceil(SMALL.phase / 0.3 - 1e-9)) - 1]), abs(e1[-1])]  # the last sample of each phase
        assert s.final_cell_error == pytest.approx(ends, rel=1e-9)
        assert s.peak_cell_error == pytest.approx(np.abs(e1).max(), rel=1e-9)
        remaining[s.gamma_error] = max(ends)
    chosen = max(remaining, key=remaining.__getitem__)
    assert small.chapters_sign.gamma_error == chosen == -SMALL.gamma_error  # γ̂ = 0.9 γ keeps the error high
    assert small.verdicts.gamma_sign is small.chapters_sign.verdict


def test_the_sign_verdict_is_against_the_chapters_60_percent(small):
    s = small.signs[0]
    assert replace(s, peak_cell_error=61.0, remaining_cell_error=5.0).verdict is Verdict.REPRODUCED
    assert replace(s, peak_cell_error=59.0, remaining_cell_error=31.0).verdict is Verdict.PARTLY
    assert replace(s, peak_cell_error=59.0, remaining_cell_error=29.0).verdict is Verdict.NOT


def printed_inertia(theta, p=NOMINAL):
    """The papers' printed inertia matrix (002 Appendix a₁…a₄), written out in numpy."""
    _, t2, t3 = theta
    a1 = (p.M1 + p.M2) * p.L1**2 * np.cos(t2) ** 2 + p.M2 * p.L1 * p.L2 * np.cos(t2) * np.cos(t3)
    a1 += p.M2 * p.L2**2 * np.cos(t3) ** 2 + p.J
    a3 = p.M2 * p.L1 * p.L2 * np.sin(t2 + t3)
    return np.array([[a1, 0, 0], [0, (p.M1 + p.M2) * p.L1**2, a3], [0, a3, p.M2 * p.L2**2]])


def test_the_printed_inertia_drives_the_plant_and_the_model():
    config = arm.ArmConfig(inertia="printed")
    plant, g = config.arm(NOMINAL), torch.Generator().manual_seed(3)
    theta = (torch.rand(5, 3, generator=g, dtype=torch.float64) * 2 - 1) * 1.5
    q = torch.cat([theta, torch.zeros_like(theta)], dim=1)  # at rest: no Coriolis terms
    u = torch.randn(5, 3, generator=g, dtype=torch.float64) * 50
    acc = plant.dynamics(0.0, q, u)[:, 3:].numpy()
    model = arm.controller(config, "sds").model.plant
    for b in range(5):
        t = theta[b].numpy()
        gravity = NOMINAL.g * np.array([0, (NOMINAL.M1 + NOMINAL.M2) * NOMINAL.L1 * np.cos(t[1]), 0])
        gravity[2] = NOMINAL.g * NOMINAL.M2 * NOMINAL.L2 * np.cos(t[2])
        np.testing.assert_allclose(acc[b], np.linalg.solve(printed_inertia(t), u[b].numpy() - gravity), rtol=1e-10)
        light = printed_inertia(t, NOMINAL.scaled(config.model_scale))
        np.testing.assert_allclose(model.inertia(theta[b : b + 1])[0].numpy(), light, rtol=1e-12)
    assert not np.allclose(arm.ArmConfig().arm(NOMINAL).dynamics(0.0, q, u)[:, 3:].numpy(), acc)
    with pytest.raises(ValueError, match="printed inertia needs plant='lagrangian'"):
        arm.ArmConfig(inertia="printed", plant="mujoco")
    with pytest.raises(ValueError, match="unknown inertia"):
        arm.ArmConfig(inertia="symbolic")


def test_the_literal_field_is_lambda_p_error_minus_speed():
    config = arm.literal_gains(arm.ArmConfig())
    g = torch.Generator().manual_seed(1)
    q = torch.randn(7, 6, generator=g, dtype=torch.float64)
    v = config.task().velocity(q).numpy()
    theta, speed, goal = q[:, :3].numpy(), q[:, 3:].numpy(), np.array(config.theta_d)
    np.testing.assert_allclose(v[:, :3], 8.0 * (goal - theta), rtol=1e-12)
    np.testing.assert_allclose(v[:, 3:], 8.0 * (goal - theta) - speed, rtol=1e-12, atol=1e-12)


def test_the_arm_readings(small):
    default, printed, literal = (small.arm_reading(n) for n in ("default", "printed inertia", "literal gains"))
    assert (printed.inertia, literal.position_gain, literal.acceleration_gain) == ("printed", 8.0, 1.0)
    for r in small.arms:  # ζ from the roots of s² + Λ_a s + Λ_a Λ_p, the commanded motion's
        root = np.roots([1.0, r.acceleration_gain, r.acceleration_gain * r.position_gain])[0]
        assert r.damping == pytest.approx(-root.real / abs(root), rel=1e-12)
    assert default.reaches_within(4.0) and all(x.status == Status.REACHED for x in printed.runs)
    assert not literal.reaches_within(SMALL.arm_duration) and min(literal.crossings) > max(default.crossings)
    assert literal.ideal_settling > 3 * default.ideal_settling
    assert printed.runs[1].end != default.runs[1].end  # the printed matrix changes the motion
    assert small.verdicts.arm is Verdict.REPRODUCED


def hand_set(result: ReadingsResult, *, gain: bool, sign: Verdict, arm: bool) -> ReadingsResult:
    """``result`` with its parts set by hand: (a) both gain readings close or not, (b) the chapter's sign
    (the first, its error kept the larger) reproduced, partly or not, (c) the default arm reaches θ_d in 2 s
    or in 6 s."""
    gains = [replace(g, settled_feedback_gap=1.0 if gain else 20.0, settled_feedforward_gap=40.0) for g in result.gains]
    peak, remaining = {Verdict.REPRODUCED: (70.0, 45.0), Verdict.PARTLY: (50.0, 40.0), Verdict.NOT: (20.0, 10.0)}[sign]
    signs = [
        replace(result.signs[0], peak_cell_error=peak, remaining_cell_error=remaining),
        replace(result.signs[1], peak_cell_error=5.0, remaining_cell_error=3.0),
    ]
    end = 2.0 if arm else 6.0
    arms = [
        replace(r, runs=[replace(x, status=Status.REACHED, end=end) for x in r.runs]) if r.name == "default" else r
        for r in result.arms
    ]
    return ReadingsResult(result.config, gains, signs, arms)


def test_the_verdict_combines_the_three_readings(small):
    """Reproduced when all three readings are, partly when one fails or falls short, not when none holds."""
    every = hand_set(small, gain=True, sign=Verdict.REPRODUCED, arm=True)
    assert every.verdicts == ReadingVerdicts(Verdict.REPRODUCED, Verdict.REPRODUCED, Verdict.REPRODUCED)
    assert every.verdict is Verdict.REPRODUCED
    one_fails = {
        "gain": hand_set(small, gain=False, sign=Verdict.REPRODUCED, arm=True),
        "sign short": hand_set(small, gain=True, sign=Verdict.PARTLY, arm=True),
        "sign": hand_set(small, gain=True, sign=Verdict.NOT, arm=True),
        "arm": hand_set(small, gain=True, sign=Verdict.REPRODUCED, arm=False),
    }
    assert one_fails["gain"].verdicts.gain is Verdict.NOT and one_fails["arm"].verdicts.arm is Verdict.NOT
    assert one_fails["sign"].verdicts.gamma_sign is Verdict.NOT
    assert one_fails["sign short"].verdicts.gamma_sign is Verdict.PARTLY
    assert {name: r.verdict for name, r in one_fails.items()} == dict.fromkeys(one_fails, Verdict.PARTLY)
    assert hand_set(small, gain=False, sign=Verdict.PARTLY, arm=False).verdict is Verdict.PARTLY
    none = hand_set(small, gain=False, sign=Verdict.NOT, arm=False)
    assert none.verdicts == ReadingVerdicts(Verdict.NOT, Verdict.NOT, Verdict.NOT) and none.verdict is Verdict.NOT
    assert none.outcome.startswith("(a) not reproduced") and "(b) not reproduced" in none.outcome


def test_a_gap_not_measured_reads_so(small):
    result = replace(small, gains=[replace(g, settled_feedback_gap=None) for g in small.gains])
    assert result.verdicts.gain is Verdict.NOT
    assert "within not measured (λ per second)" in result.outcome and "not measured" in result.table()
    json.dumps(result.to_dict(), allow_nan=False)


def test_the_result_record_and_pictures(small):
    data = json.loads(json.dumps(small.to_dict(), allow_nan=False))
    assert data["gamma_sign"]["chapters_figure"] == small.chapters_sign.gamma_error
    assert [r["name"] for r in data["arm"]["readings"]] == ["default", "printed inertia", "literal gains"]
    figures = small.figures()
    assert sorted(figures) == ["readings_arm.png", "readings_bioreactor.png"]
    assert all(isinstance(f, Figure) for f in figures.values())
    assert "the chapter's figure" in small.table() and "(c)" in small.outcome


def test_bad_settings():
    with pytest.raises(ValueError, match="gamma_error"):
        ReadingsConfig(gamma_error=-0.1)
    with pytest.raises(ValueError, match="settle"):
        ReadingsConfig(phase=5.0, settle=10.0)
    with pytest.raises(ValueError, match="multiple of the step"):
        ReadingsConfig(arm_period=0.015)
    with pytest.raises(ValueError, match="needs less than 2"):  # 2 per step: the integrator is unstable
        ReadingsConfig(gain=2.0)
