"""The self-organising geometry layer: hand-set cases, the batched step against a plain loop, schedules,
learning on the 20×20 retina, non-uniform density, the layer it makes and ``pda train --stage geometry``."""

from __future__ import annotations

import json
import math

import networkx as nx
import numpy as np
import pytest
import torch

from pda import PDAController
from pda.checkpoint import load, read_info, save
from pda.geometry import GeometryLayer
from pda.retina import Retina
from pda.self_organisation import SelfOrganisingLayer, exponential_decay, neighbourhood, sample_positions
from sensorimotor.cli import main

pytestmark = pytest.mark.usefixtures("float64")  # float64 oracles


@pytest.fixture(scope="module", autouse=True)
def _one_thread():
    """One intra-op thread: these small matrix products slow down many times over when a second thread has to
    wait for a busy core (the 2-core test machine); the thread count is restored afterwards."""
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)


# ---------------------------------------------------------------------------------------------- hand-set cases
# Retina(4): 16 pixels, spacing 0.5; pixel (row, col) = row · 4 + col has its centre at
# x = −1 + (col + ½) · 0.5, y = 1 − (row + ½) · 0.5.
DIFFUSE = 0.05  # weight of the weak diffuse filter on every pixel


def hand_layer(similarity: str = "cosine") -> SelfOrganisingLayer:
    """Four neurons: one-hot on pixel 0, one-hot on pixel 5, diffuse (0.05 everywhere), one-hot on pixel 1."""
    layer = SelfOrganisingLayer(Retina(4), 4, similarity)
    w = torch.zeros(4, 16)
    w[0, 0] = 1.0
    w[1, 5] = 1.0
    w[2] = DIFFUSE
    w[3, 1] = 1.0
    layer.weights.copy_(w)
    return layer


def hand_images() -> torch.Tensor:
    """x = 1 on pixel 0 and 0.5 on pixel 1; y = 0.8 on pixel 5."""
    images = torch.zeros(2, 16)
    images[0, 0], images[0, 1] = 1.0, 0.5
    images[1, 5] = 0.8
    return images


def test_hand_set_similarities_are_exact():
    x = hand_images()
    # cosine: <x, w> / |w|; the diffuse filter has |w| = 0.05 · 4 = 0.2 and <x, w> = 0.05 · 1.5
    want_cos = torch.tensor([[1.0, 0.0, 0.075 / 0.2, 0.5], [0.0, 0.8, 0.04 / 0.2, 0.0]])
    torch.testing.assert_close(hand_layer("cosine").similarity(x), want_cos, rtol=0, atol=1e-15)
    # euclidean: −|x − w|, squared distances worked out by hand
    d2 = [
        [0.25, 1.25 + 1.0, 0.95**2 + 0.45**2 + 14 * DIFFUSE**2, 1.0 + 0.25],
        [1.0 + 0.64, 0.04, 0.75**2 + 15 * DIFFUSE**2, 1.0 + 0.64],
    ]
    want_euc = -torch.tensor(d2).sqrt()
    torch.testing.assert_close(hand_layer("euclidean").similarity(x), want_euc, rtol=0, atol=1e-15)


def test_euclidean_lets_a_weak_diffuse_filter_take_second_place_and_cosine_does_not():
    x = hand_images()
    best, second = hand_layer("cosine").winners(x)
    assert best.tolist() == [0, 1] and second.tolist() == [3, 2]  # x: the overlapping one-hot filter is second
    best, second = hand_layer("euclidean").winners(x)
    assert best.tolist() == [0, 1] and second.tolist() == [2, 2]  # x: the diffuse filter beats it
    # full ranks (0 = best): cosine 1, 0, 0.375, 0.5 → N0, N3, N2, N1
    #                        euclidean 0.5, 1.5, 1.068, 1.118 → N0, N2, N3, N1
    ranks_cos = hand_layer("cosine").ranks(x[:1])
    ranks_euc = hand_layer("euclidean").ranks(x[:1])
    assert ranks_cos.tolist() == [[0.0, 3.0, 2.0, 1.0]]
    assert ranks_euc.tolist() == [[0.0, 3.0, 1.0, 2.0]]
    assert ranks_cos.dtype == torch.float64
    want_h = torch.tensor([[1.0, math.exp(-1.5), math.exp(-1.0), math.exp(-0.5)]])
    torch.testing.assert_close(neighbourhood(ranks_cos, 2.0), want_h)


