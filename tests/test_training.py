"""Hebbian learning of the PDA map: the rule against plain loops, training quality, the command line."""

import json
import math

import numpy as np
import pytest
import torch

from pda import DiffusionPlanner, GeometryLayer, Interneurons, LateralGraph, PDAController
from pda.checkpoint import load, read_info
from pda.control import ControlLayer
from sensorimotor.babbling import Babbling, babble
from sensorimotor.cli import main
from sensorimotor.loop import simulate
from sensorimotor.models import PDAModel
from sensorimotor.obstacle_demo import wall_and_shelf
from sensorimotor.plants import PointPlant, Rotation, make_plant
from sensorimotor.sds import SDS
from sensorimotor.tasks import Task
from sensorimotor.training import blank_network, border_mask, calibrate, train

pytestmark = pytest.mark.usefixtures("float64")  # float64 oracles


def random_batch(rng, batch, edges_total, width):
    firing = rng.random((batch, width)) * (rng.random((batch, width)) < 0.5)
    edges = np.stack([rng.choice(edges_total + 1, width, replace=False) for _ in range(batch)])  # E pads
    firing[edges == edges_total] = 0.0  # nothing fires at the padding
    return torch.tensor(firing), torch.tensor(edges), torch.tensor(rng.normal(size=(batch, 2)))


def test_running_mean_is_the_firing_weighted_mean_of_the_commands():
    rng = np.random.default_rng(0)
    e = 12
    layer = ControlLayer(torch.zeros(e, 2))
    batches = [random_batch(rng, 5, e, 6) for _ in range(4)]
    for firing, edges, u in batches:
        layer.learn(firing, u, edges)
    num, den = np.zeros((e + 1, 2)), np.zeros(e + 1)
    for firing, edges, u in batches:  # plain loop over every sample and every firing interneuron
        for b in range(firing.shape[0]):
            for s in range(firing.shape[1]):
                num[edges[b, s]] += firing[b, s].item() * u[b].numpy()
                den[edges[b, s]] += firing[b, s].item()
    fired = den[:e] > 0
    np.testing.assert_allclose(layer.commands.numpy()[fired], num[:e][fired] / den[:e][fired][:, None], atol=1e-12)
    assert bool((layer.commands[~torch.tensor(fired)] == 0).all())
    np.testing.assert_allclose(layer.weight.numpy(), den[:e], atol=1e-12)
    # one sample at a time gives the same map: the rule does not depend on the batching
    single = ControlLayer(torch.zeros(e, 2))
    for firing, edges, u in batches:
        for b in range(firing.shape[0]):
            single.learn(firing[b : b + 1], u[b : b + 1], edges[b : b + 1])
    torch.testing.assert_close(single.commands, layer.commands, rtol=0, atol=1e-12)


def test_constant_rate_rule_matches_a_plain_loop_and_dense_equals_local():
    rng = np.random.default_rng(1)
    e, eta = 10, 0.3
    start = torch.tensor(rng.normal(size=(e, 2)))
    local, dense = ControlLayer(start), ControlLayer(start)
    firing, edges, u = random_batch(rng, 3, e, 5)
    local.learn(firing, u, edges, rate=eta)
    full = torch.zeros(3, e + 1, dtype=firing.dtype).scatter_add_(1, edges, firing)[:, :e]
    dense.learn(full, u, rate=eta)
    want = start.numpy().copy()
    share = firing.numpy() / firing.numpy().sum(1, keepdims=True)  # x̂ = x / Σ x per sample
    step = np.zeros_like(want)
    for b in range(3):
        for s in range(5):
            if edges[b, s] < e:
                step[edges[b, s]] += eta * share[b, s] * (u[b].numpy() - want[edges[b, s]])
    np.testing.assert_allclose(local.commands.numpy(), want + step, atol=1e-12)
    torch.testing.assert_close(dense.commands, local.commands, rtol=0, atol=1e-12)


def test_constant_rate_steps_never_overshoot_within_a_batch():
    layer = ControlLayer(torch.zeros(3, 2))
    firing, edges = torch.ones(64, 1), torch.zeros(64, 1, dtype=torch.long)  # 64 samples fire interneuron 0
    u = torch.tensor([[0.3, -0.4]]).expand(64, 2)
    for _ in range(6):
        layer.learn(firing, u, edges, rate=0.5)  # η Σ x̂ = 32: an uncapped step would diverge
        assert float(layer.commands.norm(dim=1).max()) <= 0.5 + 1e-12
    torch.testing.assert_close(layer.commands[0], u[0])


