"""Plants: dynamics ``q̇ = f(t, q, u, params)``, state-space bounds, and an exact inverse model."""

from sensorimotor.plants.base import Plant
from sensorimotor.plants.point import Additive, PointPlant, RadialRotation, Rotation, rotate

__all__ = ["Additive", "Plant", "PointPlant", "RadialRotation", "Rotation", "rotate"]
