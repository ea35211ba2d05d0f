"""Type stub of the Rust extension. The field functions are exported as
dangerfield.cumulative_field etc. (docstrings in rust/src/python.rs); field_params
and chain_subtask serve the controller and the plots. Arguments are
array-likes, validated by the extension (ValueError naming the argument;
masked arrays, datetime64 and timedelta64 are refused). A panic inside the
extension, which would be a bug, is raised as RuntimeError; _panic_for_tests
makes one, for the test suite."""

from typing import Literal, Tuple, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray

_F = NDArray[np.float64]
_Real = Union[float, int, np.floating, np.integer]
Weighting = Literal["parameter", "length"]

def field_params(
    k1: _Real, k2: _Real, gamma: _Real, weighting: str
) -> Tuple[float, float, float, int]: ...
def link_integrals(
    point: ArrayLike, r_a: ArrayLike, v_a: ArrayLike, r_b: ArrayLike, v_b: ArrayLike
) -> Tuple[float, float, float]: ...
def cumulative_field(
    points: ArrayLike,
    r_a: ArrayLike,
    v_a: ArrayLike,
    r_b: ArrayLike,
    v_b: ArrayLike,
    *,
    k1: _Real = 1.0,
    k2: _Real = 1.0,
    gamma: _Real = 1.0,
    weighting: Weighting = "parameter",
) -> Union[_F, float]: ...
def cumulative_field_gradient(
    points: ArrayLike,
    r_a: ArrayLike,
    v_a: ArrayLike,
    r_b: ArrayLike,
    v_b: ArrayLike,
    *,
    k1: _Real = 1.0,
    k2: _Real = 1.0,
    gamma: _Real = 1.0,
    weighting: Weighting = "parameter",
) -> Tuple[Union[_F, float], _F]: ...
def danger_vector(
    points: ArrayLike,
    r_a: ArrayLike,
    v_a: ArrayLike,
    r_b: ArrayLike,
    v_b: ArrayLike,
    *,
    k1: _Real = 1.0,
    k2: _Real = 1.0,
    gamma: _Real = 1.0,
    weighting: Weighting = "parameter",
) -> _F: ...
def elementary_field(
    points: ArrayLike,
    r_t: ArrayLike,
    v_t: ArrayLike,
    *,
    k1: _Real = 1.0,
    k2: _Real = 1.0,
    gamma: _Real = 1.0,
) -> Union[_F, float]: ...
def chain_subtask(
    obstacles: _F,
    radii: _F | None,
    chain: _F,
    jacobian: _F,
    dq: _F,
    point_support: _F,
    segment_support: _F,
    k_f: float,
    k1: float,
    k2: float,
    gamma: float,
    weighting: int,
) -> Tuple[_F, _F, _F, _F, _F, _F]: ...
def field_parts(
    points: ArrayLike,
    r_a: ArrayLike,
    v_a: ArrayLike,
    r_b: ArrayLike,
    v_b: ArrayLike,
    *,
    k1: _Real = 1.0,
    k2: _Real = 1.0,
    gamma: _Real = 1.0,
    weighting: Weighting = "parameter",
) -> Tuple[_F, _F]: ...

class Controller:
    """The controller's arithmetic after Pinocchio (rust/src/control.rs); built
    and driven by dangerfield.control.DangerFieldController, not meant to be
    called directly."""

    def __init__(self, *args: object) -> None: ...
    def step(self, *args: object, **kwargs: object) -> Tuple[_F, ...]: ...
    def simulate(self, *args: object) -> Tuple[object, ...]: ...

class RigidBodies:
    """A robot's rigid bodies for M(q) and b + g (rust/src/dynamics.rs); built
    by dangerfield.robots.Robot.rigid_bodies()."""

    def __init__(self, *args: object) -> None: ...
    def mass_and_bias(self, q: _F, dq: _F) -> Tuple[_F, _F]: ...

def _panic_for_tests(place: Literal["caller", "pool"]) -> None: ...

# State batches (rust/src/states.rs): K states of an L-link chain at once.
# r_a, v_a, r_b, v_b are (K, L, 3); points (N, 3), shared by every state, or
# (K, N, 3). Row k of a result is bit for bit the single-state function's on
# state k's links and points.
def cumulative_field_states(
    points: ArrayLike,
    r_a: ArrayLike,
    v_a: ArrayLike,
    r_b: ArrayLike,
    v_b: ArrayLike,
    *,
    k1: _Real = 1.0,
    k2: _Real = 1.0,
    gamma: _Real = 1.0,
    weighting: Weighting = "parameter",
) -> _F: ...
def cumulative_field_gradient_states(
    points: ArrayLike,
    r_a: ArrayLike,
    v_a: ArrayLike,
    r_b: ArrayLike,
    v_b: ArrayLike,
    *,
    k1: _Real = 1.0,
    k2: _Real = 1.0,
    gamma: _Real = 1.0,
    weighting: Weighting = "parameter",
) -> Tuple[_F, _F]: ...
def danger_vector_states(
    points: ArrayLike,
    r_a: ArrayLike,
    v_a: ArrayLike,
    r_b: ArrayLike,
    v_b: ArrayLike,
    *,
    k1: _Real = 1.0,
    k2: _Real = 1.0,
    gamma: _Real = 1.0,
    weighting: Weighting = "parameter",
) -> _F: ...
def field_parts_states(
    points: ArrayLike,
    r_a: ArrayLike,
    v_a: ArrayLike,
    r_b: ArrayLike,
    v_b: ArrayLike,
    *,
    k1: _Real = 1.0,
    k2: _Real = 1.0,
    gamma: _Real = 1.0,
    weighting: Weighting = "parameter",
) -> Tuple[_F, _F]: ...
def link_distances(obstacles: _F, chain: _F, link_radii: _F) -> _F: ...
