"""OMPL's RRT-Connect in a robot's joint space: the sampling-based baseline for the diffusion planner.

A robotics user planning a collision-free motion in joint space would reach for OMPL's RRT-Connect followed by
OMPL's path simplifier. :func:`rrt_connect` runs exactly that, through OMPL's own Python bindings (the ``ompl``
2.x package from PyPI), on the same collision checker the diffusion planner is given: a batched numpy callable
``valid(states) -> bool`` over ``(B, n)`` joint configurations. It is the baseline our planner is compared
against on the same scenes.

The OMPL calls, in order (``ob = ompl.base``, ``og = ompl.geometric``, ``ou = ompl.util``):

* ``ou.RNG.setSeed(seed + 1)`` before anything is built (OMPL ignores seed 0), so a seed gives the same path;
* ``ob.RealVectorStateSpace(n)`` with ``ob.RealVectorBounds(n)`` (``.low``, ``.high``) and ``setBounds``;
* ``og.SimpleSetup(space)``, ``setStateValidityChecker(callable)`` (one OMPL state at a time),
  ``getSpaceInformation().setStateValidityCheckingResolution(resolution)``,
  ``setStartAndGoalStates(start, goal)`` with states from ``space.allocState()``;
* ``og.RRTConnect(si)`` (``setRange`` when given), ``setPlanner``, ``solve(time_limit)``;
* ``haveExactSolutionPath()``; ``simplifySolution()`` (duration 0: ``PathSimplifier.simplifyMax``);
* ``getSolutionPath().getStates()``, each read back with ``state[0:n]``.

OMPL's console logging is turned down to warnings when OMPL is first used here, so queries print nothing.

``ompl`` is an optional dependency: it is imported on the first call of :func:`rrt_connect`, and
:func:`path_length` and :func:`densify` (used to compare any planners' paths) need only numpy.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from pda import Status

_OMPL: tuple[Any, Any, Any] | None = None


def _ompl() -> tuple[Any, Any, Any]:
    """``(ompl.base, ompl.geometric, ompl.util)``, imported once, with OMPL's log level set to warnings."""
    global _OMPL
    if _OMPL is None:
        try:
            from ompl import base as ob
            from ompl import geometric as og
            from ompl import util as ou
        except ImportError as e:  # pragma: no cover - depends on the environment
            raise ImportError("rrt_connect needs OMPL's Python bindings: pip install 'ompl>=2'") from e
        ou.setLogLevel(ou.LOG_WARN)
        _OMPL = (ob, og, ou)
    return _OMPL


@dataclass
class JointPath:
    """A joint-space path from :func:`rrt_connect`.

    Attributes:
        status: ``REACHED`` when a collision-free path joins start and goal; ``UNREACHABLE`` when no
            exact solution was found within the time limit; ``COLLISION`` in the (not expected) case that
            OMPL's path fails the numpy re-check of its segments at the checking resolution.
        states: ``(N, n)`` waypoints from start to goal (simplified unless asked not to); ``(1, n)`` ``[start]``
            when unreachable.
        seconds: wall time of the query: OMPL setup, solve and simplification (not the input checks).
        length: Euclidean joint-space length of ``states`` in rad (0 when unreachable).
    """

    status: Status
    states: np.ndarray
    seconds: float
    length: float

    def to_dict(self) -> dict:
        """A JSON-ready dict: ``status``, ``states`` (list of lists), ``seconds``, ``length``."""
        return {
            "status": self.status,
            "states": np.asarray(self.states, dtype=np.float64).tolist(),
            "seconds": float(self.seconds),
            "length": float(self.length),
        }


def path_length(states: np.ndarray) -> float:
    """Euclidean length of the polyline through ``states``.

    Args:
        states: ``(N, n)`` points; ``N`` may be 0 or 1 (length 0).

    Returns:
        The sum of the distances between consecutive points.

    Example:
        >>> path_length(np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 5.0]]))
        6.0
    """
    states = _as_polyline(states)
    if len(states) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(states, axis=0), axis=1).sum())


