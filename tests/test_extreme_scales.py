"""The field over the whole finite range (issue 16): positions and speeds far
outside physical scales, points extremely near a link or extremely far from a
short one, and the sign of the field.

Two independent references: the field's exact scaling laws (positions × 2^k,
speeds × 2^j: I1 × 2^−k, I2 and I3 × 2^(j−2k), each gradient a further 2^−k),
applied to the field at physical scale; and mpmath quadrature in a parameter
centred on the point's nearest point on the link (``near_link_reference``)."""

from __future__ import annotations

import mpmath
import numpy as np
import pytest
from mpmath import mpf
from reference import near_link_reference, rel_err, vec_rel_err

import dangerfield as df

KW = dict(k1=0.8, k2=1.3, gamma=1.7)


def _problem(seed, n=400, links=4):
    rng = np.random.default_rng([1600, seed])
    r_a = rng.uniform(-1, 1, size=(links, 3))
    r_b = r_a + rng.normal(size=(links, 3))
    v_a, v_b = rng.normal(size=(links, 3)), rng.normal(size=(links, 3))
    return rng.uniform(-2, 2, size=(n, 3)), r_a, v_a, r_b, v_b


def _close(got, want, tol=2.0**-50):
    """Equal (±inf where the scaled value overflows) or close relative to
    each value (each vector), with a floor at the subnormals."""
    got, want = np.asarray(got), np.asarray(want)
    assert not np.isnan(got).any()
    with np.errstate(invalid="ignore", over="ignore"):
        # (max |component|: numpy's norm squares, which underflows at 1e-300)
        scale = np.abs(want) if want.ndim == 1 else np.abs(want).max(axis=-1, keepdims=True)
        return np.all((got == want) | (np.abs(got - want) <= tol * scale + 2.0**-1060))


# 2^±13 ≈ 1e±4, 2^±100 ≈ 1e±30, 2^±996 ≈ 1e±300.
@pytest.mark.parametrize("k", [-996, -100, -13, 13, 100, 996])
@pytest.mark.parametrize("seed", range(3))
def test_the_scaling_law_holds_at_every_scale(k, seed):
    """Positions and speeds × 2^k: the field × 2^−k, the gradient × 2^−2k."""
    pts, r_a, v_a, r_b, v_b = _problem(seed)
    s = 2.0**k
    scaled = (pts * s, r_a * s, v_a * s, r_b * s, v_b * s)
    with np.errstate(over="ignore", under="ignore"):
        v, g = df.cumulative_field_gradient(*scaled, **KW)
        v0, g0 = df.cumulative_field_gradient(pts, r_a, v_a, r_b, v_b, **KW)
        assert _close(df.cumulative_field(*scaled, **KW), np.ldexp(v0, -k))
        assert _close(v, np.ldexp(v0, -k))
        assert _close(g, np.ldexp(g0, -2 * k))
        d, d0 = df.danger_vector(*scaled, **KW), df.danger_vector(pts, r_a, v_a, r_b, v_b, **KW)
        assert _close(d, np.ldexp(d0, -k))
        S, K = df.field_parts(*scaled, **KW)
        S0, K0 = df.field_parts(pts, r_a, v_a, r_b, v_b, **KW)
        assert _close(S, np.ldexp(S0, -k)) and _close(K, np.ldexp(K0, -k))


def _single_calls(pts, *links):
    """Each point alone (the single call's lanes over links when there are 4
    links or more), stacked: value, (value, gradient), danger vector, (S, K)."""
    calls = [
        (
            df.cumulative_field(p[None, :], *links, **KW),
            *df.cumulative_field_gradient(p[None, :], *links, **KW),
            df.danger_vector(p[None, :], *links, **KW),
            *df.field_parts(p[None, :], *links, **KW),
        )
        for p in pts
    ]
    return [np.concatenate(c) for c in zip(*calls)]


def _batch_call(pts, *links):
    return [
        df.cumulative_field(pts, *links, **KW),
        *df.cumulative_field_gradient(pts, *links, **KW),
        df.danger_vector(pts, *links, **KW),
        *df.field_parts(pts, *links, **KW),
    ]


