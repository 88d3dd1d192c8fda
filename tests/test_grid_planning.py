"""Planning on a map's own grid: the leaky map, descent paths, every Moving AI scenario, random maps."""

from __future__ import annotations

import ctypes
import ctypes.util
import math

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import torch
from cvxopt import cholmod as cvxopt_cholmod
from hypothesis import given, settings
from hypothesis import strategies as st

from pda import DiffusionPlanner, LateralGraph, Status, solvers
from pda import cholmod as pda_cholmod
from pda.solvers import SparseCholesky, _Simplicial, _Supernodal
from sensorimotor.maps.files import read_map, read_scen
from sensorimotor.maps.grid import GridMap, check_path, octile_length
from sensorimotor.maps.planning import BATCH, BATCH_BYTES, BYTES_PER_CELL_AND_PLAN, GridPlanner, batch_size, summarise
from sensorimotor.maps.procedural import make_map, random_free_pair
from tests.conftest import random_obstacle_grid
from tests.test_maps import MOVINGAI, _real_maps, _scen_for
from tests.test_planner import one_hot, random_graph


# ---------------------------------------------------------------- the leaky map
@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("method", ["dense", "sparse", "spreading"])
def test_leaky_map_solves_the_screened_poisson_problem(seed, method):
    """(L + κ) φ = −s_goal on the free subgraph, against scipy's spsolve of the same system."""
    rng = np.random.default_rng(seed)
    graph = random_graph(rng)
    k, leak = graph.num_nodes, float(rng.uniform(0.2, 3.0))
    blocked = rng.random(k) < 0.2
    a, b = (int(x) for x in rng.choice(np.flatnonzero(~blocked), 2, replace=False))
    if method == "spreading":
        planner = DiffusionPlanner(graph, "spreading", leak=leak, tol=1e-13)
    else:
        planner = DiffusionPlanner(graph, backend=method, leak=leak)
    plan = planner(one_hot(k, a), one_hot(k, b), torch.tensor(blocked))
    lap = graph.laplacian(torch.tensor(blocked)) + leak * sp.identity(k)
    rhs = -one_hot(k, b)[0].numpy()
    if graph.components(torch.tensor(blocked))[a] != graph.components(torch.tensor(blocked))[b]:
        assert plan.status.item() == Status.UNREACHABLE.code and plan.potential.abs().max() == 0
        return
    expected = spla.spsolve(lap.tocsc(), rhs)
    np.testing.assert_allclose(plan.potential[0].numpy(), expected, rtol=1e-9, atol=1e-12)
    assert plan.residual.item() < 1e-10


