"""The local pathway (``pda.local``) against the full pathway: whole maps, all ``E`` interneurons."""

import numpy as np
import pytest
import torch
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from pda import ControlLayer, DiffusionPlanner, GeometryLayer, LateralGraph, PDAController, Status, default_dtype

pytestmark = pytest.mark.usefixtures("float64")


def full_command(net: PDAController, plant, goal, speed, obstacles=None, clearance=0, planner=None):
    """The oracle: the whole map ``φ`` and the firing of every interneuron, read out and scaled."""
    plan = net.plan(plant, goal, obstacles, clearance=clearance, planner=planner)
    gate = net.gate(plant)
    firing = net.interneurons.from_potential(plan.potential, gate)  # (B, E): no local indices
    encoded = net.interneurons.readout(firing).norm(dim=1, keepdim=True)
    scale = torch.where(encoded > 0, speed / encoded.clamp_min(1e-300), 0.0)
    return net.control(firing * scale), plan.status


def random_positions(g: torch.Generator, n: int, dim: int = 2) -> torch.Tensor:
    return torch.rand(n, dim, generator=g, dtype=torch.float64) * 2 - 1


@pytest.fixture(scope="module")
def net():
    with default_dtype(torch.float64):
        return PDAController.prewired(12)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), leak=st.sampled_from([0.0, 0.05]))
def test_steer_matches_the_full_pathway_around_random_walls(net, seed, leak):
    g = torch.Generator().manual_seed(seed)
    image = torch.zeros(1, 12, 12, dtype=torch.float64)
    for _ in range(3):  # a few walls, some cutting the space in two
        r, c = torch.randint(0, 12, (2,), generator=g).tolist()
        if bool(torch.rand(1, generator=g) < 0.5):
            image[0, r, max(0, c - 4) : c + 4] = 1
        else:
            image[0, max(0, r - 4) : r + 4, c] = 1
    planner = DiffusionPlanner(net.geometry.graph, leak=leak)
    local = PDAController(net.retina, net.geometry, planner, net.interneurons, net.control)
    solid = local.blocked(image)[0]
    free = local.geometry.graph.positions[~solid]
    pick = torch.randint(len(free), (2, 16), generator=g)
    jitter = (torch.rand(2, 16, 2, generator=g, dtype=torch.float64) - 0.5) * 0.1
    plant, goal = (free[pick] + jitter).clamp(-1, 1)
    keep = ~solid[local.geometry.graph.nearest_node(plant)] & ~solid[local.geometry.graph.nearest_node(goal)]
    plant, goal = plant[keep], goal[keep]
    if len(plant) == 0:
        return
    speed = torch.rand(len(plant), 1, generator=g, dtype=torch.float64) + 0.1
    expected, expected_status = full_command(local, plant, goal, speed, image)
    for b in range(len(plant)):  # one prepared goal each
        prepared = local.prepare(goal[b], image)
        u, status = local.steer(plant[b : b + 1], speed[b : b + 1], prepared)
        torch.testing.assert_close(u[0], expected[b], atol=1e-12, rtol=1e-9)
        assert int(status) == int(expected_status[b])


def test_unreachable_goal_gives_no_command_and_its_status(net):
    image = torch.zeros(1, 12, 12, dtype=torch.float64)
    image[0, :, 6] = 1  # a wall from top to bottom
    prepared = net.prepare(torch.tensor([0.8, 0.0]), image)
    u, status = net.steer(torch.tensor([[-0.8, 0.0]]), torch.ones(1, 1), prepared)
    assert Status.decode(status) == [Status.UNREACHABLE] and bool((u == 0).all())


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_displacement_and_direction_commands_match_the_full_pathway(net, seed):
    g = torch.Generator().manual_seed(seed)
    plant = random_positions(g, 32)
    velocity = torch.randn(32, 2, generator=g, dtype=torch.float64)
    goal = (plant + velocity * 0.1).clamp(-1, 1)
    expected, _ = full_command(net, plant, goal, velocity.norm(dim=1, keepdim=True))
    torch.testing.assert_close(net.displacement_command(plant, velocity, 0.1), expected, atol=1e-12, rtol=1e-9)
    oracle = net.control(net.interneurons.from_direction(velocity, net.gate(plant)))  # all E interneurons
    torch.testing.assert_close(net.direction_command(plant, velocity), oracle, atol=1e-12, rtol=1e-9)