@pytest.mark.parametrize("similarity", ["cosine", "euclidean"])
def test_hand_set_quantisation_error_is_the_mean_distance(similarity):
    layer = hand_layer(similarity)
    # both similarities pick N0 for x (distance 0.5) and N1 for y (distance 0.2): mean 0.35, not
    # the mean square 0.145 nor its root
    assert layer.quantisation_error(hand_images()) == pytest.approx(0.35, abs=1e-15)
    assert layer.quantisation_error(hand_images().reshape(2, 4, 4)) == pytest.approx(0.35, abs=1e-15)  # (B, R, R)


def test_hand_set_topographic_error_follows_the_age_matrix():
    x = hand_images()
    cos, euc = hand_layer("cosine"), hand_layer("euclidean")
    # winner pairs: cosine (0, 3) and (1, 2); euclidean (0, 2) and (1, 2)
    assert cos.topographic_error(x) == 1.0 and euc.topographic_error(x) == 1.0  # no connection at all
    for layer in (cos, euc):
        layer.age[0, 3] = layer.age[3, 0] = 5
    assert cos.topographic_error(x) == 0.5 and euc.topographic_error(x) == 1.0
    for layer in (cos, euc):
        layer.age[1, 2] = layer.age[2, 1] = 0  # age 0 is a connection
    assert cos.topographic_error(x) == 0.0 and euc.topographic_error(x) == 0.5
    assert cos.connections().tolist() == [[0, 3], [1, 2]]
    assert not cos.is_connected()  # {0, 3} and {1, 2}
    cos.age[0, 1] = cos.age[1, 0] = 7
    assert cos.is_connected()


def test_hand_set_centres_widths_and_geometry():
    layer = SelfOrganisingLayer(Retina(4), 3)
    w = torch.zeros(3, 16)
    w[0, 5] = 2.0  # one-hot: centre on pixel 5, width 0
    w[1, 0] = w[1, 1] = 0.5  # two pixels: centre half-way, each at h / 2 from it
    w[2, 10] = 1.0
    w[2, 11] = 5e-4  # below 1e-3 of the peak: cut by geometry()
    w[2, 15] = -0.3  # negative weights do not count
    layer.weights.copy_(w)
    want_centres = torch.tensor([[-0.25, 0.25], [-0.5, 0.75], [(0.25 + 5e-4 * 0.75) / (1 + 5e-4), -0.25]])
    torch.testing.assert_close(layer.centres(), want_centres, rtol=0, atol=1e-15)
    # width: RMS distance per axis, sqrt(Σ w d² / (2 Σ w)); two pixels at h / 2 → h / (2 √2)
    assert layer.widths()[0] == 0.0
    assert float(layer.widths()[1]) == pytest.approx(0.5 / (2 * math.sqrt(2)), abs=1e-15)
    layer.age[0, 2] = layer.age[2, 0] = 3
    geo = layer.geometry()
    assert isinstance(geo, GeometryLayer)
    want = w.clamp_min(0)
    want[2, 11] = 0.0
    assert torch.equal(geo.filters, want)
    assert torch.equal(geo.graph.positions, layer.centres())
    assert geo.graph.edges.tolist() == [[0, 2], [2, 0]]