@pytest.mark.parametrize("leak", [0.0, 0.7])
def test_both_sparse_factors_solve_like_spsolve(leak):
    """CHOLMOD's supernodal factor (cvxopt's, solved by CHOLMOD many columns at a time on one or two
    threads) and cholespy's simplicial one (CUDA's, and the CPU's without it): batches with zero,
    one-hot and dense rows, longer than a block and shorter, against scipy's spsolve."""
    rng = np.random.default_rng(7)
    graph, blocked = random_obstacle_grid(rng, 30, 0.2)
    a = graph.grounded_laplacian(blocked, leak)[0]
    k = a.shape[0]
    rhs = torch.zeros(19, k, dtype=torch.float64)
    rhs[torch.arange(1, 18), torch.as_tensor(rng.choice(k, 17))] = -1.0
    rhs[18] = torch.as_tensor(rng.normal(size=k))
    expected = np.stack([spla.spsolve(a, r) for r in rhs.numpy()])
    lib = pda_cholmod.library(cvxopt_cholmod.__file__)
    factors = [_Supernodal(a, lib, workers=1), _Supernodal(a, lib, workers=2), _Simplicial(a, graph.positions)]
    assert factors[0].solver.supernodes is not None  # the one-hot rows take the forward solve on their reach
    for factor in factors:
        for rows in (slice(None), slice(0, 0), slice(17, 19), slice(5, 6)):
            phi = SparseCholesky(factor).solve(rhs[rows]).potential.numpy()
            np.testing.assert_allclose(phi, expected[rows], rtol=1e-9, atol=1e-9 * np.abs(expected).max())


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 20), st.integers(0, 4), st.sampled_from([0.0, 0.5]))
def test_the_forward_solve_on_the_reach_is_cholmods_own(seed, batch, spread, leak):
    """Right-hand sides with 0–``spread + 1`` non-zeros each: the forward solve on the reach equals
    CHOLMOD's whole forward solve ``L y = P b`` (``sys = P``, then ``L``), which is zero off the
    reach; and the solutions equal the whole solve's (``sys = A``) and scipy's."""
    rng = np.random.default_rng(seed)
    graph, blocked = random_obstacle_grid(rng, 14, 0.15)
    a = graph.grounded_laplacian(blocked, leak)[0]
    k = a.shape[0]
    rhs = np.zeros((batch, k))
    for row in rng.choice(batch, size=max(1, batch - 1), replace=False):  # a row may stay zero
        rhs[row, rng.choice(k, size=rng.integers(1, spread + 2))] = rng.normal(size=1) * 10.0 ** rng.integers(-3, 4)
    found = pda_cholmod._nonzeros(rhs, limit=rhs.size)
    assert found is not None and pda_cholmod._nonzeros(rhs, limit=-1) is None
    for row, expected in zip(found, np.nonzero(rhs)):  # the word scan is np.nonzero's
        np.testing.assert_array_equal(row, expected)
    solver = _Supernodal(a, pda_cholmod.library(cvxopt_cholmod.__file__), workers=1 + seed % 2).solver
    tree = solver.supernodes
    assert tree is not None
    block = rhs[:8]
    nodes = np.flatnonzero((block != 0).any(axis=0))
    reach = tree.reach(nodes)
    workspace = solver.workspaces[0]
    whole = np.empty_like(block)
    solver._call(7, block, whole, workspace)  # CHOLMOD's sys = P: x = P b
    solver._call(4, whole, whole, workspace)  # sys = L
    on_reach = np.zeros(k, bool)
    for s in reach:
        on_reach[tree.first[s] : tree.first[s + 1]] = True
    assert not whole[:, ~on_reach].any()
    y = np.zeros_like(block)
    rows, cols = np.nonzero(block)
    y[rows, tree.position[cols]] = block[rows, cols]
    tree.forward(solver.lib, y, reach, np.empty(8 * int(tree.below.max(initial=0))))
    np.testing.assert_allclose(y, whole, rtol=1e-13, atol=1e-13 * np.abs(whole).max(initial=0))
    solved = solver.solve(rhs)
    solver.supernodes = None  # every block whole
    np.testing.assert_allclose(solved, solver.solve(rhs), rtol=1e-12, atol=1e-14 * np.abs(solved).max(initial=0))
    expected = np.stack([spla.spsolve(a.tocsc(), r) for r in rhs])
    np.testing.assert_allclose(solved, expected, rtol=1e-9, atol=1e-12 * np.abs(expected).max(initial=1))


def test_another_cholmod_layout_is_solved_whole(monkeypatch):
    """A CHOLMOD whose factor layout is not the one spelled out: no forward solve on the reach, the same solutions."""
    graph = LateralGraph.image_grid(12)
    a = graph.grounded_laplacian(leak=1.0)[0]
    lib = pda_cholmod.library(cvxopt_cholmod.__file__)
    rhs = np.zeros((3, a.shape[0]))
    rhs[[0, 1, 2], [5, 70, 140]] = -1.0
    fast = _Supernodal(a, lib, workers=1).solver
    monkeypatch.setattr(pda_cholmod, "_LAYOUT_VERSION", 4)
    whole = _Supernodal(a, lib, workers=1).solver
    assert fast.supernodes is not None and whole.supernodes is None
    np.testing.assert_allclose(fast.solve(rhs), whole.solve(rhs), rtol=1e-12, atol=0)


