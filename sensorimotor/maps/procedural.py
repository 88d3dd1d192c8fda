"""Built-in procedural maps, seeded: rooms, mazes and random blocks.

All randomness comes from ``np.random.default_rng(seed)`` (or the generator passed as ``seed``),
so the same seed gives the same map. The free cells of every map form one connected component
under 8-neighbour moves without corner cutting; without corner cutting that is the same as
4-neighbour connectivity (a diagonal move needs both axis cells it passes to be free), which is
what :func:`keep_largest_component` labels.

Example:
    >>> grid = make_map("rooms", 20, seed=1, room=5)
    >>> grid
    GridMap('rooms-20-seed1', 20x20, 280 free cells)
    >>> bool((grid.free == rooms(20, 20, room=5, seed=1).free).all())
    True
"""

from __future__ import annotations

import inspect
from collections.abc import Callable

import numpy as np
from scipy import ndimage

from pda import checks, memory
from sensorimotor.maps.grid import GridMap

__all__ = ["MAPS", "blocks", "keep_largest_component", "make_map", "maze", "random_free_pair", "rooms"]

Seed = int | np.random.Generator

_FOUR = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], bool)


def _name(kind: str, width: int, height: int, seed: Seed) -> str:
    size = f"{width}" if width == height else f"{width}x{height}"
    return f"{kind}-{size}" + (f"-seed{seed}" if not isinstance(seed, np.random.Generator) else "")


def keep_largest_component(free: np.ndarray) -> np.ndarray:
    """``(H, W)`` copy of the free mask with only its largest connected component left free.

    Connectivity is 8 moves without corner cutting (= 4-neighbour); ties go to the component
    met first in row-major order.
    """
    labels, count = ndimage.label(free, structure=_FOUR)
    if count <= 1:
        return free.copy()
    sizes = np.bincount(labels.ravel())[1:]
    return labels == 1 + int(np.argmax(sizes))


def _spans(total: int, pitch: int) -> list[tuple[int, int]]:
    """Split ``[0, total)`` into rooms ``[a, b)`` separated (and bordered) by one-cell walls.

    ``n = (total - 1) // (pitch + 1)`` rooms; the cells left over widen the rooms evenly.
    """
    n = (total - 1) // (pitch + 1)
    widths = np.full(n, (total - 1 - n) // n)
    widths[: (total - 1 - n) % n] += 1
    starts = 1 + np.concatenate([[0], np.cumsum(widths + 1)[:-1]])
    return [(int(a), int(a + w)) for a, w in zip(starts, widths)]


def rooms(width: int = 32, height: int = 32, room: int = 8, door: int = 2, seed: Seed = 0) -> GridMap:
    """A grid of rooms separated by one-cell walls, every wall between neighbours with a door.

    Like Moving AI's ``room-32-32-4`` maps: an outer wall, rooms of ``room`` cells (a little
    larger when the size does not divide evenly) and in each wall between two adjacent rooms one
    door of ``door`` cells at a random position, so all rooms are connected.

    Args:
        width: map width ``W`` (>= ``room + 2``).
        height: map height ``H`` (>= ``room + 2``).
        room: the rooms' inner size in cells (>= 1).
        door: door width in cells, 1..``room``.
        seed: an integer seed or a ``np.random.Generator``.

    Returns:
        The map, ``free`` of shape ``(H, W)``.
    """
    room = checks.count("room", room, 1)
    door = checks.count("door", door, 1)
    if door > room:
        raise ValueError(f"door ({door}) cannot be wider than the rooms ({room})")
    for name, size in (("width", width), ("height", height)):
        if checks.count(name, size, 2) < room + 2:
            raise ValueError(
                f"{name} {size} is too small for rooms of {room} cells: need at least room + 2 = {room + 2}"
            )
    rng = np.random.default_rng(seed)
    xs, ys = _spans(width, room), _spans(height, room)
    free = np.zeros((height, width), bool)
    for y0, y1 in ys:
        for x0, x1 in xs:
            free[y0:y1, x0:x1] = True
    for y0, y1 in ys:  # doors in the vertical walls, between horizontal neighbours
        for _, a1 in xs[:-1]:  # the wall right of each room but the last
            d = y0 + int(rng.integers(y1 - y0 - door + 1))
            free[d : d + door, a1] = True
    for _, a1 in ys[:-1]:  # doors in the horizontal walls, below each room row but the last
        for x0, x1 in xs:
            d = x0 + int(rng.integers(x1 - x0 - door + 1))
            free[a1, d : d + door] = True
    return GridMap(keep_largest_component(free), _name("rooms", width, height, seed))


def maze(width: int = 32, height: int = 32, corridor: int = 2, seed: Seed = 0) -> GridMap:
    """A perfect maze (randomised depth-first search) with corridors of ``corridor`` cells.

    The lattice has ``(W - 1) // (corridor + 1)`` by ``(H - 1) // (corridor + 1)`` cells of
    ``corridor x corridor`` free cells, walls of one cell and an outer wall (thicker on the right
    and bottom when the size does not divide evenly). A perfect maze has exactly one path
    between any two lattice cells.

    Args:
        width: map width ``W`` (>= ``2 * corridor + 3``: at least two lattice cells).
        height: map height ``H`` (>= ``2 * corridor + 3``).
        corridor: corridor width in cells (>= 1).
        seed: an integer seed or a ``np.random.Generator``.

    Returns:
        The map, ``free`` of shape ``(H, W)``.
    """
    corridor = checks.count("corridor", corridor, 1)
    least = 2 * corridor + 3
    for name, size in (("width", width), ("height", height)):
        if checks.count(name, size, 2) < least:
            raise ValueError(
                f"{name} {size} is too small for a maze with corridors of {corridor} cells: "
                f"need at least 2 * corridor + 3 = {least}"
            )
    rng = np.random.default_rng(seed)
    p = corridor + 1
    nx, ny = (width - 1) // p, (height - 1) // p
    free = np.zeros((height, width), bool)
    for j in range(ny):
        for i in range(nx):
            free[1 + j * p : 1 + j * p + corridor, 1 + i * p : 1 + i * p + corridor] = True
    visited = np.zeros((ny, nx), bool)
    visited[0, 0] = True
    stack = [(0, 0)]
    while stack:
        i, j = stack[-1]
        options = [
            (i + di, j + dj)
            for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))
            if 0 <= i + di < nx and 0 <= j + dj < ny and not visited[j + dj, i + di]
        ]
        if not options:
            stack.pop()
            continue
        a, b = options[int(rng.integers(len(options)))]
        visited[b, a] = True
        stack.append((a, b))
        if a != i:  # open the wall column between (i, j) and (a, j)
            wx = 1 + max(i, a) * p - 1
            free[1 + j * p : 1 + j * p + corridor, wx] = True
        else:
            wy = 1 + max(j, b) * p - 1
            free[wy, 1 + i * p : 1 + i * p + corridor] = True
    return GridMap(keep_largest_component(free), _name("maze", width, height, seed))


