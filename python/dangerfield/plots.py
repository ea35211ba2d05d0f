"""Pictures of the danger field: Fig. 1 and Fig. 3 of the paper, and 3-D robots.

Every picture is a function that returns a :class:`matplotlib.figure.Figure`
(drawn with the Agg canvas directly, never through ``pyplot``, so it neither
touches pyplot's global state nor the backend a user has chosen):

:func:`plot_point_field`
    Fig. 1: contours of the elementary field (eq. 11) of one moving point, in a
    row of panels over its speed. At rest the isolines are circles; as the
    speed grows they become egg-shaped, stretched along the velocity.
:func:`plot_planar_arm`
    Fig. 3: snapshots of the field of a 2-DOF planar arm whose joints both
    accelerate counterclockwise, ``q(t) = q0 + ½ α t²``, ``dq(t) = α t``.
:func:`planar_arm_gif`
    The same motion as an animated GIF (with a progress bar).
:func:`plot_robot_field`
    The field of a 3-D robot (:mod:`dangerfield.robots`) at one state on one
    or more axis-aligned slicing planes, the chain drawn over it and the
    danger vectors of eq. (10) as arrows on a coarse grid.

The grids behind a picture are computed by :func:`point_field_grid`,
:func:`planar_arm_grid` and :func:`robot_field_grid`, each a single batch call
into the Rust core, and returned as :class:`FieldGrid` objects. A figure keeps
what it drew: ``fig.field_grids`` (the grids, raw core values with ``+inf``
on a link), ``fig.field_drawn`` (the arrays handed to ``contourf``: the raw
values clipped to the colour range, since a log colour scale needs finite
positive numbers) and ``fig.field_levels`` (the contour levels).

``dangerfield plot point|planar|robot`` (see :func:`register_cli`) writes the
pictures from the command line.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import math
import operator
import os
import sys
import time
from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple, Union

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure
from numpy.typing import ArrayLike, NDArray

from . import _core
from . import field as _field

__all__ = [
    "FieldGrid",
    "MAX_GRID_BYTES",
    "check_drawable",
    "check_grid_size",
    "colour_range",
    "default_dq",
    "gif_options",
    "planar_arm_gif",
    "planar_arm_grid",
    "planar_arm_segments",
    "planar_arm_state",
    "plot_planar_arm",
    "plot_point_field",
    "plot_robot_field",
    "point_field_grid",
    "register_cli",
    "robot_field_grid",
]

#: Grids whose estimated memory exceeds this many bytes are refused.
MAX_GRID_BYTES = 2 * 1024**3
# Estimated bytes per grid point while a picture is built: the (N, 3) points,
# the values, the clipped copy, the mesh coordinates and contouring scratch.
_BYTES_PER_POINT = 96

CMAP = "magma"
N_LEVELS = 15

# Default figure geometry (inches, dpi): the pixel size is their product.
POINT_FIGSIZE = (13.0, 3.8)
PLANAR_FIGSIZE = (13.0, 3.8)
ROBOT_PLANE_SIZE = (5.5, 5.0)  # per slicing plane; the colour bar gets 1 inch more
GIF_FIGSIZE = (5.0, 4.4)
DPI = 100
GIF_DPI = 80

# The Fig. 3 motion: q(t) = q0 + ½ α t² (rad), links of 1 m.
PLANAR_Q0 = (-math.pi / 3, math.pi / 6)
PLANAR_ALPHA = (1.0, 0.6)
PLANAR_TIMES = (0.0, 0.9, 1.4, 1.8)

_PLANES = {"xy": (0, 1, 2), "xz": (0, 2, 1), "yz": (1, 2, 0)}
_AXIS = "xyz"
_UNITS = {
    "parameter": "k₁·m⁻¹ + k₂·m⁻¹·s⁻¹",  # eq. (12): ∫ over t ∈ [0, 1]
    "length": "k₁ + k₂·s⁻¹",  # eq. (2): ∫ over arc length
}


# --------------------------------------------------------------------------
# grids


@dataclass(frozen=True)
class FieldGrid:
    """The field sampled on a rectangular grid of a plane.

    Attributes
    ----------
    u, v : (nu,), (nv,) ndarrays
        The grid's coordinates along the plane's two axes, metres.
    points : (nv, nu, 3) ndarray
        The world points, ``points[i, j]`` at ``(u[j], v[i])``.
    values : (nv, nu) ndarray
        The core's field values there (``+inf`` on a link).
    plane : str
        ``"xy"``, ``"xz"`` or ``"yz"``: ``u`` runs along the first axis,
        ``v`` along the second.
    offset : float
        The plane's coordinate along the remaining axis, metres.
    field_time : float
        Seconds spent in the core's batch call.
    """

    u: NDArray[np.float64]
    v: NDArray[np.float64]
    points: NDArray[np.float64]
    values: NDArray[np.float64]
    plane: str
    offset: float
    field_time: float

    @property
    def axis_labels(self) -> Tuple[str, str]:
        return f"{self.plane[0]} (m)", f"{self.plane[1]} (m)"

    @property
    def plane_label(self) -> str:
        normal = _AXIS[_PLANES[self.plane][2]]
        offset = 0.0 if abs(self.offset) < 5e-4 else self.offset
        return f"{self.plane} plane, {normal} = {offset:.3f} m"


def _resolution(resolution: object, name: str = "resolution") -> int:
    try:
        n = operator.index(resolution)  # type: ignore[arg-type]
    except TypeError:
        raise ValueError(f"{name} must be an integer, got {resolution!r}") from None
    if isinstance(resolution, bool) or n < 2:
        raise ValueError(f"{name} must be an integer >= 2, got {resolution!r}")
    return int(n)


def _format_bytes(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.3g} {unit}"
        n /= 1024
    raise AssertionError  # pragma: no cover


def check_grid_size(resolution: object, n_grids: int = 1, *, name: str = "resolution") -> int:
    """Validate a grid resolution and refuse grids too large for memory.

    ``n_grids`` grids of ``resolution × resolution`` points are estimated at
    about 96 bytes a point; above :data:`MAX_GRID_BYTES` a :class:`ValueError`
    is raised before anything is allocated. Returns the resolution as an int.
    """
    n = _resolution(resolution, name)
    need = float(n) * float(n) * _BYTES_PER_POINT * max(int(n_grids), 1)
    if need > MAX_GRID_BYTES:
        grids = f"{n_grids} grids" if n_grids > 1 else "a grid"
        raise ValueError(
            f"{name} {n} is too large: {grids} of {n}×{n} points would need about "
            f"{_format_bytes(need)} of memory (limit {_format_bytes(MAX_GRID_BYTES)}); "
            f"choose a smaller {name}"
        )
    return n


def _plane_points(
    plane: str, offset: float, u: NDArray[np.float64], v: NDArray[np.float64]
) -> NDArray[np.float64]:
    iu, iv, inorm = _PLANES[plane]
    pts = np.empty((v.size, u.size, 3))
    pts[:, :, iu] = u[None, :]
    pts[:, :, iv] = v[:, None]
    pts[:, :, inorm] = offset
    return pts


def _plane(plane: str) -> str:
    if not isinstance(plane, str) or plane.lower() not in _PLANES:
        raise ValueError(f"plane must be one of {', '.join(_PLANES)}, got {plane!r}")
    return plane.lower()


def _square(center: Sequence[float], half: float, n: int):
    u = np.linspace(center[0] - half, center[0] + half, n)
    v = np.linspace(center[1] - half, center[1] + half, n)
    return u, v


def _timed(fn, *args, **kwargs):
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t0


def _unit_vector(direction: ArrayLike, name: str) -> NDArray[np.float64]:
    d = _field._as_float_array(direction, name)
    if d.shape == (2,):
        d = np.array([d[0], d[1], 0.0])
    if d.shape != (3,) or d[2] != 0.0 or not np.any(d):
        raise ValueError(f"{name} must be a non-zero vector in the xy-plane, got {direction!r}")
    return d / np.linalg.norm(d)


def point_field_grid(
    speed: float,
    *,
    direction: ArrayLike = (1.0, 0.0),
    extent: float = 1.0,
    resolution: int = 300,
    k1: float = 1.0,
    k2: float = 1.0,
    gamma: float = 1.0,
) -> FieldGrid:
    """The elementary field (eq. 11) of a point at the origin moving in the xy-plane.

    The point moves at ``speed`` (m/s) along ``direction`` (a 2- or 3-vector
    in the xy-plane); the grid covers ``[-extent, extent]²`` of the xy-plane
    with ``resolution × resolution`` points.
    """
    n = check_grid_size(resolution)
    speed = _nonneg(speed, "speed")
    extent = _positive(extent, "extent")
    vel = speed * _unit_vector(direction, "direction")
    u, v = _square((0.0, 0.0), extent, n)
    pts = _plane_points("xy", 0.0, u, v)
    values, dt = _timed(
        _field.elementary_field,
        pts.reshape(-1, 3),
        np.zeros(3),
        vel,
        k1=k1,
        k2=k2,
        gamma=gamma,
    )
    return FieldGrid(u, v, pts, values.reshape(n, n), "xy", 0.0, dt)


def planar_arm_state(
    t: float,
    *,
    q0: ArrayLike = PLANAR_Q0,
    alpha: ArrayLike = PLANAR_ALPHA,
) -> Tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Joint angles and rates of the Fig. 3 arm at time t: ``q0 + ½ α t²``, ``α t``.

    Positive ``alpha`` (rad/s²) accelerates a joint counterclockwise.
    """
    t = float(t)
    q0a = _field._as_float_array(q0, "q0")
    al = _field._as_float_array(alpha, "alpha")
    if q0a.shape != (2,) or al.shape != (2,):
        raise ValueError(f"q0 and alpha must have 2 entries, got {q0a.shape} and {al.shape}")
    return q0a + 0.5 * al * t * t, al * t