def densify(states: np.ndarray, step: float) -> np.ndarray:
    """Points along the polyline through ``states``, consecutive ones no farther apart than ``step``.

    Each segment of length ``d`` is cut into ``max(1, ceil(d / step))`` equal pieces, so every waypoint (the
    first and the last included) is kept and the points lie in order along the path.

    Args:
        states: ``(N, n)`` waypoints, ``N ≥ 1``.
        step: the largest distance between consecutive output points, > 0.

    Returns:
        ``(M, n)`` float64 points, ``M ≥ N``.

    Raises:
        ValueError: when ``states`` is empty or not 2-D, or ``step`` is not a positive number.

    Example:
        >>> densify(np.array([[0.0, 0.0], [1.0, 0.0]]), 0.4)
        array([[0.        , 0.        ],
               [0.33333333, 0.        ],
               [0.66666667, 0.        ],
               [1.        , 0.        ]])
    """
    states = _as_polyline(states)
    if len(states) == 0:
        raise ValueError("densify needs at least one state")
    if not (math.isfinite(step) and step > 0):
        raise ValueError(f"step must be a positive number, got {step}")
    pieces = [states[:1]]
    for a, b in zip(states[:-1], states[1:]):
        m = max(1, math.ceil(float(np.linalg.norm(b - a)) / step))
        t = np.arange(1, m + 1, dtype=np.float64)[:, None] / m
        seg = a + t * (b - a)
        seg[-1] = b  # exactly the waypoint, not a rounded copy
        pieces.append(seg)
    return np.concatenate(pieces, axis=0)


def _as_polyline(states: np.ndarray) -> np.ndarray:
    states = np.asarray(states, dtype=np.float64)
    if states.ndim != 2:
        raise ValueError(f"states must be (N, n), got shape {states.shape}")
    return states


def _check_valid_output(out: Any, batch: int) -> np.ndarray:
    out = np.asarray(out)
    if out.shape != (batch,):
        raise ValueError(f"valid must return a ({batch},) array of bools for {batch} states, got shape {out.shape}")
    return out.astype(bool)


def _as_query(
    start: ArrayLike, goal: ArrayLike, low: ArrayLike, high: ArrayLike
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``start, goal, low, high`` as float64 ``(n,)`` arrays, checked: finite, ``low < high``, the ends inside."""
    low = np.asarray(low, dtype=np.float64)
    high = np.asarray(high, dtype=np.float64)
    if low.ndim != 1 or low.size == 0 or high.shape != low.shape:
        raise ValueError(f"low and high must both be (n,) with n >= 1, got shapes {low.shape} and {high.shape}")
    n = low.size
    start = np.asarray(start, dtype=np.float64)
    goal = np.asarray(goal, dtype=np.float64)
    for name, q in (("start", start), ("goal", goal)):
        if q.shape != (n,):
            raise ValueError(f"{name} must have shape ({n},) like the bounds, got {q.shape}")
    for name, q in (("low", low), ("high", high), ("start", start), ("goal", goal)):
        if not np.isfinite(q).all():
            raise ValueError(f"{name} contains NaN or inf: {q}")
    if not (low < high).all():
        raise ValueError(f"low must be below high in every joint, got low={low}, high={high}")
    for name, q in (("start", start), ("goal", goal)):
        if ((q < low) | (q > high)).any():
            raise ValueError(f"{name} {q} is outside the bounds [{low}, {high}]")
    return start, goal, low, high


def _check_settings(time_limit: float, seed: int, resolution: float, range: float | None) -> None:
    """Check :func:`rrt_connect`'s ``time_limit``, ``seed``, ``resolution`` and ``range``."""
    if not (math.isfinite(float(time_limit)) and time_limit > 0):
        raise ValueError(f"time_limit must be a positive number of seconds, got {time_limit}")
    if not (isinstance(seed, (int, np.integer)) and 0 <= seed <= 2**32 - 2):
        raise ValueError(f"seed must be an integer in [0, 2**32 - 2], got {seed}")
    if not (math.isfinite(resolution) and 0 < resolution <= 1):
        raise ValueError(f"resolution must be in (0, 1] (a fraction of the space's extent), got {resolution}")
    if range is not None and not (math.isfinite(range) and range > 0):
        raise ValueError(f"range must be a positive distance or None, got {range}")


def _check_ends(valid: Callable[[np.ndarray], np.ndarray], start: np.ndarray, goal: np.ndarray) -> None:
    """Check that ``valid`` accepts ``start`` and ``goal`` (one batch of 2)."""
    ends_ok = _check_valid_output(valid(np.stack([start, goal])), 2)
    if not ends_ok[0]:
        raise ValueError(f"start {start} is in collision (valid(start) is False)")
    if not ends_ok[1]:
        raise ValueError(f"goal {goal} is in collision (valid(goal) is False)")


def _simple_setup(
    ob: Any, og: Any, valid: Callable[[np.ndarray], np.ndarray], start: np.ndarray, goal: np.ndarray,
    low: np.ndarray, high: np.ndarray, resolution: float, range: float | None,
) -> Any:  # fmt: skip
    """OMPL's ``SimpleSetup`` for the query, ready to ``solve``: the bounded ``RealVectorStateSpace``, the
    checker ``valid`` at ``resolution``, the start and goal states and an ``RRTConnect`` planner."""
    n = low.size
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    bounds.low = low.tolist()
    bounds.high = high.tolist()
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)

    def check(state) -> bool:
        return bool(_check_valid_output(valid(np.array([state[0:n]], dtype=np.float64)), 1)[0])

    ss.setStateValidityChecker(check)
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(float(resolution))
    s, g = space.allocState(), space.allocState()
    s[0:n] = start.tolist()  # RealVectorStateType takes slices with explicit bounds only
    g[0:n] = goal.tolist()
    ss.setStartAndGoalStates(s, g)
    planner = og.RRTConnect(si)
    if range is not None:
        planner.setRange(float(range))
    ss.setPlanner(planner)
    return ss


