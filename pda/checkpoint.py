"""Save and load a PDA network: every learnt table and the settings needed to rebuild it.

A checkpoint is a ``torch.save`` file of plain dicts, numbers, strings and tensors, read back with
``torch.load(weights_only=True)``, so loading never executes code. It holds the retina settings
(size, box, radius and dimension ``n``), the planner settings, and the tensors of the layers that
learning changes: the geometry layer's filters ``(K, P)`` (dense, or for a sparse layer their
``filter_indices (2, nnz)`` and ``filter_values (nnz,)``), the lateral graph (node positions
``(K, n)``, connections ``(U, 2)``, conductances ``(U,)``) and the control layer's commands
``(E, m)`` with their firing mass ``(E,)`` (so that training can resume). ``holds`` says what the
file holds: the layers of every network, and ``"commands"`` once they are trained (a
``pda train --stage geometry`` file has none; :func:`load_trained` refuses it). ``metadata`` holds
what the trainer records (plant, samples, seed, quality) as plain JSON values, and ``generator`` (optional) the state of
the random generator, so that resumed training continues the stream of random draws.

Example:
    >>> import tempfile, pathlib
    >>> net = PDAController.prewired(8)
    >>> path = save(net, pathlib.Path(tempfile.mkdtemp()) / "net.pt")
    >>> bool((load(path).control.commands == net.control.commands).all())
    True
"""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import torch

from pda.atomic import atomic_write
from pda.control import ControlLayer
from pda.controller import PDAController
from pda.geometry import GeometryLayer
from pda.graph import LateralGraph
from pda.interneurons import Interneurons
from pda.planner import DiffusionPlanner
from pda.retina import Retina

FORMAT = "pda-checkpoint"
VERSION = 1
LAYERS = ("retina", "geometry", "graph", "planner")  # what every checkpoint holds; "commands" once trained
_TENSORS = ("positions", "pairs", "conductance", "commands")  # and the filters, and "weight" (default 0)


def save(
    net: PDAController, path: str | Path, metadata: dict | None = None, generator: torch.Generator | None = None
) -> Path:
    """Write ``net`` to ``path`` atomically, with ``metadata`` (plain JSON values) and the state of
    ``generator`` if given.

    Raises:
        ValueError: ``metadata`` holds something other than JSON values (it could not be loaded).
    """
    data = _contents(net, metadata, generator)
    return atomic_write(path, lambda tmp: torch.save(data, tmp))


def save_to(net: PDAController, file: str, metadata: dict | None = None, generator: torch.Generator | None = None):
    """:func:`save` into an open temporary ``file`` (for writing several files all or none)."""
    torch.save(_contents(net, metadata, generator), file)


def _contents(net: PDAController, metadata: dict | None, generator: torch.Generator | None) -> dict:
    try:
        metadata = json.loads(json.dumps(dict(metadata or {}), allow_nan=False))
    except (TypeError, ValueError) as err:
        raise ValueError(
            f"checkpoint metadata must be plain JSON values (numbers, strings, lists, dicts): {err}"
        ) from None
    graph, retina, planner = net.geometry.graph, net.retina, net.planner
    u = graph.num_edges // 2
    data = {
        "format": FORMAT,
        "version": VERSION,
        "retina": {
            "size": retina.size,
            "low": retina.low,
            "high": retina.high,
            "radius": retina.radius,
            "dim": retina.dim,
        },  # fmt: skip
        "planner": planner.settings(),
        "tensors": {
            **_filters(net.geometry.filters.detach().cpu()),
            "positions": graph.positions.detach().cpu(),
            "pairs": graph.edges[:u].detach().cpu(),
            "conductance": graph.conductance[:u].detach().cpu(),
            "commands": net.control.commands.detach().cpu(),
            "weight": net.control.weight.detach().cpu(),
        },
        "holds": list(holds(net)),
        "metadata": metadata,
    }
    if generator is not None:
        data["generator"] = generator.get_state()
    return data


def holds(net: PDAController) -> tuple[str, ...]:
    """What ``net`` holds: its layers, and ``"commands"`` when any command is non-zero (trained or
    pre-wired; a freshly self-organised layer has none)."""
    trained = bool(net.control.commands.count_nonzero())
    return LAYERS + (("commands",) if trained else ())


def _filters(filters: torch.Tensor) -> dict:
    """The filters as checkpoint tensors: dense, or a sparse layer's indices and values."""
    if not filters.is_sparse:
        return {"filters": filters}
    filters = filters.coalesce()
    return {"filter_indices": filters.indices(), "filter_values": filters.values()}


