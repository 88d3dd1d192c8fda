import networkx as nx
import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from pda import DiffusionPlanner, LateralGraph, Status, steepest_descent
from pda.solvers import DenseInverse, Factorisation, SparseCholesky, Spreading
from tests.conftest import random_obstacle_grid

pytestmark = pytest.mark.usefixtures("float64")  # float64 oracles


def random_graph(rng: np.random.Generator, k: int = 40) -> LateralGraph:
    """A random geometric graph in the unit square with random conductances."""
    pos = rng.random((k, 2))
    nxg = nx.random_geometric_graph(k, 0.3, pos=dict(enumerate(pos)), seed=int(rng.integers(1 << 31)))
    pairs = np.array(list(nxg.edges()))
    return LateralGraph(torch.tensor(pos), torch.tensor(pairs), torch.tensor(rng.uniform(0.5, 2.0, len(pairs))))


def scipy_reference(graph: LateralGraph, blocked: np.ndarray, source: np.ndarray, sink: np.ndarray):
    """Potential by networkx Laplacian + scipy spsolve on the free component of the plant."""
    half = graph.num_edges // 2
    nxg = nx.Graph()
    nxg.add_nodes_from(np.flatnonzero(~blocked).tolist())
    for (a, b), w in zip(graph.edges[:half].tolist(), graph.conductance[:half].tolist()):
        if not blocked[a] and not blocked[b]:
            nxg.add_edge(a, b, weight=w)
    s = source * ~blocked
    plant = int(np.argmax(s))
    comp = sorted(nx.node_connected_component(nxg, plant))
    src = np.zeros(graph.num_nodes)
    snk = np.zeros(graph.num_nodes)
    src[comp], snk[comp] = s[comp], (sink * ~blocked)[comp]
    if snk.sum() == 0:
        return None
    rhs = src / src.sum() - snk / snk.sum()
    lap = nx.laplacian_matrix(nxg.subgraph(comp), nodelist=comp, weight="weight").astype(float).tocsc()
    phi_c = np.zeros(len(comp))
    phi_c[1:] = spla.spsolve(lap[1:, 1:], rhs[comp][1:])  # ground the first node of the component
    phi = np.zeros(graph.num_nodes)
    phi[comp] = phi_c
    return phi


def one_hot(k: int, *idx: int) -> torch.Tensor:
    out = torch.zeros(len(idx), k)
    out[torch.arange(len(idx)), torch.tensor(idx)] = 1.0
    return out


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("backend", ["dense", "sparse"])
def test_direct_solver_matches_scipy_on_random_graphs(seed, backend):
    rng = np.random.default_rng(seed)
    graph = random_graph(rng)
    k = graph.num_nodes
    blocked = rng.random(k) < 0.2
    source, sink = rng.random((2, k)) * (rng.random((2, k)) < 0.15)
    source[rng.integers(k)] += 1.0
    sink[rng.integers(k)] += 1.0
    plan = DiffusionPlanner(graph, backend=backend)(
        torch.tensor(source)[None], torch.tensor(sink)[None], torch.tensor(blocked)
    )
    expected = scipy_reference(graph, blocked, source, sink)
    if expected is None:
        assert plan.status.item() == Status.UNREACHABLE.code
        return
    assert plan.status.item() == Status.OK.code
    np.testing.assert_allclose(plan.potential[0].numpy(), expected, atol=1e-10)
    # edge flows are conductance × potential drop, zero wherever a blocked node is involved
    src, dst = graph.edges.numpy().T
    w = graph.conductance.numpy()
    flow = w * (expected[src] - expected[dst]) * (~blocked[src] & ~blocked[dst])
    np.testing.assert_allclose(plan.flow[0].numpy(), flow, atol=1e-10)


def random_point_plan(seed: int, size: int, density: float):
    """A random obstacle grid, two distinct free nodes ``a, b`` and the plan ``a → b`` (None: < 2 free)."""
    rng = np.random.default_rng(seed)
    graph, blocked = random_obstacle_grid(rng, size, density)
    free = np.flatnonzero(~blocked.numpy())
    if len(free) < 2:
        return None
    a, b = (int(x) for x in rng.choice(free, 2, replace=False))
    return graph, blocked, a, b, DiffusionPlanner(graph)(one_hot(size * size, a), one_hot(size * size, b), blocked)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.0, 0.4))
