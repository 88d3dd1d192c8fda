"""Map files (Moving AI ``.map`` / ``.scen``, images) and procedural maps."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse import csgraph

from sensorimotor.maps.files import Scenario, read_map, read_scen, scenario_file, write_image, write_map
from sensorimotor.maps.grid import GridMap
from sensorimotor.maps.procedural import MAPS, blocks, make_map, maze, random_free_pair, rooms

MOVINGAI = Path(__file__).resolve().parent / "data/movingai"


def _real_maps() -> list[Path]:
    return sorted(MOVINGAI.glob("*/*.map")) if MOVINGAI.is_dir() else []


def _scen_for(map_path: Path) -> Path:
    scen = scenario_file(map_path)
    assert scen is not None, f"no scenario file next to {map_path}"
    return scen


def _components(grid: GridMap) -> int:
    return csgraph.connected_components(grid.lengths_matrix(), directed=False)[0]


# ------------------------------------------------------------ real Moving AI files
@pytest.mark.parametrize("map_path", _real_maps() or [None], ids=lambda p: p.name if p else "absent")
def test_real_movingai_map_and_scenarios(map_path):
    if map_path is None:
        pytest.skip(f"no Moving AI files under {MOVINGAI}")
    text = map_path.read_text()
    lines = text.splitlines()
    h, w = int(lines[1].split()[1]), int(lines[2].split()[1])
    grid = read_map(map_path)
    assert (grid.height, grid.width) == (h, w)
    assert grid.name == map_path.stem
    body = "".join(lines[4:])
    assert int(grid.free.sum()) == sum(body.count(c) for c in ".GS")
    assert grid.free[0].tolist() == [c in ".GS" for c in lines[4]]  # row 0 is the file's first row

    scen_path = _scen_for(map_path)
    scenarios = read_scen(scen_path, grid, map_path)
    data_lines = [line for line in scen_path.read_text().splitlines()[1:] if line.strip()]
    assert len(scenarios) == len(data_lines)
    assert all(isinstance(s, Scenario) for s in scenarios)

    rng = np.random.default_rng(0)
    sample = [scenarios[i] for i in rng.choice(len(scenarios), size=min(20, len(scenarios)), replace=False)]
    lengths, index = grid.lengths_matrix(), grid.index  # grid.distances, batched over the sample's goals
    d = csgraph.dijkstra(lengths, indices=[int(index[s.goal[1], s.goal[0]]) for s in sample])
    ours = [float(d[k, index[s.start[1], s.start[0]]]) for k, s in enumerate(sample)]
    assert ours[0] == pytest.approx(grid.distances(sample[0].goal)[sample[0].start[1], sample[0].start[0]])
    abs_tol = 1e-3 if map_path.name == "arena.map" else 0.0  # arena.map.scen gives 4 decimals
    bad = [
        (s.start, s.goal, s.optimal, o)
        for s, o in zip(sample, ours)
        if not math.isclose(o, s.optimal, rel_tol=1e-6, abs_tol=abs_tol)
    ]
    assert not bad, f"(start, goal, benchmark optimal, our octile distance): {bad}"


# ------------------------------------------------------------ .map errors
MAP_OK = "type octile\nheight 3\nwidth 4\nmap\n..@.\nGS.T\n@@..\n"


def _write(tmp_path: Path, text: str, name: str = "m.map") -> Path:
    path = tmp_path / name
    path.write_text(text, newline="")
    return path


def test_map_reads_and_tolerates_crlf_and_trailing_blank_lines(tmp_path):
    grid = read_map(_write(tmp_path, MAP_OK.replace("\n", "\r\n") + "\r\n\n  \n"))
    expected = np.array([[1, 1, 0, 1], [1, 1, 1, 0], [0, 0, 1, 1]], bool)
    assert grid.name == "m" and (grid.free == expected).all()


def test_water_is_an_obstacle(tmp_path):
    grid = read_map(_write(tmp_path, MAP_OK.replace("@@..", "W...")))
    assert not grid.free[2, 0] and grid.free[2, 1]


@pytest.mark.parametrize(
    "text, match",
    [
        ("type octile\nheight 3\nwidht 4\nmap\n", r"m\.map:3: expected 'width .*found 'widht 4'"),
        ("type octile\nheight 3\n", r"m\.map:3: expected 'width .*end of the file"),
        (MAP_OK.replace("type octile", "type tile"), r"m\.map:1: only 'type octile'"),
        (MAP_OK.replace("height 3", "height -3"), r"m\.map:2: height must be a positive integer, found '-3'"),
        (MAP_OK.replace("width 4", "width four"), r"m\.map:3: width must be a positive integer, found 'four'"),
        (MAP_OK.replace("map\n", "mop\n"), r"m\.map:4: expected 'map', found 'mop'"),
        (MAP_OK.replace("GS.T", "GS."), r"m\.map:6: row 1 should have width 4 characters, got 3"),
        (MAP_OK.replace("GS.T", "GS?T"), r"m\.map:6: unknown character '\?' at x = 2 .*allowed: '\.GS'"),
        (MAP_OK.replace("@@..\n", ""), r"m\.map:7: expected height 3 rows, found 2"),
        (MAP_OK + "\n....\n", r"m\.map:9: unexpected text after the 3 map rows"),
        ("type octile\nheight 2\nwidth 2\nmap\n@@\n@@\n", r"m\.map: map 'm' has no free cell"),
    ],
)
def test_map_errors_name_the_line(tmp_path, text, match):
    with pytest.raises(ValueError, match=match):
        read_map(_write(tmp_path, text))


def test_unknown_suffix_and_missing_file(tmp_path):
    with pytest.raises(ValueError, match=r"unknown suffix '\.txt'; allowed: \.map, \.png"):
        read_map(tmp_path / "m.txt")
    with pytest.raises(FileNotFoundError, match="nope.map"):
        read_map(tmp_path / "nope.map")


# ------------------------------------------------------------ .scen errors
SCEN_OK = "version 1\n0\tmaps/x/m.map\t4\t3\t0\t0\t3\t2\t4.41421356\n"


def _grid_and_path(tmp_path):
    path = _write(tmp_path, MAP_OK)
    return read_map(path), path


def test_scen_reads_and_checks(tmp_path):
    grid, map_path = _grid_and_path(tmp_path)
    (s,) = read_scen(_write(tmp_path, SCEN_OK.replace("version 1", "version 1.0"), "m.scen"), grid, map_path)
    assert s == Scenario(0, "maps/x/m.map", 4, 3, (0, 0), (3, 2), 4.41421356)
    assert s.to_dict() == {
        "bucket": 0,
        "map_name": "maps/x/m.map",
        "width": 4,
        "height": 3,
        "start": [0, 0],
        "goal": [3, 2],
        "optimal": 4.41421356,
    }
    # by hand: (0,0) -> (1,1) diagonal √2, -> (2,1) 1; the diagonal (2,1) -> (3,2) would cut the T at (3,1),
    # so -> (2,2) -> (3,2): 2 more; the benchmark value above is the same 3 + √2
    assert grid.distances(s.goal)[0, 0] == pytest.approx(3 + math.sqrt(2))
    spaced = read_scen(_write(tmp_path, "version 1\n0 m.map 4 3 0 0 3 2 4.4\n\n", "s.scen"))
    assert spaced[0].optimal == 4.4


@pytest.mark.parametrize(
    "text, match",
    [
        ("0\tm.map\t4\t3\t0\t0\t3\t2\t1\n", r"m\.scen:1: expected the header 'version 1'"),
        ("", r"m\.scen:1: expected the header 'version 1', found the end"),
        ("version 2\n", r"m\.scen:1: only scenario version 1"),
        ("version 1\n", r"m\.scen: no scenario"),
        (SCEN_OK + "0\tm.map\t4\t3\t0\t0\t3\t2\n", r"m\.scen:3: expected 9 fields .*found 8"),
        (SCEN_OK + "\n0\tm.map\t4\tthree\t0\t0\t3\t2\t1\n", r"m\.scen:4: field map_height must be an integer"),
        (SCEN_OK + "0\tm.map\t4\t3\t0\t0\t3\t2\tfar\n", r"m\.scen:3: field optimal_length must be a number"),
        (SCEN_OK + "0\tm.map\t4\t3\t0\t0\t3\t2\t-1\n", r"m\.scen:3: optimal_length must be a finite number >= 0"),
        (SCEN_OK + "0\tm.map\t4\t3\t0\t0\t3\t9\t1\n", r"m\.scen:3: goal \(3, 9\) lies outside the 4x3 map it"),
    ],
)
def test_scen_errors_name_the_line(tmp_path, text, match):
    with pytest.raises(ValueError, match=match):
        read_scen(_write(tmp_path, text, "m.scen"))


def test_scen_against_map(tmp_path):
    grid, map_path = _grid_and_path(tmp_path)
    wrong_size = _write(tmp_path, SCEN_OK + "0\tm.map\t5\t3\t0\t0\t3\t2\t1\n", "a.scen")
    with pytest.raises(ValueError, match=r"a\.scen:3: scenario is for a 5x3 map but the map is 4x3"):
        read_scen(wrong_size, grid)
    in_wall = _write(tmp_path, SCEN_OK + "0\tm.map\t4\t3\t2\t0\t3\t2\t1\n", "b.scen")
    with pytest.raises(ValueError, match=r"b\.scen:3: start \(2, 0\) lies inside an obstacle"):
        read_scen(in_wall, grid)
    read_scen(in_wall)  # without the map nothing is known about obstacles
    other = _write(tmp_path, SCEN_OK + "0\tother.map\t4\t3\t0\t0\t3\t2\t1\n", "c.scen")
    with pytest.raises(ValueError, match=r"c\.scen:3: the \.scen is for map 'other\.map', not 'm\.map'"):
        read_scen(other, grid, map_path)


# ------------------------------------------------------------ images and writing
def test_image_threshold_and_errors(tmp_path):
    gray = np.array([[0, 127, 128], [255, 200, 10]], np.uint8)
    cv2.imwrite(str(tmp_path / "g.png"), gray)
    assert (read_map(tmp_path / "g.png").free == (gray >= 128)).all()
    assert (read_map(tmp_path / "g.png", threshold=1).free == (gray >= 1)).all()
    rgba = np.dstack([np.stack([gray] * 3, -1), np.full(gray.shape, 255, np.uint8)])
    cv2.imwrite(str(tmp_path / "c.png"), rgba)
    assert (read_map(tmp_path / "c.png").free == (gray >= 128)).all()
    for bad in (0, 256, 12.5):
        with pytest.raises(ValueError, match="threshold must be an integer gray value in 1..255"):
            read_map(tmp_path / "g.png", threshold=bad)
    (tmp_path / "bad.png").write_bytes(b"not a png at all")
    (tmp_path / "empty.bmp").write_bytes(b"")
    for name in ("bad.png", "empty.bmp"):
        with pytest.raises(ValueError, match=f"{name} is not a readable image"):
            read_map(tmp_path / name)


def test_round_trips(tmp_path):
    grid = blocks(13, 9, density=0.3, seed=4)
    back = read_map(write_image(tmp_path / "out" / "b.png", grid))
    assert back.name == "b" and (back.free == grid.free).all()
    assert (cv2.imread(str(tmp_path / "out" / "b.png"), cv2.IMREAD_UNCHANGED) == np.where(grid.free, 255, 0)).all()
    back = read_map(write_map(tmp_path / "b.map", grid))
    assert (back.free == grid.free).all()
    assert (tmp_path / "b.map").read_text().splitlines()[:4] == ["type octile", "height 9", "width 13", "map"]
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["b.map", "b.png", "out"]  # no temporaries left
    with pytest.raises(ValueError, match="ending in .png"):
        write_image(tmp_path / "b.jpg", grid)


# ------------------------------------------------------------ the grid's graph
@pytest.mark.parametrize("seed", range(3))
def test_graph_and_lengths_are_the_8_moves_without_corner_cutting(seed):
    """Cell by cell: every pair of free cells one king's move apart whose box is free, conductance 1/ℓ."""
    grid = blocks(11, 8, density=0.3, seed=seed)
    expected = {}
    for y, x in zip(*np.nonzero(grid.free)):
        for dx, dy in [(1, 0), (0, 1), (1, 1), (-1, 1)]:
            bx, by = x + dx, y + dy
            if (
                0 <= bx < grid.width
                and by < grid.height
                and grid.free[by, bx]
                and grid.free[y, bx]
                and grid.free[by, x]
            ):
                a, b = int(grid.index[y, x]), int(grid.index[by, bx])
                expected[a, b] = expected[b, a] = math.hypot(dx, dy)
    g = grid.graph()
    edges = {tuple(e): 1 / float(c) for e, c in zip(g.edges.tolist(), g.conductance)}
    assert edges.keys() == expected.keys() and all(edges[e] == pytest.approx(expected[e]) for e in expected)
    assert g.positions.tolist() == [[float(x), float(y)] for y, x in zip(*np.nonzero(grid.free))]
    lengths = grid.lengths_matrix().todok()
    assert dict(lengths.items()) == pytest.approx(expected)