def planar_arm_segments(
    q: ArrayLike, dq: ArrayLike, lengths: ArrayLike = (1.0, 1.0)
) -> Tuple[NDArray[np.float64], ...]:
    """The two links of a planar 2R arm as segments: ``(r_a, v_a, r_b, v_b)``, (2, 3).

    Base at the origin, arm in the xy-plane; link 1 runs base → elbow, link 2
    elbow → tip, with the endpoint velocities of the planar kinematics.
    """
    q = _field._as_float_array(q, "q")
    dq = _field._as_float_array(dq, "dq")
    lengths = _field._as_float_array(lengths, "lengths")
    if q.shape != (2,) or dq.shape != (2,) or lengths.shape != (2,):
        raise ValueError("q, dq and lengths of the planar arm must have 2 entries each")
    if np.any(lengths <= 0):
        raise ValueError(f"link lengths must be positive, got {lengths.tolist()}")
    l1, l2 = lengths
    a1, a12 = q[0], q[0] + q[1]
    w1, w12 = dq[0], dq[0] + dq[1]
    elbow = np.array([l1 * math.cos(a1), l1 * math.sin(a1), 0.0])
    tip = elbow + np.array([l2 * math.cos(a12), l2 * math.sin(a12), 0.0])
    v_elbow = np.array([-l1 * w1 * math.sin(a1), l1 * w1 * math.cos(a1), 0.0])
    v_tip = v_elbow + np.array([-l2 * w12 * math.sin(a12), l2 * w12 * math.cos(a12), 0.0])
    base = np.zeros(3)
    return (
        np.array([base, elbow]),
        np.array([base, v_elbow]),
        np.array([elbow, tip]),
        np.array([v_elbow, v_tip]),
    )


def planar_arm_grid(
    t: float,
    *,
    lengths: ArrayLike = (1.0, 1.0),
    q0: ArrayLike = PLANAR_Q0,
    alpha: ArrayLike = PLANAR_ALPHA,
    resolution: int = 300,
    k1: float = 1.0,
    k2: float = 1.0,
    gamma: float = 1.0,
    weighting: str = "parameter",
) -> FieldGrid:
    """The cumulative field of the Fig. 3 arm at time t on its plane (one batch call).

    The grid is the square ``[-R, R]²`` with ``R = 1.15 (l1 + l2)``, base at
    its centre.
    """
    n = check_grid_size(resolution)
    segs = planar_arm_segments(*planar_arm_state(t, q0=q0, alpha=alpha), lengths)
    reach = 1.15 * float(np.sum(_field._as_float_array(lengths, "lengths")))
    u, v = _square((0.0, 0.0), reach, n)
    pts = _plane_points("xy", 0.0, u, v)
    values, dt = _timed(
        _field.cumulative_field,
        pts.reshape(-1, 3),
        *segs,
        k1=k1,
        k2=k2,
        gamma=gamma,
        weighting=weighting,
    )
    return FieldGrid(u, v, pts, values.reshape(n, n), "xy", 0.0, dt)


