"""Map files: Moving AI ``.map`` grids and ``.scen`` scenarios, and occupancy images.

Moving AI grid maps (https://movingai.com/benchmarks/formats.html) are text::

    type octile
    height H
    width W
    map
    <H rows of exactly W characters>

``.`` ``G`` ``S`` are passable; ``@`` ``O`` ``T`` (out of bounds, trees) are obstacles, and so is
``W`` (water, which the benchmarks let only some units cross: here nobody does). Images are read
as grayscale, one pixel per cell (row = y), dark pixels are obstacles. Every parse error names
``path:line`` (1-based) and what was expected.

Example:
    >>> import tempfile, numpy as np
    >>> from sensorimotor.maps.grid import GridMap
    >>> grid = GridMap(np.array([[True, True, False], [True, False, True]]), "tiny")
    >>> with tempfile.TemporaryDirectory() as d:
    ...     _ = write_map(f"{d}/tiny.map", grid)
    ...     back = read_map(f"{d}/tiny.map")
    >>> back, bool((back.free == grid.free).all())
    (GridMap('tiny', 3x2, 4 free cells), True)
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np

from pda.atomic import atomic_write
from sensorimotor.maps.grid import GridMap

__all__ = [
    "FREE_CHARS",
    "IMAGE_SUFFIXES",
    "MAP_SUFFIXES",
    "OBSTACLE_CHARS",
    "Scenario",
    "read_map",
    "read_scen",
    "write_image",
    "write_map",
]

FREE_CHARS = ".GS"
"""Passable Moving AI terrain: ground, ground, swamp."""
OBSTACLE_CHARS = "@OTW"
"""Impassable Moving AI terrain: out of bounds, out of bounds, trees, water (treated as impassable)."""
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".pgm", ".tif", ".tiff")
MAP_SUFFIXES = (".map", *IMAGE_SUFFIXES)

_SCEN_FIELDS = (
    "bucket",
    "map_name",
    "map_width",
    "map_height",
    "start_x",
    "start_y",
    "goal_x",
    "goal_y",
    "optimal_length",
)


def _exists(path: Path, what: str) -> None:
    if not path.exists():
        raise FileNotFoundError(f"{what} file {path} does not exist")
    if path.is_dir():
        raise IsADirectoryError(f"{what} path {path} is a directory, not a file")


def _lines(path: Path) -> list[str]:
    """The file's lines without their ``\\n`` / ``\\r\\n`` ends, trailing blank lines dropped."""
    with open(path, encoding="utf-8", errors="replace", newline="") as f:
        lines = [line.removesuffix("\r") for line in f.read().split("\n")]
    while lines and not lines[-1].strip():
        lines.pop()
    return lines


# ---------------------------------------------------------------------- maps
def read_map(path: str | Path, *, threshold: int = 128) -> GridMap:
    """Read a map file: a Moving AI ``.map`` or an image (``.png .jpg .jpeg .bmp .pgm .tif .tiff``).

    Args:
        path: the file; the map's name is its stem.
        threshold: images only: a pixel is free when its gray value (0..255) is ``>= threshold``
            (dark = obstacle); must lie in 1..255. Colour and alpha images are read as grayscale.

    Returns:
        The :class:`GridMap`, ``free`` of shape ``(H, W)`` (one cell per character or pixel).

    Raises:
        ValueError: unknown suffix, a malformed ``.map`` (message ``"path:line: ..."``), an
            unreadable image, a threshold outside 1..255, or a map without free cells.
        FileNotFoundError: no such file.
    """
    path = Path(path)
    if isinstance(threshold, bool) or not isinstance(threshold, (int, np.integer)) or not 1 <= threshold <= 255:
        raise ValueError(f"threshold must be an integer gray value in 1..255, got {threshold!r}")
    suffix = path.suffix.lower()
    if suffix not in MAP_SUFFIXES:
        raise ValueError(f"cannot read map {path}: unknown suffix {path.suffix!r}; allowed: {', '.join(MAP_SUFFIXES)}")
    _exists(path, "map")
    free = _parse_map(path) if suffix == ".map" else _read_image(path, int(threshold))
    try:
        return GridMap(free, path.stem)
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None


