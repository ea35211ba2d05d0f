"""Obstacles: points, spheres, segments and capsules, each moving.

One type serves the whole package (the controller, the simulations, the
planner and the Rust core, ``rust/src/obstacle.rs``): :class:`Obstacles`, a
batch of N obstacles, each an axis from ``a`` to ``b`` with the velocities
``va``, ``vb`` of its ends (the velocity is linear in between) and a radius.
The shape follows from the numbers:

===========  ==========  ===========
shape        ends        radius
===========  ==========  ===========
point        a == b      0
sphere       a == b      > 0
segment      a != b      0
capsule      a != b      > 0
===========  ==========  ===========

A point or a sphere has one velocity (``va == vb``). A human arm is three
capsules (:mod:`dangerfield.human`).

The danger at an obstacle is the largest value of the cumulative field over
it (over its surface), where the field is that of the robot's motion
*relative to the obstacle*: every link end velocity minus the velocity of the
obstacle's axis point nearest the robot (``rust/src/chain.rs``).

Units: metres, metres per second.
"""

from __future__ import annotations

from typing import Iterable, Optional, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import field as _field

__all__ = ["Obstacles", "as_obstacles"]

_F = NDArray[np.float64]


def _rows(value: ArrayLike, name: str, n: Optional[int] = None) -> _F:
    """(n, 3) finite float64 rows; a single (3,) row is broadcast to n rows."""
    arr = _field._finite(_field._as_float_array(value, name), name)
    if arr.shape == (3,):
        arr = arr.reshape(1, 3)
        if n is not None:
            arr = np.repeat(arr, n, axis=0)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3) or (3,), got {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"{name} must have shape ({n}, 3) or (3,), got {arr.shape}")
    return np.ascontiguousarray(arr)


def _radii(value: ArrayLike, n: int) -> _F:
    arr = _field._finite(_field._as_float_array(value, "radius"), "radius")
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"radius must be a scalar or have shape ({n},), got {arr.shape}")
    if np.any(arr < 0):
        bad = float(arr[np.argmax(arr < 0)])
        raise ValueError(f"radius must be >= 0, got {bad!r}")
    return np.ascontiguousarray(arr)


