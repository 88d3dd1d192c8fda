"""On-line replanning on a grid map (sensorimotor.maps.scenario, sensorimotor.maps.replanning) and its demo script."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from pda import DiffusionPlanner, Status, descend
from sensorimotor.maps.animation import plot_summary, render_animation
from sensorimotor.maps.grid import GridMap, check_path
from sensorimotor.maps.procedural import make_map
from sensorimotor.maps.replanning import run_replanning
from sensorimotor.maps.scenario import Scenario, make_scenario

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module", autouse=True)
def _one_thread():
    """Tiny sparse products: one thread is faster, and steady on a busy machine."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def chase():
    """A rooms map, a goal patrolling, a block sliding across the way: one run."""
    grid = make_map("rooms", 24, seed=1)
    scenario = make_scenario(grid, seed=1, goal_every=2)
    return scenario, run_replanning(scenario, steps=200)


def blocked_nodes(grid: GridMap, rect) -> torch.Tensor:
    x, y, w, h = (int(v) for v in rect)
    under = grid.index[y : y + h, x : x + w]
    mask = torch.zeros(int(grid.free.sum()), dtype=torch.bool)
    mask[torch.as_tensor(under[under >= 0])] = True
    return mask


def inside(rect, cell) -> bool:
    x, y, w, h = rect
    return bool(x <= cell[0] < x + w and y <= cell[1] < y + h)


def test_walker_reaches_a_moving_goal_with_valid_moves(chase):
    scenario, run = chase
    grid = scenario.grid
    assert run.reached and run.status == Status.REACHED
    assert (run.walker[-1] == run.goal[-1]).all()
    assert len(np.unique(run.goal, axis=0)) > 2, "the goal should have moved"
    assert len(np.unique(run.block, axis=0)) > 2, "the block should have moved"
    moved = (np.diff(run.walker, axis=0) != 0).any(1)
    assert moved.sum() == run.action.count("moved") and moved.any()
    check_path(grid, run.walker[np.r_[True, moved]])  # 8-moves between free cells, no static corner cut
    near = 0
    for t in range(run.steps):
        rect, before, after = run.block[t], run.walker[t], run.walker[t + 1]
        assert not inside(rect, before) and not inside(rect, after), f"step {t}: the walker is under the block"
        assert not inside(rect, run.goal[t]), f"step {t}: the goal is under the block"
        dx, dy = after - before
        if dx and dy:  # a diagonal passes no corner of the block either
            assert not inside(rect, (before[0] + dx, before[1])) and not inside(rect, (before[0], before[1] + dy))
        x, y, w, h = rect
        near += max(x - after[0], after[0] - (x + w - 1), y - after[1], after[1] - (y + h - 1)) <= 1
    assert near, "the scenario should bring the walker next to the block"
    assert run.path_length >= grid.distances(scenario.start)[tuple(run.goal[-1][::-1])] - 1e-9


def test_every_move_is_the_first_step_of_the_maps_descent(chase):
    scenario, run = chase
    graph = scenario.grid.graph()
    nodes = scenario.grid.index[run.walker[:, 1], run.walker[:, 0]]
    for t in np.flatnonzero(np.asarray(run.action) == "moved"):
        phi = torch.as_tensor(run.potentials[t])[None]
        path = descend(graph, phi, torch.tensor([nodes[t]]), blocked_nodes(scenario.grid, run.block[t]), True)[0]
        if path[1] != nodes[t + 1]:  # only where the full descent passes a corner of the block
            a, b = run.walker[t], scenario.grid.cells([int(path[1])])[0]
            side = [(b[0], a[1]), (a[0], b[1])]
            assert (a != b).all() and any(inside(run.block[t], c) for c in side)


def test_summary_and_json(chase, tmp_path):
    _, run = chase
    s = run.summary()
    assert s["steps"] == run.steps == len(run.to_dict()["steps"])
    assert s["sweeps_max"] >= s["sweeps_median"] >= 8 and s["first_sweeps"] == run.sweeps[0]
    assert s["updates_per_second"] == pytest.approx(run.steps / run.seconds.sum())
    text = json.dumps(run.to_dict(), allow_nan=False)
    back = json.loads(text)
    assert back["steps"][-1]["status"] == "reached goal" and back["steps"][0]["status"] == "running"
    assert back["summary"]["cold_sweeps"] == run.cold_sweeps


