"""Reaching among obstacles: the PDA network in the arm's joint space, beside OMPL + computed torque.

The chapter's argument (chapter §3.2, §4): the network discretises the *configuration space*, learns
the simplified inverse dynamics there (:mod:`sensorimotor.joint_space`), avoids obstacles without
retraining because obstacles only change the activity map, and SDS makes the crude map good enough.

**Joint space.** :class:`JointSpace` is the network's lattice over ``θ ∈ [−π, π]³`` with a scene
(:mod:`sensorimotor.scene`): a node is **blocked** when the arm, its links grown by ``margin``,
meets an obstacle at any of the ``3ⁿ`` corner, edge and centre configurations of the node's cell
(``cell_samples = 3``; 1 checks the node alone). The base joint does not wrap around at ±π.

**PDA + SDS.** Every control step the network re-plans the **leaky map** ``(L + κ) φ = −s_goal``
on the free lattice (one factorisation per scene, cached) and descends it from the free
node nearest to the arm. The configuration-space field ``s(θ)`` pursues that descent path: it
heads at ``speed`` for the point ``lookahead`` radians further along it, and for the goal itself,
``s = (θ_d − θ) min(Λ_p, speed / ‖θ_d − θ‖)``, once the path's end is that close. The second-order
task ``a = Λ_a (s(θ) − θ̇)`` drives SDS with differencing (the chapter's Theorem 2.4) around the learnt map,
``D = Φ(θ, a) − Φ(θ, θ̈)``, ``u = Λ_f D + w``, ``ẇ = λ D``.

**Baseline.** OMPL's RRT-Connect with path simplification (:mod:`sensorimotor.ompl_planner`) in
the same joint space with the same collision checker (links grown by the same ``margin``),
followed by the same pursuit field and tracked by computed torque with the nominal arm's full
inverse dynamics (inertia, Coriolis, gravity and friction), ``u = M̂ a + V̂(θ, θ̇) + k̂ θ̇`` with
``a = Λ_a (s(θ) − θ̇)``: exact on the nominal arm, wrong where the arm is not nominal.

**Arms.** ``nominal``, ``perturbed`` (the chapter's doubled masses) and ``grasp``: a payload picked
up during the motion, ``M₂`` from 10 to 20 kg at ``t = 1`` s (the papers' motivating case). Both
controllers know only the nominal arm.

**Robots.** The default robot is the Lagrangian arm; any MuJoCo model with 3 joints and capsule
links works the same way (:func:`sensorimotor.robot.mujoco_robot`, ``pda reach --plant mujoco:FILE.xml``).

A **collision** is any integration sub-step at which a link capsule (the scene's own link radius,
no margin) meets an obstacle; it ends the run.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field

import numpy as np
import scipy.sparse as sp
import torch
from numpy.typing import ArrayLike
from torch import Tensor
from tqdm import tqdm

from pda import DiffusionPlanner, PDAController, Status, descend
from sensorimotor.loop import Run, simulate
from sensorimotor.models import AnalyticModel, JointMapModel
from sensorimotor.ompl_planner import JointPath, path_length, rrt_connect
from sensorimotor.plants import Plant
from sensorimotor.robot import ARMS, Robot, chapter_arm
from sensorimotor.scene import Scene, random_obstacles
from sensorimotor.sds import SDS, computed_torque
from sensorimotor.tasks import Task

CONTROLLERS = ("pda_sds", "ompl_computed_torque")
LABELS = {"pda_sds": "PDA map + SDS", "ompl_computed_torque": "OMPL RRT-Connect + computed torque"}


@dataclass(frozen=True)
class ReachConfig:
    """Settings of a reach (saved with the results).

    Attributes:
        speed: joint-space speed of the field, rad/s.
        position_gain: ``Λ_p`` of the final approach, 1/s.
        acceleration_gain: ``Λ_a`` of ``a = Λ_a (s − θ̇)``, 1/s.
        lookahead: how far along the path the field heads, rad.
        gain: ``λ`` of SDS's integrator, 1/s.
        differencing: ``Λ_f`` of SDS's differencing feedforward (the chapter's 0.3 set the base
            joint oscillating where the folded arm's base inertia is smallest, ~0.7 kg m²).
        period: control period ``T``, s.
        substeps: Runge–Kutta steps per period (collisions are checked at each).
        duration: the longest run, s.
        tolerance: reached when ``‖(θ − θ_d, θ̇)‖`` falls below it.
        margin: metres added to the link radius when planning (blocked nodes, OMPL's checker).
        cell_samples: configurations per axis checked in each lattice cell (1: the node only, or 3).
        leak: ``κ`` of the leaky map.
        grasp_time: when the ``grasp`` arm picks up its payload, s.
        grasp_mass: its end mass from then on, kg.
        ompl_time: RRT-Connect's time limit per query, s.
        seed: OMPL's seed (and the random scenes').
    """

    speed: float = 1.0
    position_gain: float = 2.0
    acceleration_gain: float = 8.0
    lookahead: float = 0.4
    gain: float = 30.0
    differencing: float = 0.1
    period: float = 0.01
    substeps: int = 2
    duration: float = 10.0
    tolerance: float = 0.05
    margin: float = 0.05
    cell_samples: int = 3
    leak: float = 1.0
    grasp_time: float = 1.0
    grasp_mass: float = 20.0
    ompl_time: float = 1.0
    seed: int = 0

    def __post_init__(self):
        positive = ("speed", "position_gain", "acceleration_gain", "lookahead", "period", "duration", "tolerance",
                    "grasp_mass", "ompl_time")  # fmt: skip
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, int | float) and 0 < value < math.inf):
                raise ValueError(f"{name} must be positive and finite, got {value}")
        for name in ("gain", "differencing", "margin", "leak", "grasp_time"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and 0 <= value < math.inf):
                raise ValueError(f"{name} must be finite and >= 0, got {value}")
        if self.cell_samples not in (1, 3):
            raise ValueError(
                f"cell_samples must be 1 (the node) or 3 (3ⁿ configurations per cell), got {self.cell_samples}"
            )
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise ValueError(f"substeps must be a positive integer, got {self.substeps}")


class JointSpace:
    """The network's joint-space lattice with a scene: blocked nodes, collision tests, shortest paths.

    Works for any number of joints ``n`` (the network's dimension); the links come from ``links``.

    Args:
        net: the configuration-space network (:func:`sensorimotor.joint_space.joint_network`).
        scene: the obstacles.
        config: margin, cell samples and leak.
        robot: the robot (default: the Lagrangian arm, :func:`sensorimotor.robot.chapter_arm`); its
            links decide collisions, and nodes outside its joint ranges are blocked.
    """

    def __init__(self, net: PDAController, scene: Scene, config: ReachConfig, robot: Robot | None = None):
        self.net, self.scene, self.config = net, scene, config
        self.robot = robot or chapter_arm()
        self.links: Callable[[Tensor], Tensor] = self.robot.links
        self.dim = net.dim
        if self.robot.dim != self.dim:
            raise ValueError(f"the map senses {self.dim} joints, the robot {self.robot.name} has {self.robot.dim}")
        graph = net.geometry.graph
        self.low, self.high = net.retina.low, net.retina.high
        box = self.robot.nominal.low[: self.dim], self.robot.nominal.high[: self.dim]
        self.joint_low, self.joint_high = box[0].to(torch.float64), box[1].to(torch.float64)
        t0 = time.perf_counter()
        positions = graph.positions.to(torch.float64)
        outside = ((positions < self.joint_low) | (positions > self.joint_high)).any(1)
        self.blocked = self.blocked_nodes(graph.positions, net.retina.spacing) | outside
        self.planner = DiffusionPlanner(graph, "direct", leak=config.leak)
        self.planner.factor(self.blocked)  # factorised once per scene
        self.setup_seconds = time.perf_counter() - t0

    def clearance(self, theta: Tensor) -> Tensor:
        """``(B,)`` gap in metres between the link capsules at ``theta (B, 3)`` and the nearest obstacle."""
        return self.scene.clearance(self.links(theta.to(torch.float64)))

    def collides(self, theta: Tensor, margin: float = 0.0) -> Tensor:
        """``(B,)`` True where the links at ``theta (B, 3)``, grown by ``margin`` metres, meet an obstacle."""
        return self.scene.collides(self.links(theta.to(torch.float64)), margin)

    def collision_test(self, q: Tensor) -> Tensor:
        """``(B,)`` True for arm states ``q = (θ, θ̇) (B, 2n)`` in collision (the test a run ends on)."""
        return self.collides(q[:, : self.dim])

    def blocked_nodes(self, positions: Tensor, spacing: float) -> Tensor:
        """``(K,)`` True for lattice nodes ``positions (K, 3)`` whose cell holds a configuration in
        collision with the links grown by the margin (checked at ``cell_samples³`` configurations)."""
        c = self.config
        steps = [0.0] if c.cell_samples == 1 else [-0.5, 0.0, 0.5]
        offsets = torch.cartesian_prod(*[torch.tensor(steps, dtype=torch.float64) * spacing] * self.dim)
        offsets = offsets.reshape(-1, self.dim)
        theta = (positions.to(torch.float64)[:, None, :] + offsets).clamp(self.low, self.high)  # (K, S, n)
        hit = self.collides(theta.reshape(-1, self.dim), c.margin).reshape(theta.shape[:2])
        return hit.any(1)

    def nearest_free(self, theta: Tensor) -> Tensor:
        """``(B,)`` the free node nearest to each of ``theta (B, 3)``: among the nodes the arm's code
        occupies, or, where all of those are blocked, among all."""
        net, graph = self.net, self.net.geometry.graph
        theta = theta.to(graph.positions.dtype)
        near = net.support_nodes(theta)  # (B, k)
        gap = (graph.positions[near] - theta[:, None]).norm(dim=2).masked_fill(self.blocked[near], torch.inf)
        best = near.gather(1, gap.argmin(1, keepdim=True))[:, 0]
        lost = torch.isinf(gap.amin(1))
        if bool(lost.any()):
            far = torch.cdist(theta[lost], graph.positions).masked_fill(self.blocked, torch.inf)
            best[lost] = far.argmin(1)
        return best

    def check(self, name: str, theta) -> Tensor:
        """``theta`` as a ``(1, 3)`` float64 tensor, after checking that it lies in the joint range,
        does not collide and its node is free."""
        t = torch.as_tensor(theta, dtype=torch.float64).reshape(-1)
        if t.shape != (self.dim,) or not bool(torch.isfinite(t).all()):
            raise ValueError(f"{name} must be {self.dim} finite joint angles in rad, got {t.tolist()}")
        if bool(((t < self.joint_low) | (t > self.joint_high)).any()):
            box = " × ".join(f"[{lo:g}, {hi:g}]" for lo, hi in zip(self.joint_low.tolist(), self.joint_high.tolist()))
            raise ValueError(f"{name} {t.tolist()} lies outside the joint ranges {box} rad")
        clearance = float(self.clearance(t[None])[0])
        if clearance < self.config.margin:
            where = "collides with an obstacle" if clearance < 0 else f"is {clearance:.3f} m from an obstacle"
            raise ValueError(
                f"{name} {t.tolist()} {where}; it needs a clearance of {self.config.margin:g} m (the margin)"
            )
        node = int(self.net.geometry.graph.nearest_node(t[None].to(self.net.retina.centres.dtype))[0])
        if bool(self.blocked[node]):
            raise ValueError(
                f"{name} {t.tolist()}: its lattice cell holds configurations within the margin of an obstacle; "
                "move it away from the obstacle or lower --margin"
            )
        return t[None]

    def rrt_connect(self, start: Tensor, goal: Tensor) -> JointPath:
        """The baseline's path from ``start`` to ``goal`` ``(1, 3)``: RRT-Connect with the same
        collision test (links grown by the margin) in the same joint range."""
        c = self.config

        def free(theta: np.ndarray) -> np.ndarray:
            return ~self.collides(torch.as_tensor(theta), c.margin).numpy()

        box = self.joint_low.tolist(), self.joint_high.tolist()
        return rrt_connect(free, start[0].numpy(), goal[0].numpy(), *box, time_limit=c.ompl_time, seed=c.seed)

    def shortest(self, start: Tensor, goal: Tensor) -> float:
        """The shortest collision-free joint-space path on the lattice (Dijkstra over free nodes with
        Euclidean edge lengths), from the node nearest ``start (1, 3)`` to the node nearest ``goal``,
        plus the two straight pieces to and from them; ``inf`` when none exists."""
        graph = self.net.geometry.graph
        free = graph.free_edges(self.blocked).cpu().numpy()
        lengths = graph.lengths().double().cpu().numpy()
        k = graph.num_nodes
        adjacency = sp.csr_matrix((lengths[free], (graph.source.cpu().numpy()[free], graph.target.cpu().numpy()[free])),
                                  shape=(k, k))  # fmt: skip
        ends = graph.nearest_node(torch.cat([start, goal]).to(graph.positions.dtype)).tolist()
        distance = float(sp.csgraph.dijkstra(adjacency, indices=ends[0])[ends[1]])
        pieces = (start[0] - graph.positions[ends[0]].double()).norm() + (
            goal[0] - graph.positions[ends[1]].double()
        ).norm()
        return distance + float(pieces)


def pursuit(
    theta: Tensor, points: Tensor, *, count: Tensor, final: Tensor, goal: Tensor, config: ReachConfig
) -> Tensor:
    """The pursuit field ``s (B, n)`` at configurations ``theta (B, n)`` along polylines.

    Args:
        theta: ``(B, n)`` the configurations.
        points: ``(B, T, n)`` path points, the first ``count[b]`` of row ``b`` valid (the rest repeat the last).
        count: ``(B,)`` valid points per row (≥ 1).
        final: ``(B,)`` True where a path ends at the goal.
        goal: ``(B, n)`` the goal configurations.
        config: the ``speed``, ``lookahead`` and approach gain ``Λ_p`` of the field.

    The field heads at ``speed`` for the point ``lookahead`` further along the path than the point of
    the path nearest to ``θ``; when that passes the end of a path that ends at the goal, it is the
    saturated approach ``(θ_d − θ) min(Λ_p, speed / ‖θ_d − θ‖)``.
    """
    tiny = torch.finfo(theta.dtype).tiny
    a, d = points[:, :-1], points[:, 1:] - points[:, :-1]  # (B, T−1, n) segments
    length = d.norm(dim=2)
    t = (((theta[:, None] - a) * d).sum(2) / (length**2).clamp_min(tiny)).clamp(0, 1)
    gap = (a + t[..., None] * d - theta[:, None]).norm(dim=2)
    valid = torch.arange(a.shape[1], device=theta.device)[None] < (count - 1)[:, None]
    gap = torch.where(valid, gap, torch.inf)
    start = torch.cumsum(length, 1) - length  # arc length at each segment's start
    total = (length * valid).sum(1)
    if a.shape[1]:
        j = gap.argmin(1, keepdim=True)
        here = (start.gather(1, j) + t.gather(1, j) * length.gather(1, j))[:, 0]
    else:
        here = torch.zeros_like(total)
    aim = here + config.lookahead
    beyond = aim >= total
    # the point at arc length `aim`: on the last segment that starts before it
    segment = ((start <= aim[:, None]) & valid).sum(1).clamp_min(1) - 1
    if a.shape[1]:
        s0, l0 = start.gather(1, segment[:, None])[:, 0], length.gather(1, segment[:, None])[:, 0]
        frac = ((aim - s0) / l0.clamp_min(tiny)).clamp(0, 1)
        along = a.gather(1, segment[:, None, None].expand(-1, 1, a.shape[2]))[:, 0]
        step = d.gather(1, segment[:, None, None].expand(-1, 1, a.shape[2]))[:, 0]
        target = along + frac[:, None] * step
    else:
        target = points[:, 0]
    end = points.gather(1, (count - 1)[:, None, None].expand(-1, 1, points.shape[2]))[:, 0]
    target = torch.where(beyond[:, None], end, target)
    offset = target - theta
    cruise = config.speed * offset / offset.norm(dim=1, keepdim=True).clamp_min(tiny)
    to_goal = goal - theta
    approach = to_goal * torch.clamp(config.speed / to_goal.norm(dim=1, keepdim=True).clamp_min(tiny),
                                     max=config.position_gain)  # fmt: skip
    return torch.where((beyond & final)[:, None], approach, cruise)


class LatticeField:
    """The network's field ``s(θ)`` (module docstring) towards ``goal (B, 3)``.

    The leaky map depends on the goal and the blocked nodes only, not on where the arm is: it is
    solved here and again by :meth:`replan` when they change. Every call re-plans the path from
    where the arm is: the map's descent from the free node nearest to it, pursued by the field.

    Attributes:
        plan: the current map (:class:`pda.Plan`, one row per goal).
        calls, seconds: field evaluations so far and the time they took.
    """

    def __init__(self, space: JointSpace, goal: Tensor, start: Tensor | None = None):
        self.space, self.goal = space, goal
        net = space.net
        self.dtype = net.retina.centres.dtype
        self.steps = math.ceil(space.config.lookahead / net.retina.spacing) + 2
        self.calls, self.seconds = 0, 0.0
        self.replan(start if start is not None else goal)

    def replan(self, theta: Tensor, blocked: Tensor | None = None) -> None:
        """Solve the leaky map again, for arms at ``theta (B, 3)`` (their occupancy decides
        reachability), with new ``blocked (K,)`` nodes if given."""
        space, net = self.space, self.space.net
        if blocked is not None:
            space.blocked = blocked
        occupancy = net.occupancy(theta.to(self.dtype))
        self.plan = space.planner(occupancy, net.occupancy(self.goal.to(self.dtype)), space.blocked)

    def path(self, theta: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """The descent path from the free node nearest each of ``theta (B, 3)``: points ``(B, T, 3)``,
        valid counts ``(B,)`` and whether each ends at the goal ``(B,)``."""
        space, graph = self.space, self.space.net.geometry.graph
        positions = graph.positions.to(torch.float64)
        walk = self.plan.descend(space.nearest_free(theta), max_steps=self.steps)  # (B, ≤ steps + 1), −1 pads
        done = (walk < 0).any(1) | (walk.shape[1] < self.steps + 1)
        count = (walk >= 0).sum(1)
        nodes = torch.where(walk >= 0, walk, walk.gather(1, (count - 1)[:, None]))
        points = positions[nodes]
        points = torch.cat([points, torch.where(done[:, None], self.goal, points[:, -1])[:, None]], 1)
        return points, count + done.long(), done & self.plan.reachable

    def __call__(self, theta: Tensor) -> Tensor:
        """The pursuit field ``(B, 3)`` along the re-planned paths from ``theta (B, 3)``."""
        t0 = time.perf_counter()
        points, count, final = self.path(theta)
        s = pursuit(theta.to(torch.float64), points, count=count, final=final, goal=self.goal, config=self.space.config)
        self.calls, self.seconds = self.calls + 1, self.seconds + time.perf_counter() - t0
        return s.to(theta.dtype)


class PathField:
    """The pursuit field along one fixed joint-space path ``(N, n)`` (the baseline's) to ``goal (1, n)``,
    for any batch."""

    def __init__(self, states: np.ndarray, goal: Tensor, config: ReachConfig):
        self.points = torch.as_tensor(states, dtype=torch.float64)[None]
        self.goal, self.config = goal, config

    def __call__(self, theta: Tensor) -> Tensor:
        """The pursuit field ``(B, n)`` along the path from each of ``theta (B, n)``."""
        b = theta.shape[0]
        points = self.points.expand(b, -1, -1)
        count = torch.full((b,), points.shape[1], dtype=torch.long)
        final = torch.ones(b, dtype=torch.bool)
        return pursuit(
            theta.to(torch.float64), points, count=count, final=final, goal=self.goal.expand(b, -1), config=self.config
        ).to(theta.dtype)


@dataclass
class ReachRun:
    """One arm under one controller.

    Attributes:
        controller: ``"pda_sds"`` or ``"ompl_computed_torque"``.
        arm: ``"nominal"``, ``"perturbed"`` or ``"grasp"``.
        status: the run's status (a :class:`pda.Status`; ``UNREACHABLE`` when no
            plan was found).
        t: ``(S,)`` control instants, s.
        theta: ``(S, 3)`` joint angles at them, rad.
        min_clearance: the smallest clearance at the control instants, m.
        joint_path_length: ``Σ ‖θ_{k+1} − θ_k‖``, rad.
        planning_seconds: planning before the motion (PDA: blocked nodes, factorisation, first map;
            OMPL: its query).
        replanning_ms: mean time of one field evaluation per control step (re-plan and descent), ms.
        w_final: SDS's compensation at the end (N m), None for computed torque.
    """

    controller: str
    arm: str
    status: Status
    t: np.ndarray
    theta: np.ndarray
    min_clearance: float
    joint_path_length: float
    planning_seconds: float
    replanning_ms: float | None = None
    w_final: list[float] | None = None

    @property
    def final_theta(self) -> list[float]:
        """The joint angles at the end, rad."""
        return self.theta[-1].tolist()

    def to_dict(self) -> dict:
        """The run as JSON-ready data (arrays as lists; an infinite clearance as None)."""
        return {
            "controller": self.controller,
            "arm": self.arm,
            "status": self.status,
            "t": self.t.tolist(),
            "theta": self.theta.tolist(),
            "final_theta": self.final_theta,
            "min_clearance": self.min_clearance if math.isfinite(self.min_clearance) else None,
            "joint_path_length": self.joint_path_length,
            "planning_seconds": self.planning_seconds,
            "replanning_ms": self.replanning_ms,
            "w_final": self.w_final,
        }


@dataclass
class Reach:
    """A reach problem and its runs: the scene, start and goal, every run, the lattice optimum."""

    scene: Scene
    start: list[float]
    goal: list[float]
    runs: list[ReachRun]
    optimal_joint_length: float
    ompl: JointPath | None
    lattice_path: np.ndarray  # (N, n) the descent path of the leaky map from the start, node by node
    config: ReachConfig = field(default_factory=ReachConfig)
    robot: Robot = field(default_factory=chapter_arm)  # not saved: the pictures draw its links

    def to_dict(self) -> dict:
        """The problem and its runs as JSON-ready data (the robot by name)."""
        return {
            "scene": self.scene.to_dict(),
            "start": self.start,
            "goal": self.goal,
            "runs": [r.to_dict() for r in self.runs],
            "optimal_joint_length": self.optimal_joint_length if math.isfinite(self.optimal_joint_length) else None,
            "ompl_path": None if self.ompl is None else self.ompl.to_dict(),
            "lattice_path": self.lattice_path.tolist(),
            "config": asdict(self.config),
            "robot": self.robot.name,
        }

    def table(self) -> str:
        """One line per run."""
        rows = [f"{'controller':36s} {'arm':10s} {'status':22s} {'time, s':>7s} {'path/opt':>8s} {'clearance, m':>12s}"]
        for r in self.runs:
            ratio = (
                r.joint_path_length / self.optimal_joint_length
                if math.isfinite(self.optimal_joint_length)
                else math.nan
            )
            rows.append(f"{LABELS[r.controller]:36s} {r.arm:10s} {r.status:22s} {r.t[-1]:7.2f} {ratio:8.3f} "
                        f"{r.min_clearance:12.3f}")  # fmt: skip
        return "\n".join(rows)


#: what :func:`_run` simulates: a plant, the names of the arms in its rows, their task and, for the PDA
#: controller, the lattice field the task follows (its re-planning time is reported)
_Job = tuple[Plant, list[str], Task, "LatticeField | None"]


def _run(
    controller: str,
    jobs: list[_Job],
    *,
    sds: SDS,
    start: Tensor,
    space: JointSpace,
    planning: float,
    progress: bool,
) -> list[ReachRun]:
    """Simulate ``controller`` on each job ``(plant, arm names, task, lattice field)`` from rest at
    ``start (1, n)``; one run per arm."""
    config, n = space.config, space.dim
    out = []
    for plant, arms, task, field_ in jobs:
        q0 = torch.cat([start, torch.zeros_like(start)], 1).expand(len(arms), 2 * n).contiguous()
        run: Run = simulate(plant, sds, task, q0, duration=config.duration, period=config.period,
                            substeps=config.substeps, progress=progress, desc=LABELS[controller])  # fmt: skip
        out += _runs(controller, arms, run, space, planning, field_)
    return out


def _runs(
    controller: str, arms: list[str], run: Run, space: JointSpace, planning: float, field_: LatticeField | None
) -> list[ReachRun]:
    out = []
    for b, arm in enumerate(arms):
        r = run[b]
        theta = r.q[:, 0, : space.dim].double()
        clearance = float(space.clearance(theta).min())
        replan = None if field_ is None else 1000 * field_.seconds / max(field_.calls, 1)
        w = None if controller != "pda_sds" else r.w[-1, 0].tolist()
        out.append(ReachRun(controller, arm, r.status[0], r.t.double().numpy(), theta.numpy(), clearance,
                            path_length(theta.numpy()), planning, replan, w))  # fmt: skip
    return out


def _unreachable(controller: str, arms: list[str], start: Tensor, planning: float, space: JointSpace) -> list[ReachRun]:
    theta = start.numpy()
    clearance = float(space.clearance(start).min())
    return [ReachRun(controller, arm, Status.UNREACHABLE, np.zeros(1), theta, clearance, 0.0, planning) for arm in arms]


def reach(
    net: PDAController, scene: Scene, start: ArrayLike, goal: ArrayLike, *, arms: list[str] | None = None,
    config: ReachConfig | None = None, progress: bool = False, space: JointSpace | None = None,
    ompl: JointPath | None = None, robot: Robot | None = None,
) -> Reach:  # fmt: skip
    """Reach from ``start`` to ``goal`` (joint angles, rad) among ``scene``'s obstacles with both
    controllers on every arm of ``arms`` (default all three).

    Args:
        net: the robot's joint-space map (``pda train --plant …``).
        scene: the obstacles.
        start: ``(n,)`` the start configuration.
        goal: ``(n,)`` the goal configuration.
        arms: the arms to run (names of :data:`~sensorimotor.robot.ARMS`).
        config: the settings (default :class:`ReachConfig`).
        progress: show progress bars.
        space: the scene's joint space, if already built (its setup counts as planning time).
        ompl: the baseline's path, if already planned (else RRT-Connect is queried here).
        robot: the robot (default: the space's, or the Lagrangian arm).

    Returns:
        The problem with one run per controller and arm.

    Raises:
        ValueError: start or goal outside the joint range or too near an obstacle, an unknown arm.
    """
    config = config or ReachConfig()
    arms = list(ARMS if arms is None else arms)
    robot = robot or (space.robot if space is not None else chapter_arm())
    batches = robot.batches(arms, config.grasp_time, config.grasp_mass)
    n = robot.dim
    if net.dim != n or net.control.commands.shape[1] != robot.nominal.control_dim:
        raise ValueError(f"reaching with {robot.name} needs its joint-space map ({n} joints, "
                         f"{robot.nominal.control_dim} controls; pda train --plant …)")  # fmt: skip
    t0 = time.perf_counter()
    if space is None:
        space = JointSpace(net, scene, config, robot)
    start_t, goal_t = space.check("start", start), space.check("goal", goal)
    lattice = LatticeField(space, goal_t.expand(len(arms), n), start_t.expand(len(arms), n))
    first = lattice.plan
    planning = space.setup_seconds + time.perf_counter() - t0
    runs: list[ReachRun] = []
    node = int(net.geometry.graph.nearest_node(start_t.to(net.retina.centres.dtype))[0])
    graph = net.geometry.graph  # every row of the map has the same goal: descend the first
    descent = descend(graph, first.potential[:1], torch.tensor([node]), first.blocked[:1], relative=True)[0]
    lattice_path = graph.positions[descent[descent >= 0]].double().numpy()

    def task(field_: Callable[[Tensor], Tensor]) -> Task:
        return Task.reach(goal=goal_t[0], tolerance=config.tolerance, acceleration_gain=config.acceleration_gain,
                          collision=space.collision_test, field=field_)  # fmt: skip

    if bool(first.status[0] == Status.UNREACHABLE.code):
        runs += _unreachable("pda_sds", arms, start_t, planning, space)
    else:
        sds = SDS(JointMapModel(net), gain=config.gain, differencing=config.differencing)
        jobs: list[_Job] = []
        for plant, names in batches:  # a field per batch of arms (one row each)
            k = len(names)
            here = lattice if k == len(arms) else LatticeField(space, goal_t.expand(k, n), start_t.expand(k, n))
            jobs.append((plant, names, task(here), here))
        runs += _run("pda_sds", jobs, sds=sds, start=start_t, space=space, planning=planning, progress=progress)
    ompl = ompl or space.rrt_connect(start_t, goal_t)
    if ompl.status != Status.REACHED:
        runs += _unreachable("ompl_computed_torque", arms, start_t, ompl.seconds, space)
    else:
        ct = computed_torque(AnalyticModel(robot.nominal))
        follow = task(PathField(ompl.states, goal_t, config))
        jobs = [(plant, names, follow, None) for plant, names in batches]
        runs += _run("ompl_computed_torque", jobs, sds=ct, start=start_t, space=space, planning=ompl.seconds,
                     progress=progress)  # fmt: skip
    return Reach(scene, start_t[0].tolist(), goal_t[0].tolist(), runs, space.shortest(start_t, goal_t), ompl,
                 lattice_path, config, robot)  # fmt: skip


def random_problems(
    net: PDAController, count: int, *, config: ReachConfig | None = None, obstacles: tuple[int, int] = (3, 5),
    progress: bool = False, robot: Robot | None = None,
) -> Iterator[tuple[JointSpace, Tensor, Tensor, JointPath]]:  # fmt: skip
    """``count`` random solvable reach problems, seeded by ``config.seed``: ``(space, start, goal, ompl)``.

    Each scene has ``obstacles`` (inclusive range) random obstacles in the robot's reachable shell
    (the chapter arm's, scaled to the robot's reach);
    start and goal are uniform joint configurations that pass :meth:`JointSpace.check` and whose
    straight joint-space segment collides (so the obstacles are in the way). A problem is
    **solvable** when RRT-Connect finds a path within its time limit; others are drawn again. The
    path is returned so that the baseline uses that very query.
    """
    config = config or ReachConfig()
    robot = robot or chapter_arm()
    scale = round(robot.reach / 1.4, 6)  # the chapter arm's reach
    generator = torch.Generator().manual_seed(config.seed)
    bar = tqdm(total=count, desc="random scenes", unit="scene", disable=not progress, leave=False)
    made = drawn = 0
    while made < count:
        drawn += 1
        if drawn > 20 * count + 20:
            raise ValueError(f"only {made} of {count} random problems were solvable after {drawn} scenes")
        k = int(torch.randint(obstacles[0], obstacles[1] + 1, (1,), generator=generator))
        shapes = random_obstacles(generator, k, reach=1.4 * scale, inner=0.5 * scale,
                                  z_range=(-0.6 * scale, 1.0 * scale))  # fmt: skip
        scene = Scene(shapes, name=f"random {made}")
        space = JointSpace(net, scene, config, robot)
        pair = free_pair(space, generator)
        if pair is None:
            continue
        start, goal = pair
        ompl = space.rrt_connect(start, goal)
        if ompl.status != Status.REACHED:
            continue
        made += 1
        bar.update()
        yield space, start, goal, ompl
    bar.close()


def free_pair(space: JointSpace, generator: torch.Generator, tries: int = 200) -> tuple[Tensor, Tensor] | None:
    """A start and a goal that pass :meth:`JointSpace.check`, with the obstacles in between."""
    border = 2 * space.net.retina.spacing  # away from the lattice's border and the joint limits
    low = torch.clamp(space.joint_low, min=space.low + border)
    high = torch.clamp(space.joint_high, max=space.high - border)
    for _ in range(tries):
        pair = low + (high - low) * torch.rand(2, space.dim, generator=generator, dtype=torch.float64)
        try:
            start, goal = space.check("start", pair[0]), space.check("goal", pair[1])
        except ValueError:
            continue
        line = start + torch.linspace(0, 1, 50, dtype=torch.float64)[:, None] * (goal - start)
        if bool(space.collides(line).any()):
            return start, goal
    return None


@dataclass
class ReachSummary:
    """Outcome of many reach problems, per controller and arm.

    Attributes:
        rows: one dict per (controller, arm): ``runs``, ``reached`` (share of runs that reached the
            goal without collision), ``collisions``, ``path_ratio_mean`` and ``path_ratio_max``
            (``joint_path_length / optimal_joint_length`` over reached runs), ``seconds_mean`` (time
            to reach), ``planning_seconds_mean``.
        problems: how many problems.
    """

    rows: list[dict]
    problems: int

    @classmethod
    def of(cls, reaches: list[Reach]) -> ReachSummary:
        """The summary of ``reaches``."""
        rows = []
        for controller in CONTROLLERS:
            for arm in ARMS:
                runs = [(r, x) for r in reaches for x in r.runs if x.controller == controller and x.arm == arm]
                if not runs:
                    continue
                good = [(r, x) for r, x in runs if x.status == Status.REACHED]
                ratios = [x.joint_path_length / r.optimal_joint_length for r, x in good
                          if math.isfinite(r.optimal_joint_length)]  # fmt: skip
                rows.append({
                    "controller": controller,
                    "arm": arm,
                    "runs": len(runs),
                    "reached": len(good) / len(runs),
                    "collisions": sum(x.status == Status.COLLISION for _, x in runs),
                    "path_ratio_mean": float(np.mean(ratios)) if ratios else None,
                    "path_ratio_max": float(np.max(ratios)) if ratios else None,
                    "seconds_mean": float(np.mean([x.t[-1] for _, x in good])) if good else None,
                    "planning_seconds_mean": float(np.mean([x.planning_seconds for _, x in runs])),
                })  # fmt: skip
        return cls(rows, len(reaches))

    def to_dict(self) -> dict:
        """The summary as JSON-ready data."""
        return {"problems": self.problems, "rows": self.rows}

    def table(self) -> str:
        """One line per controller and arm."""
        head = f"{'controller':36s} {'arm':10s} {'reached':>8s} {'collisions':>10s} {'path/opt mean':>13s} {'max':>6s}"
        rows = [head + f" {'time, s':>7s} {'planning, s':>11s}"]
        for r in self.rows:
            mean = "-" if r["path_ratio_mean"] is None else f"{r['path_ratio_mean']:.3f}"
            worst = "-" if r["path_ratio_max"] is None else f"{r['path_ratio_max']:.3f}"
            secs = "-" if r["seconds_mean"] is None else f"{r['seconds_mean']:.2f}"
            rows.append(
                f"{LABELS[r['controller']]:36s} {r['arm']:10s} {100 * r['reached']:7.1f}% {r['collisions']:10d} "
                f"{mean:>13s} {worst:>6s} {secs:>7s} {r['planning_seconds_mean']:11.3f}"
            )
        return "\n".join(rows)