def _parse_map(path: Path) -> np.ndarray:
    """The free cells of a Moving AI ``.map`` file, a boolean array of shape ``(H, W)``."""
    lines = _lines(path)
    h, w = _map_size(path, lines)
    rows = _map_rows(path, lines, h, w)
    chars = np.frombuffer("".join(rows).encode("ascii"), np.uint8).reshape(h, w)
    return np.isin(chars, np.frombuffer(FREE_CHARS.encode("ascii"), np.uint8))


def _map_header(path: Path, lines: list[str], i: int, key: str, expected: str) -> str:
    """The value of header line ``i`` (``key value``, or just ``map``), which must start with ``key``."""
    if i >= len(lines):
        raise ValueError(f"{path}:{i + 1}: expected {expected!r}, found the end of the file")
    words = lines[i].split()
    if not words or words[0] != key or len(words) != (1 if key == "map" else 2):
        raise ValueError(f"{path}:{i + 1}: expected {expected!r}, found {lines[i]!r}")
    return words[-1]


def _map_size(path: Path, lines: list[str]) -> tuple[int, int]:
    """Check the four header lines of a ``.map`` file; returns the stated ``(height, width)``."""
    kind = _map_header(path, lines, 0, "type", "type octile")
    if kind != "octile":
        raise ValueError(f"{path}:1: only 'type octile' maps are supported, found {lines[0]!r}")
    size = {}
    for i, key in ((1, "height"), (2, "width")):
        value = _map_header(path, lines, i, key, f"{key} <positive integer>")
        try:
            size[key] = int(value)
        except ValueError:
            size[key] = 0
        if size[key] <= 0:
            raise ValueError(f"{path}:{i + 1}: {key} must be a positive integer, found {value!r}")
    _map_header(path, lines, 3, "map", "map")
    return size["height"], size["width"]


def _map_rows(path: Path, lines: list[str], h: int, w: int) -> list[str]:
    """The ``h`` map rows after the header, each checked to hold ``w`` known characters, and nothing after."""
    rows = lines[4 : 4 + h]
    allowed = set(FREE_CHARS + OBSTACLE_CHARS)
    for r, row in enumerate(rows):
        line = 5 + r
        if len(row) != w:
            raise ValueError(f"{path}:{line}: row {r} should have width {w} characters, got {len(row)}")
        if not set(row) <= allowed:
            x = next(i for i, c in enumerate(row) if c not in allowed)
            raise ValueError(
                f"{path}:{line}: unknown character {row[x]!r} at x = {x} (column {x + 1}); "
                f"allowed: {FREE_CHARS!r} (free) and {OBSTACLE_CHARS!r} (obstacle)"
            )
    if len(rows) < h:
        raise ValueError(f"{path}:{5 + len(rows)}: expected height {h} rows, found {len(rows)}")
    for i in range(4 + h, len(lines)):
        if lines[i].strip():
            raise ValueError(f"{path}:{i + 1}: unexpected text after the {h} map rows: {lines[i][:40]!r}")
    return rows


def _read_image(path: Path, threshold: int) -> np.ndarray:
    data = np.fromfile(path, np.uint8)
    image = None
    if data.size:
        try:
            image = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE)
        except cv2.error:
            image = None
    if image is None:
        raise ValueError(f"{path} is not a readable image (OpenCV could not decode it)")
    return image >= threshold


