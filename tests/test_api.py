"""The public API contract of the field functions: array-likes, shapes, empty
inputs, singular points, determinism (batch split, thread count) and input
validation."""

from __future__ import annotations

import inspect
import os
import subprocess
import sys

import numpy as np
import pytest

import dangerfield as df

FIELD_FUNCS = {
    "cumulative_field": df.cumulative_field,
    "cumulative_field_gradient": df.cumulative_field_gradient,
    "danger_vector": df.danger_vector,
}
KW = dict(k1=0.8, k2=1.3, gamma=1.7)


def _as_tuple(result):
    return result if isinstance(result, tuple) else (result,)


def _bytes_equal(a, b):
    """Bit-identical float64 results (same shapes, dtypes and bytes)."""
    ta, tb = _as_tuple(a), _as_tuple(b)
    assert len(ta) == len(tb)
    for x, y in zip(ta, tb):
        x, y = np.asarray(x), np.asarray(y)
        assert x.dtype == np.float64 and y.dtype == np.float64
        assert x.shape == y.shape
        assert x.tobytes() == y.tobytes()


def _config(seed=0, n=40, links=4):
    rng = np.random.default_rng([99, seed])
    pts = rng.uniform(-2, 2, size=(n, 3))
    r_a = rng.uniform(-1, 1, size=(links, 3))
    r_b = r_a + rng.normal(size=(links, 3))
    v_a = rng.normal(size=(links, 3))
    v_b = rng.normal(size=(links, 3))
    return pts, r_a, v_a, r_b, v_b


# ----------------------------------------------------------------------------
# array-likes
# ----------------------------------------------------------------------------


def _strided(a):
    """A non-contiguous view with the same values."""
    big = np.zeros((a.shape[0] * 2, a.shape[1] * 3))
    big[::2, ::3] = a
    view = big[::2, ::3]
    assert not view.flags.c_contiguous
    return view


def _reversed_view(a):
    rev = a[::-1].copy()[::-1]  # negative strides, same values
    assert rev.strides[0] < 0
    return rev


def _unaligned(a):
    """The same values in a float64 array whose data is not 8-byte aligned."""
    buf = np.zeros(a.size * 8 + 1, dtype=np.uint8)
    out = buf[1:].view(np.float64).reshape(a.shape)
    out[...] = a
    assert not out.flags.aligned
    return out


def _read_only(a):
    ro = a.copy()
    ro.flags.writeable = False
    return ro


VARIANTS = {
    "list": lambda a: a.tolist(),
    "big_endian": lambda a: a.astype(">f8"),
    "read_only": _read_only,
    "fortran": np.asfortranarray,
    "strided": _strided,
    "negative_strides": _reversed_view,
    "unaligned": _unaligned,
    "tuple_of_tuples": lambda a: tuple(tuple(r) for r in a.tolist()),
}


@pytest.mark.parametrize("variant", list(VARIANTS))
@pytest.mark.parametrize("name", list(FIELD_FUNCS))
def test_array_likes_bit_identical(name, variant):
    f = FIELD_FUNCS[name]
    args = _config()
    expected = f(*args, **KW)
    conv = VARIANTS[variant]
    got = f(*(conv(a) for a in args), **KW)
    _bytes_equal(got, expected)
    for i in range(5):  # one argument at a time
        mixed = list(args)
        mixed[i] = conv(args[i])
        _bytes_equal(f(*mixed, **KW), expected)


@pytest.mark.parametrize("name", list(FIELD_FUNCS))
def test_float32_and_int_inputs_converted(name):
    f = FIELD_FUNCS[name]
    args = _config()
    a32 = [a.astype(np.float32) for a in args]
    _bytes_equal(f(*a32, **KW), f(*(a.astype(np.float64) for a in a32), **KW))
    ai = [np.round(a * 4).astype(np.int64) for a in args]
    _bytes_equal(f(*ai, **KW), f(*(a.astype(np.float64) for a in ai), **KW))
    ai32 = [a.astype(np.int32) for a in ai]
    _bytes_equal(f(*ai32, **KW), f(*(a.astype(np.float64) for a in ai), **KW))
    # parameters as ints / numpy scalars
    _bytes_equal(
        f(*args, k1=1, k2=np.float32(2.0), gamma=np.int64(3)),
        f(*args, k1=1.0, k2=2.0, gamma=3.0),
    )


