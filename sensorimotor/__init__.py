"""Plants, SDS control, closed loops, experiments and the ``pda`` command line.

The main API is importable from here (loaded on first use, so ``import sensorimotor`` stays cheap)::

    from sensorimotor import SDS, AnalyticModel, Arm, Task, simulate

Imports :mod:`pda`; :mod:`pda` never imports this package.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

#: name → the module that defines it
_EXPORTS = {
    **dict.fromkeys(("SDS", "SDSOutput", "SDSState", "computed_torque"), "sensorimotor.sds"),
    **dict.fromkeys(("Task", "Track", "Reach", "Schedule"), "sensorimotor.tasks"),
    **dict.fromkeys(("Run", "simulate"), "sensorimotor.loop"),
    **dict.fromkeys(
        ("AnalyticModel", "InverseModel", "JointMapModel", "LearningModel", "PDAModel"), "sensorimotor.models"
    ),
    **dict.fromkeys(
        ("Plant", "PointPlant", "Bioreactor", "Arm", "ArmParams", "MujocoPlant", "Scheduled", "LinearCoordinates"),
        "sensorimotor.plants",
    ),
    **dict.fromkeys(("SignProperness", "sign_properness"), "sensorimotor.sign_properness"),
    **dict.fromkeys(("JointSpace", "ReachConfig", "reach"), "sensorimotor.reach"),
    **dict.fromkeys(("joint_network", "train_joint_map"), "sensorimotor.joint_space"),
    **dict.fromkeys(("GoalsConfig", "run_goals"), "sensorimotor.joint_goals"),
    **dict.fromkeys(("Scene",), "sensorimotor.scene"),
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'sensorimotor' has no attribute {name!r}")
    value = getattr(importlib.import_module(_EXPORTS[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])
