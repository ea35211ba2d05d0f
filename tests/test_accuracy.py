"""Accuracy of the closed-form kernel against the multiprecision reference.

Every regime a robot meets is swept (families below) for ``link_integrals`` and
for the field, its gradient and the danger vector through
``cumulative_field_gradient`` / ``danger_vector``. Bounds (in the test names):

- I1, I2 and the field: relative error <= 1e-12;
- I3: error <= 1e-12 relative to max(|I3|, I2);
- gradient and danger vector: error <= 1e-10 relative to their norm.

The first section checks the reference itself against closed forms derived
independently (not from the kernel's derivation) and against itself at higher
precision.
"""

from __future__ import annotations

import mpmath
import numpy as np
import pytest
from mpmath import mp, mpf
from reference import (
    field_reference,
    link_reference,
    rel_err,
    vec_rel_err,
)

import dangerfield as df

TOL_VALUE = 1e-12
TOL_GRAD = 1e-10


# ----------------------------------------------------------------------------
# random instances
# ----------------------------------------------------------------------------


def _unit(rng):
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _perp_unit(rng, e):
    n = np.cross(e, _unit(rng))
    return n / np.linalg.norm(n)


def _seg_distance(p, ra, rb):
    e = rb - ra
    L2 = float(e @ e)
    t = 0.0 if L2 == 0 else min(max(float((p - ra) @ e) / L2, 0.0), 1.0)
    return float(np.linalg.norm(p - ra - t * e))


def _length(rng):
    return 10 ** rng.uniform(np.log10(0.2), np.log10(3.0))


def geo_general(rng, p):
    while True:
        L = _length(rng)
        ra = p + rng.normal(size=3) * rng.uniform(0.3, 2.0)
        rb = ra + L * _unit(rng)
        if _seg_distance(p, ra, rb) > 0.05 * L:
            return ra, rb


def geo_near_interior(rng, p):
    """Point at perpendicular distance 1e-2 … 1e-9 link lengths from the interior."""
    L = _length(rng)
    e = _unit(rng)
    n = _perp_unit(rng, e)
    h = L * 10 ** -rng.uniform(2, 9)
    t = rng.uniform(0.05, 0.95)
    ra = p - h * n - t * L * e
    rb = ra + L * e
    return ra, rb


def _geo_on_line(rng, p, dist):
    """Point on (or within 1e-12 link lengths of) the line through the link, `dist` past an end."""
    L = _length(rng)
    exact = rng.random() < 0.5
    if exact:  # axis-aligned: exactly collinear in floating point
        e = np.zeros(3)
        e[rng.integers(3)] = rng.choice([-1.0, 1.0])
        off = np.zeros(3)
    else:
        e = _unit(rng)
        off = _perp_unit(rng, e) * L * 1e-12 * rng.uniform(0.1, 1.0)
    D = dist * L
    if rng.random() < 0.5:  # past end b
        rb = p - D * e - off
        ra = rb - L * e
    else:  # before end a
        ra = p + D * e - off
        rb = ra + L * e
    return ra, rb


def geo_line_near_end(rng, p):
    return _geo_on_line(rng, p, 10 ** -rng.uniform(1, 3))


def geo_line_far_end(rng, p):
    return _geo_on_line(rng, p, 10 ** rng.uniform(1, 3))


def geo_far_field(rng, p):
    L = _length(rng)
    ra = p + L * 10 ** rng.uniform(1, 6) * _unit(rng)
    rb = ra + L * _unit(rng)
    return ra, rb


GEOMETRIES = {
    "general": geo_general,
    "near_interior": geo_near_interior,
    "line_near_end": geo_line_near_end,
    "line_far_end": geo_line_far_end,
    "far_field": geo_far_field,
}
GEO_CYCLE = list(GEOMETRIES)
FIELD_GEO_CYCLE = ["near_interior", "line_near_end", "general"]


def _vel(rng, speed=1.0):
    s = speed * rng.uniform(0.5, 2.0)
    return s * rng.normal(size=3)


def motion_general(rng, ra, rb, speed=1.0):
    return _vel(rng, speed), _vel(rng, speed)


def motion_rest(rng, ra, rb):
    return np.zeros(3), np.zeros(3)


def motion_translation(rng, ra, rb):
    v = _vel(rng)
    return v, v.copy()


def motion_parallel_unequal(rng, ra, rb):
    v = _vel(rng)
    lam = rng.choice([-1.7, -0.5, -0.1, 0.3, 2.5, 7.0]) * rng.uniform(0.9, 1.1)
    return (v, lam * v) if rng.random() < 0.5 else (lam * v, v)


def motion_one_end_rest(rng, ra, rb):
    v = _vel(rng)
    return (np.zeros(3), v) if rng.random() < 0.5 else (v, np.zeros(3))


def motion_rotating(rng, ra, rb):
    """v(t) = ω × (r_s(t) − c), c on the link: |v| vanishes inside the link."""
    tc = rng.uniform(0.1, 0.9)
    c = ra + tc * (rb - ra)
    omega = _unit(rng) * rng.uniform(0.5, 3.0)
    return np.cross(omega, ra - c), np.cross(omega, rb - c)


def motion_slow(rng, ra, rb):
    return motion_general(rng, ra, rb, speed=1e-9)


def motion_fast(rng, ra, rb):
    return motion_general(rng, ra, rb, speed=1e4)


