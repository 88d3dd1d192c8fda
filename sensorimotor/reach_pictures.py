"""Pictures of reaches among obstacles: the arm in its workspace, the joint-space paths, a GIF.

Every function draws on its own :class:`matplotlib.figure.Figure` (no pyplot state, no backend
change), so callers save or close them as they like.
"""

from __future__ import annotations

import numpy as np
import torch
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from pda import Status
from sensorimotor.reach import CONTROLLERS, LABELS, JointSpace, Reach, ReachRun, ReachSummary
from sensorimotor.scene import Box, Capsule, Scene, Sphere

COLOURS = {"pda_sds": "tab:blue", "ompl_computed_torque": "tab:orange"}
STYLES = {"nominal": "-", "perturbed": "--", "grasp": ":"}


def _sphere_mesh(centre, radius: float, n: int = 14) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, n), np.linspace(0, np.pi, n // 2 + 1))
    return (centre[0] + radius * np.cos(u) * np.sin(v), centre[1] + radius * np.sin(u) * np.sin(v),
            centre[2] + radius * np.cos(v))  # fmt: skip


def draw_scene(ax, scene: Scene) -> None:
    """Draw the obstacles of ``scene`` on a 3-D axis (spheres and capsules as meshes, boxes as faces)."""
    for obstacle in scene.obstacles:
        if isinstance(obstacle, Sphere):
            ax.plot_surface(*_sphere_mesh(obstacle.centre, obstacle.radius), color="tab:red", alpha=0.35, lw=0)
        elif isinstance(obstacle, Box):
            lo, hi = np.array(obstacle.low), np.array(obstacle.high)
            corners = np.array([[lo[0] if i & 1 == 0 else hi[0], lo[1] if i & 2 == 0 else hi[1],
                                 lo[2] if i & 4 == 0 else hi[2]] for i in range(8)])  # fmt: skip
            faces = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]
            ax.add_collection3d(Poly3DCollection([corners[f] for f in faces], color="tab:red", alpha=0.3))
        elif isinstance(obstacle, Capsule):
            a, b = np.array(obstacle.a), np.array(obstacle.b)
            axis = b - a
            helper = (
                np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 * np.linalg.norm(axis) else np.array([0.0, 1.0, 0.0])
            )
            e1 = np.cross(axis, helper)
            e1 /= np.linalg.norm(e1)
            e2 = np.cross(axis, e1) / max(np.linalg.norm(axis), 1e-12)
            angle, t = np.meshgrid(np.linspace(0, 2 * np.pi, 16), np.linspace(0, 1, 2))
            ring = obstacle.radius * (np.cos(angle)[..., None] * e1 + np.sin(angle)[..., None] * e2)
            tube = a + t[..., None] * axis + ring
            ax.plot_surface(tube[..., 0], tube[..., 1], tube[..., 2], color="tab:red", alpha=0.35, lw=0)
            for end in (a, b):
                ax.plot_surface(*_sphere_mesh(end, obstacle.radius, 10), color="tab:red", alpha=0.35, lw=0)


def _links(reach: Reach, theta: np.ndarray) -> np.ndarray:
    """``(S, L + 1, 3)`` the points of the robot's chain of links at joint angles ``(S, n)``: each
    link's start, then the last link's end."""
    seg = reach.robot.links(torch.as_tensor(theta, dtype=torch.float64)).numpy()  # (S, L, 2, 3)
    return np.concatenate([seg[:, :, 0], seg[:, -1:, 1]], 1)


def _frame(ax, reach: Reach, run: ReachRun, upto: int, every: int, title: str) -> None:
    draw_scene(ax, reach.scene)
    points = _links(reach, run.theta[: upto + 1])
    for i in range(0, upto + 1, every):
        ax.plot(*points[i].T, "o-", color=COLOURS[run.controller], alpha=0.25 + 0.6 * i / max(upto, 1), lw=2, ms=3)
    ax.plot(*points[upto].T, "o-", color="k", lw=3, ms=4, label="arm")
    ax.plot(*points[:, -1].T, color=COLOURS[run.controller], lw=1, label="end effector")
    ax.plot(*_links(reach, np.asarray([reach.goal]))[0].T, "--", color="tab:green", lw=2, label="goal pose")
    r = reach.robot.reach
    ax.set(xlim=(-r, r), ylim=(-r, r), zlim=(-r / 1.4, r), xlabel="x (m)", ylabel="y (m)", zlabel="z (m)")
    ax.set_box_aspect((1, 1, 0.86))
    ax.set_title(title, fontsize=9)


def plot_workspace(reach: Reach, arm: str | None = None, every: float = 0.3) -> Figure:
    """The arm's motion among the obstacles under each controller (poses every ``every`` s, the end
    effector's trace, the goal pose dashed), for ``arm`` (default: the first arm run)."""
    arm = arm or reach.runs[0].arm
    runs = [r for r in reach.runs if r.arm == arm]
    fig = Figure(figsize=(6 * len(runs), 5.6), layout="constrained")
    for i, run in enumerate(runs):
        ax = fig.add_subplot(1, len(runs), i + 1, projection="3d")
        step = max(1, round(every / max(float(np.diff(run.t[:2])[0]) if len(run.t) > 1 else every, 1e-9)))
        title = (
            f"{LABELS[run.controller]}\n{arm} arm: {run.status} at {run.t[-1]:.2f} s, "
            f"clearance {run.min_clearance:.3f} m"
        )
        _frame(ax, reach, run, len(run.theta) - 1, step, title)
        if i == 0:
            ax.legend(loc="upper left", fontsize=7)
    fig.suptitle(f"{reach.scene.name or 'scene'}: reaching from {np.round(reach.start, 2).tolist()} to "
                 f"{np.round(reach.goal, 2).tolist()} rad")  # fmt: skip
    return fig


