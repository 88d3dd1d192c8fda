"""The n-D population code and the lattice network: the 2-D retina unchanged, 3-D against brute force."""

import itertools

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from pda import LateralGraph, PDAController, Retina
from pda.checkpoint import load, save
from pda.geometry import GeometryLayer

pytestmark = pytest.mark.usefixtures("float64")  # float64 oracles


def old_retina_code(size: int, low: float, high: float, radius: float, p: torch.Tensor):
    """The 2-D retina's 9-pixel code as it was written before the n-D generalisation (a plain copy)."""
    h = (high - low) / size
    k = torch.arange(size, dtype=torch.float64)
    rows, cols = torch.meshgrid(k, k, indexing="ij")
    centres = torch.stack([low + (cols + 0.5) * h, high - (rows + 0.5) * h], -1).reshape(-1, 2)
    col = ((p[:, 0] - low) / h).floor().long().clamp(0, size - 1)
    row = ((high - p[:, 1]) / h).floor().long().clamp(0, size - 1)
    d = torch.arange(3)
    rs = ((row - 1).clamp(0, size - 3)[:, None, None] + d[None, :, None]).expand(-1, 3, 3).reshape(-1, 9)
    cs = ((col - 1).clamp(0, size - 3)[:, None, None] + d[None, None, :]).expand(-1, 3, 3).reshape(-1, 9)
    near = ((rs - row[:, None]).abs() <= 1) & ((cs - col[:, None]).abs() <= 1)
    flat = rs * size + cs
    dist = (centres[flat] - p[:, None, :]).norm(dim=-1)
    rho = radius * h
    return centres, flat, (rho / dist.clamp_min(rho)) * near


@pytest.mark.parametrize("size", [3, 7, 20])
def test_the_2d_retina_is_bit_for_bit_the_old_one(size):
    g = torch.Generator().manual_seed(size)
    p = torch.rand(3000, 2, generator=g, dtype=torch.float64) * 2 - 1
    p[:4] = torch.tensor([[1.0, 1.0], [-1.0, -1.0], [1.0, -1.0], [0.0, 0.0]])
    retina = Retina(size)
    centres, flat, values = old_retina_code(size, -1.0, 1.0, 0.5, p)
    new_flat, new_values = retina.code(p)
    assert torch.equal(retina.centres, centres) and torch.equal(new_flat, flat) and torch.equal(new_values, values)


coord3 = st.tuples(*[st.floats(-1.0, 1.0, allow_nan=False)] * 3)


@settings(max_examples=150, deadline=None)
@given(coord3)
def test_3d_code_is_the_27_cells_around_the_nearest_centre(point):
    retina = Retina(9, dim=3)
    p = np.array(point)
    centres = retina.centres.numpy()
    dist = np.linalg.norm(centres - p, axis=1)
    if np.sort(dist)[1] - dist.min() < 1e-9:  # a tie between two nearest cells: either block is right
        return
    nearest = np.unravel_index(int(np.argmin(dist)), (9, 9, 9))
    expected = {
        int(np.ravel_multi_index(tuple(c + o for c, o in zip(nearest, off)), (9, 9, 9)))
        for off in itertools.product((-1, 0, 1), repeat=3)
        if all(0 <= c + o < 9 for c, o in zip(nearest, off))
    }
    pixels, values = retina.code(torch.tensor([point], dtype=torch.float64))
    on = values[0] > 0
    assert set(pixels[0][on].tolist()) == expected
    assert len(set(pixels[0].tolist())) == 27 and bool((pixels[0].diff() > 0).all())
    expected_values = np.minimum(1, 0.5 * retina.spacing / np.maximum(dist[pixels[0][on]], 1e-300))
    np.testing.assert_allclose(values[0][on].numpy(), expected_values, rtol=1e-12)


def test_3d_pixels_are_the_lattice_cells():
    retina, lattice = Retina(6, dim=3, dtype=torch.float64), LateralGraph.lattice((6, 6, 6), dtype=torch.float64)
    assert torch.equal(retina.centres, lattice.positions)
    q = torch.tensor([[0.1, -0.5, 0.9]], dtype=torch.float64)
    assert int(retina.nearest(q)[0]) == int(lattice.nearest_node(q)[0])


