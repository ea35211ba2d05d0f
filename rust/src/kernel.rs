//! Closed-form integrals of eq. (12) for one link and one field point.
//!
//! Notation (docs/derivation.md has the derivation): the link runs from r_a to
//! r_b, e = r_b − r_a, L = |e|, û = e/L. The field point r has its foot on the
//! line through the link at arc coordinate ξ0 = (r − r_a)·û and lies at the
//! perpendicular distance h. In the arc coordinate s = ξ − ξ0 measured from
//! the foot, |x|² = s² + h² on s ∈ [s0, s1], s0 = −ξ0, s1 = L − ξ0, and the
//! speed is σ(s) = √(Ω²(s − s_v)² + κ²) with Ω = |v_b − v_a|/L, κ the least
//! speed on the line through the link and s_v where it is reached. Then
//!
//!   I1 = (1/L) ∫ ds/√(s²+h²),  I2 = (1/L) ∫ σ/(s²+h²) ds,
//!   I3 = (1/L) ∫ (α + β s + γ s²)/(s²+h²)^{3/2} ds.
//!
//! Every function is generic over [`Real`]: with `f64` it gives values, with
//! [`Dual3`] the exact gradient with respect to r.

use std::ops::Mul;
use std::sync::OnceLock;

use crate::dd;
use crate::geometry::{axpy, cross, dot, norm, sub};
use crate::real::{exponent, ln1p_lanes, scalbn, Dual3, Lanes, Mask, Num, Real};

/// Points farther than this many link lengths from the link's midpoint use
/// the far-field series for I2 and I3.
pub(crate) const FAR_RATIO: f64 = 8.0;
/// Terms of the far-field series: at FAR_RATIO each term is ≤ 16⁻ᵏ of the first.
pub const FAR_TERMS: usize = 16;

// The thresholds between regimes. Each is named once, here, with its
// reason; the scalar kernel and the vector lanes (batch/simd.rs,
// batch/simd/grad.rs) all read it from here, so that a change reaches
// every path.

/// The plain cross product d × e (d = r − r_a) is taken for h·L where
/// |d × e|² > CROSS_TRUSTED·|d|²L², i.e. h > |d|/10: its rounding error,
/// about eps·|d|·L, is then at most 10 eps of h·L. Nearer to the line the
/// compensated product is used (dd.rs).
pub(crate) const CROSS_TRUSTED: f64 = 0.01;
/// Where the velocity at the foot is below FOOT_SPEED·(|v_a| + |v_b|) it is
/// the small difference of large numbers, and I2 and I3 divide it by h: it
/// is recomputed from the exact differences in double-double.
pub(crate) const FOOT_SPEED: f64 = 1e-3;
/// Where κ² ≤ KAPPA_NEGLIGIBLE·Ω²(h² + s_v²) the least speed κ changes the
/// speed σ = √(Ω²(s − s_v)² + κ²) at the point's distance from where it
/// vanishes by at most 5e-18 relative, below half an ulp: σ = Ω|s − s_v|
/// is then taken exactly (`abs_linear_integral`).
pub(crate) const KAPPA_NEGLIGIBLE: f64 = 1e-17;
/// κ is at least KAPPA_FLOOR·|v_b − v_a|: an exactly vanishing κ makes σ
/// not analytic, while one this far below every scale of the problem
/// leaves the integrals unchanged to double precision and keeps one closed
/// form valid.
pub(crate) const KAPPA_FLOOR: f64 = 1e-20;
/// atan(u)/u is summed as 1 − u²/3 + u⁴/5 − u⁶/7 where |u| < ATAN_SERIES:
/// the first term left out, u⁸/9, is below 1.2e-25, and dividing atan(u) by
/// h there would lose digits (and, in the gradient, cancel like 1/u²).
pub(crate) const ATAN_SERIES: f64 = 1e-3;
/// The recurrence of the speed moments stops once two terms in a row
/// contribute less than MOMENT_QUIET of the first on |τ| ≤ ½: below an ulp
/// of the sum.
const MOMENT_QUIET: f64 = 1e-18;

/// The magnitudes at which the closed forms are evaluated as written: a
/// point's larger distance from a link's ends and a link's largest velocity
/// component in [2⁻¹⁰⁰, 2¹⁰⁰] (m, m/s). Their squares, cubes and the products
/// of a few of them stay far inside the floating-point range there; the
/// closed forms hold to 2^±160 m and 2^±200 m/s at least (measured), and
/// the margin is left for the ratios of the problem itself (a point 10⁻²⁰
/// link lengths from a link). Outside it the problem is rescaled by powers
/// of two first, which is exact (docs/derivation.md §13).
pub(crate) const SCALE_MAX: f64 = (1u128 << 100) as f64;
pub(crate) const SCALE_MIN: f64 = 1.0 / SCALE_MAX;
/// A link shorter than this fraction of the point's larger end distance is
/// evaluated as a point source at its midpoint: the two fields differ by
/// (L/ρ)² ≤ 2⁻⁴⁰⁰ of the value, while L² and 1/L² leave the range.
pub(crate) const SHORT_LINK: f64 = SCALE_MIN * SCALE_MIN;

/// A point nearer than this fraction of a link's length to the link (but
/// not on it) has the link cut into pieces for which it is not (`split`):
/// the products of the closed forms (h² ρ0 ρ1, …) underflow below about
/// 10⁻¹⁴⁰ link lengths.
pub(crate) const NEAR_LINK: f64 = SCALE_MIN;

/// Whether the closed forms take as written a point at distances ρ0, ρ1
/// from the ends of a link of length L and at `near` from the link (h
/// where the foot is inside, else the smaller ρ); else `rescaled` takes
/// it. NaN is rejected. The vector lanes make the cheaper [`lanes_take`],
/// which implies it, and hand the lanes it rejects to the scalar kernel.
#[inline(always)]
pub(crate) fn as_written(link: &Link, rho0: f64, rho1: f64, near: f64) -> bool {
    // In range, and not short: max ρ · SHORT_LINK ≤ L is max ρ ≤ L / SHORT_LINK
    // exactly (powers of two, max ρ ≥ SCALE_MIN), folded into `far_max`.
    let in_range = rho0 <= link.far_max && rho1 <= link.far_max && SCALE_MIN <= rho0.max(rho1);
    // On the link (near = 0) the closed forms report the singular point.
    let not_near = near == 0.0 || link.near_floor <= near;
    in_range && not_near
}

/// The `near` of [`as_written`]: h where the foot is inside, else min(ρ0, ρ1).
#[inline(always)]
pub(crate) fn nearness(h: f64, rho0: f64, rho1: f64, foot_inside: bool) -> f64 {
    if foot_inside {
        h
    } else {
        rho0.min(rho1)
    }
}

/// The test the vector lanes make in place of [`as_written`]: cheaper, and
/// it implies it for a link of length in [[`LANE_MIN_LEN`], 2⁹⁹]
/// (`Link::in_lanes`) and a lane whose plain cross product the lanes trust
/// (h > ρ0/10; they hand the others over anyway): ρ0 in [`floor`, 2⁹⁹],
/// `floor` = 2⁻⁹⁶ L ([`LANE_NEAR`]). For then h > ρ0/10 and ρ1 ≥ h give
/// ρ1 > ρ0/10; ρ0 + ρ1 ≥ L gives max ρ ≥ L/2 ≥ 2⁻¹⁰⁰; ρ1 ≤ ρ0 + L ≤ 2¹⁰⁰;
/// max ρ · 2⁻²⁰⁰ ≤ 2⁻¹⁰⁰ ≤ L; and the point's distance from the link (h,
/// or the smaller ρ) is at least 2⁻¹⁰⁰ L: below L/2 a ρ0 ≥ 2⁻⁹⁶ L, ρ1 >
/// L/2, h > ρ0/10; above it ρ1 > L/20.
#[inline(always)]
pub(crate) fn lanes_take<L: Lanes>(rho0: L, floor: L) -> L::Mask {
    floor.le(rho0).and(rho0.le(L::splat(LANE_MAX)))
}
/// See [`lanes_take`].
pub(crate) const LANE_NEAR: f64 = 16.0 * NEAR_LINK;
pub(crate) const LANE_MIN_LEN: f64 = 2.0 * SCALE_MIN;
pub(crate) const LANE_MAX: f64 = 0.5 * SCALE_MAX;

/// Whether a link's speed, its largest end velocity component (read
/// without squaring, which would underflow), is in the range of
/// [`as_written`] (a link at rest always is).
#[inline(always)]
pub(crate) fn speed_as_written<L: Lanes>(va: &[L; 3], vb: &[L; 3]) -> L::Mask {
    let max = |a: L, b: L| L::select(a.lt(b), b, a);
    let m = va
        .iter()
        .chain(vb)
        .fold(L::splat(0.0), |m, c| max(m, c.abs_bits()));
    let s = L::select(m.eq(L::splat(0.0)), L::splat(1.0), m);
    L::splat(SCALE_MIN).le(s).and(s.le(L::splat(SCALE_MAX)))
}

/// Per-link quantities that do not depend on the field point.
#[derive(Clone, Debug)]
pub struct Link {
    // In the order of the rows `from_setup` copies them from.
    pub ra: [f64; 3],
    pub va: [f64; 3],
    pub rb: [f64; 3],
    pub vb: [f64; 3],
    /// r_b − r_a exactly, as double-double.
    pub(crate) e_dd: [dd::DD; 3],
    pub(crate) e: [f64; 3],
    pub len: f64,
    pub(crate) u: [f64; 3],
    /// v_b − v_a exactly, and its direction.
    pub(crate) w_dd: [dd::DD; 3],
    pub(crate) w_hat: [f64; 3],
    /// What the near field's closed forms read ([`near_integrals`]): 1/L,
    /// the velocity gradient ω, Ω and κ², σ ± a at both ends, …
    pub(crate) near: NearK<f64>,
    /// What the far field's series reads of it besides e and L.
    pub(crate) far: FarLink<f64>,
    /// ∫₀¹ |v| dt for a zero-length link (0 for the others, which do not
    /// need it per point).
    pub(crate) mean_speed: f64,
    pub(crate) at_rest: bool,
    /// The link's speed is in the range of `speed_as_written`.
    pub(crate) speed_as_written: bool,
    /// What a point's geometry and regime tests read besides the ends.
    pub(crate) geom: GeomK<f64>,
    /// The bounds of [`as_written`]: min(SCALE_MAX, L / SHORT_LINK) on the
    /// distances from the ends, L · NEAR_LINK on the distance from the link.
    pub(crate) far_max: f64,
    pub(crate) near_floor: f64,
    /// Speed moments for the far-field series, computed on first use.
    pub(crate) moments: OnceLock<[f64; FAR_TERMS + 1]>,
}

/// |a| also where a·a would underflow or overflow (scaled by a power of
/// two there; elsewhere the bits of [`norm`]).
#[inline(always)]
fn norm_in_range(a: &[f64; 3]) -> f64 {
    let n2 = dot(a, a);
    if (f64::MIN_POSITIVE..f64::INFINITY).contains(&n2) {
        return n2.sqrt();
    }
    let m = a[0].abs().max(a[1].abs()).max(a[2].abs());
    if m == 0.0 || m.is_nan() {
        return m;
    }
    let e = exponent(m);
    scalbn(norm(&a.map(|c| scalbn(c, -e))), e)
}

/// ∫ ds/√(s²+h²) over the segment for a field point: ln1p(2L/gap) with the
/// gap of [`triangle_gap_l`] over a common denominator, so that one division
/// gives 2L/gap: gap = [h²(d0 + d1) + 2(max(s0,0) + max(−s1,0)) d0 d1]/(d0 d1),
/// d_i = ρ_i + |s_i|. Every term is non-negative: nothing cancels. One
/// source for the scalar kernel and the lanes, over [`Num`].
#[inline(always)]
pub(crate) fn point_potential<C: Lanes, T: Num<C>>(
    len: C,
    rho0: T,
    rho1: T,
    s0: T,
    s1: T,
    h2: T,
) -> T {
    let d0 = rho0 + s0.abs();
    let d1 = rho1 + s1.abs();
    let m = (s0.max0() + (-s1).max0()) * 2.0;
    let d01 = d0 * d1;
    (d01 * (len * C::splat(2.0)) / (h2 * (d0 + d1) + m * d01)).ln_1p()
}

