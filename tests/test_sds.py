"""SDS: the sampled-time update against a plain loop, Proposition 2 limits, leak, bound, errors."""

import math

import numpy as np
import pytest
import torch

from pda import PDAController, Status
from sensorimotor.loop import simulate
from sensorimotor.models import AnalyticModel, PDAModel
from sensorimotor.plants import Additive, PointPlant, Rotation
from sensorimotor.sds import SDS
from sensorimotor.tasks import Task

pytestmark = pytest.mark.usefixtures("float64")  # float64 oracles

V = [0.5, 0.0]
B = np.array([0.1, 0.3])


def plain_loop(gain, leak, bound, steps, period, q0):
    """SDS on q̇ = u + b with the exact model Φ(q, v) = v, written out step by step."""
    q, w, prev, qs, ws = np.array(q0, float), np.zeros(2), None, [], []
    v = np.array(V)
    for _ in range(steps):
        if prev is not None:
            q_prev, planned = prev
            w = w + period * (gain * (planned - (q - q_prev) / period) - leak * w)
            if bound is not None and np.linalg.norm(w) > bound:
                w = w * bound / np.linalg.norm(w)
        qs.append(q.copy())
        ws.append(w.copy())
        prev = (q.copy(), v)
        q = q + period * (v + w + B)  # exact: constant velocity over the period
    return np.array(qs), np.array(ws)


@pytest.mark.parametrize(("gain", "leak", "bound"), [(3.0, 0.0, None), (5.0, 1.5, None), (4.0, 0.0, 0.2)])
def test_sampled_sds_matches_a_plain_loop(gain, leak, bound):
    q0, period, steps = [-0.9, -0.5], 0.05, 30
    run = simulate(
        PointPlant(Additive(B)),
        SDS(AnalyticModel(PointPlant()), gain, leak=leak, bound=bound),
        Task.track(V),
        torch.tensor([q0]),
        duration=period * (steps - 1),
        period=period,
    )
    qs, ws = plain_loop(gain, leak, bound, steps, period, q0)
    np.testing.assert_allclose(run.q[:, 0].numpy(), qs, atol=1e-12)
    np.testing.assert_allclose(run.w[:, 0].numpy(), ws, atol=1e-12)


def settle(plant, gain, steps=400, period=0.01, **options):
    """The compensation ``w`` after ``steps`` periods on a constant field, exact model."""
    model = AnalyticModel(PointPlant())
    controller = SDS(model, gain, **options)
    task, q = Task.track(V), torch.tensor([[-0.95, -0.2]])
    state = controller.start(1)
    for _ in range(steps):  # the exact model holds anywhere: the plant may leave the box here
        out = controller(q, period, task, state)
        q, state = plant.step(0.0, q, out.u, period), out.state
    return out.w[0].numpy()


def test_proposition_2_limits_with_the_exact_model():
    np.testing.assert_allclose(settle(PointPlant(Additive(B)), 6.0), -B, atol=1e-6)
    alpha = math.pi / 3
    rot = np.array([[math.cos(alpha), -math.sin(alpha)], [math.sin(alpha), math.cos(alpha)]])
    ideal = (np.linalg.inv(rot) - np.eye(2)) @ np.array(V)  # (F(α)⁻¹ − E) v
    np.testing.assert_allclose(settle(PointPlant(Rotation(alpha)), 10.0), ideal, atol=1e-6)


def test_leak_and_bound_change_the_limit_as_predicted():
    gain, leak = 4.0, 2.0
    # ẇ = λ(v − q̇) − σw = −(λ + σ) w − λ b  →  w* = −λ b / (λ + σ)
    np.testing.assert_allclose(settle(PointPlant(Additive(B)), gain, leak=leak), -gain * B / (gain + leak), atol=1e-6)
    bounded = settle(PointPlant(Additive(B)), gain, bound=0.2)
    np.testing.assert_allclose(bounded, -B / np.linalg.norm(B) * 0.2, atol=1e-6)


def test_zero_gain_is_the_feedforward_controller():
    net = PDAController.prewired()
    controller = SDS(PDAModel(net), 0.0)
    task = Task.track(V)
    q, state = torch.tensor([[0.13, -0.27]]), None
    for _ in range(3):
        out = controller(q, 0.02, task, state)
        state = out.state
        assert torch.equal(out.u, net.direction_command(q, torch.tensor([V])))  # Φ(q, v(q)) at the sensed q
        q = q + 0.02 * (out.u + torch.tensor(B))
    assert not controller.feedback and bool((out.w == 0).all())