# ------------------------------------------------------------------------------ one batched step vs a plain loop
def reference_step(weights, age, images, progress, similarity, rate, width, lifetime):
    """One batched step exactly as the module docstring says, with loops and floats.

    Returns the new weights, the new age matrix and the (best, second) pairs, all found against the
    weights at the start of the batch."""
    k, _ = weights.shape
    b_total = images.shape[0]
    eps = rate[0] * (rate[1] / rate[0]) ** progress
    lam = width[0] * (width[1] / width[0]) ** progress
    life = lifetime[0] * (lifetime[1] / lifetime[0]) ** progress
    ranks = np.zeros((b_total, k))
    pairs = []
    for b in range(b_total):
        x = images[b]
        sims = []
        for n in range(k):
            w = weights[n]
            if similarity == "cosine":
                sims.append(sum(float(x[p]) * float(w[p]) for p in range(len(x))) / math.sqrt(float(np.dot(w, w))))
            else:
                sims.append(-math.sqrt(sum((float(x[p]) - float(w[p])) ** 2 for p in range(len(x)))))
        order = sorted(range(k), key=lambda n: -sims[n])
        for r, n in enumerate(order):
            ranks[b, n] = r
        pairs.append((order[0], order[1]))
    new = weights.copy()
    for n in range(k):
        h = [math.exp(-ranks[b, n] / lam) for b in range(b_total)]
        mass = sum(h)
        target = sum(h[b] * images[b] for b in range(b_total)) / mass
        new[n] = weights[n] + (1 - (1 - eps) ** mass) * (target - weights[n])
    return new, reference_connect(age, pairs, life), pairs


def reference_connect(age, pairs, lifetime):
    """Every win ages every existing connection of the winner by one; then the pairs are joined
    (age 0); then connections older than ``lifetime`` are removed (−1)."""
    new = age.copy()
    k = age.shape[0]
    for best, _ in pairs:
        for j in range(k):
            if age[best, j] >= 0:  # existing at the start of the batch
                new[best, j] += 1
                new[j, best] += 1
    for best, second in pairs:
        new[best, second] = new[second, best] = 0
    for i in range(k):
        for j in range(k):
            if new[i, j] > lifetime:
                new[i, j] = -1
    return new


CASES = [("cosine", 0, 0.0), ("cosine", 1, 0.37), ("euclidean", 2, 0.8), ("cosine", 3, 1.0), ("euclidean", 4, 0.5)]
K, P, B = 12, 25, 16
OPTIONS = {"rate": (0.6, 0.05), "width": (2.0, 0.3), "lifetime": (6.0, 40.0)}


def random_case(similarity, seed):
    rng = np.random.default_rng(seed)
    layer = SelfOrganisingLayer(Retina(5), K, similarity, seed=seed, **OPTIONS)
    layer.weights.copy_(torch.tensor(rng.random((K, P)) * (rng.random((K, P)) < 0.6) + 1e-3))
    age = np.full((K, K), -1, dtype=np.int64)  # symmetric, no self-connections, about a third present
    upper = np.triu_indices(K, 1)
    values = np.where(rng.random(len(upper[0])) < 0.35, rng.integers(0, 12, len(upper[0])), -1)
    age[upper], age[upper[::-1]] = values, values
    layer.age.copy_(torch.tensor(age))
    images = rng.random((B, P)) * (rng.random((B, P)) < 0.4)
    return layer, images


@pytest.mark.parametrize(("similarity", "seed", "progress"), CASES)
def test_update_moves_the_filters_like_a_plain_loop(similarity, seed, progress):
    layer, images = random_case(similarity, seed)
    w0, a0 = layer.weights.numpy().copy(), layer.age.numpy().copy()
    want, _, _ = reference_step(w0, a0, images, progress, similarity, **OPTIONS)
    layer.update(torch.tensor(images), progress)
    np.testing.assert_allclose(layer.weights.numpy(), want, rtol=0, atol=1e-12)
    assert not np.allclose(want, w0)  # the step did move them