/// ln(m1/m0) for positive m0, m1 given their difference m1 − m0, accurate
/// both when the ratio is near 1 and when it is far from it.
/// One source for the scalar kernel and the lanes (over [`Num`]), with one
/// `ln_1p`: its argument and the sign of its result are selected.
#[inline(always)]
pub(crate) fn ln_ratio<C: Lanes, T: Num<C>>(m0: T, m1: T, diff: T) -> T {
    let up = m1.val().ge(m0.val());
    let y = (T::sel(up, diff, -diff) / T::sel(up, m0, m1)).ln_1p();
    T::sel(up, y, -y)
}

/// The r-independent constants of links that [`Link`] keeps, for one link
/// (`L = f64`, [`Link::new`]) or several in vector lanes (batch/simd.rs,
/// `links_chunk`): the same IEEE operations either way, every branch a
/// select, so a link set up in a lane has the bits of `Link::new`.
pub(crate) struct Setup<L> {
    /// r_b − r_a exactly, as hi + lo.
    pub e_hi: [L; 3],
    pub e_lo: [L; 3],
    pub e: [L; 3],
    pub len: L,
    pub inv_len: L,
    pub u: [L; 3],
    pub omega_vec: [L; 3],
    /// γ₃ = −û·ω and û·v_a, the link's parts of I3's coefficients (§4).
    pub gam: L,
    pub u_va: L,
    /// v_b − v_a exactly, as hi + lo.
    pub w_hi: [L; 3],
    pub w_lo: [L; 3],
    pub w_hat: [L; 3],
    /// |v_a| and |v_b|.
    pub na: L,
    pub nb: L,
    pub omega: L,
    pub kappa: L,
    pub sp0: L,
    pub sm0: L,
    pub sp1: L,
    pub sm1: L,
    pub omega2_j0: L,
    pub inv_omega: L,
}

/// `dd::two_diff` in lanes: a − b = hi + lo exactly.
#[inline(always)]
fn two_diff_l<L: Lanes>(a: L, b: L) -> (L, L) {
    let s = a - b;
    let bb = s - a;
    let err = (a - (s - bb)) - (b + bb);
    (s, err)
}

/// `dd::diff3` in lanes: a − b = hi + lo exactly, per coordinate.
#[inline(always)]
fn two_diff3_l<L: Lanes>(a: &[L; 3], b: &[L; 3]) -> ([L; 3], [L; 3]) {
    let d = [
        two_diff_l(a[0], b[0]),
        two_diff_l(a[1], b[1]),
        two_diff_l(a[2], b[2]),
    ];
    ([d[0].0, d[1].0, d[2].0], [d[0].1, d[1].1, d[2].1])
}

/// `x / y` where `0 < y`, else 0 (a reciprocal of a length that may vanish).
#[inline(always)]
fn ratio_or_0<L: Lanes>(x: L, y: L) -> L {
    L::select(L::splat(0.0).lt(y), x / y, L::splat(0.0))
}

/// (σ + a, σ − a) with σ = √(a² + k²), the small one as k²/(large one) so
/// that neither cancels; and σ.
#[inline(always)]
fn hyp_pm<L: Lanes>(a: L, k: L) -> (L, L, L) {
    let zero = L::splat(0.0);
    let s = (a * a + k * k).sqrt();
    // s + |a| is s + a for a ≥ 0 and s − a otherwise, with the same rounding.
    let large = s + a.abs_bits();
    let small = ratio_or_0(k * k, large);
    let pos = zero.le(a);
    (
        L::select(pos, large, small),
        L::select(pos, small, large),
        s,
    )
}

/// ρ0 + ρ1 − L for a point at distances ρ0, ρ1 from the ends of a segment of
/// length L, whose foot has arc coordinates s0, s1 relative to the ends and
/// whose perpendicular distance squared is h2. Each term is non-negative, so
/// nothing cancels: ρ − |s| = h²/(ρ + |s|) and
/// |s0| + |s1| − L = 2 max(s0, 0) + 2 max(−s1, 0). Over `Lanes`: for one
/// link (`mean_speed`) or in lanes (`setup`).
#[inline(always)]
fn triangle_gap_l<L: Lanes>(rho0: L, rho1: L, s0: L, s1: L, h2: L) -> L {
    let zero = L::splat(0.0);
    let abs = |x: L| L::select(x.lt(zero), -x, x);
    let max0 = |x: L| L::select(zero.lt(x), x, zero);
    h2 / (rho0 + abs(s0)) + h2 / (rho1 + abs(s1)) + (max0(s0) + max0(-s1)) * L::splat(2.0)
}

/// The constants of links from their ends and end velocities.
#[inline(always)]
pub(crate) fn setup<L: Lanes>(ra: [L; 3], va: [L; 3], rb: [L; 3], vb: [L; 3]) -> Setup<L> {
    let zero = L::splat(0.0);
    let (e_hi, e_lo) = two_diff3_l(&rb, &ra);
    let e = [e_hi[0] + e_lo[0], e_hi[1] + e_lo[1], e_hi[2] + e_lo[2]];
    let len = norm(&e);
    // Reciprocals once, multiplications after (zero where L or |w| is).
    let one = L::splat(1.0);
    let inv_len = ratio_or_0(one, len);
    let u = [e[0] * inv_len, e[1] * inv_len, e[2] * inv_len];
    let (w_hi, w_lo) = two_diff3_l(&vb, &va);
    let w = w_hi;
    let wn = norm(&w);
    let (na, nb) = (norm(&va), norm(&vb));

    // The velocity along the line, v(ξ) = v_a + ξ ω: least speed κ at ξ_v.
    // An exactly vanishing κ makes σ = Ω|s − s_v|, which is not analytic;
    // a κ far below every length scale of the problem leaves the integral
    // unchanged to double precision and keeps one closed form valid.
    let inv_wn = ratio_or_0(one, wn);
    let wh = [w[0] * inv_wn, w[1] * inv_wn, w[2] * inv_wn];
    let moving = zero.lt(wn).and(zero.lt(len));
    let c = cross(&va, &wh);
    let least = norm(&c);
    let floor = wn * L::splat(KAPPA_FLOOR);
    // max(least, floor) as f64::max gives it (least may be NaN on overflow).
    let kappa = L::select(moving, L::select(floor.lt(least), least, floor), na);
    let omega = L::select(moving, wn * inv_len, zero);
    let omega_vec = [
        L::select(moving, w[0] * inv_len, zero),
        L::select(moving, w[1] * inv_len, zero),
        L::select(moving, w[2] * inv_len, zero),
    ];
    // a at the ends: Ω(0 − ξ_v) = v_a·ŵ and Ω(L − ξ_v) = v_b·ŵ.
    let (a0, a1) = (dot(&va, &wh), dot(&vb, &wh));
    let (sp0, sm0, sa) = hyp_pm(a0, kappa);
    let (sp1, sm1, sb) = hyp_pm(a1, kappa);
    // ∫₀¹ dt/|v| is the potential of the "velocity segment" v_a → v_b seen
    // from the origin: the closed form of I1, ln1p(2|w|/gap). End speeds
    // sa, sb are consistent with the regularised κ (an end at rest then has
    // speed κ, not 0, and the closed form stays finite).
    let gap = triangle_gap_l(sa, sb, a0, a1, kappa * kappa);
    let j0 = ln1p_lanes(one / gap * (wn * L::splat(2.0)));
    Setup {
        e_hi,
        e_lo,
        e,
        len,
        inv_len,
        gam: -dot(&u, &omega_vec),
        u_va: dot(&u, &va),
        u,
        omega_vec,
        w_hi,
        w_lo,
        w_hat: wh,
        na,
        nb,
        omega,
        kappa,
        sp0,
        sm0,
        sp1,
        sm1,
        omega2_j0: L::select(moving, omega * j0, zero),
        inv_omega: ratio_or_0(one, omega),
    }
}

impl Link {
    pub fn new(ra: [f64; 3], va: [f64; 3], rb: [f64; 3], vb: [f64; 3]) -> Link {
        Link::from_setup(&[ra, va, rb, vb], &setup::<f64>(ra, va, rb, vb), |x| *x)
    }

    /// Its [`speed_moments`], computed on first use.
    #[inline]
    pub(crate) fn speed_moments(&self) -> &[f64; FAR_TERMS + 1] {
        self.moments
            .get_or_init(|| link_moments(&self.va, &self.vb))
    }

    /// Whether the vector lanes evaluate this link (else every point goes
    /// to the scalar kernel): its length in [[`LANE_MIN_LEN`], [`LANE_MAX`]]
    /// (so not a point source), and its speed in range.
    #[inline(always)]
    pub(crate) fn in_lanes(&self) -> bool {
        (LANE_MIN_LEN..=LANE_MAX).contains(&self.len) && self.speed_as_written
    }

    /// The link of these ends and end velocities from their [`Setup`], of
    /// which `lane` picks this link's lane.
    #[inline(always)]
    pub(crate) fn from_setup<L: Lanes>(
        row: &[[f64; 3]; 4],
        s: &Setup<L>,
        lane: impl Fn(&L) -> f64,
    ) -> Link {
        let f3 = |a: &[L; 3]| [lane(&a[0]), lane(&a[1]), lane(&a[2])];
        let dd3 = |hi: &[L; 3], lo: &[L; 3]| {
            let (hi, lo) = (f3(hi), f3(lo));
            [
                dd::DD {
                    hi: hi[0],
                    lo: lo[0],
                },
                dd::DD {
                    hi: hi[1],
                    lo: lo[1],
                },
                dd::DD {
                    hi: hi[2],
                    lo: lo[2],
                },
            ]
        };
        let (len, na, nb, inv_len) = (lane(&s.len), lane(&s.na), lane(&s.nb), lane(&s.inv_len));
        let [ra, va, rb, vb] = *row;
        Link {
            ra,
            va,
            rb,
            vb,
            e_dd: dd3(&s.e_hi, &s.e_lo),
            e: f3(&s.e),
            len,
            u: f3(&s.u),
            w_dd: dd3(&s.w_hi, &s.w_lo),
            w_hat: f3(&s.w_hat),
            near: NearK::from_setup(s).map(&lane),
            far: FarLink::new(&va, &vb, &f3(&s.e)),
            // Per point only a zero-length link needs it (point_source); the
            // far-field moments compute it once themselves.
            mean_speed: if len == 0.0 {
                mean_speed(&va, &vb)
            } else {
                0.0
            },
            at_rest: na == 0.0 && nb == 0.0,
            speed_as_written: speed_as_written(&va, &vb),
            geom: GeomK::new(&ra, &rb, len, inv_len, na, nb),
            far_max: SCALE_MAX.min(len / SHORT_LINK),
            near_floor: len * NEAR_LINK,
            moments: OnceLock::new(),
        }
    }
}

/// ∫₀¹ |v_a + t (v_b − v_a)| dt in closed form, for one link (`f64`) or
/// the links in lanes (their speed moments, [`speed_moments`]).
#[inline(always)]
fn mean_speed<L: Lanes>(va: &[L; 3], vb: &[L; 3]) -> L {
    let zero = L::splat(0.0);
    let w = sub(vb, va);
    let wn = norm(&w);
    let (na, nb) = (norm(va), norm(vb));
    let wh = [w[0] / wn, w[1] / wn, w[2] / wn];
    // ∫₀¹ √(A t² + B t + C) dt = [(2At + B)√Q]/(4A) + κ²/2 ∫ dt/√Q.
    let c = cross(va, &wh);
    let kap = norm(&c);
    let gap = triangle_gap_l(na, nb, dot(va, &wh), dot(vb, &wh), kap * kap);
    let sum = [va[0] + vb[0], va[1] + vb[1], va[2] + vb[2]];
    // ∫ dt/√Q, I1's potential of the "velocity segment" seen from the origin.
    let pot = ln1p_lanes(L::splat(1.0) / gap * (L::splat(2.0) * wn));
    let turning = L::select(kap.gt(zero), L::splat(0.5) * kap * kap * pot / wn, zero);
    let v =
        L::splat(0.5) * na + dot(&wh, vb) * dot(&wh, &sum) / (L::splat(2.0) * (na + nb)) + turning;
    L::select(wn.eq(zero), na, v)
}

