//! Invariances of the integrals of eq. (12), checked on the kernel (proptest).
//!
//! With x(t) = r − r_a − t (r_b − r_a), v(t) = v_a + t (v_b − v_a):
//!
//!   I1 = ∫ dt/|x|,   I2 = ∫ |v|/|x|² dt,   I3 = ∫ x·v/|x|³ dt.
//!
//! * t → 1 − t: swapping the ends (r_a, v_a) ↔ (r_b, v_b) leaves I1, I2, I3
//!   unchanged (I3 relative to max(|I3|, I2), since I3 is an average of I2's
//!   integrand times cos φ and can cancel to anything). The two orientations
//!   are independent roundings of results accurate to ~1e-12
//!   (tests/test_accuracy.py), so they are compared to 2e-12, not 1e-13:
//!   2·10⁶ random cases gave differences up to 9.6e-13 in I2 (points 4–8 link
//!   lengths away, speed vanishing inside the link) and 3e-13 next to the
//!   link, each orientation within 1e-12 of mpmath.
//! * translation of points and links by c: exact for shifts that keep the
//!   inputs exact (bit-identical), 1e-12 relative for arbitrary shifts.
//! * positions × λ: I1 → I1/λ, I2 → I2/λ², I3 → I3/λ²; velocities × μ:
//!   I2 → μ I2, I3 → μ I3 (I1 unchanged). Powers of two: exact; otherwise 1e-12.
//! * cutting a link at its midpoint leaves the length-weighted field (eq. 2)
//!   unchanged; a vanishing link tends to the point source.
//! * the Dual3 gradient agrees with a 6th-order central difference (1e-6 of
//!   its norm, at moderate distances): a sanity check, the accuracy tests are
//!   tests/test_accuracy.py against a multiprecision reference.
//! * a coarse sanity check of the values against Gauss–Legendre quadrature.
//!
//! Points are drawn anywhere, near the link (down to 1e-9 link lengths), and
//! around the switch to the far-field series (8 link lengths from the midpoint).

use dangerfield::batch;
use dangerfield::kernel::{link_field, link_integrals, Link, Params};
use dangerfield::real::{scalbn, Dual3};
use proptest::prelude::*;

mod common;
use common::{add, cross, dot, lerp, norm, scale, sub, V};

/// The proptest configuration of this file's properties.
fn cases(default: u32) -> proptest::test_runner::Config {
    common::cases(default, 0x0DA6_E4F1_E1D1)
}

/// Distance from r to the segment [ra, rb].
fn seg_dist(r: &V, ra: &V, rb: &V) -> f64 {
    let e = sub(rb, ra);
    let l2 = dot(&e, &e);
    let t = if l2 == 0.0 {
        0.0
    } else {
        (dot(&sub(r, ra), &e) / l2).clamp(0.0, 1.0)
    };
    norm(&sub(r, &lerp(ra, rb, t)))
}

#[derive(Clone, Debug)]
struct Case {
    ra: V,
    va: V,
    rb: V,
    vb: V,
    r: V,
}

impl Case {
    fn link(&self) -> Link {
        Link::new(self.ra, self.va, self.rb, self.vb)
    }
    fn swapped(&self) -> Link {
        Link::new(self.rb, self.vb, self.ra, self.va)
    }
    fn len(&self) -> f64 {
        norm(&sub(&self.rb, &self.ra))
    }
    fn dist(&self) -> f64 {
        seg_dist(&self.r, &self.ra, &self.rb)
    }
}

/// A unit vector from three normal-ish coordinates (never zero).
fn dir() -> impl Strategy<Value = V> {
    prop::array::uniform3(-1.0f64..1.0).prop_map(|d| {
        let n = norm(&d);
        if n < 1e-3 {
            [0.0, 0.0, 1.0]
        } else {
            scale(&d, 1.0 / n)
        }
    })
}

