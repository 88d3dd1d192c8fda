"""Claim 2 (noise): the point plant's measured noise effects against the stationary covariance of the
sampled closed loop (a discrete Lyapunov equation), and the verdict's shapes in a small run."""

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.linalg import solve_discrete_lyapunov

from sensorimotor.experiments.bioreactor import BioreactorConfig
from sensorimotor.experiments.claims import Verdict, finite
from sensorimotor.experiments.claims.noise import (
    NOISES,
    PLANTS,
    NoiseConfig,
    NoiseParts,
    NoiseResult,
    NoiseSweep,
    measure,
    reproduce,
    run_setting,
    setting,
    slope,
)

pytestmark = pytest.mark.usefixtures("float64")


def stationary(gain, *, period, field_gain, sensor, integrator, actuator):
    """Per coordinate, the stationary variances of the speed error z_k = (q_{k+1} − q_k)/T − v(q_k) and
    of the state q_k of SDS on q̇ = u + b with the exact model, the field v = −Λ q and the three noises.

    With y = w + b the state X_k = (q_k, y_{k−1}, na_{k−1}, ns_{k−1}) and the draws ε_k = (ns, ni, na):
        y_k     = a y_{k−1} − λT na_{k−1} + λ ns_{k−1} − λ ns_k + λT ni_k,   a = 1 − λT
        q_{k+1} = (1 − ΛT) q_k − ΛT ns_k + T y_k + T na_k
        z_k     = y_k + na_k − Λ ns_k
    """
    lam, t, big = gain, period, field_gain
    a = 1 - lam * t
    y_x, y_e = np.array([0, a, -lam * t, lam]), np.array([-lam, lam * t, 0])
    transition = np.zeros((4, 4))
    transition[0] = np.array([1 - big * t, 0, 0, 0]) + t * y_x
    transition[1] = y_x
    inject = np.zeros((4, 3))
    inject[0] = np.array([-big * t, 0, t]) + t * y_e
    inject[1] = y_e
    inject[2, 2] = inject[3, 0] = 1
    noise = np.diag([sensor**2, integrator**2, actuator**2])
    p = solve_discrete_lyapunov(transition, inject @ noise @ inject.T)
    z_x, z_e = y_x, y_e + np.array([-big, 0, 1])
    return z_x @ p @ z_x + z_e @ noise @ z_e, p[0, 0]


def test_the_point_plants_noise_effects_match_the_lyapunov_covariance():
    config = NoiseConfig(gains=[1.0, 8.0], replicas=16, point_duration=40.0, settle=10.0)
    s = setting(config, "point")
    clean = run_setting(config, s, None)
    for noise in NOISES:
        sweep = measure(config, s, noise, run_setting(config, s, noise), clean, plant="point")
        levels = {kind: getattr(config.point_noise, kind) if kind == noise else 0.0 for kind in NOISES}
        for gain, speed, deviation in zip(config.gains, sweep.speed_error, sweep.deviation):
            z, q = stationary(gain, period=config.period, field_gain=config.point_field_gain, **levels)
            # the readings are RMS norms over 2 coordinates: √(2 var)
            assert speed == pytest.approx(math.sqrt(2 * z), rel=0.08), (noise, gain)
            assert deviation == pytest.approx(math.sqrt(2 * q), rel=0.08), (noise, gain)


def test_a_small_run_has_the_claims_shapes():
    config = NoiseConfig(
        gains=[0.3, 1.0, 3.0, 10.0],
        replicas=2,
        point_duration=30.0,
        settle=8.0,
        bioreactor=BioreactorConfig(phase=10.0),
    )
    result = reproduce(config)
    for plant in ("point", "bioreactor"):
        integrator, actuator = result.sweep(plant, "integrator"), result.sweep(plant, "actuator")
        assert integrator.speed_error[-1] > 2 * integrator.speed_error[0]  # amplified by λ
        assert actuator.deviation[-1] < actuator.deviation[0]  # compensated
    parts = result.parts()
    assert parts.integrator_amplified and parts.actuator_compensated
    # the sensing noise's speed error grows like λ, as the Lyapunov covariance says (SDS differences the readings)
    z = [stationary(g, period=config.period, field_gain=1.0, sensor=2e-3, integrator=0, actuator=0)[0] for g in (3, 10)]
    predicted = math.log(z[1] / z[0]) / (2 * math.log(10 / 3))
    sensor = result.sweep("point", "sensor")
    measured = math.log(sensor.speed_error[-1] / sensor.speed_error[-2]) / math.log(10 / 3)
    assert measured == pytest.approx(predicted, abs=0.1)
    # so the sensing noise's speed error grows (slope above bounded_slope): not compensated, partly reproduced
    assert predicted > 2 * config.bounded_slope and not parts.sensing_compensated
    assert result.verdict is Verdict.PARTLY
    assert set(result.figures()) == {"noise_lambda.png"} and "integrator" in result.table()


