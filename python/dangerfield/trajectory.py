"""Tool-point trajectories for the controller's time-varying task.

A :class:`Trajectory` gives, at its own clock τ (seconds of *path time*), the
desired tool point ``x(τ)`` and its derivatives ``x'(τ)``, ``x''(τ)``. The
controller runs that clock at the speed scale s(t) ∈ [0, 1] (τ̇ = s), so the
desired motion is ``x_d = x(τ)``, ``ẋ_d = s x'(τ)``, ``ẍ_d = s² x''(τ) + ṡ x'(τ)``:
slowing down follows the same path (path-time scaling), it does not leave it.

Build one from a callable (``Trajectory(f)``, f(τ) → (x, x', x'')) or from
samples (:meth:`Trajectory.from_samples`, piecewise-cubic Hermite between
the samples). After its ``duration`` a trajectory holds its last point at
rest.
"""

from __future__ import annotations

import math
from typing import Callable, Optional, Tuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import field as _field

__all__ = ["Trajectory", "stroke"]

_F = NDArray[np.float64]


class Trajectory:
    """A tool-point path in path time.

    Parameters
    ----------
    function : callable
        ``function(tau) -> (x, dx, ddx)``, three (3,) array-likes: the point
        (m), its velocity (m/s) and acceleration (m/s²) at path time ``tau``.
    duration : float, default inf
        Path time after which the trajectory holds ``x(duration)`` at rest.

    Raises
    ------
    ValueError
        When called, if the function returns anything but three finite (3,)
        vectors (the message names the trajectory and τ).
    """

    def __init__(self, function: Callable, duration: float = math.inf) -> None:
        if not callable(function):
            raise ValueError(f"trajectory must be callable, got {type(function).__name__}")
        d = float(duration)
        if not (d > 0):
            raise ValueError(f"duration must be > 0 (inf allowed), got {duration!r}")
        self._f = function
        # This module's own trajectories sample as nine floats (``_flat``);
        # a user's function returns three vectors that are checked.
        self._flat: Optional[Callable[[float], Tuple[float, ...]]] = None
        self.duration = d
        self._end: Optional[Tuple[float, ...]] = None

    def __call__(self, tau: float) -> Tuple[_F, _F, _F]:
        """(x, x', x'') at path time ``tau``, each (3,)."""
        s = np.array(self.sample(tau))
        return s[0:3], s[3:6], s[6:9]

    def sample(self, tau: float) -> Tuple[float, ...]:
        """(x, x', x'') at path time ``tau`` as nine floats: what a control
        loop needs each period, without building arrays."""
        if tau >= self.duration:
            if self._end is None:
                x = self._sample(self.duration)[:3]
                self._end = (*x, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            return self._end
        tau = tau if tau > 0.0 else 0.0
        flat = self._flat
        return self._sample(tau) if flat is None else flat(tau)

    @classmethod
    def _own(cls, flat: Callable[[float], Tuple[float, ...]], duration: float) -> "Trajectory":
        """A trajectory of this module (stroke, samples): ``flat(tau)`` gives
        the nine floats of :meth:`sample`, which need no checks."""
        tr = cls(flat, duration)
        tr._flat = flat
        return tr

    def _sample(self, tau: float) -> Tuple[float, ...]:
        if self._flat is not None:
            return self._flat(tau)
        x, dx, ddx = self._evaluate(tau)
        return (*x.tolist(), *dx.tolist(), *ddx.tolist())

    def _evaluate(self, tau: float) -> Tuple[_F, _F, _F]:
        try:
            out = self._f(tau)
            x, dx, ddx = out
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"trajectory({tau!r}) must return (x, dx, ddx), three (3,) vectors: {exc}"
            ) from None
        x, dx, ddx = (np.asarray(v, dtype=float) for v in (x, dx, ddx))
        # One cheap test per call (a 1 kHz loop calls this); the message after.
        if x.shape == dx.shape == ddx.shape == (3,):
            if math.isfinite(x.sum() + dx.sum() + ddx.sum()):
                return x, dx, ddx
        for name, arr in (("x", x), ("dx", dx), ("ddx", ddx)):
            if arr.shape != (3,):
                raise ValueError(
                    f"trajectory({tau!r}) returned {name} of shape {arr.shape}, expected (3,)"
                )
        named = {"x": x, "dx": dx, "ddx": ddx}
        bad = next((n for n, a in named.items() if not np.isfinite(a).all()), None)
        if bad is None:  # finite, only their sum overflowed
            return x, dx, ddx
        arr = named[bad]
        raise ValueError(f"trajectory({tau!r}) returned a non-finite {bad}: {arr.tolist()}")

    @classmethod
    def from_samples(
        cls, t: ArrayLike, x: ArrayLike, dx: Optional[ArrayLike] = None
    ) -> "Trajectory":
        """A trajectory through sampled points: cubic Hermite between samples.

        ``t`` (K,) increasing path times from 0, ``x`` (K, 3) points, ``dx``
        (K, 3) velocities (default: finite differences, zero at both ends).
        """
        t = _field._finite(_field._as_float_array(t, "t"), "t")
        x = _field._finite(_field._as_float_array(x, "x"), "x")
        if t.ndim != 1 or t.shape[0] < 2:
            raise ValueError(f"t must have shape (K,) with K >= 2, got {t.shape}")
        if x.shape != (t.shape[0], 3):
            raise ValueError(f"x must have shape ({t.shape[0]}, 3), got {x.shape}")
        if t[0] != 0 or np.any(np.diff(t) <= 0):
            raise ValueError("t must start at 0 and increase strictly")
        if dx is None:
            dx = np.gradient(x, t, axis=0)
            dx[0] = dx[-1] = 0.0
        else:
            dx = _field._finite(_field._as_float_array(dx, "dx"), "dx")
            if dx.shape != x.shape:
                raise ValueError(f"dx must have shape {x.shape}, got {dx.shape}")

        def hermite(tau):
            i = int(np.clip(np.searchsorted(t, tau, side="right") - 1, 0, len(t) - 2))
            h = t[i + 1] - t[i]
            u = (tau - t[i]) / h
            p0, p1, m0, m1 = x[i], x[i + 1], dx[i] * h, dx[i + 1] * h
            h00, h10, h01, h11 = (
                2 * u**3 - 3 * u**2 + 1,
                u**3 - 2 * u**2 + u,
                -2 * u**3 + 3 * u**2,
                u**3 - u**2,
            )
            d00, d10, d01, d11 = (
                6 * u**2 - 6 * u,
                3 * u**2 - 4 * u + 1,
                -6 * u**2 + 6 * u,
                3 * u**2 - 2 * u,
            )
            e00, e10, e01, e11 = 12 * u - 6, 6 * u - 4, -12 * u + 6, 6 * u - 2
            pos = h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1
            vel = (d00 * p0 + d10 * m0 + d01 * p1 + d11 * m1) / h
            acc = (e00 * p0 + e10 * m0 + e01 * p1 + e11 * m1) / (h * h)
            return (*pos.tolist(), *vel.tolist(), *acc.tolist())

        return cls._own(hermite, float(t[-1]))


