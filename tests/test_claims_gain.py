"""Claim 4 (gain): ErrorGain against a plain computation, its stability check, ErrorGain(λ, λ) as the
fixed gain, and the trade-off of a small run against a numpy loop and the closed-form noise."""

import math

import numpy as np
import pytest
import torch

from sensorimotor.experiments.claims import Verdict
from sensorimotor.experiments.claims.gain import GainConfig, reproduce
from sensorimotor.loop import simulate
from sensorimotor.models import AnalyticModel
from sensorimotor.plants import Additive, PointPlant
from sensorimotor.sds import SDS, ErrorGain
from sensorimotor.tasks import Task

pytestmark = pytest.mark.usefixtures("float64")


def test_the_gain_formula_against_a_plain_computation():
    rng = np.random.default_rng(0)
    d = rng.normal(size=(5, 3)) * np.array([[0.01], [0.1], [1.0], [10.0], [0.0]])
    low, high, scale = (
        np.array([0.5, 1.0, 0.2, 2.0, 0.3]),
        np.array([4.0, 1.0, 9.0, 3.0, 5.0]),
        np.array([0.1] * 4 + [1]),
    )
    gains = ErrorGain(torch.tensor(low), torch.tensor(high), torch.tensor(scale))(torch.tensor(d)).numpy()
    for b in range(5):
        e = float(np.sum(d[b] ** 2))
        assert gains[b] == pytest.approx(low[b] + (high[b] - low[b]) * e / (e + scale[b] ** 2), rel=1e-12)
    assert gains[4] == low[4] and gains[1] == 1.0  # D = 0 gives low; low = high gives it whatever D


def test_the_gain_sds_used_is_exposed():
    controller, task, period = SDS(AnalyticModel(PointPlant()), ErrorGain(1.0, 9.0, 0.5)), Task.track([0.5, 0.0]), 0.1
    first = controller(torch.zeros(1, 2), period, task)
    assert first.gain is None  # nothing was sensed yet: no integration
    out = controller(torch.tensor([[0.0, 0.05]]), period, task, first.state)
    d = np.array([0.5, 0.0]) - np.array([0.0, 0.5])  # v − (q1 − q0)/T
    e = float(d @ d)
    assert float(out.gain[0]) == pytest.approx(1 + 8 * e / (e + 0.25), rel=1e-12)
    np.testing.assert_allclose(out.w[0].numpy(), period * float(out.gain[0]) * d, rtol=1e-12)


def test_unstable_highs_and_bad_gains_are_refused():
    model, task = AnalyticModel(PointPlant()), Task.track([0.5, 0.0])
    with pytest.raises(ValueError, match="unstable"):
        SDS(model, ErrorGain(0.5, 50.0, 0.1))(torch.zeros(1, 2), 0.05, task)  # high · T = 2.5
    with pytest.raises(ValueError, match="unstable"):
        SDS(model, ErrorGain(0.5, 2.5, 0.1), per_step=True)(torch.zeros(1, 2), 0.01, task)
    SDS(model, ErrorGain(0.5, 39.0, 0.1))(torch.zeros(1, 2), 0.05, task)  # high · T = 1.95: accepted
    for low, high, scale, message in [
        (2.0, 1.0, 0.1, "high gain must be >= the low"),
        (-1.0, 1.0, 0.1, "low gain"),
        (1.0, 2.0, 0.0, "error scale"),
        (torch.ones(2), torch.ones(3), 0.1, "different numbers of plants"),
    ]:
        with pytest.raises(ValueError, match=message):
            ErrorGain(low, high, scale)
    with pytest.raises(ValueError, match="2 gains were given for a batch of 3"):
        SDS(model, ErrorGain(torch.ones(2), 2.0, 0.1)).start(3)