def link_rotating_near_axis(rng, p, index):
    """A link rotating about an axis that crosses it; the point is near that axis."""
    L = _length(rng)
    e = _unit(rng)
    tc = rng.uniform(0.1, 0.9)
    w_hat = _unit(rng)
    omega = w_hat * rng.uniform(0.5, 3.0)
    s = rng.choice([-1.0, 1.0]) * L * 10 ** rng.uniform(-6, 0.3)
    delta = _perp_unit(rng, w_hat) * L * 10 ** -rng.uniform(3, 9)
    c = p - s * w_hat - delta
    ra = c - tc * L * e
    rb = ra + L * e
    return ra, np.cross(omega, ra - c), rb, np.cross(omega, rb - c)


def link_zero_length(rng, p, index):
    """r_a == r_b, with equal, different, reversing or half-resting end velocities."""
    ra = p + _unit(rng) * 10 ** rng.uniform(-3, 1)
    rb = ra.copy()
    va = _vel(rng)
    kind = index % 5
    if kind == 0:
        vb = _vel(rng)
    elif kind == 1:
        vb = va.copy()
    elif kind == 2:
        vb = -va
    elif kind == 3:
        va = np.zeros(3)
        vb = _vel(rng)
    else:
        vb = -0.5 * va
    return ra, va, rb, vb


def _geo_family(geo):
    def make(rng, p, index):
        ra, rb = GEOMETRIES[geo](rng, p)
        va, vb = motion_general(rng, ra, rb)
        return ra, va, rb, vb

    return make


def _motion_family(motion, cycle):
    def make(rng, p, index):
        ra, rb = GEOMETRIES[cycle[index % len(cycle)]](rng, p)
        va, vb = motion(rng, ra, rb)
        return ra, va, rb, vb

    return make


MOTIONS = {
    "rest": motion_rest,
    "translation": motion_translation,
    "parallel_unequal": motion_parallel_unequal,
    "one_end_rest": motion_one_end_rest,
    "rotating_general": motion_rotating,
    "slow_1e-9": motion_slow,
    "fast_1e4": motion_fast,
}
FAMILIES = {name: _geo_family(name) for name in GEOMETRIES}
FAMILIES.update({name: _motion_family(m, GEO_CYCLE) for name, m in MOTIONS.items()})
FAMILIES["rotating_near_axis"] = link_rotating_near_axis
FAMILIES["zero_length"] = link_zero_length
FAMILY_SEEDS = {name: 1000 + i for i, name in enumerate(FAMILIES)}

N_LINK = 5  # link_integrals instances per family
N_FIELD = 2  # field instances per family
LINKS_PER_FIELD = 3


def link_instance(family, index):
    rng = np.random.default_rng([FAMILY_SEEDS[family], 0, index])
    p = rng.uniform(-2, 2, size=3)
    ra, va, rb, vb = FAMILIES[family](rng, p, index)
    return p, ra, va, rb, vb


def field_instance(family, index):
    """One point, LINKS_PER_FIELD links of the same family around it, random k1, k2, gamma."""
    rng = np.random.default_rng([FAMILY_SEEDS[family], 1, index])
    p = rng.uniform(-2, 2, size=3)
    links = []
    for j in range(LINKS_PER_FIELD):
        if family in MOTIONS:  # one near-singular geometry per instance
            geo = FIELD_GEO_CYCLE[index % len(FIELD_GEO_CYCLE)]
            ra, rb = GEOMETRIES[geo](rng, p)
            va, vb = MOTIONS[family](rng, ra, rb)
            links.append((ra, va, rb, vb))
        elif family == "zero_length" and j == LINKS_PER_FIELD - 1:
            # one finite link, so that the length-weighted field is not identically 0
            ra, rb = geo_general(rng, p)
            va, vb = motion_general(rng, ra, rb)
            links.append((ra, va, rb, vb))
        else:
            links.append(FAMILIES[family](rng, p, index * LINKS_PER_FIELD + j))
    r_a, v_a, r_b, v_b = (np.array([lk[i] for lk in links]) for i in range(4))
    k1 = rng.uniform(0.0, 2.0)
    k2 = rng.uniform(0.0, 2.0)
    gamma = rng.uniform(1.0, 3.0)
    return p, r_a, v_a, r_b, v_b, dict(k1=k1, k2=k2, gamma=gamma)


def _fmt(*arrays):
    return "; ".join(repr(np.asarray(a, dtype=float).tolist()) for a in arrays)


# ----------------------------------------------------------------------------
# the reference against closed forms and against itself
# ----------------------------------------------------------------------------

CF_DPS = 150  # the closed forms cancel like 1/h^4 off the line


def _mpv(a):
    return [mpf(float(c)) for c in a]


