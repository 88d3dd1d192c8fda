"""Reaching among obstacles: the pursuit field, blocked nodes, the lattice optimum, the grasping arm,
a whole reach on the shipped scene, and the command line's errors."""

import json
import math
from dataclasses import replace

import networkx as nx
import numpy as np
import pytest
import torch

from pda.checkpoint import save
from sensorimotor.cli import main
from sensorimotor.cli.reach import DEFAULT_GOAL, DEFAULT_START, shipped_scene
from sensorimotor.joint_space import joint_network, train_joint_map
from sensorimotor.plants import ARM_XML, NOMINAL, PERTURBED, Arm, ArmParams, MujocoPlant, mujoco_arm, relative
from sensorimotor.reach import JointSpace, ReachConfig, pursuit, random_problems, reach
from sensorimotor.robot import chapter_arm, mujoco_robot
from sensorimotor.scene import Scene, Sphere, arm_links

pytestmark = pytest.mark.usefixtures("float64")  # float64 oracles


@pytest.fixture(scope="module")
def small_map(tmp_path_factory):
    """A 12³ joint-space map of the arm (20,000 torque pairs) and its checkpoint."""
    arm = Arm()
    net = joint_network(arm, 12)
    train_joint_map(net, arm, 20_000, torch.Generator().manual_seed(0))
    path = tmp_path_factory.mktemp("map") / "arm12.pt"
    save(net, path, {"plant": "arm", "grid": 12, "kind": "joint-space map"})
    return net, path


def reference_pursuit(theta, points, count, final, goal, c: ReachConfig):
    """The pursuit field of one configuration, by plain arithmetic along the polyline."""
    pts = points[:count]
    lengths = [float(np.linalg.norm(b - a)) for a, b in zip(pts[:-1], pts[1:])]
    best, here = math.inf, 0.0
    for j, (a, b) in enumerate(zip(pts[:-1], pts[1:])):
        d = b - a
        t = min(max(float(np.dot(theta - a, d) / max(np.dot(d, d), 1e-300)), 0.0), 1.0)
        gap = float(np.linalg.norm(a + t * d - theta))
        if gap < best:
            best, here = gap, sum(lengths[:j]) + t * lengths[j]
    aim = here + c.lookahead
    if aim >= sum(lengths):
        if final:
            to_goal = goal - theta
            return to_goal * min(c.position_gain, c.speed / max(float(np.linalg.norm(to_goal)), 1e-300))
        target = pts[-1]
    else:
        j = max(i for i in range(len(lengths)) if sum(lengths[:i]) <= aim)
        target = pts[j] + (aim - sum(lengths[:j])) / max(lengths[j], 1e-300) * (pts[j + 1] - pts[j])
    return c.speed * (target - theta) / max(float(np.linalg.norm(target - theta)), 1e-300)


def test_pursuit_matches_a_plain_loop():
    rng = np.random.default_rng(0)
    c = ReachConfig()
    b, t = 64, 6
    points = rng.normal(size=(b, t, 3)).cumsum(1) * 0.3
    count = rng.integers(1, t + 1, b)
    for i in range(b):
        points[i, count[i] :] = points[i, count[i] - 1]
    final = rng.random(b) < 0.5
    goal = points[np.arange(b), count - 1]
    theta = points[:, 0] + rng.normal(size=(b, 3)) * 0.2
    t = {k: torch.as_tensor(v) for k, v in dict(count=count, final=final, goal=goal).items()}
    got = pursuit(torch.as_tensor(theta), torch.as_tensor(points), **t, config=c).numpy()
    for i in range(b):
        np.testing.assert_allclose(got[i], reference_pursuit(theta[i], points[i], count[i], final[i], goal[i], c),
                                   rtol=1e-9, atol=1e-12)  # fmt: skip


def test_blocked_nodes_match_a_per_configuration_check(small_map):
    net, _ = small_map
    scene = Scene((Sphere((0.9, 0.2, 0.3), 0.25),))
    config = ReachConfig()
    space = JointSpace(net, scene, config)
    h = net.retina.spacing
    positions = net.geometry.graph.positions.double()
    rng = np.random.default_rng(0)
    for node in rng.choice(len(positions), 150, replace=False).tolist():
        hit = False
        for offset in np.array(np.meshgrid(*[[-h / 2, 0, h / 2]] * 3)).reshape(3, -1).T:
            theta = (positions[node] + torch.as_tensor(offset)).clamp(-math.pi, math.pi)
            hit |= bool(scene.collides(links_at(theta), config.margin)[0])
        assert hit == bool(space.blocked[node])
    assert 0 < int(space.blocked.sum()) < len(positions)


def links_at(theta):
    from sensorimotor.scene import arm_links

    return arm_links(Arm(), theta[None])


