"""Claim 1 (changing perturbations): the scheduled plants against independent runs and the closed form."""

import math

import numpy as np
import pytest
import torch

from sensorimotor.experiments.bioreactor import BioreactorConfig, schedule
from sensorimotor.experiments.claims import Verdict
from sensorimotor.experiments.claims.changing import (
    BioreactorChange,
    ChangingChecks,
    ChangingConfig,
    ChangingResult,
    PointChange,
    PointSwitched,
    Response,
    Switched,
    bioreactor_plant,
    bioreactor_run,
    point_batch,
    point_plant,
    point_run,
    respond,
    velocity_error,
)
from sensorimotor.plants import Bioreactor, BioreactorParams, PointPlant, Rotation

CHANGE = PointChange(gains=[2.0, 8.0], duration=2.0)


def test_point_scheduled_matches_unswitched_then_restarted_run():
    """Before the switch the scheduled plant's run is the plain plant's, exactly; after it, the run
    started at the switch state on the rotated plant (w = 0 there, up to rounding: the model was exact)."""
    scheduled = point_run(CHANGE, point_plant(CHANGE), CHANGE.start, CHANGE.duration)
    plain = point_run(CHANGE, PointPlant(), CHANGE.start, CHANGE.duration)
    k = round(CHANGE.on / CHANGE.period)
    assert torch.equal(scheduled.q[: k + 1], plain.q[: k + 1])
    assert not torch.allclose(scheduled.q[k + 2], plain.q[k + 2])
    assert float(scheduled.w[k].abs().max()) < 1e-12  # the exact model: w = 0 up to rounding
    after = point_run(CHANGE, PointPlant(Rotation(CHANGE.alpha)), scheduled.q[k, 0], CHANGE.duration - CHANGE.on)
    torch.testing.assert_close(scheduled.q[k:], after.q[: len(scheduled.q) - k], rtol=0, atol=1e-12)


def test_point_velocity_error_follows_the_linear_recurrence():
    """z_{j+1} = (E − λT F) z_j from z_0 = (E − F) v: ‖z_j‖ = |1 − λT e^{iα}|ʲ · 2 sin(α/2) ‖v‖,
    and the path deviation settles at 2 sin(α/2) ‖v‖ / λ."""
    run = point_run(CHANGE, point_plant(CHANGE), CHANGE.start, CHANGE.duration)
    z = velocity_error(CHANGE, run)
    k = round(CHANGE.on / CHANGE.period)
    v = np.asarray(CHANGE.v, dtype=complex)[0] + 1j * CHANGE.v[1]
    turn = np.exp(1j * CHANGE.alpha)
    for b, gain in enumerate([0.0] + CHANGE.gains):
        zj, expected = (1 - turn) * v, []
        for _ in range(40):
            expected.append(abs(zj))
            zj = (1 - gain * CHANGE.period * turn) * zj
        np.testing.assert_allclose(z[k : k + 40, b], expected, rtol=1e-9, atol=1e-12)
        assert float(z[:k, b].max()) < 1e-12  # exact model, no perturbation: no error before
    result = point_batch(CHANGE)
    n = len(run.t) - 1 - k  # periods flown since the switch
    for r, gain in enumerate(CHANGE.gains, start=1):
        # T Σ_{j<n} z_j = T (1 − μⁿ) / (1 − μ) z_0 with μ = 1 − λT e^{iα}: ‖·‖ = |1 − μⁿ| 2 sin(α/2) ‖v‖ / λ
        mu = 1 - gain * CHANGE.period * turn
        offset = abs(1 - mu**n) * 2 * math.sin(CHANGE.alpha / 2) * abs(v) / gain
        assert result.deviation.error[-1, r] == pytest.approx(offset, rel=1e-9)
        assert result.velocity.responses[r][0].peak == pytest.approx(2 * math.sin(CHANGE.alpha / 2) * abs(v))


