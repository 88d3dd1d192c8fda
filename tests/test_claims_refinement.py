"""Claim 6 (the map becomes exact as the grid is refined): the pre-wired map's error, the learnt cosine."""

import numpy as np
import pytest
import torch

from pda import PDAController
from sensorimotor.experiments.claims.refinement import (
    FLOOR,
    RefinementConfig,
    map_error,
    measure_size,
    network,
    reproduce,
    sample_pairs,
    slope,
)
from sensorimotor.plants import PointPlant
from sensorimotor.training import BORDER

SMALL = dict(sizes=(10, 20, 40), closed_loop_sizes=(), samples_per_node=4, points=300, calibration=2048)


def test_prewired_error_falls_with_the_size_and_reaches_the_exact_inverse():
    """Over the whole box the planned map's error falls at every refinement; far from the border it is
    the exact inverse Φ*(q, v) = v (the analytic model) to rounding."""
    config = RefinementConfig(**SMALL)
    plant = PointPlant()
    whole = sample_pairs(300, region=1.0, speed=0.5, generator=torch.Generator().manual_seed(1))
    inner = sample_pairs(300, region=0.5, speed=0.5, generator=torch.Generator().manual_seed(1))
    errors, inside = [], []
    for size in config.sizes:
        net = PDAController.prewired(size)
        errors.append(map_error(net, plant, *whole, config.period).planned.relative)
        u = net.double().direction_command(*inner)
        inside.append(float((u - inner[1]).norm(dim=1).max() / 0.5))  # against v itself
    assert all(b < a for a, b in zip(errors, errors[1:]))
    assert inside[-1] < 1e-5 and inside[1] < 1e-5  # 20 and 40: |q|∞ ≤ 0.5 is ≥ 5 pixels inside


def test_learnt_cosine_against_a_plain_direction_field():
    """The interior cosine the claim reports equals the cosine of the learnt commands with the unit
    connection directions ê_ab (the ideal for q̇ = u), worked out here with numpy."""
    config = RefinementConfig(**SMALL)
    result = measure_size(20, "learnt", config)
    net, _, _ = network(20, "learnt", config, PointPlant())  # the same seed: the same map
    g, r = net.geometry.graph, net.retina
    pos = g.positions.double().numpy()
    tail, head = pos[g.source.numpy()], pos[g.target.numpy()]
    e = (head - tail) / np.linalg.norm(head - tail, axis=1, keepdims=True)
    c = net.control.commands.double().numpy()
    cos = (c * e).sum(1) / (np.linalg.norm(c, axis=1) * np.linalg.norm(e, axis=1))
    lo, hi = r.low + BORDER * float(r.spacing), r.high - BORDER * float(r.spacing)
    interior = ((tail >= lo) & (tail <= hi)).all(1)
    assert result.interior_cos == pytest.approx(float(cos[interior].mean()), abs=1e-9)
    assert 0.5 < result.interior_cos < 1


def test_reproduce_small_table_and_pictures():
    result = reproduce(RefinementConfig(**{**SMALL, "sizes": (10, 20)}))
    assert [r.size for r in result.of("pre-wired")] == [10, 20]
    trends = result.trends()
    assert trends.planned
    assert not trends.fig4a and not trends.fig4c  # no Fig. 4 runs (closed_loop_sizes = ()): not falling
    assert result.slopes("learnt").fig4a is None and result.to_dict()["slopes"]["learnt"]["fig4a"] is None
    assert "not falling: " in result.outcome.lower()
    assert set(result.figures()) == {"refinement_errors.png"}
    assert "log–log slope" in result.table()


@pytest.mark.parametrize(
    "bad",
    [dict(sizes=(20,)), dict(sizes=(20, 10)), dict(closed_loop_sizes=(30,)), dict(region=0.0), dict(points=0),
     dict(reduced={80: 0})],
)  # fmt: skip
def test_bad_settings_are_refused(bad):
    with pytest.raises(ValueError):
        RefinementConfig(**bad)


def test_the_slope_leaves_out_rounding_level_errors():
    h = [0.2, 0.1, 0.05]
    assert slope(h, [0.4, 0.2, 0.1]) == pytest.approx(1.0, rel=1e-12)
    assert slope(h, [0.4, 0.2, FLOOR / 2]) == pytest.approx(1.0, rel=1e-12)  # the last one is rounding
    assert slope(h, [0.4, 0.0, 0.0]) is None  # one error above the floor: not measured