def test_flow_conservation_and_maximum_principle(seed, density):
    problem = random_point_plan(seed, 10, density)
    if problem is None:
        return
    graph, blocked, a, b, plan = problem
    if plan.status.item() == Status.UNREACHABLE.code:
        assert plan.potential.abs().max() == 0 and plan.flow.abs().max() == 0
        return
    flow = plan.flow[0].numpy()
    src = graph.source.numpy()
    net_out = np.bincount(src, weights=flow, minlength=100)
    assert net_out[a] == pytest.approx(1.0, abs=1e-10)  # unit inflow leaves the plant
    assert net_out[b] == pytest.approx(-1.0, abs=1e-10)  # unit outflow at the goal
    others = np.ones(100, bool)
    others[[a, b]] = False
    np.testing.assert_allclose(net_out[others], 0.0, atol=1e-10)  # Kirchhoff at every other node
    # maximum principle: no free node other than source and sink is a strict local extremum
    phi = plan.potential[0].numpy()
    dst = graph.target.numpy()
    live = graph.free_edges(blocked).numpy()
    for n in np.flatnonzero(~blocked.numpy()):
        if n in (a, b):
            continue
        nb = phi[dst[(src == n) & live]]
        if len(nb):
            assert not (phi[n] > nb.max() + 1e-12) and not (phi[n] < nb.min() - 1e-12)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.0, 0.45))
def test_steepest_descent_reaches_the_goal_or_reports_unreachable(seed, density):
    problem = random_point_plan(seed, 12, density)
    if problem is None:
        return
    graph, blocked, a, b, plan = problem
    labels = graph.components(blocked)
    if labels[a] != labels[b]:
        assert plan.status.item() == Status.UNREACHABLE.code
        return
    path = steepest_descent(graph, plan.potential[0], a, blocked)
    assert path[0] == a and path[-1] == b
    assert not blocked[path].any()
    pairs = set(map(tuple, graph.edges.tolist()))
    assert all((p, q) in pairs for p, q in zip(path, path[1:]))


def test_spreading_agrees_with_direct_solver():
    rng = np.random.default_rng(7)
    graph, blocked = random_obstacle_grid(rng, 20, 0.2)
    free = np.flatnonzero(~blocked.numpy())
    source = torch.tensor(rng.random((3, 400)) * (rng.random((3, 400)) < 0.02))
    source[torch.arange(3), torch.tensor(rng.choice(free, 3))] += 1.0
    sink = torch.tensor(rng.random((3, 400)) * (rng.random((3, 400)) < 0.02))
    sink[torch.arange(3), torch.tensor(rng.choice(free, 3))] += 1.0
    direct = DiffusionPlanner(graph)(source, sink, blocked)
    spread = DiffusionPlanner(graph, method="spreading", tol=1e-11)(source, sink, blocked)
    assert torch.equal(direct.status, spread.status)
    assert (spread.iterations[direct.reachable] > 0).all()
    np.testing.assert_allclose(spread.potential.numpy(), direct.potential.numpy(), atol=1e-6)
    assert spread.residual.max() <= 1e-11


def test_warm_start_needs_fewer_sweeps_after_a_small_move():
    graph = LateralGraph.image_grid(20)
    blocked = torch.zeros(400, dtype=torch.bool)
    blocked[torch.arange(5, 15) * 20 + 10] = True  # a wall
    planner = DiffusionPlanner(graph, method="spreading", tol=1e-9)
    before = planner(one_hot(400, 21 * 10 + 3), one_hot(400, 20 * 10 + 16), blocked)
    cold = planner(one_hot(400, 21 * 10 + 4), one_hot(400, 20 * 10 + 16), blocked)
    warm = planner(one_hot(400, 21 * 10 + 4), one_hot(400, 20 * 10 + 16), blocked, initial=before.potential)
    assert warm.status.item() == cold.status.item() == Status.OK.code
    assert warm.iterations.item() < cold.iterations.item()
    np.testing.assert_allclose(warm.potential.numpy(), cold.potential.numpy(), atol=1e-6)


def test_spreading_reports_non_convergence():
    graph = LateralGraph.image_grid(20)
    plan = DiffusionPlanner(graph, method="spreading", tol=1e-12, max_sweeps=16)(one_hot(400, 0), one_hot(400, 399))
    assert plan.statuses() == ["did not converge"] and plan.iterations.item() == 16


def test_factorisation_is_cached_per_blocked_set_and_serves_a_batch():
    graph = LateralGraph.image_grid(10)
    planner = DiffusionPlanner(graph)
    blocked = torch.zeros(100, dtype=torch.bool)
    blocked[45] = True
    f1 = planner.factor(blocked)
    assert planner.factor(blocked.clone()) is f1  # same set, same factorisation
    other = blocked.clone()
    other[46] = True
    assert planner.factor(other) is not f1
    # a batch with two distinct blocked sets: each row matches its own single solve
    masks = torch.stack([blocked, other, blocked])
    src, snk = one_hot(100, 0, 1, 2), one_hot(100, 99, 98, 97)
    batch = planner(src, snk, masks)
    for i in range(3):
        single = planner(src[i : i + 1], snk[i : i + 1], masks[i])
        np.testing.assert_allclose(batch.potential[i].numpy(), single.potential[0].numpy(), atol=1e-12)
    planner.to(torch.float32)
    assert len(planner._cache) == 0  # moved buffers invalidate the cached factorisations