# ------------------------------------------------------------ procedural maps
FRACTION = {"rooms": (0.6, 0.95), "maze": (0.4, 0.75), "blocks": (0.6, 0.85)}


@pytest.mark.parametrize("kind", sorted(MAPS))
def test_procedural_connected_deterministic_sensible(kind):
    masks = []
    for seed in (0, 1, 2):
        grid = make_map(kind, 32, seed=seed)
        assert grid.name == f"{kind}-32-seed{seed}" and grid.free.shape == (32, 32)
        assert _components(grid) == 1
        low, high = FRACTION[kind]
        assert low <= grid.free.mean() <= high, grid.free.mean()
        assert (make_map(kind, 32, seed=seed).free == grid.free).all()
        masks.append(grid.free)
    assert not (masks[0] == masks[1]).all() and not (masks[1] == masks[2]).all()


def test_procedural_structure():
    grid = rooms(31, 31, room=4, door=1, seed=3)  # 6 x 6 rooms of 4 x 4 cells, walls at 0, 5, ..., 30
    assert not grid.free[0].any() and not grid.free[:, 0].any() and not grid.free[-1].any()
    assert not grid.free[:, -1].any()
    assert grid.free[1:5, 1:5].all() and grid.free[26:30, 26:30].all() and not grid.free[5, 5]
    assert int(grid.free[:, 5].sum()) == 6 and int(grid.free[10].sum()) == 6  # one 1-cell door per room
    wide = rooms(32, 32, room=4, seed=0)  # 25 room cells for 6 rooms: the first one is 5 wide
    assert wide.free[1:6, 1:6].all() and not wide.free[1:6, 6].all()
    m = maze(11, 11, corridor=2, seed=0)  # a 3 x 3 lattice: a tree of 9 cells has 8 openings
    lattice = 9 * 4
    openings = int(m.free.sum()) - lattice
    assert openings == 8 * 2
    b = blocks(20, 20, density=0.0, seed=0, border=True)
    assert int(b.free.sum()) == 18 * 18
    assert _components(blocks(24, 24, density=0.3, seed=5, block=3)) == 1


