"""Every picture the library draws is readable: labels with units, nothing cut off, legends that fit.

The checker itself (``tests/figures.py``) is tested first on deliberately bad figures; then each
picture is built from a small run (or a small synthetic result where a run would take long) and
checked. ``conftest.py`` also checks every figure any test saves.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch
from matplotlib.figure import Figure

from tests.figures import assert_readable, problems

# ------------------------------------------------------------------------------------ the checker


def good_figure(layout: str | None = "constrained") -> Figure:
    fig = Figure(figsize=(5, 4), layout=layout)
    ax = fig.subplots()
    ax.plot([0, 1], [0, 1], label="line")
    ax.set(xlabel="time (s)", ylabel="x (m)", title="good")
    ax.legend()
    return fig


def test_the_checker_passes_a_good_figure():
    assert_readable(good_figure(), "good")


def test_the_checker_finds_a_label_outside_the_figure():
    fig = good_figure(layout=None)  # constrained layout would give up on it
    fig.axes[0].annotate("far away", (0.5, 0.5), xytext=(2.0, 0.5), textcoords="axes fraction")
    with pytest.raises(AssertionError, match=r"'bad'.*axes 'good'.*'far away' is cut off.*right"):
        assert_readable(fig, "bad")


def test_the_checker_finds_cut_tick_labels():
    fig = Figure(figsize=(3, 2))  # no layout: the long y tick labels run off the left edge
    ax = fig.add_axes((0.02, 0.2, 0.9, 0.7))
    ax.plot([0, 1], [1e6, 2e6])
    ax.ticklabel_format(style="plain")
    ax.set(xlabel="time (s)", ylabel="n", title="cut")
    with pytest.raises(AssertionError, match=r"axes 'cut': the text '1\d+' is cut off .*left"):
        assert_readable(fig, "cut")


def test_the_checker_finds_a_missing_ylabel():
    fig = good_figure()
    fig.axes[0].set_ylabel("")
    with pytest.raises(AssertionError, match="axes 'good': the y axis shows tick labels but has no y label"):
        assert_readable(fig, "no ylabel")


def test_the_checker_finds_a_clipped_legend():
    fig = Figure(figsize=(5, 4))  # no layout: nothing makes room for the legend
    ax = fig.subplots()
    ax.plot([0, 1], [0, 1], label="line")
    ax.set(xlabel="time (s)", ylabel="x (m)", title="good")
    ax.legend(loc="upper left", bbox_to_anchor=(1.05, 1.0))
    with pytest.raises(AssertionError, match=r"axes 'good': the legend \['line'\] reaches outside the figure"):
        assert_readable(fig, "clipped legend")


def test_the_checker_finds_a_title_running_into_the_next_panel():
    fig = Figure(figsize=(10, 4))  # no layout; the right panel is taller than the left one
    left, right = fig.add_axes((0.25, 0.15, 0.2, 0.6)), fig.add_axes((0.49, 0.15, 0.35, 0.8))
    for ax in (left, right):
        ax.set(xlabel="time (s)", ylabel="x (m)")
    left.set_title("a title far too long for its panel, running on")
    with pytest.raises(AssertionError, match="'a title far too long.*' of axes '.*' runs into axes #1"):
        assert_readable(fig, "long title")


def test_the_checker_wants_colour_bar_and_3d_labels_and_exempts_axes_that_are_off():
    fig = Figure(figsize=(8, 4), layout="constrained")
    image, room = fig.add_subplot(1, 3, 1), fig.add_subplot(1, 3, 2, projection="3d")
    art = image.imshow(np.eye(3))
    image.set(xlabel="x (cell)", ylabel="y (cell)", title="image")
    fig.colorbar(art, ax=image)
    room.plot([0, 1], [0, 1], [0, 1])
    room.set(xlabel="x (m)", ylabel="y (m)", title="room")
    off = fig.add_subplot(1, 3, 3)
    off.imshow(np.eye(3))
    off.axis("off")
    found = problems(fig, "mixed")
    assert len(found) == 2, found
    assert any("a colour bar (axes #" in f and "no label on its long axis" in f for f in found), found
    assert any("axes 'room': the 3-D axes has no z label" in f for f in found), found


def test_shared_inner_axes_need_no_labels():
    fig = Figure(figsize=(6, 5), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True, sharey=True)
    for ax in axes.flat:
        ax.plot([0, 1], [0, 1])
        ax.set_title("panel")
    for ax in axes[1]:
        ax.set_xlabel("time (s)")
    for ax in axes[:, 0]:
        ax.set_ylabel("x (m)")
    assert_readable(fig, "shared")


# ------------------------------------------------------------------------------------ the pictures


@pytest.fixture
def saved(monkeypatch):
    """The figures that ``Figure.savefig`` is asked to save (they are saved as well)."""
    figures = []
    save = Figure.savefig  # conftest's checking wrapper

    def record(self, fname, *args, **kwargs):
        figures.append((self, str(fname)))
        return save(self, fname, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", record)
    return figures


def test_demo_picture(tmp_path, saved):
    from sensorimotor.obstacle_demo import DemoConfig, run_demo

    run_demo(DemoConfig(max_steps=400), tmp_path, progress=False)
    assert [name for _, name in saved] and all("plan.png" in name for _, name in saved)
    for fig, name in saved:
        assert_readable(fig, name, dpi=120)


def wall_map():
    from sensorimotor.maps.grid import GridMap

    free = np.ones((20, 20), bool)
    free[9:11, 3:17] = False  # a wall between start and goal
    return GridMap(free, name="wall")


def test_navigation_picture():
    """As ``pda navigate --out DIR`` draws it."""
    from sensorimotor.navigation import navigate

    nav = navigate(wall_map(), (10, 2), (10, 17))
    fig = Figure(figsize=(7.5, 6.8), layout="constrained")
    ax = fig.subplots()
    nav.plot(ax, "wall on the 20×20 retina: reached")
    ax.legend(loc="lower left", fontsize=7, framealpha=0.9)
    assert_readable(fig, "navigation", dpi=110)


@pytest.mark.parametrize("leak", [0.0, 1.0])
def test_grid_plan_picture(leak):
    """As ``pda plan --map rooms --out DIR`` draws it."""
    from sensorimotor.maps.planning import GridPlanner
    from sensorimotor.maps.plotting import plot_grid_plan
    from sensorimotor.maps.procedural import make_map

    grid = make_map("rooms", 32, 0)
    planner = GridPlanner(grid, leak=leak)
    [path] = planner.plan([(1, 1)], [(30, 30)])
    plan = planner.solve([path.start], [path.goal], path.leak)
    fig = Figure(figsize=(7.5 * max(grid.width / grid.height, 0.6), 7.0), layout="constrained")
    plot_grid_plan(
        fig.subplots(), grid, plan, 0, path=path.path, title=f"{grid.name}: {path.status}, length {path.length:.1f}"
    )
    assert_readable(fig, "grid plan", dpi=110)


def test_geometry_picture():
    """As ``pda train --stage geometry --plot DIR`` draws the layer."""
    from pda import PDAController
    from pda.plotting import plot_geometry

    net = PDAController.prewired(10)
    fig = Figure(figsize=(6.5, 6.8), layout="constrained")
    ax = fig.subplots()
    plot_geometry(ax, net.geometry.graph, net.retina, "self-organised layer: 100 filters\nsecond line")
    ax.legend(loc="lower left", fontsize=7, framealpha=0.9)
    assert_readable(fig, "geometry", dpi=110)


def test_fig4_pictures():
    from sensorimotor.experiments.fig4 import Fig4Config, run_fig4

    result = run_fig4(Fig4Config(model="analytic"))  # the pictures do not depend on the model: exact Φ is fast
    figures = result.figures()
    assert list(figures) == ["fig4.png", "fig4_lambda.png"]
    for name, fig in figures.items():
        assert_readable(fig, name, dpi=110)


def test_bioreactor_pictures():
    from sensorimotor.experiments.bioreactor import BioreactorConfig, run_bioreactor

    figures = run_bioreactor(BioreactorConfig(phase=3.0, sweep=[0.3, 3.0], sweep_hold=0.1)).figures()
    assert list(figures) == ["bioreactor.png", "bioreactor_lambda.png", "bioreactor_open_loop.png"]
    for name, fig in figures.items():
        assert_readable(fig, name, dpi=110)


def test_arm_pictures():
    from sensorimotor.experiments.arm import ArmConfig, run_arm

    figures = run_arm(ArmConfig(duration=1.0), sweep=[3.0, 30.0]).figures()
    assert list(figures) == ["arm.png", "arm_poses.png", "arm_lambda.png"]
    for name, fig in figures.items():
        assert_readable(fig, name, dpi=110)


def test_training_pictures(tmp_path):
    from sensorimotor.plants import make_plant
    from sensorimotor.training import (
        blank_network,
        border_mask,
        ideal_commands,
        plot_training,
        quality,
        train,
    )

    net, plant = blank_network(10), make_plant("point-rotated")
    stats = train(net, plant, 8192, torch.Generator().manual_seed(0), batch=2048)
    report = {
        "plant": "point-rotated",
        "samples_total": stats.samples,
        "quality": quality(net, ideal_commands(net, plant), border_mask(net)),
        "curve": [{"samples": n, "cos_mean": c} for n, c in stats.curve],
    }
    figures = plot_training(net, plant, report, tmp_path)
    assert [path.name for path, _ in figures] == ["commands.png", "learning_curve.png"]
    for path, write in figures:
        write(str(path))  # saved through conftest's check


def test_joint_map_picture():
    """A 10³ map whose commands are the ideal ones plus noise, and a report shaped like ``pda train
    --plant arm``'s (training a map takes longer than drawing it)."""
    from pda.control import ControlLayer
    from sensorimotor.joint_space import ideal_joint_commands, joint_network, plot_joint_training
    from sensorimotor.plants import Arm

    arm = Arm()
    net = joint_network(arm, 10)
    ideal = ideal_joint_commands(net, arm).to(net.retina.centres.dtype)
    noise = 0.2 * ideal.norm(dim=1, keepdim=True) * torch.randn(ideal.shape, generator=torch.Generator().manual_seed(0))
    net.control = ControlLayer(ideal + noise.to(ideal.dtype))
    report = {
        "plant": "arm",
        "samples": 20_000,
        "quality": {"interior": {"cos_mean": 0.97, "cos_p5": 0.9}},
        "map_error": {"relative_error_mean": 0.2},
        "curve": [{"samples": n, "cos_mean": 1 - 2 / n**0.5} for n in (100, 1000, 10_000, 20_000)],
    }
    assert_readable(plot_joint_training(net, arm, report), "joint_map.png", dpi=110)


