"""The kinetostatic danger field of moving line segments, in closed form.

Every function here hands its arguments to the Rust extension
(``dangerfield._core``), which validates them (a ValueError naming the
argument for anything amiss), reads float64 arrays in place (anything else
array-like is converted first) and evaluates the closed-form antiderivatives
of eq. (12) of Lacevic & Rocco (IROS 2010). Units:
positions in metres, velocities in metres per second. With eq. (12) as
printed (``weighting="parameter"``) I1 is in 1/m and I2, I3 in 1/(m·s), so
the field has units k1·m⁻¹ + k2·m⁻¹·s⁻¹; with ``weighting="length"`` each
contribution is multiplied by the link length (k1 + k2·s⁻¹). Nothing is
integrated numerically.

A field point exactly on a link (its interior or an end) is a singular point
of the field: the value there is ``+inf``, never NaN, and the gradient and the
danger vector, whose direction is undefined there, are returned as zeros. The
rest of a batch is unaffected. See ``docs/derivation.md`` (Singular points).
"""

from __future__ import annotations

from typing import Literal, Tuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core

Weighting = Literal["parameter", "length"]


def _as_float_array(value: ArrayLike, name: str) -> NDArray[np.float64]:
    """float64 view or copy of an array-like that is not a float64 ndarray.

    Called by the extension (rust/src/python.rs) for such arguments; it checks
    shapes, finiteness and the parameters itself, naming the argument."""
    try:
        arr = np.asarray(value)
    except Exception as exc:  # ragged lists and the like
        raise ValueError(f"{name} must be an array of real numbers: {exc}") from None
    if arr.dtype == object or not (
        np.issubdtype(arr.dtype, np.number) or arr.dtype == np.bool_
    ):
        raise ValueError(f"{name} must be an array of real numbers, got dtype {arr.dtype}")
    if np.iscomplexobj(arr):
        raise ValueError(f"{name} must be real, got dtype {arr.dtype}")
    return arr.astype(np.float64, copy=False)


def _finite(arr: NDArray[np.float64], name: str) -> NDArray[np.float64]:
    """arr, checked finite (for the Python layers' own numpy work)."""
    if not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(
            f"{name} must be finite, got {arr[tuple(bad)]} at index {tuple(int(i) for i in bad)}"
        )
    return arr


def _points(points: ArrayLike) -> Tuple[NDArray[np.float64], bool]:
    """(N, 3) float64 points and whether a single (3,) point was given, checked finite."""
    arr = _as_float_array(points, "points")
    if arr.ndim == 1 and arr.shape == (3,):
        return _finite(arr.reshape(1, 3), "points"), True
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3) or (3,), got {arr.shape}")
    return _finite(arr, "points"), False


def link_integrals(
    point: ArrayLike, r_a: ArrayLike, v_a: ArrayLike, r_b: ArrayLike, v_b: ArrayLike
) -> Tuple[float, float, float]:
    """The three integrals of eq. (12) for one field point and one link.

    With x(t) = r − r_s(t) and v(t) = v_s(t) on t ∈ [0, 1] (eqs. 3–6)::

        I1 = ∫ 1/|x| dt,   I2 = ∫ |v|/|x|² dt,   I3 = ∫ (x·v)/|x|³ dt.

    Parameters are 3-vectors: the field point, the link's first end and its
    velocity, the second end and its velocity. I1 is in 1/m, I2 and I3 in
    1/(m·s). A point on the link is a singular point: I1 = +inf, I2 = +inf
    when the link moves (0 at rest), and I3, whose sign has no limit there,
    is reported as 0, so that the field of eq. (12) is +inf and never NaN.
    """
    return _core.link_integrals(point, r_a, v_a, r_b, v_b)


def cumulative_field(
    points: ArrayLike,
    r_a: ArrayLike,
    v_a: ArrayLike,
    r_b: ArrayLike,
    v_b: ArrayLike,
    *,
    k1: float = 1.0,
    k2: float = 1.0,
    gamma: float = 1.0,
    weighting: Weighting = "parameter",
) -> NDArray[np.float64] | float:
    """Cumulative kinetostatic danger field CDF(r) of a chain of links (eqs. 9, 12).

    Parameters
    ----------
    points : (N, 3) or (3,) array_like
        Field points, metres.
    r_a, v_a, r_b, v_b : (L, 3) array_like
        Link i runs from ``r_a[i]`` (velocity ``v_a[i]``) to ``r_b[i]``
        (velocity ``v_b[i]``); metres and metres per second.
    k1, k2 : float, >= 0
        Weights of the static and kinetic parts of eq. (11).
    gamma : float, >= 1
        Offset of the direction term of eq. (11).
    weighting : {"parameter", "length"}
        ``"parameter"`` integrates over the normalised parameter t ∈ [0, 1] as
        eq. (12) prints it; ``"length"`` over arc length as eq. (2) defines it
        (each link's contribution times its length), which makes the field
        invariant when a link is cut into collinear pieces.

    Returns
    -------
    (N,) ndarray, or a float for a single (3,) point. ``+inf`` where a
    point lies on a link.
    """
    return _core.cumulative_field(points, r_a, v_a, r_b, v_b, k1, k2, gamma, weighting)


def cumulative_field_gradient(
    points: ArrayLike,
    r_a: ArrayLike,
    v_a: ArrayLike,
    r_b: ArrayLike,
    v_b: ArrayLike,
    *,
    k1: float = 1.0,
    k2: float = 1.0,
    gamma: float = 1.0,
    weighting: Weighting = "parameter",
) -> Tuple[NDArray[np.float64] | float, NDArray[np.float64]]:
    """The field and its exact gradient ∇CDF(r) with respect to the field point.

    Same arguments as :func:`cumulative_field`. Returns ``(values (N,),
    gradients (N, 3))`` (a float and a (3,) array for a single point); the gradient is in
    field units per metre and points towards rising danger. At a point on a
    link the value is ``+inf`` and the gradient is undefined: it is returned as
    zeros there, never NaN.
    """
    return _core.cumulative_field_gradient(points, r_a, v_a, r_b, v_b, k1, k2, gamma, weighting)


def danger_vector(
    points: ArrayLike,
    r_a: ArrayLike,
    v_a: ArrayLike,
    r_b: ArrayLike,
    v_b: ArrayLike,
    *,
    k1: float = 1.0,
    k2: float = 1.0,
    gamma: float = 1.0,
    weighting: Weighting = "parameter",
) -> NDArray[np.float64]:
    """The danger vector of eq. (10): CDF(r) · ∇CDF(r)/|∇CDF(r)|, shape (N, 3).

    Its length is the field value and it points towards rising danger. Where
    the gradient vanishes (a point of symmetry) or the point lies on a link the
    direction is undefined and the vector is returned as zeros.
    """
    return _core.danger_vector(points, r_a, v_a, r_b, v_b, k1, k2, gamma, weighting)


def elementary_field(
    points: ArrayLike,
    r_t: ArrayLike,
    v_t: ArrayLike,
    *,
    k1: float = 1.0,
    k2: float = 1.0,
    gamma: float = 1.0,
) -> NDArray[np.float64] | float:
    """The elementary kinetostatic danger field of one moving point, eq. (11).

    ``k1/|r − r_t| + k2 |v_t| (γ + cos∠(r − r_t, v_t)) / |r − r_t|²`` for each
    of the (N, 3) points; ``r_t`` and ``v_t`` are 3-vectors. ``+inf`` at r_t.
    """
    return _core.elementary_field(points, r_t, v_t, k1, k2, gamma)
