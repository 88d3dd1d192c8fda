"""Closed loops: termination statuses, the Run object, batches against single runs, determinism."""

import json

import numpy as np
import pytest
import torch

from pda import PDAController
from sensorimotor.loop import Run, simulate
from sensorimotor.models import AnalyticModel, PDAModel
from sensorimotor.plants import Additive, PointPlant, Rotation, Scheduled
from sensorimotor.sds import SDS
from sensorimotor.tasks import Schedule, Task

pytestmark = pytest.mark.usefixtures("float64")  # float64 oracles


@pytest.fixture(scope="module")
def net():
    return PDAController.prewired().double()


def analytic(gain=2.0):
    return SDS(AnalyticModel(PointPlant()), gain)


def test_statuses_reached_left_out_of_time():
    reach = simulate(
        PointPlant(), analytic(), Task.reach([0.5, 0.5], speed=1.0), torch.tensor([[-0.5, -0.5]]), duration=5.0
    )
    assert reach.status == ["reached goal"]
    final = reach.q[-1, 0]
    assert float((final - torch.tensor([0.5, 0.5])).norm()) <= 0.05
    # the straight line of length √2 at speed 1, sampled every 0.02 s
    assert reach.t[-1] == pytest.approx((2**0.5 - 0.05), abs=0.021)
    left = simulate(
        PointPlant(Additive([0.0, 1.0])), analytic(0.0), Task.track([0.5, 0.0]), torch.zeros(1, 2), duration=5.0
    )
    assert left.status == ["left the state space"] and float(left.q[-1, 0, 1]) > 1.0
    assert float(left.q[-2, 0, 1]) <= 1.0  # only the last sample lies outside
    late = simulate(PointPlant(), analytic(), Task.track([0.1, 0.0]), torch.zeros(1, 2), duration=0.5)
    assert late.status == ["out of time"] and len(late.t) == 26


def test_collision_and_unreachable(net):
    wall = torch.zeros(20, 20)
    wall[:, 9:11] = 1.0  # a full-height wall: the right half cannot be reached
    start, goal = torch.tensor([[-0.5, 0.0]]), [0.5, 0.0]
    task = Task.reach(goal, speed=1.0, obstacles=wall)
    # the analytic model follows the straight line into the wall; the planner knows better
    hit = simulate(PointPlant(), analytic(), task, start, duration=3.0)
    assert hit.status == ["collision"] and bool(task.collides(hit.q[-1], torch.tensor(-1.0), torch.tensor(1.0)))
    blocked = simulate(PointPlant(), SDS(PDAModel(net), 2.0), task, start, duration=3.0)
    assert blocked.status == ["unreachable"] and len(blocked.t) == 1


def test_a_plant_that_ends_does_not_disturb_the_rest_of_the_batch(net):
    """One plant is pushed into a wall and stops; the other goes on around the wall to the goal."""
    wall = torch.zeros(20, 20)
    wall[:14, 9:11] = 1.0  # hangs from the top; the way round is at the bottom
    task = Task.reach([0.6, 0.6], speed=1.0, obstacles=wall, clearance=1)
    plant = PointPlant(Additive(torch.tensor([[1.5, 0.0], [0.0, 0.0]])))  # plant 0 drifts east, hard
    q0 = torch.tensor([[-0.6, 0.6], [-0.6, 0.6]])
    run = simulate(plant, SDS(PDAModel(net), 0.0), task, q0, duration=8.0, substeps=2, sensor_noise=0.01, seed=3)
    assert run.status == ["collision", "reached goal"]
    assert int(run.length[0]) < int(run.length[1])
    assert float(run[1].q[-1, 0, 1]) == pytest.approx(0.6, abs=0.06)
    assert float((run[1].q[:, 0, 1]).min()) < -0.3  # it went round the bottom of the wall


def test_a_fast_plant_cannot_jump_over_the_goal():
    # 0.3 per period against a tolerance of 0.05: the goal is passed between samples, not at one
    task = Task.reach([0.41, 0.0], speed=3.0, tolerance=0.05)
    run = simulate(PointPlant(), analytic(0.0), task, torch.tensor([[-0.5, 0.0]]), duration=2.0, period=0.1, substeps=1)
    assert run.status == ["reached goal"]
    last = run[0]
    assert float((last.q[-1, 0] - torch.tensor([0.41, 0.0])).norm()) == pytest.approx(0.05, abs=1e-9)
    assert float(last.t[-1]) == pytest.approx((0.91 - 0.05) / 3.0, abs=1e-9)  # the time it got there
    assert torch.allclose(last.velocity()[:, 0], torch.tensor([3.0, 0.0]))