/// Velocities: general, parallel / antiparallel (speed through 0 inside the
/// link), equal, one end at rest, along the link's axis.
fn velocities(e: V) -> impl Strategy<Value = (V, V)> {
    let v = || prop::array::uniform3(-3.0f64..3.0);
    prop_oneof![
        4 => (v(), v()),
        1 => (v(), -2.0f64..2.0).prop_map(|(a, c)| (a, scale(&a, c))),
        1 => v().prop_map(|a| (a, scale(&a, -1.0))),
        1 => v().prop_map(|a| (a, a)),
        1 => v().prop_map(|a| ([0.0; 3], a)),
        1 => (-3.0f64..3.0, -3.0f64..3.0).prop_map(move |(a, b)| (scale(&e, a), scale(&e, b))),
    ]
}

/// Moderate links (length 0.05 … 3, near the origin) and a field point at
/// distance `dist_exp` ∈ 10^[lo, hi] link lengths from an interior point, or
/// near the far-field switch.
fn case(lo: f64, hi: f64) -> impl Strategy<Value = Case> {
    (prop::array::uniform3(-1.0f64..1.0), dir(), -1.3f64..0.5)
        .prop_flat_map(move |(ra, u, log_len)| {
            let len = 10f64.powf(log_len);
            let rb = add(&ra, &scale(&u, len));
            let e = sub(&rb, &ra);
            let point = prop_oneof![
                3 => (0.0f64..1.0, dir(), lo..hi).prop_map(move |(t, d, k)| {
                    let n = cross(&u, &d);
                    let n = if norm(&n) < 1e-3 { cross(&u, &[1.0, 0.0, 0.0]) } else { n };
                    let n = if norm(&n) < 1e-3 { cross(&u, &[0.0, 1.0, 0.0]) } else { n };
                    add(&lerp(&ra, &rb, t), &scale(&n, len * 10f64.powf(k) / norm(&n)))
                }),
                1 => (dir(), 7.0f64..9.0).prop_map(move |(d, k)| add(&lerp(&ra, &rb, 0.5), &scale(&d, k * len))),
                1 => (dir(), 0.5f64..3.0).prop_map(move |(d, k)| add(&rb, &scale(&d, k * len))),
            ];
            (Just((ra, rb)), velocities(e), point)
        })
        .prop_map(|((ra, rb), (va, vb), r)| Case { ra, va, rb, vb, r })
}

/// |a − b| ≤ tol·scale, reported with the numbers.
fn close(what: &str, a: f64, b: f64, scale: f64, tol: f64) -> Result<(), TestCaseError> {
    let err = (a - b).abs();
    prop_assert!(
        err <= tol * scale,
        "{}: {:e} vs {:e}, error {:.2e} of scale {:e} > {:e}",
        what,
        a,
        b,
        err / scale,
        scale,
        tol
    );
    Ok(())
}

/// Compare two triples (I1, I2, I3): I1, I2 relatively, I3 relative to max(|I3|, I2).
fn close3(what: &str, a: [f64; 3], b: [f64; 3], tol: f64) -> Result<(), TestCaseError> {
    close(&format!("{} I1", what), a[0], b[0], b[0].abs(), tol)?;
    close(&format!("{} I2", what), a[1], b[1], b[1].abs(), tol)?;
    close(
        &format!("{} I3", what),
        a[2],
        b[2],
        b[2].abs().max(b[1]),
        tol,
    )?;
    Ok(())
}

fn exact3(what: &str, a: [f64; 3], b: [f64; 3]) -> Result<(), TestCaseError> {
    prop_assert!(
        a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()),
        "{}: {:?} vs {:?} (not bit-identical)",
        what,
        a,
        b
    );
    Ok(())
}

fn integrals(l: &Link, r: &V) -> [f64; 3] {
    link_integrals::<f64>(l, r)
}
fn gradients(l: &Link, r: &V) -> [Dual3; 3] {
    link_integrals::<Dual3>(l, r)
}