def _robot_window(
    points2d: NDArray[np.float64], margin: float
) -> Tuple[Tuple[float, float], float]:
    lo, hi = points2d.min(axis=0), points2d.max(axis=0)
    center = 0.5 * (lo + hi)
    half = 0.5 * float(np.max(hi - lo)) + margin
    return (float(center[0]), float(center[1])), half


def robot_field_grid(
    robot,
    q: ArrayLike,
    dq: ArrayLike,
    *,
    plane: str = "xz",
    through: Optional[ArrayLike] = None,
    resolution: int = 400,
    margin: float = 0.35,
    k1: float = 1.0,
    k2: float = 1.0,
    gamma: float = 1.0,
    weighting: str = "parameter",
) -> FieldGrid:
    """The robot's field on an axis-aligned plane, in one batch call.

    ``plane`` is ``"xy"``, ``"xz"`` or ``"yz"``; the plane passes through
    ``through`` (default: the centroid of the chain's points). The grid is a
    square of ``resolution × resolution`` points around the chain's
    projection, ``margin`` metres beyond it on the longer side.
    """
    plane = _plane(plane)
    n = check_grid_size(resolution)
    margin = _positive(margin, "margin")
    segs = robot.segments(q, dq)
    chain = np.vstack([segs[0], segs[2][-1:]])
    iu, iv, inorm = _PLANES[plane]
    if through is None:
        offset = float(chain[:, inorm].mean())
    else:
        offset = float(_vector3(through, "through")[inorm])
    center, half = _robot_window(chain[:, [iu, iv]], margin)
    u, v = _square(center, half, n)
    pts = _plane_points(plane, offset, u, v)
    values, dt = _timed(
        _field.cumulative_field,
        pts.reshape(-1, 3),
        *segs,
        k1=k1,
        k2=k2,
        gamma=gamma,
        weighting=weighting,
    )
    return FieldGrid(u, v, pts, values.reshape(n, n), plane, offset, dt)


# --------------------------------------------------------------------------
# drawing helpers


def _nonneg(x: object, name: str) -> float:
    try:
        f = float(x)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {x!r}") from None
    if not math.isfinite(f) or f < 0:
        raise ValueError(f"{name} must be finite and >= 0, got {x!r}")
    return f


def _positive(x: object, name: str) -> float:
    f = _nonneg(x, name)
    if f == 0:
        raise ValueError(f"{name} must be > 0, got {x!r}")
    return f


def _vector3(x: ArrayLike, name: str) -> NDArray[np.float64]:
    arr = _field._as_float_array(x, name)
    if arr.shape != (3,):
        raise ValueError(f"{name} must have 3 entries, got shape {arr.shape}")
    return arr


def colour_range(grids: Sequence[FieldGrid]) -> Tuple[float, float]:
    """A log colour range shared by the grids: (vmin, vmax), both finite and > 0.

    ``vmax`` is the 99.5th percentile of the finite values (the field diverges
    on the links, so its maximum says nothing); ``vmin`` the 0.5th percentile
    of the positive ones, but no lower than ``vmax / 10⁴``. A field that is
    zero everywhere gets an arbitrary (1e-4, 1).
    """
    vals = np.concatenate([g.values.ravel() for g in grids])
    finite = vals[np.isfinite(vals) & (vals > 0)]
    if finite.size == 0:
        return 1e-4, 1.0
    vmax = float(np.percentile(finite, 99.5))
    vmin = max(float(np.percentile(finite, 0.5)), vmax * 1e-4)
    if not vmin < vmax:
        vmin = vmax / 10.0
    return vmin, vmax


def _levels(vmin: float, vmax: float, n: int = N_LEVELS) -> NDArray[np.float64]:
    return np.geomspace(vmin, vmax, n)