@pytest.mark.parametrize(("similarity", "seed", "progress"), CASES)
def test_connect_ages_joins_and_prunes_like_a_plain_loop(similarity, seed, progress):
    layer, images = random_case(similarity, seed)
    a0 = layer.age.numpy().copy()
    rng = np.random.default_rng(100 + seed)
    pairs = []
    for _ in range(B):
        best, second = rng.choice(K, 2, replace=False)
        pairs.append((int(best), int(second)))
    life = (7.5, 9.0, 8.0, 10.5, 11.0)[seed]  # short enough that some connections die
    want = reference_connect(a0, pairs, life)
    best, second = torch.tensor(pairs).T
    layer._connect(best, second, life)
    np.testing.assert_array_equal(layer.age.numpy(), want)
    assert ((a0 >= 0) & (want == -1)).any()  # some connection was pruned
    assert ((a0 >= 0) & (want > a0)).any()  # some aged


@pytest.mark.parametrize(("similarity", "seed", "progress"), CASES)
def test_update_connections_follow_the_batch_start_winners_like_a_plain_loop(similarity, seed, progress):
    layer, images = random_case(similarity, seed)
    w0, a0 = layer.weights.numpy().copy(), layer.age.numpy().copy()
    new_w, want, pairs = reference_step(w0, a0, images, progress, similarity, **OPTIONS)
    layer.update(torch.tensor(images), progress)
    got = layer.age.numpy()
    if not np.array_equal(got, want):
        # which winners did update() join? those of the weights after the move?
        after = SelfOrganisingLayer(Retina(5), K, similarity, **OPTIONS)
        after.weights.copy_(torch.tensor(new_w))
        b, s = after.winners(torch.tensor(images))
        life = exponential_decay(*OPTIONS["lifetime"], progress)
        post = reference_connect(a0, list(zip(b.tolist(), s.tolist())), life)
        raise AssertionError(
            "BUG: update() joins (and ages by) the best/second-best pairs of the weights AFTER the filter move, "
            "not of the weights at the start of the batch as the module docstring says; "
            f"batch-start pairs {pairs}, ages differ at {np.argwhere(got != want).tolist()}; "
            f"matches the post-move winners: {np.array_equal(got, post)}"
        )


def test_a_batch_of_one_image_equals_repeated_single_steps_for_the_winner():
    """'exact for repeated steps towards one image': with a vanishing neighbourhood only the winner moves."""
    rng = np.random.default_rng(5)
    options = {"rate": (0.3, 0.3), "width": (0.01, 0.01)}
    batch, single = (SelfOrganisingLayer(Retina(5), 6, **options) for _ in range(2))
    w0 = torch.tensor(rng.random((6, P)))
    batch.weights.copy_(w0)
    single.weights.copy_(w0)
    x = torch.tensor(rng.random((1, P)))
    batch.update(x.expand(7, P), 0.5)
    for _ in range(7):
        single.update(x, 0.5)
    torch.testing.assert_close(batch.weights, single.weights, rtol=0, atol=1e-12)
    winner = int(batch.winners(x)[0])
    torch.testing.assert_close(batch.weights[winner], w0[winner] + (1 - 0.7**7) * (x[0] - w0[winner]))


def test_update_needs_train_mode():
    layer, images = random_case("cosine", 0)
    w0 = layer.weights.clone()
    layer.eval()
    with pytest.raises(RuntimeError, match="eval mode"):
        layer.update(torch.tensor(images), 0.5)
    assert torch.equal(layer.weights, w0)
    layer.train()
    layer.update(torch.tensor(images), 0.5)
    assert not torch.equal(layer.weights, w0)


