"""Claim 9: SDS on a redundant plant, and SDS against PD/PID (checked against numpy loops and closed forms)."""

import itertools
import json
import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg
import torch

from sensorimotor.experiments.bioreactor import BioreactorConfig
from sensorimotor.experiments.claims import Verdict
from sensorimotor.experiments.claims.comparison import Comparison, GainGrid, PIDGains, SDSGains
from sensorimotor.experiments.claims.redundant import (
    RedundantConfig,
    RedundantResult,
    redundant_plants,
    reproduce,
    sweep_redundant,
)
from sensorimotor.loop import simulate
from sensorimotor.models import AnalyticModel
from sensorimotor.sds import SDS
from sensorimotor.tasks import Task

SMALL = RedundantConfig(
    phase=1.5,
    gains=[3.0, 30.0],
    point=GainGrid(sds=[10.0, 30.0], fields=[8.0], kp=[2.0, 8.0], ki=[0.0, 4.0], kd=[0.0, 0.1]),
    bioreactor=BioreactorConfig(phase=10.0),
    bioreactor_grid=GainGrid(sds=[1.0, 4.0], fields=[3.0], kp=[1.0, 3.0], ki=[0.3, 1.0], kd=[0.0]),
)


def matrices(config: RedundantConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``Â``, ``A`` and ``c``, written out in numpy from the config."""
    true = np.radians(np.add(config.angles, config.turns))
    nominal = np.radians(config.angles)
    a_hat = np.array([np.cos(true), np.sin(true)]) * np.array(config.strengths)
    return a_hat, np.array([np.cos(nominal), np.sin(nominal)]), np.array(config.drift)


@pytest.fixture(scope="module")
def result():
    return reproduce(SMALL)


def test_sds_with_an_exact_model_tracks_exactly_with_the_least_norm_controls():
    """The exact model's feedforward makes z = 0 in every period, and u is numpy's least-norm ``lstsq`` solution."""
    true, _ = redundant_plants(SMALL)
    task = SMALL.task()
    q0 = torch.tensor([SMALL.start], dtype=torch.float64)
    run = simulate(true, SDS(AnalyticModel(true), gain=10.0), task, q0, duration=SMALL.duration, period=SMALL.period)
    assert run.field_error(task).norm(dim=2).max() < 1e-10
    a_hat, _, c = matrices(SMALL)
    for k in range(0, len(run.t) - 1, 7):
        v = task.at(float(run.t[k])).velocity(run.q[k]).numpy()[0]
        least, *_ = np.linalg.lstsq(a_hat, v - c, rcond=None)
        np.testing.assert_allclose(run.u[k, 0].numpy(), least, atol=1e-10)
    assert run.w.abs().max() < 1e-10  # nothing to compensate


def test_sds_controls_stay_in_the_models_row_space_and_reach_the_closed_form_at_rest():
    """Around the least-norm model every control is ⟂ ker A, and at rest u = −Aᵀ (Â Aᵀ)⁻¹ c (not −Â⁺ c)."""
    true, nominal = redundant_plants(SMALL)
    q0 = torch.tensor([SMALL.start], dtype=torch.float64)
    task = Task.hold(SMALL.setpoints[0], SMALL.field_gain)
    run = simulate(true, SDS(AnalyticModel(nominal), gain=30.0), task, q0, duration=8.0, period=SMALL.period)
    a_hat, a, c = matrices(SMALL)
    kernel = scipy.linalg.null_space(a)
    assert np.abs(run.u[:, 0].numpy() @ kernel).max() < 1e-12
    at_rest = -a.T @ np.linalg.solve(a_hat @ a.T, c)
    np.testing.assert_allclose(run.u[-2, 0].numpy(), at_rest, atol=1e-6)
    assert np.linalg.norm(at_rest) > np.linalg.norm(np.linalg.pinv(a_hat) @ c) * 1.01  # more than the least norm


def test_the_redundant_sweep_against_numpy(result):
    r = result.redundant
    a_hat, a, c = matrices(SMALL)
    d = a_hat @ np.linalg.pinv(a)
    np.testing.assert_allclose(r.perturbation, d, atol=1e-12)
    np.testing.assert_allclose(r.sign_properness, np.linalg.eigvalsh(d + d.T).min(), atol=1e-6)
    rest = np.linalg.norm(a.T @ np.linalg.solve(a_hat @ a.T, c)) / np.linalg.norm(np.linalg.pinv(a_hat) @ c)
    np.testing.assert_allclose(r.rest_ratio, rest, rtol=1e-12)
    assert r.exact_error < 1e-10 and r.exact_least_norm < 1e-10
    np.testing.assert_allclose(r.mean_error, r.z[:, 1:].mean(0))
    assert r.mean_error[-1] < r.mean_error[0] < r.uncompensated_mean  # more feedback, less error


def numpy_point(config: RedundantConfig, control) -> tuple[np.ndarray, np.ndarray]:
    """States ``(S, 2)`` of ``q̇ = F(α) u + b`` under ``control(k, q_k, state) -> (u, state)``, held over each
    period (exact: the rate is constant over it), and the set point in force at each sample."""
    alpha, b = math.radians(config.rotation), np.array(config.additive)
    f = np.array([[math.cos(alpha), -math.sin(alpha)], [math.sin(alpha), math.cos(alpha)]])
    steps = math.ceil(config.duration / config.period - 1e-9)
    q, state, qs, goals = np.array(config.start, float), None, [], []
    for k in range(steps + 1):
        goal = np.array(config.setpoints[min(int(k * config.period / config.phase + 1e-9), len(config.setpoints) - 1)])
        qs.append(q), goals.append(goal)
        u, state = control(q, goal, state)
        q = q + config.period * (f @ u + b)
    return np.array(qs), np.array(goals)


def test_the_point_comparisons_numbers_come_from_the_runs(result):
    """The tuned PID's and SDS's distances from the ideal response, recomputed with plain numpy loops."""
    config, c = SMALL, result.point
    t, lam = config.period, config.field_gain
    ideal, goals = numpy_point(
        config, lambda q, g, s: (np.linalg.solve(_rotation(config), lam * (g - q) - config.additive), s)
    )
    gains, sds_gains = c.pid.settings, c.sds.settings
    assert isinstance(gains, PIDGains) and isinstance(sds_gains, SDSGains)
    assert sds_gains.field_gain == config.field_gain

    def pid(q, g, state):
        previous, w = (None, np.zeros(2)) if state is None else state
        rate = np.zeros(2) if previous is None else (q - previous) / t
        w = w + t * gains.ki * (g - q)
        return gains.kp * (g - q) - gains.kd * rate + w, (q, w)

    def sds(q, g, state):
        v = lam * (g - q)
        w = np.zeros(2)
        if state is not None:
            previous, planned, w = state
            w = w + t * sds_gains.gain * (planned - (q - previous) / t)
        return v + w, (q, v, w)

    for run, control in ((c.pid, pid), (c.sds, sds)):
        q, _ = numpy_point(config, control)
        np.testing.assert_allclose(run.deviation, np.sqrt((np.linalg.norm(q - ideal, axis=1) ** 2).mean()), rtol=1e-9)
        np.testing.assert_allclose(run.mean_distance, np.linalg.norm(q - goals, axis=1).mean(), rtol=1e-9)


def _rotation(config: RedundantConfig) -> np.ndarray:
    alpha = math.radians(config.rotation)
    return np.array([[math.cos(alpha), -math.sin(alpha)], [math.sin(alpha), math.cos(alpha)]])


def test_the_tuned_controllers_are_the_best_of_their_grids(result):
    for c in (result.point, result.bioreactor):
        kept = [r for r in c.pid_grid if r.status == "OUT_OF_TIME"]
        assert c.pid.deviation == min(r.deviation for r in kept)
        assert c.pid_closest.mean_distance == min(r.mean_distance for r in kept)
        assert c.pid.settings in [r.settings for r in kept] and c.sds.settings in [r.settings for r in c.sds_grid]
        grid = c_grid(c)
        assert [r.settings for r in c.pid_grid] == [PIDGains(*k) for k in itertools.product(grid.kp, grid.ki, grid.kd)]
        assert c.ideal.deviation == 0.0
        row = c.to_dict()["pid_grid"][0]
        assert list(row) == ["kp", "ki", "kd", "deviation", "mean_distance", "status"]


def hand_set(c: Comparison, *, follows: bool, regulates: bool) -> Comparison:
    """``c`` with SDS set by hand to follow the ideal response better than the PID, or not (0.1 against 1),
    and to come closer to the set points, or not."""
    return replace(
        c,
        sds=replace(c.sds, settling=[0.5, 0.5], status="OUT_OF_TIME", deviation=0.1 if follows else 10.0),
        pid=replace(c.pid, deviation=1.0),
        sds_closest=replace(c.sds_closest, mean_distance=0.1 if regulates else 10.0),
        pid_closest=replace(c.pid_closest, mean_distance=1.0),
    )


def hand_set_result(result: RedundantResult, *, redundant=True, follows=(True, True), regulates=(True, True)):
    """``result`` with each finding set by hand (per plant: point, bioreactor)."""
    sweep = replace(result.redundant, sign_properness=0.5, mean_error=[0.3, 0.02], uncompensated_mean=1.0)
    if not redundant:
        sweep = replace(sweep, mean_error=[0.3, 0.4])  # the error grows with λ
    point, bio = (
        hand_set(c, follows=f, regulates=r) for c, f, r in zip((result.point, result.bioreactor), follows, regulates)
    )
    return replace(result, redundant=sweep, point=point, bioreactor=bio)


def test_the_verdict_combines_the_findings(result):
    """Reproduced when every finding holds, partly when one (any one) fails, not when none holds."""
    every = hand_set_result(result)
    assert all(every.findings().values()) and every.verdict is Verdict.REPRODUCED
    assert "every finding holds" in every.outcome
    one_fails = [
        hand_set_result(result, redundant=False),
        hand_set_result(result, follows=(False, True)),
        hand_set_result(result, follows=(True, False)),
        hand_set_result(result, regulates=(False, True)),
        hand_set_result(result, regulates=(True, False)),
    ]
    for r in one_fails:
        assert sum(not v for v in r.findings().values()) == 1 and r.verdict is Verdict.PARTLY
    assert not one_fails[0].redundant_ok and "not: redundant plant controlled" in one_fails[0].outcome
    assert not one_fails[1].point.follows_better and one_fails[1].bioreactor.follows_better
    assert not one_fails[4].bioreactor.regulates_better
    unsettled = replace(every, point=replace(every.point, sds=replace(every.point.sds, settling=[0.5, None])))
    assert not unsettled.point.follows_better and unsettled.verdict is Verdict.PARTLY  # better but never settles
    assert hand_set_result(result, redundant=False, follows=(False, False)).verdict is Verdict.PARTLY
    none = hand_set_result(result, redundant=False, follows=(False, False), regulates=(False, False))
    assert not any(none.findings().values()) and none.verdict is Verdict.NOT


def test_a_ratio_of_nothing_is_not_measured(result):
    """Without the drift c the controls at rest are 0 for both: the closed-form ratio is None, not NaN."""
    sweep = sweep_redundant(replace(SMALL, drift=[0.0, 0.0]))
    assert sweep.rest_ratio is None and all(x is not None and math.isfinite(x) for x in sweep.control_ratio)
    undrifted = replace(result, redundant=sweep)
    assert "closed form at rest not measured" in undrifted.outcome and "not measured" in undrifted.table()
    json.dumps(undrifted.to_dict(), allow_nan=False)
    ratios = replace(sweep, control_ratio=[None] * len(sweep.gains))
    assert "‖u‖ against the least-norm not measured" in replace(result, redundant=ratios).outcome


def c_grid(c) -> GainGrid:
    return SMALL.point if c.plant.startswith("point") else SMALL.bioreactor_grid


def test_result_serialises_and_draws(result, tmp_path):
    json.dumps(result.to_dict(), allow_nan=False)
    assert result.outcome and result.table()
    figures = result.figures()
    assert set(figures) == {"redundant_plant.png", "redundant_pid.png"}
    for name, fig in figures.items():
        fig.savefig(tmp_path / name, dpi=110)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"gains": [50.0, 150.0]}, "λ·T < 2"),
        ({"strengths": [1.0, 1.0]}, "as many strengths"),
        ({"strengths": [1.0, -1.0, 1.0, 1.0]}, "positive"),
        ({"band": 1.5}, "band"),
        ({"setpoints": [[3.0, 0.0]]}, "inside"),
        ({"phase": 0.0}, "phase"),
        ({"point": GainGrid(sds=[200.0], fields=[], kp=[1.0], ki=[0.0], kd=[0.0])}, "every SDS gain"),
    ],
)
def test_config_refusals(change, match):
    with pytest.raises(ValueError, match=match):
        RedundantConfig(**change)


def test_grid_refusals():
    with pytest.raises(ValueError, match="kp grid"):
        GainGrid(sds=[1.0], fields=[], kp=[], ki=[0.0], kd=[0.0])
    with pytest.raises(ValueError, match="positive"):
        GainGrid(sds=[0.0], fields=[], kp=[1.0], ki=[0.0], kd=[0.0])
