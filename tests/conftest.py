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