def _closed_form_translation(p, ra, rb, V):
    """Link translating with constant V (V = 0: at rest): I1, I2, I3 and gradients.

    x(t) = hn − u ê with u = L(t − t0), hn ⟂ ê, q = h² + u², dt = du/L; the
    u-integrals of u^j q^(−k/2) are elementary (antiderivatives below).
    """
    with mp.workdps(CF_DPS):
        p, ra, rb, V = _mpv(p), _mpv(ra), _mpv(rb), _mpv(V)
        d = [p[i] - ra[i] for i in range(3)]
        E = [rb[i] - ra[i] for i in range(3)]
        L = mpmath.sqrt(mpmath.fsum(e * e for e in E))
        eh = [e / L for e in E]
        t0 = mpmath.fsum(d[i] * E[i] for i in range(3)) / L**2
        hn = [d[i] - t0 * E[i] for i in range(3)]
        h = mpmath.sqrt(mpmath.fsum(c * c for c in hn))
        u0, u1 = -L * t0, L * (1 - t0)

        def q(u):
            return h * h + u * u

        anti = {
            (1, 0): lambda u: mpmath.asinh(u / h),
            (2, 0): lambda u: mpmath.atan(u / h) / h,
            (3, 0): lambda u: u / (h * h * mpmath.sqrt(q(u))),
            (3, 1): lambda u: -1 / mpmath.sqrt(q(u)),
            (4, 0): lambda u: u / (2 * h * h * q(u)) + mpmath.atan(u / h) / (2 * h**3),
            (4, 1): lambda u: -1 / (2 * q(u)),
            (5, 0): lambda u: u * (2 * u * u + 3 * h * h) / (3 * h**4 * q(u) ** mpf(1.5)),
            (5, 1): lambda u: -1 / (3 * q(u) ** mpf(1.5)),
            (5, 2): lambda u: u**3 / (3 * h * h * q(u) ** mpf(1.5)),
        }

        def M(k, j):
            return (anti[(k, j)](u1) - anti[(k, j)](u0)) / L

        aV = mpmath.sqrt(mpmath.fsum(c * c for c in V))
        hV = mpmath.fsum(hn[i] * V[i] for i in range(3))
        eV = mpmath.fsum(eh[i] * V[i] for i in range(3))
        I1 = M(1, 0)
        I2 = aV * M(2, 0)
        I3 = hV * M(3, 0) - eV * M(3, 1)
        g1 = [-(hn[i] * M(3, 0) - eh[i] * M(3, 1)) for i in range(3)]
        g2 = [-2 * aV * (hn[i] * M(4, 0) - eh[i] * M(4, 1)) for i in range(3)]
        g3 = [
            V[i] * M(3, 0)
            - 3
            * (hV * hn[i] * M(5, 0) - (hV * eh[i] + eV * hn[i]) * M(5, 1) + eV * eh[i] * M(5, 2))
            for i in range(3)
        ]
        return I1, I2, I3, g1, g2, g3


def _check_against(ref, cf, tol):
    I1, I2, I3, g1, g2, g3 = cf
    with mp.workdps(CF_DPS):
        errs = {
            "I1": abs(ref.I1 - I1) / abs(I1),
            "I2": abs(ref.I2 - I2) / (abs(I2) if I2 != 0 else 1),
            "I3": abs(ref.I3 - I3) / (max(abs(I3), abs(I2)) if max(abs(I3), abs(I2)) else 1),
        }
        for name, r, c in (("gI1", ref.gI1, g1), ("gI2", ref.gI2, g2), ("gI3", ref.gI3, g3)):
            n = mpmath.sqrt(mpmath.fsum(x * x for x in c))
            dn = mpmath.sqrt(mpmath.fsum((a - b) ** 2 for a, b in zip(r, c)))
            errs[name] = dn / n if n != 0 else dn
    bad = {k: float(v) for k, v in errs.items() if v > tol}
    assert not bad, f"reference disagrees with closed form: {bad}"
    assert ref.quad_error < 1e-25


@pytest.mark.parametrize("h", [1e2, 1.0, 1e-3, 1e-6, 1e-9])
def test_reference_rest_bisector_closed_form_1e_25(h):
    """Link at rest, point on the perpendicular bisector at distance h·L:
    I1 = (2/L)·asinh(L/(2h)), ∇I1 = −n̂ / (h·sqrt(h² + L²/4)), I2 = I3 = 0."""
    L = 2.0  # exact midpoint
    ra, rb = np.array([0.5, -1.0, 0.25]), np.array([2.5, -1.0, 0.25])
    hh = h * L
    p = np.array([1.5, -1.0 + 0.6 * hh, 0.25 + 0.8 * hh])
    ref = link_reference(p, ra, np.zeros(3), rb, np.zeros(3))
    with mp.workdps(CF_DPS):
        pm = _mpv(p)
        hx = [pm[i] - mpf(float(c)) for i, c in enumerate([1.5, -1.0, 0.25])]
        hm = mpmath.sqrt(mpmath.fsum(c * c for c in hx))  # the exact float distance
        Lm = mpf(L)
        I1 = 2 / Lm * mpmath.asinh(Lm / (2 * hm))
        g = [-c / hm / (hm * mpmath.sqrt(hm**2 + Lm**2 / 4)) for c in hx]
        assert abs(ref.I1 - I1) / I1 < 1e-25
        assert (
            mpmath.sqrt(mpmath.fsum((a - b) ** 2 for a, b in zip(ref.gI1, g)))
            / mpmath.sqrt(mpmath.fsum(b * b for b in g))
            < 1e-25
        )
    assert ref.I2 == 0 and ref.I3 == 0
    assert all(c == 0 for c in ref.gI2 + ref.gI3)


CLOSED_FORM_CASES = {
    "rest_general": ("general", False, False),
    "rest_near_interior": ("near_interior", False, False),
    "rest_line_far_end_offaxis": ("line_far_end", False, False),
    "translation_general": ("general", True, False),
    "translation_near_interior": ("near_interior", True, False),
    "translation_perp_near_interior": ("near_interior", True, True),
    "translation_far_field": ("far_field", True, False),
    "translation_perp_general": ("general", True, True),
}


