"""Closed-loop navigation of obstacle maps with the PDA network (the sensorimotor path)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy import ndimage

from pda import PDAController, default_dtype
from sensorimotor.loop import simulate
from sensorimotor.maps.grid import GridMap
from sensorimotor.maps.procedural import make_map
from sensorimotor.models import PDAModel
from sensorimotor.navigation import MapFrame, PathFollowingModel, navigate
from sensorimotor.plants import PointPlant
from sensorimotor.sds import SDS
from sensorimotor.tasks import Task

pytestmark = pytest.mark.usefixtures("float64")  # the oracles and the network are float64


@pytest.fixture(scope="module")
def net():
    with default_dtype(torch.float64):  # the module's own default is left as it was
        return PDAController.prewired(21)


def wall_task(clearance: int) -> tuple[torch.Tensor, Task]:
    """A wall across the middle of a 21×21 retina, the goal straight behind it: the flows balance."""
    wall = torch.zeros(1, 21, 21)
    wall[0, 10, 5:16] = 1
    return torch.tensor([[0.0, -0.6]]), Task.reach([0.0, 0.6], 1.0, 0.05, obstacles=wall, clearance=clearance)


def test_steering_by_the_flow_at_the_plant_fails_at_a_symmetric_wall(net):
    """The problem: the unit map's flows balance at the plant, which crashes or hovers."""
    q0, task = wall_task(1)
    run = simulate(PointPlant(), SDS(PDAModel(net), gain=0.0), task, q0, duration=8.0, period=0.02, substeps=1)
    assert run.status[0] != "reached goal"


def test_the_committed_path_passes_a_symmetric_wall_without_revisiting_a_node(net):
    q0, task = wall_task(1)
    model = PathFollowingModel(net)
    run = simulate(PointPlant(), SDS(model, gain=0.0), task, q0, duration=8.0, period=0.02, substeps=1)
    assert run.status[0] == "reached goal"
    nodes = torch.stack(run.controller_state.memory.visits)[:, 0]
    nodes = nodes[torch.cat([torch.tensor([True]), nodes[1:] != nodes[:-1]])].tolist()
    assert len(nodes) == len(set(nodes))
    # around the wall's end and back: about 2·√(0.7² + 0.6²) = 1.84, far below an oscillating run
    assert float(np.linalg.norm(np.diff(run.q[:, 0].numpy(), axis=0), axis=1).sum()) < 2.2


def test_sds_feedback_keeps_the_path_follower_planning(net):
    """With SDS's feedback on the follower's own planned use still runs at every step (``both_uses`` is
    ``PDAModel``'s one batch only for its own uses): it passes the wall, as without feedback."""
    q0, task = wall_task(1)
    model = PathFollowingModel(net)
    run = simulate(PointPlant(), SDS(model, gain=2.0), task, q0, duration=8.0, period=0.02, substeps=1)
    assert run.status[0] == "reached goal"
    assert len(run.controller_state.memory.visits) == len(run.t) - 1  # one committed node a step


def test_the_map_frame_maps_cells_to_states_and_back():
    grid = GridMap(np.ones((6, 9), bool))
    frame = MapFrame(grid, 20)
    cells = np.array([[0, 0], [8, 5], [4, 2]])
    np.testing.assert_allclose(frame.to_cells(frame.to_state(cells)), cells, atol=1e-12)
    assert frame.to_state([[0, 0]])[0, 1] > frame.to_state([[0, 5]])[0, 1]  # row 0 is the top


def test_the_retina_sees_every_obstacle_cell():
    grid = make_map("blocks", 37, seed=2, density=0.1)
    frame = MapFrame(grid, 20)
    image = frame.obstacles()[0]
    ys, xs = np.nonzero(~grid.free)
    centres = frame.to_state(np.stack([xs, ys], 1))
    col = ((centres[:, 0] + 1) / 2 * 20).long()
    row = ((1 - centres[:, 1]) / 2 * 20).long()
    assert bool((image[row, col] == 1).all())


@pytest.mark.parametrize("trial", range(8))
def test_on_random_maps_the_plant_reaches_every_reachable_goal(net, trial):
    """Reached exactly when plant and goal are joined on the retina with the clearance margin;
    never a collision, never a node twice, and no long detour."""
    kind = ("blocks", "rooms")[trial % 2]
    options = {"density": 0.12, "block": 2} if kind == "blocks" else {"room": 6, "door": 4}
    grid = make_map(kind, 21, seed=trial, **options)
    rng = np.random.default_rng(trial)
    inner = ndimage.binary_erosion(grid.free, np.ones((3, 3)))  # cells clear of the margin
    ys, xs = np.nonzero(inner)
    i, j = rng.choice(len(xs), 2, replace=False)
    start, goal = (int(xs[i]), int(ys[i])), (int(xs[j]), int(ys[j]))
    nav = navigate(grid, start, goal, net, duration=12.0)
    summary = nav.summary()
    blocked = net.blocked(nav.task.obstacles, clearance=1)[0]
    labels = net.geometry.graph.components(blocked)
    a, b = (int(net.geometry.graph.nearest_node(nav.frame.to_state([c]))[0]) for c in (start, goal))
    if labels[a] == labels[b]:
        assert summary["status"] == "reached goal"
        assert summary["length"] <= 2.0 * grid.distances(goal)[start[1], start[0]]
    else:
        assert summary["status"] == "unreachable"
    assert summary["revisits"] == 0


@pytest.mark.parametrize("fixture", ["trained_map", "learnt_map"])
def test_trained_and_self_organised_networks_navigate_the_wall_map_too(request, fixture):
    """A map trained by ``pda train``, and one trained on a self-organised layer."""
    from pda.checkpoint import load

    net = load(request.getfixturevalue(fixture)[0])
    size = net.retina.size
    wall = np.ones((size, size), bool)
    wall[size // 2, size // 4 : size - size // 4] = False
    nav = navigate(GridMap(wall, "wall"), (size // 2, size - 3), (size // 2, 2), net, duration=15.0)
    summary = nav.summary()
    assert summary["status"] == "reached goal" and summary["revisits"] == 0
