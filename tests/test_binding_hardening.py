"""The binding layer under adversarial input (issue 16): arguments rewritten
by another thread during a call, panics, masked and time-typed arrays,
outputs too large to allocate, float reprs in messages, and results that do
not depend on how the points are cut into blocks."""

from __future__ import annotations

import os
import random
import re
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import dangerfield as df
from dangerfield import _core

KW = dict(k1=0.8, k2=1.3, gamma=1.7)
# Points per block in rust/src/python.rs (`BLOCK`): a batch of more points
# is copied and evaluated a block at a time.
BLOCK = 1 << 16


def _links(links=3, seed=0):
    rng = np.random.default_rng([16, seed])
    r_a = rng.uniform(-1, 1, size=(links, 3))
    r_b = r_a + rng.normal(size=(links, 3))
    return r_a, rng.normal(size=(links, 3)), r_b, rng.normal(size=(links, 3))


def _points(n, seed=0):
    return np.random.default_rng([17, seed]).uniform(-2, 2, size=(n, 3))


def _bits(result):
    parts = result if isinstance(result, tuple) else (result,)
    return b"".join(np.asarray(p, dtype=np.float64).tobytes() for p in parts)


# ----------------------------------------------------------------------------
# another thread rewriting an argument during the call
# ----------------------------------------------------------------------------


class _Toggler:
    """A thread that rewrites ``arr[rows]`` between its finite values and NaN
    (np.copyto releases the GIL), as long as the context is open.

    After each write it either goes straight on (a writer hammering the rows,
    so that a call's read often lands mid-copy) or holds the state for up to
    0.2 ms, half and half. The holds are what let a call see each state
    whole: with only hammering, whether a read of 1000 rows ever lands in the
    few nanoseconds between two copies depends on the machine's memory and
    scheduler, and on one CI machine 734 calls in a row saw a NaN."""

    def __init__(self, arr, rows):
        self.view = arr[rows]
        self.good = self.view.copy()
        self.bad = np.full_like(self.good, np.nan)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.toggles = 0

    def _run(self):
        rng = random.Random(16)
        while not self.stop.is_set():
            for state in (self.bad, self.good):
                np.copyto(self.view, state)
                if rng.random() < 0.5:
                    time.sleep(rng.uniform(0.0, 2e-4))
            self.toggles += 1

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.thread.join()


def _race(call, arr, rows, expected, error, budget_s=10.0, min_calls=10):
    """Calls ``call()`` while a _Toggler rewrites ``arr[rows]``, until both
    outcomes were seen and at least ``min_calls`` calls made (a few seconds;
    the budget only bounds a machine too loaded to get there). Every call
    must either return exactly ``expected`` (the bits of the finite data) or
    raise the ValueError matching ``error``; anything else (a NaN, other
    bits, another exception, pyo3's PanicException, which is a
    BaseException) is collected and fails."""
    outcomes = {"finite": 0, "rejected": 0}
    wrong = []
    deadline = time.monotonic() + budget_s
    with _Toggler(arr, rows) as toggler:
        calls = 0
        while time.monotonic() < deadline and not (calls >= min_calls and all(outcomes.values())):
            calls += 1
            try:
                got = call()
            except ValueError as e:
                if re.fullmatch(error, str(e)):
                    outcomes["rejected"] += 1
                else:
                    wrong.append(f"ValueError: {e}")
            except BaseException as e:  # noqa: B036 -- PanicException is one
                wrong.append(f"{type(e).__name__}: {e}")
            else:
                if _bits(got) == expected:
                    outcomes["finite"] += 1
                else:
                    parts = got if isinstance(got, tuple) else (got,)
                    nan = any(np.isnan(p).any() for p in parts)
                    wrong.append(f"other bits (NaN among them: {nan})")
    assert toggler.toggles > 0
    assert not wrong, f"{len(wrong)} bad of {calls} calls, {outcomes}: {wrong[:3]}"
    # Both outcomes seen: the writer really raced the calls.
    assert outcomes["finite"] and outcomes["rejected"], outcomes
    return outcomes