def test_a_batch_runs_like_its_plants_one_by_one():
    plant = PointPlant(Rotation(torch.tensor([0.3, -0.6, 1.0])))
    gains = torch.tensor([0.0, 2.0, 5.0])
    q0 = torch.tensor([[-0.8, 0.0], [-0.5, 0.5], [-0.9, -0.9]])
    task = Task.track([0.6, 0.2])
    batch = simulate(plant, SDS(AnalyticModel(PointPlant()), gains), task, q0, duration=4.0)
    for b in range(3):
        one = simulate(
            PointPlant(Rotation(float(plant.params[0].alpha[b]))),
            SDS(AnalyticModel(PointPlant()), float(gains[b])),
            task,
            q0[b : b + 1],
            duration=4.0,
        )
        assert batch[b].status == one.status
        torch.testing.assert_close(batch[b].q, one.q, rtol=0, atol=1e-12)
        torch.testing.assert_close(batch[b].w, one.w, rtol=0, atol=1e-12)


def test_run_serialises_and_truncates(tmp_path):
    run = simulate(
        PointPlant(),
        analytic(),
        Task.reach([0.0, 0.5], speed=1.0),
        torch.tensor([[0.0, 0.0], [0.0, -0.9]]),
        duration=3.0,
    )
    assert run.status == ["reached goal", "reached goal"] and run.length[0] < run.length[1]
    first = run[0]
    assert first.q.shape == (int(run.length[0]), 1, 2) and len(first.t) == int(run.length[0])
    d = first.to_dict()
    assert set(d) >= {"t", "q", "w", "status"} and len(d["q"]) == len(d["w"]) == len(d["t"])
    assert json.loads(first.to_json())["status"] == "reached goal"
    run.save_json(tmp_path / "runs.json")
    saved = json.loads((tmp_path / "runs.json").read_text())
    assert [r["status"] for r in saved] == run.status
    np.testing.assert_allclose(saved[1]["q"], run.q[:, 1].tolist())
    # mean velocity over each period: the speed-1 field towards the goal
    assert torch.allclose(first.velocity()[:-1, 0].norm(dim=1), torch.tensor(1.0), atol=1e-9)
    with pytest.raises(ValueError, match="single-plant"):
        run.to_dict()
    assert isinstance(run, Run)


def test_sensing_noise_is_seeded(net):
    def go(seed):
        controller = SDS(PDAModel(net), 3.0)
        return simulate(PointPlant(), controller, Task.track([0.5, 0.0]), torch.tensor([[-0.5, 0.1]]), duration=0.4,
                        sensor_noise=0.02, seed=seed)  # fmt: skip

    a, b, c = go(1), go(1), go(2)
    assert torch.equal(a.q, b.q) and torch.equal(a.w, b.w)
    assert not torch.equal(a.w, c.w)


def test_bad_loop_settings_are_refused():
    with pytest.raises(ValueError, match="outside the state space"):
        simulate(PointPlant(), analytic(), Task.track([1.0, 0.0]), torch.tensor([[1.5, 0.0]]), duration=1.0)
    with pytest.raises(ValueError, match="duration > 0"):
        simulate(PointPlant(), analytic(), Task.track([1.0, 0.0]), torch.zeros(1, 2), duration=0.0)
    with pytest.raises(TypeError, match="either a Track .* or a Reach"):
        Task()
    with pytest.raises(ValueError, match="one \\(H, W\\) image"):
        Task.reach([0.0, 0.0], obstacles=torch.zeros(2, 4, 4))
    with pytest.raises(ValueError, match="goal row 0"):
        simulate(PointPlant(), analytic(), Task.reach([2.0, 0.0]), torch.zeros(1, 2), duration=1.0)
    with pytest.raises(ValueError, match="velocity field has 3 components"):
        simulate(PointPlant(), analytic(), Task.track([1.0, 0.0, 0.0]), torch.zeros(1, 2), duration=1.0)
    with pytest.raises(ValueError, match="Rotation is given for 3 plants, the states for 1"):
        simulate(
            PointPlant(Rotation(torch.zeros(3))), analytic(), Task.track([1.0, 0.0]), torch.zeros(1, 2), duration=1.0
        )
    with pytest.raises(ValueError, match="integer substeps"):
        simulate(PointPlant(), analytic(), Task.track([1.0, 0.0]), torch.zeros(1, 2), duration=1.0, substeps=2.5)
    with pytest.raises(ValueError, match="finite duration"):
        simulate(PointPlant(), analytic(), Task.track([1.0, 0.0]), torch.zeros(1, 2), duration=float("inf"))
    wall = torch.zeros(20, 20)
    wall[:, 9:11] = 1.0
    with pytest.raises(ValueError, match="inside an obstacle"):
        simulate(PointPlant(), analytic(), Task.reach([0.5, 0.0], obstacles=wall), torch.zeros(1, 2), duration=1.0)
    run = simulate(PointPlant(), analytic(), Task.track([0.1, 0.0]), torch.zeros(2, 2), duration=0.1)
    assert run[-1].length.tolist() == [run.length[1].item()]
    with pytest.raises(IndexError):
        run[2]


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_closed_loop_runs_on_cuda(net):
    gpu = PDAController.prewired().double().to("cuda")
    q0 = torch.tensor([[-0.5, 0.1]], device="cuda")
    wall = torch.zeros(20, 20)
    wall[:14, 9:11] = 1.0
    task = Task.reach([0.6, 0.6], obstacles=wall)
    run = simulate(PointPlant(Additive([0.0, 0.3])), SDS(PDAModel(gpu), 3.0), task, q0.double(), duration=1.0)
    cpu = simulate(PointPlant(Additive([0.0, 0.3])), SDS(PDAModel(net), 3.0), task, q0.double().cpu(), duration=1.0)
    assert run.q.device.type == "cuda"
    torch.testing.assert_close(run.q.cpu(), cpu.q, rtol=0, atol=1e-9)


