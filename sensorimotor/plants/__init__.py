"""Plants: dynamics ``q̇ = f(t, q, u, params)``, state-space bounds, and an exact inverse model.

The point plant (1997 paper §5), the linear plant with any number of controls (§3.2), the
bioreactor (chapter §3.1), the 3-joint arm (chapter §3.2), and any MuJoCo model (:class:`MujocoPlant`,
with the arm shipped as an MJCF file, :data:`ARM_XML`).
"""

import math
from collections.abc import Callable

from sensorimotor.plants.arm import NOMINAL, PERTURBED, Arm, ArmParams, absolute, relative
from sensorimotor.plants.base import Plant, Scheduled, SupportsSimplifiedInverse
from sensorimotor.plants.bioreactor import Bioreactor, BioreactorParams
from sensorimotor.plants.coordinates import LinearCoordinates
from sensorimotor.plants.linear import LinearParams, LinearPlant
from sensorimotor.plants.mujoco import ARM_XML, MujocoPlant, in_chapter_angles, mujoco_arm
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
    "ARM_XML",
    "NOMINAL",
    "PERTURBED",
    "PLANTS",
    "Additive",
    "Arm",
    "ArmParams",
    "Bioreactor",
    "BioreactorParams",
    "LinearCoordinates",
    "LinearParams",
    "LinearPlant",
    "MujocoPlant",
    "Plant",
    "PointPlant",
    "RadialRotation",
    "Rotation",
    "Scheduled",
    "SupportsSimplifiedInverse",
    "absolute",
    "in_chapter_angles",
    "make_plant",
    "mujoco_arm",
    "relative",
    "rotate",
]