# ------------------------------------------------------------------------------------------------- schedules
def test_exponential_decay_runs_from_start_to_end_monotonically():
    assert exponential_decay(0.5, 0.005, 0) == 0.5
    assert exponential_decay(0.5, 0.005, 1) == pytest.approx(0.005, rel=1e-14)
    assert exponential_decay(20.0, 100.0, 0.5) == pytest.approx(math.sqrt(2000.0), rel=1e-14)  # geometric mean
    t = np.linspace(0, 1, 101)
    down = [exponential_decay(0.5, 0.005, float(s)) for s in t]
    up = [exponential_decay(20.0, 100.0, float(s)) for s in t]
    assert all(a > b for a, b in zip(down, down[1:])) and all(a < b for a, b in zip(up, up[1:]))
    assert exponential_decay(3.0, 3.0, 0.4) == 3.0
    for bad in (-0.01, 1.01, float("nan")):
        with pytest.raises(ValueError, match="progress must lie in"):
            exponential_decay(0.5, 0.005, bad)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"similarity": "dot"}, "unknown similarity 'dot'; choose one of 'cosine', 'euclidean'"),
        ({"rate": (0.5, 1.5)}, r"rate values must lie in \(0, 1\]"),
        ({"rate": (0.0, 0.1)}, r"rate values must lie in \(0, 1\]"),
        ({"width": (1.0,)}, "width must be a pair"),
        ({"width": (1.0, 2.0, 3.0)}, "width must be a pair"),
        ({"width": 5.0}, "width must be a pair"),
        ({"width": ("a", 1.0)}, "width must be a pair"),
        ({"width": (-1.0, 0.1)}, r"width values must lie in \(0, inf\]"),
        ({"lifetime": (20.0, 0.0)}, "lifetime values must lie in"),
        ({"num_neurons": 2}, "num_neurons must be at least 3, got 2"),
    ],
)
def test_bad_options_fail_with_a_message(options, message):
    with pytest.raises(ValueError, match=message):
        SelfOrganisingLayer(Retina(4), **{"num_neurons": 5, **options})


def test_fit_and_sample_positions_reject_bad_arguments():
    layer = SelfOrganisingLayer(Retina(4), 5)
    with pytest.raises(ValueError, match="unknown density 'left'; choose one of 'uniform', 'right'"):
        layer.fit(100, density="left")
    for samples, batch in ((0, 10), (-5, 10), (10, 0)):
        with pytest.raises(ValueError, match="must be positive"):
            layer.fit(samples, batch)
    with pytest.raises(ValueError, match="unknown density"):
        sample_positions(10, torch.Generator(), "Right")


def test_fit_feeds_every_sample_once_with_progress_from_0_to_1():
    layer = SelfOrganisingLayer(Retina(4), 5)
    seen, calls = [], []
    update = layer.update
    layer.update = lambda images, progress: (seen.append((images.shape[0], progress)), update(images, progress))
    assert layer.fit(1000, 256, callback=lambda step, p: calls.append((step, p))) is layer
    assert [n for n, _ in seen] == [256, 256, 256, 232]
    np.testing.assert_allclose([p for _, p in seen], [0, 1 / 3, 2 / 3, 1], rtol=0, atol=1e-15)
    assert calls == [(i, p) for i, (_, p) in enumerate(seen)]


# --------------------------------------------------------------------------------------------- determinism
def small_fit(seed: int, stream: int | None) -> SelfOrganisingLayer:
    layer = SelfOrganisingLayer(Retina(8), 64, seed=seed)
    return layer.fit(3000, 128, None if stream is None else torch.Generator().manual_seed(stream))


def test_same_seed_and_generator_give_the_same_layer():
    a, b = small_fit(0, 7), small_fit(0, 7)
    assert torch.equal(a.weights, b.weights) and torch.equal(a.age, b.age)
    assert len(a.connections()) > 0
    c, d = small_fit(1, 7), small_fit(0, 8)
    start0, start1 = (SelfOrganisingLayer(Retina(8), 64, seed=s).weights for s in (0, 1))
    assert not torch.equal(start0, start1)
    assert not torch.equal(a.weights, c.weights) and not torch.equal(a.weights, d.weights)
    assert not torch.equal(a.age, c.age) and not torch.equal(a.age, d.age)
    e = small_fit(0, None)  # default generator: seeded with 0
    assert torch.equal(e.weights, small_fit(0, 0).weights)