def test_nan_controls_are_refused_once_per_period_with_a_clear_error():
    class Broken(AnalyticModel):
        def planned(self, q, task, memory=None):
            u, status, memory = super().planned(q, task, memory)
            return u * float("nan"), status, memory

    plant = PointPlant()
    with pytest.raises(ValueError, match="controller's controls u contains NaN"):
        simulate(plant, SDS(Broken(plant), 0.0), Task.track([1.0, 0.0]), torch.zeros(2, 2), duration=0.1)


def test_a_plant_ends_at_the_substep_it_leaves_the_space_timed_in_its_own_dtype():
    plant = PointPlant()
    q0 = torch.tensor([[0.955, 0.0]], dtype=torch.float64)  # q̇ = (1, 0): x = 0.955 + 0.01 k passes 1 at k = 5
    run = simulate(
        plant, SDS(AnalyticModel(plant), 0.0), Task.track([1.0, 0.0]), q0, duration=1.0, period=0.1, substeps=10
    )
    assert run.status == ["left the state space"]
    assert float(run.end[0]) == pytest.approx(0.05, rel=1e-12)  # the end of the step that left, k = 4 (0-based)
    assert float(run.q[-1, 0, 0]) == pytest.approx(0.955 + 0.05, rel=1e-12)


def test_a_run_leaves_the_thread_count_as_it_found_it(monkeypatch):
    monkeypatch.delenv("PDA_THREADS", raising=False)
    plant, seen = PointPlant(), []

    class Watching(AnalyticModel):
        def planned(self, q, task, memory=None):
            seen.append(torch.get_num_threads())
            return super().planned(q, task, memory)

    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        simulate(plant, SDS(Watching(plant), 1.0), Task.track([1.0, 0.0]), torch.zeros(3, 2), duration=0.06)
        assert set(seen) == {1} and torch.get_num_threads() == 2  # one thread for 3 plants (pda.threads)
    finally:
        torch.set_num_threads(before)


def test_plants_that_ended_keep_their_status_when_the_others_run_out_of_time():
    plant = PointPlant()
    q0 = torch.tensor([[0.5, 0.0], [-0.9, 0.0]], dtype=torch.float64)  # 0.4 and 1.8 from the goal at speed 1
    task = Task.reach([0.9, 0.0], speed=1.0, tolerance=1e-3)
    run = simulate(plant, SDS(AnalyticModel(plant), 0.0), task, q0, duration=1.0, period=0.1, substeps=2)
    assert run.status == ["reached goal", "out of time"]
    assert float(run.end[0]) == pytest.approx(0.4 - 1e-3, rel=1e-9) and float(run.end[1]) == pytest.approx(1.0)


def test_field_error_is_the_mean_velocity_less_the_field_in_force():
    """z_k = (q_{k+1} − q_k)/T − v_k(q_k), with v_k the field of the task in force at t_k (a plain loop)."""
    task = Schedule(((0.0, Task.hold([0.5, 0.2], 2.0)), (0.3, Task.track([0.0, -0.4]))))
    q0 = torch.tensor([[-0.5, 0.1], [0.2, -0.3]], dtype=torch.float64)
    controller = SDS(AnalyticModel(PointPlant()), 3.0)
    run = simulate(PointPlant(Rotation(0.4)), controller, task, q0, duration=0.6, period=0.05)
    q, t = run.q.numpy(), run.t.numpy()
    expected = np.zeros((len(t) - 1, 2, 2))
    for k in range(len(t) - 1):
        v = 2.0 * (np.array([0.5, 0.2]) - q[k]) if t[k] < 0.3 - 1e-9 else np.array([0.0, -0.4])
        expected[k] = (q[k + 1] - q[k]) / 0.05 - v
    np.testing.assert_allclose(run.field_error(task).numpy(), expected, rtol=1e-9, atol=1e-12)


