"""dangerfield — the kinetostatic danger field of Lacevic & Rocco (IROS 2010).

The field functions are plain functions over numpy arrays, evaluated in closed
form by a Rust kernel; the robot layer (``dangerfield.robots``), the controller
(``DangerFieldController``) and the simulations build on them.
"""

from .field import (
    cumulative_field,
    cumulative_field_gradient,
    danger_vector,
    elementary_field,
    link_integrals,
)

__version__ = "0.1.0"

__all__ = [
    "cumulative_field",
    "cumulative_field_gradient",
    "danger_vector",
    "elementary_field",
    "link_integrals",
]