def test_lattice_optimum_matches_networkx(small_map):
    net, _ = small_map
    space = JointSpace(net, Scene((Sphere((1.0, 0.0, 0.1), 0.3),)), ReachConfig())
    g = net.geometry.graph
    graph = nx.Graph()
    free = ~space.blocked
    for (a, b), length in zip(g.edges.tolist(), g.lengths().tolist()):
        if free[a] and free[b]:
            graph.add_edge(a, b, weight=length)
    start, goal = torch.tensor([[-1.3, 0.2, 0.0]]), torch.tensor([[1.3, 0.2, 0.0]])
    na, nb = g.nearest_node(torch.cat([start, goal])).tolist()
    expected = nx.dijkstra_path_length(graph, na, nb) + float((start[0] - g.positions[na]).norm())
    expected += float((goal[0] - g.positions[nb]).norm())
    assert space.shortest(start, goal) == pytest.approx(expected, rel=1e-12)


def test_grasping_arm_switches_its_end_mass():
    [(plant, names)] = chapter_arm().batches(["nominal", "perturbed", "grasp"], 1.0, 20.0)
    assert names == ["nominal", "perturbed", "grasp"]
    q = torch.tensor([[0.1, 0.5, -0.3, 0.2, -0.1, 0.4]], dtype=torch.float64).expand(3, 6)
    u = torch.tensor([[1.0, 50.0, 20.0]], dtype=torch.float64).expand(3, 3)
    grasped = ArmParams(M2=20.0)
    for t, third in ((0.5, NOMINAL), (1.5, grasped)):
        expected = torch.cat([Arm(p).dynamics(t, q[:1], u[:1]) for p in (NOMINAL, PERTURBED, third)])
        torch.testing.assert_close(plant.dynamics(t, q, u), expected)
    with pytest.raises(ValueError, match="unknown arm"):
        chapter_arm().batches(["heavy"], 1.0, 20.0)


def test_reach_on_the_shipped_scene(small_map):
    """The PDA map + SDS grasping arm reaches past the three obstacles without collision, on a path
    within 1.15 of the lattice optimum; computed torque with the nominal model cannot hold the payload."""
    net, _ = small_map
    result = reach(net, shipped_scene(), DEFAULT_START, DEFAULT_GOAL, arms=["grasp"])
    runs = {r.controller: r for r in result.runs}
    pda = runs["pda_sds"]
    assert pda.status == "reached goal" and pda.min_clearance > 0
    assert pda.joint_path_length <= 1.15 * result.optimal_joint_length
    assert np.linalg.norm(np.array(pda.final_theta) - DEFAULT_GOAL) < 0.05
    # the integrator holds what the map leaves out: gravity with the payload at the goal
    gravity = Arm(ArmParams(M2=20.0)).gravity(torch.tensor([DEFAULT_GOAL], dtype=torch.float64))[0]
    np.testing.assert_allclose(pda.w_final, gravity.numpy(), rtol=0.05, atol=2.0)
    assert runs["ompl_computed_torque"].status != "reached goal"
    data = json.loads(json.dumps(result.to_dict()))
    assert {"scene", "runs", "optimal_joint_length"} <= set(data)
    assert len(data["runs"][0]["theta"]) == len(data["runs"][0]["t"])


def test_random_problems_are_seeded_and_solvable(small_map):
    net, _ = small_map
    config = ReachConfig(seed=3, ompl_time=0.5)
    first = [(s.tolist(), g.tolist()) for _, s, g, _ in random_problems(net, 2, config=config)]
    second = []
    for space, s, g, ompl in random_problems(net, 2, config=config):
        second.append((s.tolist(), g.tolist()))
        assert ompl.status == "reached goal"
        line = s + torch.linspace(0, 1, 50, dtype=torch.float64)[:, None] * (g - s)
        assert bool(space.collides(line).any())  # the obstacles are in the way
    assert first == second


@pytest.mark.parametrize(
    "args, message",
    [
        (["--scene", "{bad}"], "invalid JSON"),
        (["--start", "0.0", "0.0", "0.0"], "collides with an obstacle|from an obstacle|margin"),
        (["--goal", "0.0", "4.0", "0.0"], "outside the joint range"),
        (["--arm", "heavy"], "invalid choice"),
        (["--random", "2", "--scene", "x.json"], "drop --scene"),
    ],
)
def test_pda_reach_errors_are_one_line(args, message, small_map, tmp_path, capsys):
    import re

    _, path = small_map
    if args[:2] == ["--scene", "{bad}"]:
        (tmp_path / "bad.json").write_text("{bad}")
        args = ["--scene", str(tmp_path / "bad.json")]
    if args[:1] == ["--start"]:  # a start inside the ball of this scene
        (tmp_path / "ball.json").write_text(json.dumps({"obstacles": [{"type": "sphere", "centre": [1.2, 0.0, 0.0],
                                                                       "radius": 0.3}]}))  # fmt: skip
        args = ["--scene", str(tmp_path / "ball.json"), *args]
    code = main(["reach", "--checkpoint", str(path), "--out", str(tmp_path / "out"), "--no-progress", *args])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and re.search(message, err)
    assert not (tmp_path / "out").exists()