def _all_in_torch(monkeypatch):
    """Every small-batch numpy path off: the loop's arrays, the plants' substeps, the local pathway."""
    import pda.local
    import sensorimotor.loop
    import sensorimotor.plants.base

    for module in (sensorimotor.loop, sensorimotor.plants.base, pda.local):
        monkeypatch.setattr(module, "NUMPY_ROWS", 0)


def _scenarios(net):
    wall = torch.zeros(20, 20)
    wall[:14, 9:11] = 1.0
    around = Task.reach([0.6, 0.6], speed=1.0, obstacles=wall, clearance=1)
    drift = PointPlant(Additive(torch.tensor([[1.5, 0.0], [0.0, 0.0], [0.0, -2.5]])))  # into the wall; out of the box
    q0 = torch.tensor([[-0.6, 0.6], [-0.6, 0.6], [-0.2, -0.7]])
    noisy = dict(sensor_noise=0.01, actuator_noise=0.05, integrator_noise=0.02, seed=3)
    schedule = Schedule(((0.0, Task.reach([0.5, 0.5], speed=3.0)), (0.3, Task.track([-0.4, 0.1]))))
    return [
        (drift, SDS(PDAModel(net), 2.0), around, q0, dict(duration=3.0, substeps=2, **noisy)),
        (PointPlant(Rotation(0.4)), analytic(), schedule, q0, dict(duration=1.0, period=0.1, substeps=3)),
    ]


def test_the_loop_keeps_small_batches_in_numpy_with_the_same_run(net, monkeypatch):
    """A small batch's loop (its arrays in numpy, :data:`sensorimotor.loop.NUMPY_ROWS`) against the
    same runs all in torch: collisions, leaving, arrivals within a period, noise, a schedule."""
    runs = [simulate(*case[:4], **case[4]) for case in _scenarios(net)]
    assert {s for run in runs for s in run.status} >= {"collision", "reached goal", "left the state space"}
    _all_in_torch(monkeypatch)
    for run, case in zip(runs, _scenarios(net)):
        slow = simulate(*case[:4], **case[4])
        assert run.status == slow.status and torch.equal(run.length, slow.length)
        for name in ("t", "q", "u", "w", "end"):
            torch.testing.assert_close(getattr(run, name), getattr(slow, name), rtol=1e-9, atol=1e-12, equal_nan=True)
        assert torch.equal(run.plan_status, slow.plan_status)


def test_tasks_of_their_own_and_what_needs_gradients_keep_the_loop_in_torch():
    """A task whose tests are its own (they may take tensors only) runs the loop in torch; so do a
    plant whose later parameters need gradients, and the rest of a run whose controls come to need
    them: the gradients flow as in an all-torch run."""

    class Late(type(Task.reach([0.0, 0.0]))):
        def reached(self, q):
            assert isinstance(q, torch.Tensor)
            return super().reached(q)

    class Moved(type(Task.reach([0.0, 0.0]))):
        def goal_state(self, q):
            return super().goal_state(q) + 0

    late = Late(goal=torch.tensor([0.5, 0.0]), speed=1.0)
    assert not late.takes_arrays and not Moved(goal=torch.zeros(2)).takes_arrays
    assert Task.reach([0.5, 0.0]).takes_arrays and Task.track([0.1, 0.0]).takes_arrays
    run = simulate(PointPlant(), analytic(), late, torch.tensor([[-0.5, 0.0]]), duration=2.0)
    assert run.status == ["reached goal"]

    class Learnt(AnalyticModel):
        def planned(self, q, task, memory=None):
            u, status, memory = super().planned(q, task, memory)
            return u * weight, status, memory

    weight = torch.tensor(1.0, dtype=torch.float64, requires_grad=True)
    sds, task, q0 = SDS(Learnt(PointPlant()), 2.0), Task.reach([0.5, 0.0]), torch.tensor([[-0.5, 0.0]])
    grads = []
    for start in (q0, q0.clone().requires_grad_()):  # the loop in numpy until the controls need gradients; in torch
        (grad,) = torch.autograd.grad(simulate(PointPlant(), sds, task, start, duration=0.1).q[-1].sum(), weight)
        grads.append(grad)
    assert float(grads[0]) != 0 and torch.equal(grads[0], grads[1])
    drift = torch.tensor([0.0, 0.3], dtype=torch.float64, requires_grad=True)
    later = Scheduled(PointPlant(), ((0.0, ()), (0.05, (Additive(drift),))))
    (along,) = torch.autograd.grad(simulate(later, analytic(0.0), task, q0, duration=0.1).q[-1].sum(), drift)
    assert float(along[1]) > 0