def write_map(path: str | Path, grid: GridMap) -> Path:
    """Write ``grid`` as a Moving AI ``.map`` (``.`` free, ``@`` obstacle), atomically.

    Returns:
        The path written.
    """
    rows = np.where(grid.free, ord("."), ord("@")).astype(np.uint8)
    text = f"type octile\nheight {grid.height}\nwidth {grid.width}\nmap\n"
    text += "".join(row.tobytes().decode("ascii") + "\n" for row in rows)

    def write(tmp: str) -> None:
        with open(tmp, "w", encoding="ascii", newline="\n") as f:
            f.write(text)

    return atomic_write(path, write)


def write_image(path: str | Path, grid: GridMap) -> Path:
    """Write ``grid`` as an 8-bit grayscale PNG (free = 255, obstacle = 0), atomically.

    Raises:
        ValueError: ``path`` does not end in ``.png``.
    """
    if Path(path).suffix.lower() != ".png":
        raise ValueError(f"write_image writes PNG files; give a path ending in .png, got {str(path)!r}")
    ok, data = cv2.imencode(".png", np.where(grid.free, 255, 0).astype(np.uint8))
    if not ok:  # pragma: no cover - OpenCV encodes any 8-bit gray image
        raise RuntimeError(f"OpenCV could not encode map {grid.name!r} as PNG")

    def write(tmp: str) -> None:
        Path(tmp).write_bytes(data.tobytes())

    return atomic_write(path, write)


# ----------------------------------------------------------------- scenarios
@dataclass(frozen=True)
class Scenario:
    """One Moving AI scenario: a start, a goal and the benchmark's optimal octile length.

    Attributes:
        bucket: the benchmark's difficulty bucket.
        map_name: the map the scenario is for, as written (may contain a directory).
        width: the map's width ``W`` stated in the scenario.
        height: the map's height ``H`` stated in the scenario.
        start: start cell ``(x, y)``.
        goal: goal cell ``(x, y)``.
        optimal: the shortest octile path length (8 moves, no corner cutting).
    """

    bucket: int
    map_name: str
    width: int
    height: int
    start: tuple[int, int]
    goal: tuple[int, int]
    optimal: float

    def to_dict(self) -> dict:
        """The scenario as JSON-ready data (cells as ``[x, y]`` lists)."""
        data = asdict(self)
        data["start"], data["goal"] = list(self.start), list(self.goal)
        return data


def _basename(name: str) -> str:
    return name.replace("\\", "/").rsplit("/", 1)[-1]


def read_scen(path: str | Path, grid: GridMap | None = None, map_path: str | Path | None = None) -> list[Scenario]:
    """Read a Moving AI ``.scen`` file (``version 1``, then one tab-separated scenario a line).

    Each line holds ``bucket map_name map_width map_height start_x start_y goal_x goal_y
    optimal_length``; tabs separate the fields (whitespace when a line has no tab).

    Args:
        path: the ``.scen`` file.
        grid: if given, every scenario must have the grid's size and free start and goal cells.
        map_path: if given, the basename of every scenario's ``map_name`` must be its basename.

    Returns:
        The scenarios, in file order (at least one).

    Raises:
        ValueError: ``"path:line: ..."`` for a missing version line, a wrong field count, a
            non-numeric field, a negative optimal length, a start or goal outside the stated
            size, or a mismatch with ``grid`` / ``map_path``; also when there is no scenario.
        FileNotFoundError: no such file.
    """
    path = Path(path)
    _exists(path, "scenario")
    lines = _lines(path)
    _check_scen_version(path, lines)
    want_map = _basename(str(map_path)) if map_path is not None else None

    scenarios = []
    for i, text in enumerate(lines[1:], start=2):
        if not text.strip():
            continue
        s = _parse_scen_line(path, i, text)
        _check_scen_map(path, i, s, grid, want_map)
        scenarios.append(s)
    if not scenarios:
        raise ValueError(f"{path}: no scenario: the file holds only its version line")
    return scenarios


