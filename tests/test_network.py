"""Interneurons, control layer and the assembled PDA controller."""

import math

import numpy as np
import pytest
import torch
from hypothesis import example, given, settings
from hypothesis import strategies as st

from pda import ControlLayer, Interneurons, LateralGraph, PDAController, default_dtype

pytestmark = pytest.mark.usefixtures("float64")  # the plain-loop oracles are float64


@pytest.fixture(scope="module")
def net():
    with default_dtype(torch.float64):
        return PDAController.prewired()


def interior_points(n: int, seed: int, margin: float = 0.65) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return (torch.rand(n, 2, generator=g, dtype=torch.float64) * 2 - 1) * margin


def unit_vectors(n: int, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    a = torch.rand(n, generator=g, dtype=torch.float64) * 2 * math.pi
    return torch.stack([a.cos(), a.sin()], 1)


def test_firing_matches_a_plain_loop():
    rng = np.random.default_rng(0)
    graph = LateralGraph.lattice((4, 5))
    layer = Interneurons(graph)
    phi, gate, v = (
        torch.tensor(rng.random((2, 20))),
        torch.tensor(rng.random((2, 20))),
        torch.tensor(rng.random((2, 2))),
    )
    x_plan, x_dir = layer.from_potential(phi, gate), layer.from_direction(v, gate)
    pos = graph.positions.numpy()
    for bi in range(2):
        for e, (a, b) in enumerate(graph.edges.tolist()):
            d = pos[b] - pos[a]
            want_plan = gate[bi, a].item() * max(phi[bi, a].item() - phi[bi, b].item(), 0.0) / np.linalg.norm(d)
            want_dir = gate[bi, a].item() * max(float(v[bi].numpy() @ d / np.linalg.norm(d)), 0.0)
            assert x_plan[bi, e].item() == pytest.approx(want_plan, abs=1e-14)
            assert x_dir[bi, e].item() == pytest.approx(want_dir, abs=1e-14)
    commands = torch.tensor(rng.random((graph.num_edges, 3)))
    u = ControlLayer(commands)(x_plan)
    np.testing.assert_allclose(
        u.numpy(), sum(x_plan[:, e, None].numpy() * commands[e].numpy() for e in range(graph.num_edges))
    )


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 6), st.sampled_from([(4, 5), (6, 6), (3, 3, 3)]))
def test_local_interneurons_agree_with_all_interneurons(seed, batch, shape):
    """The fast path (only the interneurons of gated nodes) gives the dense path's outputs."""
    rng = np.random.default_rng(seed)
    graph = LateralGraph.lattice(shape, diagonal=bool(seed % 2))
    layer, k = Interneurons(graph), graph.num_nodes
    phi = torch.tensor(rng.normal(size=(batch, k)))
    gate = torch.tensor(rng.random((batch, k)) * (rng.random((batch, k)) < 0.3))  # sparse, maybe empty rows
    v = torch.tensor(rng.normal(size=(batch, graph.dim)))
    control = ControlLayer(torch.tensor(rng.normal(size=(graph.num_edges, 2))))
    edges = layer.local(gate)
    assert edges.shape[0] == batch and int(edges.max()) <= graph.num_edges
    for dense, local in (
        (layer.from_potential(phi, gate), layer.from_potential(phi, gate, edges)),
        (layer.from_direction(v, gate), layer.from_direction(v, gate, edges)),
    ):
        scattered = torch.zeros(batch, graph.num_edges + 1, dtype=dense.dtype).scatter_add_(1, edges, local)
        torch.testing.assert_close(scattered[:, :-1], dense, rtol=0, atol=1e-12)  # same values, none missed
        torch.testing.assert_close(layer.readout(local, edges), layer.readout(dense), rtol=1e-12, atol=1e-12)
        torch.testing.assert_close(control(local, edges), control(dense), rtol=1e-12, atol=1e-12)