@pytest.mark.parametrize("k", [-996, -100, -13, 13, 100, 996])
def test_one_point_against_seven_links_at_every_scale(k):
    """One point at a time against 7 links: at each scale the scaling law
    against the batch (lanes over points) at physical scale, and each single
    call bit for bit its row of the batch at the same scale."""
    pts, r_a, v_a, r_b, v_b = _problem(16, n=40, links=7)
    s = 2.0**k
    scaled = (pts * s, r_a * s, v_a * s, r_b * s, v_b * s)
    with np.errstate(over="ignore", under="ignore"):
        single = _single_calls(*scaled)
        batch = _batch_call(*scaled)
        v0, gv0, g0, d0, S0, K0 = _batch_call(pts, r_a, v_a, r_b, v_b)
        for got, want in zip(single, batch):
            assert np.array_equal(got, want)
        v, gv, g, d, S, K = single
        assert _close(v, np.ldexp(v0, -k)) and np.array_equal(v, gv)
        assert _close(g, np.ldexp(g0, -2 * k))
        assert _close(d, np.ldexp(d0, -k))
        assert _close(S, np.ldexp(S0, -k)) and _close(K, np.ldexp(K0, -k))


def test_one_point_against_seven_wild_links_gives_a_number():
    """Coordinates and speeds log-uniform over 1e±300 with random signs, one
    point at a time against 7 links: never NaN, the value ≥ 0 or +inf, and each
    single call bit for bit its row of the batch."""
    rng = np.random.default_rng(1602)

    def wild(*shape):
        return rng.choice([-1.0, 1.0], size=shape) * 10.0 ** rng.uniform(-300, 300, size=shape)

    for _ in range(10):
        pts, links = wild(20, 3), [wild(7, 3) for _ in range(4)]
        with np.errstate(all="ignore"):
            single, batch = _single_calls(pts, *links), _batch_call(pts, *links)
        for got, want in zip(single, batch):
            assert np.array_equal(got, want)
        v, _, g, d, S, K = single
        assert not np.isnan(v).any() and (v >= 0).all()
        assert not np.isnan(g[np.isfinite(v)]).any() and not np.isnan(d[np.isfinite(v)]).any()
        assert not np.isnan(S).any() and not np.isnan(K).any() and (K >= 0).all()


@pytest.mark.parametrize("j", [-1000, -300, -120, 120, 300, 1000])
def test_speeds_far_outside_physical_scales_scale_the_kinetic_part(j):
    pts, r_a, v_a, r_b, v_b = _problem(7)
    S0, K0 = df.field_parts(pts, r_a, v_a, r_b, v_b, **KW)
    with np.errstate(over="ignore", under="ignore"):
        S, K = df.field_parts(pts, r_a, v_a * 2.0**j, r_b, v_b * 2.0**j, **KW)
        assert np.array_equal(S, S0)
        assert _close(K, np.ldexp(K0, j))


def test_the_issue_reproducers_far_and_fast():
    z, o = [[0.0, 0.0, 0.0]], [[1.0, 0.0, 0.0]]
    # A unit link at rest seen from y = 1e154 m above its middle: 2 asinh(1/(2y)).
    y = 1e154
    v = df.cumulative_field([[0.5, y, 0.0]], z, z, o, z)[0]
    assert rel_err(v, 2 * mpmath.asinh(mpf(0.5) / mpf(y))) < 1e-15
    # Speeds of 1e300 m/s: the kinetic part × 1e300 (not a power of two: 1e-15).
    p = [[0.5, 1.0, 0.3]]
    S0, K0 = df.field_parts(p, z, [[0.0, 1.0, 0.0]], o, [[0.0, 2.0, 0.0]])
    S, K = df.field_parts(p, z, [[0.0, 1e300, 0.0]], o, [[0.0, 2e300, 0.0]])
    assert S[0] == S0[0] and abs(K[0] / (K0[0] * 1e300) - 1) < 1e-15
    # The gradient far along the axis: −1/(x(x − 1)) along x to double precision.
    x = 3.2e153
    _, g = df.cumulative_field_gradient([[x, 0.0, 0.0]], z, [[0.0, 1.0, 0.0]], o, [[0.0, 2.0, 0.0]])
    assert np.all(np.isfinite(g))
    assert abs(g[0, 0] / (-1 / (x * (x - 1))) - 1) < 1e-15 and g[0, 1] == 0.0 and g[0, 2] == 0.0