def synthetic_reach():
    """A reach result shaped like :func:`sensorimotor.reach.reach`'s (two controllers, the grasping
    arm), without training a map or running OMPL."""
    from sensorimotor.cli.reach import DEFAULT_GOAL, DEFAULT_START, shipped_scene
    from sensorimotor.ompl_planner import JointPath
    from sensorimotor.reach import Reach, ReachRun

    start, goal = np.array(DEFAULT_START), np.array(DEFAULT_GOAL)
    t = np.linspace(0, 2.0, 41)
    s = (1 - np.cos(np.pi * t / 2.0)) / 2
    bend = np.sin(np.pi * s)[:, None] * np.array([0.0, 0.4, -0.3])
    runs = [
        ReachRun("pda_sds", "grasp", "reached goal", t, start + s[:, None] * (goal - start) + bend, 0.08, 2.1, 0.2),
        ReachRun(
            "ompl_computed_torque", "grasp", "out of time", t, start + 0.6 * s[:, None] * (goal - start), 0.05, 1.4, 0.5
        ),
    ]
    path = np.stack([start + x * (goal - start) + np.sin(np.pi * x) * np.array([0.0, 0.4, -0.3]) for x in
                     np.linspace(0, 1, 12)])  # fmt: skip
    ompl = JointPath("reached goal", path[::3], 0.1, float(np.linalg.norm(np.diff(path[::3], axis=0), axis=1).sum()))
    return Reach(shipped_scene(), list(start), list(goal), runs, 2.0, ompl, path)