def _read_filters(tensors: dict, k: int, pixels: int) -> torch.Tensor:
    """The filters ``(K, P)`` stored in ``tensors`` (checked: a malformed entry raises ValueError)."""
    if isinstance(tensors.get("filters"), torch.Tensor):
        return tensors["filters"]
    indices, values = tensors.get("filter_indices"), tensors.get("filter_values")
    if not (isinstance(indices, torch.Tensor) and isinstance(values, torch.Tensor)):
        raise ValueError("checkpoint lacks the geometry layer's filters")
    if indices.dtype != torch.long or indices.ndim != 2 or indices.shape[0] != 2 or values.shape != indices.shape[1:]:
        raise ValueError(f"sparse filters need long indices (2, nnz) and values (nnz,), got {tuple(indices.shape)} "
                         f"{indices.dtype} and {tuple(values.shape)}")  # fmt: skip
    if indices.numel() and (bool((indices < 0).any()) or int(indices[0].max()) >= k or int(indices[1].max()) >= pixels):
        raise ValueError(f"sparse filter indices must lie in [0, {k}) × [0, {pixels})")
    if not values.is_floating_point() or not bool(torch.isfinite(values).all()):
        raise ValueError("sparse filter values must be finite floating-point numbers")
    return torch.sparse_coo_tensor(indices, values, (k, pixels), check_invariants=True).coalesce()


def _read(path: str | Path, map_location) -> dict:
    """The checked top level of the checkpoint at ``path``."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        data = torch.load(path, map_location=map_location, weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, ValueError, OSError) as err:
        first = (str(err).strip().splitlines() or [""])[0]  # torch's messages run over many lines
        raise ValueError(f"{path} is not a readable PDA checkpoint ({type(err).__name__}: {first})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"{path} is not a PDA checkpoint (no format tag {FORMAT!r})")
    if data.get("version") != VERSION:
        raise ValueError(f"{path} has checkpoint version {data.get('version')!r}; this library reads {VERSION}")
    data.setdefault("metadata", {})
    for key in ("retina", "planner", "tensors", "metadata"):
        if not isinstance(data.get(key), dict):
            raise ValueError(f"{path}: checkpoint entry {key!r} is missing or not a mapping")
    if "holds" in data and not (isinstance(data["holds"], list) and set(data["holds"]) <= {*LAYERS, "commands"}):
        raise ValueError(f"{path}: the entry 'holds' must list some of {', '.join((*LAYERS, 'commands'))}")
    if "generator" in data and not (
        isinstance(data["generator"], torch.Tensor) and data["generator"].dtype == torch.uint8
    ):
        raise ValueError(f"{path}: the generator state must be a uint8 tensor")
    return data


def read_info(path: str | Path) -> tuple[dict, torch.Tensor | None]:
    """The ``metadata`` and the random generator state (or None) stored with a checkpoint."""
    data = _read(path, "cpu")
    return data["metadata"], data.get("generator")


def load(path: str | Path, map_location: str | torch.device = "cpu") -> PDAController:
    """Rebuild the network saved at ``path``.

    Raises:
        FileNotFoundError: no such file.
        ValueError: the file is not a PDA checkpoint, has another version, misses or has
            malformed entries (shapes, NaN commands, bad settings).
    """
    data = _read(path, map_location)
    tensors = data["tensors"]
    missing = [name for name in _TENSORS if not isinstance(tensors.get(name), torch.Tensor)]
    if missing:
        raise ValueError(f"{path}: checkpoint lacks the tensors {', '.join(missing)}")
    commands = tensors["commands"]
    tensors.setdefault("weight", torch.zeros(commands.shape[0], dtype=commands.dtype))  # nothing learnt
    for name in ("commands", "weight"):
        if not tensors[name].is_floating_point() or not bool(torch.isfinite(tensors[name]).all()):
            raise ValueError(f"{path}: the control layer's {name} must be finite floating-point values")
    try:
        graph = LateralGraph(tensors["positions"], tensors["pairs"], tensors["conductance"])
        retina = Retina(**data["retina"], dtype=graph.positions.dtype)
        filters = _read_filters(tensors, graph.num_nodes, retina.num_pixels)
        geometry = GeometryLayer(filters.to(graph.positions.dtype), graph)
        settings = DiffusionPlanner.SETTINGS
        planner = DiffusionPlanner(graph, **{k: v for k, v in data["planner"].items() if k in settings})
        dtype = graph.positions.dtype
        control = ControlLayer(commands.to(dtype), tensors["weight"].to(dtype))
        net = PDAController(retina, geometry, planner, Interneurons(graph), control)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{path}: malformed checkpoint: {err}") from None
    return net


def load_trained(path: str | Path, map_location: str | torch.device = "cpu", *, dim: int = 2) -> PDAController:
    """:func:`load` for a command that steers a plant: the network must be ``dim``-dimensional and
    hold trained commands.

    Raises:
        ValueError: another kind of network (a joint-space map, a geometry layer without commands),
            naming the command that makes the right one; or anything :func:`load` refuses.
    """
    net = load(path, map_location)
    if net.dim != dim:
        raise ValueError(
            f"{path} holds a network over {net.dim} dimensions (a joint-space map: pda reach and pda goals use it); "
            f"this command needs a {dim}-D network, made by pda train --out map.pt"
        )
    if "commands" not in holds(net):
        raise ValueError(
            f"{path} holds a geometry layer without trained commands (as pda train --stage geometry writes it); "
            f"train its commands first with pda train --geometry {path} --out map.pt and give that map"
        )
    return net