def test_warm_updates_need_far_fewer_sweeps_than_cold_solves():
    """Only walker and block move, the block some 20 cells from the goal: its moves change the map by < tol."""
    grid = make_map("blocks", 48, seed=2)
    base = make_scenario(grid, seed=2)
    still = Scenario(grid, base.start, base.goal_track[:1], base.block_track, block=base.block)
    run = run_replanning(still, steps=200)
    assert run.reached and len(np.unique(run.block, axis=0)) > 3
    planner = DiffusionPlanner(grid.graph(), method="spreading", leak=1.0, tol=run.tol)
    k = int(grid.free.sum())
    nodes = grid.index[run.walker[:, 1], run.walker[:, 0]]
    goal = int(grid.index[run.goal[0][1], run.goal[0][0]])
    cold = []
    for t in range(1, run.steps):  # every warm update, solved again from zero
        source, sink = torch.zeros(1, k), torch.zeros(1, k)
        source[0, nodes[t]], sink[0, goal] = 1.0, 1.0
        cold.append(int(planner(source, sink, blocked_nodes(grid, run.block[t])).iterations[0]))
    warm = run.warm_sweeps
    assert np.median(warm) * 4 < np.median(cold), (np.median(warm), np.median(cold))
    assert warm.mean() * 2 < np.mean(cold)
    assert run.cold_sweeps == cold[-1]


def corridor(length: int = 200) -> GridMap:
    free = np.zeros((3, length), bool)
    free[1] = True
    return GridMap(free, "corridor")


def test_a_far_walker_on_a_map_cut_short_by_the_budget_sweeps_on_until_it_has_a_way_down():
    """A budget of 64 sweeps a call leaves exact zeros beyond 64 cells: the walker must not wait there."""
    grid = corridor()
    scenario = Scenario(grid, (0, 1), [(199, 1)], [(100, 0)], block=1)  # the block sits in the wall
    run = run_replanning(scenario, steps=3, budget=64, keep_maps=False)
    planner = DiffusionPlanner(grid.graph(), method="spreading", leak=1.0, tol=1e-9, max_sweeps=64)
    source, sink = torch.zeros(1, 200), torch.zeros(1, 200)
    source[0, 0], sink[0, 199] = 1.0, 1.0
    cut = planner(source, sink)
    assert cut.statuses() == [Status.NOT_CONVERGED]
    assert cut.potential[0, 0] == 0 and len(cut.descend(torch.tensor([0]))[0]) == 1  # a spurious extremum
    assert run.retries[0] > 0 and run.action == ["moved"] * 3 and run.waits == 0
    assert run.sweeps[0] >= 199  # the activity had to travel the corridor: the extra sweeps are counted

    # two calls of 64 sweeps do not reach the walker: it waits one step, and the next step's warm
    # start carries the activity on, so it does not wait for ever
    capped = run_replanning(scenario, steps=3, budget=64, max_retries=1, keep_maps=False)
    assert capped.action == ["waited", "moved", "moved"] and capped.waits == 1 and capped.retries[0] == 1


def test_a_sealed_goal_is_unreachable_and_the_walker_waits():
    free = np.ones((5, 12), bool)
    free[:, 6] = False
    free[2, 6] = True  # one door
    grid = GridMap(free, "door")
    scenario = Scenario(grid, (0, 2), [(11, 2)], [(5, 1), (5, 1)], block=3)  # the block sits on the door
    run = run_replanning(scenario, steps=5, keep_maps=False)
    assert run.status == Status.OUT_OF_TIME and run.unreachable_steps == 5 and run.action == ["unreachable"] * 5
    assert (run.sweeps == 0).all() and (run.walker == [0, 2]).all() and run.summary()["first_sweeps"] is None
    assert run.cold_sweeps == 0