/// What the closed forms need of the field point, each with its gradient.
#[derive(Clone, Copy)]
pub(crate) struct Geometry<T> {
    pub s0: T,
    pub s1: T,
    pub h: T,
    pub rho0: T,
    pub rho1: T,
    /// Perpendicular vector from the line to the point, |n| = h.
    pub n: [T; 3],
    /// n·v_f and v_f·ŵ, v_f the velocity at the foot of the perpendicular.
    pub alpha: T,
    pub beta_re: T,
}

/// The point's geometry (§2) as plain numbers, from which
/// [`seeded_geometry`] makes the [`Geometry`]: as the scalar kernel computes
/// it (`geometry`, with the compensated cross product and foot velocity where
/// they are needed) or the lanes (`simd::integrals_block`, which leave the
/// lanes that need them to the scalar kernel).
pub(crate) struct Frame<C> {
    /// r − r_a and r − r_b.
    pub dv: [C; 3],
    pub d1v: [C; 3],
    /// n, h = |n|, ρ0 = |r − r_a|, ρ1 = |r − r_b| and the foot velocity v_f.
    pub n: [C; 3],
    pub h: C,
    pub rho0: C,
    pub rho1: C,
    pub vf: [C; 3],
}

/// The [`Geometry`] of a [`Frame`], each quantity seeded with its gradient
/// (§7): ∇s0 = ∇s1 = −û, ∇h = n/h, ∇ρ_i = (r − r_i)/ρ_i, ∇n = I − ûûᵀ,
/// ∇(n·v_f) = (I − ûûᵀ) v_f + (n·ω) û and ∇(v_f·ŵ) = Ω û. On the line
/// (h = 0) the direction n/h is seeded as zero, and so is r − r_i over
/// ρ_i = 0. One source for the scalar kernel and the lanes, over [`Num`];
/// `u`, `w_hat`: û and ŵ.
#[inline(always)]
pub(crate) fn seeded_geometry<C: Lanes, T: Num<C>>(
    f: &Frame<C>,
    u: &[C; 3],
    w_hat: &[C; 3],
    k: &NearK<C>,
) -> Geometry<T> {
    // (Functions, not closures: in the lanes a closure is compiled without
    // the caller's target features and may be left out of line.)
    #[inline(always)]
    fn over<C: Lanes>(x: &[C; 3], d: C) -> [C; 3] {
        let zero = C::splat(0.0);
        let pos = d.gt(zero);
        [
            C::select(pos, x[0] / d, zero),
            C::select(pos, x[1] / d, zero),
            C::select(pos, x[2] / d, zero),
        ]
    }
    #[inline(always)]
    fn proj<C: Lanes>(u: &[C; 3], i: usize) -> [C; 3] {
        let mut g = [-u[i] * u[0], -u[i] * u[1], -u[i] * u[2]];
        g[i] = g[i] + C::splat(1.0);
        g
    }
    let Frame {
        ref dv,
        ref d1v,
        ref n,
        h,
        rho0,
        rho1,
        ref vf,
    } = *f;
    let mu = [-u[0], -u[1], -u[2]];
    let uvf = dot(vf, u);
    let n_om = dot(n, &k.omega_vec);
    let alpha_g = [
        vf[0] - uvf * u[0] + n_om * u[0],
        vf[1] - uvf * u[1] + n_om * u[1],
        vf[2] - uvf * u[2] + n_om * u[2],
    ];
    let om = k.speed.om;
    Geometry {
        alpha: T::seeded(dot(n, vf), alpha_g),
        beta_re: T::seeded(dot(vf, w_hat), [om * u[0], om * u[1], om * u[2]]),
        s0: T::seeded(-dot(dv, u), mu),
        s1: T::seeded(-dot(d1v, u), mu),
        h: T::seeded(h, over(n, h)),
        rho0: T::seeded(rho0, over(dv, rho0)),
        rho1: T::seeded(rho1, over(d1v, rho1)),
        n: [
            T::seeded(n[0], proj(u, 0)),
            T::seeded(n[1], proj(u, 1)),
            T::seeded(n[2], proj(u, 2)),
        ],
    }
}

impl<T: Real> Geometry<T> {
    /// The point's distance from the link, as [`as_written`] reads it.
    #[inline(always)]
    fn near(&self) -> f64 {
        let inside = self.s0.val() <= 0.0 && self.s1.val() >= 0.0;
        nearness(self.h.val(), self.rho0.val(), self.rho1.val(), inside)
    }
}

/// What the scalar kernel's numbers add to [`Real`]: the powers of two of
/// the rescaled range (§13), value and gradient scaled apart.
pub trait Seed: Real {
    /// The value times 2^e, its gradient times 2^(e + de).
    fn ldexp(self, e: i32, de: i32) -> Self;
    /// a·2^ea + b·2^eb (their gradients a further 2^da, 2^db) as m·2^e
    /// (its gradient a further 2^de), formed in range: (m, e, de).
    fn sum_scaled(a: Term<Self>, b: Term<Self>) -> Term<Self>;
}
impl Seed for f64 {
    fn ldexp(self, e: i32, _de: i32) -> Self {
        scalbn(self, e)
    }
    fn sum_scaled(a: Term<f64>, b: Term<f64>) -> Term<f64> {
        let (m, e) = sum_in_range(a.m, a.e, b.m, b.e);
        Term { m, e, de: 0 }
    }
}
impl Seed for Dual3 {
    fn ldexp(self, e: i32, de: i32) -> Self {
        Dual3::new(scalbn(self.v, e), self.g.map(|c| scalbn(c, e + de)))
    }
    fn sum_scaled(a: Term<Dual3>, b: Term<Dual3>) -> Term<Dual3> {
        let (v, e) = sum_in_range(a.m.v, a.e, b.m.v, b.e);
        let (g, eg) = sum3_in_range(a.m.g, a.e + a.de, b.m.g, b.e + b.de);
        Term {
            m: Dual3::new(v, g),
            e,
            de: eg - e,
        }
    }
}

/// a·2^ea + b·2^eb as m·2^e with m in range: both scaled to the larger
/// one's exponent, so the sum rounds once (and, where both exponents are 0
/// and the terms normal, has the bits of a + b).
#[inline]
pub(crate) fn sum_in_range(a: f64, ea: i32, b: f64, eb: i32) -> (f64, i32) {
    if !(a.is_finite() && b.is_finite()) {
        return (scalbn(a, ea) + scalbn(b, eb), 0);
    }
    if b == 0.0 {
        return (a, ea);
    }
    if a == 0.0 {
        return (b, eb);
    }
    let e = (exponent(a.abs()) + ea).max(exponent(b.abs()) + eb);
    (scalbn(a, ea - e) + scalbn(b, eb - e), e)
}

/// [`sum_in_range`] for three components, given one common exponent (the
/// largest; the others' mantissas scaled to it).
#[inline]
pub(crate) fn sum3_in_range(a: [f64; 3], ea: i32, b: [f64; 3], eb: i32) -> ([f64; 3], i32) {
    let s = [0, 1, 2].map(|i| sum_in_range(a[i], ea, b[i], eb));
    let e = s
        .iter()
        .filter(|(m, _)| *m != 0.0)
        .map(|&(_, e)| e)
        .max()
        .unwrap_or(0);
    (s.map(|(m, ei)| scalbn(m, ei - e)), e)
}

/// The link constants [`rounded`] reads, one link's (`f64`) or the links'
/// in lanes.
pub(crate) struct RoundedLink<'a, L> {
    pub ra: &'a [L; 3],
    pub rb: &'a [L; 3],
    pub e: &'a [L; 3],
    pub inv_l2: L,
    pub va: &'a [L; 3],
    /// v_b − v_a.
    pub wv: &'a [L; 3],
}

/// A point's geometry against a link in plain rounded arithmetic, before
/// any correction: d = r − r_a, d1 = r − r_b, c = d × e (|c| = h·L) and the
/// velocity at the foot, v_f = v_a + t0 (v_b − v_a) with t0 = d·e/L².
pub(crate) struct Rounded<L> {
    pub dv: [L; 3],
    pub d1v: [L; 3],
    pub c: [L; 3],
    pub vf: [L; 3],
}

/// The [`Rounded`] geometry of the point `r`: one source for the scalar
/// kernel (`geometry`, which then corrects c and v_f where they are not to
/// be trusted) and the lanes (`simd::integrals_block`, which leave those
/// lanes to it).
#[inline(always)]
pub(crate) fn rounded<L: Lanes>(k: &RoundedLink<L>, r: &[L; 3]) -> Rounded<L> {
    let dv = sub(r, k.ra);
    let t0 = dot(&dv, k.e) * k.inv_l2;
    Rounded {
        d1v: sub(r, k.rb),
        c: cross(&dv, k.e),
        vf: axpy(k.va, t0, k.wv),
        dv,
    }
}

/// Whether the rounded c = d × e gives h·L to a few eps (`CROSS_TRUSTED`).
#[inline(always)]
pub(crate) fn cross_trusted<L: Lanes>(c: &[L; 3], dv: &[L; 3], len: L) -> L::Mask {
    dot(c, c).gt(L::splat(CROSS_TRUSTED) * dot(dv, dv) * len * len)
}

/// n = (e × c)/L², the perpendicular from the line to the point.
#[inline(always)]
pub(crate) fn foot_normal<L: Lanes>(e: &[L; 3], c: &[L; 3], inv_l2: L) -> [L; 3] {
    cross(e, c).map(|x| x * inv_l2)
}

#[inline(always)]
fn geometry<T: Seed>(link: &Link, r: &[f64; 3]) -> Geometry<T> {
    // The rounded differences: the exact ones (`dd::diff3`, whose hi + lo
    // rounds to them) only where the two rare paths below need them.
    let Rounded { dv, d1v, c, mut vf } = rounded(
        &RoundedLink {
            ra: &link.ra,
            rb: &link.rb,
            e: &link.e,
            inv_l2: link.geom.inv_l2,
            va: &link.va,
            wv: &link.far.wv,
        },
        r,
    );
    // |d × e| = h L. Its rounding error is eps·|d|·L, negligible unless
    // h ≪ |d|; there the compensated product is needed (see dd.rs).
    let c = if cross_trusted(&c, &dv, link.len) {
        c
    } else {
        dd::cross(&dd::diff3(r, &link.ra), &link.e_dd)
    };
    let nvec = foot_normal(&link.e, &c, link.geom.inv_l2);
    let h = norm_in_range(&c) * link.near.inv_len;
    let rho0 = norm_in_range(&dv);
    let rho1 = norm_in_range(&d1v);
    // Next to the point where the link's velocity vanishes v_f is the small
    // difference of large numbers, and I2, I3 depend on it divided by h:
    // recompute it from the exact differences in double-double there.
    if norm(&vf) < link.geom.foot_speed {
        let t0dd =
            dd::dot3(&dd::diff3(r, &link.ra), &link.e_dd).div(dd::dot3(&link.e_dd, &link.e_dd));
        for ((v, w), a) in vf.iter_mut().zip(&link.w_dd).zip(&link.va) {
            *v = t0dd.mul(*w).add(dd::DD::from(*a)).to_f64();
        }
    }
    let frame = Frame {
        dv,
        d1v,
        n: nvec,
        h,
        rho0,
        rho1,
        vf,
    };
    seeded_geometry(&frame, &link.u, &link.w_hat, &link.near)
}

