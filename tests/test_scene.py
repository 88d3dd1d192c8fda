"""Obstacle scenes: exact link–obstacle distances against brute-force sampling, the arm's links, scene files."""

from __future__ import annotations

import json
import math
import pickle
import re

import numpy as np
import pytest
import torch
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from sensorimotor.plants.arm import Arm, ArmParams
from sensorimotor.scene import Box, Capsule, Scene, Sphere, arm_links, random_obstacles

pytestmark = pytest.mark.usefixtures("float64")  # float64 oracles

N = 2001  # samples along a segment: spacing |b − a| / 2000


# ------------------------------------------------------------------ oracles (numpy, independent of the module)
def samples(a: np.ndarray, b: np.ndarray, n: int = N) -> np.ndarray:
    """``n`` points evenly along ``a``–``b``, ``(n, 3)``."""
    return a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)


def to_sphere(points: np.ndarray, centre) -> np.ndarray:
    return np.linalg.norm(points - np.asarray(centre), axis=-1)


def to_box(points: np.ndarray, low, high) -> np.ndarray:
    return np.linalg.norm(points - np.clip(points, low, high), axis=-1)


def to_segment(points: np.ndarray, c0, c1) -> np.ndarray:
    """Closed-form distance from points ``(..., 3)`` to the segment ``c0``–``c1``."""
    c0, c1 = np.asarray(c0, float), np.asarray(c1, float)
    d = c1 - c0
    dd = d @ d
    t = np.zeros(points.shape[:-1]) if dd == 0 else np.clip((points - c0) @ d / dd, 0.0, 1.0)
    return np.linalg.norm(points - (c0 + t[..., None] * d), axis=-1)


def refined(f, a: np.ndarray, b: np.ndarray) -> float:
    """``min_t f(a + t (b − a))`` for a convex ``f``: the best of ``N`` samples, refined by golden sections."""
    ts = np.linspace(0.0, 1.0, N)
    values = f(samples(a, b))
    i = int(values.argmin())
    lo, hi = ts[max(i - 1, 0)], ts[min(i + 1, N - 1)]  # a convex function's minimum lies between the neighbours
    g = lambda t: float(f((a + t * (b - a))[None])[0])  # noqa: E731
    best = min(float(values.min()), g(lo), g(hi))
    ratio = (math.sqrt(5) - 1) / 2
    for _ in range(80):  # 0.618^80 · 1e-3 < 1e-19
        x1, x2 = hi - ratio * (hi - lo), lo + ratio * (hi - lo)
        f1, f2 = g(x1), g(x2)
        best = min(best, f1, f2)
        lo, hi = (lo, x2) if f1 <= f2 else (x1, hi)
    return best


def exact(obstacle, a, b) -> float:
    """The module's distance of one segment to one obstacle."""
    seg = torch.tensor(np.array([[[a, b]]], dtype=float))
    out = Scene((obstacle,)).distances(seg)
    assert out.shape == (1, 1, 1)
    return float(out[0, 0, 0])


def check(got: float, sampled: float, fine: float, radius: float, resolution: float) -> None:
    """``got`` against the sampled minimum (within the sampling resolution, never above it) and the refined one."""
    sampled, fine = max(sampled - radius, 0.0), max(fine - radius, 0.0)
    assert got >= 0
    assert got <= sampled + 1e-12
    assert sampled - got <= resolution / 2 + 1e-12
    assert got == pytest.approx(fine, abs=1e-9)


# ------------------------------------------------- reference (the former per-type code path of Scene.distances)
def _ref_safe(x: torch.Tensor) -> torch.Tensor:
    return torch.where(x == 0, torch.ones_like(x), x)


def _ref_dot(u: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    return u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1] + u[..., 2] * v[..., 2]


def _ref_norm(v: torch.Tensor) -> torch.Tensor:
    return torch.linalg.vector_norm(v, dim=-1)