@pytest.mark.parametrize("case", list(CLOSED_FORM_CASES))
@pytest.mark.parametrize("seed", [0, 1])
def test_reference_translation_closed_form_1e_25(case, seed):
    geo, moving, perp = CLOSED_FORM_CASES[case]
    rng = np.random.default_rng([77, seed, list(CLOSED_FORM_CASES).index(case)])
    p = rng.uniform(-2, 2, size=3)
    while True:
        ra, rb = GEOMETRIES[geo](rng, p)
        h = np.linalg.norm(np.cross(p - ra, rb - ra)) / np.linalg.norm(rb - ra)
        if h > 0:  # the closed form needs h > 0
            break
    V = _vel(rng) if moving else np.zeros(3)
    if perp:
        e = (rb - ra) / np.linalg.norm(rb - ra)
        V = np.cross(e, _unit(rng)) * 1.5  # (numerically) perpendicular to the link
    ref = link_reference(p, ra, V, rb, V)
    _check_against(ref, _closed_form_translation(p, ra, rb, V), 1e-25)


@pytest.mark.parametrize("kind", ["equal", "reversing", "one_end_rest", "parallel_minus_half"])
def test_reference_zero_length_closed_form_1e_25(kind):
    """r_a == r_b: x is constant, I2 = ∫|v|/|x|², I3 = x·(v_a+v_b)/(2|x|³)."""
    x = np.array([0.3, -0.7, 1.1])
    r = np.array([1.25, -0.5, 2.0])
    va = np.array([0.75, 1.5, -0.25])
    vb = {"equal": va, "reversing": -va, "one_end_rest": va, "parallel_minus_half": -0.5 * va}[kind]
    if kind == "one_end_rest":
        va = np.zeros(3)
    # ∫₀¹ |v| dt over |v_a|-units: |1 − a t| with v_b = (1 − a) v_a
    p = r + x
    ref = link_reference(p, r, va, r, vb)
    with mp.workdps(CF_DPS):
        xm = [mpf(float(pi)) - mpf(float(ri)) for pi, ri in zip(p, r)]
        ax = mpmath.sqrt(mpmath.fsum(c * c for c in xm))
        vam, vbm = _mpv(va), _mpv(vb)
        nva = mpmath.sqrt(mpmath.fsum(c * c for c in vam))
        nvb = mpmath.sqrt(mpmath.fsum(c * c for c in vbm))
        int_v = {
            "equal": nva,
            "reversing": nva / 2,
            "one_end_rest": nvb / 2,
            "parallel_minus_half": nva * mpf(5) / 12,  # (1 + λ²)/(2(1 − λ)), λ = −1/2
        }[kind]
        vmean = [(a + b) / 2 for a, b in zip(vam, vbm)]
        xv = mpmath.fsum(a * b for a, b in zip(xm, vmean))
        I1 = 1 / ax
        I2 = int_v / ax**2
        I3 = xv / ax**3
        g1 = [-c / ax**3 for c in xm]
        g2 = [-2 * int_v * c / ax**4 for c in xm]
        g3 = [vmean[i] / ax**3 - 3 * xv * xm[i] / ax**5 for i in range(3)]
    _check_against(ref, (I1, I2, I3, g1, g2, g3), 1e-25)


@pytest.mark.parametrize("side", ["past_b", "before_a"])
@pytest.mark.parametrize("dist", [1e-3, 0.1, 20.0, 1000.0])
def test_reference_on_axis_closed_form_1e_25(side, dist):
    """Link on the x axis from 0 to L, point (P, 0, 0) on the axis outside it,
    translation V: with ∫dt/(P − tL)² = 1/(P(P − L)), I1 = |ln(P/(P − L))|/L,
    I2 = |V|/(P(P − L)), I3 = V_x·sign(P)/(P(P − L)); the gradients need
    J3 = ∫dt/|P − tL|³ = sign(P)·(1/(P − L)² − 1/P²)/(2L)."""
    L = 1.5
    P = L + dist if side == "past_b" else -dist
    p = np.array([P, 0.0, 0.0])
    V = np.array([-0.8, 0.6, 0.0])
    ref = link_reference(p, np.zeros(3), V, np.array([L, 0.0, 0.0]), V)
    with mp.workdps(CF_DPS):
        Pm, Lm = mpf(float(P)), mpf(L)
        sg = 1 if Pm > 0 else -1
        den = Pm * (Pm - Lm)  # ∫ dt/(P − tL)²
        I1 = abs(mpmath.log(Pm / (Pm - Lm))) / Lm
        aV = mpmath.sqrt(mpf(-0.8) ** 2 + mpf(0.6) ** 2)
        I2 = aV / den
        I3 = mpf(-0.8) * sg / den
        g1 = [-sg / den, mpf(0), mpf(0)]
        # ∫|v| x/|x|⁴ = |V| sg ∫ dt/|P − tL|³ ê_x = |V| sg J3 ê_x
        J3 = sg * (1 / (Pm - Lm) ** 2 - 1 / Pm**2) / (2 * Lm)
        g2 = [-2 * aV * sg * J3, mpf(0), mpf(0)]
        # ∇I3 = ∫ v/|x|³ − 3(x·v)x/|x|⁵: x-component Vx(1 − 3)J3, y-component Vy·J3
        g3 = [mpf(-0.8) * (-2) * J3, mpf(0.6) * J3, mpf(0)]
    _check_against(ref, (I1, I2, I3, g1, g2, g3), 1e-25)