def blocks(
    width: int = 32, height: int = 32, density: float = 0.2, seed: Seed = 0, block: int = 1, border: bool = False
) -> GridMap:
    """Random obstacles at a given density, then only the largest free component kept.

    With ``block = 1`` exactly ``round(density * cells)`` distinct cells become obstacles (like
    Moving AI's ``random-32-32-20``); with ``block > 1`` random ``block x block`` squares
    (overlapping, clipped at the edges) are dropped until the obstacle fraction reaches
    ``density``. Isolated pockets then become obstacles too, so the final free fraction is
    at most ``1 - density``.

    Args:
        width: map width ``W`` (>= 2).
        height: map height ``H`` (>= 2).
        density: obstacle fraction, in [0, 0.9], of the cells inside the border.
        seed: an integer seed or a ``np.random.Generator``.
        block: obstacle square size in cells (>= 1).
        border: also wall in the map with a one-cell outer wall.

    Returns:
        The map, ``free`` of shape ``(H, W)``.
    """
    block = checks.count("block", block, 1)
    if isinstance(density, bool) or not isinstance(density, (int, float, np.floating, np.integer)):
        raise ValueError(f"density must be a number in [0, 0.9], got {density!r}")
    if not 0.0 <= float(density) <= 0.9:
        raise ValueError(f"density must lie in [0, 0.9], got {density}")
    least = 3 if border else 2
    for name, size in (("width", width), ("height", height)):
        if checks.count(name, size, 2) < least:
            raise ValueError(f"{name} {size} is too small for a map with a border: need at least 3")
    rng = np.random.default_rng(seed)
    b = 1 if border else 0
    inner = np.ones((height - 2 * b, width - 2 * b), bool)
    h, w = inner.shape
    if block == 1:
        cells = rng.choice(inner.size, size=int(round(float(density) * inner.size)), replace=False)
        inner.flat[cells] = False
    else:
        target = float(density) * inner.size
        while inner.size - inner.sum() < target:
            y, x = int(rng.integers(-block + 1, h)), int(rng.integers(-block + 1, w))
            inner[max(y, 0) : y + block, max(x, 0) : x + block] = False
    free = np.zeros((height, width), bool)
    free[b : height - b, b : width - b] = inner
    if not free.any():
        raise ValueError(f"density {density} left no free cell on the {width}x{height} map; lower it")
    return GridMap(keep_largest_component(free), _name("blocks", width, height, seed))


MAPS: dict[str, Callable[..., GridMap]] = {"rooms": rooms, "maze": maze, "blocks": blocks}
"""The procedural map kinds, by name."""


def make_map(kind: str, size: int = 32, seed: Seed = 0, **options) -> GridMap:
    """A square procedural map: ``MAPS[kind](width=size, height=size, seed=seed, **options)``.

    Raises:
        ValueError: an unknown kind or option, or parameters the kind refuses.
    """
    checks.choice("map kind", kind, tuple(MAPS))
    if isinstance(size, int):  # the kinds check the size itself
        memory.require(16 * size * size, f"a {size}×{size} procedural map", "use a smaller size")  # measured peak
    allowed = [p for p in inspect.signature(MAPS[kind]).parameters if p not in ("width", "height", "seed")]
    for key in options:
        if key not in allowed:
            raise ValueError(f"unknown option {key!r} for map kind {kind!r}; allowed: {', '.join(allowed)}")
    return MAPS[kind](width=size, height=size, seed=seed, **options)


def random_free_pair(grid: GridMap, rng: Seed) -> tuple[tuple[int, int], tuple[int, int]]:
    """Two distinct free cells ``(x, y)`` of ``grid``, drawn uniformly with the generator ``rng``.

    Raises:
        ValueError: the map has fewer than two free cells.
    """
    ys, xs = np.nonzero(grid.free)
    if len(xs) < 2:
        raise ValueError(f"map {grid.name!r} has {len(xs)} free cell; two distinct cells are needed")
    i, j = np.random.default_rng(rng).choice(len(xs), size=2, replace=False)
    return (int(xs[i]), int(ys[i])), (int(xs[j]), int(ys[j]))
