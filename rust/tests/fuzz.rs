//! Fuzzing the kernel over random finite inputs (proptest).
//!
//! Inputs span extreme magnitudes (1e-12 … 1e6 per coordinate, mixed with
//! exact zeros and O(1) values), zero-length and axis-aligned links, links at
//! rest, equal / parallel / antiparallel velocities, and field points at the
//! ends of a link, on it, on the line through it, and next to it. For every
//! case:
//!
//! * nothing panics and nothing is NaN: values are finite or +inf, gradients
//!   are finite;
//! * a value is +inf exactly when the point lies on a link, decided by an
//!   exact (expansion-arithmetic) predicate on the float64 inputs;
//! * values are ≥ 0 for γ ≥ 1 (to rounding: −1e-13 of k1 I1 + k2 γ I2 + k2 |I3|,
//!   as γ I2 + I3 cancels exactly behind a link moving along its axis), and
//!   |I3| ≤ I2 (Cauchy–Schwarz);
//! * the f64 and Dual3 paths give bit-identical values;
//! * a batch gives bit-identical results whole, cut into chunks, per point,
//!   and on rayon pools of 1 and 2 threads.
//!
//! `PROPTEST_CASES=N cargo test --release --test fuzz` runs a deeper fuzz.

use dangerfield::batch;
use dangerfield::kernel::{link_field, link_integrals, Link, Params};
use dangerfield::real::Dual3;
use proptest::prelude::*;

mod common;
use common::{add, lerp, scale};

/// The proptest configuration of this file's properties.
fn cases(default: u32) -> proptest::test_runner::Config {
    common::cases(default, 0x0DA6_E4F1_E1D0)
}

// ---------------------------------------------------------------------------
// exact predicate "r lies on the segment [ra, rb]" (Shewchuk expansions)
// ---------------------------------------------------------------------------

fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let bb = s - a;
    (s, (a - (s - bb)) + (b - bb))
}

fn two_prod(a: f64, b: f64) -> (f64, f64) {
    let p = a * b;
    (p, a.mul_add(b, -p)) // mul_add is correctly rounded (software if need be)
}

/// The exact sum of `terms`, as a non-overlapping expansion (Grow-Expansion).
fn expansion(terms: &[f64]) -> Vec<f64> {
    let mut e: Vec<f64> = Vec::new();
    for &b in terms {
        let mut q = b;
        let mut h = Vec::with_capacity(e.len() + 1);
        for &ei in &e {
            let (s, err) = two_sum(q, ei);
            if err != 0.0 {
                h.push(err);
            }
            q = s;
        }
        if q != 0.0 {
            h.push(q);
        }
        e = h;
    }
    e
}

/// Sign of the exact sum (the sign of the largest component of the expansion).
fn exact_sign(terms: &[f64]) -> i32 {
    match expansion(terms).last() {
        None => 0,
        Some(&x) if x > 0.0 => 1,
        Some(_) => -1,
    }
}

/// a − b exactly, as (hi, lo).
fn diff(a: f64, b: f64) -> [f64; 2] {
    let (s, e) = two_sum(a, -b);
    [s, e]
}

/// Exact products of two two-term numbers, pushed as terms (sign ±1).
fn push_prod(out: &mut Vec<f64>, a: [f64; 2], b: [f64; 2], sign: f64) {
    for x in a {
        for y in b {
            let (p, e) = two_prod(x, y);
            out.push(sign * p);
            out.push(sign * e);
        }
    }
}

/// Is r on the closed segment [ra, rb] in exact arithmetic?
fn on_segment(r: &[f64; 3], ra: &[f64; 3], rb: &[f64; 3]) -> bool {
    let d: Vec<[f64; 2]> = (0..3).map(|i| diff(r[i], ra[i])).collect();
    let e: Vec<[f64; 2]> = (0..3).map(|i| diff(rb[i], ra[i])).collect();
    if e.iter().all(|x| x[0] == 0.0 && x[1] == 0.0) {
        return d.iter().all(|x| x[0] == 0.0 && x[1] == 0.0);
    }
    for (i, j) in [(1, 2), (2, 0), (0, 1)] {
        let mut t = Vec::new();
        push_prod(&mut t, d[i], e[j], 1.0);
        push_prod(&mut t, d[j], e[i], -1.0);
        if exact_sign(&t) != 0 {
            return false;
        }
    }
    let mut de = Vec::new();
    let mut ee_minus_de = Vec::new();
    for i in 0..3 {
        push_prod(&mut de, d[i], e[i], 1.0);
        push_prod(&mut ee_minus_de, e[i], e[i], 1.0);
        push_prod(&mut ee_minus_de, d[i], e[i], -1.0);
    }
    exact_sign(&de) >= 0 && exact_sign(&ee_minus_de) >= 0
}