def stroke(
    start: ArrayLike, end: ArrayLike, period: float, cycles: float, *, hold: float = 0.0
) -> Trajectory:
    """A repeated straight stroke start → end → start, ``cycles`` times.

    Each half-stroke follows the minimum-jerk profile (zero velocity and
    acceleration at both ends) over ``period / 2`` seconds, after a rest of
    ``hold`` seconds at each end; peak speed ``1.875 |end − start| / (period/2)``.
    The trajectory lasts ``cycles * (period + 2 hold)`` seconds and ends at
    ``start`` (whole cycles) or ``end``.
    """
    a = _field._finite(_field._as_float_array(start, "start"), "start").reshape(3)
    b = _field._finite(_field._as_float_array(end, "end"), "end").reshape(3)
    period, cycles, hold = float(period), float(cycles), float(hold)
    if not (period > 0 and math.isfinite(period)):
        raise ValueError(f"period must be a positive number of seconds, got {period!r}")
    if not (cycles > 0 and math.isfinite(cycles)):
        raise ValueError(f"cycles must be > 0, got {cycles!r}")
    if not (hold >= 0 and math.isfinite(hold)):
        raise ValueError(f"hold must be >= 0, got {hold!r}")
    half = 0.5 * period
    leg = half + hold
    a0, a1, a2 = a.tolist()
    d0, d1, d2 = (b - a).tolist()

    def f(tau):
        k, r = divmod(tau, leg)
        u = min(r / half, 1.0)
        # minimum jerk: 10u³ − 15u⁴ + 6u⁵ and its derivatives
        p = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
        dp = 30.0 * u * u * (1.0 - u) ** 2 / half
        ddp = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (half * half)
        if int(k) % 2:  # the way back
            p, dp, ddp = 1.0 - p, -dp, -ddp
        # Plain floats: a 1 kHz loop samples this every period.
        return (
            a0 + p * d0, a1 + p * d1, a2 + p * d2,
            dp * d0, dp * d1, dp * d2,
            ddp * d0, ddp * d1, ddp * d2,
        )  # fmt: skip

    return Trajectory._own(f, 2 * cycles * leg)
