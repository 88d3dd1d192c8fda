import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from pda import Retina

coord = st.floats(-1.0, 1.0, allow_nan=False)


pytestmark = pytest.mark.usefixtures("float64")  # float64 oracles


def reference_pixels(retina: Retina, p: np.ndarray) -> set[int]:
    """The 3×3 block around the nearest pixel centre, by brute force over all centres."""
    centres = retina.centres.numpy()
    nearest = int(np.argmin(np.linalg.norm(centres - p, axis=1)))
    r, c = divmod(nearest, retina.size)
    return {
        (r + dr) * retina.size + (c + dc)
        for dr in (-1, 0, 1)
        for dc in (-1, 0, 1)
        if 0 <= r + dr < retina.size and 0 <= c + dc < retina.size
    }


@settings(max_examples=200, deadline=None)
@given(coord, coord)
def test_exactly_the_nine_pixels_around_the_nearest(x, y):
    retina = Retina(20)
    p = np.array([x, y])
    image = retina(torch.tensor([[x, y]])).reshape(-1).numpy()
    centres = retina.centres.numpy()
    dist = np.linalg.norm(centres - p, axis=1)
    if np.sort(dist)[1] - dist.min() < 1e-9:  # a tie between two nearest pixels: either block is right
        return
    assert set(np.flatnonzero(image)) == reference_pixels(retina, p)
    on = image > 0
    assert image.min() >= 0 and image.max() <= 1
    assert image[np.argmin(dist)] == image.max()
    # excitation is a non-increasing function of the distance (inverse proportionality, capped at 1)
    order = np.argsort(dist[on])
    assert np.all(np.diff(image[on][order]) <= 1e-12)
    expected = np.minimum(1.0, 0.5 * retina.spacing / dist[on])
    np.testing.assert_allclose(image[on], expected, rtol=1e-12)


def test_corner_has_four_pixels_and_rows_run_downwards():
    retina = Retina(20)
    image = retina(torch.tensor([[-0.99, 0.99], [0.99, -0.99]]))
    assert int((image[0] > 0).sum()) == 4 and image[0, 0, 0] == image[0].max()  # top-left pixel
    assert image[1, -1, -1] == image[1].max()  # bottom-right pixel


def test_resample_is_an_area_average():
    rng = np.random.default_rng(0)
    big = (rng.random((2, 60, 60)) < 0.3).astype(float)
    retina = Retina(20)
    expected = big.reshape(2, 20, 3, 20, 3).mean(axis=(2, 4))
    np.testing.assert_allclose(retina.resample(torch.tensor(big)).numpy(), expected, atol=1e-12)


@pytest.mark.parametrize(
    "positions, message",
    [
        (torch.tensor([[0.0, 1.5]]), "outside the state space"),
        (torch.tensor([[float("nan"), 0.0]]), "NaN"),
        (torch.zeros(3), "shape"),
        (torch.zeros(2, 3), "shape"),
    ],
)
def test_bad_positions_are_refused(positions, message):
    with pytest.raises(ValueError, match=message):
        Retina(20)(positions)


def test_bad_images_are_refused():
    retina = Retina(20)
    with pytest.raises(ValueError, match="smaller than the retina"):
        retina.resample(torch.zeros(1, 10, 10))
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        retina.resample(torch.full((1, 20, 20), 2.0))


def test_sparse_code_matches_the_dense_image_at_borders_and_corners():
    retina = Retina(20)
    edge = [-1.0, -0.97, -0.5, 0.0, 0.53, 0.97, 1.0]
    q = torch.cartesian_prod(torch.tensor(edge), torch.tensor(edge))
    sparse = retina.sparse(q)
    torch.testing.assert_close(sparse.to_dense().reshape(-1, 20, 20), retina(q), rtol=0, atol=0)
    cols = sparse.col_indices().reshape(-1, 9)
    assert bool((cols.diff(dim=1) > 0).all())  # CSR: distinct, increasing pixels in every row
    with pytest.raises(ValueError, match="at least 3"):
        Retina(2)


@settings(max_examples=50, deadline=None)
@given(
    st.lists(st.tuples(st.integers(-20, 20), st.floats(-1, 1)), min_size=1, max_size=6),
    st.sampled_from([2, 3]), st.sampled_from([np.float32, np.float64]),
)  # fmt: skip
def test_the_nearest_pixel_of_numpy_arrays_is_the_tensors_own(rows, dim, dtype):
    """``nearest`` on numpy arrays (the local pathway's small batches) against tensors and against
    the brute-force nearest centre, pixel boundaries (multiples of the spacing) included."""
    retina = Retina(10, dim=dim)
    on_edges = [[k / 10 if i % 2 else x for i in range(dim)] for k, x in rows]  # k h exactly, or anywhere
    x = np.clip(np.array(on_edges, dtype=dtype), -1, 1)
    flat = retina.nearest(x)
    assert flat.dtype == np.int64 and np.array_equal(flat, retina.nearest(torch.from_numpy(x)).numpy())
    centres = retina.centres.numpy()
    d = np.abs(centres[None] - x[:, None].astype(np.float64)).max(-1)  # the nearest centre in the max norm
    assert np.all(d[np.arange(len(x)), flat] <= d.min(1) + 1e-6)