def test_elementary_field_array_likes():
    pts, r_a, v_a, _, _ = _config()
    expected = df.elementary_field(pts, r_a[0], v_a[0], **KW)
    for conv in VARIANTS.values():
        _bytes_equal(df.elementary_field(conv(pts), list(r_a[0]), tuple(v_a[0]), **KW), expected)
    p32, r32, v32 = pts.astype(np.float32), r_a[0].astype(np.float32), v_a[0].astype(np.float32)
    _bytes_equal(
        df.elementary_field(p32, r32, v32, **KW),
        df.elementary_field(p32.astype(float), r32.astype(float), v32.astype(float), **KW),
    )
    _bytes_equal(
        df.elementary_field(np.ones((3, 3), dtype=int), [0, 0, 2], [1, 0, 0], **KW),
        df.elementary_field(np.ones((3, 3)), [0.0, 0.0, 2.0], [1.0, 0.0, 0.0], **KW),
    )


def test_link_integrals_array_likes():
    pts, r_a, v_a, r_b, v_b = _config()
    args = (pts[0], r_a[0], v_a[0], r_b[0], v_b[0])
    expected = df.link_integrals(*args)
    assert len(expected) == 3 and all(isinstance(x, float) for x in expected)
    assert df.link_integrals(*(list(a) for a in args)) == expected
    big = np.zeros((5, 6))
    big[:, ::2] = np.array(args)
    assert df.link_integrals(*big[:, ::2]) == expected  # strided rows
    a32 = [a.astype(np.float32) for a in args]
    assert df.link_integrals(*a32) == df.link_integrals(*(a.astype(float) for a in a32))
    ai = [np.round(4 * a).astype(int) for a in args]
    assert df.link_integrals(*ai) == df.link_integrals(*(a.astype(float) for a in ai))


def test_link_integrals_consistent_with_field():
    """cumulative_field of one link = k1·I1 + k2·γ·I2 + k2·I3 (to rounding)."""
    pts, r_a, v_a, r_b, v_b = _config()
    for i in range(5):
        I1, I2, I3 = df.link_integrals(pts[i], r_a[0], v_a[0], r_b[0], v_b[0])
        val = df.cumulative_field(pts[i], r_a[:1], v_a[:1], r_b[:1], v_b[:1], **KW)
        expect = KW["k1"] * I1 + KW["k2"] * KW["gamma"] * I2 + KW["k2"] * I3
        assert val == pytest.approx(expect, rel=1e-13)


# ----------------------------------------------------------------------------
# shapes, empty inputs
# ----------------------------------------------------------------------------


def test_single_point_shapes():
    pts, r_a, v_a, r_b, v_b = _config()
    batch_v, batch_g = df.cumulative_field_gradient(pts, r_a, v_a, r_b, v_b, **KW)
    batch_d = df.danger_vector(pts, r_a, v_a, r_b, v_b, **KW)
    for p in (pts[3], list(pts[3])):
        v = df.cumulative_field(p, r_a, v_a, r_b, v_b, **KW)
        assert np.shape(v) == ()
        assert float(v) == batch_v[3]
        v, g = df.cumulative_field_gradient(p, r_a, v_a, r_b, v_b, **KW)
        assert np.shape(v) == () and np.shape(g) == (3,)
        _bytes_equal((v, g), (batch_v[3], batch_g[3]))
        d = df.danger_vector(p, r_a, v_a, r_b, v_b, **KW)
        assert np.shape(d) == (3,)
        _bytes_equal(d, batch_d[3])
        e = df.elementary_field(p, r_a[0], v_a[0], **KW)
        assert np.shape(e) == ()
        assert float(e) == df.elementary_field(pts, r_a[0], v_a[0], **KW)[3]
    # a single link given as (3,) vectors is a batch of one link
    one = df.cumulative_field(pts, r_a[0], v_a[0], r_b[0], v_b[0], **KW)
    _bytes_equal(one, df.cumulative_field(pts, r_a[:1], v_a[:1], r_b[:1], v_b[:1], **KW))