#[test]
fn exact_predicate_self_check() {
    let (ra, rb) = ([0.1, 0.2, 0.3], [0.7, -0.5, 1.9]);
    assert!(on_segment(&ra, &ra, &rb) && on_segment(&rb, &ra, &rb));
    assert!(on_segment(
        &[1.0, 2.0, 3.0],
        &[0.0, 0.0, 0.0],
        &[2.0, 4.0, 6.0]
    ));
    assert!(!on_segment(
        &[1.0, 2.0, 3.0 + 4e-16],
        &[0.0, 0.0, 0.0],
        &[2.0, 4.0, 6.0]
    ));
    assert!(!on_segment(
        &[3.0, 6.0, 9.0],
        &[0.0, 0.0, 0.0],
        &[2.0, 4.0, 6.0]
    ));
    assert!(on_segment(
        &[0.0, 0.0, 1e-12],
        &[0.0, 0.0, -1e6],
        &[0.0, 0.0, 1e6]
    ));
    // 0.1 + 0.2 ≠ 0.3 in binary: the rounded midpoint is off the line.
    assert!(!on_segment(
        &[0.5, 0.30000000000000004, 0.0],
        &[0.0, 0.1, 0.0],
        &[1.0, 0.5, 0.0]
    ));
}

// ---------------------------------------------------------------------------
// input generators
// ---------------------------------------------------------------------------

/// A coordinate: 0, ±10^[-12, 6], or O(1).
fn coord() -> BoxedStrategy<f64> {
    prop_oneof![
        1 => Just(0.0),
        3 => (-12.0f64..6.0, any::<bool>()).prop_map(|(e, neg)| if neg { -(10f64.powf(e)) } else { 10f64.powf(e) }),
        2 => -2.0f64..2.0,
    ]
    .boxed()
}

fn vec3() -> BoxedStrategy<[f64; 3]> {
    prop::array::uniform3(coord()).boxed()
}

/// (ra, rb): general, zero-length, tiny, or axis-aligned.
fn link_ends() -> BoxedStrategy<([f64; 3], [f64; 3])> {
    prop_oneof![
        4 => (vec3(), vec3()),
        1 => vec3().prop_map(|a| (a, a)),
        1 => (vec3(), vec3(), -14.0f64..-9.0).prop_map(|(a, d, e)| {
            let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            let d = if n > 0.0 { scale(&d, 10f64.powf(e) / n) } else { [10f64.powf(e), 0.0, 0.0] };
            (a, add(&a, &d))
        }),
        2 => (vec3(), coord(), 0usize..3).prop_map(|(a, x, k)| {
            let mut b = a;
            b[k] = x;
            (a, b)
        }),
    ]
    .boxed()
}

/// (va, vb): rest, one end at rest, equal, (anti)parallel, general.
fn link_velocities() -> BoxedStrategy<([f64; 3], [f64; 3])> {
    prop_oneof![
        1 => Just(([0.0; 3], [0.0; 3])),
        1 => vec3().prop_map(|v| ([0.0; 3], v)),
        1 => vec3().prop_map(|v| (v, [0.0; 3])),
        1 => vec3().prop_map(|v| (v, v)),
        2 => (vec3(), prop_oneof![Just(-1.0), Just(2.0), Just(-0.5), -3.0f64..3.0])
            .prop_map(|(v, c)| (v, scale(&v, c))),
        4 => (vec3(), vec3()),
    ]
    .boxed()
}

#[derive(Clone, Debug)]
struct LinkIn {
    ra: [f64; 3],
    va: [f64; 3],
    rb: [f64; 3],
    vb: [f64; 3],
}

impl LinkIn {
    fn link(&self) -> Link {
        Link::new(self.ra, self.va, self.rb, self.vb)
    }
}

