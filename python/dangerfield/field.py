"""The kinetostatic danger field of moving line segments, in closed form.

Every function here validates and converts its arguments, then hands plain
float64 arrays to the Rust kernel (``dangerfield._core``), which evaluates the
closed-form antiderivatives of eq. (12) of Lacevic & Rocco (IROS 2010). Units:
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

import math
from typing import Literal, Tuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core

Weighting = Literal["parameter", "length"]
_WEIGHTINGS = {"parameter": 0, "length": 1}
_LINK_NAMES = ("r_a", "v_a", "r_b", "v_b")


def _as_float_array(value: ArrayLike, name: str) -> NDArray[np.float64]:
    """float64 view or copy of an array-like. Finiteness is checked by the
    kernel, which names the argument and the offending row."""
    if type(value) is np.ndarray and value.dtype == np.float64:
        return value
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
    if not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(
            f"{name} must be finite, got {arr[tuple(bad)]} at index {tuple(int(i) for i in bad)}"
        )
    return arr


def _points(points: ArrayLike) -> Tuple[NDArray[np.float64], bool]:
    arr = _as_float_array(points, "points")
    if arr.ndim == 1:
        if arr.shape != (3,):
            raise ValueError(f"points must have shape (N, 3) or (3,), got {arr.shape}")
        return arr.reshape(1, 3), True
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3) or (3,), got {arr.shape}")
    return arr, False


def _links(r_a: ArrayLike, v_a: ArrayLike, r_b: ArrayLike, v_b: ArrayLike):
    # The common case of a control loop, checked in a few attribute reads.
    if (
        type(r_a) is np.ndarray
        and type(v_a) is np.ndarray
        and type(r_b) is np.ndarray
        and type(v_b) is np.ndarray
        and r_a.dtype == v_a.dtype == r_b.dtype == v_b.dtype == np.float64
        and r_a.ndim == 2
        and r_a.shape[1] == 3
        and r_a.shape == v_a.shape == r_b.shape == v_b.shape
    ):
        return r_a, v_a, r_b, v_b
    out = []
    for name, value in zip(_LINK_NAMES, (r_a, v_a, r_b, v_b)):
        arr = _as_float_array(value, name)
        if arr.ndim != 2:
            if arr.shape == (3,):
                arr = arr.reshape(1, 3)
            elif arr.shape == (0,):
                arr = arr.reshape(0, 3)
        if arr.ndim != 2 or arr.shape[1] != 3:
            raise ValueError(f"{name} must have shape (L, 3), got {arr.shape}")
        out.append(arr)
    n = out[0].shape[0]
    for name, arr in zip(("v_a", "r_b", "v_b"), out[1:]):
        if arr.shape[0] != n:
            raise ValueError(
                f"{name} must have the same number of links as r_a ({n}), got {arr.shape[0]}"
            )
    return out


def _real(value: float, name: str) -> float:
    try:
        as_float = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(as_float):
        raise ValueError(f"{name} must be finite, got {as_float}")
    return as_float


def _params(k1: float, k2: float, gamma: float, weighting: str = "parameter"):
    k1f, k2f, gf = _real(k1, "k1"), _real(k2, "k2"), _real(gamma, "gamma")
    if k1f < 0:
        raise ValueError(f"k1 must be >= 0, got {k1}")
    if k2f < 0:
        raise ValueError(f"k2 must be >= 0, got {k2}")
    if gf < 1:
        raise ValueError(
            "gamma must be >= 1 (eq. 11; below 1 the field goes negative behind the motion), "
            f"got {gamma}"
        )
    try:
        code = _WEIGHTINGS[weighting]
    except (KeyError, TypeError):
        raise ValueError(
            f"weighting must be 'parameter' (eq. 12) or 'length' (eq. 2), got {weighting!r}"
        ) from None
    return k1f, k2f, gf, code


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
    pts, _ = _points(point)
    if pts.shape[0] != 1:
        raise ValueError(f"point must have shape (3,), got {np.shape(point)}")
    vecs = []
    for name, value in (("r_a", r_a), ("v_a", v_a), ("r_b", r_b), ("v_b", v_b)):
        arr = _as_float_array(value, name)
        if arr.shape != (3,):
            raise ValueError(f"{name} must have shape (3,), got {arr.shape}")
        vecs.append(_finite(arr, name))
    return _core.link_integrals(pts[0], *vecs)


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
) -> NDArray[np.float64]:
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
    (N,) ndarray, or a 0-d value for a single (3,) point. ``+inf`` where a
    point lies on a link.
    """
    pts, single = _points(points)
    links = _links(r_a, v_a, r_b, v_b)
    k1f, k2f, gf, w = _params(k1, k2, gamma, weighting)
    values = _core.cumulative_field(pts, *links, k1f, k2f, gf, w)
    return values[0] if single else values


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
) -> Tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The field and its exact gradient ∇CDF(r) with respect to the field point.

    Same arguments as :func:`cumulative_field`. Returns ``(values (N,),
    gradients (N, 3))`` (``(), (3,)`` for a single point); the gradient is in
    field units per metre and points towards rising danger. At a point on a
    link the value is ``+inf`` and the gradient is undefined: it is returned as
    zeros there, never NaN.
    """
    pts, single = _points(points)
    links = _links(r_a, v_a, r_b, v_b)
    k1f, k2f, gf, w = _params(k1, k2, gamma, weighting)
    values, grads = _core.cumulative_field_gradient(pts, *links, k1f, k2f, gf, w)
    return (values[0], grads[0]) if single else (values, grads)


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
    pts, single = _points(points)
    links = _links(r_a, v_a, r_b, v_b)
    k1f, k2f, gf, w = _params(k1, k2, gamma, weighting)
    vec = _core.danger_vector(pts, *links, k1f, k2f, gf, w)
    return vec[0] if single else vec


def elementary_field(
    points: ArrayLike,
    r_t: ArrayLike,
    v_t: ArrayLike,
    *,
    k1: float = 1.0,
    k2: float = 1.0,
    gamma: float = 1.0,
) -> NDArray[np.float64]:
    """The elementary kinetostatic danger field of one moving point, eq. (11).

    ``k1/|r − r_t| + k2 |v_t| (γ + cos∠(r − r_t, v_t)) / |r − r_t|²`` for each
    of the (N, 3) points; ``r_t`` and ``v_t`` are 3-vectors. ``+inf`` at r_t.
    """
    pts, single = _points(points)
    rt = _finite(_as_float_array(r_t, "r_t"), "r_t")
    vt = _finite(_as_float_array(v_t, "v_t"), "v_t")
    if rt.shape != (3,):
        raise ValueError(f"r_t must have shape (3,), got {rt.shape}")
    if vt.shape != (3,):
        raise ValueError(f"v_t must have shape (3,), got {vt.shape}")
    k1f, k2f, gf, _ = _params(k1, k2, gamma)
    values = _core.elementary_field(pts, rt, vt, k1f, k2f, gf)
    return values[0] if single else values