def test_pda_reach_refuses_a_map_that_is_not_the_arms(tmp_path, capsys):
    from pda import PDAController

    path = save(PDAController.prewired(8), tmp_path / "point.pt")
    assert main(["reach", "--checkpoint", str(path), "--out", str(tmp_path / "out")]) == 2
    assert "pda train --plant arm" in capsys.readouterr().err


def test_a_planned_field_needs_a_second_order_task():
    from sensorimotor.tasks import Task

    field = lambda theta: torch.zeros_like(theta)  # noqa: E731
    with pytest.raises(ValueError, match="acceleration_gain"):
        Task.reach([0.0, 0.0, 0.0], field=field)
    with pytest.raises(ValueError, match="not both"):
        Task.reach([0.0, 0.0], obstacles=torch.zeros(20, 20), collision=lambda q: q[:, 0] > 0)
    task = Task.reach([0.1, 0.2, 0.3], acceleration_gain=8.0, field=field, collision=lambda q: q[:, 0] > 0)
    q = torch.tensor([[0.5, 0.0, 0.0, 1.0, 0.0, 0.0], [-0.5, 0.0, 0.0, 0.0, 0.0, 0.0]], dtype=torch.float64)
    torch.testing.assert_close(task.velocity(q)[:, 3:], -8.0 * q[:, 3:])  # a = Λ_a (s − θ̇) with s = 0
    assert task.collides(q, q, q).tolist() == [True, False]


def test_mujoco_arm_links_are_the_chapter_arms():
    """The shipped MJCF arm's capsules, at the relative angles of θ, are the Lagrangian arm's links at θ."""
    robot = mujoco_robot(MujocoPlant.from_xml(ARM_XML))
    theta = (2 * torch.rand(20, 3, generator=torch.Generator().manual_seed(0), dtype=torch.float64) - 1) * 3
    rel = relative(torch.cat([theta, torch.zeros_like(theta)], 1))[:, :3]
    torch.testing.assert_close(robot.links(rel), arm_links(Arm(), theta), atol=1e-12, rtol=0)
    assert robot.reach == pytest.approx(1.4) and robot.dim == 3


def test_mujoco_robot_arms_and_grasp():
    plant = MujocoPlant.from_xml(ARM_XML)
    batches = mujoco_robot(plant).batches(["nominal", "perturbed", "grasp"], 1.0, 20.0)
    assert [names for _, names in batches] == [["nominal"], ["perturbed"], ["grasp"]]
    q = relative(torch.tensor([[0.1, 0.5, -0.3, 0.2, -0.1, 0.4]], dtype=torch.float64))
    u = torch.tensor([[1.0, 50.0, 20.0]], dtype=torch.float64)
    grasp = batches[2][0]
    heavy = mujoco_arm(replace(NOMINAL, M2=20.0))
    torch.testing.assert_close(grasp.dynamics(0.5, q, u), plant.dynamics(0.5, q, u))
    torch.testing.assert_close(grasp.dynamics(1.5, q, u), heavy.dynamics(1.5, q, u))
    doubled = mujoco_arm(ArmParams(J=1.0, M1=20.0, M2=20.0))
    torch.testing.assert_close(batches[1][0].dynamics(0.0, q, u), doubled.dynamics(0.0, q, u))


def test_pda_reach_with_the_mujoco_arm(tmp_path):
    """pda reach --plant mujoco:arm: a small map of the MJCF arm reaches past the shipped scene's
    obstacles without collision (the nominal arm), beside OMPL + computed torque with mj_inverse."""
    map_ = tmp_path / "map.pt"
    assert main(["train", "--plant", "mujoco:arm", "--grid", "12", "--samples", "30000", "--out", str(map_),
                 "--no-progress"]) == 0  # fmt: skip
    out = tmp_path / "reach"
    assert main(["reach", "--plant", "mujoco:arm", "--checkpoint", str(map_), "--arm", "nominal", "--out", str(out),
                 "--no-gif", "--no-progress"]) == 0  # fmt: skip
    data = json.loads((out / "reach.json").read_text())
    runs = {r["controller"]: r for r in data["runs"]}
    assert data["robot"] == "mujoco:arm"
    assert runs["pda_sds"]["status"] == "reached goal" and runs["pda_sds"]["min_clearance"] > 0
    assert runs["ompl_computed_torque"]["status"] == "reached goal"
    code = main(["reach", "--plant", "gym:Reacher-v5", "--out", str(out), "--no-progress"])
    assert code == 2  # 2 joints: pda goals is the command for it