# -------------------------------------------------------------------------------- learning on the 20×20 retina
@pytest.fixture(scope="module")
def learnt(learnt_layer):
    """The default layer learnt from 320,000 images (the session's), and 5,000 held-out images (``(B, P)``)."""
    held_out = learnt_layer.retina(sample_positions(5000, torch.Generator().manual_seed(1))).flatten(1)
    return learnt_layer, held_out


def numpy_parts(layer):
    """Weights, pixel centres, filter centres (by a loop) and the learnt graph, built independently."""
    w = layer.weights.numpy()
    pix = layer.retina.centres.numpy()
    centres = np.array([(np.clip(row, 0, None)[:, None] * pix).sum(0) / np.clip(row, 0, None).sum() for row in w])
    age = layer.age.numpy()
    graph = nx.Graph()
    graph.add_nodes_from(range(len(w)))
    graph.add_edges_from((int(i), int(j)) for i, j in np.argwhere(np.triu(age >= 0, 1)))
    return w, pix, centres, graph


def cosine_top2(w, x):
    s = (x @ w.T) / np.linalg.norm(w, axis=1)
    order = np.argsort(-s, axis=1, kind="stable")
    return order[:, 0], order[:, 1]


def test_learnt_connections_are_short_and_the_layer_is_connected(learnt):
    layer, _ = learnt
    g = layer.against_grid()
    assert g["share_within_1_5"] >= 0.99, g
    assert g["longest"] <= 2.0, g
    assert g["adjacent_pixels"] >= 0.95, g
    assert g["connected"] and layer.is_connected()
    assert g["connections"] >= 600, g  # about 2 per neuron at least (the 8-grid has ~3.8)
    # independently: the age matrix is a symmetric graph, and the numbers from it
    age = layer.age.numpy()
    assert (age == age.T).all() and (np.diag(age) == -1).all()
    w, pix, centres, graph = numpy_parts(layer)
    np.testing.assert_allclose(layer.centres().numpy(), centres, rtol=0, atol=1e-12)
    pairs = np.array(sorted(graph.edges()))
    np.testing.assert_array_equal(layer.connections().numpy(), pairs)
    h = layer.retina.spacing
    length = np.linalg.norm(centres[pairs[:, 0]] - centres[pairs[:, 1]], axis=1) / h
    assert g["connections"] == len(pairs)
    assert g["share_within_1_5"] == pytest.approx(np.mean(length <= 1.5), abs=1e-12)
    assert g["longest"] == pytest.approx(length.max(), abs=1e-12)
    assert nx.is_connected(graph)
    # precision: connections between 8-adjacent nearest pixels
    nearest = np.argmin(((centres[:, None, :] - pix[None]) ** 2).sum(-1), axis=1)
    row, col = nearest // 20, nearest % 20
    cheb = np.maximum(abs(row[pairs[:, 0]] - row[pairs[:, 1]]), abs(col[pairs[:, 0]] - col[pairs[:, 1]]))
    assert g["precision"] == pytest.approx(np.mean(cheb == 1), abs=1e-12)
    disp = np.linalg.norm(centres - pix[nearest], axis=1) / h
    assert g["displacement_mean"] == pytest.approx(disp.mean(), abs=1e-12)
    assert g["displacement_max"] == pytest.approx(disp.max(), abs=1e-12)
    # recall: 8-grid pairs of pixels that both hold a neuron, covered by a learnt in-grid connection
    covered = {frozenset((int(nearest[a]), int(nearest[b]))) for (a, b), c in zip(pairs, cheb) if c == 1}
    held, hits = set(nearest.tolist()), []
    for p in range(400):
        for dr, dc in ((0, 1), (1, -1), (1, 0), (1, 1)):
            r, c = p // 20 + dr, p % 20 + dc
            if 0 <= r < 20 and 0 <= c < 20 and p in held and r * 20 + c in held:
                hits.append(frozenset((p, r * 20 + c)) in covered)
    assert g["recall"] == pytest.approx(np.mean(hits), abs=1e-12)
    # adjacent pixels: an object at each pixel centre; 4-adjacent pixels' best neurons same or connected
    best_at, _ = cosine_top2(w, layer.retina(layer.retina.centres).flatten(1).numpy())
    joined = [
        best_at[p] == best_at[q] or graph.has_edge(int(best_at[p]), int(best_at[q]))
        for p in range(400)
        for q in (p + 1, p + 20)
        if q < 400 and (q == p + 20 or q % 20)
    ]
    assert len(joined) == 2 * 20 * 19
    assert g["adjacent_pixels"] == pytest.approx(np.mean(joined), abs=1e-12)


