import itertools

import networkx as nx
import numpy as np
import pytest
import torch

from pda import LateralGraph
from pda.graph import lattice_pairs


def edge_set(graph: LateralGraph) -> set[tuple[int, int]]:
    return {tuple(e) for e in graph.edges.tolist()}


def brute_force_lattice(shape, free, diagonal, corner_cutting):
    """All pairs of free cells at Chebyshev distance 1 (or axis neighbours), checked cell by cell."""
    cells = [c for c in itertools.product(*map(range, shape)) if free[c]]
    index = {c: i for i, c in enumerate(cells)}
    pairs = set()
    for a, b in itertools.combinations(cells, 2):
        diff = np.subtract(b, a)
        if np.abs(diff).max() != 1 or (not diagonal and np.abs(diff).sum() != 1):
            continue
        if not corner_cutting:
            box = itertools.product(*[sorted({x, y}) for x, y in zip(a, b)])
            if not all(free[c] for c in box):
                continue
        pairs |= {(index[a], index[b]), (index[b], index[a])}
    return pairs


@pytest.mark.parametrize("shape", [(4, 5), (3, 3, 4)])
@pytest.mark.parametrize("diagonal", [True, False])
@pytest.mark.parametrize("corner_cutting", [True, False])
def test_lattice_matches_brute_force(shape, diagonal, corner_cutting):
    free = np.random.default_rng(1).random(shape) < 0.75
    graph = LateralGraph.lattice(shape, free=free, diagonal=diagonal, corner_cutting=corner_cutting)
    assert edge_set(graph) == brute_force_lattice(shape, free, diagonal, corner_cutting)
    assert graph.num_nodes == free.sum()


def test_image_grid_positions_and_reverse_edges():
    g = LateralGraph.image_grid(20)
    assert g.num_nodes == 400 and g.num_edges == 2 * (2 * 19 * 20 + 2 * 19 * 19)
    np.testing.assert_allclose(g.positions[0].numpy(), [-0.95, 0.95])
    np.testing.assert_allclose(g.positions[21].numpy(), [-0.85, 0.85])
    rev = g.reverse()
    assert torch.equal(g.edges[rev], g.edges.flip(1))
    np.testing.assert_allclose(g.directions().norm(dim=1).numpy(), 1.0)


def test_components_match_networkx():
    rng = np.random.default_rng(2)
    g = LateralGraph.image_grid(12)
    blocked = torch.as_tensor(rng.random(144) < 0.45)
    labels = g.components(blocked)
    nxg = nx.Graph()
    nxg.add_nodes_from(range(144))
    free_edges = g.free_edges(blocked).numpy()
    nxg.add_edges_from(g.edges.numpy()[free_edges].tolist())
    for comp in nx.connected_components(nxg):
        comp = list(comp)
        assert len(set(labels[comp])) == 1
    assert len(set(labels)) == nx.number_connected_components(nxg)


def test_laplacian_matches_networkx():
    g = LateralGraph.lattice((5, 4), diagonal=True)
    nxg = nx.Graph(g.edges.numpy()[: g.num_edges // 2].tolist())
    expected = nx.laplacian_matrix(nxg, nodelist=range(g.num_nodes)).toarray()
    np.testing.assert_array_equal(g.laplacian().toarray(), expected)


@pytest.mark.parametrize(
    "pairs, message",
    [([[0, 0]], "self-loops"), ([[0, 1], [1, 0]], "twice"), ([[0, 5]], r"\[0, 2\]")],
)
def test_bad_graphs_are_refused(pairs, message):
    with pytest.raises(ValueError, match=message):
        LateralGraph(torch.zeros(3, 2), torch.tensor(pairs))


def test_out_edges_follow_the_edges_after_load_state_dict():
    a, b = LateralGraph.lattice((3, 4)), LateralGraph.lattice((3, 4), diagonal=False)
    other = LateralGraph(b.positions, torch.flip(a.edges[: a.num_edges // 2], [1]))  # same size, other wiring
    a.load_state_dict(other.state_dict())
    for node in range(a.num_nodes):
        listed = sorted(e for e in a.out_edges[node].tolist() if e < a.num_edges)
        assert listed == sorted(torch.nonzero(a.source == node).flatten().tolist())


def test_out_edges_of_a_random_graph_match_a_plain_loop():
    rng = np.random.default_rng(5)
    k = 30
    pairs = np.array([(a, b) for a, b in itertools.combinations(range(k), 2) if rng.random() < 0.15])
    g = LateralGraph(torch.zeros(k, 2), torch.as_tensor(pairs))
    for node in range(k):
        listed = [e for e in g.out_edges[node].tolist() if e < g.num_edges]
        assert listed == [e for e, (a, _) in enumerate(g.edges.tolist()) if a == node]  # in edge order


def test_lattice_pairs_match_brute_force():
    free = np.random.default_rng(3).random((6, 7)) < 0.7
    pairs = lattice_pairs(free, corner_cutting=False).tolist()
    assert len(pairs) == len({frozenset(p) for p in pairs})  # each connection once
    both_ways = {tuple(p) for p in pairs} | {(b, a) for a, b in pairs}
    assert both_ways == brute_force_lattice(free.shape, free, True, False)
    with pytest.raises(ValueError, match="no free cell"):
        lattice_pairs(np.zeros((3, 3), bool))