def test_dense_right_hand_sides_are_solved_whole_and_the_forward_solve_refuses_wrong_arrays(monkeypatch):
    """A row with more non-zeros than the reach allows goes to CHOLMOD's whole solve, counted row by
    row once the word scan gives up; more columns per call after a solve regrow the buffers; the
    forward solve refuses arrays of another shape, dtype or layout."""
    graph = LateralGraph.image_grid(12)
    a = graph.grounded_laplacian(leak=1.0)[0]
    k = a.shape[0]
    rhs = np.zeros((4, k))
    rhs[0] = np.random.default_rng(3).normal(size=k)
    rhs[1, 5], rhs[2, [3, 90]] = -1.0, [1.0, -1.0]
    monkeypatch.setattr(pda_cholmod, "REACH_SUPERNODES", 3)  # the dense row's words pass 4 · 3
    nonzeros = pda_cholmod._row_nonzeros(rhs)
    assert nonzeros[0] is None and nonzeros[1].tolist() == [5] and nonzeros[2].tolist() == [3, 90]
    assert nonzeros[3] is not None and len(nonzeros[3]) == 0
    solver = _Supernodal(a, pda_cholmod.library(cvxopt_cholmod.__file__), workers=1).solver
    expected = np.stack([spla.spsolve(a.tocsc(), r) for r in rhs])
    np.testing.assert_allclose(solver.solve(rhs), expected, rtol=1e-9, atol=1e-12)
    monkeypatch.setattr(pda_cholmod, "REACH_SUPERNODES", 1024)
    solver.columns = 1
    solver.solve(rhs[1:3])
    solver.columns = 8
    one_hot = np.zeros((8, k))
    one_hot[np.arange(8), np.arange(0, 8 * 17, 17)] = 1.0
    want = np.stack([spla.spsolve(a.tocsc(), r) for r in one_hot])
    np.testing.assert_allclose(solver.solve(one_hot), want, rtol=1e-9, atol=1e-12)
    tree = solver.supernodes
    assert tree is not None
    scratch = np.empty(8 * int(tree.below.max()))
    reach = tree.reach(np.array([5]))
    for wrong in (np.zeros((2, k + 1)), np.zeros((2, k), np.float32), np.zeros((k, 2)).T):
        with pytest.raises(ValueError, match="must be a C-contiguous float64"):
            tree.forward(solver.lib, wrong, reach, scratch)
    with pytest.raises(ValueError, match="scratch must hold"):
        tree.forward(solver.lib, np.zeros((8, k)), reach, scratch[:-1])


def test_the_cpu_factor_is_cholmods_solved_by_its_threads_else_cholespys(monkeypatch):
    monkeypatch.delenv("PDA_THREADS", raising=False)
    graph = LateralGraph.image_grid(40)
    a = graph.grounded_laplacian(leak=1.0)[0]
    factor = SparseCholesky.factorise(a, graph.positions).factor
    assert isinstance(factor, _Supernodal) and len(factor.solver.workspaces) == 1  # a small system: one thread
    monkeypatch.setattr(solvers, "PARALLEL_NODES", a.shape[0])  # as large systems are
    assert len(SparseCholesky.factorise(a, graph.positions).factor.solver.workspaces) == torch.get_num_threads()
    monkeypatch.setenv("PDA_THREADS", "1")
    assert len(SparseCholesky.factorise(a, graph.positions).factor.solver.workspaces) == 1
    monkeypatch.setattr(solvers, "cholmod", None)  # as where no cvxopt wheel installs
    assert isinstance(SparseCholesky.factorise(a, graph.positions).factor, _Simplicial)


def test_a_library_without_cholmod_or_a_foreign_capsule_is_refused():
    """Where ctypes cannot reach CHOLMOD's symbols the library is None (the caller takes cholespy);
    right-hand sides of another order, and a capsule that is not cvxopt's real factor, are refused
    before any call."""
    assert pda_cholmod.library(ctypes.util.find_library("m")) is None
    assert pda_cholmod.library("/no/such/library.so") is None
    lib = pda_cholmod.library(cvxopt_cholmod.__file__)
    graph = LateralGraph.image_grid(6)
    solver = _Supernodal(graph.grounded_laplacian(leak=1.0)[0], lib, workers=1).solver
    assert solver.order == 36
    for wrong in (np.zeros((2, 35)), np.zeros(36)):
        with pytest.raises(ValueError, match=r"must be \(B, 36\)"):
            solver.solve(wrong)
    capsule = ctypes.PYFUNCTYPE(ctypes.py_object, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_void_p)(
        ("PyCapsule_New", ctypes.pythonapi)
    )
    with pytest.raises(TypeError, match="CHOLMOD factor"):
        pda_cholmod.ColumnSolver(lib, capsule(1, b"not a factor", None), columns=8, workers=1)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.0, 0.4), st.floats(0.05, 4.0))