// ---------------------------------------------------------------------------
// t → 1 − t
// ---------------------------------------------------------------------------

/// Twice the kernel's accuracy (see the top of the file).
const SWAP_TOL: f64 = 2e-12;

proptest! {
    #![proptest_config(cases(3000))]

    #[test]
    fn swapping_ends_leaves_integrals_unchanged(c in case(-9.0, 1.0)) {
        let a = integrals(&c.link(), &c.r);
        let b = integrals(&c.swapped(), &c.r);
        close3("swap", b, a, SWAP_TOL)?;
    }

    #[test]
    fn swapping_ends_leaves_gradients_unchanged(c in case(-3.0, 1.0)) {
        let a = gradients(&c.link(), &c.r);
        let b = gradients(&c.swapped(), &c.r);
        let gscale = a.iter().map(|d| norm(&d.g)).fold(0.0, f64::max);
        for k in 0..3 {
            for i in 0..3 {
                close(&format!("swap ∂I{}/∂x{}", k + 1, i), b[k].g[i], a[k].g[i], gscale, 10.0 * SWAP_TOL)?;
            }
        }
    }
}

// ---------------------------------------------------------------------------
// translation
// ---------------------------------------------------------------------------

/// A coordinate on the grid 2^-20 Z, |x| < 4: sums with shifts on 2^-10 Z,
/// |c| < 16, are exact, and so are midpoints.
fn grid() -> impl Strategy<Value = f64> {
    (-(1i64 << 22)..(1i64 << 22)).prop_map(|k| k as f64 / (1u64 << 20) as f64)
}
fn grid3() -> impl Strategy<Value = V> {
    prop::array::uniform3(grid())
}

fn grid_case() -> impl Strategy<Value = Case> {
    prop_oneof![
        // arbitrary grid points
        3 => (grid3(), grid3(), grid3(), grid3(), grid3()).prop_map(|(ra, va, rb, vb, r)| Case { ra, va, rb, vb, r }),
        // points on the grid close to (and exactly on the line of) an axis-aligned link
        1 => (grid3(), grid(), grid3(), grid3(), grid(), -20i32..-2, 0usize..3).prop_map(
            |(ra, x, va, vb, t, k, ax)| {
                let mut rb = ra;
                rb[ax] = x;
                let mut r = ra;
                r[ax] = t;
                r[(ax + 1) % 3] += 2f64.powi(k);
                Case { ra, va, rb, vb, r }
            }
        ),
    ]
    .prop_filter("point on the link", |c| c.dist() > 0.0)
}

proptest! {
    #![proptest_config(cases(2000))]

    #[test]
    fn exact_translation_is_bit_identical(
        c in grid_case(),
        m in prop::array::uniform3((-(1i64 << 14))..(1i64 << 14)),
    ) {
        let s = [m[0] as f64 / 1024.0, m[1] as f64 / 1024.0, m[2] as f64 / 1024.0];
        let t = Link::new(add(&c.ra, &s), c.va, add(&c.rb, &s), c.vb);
        let rt = add(&c.r, &s);
        exact3("translated", integrals(&t, &rt), integrals(&c.link(), &c.r))?;
        let (a, b) = (gradients(&t, &rt), gradients(&c.link(), &c.r));
        for k in 0..3 {
            prop_assert!(a[k] == b[k], "∇I{} {:?} vs {:?}", k + 1, a[k], b[k]);
        }
    }

    #[test]
    fn translation_changes_values_only_by_rounding(
        c in case(-1.3, 1.0),
        s in prop::array::uniform3(-10.0f64..10.0),
    ) {
        // Shifting rounds every input by ~eps·|s|: the values move by
        // ~eps·|s|/distance relative, below 1e-12 at these distances.
        let t = Link::new(add(&c.ra, &s), c.va, add(&c.rb, &s), c.vb);
        close3("translated", integrals(&t, &add(&c.r, &s)), integrals(&c.link(), &c.r), 1e-12)?;
    }
}

