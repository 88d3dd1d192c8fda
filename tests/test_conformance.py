"""One suite over every module: shapes, dtype and device moves, state_dict round trip, determinism."""

import pytest
import torch

from pda import PDAController

Q = torch.tensor([[-0.33, 0.22], [0.52, -0.61], [0.04, 0.03]])  # away from pixel boundaries
V = torch.tensor([[1.0, 0.0], [0.3, 0.4], [-1.0, 1.0]])
GOAL = torch.tensor([[0.43, 0.37], [-0.52, 0.48], [0.66, -0.23]])


def outputs(net: PDAController) -> dict[str, torch.Tensor]:
    dtype = net.retina.centres.dtype
    device = net.retina.centres.device
    q, v, goal = (t.to(dtype=dtype, device=device) for t in (Q, V, GOAL))
    u_plan, plan = net.plan_command(q, goal, 1.0)
    return {
        "image": net.retina(q),
        "occupancy": net.occupancy(q),
        "direction": net.direction_command(q, v),
        "plan": u_plan,
        "potential": plan.potential,
        "flow": plan.flow,
        "displacement": net.displacement_command(q, v, 0.3),
    }


SHAPES = {
    "image": (3, 20, 20),
    "occupancy": (3, 400),
    "direction": (3, 2),
    "plan": (3, 2),
    "potential": (3, 400),
    "flow": (3, 2964),
    "displacement": (3, 2),
}


@pytest.mark.parametrize("method", ["direct", "spreading"])
def test_shapes_and_float64(method):
    torch.set_default_dtype(torch.float32)
    net = PDAController.prewired(method=method)
    out32 = outputs(net)
    for name, t in out32.items():
        assert t.shape == SHAPES[name] and t.dtype == torch.float32, name
    out64 = outputs(net.to(torch.float64))
    for name, t in out64.items():
        assert t.dtype == torch.float64, name
        tol = 2e-3 if method == "direct" else 2e-2  # spreading stops at its float32 tolerance
        torch.testing.assert_close(t.float(), out32[name], atol=tol, rtol=tol)


def test_state_dict_round_trip():
    a, b = PDAController.prewired(), PDAController.prewired()
    a.control.commands.add_(torch.randn(a.control.commands.shape, generator=torch.Generator().manual_seed(0)))
    b.load_state_dict(a.state_dict())
    for name, t in outputs(a).items():
        assert torch.equal(t, outputs(b)[name]), name
    assert not any(True for _ in a.parameters())  # weights are buffers, not optimiser parameters


def test_deterministic():
    first, second = outputs(PDAController.prewired()), outputs(PDAController.prewired())
    for name in first:
        assert torch.equal(first[name], second[name]), name


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_cuda_matches_cpu():
    net = PDAController.prewired()
    cpu = outputs(net)
    gpu = outputs(net.to("cuda"))
    for name, t in gpu.items():
        assert t.device.type == "cuda", name
        torch.testing.assert_close(t.cpu(), cpu[name], atol=1e-6, rtol=1e-6)
