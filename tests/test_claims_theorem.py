"""Claim 7 (Theorem 1's quantities): Proposition 2's limits, the linear-plant bound, the absorption time."""

import math

import numpy as np
import pytest

from sensorimotor.experiments.claims import Verdict, loglog_slope
from sensorimotor.experiments.claims.theorem import (
    SLOPE_TOLERANCE,
    TheoremChecks,
    TheoremConfig,
    absorption_sweep,
    linear_sweep,
    reproduce,
)

SMALL = dict(
    gains=[2.0, 8.0], initial_errors=[0.1, 1.0, 5.0], duration=6.0, linear_gains=[4.0, 16.0], linear_duration=4.0
)


def test_constant_fields_z_vanishes_and_w_reaches_proposition_2():
    """q̇ = F(α) u with the exact model of q̇ = u: w → (F(α)⁻¹ − E) v and z → 0 (000 Proposition 2); what is
    left of ‖w − w*‖ = ‖z_K‖ after K periods is ρ^K ‖z(0)‖, ρ = |1 − λT e^{iα}| (the sampled recurrence)."""
    config = TheoremConfig(**SMALL)
    sweep = absorption_sweep(config, config.box, config.v)
    c, s = math.cos(config.alpha), math.sin(config.alpha)
    v = np.asarray(config.v)
    ideal = np.array([[c, s], [-s, c]]) @ v - v  # F(−α) v − v
    w = np.asarray(sweep.w_final)
    periods = math.ceil(config.duration / config.period - 1e-9)
    for i, gain in enumerate(config.gains):
        rho = abs(1 - gain * config.period * complex(c, s))
        for j, r in enumerate(config.initial_errors):
            assert np.linalg.norm(w[i, j] - ideal) == pytest.approx(rho**periods * r, rel=1e-6, abs=1e-12)
    assert np.isfinite(np.asarray(sweep.time)).all()  # every initial error absorbed (‖z‖ < ε)


def test_linear_plant_stays_below_the_bound():
    """The measured ultimate ‖z‖ lies below 2‖B̂ − DB‖ v̄ / (λΛ − 2‖B̂ − DB‖), computed here with numpy
    and Λ = 2 cos θ for D = F(θ)."""
    config = TheoremConfig(**SMALL)
    b, bt = (np.asarray(x) for x in (config.linear_b, config.linear_b_true))
    for theta in (0.0, math.pi / 6):
        d = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
        delta = np.linalg.norm(bt - d @ b, 2)
        sign = 2 * math.cos(theta)
        sweep = linear_sweep(config, theta)
        assert sweep.sign_properness == pytest.approx(sign, abs=1e-6)
        for gain, measured in zip(config.linear_gains, sweep.measured):
            bound = 2 * delta * np.linalg.norm(config.v) / (gain * sign - 2 * delta)
            assert 0 < measured < bound


def test_absorption_time_follows_the_sampled_recurrence():
    """The first time ‖z‖ < ε equals that of z_k = (E − λT F(α))^k z(0), worked out here with numpy,
    within one period; so λ·time grows like ln ‖z(0)‖ and not like ‖z(0)‖."""
    config = TheoremConfig(**SMALL)
    sweep = absorption_sweep(config, config.box, config.v)
    f = np.array([[math.cos(config.alpha), -math.sin(config.alpha)], [math.sin(config.alpha), math.cos(config.alpha)]])
    for i, gain in enumerate(config.gains):
        step = np.eye(2) - gain * config.period * f
        for j, r in enumerate(config.initial_errors):
            z, k = np.array([0.0, r]), 0
            while np.linalg.norm(z) >= config.epsilon:
                z, k = step @ z, k + 1
            assert abs(sweep.time[i][j] - k * config.period) <= config.period + 1e-9
    assert sweep.error_slope() < 0.5  # logarithmic, not the paper's linear ‖z(0)‖


def fit(x, y):
    """The least-squares slope of log y on log x, with numpy."""
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def test_reproduce_small_verdict_and_pictures():
    """The checks and the verdict that the run's own numbers imply, the slopes fitted here: the bound,
    the absorption time against λ and the linear plant hold, λ·time against ‖z(0)‖ is logarithmic
    (slope below 0.5, not 1): partly reproduced."""
    result = reproduce(TheoremConfig(**SMALL, bound_gains=[2.0, 8.0, 32.0]))
    gains, errors = np.asarray(result.absorption.gains), np.asarray(result.absorption.initial_errors)
    time = np.asarray(result.absorption.time)
    assert np.isfinite(time).all()  # every run absorbed in the large box: every slope is measured
    bound = fit(result.bound.gains, result.bound.bound)
    against_gain = np.mean([fit(gains, time[:, j]) for j in range(len(errors))])
    against_error = np.mean([fit(errors, gains[i] * time[i]) for i in range(len(gains))])
    absorbed = np.isfinite(np.asarray(result.region.time))
    largest = [errors[row].max() for row in absorbed]
    assert absorbed.any(axis=1).all()  # at each gain some initial error is absorbed in [−1, 1]²
    region = fit(result.region.gains, largest)
    below = all(m <= b for s in result.linear for m, b in zip(s.measured, s.bound))
    expected = TheoremChecks(
        bound_slope_ok=abs(bound + 1) <= SLOPE_TOLERANCE,
        absorption_gain_slope_ok=abs(against_gain + 1) <= SLOPE_TOLERANCE,
        absorption_error_slope_ok=abs(against_error - 1) <= SLOPE_TOLERANCE,
        region_slope_ok=abs(region - 1) <= SLOPE_TOLERANCE,
        linear_below_bound=below,
    )
    assert result.checks() == expected
    assert expected.bound_slope_ok and expected.absorption_gain_slope_ok and expected.linear_below_bound
    assert against_error < 0.5 and not expected.absorption_error_slope_ok
    assert result.verdict is Verdict.PARTLY  # the bound and the linear plant hold, one check fails
    assert result.absorption.error_slope() == pytest.approx(against_error, rel=1e-9)
    assert "not as stated: absorption time ∝ ‖z(0)‖" in result.outcome.lower()
    assert "the box's size, not Theorem 1's K" in result.outcome
    assert set(result.figures()) == {"theorem_sweeps.png"}
    assert "linear plant" in result.table()


def test_loglog_slope_fits_the_positive_finite_points_or_is_not_measured():
    x = np.array([1.0, 2.0, 4.0, 8.0])
    assert loglog_slope(x, 3 * x**-1.5) == pytest.approx(-1.5, rel=1e-12)
    assert loglog_slope(x, [1.0, math.nan, 16.0, 0.0]) == pytest.approx(2.0, rel=1e-12)  # NaN and 0 left out
    assert loglog_slope(x, [1.0, math.nan, -1.0, math.inf]) is None  # one point left: not measured
    assert loglog_slope([2.0, 2.0], [1.0, 3.0]) is None  # one abscissa: no slope
    assert loglog_slope([], []) is None


@pytest.mark.parametrize(
    "bad", [dict(period=0.0), dict(gains=[1.0]), dict(peak=2.0), dict(linear_gains=[1.0, 200.0]), dict(alpha=-1.0)]
)
def test_bad_settings_are_refused(bad):
    with pytest.raises(ValueError):
        TheoremConfig(**bad)