// ---------------------------------------------------------------------------
// scaling
// ---------------------------------------------------------------------------

fn scaled(c: &Case, lam: f64, mu: f64) -> (Link, V) {
    (
        Link::new(
            scale(&c.ra, lam),
            scale(&c.va, mu),
            scale(&c.rb, lam),
            scale(&c.vb, mu),
        ),
        scale(&c.r, lam),
    )
}

proptest! {
    #![proptest_config(cases(2000))]

    #[test]
    fn power_of_two_scaling_is_exact(c in case(-9.0, 1.0), k in -30i32..30, j in -30i32..30) {
        let (lam, mu) = (2f64.powi(k), 2f64.powi(j));
        let (l, r) = scaled(&c, lam, mu);
        let [a1, a2, a3] = integrals(&l, &r);
        let [b1, b2, b3] = integrals(&c.link(), &c.r);
        exact3("scaled", [a1 * lam, a2 * lam * lam / mu, a3 * lam * lam / mu], [b1, b2, b3])?;
    }

    /// Beyond the range the closed forms take as written (2^±100, see
    /// `kernel::as_written`) the kernel rescales by powers of two, so the
    /// law holds there bit for bit too, values and gradients, including
    /// results that round to subnormals, 0 or ±inf.
    #[test]
    fn power_of_two_scaling_is_exact_over_the_whole_range(
        c in case(-9.0, 1.0), k in -1000i32..1000, j in -1000i32..1000,
    ) {
        let (lam, mu) = (|x: f64| scalbn(x, k), |x: f64| scalbn(x, j));
        let (l, r) = (
            Link::new(c.ra.map(lam), c.va.map(mu), c.rb.map(lam), c.vb.map(mu)),
            c.r.map(lam),
        );
        // Inputs that scale exactly (none rounded into the subnormals).
        let back = |x: &V, e: i32| x.map(|v| scalbn(v, -e));
        prop_assume!(back(&l.ra, k) == c.ra && back(&l.rb, k) == c.rb && back(&r, k) == c.r);
        prop_assume!(back(&l.va, j) == c.va && back(&l.vb, j) == c.vb);
        let e = [-k, j - 2 * k, j - 2 * k];
        let want = integrals(&c.link(), &c.r);
        exact3("scaled", integrals(&l, &r), [0, 1, 2].map(|i| scalbn(want[i], e[i])))?;
        let (got, want) = (gradients(&l, &r), gradients(&c.link(), &c.r));
        for i in 0..3 {
            exact3("scaled gradient", got[i].g, want[i].g.map(|g| scalbn(g, e[i] - k)))?;
        }
    }

    #[test]
    fn scaling_positions_and_velocities(c in case(-6.0, 1.0), lam in 1e-3f64..1e3, mu in 1e-3f64..1e3) {
        let (l, r) = scaled(&c, lam, mu);
        let [a1, a2, a3] = integrals(&l, &r);
        // The scaled inputs are rounded: relative perturbation ~eps·|r|/distance.
        let tol = 1e-12f64.max(64.0 * f64::EPSILON * (norm(&c.r) + norm(&c.ra)) / c.dist());
        close3("scaled", [a1 * lam, a2 * lam * lam / mu, a3 * lam * lam / mu], integrals(&c.link(), &c.r), tol)?;
        // Gradients: one more power of λ.
        let (ga, gb) = (gradients(&l, &r), gradients(&c.link(), &c.r));
        let f = [lam * lam, lam * lam * lam / mu, lam * lam * lam / mu];
        let gscale = gb.iter().map(|d| norm(&d.g)).fold(0.0, f64::max);
        for k in 0..3 {
            for i in 0..3 {
                close(&format!("scaled ∂I{}/∂x{}", k + 1, i), ga[k].g[i] * f[k], gb[k].g[i], gscale, 100.0 * tol)?;
            }
        }
    }
}

