"""Type stub of the private Rust extension; call the wrappers in dangerfield.field."""

from typing import Tuple

import numpy as np
from numpy.typing import NDArray

_F = NDArray[np.float64]

def link_integrals(point: _F, r_a: _F, v_a: _F, r_b: _F, v_b: _F) -> Tuple[float, float, float]: ...
def cumulative_field(
    points: _F, r_a: _F, v_a: _F, r_b: _F, v_b: _F,
    k1: float, k2: float, gamma: float, weighting: int,
) -> _F: ...
def cumulative_field_gradient(
    points: _F, r_a: _F, v_a: _F, r_b: _F, v_b: _F,
    k1: float, k2: float, gamma: float, weighting: int,
) -> Tuple[_F, _F]: ...
def danger_vector(
    points: _F, r_a: _F, v_a: _F, r_b: _F, v_b: _F,
    k1: float, k2: float, gamma: float, weighting: int,
) -> _F: ...
def elementary_field(points: _F, r_t: _F, v_t: _F, k1: float, k2: float, gamma: float) -> _F: ...