# (point, link ends and velocities, t of the nearest point, distance in t)
NEAR = [
    # The issue's: 1e-150 from the end r_b of a unit link, off its line.
    ([1.0, 0.0, 1e-150], [0, 0, 0], [0, 1, 0], [1, 0, 0], [0, 2, 0], 1, 1e-150),
    # The issue's gradient case: 1e-103 behind r_a, on the line.
    ([-1e-103, 0.0, 0.0], [0, 0, 0], [0, 1, 0], [1, 0, 0], [0, 2, 0], 0, 1e-103),
    # Above the middle of a link, 1e-200 link lengths away, the foot inside.
    ([0.5, 1e-200, 0.0], [0, 0, 0], [0.3, 0, 1], [1, 0, 0], [-0.2, 0.5, 0.4], 0.5, 1e-200),
    # 1e-40 beside a link of length 2 (t = 1/4), the field's own scale.
    ([0.5, 0.0, 2e-40], [0, 0, 0], [1, 1, 0], [2, 0, 0], [0, -1, 1], 0.25, 1e-40),
    # 1e-300 from an end of a slanted link moving along itself.
    ([1.0, 1.0, 1e-300], [0, 0, 0], [1, 1, 0], [1, 1, 0], [2, 2, 0], 1, 1e-300 / 2**0.5),
]


IDS = ["end-1e-150", "axis-1e-103", "foot-1e-200", "foot-1e-40", "end-1e-300"]


@pytest.mark.parametrize("case", NEAR, ids=IDS)
def test_points_extremely_near_a_link_against_mpmath(case):
    point, r_a, v_a, r_b, v_b, t_star, delta = case
    ref = near_link_reference(point, r_a, v_a, r_b, v_b, t_star, delta)
    rows = [[np.asarray(x, float)] for x in (r_a, v_a, r_b, v_b)]
    i1, i2, i3 = df.link_integrals(point, *(x[0] for x in rows))
    assert rel_err(i1, ref.I1) < 1e-14
    s23 = max(ref.I2, abs(ref.I3))
    assert rel_err(i2, ref.I2, s23) < 1e-14 and rel_err(i3, ref.I3, s23) < 1e-14
    v, g = df.cumulative_field_gradient([point], *rows, k1=1.0, k2=1.0, gamma=1.0)
    want_v = ref.I1 + ref.I2 + ref.I3
    want_g = [a + b + c for a, b, c in zip(ref.gI1, ref.gI2, ref.gI3)]
    assert rel_err(v[0], want_v) < 1e-14
    norm_g = mpmath.sqrt(sum(c * c for c in want_g))
    if norm_g < mpf("1e300"):
        assert vec_rel_err(g[0], want_g) < 1e-13
    else:
        # ~1/δ² overflows; its direction does not (the danger vector's).
        assert np.all(np.isinf(g[0][[abs(c) > mpf("1e308") for c in want_g]]))
    d = df.danger_vector([point], *rows, k1=1.0, k2=1.0, gamma=1.0)[0]
    assert vec_rel_err(d, [want_v * c / norm_g for c in want_g]) < 1e-13


def test_every_finite_input_gives_a_number():
    """Coordinates and speeds log-uniform over 1e±300 with random signs: the
    value is a number ≥ 0 or +inf, never NaN; so is every gradient component
    where the value is finite."""
    rng = np.random.default_rng(1601)

    def wild(*shape):
        return rng.choice([-1.0, 1.0], size=shape) * 10.0 ** rng.uniform(-300, 300, size=shape)

    for _ in range(20):
        pts = wild(200, 3)
        links = [wild(3, 3) for _ in range(4)]
        with np.errstate(all="ignore"):
            v = df.cumulative_field(pts, *links, **KW)
            vg, g = df.cumulative_field_gradient(pts, *links, **KW)
            S, K = df.field_parts(pts, *links, **KW)
            e = df.elementary_field(pts, links[0][0], links[1][0], **KW)
        assert not np.isnan(v).any() and (v >= 0).all()
        assert np.array_equal(v, vg)
        assert not np.isnan(g[np.isfinite(vg)]).any()
        assert not np.isnan(S).any() and not np.isnan(K).any() and (K >= 0).all()
        assert not np.isnan(e).any() and (e >= 0).all()


def test_behind_a_link_on_its_line_the_field_is_zero_not_negative():
    """The issue's: I3 = −I2 − 1 ulp there, and the field (k1 = 0) came out −1.06e-22."""
    args = (
        [-6.331950482543283e-16, -2.787401650844856, -8.780034558815225e-16],
        [[0, 0, 0]],
        [[0, 0, 0]],
        [[0, 18.3494856854092, 0]],
        [[0, 1e-4, 0]],
    )
    v = df.cumulative_field(*args, k1=0.0)
    vg, g = df.cumulative_field_gradient(*args, k1=0.0)
    S, K = df.field_parts(*args, k1=0.0)
    assert v == 0.0 and vg == 0.0 and K == 0.0 and np.all(np.isfinite(g))