/// a·b for a point's vector `a` and a link's `b`, over [`Num`]. (A
/// function, not a closure: in the lanes a closure is compiled without the
/// caller's target features.)
#[inline(always)]
pub(crate) fn dot_c<C: Lanes, T: Num<C>>(a: &[T; 3], b: &[C; 3]) -> T {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The three integrals of eq. (12), (I1, I2, I3), for one link and one point.
///
/// A point on the link (h = 0 with the foot inside, or at an end) is a
/// singular point: I1 = +inf, I2 = +inf if the link moves (0 at rest), and
/// I3, whose sign is undefined there, is reported as 0.
#[inline]
pub fn link_integrals<T: Seed>(link: &Link, r: &[f64; 3]) -> [T; 3] {
    integrals_scaled::<T>(link, r).map(Term::value)
}

/// The integrals, each as a [`Term`]: e = de = 0 where [`as_written`] takes
/// them (the closed forms' bits), else as `rescaled` left them.
#[inline(always)]
fn integrals_scaled<T: Seed>(link: &Link, r: &[f64; 3]) -> [Term<T>; 3] {
    match integrals_as_written::<T>(link, r) {
        Some(i) => i.map(Term::plain),
        None => rescaled(link, r),
    }
}

/// The integrals where [`as_written`] takes the point (a zero-length link
/// in range is a point source); None where `rescaled` must.
#[inline(always)]
fn integrals_as_written<T: Seed>(link: &Link, r: &[f64; 3]) -> Option<[T; 3]> {
    if !link.speed_as_written {
        return None;
    }
    if link.len == 0.0 {
        let d = sub(r, &link.ra);
        let far = d[0].abs().max(d[1].abs()).max(d[2].abs());
        return (far == 0.0 || (SCALE_MIN..=SCALE_MAX).contains(&far))
            .then(|| point_source(link, r));
    }
    let g = geometry::<T>(link, r);
    if !as_written(link, g.rho0.val(), g.rho1.val(), g.near()) {
        return None;
    }
    Some(segment_integrals(link, r, g))
}

/// [`link_integrals`] outside the range of [`as_written`]: the same
/// problem with positions scaled by 2^−p and speeds by 2^−q, so that the
/// largest coordinate difference and the largest speed component lie in
/// [1, 2), a link too short for its distance taken as a point source, and
/// a point too near the link taken by `split`; I1 is 2^−p times the
/// result, I2 and I3 2^(q−2p) times theirs, every gradient a further 2^−p.
/// Every scaling is by a power of two: exact until it is scaled back, which
/// rounds once (docs/derivation.md §13).
#[cold]
fn rescaled<T: Seed>(link: &Link, r: &[f64; 3]) -> [Term<T>; 3] {
    // Only a link with a length is cut into pieces (`split`).
    let may_split = link.len != 0.0;
    let p = position_exponent(r, &link.ra, &link.rb);
    let q = exponent(
        link.va
            .iter()
            .chain(&link.vb)
            .fold(0.0, |m, c| c.abs().max(m)),
    );
    let pos = |x: &[f64; 3]| x.map(|c| scalbn(c, -p));
    let vel = |x: &[f64; 3]| x.map(|c| scalbn(c, -q));
    let (r, ra, rb, va, vb) = (
        pos(r),
        pos(&link.ra),
        pos(&link.rb),
        vel(&link.va),
        vel(&link.vb),
    );
    let far = norm(&sub(&r, &ra)).max(norm(&sub(&r, &rb)));
    let i = if norm(&sub(&rb, &ra)) < SHORT_LINK * far {
        let m = mid(&ra, &rb);
        point_source(&Link::new(m, va, m, vb), &r).map(Term::plain)
    } else {
        let link = Link::new(ra, va, rb, vb);
        let g = geometry::<T>(&link, &r);
        let near = g.near();
        if may_split && near > 0.0 && near < NEAR_LINK * link.len {
            split(&link, &r, &g)
        } else {
            segment_integrals(&link, &r, g).map(Term::plain)
        }
    };
    let [i1, i2, i3] = i;
    [
        i1.scaled(-p, -p),
        i2.scaled(q - 2 * p, -p),
        i3.scaled(q - 2 * p, -p),
    ]
}

/// A point at δ from a link, δ < [`NEAR_LINK`]·L (in the range of
/// [`as_written`] otherwise): the integrals over the normalised parameter
/// are sums over pieces, ∫₀¹ = Σ ∫_{t_i}^{t_{i+1}}, each piece in its own
/// parameter times t_{i+1} − t_i. The pieces are cut at arc distances
/// ±δ·2^(96 j) from the point's nearest point on the link (the foot, or the
/// nearer end), so that every piece is at least 2⁻⁹⁶ of its length away
/// from the point. They are laid out from that nearest point as seen from
/// r (−n for the foot, r_a − r or r_b − r for an end, each accurate to its
/// own size), so that r itself becomes the origin and nothing near it
/// cancels. At most 2·12 pieces.
#[cold]
fn split<T: Seed>(link: &Link, r: &[f64; 3], g: &Geometry<T>) -> [Term<T>; 3] {
    let len = link.len;
    let (s0, s1) = (g.s0.val(), g.s1.val());
    let u = link.u;
    // The anchor: its position from r, its arc coordinate from r_a, and
    // the span of the link in arc coordinates from it.
    let (anchor, xi, lo, hi) = if s0 <= 0.0 && s1 >= 0.0 {
        let n = [g.n[0].val(), g.n[1].val(), g.n[2].val()];
        ([-n[0], -n[1], -n[2]], -s0, s0, s1)
    } else if g.rho0.val() <= g.rho1.val() {
        (sub(&link.ra, r), 0.0, 0.0, len)
    } else {
        (sub(&link.rb, r), len, -len, 0.0)
    };
    let delta = g.near();
    let t = xi * link.near.inv_len;
    let w = link.far.wv;
    let v_anchor = [
        link.va[0] + t * w[0],
        link.va[1] + t * w[1],
        link.va[2] + t * w[2],
    ];
    let om = link.near.omega_vec;
    let at = |sigma: f64| {
        let x = [0, 1, 2].map(|i| anchor[i] + sigma * u[i]);
        let v = [0, 1, 2].map(|i| v_anchor[i] + sigma * om[i]);
        (x, v)
    };
    // Cuts lo < −δ 2^(96 j) < … < −δ < δ < … < δ 2^(96 j) < hi.
    const GROW: f64 = (1u128 << 96) as f64;
    let mut cuts = [0.0f64; 28];
    let mut n = 0;
    let mut d = delta;
    while d < -lo && n < 12 {
        d *= GROW;
        n += 1;
    }
    cuts[0] = lo;
    let mut k = 1;
    let mut d = delta;
    let mut below = [0.0f64; 12];
    for b in below.iter_mut().take(n) {
        *b = -d;
        d *= GROW;
    }
    for &b in below[..n].iter().rev() {
        cuts[k] = b;
        k += 1;
    }
    let mut d = delta;
    while d < hi && k < cuts.len() - 1 {
        cuts[k] = d;
        k += 1;
        d *= GROW;
    }
    cuts[k] = hi;
    let origin = [0.0; 3];
    let mut sum = [Term::plain(T::cst(0.0)); 3];
    for pair in cuts[..=k].windows(2) {
        let (a, b) = (at(pair[0]), at(pair[1]));
        let piece = Link::new(a.0, a.1, b.0, b.1);
        let weight = (pair[1] - pair[0]) * link.near.inv_len;
        // No piece is near (by its cuts), so it is not split again; it may
        // be rescaled, and its terms overflow alone (summed in range).
        for (s, i) in sum.iter_mut().zip(integrals_scaled::<T>(&piece, &origin)) {
            *s = T::sum_scaled(*s, i.times(weight));
        }
    }
    sum
}

/// The exponent p of the largest coordinate difference between r and the
/// ends, 2^p ≤ max |r − r_end|∞ < 2^(p+1), without overflow.
fn position_exponent(r: &[f64; 3], ra: &[f64; 3], rb: &[f64; 3]) -> i32 {
    let largest = |s: f64| {
        (0..3).fold(0.0f64, |m, i| {
            let (x, a, b) = (s * r[i], s * ra[i], s * rb[i]);
            m.max((x - a).abs()).max((x - b).abs())
        })
    };
    let m = largest(1.0);
    if m.is_finite() {
        exponent(m)
    } else {
        // A difference of coordinates near ±f64::MAX overflows; a quarter
        // of each does not.
        exponent(largest(0.25)) + 2
    }
}

/// [`link_integrals`] for a segment, in the range of [`as_written`].
#[inline(always)]
fn segment_integrals<T: Seed>(link: &Link, r: &[f64; 3], g: Geometry<T>) -> [T; 3] {
    let len = link.len;
    let (s0, s1, rho0, rho1) = (g.s0, g.s1, g.rho0, g.rho1);
    let foot_inside = s0.val() <= 0.0 && s1.val() >= 0.0;
    if rho0.val() == 0.0 || rho1.val() == 0.0 || (g.h.val() == 0.0 && foot_inside) {
        let inf = T::cst(f64::INFINITY);
        let i2 = if link.at_rest { T::cst(0.0) } else { inf };
        return [inf, i2, T::cst(0.0)];
    }
    let h2 = g.h * g.h;
    let pot = point_potential(len, rho0, rho1, s0, s1, h2);
    let i1 = pot * link.near.inv_len;
    if link.at_rest {
        return [i1, T::cst(0.0), T::cst(0.0)];
    }
    let dc = sub(r, &link.geom.mid);
    if dot(&dc, &dc) >= link.geom.far2 {
        let dc = [
            T::seed(dc[0], [1.0, 0.0, 0.0]),
            T::seed(dc[1], [0.0, 1.0, 0.0]),
            T::seed(dc[2], [0.0, 0.0, 1.0]),
        ];
        let (i2, i3) = far_field(link, &dc);
        return [i1, i2, i3];
    }
    let q = NearPoint {
        g,
        h2,
        pot,
        foot_inside,
    };
    let turning = link.near.speed.om > 0.0;
    let (i2, i3) = near_integrals(&link.near, &q, true, turning, turning);
    [i1, i2, i3]
}

/// I2 and I3 far from the link, where the closed forms are differences of
/// terms larger than the result by (distance/L)²: with τ = t − ½ and d the
/// point relative to the link's midpoint, |x|² = ρ²(1 + p1 τ + p2 τ²), so
/// |x|^(−2α) = ρ^(−2α) Σ y_k τ^k, and
///
///   I2 = ρ⁻² Σ y_k(α=1) ∫ τ^k |v| dτ,
///   I3 = ρ⁻³ Σ y_k(α=3/2) ∫ τ^k (P0 + P1 τ + P2 τ²) dτ.
///
/// The speed moments ∫ τ^k |v| dτ belong to the link (see `speed_moments`).
#[inline(always)]
fn far_field<T: Seed>(link: &Link, dc: &[T; 3]) -> (T, T) {
    far_series(dc, &link.e, link.len, &link.far, link.speed_moments())
}

/// What the far-field series needs of a link besides e and L, for one link
/// (`C = f64`, [`Link`]'s) or one link per lane (`C = V<N>`): the mean
/// velocity vm and the velocity difference wv = v_b − v_a of its ends,
/// e·vm and −e·wv.
#[derive(Clone, Copy, Debug)]
pub(crate) struct FarLink<C> {
    pub(crate) vm: [C; 3],
    pub(crate) wv: [C; 3],
    pub(crate) c1k: C,
    pub(crate) c2: C,
}

impl<C: Lanes> FarLink<C> {
    /// The constants of a link from its end velocities and e = r_b − r_a.
    #[inline(always)]
    pub(crate) fn new(va: &[C; 3], vb: &[C; 3], e: &[C; 3]) -> FarLink<C> {
        let vm = mid(va, vb);
        let wv = sub(vb, va);
        FarLink {
            c1k: dot(e, &vm),
            c2: -dot(e, &wv),
            vm,
            wv,
        }
    }
}

/// The series of [`far_field`] at `dc` (the point relative to the link's
/// midpoint) with the link's speed moments `mu`, (I2, I3): one source for
/// the scalar kernel and the lanes (`simd::far_field`), over [`Num`].
#[inline(always)]
pub(crate) fn far_series<C, T>(
    dc: &[T; 3],
    e: &[C; 3],
    len: C,
    link: &FarLink<C>,
    mu: &[C; FAR_TERMS + 1],
) -> (T, T)
where
    C: Lanes + Mul<f64, Output = C>,
    T: Num<C>,
{
    let rho2 = dc[0] * dc[0] + dc[1] * dc[1] + dc[2] * dc[2];
    let rho = rho2.sqrt();
    let inv = rho2.recip();
    let p1 = dot_c(dc, e) * inv * (-2.0);
    let p2 = inv * (len * len);
    let c0 = dot_c(dc, &link.vm);
    let c1 = dot_c(dc, &link.wv) - link.c1k;
    // y_{k+1} = [(−α − k) p1 y_k + (−2α − k + 1) p2 y_{k−1}]/(k + 1) for (1+p)^(−α).
    let (mut a_prev, mut a) = (T::c(0.0), T::c(1.0));
    let (mut b_prev, mut b) = (T::c(0.0), T::c(1.0));
    let mut s2 = T::c(0.0);
    let mut s3 = T::c(0.0);
    for k in 0..FAR_TERMS + 1 {
        s2 = s2 + a * mu[k];
        s3 = s3 + b * (c0 * TAU_MOMENT[k] + c1 * TAU_MOMENT[k + 1] + link.c2 * TAU_MOMENT[k + 2]);
        // α = 1: (−1 − k)/(k + 1) = −1. The constant factors are applied to
        // p1, p2 off the dependency chain through a and b.
        let a_next = -(a * p1 + a_prev * p2);
        let b_next = b * (p1 * FAR_B1[k]) + b_prev * (p2 * FAR_B2[k]);
        a_prev = a;
        a = a_next;
        b_prev = b;
        b = b_next;
    }
    (s2 * inv, s3 * inv / rho)
}

/// (−3/2 − k)/(k + 1) and (−2 − k)/(k + 1): the coefficients of the series'
/// recurrence for α = 3/2.
const FAR_B1: [f64; FAR_TERMS + 1] = far_coefficients(-1.5);
const FAR_B2: [f64; FAR_TERMS + 1] = far_coefficients(-2.0);

const fn far_coefficients(c: f64) -> [f64; FAR_TERMS + 1] {
    let mut m = [0.0; FAR_TERMS + 1];
    let mut k = 0;
    while k <= FAR_TERMS {
        m[k] = (c - k as f64) / (k as f64 + 1.0);
        k += 1;
    }
    m
}

/// 1/n (0 for n = 0).
const INV_INT: [f64; 66] = {
    let mut m = [0.0; 66];
    let mut n = 1;
    while n < 66 {
        m[n] = 1.0 / n as f64;
        n += 1;
    }
    m
};

/// ∫_{−½}^{½} τ^n dτ.
const TAU_MOMENT: [f64; FAR_TERMS + 3] = tau_moments();
/// ∫_{−½}^{½} τ^(2m) dτ (the odd moments vanish), as far as `speed_moments`
/// reads them: m < (64 + FAR_TERMS)/2 + 1.
const TAU_MOMENT_EVEN: [f64; (64 + FAR_TERMS) / 2 + 1] = {
    let all: [f64; 64 + FAR_TERMS + 2] = tau_moments();
    let mut m = [0.0; (64 + FAR_TERMS) / 2 + 1];
    let mut i = 0;
    while i < m.len() {
        m[i] = all[2 * i];
        i += 1;
    }
    m
};

const fn tau_moments<const N: usize>() -> [f64; N] {
    let mut m = [0.0; N];
    let mut n = 0;
    while n < N {
        if n % 2 == 0 {
            let mut p = 1.0;
            let mut i = 0;
            while i < n {
                p *= 0.5;
                i += 1;
            }
            m[n] = p / (n as f64 + 1.0);
        }
        n += 1;
    }
    m
}

/// What the geometry of a point against a link and the tests of its regime
/// read besides the link's ends, for one link (`C = f64`, [`Link`]'s) or one
/// link per lane (`C = V<N>`): formed once per link, by one source for both.
#[derive(Clone, Copy, Debug)]
pub(crate) struct GeomK<C> {
    /// 1/L² (zero for L = 0; 1/L and 1/Ω are in [`NearK`]): the kernel
    /// multiplies by these instead of dividing (a division costs as much as
    /// ten multiplications in the vector lanes of batch/simd.rs).
    pub(crate) inv_l2: C,
    /// The midpoint, and the squared distance from it at which a point is
    /// in the far field, (FAR_RATIO L)².
    pub(crate) mid: [C; 3],
    pub(crate) far2: C,
    /// FOOT_SPEED (|v_a| + |v_b|): below it the velocity at the foot is
    /// recomputed in double-double (the lanes leave such a point to the
    /// scalar kernel).
    pub(crate) foot_speed: C,
    /// 2⁻⁹⁶ L, the `floor` of [`lanes_take`] ([`LANE_NEAR`] L).
    pub(crate) lane_floor: C,
}

impl<C: Lanes> GeomK<C> {
    /// The constants of a link with ends `ra`, `rb`, length `len`, its
    /// reciprocal `inv_len` and end speeds `na`, `nb` (its [`Setup`]'s).
    #[inline(always)]
    pub(crate) fn new(ra: &[C; 3], rb: &[C; 3], len: C, inv_len: C, na: C, nb: C) -> GeomK<C> {
        GeomK {
            inv_l2: inv_len * inv_len,
            mid: mid(ra, rb),
            far2: (C::splat(FAR_RATIO) * len) * (C::splat(FAR_RATIO) * len),
            foot_speed: C::splat(FOOT_SPEED) * (na + nb),
            lane_floor: C::splat(LANE_NEAR) * len,
        }
    }
}

/// (a + b)/2, for one link's ends (`f64`) or the links' in lanes.
#[inline(always)]
pub(crate) fn mid<L: Lanes>(a: &[L; 3], b: &[L; 3]) -> [L; 3] {
    let half = L::splat(0.5);
    [
        half * (a[0] + b[0]),
        half * (a[1] + b[1]),
        half * (a[2] + b[2]),
    ]
}

/// μ_k = ∫_{−½}^{½} τ^k |v_m + τ w| dτ for k ≤ FAR_TERMS: the speed moments
/// of a link whose ends move at `va` and `vb` (v_m their mean, w = vb − va).
///
/// With A = |w|², B = v_m·w, C = |v_m|² (so |v|² = C + 2Bτ + Aτ²), by one
/// of two routes (docs/derivation.md §6):
///
/// * |v_m| ≥ 2|w|: the speed cannot vanish within two units of τ = 0, so its
///   Taylor series converges at least like 4⁻ʲ on the link. Its coefficients
///   follow from 2|v|²·|v|' = (|v|²)'·|v|, a three-term recurrence whose two
///   solutions both fall like (|w|/|v_m|)ʲ (stable), and are summed term by
///   term against ∫ τ^(j+k) dτ.
/// * otherwise: the moments follow from μ_0 = ∫|v| dτ (closed form,
///   `mean_speed`) by (k+2) A μ_k = [τ^(k−1)|v|³] − (2k+1) B μ_{k−1} −
///   (k−1) C μ_{k−2}. Its rounding errors grow like (|v_m|/|w|)^k < 2^k,
///   while the far-field series weighs μ_k by at most ~(k+1)² 8⁻ᵏ (its
///   poles lie at |τ| ≥ 8): each term's error stays below ~60 ε μ_0 (k+1)² 4⁻ᵏ.
#[inline(always)]
pub(crate) fn speed_moments<L: Lanes>(va: &[L; 3], vb: &[L; 3]) -> [L; FAR_TERMS + 1] {
    let zero = L::splat(0.0);
    let vm = mid(va, vb);
    let w = sub(vb, va);
    let (a, b, c) = (dot(&w, &w), dot(&vm, &w), dot(&vm, &vm));
    let series = c.ge(L::splat(4.0) * a);
    // The others of `series` have c = 0: at rest, every moment zero.
    let by_series = series.and(c.eq(zero).not());
    let by_recurrence = series.not();
    let mut mu = [zero; FAR_TERMS + 1];
    if by_series.any() {
        let m = moments_by_series(a, b, c, by_series);
        for (mu, m) in mu.iter_mut().zip(m) {
            *mu = L::select(by_series, m, zero);
        }
    }
    if by_recurrence.any() {
        let m = moments_by_recurrence(va, vb, a, b, c);
        for (mu, m) in mu.iter_mut().zip(m) {
            *mu = L::select(by_recurrence, m, *mu);
        }
    }
    mu
}

/// One link's [`speed_moments`] for [`Link::speed_moments`], out of line:
/// the scalar kernel needs them once a link, so the loops that ask for them
/// stay small. (The lanes' link-by-link fill, `simd::block_moments`, has
/// them inline instead, compiled with the lanes' instruction set.)
#[inline(never)]
pub(crate) fn link_moments(va: &[f64; 3], vb: &[f64; 3]) -> [f64; FAR_TERMS + 1] {
    speed_moments(va, vb)
}

/// [`speed_moments`] by the Taylor series of |v| (|v_m| ≥ 2|w|, v_m ≠ 0) in
/// the lanes of `lanes`. Each lane stops where its own terms fall quiet;
/// past that its coefficients are zero, and adding them to its sums (zero
/// until its first term) changes no bit: every lane has the bits of one
/// link's loop (`f64`).
#[inline(always)]
fn moments_by_series<L: Lanes>(a: L, b: L, c: L, lanes: L::Mask) -> [L; FAR_TERMS + 1] {
    const J: usize = 64;
    let zero = L::splat(0.0);
    let mut t = [zero; J];
    t[0] = c.sqrt();
    let (bc, ac) = (b / c, a / c);
    // c (j+1) t_{j+1} = b (1 − 2j) t_j + a (2 − j) t_{j−1}; coefficients
    // until their contribution on |τ| ≤ ½ is below 1e-18 of the first
    // for two in a row (at most ~30 terms for |v_m| ≥ 2|w|). The factors
    // of t_j, t_{j−1} depend on j only: off the chain from t_j to t_{j+1}.
    t[1] = bc * t[0];
    let quiet_below = L::splat(MOMENT_QUIET) * t[0];
    let mut used = 2;
    let mut active = lanes;
    // The lanes whose last term was quiet: a second in a row ends them.
    let mut quiet_once = <L::Mask as Mask>::none();
    let mut scale = 0.5;
    while used < J && active.any() {
        let j = used - 1;
        let jf = j as f64;
        let q = INV_INT[j + 1];
        let next = (bc * L::splat((1.0 - 2.0 * jf) * q)) * t[j]
            + (ac * L::splat((2.0 - jf) * q)) * t[j - 1];
        scale *= 0.5;
        let quiet = (next * L::splat(scale)).abs_bits().le(quiet_below);
        t[used] = L::select(active, next, zero);
        active = active.and(quiet.and(quiet_once).not());
        quiet_once = quiet.and(quiet_once.not());
        used += 1;
    }
    // μ_k = Σ_j t_j ν_{j+k}, where ν_n vanishes for odd n: only j of k's
    // parity contribute, summed from the small terms up (j descending).
    // With j outermost, each t_j goes to the moments of its parity at
    // once (ν_{j+k} = TAU_MOMENT_EVEN[(j + p)/2 + i] for k = 2i + p, p the
    // parity: contiguous in i, so the inner loop vectorises), and each
    // moment still adds its terms in the same order.
    const HALF: usize = FAR_TERMS / 2 + 1;
    let mut acc = [[zero; HALF]; 2];
    for j in (0..used).rev() {
        let par = j % 2;
        let tj = t[j];
        let nu = &TAU_MOMENT_EVEN[(j + par) / 2..(j + par) / 2 + HALF];
        for (a, n) in acc[par].iter_mut().zip(nu) {
            *a = *a + tj * L::splat(*n);
        }
    }
    std::array::from_fn(|k| acc[k % 2][k / 2])
}

/// [`speed_moments`] upwards from μ_0 (|v_m| < 2|w|, so A > 0).
#[inline(always)]
fn moments_by_recurrence<L: Lanes>(
    va: &[L; 3],
    vb: &[L; 3],
    a: L,
    b: L,
    c: L,
) -> [L; FAR_TERMS + 1] {
    let mut mu = [L::splat(0.0); FAR_TERMS + 1];
    let (sa, sb) = (norm(va), norm(vb));
    let (cube_lo, cube_hi) = (sa * sa * sa, sb * sb * sb);
    let inv_a = L::splat(1.0) / a;
    mu[0] = mean_speed(va, vb);
    let mut p = 1.0; // (½)^(k−1)
    for k in 1..FAR_TERMS + 1 {
        let sign = if (k - 1) % 2 == 0 { 1.0 } else { -1.0 };
        let mut rhs = L::splat(p) * cube_hi
            - L::splat(p * sign) * cube_lo
            - L::splat((2 * k + 1) as f64) * b * mu[k - 1];
        if k >= 2 {
            rhs = rhs - L::splat((k - 1) as f64) * c * mu[k - 2];
        }
        mu[k] = rhs * (inv_a * L::splat(INV_INT[k + 2]));
        p *= 0.5;
    }
    mu
}

/// What the near field's closed forms ([`near_integrals`]) read of a link
/// (its length is `speed.len`): one link's (`f64`, [`Link`]'s, also for a block of
/// points in lanes) or one link per lane (a block of links), from its
/// [`Setup`] by [`NearK::from_setup`] either way.
#[derive(Clone, Copy, Debug)]
pub(crate) struct NearK<C> {
    /// 1/L and 1/Ω (zero where L or Ω vanishes).
    pub inv_len: C,
    pub inv_omega: C,
    /// Velocity gradient along the link, ω = (v_b − v_a)/L (zero for L = 0).
    pub omega_vec: [C; 3],
    /// γ₃ = −û·ω and û·v_a (§4).
    pub gam: C,
    pub u_va: C,
    /// KAPPA_NEGLIGIBLE Ω², the factor of the vanishing-speed test.
    pub abs_thr: C,
    /// What the general closed form of I2 reads (Ω, κ², σ ± a at both ends,
    /// Ω² ∫ ds/σ, …): r-independent, computed without cancellation.
    pub speed: SpeedK<C>,
}

impl<C: Lanes> NearK<C> {
    /// The constants of a link's [`Setup`] (or of the links' in lanes).
    #[inline(always)]
    pub(crate) fn from_setup(s: &Setup<C>) -> NearK<C> {
        NearK {
            inv_len: s.inv_len,
            inv_omega: s.inv_omega,
            omega_vec: s.omega_vec,
            gam: s.gam,
            u_va: s.u_va,
            abs_thr: C::splat(KAPPA_NEGLIGIBLE) * s.omega * s.omega,
            speed: SpeedK::from_setup(s),
        }
    }
}

impl<C> NearK<C> {
    /// `f` of each constant: a lane of constants set up in lanes.
    #[inline(always)]
    pub(crate) fn map<D>(&self, f: impl Fn(&C) -> D) -> NearK<D> {
        NearK {
            inv_len: f(&self.inv_len),
            inv_omega: f(&self.inv_omega),
            omega_vec: [
                f(&self.omega_vec[0]),
                f(&self.omega_vec[1]),
                f(&self.omega_vec[2]),
            ],
            gam: f(&self.gam),
            u_va: f(&self.u_va),
            abs_thr: f(&self.abs_thr),
            speed: self.speed.map(f),
        }
    }
}

/// What the near field's closed forms read of the point (§2), with its
/// gradient if `T` carries one: its [`Geometry`], h², L·I1
/// (`point_potential`), and whether s0 ≤ 0 ≤ s1.
#[derive(Clone, Copy)]
pub(crate) struct NearPoint<M, T> {
    pub g: Geometry<T>,
    pub h2: T,
    pub pot: T,
    pub foot_inside: M,
}

/// (I2, I3) by the closed forms of §4 and §5, for one point (`f64`, `Dual3`,
/// `near` and `turning` then `bool`s) or in lanes (one source over [`Num`]):
/// in the lanes `near`; `turning` those whose link turns (Ω > 0), and
/// `any_turning` whether any does.
///
/// L·I2 = ∫ σ(s)/(s² + h²) ds over [s0, s1]. With z = ih,
/// 1/(s²+h²) = Im[1/(s − z)]/h, and since σ² is a quadratic Q,
/// ∫ σ/(s − z) ds = σ + (Ω² z + p) J0 + Q(z) ∫ ds/((s − z) σ). The last
/// integral is −ln N(s)/λ with λ = √Q(z) and N(s) = P₊(s) P₋(s)/(s − z),
/// P± = σ ± Ω(s − z) + λ. Hence
///
///   L·I2 = Ω² J0 − Im[λ (ln N(s1) − ln N(s0))]/h
///
/// ([`general_speed_integral`]), except where the least speed κ is
/// negligible at the point's distance from where the speed vanishes on the
/// line through the link (parallel end velocities, an end at rest, a link
/// turning about an axis that crosses it): there σ = Ω|s − s_v| exactly
/// ([`abs_linear_integral`]).
#[inline(always)]
pub(crate) fn near_integrals<C: Lanes, T: Num<C>>(
    k: &NearK<C>,
    q: &NearPoint<C::Mask, T>,
    near: C::Mask,
    turning: C::Mask,
    any_turning: bool,
) -> (T, T) {
    let NearPoint {
        g,
        h2,
        pot,
        foot_inside,
    } = *q;
    let Geometry {
        s0,
        s1,
        h,
        rho0,
        rho1,
        ref n,
        alpha,
        beta_re,
    } = g;
    let len = k.speed.len;
    // I3: (α + βs + γs²)/ρ³ = γ/ρ + βs/ρ³ + (α − γh²)/ρ³.
    let beta = dot_c(n, &k.omega_vec) - s0 * k.gam - k.u_va;
    // 1/ρ0 − 1/ρ1 = (s1² − s0²)/(ρ0 ρ1 (ρ0 + ρ1)), s1 − s0 = L.
    let sum_l = (s0 + s1) * len;
    let inv_rho_diff = sum_l / (rho0 * rho1 * (rho0 + rho1));
    // ∫ ds/ρ³ = [s/(h²ρ)]: divided by h² only where the two ends do not
    // cancel. Inside, s1/ρ1 − s0/ρ0 = (s1ρ0 − s0ρ1)/(ρ0ρ1), a sum of
    // non-negative terms (s0 ≤ 0 ≤ s1): one division either way.
    let inv_rho3 = T::sel(foot_inside, s1 * rho0 - s0 * rho1, sum_l)
        / T::sel(
            foot_inside,
            rho0 * rho1 * h2,
            (s1 * rho0 + s0 * rho1) * rho0 * rho1,
        );
    let i3 = (pot * k.gam + beta * inv_rho_diff + (alpha - h2 * k.gam) * inv_rho3) * k.inv_len;
    let inv_h = h.recip();
    // I2 (the vanishing-speed form only where the link turns, Ω > 0).
    let mut abs_lin = C::Mask::none();
    let mut sv = T::c(0.0);
    if any_turning {
        sv = T::sel(turning, -beta_re * k.inv_omega, sv);
        let dist2 = h2.val() + sv.val() * sv.val();
        abs_lin = turning.and(k.speed.kap2.le(dist2 * k.abs_thr)).and(near);
    }
    let general = near.and(abs_lin.not());
    let mut li2 = T::c(0.0);
    if general.any() {
        li2 = general_speed_integral(&k.speed, h, h2, inv_h, s0, s1, beta_re);
    }
    if abs_lin.any() {
        li2 = T::sel(
            abs_lin,
            abs_linear_integral(T::cv(len), s0, s1, h, h2, inv_h, sv) * k.speed.om,
            li2,
        );
    }
    (li2 * k.inv_len, i3)
}

/// The link constants [`general_speed_integral`] reads: one link's (`f64`,
/// [`Link`]'s, also for a block of points in lanes) or one link per lane (a
/// block of links).
#[derive(Clone, Copy, Debug)]
pub(crate) struct SpeedK<C> {
    pub om: C,
    pub kap2: C,
    pub om2: C,
    pub two_om: C,
    pub sp0: C,
    pub sp1: C,
    pub sm0: C,
    pub sm1: C,
    pub len: C,
    pub omega2_j0: C,
}

impl<C: Lanes> SpeedK<C> {
    /// The constants of a link's [`Setup`] (or of the links' in lanes).
    #[inline(always)]
    pub(crate) fn from_setup(s: &Setup<C>) -> SpeedK<C> {
        let om = s.omega;
        SpeedK {
            om,
            kap2: s.kappa * s.kappa,
            om2: om * om,
            two_om: C::splat(2.0) * om,
            sp0: s.sp0,
            sp1: s.sp1,
            sm0: s.sm0,
            sm1: s.sm1,
            len: s.len,
            omega2_j0: s.omega2_j0,
        }
    }
}

impl<C> SpeedK<C> {
    /// `f` of each constant: a lane of constants set up in lanes.
    #[inline(always)]
    pub(crate) fn map<D>(&self, f: impl Fn(&C) -> D) -> SpeedK<D> {
        SpeedK {
            om: f(&self.om),
            kap2: f(&self.kap2),
            om2: f(&self.om2),
            two_om: f(&self.two_om),
            sp0: f(&self.sp0),
            sp1: f(&self.sp1),
            sm0: f(&self.sm0),
            sm1: f(&self.sm1),
            len: f(&self.len),
            omega2_j0: f(&self.omega2_j0),
        }
    }
}

/// L·I2 by the general closed form of [`speed_integral`], for one point
/// (`f64`, `Dual3`) or in lanes: one source over [`Num`], every branch a
/// [`Num::sel`] (a branch for a scalar, a blend for lanes). `h2` = h²,
/// `b_re` = Re β.
#[inline(always)]
pub(crate) fn general_speed_integral<C: Lanes, T: Num<C>>(
    k: &SpeedK<C>,
    h: T,
    h2: T,
    inv_h: T,
    s0: T,
    s1: T,
    b_re: T,
) -> T {
    let (om, kap2) = (k.om, k.kap2);
    let zero = C::splat(0.0);
    // Complex numbers as (real part, imaginary part / h): every imaginary
    // part here is a multiple of h, and carrying it divided by h keeps both
    // the value and its derivative exact as h → 0.
    // β = Ω(z − s_v): real part −Ω s_v (the foot velocity along ŵ), Im β/h = Ω.
    // λ = √(β² + κ²), principal branch.
    let q_re = b_re * b_re - h2 * k.om2 + kap2;
    let q_imh = b_re * k.two_om;
    let q_abs = (q_re * q_re + h2 * q_imh * q_imh).sqrt();
    let qpos = q_re.val().ge(zero);
    let root = ((q_abs + T::sel(qpos, q_re, -q_re)) * 0.5).sqrt();
    // q_re ≥ 0: λ = (root, q_imh/(2 root)) (0 if root = 0);
    // q_re < 0: Im λ = ±root, Re λ = h q_imh/(2 Im λ).
    let im = T::sel(q_imh.val().lt(zero), -root, root);
    let qd = T::sel(qpos, q_imh, h * q_imh) / (T::sel(qpos, root, im) * 2.0);
    let l_re = T::sel(qpos, root, qd);
    let l_imh = T::sel(qpos, T::sel(root.val().gt(zero), qd, T::c(0.0)), im * inv_h);
    // λ ± β: the one that does not cancel directly, the other as κ² over it.
    let bpos = b_re.val().ge(zero);
    let cr = T::sel(bpos, l_re + b_re, l_re - b_re);
    let ci = T::sel(bpos, l_imh + om, l_imh - om);
    let f = (cr * cr + h2 * ci * ci).recip() * kap2;
    let sr = cr * f;
    let si = -(ci * f);
    let (lp_r, lp_i) = (T::sel(bpos, cr, sr), T::sel(bpos, ci, si));
    let (lm_r, lm_i) = (T::sel(bpos, sr, cr), T::sel(bpos, si, ci));
    // P₊ = (σ + a) + (λ − β), P₋ = (σ − a) + (λ + β); Im P is constant in s,
    // so the change of ln P over the link follows from the real ΔP.
    let p = ends(k.sp0, k.sp1, lm_r, lm_i, h2);
    let m = ends(k.sm0, k.sm1, lp_r, lp_i, h2);
    // The same for s − z: (s1 − z)·conj(s0 − z) = (s0 s1 + h²) + ihL.
    let s = [s0 * s0 + h2, s1 * s1 + h2, (s0 + s1) * k.len, s0 * s1 + h2];
    let (re_ln, im_ln_h) = log_quotient(k.len, h, h2, inv_h, &p, &m, &s);
    T::cv(k.omega2_j0) - (l_re * im_ln_h + l_imh * re_ln)
}

/// One of P± = (σ ± a) + (λ ∓ β) at the link's ends s0 and s1, in the form
/// [`log_quotient`] reads. P(s) = (c_r + sa(s)) + ih·c_i, where `sa0`,
/// `sa1` are σ ± a at the ends (the part that varies along the link,
/// [`SpeedK`]) and c = λ ∓ β, whose imaginary part is constant in s.
/// Returns [|P(s0)|², |P(s1)|², |P(s1)|² − |P(s0)|², X, Y] with
/// P(s1)·conj P(s0) = X + ihY; the difference is formed as
/// (r0 + r1)(sa1 − sa0), without the cancellation of subtracting squares.
#[inline(always)]
fn ends<C: Lanes, T: Num<C>>(sa0: C, sa1: C, c_r: T, c_i: T, h2: T) -> [T; 5] {
    let dp = sa1 - sa0;
    let r0 = c_r + sa0;
    let r1 = c_r + sa1;
    let im2 = h2 * c_i * c_i;
    [
        r0 * r0 + im2,
        r1 * r1 + im2,
        (r0 + r1) * dp,
        r0 * r1 + im2,
        -(c_i * dp),
    ]
}

/// ln N(s1) − ln N(s0) = ln[P₊(s1)/P₊(s0)] + ln[P₋(s1)/P₋(s0)] − ln[(s1 − z)/(s0 − z)]
/// as (real part, imaginary part / h), by one logarithm and one arctangent.
///
/// Each quotient comes as [|q0|², |q1|², |q1|² − |q0|², X, Y] with
/// q1·conj(q0) = X + ihY (`s` has Y = L implied).
///
/// Real part: ½ ln(A1/A0), A1 = |p1|²|m1|²|s0|², A0 = |p0|²|m0|²|s1|²,
/// through `ln_ratio` of the difference A1 − A0: expanded in the three exact
/// differences when each modulus ratio is within [½, 3/2] (no cancellation
/// is then amplified), from the products otherwise (some |ln| ≥ ln(3/2):
/// the few ulps of the products are no worse than the sum of three logs).
/// Every factor is first scaled into [1, 2) by a power of two, so that the
/// triple products cannot overflow or underflow: within a pair by the scale
/// of its |q0|² in the expanded form (the differences need a common scale),
/// each by its own otherwise, the powers of two then added back as k ln 2.
///
/// Imaginary part: arg w, w = Q_p Q_m conj(Q_s), Q = q1·conj(q0), each Q
/// scaled by a power of two near 1/|Q| (|Q|² = |q0|²|q1|²). With X_p, X_m ≥ 0
/// (Re P ≥ 0) the two P angles lie in (−π/2, π/2) and that of s − z in
/// (0, π), so the sum lies in (−2π, π); the principal arg w is 2π too large
/// exactly when arg(Q_p Q_m) < 0 and arg w > 0 comes from a sum below −π,
/// which (the sum of the P angles being in (−π, 0) then) needs Re w ≤ 0 or
/// Re(Q_p Q_m) ≤ 0. Testing those signs rather than arg w > 0 alone keeps a
/// rounding-level positive arg w (a sum near 0, e.g. h → 0) from being wrapped.
///
/// One source over [`Num`]: the two branches (expanded or plain difference;
/// winding) are taken where every lane agrees (always, for a scalar) and
/// blended otherwise. Besides the bits, the shortcuts split the basic
/// block, without which LLVM's SLP vectoriser split much of the value lanes'
/// I2 into half-width and scalar code (the value path ran ~30% slower than
/// with three separate logarithms).
#[inline(always)]
fn log_quotient<C: Lanes, T: Num<C>>(
    len: C,
    h: T,
    h2: T,
    inv_h: T,
    p: &[T; 5],
    m: &[T; 5],
    s: &[T; 4],
) -> (T, T) {
    // --- real part ---
    let (p0v, m0v, s0v) = (p[0].val(), m[0].val(), s[0].val());
    let (c0p, c0m, c0s) = (p0v.unscale(), m0v.unscale(), s0v.unscale());
    let half = C::splat(0.5);
    let near = p[2]
        .val()
        .abs_bits()
        .le(p0v * half)
        .and(m[2].val().abs_bits().le(m0v * half))
        .and(s[2].val().abs_bits().le(s0v * half));
    let p0 = p[0] * c0p;
    let m0 = m[0] * c0m;
    let s0 = s[0] * c0s;
    let pm0 = p0 * m0;
    let (dp, dm, ds) = (p[2] * c0p, m[2] * c0m, s[2] * c0s);
    let (a0, a1, diff, k) = if near.all() {
        let a0 = pm0 * (s[1] * c0s);
        let a1 = (p[1] * c0p) * (m[1] * c0m) * s0;
        // A1 − A0 = s0 (Δp m0 + p0 Δm + Δp Δm) − p0 m0 Δs.
        (
            a0,
            a1,
            s0 * (dp * m0 + p0 * dm + dp * dm) - pm0 * ds,
            C::splat(0.0),
        )
    } else {
        let (p1v, m1v, s1v) = (p[1].val(), m[1].val(), s[1].val());
        let a0 = pm0 * (s[1] * C::select(near, c0s, s1v.unscale()));
        let a1 = (p[1] * C::select(near, c0p, p1v.unscale()))
            * (m[1] * C::select(near, c0m, m1v.unscale()))
            * s0;
        let diff = T::sel(near, s0 * (dp * m0 + p0 * dm + dp * dm) - pm0 * ds, a1 - a0);
        // log2 of the scales taken out of A1/A0, exact (small integers).
        let k = C::select(
            near,
            C::splat(0.0),
            (p1v.exp_f() + m1v.exp_f() + s0v.exp_f()) - (p0v.exp_f() + m0v.exp_f() + s1v.exp_f()),
        );
        (a0, a1, diff, k)
    };
    let re_ln = (ln_ratio(a0, a1, diff) + k * C::splat(std::f64::consts::LN_2)) * 0.5;

    // --- imaginary part / h ---
    let sp = p0v.mid_unscale(p[1].val());
    let sm = m0v.mid_unscale(m[1].val());
    let ss = s0v.mid_unscale(s[1].val());
    let (xp, yp) = (p[3] * sp, p[4] * sp);
    let (xm, ym) = (m[3] * sm, m[4] * sm);
    let (xs, ys) = (s[3] * ss, T::cv(len * ss));
    // Q_p Q_m, then times conj(Q_s); h² Y Y' as (h² Y) Y' keeps |·| ≲ 1.
    let re_pm = xp * xm - h2 * yp * ym;
    let im_pm = xp * ym + yp * xm;
    let re_w = re_pm * xs + h2 * im_pm * ys;
    let im_w = im_pm * xs - re_pm * ys;
    let a = atan2_over_h(im_w, re_w, h, inv_h);
    let zero = C::splat(0.0);
    let wrap = im_pm
        .val()
        .lt(zero)
        .and(a.val().gt(zero))
        .and(re_w.val().le(zero).or(re_pm.val().le(zero)));
    let im_ln_h = if wrap.any() {
        T::sel(wrap, a - inv_h * std::f64::consts::TAU, a)
    } else {
        a
    };
    (re_ln, im_ln_h)
}

/// atan2(h·y, x)/h, smooth in h through h = 0 (where it is y/x, x > 0);
/// `inv_h` = 1/h.
/// One source for the scalar kernel and the lanes (over [`Num`]): a scalar
/// computes the one form it returns; lanes evaluate both and select, with
/// one `atan2` and no branch (branches here made the lanes' fat-LTO build
/// a quarter longer).
#[inline(always)]
pub(crate) fn atan2_over_h<C: Lanes, T: Num<C>>(y: T, x: T, h: T, inv_h: T) -> T {
    // (y/x)·atan(u)/u, u = hy/x, by the series of atan(u)/u where dividing
    // by h would lose digits (and, for the gradient, cancel like 1/u²).
    let pos = x.val().gt(C::splat(0.0));
    if T::SCALAR {
        if pos.all() {
            let ratio = y / x;
            let u = h * ratio;
            if series_applies(u).all() {
                return atan_series(ratio, u);
            }
        }
        return (h * y).atan2(x) * inv_h;
    }
    let ratio = y / x;
    let u = h * ratio;
    // Not atan(u): in lanes, where both forms are evaluated, the arctangent
    // then need not wait for the division y/x.
    T::sel(
        pos.and(series_applies(u)),
        atan_series(ratio, u),
        (h * y).atan2(x) * inv_h,
    )
}

/// |u| < ATAN_SERIES. (A function, not a closure: see `far_series`.)
#[inline(always)]
fn series_applies<C: Lanes, T: Num<C>>(u: T) -> C::Mask {
    u.val().abs_bits().lt(C::splat(ATAN_SERIES))
}

/// ratio · atan(u)/u by its series, for |u| < ATAN_SERIES.
#[inline(always)]
fn atan_series<C: Lanes, T: Num<C>>(ratio: T, u: T) -> T {
    let u2 = u * u;
    ratio * (T::c(1.0) - u2 * (T::c(1.0 / 3.0) - u2 * (T::c(0.2) - u2 * (1.0 / 7.0))))
}

/// ∫ |s − s_v|/(s² + h²) ds over [s0, s1] (`whole` = L), split where s − s_v
/// changes sign. One source for the scalar kernel and the lanes (over
/// [`Num`]); a lane takes the second piece only where s_v is inside.
#[inline(always)]
pub(crate) fn abs_linear_integral<C: Lanes, T: Num<C>>(
    whole: T,
    s0: T,
    s1: T,
    h: T,
    h2: T,
    inv_h: T,
    sv: T,
) -> T {
    let before = sv.val().le(s0.val());
    let after = sv.val().ge(s1.val());
    let inside = before.or(after).not();
    let pa = linear_piece(
        T::sel(inside, sv, s0),
        s1,
        T::sel(inside, s1 - sv, whole),
        h,
        h2,
        inv_h,
        sv,
    );
    let pb = if inside.any() {
        linear_piece(s0, sv, sv - s0, h, h2, inv_h, sv)
    } else {
        T::c(0.0)
    };
    T::sel(before, pa, T::sel(after, -pa, pa - pb))
}

/// ∫_a^b (s − s_v)/(s² + h²) ds = ½ ln((b²+h²)/(a²+h²)) − s_v θ(a, b)/h,
/// `width` = b − a. A function, not a closure: a closure is not always
/// inlined, and out of line it costs the lanes their registers.
#[inline(always)]
fn linear_piece<C: Lanes, T: Num<C>>(a: T, b: T, width: T, h: T, h2: T, inv_h: T, sv: T) -> T {
    let half_ln = ln_ratio(a * a + h2, b * b + h2, width * (a + b)) * 0.5;
    let theta_over_h = atan2_over_h(width, h2 + a * b, h, inv_h);
    half_ln - sv * theta_over_h
}

/// A zero-length link is a point source with the velocities of its ends.
#[inline(always)]
fn point_source<T: Seed>(link: &Link, r: &[f64; 3]) -> [T; 3] {
    let d = sub(r, &link.ra);
    let x = [
        T::seed(d[0], [1.0, 0.0, 0.0]),
        T::seed(d[1], [0.0, 1.0, 0.0]),
        T::seed(d[2], [0.0, 0.0, 1.0]),
    ];
    let rho2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2];
    if rho2.val() == 0.0 {
        let inf = T::cst(f64::INFINITY);
        return [
            inf,
            if link.at_rest { T::cst(0.0) } else { inf },
            T::cst(0.0),
        ];
    }
    let rho = rho2.sqrt();
    let vm = link.far.vm;
    [
        rho.recip(),
        rho2.recip() * link.mean_speed,
        dot_c(&x, &vm) / (rho2 * rho),
    ]
}

