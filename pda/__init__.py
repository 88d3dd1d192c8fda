"""PDA neurocontroller (position-and-direction to action), in PyTorch.

Layers, in data-flow order: :class:`Retina` → :class:`GeometryLayer` (with its
:class:`LateralGraph`) → :class:`DiffusionPlanner` → :class:`Interneurons` →
:class:`ControlLayer`, assembled in :class:`PDAController`.
"""

from pda.control import ControlLayer
from pda.controller import PDAController
from pda.defaults import default_dtype
from pda.geometry import GeometryLayer
from pda.graph import LateralGraph
from pda.interneurons import Interneurons
from pda.least_squares import CommandFit
from pda.planner import DiffusionPlanner, Plan, descend, steepest_descent
from pda.retina import Retina
from pda.solvers import Factorisation
from pda.status import Status

__all__ = [
    "CommandFit",
    "ControlLayer",
    "DiffusionPlanner",
    "Factorisation",
    "GeometryLayer",
    "Interneurons",
    "LateralGraph",
    "PDAController",
    "Plan",
    "Status",
    "Retina",
    "default_dtype",
    "descend",
    "steepest_descent",
]
__version__ = "0.1.0"
