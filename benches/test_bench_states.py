"""pytest-benchmark: the state batch, K = 10,000 states x 7 links x 3 points.

    pytest benches/test_bench_states.py --benchmark-enable

Group ``states 10000x7x3``, in one run: ``cumulative_field_states``
(one call), a Python loop of single calls (``cumulative_field`` per state)
and a numba Gauss–Legendre peer over the same states (16 nodes,
``@njit(parallel=True, fastmath=True)``, loops over states, points, links and
nodes; the numba dependency is in the ``bench`` extra). The states are the
7-link chain of ``conftest.py`` turned about the base and bent, each with its
own 3 points. Group ``states 10000x7x3 far`` times the core and the numba
peer with the same points 5 m further along x, beyond eight link lengths of
every link (a person across the cell): the far-field series for every pair.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import PARAMS, numba_states, robot_links, workspace_points

import dangerfield as df

GROUP = "states 10000x7x3"
FAR_GROUP = "states 10000x7x3 far"
K, N = 10_000, 3
#: Added to the points of the far group: beyond 8 L of every link's midpoint.
FAR_SHIFT = np.array([5.0, 0.0, 0.0])


def _states(k: int, seed: int = 0):
    """k states of the chain: turned about z by up to ±1 rad, velocities scaled."""
    r_a, v_a, r_b, v_b = robot_links()
    rng = np.random.default_rng(seed)
    angle = rng.uniform(-1.0, 1.0, k)
    c, s = np.cos(angle), np.sin(angle)
    R = np.zeros((k, 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
    scale = rng.uniform(0.2, 1.5, k)[:, None, None]
    turn = lambda x: np.einsum("kij,lj->kli", R, x)  # noqa: E731
    links = (turn(r_a), scale * turn(v_a), turn(r_b), scale * turn(v_b))
    points = workspace_points(k * N, seed=seed + 1).reshape(k, N, 3)
    return points, tuple(np.ascontiguousarray(x) for x in links)


def python_loop(points, r_a, v_a, r_b, v_b, *, k1=1.0, k2=1.0, gamma=1.0):
    f = df.cumulative_field
    return np.array(
        [
            f(points[k], r_a[k], v_a[k], r_b[k], v_b[k], k1=k1, k2=k2, gamma=gamma)
            for k in range(len(points))
        ]
    )


@pytest.fixture(scope="module")
def states():
    return _states(K)


@pytest.fixture(scope="module")
def far_states(states):
    points, links = states
    return points + FAR_SHIFT, links


def _tag(benchmark, impl, group=GROUP):
    benchmark.extra_info.update(case=group, implementation=impl, link_points=K * N * 7)


def _dangerfield(benchmark, states, group):
    _tag(benchmark, "dangerfield.cumulative_field_states", group)
    points, links = states
    out = benchmark(df.cumulative_field_states, points, *links, **PARAMS)
    assert out.shape == (K, N) and np.all(np.isfinite(out))


def _numba(benchmark, states, group):
    _tag(benchmark, "numba Gauss-Legendre 16", group)
    points, links = states
    if numba_states is None:
        pytest.skip("numba is not installed (pip install '.[bench]')")
    numba_states(points[:2], *(x[:2] for x in links), **PARAMS)  # compile
    out = benchmark(numba_states, points, *links, **PARAMS)
    ref = df.cumulative_field_states(points, *links, **PARAMS)
    assert np.median(np.abs(out - ref) / ref) < 1e-6


@pytest.mark.benchmark(group=GROUP)
def test_states_dangerfield(benchmark, states):
    _dangerfield(benchmark, states, GROUP)


@pytest.mark.benchmark(group=GROUP)
def test_states_python_loop(benchmark, states):
    _tag(benchmark, "Python loop of cumulative_field")
    points, links = states
    out = benchmark.pedantic(
        python_loop, args=(points, *links), kwargs=PARAMS, rounds=5, iterations=1, warmup_rounds=1
    )
    np.testing.assert_array_equal(out, df.cumulative_field_states(points, *links, **PARAMS))


@pytest.mark.benchmark(group=GROUP)
def test_states_numba_gl16(benchmark, states):
    _numba(benchmark, states, GROUP)


@pytest.mark.benchmark(group=FAR_GROUP)
def test_states_far_dangerfield(benchmark, far_states):
    _dangerfield(benchmark, far_states, FAR_GROUP)


@pytest.mark.benchmark(group=FAR_GROUP)
def test_states_far_numba_gl16(benchmark, far_states):
    _numba(benchmark, far_states, FAR_GROUP)
