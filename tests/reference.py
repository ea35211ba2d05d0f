"""Independent multiprecision reference for the kinetostatic danger field.

Everything here is computed straight from the integrand definitions of eq. (12)
of Lacevic & Rocco (IROS 2010) and of the gradient integrals, by adaptive
tanh-sinh quadrature (``mpmath.quad``) at ``dps >= 30`` digits. No closed form
and nothing from ``dangerfield`` is used. With

    x(t) = r - (r_a + t (r_b - r_a)),   v(t) = v_a + t (v_b - v_a),   t in [0, 1],

    I1 = ∫ 1/|x|,   I2 = ∫ |v|/|x|²,   I3 = ∫ (x·v)/|x|³,
    ∇I1 = -∫ x/|x|³,   ∇I2 = -2 ∫ |v| x/|x|⁴,   ∇I3 = ∫ [v/|x|³ - 3 (x·v) x/|x|⁵].

Inputs are the exact float64 values (``mpmath.mpf(float)``).

Split points: the ends 0 and 1; the parameter t0 of the point of the segment
nearest to r (the foot of the perpendicular, clipped to [0, 1]), where the
integrands peak; the zero / minimum t* of |v(t)| when it lies inside (0, 1),
where |v| has a kink (or a near-kink); and points clustered geometrically around
t0 (scale rho/L, rho = distance from r to the segment) and around t* (scale
|v(t*)|/|w|), so that every sub-interval sees its near-singularity at a distance
comparable to its own length. That keeps quadrature at full precision for field
points 1e-9 link lengths from the link and for velocities vanishing inside it.

All twelve integrands are evaluated together at each node and memoised, so the
twelve ``quad`` calls share one set of integrand evaluations.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Sequence, Tuple

import mpmath
from mpmath import mp, mpf

DEFAULT_DPS = 34
CLUSTER_RATIO = 16  # ratio between successive clustered split distances
_PROBES = ("0", "1e-6", "1e-3", "0.1", "0.5", "0.9", "0.999", "0.999999", "1")


@dataclass(frozen=True)
class LinkReference:
    """The three integrals and their gradients (as mpf) for one point and one link."""

    I1: mpf
    I2: mpf
    I3: mpf
    gI1: Tuple[mpf, mpf, mpf]
    gI2: Tuple[mpf, mpf, mpf]
    gI3: Tuple[mpf, mpf, mpf]
    length: mpf
    # largest quadrature error estimate relative to the scale of the quantity: I1;
    # max(I2, |I3|) for I2, I3; the largest gradient norm for the gradients
    quad_error: mpf


def _vec(a) -> Tuple[mpf, mpf, mpf]:
    vals = [float(c) for c in a]
    if len(vals) != 3:
        raise ValueError("expected a 3-vector")
    return tuple(mpf(c) for c in vals)  # exact float64 values


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _cluster(center, scale, lo=mpf(0), hi=mpf(1), floor=mpf("1e-25")):
    """Split points center ± scale·R^k inside (lo, hi), for k = 0, 1, ... up to the interval."""
    out = [center]
    s = max(scale, floor)
    while s < (hi - lo):
        for c in (center - s, center + s):
            if lo < c < hi:
                out.append(c)
        s *= CLUSTER_RATIO
    return out


def split_points(point, r_a, v_a, r_b, v_b):
    """The split points used for the quadrature, sorted, in [0, 1] (mpf)."""
    p = _sub(point, r_a)
    E = _sub(r_b, r_a)
    L2 = _dot(E, E)
    w = _sub(v_b, v_a)
    W2 = _dot(w, w)
    pts = [mpf(0), mpf(1)]
    if L2 > 0:
        t0 = _dot(p, E) / L2
        t0 = min(max(t0, mpf(0)), mpf(1))
        foot = (p[0] - t0 * E[0], p[1] - t0 * E[1], p[2] - t0 * E[2])
        rho = mpmath.sqrt(_dot(foot, foot))
        scale = rho / mpmath.sqrt(L2)
        if 0 < t0 < 1:
            pts.append(t0)
        pts.extend(_cluster(t0, scale))
    if W2 > 0:
        ts = -_dot(v_a, w) / W2
        if 0 < ts < 1:
            pts.append(ts)
            vm = (v_a[0] + ts * w[0], v_a[1] + ts * w[1], v_a[2] + ts * w[2])
            scale = mpmath.sqrt(_dot(vm, vm) / W2)
            # |v| = sqrt(|w|² (t - t*)² + |v(t*)|²): a kink when |v(t*)| = 0, a
            # near-kink of width `scale` otherwise. Below 1e-15 the rounded-off
            # corner weighs less than 1e-30 of the integral: the split alone does.
            if scale > mpf("1e-15"):
                pts.extend(_cluster(ts, scale))
    pts = sorted(set(pts))
    return pts


def _integrands(p, E, v_a, w):
    """Memoised evaluation of all twelve integrands at parameter t."""
    cache = {}

    def F(t):
        try:
            return cache[t]
        except KeyError:
            pass
        x = (p[0] - t * E[0], p[1] - t * E[1], p[2] - t * E[2])
        v = (v_a[0] + t * w[0], v_a[1] + t * w[1], v_a[2] + t * w[2])
        x2 = _dot(x, x)
        ax = mpmath.sqrt(x2)
        av = mpmath.sqrt(_dot(v, v))
        xv = _dot(x, v)
        inv1 = 1 / ax
        inv2 = 1 / x2
        inv3 = inv1 * inv2
        inv4 = inv2 * inv2
        inv5 = inv3 * inv2
        c2 = -2 * av * inv4
        c3 = -3 * xv * inv5
        vals = (
            inv1,
            av * inv2,
            xv * inv3,
            -x[0] * inv3,
            -x[1] * inv3,
            -x[2] * inv3,
            c2 * x[0],
            c2 * x[1],
            c2 * x[2],
            v[0] * inv3 + c3 * x[0],
            v[1] * inv3 + c3 * x[1],
            v[2] * inv3 + c3 * x[2],
        )
        cache[t] = vals
        return vals

    return F


def _link_reference(key, dps):
    point, r_a, v_a, r_b, v_b = (tuple(mpf(c) for c in k) for k in key)
    with mp.workdps(dps):
        point, r_a, v_a, r_b, v_b = (tuple(+c for c in k) for k in (point, r_a, v_a, r_b, v_b))
        p = _sub(point, r_a)
        E = _sub(r_b, r_a)
        w = _sub(v_b, v_a)
        if _dot(p, p) == 0 or (
            _dot(E, E) > 0
            and _dot(p, E) >= 0
            and _dot(p, E) <= _dot(E, E)
            and (
                (p[1] * E[2] - p[2] * E[1]) ** 2
                + (p[2] * E[0] - p[0] * E[2]) ** 2
                + (p[0] * E[1] - p[1] * E[0]) ** 2
            )
            == 0
        ):
            raise ValueError("the field point lies on the link: the integrals diverge")
        splits = split_points(point, r_a, v_a, r_b, v_b)
        results, errors = _quad_all(_integrands(p, E, v_a, w), splits)
        return _reference(results, errors, E)


def _quad_all(F, splits):
    """The twelve integrals of F over [splits[0], splits[-1]], piece by piece."""
    results = [mpf(0)] * 12
    errors = [mpf(0)] * 12
    for a, b in zip(splits[:-1], splits[1:]):
        # mpmath.quad's convergence test is absolute (eps/8): scale each
        # integrand by its magnitude on this sub-interval so that every
        # piece is integrated to full relative precision.
        probes = [a + (b - a) * mpf(f) for f in _PROBES]
        mags = [mpf(0)] * 12
        for t in probes:
            vals = F(t)
            mags = [max(m, abs(x)) for m, x in zip(mags, vals)]
        for i in range(12):
            s = mags[i] * (b - a)
            if s == 0:
                s = mpf(1)
            val, err = mp.quad(lambda t, i=i, s=s: F(t)[i] / s, [a, b], error=True, maxdegree=8)
            results[i] += val * s
            errors[i] += err * s
    return results, errors


def _reference(results, errors, E) -> LinkReference:
    """The LinkReference of the twelve integrals and their error estimates."""
    I1, I2, I3 = results[0:3]
    gI1 = tuple(results[3:6])
    gI2 = tuple(results[6:9])
    gI3 = tuple(results[9:12])

    # quadrature error estimates, relative to the scale each is tested against
    def _n(g):
        return mpmath.sqrt(_dot(g, g))

    s23 = max(I2, abs(I3)) or I1
    sg = max(_n(gI1), _n(gI2), _n(gI3))
    scales = [I1, s23, s23] + [sg] * 9
    qerr = max(
        (e / s if s > 0 else (mpf(0) if e == 0 else mpmath.inf)) for e, s in zip(errors, scales)
    )
    length = mpmath.sqrt(_dot(E, E))
    return LinkReference(I1, I2, I3, gI1, gI2, gI3, length, qerr)


def near_link_reference(point, r_a, v_a, r_b, v_b, t_star, delta, dps: int = DEFAULT_DPS):
    """The integrals for a point extremely near a link (1e-30 to 1e-300 link
    lengths): in the parameter σ = t − t_star, where t_star (exact: 0, 1/2, 1,
    …) is the parameter of the point's nearest point on the link, so that
    x = (r − r_a − t_star e) − σ e is formed without cancellation at any dps,
    cut at ±delta·100^k (delta the distance in units of the parameter) so that
    each piece sees the near-singularity at a distance comparable to its size."""
    with mp.workdps(dps):
        exact = (tuple(mpf(float(c)) for c in k) for k in (point, r_a, v_a, r_b, v_b))
        point, r_a, v_a, r_b, v_b = exact
        E, w = _sub(r_b, r_a), _sub(v_b, v_a)
        ts, d = mpf(t_star), mpf(delta)
        q = tuple(point[i] - r_a[i] - ts * E[i] for i in range(3))
        v0 = tuple(v_a[i] + ts * w[i] for i in range(3))
        lo, hi = -ts, 1 - ts
        cuts = {lo, hi}
        c = d
        while c < 1:
            cuts.update(x for x in (-c, c) if lo < x < hi)
            c *= 100
        results, errors = _quad_all(_integrands(q, E, v0, w), sorted(cuts))
        return _reference(results, errors, E)


@functools.lru_cache(maxsize=4096)
def _cached(key, dps):
    return _link_reference(key, dps)


def link_reference(point, r_a, v_a, r_b, v_b, dps: int = DEFAULT_DPS) -> LinkReference:
    """Multiprecision I1, I2, I3 and their gradients for one point and one link.

    Arguments are 3-vectors of floats (converted exactly). Cached.
    """
    if dps < 30:
        raise ValueError("the reference needs dps >= 30")
    key = tuple(tuple(float(c) for c in a) for a in (point, r_a, v_a, r_b, v_b))
    for k in key:
        if len(k) != 3:
            raise ValueError("expected 3-vectors")
    return _cached(key, dps)


def field_reference(
    point: Sequence[float],
    r_a,
    v_a,
    r_b,
    v_b,
    *,
    k1: float = 1.0,
    k2: float = 1.0,
    gamma: float = 1.0,
    weighting: str = "parameter",
    dps: int = DEFAULT_DPS,
):
    """Reference CDF(r) and ∇CDF(r) (mpf, tuple of 3 mpf) for one point and L links."""
    with mp.workdps(dps):
        k1m, k2m, gm = mpf(float(k1)), mpf(float(k2)), mpf(float(gamma))
        value = mpf(0)
        grad = [mpf(0), mpf(0), mpf(0)]
        for ra, va, rb, vb in zip(r_a, v_a, r_b, v_b):
            ref = link_reference(point, ra, va, rb, vb, dps=dps)
            wgt = ref.length if weighting == "length" else mpf(1)
            value += wgt * (k1m * ref.I1 + k2m * gm * ref.I2 + k2m * ref.I3)
            for j in range(3):
                grad[j] += wgt * (k1m * ref.gI1[j] + k2m * gm * ref.gI2[j] + k2m * ref.gI3[j])
        return value, tuple(grad)


def rel_err(computed: float, ref: mpf, scale: mpf | None = None) -> float:
    """|computed - ref| / scale (scale defaults to |ref|) as a float.

    With a zero scale: 0 if they agree exactly, inf otherwise."""
    with mp.workdps(40):
        s = abs(ref) if scale is None else abs(scale)
        d = abs(mpf(float(computed)) - ref)
        if s == 0:
            return 0.0 if d == 0 else float("inf")
        return float(d / s)


def vec_rel_err(computed, ref, scale: mpf | None = None) -> float:
    """|computed - ref|₂ / scale (scale defaults to |ref|₂) for 3-vectors."""
    with mp.workdps(40):
        d = [mpf(float(c)) - r for c, r in zip(computed, ref)]
        dn = mpmath.sqrt(sum(x * x for x in d))
        s = mpmath.sqrt(sum(r * r for r in ref)) if scale is None else abs(scale)
        if s == 0:
            return 0.0 if dn == 0 else float("inf")
        return float(dn / s)