def test_every_node_of_a_leaky_map_but_the_goal_has_a_strictly_lower_neighbour(seed, density, leak):
    """No local minimum but the goal : the descent cannot get stuck."""
    rng = np.random.default_rng(seed)
    graph, blocked = random_obstacle_grid(rng, 12, density)
    free = np.flatnonzero(~blocked.numpy())
    if len(free) < 2:
        return
    a, b = (int(x) for x in rng.choice(free, 2, replace=False))
    plan = DiffusionPlanner(graph, leak=leak)(one_hot(144, a), one_hot(144, b), blocked)
    if plan.status.item() == Status.UNREACHABLE.code:  # the plant's component has no goal: no map at all
        assert plan.potential.abs().max() == 0
        return
    phi = plan.potential[0].numpy()
    labels = graph.components(blocked)
    src, dst = graph.source.numpy(), graph.target.numpy()
    live = ~blocked.numpy()[src] & ~blocked.numpy()[dst]
    for n in np.flatnonzero((labels == labels[b]) & ~blocked.numpy()):
        if n != b:
            assert phi[dst[(src == n) & live]].min() < phi[n]


def plain_descent(graph: LateralGraph, phi: np.ndarray, start: int, blocked: np.ndarray, relative: bool) -> list[int]:
    """A plain-loop reference of the descent rule, one node at a time."""
    src, dst = graph.source.numpy(), graph.target.numpy()
    pos = graph.positions.numpy()
    path, scale = [start], 1e-9 * (phi.max() - phi.min())
    while True:
        a = path[-1]
        best, best_rate = None, -np.inf
        for e in np.flatnonzero(src == a):
            b = dst[e]
            rate = (phi[a] - phi[b]) / np.linalg.norm(pos[b] - pos[a])
            if not blocked[b] and rate > best_rate:
                best, best_rate = b, rate
        limit = 1e-9 * abs(phi[a]) if relative else scale
        if best is None or phi[a] - phi[best] <= limit:
            return path
        path.append(int(best))


@pytest.mark.parametrize("leak", [0.0, 1.0])
def test_batched_descent_matches_a_plain_loop(leak):
    rng = np.random.default_rng(3)
    graph, blocked = random_obstacle_grid(rng, 14, 0.25)
    free = np.flatnonzero(~blocked.numpy())
    pairs = rng.choice(free, (12, 2))
    src, snk = torch.zeros(12, 196), torch.zeros(12, 196)
    src[torch.arange(12), torch.tensor(pairs[:, 0])] = 1
    snk[torch.arange(12), torch.tensor(pairs[:, 1])] = 1
    plan = DiffusionPlanner(graph, leak=leak)(src, snk, blocked)
    walks = plan.descend(torch.tensor(pairs[:, 0]))
    for i in range(12):
        expected = plain_descent(graph, plan.potential[i].numpy(), int(pairs[i, 0]), blocked.numpy(), leak > 0)
        assert walks[i][walks[i] >= 0].tolist() == expected


# ------------------------------------------------------------- Moving AI benchmarks
MAPS = _real_maps()


@pytest.fixture(scope="module", params=MAPS, ids=[m.stem for m in MAPS])
def benchmark(request):
    grid = read_map(request.param)
    scenarios = read_scen(_scen_for(request.param), grid, request.param)
    return grid, scenarios


def _run(grid: GridMap, scenarios, leak: float):
    paths = GridPlanner(grid, leak=leak).plan([s.start for s in scenarios], [s.goal for s in scenarios])
    return paths, summarise(paths, [s.optimal for s in scenarios], 1.0)


