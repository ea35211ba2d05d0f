"""The state batch: K robot states of an L-link chain in one call.

``cumulative_field_states`` and its gradient, danger-vector and parts
siblings take link arrays (K, L, 3) and points (N, 3) or (K, N, 3); row k of
a result must be bit for bit what the single-state function gives on state
k's links and points, whatever the thread count, and bad input must get the
single-state functions' kind of error (naming the argument and the shapes).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np
import pytest

import dangerfield as df
from dangerfield import _core

STATE_FUNCTIONS = {
    "value": (_core.cumulative_field_states, df.cumulative_field),
    "gradient": (_core.cumulative_field_gradient_states, df.cumulative_field_gradient),
    "danger_vector": (_core.danger_vector_states, df.danger_vector),
    "parts": (_core.field_parts_states, df.field_parts),
}
PARAMS = dict(k1=1.3, k2=0.7, gamma=1.5)


def chains(K, L, seed=0):
    """K states of an L-link chain: joint positions and velocities, (K, L, 3) each."""
    rng = np.random.default_rng(seed)
    joints = np.cumsum(rng.normal(scale=0.3, size=(K, L + 1, 3)), axis=1)
    vel = rng.normal(size=(K, L + 1, 3))
    return joints[:, :-1], vel[:, :-1], joints[:, 1:], vel[:, 1:]


def per_state(single, points, links, k, **kw):
    p = points if points.ndim == 2 else points[k]
    return single(p, *(x[k] for x in links), **kw)


def assert_bits(a, b):
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape
    assert a.tobytes() == b.tobytes()


@pytest.mark.parametrize("name", sorted(STATE_FUNCTIONS))
@pytest.mark.parametrize("shared", [False, True], ids=["per-state points", "shared points"])
@pytest.mark.parametrize("weighting", ["parameter", "length"])
def test_each_state_is_its_own_single_call(name, shared, weighting):
    batched, single = STATE_FUNCTIONS[name]
    K, L, N = 40, 7, 3
    links = chains(K, L, seed=1)
    rng = np.random.default_rng(2)
    points = rng.normal(scale=0.8, size=(N, 3) if shared else (K, N, 3))
    out = batched(points, *links, **PARAMS, weighting=weighting)
    if name in ("value", "danger_vector"):
        assert out.shape == ((K, N) if name == "value" else (K, N, 3))
        for k in range(K):
            assert_bits(out[k], per_state(single, points, links, k, **PARAMS, weighting=weighting))
    else:
        a, b = out
        assert a.shape == (K, N) and b.shape == ((K, N, 3) if name == "gradient" else (K, N))
        for k in range(K):
            sa, sb = per_state(single, points, links, k, **PARAMS, weighting=weighting)
            assert_bits(a[k], sa)
            assert_bits(b[k], sb)


@pytest.mark.parametrize("shared", [False, True], ids=["per-state points", "shared points"])
@pytest.mark.parametrize(
    "K, L, N", [(1, 7, 3), (3, 1, 1), (5, 4, 7), (9, 7, 2), (13, 9, 5), (8, 3, 8)]
)
def test_states_in_lanes_whatever_the_counts(shared, K, L, N):
    """The values of up to 8 states at a time are taken one state per lane
    for fewer than 8 points a state: each state must still be its own
    single call, for partly filled blocks of lanes, any number of links,
    the base link at rest at one end, points next to, on and far from the
    links."""
    r_a, v_a, r_b, v_b = chains(K, L, seed=K * 100 + L * 10 + N)
    v_a[:, 0] = 0.0  # the base link: its first end at rest, as a robot's
    rng = np.random.default_rng(5)
    points = rng.normal(scale=0.8, size=(N, 3) if shared else (K, N, 3))
    flat = points.reshape(-1, 3)
    flat[0] = r_b[0, 0]  # at the moving end of state 0's base link
    if len(flat) > 1:
        flat[1] = r_a[-1, -1] + 1e-9  # next to the last state's last link
    if len(flat) > 2:
        flat[2] = [40.0, -30.0, 10.0]  # in every link's far field
    links = (r_a, v_a, r_b, v_b)
    out = _core.cumulative_field_states(points, *links, **PARAMS)
    assert out.shape == (K, N)
    for k in range(K):
        assert_bits(out[k], per_state(df.cumulative_field, points, links, k, **PARAMS))
    assert np.isinf(out[0, 0])


def test_a_big_batch_is_bit_identical_whatever_the_thread_count():
    """10,000 states x 7 links x 3 points (over the threading threshold) with
    one rayon thread and with the default pool, and against single calls."""
    code = (
        "import numpy as np, sys; from dangerfield import _core; "
        "a = np.load(sys.argv[1]); "
        "x = (a['p'], a['ra'], a['va'], a['rb'], a['vb']); "
        "v = _core.cumulative_field_states(*x); "
        "g = _core.cumulative_field_gradient_states(*x)[1]; "
        "sys.stdout.buffer.write(v.tobytes() + g.tobytes())"
    )
    K = 10_000
    links = chains(K, 7, seed=3)
    points = np.random.default_rng(4).normal(size=(K, 3, 3))
    here_v = _core.cumulative_field_states(points, *links)
    here_g = _core.cumulative_field_gradient_states(points, *links)[1]
    for k in range(0, K, 997):
        assert_bits(here_v[k], df.cumulative_field(points[k], *(x[k] for x in links)))
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "batch.npz")
        np.savez(path, p=points, ra=links[0], va=links[1], rb=links[2], vb=links[3])
        for threads in ("1", "2"):
            env = dict(os.environ, RAYON_NUM_THREADS=threads)
            out = subprocess.run(
                [sys.executable, "-c", code, path], env=env, capture_output=True, check=True
            ).stdout
            assert out == here_v.tobytes() + here_g.tobytes(), f"{threads} thread(s)"


def test_other_threads_run_while_a_batch_is_evaluated():
    """The GIL is released: a Python thread makes progress during a long call."""
    links = chains(60_000, 7, seed=5)
    points = np.random.default_rng(6).normal(size=(3, 3))
    _core.cumulative_field_states(points, *(x[:10] for x in links))  # warm
    t0 = time.perf_counter()
    _core.cumulative_field_states(points, *links)
    alone = time.perf_counter() - t0
    ticks = []
    stop = threading.Event()

    def tick():
        while not stop.is_set():
            ticks.append(time.perf_counter())
            time.sleep(alone / 50)

    worker = threading.Thread(target=tick)
    call_start = time.perf_counter()
    worker.start()
    _core.cumulative_field_states(points, *links)
    call_end = time.perf_counter()
    stop.set()
    worker.join()
    during = [t for t in ticks if call_start < t < call_end]
    # Holding the GIL the call would let the ticker in at most once or twice.
    assert len(during) >= 5, (len(during), alone)


def test_list_and_strided_inputs_are_read_like_arrays():
    K, L, N = 5, 4, 2
    links = chains(K, L, seed=7)
    points = np.random.default_rng(8).normal(size=(K, N, 3))
    ref = _core.cumulative_field_states(points, *links)
    fortran = [np.asfortranarray(x) for x in links]
    strided = np.zeros((K, N, 6))
    strided[:, :, ::2] = points
    assert_bits(_core.cumulative_field_states(strided[:, :, ::2], *fortran), ref)
    shared = np.asfortranarray(points[1])
    assert not shared.flags.c_contiguous
    assert_bits(
        _core.cumulative_field_states(shared, *links),
        _core.cumulative_field_states(np.ascontiguousarray(shared), *links),
    )
    assert_bits(_core.cumulative_field_states(points.tolist(), *(x.tolist() for x in links)), ref)
    assert_bits(
        _core.cumulative_field_states(points.astype(np.float32), *links),
        _core.cumulative_field_states(points.astype(np.float32).astype(float), *links),
    )


def test_a_point_on_a_link_is_infinite_in_its_state_only():
    links = chains(3, 2, seed=9)
    points = np.random.default_rng(10).normal(size=(3, 2, 3))
    points[1, 0] = links[0][1, 1]  # the first end of state 1's second link
    v = _core.cumulative_field_states(points, *links)
    assert v[1, 0] == np.inf and np.isfinite(np.delete(v.ravel(), 2)).all()
    _, g = _core.cumulative_field_gradient_states(points, *links)
    assert np.all(g[1, 0] == 0.0) and np.isfinite(g).all()
    s, k = _core.field_parts_states(points, *links)
    assert (s[1, 0], k[1, 0]) == (np.inf, 0.0)
    assert np.all(_core.danger_vector_states(points, *links)[1, 0] == 0.0)


def test_no_links_and_no_points():
    K = 4
    empty = [np.zeros((K, 0, 3))] * 4
    assert_bits(_core.cumulative_field_states(np.ones((2, 3)), *empty), np.zeros((K, 2)))
    links = chains(K, 3)
    assert _core.cumulative_field_states(np.zeros((0, 3)), *links).shape == (K, 0)
    v, g = _core.cumulative_field_gradient_states(np.zeros((K, 0, 3)), *links)
    assert v.shape == (K, 0) and g.shape == (K, 0, 3)


# --------------------------------------------------------------------------
# bad input


def _call(name, points, links, **kw):
    return STATE_FUNCTIONS[name][0](points, *links, **kw)


@pytest.mark.parametrize("name", sorted(STATE_FUNCTIONS))
def test_mismatched_states_between_arrays(name):
    links = list(chains(6, 3))
    links[1] = links[1][:5]
    with pytest.raises(
        ValueError, match=r"v_a must have the shape of r_a, \(6, 3, 3\).*got \(5, 3, 3\)"
    ):
        _call(name, np.zeros((2, 3)), links)
    links = list(chains(6, 3))
    links[3] = links[3][:, :2]
    with pytest.raises(
        ValueError, match=r"v_b must have the shape of r_a, \(6, 3, 3\).*got \(6, 2, 3\)"
    ):
        _call(name, np.zeros((2, 3)), links)
    with pytest.raises(
        ValueError,
        match=r"points must have shape \(N, 3\) or \(K, N, 3\) with K = 6.*got \(5, 2, 3\)",
    ):
        _call(name, np.zeros((5, 2, 3)), chains(6, 3))


@pytest.mark.parametrize("name", sorted(STATE_FUNCTIONS))
def test_no_states(name):
    with pytest.raises(ValueError, match=r"r_a must hold at least one state.*\(0, 3, 3\)"):
        _call(name, np.zeros((2, 3)), [np.zeros((0, 3, 3))] * 4)


@pytest.mark.parametrize("name", sorted(STATE_FUNCTIONS))
@pytest.mark.parametrize("which", ["r_a", "v_a", "r_b", "v_b", "points"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_values_in_any_state(name, which, bad):
    links = [x.copy() for x in chains(8, 3)]
    points = np.zeros((8, 2, 3))
    target = points if which == "points" else links[["r_a", "v_a", "r_b", "v_b"].index(which)]
    target[5, 1, 2] = bad
    with pytest.raises(
        ValueError, match=rf"{which} must be finite, got {bad} at index \(5, 1, 2\)"
    ):
        _call(name, points, links)


@pytest.mark.parametrize("name", sorted(STATE_FUNCTIONS))
def test_the_first_non_finite_value_is_named(name):
    """The arrays in argument order, each in C order (a strided one too)."""
    links = [x.copy() for x in chains(8, 3)]
    links[3][1, 0, 0] = np.nan
    links[0][6, 2, 1] = np.inf
    links[0][6, 2, 2] = np.nan
    with pytest.raises(ValueError, match=r"r_a must be finite, got inf at index \(6, 2, 1\)"):
        _call(name, np.zeros((2, 3)), links)
    links = [x.copy() for x in chains(8, 3)]
    links[2][7, 0, 0] = -np.inf
    links[2][3, 1, 2] = np.nan
    links[2][3, 1, 1] = np.inf
    links[2] = np.asfortranarray(links[2])
    with pytest.raises(ValueError, match=r"r_b must be finite, got inf at index \(3, 1, 1\)"):
        _call(name, np.zeros((2, 3)), links)


@pytest.mark.parametrize(
    "shape", [(3,), (7, 3), (2, 7, 2), (2, 7, 3, 1)], ids=lambda s: "x".join(map(str, s))
)
def test_link_arrays_must_be_three_dimensional(shape):
    with pytest.raises(ValueError, match=r"r_a must have shape \(K, L, 3\)"):
        _core.cumulative_field_states(np.zeros((1, 3)), *[np.zeros(shape)] * 4)


def test_bad_points_and_parameters():
    links = chains(2, 3)
    with pytest.raises(ValueError, match=r"points must have shape .*got \(4,\)"):
        _core.cumulative_field_states(np.zeros(4), *links)
    with pytest.raises(ValueError, match=r"points must have shape .*got \(2, 2\)"):
        _core.cumulative_field_states(np.zeros((2, 2)), *links)
    with pytest.raises(ValueError, match="points must be an array of real numbers"):
        _core.cumulative_field_states([[1, 2, "x"]], *links)
    with pytest.raises(ValueError, match="k1 must be >= 0, got -1"):
        _core.cumulative_field_states(np.zeros((1, 3)), *links, k1=-1.0)
    with pytest.raises(ValueError, match="gamma must be >= 1"):
        _core.cumulative_field_states(np.zeros((1, 3)), *links, gamma=0.5)
    with pytest.raises(ValueError, match="weighting must be 'parameter'"):
        _core.cumulative_field_states(np.zeros((1, 3)), *links, weighting="arc")


def test_exported_with_docstrings_and_signatures():
    import inspect

    for batched, _ in STATE_FUNCTIONS.values():
        assert getattr(df, batched.__name__) is batched
        sig = inspect.signature(batched)
        assert list(sig.parameters)[:5] == ["points", "r_a", "v_a", "r_b", "v_b"]
        assert sig.parameters["k1"].kind is inspect.Parameter.KEYWORD_ONLY
        assert "(K, L, 3)" in batched.__doc__ or "cumulative_field_states" in batched.__doc__