fn link_in() -> BoxedStrategy<LinkIn> {
    prop_oneof![
        5 => (link_ends(), link_velocities()).prop_map(|((ra, rb), (va, vb))| LinkIn { ra, va, rb, vb }),
        // Moving along its own axis: behind it cos φ = −1 and γI2 + I3 = (γ − 1) I2.
        1 => (link_ends(), coord(), coord()).prop_map(|((ra, rb), a, b)| {
            let e = [rb[0] - ra[0], rb[1] - ra[1], rb[2] - ra[2]];
            LinkIn { ra, va: scale(&e, a), rb, vb: scale(&e, b) }
        }),
    ]
    .boxed()
}

/// A field point relative to a link: anywhere, at an end, on it (exactly or
/// rounded), on the line through it beyond an end, or off it by a tiny step.
fn point_for(l: &LinkIn) -> BoxedStrategy<[f64; 3]> {
    let (ra, rb) = (l.ra, l.rb);
    prop_oneof![
        3 => vec3(),
        1 => Just(ra),
        1 => Just(rb),
        2 => prop_oneof![Just(0.5), Just(0.25), Just(0.75), Just(0.125), 0.0f64..1.0]
            .prop_map(move |t| lerp(&ra, &rb, t)),
        1 => prop_oneof![Just(-1.0), Just(2.0), Just(1.5), -3.0f64..4.0]
            .prop_map(move |t| lerp(&ra, &rb, t)),
        2 => (0.0f64..1.0, vec3(), -30.0f64..0.0).prop_map(move |(t, d, e)| {
            let p = lerp(&ra, &rb, t);
            let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            if n == 0.0 {
                p
            } else {
                let scale_len = (0..3).map(|i| (rb[i] - ra[i]).abs().max(p[i].abs())).fold(1e-12, f64::max);
                add(&p, &scale(&d, scale_len * 10f64.powf(e) / n))
            }
        }),
    ]
    .boxed()
}

fn params() -> impl Strategy<Value = Params> {
    (
        prop_oneof![Just(0.0), Just(1.0), 0.0f64..10.0],
        prop_oneof![Just(0.0), Just(1.0), 0.0f64..10.0],
        prop_oneof![Just(1.0), 1.0f64..5.0],
        any::<bool>(),
    )
        .prop_map(|(k1, k2, gamma, length_weighted)| Params {
            k1,
            k2,
            gamma,
            length_weighted,
        })
}

fn case() -> impl Strategy<Value = (LinkIn, [f64; 3])> {
    link_in().prop_flat_map(|l| {
        let p = point_for(&l);
        (Just(l), p)
    })
}

// ---------------------------------------------------------------------------
// one link, one point
// ---------------------------------------------------------------------------

/// 1e-13 of the size of the terms of one link's field, k1 I1 + k2 γ I2 +
/// k2 |I3|: γ I2 + I3 ≥ 0 cancels to rounding behind a link moving along its
/// axis (cos φ = −1, γ = 1), so "≥ 0" holds to rounding, not exactly
/// (observed: −2e-15 of this scale; I2 and I3 are accurate to ~1e-12).
fn sign_slack(l: &LinkIn, r: &[f64; 3], p: &Params) -> f64 {
    let link = l.link();
    let [i1, i2, i3] = link_integrals::<f64>(&link, r);
    let w = if p.length_weighted { link.len } else { 1.0 };
    if w == 0.0 {
        return 0.0; // the link contributes an exact 0
    }
    let scale = (p.k1 * i1 + p.k2 * p.gamma * i2 + p.k2 * i3.abs()) * w;
    scale * 1e-13
}