/// Field parameters of eq. (11)/(12).
#[derive(Clone, Copy, Debug)]
pub struct Params {
    pub k1: f64,
    pub k2: f64,
    pub gamma: f64,
    /// Multiply each link's contribution by its length (eq. 2) instead of
    /// integrating over the normalised parameter (eq. 12).
    pub length_weighted: bool,
}

impl Params {
    /// A link's weight in the sum of eq. (9): its length where the field is
    /// length-weighted (eq. 2), else 1.
    #[inline(always)]
    pub fn weight(&self, link: &Link) -> f64 {
        if self.length_weighted {
            link.len
        } else {
            1.0
        }
    }
}

impl Default for Params {
    fn default() -> Self {
        Params {
            k1: 1.0,
            k2: 1.0,
            gamma: 1.0,
            length_weighted: false,
        }
    }
}

/// One link's contribution k1 I1 + k2 γ I2 + k2 I3 (eq. 12), weighted.
#[inline(always)]
pub fn link_field<T: Seed>(link: &Link, r: &[f64; 3], p: &Params) -> T {
    // `link_term`, without the test for a scaled term where none can be.
    let w = p.weight(link);
    if w == 0.0 {
        return T::cst(0.0);
    }
    match integrals_as_written::<T>(link, r) {
        Some(i) => term_as_written(i, w, p),
        None => rescaled_term(link, r, w, p).value(),
    }
}