def test_learnt_layer_has_a_small_topographic_error_on_held_out_images(learnt):
    layer, held_out = learnt
    error = layer.topographic_error(held_out)
    assert error <= 0.05
    w, _, _, graph = numpy_parts(layer)
    x = held_out.numpy()
    best, second = cosine_top2(w, x)
    assert error == np.mean([not graph.has_edge(int(a), int(b)) for a, b in zip(best, second)])
    q = layer.quantisation_error(held_out)
    assert q == pytest.approx(np.linalg.norm(x - w[best], axis=1).mean(), abs=1e-12)
    untrained = SelfOrganisingLayer(layer.retina, 400, seed=0)
    assert q < 0.6 * untrained.quantisation_error(held_out)  # learning brings the filters closer to the images


def test_uniform_density_spreads_the_centres_evenly(learnt):
    centres = learnt[0].centres()
    for axis in (0, 1):
        right, left = int((centres[:, axis] > 0).sum()), int((centres[:, axis] < 0).sum())
        assert 0.85 <= right / left <= 1.15, (axis, right, left)
    assert float(centres.abs().max()) < 1.0  # every centre on the retina


# ---------------------------------------------------------------------------------------- non-uniform density
def test_sample_positions_right_puts_three_quarters_on_the_right():
    n = 40_000
    g = torch.Generator().manual_seed(11)
    right = sample_positions(n, g, "right")
    assert right.shape == (n, 2) and right.dtype == torch.float64
    assert float(right.min()) >= -1 and float(right.max()) <= 1
    share = float((right[:, 0] > 0).double().mean())
    assert abs(share - 0.75) < 5 * math.sqrt(0.75 * 0.25 / n), share  # 5 standard deviations
    assert abs(float((right[:, 1] > 0).double().mean()) - 0.5) < 5 * math.sqrt(0.25 / n)  # y stays uniform
    left_x = right[right[:, 0] < 0, 0]  # uniform within each half
    assert abs(float((left_x < -0.5).double().mean()) - 0.5) < 5 * math.sqrt(0.25 / len(left_x))
    uniform = sample_positions(n, g)
    assert abs(float((uniform[:, 0] > 0).double().mean()) - 0.5) < 5 * math.sqrt(0.25 / n)
    shifted = sample_positions(n, g, "right", 0.0, 10.0)  # "right" of the middle of [low, high]
    assert float(shifted.min()) >= 0 and float(shifted.max()) <= 10
    assert abs(float((shifted[:, 0] > 5).double().mean()) - 0.75) < 5 * math.sqrt(0.75 * 0.25 / n)


def test_right_density_puts_more_filters_on_the_right():
    layer = SelfOrganisingLayer(Retina(12), 144, seed=0)
    layer.fit(60_000, 256, torch.Generator().manual_seed(0), density="right")
    x = layer.centres()[:, 0]
    right, left = int((x > 0).sum()), int((x < 0).sum())
    assert right > 1.5 * left, (right, left)  # neural gas: about 3^(1/2) ≈ 1.7× as many for 3× the density


