"""Plants: dynamics ``q̇ = f(t, q, u, params)``, state-space bounds, and an exact inverse model.

The point plant (000 §5), the bioreactor (002 §3.1) and the 3-joint arm (002 §3.2).
"""

import math
from collections.abc import Callable

from sensorimotor.plants.arm import NOMINAL, PERTURBED, Arm, ArmParams
from sensorimotor.plants.base import Plant, Scheduled
from sensorimotor.plants.bioreactor import Bioreactor, BioreactorParams
from sensorimotor.plants.point import Additive, PointPlant, RadialRotation, Rotation, rotate

#: The 2-D plants by name, for ``pda train --plant``: a constructor each.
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


__all__ = [
    "NOMINAL",
    "PERTURBED",
    "PLANTS",
    "Additive",
    "Arm",
    "ArmParams",
    "Bioreactor",
    "BioreactorParams",
    "Plant",
    "PointPlant",
    "RadialRotation",
    "Rotation",
    "Scheduled",
    "make_plant",
    "rotate",
]