def _ref_cross(u: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    u0, u1, u2 = u.unbind(-1)
    v0, v1, v2 = v.unbind(-1)
    return torch.stack([u1 * v2 - u2 * v1, u2 * v0 - u0 * v2, u0 * v1 - u1 * v0], dim=-1)


def _ref_closest_t(p, a, d):
    dd = _ref_dot(d, d)
    t = _ref_dot(p - a, d) / _ref_safe(dd)
    return torch.where(dd > 0, t, torch.zeros_like(t)).clamp(0, 1)


def _ref_point_segment(p, a, d):
    return _ref_norm(a + _ref_closest_t(p, a, d)[..., None] * d - p)


def _ref_sphere(a, b, centre, radius):
    return (_ref_point_segment(centre, a, b - a) - radius).clamp_min(0)


def _ref_capsule(a, b, c0, c1, radius):
    """The four end-to-segment distances and the interior stationary point, refined by alternating projections."""
    d1, d2 = b - a, c1 - c0
    candidates = [
        _ref_point_segment(a, c0, d2),
        _ref_point_segment(b, c0, d2),
        _ref_point_segment(c0, a, d1),
        _ref_point_segment(c1, a, d1),
    ]
    n = _ref_cross(d1, d2)
    nn = _ref_dot(n, n)
    r = a - c0
    s = torch.where(nn > 0, _ref_dot(n, _ref_cross(d2, r)) / _ref_safe(nn), torch.zeros_like(nn)).clamp(0, 1)
    t = _ref_closest_t(a + s[..., None] * d1, c0, d2)
    s = _ref_closest_t(c0 + t[..., None] * d2, a, d1)
    t = _ref_closest_t(a + s[..., None] * d1, c0, d2)
    candidates.append(_ref_norm(a + s[..., None] * d1 - c0 - t[..., None] * d2))
    return (torch.stack(candidates, dim=-1).amin(-1) - radius).clamp_min(0)


def _ref_box(a, b, low, high):
    """The minimum of the point-box distance at the clipped stationary points of the 7 pieces between knots."""
    d = b - a
    nonzero = d != 0
    sd = _ref_safe(d)
    zero = torch.zeros_like(d)
    t_low = torch.where(nonzero, (low - a) / sd, zero)
    t_high = torch.where(nonzero, (high - a) / sd, zero)
    ends = torch.stack([torch.zeros_like(t_low[..., 0]), torch.ones_like(t_low[..., 0])], dim=-1)
    knots = torch.cat([ends, t_low, t_high], dim=-1).clamp(0, 1).sort(dim=-1).values
    lo, hi = knots[..., :-1], knots[..., 1:]
    mid = (lo + hi) / 2
    a_, d_ = a[..., None, :], d[..., None, :]
    low_, high_ = low[:, None, :], high[:, None, :]
    p_mid = a_ + mid[..., None] * d_
    below, above = p_mid < low_, p_mid > high_
    face = torch.where(below, low_, high_)
    dk = torch.where(below | above, d_, torch.zeros_like(p_mid))
    den = _ref_dot(dk, dk)
    stationary = torch.where(den > 0, _ref_dot(face - a_, dk) / _ref_safe(den), mid)
    ts = torch.minimum(torch.maximum(stationary, lo), hi)
    p = a_ + ts[..., None] * d_
    return _ref_norm(p - torch.minimum(torch.maximum(p, low_), high_)).amin(-1)


def reference_distances(scene: Scene, segments: torch.Tensor) -> torch.Tensor:
    """``scene.distances(segments)`` computed one obstacle at a time by the former implementation."""
    dtype = torch.promote_types(segments.dtype, torch.float32)
    seg = segments.to(dtype)
    a, b = seg[:, :, None, 0, :], seg[:, :, None, 1, :]

    def param(*values) -> torch.Tensor:
        return torch.tensor([values], dtype=dtype, device=seg.device)

    columns = []
    for o in scene.obstacles:
        if isinstance(o, Sphere):
            columns.append(_ref_sphere(a, b, param(*o.centre), param(o.radius)[0]))
        elif isinstance(o, Box):
            columns.append(_ref_box(a, b, param(*o.low), param(*o.high)))
        else:
            columns.append(_ref_capsule(a, b, param(*o.a), param(*o.b), param(o.radius)[0]))
    if not columns:
        return segments.new_zeros(*segments.shape[:2], 0)
    return torch.cat(columns, dim=-1).to(segments.dtype)


def random_scene(gen: torch.Generator, count: int) -> Scene:
    """Spheres, boxes and capsules (tilted, vertical and of zero length) around the origin."""

    def u(n: int, low: float, high: float) -> list[float]:
        return (low + (high - low) * torch.rand(n, generator=gen, dtype=torch.float64)).tolist()

    obstacles = []
    for _ in range(count):
        kind, centre = int(torch.randint(5, (1,), generator=gen)), u(3, -1.5, 1.5)
        if kind == 0:
            obstacles.append(Sphere(centre, u(1, 0.01, 0.5)[0]))
        elif kind == 1:
            half = u(3, 0.01, 0.5)
            obstacles.append(Box([c - h for c, h in zip(centre, half)], [c + h for c, h in zip(centre, half)]))
        else:
            axis = {2: u(3, -1.0, 1.0), 3: [0.0, 0.0, u(1, -1.0, 1.0)[0]], 4: [0.0, 0.0, 0.0]}[kind]
            obstacles.append(Capsule(centre, [c + x for c, x in zip(centre, axis)], u(1, 0.01, 0.3)[0]))
    return Scene(tuple(obstacles))


def random_segments(gen: torch.Generator, batch: int, links: int) -> torch.Tensor:
    """Free segments, with points, axis-aligned segments and segments in a coordinate plane mixed in."""
    seg = torch.rand(batch, links, 2, 3, generator=gen, dtype=torch.float64) * 4 - 2
    kind = torch.randint(5, (batch, links), generator=gen)
    seg[..., 1, :] = torch.where((kind == 1)[..., None], seg[..., 0, :], seg[..., 1, :])  # a point
    seg[..., 1, :2] = torch.where((kind == 2)[..., None], seg[..., 0, :2], seg[..., 1, :2])  # along z
    seg[..., 1, 2] = torch.where(kind == 3, seg[..., 0, 2], seg[..., 1, 2])  # horizontal
    return seg


# ---------------------------------------------------------------------------------------- strategies
coord = st.floats(-2.0, 2.0, allow_nan=False, allow_infinity=False)
point = st.tuples(coord, coord, coord).map(np.array)
radius = st.floats(0.01, 1.0)


@st.composite
def segments(draw) -> tuple[np.ndarray, np.ndarray]:
    a = draw(point)
    kind = draw(st.sampled_from(["free", "free", "point", "axis"]))
    if kind == "point":
        return a, a.copy()
    if kind == "axis":  # along a coordinate axis: knots of the box test coincide
        b = a.copy()
        b[draw(st.integers(0, 2))] += draw(st.floats(-3.0, 3.0))
        return a, b
    return a, draw(point)


@st.composite
def sphere_cases(draw):
    a, b = draw(segments())
    r = draw(radius)
    mode = draw(st.sampled_from(["free", "touch", "pierce"]))
    d = b - a
    if mode == "free" or d @ d < 1e-2:
        return a, b, Sphere(tuple(draw(point)), r)
    p = a + draw(st.floats(0.0, 1.0)) * d
    if mode == "pierce":
        return a, b, Sphere(tuple(p + draw(st.floats(0.0, 0.9)) * r * _unit(draw(point))), r)
    v = draw(point)
    n = v - (v @ d) / (d @ d) * d  # perpendicular to the segment: the sphere touches it at p
    assume(np.linalg.norm(n) > 1e-3)
    return a, b, Sphere(tuple(p + r * n / np.linalg.norm(n)), r)


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v)
    return v / n if n > 0 else np.array([1.0, 0.0, 0.0])


