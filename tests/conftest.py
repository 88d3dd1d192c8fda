import numpy as np
import pytest
import torch

from pda import LateralGraph


@pytest.fixture(autouse=True)
def _global_state_is_left_alone():
    """Library code leaves torch's default dtype and matplotlib's backend as it found them: every
    test fails that changes either (a test that needs float64 asks for the ``float64`` fixture)."""
    import matplotlib

    dtype, backend = torch.get_default_dtype(), matplotlib.get_backend().lower()
    yield
    changed = torch.get_default_dtype(), matplotlib.get_backend().lower()
    torch.set_default_dtype(dtype)
    assert changed == (dtype, backend), f"the test left global state changed: {changed} instead of {(dtype, backend)}"


@pytest.fixture(autouse=True)
def _saved_figures_are_readable(monkeypatch):
    """Every figure a test saves is checked first (``tests/figures.py``): no text or legend cut off,
    every shown axis labelled."""
    from matplotlib.figure import Figure

    from tests.figures import assert_readable

    save = Figure.savefig

    def savefig(self, fname, *args, **kwargs):
        assert_readable(self, name=str(fname), dpi=kwargs.get("dpi"))
        return save(self, fname, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", savefig)


@pytest.fixture
def float64():
    """Build this test's modules in float64 (the oracles are float64); restored afterwards."""
    from pda import default_dtype

    with default_dtype(torch.float64):
        yield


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


@pytest.fixture(scope="session")
def learnt_layer():
    """The self-organised 20×20 layer with the settings of ``pda train --stage geometry --seed 0``
    (400 neurons, 320,000 images, batch 256, float64), learnt once for the whole session."""
    from pda.retina import Retina
    from pda.self_organisation import SelfOrganisingLayer

    old, threads = torch.get_default_dtype(), torch.get_num_threads()
    torch.set_default_dtype(torch.float64)
    torch.set_num_threads(1)  # small products: a second thread waiting on a busy core costs more than it gives
    try:
        return SelfOrganisingLayer(Retina(20), 400, seed=0).fit(320_000, 256, torch.Generator().manual_seed(0))
    finally:
        torch.set_default_dtype(old)
        torch.set_num_threads(threads)


@pytest.fixture(scope="session")
def learnt_map(tmp_path_factory, learnt_layer):
    """The whole pipeline on the self-organised layer: its commands trained by ``pda train --geometry``
    (200,000 babbling samples): the checkpoint path and the training report."""
    import json

    from pda.checkpoint import save
    from pda.controller import PDAController
    from sensorimotor.cli import main

    out = tmp_path_factory.mktemp("learnt")
    geo, map_, report = out / "geometry.pt", out / "map.pt", out / "map.json"
    save(PDAController.from_geometry(learnt_layer.retina, learnt_layer.geometry()), geo)
    assert main(["train", "--geometry", str(geo), "--seed", "0", "--out", str(map_), "--json", str(report),
                 "--no-progress"]) == 0  # fmt: skip
    return map_, json.loads(report.read_text())
