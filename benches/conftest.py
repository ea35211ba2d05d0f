"""Shared scene and peer implementations for the benchmarks in ``benches/``.

Run with ``pytest benches --benchmark-enable`` (the default ``pytest`` run
collects ``tests/`` only and disables benchmarks), or through
``python benches/run_benchmarks.py``, which also prints the tables (and
runs pytest with OPENBLAS_NUM_THREADS=1, whose idle BLAS threads otherwise
compete with dangerfield's on a small machine; set it yourself when you
run pytest directly).

The scene is the 7-link robot-like chain of ``benches/kernel.rs`` (same joint
positions and rigid-ish joint velocities) and points spread uniformly over its
workspace. The peers evaluate the same quantity, eq. (12) of Lacevic & Rocco
(IROS 2010) summed over the links (eq. 9), the way a user without the closed
form would:

* :func:`gl_field` — vectorised numpy, 16-node Gauss–Legendre on t ∈ [0, 1] of
  the integrand of eq. (12), broadcasting over points × links × nodes;
* :func:`quad_field` — ``scipy.integrate.quad`` of eq. (8) (the elementary
  field of eq. (11) along the link), one scalar integral per point per link,
  with quad's default tolerances;
* :func:`numba_field`, :func:`numba_single` and :func:`numba_states` — the
  same 16-node Gauss–Legendre compiled by numba (``@njit(fastmath=True)``,
  loops over points, links and nodes; ``parallel=True`` with ``prange`` over
  points or states for the batches, serial for the single point): the peer a
  user who cares about speed writes. numba is in the ``bench`` extra
  (``pip install '.[bench]'``); without it these are None and their
  benchmarks skip.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

# --------------------------------------------------------------------------
# scene
# --------------------------------------------------------------------------

ROBOT_JOINTS = np.array(
    [
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 0.333],
        [0.0, 0.1, 0.55],
        [0.15, 0.1, 0.75],
        [0.35, 0.05, 0.8],
        [0.5, 0.0, 0.7],
        [0.6, -0.05, 0.6],
        [0.65, -0.05, 0.5],
    ]
)
OMEGA1 = np.array([0.2, -0.3, 1.0])
OMEGA2 = np.array([0.5, 0.8, -0.2])
PARAMS = dict(k1=1.0, k2=1.0, gamma=1.0)


def robot_velocities() -> np.ndarray:
    """Base turning about OMEGA1, the forearm (joints >= 3) also about OMEGA2."""
    v = np.cross(OMEGA1, ROBOT_JOINTS)
    v[3:] += np.cross(OMEGA2, ROBOT_JOINTS[3:] - ROBOT_JOINTS[3])
    return v


def robot_links():
    """(r_a, v_a, r_b, v_b), each (7, 3)."""
    v = robot_velocities()
    return ROBOT_JOINTS[:-1].copy(), v[:-1].copy(), ROBOT_JOINTS[1:].copy(), v[1:].copy()


def workspace_points(n: int, seed: int = 0) -> np.ndarray:
    """n points uniform in [-0.8, 1.2] x [-1, 1] x [-0.2, 1.5]."""
    rng = np.random.default_rng(seed)
    lo = np.array([-0.8, -1.0, -0.2])
    hi = np.array([1.2, 1.0, 1.5])
    return lo + (hi - lo) * rng.random((n, 3))


# --------------------------------------------------------------------------
# peer 1: vectorised Gauss–Legendre
# --------------------------------------------------------------------------

_GL_X, _GL_W = np.polynomial.legendre.leggauss(16)
GL_T = 0.5 * (_GL_X + 1.0)  # nodes on [0, 1]
GL_W = 0.5 * _GL_W  # weights on [0, 1]


def gl_field(points, r_a, v_a, r_b, v_b, *, k1=1.0, k2=1.0, gamma=1.0, t=GL_T, w=GL_W):
    """CDF(points) by Gauss–Legendre on the integrand of eq. (12), all at once.

    Broadcasts (N points) x (L links) x (n nodes); nodes computed once at import.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    e = r_b - r_a
    dv = v_b - v_a
    rs = r_a[:, None, :] + t[None, :, None] * e[:, None, :]  # (L, n, 3)
    vs = v_a[:, None, :] + t[None, :, None] * dv[:, None, :]  # (L, n, 3)
    speed = np.sqrt(np.einsum("lki,lki->lk", vs, vs))  # (L, n)
    x = points[:, None, None, :] - rs[None]  # (N, L, n, 3)
    rho2 = np.einsum("nlki,nlki->nlk", x, x)
    rho = np.sqrt(rho2)
    xv = np.einsum("nlki,lki->nlk", x, vs)
    f = k1 / rho + k2 * (gamma * speed / rho2 + xv / (rho2 * rho))
    return (f @ w).sum(axis=1)


# --------------------------------------------------------------------------
# peer 2: scipy.integrate.quad of eq. (8)
# --------------------------------------------------------------------------


def elementary(r, rt, vt, k1, k2, gamma):
    """Eq. (11) for one point r and one moving point (rt, vt)."""
    x = r - rt
    rho2 = x @ x
    rho = np.sqrt(rho2)
    speed = np.sqrt(vt @ vt)
    return k1 / rho + k2 * (gamma * speed + (x @ vt) / rho) / rho2