def _new_figure(figsize: Tuple[float, float], dpi: float) -> Figure:
    fig = Figure(figsize=figsize, dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    fig.field_grids = []  # type: ignore[attr-defined]
    fig.field_drawn = []  # type: ignore[attr-defined]
    fig.field_levels = None  # type: ignore[attr-defined]
    return fig


def _draw_field(ax, grid: FieldGrid, levels: NDArray[np.float64], *, lines: bool = True):
    """Filled log-scaled contours of a grid; returns (ContourSet, drawn array)."""
    vmin, vmax = float(levels[0]), float(levels[-1])
    drawn = np.clip(grid.values, vmin, vmax)  # +inf on a link → vmax
    norm = LogNorm(vmin=vmin, vmax=vmax)
    cs = ax.contourf(grid.u, grid.v, drawn, levels=levels, cmap=CMAP, norm=norm)
    line_set = None
    if lines:
        line_set = ax.contour(
            grid.u,
            grid.v,
            drawn,
            levels=levels[1:-1:2],
            colors="white",
            linewidths=0.6,
            alpha=0.55,
        )
    ax.set_aspect("equal")
    ax.set_xlim(grid.u[0], grid.u[-1])
    ax.set_ylim(grid.v[0], grid.v[-1])
    return cs, line_set, drawn


def _nice_ticks(vmin: float, vmax: float) -> List[float]:
    """Round 1-2-5 ticks inside [vmin, vmax] (thinned to at most 8)."""
    lo, hi = math.floor(math.log10(vmin)), math.ceil(math.log10(vmax))
    # float("me") is inf rather than an OverflowError past 1.8e308.
    for mantissas in ((1, 2, 5), (1, 3), (1,)):
        ticks = [
            t
            for e in range(lo, hi + 1)
            for m in mantissas
            if vmin * (1 - 1e-9) <= (t := float(f"{m}e{e}")) <= vmax * (1 + 1e-9)
        ]
        if len(ticks) <= 8:
            break
    if len(ticks) < 2:
        ticks = [vmin, math.sqrt(vmin * vmax), vmax]
    return ticks


def _colorbar(fig, cs, axes, label: str):
    cb = fig.colorbar(cs, ax=axes, shrink=0.92, pad=0.015, aspect=25)
    ticks = _nice_ticks(float(cs.levels[0]), float(cs.levels[-1]))
    cb.set_ticks(ticks, labels=[f"{t:.2g}" for t in ticks])
    cb.minorticks_off()
    cb.set_label(label)
    return cb


def _params_text(k1: float, k2: float, gamma: float) -> str:
    return f"k₁ = {k1:g}, k₂ = {k2:g}, γ = {gamma:g}"


def _speeds(speeds: Sequence[float]) -> List[float]:
    try:
        out = [_nonneg(s, "speeds") for s in speeds]
    except TypeError:
        raise ValueError(f"speeds must be a sequence of numbers, got {speeds!r}") from None
    if not out:
        raise ValueError("speeds must hold at least one speed")
    return out


# --------------------------------------------------------------------------
# Fig. 1


def plot_point_field(
    speeds: Sequence[float] = (0.0, 0.5, 1.0, 2.0),
    *,
    direction: ArrayLike = (1.0, 0.0),
    extent: float = 1.0,
    resolution: int = 300,
    k1: float = 1.0,
    k2: float = 1.0,
    gamma: float = 1.0,
    figsize: Optional[Tuple[float, float]] = None,
    dpi: float = DPI,
) -> Figure:
    """Fig. 1: contours of the elementary field (eq. 11) of one moving point.

    One panel per speed (m/s), the point at the origin moving along
    ``direction``, its velocity drawn as an arrow; all panels share one log
    colour scale and one set of levels, so the growth of the field with
    speed reads directly. Returns the Figure; ``fig.field_grids`` holds the
    grids (:func:`point_field_grid`), ``fig.field_drawn`` the clipped arrays
    drawn. Default size 13 × 3.8 in at 100 dpi (1300 × 380 px).
    """
    speeds = _speeds(speeds)
    k1, k2, gamma, _ = _core.field_params(k1, k2, gamma, "parameter")
    n = check_grid_size(resolution, len(speeds))
    unit = _unit_vector(direction, "direction")
    grids = [
        point_field_grid(s, direction=unit, extent=extent, resolution=n, k1=k1, k2=k2, gamma=gamma)
        for s in speeds
    ]
    check_drawable(grids, "panel")
    levels = _levels(*colour_range(grids))
    fig = _new_figure(figsize or POINT_FIGSIZE, dpi)
    axes = fig.subplots(1, len(speeds), sharex=True, sharey=True, squeeze=False)[0]
    vmax_speed = max(max(speeds), 1e-12)
    cs = None
    for ax, s, grid in zip(axes, speeds, grids):
        cs, _, drawn = _draw_field(ax, grid, levels)
        fig.field_grids.append(grid)
        fig.field_drawn.append(drawn)
        ax.plot([0], [0], "o", ms=6, mfc="white", mec="black", mew=1.0, zorder=5)
        if s > 0:
            length = 0.55 * extent * s / vmax_speed
            ax.annotate(
                "",
                xy=(unit[0] * length, unit[1] * length),
                xytext=(0.0, 0.0),
                arrowprops=dict(
                    arrowstyle="-|>,head_width=0.35,head_length=0.7",
                    lw=2.2,
                    color="#35d0ff",
                    shrinkA=4,
                    shrinkB=0,
                ),
                zorder=6,
            )
            ax.text(
                unit[0] * length,
                unit[1] * length + 0.07 * extent,
                "v",
                color="#35d0ff",
                ha="center",
                va="bottom",
                fontsize=12,
                fontstyle="italic",
                fontweight="bold",
                zorder=6,
            )
        ax.set_title(f"|v| = {s:g} m/s" + ("  (at rest)" if s == 0 else ""))
        ax.set_xlabel(grid.axis_labels[0])
    axes[0].set_ylabel(grids[0].axis_labels[1])
    fig.field_levels = levels
    _colorbar(fig, cs, list(axes), f"DF, eq. (11)  [{_UNITS['parameter']}]")
    fig.suptitle(
        "Elementary kinetostatic danger field of a moving point (Fig. 1)   "
        + _params_text(k1, k2, gamma)
    )
    return fig


# --------------------------------------------------------------------------
# Fig. 3


def _times(times: Sequence[float]) -> List[float]:
    try:
        out = [float(t) for t in times]
    except (TypeError, ValueError):
        raise ValueError(f"times must be a sequence of numbers, got {times!r}") from None
    if not out or not all(math.isfinite(t) for t in out):
        raise ValueError(f"times must be one or more finite numbers, got {times!r}")
    return out


def _draw_planar_arm(ax, segs, *, reach: float, vscale: float, artists=None):
    """The arm, its joint velocities (``vscale`` m per m/s) and its base.

    Returns the artists; given ``artists`` from an earlier call, moves them.
    """
    r_a, _, r_b, v_b = segs
    xs = [r_a[0, 0], r_a[1, 0], r_b[1, 0]]
    ys = [r_a[0, 1], r_a[1, 1], r_b[1, 1]]
    offsets = np.column_stack([xs[1:], ys[1:]])
    uv = v_b[:, :2] * vscale
    if artists is not None:
        artists["links"].set_data(xs, ys)
        artists["outline"].set_data(xs, ys)
        artists["joints"].set_data(xs[1:], ys[1:])
        artists["velocity"].set_offsets(offsets)
        artists["velocity"].set_UVC(uv[:, 0], uv[:, 1])
        return artists
    links = ax.plot(xs, ys, "-", color="#e9f2ff", lw=4.5, solid_capstyle="round", zorder=5)[0]
    outline = ax.plot(xs, ys, "-", color="black", lw=6.5, solid_capstyle="round", zorder=4)[0]
    joints = ax.plot(xs[1:], ys[1:], "o", ms=6, mfc="white", mec="black", mew=1.2, zorder=6)[0]
    velocity = ax.quiver(
        offsets[:, 0],
        offsets[:, 1],
        uv[:, 0],
        uv[:, 1],
        angles="xy",
        scale_units="xy",
        scale=1.0,
        color="#00ff9c",
        width=0.012,
        headwidth=3.2,
        headlength=3.5,
        headaxislength=3.0,
        zorder=8,
    )
    _draw_base(ax, (0.0, 0.0), 0.06 * reach)
    return {"links": links, "outline": outline, "joints": joints, "velocity": velocity}


def _planar_vscale(times, reach: float, lengths, q0, alpha) -> float:
    """Metres of arrow per m/s: the fastest joint over ``times`` gets 0.3 reach."""
    top = 0.0
    for t in times:
        v_b = planar_arm_segments(*planar_arm_state(t, q0=q0, alpha=alpha), lengths)[3]
        top = max(top, float(np.max(np.linalg.norm(v_b, axis=1))))
    return 0.3 * reach / top if top > 0 else 0.0


def _draw_base(ax, xy: Tuple[float, float], size: float) -> None:
    """The base: a hatched mount under a joint circle (Fig. 3 marks the base)."""
    from matplotlib.patches import Polygon, Rectangle

    x, y = xy
    tri = Polygon(
        [[x, y], [x - size, y - 1.4 * size], [x + size, y - 1.4 * size]],
        closed=True,
        fc="#c8ccd4",
        ec="black",
        lw=1.0,
        zorder=7,
    )
    ground = Rectangle(
        (x - 1.5 * size, y - 1.9 * size),
        3 * size,
        0.5 * size,
        fc="none",
        ec="black",
        lw=0.0,
        hatch="////",
        zorder=7,
    )
    ax.add_patch(tri)
    ax.add_patch(ground)
    ax.plot([x - 1.5 * size, x + 1.5 * size], [y - 1.4 * size] * 2, color="black", lw=1.2, zorder=7)
    ax.plot([x], [y], "o", ms=7, mfc="white", mec="black", mew=1.2, zorder=8)


def plot_planar_arm(
    times: Sequence[float] = PLANAR_TIMES,
    *,
    lengths: ArrayLike = (1.0, 1.0),
    q0: ArrayLike = PLANAR_Q0,
    alpha: ArrayLike = PLANAR_ALPHA,
    resolution: int = 300,
    k1: float = 1.0,
    k2: float = 1.0,
    gamma: float = 1.0,
    weighting: str = "parameter",
    figsize: Optional[Tuple[float, float]] = None,
    dpi: float = DPI,
) -> Figure:
    """Fig. 3: snapshots of the field of a 2-DOF planar arm accelerating counterclockwise.

    One panel per time ``t`` (s) of the motion ``q(t) = q0 + ½ α t²``,
    ``dq = α t`` (rad, rad/s, rad/s²); links of ``lengths`` metres, base
    at the origin. All snapshots share one log colour scale. Returns the
    Figure with ``fig.field_grids`` (:func:`planar_arm_grid`) and
    ``fig.field_drawn``. Default size 13 × 3.8 in at 100 dpi (1300 × 380 px).
    """
    times = _times(times)
    k1, k2, gamma, _ = _core.field_params(k1, k2, gamma, weighting)
    n = check_grid_size(resolution, len(times))
    kw = dict(lengths=lengths, q0=q0, alpha=alpha)
    grids = [
        planar_arm_grid(t, resolution=n, k1=k1, k2=k2, gamma=gamma, weighting=weighting, **kw)
        for t in times
    ]
    check_drawable(grids, "frame")
    levels = _levels(*colour_range(grids))
    fig = _new_figure(figsize or PLANAR_FIGSIZE, dpi)
    axes = fig.subplots(1, len(times), sharex=True, sharey=True, squeeze=False)[0]
    reach = float(grids[0].u[-1])
    vscale = _planar_vscale(times, reach, lengths, q0, alpha)
    cs = None
    for ax, t, grid in zip(axes, times, grids):
        cs, _, drawn = _draw_field(ax, grid, levels)
        fig.field_grids.append(grid)
        fig.field_drawn.append(drawn)
        q, dq = planar_arm_state(t, q0=q0, alpha=alpha)
        _draw_planar_arm(ax, planar_arm_segments(q, dq, lengths), reach=reach, vscale=vscale)
        ax.set_title(f"t = {t:g} s,  q̇ = ({dq[0]:.2g}, {dq[1]:.2g}) rad/s", fontsize=10)
        ax.set_xlabel(grid.axis_labels[0])
    axes[0].set_ylabel(grids[0].axis_labels[1])
    fig.field_levels = levels
    _colorbar(fig, cs, list(axes), f"CDF  [{_UNITS[weighting]}]")
    al = _field._as_float_array(alpha, "alpha")
    fig.suptitle(
        "Danger field of a 2-DOF planar arm, both joints accelerating counterclockwise "
        f"(α = ({al[0]:g}, {al[1]:g}) rad/s²; Fig. 3)   " + _params_text(k1, k2, gamma)
    )
    return fig


def gif_options(frames, t_max, fps, resolution) -> Tuple[int, float, float, int]:
    """The GIF options checked: (frames, t_max, fps, grid resolution); a
    ValueError naming the option otherwise."""
    try:
        n_frames = operator.index(frames)  # type: ignore[arg-type]
    except TypeError:
        raise ValueError(f"frames must be an integer, got {frames!r}") from None
    if isinstance(frames, bool) or n_frames < 1:
        raise ValueError(f"frames must be an integer >= 1, got {frames!r}")
    return (
        n_frames,
        _nonneg(t_max, "t_max"),
        _positive(fps, "fps"),
        check_grid_size(resolution, n_frames),
    )


def check_drawable(grids: Sequence["FieldGrid"], what: str) -> None:
    """Raise ValueError when a grid's field is not finite over half of it or
    more: the parameters overflow the field there and the picture would be
    blank (a link or a point makes the field infinite on a few grid points
    only)."""
    for i, g in enumerate(grids):
        bad = float(np.mean(~np.isfinite(g.values)))
        if bad >= 0.5:
            raise ValueError(
                f"the field is not finite on {bad:.0%} of {what} {i + 1}: the speeds or "
                "parameters are too large for a picture (the field overflows)"
            )


def planar_arm_gif(
    path: Union[str, "os.PathLike[str]"],
    *,
    frames: int = 40,
    t_max: float = 1.8,
    fps: float = 12.0,
    lengths: ArrayLike = (1.0, 1.0),
    q0: ArrayLike = PLANAR_Q0,
    alpha: ArrayLike = PLANAR_ALPHA,
    resolution: int = 200,
    k1: float = 1.0,
    k2: float = 1.0,
    gamma: float = 1.0,
    weighting: str = "parameter",
    figsize: Optional[Tuple[float, float]] = None,
    dpi: float = GIF_DPI,
    progress: bool = True,
) -> Figure:
    """Animate the Fig. 3 motion over ``t ∈ [0, t_max]`` into a GIF of ``frames`` frames.

    One log colour scale for the whole motion. A tqdm progress bar (on
    stderr) follows the rendering unless ``progress=False``. Returns the
    Figure of the last frame, with every frame's grid in ``fig.field_grids``.
    Default size 5 × 4.4 in at 80 dpi (400 × 352 px).
    """
    from matplotlib.animation import PillowWriter
    from tqdm.auto import tqdm

    n_frames, t_max, fps, n = gif_options(frames, t_max, fps, resolution)
    k1, k2, gamma, _ = _core.field_params(k1, k2, gamma, weighting)
    path = os.fspath(path)
    times = np.linspace(0.0, t_max, n_frames)
    kw = dict(lengths=lengths, q0=q0, alpha=alpha)
    grids = [
        planar_arm_grid(t, resolution=n, k1=k1, k2=k2, gamma=gamma, weighting=weighting, **kw)
        for t in times
    ]
    check_drawable(grids, "frame")
    levels = _levels(*colour_range(grids))
    fig = _new_figure(figsize or GIF_FIGSIZE, dpi)
    ax = fig.subplots()
    reach = float(grids[0].u[-1])
    vscale = _planar_vscale(times, reach, lengths, q0, alpha)
    ax.set_xlabel(grids[0].axis_labels[0])
    ax.set_ylabel(grids[0].axis_labels[1])
    fig.suptitle("2-DOF arm accelerating CCW   " + _params_text(k1, k2, gamma), fontsize=10)
    fig.field_levels = levels
    writer = PillowWriter(fps=fps)
    artists = None
    drawn_sets: list = []
    with (
        writer.saving(fig, path, dpi),
        tqdm(
            total=n_frames,
            desc=os.path.basename(path),
            unit="frame",
            disable=not progress,
            file=sys.stderr,
        ) as bar,
    ):
        for i, (t, grid) in enumerate(zip(times, grids)):
            for artist in drawn_sets:
                artist.remove()
            cs, lines, drawn = _draw_field(ax, grid, levels)
            drawn_sets = [cs] + ([lines] if lines is not None else [])
            fig.field_grids.append(grid)
            fig.field_drawn.append(drawn)
            q, dq = planar_arm_state(t, q0=q0, alpha=alpha)
            artists = _draw_planar_arm(
                ax,
                planar_arm_segments(q, dq, lengths),
                reach=reach,
                vscale=vscale,
                artists=artists,
            )
            if i == 0:
                _colorbar(fig, cs, ax, f"CDF  [{_UNITS[weighting]}]")
            ax.set_title(f"t = {t:.2f} s   q̇ = ({dq[0]:.2f}, {dq[1]:.2f}) rad/s", fontsize=9)
            writer.grab_frame()
            bar.update(1)
    return fig


# --------------------------------------------------------------------------
# 3-D robots


def _planes(planes: Union[str, Sequence[str]]) -> List[str]:
    if isinstance(planes, str):
        planes = [p for p in planes.replace(" ", "").split(",") if p]
    out = [_plane(p) for p in planes]
    if not out:
        raise ValueError("give at least one slicing plane (xy, xz or yz)")
    return out


def _danger_arrows(robot, q, dq, grid: FieldGrid, n_arrows: int, k1, k2, gamma, weighting):
    """Danger vectors (eq. 10) on an ``n_arrows × n_arrows`` grid inside the plane."""
    iu, iv, inorm = _PLANES[grid.plane]
    step_u = (grid.u[-1] - grid.u[0]) / n_arrows
    step_v = (grid.v[-1] - grid.v[0]) / n_arrows
    cu = grid.u[0] + step_u * (np.arange(n_arrows) + 0.5)
    cv = grid.v[0] + step_v * (np.arange(n_arrows) + 0.5)
    pts = _plane_points(grid.plane, grid.offset, cu, cv).reshape(-1, 3)
    vec = robot.danger_vector(q, dq, pts, k1=k1, k2=k2, gamma=gamma, weighting=weighting)
    return pts, vec, (iu, iv), min(step_u, step_v)


def plot_robot_field(
    robot,
    q: Optional[ArrayLike] = None,
    dq: Optional[ArrayLike] = None,
    *,
    planes: Union[str, Sequence[str]] = ("xz", "xy"),
    through: Optional[ArrayLike] = None,
    resolution: int = 400,
    margin: float = 0.35,
    arrows: int = 14,
    k1: float = 1.0,
    k2: float = 1.0,
    gamma: float = 1.0,
    weighting: str = "parameter",
    figsize: Optional[Tuple[float, float]] = None,
    dpi: float = DPI,
) -> Figure:
    """The field of a 3-D robot at one state on axis-aligned slicing planes.

    Parameters
    ----------
    robot : dangerfield.robots.Robot or str
        A robot, or a name for :func:`dangerfield.robots.load`.
    q, dq : array_like, optional
        Configuration and joint velocity; default ``robot.q_home`` and
        :func:`default_dq`.
    planes : sequence of {"xy", "xz", "yz"} or a comma-separated string
        One panel per plane, each through ``through`` (default: the chain's
        centroid), sampled by :func:`robot_field_grid`.
    arrows : int
        The danger vectors (eq. 10) are drawn on an ``arrows × arrows`` grid
        (0: none), projected on the plane; an arrow's direction is the
        in-plane part of ∇CDF, its length grows with log |CDF⃗|.

    Returns the Figure, with ``fig.field_grids``, ``fig.field_drawn`` and
    ``fig.danger_vectors`` (a list of (points, vectors) per plane). The chain
    (base → joints → tool point) is drawn projected on each plane. Default
    size (5.5·P + 1) × 5 in at 100 dpi for P planes (1200 × 500 px for two).
    """
    if isinstance(robot, str):
        from . import robots as _robots

        robot = _robots.load(robot)
    q = robot.q_home.copy() if q is None else robot._q(q)
    dq = default_dq(robot) if dq is None else robot._dq(dq)
    planes = _planes(planes)
    k1, k2, gamma, _ = _core.field_params(k1, k2, gamma, weighting)
    n = check_grid_size(resolution, len(planes))
    try:
        n_arrows = operator.index(arrows)  # type: ignore[arg-type]
    except TypeError:
        raise ValueError(f"arrows must be an integer, got {arrows!r}") from None
    if n_arrows < 0 or n_arrows > 200:
        raise ValueError(f"arrows must be between 0 and 200, got {arrows!r}")
    grids = [
        robot_field_grid(
            robot,
            q,
            dq,
            plane=p,
            through=through,
            resolution=n,
            margin=margin,
            k1=k1,
            k2=k2,
            gamma=gamma,
            weighting=weighting,
        )
        for p in planes
    ]
    levels = _levels(*colour_range(grids))
    if figsize is None:
        figsize = (ROBOT_PLANE_SIZE[0] * len(planes) + 1.0, ROBOT_PLANE_SIZE[1])
    fig = _new_figure(figsize, dpi)
    fig.danger_vectors = []  # type: ignore[attr-defined]
    axes = fig.subplots(1, len(planes), squeeze=False)[0]
    r_a, v_a, r_b, v_b = robot.segments(q, dq)
    chain = np.vstack([r_a, r_b[-1:]])
    chain_v = np.vstack([v_a, v_b[-1:]])
    vmin, vmax = float(levels[0]), float(levels[-1])
    cs = None
    for ax, grid in zip(axes, grids):
        cs, _, drawn = _draw_field(ax, grid, levels)
        fig.field_grids.append(grid)
        fig.field_drawn.append(drawn)
        iu, iv, _ = _PLANES[grid.plane]
        if n_arrows:
            pts, vec, (iu, iv), cell = _danger_arrows(
                robot, q, dq, grid, n_arrows, k1, k2, gamma, weighting
            )
            fig.danger_vectors.append((pts, vec))
            mag = np.linalg.norm(vec, axis=1)
            inplane = vec[:, [iu, iv]]
            pmag = np.linalg.norm(inplane, axis=1)
            ok = (mag > 0) & (pmag > 1e-12 * np.maximum(mag, 1e-300))
            frac = np.clip(np.log(np.maximum(mag, vmin) / vmin) / math.log(vmax / vmin), 0, 1)
            length = cell * (0.4 + 0.55 * frac)
            d = np.zeros_like(inplane)
            d[ok] = inplane[ok] / pmag[ok, None] * length[ok, None]
            ax.quiver(
                pts[ok, iu],
                pts[ok, iv],
                d[ok, 0],
                d[ok, 1],
                angles="xy",
                scale_units="xy",
                scale=1.0,
                color="#7fe7ff",
                pivot="middle",
                width=0.0035,
                headwidth=3.5,
                headlength=3.5,
                headaxislength=3.0,
                alpha=0.9,
                zorder=4,
            )
        else:
            fig.danger_vectors.append((np.zeros((0, 3)), np.zeros((0, 3))))
        cu, cv = chain[:, iu], chain[:, iv]
        ax.plot(cu, cv, "-", color="black", lw=6, solid_capstyle="round", zorder=5)
        ax.plot(cu, cv, "-", color="#e9f2ff", lw=3.5, solid_capstyle="round", zorder=6)
        ax.plot(cu[1:-1], cv[1:-1], "o", ms=5, mfc="white", mec="black", mew=1.0, zorder=7)
        ax.plot(cu[-1:], cv[-1:], "D", ms=6, mfc="#35d0ff", mec="black", mew=1.0, zorder=7)
        ax.plot(cu[:1], cv[:1], "s", ms=9, mfc="#c8ccd4", mec="black", mew=1.2, zorder=7)
        speed = np.linalg.norm(chain_v, axis=1)
        if np.any(speed > 0):
            scale = 0.15 * (grid.u[-1] - grid.u[0]) / float(speed.max())
            ax.quiver(
                cu,
                cv,
                chain_v[:, iu] * scale,
                chain_v[:, iv] * scale,
                angles="xy",
                scale_units="xy",
                scale=1.0,
                color="#00ff9c",
                width=0.006,
                zorder=8,
            )
        ax.set_title(grid.plane_label, fontsize=10)
        ax.set_xlabel(grid.axis_labels[0])
        ax.set_ylabel(grid.axis_labels[1])
    fig.field_levels = levels
    _colorbar(fig, cs, list(axes), f"CDF  [{_UNITS[weighting]}]")
    fig.suptitle(
        f"{robot.name}: danger field, danger vectors (cyan, eq. 10) and joint velocities "
        f"(green)\nq = ({_fmt(q)}) rad,  q̇ = ({_fmt(dq)}) rad/s,   " + _params_text(k1, k2, gamma),
        fontsize=10,
    )
    return fig


def _fmt(x: NDArray[np.float64]) -> str:
    return ", ".join(f"{v:.2g}" for v in x)


def default_dq(robot) -> NDArray[np.float64]:
    """The default joint velocity of the robot plot: 0.6 rad/s on every joint."""
    return np.full(robot.nv, 0.6)


# --------------------------------------------------------------------------
# command line


def _parse_vector(text: Optional[str], option: str, n: int, what: str) -> Optional[NDArray]:
    if text is None:
        return None
    parts = [p.strip() for p in text.split(",")]
    expected = f"expected {n} comma-separated numbers ({what})"
    if parts == [""]:
        raise ValueError(f"{option} is empty: {expected}")
    values = []
    for p in parts:
        try:
            f = float(p)
        except ValueError:
            raise ValueError(f"{option}: {p!r} is not a number; {expected}") from None
        if not math.isfinite(f):
            raise ValueError(f"{option}: {p!r} is not finite; {expected}")
        values.append(f)
    if len(values) != n:
        raise ValueError(f"{option}: got {len(values)} numbers, {expected}")
    return np.array(values)


def _parse_list(text: str, option: str) -> List[float]:
    out = []
    for p in text.split(","):
        try:
            out.append(float(p))
        except ValueError:
            raise ValueError(f"{option}: {p.strip()!r} is not a number") from None
    return out


def _check_writable(path: str) -> None:
    """The file's directory exists and takes files (an OSError naming it otherwise)."""
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise FileNotFoundError(errno.ENOENT, "No such file or directory", folder)
    if os.path.isdir(path):
        raise IsADirectoryError(f"cannot write {path}: it is a directory")


def _save(fig: Figure, path: str, dpi: float) -> None:
    """Save whole or not at all: into a temporary file beside it, then renamed."""
    import tempfile

    folder = os.path.dirname(os.path.abspath(path))
    root, ext = os.path.splitext(os.path.basename(path))
    fd, tmp = tempfile.mkstemp(prefix=f".{root}.", suffix=ext or ".png", dir=folder)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=dpi, format=(ext[1:] or "png") if ext else "png")
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.remove(tmp)
        raise