def _nan_at_rows(name, lo, hi, ncols=3):
    """The message for a NaN at a row in [lo, hi) of an (N, ncols) argument."""
    rows = "|".join(str(i) for i in range(lo, hi))
    cols = "|".join(str(j) for j in range(ncols))
    return rf"{name} must be finite, got nan at index \(({rows}), ({cols})\)"


N_RACE = 1_000_000
TOGGLED = slice(N_RACE - 1000, N_RACE)


@pytest.fixture(scope="module")
def race_points():
    return _points(N_RACE, seed=1)


CHAIN_FUNCS = ["cumulative_field", "cumulative_field_gradient", "danger_vector"]


@pytest.mark.parametrize("name", CHAIN_FUNCS)
def test_concurrent_writer_on_points_never_panics_nor_nans(name, race_points):
    """The issue's scenario: a 1e6-point array whose last 1000 rows another
    thread toggles between finite values and NaN during the calls."""
    f = getattr(df, name)
    pts = race_points.copy()
    links = _links(links=1)
    expected = _bits(f(pts, *links, **KW))
    _race(
        lambda: f(pts, *links, **KW),
        pts,
        TOGGLED,
        expected,
        _nan_at_rows("points", N_RACE - 1000, N_RACE),
    )


def test_concurrent_writer_on_elementary_field_points(race_points):
    pts = race_points.copy()
    r_t, v_t = np.array([0.1, 0.2, 0.3]), np.array([1.0, -0.5, 0.2])
    expected = _bits(df.elementary_field(pts, r_t, v_t, **KW))
    _race(
        lambda: df.elementary_field(pts, r_t, v_t, **KW),
        pts,
        TOGGLED,
        expected,
        _nan_at_rows("points", N_RACE - 1000, N_RACE),
    )


def test_concurrent_writer_on_link_rows():
    """The links are copied once and the copy checked: a writer toggling
    the last rows of a long r_a gets each call a result from the finite
    rows or the ValueError naming r_a, never a NaN."""
    n = 50_000
    r_a, v_a, r_b, v_b = (np.repeat(a, n // 3 + 1, axis=0)[:n].copy() for a in _links())
    pts = _points(4, seed=3)
    expected = _bits(df.cumulative_field(pts, r_a, v_a, r_b, v_b, **KW))
    _race(
        lambda: df.cumulative_field(pts, r_a, v_a, r_b, v_b, **KW),
        r_a,
        slice(n - 1000, n),
        expected,
        _nan_at_rows("r_a", n - 1000, n),
    )


def _subtask_args(obstacles):
    """chain_subtask's arguments for (N, 13) obstacle rows (see dangerfield.obstacles)."""
    chain = np.array([[0.0, 0, 0], [0.0, 0, 0.4], [0.3, 0, 0.7], [0.6, 0.1, 0.8]])
    jac = np.random.default_rng(3).normal(size=(6, 3))
    ps = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [1, 1, 1]])
    ss = np.array([[1.0, 0, 0], [1, 1, 0], [1, 1, 1]])
    dq = np.array([0.4, -0.3, 0.8])
    radii = np.array([0.02, 0.02, 0.02])
    return [obstacles, None, chain, radii, jac, dq, None, ps, ss, 1.5, 0.8, 1.3, 1.7, 0]


def _point_rows(points):
    """(N, 13) rows of points at rest."""
    rows = np.zeros((len(points), 13))
    rows[:, 0:3] = points
    rows[:, 6:9] = points
    return rows


def test_concurrent_writer_on_chain_subtask_obstacles():
    n = 20_000
    obstacles = _point_rows(_points(n, seed=2) + np.array([0.0, 0.0, 3.0]))
    args = _subtask_args(obstacles)
    expected = _bits(_core.chain_subtask(*args))
    _race(
        lambda: _core.chain_subtask(*args),
        obstacles,
        slice(n - 1000, n),
        expected,
        _nan_at_rows("obstacles", n - 1000, n, ncols=13),
    )


