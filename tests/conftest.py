import numpy as np
import pytest
import torch

from pda import LateralGraph


@pytest.fixture(autouse=True)
def _float64_default():
    """Tests compare against float64 oracles; modules are built in float64 unless a test says so."""
    old = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    yield
    torch.set_default_dtype(old)


def random_obstacle_grid(rng: np.random.Generator, size: int, density: float) -> tuple[LateralGraph, torch.Tensor]:
    """An 8-neighbour ``size × size`` grid and a random blocked mask ``(K,)``."""
    graph = LateralGraph.image_grid(size)
    blocked = torch.as_tensor(rng.random(size * size) < density)
    return graph, blocked


@pytest.fixture(scope="session")
def trained_map(tmp_path_factory):
    """A map trained from scratch by ``pda train`` (200,000 samples, plant q̇ = u): path and report."""
    import json

    from sensorimotor.cli import main

    out = tmp_path_factory.mktemp("trained")
    path, report = out / "map.pt", out / "report.json"
    assert main(["train", "--samples", "200000", "--seed", "0", "--out", str(path), "--json", str(report),
                 "--no-progress"]) == 0  # fmt: skip
    return path, json.loads(report.read_text())