# ---------------------------------------------------------------------------------------- the layer it makes
def test_geometry_layer_round_trips_through_a_controller_and_a_checkpoint(learnt, tmp_path):
    layer, _ = learnt
    geo = layer.geometry()
    assert isinstance(geo, GeometryLayer) and geo.num_nodes == 400
    assert bool((geo.filters >= 0).all()) and bool((geo.filters.sum(1) > 0).all())
    w = layer.weights.clamp_min(0)
    kept = geo.filters > 0
    assert torch.equal(geo.filters[kept], w[kept])
    assert bool((w[~kept] < 1e-3 * w.amax(1, keepdim=True).expand_as(w)[~kept]).all())
    pairs = layer.connections()
    u = len(pairs)
    assert torch.equal(geo.graph.positions, layer.centres())
    assert torch.equal(geo.graph.edges[:u], pairs) and torch.equal(geo.graph.edges[u:], pairs.flip(1))
    net = PDAController.from_geometry(layer.retina, geo)
    q = torch.tensor([[0.1, -0.2], [0.7, 0.55]])
    occupancy = net.occupancy(q)
    assert occupancy.shape == (2, 400)
    best = layer.winners(layer.retina(q).flatten(1))[0]
    assert bool((occupancy[torch.arange(2), best] > 0).all())  # the best-matching filter responds
    path = save(net, tmp_path / "geometry.pt", {"stage": "geometry"})
    back = load(path)
    assert torch.equal(back.geometry.filters, geo.filters)
    assert torch.equal(back.geometry.graph.positions, geo.graph.positions)
    assert torch.equal(back.geometry.graph.edges, geo.graph.edges)
    assert back.retina.size == 20 and read_info(path)[0] == {"stage": "geometry"}


# ----------------------------------------------------------------------------------------------------- the CLI
def test_cli_geometry_stage_writes_checkpoint_report_and_picture(tmp_path, capsys):
    out, report, plots = tmp_path / "geo.pt", tmp_path / "geo.json", tmp_path / "plots"
    argv = ["train", "--stage", "geometry", "--samples", "20000", "--seed", "3", "--out", str(out)]
    assert main([*argv, "--json", str(report), "--plot", str(plots), "--no-progress"]) == 0
    assert "self-organised 400 neurons from 20,000 images" in capsys.readouterr().out
    data = json.loads(report.read_text())
    keys = {"stage", "grid", "neurons", "seed", "samples", "batch", "similarity", "density", "seconds"}
    keys |= {"samples_per_second", "quantisation_error", "topographic_error", "width_mean", "against_grid", "files"}
    assert set(data) == keys
    assert (data["stage"], data["grid"], data["neurons"], data["seed"]) == ("geometry", 20, 400, 3)
    assert (data["samples"], data["batch"], data["similarity"], data["density"]) == (20000, 256, "cosine", "uniform")
    assert set(data["against_grid"]) >= {"connections", "precision", "recall", "share_within_1_5", "longest",
                                         "adjacent_pixels", "connected"}  # fmt: skip
    assert 0 <= data["topographic_error"] <= 1 and data["quantisation_error"] > 0
    assert data["files"] == [str(plots / "geometry.png"), str(report)]
    assert (plots / "geometry.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    meta, state = read_info(out)
    assert meta["stage"] == "geometry" and state is None
    assert {k: v for k, v in data.items() if k != "files"} == meta
    net = load(out)
    assert net.geometry.num_nodes == 400 and net.retina.size == 20
    assert net.geometry.graph.num_edges // 2 == data["against_grid"]["connections"]
    assert bool((net.control.commands == 0).all())


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--stage", "geometry", "--plant", "point"], "--stage geometry learns from retinal images"),
        (["--neurons", "10"], "--neurons needs --stage geometry"),
        (["--similarity", "euclidean"], "--similarity needs --stage geometry"),
        (["--density", "right"], "--density needs --stage geometry"),
    ],
)
def test_cli_geometry_options_in_bad_combinations_exit_2(argv, message, tmp_path, capsys):
    out = tmp_path / "x.pt"
    assert main(["train", *argv, "--samples", "10", "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and err.startswith("pda train: error:")
    assert not out.exists()