/// A number m·2^e whose gradient is m's times 2^(e + de): a link's term of
/// eq. (9) or one of its integrals as the kernel forms it before scaling
/// it back, so that sums of terms that overflow alone stay in range
/// (`batch::field_gradient_at`).
#[derive(Clone, Copy, Debug)]
pub struct Term<T> {
    pub m: T,
    pub e: i32,
    pub de: i32,
}

impl<T: Seed> Term<T> {
    /// m itself (e = de = 0).
    pub fn plain(m: T) -> Term<T> {
        Term { m, e: 0, de: 0 }
    }
    /// The number, scaled back (rounded once).
    pub fn value(self) -> T {
        if self.e == 0 && self.de == 0 {
            self.m
        } else {
            self.m.ldexp(self.e, self.de)
        }
    }
    /// This term times 2^e, its gradient a further 2^de.
    fn scaled(self, e: i32, de: i32) -> Term<T> {
        Term {
            m: self.m,
            e: self.e + e,
            de: self.de + de,
        }
    }
    /// This term times a finite x, the power of two of x in the exponent.
    fn times(self, x: f64) -> Term<T> {
        let e = exponent(x.abs());
        Term {
            m: self.m * scalbn(x, -e),
            e: self.e + e,
            de: self.de,
        }
    }
}