# ----------------------------------------------------------------------------
# panics
# ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "place,what",
    [
        ("caller", "a deliberate panic on the calling thread"),
        ("pool", "a deliberate panic in the thread pool"),
    ],
)
def test_a_panic_reaches_python_as_runtime_error(place, what):
    """Every entry point runs under the same guard; a panic in it (a bug) is
    an ordinary exception that says so, not pyo3's PanicException."""
    with pytest.raises(RuntimeError) as info:
        _core._panic_for_tests(place)
    assert str(info.value) == (
        "internal error in dangerfield._panic_for_tests, a bug in dangerfield "
        f"(please report it with the arguments of the call): {what}"
    )
    assert isinstance(info.value, Exception)
    # The module (and its thread pool) still works afterwards.
    pts = _points(50_000)
    np.testing.assert_array_equal(
        df.cumulative_field(pts, *_links(), **KW)[:5],
        df.cumulative_field(pts[:5], *_links(), **KW),
    )


def test_panic_test_hook_rejects_unknown_place():
    with pytest.raises(ValueError) as info:
        _core._panic_for_tests("elsewhere")
    assert str(info.value) == "place must be 'caller' or 'pool', got \"elsewhere\""


# ----------------------------------------------------------------------------
# masked arrays, datetime64 and timedelta64
# ----------------------------------------------------------------------------


def _chain_args():
    return [_points(5), *_links()]


CHAIN_ARG_NAMES = ["points", "r_a", "v_a", "r_b", "v_b"]


@pytest.mark.parametrize("name", CHAIN_FUNCS)
@pytest.mark.parametrize("i", range(5), ids=CHAIN_ARG_NAMES)
@pytest.mark.parametrize("masked", ["no_mask", "one_masked", "int"])
def test_masked_array_rejected_naming_argument(name, i, masked):
    args = _chain_args()
    a = args[i]
    if masked == "no_mask":
        args[i] = np.ma.masked_array(a)
    elif masked == "one_masked":
        args[i] = np.ma.masked_array(a, mask=np.zeros(a.shape, bool))
        args[i][0, 1] = np.ma.masked
    else:
        args[i] = np.ma.masked_array(np.round(a).astype(int))
    with pytest.raises(ValueError) as info:
        getattr(df, name)(*args, **KW)
    argname = CHAIN_ARG_NAMES[i]
    assert str(info.value) == (
        f"{argname} must be a plain array, got a masked array (numpy.ma), "
        "whose mask the field would ignore"
    )


def test_masked_array_rejected_by_elementary_field_and_link_integrals():
    pts, r_a, v_a, r_b, v_b = _chain_args()
    msg = "{} must be a plain array, got a masked array (numpy.ma), " + (
        "whose mask the field would ignore"
    )
    for i, argname in enumerate(["points", "r_t", "v_t"]):
        args = [pts, r_a[0], v_a[0]]
        args[i] = np.ma.masked_array(args[i])
        with pytest.raises(ValueError) as info:
            df.elementary_field(*args)
        assert str(info.value) == msg.format(argname)
    for i, argname in enumerate(["point", "r_a", "v_a", "r_b", "v_b"]):
        args = [pts[0], r_a[0], v_a[0], r_b[0], v_b[0]]
        args[i] = np.ma.masked_array(args[i])
        with pytest.raises(ValueError) as info:
            df.link_integrals(*args)
        assert str(info.value) == msg.format(argname)


TIME_TYPED = [
    ("timedelta64[s]", lambda a: np.round(a).astype("m8[s]")),
    ("timedelta64[ns]", lambda a: np.round(a).astype("m8[ns]")),
    ("datetime64[s]", lambda a: np.round(a).astype("M8[s]")),
    ("timedelta64[s]", lambda a: [[np.timedelta64(int(x), "s") for x in r] for r in a]),
]


@pytest.mark.parametrize("name", CHAIN_FUNCS)
@pytest.mark.parametrize("i", range(5), ids=CHAIN_ARG_NAMES)
@pytest.mark.parametrize("dtype,conv", TIME_TYPED, ids=["m8s", "m8ns", "M8s", "m8s_list"])
def test_time_typed_arrays_rejected_naming_argument(name, i, dtype, conv):
    args = _chain_args()
    args[i] = conv(args[i])
    with pytest.raises(ValueError) as info:
        getattr(df, name)(*args, **KW)
    argname = CHAIN_ARG_NAMES[i]
    assert str(info.value) == f"{argname} must be an array of real numbers, got dtype {dtype}"