fn check_one(l: &LinkIn, r: &[f64; 3], p: &Params) -> Result<(), TestCaseError> {
    let link = l.link();
    let on = on_segment(r, &l.ra, &l.rb);
    let [i1, i2, i3] = link_integrals::<f64>(&link, r);
    let [d1, d2, d3] = link_integrals::<Dual3>(&link, r);
    for (k, (x, d)) in [(i1, d1), (i2, d2), (i3, d3)].iter().enumerate() {
        prop_assert!(
            !x.is_nan() && !d.v.is_nan(),
            "I{} is NaN: {} / {}",
            k + 1,
            x,
            d.v
        );
        prop_assert!(
            x.to_bits() == d.v.to_bits(),
            "I{}: f64 {} vs Dual3 {}",
            k + 1,
            x,
            d.v
        );
        prop_assert!(
            d.g.iter().all(|g| g.is_finite()),
            "∇I{} not finite: {:?}",
            k + 1,
            d.g
        );
        prop_assert!(*x > f64::NEG_INFINITY, "I{} = -inf", k + 1);
    }
    if on {
        prop_assert!(i1 == f64::INFINITY, "point on link but I1 = {}", i1);
        let moving_here = !(l.va == [0.0; 3] && l.vb == [0.0; 3]);
        prop_assert!(
            i2 == if moving_here { f64::INFINITY } else { 0.0 },
            "on link: I2 = {}",
            i2
        );
        prop_assert!(i3 == 0.0, "on link: I3 = {}", i3);
    } else {
        prop_assert!(
            i1.is_finite() && i2.is_finite() && i3.is_finite(),
            "off link but I = {:?}",
            [i1, i2, i3]
        );
        prop_assert!(i1 > 0.0, "I1 = {} <= 0", i1);
        prop_assert!(i2 >= 0.0, "I2 = {} < 0", i2);
        // |I3| ≤ I2 exactly; a few ulps of slack for the rounding of each.
        prop_assert!(
            i3.abs() <= i2 * (1.0 + 1e-13),
            "|I3| = {} > I2 = {}",
            i3.abs(),
            i2
        );
    }

    let v = link_field::<f64>(&link, r, p);
    let dv = link_field::<Dual3>(&link, r, p);
    prop_assert!(!v.is_nan(), "field NaN");
    prop_assert!(
        v.to_bits() == dv.v.to_bits(),
        "field f64 {} vs Dual3 {}",
        v,
        dv.v
    );
    let weighted_zero = p.length_weighted && link.len == 0.0;
    if on && !weighted_zero {
        prop_assert!(v == f64::INFINITY, "point on link, field {}", v);
    } else {
        prop_assert!(v.is_finite(), "field {} off link", v);
        prop_assert!(dv.g.iter().all(|g| g.is_finite()), "gradient {:?}", dv.g);
        let slack = sign_slack(l, r, p);
        prop_assert!(
            v >= -slack,
            "field {} < 0 (slack {}, gamma = {})",
            v,
            slack,
            p.gamma
        );
    }
    Ok(())
}

proptest! {
    #![proptest_config(cases(4000))]

    #[test]
    fn fuzz_one_link((l, r) in case(), p in params()) {
        check_one(&l, &r, &p)?;
    }
}

// ---------------------------------------------------------------------------
// batches: several links, many points
// ---------------------------------------------------------------------------

fn bits(x: &[f64]) -> Vec<u64> {
    x.iter().map(|v| v.to_bits()).collect()
}
fn bits_g(x: &[(f64, [f64; 3])]) -> Vec<[u64; 4]> {
    x.iter()
        .map(|(v, g)| [v.to_bits(), g[0].to_bits(), g[1].to_bits(), g[2].to_bits()])
        .collect()
}
fn bits_v(x: &[[f64; 3]]) -> Vec<[u64; 3]> {
    x.iter()
        .map(|g| [g[0].to_bits(), g[1].to_bits(), g[2].to_bits()])
        .collect()
}

struct Out {
    f: Vec<f64>,
    g: Vec<(f64, [f64; 3])>,
    dv: Vec<[f64; 3]>,
}

fn run_all(pts: &[[f64; 3]], links: &[Link], p: &Params) -> Out {
    let n = pts.len();
    let mut f = vec![0.0; n];
    let mut g = vec![(0.0, [0.0; 3]); n];
    let mut dv = vec![[0.0; 3]; n];
    batch::field(pts, links, p, &mut f);
    batch::field_gradient(pts, links, p, &mut g);
    batch::danger_vector(pts, links, p, &mut dv);
    Out { f, g, dv }
}

fn run_chunked(pts: &[[f64; 3]], links: &[Link], p: &Params, cut: usize) -> Out {
    let mut o = Out {
        f: Vec::new(),
        g: Vec::new(),
        dv: Vec::new(),
    };
    for c in pts.chunks(cut.max(1)) {
        let part = run_all(c, links, p);
        o.f.extend(part.f);
        o.g.extend(part.g);
        o.dv.extend(part.dv);
    }
    o
}