def _field_seconds(fig: Figure) -> float:
    return sum(g.field_time for g in fig.field_grids)


def _cli_point(args: argparse.Namespace) -> int:
    _check_writable(args.out)
    fig = plot_point_field(
        _parse_list(args.speeds, "--speeds"),
        extent=args.extent,
        resolution=args.resolution,
        k1=args.k1,
        k2=args.k2,
        gamma=args.gamma,
        dpi=args.dpi,
    )
    _save(fig, args.out, args.dpi)
    print(f"wrote {args.out} (field: {_field_seconds(fig):.3f} s)")
    return 0


def _cli_planar(args: argparse.Namespace) -> int:
    common = dict(resolution=args.resolution, k1=args.k1, k2=args.k2, gamma=args.gamma)
    if args.alpha is not None:
        common["alpha"] = _parse_vector(
            args.alpha, "--alpha", 2, "the two joint accelerations, rad/s²"
        )
    if args.gif:  # every option checked before anything is written
        gif_res = args.gif_resolution if args.gif_resolution is not None else 200
        gif_options(args.frames, args.t_max, args.fps, gif_res)
        _check_writable(args.gif)
    _check_writable(args.out)
    fig = plot_planar_arm(_parse_list(args.times, "--times"), dpi=args.dpi, **common)
    _save(fig, args.out, args.dpi)
    print(f"wrote {args.out} (field: {_field_seconds(fig):.3f} s)")
    if args.gif:
        gif_common = dict(common)
        if args.gif_resolution is not None:
            gif_common["resolution"] = args.gif_resolution
        gfig = planar_arm_gif(
            args.gif,
            frames=args.frames,
            t_max=args.t_max,
            fps=args.fps,
            progress=not args.no_progress,
            **gif_common,
        )
        print(f"wrote {args.gif} ({args.frames} frames, field: {_field_seconds(gfig):.3f} s)")
    return 0