def test_bad_settings_are_refused():
    model = AnalyticModel(PointPlant())
    with pytest.raises(ValueError, match="gain"):
        SDS(model, -1.0)
    with pytest.raises(ValueError, match="leak"):
        SDS(model, 1.0, leak=-0.1)
    with pytest.raises(ValueError, match="bound"):
        SDS(model, 1.0, bound=0.0)
    with pytest.raises(ValueError, match="2 gains were given for a batch of 3"):
        SDS(model, torch.tensor([1.0, 2.0]))(torch.zeros(3, 2), 0.1, Task.track(V))
    with pytest.raises(ValueError, match="period"):
        SDS(model, 1.0)(torch.zeros(1, 2), 0.0, Task.track(V))
    with pytest.raises(ValueError, match="unstable"):
        SDS(model, 50.0)(torch.zeros(1, 2), 0.05, Task.track(V))


def test_a_batch_the_integrator_was_not_made_for_is_refused():
    """Issue 13, bug 3: SDS silently reset w when the batch size changed; now its state says so."""
    sds = SDS(AnalyticModel(PointPlant()), gain=1.0)
    task = Task.track([1.0, 0.0])
    first = sds(torch.zeros(3, 2), 0.1, task, sds.start(3))
    second = sds(torch.full((3, 2), 0.1), 0.1, task, first.state)
    assert bool((second.w != 0).any())
    with pytest.raises(ValueError, match="made for 3 plants; got a batch of shape \\(2, 2\\): start\\(batch\\)"):
        sds(torch.zeros(2, 2), 0.1, task, second.state)
    assert sds(torch.zeros(2, 2), 0.1, task, sds.start(2)).u.shape == (2, 2)


def test_the_state_is_explicit_and_the_controller_keeps_none():
    """The same state gives the same step twice; the returned state is a new value, the old one unchanged."""
    sds = SDS(AnalyticModel(PointPlant(Additive(B))), gain=3.0)
    task, q = Task.track(V), torch.tensor([[0.1, 0.2], [-0.3, 0.4]])
    state = sds(q, 0.05, task, sds.start(2)).state
    moved = q + 0.05 * torch.tensor([[0.4, 0.2], [0.1, -0.3]])
    a, b = sds(moved, 0.05, task, state), sds(moved, 0.05, task, state)
    assert torch.equal(a.u, b.u) and torch.equal(a.w, b.w) and state.previous is not None
    assert torch.equal(state.w, torch.zeros(2, 2)) and not torch.equal(a.state.w, state.w)
    # w₁ = T λ (v − (q₁ − q₀)/T) for the exact model Φ(q, v) = v
    expected = 0.05 * 3.0 * (torch.tensor([V]) - (moved - q) / 0.05)
    torch.testing.assert_close(a.w, expected)
    assert not hasattr(sds, "w") and vars(sds).keys() == vars(SDS(sds.model, gain=3.0)).keys()


class _OneUseAtATime:
    """The PDA model without ``both_uses``: SDS calls ``planned`` and ``experienced`` one after the other."""

    def __init__(self, model: PDAModel):
        self.start, self.planned, self.experienced = model.start, model.planned, model.experienced


@pytest.mark.parametrize("obstacle", [False, True])
def test_both_uses_at_once_run_as_one_use_at_a_time(obstacle):
    """SDS asks a model with ``both_uses`` for a control step's two uses at once: the same run to
    rounding as the two uses one after the other, with an obstacle (the experienced rows on the open
    space's inverse) and without."""
    net = PDAController.prewired(12)
    image = torch.zeros(1, 12, 12)
    if obstacle:
        image[0, 2:6, 6] = 1
    task = Task.reach([0.7, 0.6], speed=0.5, tolerance=0.05, obstacles=image if obstacle else None, clearance=1)
    plant, q0 = PointPlant(Rotation(0.6)), torch.tensor([[-0.7, -0.5], [-0.6, 0.7]])
    model, calls = PDAModel(net), []
    both = model.both_uses
    model.both_uses = lambda *a: calls.append(1) or both(*a)  # type: ignore[method-assign]
    run = simulate(plant, SDS(model, 3.0), task, q0, duration=8.0, substeps=2)
    alone = simulate(plant, SDS(_OneUseAtATime(PDAModel(net)), 3.0), task, q0, duration=8.0, substeps=2)
    assert len(calls) == len(run.t) - 2 > 50  # every step after the first but the last, which has no plant running
    assert run.status == alone.status == [Status.REACHED] * 2
    torch.testing.assert_close(run.q, alone.q, atol=1e-9, rtol=0)
    torch.testing.assert_close(run.w, alone.w, atol=1e-7, rtol=0)