def quad_link(r, ra, va, rb, vb, *, k1=1.0, k2=1.0, gamma=1.0, **quad_kw):
    """Eq. (8): ∫₀¹ DF(r, r_s, v_s) ds by scipy.integrate.quad (scalar, adaptive)."""
    e = rb - ra
    dv = vb - va
    value, _ = quad(
        lambda s: elementary(r, ra + s * e, va + s * dv, k1, k2, gamma), 0.0, 1.0, **quad_kw
    )
    return value


def quad_field(points, r_a, v_a, r_b, v_b, *, k1=1.0, k2=1.0, gamma=1.0, **quad_kw):
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    out = np.empty(len(points))
    for i, r in enumerate(points):
        out[i] = sum(
            quad_link(r, r_a[j], v_a[j], r_b[j], v_b[j], k1=k1, k2=k2, gamma=gamma, **quad_kw)
            for j in range(len(r_a))
        )
    return out


# --------------------------------------------------------------------------
# peer 3: Gauss–Legendre compiled by numba
# --------------------------------------------------------------------------

try:
    import numba
except ImportError:  # the bench extra is not installed
    numba = None

numba_field = numba_single = numba_states = None

if numba is not None:

    @numba.njit(fastmath=True, inline="always")
    def _gl_point_links(p, r_a, v_a, r_b, v_b, k1, k2, gamma, t, w):
        # One point against every link: the integrand of eq. (12) at the nodes.
        acc = 0.0
        for link in range(r_a.shape[0]):
            for j in range(t.size):
                tj = t[j]
                x0 = p[0] - (r_a[link, 0] + tj * (r_b[link, 0] - r_a[link, 0]))
                x1 = p[1] - (r_a[link, 1] + tj * (r_b[link, 1] - r_a[link, 1]))
                x2 = p[2] - (r_a[link, 2] + tj * (r_b[link, 2] - r_a[link, 2]))
                u0 = v_a[link, 0] + tj * (v_b[link, 0] - v_a[link, 0])
                u1 = v_a[link, 1] + tj * (v_b[link, 1] - v_a[link, 1])
                u2 = v_a[link, 2] + tj * (v_b[link, 2] - v_a[link, 2])
                rho2 = x0 * x0 + x1 * x1 + x2 * x2
                rho = np.sqrt(rho2)
                speed = np.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
                xv = x0 * u0 + x1 * u1 + x2 * u2
                acc += w[j] * (k1 / rho + k2 * (gamma * speed / rho2 + xv / (rho2 * rho)))
        return acc

    @numba.njit(parallel=True, fastmath=True)
    def _gl_points(points, r_a, v_a, r_b, v_b, k1, k2, gamma, t, w):
        out = np.empty(points.shape[0])
        for i in numba.prange(points.shape[0]):
            out[i] = _gl_point_links(points[i], r_a, v_a, r_b, v_b, k1, k2, gamma, t, w)
        return out

    @numba.njit(fastmath=True)
    def _gl_single(point, r_a, v_a, r_b, v_b, k1, k2, gamma, t, w):
        out = np.empty(1)
        out[0] = _gl_point_links(point.ravel(), r_a, v_a, r_b, v_b, k1, k2, gamma, t, w)
        return out

    @numba.njit(parallel=True, fastmath=True)
    def _gl_states(points, r_a, v_a, r_b, v_b, k1, k2, gamma, t, w):
        n_states, n_points = points.shape[0], points.shape[1]
        out = np.empty((n_states, n_points))
        for k in numba.prange(n_states):
            for i in range(n_points):
                out[k, i] = _gl_point_links(
                    points[k, i], r_a[k], v_a[k], r_b[k], v_b[k], k1, k2, gamma, t, w
                )
        return out

    def numba_field(points, r_a, v_a, r_b, v_b, *, k1=1.0, k2=1.0, gamma=1.0):
        """CDF(points), (N,), by numba-compiled GL-16, parallel over points."""
        return _gl_points(points, r_a, v_a, r_b, v_b, k1, k2, gamma, GL_T, GL_W)

    def numba_single(point, r_a, v_a, r_b, v_b, *, k1=1.0, k2=1.0, gamma=1.0):
        """CDF at one point, (1,), by numba-compiled GL-16, serial."""
        return _gl_single(point, r_a, v_a, r_b, v_b, k1, k2, gamma, GL_T, GL_W)

    def numba_states(points, r_a, v_a, r_b, v_b, *, k1=1.0, k2=1.0, gamma=1.0):
        """CDF of K states, (K, N), by numba-compiled GL-16, parallel over states."""
        return _gl_states(points, r_a, v_a, r_b, v_b, k1, k2, gamma, GL_T, GL_W)


# --------------------------------------------------------------------------
# fixtures
# --------------------------------------------------------------------------


@pytest.fixture(scope="session")
def links():
    return robot_links()


@pytest.fixture(scope="session")
def points_20000():
    return workspace_points(20_000)


@pytest.fixture(scope="session")
def points_20():
    return workspace_points(20, seed=1)


@pytest.fixture(scope="session")
def point_1():
    return workspace_points(1, seed=2)