def test_learning_refuses_eval_mode_and_bad_input():
    layer = ControlLayer(torch.zeros(4, 2))
    firing, u = torch.ones(1, 4), torch.zeros(1, 2)
    with pytest.raises(ValueError, match="u must be finite"):
        layer.learn(firing, torch.zeros(1, 3))
    with pytest.raises(ValueError, match="non-negative"):
        layer.learn(-firing, u)
    for bad in (math.inf, math.nan):  # also at the padding index E, and under the constant rate
        with pytest.raises(ValueError, match="finite and non-negative"):
            layer.learn(torch.tensor([[1.0, bad]]), u, torch.tensor([[0, 4]]))
        with pytest.raises(ValueError, match="finite and non-negative"):
            layer.learn(torch.tensor([[1.0, bad, 0.0, 0.0]]), u, rate=0.5)
    assert bool((layer.commands == 0).all() and (layer.weight == 0).all())  # nothing learnt from bad input
    with pytest.raises(ValueError, match="rate"):
        layer.learn(firing, u, rate=0.0)
    layer.eval()
    with pytest.raises(RuntimeError, match="eval mode"):
        layer.learn(firing, u)


def test_experience_firing_is_the_planners_flow_at_the_plant():
    net = PDAController.prewired()
    q, moved = torch.tensor([[-0.33, 0.21], [0.52, -0.47]]), torch.tensor([[-0.15, 0.3], [0.41, -0.6]])
    edges, firing = net.experience(q, moved)
    plan = net.planner(net.occupancy(q), net.occupancy(moved))
    dense = net.interneurons.from_potential(plan.potential, net.gate(q))  # every interneuron
    scattered = torch.zeros(2, dense.shape[1] + 1, dtype=dense.dtype).scatter_add_(1, edges, firing)[:, :-1]
    torch.testing.assert_close(scattered, dense, rtol=0, atol=1e-12)