def test_same_seed_same_run():
    grid = make_map("blocks", 24, seed=3)
    a, b = (run_replanning(make_scenario(grid, seed=3), steps=60) for _ in range(2))
    c = run_replanning(make_scenario(grid, seed=4), steps=60)
    strip = [{k: v for k, v in step.items() if k != "seconds"} for step in a.to_dict()["steps"]]
    assert strip == [{k: v for k, v in step.items() if k != "seconds"} for step in b.to_dict()["steps"]]
    np.testing.assert_array_equal(a.potentials, b.potentials)
    assert a.to_dict()["scenario"] != c.to_dict()["scenario"]


def test_bad_input():
    grid = make_map("rooms", 24, seed=0)
    wall = tuple(int(v) for v in np.argwhere(~grid.free)[0][::-1])
    ok = make_scenario(grid, seed=0)
    with pytest.raises(ValueError, match="walker start .* obstacle"):
        Scenario(grid, wall, ok.goal_track, ok.block_track, block=ok.block)
    with pytest.raises(ValueError, match="goal start .* obstacle"):
        Scenario(grid, ok.start, [wall], ok.block_track, block=ok.block)
    with pytest.raises(ValueError, match="covers the walker start"):
        Scenario(grid, ok.start, ok.goal_track, [ok.start], block=2)
    with pytest.raises(ValueError, match="leaves the"):
        Scenario(grid, ok.start, ok.goal_track, [(23, 23)], block=2)
    with pytest.raises(ValueError, match="jumps"):
        Scenario(grid, ok.start, ok.goal_track, [(1, 1), (5, 1)], block=2)
    with pytest.raises(ValueError, match="goal_track is not a path"):
        Scenario(grid, ok.start, np.concatenate([ok.goal_track[:1], ok.goal_track[:1] + 5]), ok.block_track, block=2)
    with pytest.raises(ValueError, match="steps must be"):
        run_replanning(ok, steps=0)
    with pytest.raises(ValueError, match="leak must be > 0"):
        run_replanning(ok, leak=0.0)
    with pytest.raises(ValueError, match="tol must be"):
        run_replanning(ok, tol=0.0)
    with pytest.raises(ValueError, match="block must be an integer >= 1"):
        make_scenario(grid, seed=0, block=0)
    run = run_replanning(ok, steps=2, keep_maps=False)
    with pytest.raises(ValueError, match="unknown animation format"):
        render_animation(run, "x.avi")
    with pytest.raises(ValueError, match="keep_maps=True"):
        render_animation(run, Path("x.gif"))


def test_gif_falls_back_to_mp4(chase, tmp_path, monkeypatch):
    _, run = chase
    monkeypatch.delattr(cv2, "imwriteanimation")
    with pytest.warns(RuntimeWarning, match="writing MP4 instead"):
        path = render_animation(run, tmp_path / "a.gif", every=4)
    assert path == tmp_path / "a.mp4" and count_video_frames(path) > 1
    assert not (tmp_path / "a.gif").exists()


def count_video_frames(path: Path) -> int:
    video, n = cv2.VideoCapture(str(path)), 0
    while video.read()[0]:
        n += 1
    video.release()
    return n


def load_demo():
    spec = importlib.util.spec_from_file_location("replanning_demo", ROOT / "demos" / "replanning.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("fmt", ["gif", "mp4"])
def test_demo_writes_readable_files(tmp_path, fmt, capsys):
    summary = load_demo().main(["--size", "16", "--steps", "40", "--out", str(tmp_path), "--format", fmt,
                                "--no-progress"])  # fmt: skip
    animation = tmp_path / f"replanning.{fmt}"
    if fmt == "gif":
        ok, frames = cv2.imreadanimation(str(animation))
        assert ok and len(frames.frames) > 1
    else:
        assert count_video_frames(animation) > 1
    picture = cv2.imread(str(tmp_path / "replanning.png"))
    assert picture is not None and picture.shape[0] > 100 and picture.shape[1] > 100
    report = json.loads((tmp_path / "replanning.json").read_text())
    assert report["summary"] == summary and len(report["steps"]) == summary["steps"]
    assert "updates/s" in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([animation.name, "replanning.png", "replanning.json"])


def test_summary_picture_without_maps(tmp_path):
    grid = make_map("rooms", 16, seed=0)
    run = run_replanning(make_scenario(grid, seed=0), steps=10, keep_maps=False)
    path = plot_summary(run, tmp_path / "s.png")
    assert cv2.imread(str(path)) is not None