@pytest.mark.parametrize("leak", [0.0, 1.0], ids=["unit-map", "leaky-map"])
def test_every_moving_ai_scenario_is_solved_with_a_valid_path(benchmark, leak):
    grid, scenarios = benchmark
    paths, summary = _run(grid, scenarios, leak)
    assert summary["success_rate"] == 1.0
    for p, s in zip(paths, scenarios):
        assert tuple(p.path[0]) == s.start and tuple(p.path[-1]) == s.goal
        check_path(grid, p.path)  # free cells, 8-moves, no corner cutting
        assert p.length == pytest.approx(octile_length(p.path))
        assert p.length >= s.optimal - 1e-3  # nothing beats the benchmark's optimum
    if leak:  # the leaky map closes the gap to the optimal length
        assert summary["mean_length_ratio"] <= 1.15 and summary["worst_length_ratio"] <= 2.0


def test_the_unit_maps_descent_takes_detours_on_room_maps():
    """The gap the leaky map closes is real: the papers' map wanders through rooms and doors."""
    path = MOVINGAI / "LayeredMAPF/room-32-32-4.map"
    if not path.exists():
        pytest.skip(f"{path} is not in this checkout")
    grid = read_map(path)
    scenarios = read_scen(_scen_for(path), grid, path)
    _, unit = _run(grid, scenarios, 0.0)
    _, leaky = _run(grid, scenarios, 1.0)
    assert unit["worst_length_ratio"] > 4 and unit["mean_length_ratio"] > 1.3
    assert leaky["worst_length_ratio"] < unit["worst_length_ratio"] / 4


# ------------------------------------------------------------------ random maps
@settings(max_examples=25, deadline=None)
@given(st.sampled_from(["rooms", "maze", "blocks"]), st.integers(16, 40), st.integers(0, 9999), st.sampled_from([0, 1]))
def test_on_random_procedural_maps_the_path_reaches_the_goal_legally(kind, size, seed, leak):
    grid = make_map(kind, size, seed)
    rng = np.random.default_rng(seed)
    pairs = [random_free_pair(grid, rng) for _ in range(4)]
    paths = GridPlanner(grid, leak=leak).plan([s for s, _ in pairs], [g for _, g in pairs])
    for p, (s, g) in zip(paths, pairs):
        assert p.status == "reached goal" and tuple(p.path[0]) == s and tuple(p.path[-1]) == g
        check_path(grid, p.path)
        assert p.length >= grid.distances(g)[s[1], s[0]] - 1e-9


def test_an_unreachable_goal_is_a_status_and_a_one_cell_path():
    free = np.ones((6, 9), bool)
    free[:, 4] = False
    [p] = GridPlanner(GridMap(free)).plan([(0, 0)], [(8, 5)])
    assert p.status == "unreachable" and p.path.tolist() == [[0, 0]]


def serpentine(rows: int, width: int = 42) -> GridMap:
    """A one-cell corridor winding through ``rows`` (odd) rows of ``width`` cells, from (0, 0)."""
    free = np.zeros((rows, width), bool)
    free[0::2, :] = True
    free[1::4, -1] = True
    free[3::4, 0] = True
    free[1::4, :-1] = free[3::4, 1:] = False
    return GridMap(free)


@pytest.mark.parametrize("rows", [41, 161])
def test_a_start_far_beyond_the_leaky_maps_range_descends_chained_maps(rows):
    """Serpentine corridors of some 900 and 3,500 cells: the only path, so the descent must find it.

    Along a corridor the leaky map (κ = 1) falls by ``r = (3 − √5) / 2`` per cell (``(2 + κ) φ_i =
    φ_{i−1} + φ_{i+1}``): the unscaled map underflows past about 600 cells, the scaled map's range
    ``log(2^S / trusted)`` ends near 1,330, so the longer corridor needs a chain of three maps.
    """
    grid = serpentine(rows)
    start, goal = (0, 0), (41, rows - 1) if grid.free[rows - 1, 41] else (0, rows - 1)
    corridor = grid.distances(goal)[0, 0]
    planner = GridPlanner(grid, leak=1.0)
    plan = planner.solve([start], [goal])  # the unscaled map underflows at the start
    assert plan.potential[0, grid.index[0, 0]].abs() < 1e-250
    cells_in_range = (math.log(planner.scale) - math.log(planner.trusted)) / -math.log((3 - 5**0.5) / 2)
    [p] = planner.plan([start], [goal])
    assert p.status == "reached goal" and p.leak == 1.0 and p.maps == math.ceil(corridor / cells_in_range)
    check_path(grid, p.path)
    assert p.length == pytest.approx(corridor)