def test_batch_shapes_and_dtype():
    pts, r_a, v_a, r_b, v_b = _config(n=7)
    v = df.cumulative_field(pts, r_a, v_a, r_b, v_b)
    vv, g = df.cumulative_field_gradient(pts, r_a, v_a, r_b, v_b)
    d = df.danger_vector(pts, r_a, v_a, r_b, v_b)
    e = df.elementary_field(pts, r_a[0], v_a[0])
    assert v.shape == (7,) and vv.shape == (7,) and g.shape == (7, 3) and d.shape == (7, 3)
    assert e.shape == (7,)
    for a in (v, vv, g, d, e):
        assert a.dtype == np.float64
    _bytes_equal(v, vv)


def test_empty_batch():
    _, r_a, v_a, r_b, v_b = _config()
    empty = np.empty((0, 3))
    v = df.cumulative_field(empty, r_a, v_a, r_b, v_b)
    vv, g = df.cumulative_field_gradient(empty, r_a, v_a, r_b, v_b)
    d = df.danger_vector(empty, r_a, v_a, r_b, v_b)
    e = df.elementary_field(empty, r_a[0], v_a[0])
    assert v.shape == (0,) and vv.shape == (0,) and g.shape == (0, 3) and d.shape == (0, 3)
    assert e.shape == (0,)


@pytest.mark.parametrize("links", ["array", "list"])
def test_zero_links_zero_field(links):
    pts, *_ = _config()
    none = np.empty((0, 3)) if links == "array" else []
    v = df.cumulative_field(pts, none, none, none, none, **KW)
    vv, g = df.cumulative_field_gradient(pts, none, none, none, none, **KW)
    d = df.danger_vector(pts, none, none, none, none, **KW)
    assert v.shape == (len(pts),) and np.all(v == 0) and np.all(vv == 0)
    assert g.shape == (len(pts), 3) and np.all(g == 0)
    assert d.shape == (len(pts), 3) and np.all(d == 0)


def test_zero_weights_zero_field():
    pts, r_a, v_a, r_b, v_b = _config()
    v, g = df.cumulative_field_gradient(pts, r_a, v_a, r_b, v_b, k1=0, k2=0, gamma=1)
    d = df.danger_vector(pts, r_a, v_a, r_b, v_b, k1=0, k2=0, gamma=1)
    assert np.all(v == 0) and np.all(g == 0) and np.all(d == 0)


def test_zero_length_links_length_weighting_zero_field():
    pts, r_a, v_a, _, v_b = _config()
    v, g = df.cumulative_field_gradient(pts, r_a, v_a, r_a, v_b, weighting="length", **KW)
    d = df.danger_vector(pts, r_a, v_a, r_a, v_b, weighting="length", **KW)
    assert np.all(v == 0) and np.all(g == 0) and np.all(d == 0)


# ----------------------------------------------------------------------------
# singular points: a field point on a link
# ----------------------------------------------------------------------------

