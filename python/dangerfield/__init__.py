"""dangerfield — the kinetostatic danger field of Lacevic & Rocco (IROS 2010).

The field functions are plain functions over numpy arrays, evaluated in closed
form by a Rust kernel. The layers on them are imported on first use, so that
``import dangerfield`` does not pay for Pinocchio or matplotlib:

- ``dangerfield.robots``: robot models on Pinocchio (``robots.load("puma560")``);
- ``dangerfield.DangerFieldController``: the controller of Sections IV–V;
- ``dangerfield.simulation``: the simulations of Section VI;
- ``dangerfield.plots``: the pictures (Figs. 1 and 3, robot fields).
"""

from importlib import import_module
from importlib.metadata import version as _version
from typing import Any

from .field import (
    cumulative_field,
    cumulative_field_gradient,
    danger_vector,
    elementary_field,
    link_integrals,
)

__version__ = _version("dangerfield")

_LAZY = {
    "robots": ("dangerfield.robots", None),
    "control": ("dangerfield.control", None),
    "simulation": ("dangerfield.simulation", None),
    "plots": ("dangerfield.plots", None),
    "DangerFieldController": ("dangerfield.control", "DangerFieldController"),
    "TaskModel": ("dangerfield.control", "TaskModel"),
    "simulate": ("dangerfield.simulation", "simulate"),
    "write_outputs": ("dangerfield.simulation", "write_outputs"),
    "SimulationResult": ("dangerfield.simulation", "SimulationResult"),
    "SimulationDivergedError": ("dangerfield.simulation", "SimulationDivergedError"),
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        module, attr = _LAZY[name]
        mod = import_module(module)
        return mod if attr is None else getattr(mod, attr)
    raise AttributeError(f"module 'dangerfield' has no attribute {name!r}")


__all__ = [
    "DangerFieldController",
    "SimulationDivergedError",
    "SimulationResult",
    "TaskModel",
    "cumulative_field",
    "cumulative_field_gradient",
    "danger_vector",
    "elementary_field",
    "link_integrals",
    "plots",
    "robots",
    "simulate",
    "simulation",
    "write_outputs",
]
