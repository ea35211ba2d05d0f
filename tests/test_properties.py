"""Property tests: random links against the reference (hypothesis), the Section II
properties of the elementary field eq. (11) (Definition 2.2, Theorem 2.1), and
the parameter- versus length-weighting relations of eqs. (2) and (12)."""

from __future__ import annotations

import math

import mpmath
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from mpmath import mp, mpf
from reference import field_reference, link_reference, rel_err, vec_rel_err

import dangerfield as df

TOL_VALUE = 1e-12
TOL_GRAD = 1e-10

REF_SETTINGS = settings(
    max_examples=25,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow],
)
CHEAP_SETTINGS = settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow],
)


def _fin(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


vec_pos = st.tuples(_fin(-2, 2), _fin(-2, 2), _fin(-2, 2)).map(np.array)
vec_vel = st.tuples(_fin(-3, 3), _fin(-3, 3), _fin(-3, 3)).map(np.array)


def _seg_distance(p, ra, rb):
    e = rb - ra
    L2 = float(e @ e)
    t = 0.0 if L2 == 0 else min(max(float((p - ra) @ e) / L2, 0.0), 1.0)
    return float(np.linalg.norm(p - ra - t * e))


def _moderate(p, ra, rb):
    """Field point at a moderate distance: >= 0.1 and >= 0.05 link lengths from the link."""
    L = float(np.linalg.norm(rb - ra))
    return _seg_distance(p, ra, rb) >= max(0.1, 0.05 * L)


# ----------------------------------------------------------------------------
# random links against the reference
# ----------------------------------------------------------------------------


@REF_SETTINGS
@given(p=vec_pos, ra=vec_pos, rb=vec_pos, va=vec_vel, vb=vec_vel)
def test_hypothesis_link_integrals_rel_1e_12(p, ra, rb, va, vb):
    assume(_moderate(p, ra, rb))
    I1, I2, I3 = df.link_integrals(p, ra, va, rb, vb)
    ref = link_reference(p, ra, va, rb, vb)
    e1 = rel_err(I1, ref.I1)
    e2 = rel_err(I2, ref.I2)
    e3 = rel_err(I3, ref.I3, max(abs(ref.I3), ref.I2))
    assert max(e1, e2, e3) <= TOL_VALUE, f"I1 {e1:.2e} I2 {e2:.2e} I3 {e3:.2e}"


@REF_SETTINGS
@given(
    p=vec_pos,
    links=st.lists(st.tuples(vec_pos, vec_vel, vec_pos, vec_vel), min_size=1, max_size=3),
    k1=_fin(0.1, 2.0),
    k2=_fin(0.0, 2.0),
    gamma=_fin(1.0, 3.0),
    weighting=st.sampled_from(["parameter", "length"]),
)
def test_hypothesis_field_rel_1e_12_gradient_rel_1e_10(p, links, k1, k2, gamma, weighting):
    for ra, _, rb, _ in links:
        assume(_moderate(p, ra, rb))
    r_a, v_a, r_b, v_b = (np.array([lk[i] for lk in links]) for i in range(4))
    if weighting == "length":
        assume(max(np.linalg.norm(r_b - r_a, axis=1)) > 0.05)
    kw = dict(k1=k1, k2=k2, gamma=gamma, weighting=weighting)
    val, grad = df.cumulative_field_gradient(p, r_a, v_a, r_b, v_b, **kw)
    rv, rg = field_reference(p, r_a, v_a, r_b, v_b, **kw)
    ev, eg = rel_err(val, rv), vec_rel_err(grad, rg)
    assert ev <= TOL_VALUE and eg <= TOL_GRAD, f"value {ev:.2e} gradient {eg:.2e}"


# ----------------------------------------------------------------------------
# Section II: the elementary field, eq. (11)
# ----------------------------------------------------------------------------


def _frame(seed):
    """Random r_t, unit u (velocity direction) and unit w ⟂ u."""
    rng = np.random.default_rng(seed)
    r_t = rng.uniform(-3, 3, size=3)
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    w = np.cross(u, rng.normal(size=3))
    w /= np.linalg.norm(w)
    return r_t, u, w


def _f(seed, rho, v, phi, k1, k2, gamma):
    """Eq. (11) through elementary_field, at polar coordinates (rho, v, phi)."""
    r_t, u, w = _frame(seed)
    point = r_t + rho * (math.cos(phi) * u + math.sin(phi) * w)
    return float(df.elementary_field(point, r_t, v * u, k1=k1, k2=k2, gamma=gamma))


seeds = st.integers(0, 2**32 - 1)
rhos = _fin(0.1, 10.0)
speeds = _fin(0.0, 5.0)
phis = _fin(-math.pi + 1e-9, math.pi - 1e-9)
ks = _fin(0.1, 2.0)
gammas = _fin(1.0, 3.0)


@CHEAP_SETTINGS
@given(seed=seeds, rho=rhos, v=speeds, phi=phis, k1=ks, k2=ks, gamma=gammas)
def test_elementary_field_eq11_rel_1e_12(seed, rho, v, phi, k1, k2, gamma):
    r_t, u, w = _frame(seed)
    point = r_t + rho * (math.cos(phi) * u + math.sin(phi) * w)
    v_t = v * u
    got = df.elementary_field(point, r_t, v_t, k1=k1, k2=k2, gamma=gamma)
    with mp.workdps(40):
        x = [mpf(float(a)) - mpf(float(b)) for a, b in zip(point, r_t)]
        vm = [mpf(float(c)) for c in v_t]
        ax = mpmath.sqrt(mpmath.fsum(c * c for c in x))
        av = mpmath.sqrt(mpmath.fsum(c * c for c in vm))
        xv = mpmath.fsum(a * b for a, b in zip(x, vm))
        ref = mpf(k1) / ax + (mpf(k2) * (mpf(gamma) * av + xv / ax) / ax**2 if av else 0)
    assert rel_err(got, ref) <= TOL_VALUE


@CHEAP_SETTINGS
@given(seed=seeds, rho=rhos, k1=ks, k2=ks, gamma=gammas, phi1=phis, phi2=phis)
def test_def22_ii_static_field_radial_and_decreasing(seed, rho, k1, k2, gamma, phi1, phi2):
    """(ii) DF(r, r_t, 0) is a static danger field: a function of ρ only, decreasing."""
    vals = []
    for sd, ph in ((seed, phi1), (seed + 1, phi2)):  # two directions, two frames
        r_t, u, w = _frame(sd)
        point = r_t + rho * (math.cos(ph) * u + math.sin(ph) * w)
        got = float(df.elementary_field(point, r_t, np.zeros(3), k1=k1, k2=k2, gamma=gamma))
        with mp.workdps(40):
            x = [mpf(float(a)) - mpf(float(b)) for a, b in zip(point, r_t)]
            r = mpmath.sqrt(mpmath.fsum(c * c for c in x))
            assert rel_err(got, mpf(k1) / r) <= TOL_VALUE  # k1/ρ whatever the direction
        vals.append(got)
    assert _f(seed, rho * (1 + 1e-6), 0.0, phi1, k1, k2, gamma) < vals[0]
    # and its gradient (a point source at rest through the link kernel) is radial, inwards
    r_t, u, w = _frame(seed)
    point = r_t + rho * (math.cos(phi1) * u + math.sin(phi1) * w)
    zero = [np.zeros(3)]
    _, g = df.cumulative_field_gradient(point, [r_t], zero, [r_t], zero, k1=k1, k2=k2, gamma=gamma)
    x = point - r_t
    assert np.linalg.norm(np.cross(g, x)) <= 1e-13 * np.linalg.norm(g) * np.linalg.norm(x)
    assert g @ x < 0


@CHEAP_SETTINGS
@given(seed=seeds, rho=rhos, v=speeds, phi=phis, k1=ks, k2=ks, gamma=gammas)
def test_def22_iii_decreasing_in_rho(seed, rho, v, phi, k1, k2, gamma):
    """(iii) ∂f/∂ρ < 0 for all ρ > 0, v >= 0, φ."""
    f0 = _f(seed, rho, v, phi, k1, k2, gamma)
    assert _f(seed, rho * (1 + 1e-6), v, phi, k1, k2, gamma) < f0
    assert _f(seed, rho * (1 - 1e-6), v, phi, k1, k2, gamma) > f0


@CHEAP_SETTINGS
@given(
    seed=seeds,
    rho=rhos,
    v=speeds,
    phi=_fin(-math.pi / 2 + 1e-3, math.pi / 2 - 1e-3),
    k1=ks,
    k2=ks,
    gamma=gammas,
)
def test_def22_iv_increasing_in_speed(seed, rho, v, phi, k1, k2, gamma):
    """(iv) ∂f/∂v > 0 for |φ| < π/2."""
    dv = 1e-6 * max(v, 1.0)
    assert _f(seed, rho, v + dv, phi, k1, k2, gamma) > _f(seed, rho, v, phi, k1, k2, gamma)


@CHEAP_SETTINGS
@given(
    seed=seeds,
    rho=rhos,
    v=_fin(0.1, 5.0),
    phi=_fin(0.05, math.pi - 0.05),
    sign=st.sampled_from([-1.0, 1.0]),
    k1=ks,
    k2=ks,
    gamma=gammas,
)
def test_def22_v_phi_dfdphi_negative(seed, rho, v, phi, sign, k1, k2, gamma):
    """(v) φ ∂f/∂φ < 0: moving |φ| away from the velocity lowers the field.

    (Strictly it holds for v > 0 and 0 < |φ| < π; at φ = 0, ±π or v = 0 the
    derivative is 0.)"""
    phi = sign * phi
    step = 1e-3 * min(abs(phi), math.pi - abs(phi))
    f0 = _f(seed, rho, v, phi, k1, k2, gamma)
    assert _f(seed, rho, v, phi + math.copysign(step, phi), k1, k2, gamma) < f0
    assert _f(seed, rho, v, phi - math.copysign(step, phi), k1, k2, gamma) > f0


def _point_source_gradient(point, r_t, v_t, k1, k2, gamma):
    """∇ of eq. (11) via the link kernel: a zero-length link with equal end velocities."""
    return df.cumulative_field_gradient(
        point, [r_t], [v_t], [r_t], [v_t], k1=k1, k2=k2, gamma=gamma, weighting="parameter"
    )


@CHEAP_SETTINGS
@given(seed=seeds, rho=rhos, v=speeds, phi=phis, k1=ks, k2=ks, gamma=gammas)
def test_theorem21_gradient_angle_1e_10(seed, rho, v, phi, k1, k2, gamma):
    """Theorem 2.1, eq. (1): cos δ between ∇DF(r, r_t, v_t) and ∇DF(r, r_t, 0) is
    [1 + η⁻² ρ⁻² (∂f/∂φ)²]^(−1/2), with ∂f/∂ρ = −η, ∂f/∂φ from eq. (11); and the
    gradient is ∂f/∂ρ e_ρ + (1/ρ) ∂f/∂φ e_φ."""
    r_t, u, w = _frame(seed)
    point = r_t + rho * (math.cos(phi) * u + math.sin(phi) * w)
    v_t = v * u
    val, g = _point_source_gradient(point, r_t, v_t, k1, k2, gamma)
    val0, g0 = _point_source_gradient(point, r_t, np.zeros(3), k1, k2, gamma)
    with mp.workdps(40):
        x = [mpf(float(a)) - mpf(float(b)) for a, b in zip(point, r_t)]
        vm = [mpf(float(c)) for c in v_t]
        r = mpmath.sqrt(mpmath.fsum(c * c for c in x))
        vv = mpmath.sqrt(mpmath.fsum(c * c for c in vm))
        e_rho = [c / r for c in x]
        if vv > 0:
            cphi = mpmath.fsum(a * b for a, b in zip(x, vm)) / (r * vv)
            sphi = mpmath.sqrt(max(1 - cphi**2, 0))
            v_hat = [c / vv for c in vm]
        else:
            cphi, sphi, v_hat = mpf(1), mpf(0), [mpf(0)] * 3
        K1, K2, G = mpf(k1), mpf(k2), mpf(gamma)
        f_rho = -K1 / r**2 - 2 * K2 * vv * (G + cphi) / r**3
        f_phi = -K2 * vv * sphi / r**2
        eta = -f_rho
        cos_delta = (1 + f_phi**2 / (eta**2 * r**2)) ** mpf(-0.5)
        # (1/ρ) f_φ e_φ with sin φ · e_φ = cos φ e_ρ − v̂ (no division by sin φ)
        grad = [f_rho * e_rho[i] - K2 * vv / r**3 * (cphi * e_rho[i] - v_hat[i]) for i in range(3)]
        f_val = K1 / r + K2 * vv * (G + cphi) / r**2
    assert rel_err(val, f_val) <= TOL_VALUE
    assert vec_rel_err(g, grad) <= TOL_GRAD
    measured = float(g @ g0) / (np.linalg.norm(g) * np.linalg.norm(g0))
    assert abs(measured - float(cos_delta)) <= 1e-10
    assert val0 == pytest.approx(float(K1 / r), rel=1e-12)


# ----------------------------------------------------------------------------
# weighting: eq. (2) (arc length) versus eq. (12) (normalised parameter)
# ----------------------------------------------------------------------------


def _weighting_instance(seed):
    rng = np.random.default_rng([4242, seed])
    while True:
        ra = rng.uniform(-1, 1, size=3)
        rb = ra + rng.normal(size=3)
        p = rng.uniform(-2, 2, size=3)
        if _moderate(p, ra, rb):
            break
    va, vb = rng.normal(size=3), rng.normal(size=3)
    kw = dict(k1=rng.uniform(0.1, 2.0), k2=rng.uniform(0.0, 2.0), gamma=rng.uniform(1.0, 3.0))
    cuts = np.sort(rng.uniform(0.1, 0.9, size=2))
    return p, ra, va, rb, vb, kw, cuts


def _pieces(ra, va, rb, vb, ts):
    """Collinear pieces of a link at parameters ts, with interpolated velocities."""
    knots = [0.0, *ts, 1.0]
    r = [ra if t == 0 else rb if t == 1 else ra + t * (rb - ra) for t in knots]
    v = [va if t == 0 else vb if t == 1 else va + t * (vb - va) for t in knots]
    return [
        (r[i], v[i], r[i + 1], v[i + 1], knots[i + 1] - knots[i]) for i in range(len(knots) - 1)
    ]


def _grad1(p, ra, va, rb, vb, **kw):
    return df.cumulative_field_gradient(p, [ra], [va], [rb], [vb], **kw)


@pytest.mark.parametrize("npieces", [2, 3])
@pytest.mark.parametrize("seed", range(6))
def test_length_weighting_split_invariant_1e_12(seed, npieces):
    """weighting="length": the field of a link is the sum over its collinear pieces."""
    p, ra, va, rb, vb, kw, cuts = _weighting_instance(seed)
    ts = cuts if npieces == 3 else cuts[:1]
    pieces = _pieces(ra, va, rb, vb, ts)
    whole, gwhole = _grad1(p, ra, va, rb, vb, weighting="length", **kw)
    arrs = [np.array([pc[i] for pc in pieces]) for i in range(4)]
    split, gsplit = df.cumulative_field_gradient(p, *arrs, weighting="length", **kw)
    assert abs(split - whole) <= TOL_VALUE * whole
    assert np.linalg.norm(gsplit - gwhole) <= TOL_GRAD * np.linalg.norm(gwhole)


@pytest.mark.parametrize("npieces", [2, 3])
@pytest.mark.parametrize("seed", range(6))
def test_parameter_weighting_split_relation_1e_12(seed, npieces):
    """weighting="parameter" (eq. 12) is eq. (2) divided by the link length, so a
    piece covering the parameter fraction τ_i of its link satisfies
    Σ τ_i · CDF_par(piece_i) = CDF_par(link); for halves
    CDF_par(h1) + CDF_par(h2) = 2 CDF_par(link)."""
    p, ra, va, rb, vb, kw, cuts = _weighting_instance(seed)
    ts = cuts if npieces == 3 else cuts[:1]
    whole, gwhole = _grad1(p, ra, va, rb, vb, weighting="parameter", **kw)
    total, gtotal = 0.0, np.zeros(3)
    for r0, v0, r1, v1, tau in _pieces(ra, va, rb, vb, ts):
        val, g = _grad1(p, r0, v0, r1, v1, weighting="parameter", **kw)
        total += tau * val
        gtotal += tau * g
    assert abs(total - whole) <= TOL_VALUE * whole
    assert np.linalg.norm(gtotal - gwhole) <= TOL_GRAD * np.linalg.norm(gwhole)


@pytest.mark.parametrize("seed", range(6))
def test_parameter_weighting_halves_double_1e_12(seed):
    p, ra, va, rb, vb, kw, _ = _weighting_instance(seed)
    whole = df.cumulative_field(p, [ra], [va], [rb], [vb], weighting="parameter", **kw)
    (r0, v0, r1, v1, _), (s0, w0, s1, w1, _) = _pieces(ra, va, rb, vb, [0.5])
    halves = df.cumulative_field(
        p, [r0, s0], [v0, w0], [r1, s1], [v1, w1], weighting="parameter", **kw
    )
    assert abs(halves - 2 * whole) <= TOL_VALUE * 2 * whole


@pytest.mark.parametrize("seed", range(6))
def test_length_equals_parameter_times_length_1e_12(seed):
    """Per link, weighting="length" = |r_b − r_a| × weighting="parameter" (value and gradient)."""
    p, ra, va, rb, vb, kw, _ = _weighting_instance(seed)
    L = float(np.linalg.norm(rb - ra))
    vp, gp = _grad1(p, ra, va, rb, vb, weighting="parameter", **kw)
    vl, gl = _grad1(p, ra, va, rb, vb, weighting="length", **kw)
    assert abs(vl - L * vp) <= TOL_VALUE * vl
    assert np.linalg.norm(gl - L * gp) <= TOL_GRAD * np.linalg.norm(gl)


def test_zero_length_link_point_source_and_length_weighting():
    """A zero-length link is a point source under eq. (12) and contributes 0 under eq. (2)."""
    r_t = np.array([0.3, -0.2, 0.5])
    v_t = np.array([0.4, 1.1, -0.7])
    pts = np.array([[1.0, 0.5, -0.25], [-0.5, 0.75, 2.0], [0.3, -0.2, 1.5]])
    par = df.cumulative_field(pts, [r_t], [v_t], [r_t], [v_t], k1=0.7, k2=1.3, gamma=1.5)
    elem = df.elementary_field(pts, r_t, v_t, k1=0.7, k2=1.3, gamma=1.5)
    np.testing.assert_allclose(par, elem, rtol=1e-12, atol=0)
    ln, lg = df.cumulative_field_gradient(
        pts, [r_t], [v_t], [r_t], [v_t], k1=0.7, k2=1.3, gamma=1.5, weighting="length"
    )
    assert np.all(ln == 0) and np.all(lg == 0)