@pytest.mark.parametrize(
    ("options", "solver"),
    [
        ({"backend": "dense"}, DenseInverse),
        ({"backend": "sparse"}, SparseCholesky),
        ({"method": "spreading", "tol": 1e-10}, Spreading),
        ({"method": "spreading", "leak": 0.5, "tol": 1e-12}, Spreading),
    ],
)
def test_a_held_factorisation_plans_as_the_blocked_set_does(options, solver):
    graph = LateralGraph.image_grid(10)
    planner = DiffusionPlanner(graph, **options)
    blocked = torch.zeros(100, dtype=torch.bool)
    blocked[torch.arange(8) * 10 + 5] = True  # a wall with a gap
    held = planner.factor(blocked)
    assert isinstance(held, Factorisation) and isinstance(held.solver, solver)
    src, snk = one_hot(100, 0, 11, 22), one_hot(100, 99, 9, 90)
    by_set, by_held = planner(src, snk, blocked), planner(src, snk, factorisation=held)
    for field in ("potential", "source", "sink", "blocked", "status", "iterations", "weight"):
        assert torch.equal(getattr(by_set, field), getattr(by_held, field)), field
    solution = held.solve(by_set.rhs)  # the solver alone gives the same map
    assert torch.equal(solution.potential, by_set.potential) and torch.equal(solution.iterations, by_set.iterations)
    with pytest.raises(ValueError, match="not both"):
        planner(src, snk, blocked, factorisation=held)
    planner.leak += 0.25  # other settings: the held factorisation is stale
    with pytest.raises(ValueError, match="stale"):
        planner(src, snk, factorisation=held)


def test_unreachable_goal_is_a_status_not_nan():
    graph = LateralGraph.image_grid(10)
    blocked = torch.zeros(100, dtype=torch.bool)
    blocked[torch.arange(10) * 10 + 5] = True  # a full wall
    for method in ("direct", "spreading"):
        plan = DiffusionPlanner(graph, method=method)(one_hot(100, 0), one_hot(100, 9), blocked)
        assert plan.statuses() == ["unreachable"]
        assert torch.isfinite(plan.potential).all() and plan.flow.abs().max() == 0


def test_bad_inputs_are_refused():
    graph = LateralGraph.image_grid(5)
    planner = DiffusionPlanner(graph)
    blocked = torch.zeros(25, dtype=torch.bool)
    blocked[24] = True
    with pytest.raises(ValueError, match="goal occupies only blocked nodes"):
        planner(one_hot(25, 0), one_hot(25, 24), blocked)
    with pytest.raises(ValueError, match="plant occupies only blocked nodes"):
        planner(one_hot(25, 24), one_hot(25, 0), blocked)
    with pytest.raises(ValueError, match="shape"):
        planner(torch.zeros(1, 24), one_hot(25, 0))
    with pytest.raises(ValueError, match="NaN"):
        planner(one_hot(25, 0) * float("nan"), one_hot(25, 1))
    with pytest.raises(ValueError, match="non-negative"):
        planner(-one_hot(25, 0), one_hot(25, 1))
    with pytest.raises(ValueError, match="unknown method"):
        DiffusionPlanner(graph, method="magic")


def test_dense_and_sparse_agree_on_a_large_grid():
    rng = np.random.default_rng(3)
    graph, blocked = random_obstacle_grid(rng, 48, 0.15)
    free = np.flatnonzero(~blocked.numpy())
    src, snk = one_hot(48 * 48, *rng.choice(free, 2)), one_hot(48 * 48, *rng.choice(free, 2))
    dense = DiffusionPlanner(graph, backend="dense")(src, snk, blocked)
    sparse = DiffusionPlanner(graph, backend="sparse")(src, snk, blocked)
    np.testing.assert_allclose(dense.potential.numpy(), sparse.potential.numpy(), atol=1e-9)
    assert sp.issparse(graph.laplacian(blocked))


def test_new_conductances_from_load_state_dict_are_planned_with():
    """Issue 13, bug 2: after load_state_dict the planner served the old cached factorisation."""
    from pda import PDAController

    state = PDAController.prewired().state_dict()
    old = state["geometry.graph.conductance"]
    new = 0.5 + torch.rand(old.shape, generator=torch.Generator().manual_seed(0))
    new[old.shape[0] // 2 :] = new[: old.shape[0] // 2]  # symmetric: one value per connection, both ways
    for key in [k for k in state if k.endswith("graph.conductance")]:  # the planner shares the graph
        state[key] = new
    q, goal = torch.tensor([[-0.5, 0.2]]), torch.tensor([[0.5, 0.3]])
    for method in ("direct", "spreading"):
        a = PDAController.prewired()
        a.planner.method = method
        uniform = a.plan_command(q, goal, 1.0)[1].potential  # caches a's factorisation
        a.load_state_dict(state)  # a now has the new conductances
        fresh = PDAController.prewired()
        fresh.load_state_dict(state)
        fresh.planner.method = method
        expected = fresh.plan_command(q, goal, 1.0)[1].potential
        assert not torch.allclose(expected, uniform, atol=1e-3)  # the new conductances change the map
        torch.testing.assert_close(a.plan_command(q, goal, 1.0)[1].potential, expected)