def rrt_connect(
    valid: Callable[[np.ndarray], np.ndarray],
    start: ArrayLike,
    goal: ArrayLike,
    low: ArrayLike,
    high: ArrayLike,
    *,
    time_limit: float = 1.0,
    seed: int = 0,
    resolution: float = 0.005,
    simplify: bool = True,
    range: float | None = None,
) -> JointPath:
    """Plan a collision-free joint-space path with OMPL's RRT-Connect and OMPL's path simplifier.

    A fresh ``SimpleSetup`` is built for every query on a ``RealVectorStateSpace(n)`` bounded by ``low``,
    ``high``. OMPL calls the checker one state at a time; each is passed to ``valid`` as a ``(1, n)`` array.
    OMPL checks a motion at points no farther apart than ``resolution × extent``, ``extent = ‖high − low‖``.

    Only an *exact* solution counts as reaching the goal (RRT-Connect's approximate solutions, which stop
    short of the goal, are "unreachable"). The path is then simplified (``simplifySolution``: shortcutting,
    vertex reduction and collapsing, run to OMPL's fixed maximum) and **re-checked in numpy**: every segment is
    densified at ``resolution × extent`` (:func:`densify`) and all points are passed to ``valid`` in one batch.
    A path failing that check is returned with status ``COLLISION`` (OMPL checks the same points, so this
    is not expected); a path not running from ``start`` to ``goal`` (to 1e-9) counts as unreachable.

    The query is deterministic for a fixed ``seed`` (OMPL's global seed generator is re-seeded before any
    OMPL object is built; OMPL's RRT-Connect runs single-threaded), as long as the solution is found before
    the time limit.

    Args:
        valid: ``valid(states)`` for ``(B, n)`` float64 configurations returns ``(B,)`` bools, True where
            collision-free.
        start: ``(n,)`` start configuration.
        goal: ``(n,)`` goal configuration.
        low: ``(n,)`` lower joint bounds.
        high: ``(n,)`` upper joint bounds, each above ``low``.
        time_limit: seconds RRT-Connect may search, > 0.
        seed: integer in ``[0, 2³² − 2]``; OMPL is seeded with ``seed + 1`` (it ignores 0).
        resolution: OMPL's state-validity-checking resolution, a fraction of the space's extent in ``(0, 1]``.
        simplify: simplify the solution with OMPL's path simplifier (otherwise the raw RRT-Connect path).
        range: RRT-Connect's maximum extension length (rad); ``None`` lets OMPL choose (20 % of the extent).

    Returns:
        The :class:`JointPath`.

    Raises:
        ValueError: on bad inputs: shapes, NaN, bounds, start or goal outside the bounds or in collision,
            time limit, seed, resolution or range.
    """
    start, goal, low, high = _as_query(start, goal, low, high)
    _check_settings(time_limit, seed, resolution, range)
    _check_ends(valid, start, goal)
    n = low.size

    ob, og, ou = _ompl()
    t0 = time.perf_counter()
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)  # re-seeding after the first query logs an error that does not apply here
    ou.RNG.setSeed(int(seed) + 1)
    ou.setLogLevel(level)
    ss = _simple_setup(ob, og, valid, start, goal, low, high, resolution, range)
    ss.solve(float(time_limit))
    if not ss.haveExactSolutionPath():
        return JointPath(Status.UNREACHABLE, start[None].copy(), time.perf_counter() - t0, 0.0)
    if simplify:
        ss.simplifySolution()
    states = np.array([st[0:n] for st in ss.getSolutionPath().getStates()], dtype=np.float64).reshape(-1, n)
    seconds = time.perf_counter() - t0
    if not (np.allclose(states[0], start, rtol=0, atol=1e-9) and np.allclose(states[-1], goal, rtol=0, atol=1e-9)):
        return JointPath(
            Status.UNREACHABLE, start[None].copy(), seconds, 0.0
        )  # a guard: exact solutions end at the goal

    step = resolution * float(np.linalg.norm(high - low))
    dense = densify(states, step)
    ok = _check_valid_output(valid(dense), len(dense)).all()
    return JointPath(Status.REACHED if ok else Status.COLLISION, states, seconds, path_length(states))