# dyadic coordinates: the midpoint and the ends are exactly on the link
R_A = np.array([[0.25, -0.5, 0.125], [1.0, 1.0, -1.0]])
R_B = np.array([[1.75, 0.5, -0.625], [1.0, 3.0, -1.0]])
V_MOVING = (
    np.array([[0.5, 0.25, -1.0], [0.0, 0.0, 1.0]]),
    np.array([[-0.75, 1.5, 0.5], [1.0, 0.0, 0.0]]),
)
V_REST = (np.zeros((2, 3)), np.zeros((2, 3)))
ON_LINK = {
    "interior": (R_A[0] + R_B[0]) / 2,
    "quarter": R_A[0] + 0.25 * (R_B[0] - R_A[0]),
    "end_a": R_A[0].copy(),
    "end_b": R_B[0].copy(),
    "end_b_link2": R_B[1].copy(),
    "interior_link2": np.array([1.0, 2.5, -1.0]),
}
OTHERS = np.array([[2.0, -1.0, 0.5], [0.9, 0.1, -0.2], [-3.0, 2.0, 1.0]])


@pytest.mark.parametrize("weighting", ["parameter", "length"])
@pytest.mark.parametrize("motion", ["moving", "rest"])
@pytest.mark.parametrize("where", list(ON_LINK))
def test_point_on_link_inf_value_zero_gradient(where, motion, weighting):
    v_a, v_b = V_MOVING if motion == "moving" else V_REST
    p = ON_LINK[where]
    batch = np.vstack([OTHERS[:2], p, OTHERS[2:]])
    kw = dict(KW, weighting=weighting)
    v = df.cumulative_field(batch, R_A, v_a, R_B, v_b, **kw)
    vv, g = df.cumulative_field_gradient(batch, R_A, v_a, R_B, v_b, **kw)
    d = df.danger_vector(batch, R_A, v_a, R_B, v_b, **kw)
    for a in (v, vv, g, d):
        assert not np.any(np.isnan(a))
    assert v[2] == np.inf and vv[2] == np.inf
    assert np.all(g[2] == 0) and np.all(d[2] == 0)
    # the rest of the batch is untouched: bit-identical to evaluating it alone
    rest_idx = [0, 1, 3]
    alone = df.cumulative_field_gradient(batch[rest_idx], R_A, v_a, R_B, v_b, **kw)
    _bytes_equal((vv[rest_idx], g[rest_idx]), alone)
    _bytes_equal(v[rest_idx], df.cumulative_field(batch[rest_idx], R_A, v_a, R_B, v_b, **kw))
    _bytes_equal(d[rest_idx], df.danger_vector(batch[rest_idx], R_A, v_a, R_B, v_b, **kw))
    for i in rest_idx:
        assert np.all(np.isfinite(g[i])) and np.isfinite(v[i])
    # alone, as a single point
    sv, sg = df.cumulative_field_gradient(p, R_A, v_a, R_B, v_b, **kw)
    assert sv == np.inf and np.all(sg == 0)


@pytest.mark.parametrize(
    "kw", [dict(k1=0.0, k2=1.0), dict(k1=1.0, k2=0.0), dict(k1=0.0, k2=0.0)], ids=str
)
@pytest.mark.parametrize("motion", ["moving", "rest"])
def test_point_on_link_never_nan(kw, motion):
    v_a, v_b = V_MOVING if motion == "moving" else V_REST
    batch = np.vstack([OTHERS, list(ON_LINK.values())])
    for weighting in ("parameter", "length"):
        v, g = df.cumulative_field_gradient(batch, R_A, v_a, R_B, v_b, weighting=weighting, **kw)
        d = df.danger_vector(batch, R_A, v_a, R_B, v_b, weighting=weighting, **kw)
        assert not np.any(np.isnan(v)) and not np.any(np.isnan(g)) and not np.any(np.isnan(d))


def test_point_on_zero_length_link():
    r = np.array([[0.5, 0.5, 0.5]])
    for v_a, v_b in ((np.zeros((1, 3)), np.zeros((1, 3))), (np.ones((1, 3)), -np.ones((1, 3)))):
        v, g = df.cumulative_field_gradient(r[0], r, v_a, r, v_b, **KW)
        assert v == np.inf and np.all(g == 0)
        d = df.danger_vector(r[0], r, v_a, r, v_b, **KW)
        assert np.all(d == 0)
        v, g = df.cumulative_field_gradient(r[0], r, v_a, r, v_b, weighting="length", **KW)
        assert not np.isnan(v) and not np.any(np.isnan(g))