DPS_CASES = [
    ("near_interior", 0),
    ("near_interior", 3),
    ("rotating_near_axis", 0),
    ("rotating_near_axis", 2),
    ("line_near_end", 1),
    ("far_field", 2),
    ("zero_length", 4),
    ("fast_1e4", 1),
    ("parallel_unequal", 1),
]


@pytest.mark.parametrize("family,index", DPS_CASES, ids=[f"{f}-{i}" for f, i in DPS_CASES])
def test_reference_dps_independent_1e_20(family, index):
    """Raising the working precision from 34 to 50 digits changes nothing at 1e-20."""
    p, ra, va, rb, vb = link_instance(family, index)
    a = link_reference(p, ra, va, rb, vb)
    b = link_reference(p, ra, va, rb, vb, dps=50)
    with mp.workdps(50):
        s23 = max(b.I2, abs(b.I3))
        assert abs(a.I1 - b.I1) <= 1e-20 * b.I1
        assert abs(a.I2 - b.I2) <= 1e-20 * s23
        assert abs(a.I3 - b.I3) <= 1e-20 * s23
        for ga, gb in ((a.gI1, b.gI1), (a.gI2, b.gI2), (a.gI3, b.gI3)):
            n = mpmath.sqrt(mpmath.fsum(c * c for c in gb))
            d = mpmath.sqrt(mpmath.fsum((x - y) ** 2 for x, y in zip(ga, gb)))
            assert d <= 1e-20 * n
    assert a.quad_error < 1e-25 and b.quad_error < 1e-40


# ----------------------------------------------------------------------------
# the kernel against the reference
# ----------------------------------------------------------------------------

LINK_CASES = [(f, i) for f in FAMILIES for i in range(N_LINK)]
LINK_IDS = [f"{f}-{i}" for f, i in LINK_CASES]


@pytest.mark.parametrize("family,index", LINK_CASES, ids=LINK_IDS)
def test_link_integrals_rel_1e_12(family, index):
    p, ra, va, rb, vb = link_instance(family, index)
    I1, I2, I3 = df.link_integrals(p, ra, va, rb, vb)
    ref = link_reference(p, ra, va, rb, vb)
    e1 = rel_err(I1, ref.I1)
    e2 = rel_err(I2, ref.I2)
    e3 = rel_err(I3, ref.I3, max(abs(ref.I3), ref.I2))
    assert max(e1, e2, e3) <= TOL_VALUE, (
        f"rel err I1={e1:.2e} I2={e2:.2e} I3={e3:.2e} | got {(I1, I2, I3)} ref "
        f"{tuple(mpmath.nstr(x, 17) for x in (ref.I1, ref.I2, ref.I3))} | "
        f"point, r_a, v_a, r_b, v_b = {_fmt(p, ra, va, rb, vb)}"
    )


@pytest.mark.parametrize("h_rel", [1e-12, 1e-14, 1e-16, 3e-17])
@pytest.mark.parametrize("motion", ["general", "speed_vanishing_inside"])
@pytest.mark.parametrize("seed", range(2))
def test_link_integrals_next_to_interior_down_to_3e_17_rel_1e_12(seed, motion, h_rel):
    """Far closer than the near_interior family: I2's single arctangent must
    not pick up a spurious 2π/h as h → 0 over the interior (the winding rule of
    docs/derivation.md §5), nor I1, I3 lose digits."""
    rng = np.random.default_rng([77, seed, motion == "general"])
    ra = rng.normal(size=3)
    e = rng.normal(size=3)
    rb = ra + e
    if motion == "general":
        va, vb = rng.normal(size=3), rng.normal(size=3)
    else:  # turning about an axis through a point of the link
        w, c = rng.normal(size=3), ra + rng.uniform(0.2, 0.8) * e
        va, vb = np.cross(w, ra - c), np.cross(w, rb - c)
    L = np.linalg.norm(e)
    n = np.cross(e, rng.normal(size=3))
    p = ra + rng.uniform(0.05, 0.95) * e + h_rel * L * n / np.linalg.norm(n)
    I1, I2, I3 = df.link_integrals(p, ra, va, rb, vb)
    ref = link_reference(p, ra, va, rb, vb)
    e1, e2 = rel_err(I1, ref.I1), rel_err(I2, ref.I2)
    e3 = rel_err(I3, ref.I3, max(abs(ref.I3), ref.I2))
    assert max(e1, e2, e3) <= TOL_VALUE, (
        f"rel err I1={e1:.2e} I2={e2:.2e} I3={e3:.2e} | "
        f"point, r_a, v_a, r_b, v_b = {_fmt(p, ra, va, rb, vb)}"
    )


# |v_m|/|w| across the speed moments' regimes (docs/derivation.md §6): the
# Taylor series (≥ 2), the moment recurrence below it, and the boundaries.
SPEED_RATIOS = [0.0, 0.05, 0.3, 0.59, 0.61, 1.0, 1.5, 1.99, 2.0, 2.01, 3.0, 10.0, 1e3]