// ---------------------------------------------------------------------------
// cutting a link; the point-source limit
// ---------------------------------------------------------------------------

proptest! {
    #![proptest_config(cases(1500))]

    /// Length-weighted (eq. 2): CDF(whole) = CDF(first half) + CDF(second half).
    /// Grid inputs make the midpoint and its velocity exact.
    #[test]
    fn cutting_a_link_leaves_the_length_weighted_field(c in grid_case(), k1 in 0.0f64..2.0, k2 in 0.0f64..2.0, gamma in 1.0f64..3.0) {
        let p = Params { k1, k2, gamma, length_weighted: true };
        let (rm, vm) = (scale(&add(&c.ra, &c.rb), 0.5), scale(&add(&c.va, &c.vb), 0.5));
        prop_assume!(seg_dist(&c.r, &c.ra, &c.rb) > 1e-6 * c.len());
        let whole = link_field::<f64>(&c.link(), &c.r, &p);
        let halves = link_field::<f64>(&Link::new(c.ra, c.va, rm, vm), &c.r, &p)
            + link_field::<f64>(&Link::new(rm, vm, c.rb, c.vb), &c.r, &p);
        // Relative to the size of the terms (γI2 + I3 may cancel).
        let [i1, i2, i3] = integrals(&c.link(), &c.r);
        let sc = c.len() * (k1 * i1 + k2 * gamma * i2 + k2 * i3.abs());
        close("halves", halves, whole, sc, 1e-12)?;
    }

    /// A link shorter than δ = 1e-7 of the distance acts as a point source
    /// with the mean velocity and mean speed of its ends, to O(δ).
    #[test]
    fn vanishing_link_tends_to_point_source(c in case(-1.0, 1.0), d in dir()) {
        let delta = 1e-7 * norm(&sub(&c.r, &c.ra));
        let tiny = Link::new(c.ra, c.va, add(&c.ra, &scale(&d, delta)), c.vb);
        let point = Link::new(c.ra, c.va, c.ra, c.vb);
        close3("point source", integrals(&tiny, &c.r), integrals(&point, &c.r), 1e-6)?;
    }
}

// ---------------------------------------------------------------------------
// gradient vs central difference
// ---------------------------------------------------------------------------

fn field_value(links: &[Link], r: &V, p: &Params) -> f64 {
    batch::field_at(r, links, p)
}

/// 6th-order central difference of the batch field along axis i, step h.
fn central_diff(links: &[Link], r: &V, p: &Params, i: usize, h: f64) -> f64 {
    let f = |k: f64| {
        let mut x = *r;
        x[i] += k * h;
        field_value(links, &x, p)
    };
    (45.0 * (f(1.0) - f(-1.0)) - 9.0 * (f(2.0) - f(-2.0)) + (f(3.0) - f(-3.0))) / (60.0 * h)
}

proptest! {
    #![proptest_config(cases(1500))]

    #[test]
    fn gradient_matches_central_difference(
        cs in prop::collection::vec(case(-1.3, 1.0), 1..4),
        k1 in 0.0f64..2.0, k2 in 0.0f64..2.0, gamma in 1.0f64..3.0, lw in any::<bool>(),
    ) {
        let p = Params { k1, k2, gamma, length_weighted: lw };
        let r = cs[0].r;
        let links: Vec<Link> = cs.iter().map(Case::link).collect();
        let dist = cs.iter().map(|c| seg_dist(&r, &c.ra, &c.rb)).fold(f64::INFINITY, f64::min);
        let (v, g) = batch::field_gradient_at(&r, &links, &p);
        close("field via gradient", v, field_value(&links, &r, &p), v.abs(), 0.0)?;
        let gn = norm(&g);
        prop_assume!(gn > 0.0);
        let h = 0.02 * dist;
        for (i, gi) in g.iter().enumerate() {
            close(&format!("∂CDF/∂x{}", i), *gi, central_diff(&links, &r, &p, i, h), gn, 1e-6)?;
        }
        let dv = batch::danger_vector_at(&r, &links, &p);
        for i in 0..3 {
            close(&format!("danger vector {}", i), dv[i], v * g[i] / gn, v.abs(), 1e-15)?;
        }
    }
}

