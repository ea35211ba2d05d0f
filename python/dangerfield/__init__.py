"""dangerfield — the kinetostatic danger field of Lacevic & Rocco (IROS 2010).

The field functions are plain functions over numpy arrays, evaluated in closed
form by a Rust kernel. The layers on them are imported on first use, so that
``import dangerfield`` does not pay for Pinocchio or matplotlib:

- ``dangerfield.robots``: robot models on Pinocchio (``robots.load("puma560")``);
- ``dangerfield.obstacles``, ``dangerfield.human``: moving points, spheres and
  capsules (``Obstacles``), human arms and upper bodies as capsules;
- ``dangerfield.DangerFieldController``: the controller of Sections IV–V, with
  trajectories (``dangerfield.trajectory``) and speed scaling;
- ``dangerfield.scenarios``, ``dangerfield.simulation``, ``dangerfield.report``,
  ``dangerfield.figures``: the simulations of Section VI and beyond, their
  files and figures;
- ``dangerfield.plots``: the pictures (Figs. 1 and 3, robot fields);
- ``dangerfield.planning``: danger-aware motion planning on OMPL
  (``DangerObjective``, ``plan``).

The state-batched field functions (``cumulative_field_states`` and its
gradient, danger-vector and parts siblings) take K robot states of an L-link
chain, (K, L, 3) link arrays, in one call.
"""

from importlib import import_module
from importlib.metadata import version as _version
from typing import Any

from .field import (
    cumulative_field,
    cumulative_field_gradient,
    danger_vector,
    elementary_field,
    field_parts,
    link_integrals,
    speed_scale,
)

__version__ = _version("dangerfield")

_LAZY = {
    "robots": ("dangerfield.robots", None),
    "control": ("dangerfield.control", None),
    "human": ("dangerfield.human", None),
    "obstacles": ("dangerfield.obstacles", None),
    "trajectory": ("dangerfield.trajectory", None),
    "scenarios": ("dangerfield.scenarios", None),
    "simulation": ("dangerfield.simulation", None),
    "report": ("dangerfield.report", None),
    "figures": ("dangerfield.figures", None),
    "plots": ("dangerfield.plots", None),
    "DangerFieldController": ("dangerfield.control", "DangerFieldController"),
    "TaskModel": ("dangerfield.control", "TaskModel"),
    "Rollout": ("dangerfield.control", "Rollout"),
    "Obstacles": ("dangerfield.obstacles", "Obstacles"),
    "Trajectory": ("dangerfield.trajectory", "Trajectory"),
    "simulate": ("dangerfield.simulation", "simulate"),
    "write_outputs": ("dangerfield.report", "write_outputs"),
    "SimulationResult": ("dangerfield.simulation", "SimulationResult"),
    "SimulationDivergedError": ("dangerfield.simulation", "SimulationDivergedError"),
    "planning": ("dangerfield.planning", None),
    "planning_figures": ("dangerfield.planning_figures", None),
    "DangerObjective": ("dangerfield.planning", "DangerObjective"),
    "plan": ("dangerfield.planning", "plan"),
    "cumulative_field_states": ("dangerfield._core", "cumulative_field_states"),
    "cumulative_field_gradient_states": ("dangerfield._core", "cumulative_field_gradient_states"),
    "danger_vector_states": ("dangerfield._core", "danger_vector_states"),
    "field_parts_states": ("dangerfield._core", "field_parts_states"),
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        module, attr = _LAZY[name]
        mod = import_module(module)
        return mod if attr is None else getattr(mod, attr)
    raise AttributeError(f"module 'dangerfield' has no attribute {name!r}")


__all__ = [
    "DangerFieldController",
    "DangerObjective",
    "Obstacles",
    "Rollout",
    "Trajectory",
    "SimulationDivergedError",
    "SimulationResult",
    "TaskModel",
    "cumulative_field",
    "cumulative_field_gradient",
    "cumulative_field_gradient_states",
    "cumulative_field_states",
    "danger_vector",
    "danger_vector_states",
    "elementary_field",
    "field_parts",
    "field_parts_states",
    "figures",
    "human",
    "link_integrals",
    "obstacles",
    "plan",
    "planning",
    "planning_figures",
    "plots",
    "report",
    "scenarios",
    "speed_scale",
    "trajectory",
    "robots",
    "simulate",
    "simulation",
    "write_outputs",
]