/// A link's integrals as `rescaled` left them: its own numbers where it
/// scaled nothing (or at the singular point, I1 = +inf), else terms to be
/// scaled back.
enum Rescaled<T: Seed> {
    Plain([T; 3]),
    Scaled([Term<T>; 3]),
}

/// The integrals at r where [`as_written`] does not take it, for the
/// rescaled paths of [`link_term`] and [`link_parts`]. Those are out of
/// line: merged with the closed forms' numbers in one result, the fast
/// path's went through memory to the callers' sums (README, Speed).
#[inline(always)]
fn rescaled_sorted<T: Seed>(link: &Link, r: &[f64; 3]) -> Rescaled<T> {
    let i = rescaled::<T>(link, r);
    if i[0].m.val() == f64::INFINITY || i.iter().all(|t| t.e == 0 && t.de == 0) {
        Rescaled::Plain(i.map(|t| t.m))
    } else {
        Rescaled::Scaled(i)
    }
}

/// Whether integrals taken as written are those of the singular point.
#[inline(always)]
fn singular<T: Real>(i: &[T; 3]) -> bool {
    i[0].val() == f64::INFINITY
}

/// The static and kinetic terms of rescaled integrals, each summed in
/// range (I2 and I3 may overflow alone with opposite signs).
#[inline(always)]
fn scaled_parts<T: Seed>(i: [Term<T>; 3], w: f64, p: &Params) -> (Term<T>, Option<Term<T>>) {
    let s = i[0].times(p.k1).times(w);
    if p.k2 == 0.0 {
        return (s, None);
    }
    let k = T::sum_scaled(i[1].times(p.k2 * p.gamma), i[2].times(p.k2)).times(w);
    (
        s,
        Some(Term {
            m: non_negative(k.m, p),
            ..k
        }),
    )
}