def test_elementary_field_at_source_inf():
    r_t = np.array([0.25, 0.5, -1.0])
    out = df.elementary_field(np.vstack([r_t, r_t + 1]), r_t, [1.0, 0.0, 0.0], **KW)
    assert out[0] == np.inf and np.isfinite(out[1])
    assert df.elementary_field(r_t, r_t, [0.0, 0.0, 0.0], **KW) == np.inf


@pytest.mark.parametrize("where", list(ON_LINK)[:4])
def test_link_integrals_on_link(where):
    p = ON_LINK[where]
    I = df.link_integrals(p, R_A[0], V_MOVING[0][0], R_B[0], V_MOVING[1][0])
    assert I[0] == np.inf and not any(np.isnan(I))
    R = df.link_integrals(p, R_A[0], np.zeros(3), R_B[0], np.zeros(3))
    assert R[0] == np.inf and not any(np.isnan(R))


@pytest.mark.parametrize("where", list(ON_LINK)[:4])
def test_link_integrals_on_link_documented_values(where):
    """link_integrals' docstring: (inf, inf, 0) on a moving link, (inf, 0, 0) at rest."""
    p = ON_LINK[where]
    assert df.link_integrals(p, R_A[0], V_MOVING[0][0], R_B[0], V_MOVING[1][0]) == (
        np.inf,
        np.inf,
        0.0,
    )
    assert df.link_integrals(p, R_A[0], np.zeros(3), R_B[0], np.zeros(3)) == (np.inf, 0.0, 0.0)


# ----------------------------------------------------------------------------
# determinism
# ----------------------------------------------------------------------------


def _big_config():
    rng = np.random.default_rng(2024)
    pts = rng.uniform(-2, 2, size=(50_000, 3))
    r_a = rng.uniform(-1, 1, size=(6, 3))
    r_b = r_a + rng.normal(size=(6, 3))
    v_a = rng.normal(size=(6, 3))
    v_b = rng.normal(size=(6, 3))
    # some points very close to links and on their lines
    t = rng.uniform(-0.5, 1.5, size=(200, 1))
    k = rng.integers(0, 6, size=200)
    pts[:200] = r_a[k] + t * (r_b[k] - r_a[k]) + rng.normal(size=(200, 3)) * 1e-7
    pts[200] = r_a[0]  # on a link
    return pts, r_a, v_a, r_b, v_b


@pytest.mark.parametrize("weighting", ["parameter", "length"])
def test_batch_split_bit_identical(weighting):
    args = _big_config()
    pts = args[0]
    kw = dict(KW, weighting=weighting)
    whole_v, whole_g = df.cumulative_field_gradient(*args, **kw)
    whole_f = df.cumulative_field(*args, **kw)
    whole_d = df.danger_vector(*args, **kw)
    bounds = [0, 1, 2, 19, 200, 201, 4096, 4097, 20_000, 33_333, 50_000]
    parts = [(pts[a:b],) + args[1:] for a, b in zip(bounds[:-1], bounds[1:])]
    vs, gs = zip(*(df.cumulative_field_gradient(*p, **kw) for p in parts))
    _bytes_equal((np.concatenate(vs), np.concatenate(gs)), (whole_v, whole_g))
    _bytes_equal(np.concatenate([df.cumulative_field(*p, **kw) for p in parts]), whole_f)
    _bytes_equal(np.concatenate([df.danger_vector(*p, **kw) for p in parts]), whole_d)
    _bytes_equal(whole_f, whole_v)
    # and point by point, for a sample
    for i in list(range(0, 202, 7)) + [49_999]:
        v, g = df.cumulative_field_gradient(pts[i], *args[1:], **kw)
        _bytes_equal((v, g), (whole_v[i], whole_g[i]))