def test_time_typed_vectors_and_parameters_rejected():
    pts, r_a, v_a, r_b, v_b = _chain_args()
    with pytest.raises(ValueError) as info:
        df.elementary_field(pts, r_a[0].astype("m8[s]"), v_a[0])
    assert str(info.value) == "r_t must be an array of real numbers, got dtype timedelta64[s]"
    with pytest.raises(ValueError) as info:
        df.link_integrals(pts[0], r_a[0], v_a[0], r_b[0], v_b[0].astype("m8[ms]"))
    assert str(info.value) == "v_b must be an array of real numbers, got dtype timedelta64[ms]"
    with pytest.raises(ValueError) as info:
        df.cumulative_field(pts, r_a, v_a, r_b, v_b, k1=np.timedelta64(2, "s"))
    assert str(info.value) == "k1 must be a real number, got np.timedelta64(2,'s')"
    with pytest.raises(ValueError) as info:
        df.cumulative_field(pts, r_a, v_a, r_b, v_b, gamma=np.datetime64(2, "s"))
    assert str(info.value) == (
        "gamma must be a real number, got np.datetime64('1970-01-01T00:00:02')"
    )


# ----------------------------------------------------------------------------
# floats quoted as Python's repr
# ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kw,msg",
    [
        (dict(k2=-1e-300), "k2 must be >= 0, got -1e-300"),
        (dict(k1=-1e20), "k1 must be >= 0, got -1e+20"),
        (dict(k1=-5e-324), "k1 must be >= 0, got -5e-324"),
        (dict(k2=-1.7976931348623157e308), "k2 must be >= 0, got -1.7976931348623157e+308"),
        (dict(k1=-0.5), "k1 must be >= 0, got -0.5"),
        (dict(k2=-1e-5), "k2 must be >= 0, got -1e-05"),
        (dict(k2=-1e-4), "k2 must be >= 0, got -0.0001"),
        (dict(k1=-123456789012345.6), "k1 must be >= 0, got -123456789012345.6"),
        (dict(k1=-1e16), "k1 must be >= 0, got -1e+16"),
        (dict(k1=-9007199254740993), "k1 must be >= 0, got -9007199254740992.0"),
        (dict(k1=-3), "k1 must be >= 0, got -3.0"),
        # 2^49 + 0.25: ….2 and ….3 are equally near; Python's repr takes ….2.
        (dict(k1=-562949953421312.2), "k1 must be >= 0, got -562949953421312.2"),
        (dict(k1=np.nan), "k1 must be finite, got nan"),
        (dict(k2=-np.inf), "k2 must be finite, got -inf"),
        (
            dict(gamma=0.1 + 0.2),
            "gamma must be >= 1 (eq. 11; below 1 the field goes negative behind the motion), "
            "got 0.30000000000000004",
        ),
        (
            dict(gamma=-0.0),
            "gamma must be >= 1 (eq. 11; below 1 the field goes negative behind the motion), "
            "got -0.0",
        ),
    ],
    ids=lambda v: repr(v) if isinstance(v, dict) else "",
)
def test_parameter_messages_quote_repr(kw, msg):
    for f in (df.cumulative_field, df.cumulative_field_gradient, df.danger_vector):
        with pytest.raises(ValueError) as info:
            f(*_chain_args(), **kw)
        assert str(info.value) == msg


@settings(max_examples=300, deadline=None)
@given(st.floats(allow_nan=False, allow_infinity=False, max_value=-0.0, exclude_max=True))
def test_parameter_message_is_repr_for_every_negative_float(x):
    with pytest.raises(ValueError) as info:
        _core.field_params(x, 1.0, 1.0, "parameter")
    assert str(info.value) == f"k1 must be >= 0, got {x!r}"


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=-1e300, max_value=1.0, exclude_max=True))
def test_gamma_message_is_repr(x):
    with pytest.raises(ValueError) as info:
        _core.field_params(1.0, 1.0, x, "parameter")
    assert str(info.value).endswith(f"got {x!r}")


@pytest.mark.parametrize("value,shown", [(np.nan, "nan"), (np.inf, "inf"), (-np.inf, "-inf")])
def test_non_finite_messages_quote_repr(value, shown):
    args = _chain_args()
    args[0][3, 2] = value
    with pytest.raises(ValueError) as info:
        df.cumulative_field(*args)
    assert str(info.value) == f"points must be finite, got {shown} at index (3, 2)"
    with pytest.raises(ValueError) as info:
        df.danger_vector(args[0][3], *args[1:])
    assert str(info.value) == f"points must be finite, got {shown} at index (2,)"