def _check_scen_version(path: Path, lines: list[str]) -> None:
    """Check that the first line of a ``.scen`` file is ``version 1``."""
    words = lines[0].split() if lines else []
    if len(words) != 2 or words[0] != "version":
        found = repr(lines[0]) if lines else "the end of the file"
        raise ValueError(f"{path}:1: expected the header 'version 1', found {found}")
    try:
        version = float(words[1])
    except ValueError:
        version = math.nan
    if version != 1.0:
        raise ValueError(f"{path}:1: only scenario version 1 is supported, found {lines[0]!r}")


def _parse_scen_line(path: Path, i: int, text: str) -> Scenario:
    """The scenario on line ``i`` of a ``.scen`` file, its fields checked against each other."""
    fields = [f.strip() for f in text.strip().split("\t")] if "\t" in text else text.split()
    if len(fields) != len(_SCEN_FIELDS):
        raise ValueError(
            f"{path}:{i}: expected {len(_SCEN_FIELDS)} fields ({' '.join(_SCEN_FIELDS)}), found {len(fields)}"
        )
    values = _scen_numbers(path, i, fields)
    optimal = values["optimal_length"]
    if not (math.isfinite(optimal) and optimal >= 0):
        raise ValueError(f"{path}:{i}: optimal_length must be a finite number >= 0, found {fields[8]!r}")
    s = Scenario(
        bucket=int(values["bucket"]),
        map_name=fields[1],
        width=int(values["map_width"]),
        height=int(values["map_height"]),
        start=(int(values["start_x"]), int(values["start_y"])),
        goal=(int(values["goal_x"]), int(values["goal_y"])),
        optimal=float(optimal),
    )
    for what, (x, y) in (("start", s.start), ("goal", s.goal)):
        if not (x < s.width and y < s.height):
            raise ValueError(f"{path}:{i}: {what} ({x}, {y}) lies outside the {s.width}x{s.height} map it states")
    return s


def _scen_numbers(path: Path, i: int, fields: list[str]) -> dict[str, float | int]:
    """The numeric fields of scenario line ``i`` by name: integers (sizes at least 1, cells at least 0)
    and the float ``optimal_length``."""
    values: dict[str, float | int] = {}
    for name, field in zip(_SCEN_FIELDS, fields):
        if name == "map_name":
            continue
        try:
            values[name] = float(field) if name == "optimal_length" else int(field)
        except ValueError:
            kind = "a number" if name == "optimal_length" else "an integer"
            raise ValueError(f"{path}:{i}: field {name} must be {kind}, found {field!r}") from None
    for name in ("bucket", "map_width", "map_height", "start_x", "start_y", "goal_x", "goal_y"):
        least = 1 if name in ("map_width", "map_height") else 0
        if values[name] < least:
            raise ValueError(f"{path}:{i}: field {name} must be an integer >= {least}, found {values[name]}")
    return values


def _check_scen_map(path: Path, i: int, s: Scenario, grid: GridMap | None, want_map: str | None) -> None:
    """Check scenario ``s`` (line ``i``) against the map's basename ``want_map`` and against ``grid``."""
    if want_map is not None and _basename(s.map_name) != want_map:
        raise ValueError(f"{path}:{i}: the .scen is for map {s.map_name!r}, not {want_map!r}")
    if grid is not None:
        if (s.width, s.height) != (grid.width, grid.height):
            raise ValueError(
                f"{path}:{i}: scenario is for a {s.width}x{s.height} map but the map is {grid.width}x{grid.height}"
            )
        for what, cell in (("start", s.start), ("goal", s.goal)):
            try:
                grid.check_cell(what, cell)
            except ValueError as e:
                raise ValueError(f"{path}:{i}: {e}") from None


def scenario_file(map_path: str | Path) -> Path | None:
    """The Moving AI scenario file next to a map: ``X.map.scen`` or ``X-random-1.scen`` (None if neither)."""
    map_path = Path(map_path)
    for scen in (map_path.with_name(map_path.name + ".scen"), map_path.with_name(map_path.stem + "-random-1.scen")):
        if scen.exists():
            return scen
    return None