def split_network() -> PDAController:
    """The pre-wired 12×12 network with every connection across ``x = 0`` cut: two components."""
    net = PDAController.prewired(12)
    g = net.geometry.graph
    pairs = g.edges[: g.num_edges // 2]  # each connection once
    x = g.positions[:, 0]
    graph = LateralGraph(g.positions, pairs[(x[pairs[:, 0]] < 0) == (x[pairs[:, 1]] < 0)])
    return PDAController(net.retina, GeometryLayer(net.geometry.filters, graph), DiffusionPlanner(graph),
                         Interneurons(graph), ControlLayer.blank(graph, 2))  # fmt: skip


@pytest.mark.parametrize("kind", ["prewired", "leaky", "two components"])
def test_experience_on_the_local_nodes_is_the_full_planners_firing_on_random_movements(kind):
    if kind == "two components":
        net = split_network()
    else:
        net = PDAController.prewired(12, leak=0.3 if kind == "leaky" else 0.0)
    assert net.prepare() is not None  # experience takes the local pathway
    g = torch.Generator().manual_seed(11)
    q = torch.rand(300, 2, generator=g, dtype=torch.float64) * 2 - 1
    reach = torch.tensor([0.2, 2.0, 0.0], dtype=torch.float64).repeat_interleave(100)[:, None]
    moved = (q + reach * (torch.rand(300, 2, generator=g, dtype=torch.float64) * 2 - 1)).clamp(
        -1, 1
    )  # short, long, none
    edges, firing = net.experience(q, moved)
    plan = net.planner(net.occupancy(q), net.occupancy(moved))  # the full planner on all K nodes
    expected = net.interneurons.from_potential(plan.potential, plan.source)  # (B, E)
    scattered = torch.zeros(300, expected.shape[1] + 1, dtype=firing.dtype).scatter_add_(1, edges, firing)[:, :-1]
    torch.testing.assert_close(scattered, expected, rtol=0, atol=1e-12)
    fired = (expected > 0).any(1)
    assert bool(fired[:200].float().mean() > 0.4)  # the oracle is not all zeros
    assert bool(fired[200:].any()) == (kind == "leaky")  # no movement, no flow (but down the leaky map)


def test_training_equals_a_plain_loop_over_the_samples_through_the_full_planner():
    plant, samples, batch = PointPlant(), 800, 200
    net = blank_network(12, torch.float64)
    train(net, plant, samples, torch.Generator().manual_seed(2), batch=batch)
    oracle = blank_network(12, torch.float64)
    commands, mass = np.zeros((oracle.control.commands.shape[0], 2)), np.zeros(oracle.control.commands.shape[0])
    for q, u, moved in babble(plant, samples, torch.Generator().manual_seed(2), batch, dtype=torch.float64):
        for b in range(len(q)):  # one sample at a time: its firing on every interneuron, then the running mean
            plan = oracle.planner(oracle.occupancy(q[b : b + 1]), oracle.occupancy(moved[b : b + 1]))
            x = oracle.interneurons.from_potential(plan.potential, plan.source)[0].numpy()
            for e in np.flatnonzero(x):
                mass[e] += x[e]
                commands[e] += x[e] * (u[b].numpy() - commands[e]) / mass[e]
    np.testing.assert_allclose(net.control.weight.numpy(), mass, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(net.control.commands.numpy(), commands, rtol=1e-9, atol=1e-11)
    assert float((mass > 0).mean()) > 0.5


def test_babbling_is_seeded_inside_the_state_space_and_exact_in_count():
    plant = PointPlant()

    def draw(seed, how=None):
        return [torch.cat(x) for x in zip(*babble(plant, 5000, torch.Generator().manual_seed(seed), 1024, how))]

    (q, u, moved), (q2, _, _), (q3, _, _) = draw(3), draw(3), draw(4)
    assert len(q) == 5000 and torch.equal(q, q2) and not torch.equal(q, q3)
    assert bool(plant.contains(q).all() and plant.contains(moved).all()) and float(u.abs().max()) <= 1.0
    torch.testing.assert_close(moved, q + 0.2 * u)  # q̇ = u held for 0.2 s
    walk = draw(3, Babbling(walk=True))
    assert len(walk[0]) == 5000
    first_end, second = walk[2][:1000], walk[0][1024:2000]  # a random walk: batch 2 starts where batch 1 ended
    continued = (second[:, None, :] == first_end[None, :, :]).all(-1).any(1)
    assert float(continued.double().mean()) > 0.8


def test_training_from_scratch_learns_the_inverse_and_repeats_bit_for_bit(trained_map, tmp_path):
    path, report = trained_map
    q = report["quality"]
    assert report["samples"] == 200_000 and q["untrained"] == 0
    assert q["interior"]["cos_mean"] >= 0.99  # the bar
    net = load(path)
    # recomputed by hand from the checkpoint: for q̇ = u the ideal command of a → b points along ê_ab
    g, r = net.geometry.graph, net.retina
    c, e = net.control.commands.double(), g.directions().double()
    tail = g.positions[g.source]
    interior = (tail.abs().amax(1) < r.high - 2 * r.spacing).numpy()
    cos = ((c * e).sum(1) / c.norm(dim=1)).numpy()
    assert cos[interior].mean() == pytest.approx(q["interior"]["cos_mean"], abs=1e-9) and cos[interior].mean() >= 0.99
    again = tmp_path / "again.pt"
    assert main(["train", "--samples", "200000", "--seed", "0", "--out", str(again), "--no-progress"]) == 0
    a, b = (torch.load(p, weights_only=True)["tensors"] for p in (path, again))
    assert all(torch.equal(a[k], b[k]) for k in a)  # the same seed gives the same map, bit for bit
    curve = [p["cos_mean"] for p in report["curve"]]
    assert curve[-1] > curve[0] and len(curve) > 10


def test_learning_on_the_rotated_plant_gives_rotated_commands():
    net = blank_network()
    train(net, make_plant("point-rotated"), 100_000, torch.Generator().manual_seed(5))
    c, e = net.control.commands.double(), net.geometry.graph.directions().double()
    angle = torch.rad2deg(torch.atan2(e[:, 0] * c[:, 1] - e[:, 1] * c[:, 0], (e * c).sum(1)))
    inner = ~border_mask(net)
    assert float(angle[inner].mean()) == pytest.approx(-45.0, abs=5.0)  # F(π/4)⁻¹ = F(−π/4)
    assert float(angle[inner].std()) < 5.0


def test_a_map_trained_in_free_space_goes_around_obstacles_it_never_saw(trained_map, tmp_path):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--checkpoint", str(trained_map[0]), "--no-progress"]) == 0
    summary = json.loads((out / "plan.json").read_text())
    assert summary["steering"]["outcome"] == "reached goal"  # the obstacles enter only through the planner
    net = load(trained_map[0]).double()
    task = Task.reach([0.6, 0.6], speed=1.0, obstacles=wall_and_shelf(20)[0], clearance=1)
    run = simulate(PointPlant(), SDS(PDAModel(net), 0.0), task, torch.tensor([[-0.6, 0.6]]), duration=20.0)
    assert run.status == ["reached goal"] and float(run.q[:, 0, 1].min()) < -0.3  # round the wall's foot


def test_learning_while_controlling_absorbs_the_compensation():
    """SDS with on-line learning associates the total control with the movement: the map learns
    the perturbation, and the compensation ``w`` it still needs shrinks run after run."""
    plant, task, q0 = PointPlant(Rotation(math.pi / 4)), Task.track([0.5, 0.0]), torch.tensor([[-0.85, -0.1]])
    net = PDAController.prewired().double()

    def settled_w(learning_rate):
        run = simulate(plant, SDS(PDAModel(net), 4.0, learning_rate=learning_rate), task, q0, duration=6.0)[0]
        inside = (run.q[:, 0].abs().amax(1) <= 0.6) & (run.t > 0.75)
        return float(run.w[inside, 0].norm(dim=1).mean())

    ideal = 0.5 * math.hypot(math.cos(math.pi / 4) - 1, math.sin(math.pi / 4))  # ‖(F⁻¹ − E) v‖
    before = settled_w(None)
    assert before == pytest.approx(ideal, rel=0.15)
    for _ in range(3):
        settled_w(0.5)
    assert settled_w(None) < 0.5 * before  # the feedforward map now does most of the work


@pytest.mark.parametrize("calibrated", [False, True])
def test_resume_continues_the_stored_map_and_random_stream(calibrated, tmp_path):
    first, second = tmp_path / "a.pt", tmp_path / "b.pt"
    extra = [] if calibrated else ["--no-calibrate"]
    assert main(["train", "--samples", "30000", "--out", str(first), "--no-progress", *extra]) == 0
    assert main(["train", "--samples", "30000", "--resume", str(first), "--out", str(second), "--no-progress",
                 *extra]) == 0  # fmt: skip
    info, _ = read_info(second)
    assert info["samples_total"] == 60_000 and info["plant"] == "point" and info["seed"] == 0
    # the same continuation by hand, through the library: the stored map (without its gain) and stream
    net, (before, state) = load(first), read_info(first)
    if calibrated:
        net.control.commands.div_(before["gain_calibration"])
    generator = torch.Generator()
    generator.set_state(state)
    train(net, PointPlant(), 30_000, generator)
    if calibrated:
        calibrate(net, PointPlant(), generator)
    assert torch.equal(net.control.commands, load(second).control.commands)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--samples", "0"], "must lie in [1, "),
        (["--samples", "-5"], "must lie in [1, "),
        (["--plant", "pendulum"], "invalid choice: 'pendulum'"),
        (["--resume", "{garbage}"], "not a readable PDA checkpoint"),
        (["--resume", "{missing}"], "no checkpoint at"),
        (["--resume", "{small}", "--grid", "20"], "for grid 8, not 20"),
        (["--resume", "{small}", "--plant", "point-rotated"], "for plant 'point', not 'point-rotated'"),
        (["--resume", "{small}", "--seed", "3"], "--seed cannot be given with --resume"),
        (["--grid", "4"], "must lie in [8, 200]"),
        (["--seed", "99999999999999999999"], "must lie in [0, 9,223,372,036,854,775,807]"),
        (["--json", "{folder}"], "is a folder, not a file to write"),
        (["--duration", "1e6"], "stayed inside the state space"),
    ],
)
def test_bad_training_input_is_one_clear_line_and_writes_nothing(argv, message, tmp_path, capsys):
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"\x00not a checkpoint")
    small = tmp_path / "small.pt"
    assert main(["train", "--samples", "2000", "--grid", "8", "--out", str(small), "--no-progress"]) == 0
    capsys.readouterr()
    names = {"garbage": garbage, "missing": tmp_path / "missing.pt", "small": small, "folder": tmp_path}
    argv = [a.format(**names) for a in argv]
    out = tmp_path / "out.pt"
    samples = [] if "--samples" in argv else ["--samples", "1000"]
    assert main(["train", *argv, *samples, "--out", str(out), "--plot", str(tmp_path / "plots"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err  # one line
    assert not out.exists() and not (tmp_path / "plots").exists()
