"""OMPL's RRT-Connect baseline (sensorimotor.ompl_planner): paths join start and goal, avoid obstacles, are near
the shortest, are reproducible for a seed; unreachable goals and bad inputs are reported."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sensorimotor.ompl_planner import JointPath, densify, path_length, rrt_connect

LOW2, HIGH2 = np.array([-1.0, -1.0]), np.array([1.0, 1.0])
START2, GOAL2 = np.array([-0.8, 0.0]), np.array([0.8, 0.0])


def wall(top: float = 0.6):
    """Valid outside the rectangle x ∈ [−0.1, 0.1], y ∈ [−1, top]."""

    def valid(q: np.ndarray) -> np.ndarray:
        assert q.ndim == 2 and q.shape[1] == 2 and q.dtype == np.float64
        return ~((np.abs(q[:, 0]) <= 0.1) & (q[:, 1] >= -1.0) & (q[:, 1] <= top))

    return valid


def sphere(q: np.ndarray) -> np.ndarray:
    """Valid outside the ball of radius 2 about the origin."""
    return np.linalg.norm(q, axis=1) > 2.0


def _step(resolution: float, low: np.ndarray, high: np.ndarray) -> float:
    return resolution * float(np.linalg.norm(high - low))


def test_path_length_hand_computed():
    assert path_length(np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 5.0], [0.0, 1.0]])) == pytest.approx(11.0)
    assert path_length(np.array([[1.0, 2.0, 3.0]])) == 0.0
    assert path_length(np.zeros((0, 3))) == 0.0
    with pytest.raises(ValueError, match=r"\(N, n\)"):
        path_length(np.zeros(3))


def test_densify_hand_computed():
    pts = densify(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.5]]), 0.3)
    # the 1-long segment in ceil(1/0.3) = 4 pieces, the 0.5-long one in ceil(0.5/0.3) = 2
    expected = np.array([[0, 0], [0.25, 0], [0.5, 0], [0.75, 0], [1, 0], [1, 0.25], [1, 0.5]])
    np.testing.assert_allclose(pts, expected, atol=1e-15)
    assert np.array_equal(pts[0], [0.0, 0.0]) and np.array_equal(pts[-1], [1.0, 0.5])
    # exact multiples are not split further; a single state stays as it is
    np.testing.assert_allclose(densify(np.array([[0.0], [1.0]]), 0.5), [[0.0], [0.5], [1.0]])
    np.testing.assert_array_equal(densify(np.array([[2.0, 3.0]]), 0.1), [[2.0, 3.0]])
    with pytest.raises(ValueError, match="step"):
        densify(np.array([[0.0], [1.0]]), 0.0)


def test_densify_spacing_and_length():
    rng = np.random.default_rng(0)
    states = rng.normal(size=(7, 4))
    pts = densify(states, 0.07)
    gaps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    assert gaps.max() <= 0.07 + 1e-12
    assert path_length(pts) == pytest.approx(path_length(states))


def test_wall_2d_reaches_goal_near_shortest():
    pytest.importorskip("ompl")
    valid = wall()
    path = rrt_connect(valid, START2, GOAL2, LOW2, HIGH2, time_limit=1.0, seed=0)
    assert isinstance(path, JointPath)
    assert path.status == "reached goal"
    assert path.states.ndim == 2 and path.states.shape[1] == 2 and len(path.states) >= 3
    np.testing.assert_array_equal(path.states[0], START2)
    np.testing.assert_array_equal(path.states[-1], GOAL2)
    assert valid(densify(path.states, _step(0.005, LOW2, HIGH2))).all()
    assert path.length == pytest.approx(path_length(path.states))
    # shortest: around the wall's top end, via its corners (−0.1, 0.6) and (0.1, 0.6)
    shortest = 2 * math.hypot(0.8 - 0.1, 0.6) + 0.2
    # the path may shave a corner by less than one checking step; cutting through the wall is ~0.4 shorter
    assert path.length >= shortest - 1e-3
    assert path.length <= 1.5 * shortest
    assert 0 < path.seconds < 1.5
    d = path.to_dict()
    assert d["status"] == "reached goal" and d["states"][0] == [-0.8, 0.0] and d["length"] == path.length


def test_sphere_3d_reaches_goal_and_valid():
    pytest.importorskip("ompl")
    low, high = np.full(3, -np.pi), np.full(3, np.pi)
    start, goal = np.full(3, -2.8), np.full(3, 2.8)
    assert not sphere(np.linspace(start, goal, 101)).all()  # the straight line is blocked
    path = rrt_connect(sphere, start, goal, low, high, time_limit=2.0, seed=1)
    assert path.status == "reached goal"
    np.testing.assert_array_equal(path.states[0], start)
    np.testing.assert_array_equal(path.states[-1], goal)
    assert sphere(densify(path.states, _step(0.005, low, high))).all()
    assert path.length >= np.linalg.norm(goal - start)


def test_unreachable_when_wall_closes_square():
    pytest.importorskip("ompl")
    path = rrt_connect(wall(top=1.0), START2, GOAL2, LOW2, HIGH2, time_limit=0.2, seed=0)
    assert path.status == "unreachable"
    np.testing.assert_array_equal(path.states, START2[None])
    assert path.length == 0.0
    assert 0.15 < path.seconds < 1.0


def test_same_seed_same_path():
    pytest.importorskip("ompl")
    a = rrt_connect(wall(), START2, GOAL2, LOW2, HIGH2, seed=7)
    other = rrt_connect(wall(), START2, GOAL2, LOW2, HIGH2, seed=8)  # a different query in between
    b = rrt_connect(wall(), START2, GOAL2, LOW2, HIGH2, seed=7)
    assert a.status == b.status == other.status == "reached goal"
    np.testing.assert_array_equal(a.states, b.states)
    assert not (a.states.shape == other.states.shape and np.array_equal(a.states, other.states))


def test_unsimplified_path_is_valid_and_not_shorter():
    pytest.importorskip("ompl")
    raw = rrt_connect(wall(), START2, GOAL2, LOW2, HIGH2, seed=3, simplify=False, range=0.1)
    simple = rrt_connect(wall(), START2, GOAL2, LOW2, HIGH2, seed=3, range=0.1)
    assert raw.status == simple.status == "reached goal"
    assert wall()(densify(raw.states, _step(0.005, LOW2, HIGH2))).all()
    # with a range of 0.1 no raw edge is longer than 0.1 (plus rounding)
    assert np.linalg.norm(np.diff(raw.states, axis=0), axis=1).max() <= 0.1 + 1e-9
    assert simple.length <= raw.length + 1e-12 and len(simple.states) <= len(raw.states)


def test_recheck_reports_a_path_ompl_let_through():
    pytest.importorskip("ompl")
    strict = wall()

    def lax(q: np.ndarray) -> np.ndarray:
        """Sees no wall state by state (OMPL's calls, and the start/goal pair); the re-check's batch sees it."""
        return strict(q) if len(q) > 2 else np.ones(len(q), bool)

    path = rrt_connect(lax, START2, GOAL2, LOW2, HIGH2, seed=0)
    assert path.status == "collision"
    np.testing.assert_array_equal(path.states, [START2, GOAL2])  # the straight line, through the wall


def test_one_joint():
    pytest.importorskip("ompl")
    path = rrt_connect(lambda q: np.abs(q[:, 0] - 0.5) > 0.05, [-1.0], [0.2], [-2.0], [2.0], seed=0)
    assert path.status == "reached goal"
    assert path.length == pytest.approx(1.2)  # simplified to the straight segment


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"start": [0.0, 0.0]}, "start .* in collision"),
        ({"goal": [0.05, -0.5]}, "goal .* in collision"),
        ({"start": [-1.5, 0.0]}, "start .* outside the bounds"),
        ({"goal": [0.8, 1.01]}, "goal .* outside the bounds"),
        ({"start": [-0.8, 0.0, 0.0]}, r"start must have shape \(2,\)"),
        ({"goal": [[0.8, 0.0]]}, r"goal must have shape \(2,\)"),
        ({"start": [np.nan, 0.0]}, "start contains NaN"),
        ({"low": [-1.0, 1.0]}, "low must be below high"),
        ({"high": [1.0, 1.0, 1.0]}, "low and high must both be"),
        ({"time_limit": 0.0}, "time_limit"),
        ({"time_limit": float("inf")}, "time_limit"),
        ({"resolution": 0.0}, "resolution"),
        ({"seed": -1}, "seed"),
        ({"range": -0.1}, "range"),
        ({"valid": lambda q: np.ones((len(q), 1), bool)}, r"valid must return a \(2,\) array"),
    ],
)
def test_bad_inputs_raise(kwargs, match):
    args = {"valid": wall(), "start": START2, "goal": GOAL2, "low": LOW2, "high": HIGH2} | kwargs
    valid, start, goal, low, high = (args.pop(k) for k in ("valid", "start", "goal", "low", "high"))
    with pytest.raises(ValueError, match=match):
        rrt_connect(valid, start, goal, low, high, **args)
