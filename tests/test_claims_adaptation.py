"""Claim 3 (on-line adaptation): the learnt models' delta rules and the runs run after run."""

import numpy as np
import pytest
import torch

from sensorimotor.experiments.claims.adaptation import (
    AdaptationConfig,
    arm_model,
    bioreactor_model,
    bioreactor_runs,
    episode,
)
from sensorimotor.joint_space import ideal_joint_commands, joint_network, train_joint_map
from sensorimotor.learnt_models import BasisModel
from sensorimotor.plants import NOMINAL, Arm
from sensorimotor.tasks import Task

SMALL = AdaptationConfig(episodes=3, bio_hold=0.3, bio_dt=0.1, lattice=4)


def test_basis_model_learn_is_the_normalised_delta_rule():
    """One learn step against a plain numpy loop over the samples' summed updates."""
    gen = torch.Generator().manual_seed(0)
    model = BasisModel.grid([0.0, 0.0], [1.0, 1.0], 3, 2, period=0.5)
    model.weights.normal_(generator=gen)
    before = torch.rand(4, 2, generator=gen, dtype=torch.float64)
    after = before + 0.1 * torch.randn(4, 2, generator=gen, dtype=torch.float64)
    u = torch.randn(4, 2, generator=gen, dtype=torch.float64)
    centres, width, weights = model.centres.numpy(), model.width.numpy(), model.weights.numpy().copy()
    update = np.zeros_like(weights)
    for q, q1, command in zip(before.numpy(), after.numpy(), u.numpy()):
        g = np.exp(-0.5 * (((q - centres) / width) ** 2).sum(1))
        g /= g.sum()
        f = g[:, None] * np.append((q1 - q) / 0.5, 1.0)[None, :]  # (K, 3)
        error = command - np.einsum("ki,kim->m", f, weights)
        update += 0.3 * f[:, :, None] * error[None, None, :] / (f * f).sum()
    model.learn(before, after, u, 0.3)
    np.testing.assert_allclose(model.weights.numpy(), weights + update, rtol=1e-12, atol=1e-14)


def test_basis_model_from_inverse_is_exact_at_the_centres_for_an_affine_inverse():
    model = BasisModel.grid([0.0, 0.0], [1.0, 1.0], 3, 2, period=0.5)
    a = torch.tensor([[2.0, 1.0], [0.0, 3.0]], dtype=torch.float64)
    model.from_inverse(lambda q, qdot: qdot @ a.T + q.sum(1, keepdim=True))
    assert torch.allclose(model.weights[:, 2], model.centres.sum(1, keepdim=True).expand(-1, 2))
    assert torch.allclose(model.weights[:, :2], a.T.expand(9, 2, 2))


def _random_basis_model() -> tuple[BasisModel, torch.Tensor, torch.Tensor, torch.Tensor]:
    """A basis model with random weights, and float32 states, after-states and commands ``(4, 2)``."""
    gen = torch.Generator().manual_seed(1)
    model = BasisModel.grid([0.0, 0.0], [1.0, 1.0], 3, 2, period=0.5)
    model.weights.normal_(generator=gen)
    before = torch.rand(4, 2, generator=gen)
    return model, before, before + 0.1 * torch.randn(4, 2, generator=gen), torch.randn(4, 2, generator=gen)


def test_basis_model_answers_in_the_states_dtype():
    model, before, after, u = _random_basis_model()
    out = model.inverse(before, after - before)
    assert out.dtype == torch.float32 and model.weights.dtype == torch.float64
    expected = model.inverse(before.double(), (after - before).double())
    torch.testing.assert_close(out, expected.float())


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_basis_model_follows_the_states_to_the_gpu():
    """On CUDA states the model moves there, answers there in their dtype, and learns as on the CPU."""
    cpu, before, after, u = _random_basis_model()
    gpu, *_ = _random_basis_model()
    cuda = torch.device("cuda")
    g = gpu.basis(before.to(cuda))
    assert g.device.type == "cuda" and gpu.centres.device.type == gpu.width.device.type == "cuda"
    torch.testing.assert_close(g.cpu(), cpu.basis(before), rtol=1e-12, atol=1e-14)
    out = gpu.inverse(before.to(cuda), (after - before).to(cuda))
    assert out.device.type == "cuda" and out.dtype == torch.float32
    torch.testing.assert_close(out.cpu(), cpu.inverse(before, after - before))
    gpu.learn(before.to(cuda), after.to(cuda), u.to(cuda), 0.3)
    cpu.learn(before, after, u, 0.3)
    assert gpu.weights.device.type == "cuda"
    torch.testing.assert_close(gpu.weights.cpu(), cpu.weights, rtol=1e-10, atol=1e-12)
    a = torch.tensor([[2.0, 1.0], [0.0, 3.0]], dtype=torch.float64, device=cuda)
    gpu.from_inverse(lambda q, qdot: qdot @ a.T + q.sum(1, keepdim=True))
    assert torch.allclose(gpu.weights[:, :2], a.T.expand(9, 2, 2))
    planned, status, _ = gpu.planned(before.to(cuda), Task.hold([0.5, 0.5], gain=1.0))
    assert planned.device.type == status.device.type == "cuda"
    assert gpu.to("cpu").weights.device.type == "cpu"  # and back