def test_bioreactor_scheduled_run_matches_a_plain_loop():
    """The stepped reactor under SDS (exact model before the step) against a plain loop: SDS's sampled
    integrator and Euler steps with γ switched by hand."""
    change = BioreactorChange(hold=0.3, dt=0.1, gains=[1.0])
    run = bioreactor_run(change, bioreactor_plant(change))
    bio, reactor = BioreactorConfig(), Bioreactor()
    task, gamma = schedule(bio), float(BioreactorParams().gamma)
    for b, gain in enumerate([0.0, 1.0]):
        c = torch.tensor([bio.start], dtype=torch.float64)
        w = torch.zeros(1, 2, dtype=torch.float64)
        previous = None
        for k in range(len(run.t) - 1):
            t = k * change.hold
            field = task.at(t)
            if previous is not None:
                c0, planned0 = previous
                w = w + change.hold * gain * (planned0 - reactor.inverse(c0, (c - c0) / change.hold))
            planned = reactor.inverse(c, field.velocity(c))
            torch.testing.assert_close(run.q[k, b : b + 1], c, rtol=0, atol=1e-12)
            previous, u = (c, planned), planned + w
            for s in range(3):
                now = t + s * 0.1
                g = gamma * (1 + change.gamma_step) if change.on <= now + 1e-12 < change.off else gamma
                c = c + 0.1 * reactor.dynamics(now, c, u, BioreactorParams(gamma=g))


def test_respond_reads_peak_recovery_and_settled():
    t = np.arange(10.0)
    error = np.array([0, 0, 5, 3, 2, 0.5, 0.2, 0.1, 0.1, 0.1])
    r = respond(t, error, start=2, stop=10, tolerance=1.0, settle=2)
    assert (r.peak, r.recovery, r.settled) == (5.0, 3.0, pytest.approx(0.1))
    assert respond(t, error, start=2, stop=5, tolerance=1.0, settle=1).recovery is None


def switched(plant, peaks):
    """A hand-made batch: λ = 0, 1, 2, 4 with these peaks, recovering faster and settling lower with λ."""
    responses = [[Response(p, r, x)] for p, r, x in zip(peaks, [None, 3.0, 2.0, 1.0], [1.0, 0.1, 0.05, 0.01])]
    return Switched(plant, "error", [1.0], [0.0, 1.0, 2.0, 4.0], np.zeros(1), np.zeros((1, 4)), responses)


def test_the_checks_read_the_slopes_and_an_unmeasured_one_fails():
    """A peak ∝ 1/λ passes; peaks that are 0 at every λ > 0 have no slope (not measured, null in the
    JSON, said in the outcome) and fail their plant's check: partly reproduced."""
    good, flat = [1.0, 0.5, 0.25, 0.125], [1.0, 0.0, 0.0, 0.0]
    assert switched("arm", good).slope() == pytest.approx(-1.0) and switched("arm", flat).slope() is None
    point = PointSwitched(switched("point", good), switched("point", good), 1.0, [None, 1.0, 0.5, 0.25])
    result = ChangingResult(ChangingConfig(), switched("arm", good), switched("bioreactor", flat), point)
    assert result.checks() == ChangingChecks(arm=True, bioreactor=False, point=True)
    assert result.verdict is Verdict.PARTLY
    assert (
        "bioreactor: peak's slope against λ not measured" in result.outcome and "fails on bioreactor" in result.outcome
    )
    assert result.to_dict()["bioreactor"]["peak_slope"] == [None]
    steep = ChangingResult(ChangingConfig(), switched("arm", [1.0, 0.25, 1 / 16, 1 / 64]), point.deviation, point)
    assert not steep.checks().arm  # peak ∝ λ⁻²: outside [−1.5, −0.5]


def test_bad_config_is_refused():
    with pytest.raises(ValueError, match="grasp < release"):
        ChangingConfig(arm=ChangingConfig().arm.__class__(grasp=4.0, release=3.0))
    with pytest.raises(ValueError, match="gains must be positive"):
        ChangingConfig(point=PointChange(gains=[]))