@st.composite
def box_cases(draw):
    low = draw(point)
    size = np.array(draw(st.tuples(*[st.floats(0.01, 1.5)] * 3)))
    high = low + size
    assume(np.all(low < high))
    a, b = draw(segments())
    mode = draw(st.sampled_from(["free", "free", "pierce", "inside", "start"]))
    inner = lambda: low + np.array(draw(st.tuples(*[st.floats(0.0, 1.0)] * 3))) * size  # noqa: E731
    if mode == "pierce":  # through an inner point, ends outside
        c, v = inner(), _unit(draw(point)) * draw(st.floats(1.0, 3.0))
        a, b = c + v * 2.0, c - v * draw(st.floats(1.0, 3.0))
    elif mode == "inside":
        a, b = inner(), inner()
    elif mode == "start":  # starts inside, leaves
        a = inner()
    return a, b, Box(tuple(low), tuple(high))


@st.composite
def capsule_cases(draw):
    a, b = draw(segments())
    c0 = draw(point)
    mode = draw(st.sampled_from(["free", "parallel", "near-parallel", "point", "crossing"]))
    if mode == "parallel":
        c1 = c0 + draw(st.floats(-2.0, 2.0)) * (b - a)
    elif mode == "near-parallel":
        c1 = c0 + draw(st.floats(-2.0, 2.0)) * (b - a) + 10.0 ** draw(st.integers(-9, -2)) * _unit(draw(point))
    elif mode == "point":
        c1 = c0.copy()
    elif mode == "crossing":  # the axes meet at an inner point of both
        p = a + draw(st.floats(0.0, 1.0)) * (b - a)
        v = draw(point)
        c0, c1 = p - draw(st.floats(0.0, 1.0)) * v, p + draw(st.floats(0.0, 1.0)) * v
    else:
        c1 = draw(point)
    return a, b, Capsule(tuple(c0), tuple(c1), draw(st.floats(1e-6, 0.5)))


# ------------------------------------------------------------------------------- exact distances
@settings(max_examples=100, deadline=None)
@given(sphere_cases())
def test_segment_sphere_distance_matches_sampling(case):
    a, b, s = case
    f = lambda p: to_sphere(p, s.centre)  # noqa: E731
    check(exact(s, a, b), float(f(samples(a, b)).min()), refined(f, a, b), s.radius, np.linalg.norm(b - a) / (N - 1))


@settings(max_examples=120, deadline=None)
@given(box_cases())
def test_segment_box_distance_matches_sampling(case):
    a, b, box = case
    f = lambda p: to_box(p, box.low, box.high)  # noqa: E731
    check(exact(box, a, b), float(f(samples(a, b)).min()), refined(f, a, b), 0.0, np.linalg.norm(b - a) / (N - 1))


@settings(max_examples=100, deadline=None)
@given(capsule_cases())
def test_segment_capsule_distance_matches_sampling(case):
    a, b, cap = case
    c0, c1 = np.array(cap.a), np.array(cap.b)
    link, axis = samples(a, b), samples(c0, c1)
    sampled = float(cKDTree(axis).query(link)[0].min())  # both segments sampled
    resolution = (np.linalg.norm(b - a) + np.linalg.norm(c1 - c0)) / (N - 1)
    fine = refined(lambda p: to_segment(p, c0, c1), a, b)
    check(exact(cap, a, b), sampled, fine, cap.radius, resolution)