@pytest.mark.parametrize("dist", [8.001, 9.0, 30.0, 1e4])
@pytest.mark.parametrize("ratio", SPEED_RATIOS)
def test_far_field_series_across_speed_regimes_rel_1e_12_and_1e_10(ratio, dist):
    """Just past the far-field threshold (8 L from the midpoint, where the
    series converges slowest) and beyond, with the link's mean velocity v_m
    and velocity difference w in every ratio, parallel (speed vanishing on
    the line) or not: I1, I2, I3 to 1e-12 and the field's gradient to 1e-10."""
    rng = np.random.default_rng([91, int(ratio * 1000), int(dist)])
    L = _length(rng)
    e = _unit(rng)
    mid = rng.normal(size=3)
    ra, rb = mid - 0.5 * L * e, mid + 0.5 * L * e
    w = _unit(rng) * rng.uniform(0.5, 2.0)
    parallel = rng.random() < 0.3
    vm = (w / np.linalg.norm(w) if parallel else _unit(rng)) * ratio * np.linalg.norm(w)
    va, vb = vm - 0.5 * w, vm + 0.5 * w
    p = mid + dist * L * _unit(rng)
    I1, I2, I3 = df.link_integrals(p, ra, va, rb, vb)
    ref = link_reference(p, ra, va, rb, vb)
    e1, e2 = rel_err(I1, ref.I1), rel_err(I2, ref.I2)
    e3 = rel_err(I3, ref.I3, max(abs(ref.I3), ref.I2))
    _, grad = df.cumulative_field_gradient(p, [ra], [va], [rb], [vb])
    _, rg = field_reference(p, [ra], [va], [rb], [vb])
    eg = vec_rel_err(grad, rg)
    assert max(e1, e2, e3) <= TOL_VALUE and eg <= TOL_GRAD, (
        f"rel err I1={e1:.2e} I2={e2:.2e} I3={e3:.2e} gradient={eg:.2e} | "
        f"point, r_a, v_a, r_b, v_b = {_fmt(p, ra, va, rb, vb)}"
    )


def _centred_link(rng, ratio):
    """A link about its midpoint whose mean velocity v_m is `ratio` times its
    velocity difference w in size: (L, midpoint, r_a, v_a, r_b, v_b)."""
    L = _length(rng)
    e = _unit(rng)
    mid = rng.normal(size=3)
    ra, rb = mid - 0.5 * L * e, mid + 0.5 * L * e
    w = _unit(rng) * rng.uniform(0.5, 2.0)
    vm = _unit(rng) * ratio * np.linalg.norm(w)
    return L, mid, ra, vm - 0.5 * w, rb, vm + 0.5 * w


@pytest.mark.parametrize("dist", [8.5, 12.0, 15.9])
@pytest.mark.parametrize("ratio", SPEED_RATIOS)
def test_far_field_series_achieves_1e_14(ratio, dist):
    """The series' own bound, far below the suite's 1e-12: with the switch
    moved from 8 to 16 link lengths, the closed form errs by up to 7.4e-13 at
    12 L (issue 16's mutation test), which this fails and 1e-12 did not."""
    rng = np.random.default_rng([92, int(ratio * 1000), int(dist * 10)])
    L, mid, ra, va, rb, vb = _centred_link(rng, ratio)
    p = mid + dist * L * _unit(rng)
    I1, I2, I3 = df.link_integrals(p, ra, va, rb, vb)
    ref = link_reference(p, ra, va, rb, vb)
    s23 = max(abs(ref.I3), ref.I2)
    errs = rel_err(I1, ref.I1), rel_err(I2, ref.I2, s23), rel_err(I3, ref.I3, s23)
    assert max(errs) <= 1e-14, f"rel errs {errs} | {_fmt(p, ra, va, rb, vb)}"


def _vanishing_speed_instance(index):
    """A link turning about an axis through its point c (the link's speed
    vanishes there), the field point 1e-5 to 1e-9 link lengths from c, so
    that the foot velocity is the small difference of large numbers; every
    third link about 200 m from the origin, where that difference is
    smaller still against the coordinates."""
    rng = np.random.default_rng([93, index])
    L = _length(rng)
    e = _unit(rng)
    far = 200.0 * _unit(rng) if index % 3 == 0 else np.zeros(3)
    c = far + rng.normal(size=3)
    ra = c - rng.uniform(0.1, 0.9) * L * e
    rb = ra + L * e
    omega = _unit(rng) * rng.uniform(0.5, 3.0)
    va, vb = np.cross(omega, ra - c), np.cross(omega, rb - c)
    p = c + L * 10 ** -rng.uniform(5, 9) * _unit(rng)
    return p, ra, va, rb, vb


# What the kernel achieves there, with a margin: over the sweep (2026-12-21)
# I2 and I3 err by at most 1.1e-13 and the gradient by 3.6e-12 (next to c and
# 200 m out). With the double-double recomputation of the foot velocity
# skipped (issue 16's mutation test) they err by up to 7e-9 and 2e-7, and 49
# of the 50 cases fail.
TOL_VANISHING = 5e-13
TOL_VANISHING_GRAD = 1e-11