# The subprocess evaluates the very configuration of _big_config (its source is
# sent along), so the in-process comparison below cannot drift from it.
_SCRIPT = "\n".join(
    [
        "import sys",
        "import numpy as np",
        "import dangerfield as df",
        inspect.getsource(_big_config),
        "pts, r_a, v_a, r_b, v_b = _big_config()",
        f"kw = {KW!r}",
        "v, g = df.cumulative_field_gradient(pts, r_a, v_a, r_b, v_b, **kw)",
        "d = df.danger_vector(pts, r_a, v_a, r_b, v_b, **kw)",
        "sys.stdout.buffer.write(v.tobytes() + g.tobytes() + d.tobytes())",
    ]
)


_CORE_FILE = df._core.__file__
_CORE_STAT = os.stat(_CORE_FILE)


def _core_changed_on_disk():
    st = os.stat(_CORE_FILE)
    return (st.st_mtime_ns, st.st_size) != (_CORE_STAT.st_mtime_ns, _CORE_STAT.st_size)


def _run_script(threads):
    env = dict(os.environ)
    env.pop("RAYON_NUM_THREADS", None)
    if threads is not None:
        env["RAYON_NUM_THREADS"] = str(threads)
    pkg_parent = os.path.dirname(os.path.dirname(os.path.abspath(df.__file__)))
    env["PYTHONPATH"] = os.pathsep.join([pkg_parent, env.get("PYTHONPATH", "")])
    out = subprocess.run(
        [sys.executable, "-c", _SCRIPT], env=env, capture_output=True, check=True, timeout=300
    )
    return out.stdout


def test_thread_count_bit_identical():
    one = _run_script(1)
    default = _run_script(None)
    three = _run_script(3)
    assert len(one) == 50_000 * 7 * 8
    assert one == default
    assert one == three
    if _core_changed_on_disk():
        pytest.skip("dangerfield._core was rebuilt during the run: in-process module is stale")
    args = _big_config()
    v, g = df.cumulative_field_gradient(*args, **KW)
    d = df.danger_vector(*args, **KW)
    assert v.tobytes() + g.tobytes() + d.tobytes() == one


# ----------------------------------------------------------------------------
# input validation
# ----------------------------------------------------------------------------

ARG_NAMES = ["points", "r_a", "v_a", "r_b", "v_b"]


def _valid():
    return _config(n=4, links=3)


def _bad_values():
    cases = []
    for i, name in enumerate(ARG_NAMES):
        for label, value in (("nan", np.nan), ("inf", np.inf), ("-inf", -np.inf)):
            cases.append((f"{name}-{label}", i, ("set", value), name))
        cases.append((f"{name}-cols2", i, ("shape", (3, 2)), name))
        cases.append((f"{name}-cols4", i, ("shape", (3, 4)), name))
        cases.append((f"{name}-3d", i, ("shape", (3, 3, 1)), name))
        cases.append((f"{name}-scalar", i, ("raw", 1.0), name))
        cases.append((f"{name}-vec4", i, ("raw", [1.0, 2.0, 3.0, 4.0]), name))
        cases.append((f"{name}-ragged", i, ("raw", [[1.0, 2.0, 3.0], [1.0, 2.0]]), name))
        cases.append((f"{name}-strings", i, ("raw", [["a", "b", "c"]]), name))
        cases.append((f"{name}-complex", i, ("raw", [[1j, 0.0, 0.0]]), name))
    for i, name in enumerate(ARG_NAMES[1:], start=1):
        cases.append((f"{name}-extra_link", i, ("rows", 4), name))
        cases.append((f"{name}-missing_link", i, ("rows", 2), name))
    return cases


BAD_VALUES = _bad_values()


def _apply(args, i, how):
    args = [np.array(a, dtype=float) for a in args]
    kind, what = how
    if kind == "set":
        args[i][1, 2] = what
    elif kind == "shape":
        args[i] = np.ones(what)
    elif kind == "raw":
        args[i] = what
    elif kind == "rows":
        a = args[i]
        args[i] = np.vstack([a, a[:1]]) if what > len(a) else a[:what]
    return args