def _cli_robot(args: argparse.Namespace) -> int:
    from . import robots as _robots

    check_grid_size(args.resolution, len(_planes(args.planes)))  # before loading anything
    _check_writable(args.out)
    robot = _robots.load(args.robot)
    q = _parse_vector(args.q, "--q", robot.nq, f"{robot.name} has {robot.nq} joints")
    dq = _parse_vector(args.dq, "--dq", robot.nv, f"{robot.name} has {robot.nv} joints")
    through = None
    if args.through is not None:
        through = _parse_vector(args.through, "--through", 3, "a point x,y,z in metres")
    fig = plot_robot_field(
        robot,
        q,
        dq,
        planes=args.planes,
        through=through,
        resolution=args.resolution,
        margin=args.margin,
        arrows=args.arrows,
        k1=args.k1,
        k2=args.k2,
        gamma=args.gamma,
        dpi=args.dpi,
    )
    _save(fig, args.out, args.dpi)
    print(f"wrote {args.out} (field: {_field_seconds(fig):.3f} s)")
    return 0


def _common_options(p: argparse.ArgumentParser, resolution: int) -> None:
    p.add_argument("--k1", type=float, default=1.0, help="static weight of eq. (11) (default 1)")
    p.add_argument("--k2", type=float, default=1.0, help="kinetic weight of eq. (11) (default 1)")
    p.add_argument("--gamma", type=float, default=1.0, help="γ >= 1 of eq. (11) (default 1)")
    p.add_argument(
        "--resolution",
        type=int,
        default=resolution,
        help=f"grid points per side of each panel (default {resolution})",
    )
    p.add_argument("--dpi", type=float, default=DPI, help=f"dots per inch (default {DPI})")