// ---------------------------------------------------------------------------
// sanity check against quadrature
// ---------------------------------------------------------------------------

const GL_X: [f64; 4] = [
    0.1834346424956498,
    0.525_532_409_916_329,
    0.7966664774136267,
    0.9602898564975363,
];
const GL_W: [f64; 4] = [
    0.362_683_783_378_362,
    0.3137066458778873,
    0.2223810344533745,
    0.1012285362903763,
];

/// ∫_a^b by 8-node Gauss–Legendre on panels graded geometrically towards both
/// ends (ratio 1/2, down to 2^-40 of the width): the split points below put
/// every near-singularity of the integrands at a panel end.
fn graded(a: f64, b: f64, f: &impl Fn(f64) -> [f64; 3]) -> [f64; 3] {
    let mut acc = [0.0; 3];
    let mut panel = |lo: f64, hi: f64| {
        for j in 0..8 {
            let (x, w) = if j < 4 {
                (-GL_X[j], GL_W[j])
            } else {
                (GL_X[j - 4], GL_W[j - 4])
            };
            let y = f(0.5 * (lo + hi) + 0.5 * (hi - lo) * x);
            for k in 0..3 {
                acc[k] += 0.5 * (hi - lo) * w * y[k];
            }
        }
    };
    let m = 0.5 * (a + b);
    let mut w = 0.5 * (b - a);
    for _ in 0..40 {
        panel(a + 0.5 * w, a + w);
        panel(b - w, b - 0.5 * w);
        w *= 0.5;
    }
    panel(a, a + w);
    panel(b - w, b);
    let _ = m;
    acc
}

fn quadrature(c: &Case) -> [f64; 3] {
    let e = sub(&c.rb, &c.ra);
    let w = sub(&c.vb, &c.va);
    let f = |t: f64| {
        let x = sub(&c.r, &lerp(&c.ra, &c.rb, t));
        let v = lerp(&c.va, &c.vb, t);
        let r2 = dot(&x, &x);
        let r = r2.sqrt();
        [1.0 / r, norm(&v) / r2, dot(&x, &v) / (r2 * r)]
    };
    let mut cuts = vec![0.0, 1.0];
    let t0 = dot(&sub(&c.r, &c.ra), &e) / dot(&e, &e);
    if t0 > 0.0 && t0 < 1.0 {
        cuts.push(t0);
    }
    if dot(&w, &w) > 0.0 {
        let ts = -dot(&c.va, &w) / dot(&w, &w);
        if ts > 0.0 && ts < 1.0 {
            cuts.push(ts);
        }
    }
    cuts.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let mut acc = [0.0; 3];
    for p in cuts.windows(2) {
        if p[1] > p[0] {
            let q = graded(p[0], p[1], &f);
            for k in 0..3 {
                acc[k] += q[k];
            }
        }
    }
    acc
}

proptest! {
    #![proptest_config(cases(500))]

    #[test]
    fn values_match_quadrature(c in case(-2.0, 1.0)) {
        close3("quadrature", integrals(&c.link(), &c.r), quadrature(&c), 1e-10)?;
    }
}