@settings(max_examples=60, deadline=None)
@given(st.one_of(capsule_cases(), box_cases(), sphere_cases()))
def test_float32_distances_stay_close_to_float64(case):
    a, b, obstacle = case
    seg = torch.tensor(np.array([[[a, b]]]))
    scene = Scene((obstacle,))
    single = scene.distances(seg.float())
    assert single.dtype == torch.float32
    torch.testing.assert_close(single.double(), scene.distances(seg), rtol=0, atol=1e-5)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_nearly_parallel_crossing_axes(dtype):
    seg = torch.tensor([[[[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]]], dtype=dtype)
    for slope in (1e-1, 1e-2, 1e-3, 1e-4, 1e-6, 1e-9, 0.0):
        for height in (0.0, 1e-3):
            pole = Capsule((-1.0, -slope, height), (1.0, slope, height), 1e-30)  # meets the x axis at (0, 0, height)
            got = float(Scene((pole,)).distances(seg))
            assert got == pytest.approx(height, abs=1e-6 if dtype == torch.float32 else 1e-15)


def test_hand_computed_distances():
    a, b = (0.0, 0.0, 0.0), (1.0, 0.0, 0.0)
    assert exact(Sphere((0.5, 0.3, 0.0), 0.1), a, b) == pytest.approx(0.2, abs=1e-15)
    assert exact(Sphere((2.0, 0.0, 0.0), 0.5), a, b) == pytest.approx(0.5, abs=1e-15)  # beyond the end
    assert exact(Box((2.0, 1.0, 0.0), (3.0, 2.0, 1.0)), a, b) == pytest.approx(math.sqrt(2), abs=1e-15)
    # the line x + y = 3 passes the cube's edge x = y = 1 at 1/√2
    assert exact(Box((0, 0, 0), (1, 1, 1)), (3.0, 0.0, 0.5), (0.0, 3.0, 0.5)) == pytest.approx(0.5**0.5, abs=1e-15)
    assert exact(Capsule((0.5, -1.0, 1.0), (0.5, 1.0, 1.0), 0.25), a, b) == pytest.approx(0.75, abs=1e-15)
    assert exact(Capsule((2.0, 1.0, 0.0), (3.0, 1.0, 0.0), 0.1), a, b) == pytest.approx(2**0.5 - 0.1, abs=1e-15)
    assert exact(Capsule((0.2, 0.5, 0.0), (0.8, 0.5, 0.0), 0.1), a, b) == pytest.approx(0.4, abs=1e-15)  # parallel
    assert exact(Capsule((-1.0, 0.5, 0.0), (3.0, 0.5, 0.0), 0.1), a, b) == pytest.approx(0.4, abs=1e-15)


def test_point_segments():
    p = (0.3, -0.2, 0.4)
    assert exact(Sphere((1.3, -0.2, 0.4), 0.5), p, p) == pytest.approx(0.5, abs=1e-15)
    assert exact(Box((1.0, 1.0, 1.0), (2.0, 2.0, 2.0)), p, p) == pytest.approx(np.linalg.norm([0.7, 1.2, 0.6]))
    assert exact(Box((0.0, -1.0, 0.0), (1.0, 0.0, 1.0)), p, p) == 0.0
    assert exact(Capsule((0.3, 1.0, 0.4), (0.3, 2.0, 0.4), 0.2), p, p) == pytest.approx(1.0, abs=1e-15)
    assert exact(Capsule((0.3, 1.0, 0.4), (0.3, 1.0, 0.4), 0.2), p, p) == pytest.approx(1.0, abs=1e-15)  # a ball


def test_zero_when_a_segment_passes_through():
    a, b = (-1.0, 0.1, 0.2), (2.0, 0.3, 0.4)
    assert exact(Box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0)), a, b) == 0.0
    assert exact(Box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0)), (0.2, 0.2, 0.2), (0.8, 0.8, 0.8)) == 0.0  # inside
    assert exact(Sphere((0.5, 0.2, 0.3), 0.05), a, b) == 0.0
    assert exact(Capsule((0.5, -1.0, 0.3), (0.5, 1.0, 0.3), 0.01), a, b) == 0.0
    assert exact(Box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0)), (1.0, 2.0, 0.5), (1.0, -1.0, 0.5)) == 0.0  # along a face


def test_distances_columns_follow_the_obstacle_order_and_the_batch():
    gen = torch.Generator().manual_seed(3)
    obstacles = random_obstacles(gen, 9)
    scene = Scene(obstacles[::-1] + (Sphere((0.0, 0.0, 2.0), 0.1),))
    segs = torch.rand(17, 3, 2, 3, generator=gen) * 3 - 1.5
    d = scene.distances(segs)
    assert d.shape == (17, 3, 10) and d.dtype == torch.float64
    for j, o in enumerate(scene.obstacles):
        alone = Scene((o,)).distances(segs)[..., 0]
        assert torch.equal(d[..., j], alone)
    for i in (0, 5, 16):  # rows are independent of each other
        torch.testing.assert_close(scene.distances(segs[i : i + 1])[0], d[i], rtol=0, atol=1e-15)


@pytest.mark.parametrize("seed", range(6))
def test_distances_match_the_per_obstacle_reference(seed):
    gen = torch.Generator().manual_seed(seed)
    for count in (1, 3, 5, 12):
        scene = random_scene(gen, count)
        for batch, links in ((1, 2), (3, 1), (40, 3)):  # few links and many (the two ways of taking dot products)
            seg = random_segments(gen, batch, links)
            d = scene.distances(seg)
            torch.testing.assert_close(d, reference_distances(scene, seg), rtol=0, atol=1e-12)
            torch.testing.assert_close(scene.distances(seg[:1, :1]), d[:1, :1], rtol=0, atol=1e-15)
            single = scene.distances(seg.float())
            assert single.dtype == torch.float32
            torch.testing.assert_close(single, reference_distances(scene, seg.float()), rtol=0, atol=2e-5)