def test_joint_map_learn_removes_its_share_of_the_error():
    """One sample: the commands remove s η of the error and the bias η, so the map's new error at
    that sample is (1 − (1 + s) η) times the old."""
    model = arm_model(AdaptationConfig(lattice=4, map_share=0.5, babbling=0), period=0.01)
    before = torch.tensor([[0.1, 0.5, 0.4, 0.0, 0.0, 0.0]], dtype=torch.float64)
    after = before + torch.tensor([[0.0, 0.0, 0.0, 0.03, -0.02, 0.01]], dtype=torch.float64)
    u = torch.tensor([[5.0, 80.0, 40.0]], dtype=torch.float64)
    theta, a = before[:, :3], (after[:, 3:] - before[:, 3:]) / 0.01
    error = u - model.torque(theta, a)
    model.learn(before, after, u, 0.2)
    torch.testing.assert_close(u - model.torque(theta, a), (1 - 1.5 * 0.2) * error, rtol=1e-9, atol=1e-9)


def test_the_arms_map_is_learnt_by_babbling_on_the_lighter_arm():
    config = AdaptationConfig(lattice=4, babbling=3000, seed=5)
    model = arm_model(config, period=0.01)
    net = joint_network(Arm(), 4)
    train_joint_map(net, Arm(NOMINAL.scaled(config.map_scale)), 3000, torch.Generator().manual_seed(5))
    torch.testing.assert_close(model.net.control.commands, net.control.commands, rtol=0, atol=0)
    preset = arm_model(AdaptationConfig(lattice=4, babbling=0), period=0.01)
    ideal = ideal_joint_commands(net, Arm(NOMINAL.scaled(config.map_scale)))
    torch.testing.assert_close(preset.net.control.commands, ideal, rtol=0, atol=0)
    with pytest.raises(ValueError, match="babbling must be an integer >= 0"):
        AdaptationConfig(babbling=-1)


def test_joint_map_learn_refuses_a_step_that_removes_more_than_twice_the_error():
    """With the bias, one sample removes (1 + s) η of its error: stable only below 2."""
    model = arm_model(AdaptationConfig(lattice=4, map_share=1.0, babbling=0), period=0.01)
    before = torch.zeros(1, 6, dtype=torch.float64)
    after = before + torch.tensor([[0.0, 0.0, 0.0, 0.03, -0.02, 0.01]], dtype=torch.float64)
    u = torch.tensor([[5.0, 80.0, 40.0]], dtype=torch.float64)
    model.learn(before, after, u, 0.99)  # removes 1.98: accepted
    with pytest.raises(ValueError, match=r"removes \(map_share \+ bias\) · rate = 2.4"):
        model.learn(before, after, u, 1.2)


def test_w_falls_run_after_run_and_nothing_changes_without_learning():
    learning = bioreactor_runs(SMALL, bioreactor_model(SMALL), rate=SMALL.bio_rate, episodes=3)
    w = [episode(r, 0.0).mean_w for r in learning]
    assert w[0] > w[1] > w[2]
    model = bioreactor_model(SMALL)
    weights = model.weights.clone()
    fixed = bioreactor_runs(SMALL, model, rate=None, episodes=2)
    assert torch.equal(model.weights, weights)
    assert torch.equal(fixed[0].q, fixed[1].q) and torch.equal(fixed[0].w, fixed[1].w)
    assert w[0] < episode(fixed[0], 0.0).mean_w  # learning within the first run already helps


def test_bad_config_is_refused():
    with pytest.raises(ValueError, match="episodes"):
        AdaptationConfig(episodes=1)
    with pytest.raises(ValueError, match="bio_rate"):
        AdaptationConfig(bio_rate=1.5)
    with pytest.raises(ValueError, match="normalised rate"):
        bioreactor_model(SMALL).learn(torch.ones(1, 2), torch.ones(1, 2), torch.ones(1, 2), 2.5)