def test_readout_recovers_a_preset_direction_at_an_interior_node():
    graph = LateralGraph.image_grid(5)
    layer = Interneurons(graph)
    gate = torch.zeros(1, 25)
    gate[0, 12] = 1.0
    v = torch.tensor([[0.3, -1.7]])
    np.testing.assert_allclose(layer.readout(layer.from_direction(v, gate)).numpy(), v.numpy(), atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(st.floats(-0.65, 0.65), st.floats(-0.65, 0.65), st.floats(0, 2 * math.pi), st.floats(0.05, 3.0))
def test_prewired_direction_command_is_the_identity_in_the_interior(net, x, y, angle, speed):
    d = torch.tensor([[math.cos(angle), math.sin(angle)]]) * speed
    u = net.direction_command(torch.tensor([[x, y]]), d)
    cos = float((u * d).sum() / (u.norm() * d.norm()))
    assert cos >= 0.99
    assert float(u.norm() / d.norm()) == pytest.approx(1.0, abs=0.05)


def test_direction_command_degrades_only_at_the_border(net):
    q = torch.tensor([[0.97, 0.0]])
    outward, inward = (
        net.direction_command(q, torch.tensor([[1.0, 0.0]])),
        net.direction_command(q, torch.tensor([[-1.0, 0.0]])),
    )
    assert outward.norm() < 0.9 * inward.norm()  # fewer connections point outwards from the edge


def test_plan_command_heads_for_the_goal_in_free_space(net):
    q = interior_points(64, 1, 0.4)
    goal = q + 0.3 * unit_vectors(64, 2)
    u, plan = net.plan_command(q, goal, speed=0.7)
    cos = (u * (goal - q)).sum(1) / (u.norm(dim=1) * (goal - q).norm(dim=1))
    assert plan.statuses() == ["ok"] * 64
    assert cos.min() > 0.9 and cos.mean() > 0.98
    np.testing.assert_allclose(u.norm(dim=1).numpy(), 0.7, rtol=0.05)


def test_plan_command_goes_around_a_wall(net):
    wall = torch.zeros(1, 20, 20)
    wall[0, 2:, 10] = 1.0  # from near the top edge to the bottom: the way is round the top
    q, goal = torch.tensor([[-0.45, -0.5]]), torch.tensor([[0.45, -0.5]])
    u, plan = net.plan_command(q, goal, 1.0, wall)
    assert u[0, 1] > 0.5 * u.norm()  # heads north, towards the gap, not east into the wall


def test_displacement_command_follows_the_experienced_velocity(net):
    q = interior_points(300, 3)
    v = unit_vectors(300, 4) * 0.5
    u = net.displacement_command(q, v, dt=0.6)  # a displacement of three pixels
    cos = ((u * v).sum(1) / (u.norm(dim=1) * v.norm(dim=1))).clamp(-1, 1)
    error = torch.rad2deg(torch.acos(cos))
    # the coarse code quantises positions to about a quarter pixel: a few degrees on average
    assert error.mean() < 6.0 and error.max() < 20.0
    np.testing.assert_allclose(u.norm(dim=1).numpy(), 0.5, rtol=0.05)
    assert net.displacement_command(q[:1], torch.zeros(1, 2), dt=0.1).abs().max() == 0


def test_unreachable_plan_gives_zero_command(net):
    wall = torch.zeros(1, 20, 20)
    wall[0, :, 10] = 1.0
    u, plan = net.plan_command(torch.tensor([[-0.5, 0.0]]), torch.tensor([[0.5, 0.0]]), 1.0, wall)
    assert plan.statuses() == ["unreachable"] and u.abs().max() == 0


@pytest.mark.parametrize(
    "call, message",
    [
        (
            lambda n: n.plan(
                torch.tensor([[0.0, 0.0]]),
                torch.tensor([[0.05, 0.05]]),
                torch.ones(1, 20, 20) * (torch.arange(20) >= 10),
            ),
            "goal position .* inside an obstacle",
        ),
        (lambda n: n.plan(torch.tensor([[0.0, 1.2]]), torch.tensor([[0.5, 0.5]])), "outside the state space"),
        (lambda n: n.direction_command(torch.tensor([[0.0, 0.0]]), torch.tensor([[float("nan"), 0.0]])), "NaN"),
        (lambda n: n.direction_command(torch.zeros(2, 2), torch.zeros(3, 2)), "batch sizes differ"),
        (lambda n: n.displacement_command(torch.zeros(1, 2), torch.zeros(1, 2), dt=0.0), "dt must be positive"),
        (lambda n: n.plan(torch.zeros(1, 2), torch.ones(1, 2) * 0.5, torch.zeros(1, 5, 5)), "smaller than the retina"),
        (lambda n: n.plan(torch.zeros(2, 2), torch.ones(2, 2) * 0.5, torch.zeros(3, 20, 20)), "3 images for 2 plans"),
        (lambda n: n.plan_command(torch.zeros(1, 2), torch.ones(1, 2) * 0.5, -1.0), "non-negative"),
    ],
)
def test_bad_input_gives_a_clear_error(net, call, message):
    with pytest.raises(ValueError, match=message):
        call(net)


@settings(max_examples=80, deadline=None)
@given(
    st.lists(st.lists(st.floats(allow_nan=True, allow_infinity=True, width=64), min_size=3, max_size=3), min_size=1,
             max_size=6)
)  # fmt: skip
@example([[1.7e308, 1.7e308, 0.0]])  # finite entries whose sum overflows
def test_batch_check_refuses_exactly_the_rows_with_nan_or_inf(rows):
    """``checks.as_batch`` against a plain loop over the entries: a sum that overflows is no error,
    and the row named is the first bad one."""
    from pda import checks

    x = torch.tensor(rows, dtype=torch.float64)
    bad = [i for i, row in enumerate(rows) if not all(math.isfinite(v) for v in row)]
    if not bad:
        assert checks.as_batch("x", x, 3) is x
        return
    with pytest.raises(ValueError, match=rf"x contains NaN or infinite values \(first in row {bad[0]}:"):
        checks.as_batch("x", x, 3)