/// [`link_field`] before it is scaled back (e = de = 0 where the closed
/// forms take the point as written: the lanes' bits).
#[inline(always)]
pub fn link_term<T: Seed>(link: &Link, r: &[f64; 3], p: &Params) -> Term<T> {
    let w = p.weight(link);
    if w == 0.0 {
        // A zero-length link, length-weighted.
        return Term::plain(T::cst(0.0));
    }
    match integrals_as_written::<T>(link, r) {
        Some(i) => Term::plain(term_as_written(i, w, p)),
        None => rescaled_term(link, r, w, p),
    }
}

#[cold]
#[inline(never)]
fn rescaled_term<T: Seed>(link: &Link, r: &[f64; 3], w: f64, p: &Params) -> Term<T> {
    match rescaled_sorted::<T>(link, r) {
        Rescaled::Plain(i) => Term::plain(term_as_written(i, w, p)),
        // Scaled back once by the caller.
        Rescaled::Scaled(i) => match scaled_parts(i, w, p) {
            (s, None) => s,
            (s, Some(k)) => T::sum_scaled(s, k),
        },
    }
}

/// [`plain_term`], +inf at the singular point (where I3 carries no sign:
/// see [`link_integrals`]).
#[inline(always)]
fn term_as_written<T: Seed>(i: [T; 3], w: f64, p: &Params) -> T {
    if singular(&i) {
        T::cst(f64::INFINITY)
    } else {
        plain_term(i, w, p)
    }
}

/// A link's static and kinetic terms, k1 I1 and k2 (γ I2 + I3), each
/// weighted, as [`link_field`] forms them (so that each has the bits of the
/// field with the other weight zero); None at a singular point. With k2 = 0
/// the kinetic integrals are not used.
#[inline]
pub(crate) fn link_parts<T: Seed>(link: &Link, r: &[f64; 3], p: &Params) -> Option<(T, T)> {
    let w = p.weight(link);
    if w == 0.0 {
        return Some((T::cst(0.0), T::cst(0.0)));
    }
    match integrals_as_written::<T>(link, r) {
        Some(i) => (!singular(&i)).then(|| plain_parts(i, w, p)),
        None => rescaled_link_parts(link, r, w, p),
    }
}

#[cold]
#[inline(never)]
fn rescaled_link_parts<T: Seed>(link: &Link, r: &[f64; 3], w: f64, p: &Params) -> Option<(T, T)> {
    match rescaled_sorted::<T>(link, r) {
        Rescaled::Plain(i) => (!singular(&i)).then(|| plain_parts(i, w, p)),
        Rescaled::Scaled(i) => match scaled_parts(i, w, p) {
            (s, None) => Some((s.value(), T::cst(0.0))),
            (s, Some(k)) => Some((s.value(), k.value())),
        },
    }
}

/// [`link_term`] of integrals the closed forms took as written (`link`'s
/// weight `w`): also those the vector lanes give (`batch::field_gradient`).
#[inline(always)]
pub(crate) fn plain_term<T: Real>([i1, i2, i3]: [T; 3], w: f64, p: &Params) -> T {
    if p.k2 == 0.0 {
        // No kinetic terms, rather than 0·I2: where a speed makes I2
        // overflow 0·inf would be NaN. The same bits as the sum below
        // where I2 and I3 are finite (x + 0 = x), so the vector lanes,
        // which hand a non-finite value to this function, agree with it.
        return i1 * p.k1 * w;
    }
    non_negative((i1 * p.k1 + i2 * (p.k2 * p.gamma) + i3 * p.k2) * w, p)
}

/// [`link_parts`] of integrals the closed forms took as written (`link`'s
/// weight `w`): also those the vector lanes give (`batch::PartsLanes`).
#[inline(always)]
pub(crate) fn plain_parts<T: Real>([i1, i2, i3]: [T; 3], w: f64, p: &Params) -> (T, T) {
    let s = i1 * p.k1 * w;
    if p.k2 == 0.0 {
        return (s, T::cst(0.0));
    }
    (s, non_negative((i2 * (p.k2 * p.gamma) + i3 * p.k2) * w, p))
}

/// For γ ≥ 1 a link's field is non-negative (I2 ≥ |I3|); on the line
/// through a link, behind its motion, I3 = −I2 and the sum can round to a
/// few ulps below zero: that is zero (and its gradient, at a minimum, too).
#[inline(always)]
pub(crate) fn non_negative<T: Real>(v: T, p: &Params) -> T {
    if v.val() < 0.0 && p.gamma >= 1.0 {
        T::cst(0.0)
    } else {
        v
    }
}

/// The elementary field of eq. (11) of a point r_t moving with v_t.
#[inline]
pub fn elementary_field(r: &[f64; 3], rt: &[f64; 3], vt: &[f64; 3], p: &Params) -> f64 {
    let x = sub(r, rt);
    let rho2 = dot(&x, &x);
    let v2 = dot(vt, vt);
    // ρ and |v| in the range of `as_written`, read from their squares.
    let range = SCALE_MIN * SCALE_MIN..=SCALE_MAX * SCALE_MAX;
    // (ρ = 0, the singular point, is +inf by `point_field`.)
    if range.contains(&rho2) && (v2 == 0.0 || range.contains(&v2)) {
        return match point_terms(&x, vt, rho2, p) {
            (s, None) => s,
            (s, Some(k)) => non_negative(s + k, p),
        };
    }
    // As `rescaled` does for a link.
    let speed = vt.iter().fold(0.0f64, |m, c| c.abs().max(m));
    let (e, q) = (position_exponent(r, rt, rt), exponent(speed));
    let x = sub(&r.map(|c| scalbn(c, -e)), &rt.map(|c| scalbn(c, -e)));
    point_field(&x, &vt.map(|c| scalbn(c, -q)), p, e, q)
}

/// The static and kinetic terms of eq. (11) at x = r − r_t (ρ² = |x|² > 0)
/// from a point moving with v; no kinetic term for k2 = 0 (not 0·inf where
/// |v| overflows: see link_field).
#[inline(always)]
fn point_terms(x: &[f64; 3], v: &[f64; 3], rho2: f64, p: &Params) -> (f64, Option<f64>) {
    let rho = rho2.sqrt();
    let s = p.k1 / rho;
    if p.k2 == 0.0 {
        return (s, None);
    }
    // |v|(γ + cos φ) = γ|v| + x·v/ρ.
    (s, Some(p.k2 * (p.gamma * norm(v) + dot(x, v) / rho) / rho2))
}

/// Eq. (11) at x = r − r_t from a point moving with v, both scaled by 2^−e
/// and 2^−q: the static term scaled back by 2^−e, the kinetic one by
/// 2^(q−2e).
#[cold]
fn point_field(x: &[f64; 3], v: &[f64; 3], p: &Params, e: i32, q: i32) -> f64 {
    let rho2 = dot(x, x);
    if rho2 == 0.0 {
        return f64::INFINITY;
    }
    match point_terms(x, v, rho2, p) {
        (s, None) => scalbn(s, -e),
        (s, Some(k)) => non_negative(scalbn(s, -e) + scalbn(k, q - 2 * e), p),
    }
}