#[test]
fn at_rest_and_on_link_conventions() {
    let l = Link::new([0.0; 3], [0.0; 3], [1.0, 0.0, 0.0], [0.0; 3]);
    let [i1, i2, i3] = integrals(&l, &[0.5, 1.0, 0.0]);
    assert!(i1 > 0.0 && i2 == 0.0 && i3 == 0.0);
    let m = Link::new([0.0; 3], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0]);
    for r in [[0.0; 3], [1.0, 0.0, 0.0], [0.5, 0.0, 0.0]] {
        assert_eq!(integrals(&m, &r), [f64::INFINITY, f64::INFINITY, 0.0]);
        assert_eq!(integrals(&l, &r), [f64::INFINITY, 0.0, 0.0]);
        let (v, g) = batch::field_gradient_at(&r, &[m.clone(), l.clone()], &Params::default());
        assert!(v == f64::INFINITY && g == [0.0; 3]);
    }
    // On the line, outside the link: finite.
    let [a, b, c] = integrals(&m, &[2.0, 0.0, 0.0]);
    assert!(a.is_finite() && b.is_finite() && c.is_finite());
}

/// A five-link chain's ends.
const CHAIN: [(V, V); 5] = [
    ([0.0, 0.0, 0.0], [1.0, 0.2, 0.0]),
    ([1.0, 0.2, 0.0], [1.1, 0.9, 0.4]),
    ([1.1, 0.9, 0.4], [0.3, 1.5, 0.6]),
    ([0.3, 1.5, 0.6], [0.2, 1.6, 1.4]),
    ([0.2, 1.6, 1.4], [-0.5, 1.0, 1.2]),
];

/// With k2 = 0 the field has no kinetic terms: link ends moving at 1.7e308
/// m/s, where I2 overflows (0·inf would be NaN), give the bits of the same
/// links at rest, for the value and the gradient, one point or a batch.
#[test]
fn k2_zero_ignores_speeds_that_overflow() {
    let p = Params {
        k1: 1.3,
        k2: 0.0,
        gamma: 2.0,
        length_weighted: false,
    };
    let ends = CHAIN;
    let v = 1.7e308;
    let fast: Vec<Link> = ends
        .iter()
        .map(|&(a, b)| Link::new(a, [v, -v, v], b, [-v, v, 0.0]))
        .collect();
    let still: Vec<Link> = ends
        .iter()
        .map(|&(a, b)| Link::new(a, [0.0; 3], b, [0.0; 3]))
        .collect();
    let points: Vec<[f64; 3]> = (0..40)
        .map(|i| {
            let t = i as f64 * 0.37;
            [t.sin() * 2.0, t.cos() * 1.5, 0.1 * t - 1.0]
        })
        .collect();
    for n in [1, 40] {
        let pts = &points[..n];
        let (mut a, mut b) = (vec![0.0; n], vec![0.0; n]);
        batch::field(pts, &fast, &p, &mut a);
        batch::field(pts, &still, &p, &mut b);
        assert!(a.iter().all(|x| x.is_finite() && *x > 0.0), "{a:?}");
        assert_eq!(a, b);
        let (mut ga, mut gb) = (vec![(0.0, [0.0; 3]); n], vec![(0.0, [0.0; 3]); n]);
        batch::field_gradient(pts, &fast, &p, &mut ga);
        batch::field_gradient(pts, &still, &p, &mut gb);
        assert_eq!(ga, gb);
        assert!(ga
            .iter()
            .all(|(v, g)| v.is_finite() && g.iter().all(|x| x.is_finite())));
    }
    for link in &fast {
        let f: f64 = link_field(link, &points[3], &p);
        assert!(f.is_finite());
    }
}