fn pool(n: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .unwrap()
}

fn check_batch(
    ls: &[LinkIn],
    pts: &[[f64; 3]],
    p: &Params,
    cut: usize,
) -> Result<(), TestCaseError> {
    let links: Vec<Link> = ls.iter().map(LinkIn::link).collect();
    let whole = run_all(pts, &links, p);
    // Per point, in link order: the definition of the batch result.
    for (i, r) in pts.iter().enumerate() {
        let mut acc = 0.0;
        for l in &links {
            acc += link_field::<f64>(l, r, p);
        }
        prop_assert!(
            acc.to_bits() == whole.f[i].to_bits(),
            "point {}: {} vs batch {}",
            i,
            acc,
            whole.f[i]
        );
        prop_assert!(batch::field_at(r, &links, p).to_bits() == acc.to_bits());
        let on_any = ls
            .iter()
            .zip(&links)
            .any(|(li, l)| on_segment(r, &li.ra, &li.rb) && !(p.length_weighted && l.len == 0.0));
        let (v, g) = whole.g[i];
        prop_assert!(
            !v.is_nan() && g.iter().all(|x| x.is_finite()),
            "point {}: {} {:?}",
            i,
            v,
            g
        );
        prop_assert!(
            v.to_bits() == acc.to_bits(),
            "gradient path value {} vs {}",
            v,
            acc
        );
        prop_assert!(whole.dv[i].iter().all(|x| x.is_finite()));
        if on_any {
            prop_assert!(v == f64::INFINITY && g == [0.0; 3] && whole.dv[i] == [0.0; 3]);
        } else {
            prop_assert!(v.is_finite(), "point {}: field {}", i, v);
            let slack: f64 = ls.iter().map(|l| sign_slack(l, r, p)).sum();
            prop_assert!(v >= -slack, "point {}: field {} (slack {})", i, v, slack);
        }
    }
    let chunked = run_chunked(pts, &links, p, cut);
    let one = pool(1).install(|| run_all(pts, &links, p));
    let two = pool(2).install(|| run_all(pts, &links, p));
    for (name, o) in [
        ("chunked", &chunked),
        ("1 thread", &one),
        ("2 threads", &two),
    ] {
        prop_assert!(bits(&o.f) == bits(&whole.f), "field differs: {}", name);
        prop_assert!(
            bits_g(&o.g) == bits_g(&whole.g),
            "gradient differs: {}",
            name
        );
        prop_assert!(
            bits_v(&o.dv) == bits_v(&whole.dv),
            "danger vector differs: {}",
            name
        );
    }
    Ok(())
}

/// Points mostly in the region of the links, some on them.
fn batch_points(ls: &[LinkIn], n: usize, seed: u64) -> Vec<[f64; 3]> {
    let mut s = seed | 1;
    let mut rnd = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|i| {
            let l = &ls[i % ls.len()];
            match i % 11 {
                0 => l.ra,
                1 => lerp(&l.ra, &l.rb, 0.5),
                _ => {
                    let t = rnd() * 3.0 - 1.0;
                    let p = lerp(&l.ra, &l.rb, t);
                    let w = 10f64.powf(rnd() * 8.0 - 6.0);
                    [
                        p[0] + w * (rnd() - 0.5),
                        p[1] + w * (rnd() - 0.5),
                        p[2] + w * (rnd() - 0.5),
                    ]
                }
            }
        })
        .collect()
}

proptest! {
    #![proptest_config(cases(24))]

    /// Above the threading threshold (7 links × ≥ 4700 points > 2^15 pairs).
    #[test]
    fn batch_bit_identical_threaded(
        ls in prop::collection::vec(link_in(), 7),
        n in 4700usize..7000,
        cut in prop_oneof![Just(1usize), Just(255), Just(256), Just(257), 1usize..5000],
        seed in any::<u64>(),
        p in params(),
    ) {
        let pts = batch_points(&ls, n, seed);
        check_batch(&ls, &pts, &p, cut)?;
    }
}