@settings(max_examples=80, deadline=None)
@given(sphere_cases(), box_cases(), capsule_cases(), st.permutations(range(3)))
def test_mixed_scenes_match_the_per_obstacle_reference(sphere, box, capsule, order):
    cases = [sphere, box, capsule]
    scene = Scene(tuple(cases[i][2] for i in order))
    seg = torch.tensor(np.array([[[a, b] for a, b, _ in cases]]))  # (1, 3, 2, 3): each case's segment
    torch.testing.assert_close(scene.distances(seg), reference_distances(scene, seg), rtol=0, atol=1e-12)


@pytest.mark.parametrize("batch", [5, 200])
def test_gradients_match_the_per_obstacle_reference(batch):
    gen = torch.Generator().manual_seed(8)
    scene = random_scene(gen, 12)
    weights = torch.rand(batch, 2, 12, generator=gen, dtype=torch.float64)

    def gradients(seg: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        out = []
        for fn in (scene.distances, lambda s: reference_distances(scene, s)):
            s = seg.clone().requires_grad_()
            (fn(s) * weights).sum().backward()
            out.append(s.grad)
        return out[0], out[1]

    got, ref = gradients(torch.rand(batch, 2, 2, 3, generator=gen, dtype=torch.float64) * 4 - 2)
    torch.testing.assert_close(got, ref, rtol=0, atol=1e-9)
    # Points, axis-aligned and horizontal links may have many closest points: how the gradient is shared
    # between the ends can differ, but it stays finite and its sum (the gradient of a shift) is the same.
    got, ref = gradients(random_segments(gen, batch, 2))
    assert torch.isfinite(got).all()
    torch.testing.assert_close(got.sum(2), ref.sum(2), rtol=0, atol=1e-9)


def test_distances_in_any_dtype_and_batch_share_the_scene():
    gen = torch.Generator().manual_seed(9)
    scene = random_scene(gen, 6)
    seg = random_segments(gen, 5, 2)
    for _ in range(2):  # the obstacles' tensors are made once per dtype and device, then reused
        for dtype in (torch.float64, torch.float32, torch.float16):
            d = scene.distances(seg.to(dtype))
            assert d.dtype == dtype and d.shape == (5, 2, 6)
    assert scene.distances(seg[:0]).shape == (0, 2, 6) and scene.distances(seg[:, :0]).shape == (5, 0, 6)
    copied = pickle.loads(pickle.dumps(scene))  # without the tensors
    assert copied == scene and hash(copied) == hash(scene)
    assert torch.equal(copied.distances(seg), scene.distances(seg))


def test_dtypes_and_bad_input():
    scene = Scene((Sphere((0.5, 0.3, 0.0), 0.1), Box((0.0, 1.0, 0.0), (1.0, 2.0, 1.0))))
    seg = torch.tensor([[[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]]])
    d64 = scene.distances(seg)
    for dtype, tol in ((torch.float32, 1e-6), (torch.float16, 1e-6), (torch.bfloat16, 1e-6)):
        d = scene.distances(seg.to(dtype))
        assert d.dtype == dtype
        torch.testing.assert_close(d.double(), d64, rtol=0, atol=tol + float(torch.finfo(dtype).eps))
    with pytest.raises(ValueError, match=r"shape \(B, L, 2, 3\)"):
        scene.distances(seg[0])
    with pytest.raises(TypeError, match="floating-point"):
        scene.distances(seg.long())
    empty = Scene()
    assert empty.distances(seg).shape == (1, 1, 0)
    assert empty.clearance(seg).tolist() == [math.inf]
    assert not empty.collides(seg, margin=1e9).any()


def test_clearance_has_gradients():
    scene = Scene(random_obstacles(torch.Generator().manual_seed(1), 6))
    theta = torch.tensor([[0.3, 0.2, -0.4], [1.0, -0.3, 0.5], [0.0, 0.0, 0.0]], requires_grad=True)
    scene.clearance(arm_links(Arm(), theta)).sum().backward()
    assert torch.isfinite(theta.grad).all()


# --------------------------------------------------------------------------------------------- arm
def test_arm_links_follow_the_kinematics():
    arm = Arm(ArmParams(L1=0.7, L2=0.45))
    theta = (torch.rand(200, 3, generator=torch.Generator().manual_seed(0)) * 2 - 1) * math.pi
    links = arm_links(arm, theta)
    assert links.shape == (200, 2, 2, 3)
    shoulder, elbow, elbow2, end = links[:, 0, 0], links[:, 0, 1], links[:, 1, 0], links[:, 1, 1]
    assert torch.equal(shoulder, torch.zeros_like(shoulder))
    assert torch.equal(elbow, elbow2)
    torch.testing.assert_close(elbow.norm(dim=1), torch.full((200,), 0.7), rtol=0, atol=1e-12)
    torch.testing.assert_close((end - elbow).norm(dim=1), torch.full((200,), 0.45), rtol=0, atol=1e-12)
    # elevations from the horizontal and the base rotation about z, brute force from the angles
    torch.testing.assert_close(elbow[:, 2], 0.7 * theta[:, 1].sin(), rtol=0, atol=1e-12)
    torch.testing.assert_close((end - elbow)[:, 2], 0.45 * theta[:, 2].sin(), rtol=0, atol=1e-12)
    heading = torch.stack([theta[:, 0].cos(), theta[:, 0].sin()], dim=1)
    torch.testing.assert_close(elbow[:, :2], 0.7 * theta[:, 1:2].cos() * heading, rtol=0, atol=1e-12)
    stretched = arm_links(Arm(), torch.zeros(1, 3))[0]
    torch.testing.assert_close(stretched, torch.tensor([[[0, 0, 0], [0.6, 0, 0]], [[0.6, 0, 0], [1.4, 0, 0]]]))
    with pytest.raises(ValueError, match=r"\(B, 3\)"):
        arm_links(arm, torch.zeros(3))


def test_clearance_of_the_arm_matches_sampling():
    gen = torch.Generator().manual_seed(7)
    scene = Scene(random_obstacles(gen, 12), link_radius=0.04)
    theta = (torch.rand(48, 3, generator=gen) * 2 - 1) * math.pi
    links = arm_links(Arm(), theta)
    got = scene.clearance(links).numpy()
    pts = (
        links[:, :, 0, None, :].numpy()
        + np.linspace(0, 1, N)[:, None] * (links[:, :, 1] - links[:, :, 0])[:, :, None].numpy()
    )  # (B, 2, N, 3)
    per_obstacle = []
    for o in scene.obstacles:
        if isinstance(o, Sphere):
            d = to_sphere(pts, o.centre) - o.radius
        elif isinstance(o, Box):
            d = to_box(pts, o.low, o.high)
        else:
            d = to_segment(pts, o.a, o.b) - o.radius
        per_obstacle.append(np.maximum(d, 0).min(axis=(1, 2)))
    sampled = np.min(per_obstacle, axis=0) - 0.04
    assert np.all(got <= sampled + 1e-12)
    assert np.all(sampled - got <= 0.8 / (N - 1) / 2 + 1e-12)  # the longer link is 0.8 m
    assert (got < 0).any() and (got > 0).any()  # both collisions and free configurations were checked


def test_collides_with_margins():
    scene = Scene((Sphere((0.5, 0.3, 0.0), 0.1),), link_radius=0.05)
    seg = torch.tensor([[[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]], [[[0.0, 0.25, 0.0], [1.0, 0.25, 0.0]]]])
    torch.testing.assert_close(scene.clearance(seg), torch.tensor([0.15, -0.05]), rtol=0, atol=1e-15)
    assert scene.collides(seg).tolist() == [False, True]
    assert scene.collides(seg, margin=0.1499).tolist() == [False, True]
    assert scene.collides(seg, margin=0.1501).tolist() == [True, True]
    assert scene.collides(seg, margin=-0.0499).tolist() == [False, True]
    assert scene.collides(seg, margin=-0.0501).tolist() == [False, False]
    touching = Scene((Sphere((0.5, 0.25, 0.0), 0.125),), link_radius=0.125)  # clearance exactly 0
    assert touching.clearance(seg[:1]).tolist() == [0.0]
    assert touching.collides(seg[:1]).tolist() == [False]  # touching is not colliding
    assert touching.collides(seg[:1], margin=1e-12).tolist() == [True]
    thick = Scene(scene.obstacles, link_radius=0.25)
    assert thick.collides(seg).tolist() == [True, True]
    thin = Scene(scene.obstacles, link_radius=0.0)
    assert thin.clearance(seg)[0] == pytest.approx(0.2, abs=1e-15)


# ------------------------------------------------------------------------------------------- files
def test_round_trip(tmp_path):
    obstacles = random_obstacles(torch.Generator().manual_seed(5), 10)
    scene = Scene(obstacles, link_radius=0.07, name="random ten")
    data = scene.to_dict()
    assert json.loads(json.dumps(data)) == data
    assert Scene.from_dict(data) == scene
    path = scene.save(tmp_path / "sub" / "scene.json")
    assert path == tmp_path / "sub" / "scene.json"
    assert Scene.load(path) == scene
    assert [p.name for p in (tmp_path / "sub").iterdir()] == ["scene.json"]  # no temporary file left
    assert Scene.from_dict({"obstacles": []}) == Scene()
    assert Scene.from_dict({"obstacles": []}).link_radius == 0.05
    unnamed = Scene((Box((0, 0, 0), (1, 2, 3)),))
    assert "name" not in unnamed.to_dict() and Scene.from_dict(unnamed.to_dict()) == unnamed
    assert unnamed.obstacles[0].high == (1.0, 2.0, 3.0)


def _sphere(**change):
    item = {"type": "sphere", "centre": [1.0, 0.0, 0.0], "radius": 0.1}
    item.update(change)
    return {"obstacles": [item]}


MALFORMED = [
    ([1, 2], r"a scene must be a JSON object"),
    ("text", r"a scene must be a JSON object"),
    ({"obstacles": [], "colour": "red"}, r"unknown key\(s\) colour; allowed: name, link_radius, obstacles"),
    ({}, r"missing key obstacles"),
    ({"obstacles": {"type": "sphere"}}, r"obstacles must be a list"),
    ({"obstacles": [[1, 2, 3]]}, r"obstacle 0 must be a JSON object"),
    ({"obstacles": [{"centre": [0, 0, 0]}]}, r"obstacle 0 has no type; allowed types: sphere, box, capsule"),
    ({"obstacles": [{"type": "cone"}]}, r"obstacle 0 has type 'cone'; allowed types: sphere, box, capsule"),
    ({"obstacles": [{"type": 3}]}, r"obstacle 0 has type 3; allowed types"),
    ({"obstacles": [{"type": "sphere", "centre": [0, 0, 0]}]}, r"obstacle 0 \(sphere\): missing key\(s\) radius"),
    (_sphere(colour="red"), r"obstacle 0 \(sphere\): unknown key\(s\) colour; a sphere has type, centre, radius"),
    (_sphere(centre=[0, 0]), r"\(sphere\): centre must be a list of 3 finite numbers"),
    (_sphere(centre=[0, 0, 0, 0]), r"centre must be a list of 3 finite numbers"),
    (_sphere(centre="abc"), r"centre must be a list of 3 finite numbers"),
    (_sphere(centre=[0, 0, "1"]), r"centre must be a list of 3 finite numbers"),
    (_sphere(centre=[0, 0, None]), r"centre must be a list of 3 finite numbers"),
    (_sphere(centre=[0, 0, True]), r"centre must be a list of 3 finite numbers"),
    (_sphere(centre=[0, 0, math.nan]), r"centre must be a list of 3 finite numbers"),
    (_sphere(centre=[0, 0, -math.inf]), r"centre must be a list of 3 finite numbers"),
    (_sphere(centre=[0, 0, 10**400]), r"centre must be a list of 3 finite numbers"),
    (_sphere(centre={"x": 0}), r"centre must be a list of 3 finite numbers"),
    (_sphere(radius=0), r"\(sphere\): radius must be a finite number > 0, got 0"),
    (_sphere(radius=-1.0), r"radius must be a finite number > 0"),
    (_sphere(radius=math.inf), r"radius must be a finite number > 0"),
    (_sphere(radius=math.nan), r"radius must be a finite number > 0"),
    (_sphere(radius=True), r"radius must be a finite number > 0, got True"),
    (_sphere(radius="0.1"), r"radius must be a finite number > 0"),
    (_sphere(radius=[0.1]), r"radius must be a finite number > 0"),
    (
        {"obstacles": [{"type": "box", "low": [0, 0, 0], "high": [1, 0, 1]}]},
        r"obstacle 0 \(box\): low must be below high on every axis, got low \[0.0, 0.0, 0.0\] high \[1.0, 0.0, 1.0\]",
    ),
    ({"obstacles": [{"type": "box", "low": [0, 0, 0], "high": [1, 1, -1]}]}, r"low must be below high"),
    ({"obstacles": [{"type": "box", "low": [0, 0, 0]}]}, r"\(box\): missing key\(s\) high"),
    ({"obstacles": [{"type": "capsule", "a": [0, 0, 0], "b": [1, 1, 1]}]}, r"\(capsule\): missing key\(s\) radius"),
    ({"obstacles": [{"type": "capsule", "a": [0, 0, 0], "b": [1, 1], "radius": 1}]}, r"\(capsule\): b must be a list"),
    ({"obstacles": [], "link_radius": -0.01}, r"link_radius must be a finite number >= 0, got -0.01"),
    ({"obstacles": [], "link_radius": math.nan}, r"link_radius must be a finite number >= 0"),
    ({"obstacles": [], "link_radius": math.inf}, r"link_radius must be a finite number >= 0"),
    ({"obstacles": [], "link_radius": False}, r"link_radius must be a finite number >= 0, got False"),
    ({"obstacles": [], "link_radius": "0.05"}, r"link_radius must be a finite number >= 0"),
    ({"obstacles": [], "link_radius": None}, r"link_radius must be a finite number >= 0"),
    ({"obstacles": [], "name": 3}, r"name must be a string, got 3"),
]


@pytest.mark.parametrize(("data", "match"), MALFORMED)
def test_malformed_scenes_are_refused(data, match):
    with pytest.raises(ValueError, match=match) as info:
        Scene.from_dict(data, "my/scene.json")
    message = str(info.value)
    assert message.startswith("my/scene.json: ") and "\n" not in message


def test_errors_name_the_obstacle_index():
    good = {"type": "sphere", "centre": [1, 0, 0], "radius": 0.1}
    bad = {"type": "box", "low": [0, 0, 0], "high": [1, 1, 0]}
    with pytest.raises(ValueError, match=r"^scene: obstacle 2 \(box\): low must be below high"):
        Scene.from_dict({"obstacles": [good, good, bad, good]})


def test_constructors_validate():
    with pytest.raises(ValueError, match="centre must be a list of 3"):
        Sphere((0.0, 0.0), 1.0)
    with pytest.raises(ValueError, match="radius must be a finite number > 0"):
        Capsule((0, 0, 0), (0, 0, 1), 0.0)
    with pytest.raises(ValueError, match="low must be below high"):
        Box((0, 0, 0), (0, 1, 1))
    with pytest.raises(ValueError, match="link_radius must be a finite number >= 0"):
        Scene(link_radius=-1.0)
    with pytest.raises(TypeError, match="obstacle 1 must be a Sphere, Box or Capsule"):
        Scene((Sphere((0, 0, 0), 1.0), "box"))
    assert Scene([Sphere((0, 0, 0), 1)]).obstacles == (Sphere((0.0, 0.0, 0.0), 1.0),)


def test_load_reports_broken_files(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text('{\n  "obstacles": [\n    {"type": "sphere",}\n  ]\n}\n')
    with pytest.raises(ValueError, match=rf"^{re.escape(str(path))}:3: invalid JSON"):
        Scene.load(path)
    path.write_text("")
    with pytest.raises(ValueError, match=rf"^{re.escape(str(path))}:1: invalid JSON"):
        Scene.load(path)
    path.write_bytes(b'{"obstacles": [], "name": "\xff"}')
    with pytest.raises(ValueError, match=rf"^{re.escape(str(path))}: not UTF-8"):
        Scene.load(path)
    path.write_text('{"obstacles": [{"type": "sphere", "centre": [NaN, 0, 0], "radius": 1}]}')
    with pytest.raises(ValueError, match=rf"^{re.escape(str(path))}: obstacle 0 \(sphere\): centre must be"):
        Scene.load(path)
    path.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(ValueError, match=re.escape(str(path))):
        Scene.load(path)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        Scene.load(tmp_path / "missing.json")
    with pytest.raises(IsADirectoryError):
        Scene.load(tmp_path)


# ---------------------------------------------------------------------------------- random scenes
def _centre(o) -> np.ndarray:
    if isinstance(o, Sphere):
        return np.array(o.centre)
    if isinstance(o, Box):
        return (np.array(o.low) + np.array(o.high)) / 2
    return (np.array(o.a) + np.array(o.b)) / 2


def test_random_obstacles_are_seeded_by_the_generator():
    state = torch.random.get_rng_state()
    one = random_obstacles(torch.Generator().manual_seed(11), 20)
    assert one == random_obstacles(torch.Generator().manual_seed(11), 20)
    assert one != random_obstacles(torch.Generator().manual_seed(12), 20)
    assert torch.equal(torch.random.get_rng_state(), state)  # the global generator is untouched
    assert random_obstacles(torch.Generator().manual_seed(11), 0) == ()


@pytest.mark.parametrize("reach", [1.4, 1.0])
def test_random_obstacles_lie_in_the_shell(reach):
    eps = 1e-12
    obstacles = random_obstacles(torch.Generator().manual_seed(2), 300, reach=reach)
    assert len(obstacles) == 300
    assert {type(o) for o in obstacles} == {Sphere, Box, Capsule}
    for o in obstacles:
        c = _centre(o)
        assert 0.5 - eps <= np.linalg.norm(c) <= reach + eps
        assert -0.6 - eps <= c[2] <= 1.0 + eps
        if isinstance(o, Sphere):
            assert 0.08 <= o.radius <= 0.2
        elif isinstance(o, Box):
            assert np.all((np.array(o.high) - o.low >= 0.1 - eps) & (np.array(o.high) - o.low <= 0.35 + eps))
        else:
            assert o.a[:2] == o.b[:2] and o.a[2] < o.b[2]  # vertical poles
            assert 0.3 - eps <= o.b[2] - o.a[2] <= 0.8 + eps and 0.04 <= o.radius <= 0.08
        assert o not in ()  # hashable
    shoulder = torch.zeros(1, 1, 2, 3)
    assert (Scene(obstacles).distances(shoulder) > 0).all()  # no obstacle holds the shoulder
    only = random_obstacles(torch.Generator().manual_seed(2), 30, kinds=("box",))
    assert all(isinstance(o, Box) for o in only)
    with pytest.raises(ValueError, match="kinds"):
        random_obstacles(torch.Generator(), 3, kinds=("cone",))
    with pytest.raises(ValueError, match="count"):
        random_obstacles(torch.Generator(), -1)


# ------------------------------------------------------------------------------------------- CUDA
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_distances_on_cuda_match_cpu():
    gen = torch.Generator().manual_seed(4)
    scene = Scene(random_obstacles(gen, 15) + (Capsule((0.5, 0, -1), (0.5, 0, 1), 0.05),))
    theta = (torch.rand(500, 3, generator=gen) * 2 - 1) * math.pi
    links = arm_links(Arm(), theta)
    for dtype, tol in ((torch.float64, 1e-12), (torch.float32, 1e-5)):
        cpu = scene.distances(links.to(dtype))
        gpu = scene.distances(links.to(dtype).cuda())
        assert gpu.device.type == "cuda" and gpu.dtype == dtype
        torch.testing.assert_close(gpu.cpu(), cpu, rtol=0, atol=tol)
        torch.testing.assert_close(scene.clearance(links.cuda()).cpu(), scene.clearance(links), rtol=0, atol=1e-12)