/// Far outside physical scales (and with points extremely near a link),
/// the vector lanes hand every lane to the scalar kernel that it rescales
/// or splits: a batch has, point by point, the bits of the one-point
/// functions, for the value, the gradient and the danger vector.
#[test]
fn batches_agree_with_single_points_at_every_scale() {
    let p = Params {
        k1: 0.8,
        k2: 1.3,
        gamma: 1.7,
        length_weighted: false,
    };
    let ends = CHAIN;
    let mut points: Vec<[f64; 3]> = (0..300)
        .map(|i| {
            let t = i as f64 * 0.37;
            [t.sin() * 2.0, t.cos() * 1.5, 0.01 * t - 1.0]
        })
        .collect();
    // Points 1e-50 to 1e-300 from the first link (at its ends and inside).
    for k in [50, 120, 200, 300] {
        let d = 10f64.powi(-k);
        points.extend([[0.0, 0.0, d], [0.5, 0.1, d], [1.0, 0.2, -d], [-d, 0.0, 0.0]]);
    }
    let bits = |x: &[f64; 3]| x.map(f64::to_bits);
    for (k, j) in [
        (0, 0),
        (-500, 0),
        (500, 0),
        (0, -400),
        (0, 400),
        (-1000, -1000),
        (1000, 1000),
    ] {
        let (s, c) = (|x: f64| scalbn(x, k), |x: f64| scalbn(x, j));
        let links: Vec<Link> = ends
            .iter()
            .enumerate()
            .map(|(i, &(a, b))| {
                let v = [0.3 * i as f64 - 0.5, 0.7, -0.2];
                Link::new(a.map(s), v.map(c), b.map(s), [0.1, -0.4, 0.9].map(c))
            })
            .collect();
        let pts: Vec<[f64; 3]> = points.iter().map(|q| q.map(s)).collect();
        let n = pts.len();
        let mut v = vec![0.0; n];
        batch::field(&pts, &links, &p, &mut v);
        let mut g = vec![(0.0, [0.0; 3]); n];
        batch::field_gradient(&pts, &links, &p, &mut g);
        let mut d = vec![[0.0; 3]; n];
        batch::danger_vector(&pts, &links, &p, &mut d);
        for i in 0..n {
            let (v1, g1) = batch::field_gradient_at(&pts[i], &links, &p);
            let what = format!("scale 2^{k}, speeds 2^{j}, point {i}");
            assert_eq!(
                v[i].to_bits(),
                batch::field_at(&pts[i], &links, &p).to_bits(),
                "{what}"
            );
            assert_eq!(
                (g[i].0.to_bits(), bits(&g[i].1)),
                (v1.to_bits(), bits(&g1)),
                "{what}"
            );
            assert_eq!(
                bits(&d[i]),
                bits(&batch::danger_vector_at(&pts[i], &links, &p)),
                "{what}"
            );
            assert!(
                !v[i].is_nan() && v[i] >= 0.0 && g1.iter().all(|x| !x.is_nan()),
                "{what}"
            );
        }
    }
}

/// A point 1e145 from a unit link at rest, 1e-25 rad off the link's normal
/// plane: the kernel rescales its term, and the gradient (-1e-290, -1e-315
/// in y, z) is subnormal in z once scaled back, where the danger vector's z
/// (-1e-170) is not. The batch must not take the scaled-back gradient's
/// direction: it has `danger_vector_at`'s bits (which scales from m·2^e),
/// here -v times the unit vector from the link's middle to the point.
#[test]
fn batch_danger_vector_keeps_a_component_the_scaled_back_gradient_loses() {
    let links = [Link::new([0.0; 3], [0.0; 3], [1.0, 0.0, 0.0], [0.0; 3])];
    let p = Params::default();
    let r = [0.5, 1e145, 1e120];
    let pts = [r; 5];
    let mut d = [[0.0; 3]; 5];
    batch::danger_vector(&pts, &links, &p, &mut d);
    let want = batch::danger_vector_at(&r, &links, &p);
    for di in &d {
        assert_eq!(
            di.map(f64::to_bits),
            want.map(f64::to_bits),
            "{di:?} {want:?}"
        );
    }
    let v = batch::field_at(&r, &links, &p);
    assert!((want[1] / -v - 1.0).abs() < 1e-15, "{want:?}");
    assert!((want[2] / (-v * 1e-25) - 1.0).abs() < 1e-15, "{want:?}");
    assert_eq!(want[0], 0.0);
}