@pytest.mark.parametrize("leak", [1e2, 1e4])
def test_chained_maps_on_an_open_strip_follow_near_shortest_paths(leak):
    """A 400-cell strip with a strong leak (the map falls by a factor of about κ per cell): starts beyond one
    map's range, paths within 1 % of Dijkstra's shortest octile path."""
    grid = GridMap(np.ones((12, 400), bool))
    starts = [(0, y) for y in range(0, 12, 3)] + [(5, 5)]
    goals = [(399, 11 - y) for y in range(0, 12, 3)] + [(390, 2)]
    for p in GridPlanner(grid, leak=leak).plan(starts, goals):
        assert p.status == "reached goal" and p.maps >= 2
        check_path(grid, p.path)
        shortest = grid.distances(p.goal)[p.start[1], p.start[0]]
        assert shortest - 1e-9 <= p.length <= 1.01 * shortest


def assert_steepest_descent(graph: LateralGraph, phi: torch.Tensor, nodes: np.ndarray, relative: bool) -> None:
    """Every move of the walk ``nodes`` takes an edge of ``graph`` whose slope ``(φ_a − φ_b) / ℓ`` on the
    map ``phi (K,)`` is the steepest at ``a``, ties within ``1e-9`` (of ``|φ_a|`` if ``relative``, else of
    the map's range) broken either way: the rounding of a block solve may break them differently."""
    out, head, positions = graph.out_edges, graph.target, graph.positions
    for a, b in zip(nodes[:-1].tolist(), nodes[1:].tolist()):
        edges = out[a][out[a] < graph.num_edges]
        heads = head[edges]
        slopes = (phi[a] - phi[heads]) / (positions[heads] - positions[a]).norm(dim=1)
        assert int((heads == b).sum()) == 1, f"{a} → {b} is not an edge"
        tol = 1e-9 * float(phi[a].abs() if relative else phi.max() - phi.min())
        assert float(slopes[heads == b][0]) >= float(slopes.max()) - tol


@pytest.mark.parametrize("leak", [0.0, 1.0])
def test_paths_in_range_are_the_descents_of_the_planners_own_maps(leak):
    """The scaled right-hand side is exact, and batching changes nothing but rounding: every path,
    whatever the batch size, is a steepest descent of :class:`DiffusionPlanner`'s unscaled map to the goal."""
    path = MOVINGAI / "LayeredMAPF/room-32-32-4.map"
    if not path.exists():
        pytest.skip(f"{path} is not in this checkout")
    grid = read_map(path)
    scenarios = read_scen(_scen_for(path), grid, path)[:40]
    starts, goals = [s.start for s in scenarios], [s.goal for s in scenarios]
    planner = GridPlanner(grid, leak=leak)
    plan = planner.solve(starts, goals)
    for batch in (None, 7, 1):
        paths = planner.plan(starts, goals, batch=batch)
        for p, phi, goal in zip(paths, plan.potential, goals):
            assert p.maps == 1 and p.status == Status.REACHED and tuple(p.path[-1]) == tuple(goal)
            assert_steepest_descent(planner.graph, phi, grid.nodes(p.path, "path"), relative=leak > 0)


def test_batches_stay_within_their_memory_budget():
    cells = 1024 * 1024
    assert (
        batch_size(cells) * BYTES_PER_CELL_AND_PLAN * cells
        <= BATCH_BYTES
        < (batch_size(cells) + 1) * BYTES_PER_CELL_AND_PLAN * cells
    )
    assert batch_size(100) == BATCH and batch_size(10**9) == 1


def test_bad_cells_are_refused_naming_the_cell():
    planner = GridPlanner(GridMap(np.ones((4, 5), bool)))
    with pytest.raises(ValueError, match="goal .5, 0. lies outside"):
        planner.plan([(0, 0), (1, 1)], [(1, 1), (5, 0)])
    with pytest.raises(ValueError, match="2 starts but 1 goals"):
        planner.plan([(0, 0), (1, 1)], [(1, 1)])