def hand_set(speed, deviation):
    """A result whose sweeps carry the slopes ``speed[noise]`` and ``deviation[noise]`` on both plants."""
    sweeps = [
        NoiseSweep(plant, noise, 1e-3, [1.0, 10.0], [1e-3, 1e-3], [1e-3, 1e-3], speed[noise], deviation[noise])
        for plant in PLANTS
        for noise in NOISES
    ]
    return NoiseResult(NoiseConfig(), sweeps)


HOLDING = {"sensor": 0.0, "actuator": 0.1, "integrator": 0.5}  # bounded, bounded, amplified
FALLING = {"sensor": -0.3, "actuator": -0.4, "integrator": 0.3}


@pytest.mark.parametrize(
    ("failing", "parts", "verdict"),
    [
        ({}, NoiseParts(True, True, True), Verdict.REPRODUCED),
        ({"sensor": 0.8}, NoiseParts(False, True, True), Verdict.PARTLY),
        ({"actuator": 0.3}, NoiseParts(True, False, True), Verdict.PARTLY),
        ({"integrator": 0.1}, NoiseParts(True, True, False), Verdict.PARTLY),
        ({"sensor": 0.8, "actuator": 0.3}, NoiseParts(False, False, True), Verdict.PARTLY),
        ({"sensor": 0.8, "actuator": 0.3, "integrator": 0.1}, NoiseParts(False, False, False), Verdict.NOT),
    ],
)
def test_the_verdict_from_hand_set_parts(failing, parts, verdict):
    """All three parts: reproduced; one or two failing: partly; none holding: not. A compensated part
    fails where the speed error's slope exceeds bounded_slope, the amplified one where it is below
    amplified_slope."""
    result = hand_set({**HOLDING, **failing}, FALLING)
    assert result.parts() == parts
    assert result.verdict is verdict is parts.verdict
    assert ("all three parts hold" in result.outcome) is (verdict is Verdict.REPRODUCED)
    # one plant alone failing a part fails it
    one = replace(result, sweeps=[replace(s, speed_slope=0.8) if s.plant == "bioreactor" and s.noise == "sensor"
                                  else s for s in result.sweeps])  # fmt: skip
    assert not one.parts().sensing_compensated
    # a distance from the noise-free path that grows fails a compensated part
    grows = replace(result, sweeps=[replace(s, deviation_slope=0.1) if s.noise == "actuator" else s
                                    for s in result.sweeps])  # fmt: skip
    assert not grows.parts().actuator_compensated


def test_a_slope_not_measured_holds_no_part_and_is_said():
    """A reading that is 0 at all but one gain has no slope (not log 0): None, "not measured" in the
    outcome, null in the JSON, and neither compensated nor amplified."""
    assert slope([0.3, 1.0, 3.0], [5.0, 0.0, 0.0], start=1.0) is None
    assert slope([0.3, 1.0, 3.0], [5.0, 1.0, 3.0], start=1.0) == pytest.approx(1.0)
    unmeasured = {"sensor": None, "actuator": None, "integrator": None}
    result = hand_set({**HOLDING, **unmeasured}, {**FALLING, **unmeasured})
    assert result.parts() == NoiseParts(False, False, False) and result.verdict is Verdict.NOT
    assert "not measured" in result.outcome and "nan" not in result.outcome
    record = json.loads(json.dumps(finite(result.to_dict())))
    assert record["sweeps"][0]["speed_slope"] is None
    assert record["parts"] == {
        "sensing_compensated": False,
        "actuator_compensated": False,
        "integrator_amplified": False,
    }
    assert "—" in result.table()


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"gains": [1.0, 0.5]}, "increasing"),
        ({"gains": [1.0, 50.0]}, "λT < 2"),
        ({"gains": [0.1, 1.0], "slope_from": 1.0}, "two gains"),
        ({"period": 0.015}, "multiple"),
        ({"replicas": 0}, "replicas"),
        ({"settle": 45.0}, "settle"),
    ],
)
def test_bad_settings_are_refused(options, message):
    with pytest.raises(ValueError, match=message):
        NoiseConfig(**options)