def test_procedural_errors():
    with pytest.raises(ValueError, match="unknown map kind 'cave'; choose one of 'rooms', 'maze', 'blocks'"):
        make_map("cave")
    with pytest.raises(ValueError, match="unknown option 'corridor' for map kind 'rooms'; allowed: room, door"):
        make_map("rooms", corridor=2)
    with pytest.raises(ValueError, match="width 9 is too small for rooms of 8 cells"):
        rooms(9, 32)
    with pytest.raises(ValueError, match=r"door \(5\) cannot be wider than the rooms \(4\)"):
        rooms(room=4, door=5)
    with pytest.raises(ValueError, match="height 6 is too small for a maze with corridors of 2 cells"):
        maze(32, 6)
    for density in (-0.1, 0.95):
        with pytest.raises(ValueError, match=r"density must lie in \[0, 0.9\]"):
            blocks(density=density)
    with pytest.raises(ValueError, match="corridor must be an integer"):
        maze(corridor=1.5)


@settings(max_examples=25, deadline=None)
@given(kind=st.sampled_from(sorted(MAPS)), size=st.integers(12, 28), seed=st.integers(0, 2**32 - 1))
def test_procedural_property_connected_and_pairs(kind, size, seed):
    options = {"rooms": {"room": 4}, "maze": {}, "blocks": {"density": 0.3}}[kind]
    grid = make_map(kind, size, seed=seed, **options)
    assert _components(grid) == 1
    rng = np.random.default_rng(seed)
    for _ in range(3):
        start, goal = random_free_pair(grid, rng)
        assert start != goal
        grid.check_cell("start", start)
        grid.check_cell("goal", goal)
        assert math.isfinite(grid.distances(goal)[start[1], start[0]])