@pytest.mark.parametrize("name", list(FIELD_FUNCS))
@pytest.mark.parametrize("case,i,how,argname", BAD_VALUES, ids=[c[0] for c in BAD_VALUES])
def test_bad_array_raises_naming_argument(name, case, i, how, argname):
    args = _apply(_valid(), i, how)
    with pytest.raises(ValueError, match=rf"\b{argname}\b"):
        FIELD_FUNCS[name](*args, **KW)


BAD_PARAMS = [
    ("gamma", dict(gamma=0.999)),
    ("gamma", dict(gamma=0.0)),
    ("gamma", dict(gamma=-2.0)),
    ("gamma", dict(gamma=np.nan)),
    ("gamma", dict(gamma=np.inf)),
    ("k1", dict(k1=-1e-300)),
    ("k1", dict(k1=-1.0)),
    ("k1", dict(k1=np.nan)),
    ("k1", dict(k1=np.inf)),
    ("k1", dict(k1="one")),
    ("k2", dict(k2=-0.5)),
    ("k2", dict(k2=np.nan)),
    ("k2", dict(k2=-np.inf)),
    ("k2", dict(k2=None)),
    ("weighting", dict(weighting="arc")),
    ("weighting", dict(weighting="Length")),
    ("weighting", dict(weighting=None)),
    ("weighting", dict(weighting=1)),
]
BAD_PARAM_IDS = [f"{a}={list(k.values())[0]!r}" for a, k in BAD_PARAMS]


@pytest.mark.parametrize("name", list(FIELD_FUNCS))
@pytest.mark.parametrize("argname,kw", BAD_PARAMS, ids=BAD_PARAM_IDS)
def test_bad_parameter_raises_naming_it(name, argname, kw):
    with pytest.raises(ValueError, match=rf"\b{argname}\b"):
        FIELD_FUNCS[name](*_valid(), **kw)


def test_boundary_parameters_accepted():
    args = _valid()
    for kw in (dict(gamma=1.0), dict(k1=0.0), dict(k2=0.0), dict(k1=0, k2=0, gamma=1)):
        for f in FIELD_FUNCS.values():
            f(*args, **kw)
        df.elementary_field(args[0], args[1][0], args[2][0], **kw)


EF_BAD = [
    ("points", 0, ("set", np.nan)),
    ("points", 0, ("shape", (3, 2))),
    ("points", 0, ("raw", [1.0, 2.0])),
    ("r_t", 1, ("raw", [0.0, np.nan, 0.0])),
    ("r_t", 1, ("raw", [0.0, np.inf, 0.0])),
    ("r_t", 1, ("raw", [0.0, 0.0])),
    ("r_t", 1, ("raw", [[0.0, 0.0, 0.0]])),
    ("v_t", 2, ("raw", [0.0, 0.0, -np.inf])),
    ("v_t", 2, ("raw", [1.0, 2.0, 3.0, 4.0])),
]


@pytest.mark.parametrize(
    "argname,i,how", EF_BAD, ids=[f"{a}-{j}" for j, (a, _, _) in enumerate(EF_BAD)]
)
def test_elementary_field_bad_input(argname, i, how):
    pts, r_a, v_a, _, _ = _valid()
    args = [pts, r_a[0], v_a[0]]
    kind, what = how
    if kind == "raw":
        args[i] = what
    elif kind == "shape":
        args[i] = np.ones(what)
    else:
        args[i] = np.array(args[i], dtype=float)
        args[i][1, 2] = what
    with pytest.raises(ValueError, match=rf"\b{argname}\b"):
        df.elementary_field(*args, **KW)


@pytest.mark.parametrize("argname,kw", BAD_PARAMS[:14], ids=BAD_PARAM_IDS[:14])
def test_elementary_field_bad_parameter(argname, kw):
    pts, r_a, v_a, _, _ = _valid()
    with pytest.raises(ValueError, match=rf"\b{argname}\b"):
        df.elementary_field(pts, r_a[0], v_a[0], **kw)


