"""The least-squares command fit: batched statistics against a plain loop, solutions against numpy,
the exact answer for a constant inertia, and the bias of the running mean it removes."""

import math

import numpy as np
import pytest
import torch

from pda import PDAController
from pda.control import ControlLayer
from pda.least_squares import CommandFit
from sensorimotor.plants.base import Plant


def samples(net, n, seed):
    g = torch.Generator().manual_seed(seed)
    theta = (torch.rand(n, 3, generator=g, dtype=torch.float64) * 2 - 1) * 0.9
    direction = torch.randn(n, 3, generator=g, dtype=torch.float64)
    u = torch.randn(n, 3, generator=g, dtype=torch.float64)
    nodes = net.support_nodes(theta)
    return nodes, net.gate(theta).gather(1, nodes), direction, u


def test_statistics_equal_a_plain_loop_over_samples_and_nodes():
    net = PDAController.prewired(6, dim=3, dtype=torch.float64)
    fit = CommandFit(net.geometry.graph, 3)
    nodes, gate, direction, u = samples(net, 40, 0)
    fit.learn(nodes, gate, direction, u)
    d = fit.directions.numpy()
    gram, cross = np.zeros(fit.gram.shape), np.zeros(fit.cross.shape)
    for s in range(40):
        r = np.maximum(d @ direction[s].numpy(), 0)  # the tuning of every direction
        for node, g in zip(nodes[s].tolist(), gate[s].tolist()):
            gram[node] += g * np.outer(r, r)
            cross[node] += g * np.outer(r, u[s].numpy())
    np.testing.assert_allclose(fit.gram.numpy(), gram, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(fit.cross.numpy(), cross, rtol=1e-12, atol=1e-14)


def test_commands_are_each_nodes_minimum_norm_least_squares_solution():
    net = PDAController.prewired(5, dim=3, dtype=torch.float64)
    fit = CommandFit(net.geometry.graph, 3)
    for seed in range(3):
        fit.learn(*samples(net, 300, seed))
    commands = fit.commands(ridge=0.0).numpy()
    e = net.geometry.graph.num_edges
    for node in (0, 31, 62, 124):  # a corner, an edge, an inner node
        slots = fit.slots[node].numpy()
        present = slots < e
        gram = fit.gram[node].numpy()[np.ix_(present, present)]
        cross = fit.cross[node].numpy()[present]
        expected = np.linalg.lstsq(gram, cross, rcond=1e-10)[0]
        np.testing.assert_allclose(commands[slots[present]], expected, rtol=1e-7, atol=1e-9)


class ConstantInertia(Plant):
    """``u = M θ̈`` with a constant, strongly anisotropic ``M`` (condition number about 250)."""

    state_dim, control_dim, actuated, params = 6, 3, slice(3, 6), None

    def __init__(self):
        a = torch.tensor([[3.0, 1.0, 0.0], [1.0, 2.0, 0.5], [0.0, 0.5, 0.2]], dtype=torch.float64)
        self.M = a @ a.T + 0.05 * torch.eye(3, dtype=torch.float64)
        self.low = torch.tensor([-math.pi] * 3 + [-50.0] * 3)
        self.high = -self.low

    def dynamics(self, t, q, u, params=None):
        return torch.cat([q[:, 3:], torch.linalg.solve(self.M.to(u), u.T).T], 1)

    def inverse(self, q, qdot, params=None):
        return qdot[:, 3:] @ self.M.T.to(q)


def test_constant_inertia_gives_exactly_M_e_times_3_over_13():
    """Analytic: with c_e = κ M ê_e, Φ(θ, a) = κ M Σ_e [⟨a, ê⟩]₊ ê = κ (13/3) M a on the 26-neighbour
    lattice, so the exact fit of u = M a is κ = 3/13 at every node with all its neighbours."""
    from sensorimotor.joint_space import ideal_joint_commands, joint_network, train_joint_map
    from sensorimotor.training import border_mask, cosines

    plant = ConstantInertia()
    net = joint_network(plant, 8)
    train_joint_map(net, plant, 20_000, torch.Generator().manual_seed(0), ridge=0.0)
    ideal, inner = ideal_joint_commands(net, plant), ~border_mask(net)
    c = net.control.commands
    torch.testing.assert_close(cosines(c, ideal)[inner], torch.ones(int(inner.sum()), dtype=torch.float64))
    gain = (c * ideal).sum(1)[inner] / (ideal * ideal).sum(1)[inner]
    torch.testing.assert_close(gain, torch.full_like(gain, 3 / 13), rtol=1e-8, atol=0)


def test_the_running_mean_is_biased_where_the_fit_is_not():
    """The reason for the fit: the running mean of the same experience stays far from M ê."""
    from sensorimotor.joint_space import babble_pairs, ideal_joint_commands, joint_network
    from sensorimotor.training import border_mask, cosines

    plant = ConstantInertia()
    net = joint_network(plant, 8)
    ideal, inner = ideal_joint_commands(net, plant), ~border_mask(net)
    mean = ControlLayer.blank(net.geometry.graph, 3).to(torch.float64)
    for theta, du, da in babble_pairs(plant, 20_000, torch.Generator().manual_seed(0)):
        edges = net.local(theta)
        mean.learn(net.interneurons.from_direction(da, net.gate(theta), edges), du, edges)
    assert float(cosines(mean.commands, ideal)[inner].mean()) < 0.9


def test_bad_input_is_refused():
    net = PDAController.prewired(4, dim=3, dtype=torch.float64)
    fit = CommandFit(net.geometry.graph, 3)
    nodes, gate, direction, u = samples(net, 4, 0)
    with pytest.raises(ValueError, match="NaN"):
        fit.learn(nodes, gate, direction, u * float("nan"))
    with pytest.raises(ValueError, match="need nodes and gate"):
        fit.learn(nodes, gate, direction[:, :2], u)
    with pytest.raises(ValueError, match="ridge"):
        fit.commands(ridge=-1.0)
    fit.eval()
    with pytest.raises(RuntimeError, match="eval mode"):
        fit.learn(nodes, gate, direction, u)
    with pytest.raises(ValueError, match="distinct directions"):
        CommandFit(PDAController.prewired(8).geometry.graph, 2, max_directions=4)
