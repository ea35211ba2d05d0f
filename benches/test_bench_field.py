"""pytest-benchmark: dangerfield against the numerical peers, in one run.

    pytest benches --benchmark-enable            # timings only
    python benches/run_benchmarks.py             # timings + markdown tables

Groups (each compares implementations on the same inputs):

* ``throughput 20000x7`` — 20,000 workspace points x 7 links: dangerfield vs
  the 16-node Gauss-Legendre peers (numba-compiled, parallel over points;
  vectorised numpy); scipy quad on 20 points only (its per-link-point cost
  is extrapolated by run_benchmarks.py).
* ``single call 1x7`` — one point, 7 links: dangerfield vs numba GL-16
  (serial) vs numpy GL-16 vs quad, each called as a control loop writes it
  (keywords spelled out, no ``**kwargs`` unpacking; see ``_spelled_out``).
* ``gradient vs value 20000x7`` — dangerfield's field vs field + gradient.

Every benchmark records ``extra_info``: case, implementation, link_points.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import PARAMS, gl_field, numba_field, numba_single, quad_field

import dangerfield as df

THROUGHPUT = "throughput 20000x7"
SINGLE = "single call 1x7"
GRADIENT = "gradient vs value 20000x7"


def _tag(benchmark, case, impl, n_points, n_links):
    benchmark.extra_info.update(case=case, implementation=impl, link_points=n_points * n_links)


# --------------------------------------------------------------------------
# throughput
# --------------------------------------------------------------------------


@pytest.mark.benchmark(group=THROUGHPUT)
def test_throughput_dangerfield(benchmark, links, points_20000):
    _tag(benchmark, THROUGHPUT, "dangerfield.cumulative_field", len(points_20000), len(links[0]))
    out = benchmark(df.cumulative_field, points_20000, *links, **PARAMS)
    assert out.shape == (20_000,) and np.all(np.isfinite(out))


def _numba(peer):
    if peer is None:
        pytest.skip("numba is not installed (pip install '.[bench]')")
    return peer


@pytest.mark.benchmark(group=THROUGHPUT)
def test_throughput_numba_gl16(benchmark, links, points_20000):
    _tag(benchmark, THROUGHPUT, "numba Gauss-Legendre 16", len(points_20000), len(links[0]))
    peer = _numba(numba_field)
    peer(points_20000[:2], *links, **PARAMS)  # compile
    out = benchmark(peer, points_20000, *links, **PARAMS)
    ref = df.cumulative_field(points_20000, *links, **PARAMS)
    rel = np.abs(out - ref) / ref
    # Exact to rounding away from the links, poor next to them.
    assert np.median(rel) < 1e-6 and rel.max() > 1e-3


@pytest.mark.benchmark(group=THROUGHPUT)
def test_throughput_gl16(benchmark, links, points_20000):
    _tag(benchmark, THROUGHPUT, "numpy Gauss-Legendre 16", len(points_20000), len(links[0]))
    out = benchmark.pedantic(
        gl_field,
        args=(points_20000, *links),
        kwargs=PARAMS,
        rounds=7,
        iterations=1,
        warmup_rounds=1,
    )
    ref = df.cumulative_field(points_20000, *links, **PARAMS)
    # GL-16 is exact to rounding away from the links, poor next to them.
    assert np.median(np.abs(out - ref) / ref) < 1e-12


@pytest.mark.benchmark(group=THROUGHPUT)
def test_throughput_quad(benchmark, links, points_20):
    _tag(benchmark, THROUGHPUT, "scipy quad (20 points)", len(points_20), len(links[0]))
    out = benchmark.pedantic(
        quad_field, args=(points_20, *links), kwargs=PARAMS, rounds=3, iterations=1, warmup_rounds=1
    )
    ref = df.cumulative_field(points_20, *links, **PARAMS)
    assert np.max(np.abs(out - ref) / ref) < 1e-6


# --------------------------------------------------------------------------
# single call
# --------------------------------------------------------------------------


def _spelled_out(f, point, links):
    """f(point, r_a, v_a, r_b, v_b, k1=…, k2=…, gamma=…), as a control loop writes the call.

    ``benchmark(f, *args, **kwargs)`` would time ``f(*args, **kwargs)``, whose
    dict unpacking (≈ 0.2 µs) no such loop has; every implementation of the
    single call is timed through this same closure instead.
    """
    r_a, v_a, r_b, v_b = links
    k1, k2, gamma = PARAMS["k1"], PARAMS["k2"], PARAMS["gamma"]
    return lambda: f(point, r_a, v_a, r_b, v_b, k1=k1, k2=k2, gamma=gamma)


@pytest.mark.benchmark(group=SINGLE)
def test_single_dangerfield(benchmark, links, point_1):
    _tag(benchmark, SINGLE, "dangerfield.cumulative_field", 1, len(links[0]))
    out = benchmark(_spelled_out(df.cumulative_field, point_1, links))
    assert out.shape == (1,)
    np.testing.assert_array_equal(out, df.cumulative_field(point_1, *links, **PARAMS))


@pytest.mark.benchmark(group=SINGLE)
def test_single_numba_gl16(benchmark, links, point_1):
    _tag(benchmark, SINGLE, "numba Gauss-Legendre 16", 1, len(links[0]))
    peer = _numba(numba_single)
    peer(point_1, *links, **PARAMS)  # compile
    out = benchmark(_spelled_out(peer, point_1, links))
    np.testing.assert_allclose(out, df.cumulative_field(point_1, *links, **PARAMS), rtol=1e-10)


@pytest.mark.benchmark(group=SINGLE)
def test_single_gl16(benchmark, links, point_1):
    _tag(benchmark, SINGLE, "numpy Gauss-Legendre 16", 1, len(links[0]))
    out = benchmark(_spelled_out(gl_field, point_1, links))
    np.testing.assert_allclose(out, df.cumulative_field(point_1, *links, **PARAMS), rtol=1e-10)


@pytest.mark.benchmark(group=SINGLE)
def test_single_quad(benchmark, links, point_1):
    _tag(benchmark, SINGLE, "scipy quad", 1, len(links[0]))
    out = benchmark(_spelled_out(quad_field, point_1, links))
    np.testing.assert_allclose(out, df.cumulative_field(point_1, *links, **PARAMS), rtol=1e-8)


# --------------------------------------------------------------------------
# gradient vs value
# --------------------------------------------------------------------------


@pytest.mark.benchmark(group=GRADIENT)
def test_value_dangerfield(benchmark, links, points_20000):
    _tag(benchmark, GRADIENT, "dangerfield.cumulative_field", len(points_20000), len(links[0]))
    benchmark(df.cumulative_field, points_20000, *links, **PARAMS)


@pytest.mark.benchmark(group=GRADIENT)
def test_gradient_dangerfield(benchmark, links, points_20000):
    _tag(
        benchmark,
        GRADIENT,
        "dangerfield.cumulative_field_gradient",
        len(points_20000),
        len(links[0]),
    )
    values, grads = benchmark(df.cumulative_field_gradient, points_20000, *links, **PARAMS)
    assert grads.shape == (20_000, 3) and np.all(np.isfinite(grads))
    np.testing.assert_array_equal(values, df.cumulative_field(points_20000, *links, **PARAMS))
