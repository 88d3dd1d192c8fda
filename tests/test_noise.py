"""The closed loop's noises: sensing, before the integrator and at the actuator, drawn in that order
from the seeded generator (a noise of 0 draws nothing), against a plain numpy loop."""

import numpy as np
import pytest
import torch

from sensorimotor.loop import simulate
from sensorimotor.models import AnalyticModel
from sensorimotor.plants import Additive, PointPlant
from sensorimotor.sds import SDS
from sensorimotor.tasks import Task

pytestmark = pytest.mark.usefixtures("float64")  # float64 oracles

DRIFT = np.array([0.2, -0.1])
FIELD = 1.5  # Λ of v(q) = Λ (0 − q)


def plain_loop(*, gains, q0, steps, period, sensor, integrator, actuator, seed):
    """SDS on q̇ = u + b with the exact model of q̇ = u, the set point 0 and the three noises, written
    out step by step with the noises drawn from a torch generator as the loop draws them."""
    generator = torch.Generator().manual_seed(seed)
    batch = len(gains)

    def draw(std):
        return std * torch.randn((batch, 2), generator=generator, dtype=torch.float64).numpy() if std else 0.0

    lam = np.asarray(gains)[:, None]
    q, w, previous, qs, us, ws = np.array(q0, float), np.zeros((batch, 2)), None, [], [], []
    for _ in range(steps):
        sensed = np.clip(q + draw(sensor), -1.0, 1.0)
        n = draw(integrator)
        planned = -FIELD * sensed  # Φ(s, v(s)) = v(s)
        if previous is not None:
            s_prev, planned_prev = previous
            w = w + period * lam * (planned_prev - (sensed - s_prev) / period + n)  # ẇ = λ (D + n)
        u = planned + w
        qs.append(q.copy())
        us.append(u.copy())
        ws.append(w.copy())
        previous = (sensed, planned)
        q = q + period * (u + draw(actuator) + DRIFT)  # the plant gets u + n, held over the period
    return np.array(qs), np.array(us), np.array(ws)


@pytest.mark.parametrize("noises", [(0.01, 0.05, 0.03), (0.0, 0.05, 0.03), (0.01, 0.0, 0.0), (0.0, 0.05, 0.0)])
def test_the_noises_match_a_plain_loop_drawn_in_order(noises):
    sensor, integrator, actuator = noises
    gains, q0, period, steps = [2.0, 6.0], [[0.4, -0.3], [-0.2, 0.5]], 0.05, 60
    run = simulate(
        PointPlant(Additive(DRIFT)), SDS(AnalyticModel(PointPlant()), torch.tensor(gains)), Task.hold([0, 0], FIELD),
        torch.tensor(q0), duration=period * (steps - 1), period=period, substeps=1, sensor_noise=sensor,
        integrator_noise=integrator, actuator_noise=actuator, seed=7,
    )  # fmt: skip
    qs, us, ws = plain_loop(
        gains=gains, q0=q0, steps=steps, period=period, sensor=sensor, integrator=integrator, actuator=actuator, seed=7
    )
    np.testing.assert_allclose(run.q.numpy(), qs, atol=1e-12)
    # the controller's u, before the actuator noise; none is applied from the last sample (the run ends there)
    np.testing.assert_allclose(run.u[:-1].numpy(), us[:-1], atol=1e-12)
    np.testing.assert_allclose(run.w.numpy(), ws, atol=1e-12)


def test_integrator_noise_changes_only_w_and_is_amplified_by_the_gain():
    """One step from the same state: with ẇ = λ (D + n) the step's w differs by T λ n."""
    controller, task, period = SDS(AnalyticModel(PointPlant()), torch.tensor([1.0, 4.0])), Task.track([0.5, 0.0]), 0.1
    q0, q1 = torch.tensor([[0.0, 0.0], [0.1, 0.1]]), torch.tensor([[0.05, 0.01], [0.14, 0.1]])
    state = controller(q0, period, task).state
    n = torch.tensor([[0.3, -0.2], [0.3, -0.2]])
    quiet, noisy = controller(q1, period, task, state), controller(q1, period, task, state, disturbance=n)
    torch.testing.assert_close(noisy.w - quiet.w, period * torch.tensor([[1.0], [4.0]]) * n)


def test_a_disturbance_of_the_wrong_shape_is_refused():
    controller, task = SDS(AnalyticModel(PointPlant()), 1.0), Task.track([0.5, 0.0])
    with pytest.raises(ValueError, match=r"\(B, m\) = \(2, 2\)"):
        controller(torch.zeros(2, 2), 0.1, task, disturbance=torch.zeros(2, 3))
    with pytest.raises(ValueError, match="got \\(2,\\)"):
        controller(torch.zeros(2, 2), 0.1, task, disturbance=torch.zeros(2))


@pytest.mark.parametrize("name", ["sensor_noise", "actuator_noise", "integrator_noise"])
def test_a_bad_noise_level_is_refused(name):
    with pytest.raises(ValueError, match=name):
        simulate(
            PointPlant(), SDS(AnalyticModel(PointPlant()), 1.0), Task.track([0.5, 0.0]), torch.zeros(1, 2),
            duration=0.1, **{name: -0.1},
        )  # fmt: skip