def test_an_error_gain_with_low_equal_high_is_the_fixed_gain_exactly():
    gains = torch.tensor([0.5, 3.0, 12.0])
    runs = [
        simulate(
            PointPlant(Additive([0.2, -0.1])),
            SDS(AnalyticModel(PointPlant()), gain),
            Task.hold([0, 0], 1.0),
            torch.full((3, 2), 0.3),
            duration=3.0,
            period=0.05,
            sensor_noise=0.01,
            integrator_noise=0.05,
            seed=2,
        )  # fmt: skip
        for gain in (gains, ErrorGain(gains, gains, 0.07))
    ]
    for name in ("q", "u", "w"):
        assert torch.equal(getattr(runs[0], name), getattr(runs[1], name)), name


def jump_distance(config, gain):
    """‖q_k − 0‖ of SDS with a fixed gain on q̇ = u + b(t), the drift jumping at ``switch``, written out."""
    t, big = config.period, config.field_gain
    q, w, previous, out = np.zeros(2), np.zeros(2), None, []
    for k in range(round(config.duration / t) + 1):
        planned = -big * q
        if previous is not None:
            w = w + t * gain * (previous[1] - (q - previous[0]) / t)
        out.append(np.linalg.norm(q))
        previous = (q, planned)
        drift = np.array(config.jump if k * t >= config.switch - 1e-9 else config.drift)
        q = q + t * (planned + w + drift)
    return np.array(out)


def test_a_small_run_shows_the_trade_off():
    config = GainConfig(fixed=[0.5, 10.0], scales=[0.05], replicas=6, noise_duration=30.0, duration=12.0)
    result = reproduce(config)
    for gain in config.fixed:
        entry = result.entry(gain)
        np.testing.assert_allclose(result.distance[entry.label], jump_distance(config, gain), atol=1e-12)
        assert entry.bound == pytest.approx(jump_distance(config, gain)[result.t.index(config.switch) :].max())
        # the speed error under integrator noise alone is y_k = (1 − λT) y_{k−1} + λT n_k: var = σ² λT / (2 − λT)
        lt = gain * config.period
        assert entry.noise == pytest.approx(config.noise * math.sqrt(2 * lt / (2 - lt)), rel=0.12)
        # under sensing noise e_k: z_k = −(Λ + λ) e_k + …, E‖z‖² = 2σ² [2λ²/(2 − λT) + 2λΛ + Λ²]
        big = config.field_gain
        sensing = config.sensing * math.sqrt(2 * (2 * gain**2 / (2 - lt) + 2 * gain * big + big**2))
        assert entry.sensing == pytest.approx(sensing, rel=0.12)
    adaptive, low, high = result.entry(scale=0.05), result.entry(0.5), result.entry(10.0)
    assert adaptive.bound < 1.2 * high.bound and adaptive.bound < 0.5 * low.bound
    assert adaptive.noise < 1.2 * low.noise and adaptive.noise < 0.5 * high.noise
    assert result.verdict is Verdict.REPRODUCED
    # sensing noise reaches D as ‖D‖ ≈ 2σ/T = 0.2 > scale: it holds the adaptive gain near high
    assert 2 * config.sensing / config.period > 2 * config.scale
    assert adaptive.sensing > 0.8 * high.sensing and result.sensing_fraction() < 0.25
    assert "noise before the integrator only" in result.outcome
    assert np.nanmax(result.adaptive_gain) > 0.9 * config.high and np.nanmin(result.adaptive_gain) < 1.1 * config.low
    assert set(result.figures()) == {"gain_jump.png", "gain_tradeoff.png"}


def test_bad_settings_are_refused():
    for options, message in [
        ({"high": 50.0}, "high · period < 2"),
        ({"fixed": [1.0, 10.0]}, "hold low and high"),
        ({"scales": [0.1]}, "hold scale"),
        ({"switch": 30.0}, "switch < duration"),
        ({"replicas": 0}, "replicas"),
    ]:
        with pytest.raises(ValueError, match=message):
            GainConfig(**options)