@pytest.fixture(scope="module")
def statuses():
    """The planner statuses :func:`test_control_step_is_steer_and_the_experienced_use_of_the_full_pathway` saw."""
    seen: set = set()
    yield seen
    assert seen == {Status.OK, Status.UNREACHABLE}, seen  # goals reached and goals beyond the wall


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), wall=st.booleans(), batch=st.sampled_from([1, 7]))
def test_control_step_is_steer_and_the_experienced_use_of_the_full_pathway(net, statuses, seed, wall, batch):
    """Both uses of a control step against the whole map, in one batch: the steering around a wall, the
    experienced use in the open space with its goal at the sensed plant."""
    import pda.local

    g = torch.Generator().manual_seed(seed)
    image = torch.zeros(1, 12, 12, dtype=torch.float64)
    if wall:
        image[0, :, 8] = 1  # a wall from top to bottom: the goal is beyond it for some plants
    plant = random_positions(g, batch) * 0.5 + 0.3
    plant = plant[~net.blocked(image)[0][net.geometry.graph.nearest_node(plant)]]
    assume(len(plant) > 0)
    batch = len(plant)
    before = (plant + 0.05 * torch.randn(batch, 2, generator=g, dtype=torch.float64)).clamp(-1, 1)
    goal, dt = torch.tensor([-0.7, 0.8], dtype=torch.float64), 0.05
    speed = torch.rand(batch, 1, generator=g, dtype=torch.float64) + 0.1
    prepared = net.prepare(goal, image)
    calls = []
    fused = pda.local.LocalPathway.control_step
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(pda.local.LocalPathway, "control_step", lambda *a: calls.append(1) or fused(*a))
        u, status, felt = net.control_step(plant, speed, prepared, before, dt)
    assert len(calls) == 1
    expected, expected_status = full_command(net, plant, goal.expand(batch, 2), speed, image)
    torch.testing.assert_close(u, expected, atol=1e-12, rtol=1e-9)
    assert torch.equal(status, expected_status)
    statuses.update(Status.decode(status))
    experienced, _ = full_command(net, before, plant, (plant - before).norm(dim=1, keepdim=True) / dt)
    torch.testing.assert_close(felt, experienced, atol=1e-9, rtol=1e-7)  # the two calls' goal: before + q̇ Δt