@pytest.mark.parametrize("index", range(50))
def test_dense_sweep_next_to_a_vanishing_speed(index):
    p, ra, va, rb, vb = _vanishing_speed_instance(index)
    I1, I2, I3 = df.link_integrals(p, ra, va, rb, vb)
    ref = link_reference(p, ra, va, rb, vb)
    s23 = max(abs(ref.I3), ref.I2)
    errs = rel_err(I1, ref.I1), rel_err(I2, ref.I2, s23), rel_err(I3, ref.I3, s23)
    kw = dict(k1=0.0, k2=1.0, gamma=1.0)
    pts = np.repeat(p[None, :], 5, axis=0)
    _, grads = df.cumulative_field_gradient(pts, [ra], [va], [rb], [vb], **kw)
    _, rg = field_reference(p, [ra], [va], [rb], [vb], **kw)
    eg = max(vec_rel_err(g, rg) for g in grads)
    assert max(errs) <= TOL_VANISHING and eg <= TOL_VANISHING_GRAD, (
        f"rel errs I1, I2, I3 {errs}, gradient of I2 + I3 {eg:.2e} | "
        f"point, r_a, v_a, r_b, v_b = {_fmt(p, ra, va, rb, vb)}"
    )


# The far-field switch (rust/src/kernel.rs FAR_RATIO), in link lengths from the
# link's midpoint. Just inside it the closed form errs by up to 3.8e-13 in I2
# and I3 and 5.5e-13 in the gradient (over these 26 links, 2026-12-21; its
# error grows as the point recedes, which is why the series takes over), just
# outside it the series by 6e-16 and 1.1e-15. The switch
# stays at 8 L: at 4 L the jump would be 1.1e-13, but the single call and the
# gradient batch ran 1.5x slower (docs/derivation.md §6).
FAR_RATIO = 8.0
TOL_INSIDE = 1e-12
TOL_OUTSIDE = 1e-14


@pytest.mark.parametrize("seed", range(2))
@pytest.mark.parametrize("ratio", SPEED_RATIOS)
def test_far_field_switch_is_continuous(ratio, seed):
    """Two points on either side of the switch, 1e-9 apart relative to their
    distance, the closed form on one and the series on the other: each side
    as accurate as its regime achieves, and the jump across the switch, less
    the reference's, no larger than the closed form's own error."""
    rng = np.random.default_rng([94, int(ratio * 1000), seed])
    L, _, ra, va, rb, vb = _centred_link(rng, ratio)
    u = _unit(rng)
    kw = dict(k1=0.0, k2=1.0, gamma=1.5)
    sides = []
    for f in (1 - 1e-9, 1 + 1e-9):
        p = 0.5 * (ra + rb) + FAR_RATIO * f * L * u
        I = df.link_integrals(p, ra, va, rb, vb)
        ref = link_reference(p, ra, va, rb, vb)
        _, g = df.cumulative_field_gradient(p, [ra], [va], [rb], [vb], **kw)
        _, rg = field_reference(p, [ra], [va], [rb], [vb], **kw)
        sides.append((np.array(I[1:]), np.array([ref.I2, ref.I3]), g, np.array(rg)))
    (i_in, r_in, g_in, rg_in), (i_out, r_out, g_out, rg_out) = sides
    scale = max(abs(r_in))
    errs = {
        "I2, I3 inside": max(abs(i_in - r_in)) / scale,
        "gradient inside": vec_rel_err(g_in, rg_in),
        "I2, I3 jump": max(abs((i_out - i_in) - (r_out - r_in))) / scale,
        "gradient jump": vec_rel_err(g_out - g_in, rg_out - rg_in, mpmath.norm(list(rg_in))),
        "I2, I3 outside": max(abs(i_out - r_out)) / scale,
        "gradient outside": vec_rel_err(g_out, rg_out),
    }
    errs = {k: float(x) for k, x in errs.items()}
    bounds = {k: TOL_OUTSIDE if "outside" in k else TOL_INSIDE for k in errs}
    assert all(errs[k] <= bounds[k] for k in errs), (
        f"{ {k: f'{x:.1e} (bound {bounds[k]:.0e})' for k, x in errs.items()} } | "
        f"r_a, v_a, r_b, v_b = {_fmt(ra, va, rb, vb)}"
    )


SINGLE_COMBOS = {"I1only": (1.0, 0.0, 1.0), "mixed": None}


def _single_params(family, index, combo):
    if SINGLE_COMBOS[combo] is not None:
        return dict(zip(("k1", "k2", "gamma"), SINGLE_COMBOS[combo]))
    rng = np.random.default_rng([FAMILY_SEEDS[family], 2, index])
    return dict(k1=rng.uniform(0.05, 2.0), k2=rng.uniform(0.05, 2.0), gamma=rng.uniform(1.0, 3.0))


SINGLE_CASES = [(f, i, c) for f, i in LINK_CASES for c in SINGLE_COMBOS]


@pytest.mark.parametrize(
    "family,index,combo", SINGLE_CASES, ids=[f"{f}-{i}-{c}" for f, i, c in SINGLE_CASES]
)
def test_single_link_field_and_gradient_rel_1e_12_and_1e_10(family, index, combo):
    """The link_integrals instances through cumulative_field_gradient (one link)."""
    p, ra, va, rb, vb = link_instance(family, index)
    kw = _single_params(family, index, combo)
    val, grad = df.cumulative_field_gradient(p, [ra], [va], [rb], [vb], **kw)
    rv, rg = field_reference(p, [ra], [va], [rb], [vb], **kw)
    ev = rel_err(val, rv)
    eg = vec_rel_err(grad, rg)
    assert ev <= TOL_VALUE and eg <= TOL_GRAD, (
        f"rel err value={ev:.2e} (bound 1e-12) gradient={eg:.2e} (bound 1e-10) | params {kw} | "
        f"point, r_a, v_a, r_b, v_b = {_fmt(p, ra, va, rb, vb)}"
    )