# ----------------------------------------------------------------------------
# which non-finite number is reported
# ----------------------------------------------------------------------------


@pytest.mark.parametrize("name", CHAIN_FUNCS + ["elementary_field"])
def test_first_non_finite_point_reported_across_blocks(name):
    f = getattr(df, name)
    rest = _links() if name != "elementary_field" else (np.zeros(3), np.ones(3))
    pts = _points(2 * BLOCK + 10)
    pts[BLOCK + 5, 1] = np.inf
    pts[2 * BLOCK + 2, 0] = np.nan
    with pytest.raises(ValueError) as info:
        f(pts, *rest)
    assert str(info.value) == f"points must be finite, got inf at index ({BLOCK + 5}, 1)"
    with pytest.raises(ValueError) as info:
        f(pts[::-1], *rest)  # negative strides: the first bad row is now row 7
    assert str(info.value) == "points must be finite, got nan at index (7, 0)"
    pts = _points(2 * BLOCK + 10)
    pts[BLOCK - 20, 2] = -np.inf
    with pytest.raises(ValueError) as info:
        f(pts[::-1], *rest)  # ... and in the second block of the view
    assert str(info.value) == f"points must be finite, got -inf at index ({BLOCK + 29}, 2)"


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_non_finite_number_is_found_at_every_position(bad):
    """The finiteness check sums 0·x over eight lanes and a tail: every
    position of arrays of 1 to 12 rows (3 to 36 numbers) is found, in the
    points and in each link array, beside the extreme finite numbers."""
    big, tiny = np.finfo(float).max, 5e-324
    for rows in range(1, 13):
        for at in range(rows * 3):
            pts = np.full((rows, 3), -big)
            pts.flat[::2] = tiny
            pts.flat[at] = bad
            i, j = divmod(at, 3)
            with pytest.raises(ValueError, match=rf"points must be finite, .* \({i}, {j}\)"):
                df.cumulative_field(pts, *_links())
            links = [np.full((rows, 3), big) for _ in range(4)]
            links[2].flat[at] = bad
            with pytest.raises(ValueError, match=rf"r_b must be finite, .* \({i}, {j}\)"):
                df.cumulative_field(np.zeros(3), *links)
    # and every number finite, at both ends of the range, passes
    pts = np.full((13, 3), -big)
    pts.flat[::2] = tiny
    assert np.isfinite(df.cumulative_field(pts, *_links())).all()


def test_link_messages_name_first_argument_then_first_row():
    pts, r_a, v_a, r_b, v_b = _chain_args()
    v_a[0, 0] = np.nan
    r_a[2, 1] = np.inf
    with pytest.raises(ValueError) as info:
        df.cumulative_field(pts, r_a, v_a, r_b, v_b)
    assert str(info.value) == "r_a must be finite, got inf at index (2, 1)"
    r_a[2, 1] = 0.0
    with pytest.raises(ValueError) as info:
        df.cumulative_field_gradient(pts, r_a, v_a, r_b, v_b)
    assert str(info.value) == "v_a must be finite, got nan at index (0, 0)"
    vb = v_b[0].copy()
    vb[1] = -np.inf
    with pytest.raises(ValueError) as info:
        df.danger_vector(pts, r_a[0], v_a[1], r_b[0], vb)
    assert str(info.value) == "v_b must be finite, got -inf at index (1,)"