def register_cli(subparsers) -> None:
    """Register ``dangerfield plot point|planar|robot`` on the CLI's subparsers."""
    plot = subparsers.add_parser(
        "plot",
        help="pictures of the field: a point (Fig. 1), a planar arm (Fig. 3), a robot",
        description="Pictures of the danger field; each writes a PNG (or PDF/SVG by suffix).",
    )
    sub = plot.add_subparsers(dest="figure", required=True)

    p = sub.add_parser(
        "point",
        help="Fig. 1: the elementary field of a moving point",
        description="Fig. 1: contours of the elementary field (eq. 11) of one point moving "
        "along +x, one panel per speed.",
    )
    p.add_argument("--out", default="point_field.png", help="output file (default %(default)s)")
    p.add_argument(
        "--speeds",
        default="0,0.5,1,2",
        help="comma-separated speeds in m/s, one panel each (default %(default)s)",
    )
    p.add_argument(
        "--extent",
        type=float,
        default=1.0,
        help="half-width of each panel in metres (default %(default)s)",
    )
    _common_options(p, 300)
    p.set_defaults(func=_cli_point)

    p = sub.add_parser(
        "planar",
        help="Fig. 3: snapshots of a 2-DOF planar arm accelerating CCW",
        description="Fig. 3: the field of a 2-DOF planar arm (1 m links) whose joints "
        "accelerate counterclockwise, q(t) = q0 + ½αt², at a few times; optionally a GIF.",
    )
    p.add_argument("--out", default="planar_arm.png", help="output file (default %(default)s)")
    p.add_argument(
        "--times",
        default="0,0.9,1.4,1.8",
        help="comma-separated snapshot times in s (default %(default)s)",
    )
    p.add_argument(
        "--alpha",
        default=None,
        help="the two joint accelerations a1,a2 in rad/s², > 0 is CCW (default 1,0.6)",
    )
    p.add_argument("--gif", default=None, help="also write an animated GIF of the motion here")
    p.add_argument("--frames", type=int, default=40, help="GIF frames (default %(default)s)")
    p.add_argument(
        "--t-max", type=float, default=1.8, help="GIF motion duration in s (default %(default)s)"
    )
    p.add_argument("--fps", type=float, default=12.0, help="GIF frame rate (default %(default)s)")
    p.add_argument(
        "--gif-resolution",
        type=int,
        default=None,
        help="grid points per side of a GIF frame (default 200)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar for the GIF")
    _common_options(p, 300)
    p.set_defaults(func=_cli_planar)

    p = sub.add_parser(
        "robot",
        help="the field of a 3-D robot on slicing planes, with danger vectors",
        description="The field of a 3-D robot at one state on axis-aligned slicing planes "
        "(filled log-scaled contours), the chain drawn over it and the danger vectors "
        "(eq. 10) on a coarse grid. Negative numbers: write --q=-0.5,1,...",
    )
    p.add_argument(
        "--robot", default="panda", help="puma560, panda, ur5 or a URDF path (default %(default)s)"
    )
    p.add_argument(
        "--q",
        default=None,
        help="configuration, nq comma-separated numbers in rad (default: q_home)",
    )
    p.add_argument(
        "--dq",
        default=None,
        help="joint velocity, nv comma-separated numbers in rad/s (default: 0.6 on every joint)",
    )
    p.add_argument(
        "--planes",
        default="xz,xy",
        help="comma-separated slicing planes among xy, xz, yz (default %(default)s)",
    )
    p.add_argument(
        "--through",
        default=None,
        help="point x,y,z (m) the planes pass through (default: chain centroid)",
    )
    p.add_argument(
        "--margin",
        type=float,
        default=0.35,
        help="space around the chain in metres (default %(default)s)",
    )
    p.add_argument(
        "--arrows",
        type=int,
        default=14,
        help="danger vectors on an N×N grid per plane, 0 for none (default %(default)s)",
    )
    p.add_argument("--out", default="robot_field.png", help="output file (default %(default)s)")
    _common_options(p, 400)
    p.set_defaults(func=_cli_robot)