def test_control_step_on_a_graph_in_pieces_is_the_two_calls():
    """A graph cut in two halves with obstacles: the open space is not one component, so the two uses
    are the two calls (the experienced use on the open space's components), which the whole map gives."""
    import pda.local

    with default_dtype(torch.float64):
        whole = PDAController.prewired(12)
        graph = whole.geometry.graph
        x = graph.positions[:, 0]
        pairs = graph.edges[: len(graph.edges) // 2]
        pairs = pairs[(x[pairs[:, 0]] < 0) == (x[pairs[:, 1]] < 0)]  # no connection across x = 0
        split = LateralGraph(graph.positions, pairs)
        net = PDAController.from_geometry(whole.retina, GeometryLayer(whole.geometry.filters, split))
        net.control.commands.copy_(torch.randn(net.control.commands.shape, generator=torch.Generator().manual_seed(0)))
    image = torch.zeros(1, 12, 12, dtype=torch.float64)
    image[0, 10:, 10:] = 1  # bottom right
    plant = torch.tensor([[-0.5, 0.3], [0.4, 0.2]], dtype=torch.float64)
    before = torch.tensor([[-0.45, 0.25], [-0.1, 0.1]], dtype=torch.float64)  # the second moved across the cut
    goal, speed, dt = torch.tensor([-0.6, -0.6], dtype=torch.float64), torch.ones(2, 1, dtype=torch.float64), 0.05
    calls = []
    fused = pda.local.LocalPathway.control_step
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(pda.local.LocalPathway, "control_step", lambda *a: calls.append(1) or fused(*a))
        u, status, felt = net.control_step(plant, speed, net.prepare(goal, image), before, dt)
        assert not calls
        net.control_step(plant, speed, net.prepare(goal), before, dt)  # nothing blocked: one batch again
        assert calls
    expected, expected_status = full_command(net, plant, goal.expand(2, 2), speed, image)
    torch.testing.assert_close(u, expected, atol=1e-12, rtol=1e-9)
    assert Status.decode(status) == [Status.OK, Status.UNREACHABLE] and torch.equal(status, expected_status)
    experienced, _ = full_command(net, before, plant, (plant - before).norm(dim=1, keepdim=True) / dt)
    torch.testing.assert_close(felt, experienced, atol=1e-9, rtol=1e-7)
    assert bool((felt[1] == 0).all()) and bool((felt[0] != 0).any())  # across the cut nothing fires


def test_control_step_refuses_bad_input(net):
    prepared, plant = net.prepare(torch.tensor([0.9, 0.9])), torch.tensor([[0.1, 0.2]])
    with pytest.raises(ValueError, match="needs a goal"):
        net.control_step(plant, torch.ones(1, 1), net.prepare(), plant, 0.1)
    with pytest.raises(ValueError, match="previous plant position .* outside the state space"):
        net.control_step(plant, torch.ones(1, 1), prepared, torch.tensor([[1.5, 0.0]]), 0.1)
    with pytest.raises(ValueError, match="differ in shape"):
        net.control_step(plant, torch.ones(1, 1), prepared, torch.zeros(2, 2), 0.1)
    with pytest.raises(ValueError, match="dt must be positive"):
        net.control_step(plant, torch.ones(1, 1), prepared, plant, 0.0)
    two = torch.tensor([[0.1, 0.2], [-0.3, 0.4]])
    with pytest.raises(ValueError, match=r"speed must be \(2, 1\) or \(1, 1\)"):
        net.control_step(two, torch.ones(3, 1), prepared, two, 0.1)
    one_for_all = net.control_step(two, torch.full((1, 1), 0.7), prepared, two + 0.01, 0.1)
    for a, b in zip(one_for_all, net.control_step(two, torch.full((2, 1), 0.7), prepared, two + 0.01, 0.1)):
        assert torch.equal(a, b)


def test_sparse_filters_and_three_dimensions_match_the_full_pathway():
    g = torch.Generator().manual_seed(3)
    with default_dtype(torch.float64):
        dense = PDAController.prewired(10)
        geometry = GeometryLayer(dense.geometry.filters.to_sparse(), dense.geometry.graph)
        sparse = PDAController(dense.retina, geometry, dense.planner, dense.interneurons, dense.control)
        cube = PDAController.prewired(5, dim=3)
    for net, dim in ((sparse, 2), (cube, 3)):
        plant, velocity = random_positions(g, 20, dim), torch.randn(20, dim, generator=g, dtype=torch.float64)
        oracle = net.control(net.interneurons.from_direction(velocity, net.gate(plant)))
        torch.testing.assert_close(net.direction_command(plant, velocity), oracle, atol=1e-12, rtol=1e-9)
        goal = (plant + 0.2 * velocity).clamp(-1, 1)
        u, _ = net.steer(plant, torch.ones(20, 1, dtype=torch.float64), net.prepare(goal[0]))
        expected0, _ = full_command(net, plant, goal[:1].expand(20, dim), torch.ones(20, 1, dtype=torch.float64))
        torch.testing.assert_close(u, expected0, atol=1e-12, rtol=1e-9)


def test_tables_follow_learnt_filters_and_commands(net):
    with default_dtype(torch.float64):
        copy = PDAController.prewired(12)
    plant, v = torch.tensor([[0.1, -0.3]]), torch.tensor([[1.0, 0.5]])
    before = copy.direction_command(plant, v)
    copy.control.commands.mul_(2)  # commands are read at every call
    torch.testing.assert_close(copy.direction_command(plant, v), 2 * before)
    copy.control = ControlLayer(copy.control.commands * 3)  # a new layer (training replaces it) is read too
    torch.testing.assert_close(copy.direction_command(plant, v), 6 * before)
    copy.geometry.filters.mul_(torch.rand(copy.geometry.filters.shape, generator=torch.Generator().manual_seed(0)))
    oracle = copy.control(copy.interneurons.from_direction(v, copy.gate(plant)))  # new filters: new tables
    torch.testing.assert_close(copy.direction_command(plant, v), oracle, atol=1e-12, rtol=1e-9)


def test_prepare_and_steer_refuse_bad_input(net):
    image = torch.zeros(1, 12, 12, dtype=torch.float64)
    image[0, 4:8, 4:8] = 1
    with pytest.raises(ValueError, match="goal position .* inside an obstacle"):
        net.prepare(torch.tensor([0.0, 0.0]), image)
    with pytest.raises(ValueError, match="outside the state space"):
        net.prepare(torch.tensor([1.5, 0.0]))
    with pytest.raises(ValueError, match="one obstacle image"):
        net.prepare(torch.tensor([0.5, 0.5]), image[0])
    prepared = net.prepare(torch.tensor([0.9, 0.9]), image)
    with pytest.raises(ValueError, match="plant position .* inside an obstacle"):
        net.steer(torch.tensor([[0.0, 0.0]]), torch.ones(1, 1), prepared)
    with pytest.raises(ValueError, match="NaN"):
        net.steer(torch.tensor([[float("nan"), 0.0]]), torch.ones(1, 1), prepared)
    with pytest.raises(ValueError, match="needs a goal"):
        net.steer(torch.tensor([[0.5, 0.5]]), torch.ones(1, 1), net.prepare())
    assert PDAController.prewired(6, method="spreading").prepare(torch.tensor([0.5, 0.5])) is None


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_the_local_pathway_runs_on_cuda(net):
    gpu = PDAController.prewired(12).double().to("cuda")
    plant, v = torch.tensor([[0.1, -0.3], [-0.6, 0.7]]), torch.tensor([[1.0, 0.5], [0.0, -1.0]])
    cpu_u, cpu_status = net.steer(plant, torch.ones(2, 1), net.prepare(torch.tensor([0.8, 0.8])))
    u, status = gpu.steer(plant.cuda(), torch.ones(2, 1, device="cuda"), gpu.prepare(torch.tensor([0.8, 0.8]).cuda()))
    assert u.device.type == "cuda"
    torch.testing.assert_close(u.cpu(), cpu_u)
    assert torch.equal(status.cpu(), cpu_status)
    torch.testing.assert_close(gpu.direction_command(plant.cuda(), v.cuda()).cpu(), net.direction_command(plant, v))
    image = torch.zeros(1, 12, 12, dtype=torch.float64)
    image[0, 10:, :2] = 1  # the experienced rows plan on the open space's inverse
    before, goal = plant + 0.05 * v, torch.tensor([0.8, 0.8])
    cpu = net.control_step(plant, torch.ones(2, 1), net.prepare(goal, image), before, 0.1)
    both = gpu.control_step(plant.cuda(), torch.ones(2, 1, device="cuda"), gpu.prepare(goal.cuda(), image.cuda()),
                            before.cuda(), 0.1)  # fmt: skip
    for a, b in zip(both, cpu):
        assert a.device.type == "cuda"
        torch.testing.assert_close(a.cpu(), b)


@pytest.fixture(scope="module")
def nets():
    return {dtype: PDAController.prewired(12, dtype=dtype) for dtype in (torch.float32, torch.float64)}


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1), batch=st.sampled_from([1, 5, 32]), wall=st.booleans(),
    dtype=st.sampled_from([torch.float32, torch.float64]),
)  # fmt: skip
def test_numpy_and_torch_work_out_the_same_commands(nets, seed, batch, wall, dtype):
    """The local pathway of a small CPU batch in numpy (:data:`pda.local.NUMPY_ROWS`) against the same
    calls in torch: the planned, experienced and preset commands, statuses and the learning firing."""
    import pda.local

    net, g = nets[dtype], torch.Generator().manual_seed(seed)
    image = torch.zeros(1, 12, 12)
    if wall:
        image[0, :, 6] = 1  # goals beyond it are unreachable
    plant, goal = (random_positions(g, batch) * 0.9).to(dtype), (random_positions(g, 1)[0] * 0.9).to(dtype)
    solid = net.blocked(image)[0]
    nearest = net.geometry.graph.nearest_node
    plant = plant[~solid[nearest(plant)]]
    assume(len(plant) > 0 and not bool(solid[nearest(goal[None])]))
    velocity = torch.randn(len(plant), 2, generator=g, dtype=torch.float64).to(dtype)
    speed = torch.rand(len(plant), 1, generator=g, dtype=torch.float64).to(dtype) + 0.1
    prepared = net.prepare(goal, image)

    def calls():
        return (
            *net.steer(plant, speed, prepared), net.displacement_command(plant, velocity, 0.05),
            net.direction_command(plant, velocity), *net.experience(plant, (plant + 0.05 * velocity).clamp(-1, 1)),
            *net.control_step(plant, speed, prepared, (plant + 0.05 * velocity).clamp(-1, 1), 0.05),
        )  # fmt: skip

    seen = set()
    code = pda.local.LocalPathway._code
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(pda.local.LocalPathway, "_code", lambda self, t, x: seen.add(type(x)) or code(self, t, x))
        fast = calls()
        assert seen == {np.ndarray}
        patch.setattr(pda.local, "NUMPY_ROWS", 0)
        slow = calls()
        assert seen == {np.ndarray, torch.Tensor}
    # float32: φ_a − φ_b is a small difference of the map's values, which each library rounds its own way
    tol = 1e-12 if dtype == torch.float64 else 1e-4
    for a, b in zip(fast, slow):
        assert a.dtype == b.dtype and a.shape == b.shape
        torch.testing.assert_close(a, b, rtol=0, atol=tol * max(1.0, float(b.abs().max())))