def test_chain_subtask_messages_quote_value_and_index():
    args = _subtask_args(_point_rows(np.zeros((2, 3)) + 5.0))
    full = {
        4: "jacobian must be finite, got [0.0, nan, 0.0, 0.0, 0.0, 0.0] in column 1",
        5: "dq must be finite, got inf at index (2,)",
        7: "point_support must be finite, got nan at index (2, 1)",
        8: "segment_support must be finite, got -inf at index (0, 2)",
        0: "obstacles must be finite, got nan at index (1, 0)",
        3: "link_radii must be finite, got nan at index (1,)",
    }
    spoils = {
        4: lambda a: a.__setitem__((1, 1), np.nan),
        5: lambda a: a.__setitem__(2, np.inf),
        7: lambda a: a.__setitem__((2, 1), np.nan),
        8: lambda a: a.__setitem__((0, 2), -np.inf),
        0: lambda a: a.__setitem__((1, 0), np.nan),
        3: lambda a: a.__setitem__(1, np.nan),
    }
    for i, spoil in spoils.items():
        bad = [a.copy() if isinstance(a, np.ndarray) else a for a in args]
        if i == 4:
            bad[4] = np.zeros((6, 3))
        spoil(bad[i])
        with pytest.raises(ValueError) as info:
            _core.chain_subtask(*bad)
        assert str(info.value) == full[i]
    bad = [a.copy() if isinstance(a, np.ndarray) else a for a in args]
    bad[3] = np.array([0.02, -1e-300, 0.02])
    with pytest.raises(ValueError) as info:
        _core.chain_subtask(*bad)
    assert str(info.value) == "link_radii must be >= 0, got -1e-300"


# ----------------------------------------------------------------------------
# outputs too large, and blocks that change no bit
# ----------------------------------------------------------------------------


@pytest.mark.parametrize("name", CHAIN_FUNCS + ["elementary_field"])
def test_output_too_large_is_memory_error(name):
    """2**50 points (a broadcast view of one row): the output cannot be
    allocated, which is numpy's MemoryError, not a panic, and nothing is read
    before that."""
    f = getattr(df, name)
    rest = _links() if name != "elementary_field" else (np.zeros(3), np.ones(3))
    pts = np.broadcast_to(np.array([0.5, 0.5, 0.5]), (2**50, 3))
    with pytest.raises(MemoryError):
        f(pts, *rest)


@pytest.mark.parametrize("name", CHAIN_FUNCS + ["elementary_field"])
def test_blocks_change_no_bit(name):
    """More than two blocks of points, some on a link: each point's result is
    the one it has in any other batch, alone or in slices cut anywhere."""
    f = getattr(df, name)
    r_a, v_a, r_b, v_b = _links(links=5)
    rest = (r_a, v_a, r_b, v_b) if name != "elementary_field" else (r_a[0], v_a[0])
    n = 2 * BLOCK + 3
    pts = _points(n, seed=5)
    pts[::1000] = r_a[0] + 0.25 * (r_b[0] - r_a[0])  # on link 0
    whole = f(pts, *rest, **KW)
    cuts = [0, 1, 4, 70_001, 2 * BLOCK, n]
    parts = [slice(a, b) for a, b in zip(cuts, cuts[1:])]
    sliced = [f(pts[s], *rest, **KW) for s in parts]
    if isinstance(whole, tuple):
        for k, w in enumerate(whole):
            assert w.tobytes() == np.concatenate([s[k] for s in sliced]).tobytes()
    else:
        assert whole.tobytes() == np.concatenate(sliced).tobytes()
    for i in (0, 1, BLOCK - 1, BLOCK, BLOCK + 1, n - 1):
        one = f(pts[i], *rest, **KW)
        got = tuple(w[i] for w in whole) if isinstance(whole, tuple) else whole[i]
        assert _bits(one) == _bits(got)
    fortran = np.asfortranarray(pts)
    assert _bits(f(fortran, *rest, **KW)) == _bits(whole)


_THREADS_SCRIPT = """
import sys
import numpy as np
import dangerfield as df
n = 2 * (1 << 16) + 3
pts = np.random.default_rng(7).uniform(-2, 2, size=(n, 3))
rng = np.random.default_rng(8)
r_a = rng.uniform(-1, 1, size=(5, 3))
links = (r_a, rng.normal(size=(5, 3)), r_a + rng.normal(size=(5, 3)), rng.normal(size=(5, 3)))
pts[::999] = links[0][1]
v, g = df.cumulative_field_gradient(pts, *links)
out = [df.cumulative_field(pts, *links), v, g, df.danger_vector(pts, *links)]
out.append(df.elementary_field(pts, links[0][0], links[1][0]))
sys.stdout.buffer.write(b"".join(o.tobytes() for o in out))
"""