def test_reach_pictures():
    from sensorimotor.joint_space import joint_network
    from sensorimotor.plants import Arm
    from sensorimotor.reach import ReachSummary
    from sensorimotor.reach_pictures import plot_joint_space, plot_summary, plot_workspace

    result = synthetic_reach()
    assert_readable(plot_workspace(result, "grasp"), "reach.png", dpi=100)
    net = joint_network(Arm(), 10)
    positions = net.geometry.graph.positions.double()
    space = SimpleNamespace(net=net, blocked=(positions - torch.tensor([0.0, 1.0, 0.5])).norm(dim=1) < 0.6)
    assert_readable(plot_joint_space(result, space), "joint_space.png", dpi=100)
    summary = ReachSummary.of([result, synthetic_reach()])
    assert_readable(plot_summary(summary), "summary.png", dpi=100)


def test_payload_picture():
    from sensorimotor.sign_properness import payload_sweep, plot_payload

    assert_readable(plot_payload(payload_sweep([0.5, 2.0, 8.0], samples=200)), "sign_proper_payload.png", dpi=110)


def test_joint_goals_picture():
    from sensorimotor.joint_goals import CONTROLLERS, GoalRuns, GoalsConfig

    rng = np.random.default_rng(0)
    config = GoalsConfig(problems=6)
    result = GoalRuns("Reacher-v5", config, rng.random((6, 2)), rng.random((6, 2)))
    for i, name in enumerate(CONTROLLERS):
        result.status[name] = ["reached goal"] * (6 - i) + ["out of time"] * i
        result.time[name] = np.sort(rng.random(6) * config.duration)
        result.peak[name] = rng.random(6)
    assert_readable(result.figure(), "goals.png", dpi=110)


@pytest.mark.parametrize("keep_maps", [True, False])
def test_replanning_summary_picture(tmp_path, saved, keep_maps):
    from sensorimotor.maps.animation import plot_summary
    from sensorimotor.maps.procedural import make_map
    from sensorimotor.maps.replanning import run_replanning
    from sensorimotor.maps.scenario import make_scenario

    run = run_replanning(make_scenario(make_map("rooms", 16, seed=0), seed=0), steps=12, keep_maps=keep_maps)
    plot_summary(run, tmp_path / "replanning.png")
    [(fig, name)] = saved
    assert_readable(fig, name, dpi=110)