def test_sparse_prewired_filters_equal_the_dense_gaussians():
    retina = Retina(6, dim=3, dtype=torch.float64)
    layer = GeometryLayer.prewired(retina)
    assert layer.filters.is_sparse
    dist = torch.cdist(retina.centres, retina.centres)
    sigma = 0.5 * retina.spacing
    dense = torch.exp(-0.5 * (dist / sigma) ** 2) * (dist <= 3 * sigma + 1e-12)
    torch.testing.assert_close(layer.filters.to_dense(), dense, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("dim, size", [(2, 20), (3, 7)])
def test_code_occupancy_equals_the_filter_product(dim, size):
    net = PDAController.prewired(size, dim=dim, dtype=torch.float64)
    p = torch.rand(200, dim, generator=torch.Generator().manual_seed(1), dtype=torch.float64) * 2 - 1
    dense = net.retina(p).flatten(1) @ (net.geometry.filters.to_dense() if dim == 3 else net.geometry.filters).T
    torch.testing.assert_close(net.geometry.code_occupancy(*net.retina.code(p)), dense, rtol=1e-12, atol=1e-14)
    torch.testing.assert_close(net.occupancy(p), dense, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("dim, size", [(2, 12), (3, 6)])
def test_support_holds_every_node_the_code_can_occupy(dim, size):
    """The table against brute force: the nodes with a filter weight on any pixel of the code."""
    net = PDAController.prewired(size, dim=dim, dtype=torch.float64)
    dense = net.geometry.filters.to_dense() if net.geometry.filters.is_sparse else net.geometry.filters
    table = net._support()
    block, _ = net.retina.code(net.retina.centres)
    for pixel in range(net.retina.num_pixels):
        reach = set(torch.nonzero((dense[:, block[pixel]] > 0).any(1))[:, 0].tolist())
        row = table[pixel].tolist()
        assert set(row[: len(reach)]) == reach and len(set(row)) == len(row)


def test_3d_prewired_network_follows_directions_in_the_interior():
    """Φ(q, v) ∝ v exactly where every node the plant occupies has all 26 neighbours (its commands
    are along the connections, and the 26 lattice directions have isotropic second moments)."""
    net = PDAController.prewired(10, dim=3, dtype=torch.float64)
    g = torch.Generator().manual_seed(0)
    q = (torch.rand(50, 3, generator=g, dtype=torch.float64) * 2 - 1) * 0.3
    v = torch.randn(50, 3, generator=g, dtype=torch.float64)
    u = net.direction_command(q, v)
    ratio = (u * v).sum(1) / (v * v).sum(1)
    torch.testing.assert_close(u, ratio[:, None] * v, rtol=1e-9, atol=1e-12)
    torch.testing.assert_close(ratio, torch.ones_like(ratio), rtol=0.02, atol=0)


def test_3d_network_round_trips_through_a_checkpoint(tmp_path):
    net = PDAController.prewired(6, dim=3, dtype=torch.float64)
    net.control.commands.normal_(generator=torch.Generator().manual_seed(0))
    back = load(save(net, tmp_path / "net.pt"))
    q = torch.rand(5, 3, dtype=torch.float64) * 2 - 1
    v = torch.randn(5, 3, dtype=torch.float64)
    assert back.dim == 3 and back.geometry.filters.is_sparse
    assert torch.equal(back.direction_command(q, v), net.direction_command(q, v))


def test_malformed_sparse_filters_are_refused(tmp_path):
    net = PDAController.prewired(4, dim=3, dtype=torch.float64)
    path = save(net, tmp_path / "net.pt")
    data = torch.load(path, weights_only=True)
    data["tensors"]["filter_indices"][0, 0] = 10_000
    torch.save(data, path)
    with pytest.raises(ValueError, match="sparse filter indices"):
        load(path)


def test_wrong_dimension_positions_are_refused():
    net = PDAController.prewired(5, dim=3, dtype=torch.float64)
    with pytest.raises(ValueError, match=r"shape \(batch, 3\)"):
        net.direction_command(torch.zeros(1, 2), torch.zeros(1, 2))
    with pytest.raises(ValueError, match="obstacle images are 2-D"):
        net.retina.resample(torch.zeros(1, 5, 5))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_3d_network_and_command_fit_agree_on_cuda():
    from pda.least_squares import CommandFit

    net = PDAController.prewired(6, dim=3, dtype=torch.float64)
    q = torch.rand(32, 3, dtype=torch.float64) * 1.6 - 0.8
    v = torch.randn(32, 3, dtype=torch.float64)
    fits = []
    for device in ("cpu", "cuda"):
        moved = net.to(device)
        fit = CommandFit(moved.geometry.graph, 3)
        nodes = moved.support_nodes(q.to(device))
        fit.learn(nodes, moved.gate(q.to(device)).gather(1, nodes), v.to(device), v.to(device))
        fits.append((moved.direction_command(q.to(device), v.to(device)).cpu(), fit.commands().cpu()))
        net = moved.cpu()
    torch.testing.assert_close(fits[0][0], fits[1][0])
    torch.testing.assert_close(fits[0][1], fits[1][1])