LI_NAMES = ["point", "r_a", "v_a", "r_b", "v_b"]


@pytest.mark.parametrize("i", range(5), ids=LI_NAMES)
@pytest.mark.parametrize(
    "bad",
    [
        ("nan",),
        ("inf",),
        ("shape", [1.0, 2.0]),
        ("shape", [[1.0, 2.0, 3.0]] * 2),
        ("shape", [1.0, 2.0, 3.0, 4.0]),
    ],
    ids=["nan", "inf", "len2", "2x3", "len4"],
)
def test_link_integrals_bad_input(i, bad):
    pts, r_a, v_a, r_b, v_b = _valid()
    args = [pts[0], r_a[0], v_a[0], r_b[0], v_b[0]]
    if bad[0] in ("nan", "inf"):
        args[i] = args[i].copy()
        args[i][1] = np.nan if bad[0] == "nan" else np.inf
    else:
        args[i] = bad[1]
    pattern = r"\bpoints?\b" if i == 0 else rf"\b{LI_NAMES[i]}\b"
    with pytest.raises(ValueError, match=pattern):
        df.link_integrals(*args)


# ----------------------------------------------------------------------------
# danger vector, eq. (10)
# ----------------------------------------------------------------------------


@pytest.mark.parametrize("weighting", ["parameter", "length"])
def test_danger_vector_norm_is_value_and_parallel_to_gradient(weighting):
    args = _big_config()
    args = (args[0][:5000],) + args[1:]
    kw = dict(KW, weighting=weighting)
    v, g = df.cumulative_field_gradient(*args, **kw)
    d = df.danger_vector(*args, **kw)
    ok = np.isfinite(v)
    assert np.all(np.isfinite(d))
    assert np.all(d[~ok] == 0)
    v, g, d = v[ok], g[ok], d[ok]
    nd = np.linalg.norm(d, axis=1)
    ng = np.linalg.norm(g, axis=1)
    assert np.all(ng > 0)
    np.testing.assert_allclose(nd, v, rtol=1e-14, atol=0)
    # direction: d/|d| == g/|g|
    diff = np.linalg.norm(d / nd[:, None] - g / ng[:, None], axis=1)
    assert np.max(diff) <= 1e-14


def test_field_functions_take_parameters_by_keyword_with_documented_defaults():
    """The public functions are the extension's own: their signatures (as
    inspect sees them) and docstrings are what a user reads with help()."""
    chain_funcs = (df.cumulative_field, df.cumulative_field_gradient, df.danger_vector)
    defaults = (("k1", 1.0), ("k2", 1.0), ("gamma", 1.0))
    for f, says in zip(chain_funcs, ("(eqs. 9, 12)", "exact gradient", "eq. (10)")):
        assert says in f.__doc__
        params = inspect.signature(f).parameters
        assert list(params)[:5] == ["points", "r_a", "v_a", "r_b", "v_b"]
        for name, default in defaults + (("weighting", "parameter"),):
            assert params[name].kind is inspect.Parameter.KEYWORD_ONLY
            assert params[name].default == default
    params = inspect.signature(df.elementary_field).parameters
    assert list(params) == ["points", "r_t", "v_t", "k1", "k2", "gamma"]
    assert all(params[n].default == d for n, d in defaults)
    assert "eq. (11)" in df.elementary_field.__doc__
    assert "eq. (12)" in df.link_integrals.__doc__
    pts, r_a, v_a, r_b, v_b = _valid()
    with pytest.raises(TypeError):
        df.cumulative_field(pts, r_a, v_a, r_b, v_b, 1.0)  # k1 only by keyword
    np.testing.assert_array_equal(
        df.cumulative_field(pts, r_a, v_a, r_b, v_b),
        df.cumulative_field(pts, r_a, v_a, r_b, v_b, k1=1, k2=1, gamma=1, weighting="parameter"),
    )