FIELD_CASES = [(f, i, w) for f in FAMILIES for i in range(N_FIELD) for w in ("parameter", "length")]
FIELD_IDS = [f"{f}-{i}-{w}" for f, i, w in FIELD_CASES]


@pytest.mark.parametrize("family,index,weighting", FIELD_CASES, ids=FIELD_IDS)
def test_field_value_rel_1e_12(family, index, weighting):
    p, r_a, v_a, r_b, v_b, kw = field_instance(family, index)
    val, _ = df.cumulative_field_gradient(p, r_a, v_a, r_b, v_b, weighting=weighting, **kw)
    val2 = df.cumulative_field(p[None, :], r_a, v_a, r_b, v_b, weighting=weighting, **kw)
    rv, _ = field_reference(p, r_a, v_a, r_b, v_b, weighting=weighting, **kw)
    e = rel_err(val, rv)
    e2 = rel_err(val2[0], rv)
    assert max(e, e2) <= TOL_VALUE, (
        f"rel err cumulative_field_gradient={e:.2e} cumulative_field={e2:.2e} | got {val!r} ref "
        f"{mpmath.nstr(rv, 17)} | params {kw} | point={_fmt(p)} r_a, v_a, r_b, v_b = "
        f"{_fmt(r_a, v_a, r_b, v_b)}"
    )


@pytest.mark.parametrize("family,index,weighting", FIELD_CASES, ids=FIELD_IDS)
def test_field_gradient_rel_1e_10(family, index, weighting):
    p, r_a, v_a, r_b, v_b, kw = field_instance(family, index)
    _, grad = df.cumulative_field_gradient(
        p[None, :], r_a, v_a, r_b, v_b, weighting=weighting, **kw
    )
    _, rg = field_reference(p, r_a, v_a, r_b, v_b, weighting=weighting, **kw)
    e = vec_rel_err(grad[0], rg)
    assert e <= TOL_GRAD, (
        f"rel err gradient={e:.2e} | got {grad[0].tolist()} ref "
        f"{[mpmath.nstr(c, 17) for c in rg]} | params {kw} | point={_fmt(p)} r_a, v_a, r_b, v_b = "
        f"{_fmt(r_a, v_a, r_b, v_b)}"
    )


@pytest.mark.parametrize("family,index,weighting", FIELD_CASES, ids=FIELD_IDS)
def test_danger_vector_rel_1e_10(family, index, weighting):
    """Eq. (10): CDF · ∇CDF/|∇CDF| against the reference value and gradient."""
    p, r_a, v_a, r_b, v_b, kw = field_instance(family, index)
    dv = df.danger_vector(p, r_a, v_a, r_b, v_b, weighting=weighting, **kw)
    rv, rg = field_reference(p, r_a, v_a, r_b, v_b, weighting=weighting, **kw)
    with mp.workdps(40):
        n = mpmath.sqrt(mpmath.fsum(c * c for c in rg))
        ref_dv = [rv * c / n for c in rg]
    e = vec_rel_err(dv, ref_dv)
    assert np.shape(dv) == (3,)
    assert e <= TOL_GRAD, (
        f"rel err danger vector={e:.2e} | got {np.asarray(dv).tolist()} | params {kw} | "
        f"point={_fmt(p)} r_a, v_a, r_b, v_b = {_fmt(r_a, v_a, r_b, v_b)}"
    )


@pytest.mark.parametrize("family,index,weighting", FIELD_CASES, ids=FIELD_IDS)
def test_vector_paths_against_the_reference(family, index, weighting):
    """Each vector path against mpmath itself, not only bit for bit against the
    scalar path: five copies of the point (the value and gradient lanes over
    points) and the links twice over, 4 to 6 of them (the value and gradient
    lanes over links, one point), whose field and gradient are twice the
    reference and whose danger vector is twice the reference's."""
    p, r_a, v_a, r_b, v_b, kw = field_instance(family, index)
    rv, rg = field_reference(p, r_a, v_a, r_b, v_b, weighting=weighting, **kw)
    pts = np.repeat(p[None, :], 5, axis=0)
    val = df.cumulative_field(pts, r_a, v_a, r_b, v_b, weighting=weighting, **kw)
    gval, grad = df.cumulative_field_gradient(pts, r_a, v_a, r_b, v_b, weighting=weighting, **kw)
    assert max(rel_err(x, rv) for x in np.concatenate([val, gval])) <= TOL_VALUE
    assert max(vec_rel_err(g, rg) for g in grad) <= TOL_GRAD
    twice = [np.concatenate([a, a]) for a in (r_a, v_a, r_b, v_b)]
    assert len(twice[0]) >= 4
    v2 = df.cumulative_field(p[None, :], *twice, weighting=weighting, **kw)[0]
    assert rel_err(v2, 2 * rv) <= TOL_VALUE
    gv2, g2 = df.cumulative_field_gradient(p[None, :], *twice, weighting=weighting, **kw)
    assert rel_err(gv2[0], 2 * rv) <= TOL_VALUE
    assert vec_rel_err(g2[0], [2 * c for c in rg]) <= TOL_GRAD
    d2 = df.danger_vector(p, *twice, weighting=weighting, **kw)
    with mp.workdps(40):
        n = mpmath.sqrt(mpmath.fsum(c * c for c in rg))
        ref_d2 = [2 * rv * c / n for c in rg]
    assert vec_rel_err(d2, ref_d2) <= TOL_GRAD