def test_blocks_bit_identical_whatever_the_thread_count():
    """Blocks of points are evaluated in order, each spread over the
    threads by the batch functions: 1, 2 and 3 threads give the same bits."""
    env = dict(os.environ)
    pkg_parent = os.path.dirname(os.path.dirname(os.path.abspath(df.__file__)))
    env["PYTHONPATH"] = os.pathsep.join([pkg_parent, env.get("PYTHONPATH", "")])
    outs = []
    for threads in (1, 2, 3):
        env["RAYON_NUM_THREADS"] = str(threads)
        run = subprocess.run(
            [sys.executable, "-c", _THREADS_SCRIPT],
            env=env,
            capture_output=True,
            check=True,
            timeout=300,
        )
        outs.append(run.stdout)
    assert len(outs[0]) == (2 * BLOCK + 3) * 8 * (1 + 1 + 3 + 3 + 1)
    assert outs[0] == outs[1] == outs[2]


@pytest.mark.parametrize("k1", [1e153, 1e154, 1e300])
def test_the_danger_vector_of_a_huge_field_keeps_its_direction(k1):
    """Issue 16: |∇CDF| formed as sqrt(g·g) overflowed beyond 1.3e154 (a zero
    danger vector at k1 = 1e153, [0, nan, 0] at 1e154)."""
    link = ([[0.0, 0.0, 0.0]], [[0.0, 0.0, 0.0]], [[1.0, 0.0, 0.0]], [[0.0, 0.0, 0.0]])
    p = np.array([[0.5, 0.1, 0.0]])
    d = df.danger_vector(p, *link, k1=k1, k2=0.0)
    v = df.cumulative_field(p, *link, k1=k1, k2=0.0)
    assert np.all(np.isfinite(d)) and np.all(np.isfinite(v))
    unit = df.danger_vector(p, *link, k1=1.0, k2=0.0)
    unit = unit / np.linalg.norm(unit)
    np.testing.assert_allclose(d / v[:, None], unit, rtol=0, atol=1e-15)


@pytest.mark.parametrize("n_points, n_links", [(1, 1), (1, 7), (20, 1), (20, 7)])
def test_k2_zero_ignores_speeds_that_overflow(n_points, n_links):
    """With k2 = 0 there are no kinetic terms: speeds of 1.7e308 m/s (where
    I2 overflows, and 0·inf would be NaN) give the static field, the bits of
    the same links at rest, on every path (the scalar kernel, points in
    lanes, links in lanes) and for the value, the gradient and the parts."""
    rng = np.random.default_rng(11)
    r_a = rng.normal(size=(n_links, 3))
    r_b = r_a + rng.normal(size=(n_links, 3))
    fast = np.full((n_links, 3), 1.7e308) * rng.choice([-1.0, 1.0], size=(n_links, 3))
    still = np.zeros((n_links, 3))
    pts = rng.normal(size=(n_points, 3)) * 2.0
    kw = dict(k1=1.3, k2=0.0, gamma=2.0)
    v_fast = df.cumulative_field(pts, r_a, fast, r_b, -fast, **kw)
    v_still = df.cumulative_field(pts, r_a, still, r_b, still, **kw)
    assert np.all(np.isfinite(v_fast)) and np.all(v_fast > 0)
    np.testing.assert_array_equal(v_fast, v_still)
    (gv, g_fast), (_, g_still) = (
        df.cumulative_field_gradient(pts, r_a, v, r_b, -v, **kw) for v in (fast, still)
    )
    np.testing.assert_array_equal(gv, v_still)
    assert np.all(np.isfinite(g_fast))
    np.testing.assert_array_equal(g_fast, g_still)
    static, kinetic = df.field_parts(pts, r_a, fast, r_b, -fast, **kw)
    np.testing.assert_array_equal(static, v_still)
    assert np.all(kinetic == 0.0)


def test_k2_zero_elementary_field_ignores_an_overflowing_speed():
    pts = np.array([[0.3, 0.1, -0.2], [1.0, 2.0, 3.0]])
    rt, vt = np.array([0.0, 0.0, 0.0]), np.array([1.7e308, -1.7e308, 0.0])
    out = df.elementary_field(pts, rt, vt, k1=2.0, k2=0.0)
    np.testing.assert_allclose(out, 2.0 / np.linalg.norm(pts, axis=1), rtol=1e-15, atol=0)
