"""Plants: dynamics ``q̇ = f(t, q, u, params)``, state-space bounds, and an exact inverse model."""

import math
from collections.abc import Callable

from sensorimotor.plants.base import Plant
from sensorimotor.plants.point import Additive, PointPlant, RadialRotation, Rotation, rotate

#: Plants by name, for the command line: a constructor each.
PLANTS: dict[str, Callable[[], Plant]] = {
    "point": PointPlant,
    "point-rotated": lambda: PointPlant(Rotation(math.pi / 4)),
    "point-inhomogeneous": lambda: PointPlant(RadialRotation()),
}


def make_plant(name: str) -> Plant:
    """The plant called ``name`` (see ``PLANTS``)."""
    if name not in PLANTS:
        raise ValueError(f"unknown plant {name!r}; choose one of {', '.join(PLANTS)}")
    return PLANTS[name]()


__all__ = ["PLANTS", "Additive", "Plant", "PointPlant", "RadialRotation", "Rotation", "make_plant", "rotate"]