class Obstacles:
    """N obstacles (points, spheres, segments, capsules), each moving.

    Parameters
    ----------
    a : (N, 3) or (3,) array_like
        First axis end (the centre of a point or sphere), metres.
    b : (N, 3) or (3,) array_like, optional
        Second axis end. Default ``a`` (points and spheres).
    radius : float or (N,) array_like, default 0
        Radius, metres (>= 0).
    va, vb : (N, 3) or (3,) array_like, optional
        Velocities of the two ends, m/s. Default: at rest; ``vb`` defaults to
        ``va``.

    Attributes
    ----------
    a, va, b, vb : (N, 3) ndarrays (read-only)
    radius : (N,) ndarray (read-only)
    rows : (N, 13) ndarray
        ``[a, va, b, vb, radius]`` per obstacle, the layout of the Rust core.

    Raises
    ------
    ValueError
        Non-finite values, a negative radius, shapes that do not match, or a
        point or sphere (``a == b``) with two different velocities; the
        message names the argument.
    """

    # Everything is a view of ``rows``: a step of a series is one object
    # holding one array (a 5 s simulation makes 5001 of them).
    __slots__ = ("rows",)

    def __init__(
        self,
        a: ArrayLike,
        b: Optional[ArrayLike] = None,
        radius: ArrayLike = 0.0,
        *,
        va: Optional[ArrayLike] = None,
        vb: Optional[ArrayLike] = None,
    ) -> None:
        a = _rows(a, "a")
        n = a.shape[0]
        b = a.copy() if b is None else _rows(b, "b", n)
        va = np.zeros((n, 3)) if va is None else _rows(va, "va", n)
        vb = va.copy() if vb is None else _rows(vb, "vb", n)
        radius = _radii(radius, n)
        same = np.all(a == b, axis=1) & np.any(va != vb, axis=1)
        if np.any(same):
            j = int(np.argmax(same))
            raise ValueError(
                f"obstacle {j} is a point or sphere (a == b) and has one velocity: "
                f"va = {va[j].tolist()} and vb = {vb[j].tolist()} differ"
            )
        rows = np.concatenate([a, va, b, vb, radius[:, None]], axis=1)
        rows.setflags(write=False)
        object.__setattr__(self, "rows", rows)

    def __setattr__(self, name, value):
        raise AttributeError("Obstacles are immutable; build a new one (e.g. with .moved(dt))")

    a = property(lambda self: self.rows[:, 0:3], doc="First axis ends, (N, 3).")
    va = property(lambda self: self.rows[:, 3:6], doc="Their velocities, (N, 3).")
    b = property(lambda self: self.rows[:, 6:9], doc="Second axis ends, (N, 3).")
    vb = property(lambda self: self.rows[:, 9:12], doc="Their velocities, (N, 3).")
    radius = property(lambda self: self.rows[:, 12], doc="Radii, (N,).")

    # ---- constructors

    @classmethod
    def points(cls, r: ArrayLike, v: Optional[ArrayLike] = None) -> "Obstacles":
        """Points at ``r`` (N, 3) moving with ``v`` (default at rest)."""
        return cls(r, va=v)

    @classmethod
    def spheres(
        cls, centres: ArrayLike, radius: ArrayLike, v: Optional[ArrayLike] = None
    ) -> "Obstacles":
        """Spheres with these centres (N, 3) and radii, moving with ``v``."""
        return cls(centres, radius=radius, va=v)

    @classmethod
    def capsules(
        cls,
        a: ArrayLike,
        b: ArrayLike,
        radius: ArrayLike,
        va: Optional[ArrayLike] = None,
        vb: Optional[ArrayLike] = None,
    ) -> "Obstacles":
        """Capsules around the segments ``a → b`` with these radii; the ends
        move with ``va`` and ``vb`` (default at rest)."""
        return cls(a, b, radius, va=va, vb=vb if vb is not None else va)

    @classmethod
    def empty(cls) -> "Obstacles":
        return cls(np.zeros((0, 3)))

    @classmethod
    def concatenate(cls, parts: Iterable["Obstacles"]) -> "Obstacles":
        parts = [as_obstacles(p) for p in parts]
        if not parts:
            return cls.empty()
        cat = np.concatenate([p.rows for p in parts])
        return cls(cat[:, 0:3], cat[:, 6:9], cat[:, 12], va=cat[:, 3:6], vb=cat[:, 9:12])

    @classmethod
    def from_rows(cls, rows: ArrayLike) -> "Obstacles":
        """Obstacles from (N, 13) rows ``[a, va, b, vb, radius]`` (:attr:`rows`)."""
        return cls.series(np.asarray(rows, dtype=float)[None])[0]

    @staticmethod
    def check_series(rows: ArrayLike) -> NDArray[np.float64]:
        """Rows (K, N, 13) checked as :meth:`series` checks them, as one
        read-only C-contiguous float64 array."""
        arr = _field._as_float_array(rows, "rows")
        if arr.ndim != 3 or arr.shape[2] != 13:
            raise ValueError(f"rows must have shape (K, N, 13), got {arr.shape}")
        _field._finite(arr, "rows")
        if np.any(arr[:, :, 12] < 0):
            raise ValueError("rows: every radius (column 12) must be >= 0")
        point_like = np.all(arr[:, :, 0:3] == arr[:, :, 6:9], axis=2)
        if np.any(point_like & np.any(arr[:, :, 3:6] != arr[:, :, 9:12], axis=2)):
            raise ValueError("rows: a point or sphere (a == b) must have va == vb")
        arr = np.array(arr, dtype=np.float64, order="C")
        arr.setflags(write=False)
        return arr

    @classmethod
    def series(cls, rows: ArrayLike) -> list:
        """One :class:`Obstacles` per step from rows (K, N, 13), checked at once.

        For simulations and planners, which know the obstacles at every step
        beforehand: the checks run over the whole series in one pass, and each
        step's object is made without repeating them.
        """
        arr = cls.check_series(rows)
        out = []
        new, set_rows = object.__new__, object.__setattr__
        for step in arr:
            o = new(cls)
            set_rows(o, "rows", step)
            out.append(o)
        return out

    # ---- the batch

    def __len__(self) -> int:
        return int(self.a.shape[0])

    def __add__(self, other: "Obstacles") -> "Obstacles":
        return Obstacles.concatenate([self, other])

    def __getitem__(self, index) -> "Obstacles":
        r = np.atleast_2d(self.rows[index])
        return Obstacles(r[:, 0:3], r[:, 6:9], r[:, 12], va=r[:, 3:6], vb=r[:, 9:12])

    def __repr__(self) -> str:
        kinds = ", ".join(self.shapes)
        return f"Obstacles({len(self)}: {kinds})"

    @property
    def shapes(self) -> tuple:
        """The shape of each obstacle: ``"point"``, ``"sphere"``, ``"segment"``, ``"capsule"``."""
        out = []
        for same, r in zip(np.all(self.a == self.b, axis=1), self.radius):
            out.append(
                ("point" if r == 0 else "sphere") if same else ("segment" if r == 0 else "capsule")
            )
        return tuple(out)

    def moved(self, dt: float) -> "Obstacles":
        """The obstacles ``dt`` seconds later at their present velocities."""
        dt = float(dt)
        return Obstacles(
            self.a + dt * self.va, self.b + dt * self.vb, self.radius, va=self.va, vb=self.vb
        )


def as_obstacles(
    value: Union[Obstacles, ArrayLike, None], radii: Optional[ArrayLike] = None
) -> Obstacles:
    """:class:`Obstacles` from an Obstacles, None (none), or (N, 3) points at rest
    (spheres with ``radii``)."""
    if isinstance(value, Obstacles):
        if radii is not None:
            raise ValueError("radii= is only for obstacles given as (N, 3) points")
        return value
    if value is None:
        return Obstacles.empty()
    pts = _field._as_float_array(value, "obstacles")
    if pts.shape == (0,):
        pts = pts.reshape(0, 3)
    if pts.shape == (3,):
        pts = pts.reshape(1, 3)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"obstacles must have shape (N, 3) or (3,), got {pts.shape}")
    _field._finite(pts, "obstacles")
    if radii is None:
        return Obstacles(pts)
    r = _field._as_float_array(radii, "radii")
    if r.ndim == 0:
        r = np.full(pts.shape[0], float(r))
    if r.shape != (pts.shape[0],):
        raise ValueError(f"radii must be a scalar or have shape ({pts.shape[0]},), got {r.shape}")
    _field._finite(r, "radii")
    if np.any(r < 0):
        raise ValueError(f"radii must be >= 0, got {r.tolist()}")
    return Obstacles(pts, radius=r)