proptest! {
    #![proptest_config(cases(300))]

    /// Small batches of arbitrary points, including empty ones and no links.
    #[test]
    fn batch_bit_identical_small(
        ls in prop::collection::vec(link_in(), 0..8),
        pts in prop::collection::vec(vec3(), 0..40),
        cut in 1usize..7,
        p in params(),
    ) {
        let mut pts = pts;
        for l in &ls {
            pts.push(l.ra);
            pts.push(l.rb);
            pts.push(lerp(&l.ra, &l.rb, 0.5));
        }
        check_batch(&ls, &pts, &p, cut)?;
    }
}

/// The robot-like case at full size, deterministic: 7 links × 20 000 points.
#[test]
fn batch_bit_identical_robot() {
    let ls: Vec<LinkIn> = (0..7)
        .map(|i| {
            let a = i as f64 * 0.9;
            let b = a + 0.9;
            LinkIn {
                ra: [0.3 * a.cos(), 0.3 * a.sin(), 0.1 * i as f64],
                rb: [0.3 * b.cos(), 0.3 * b.sin(), 0.1 * (i + 1) as f64],
                va: [0.0, 0.2 * i as f64, -0.1],
                vb: [0.1, 0.2 * (i + 1) as f64, 0.3],
            }
        })
        .collect();
    let pts = batch_points(&ls, 20_000, 0x9E37_79B9_7F4A_7C15);
    let p = Params {
        k1: 1.0,
        k2: 0.5,
        gamma: 2.0,
        length_weighted: false,
    };
    check_batch(&ls, &pts, &p, 1000).unwrap();
}

/// Regression (found by this fuzz before the far-field series): I2's closed
/// form Ω²J0 − Im[…]/h cancels by a factor ~(Ω ρ / σ)² when the speed varies
/// much along a link that is short next to the distance of the point
/// (Ω = |v_b − v_a|/L large); I2 came out 0, or below |I3| with the field
/// negative. Reference: composite Gauss–Legendre (smooth at these distances).
#[test]
fn i2_short_link_fast_varying_velocity() {
    // (L, v_a, v_b, point); reference: Gauss–Legendre (|v| has its kink, if
    // any, at t = ½, a panel boundary).
    let cases = [
        (
            1e-9,
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
            [0.0, -0.9730278550800694, -0.7158250554413634],
        ),
        (
            1e-6,
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
            [0.0, -0.9730278550800694, -0.7158250554413634],
        ),
        (1e-4, [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]),
        (1e-1, [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.05, -10.0, 3.0]),
        (
            1e-9,
            [0.0, 762785.8550843416, 0.0],
            [0.0, 0.0, 55191.164546279615],
            [0.0, -1.0, 0.0],
        ),
    ];
    let mut worst: f64 = 0.0;
    for (len, va, vb, r) in cases {
        let link = Link::new([0.0; 3], va, [len, 0.0, 0.0], vb);
        let i2 = link_integrals::<f64>(&link, &r)[1];
        let reference = gl_i2(&link, &r);
        let err = (i2 - reference).abs() / reference;
        eprintln!("L = {len:e}: I2 = {i2:e}, reference {reference:e}, relative error {err:.1e}");
        worst = worst.max(err);
    }
    assert!(worst < 1e-12, "I2 relative error {worst:e}");
}

/// ∫₀¹ |v|/|x|² dt by 64-panel 8-node Gauss–Legendre (smooth integrands only).
fn gl_i2(l: &Link, r: &[f64; 3]) -> f64 {
    const X: [f64; 4] = [
        0.1834346424956498,
        0.525_532_409_916_329,
        0.7966664774136267,
        0.9602898564975363,
    ];
    const W: [f64; 4] = [
        0.362_683_783_378_362,
        0.3137066458778873,
        0.2223810344533745,
        0.1012285362903763,
    ];
    let n = 64;
    let mut acc = 0.0;
    for k in 0..n {
        for j in 0..8 {
            let (x, w) = if j < 4 {
                (-X[j], W[j])
            } else {
                (X[j - 4], W[j - 4])
            };
            let t = (k as f64 + 0.5 + 0.5 * x) / n as f64;
            let p = lerp(&l.ra, &l.rb, t);
            let v = lerp(&l.va, &l.vb, t);
            let d = [r[0] - p[0], r[1] - p[1], r[2] - p[2]];
            let rho2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
            acc += 0.5 * w / n as f64 * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt() / rho2;
        }
    }
    acc
}
