"""The options that name an obstacle map (``pda plan``, ``pda navigate``) and the map they name.

The map modules load torch: they are imported when a map is made, not when the options are read.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from sensorimotor.cli._parser import Parser
    from sensorimotor.maps.grid import GridMap


def add_map_options(p: Parser) -> None:
    """The options that name a map: ``--map`` and, for procedural maps and images, their settings."""
    p.add_argument("--map", required=True, help="a Moving AI .map, an image (dark = obstacle) or rooms|maze|blocks")
    p.add_argument("--size", type=int, default=64, help="size of a procedural map (default 64)")
    p.add_argument("--seed", type=int, default=0, help="seed of a procedural map (default 0)")
    p.add_argument("--threshold", type=int, default=128, help="images: gray value >= this is free (default 128)")


def load(spec: str, size: int, seed: int, threshold: int) -> GridMap:
    """A map file (``.map`` or an image), or a built-in procedural map by name (``rooms``, ``maze``, ``blocks``)."""
    from sensorimotor.maps.files import read_map
    from sensorimotor.maps.procedural import make_map

    if is_procedural(spec):
        return make_map(spec, size, seed)
    return read_map(spec, threshold=threshold)


def is_procedural(spec: str) -> bool:
    """Whether ``--map spec`` names a built-in procedural map (a file of that name wins)."""
    from sensorimotor.maps.procedural import MAPS

    return spec in MAPS and not Path(spec).exists()