def plot_joint_space(reach: Reach, space: JointSpace) -> Figure:
    """The joint-space view: blocked lattice nodes near the motion, the leaky map's descent path on
    the lattice, OMPL's path and every run's trajectory θ(t)."""
    fig = Figure(figsize=(8.5, 7), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    graph = space.net.geometry.graph
    blocked = graph.positions[space.blocked].double().numpy()
    every = [r.theta for r in reach.runs if len(r.theta) > 1] + [np.asarray([reach.start, reach.goal])]
    lo, hi = np.min(np.concatenate(every), 0) - 0.5, np.max(np.concatenate(every), 0) + 0.5
    near = blocked[((blocked >= lo) & (blocked <= hi)).all(1)]
    ax.scatter(
        *near.T,
        s=4,
        c="0.55",
        alpha=0.25,
        depthshade=False,
        label=f"blocked nodes ({len(blocked)} of {graph.num_nodes})",
    )
    ax.plot(*reach.lattice_path.T, "k.-", lw=1, ms=4, label="leaky map's descent on the lattice")
    if reach.ompl is not None and reach.ompl.status == Status.REACHED:
        ax.plot(*reach.ompl.states.T, "s--", color="tab:orange", lw=1, ms=4, label="OMPL path (simplified)")
    for run in reach.runs:
        ax.plot(*run.theta.T, STYLES[run.arm], color=COLOURS[run.controller], lw=1.6,
                label=f"{LABELS[run.controller]}, {run.arm}: {run.status}")  # fmt: skip
    ax.scatter(*np.asarray([reach.start]).T, s=60, c="tab:green", marker="o", label="start")
    ax.scatter(*np.asarray([reach.goal]).T, s=90, c="tab:green", marker="*", label="goal")
    names = reach.robot.joint_names
    ax.set(xlabel=f"θ₁, {names[0]} (rad)", ylabel=f"θ₂, {names[1]} (rad)", zlabel=f"θ₃, {names[2]} (rad)")
    fig.legend(loc="outside lower center", ncols=2, fontsize=8)  # below the axes: it hides none of the paths
    ax.set_title(f"joint space, {round(graph.num_nodes ** (1 / 3))}³ lattice; lattice optimum "
                 f"{reach.optimal_joint_length:.2f} rad", fontsize=10)  # fmt: skip
    return fig


def animation(reach: Reach, arm: str | None = None, fps: int = 6, seconds: float | None = None) -> list[np.ndarray]:
    """GIF frames ``(H, W, 3)``: the arm under both controllers side by side, ``fps`` frames per
    second of the motion (up to ``seconds``)."""
    arm = arm or reach.runs[0].arm
    runs = [r for r in reach.runs if r.arm == arm and len(r.t) > 1]
    if not runs:
        return []
    end = max(float(r.t[-1]) for r in runs) if seconds is None else seconds
    frames = []
    fig = Figure(figsize=(4.2 * len(runs), 4.4), dpi=90, layout="constrained")
    canvas = FigureCanvasAgg(fig)
    axes = [fig.add_subplot(1, len(runs), i + 1, projection="3d") for i in range(len(runs))]
    for time in np.arange(0, end + 1e-9, 1 / fps):
        for ax, run in zip(axes, runs):
            ax.clear()
            upto = int(min(np.searchsorted(run.t, time), len(run.t) - 1))
            label = LABELS[run.controller].replace(" + ", "\n+ ")
            status = run.status if upto == len(run.t) - 1 else "moving"
            _frame(ax, reach, run, upto, max(1, upto), f"{label}: {status}")
        fig.suptitle(f"{arm} arm, t = {time:.1f} s", fontsize=10)
        canvas.draw()
        frames.append(np.asarray(canvas.buffer_rgba())[..., :3].copy())
    return frames


def write_gif(file, frames: list[np.ndarray], fps: int = 6) -> None:
    """Write ``frames`` as a looping GIF to ``file`` (a path or an open binary file)."""
    from PIL import Image

    images = [Image.fromarray(f) for f in frames]
    images[0].save(file, format="GIF", save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)


def plot_summary(summary: ReachSummary) -> Figure:
    """Random problems: share reached without collision, and the path length against the lattice
    optimum, per controller and arm."""
    fig = Figure(figsize=(11, 4.2), layout="constrained")
    ax, ax2 = fig.subplots(1, 2)
    arms = list(dict.fromkeys(r["arm"] for r in summary.rows))
    width = 0.38
    for i, controller in enumerate(CONTROLLERS):
        rows = {r["arm"]: r for r in summary.rows if r["controller"] == controller}
        x = np.arange(len(arms)) + (i - 0.5) * width
        ax.bar(x, [100 * rows[a]["reached"] if a in rows else 0 for a in arms], width, color=COLOURS[controller],
               label=LABELS[controller])  # fmt: skip
        ratio = [rows[a]["path_ratio_mean"] or 0 if a in rows else 0 for a in arms]
        ax2.bar(x, ratio, width, color=COLOURS[controller], label=LABELS[controller])
    for a in (ax, ax2):
        a.set_xticks(np.arange(len(arms)), arms)
        a.set_xlabel("arm")
    ax.set(ylabel="reached without collision (%)", ylim=(0, 105), title=f"{summary.problems} random scenes")
    ax2.axhline(1.15, color="0.4", ls=":", label="1.15 × the lattice optimum")
    ax2.set(ylabel="joint path length / lattice optimum (mean, ratio)", title="path length of the reached runs")
    fig.legend(*ax2.get_legend_handles_labels(), loc="outside lower center", ncols=3, fontsize=8)  # hides no bar
    return fig