def test_what_needs_gradients_is_worked_out_in_torch(net):
    """Speeds or directions that need gradients keep the local pathway in torch: they flow."""
    plant = torch.tensor([[0.1, -0.3]])
    speed = torch.ones(1, 1, requires_grad=True)
    u, _ = net.steer(plant, speed, net.prepare(torch.tensor([0.8, 0.8])))
    (grad,) = torch.autograd.grad(u.sum(), speed)
    direction = torch.tensor([[1.0, 0.5]], requires_grad=True)
    (along,) = torch.autograd.grad(net.direction_command(plant, direction).sum(), direction)
    assert float(grad.abs()) > 0 and bool((along != 0).any())


def test_inference_filters_written_in_place_and_goals_that_need_gradients():
    """Filters made in inference mode have no version to show an in-place write: the tables are made
    again; a goal that needs gradients keeps the pathway in torch, and they flow to it."""
    g = torch.Generator().manual_seed(0)
    plant, v = torch.tensor([[0.1, -0.3]], dtype=torch.float64), torch.tensor([[1.0, 0.5]], dtype=torch.float64)
    with torch.inference_mode():
        net = PDAController.prewired(10, dtype=torch.float64)
        net.direction_command(plant, v)  # the tables, made
        net.geometry.filters.mul_(torch.rand(net.geometry.filters.shape, generator=g, dtype=torch.float64))
        oracle = net.control(net.interneurons.from_direction(v, net.gate(plant)))
        torch.testing.assert_close(net.direction_command(plant, v), oracle, atol=1e-12, rtol=1e-9)
    fresh = PDAController.prewired(10, dtype=torch.float64)
    goal = torch.tensor([0.6, 0.5], dtype=torch.float64, requires_grad=True)
    u, _ = fresh.steer(plant, torch.ones(1, 1, dtype=torch.float64), fresh.prepare(goal))
    (towards,) = torch.autograd.grad(u.sum(), goal)
    assert bool(torch.isfinite(towards).all()) and bool((towards != 0).any())
