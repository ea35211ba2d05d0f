"""The kinetostatic danger field of moving line segments, in closed form.

The field functions are the Rust extension's own (``dangerfield._core``;
their docstrings are written in rust/src/python.rs, their type hints in
_core.pyi): a Python wrapper around each would cost a 1 kHz control loop's
single call more than all of its argument handling. The extension validates
the arguments (a ValueError naming the argument for anything amiss), reads
float64 arrays in place (anything else array-like is converted first by
``_as_float_array`` below) and evaluates the closed-form antiderivatives of
eq. (12) of Lacevic & Rocco (IROS 2010). Units: positions in metres,
velocities in metres per second. With eq. (12) as printed
(``weighting="parameter"``) I1 is in 1/m and I2, I3 in 1/(m·s), so the field
has units k1·m⁻¹ + k2·m⁻¹·s⁻¹; with ``weighting="length"`` each contribution
is multiplied by the link length (k1 + k2·s⁻¹). Nothing is integrated
numerically.

A field point exactly on a link (its interior or an end) is a singular point
of the field: the value there is ``+inf``, never NaN, and the gradient and the
danger vector, whose direction is undefined there, are returned as zeros. The
rest of a batch is unaffected. See ``docs/derivation.md`` (Singular points).
"""

from __future__ import annotations

from typing import Tuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._core import (
    cumulative_field,
    cumulative_field_gradient,
    danger_vector,
    elementary_field,
    field_parts,
    link_integrals,
)

__all__ = [
    "cumulative_field",
    "cumulative_field_gradient",
    "danger_vector",
    "elementary_field",
    "field_parts",
    "link_integrals",
    "speed_scale",
]


def speed_scale(
    points: ArrayLike,
    r_a: ArrayLike,
    v_a: ArrayLike,
    r_b: ArrayLike,
    v_b: ArrayLike,
    *,
    threshold: float,
    k1: float = 1.0,
    k2: float = 1.0,
    gamma: float = 1.0,
    weighting: str = "parameter",
):
    """The speed scale s* ∈ [0, 1] that keeps the danger at each point at most ``threshold``.

    With the links' velocities scaled by s the field is ``S + s K``
    (:func:`field_parts`), so ``s* = clamp((threshold − S) / K, 0, 1)`` where
    the kinetic part K > 0; where K ≤ 0 moving does not raise the danger and
    s* = 1 (also when S alone exceeds the threshold: slowing down cannot
    help there). Same arguments as :func:`cumulative_field`, plus
    ``threshold`` (> 0, field units). Returns (N,) (a float for one point).
    """
    th = float(threshold)
    if not (th > 0 and np.isfinite(th)):
        raise ValueError(f"threshold must be a finite number > 0, got {threshold!r}")
    S, K = field_parts(points, r_a, v_a, r_b, v_b, k1=k1, k2=k2, gamma=gamma, weighting=weighting)
    S, K = np.asarray(S, dtype=float), np.asarray(K, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(K > 0, np.clip((th - S) / np.where(K > 0, K, 1.0), 0.0, 1.0), 1.0)
    return float(s) if s.ndim == 0 else s


def _as_float_array(value: ArrayLike, name: str) -> NDArray[np.float64]:
    """float64 view or copy of an array-like that is not a plain float64 ndarray.

    Called by the extension (rust/src/python.rs) for such arguments; it checks
    shapes, finiteness and the parameters itself, naming the argument. A
    masked array is refused (the field would read the values under its mask),
    and so are datetime64 and timedelta64 (numpy counts timedelta64 among the
    integers)."""
    if isinstance(value, np.ma.MaskedArray):
        raise ValueError(
            f"{name} must be a plain array, got a masked array (numpy.ma), "
            "whose mask the field would ignore"
        )
    try:
        arr = np.asarray(value)
    except Exception as exc:  # ragged lists and the like
        raise ValueError(f"{name} must be an array of real numbers: {exc}") from None
    if (
        arr.dtype == object
        or arr.dtype.kind in "mM"
        or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == np.bool_)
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
            f"{name} must be finite, got {float(arr[tuple(bad)])!r} "
            f"at index {tuple(int(i) for i in bad)}"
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
