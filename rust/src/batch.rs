//! The cumulative field over batches of points (eq. 9).
//!
//! Each point's sum runs over the links in their given order, and a batch is
//! cut into fixed chunks of points before it is spread over threads, so the
//! result for a point does not depend on the thread count or on the batch it
//! came in: bit-identical whatever the schedule.

use rayon::prelude::*;

mod simd;
pub use simd::Isa;

use crate::kernel::{
    link_field, link_parts, link_term, plain_parts, plain_term, sum3_in_range, Link, Params, Term,
};
use crate::real::Real;
use crate::real::{scalbn, Dual3};

/// Points per task; batches smaller than a few chunks stay on the calling thread.
const CHUNK: usize = 256;
/// Below this many point-link pairs, threading costs more than it saves.
const PARALLEL_WORK: usize = 1 << 15;

/// The field at one point: Σ over links (eq. 9); +inf if the point is on a link.
#[inline]
pub fn field_at(r: &[f64; 3], links: &[Link], p: &Params) -> f64 {
    let mut acc = 0.0;
    for link in links {
        acc += link_field::<f64>(link, r, p);
    }
    acc
}

/// The field and its gradient at one point. On a link: (+inf, 0).
#[inline]
pub fn field_gradient_at(r: &[f64; 3], links: &[Link], p: &Params) -> (f64, [f64; 3]) {
    gradient_over(r, links, p)
}

/// [`gradient_over`] before the gradient is scaled back: (value, g, e),
/// the gradient g·2^e.
fn gradient_scaled<'a>(
    r: &[f64; 3],
    links: impl IntoIterator<Item = &'a Link>,
    p: &Params,
) -> (f64, [f64; 3], i32) {
    sum_terms(links.into_iter().map(|link| link_term::<Dual3>(link, r, p)))
}

/// [`gradient_scaled`] with the links in vector lanes where they can be
/// (one point against N links), the others by the scalar kernel: the same
/// terms in the same order, so the same bits (an `isa` without link lanes:
/// the scalar kernel alone).
fn gradient_scaled_lanes(
    r: &[f64; 3],
    links: &[Link],
    p: &Params,
    isa: Isa,
) -> (f64, [f64; 3], i32) {
    if !simd::has_link_lanes(isa) {
        return gradient_scaled(r, links, p);
    }
    let consts = simd::LinkConsts::new(links, p);
    let mut lanes = vec![None; links.len()];
    simd::integrals_at(r, &consts, &mut lanes, isa);
    sum_terms(links.iter().zip(&lanes).map(|(link, lane)| match lane {
        Some(i) => Term::plain(plain_term(*i, p.weight(link), p)),
        None => link_term::<Dual3>(link, r, p),
    }))
}

/// The field and its gradient from the links' terms, as m·2^e.
fn sum_terms(terms: impl Iterator<Item = Term<Dual3>>) -> (f64, [f64; 3], i32) {
    let mut v = 0.0;
    let mut g = [0.0; 3];
    let mut eg = 0;
    for t in terms {
        let tv = if t.e == 0 { t.m.v } else { scalbn(t.m.v, t.e) };
        let te = t.e + t.de;
        v += tv;
        if !tv.is_finite() {
            continue;
        }
        if eg == 0 && te == 0 {
            g[0] += t.m.g[0];
            g[1] += t.m.g[1];
            g[2] += t.m.g[2];
        } else {
            (g, eg) = sum3_in_range(g, eg, t.m.g, te);
        }
    }
    if v == f64::INFINITY {
        return (v, [0.0; 3], 0);
    }
    (v, g, eg)
}

/// [`field_gradient_at`] over any sequence of links. A link's term that
/// the kernel rescaled (docs/derivation.md §13) can overflow alone and
/// cancel against another's: from the first such term on, the gradient is
/// summed as m·2^e (`kernel::sum3_in_range`) and scaled back once.
pub(crate) fn gradient_over<'a>(
    r: &[f64; 3],
    links: impl IntoIterator<Item = &'a Link>,
    p: &Params,
) -> (f64, [f64; 3]) {
    scaled_back(gradient_scaled(r, links, p))
}

fn scaled_back((v, g, e): (f64, [f64; 3], i32)) -> (f64, [f64; 3]) {
    if e == 0 {
        return (v, g);
    }
    (v, g.map(|c| scalbn(c, e)))
}

/// [`field_gradient_at`]'s bits, the links in vector lanes (a single call
/// against a chain of [`LINK_LANES_MIN`] links or more).
fn field_gradient_lanes(r: &[f64; 3], links: &[Link], p: &Params, isa: Isa) -> (f64, [f64; 3]) {
    scaled_back(gradient_scaled_lanes(r, links, p, isa))
}

/// [`danger_vector_at`]'s bits, the links in vector lanes.
fn danger_vector_lanes(r: &[f64; 3], links: &[Link], p: &Params, isa: Isa) -> [f64; 3] {
    let (v, g, _) = gradient_scaled_lanes(r, links, p, isa);
    danger_vector_from(v, g)
}

/// A field value and its gradient.
type ValueGradient = (f64, [f64; 3]);

/// The single-point paths through the link lanes of one instruction set
/// (field and gradient, danger vector); `None` if this CPU lacks it. For
/// tests: every choice must give the bits of [`field_gradient_at`] and
/// [`danger_vector_at`].
#[doc(hidden)]
pub fn gradient_link_lanes_with_isa(
    r: &[f64; 3],
    links: &[Link],
    p: &Params,
    isa: Isa,
) -> Option<(ValueGradient, [f64; 3])> {
    isa_available(isa).then(|| {
        (
            field_gradient_lanes(r, links, p, isa),
            danger_vector_lanes(r, links, p, isa),
        )
    })
}

/// Danger vector of eq. (10): CDF ∇CDF/|∇CDF|; zero where the direction is
/// undefined (vanishing gradient, or a point on a link).
#[inline]
pub fn danger_vector_at(r: &[f64; 3], links: &[Link], p: &Params) -> [f64; 3] {
    // The direction of g·2^e is that of g, also where g·2^e leaves the range.
    let (v, g, _) = gradient_scaled(r, links, p);
    danger_vector_from(v, g)
}

/// CDF ∇CDF/|∇CDF| from the field and its gradient (see
/// [`danger_vector_at`]); zero where the field is not finite or the gradient
/// vanishes. The gradient is divided by its largest component before its norm
/// is taken, so that |∇CDF| cannot overflow (it would beyond ~1.3e154) or
/// underflow; an infinite component gives its axis. The batch functions and
/// the controller's subtask (chain.rs) both go through this one function.
#[inline(always)]
pub fn danger_vector_from(v: f64, g: [f64; 3]) -> [f64; 3] {
    let m = g[0].abs().max(g[1].abs()).max(g[2].abs());
    if !v.is_finite() || m == 0.0 || m.is_nan() {
        return [0.0; 3];
    }
    let u = if m.is_infinite() {
        g.map(|x| if x.is_infinite() { x.signum() } else { 0.0 })
    } else {
        g.map(|x| x / m)
    };
    let n = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
    [v * (u[0] / n), v * (u[1] / n), v * (u[2] / n)]
}

/// The static and kinetic parts of the field at a sequence of points
/// against the same links, with their gradients: the sums of
/// `kernel::link_parts::<Dual3>` over the links in order, the links taken
/// N at a time in vector lanes (one point against N links) where they can
/// be, every other link by the scalar kernel, so each sum has the bits of
/// the scalar loop (`chain::field_parts`). Set up once per sequence.
pub(crate) struct PartsLanes<'a> {
    links: &'a [Link],
    /// None where the CPU has no link lanes (`lanes` then stays all None).
    consts: Option<simd::LinkConsts<'a>>,
    lanes: Vec<Option<[Dual3; 3]>>,
    isa: Isa,
}

impl<'a> PartsLanes<'a> {
    pub(crate) fn new(links: &'a [Link], p: &Params) -> PartsLanes<'a> {
        let isa = link_lanes_isa().unwrap_or(Isa::Generic);
        Self::with_isa(links, p, isa).expect("the instruction set is available")
    }

    /// Through the lanes of one instruction set; None if this CPU lacks it.
    /// For tests: every choice must give the bits of the scalar loop. With
    /// no link lanes for `isa` the scalar kernel takes every link.
    pub(crate) fn with_isa(links: &'a [Link], p: &Params, isa: Isa) -> Option<PartsLanes<'a>> {
        isa_available(isa).then(|| PartsLanes {
            links,
            consts: simd::has_link_lanes(isa).then(|| simd::LinkConsts::new(links, p)),
            lanes: vec![None; links.len()],
            isa,
        })
    }

    /// Which links the lanes took at the last point (for tests).
    #[cfg(test)]
    pub(crate) fn lanes_taken(&self) -> Vec<bool> {
        self.lanes.iter().map(|l| l.is_some()).collect()
    }

    /// (S, K) at r; (+inf, 0) on a link.
    pub(crate) fn at(&mut self, r: &[f64; 3], p: &Params) -> (Dual3, Dual3) {
        if let Some(consts) = &self.consts {
            simd::integrals_at(r, consts, &mut self.lanes, self.isa);
        }
        let mut s = Dual3::cst(0.0);
        let mut k = Dual3::cst(0.0);
        for (link, lane) in self.links.iter().zip(&self.lanes) {
            let parts = match lane {
                Some(i) => Some(plain_parts(*i, p.weight(link), p)),
                None => link_parts::<Dual3>(link, r, p),
            };
            let Some((a, b)) = parts else {
                return (Dual3::cst(f64::INFINITY), Dual3::cst(0.0));
            };
            s = s + a;
            if p.k2 != 0.0 {
                k = k + b;
            }
        }
        (s, k)
    }
}

fn run<O: Send>(
    points: &[[f64; 3]],
    links: &[Link],
    out: &mut [O],
    f: impl Fn(&[f64; 3]) -> O + Sync + Send,
) {
    assert_eq!(points.len(), out.len());
    let work = points.len().saturating_mul(links.len().max(1));
    if work < PARALLEL_WORK {
        for (o, r) in out.iter_mut().zip(points) {
            *o = f(r);
        }
    } else {
        out.par_chunks_mut(CHUNK)
            .zip(points.par_chunks(CHUNK))
            .for_each(|(oc, pc)| {
                for (o, r) in oc.iter_mut().zip(pc) {
                    *o = f(r);
                }
            });
    }
}

/// The links of a chain from the rows (r_a, v_a, r_b, v_b) of its links:
/// `Link::new` of each, bit for bit, several links at a time in vector lanes.
pub fn links(rows: &[[[f64; 3]; 4]]) -> Vec<Link> {
    if rows.len() < 2 {
        return rows
            .iter()
            .map(|[ra, va, rb, vb]| Link::new(*ra, *va, *rb, *vb))
            .collect();
    }
    simd::links_chunk(rows, simd::best_isa())
}

/// From this many links on, a few points (fewer than `SIMD_MIN_POINTS`, or
/// `POINT_LANES_MIN` for [`field_from_rows`]) are evaluated with the links
/// in vector lanes (one point against N links); below it the scalar
/// kernel's link-by-link loop is cheaper.
const LINK_LANES_MIN: usize = 4;

/// From this many points on, [`field_from_rows`] takes the points in vector
/// lanes; below it one point at a time against the links in lanes, which
/// set up the links once for all the points and fill their lanes, where a
/// partial block of points would leave lanes idle (README, Speed).
const POINT_LANES_MIN: usize = 8;

/// The field at every point of a chain given by the rows (r_a, v_a, r_b,
/// v_b) of its links: the bits of [`field`] over [`links`]`(rows)`. A
/// control loop's few points against several links go through link lanes,
/// which need no `Link` built (`simd::field_rows`).
pub fn field_from_rows(points: &[[f64; 3]], rows: &[[[f64; 3]; 4]], p: &Params, out: &mut [f64]) {
    if points.len() < POINT_LANES_MIN && rows.len() >= LINK_LANES_MIN {
        simd::field_rows(points, rows, p, out, simd::best_isa());
        return;
    }
    field(points, &links(rows), p, out);
}

/// States [`field_of_states`] takes at a time: a multiple of every lane
/// width (4 and 8) that divides the state batch's tasks.
pub const STATES_IN_LANES: usize = 8;

/// The field of `states` states (`rows` holds each state's link rows in
/// turn, `points` each state's points, or, `shared`, the points of all) at
/// their points, `out` each state's values in turn: the bits of
/// [`field_from_rows`] for each state. Fewer than 8 points a state
/// (`POINT_LANES_MIN`) are taken one state per lane, link by link
/// (`simd::field_states`); more, state by state, the points in lanes.
pub fn field_of_states(
    states: usize,
    rows: &[[[f64; 3]; 4]],
    points: &[[f64; 3]],
    shared: bool,
    p: &Params,
    out: &mut [f64],
) {
    assert!(states > 0 && rows.len().is_multiple_of(states) && out.len().is_multiple_of(states));
    let (links, n) = (rows.len() / states, out.len() / states);
    assert_eq!(points.len(), if shared { n } else { out.len() });
    if links > 0 && states > 1 && n < POINT_LANES_MIN {
        simd::field_states(rows, links, points, shared, p, out, simd::best_isa());
        return;
    }
    for (k, o) in out.chunks_mut(n.max(1)).enumerate() {
        let x = if shared {
            points
        } else {
            &points[k * n..(k + 1) * n]
        };
        field_from_rows(x, &rows[k * links..(k + 1) * links], p, o);
    }
}

/// [`field_from_rows`] through the link lanes of one instruction set,
/// whatever the numbers of points and links; `None` if this CPU lacks it.
/// For tests: every choice must give the bits of [`field_at`].
#[doc(hidden)]
pub fn field_from_rows_with_isa(
    points: &[[f64; 3]],
    rows: &[[[f64; 3]; 4]],
    p: &Params,
    out: &mut [f64],
    isa: Isa,
) -> Option<()> {
    isa_available(isa).then(|| simd::field_rows(points, rows, p, out, isa))
}

/// Fewer than [`SIMD_MIN_POINTS`] points, one at a time: against
/// [`LINK_LANES_MIN`] links or more with the links in vector lanes (`lanes`)
/// where the CPU has the lanes for it, else by the scalar kernel (`scalar`).
/// Both give the same bits.
fn few_points<O: Send>(
    points: &[[f64; 3]],
    links: &[Link],
    p: &Params,
    out: &mut [O],
    lanes: impl Fn(&[f64; 3], &[Link], &Params, Isa) -> O + Sync,
    scalar: impl Fn(&[f64; 3], &[Link], &Params) -> O + Sync,
) {
    match link_lanes_isa() {
        Some(isa) if links.len() >= LINK_LANES_MIN => {
            run(points, links, out, |r| lanes(r, links, p, isa))
        }
        _ => run(points, links, out, |r| scalar(r, links, p)),
    }
}

/// The instruction set whose lanes take one point against several links,
/// if this CPU's best one has link lanes (`simd::has_link_lanes`).
fn link_lanes_isa() -> Option<Isa> {
    let isa = simd::best_isa();
    simd::has_link_lanes(isa).then_some(isa)
}

/// Below this many points a batch is evaluated point by point by the scalar
/// kernel; from it on in vector lanes (`simd`). Both give the same bits.
const SIMD_MIN_POINTS: usize = 4;

/// The field at every point (eq. 9). Points go through the vector lanes of
/// `simd`, which give, point by point, the bits of [`field_at`].
pub fn field(points: &[[f64; 3]], links: &[Link], p: &Params, out: &mut [f64]) {
    assert_eq!(points.len(), out.len());
    if points.len() < SIMD_MIN_POINTS {
        run(points, links, out, |r| field_at(r, links, p));
        return;
    }
    let isa = simd::best_isa();
    let work = points.len().saturating_mul(links.len().max(1));
    if work < PARALLEL_WORK {
        simd::field_chunk(points, links, p, out, isa);
    } else {
        out.par_chunks_mut(CHUNK)
            .zip(points.par_chunks(CHUNK))
            .for_each(|(oc, pc)| simd::field_chunk(pc, links, p, oc, isa));
    }
}

/// The field and its gradient at every point. Points go through the vector
/// lanes of `simd`, which give, point by point, the bits of
/// [`field_gradient_at`] (whose values are those of [`field_at`]).
pub fn field_gradient(
    points: &[[f64; 3]],
    links: &[Link],
    p: &Params,
    out: &mut [(f64, [f64; 3])],
) {
    assert_eq!(points.len(), out.len());
    if points.len() < SIMD_MIN_POINTS {
        few_points(
            points,
            links,
            p,
            out,
            field_gradient_lanes,
            field_gradient_at,
        );
        return;
    }
    let isa = simd::best_isa();
    let work = points.len().saturating_mul(links.len().max(1));
    if work < PARALLEL_WORK {
        simd::gradient_chunk(points, links, p, out, None, isa);
    } else {
        out.par_chunks_mut(CHUNK)
            .zip(points.par_chunks(CHUNK))
            .for_each(|(oc, pc)| simd::gradient_chunk(pc, links, p, oc, None, isa));
    }
}

/// The danger vector at every point: [`danger_vector_at`]'s bits, from the
/// gradients of [`field_gradient`].
pub fn danger_vector(points: &[[f64; 3]], links: &[Link], p: &Params, out: &mut [[f64; 3]]) {
    assert_eq!(points.len(), out.len());
    if points.len() < SIMD_MIN_POINTS {
        few_points(points, links, p, out, danger_vector_lanes, danger_vector_at);
        return;
    }
    let isa = simd::best_isa();
    // A point with a term the kernel rescaled has its gradient scaled back
    // from m·2^e, which can lose a small component to the range (or
    // overflow) where the danger vector, from m, keeps it: those points are
    // recomputed as `danger_vector_at` computes them; every other point's
    // gradient is the very g that `danger_vector_at` would take.
    let chunk = |pc: &[[f64; 3]], oc: &mut [[f64; 3]]| {
        let mut fg = [(0.0, [0.0; 3]); CHUNK];
        let mut rescaled = [false; CHUNK];
        for (pp, oo) in pc.chunks(CHUNK).zip(oc.chunks_mut(CHUNK)) {
            let (fg, rescaled) = (&mut fg[..pp.len()], &mut rescaled[..pp.len()]);
            simd::gradient_chunk(pp, links, p, fg, Some(rescaled), isa);
            for (((o, &(v, g)), &whole), r) in
                oo.iter_mut().zip(fg.iter()).zip(rescaled.iter()).zip(pp)
            {
                *o = if whole {
                    danger_vector_at(r, links, p)
                } else {
                    danger_vector_from(v, g)
                };
            }
        }
    };
    let work = points.len().saturating_mul(links.len().max(1));
    if work < PARALLEL_WORK {
        chunk(points, out);
    } else {
        out.par_chunks_mut(CHUNK)
            .zip(points.par_chunks(CHUNK))
            .for_each(|(oc, pc)| chunk(pc, oc));
    }
}

/// Whether this CPU runs the vector lanes of `isa`.
fn isa_available(isa: Isa) -> bool {
    #[cfg(target_arch = "x86_64")]
    let ok = match isa {
        Isa::Generic => true,
        Isa::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
        Isa::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
    };
    #[cfg(not(target_arch = "x86_64"))]
    let ok = isa == Isa::Generic;
    ok
}

/// [`field_gradient`] through the vector lanes of one instruction set,
/// whatever the batch size; `None` if this CPU lacks it. For tests: every
/// choice must give the bits of [`field_gradient_at`].
#[doc(hidden)]
pub fn field_gradient_with_isa(
    points: &[[f64; 3]],
    links: &[Link],
    p: &Params,
    out: &mut [(f64, [f64; 3])],
    isa: Isa,
) -> Option<()> {
    isa_available(isa).then(|| simd::gradient_chunk(points, links, p, out, None, isa))
}

/// [`field`] through the vector lanes of one instruction set, whatever the
/// batch size; `None` if this CPU lacks it. For tests: every choice must give
/// the bits of [`field_at`].
#[doc(hidden)]
pub fn field_with_isa(
    points: &[[f64; 3]],
    links: &[Link],
    p: &Params,
    out: &mut [f64],
    isa: Isa,
) -> Option<()> {
    isa_available(isa).then(|| simd::field_chunk(points, links, p, out, isa))
}

#[cfg(test)]
mod danger_vector_tests {
    use super::danger_vector_from;

    #[test]
    fn the_danger_vector_does_not_overflow_with_the_gradient() {
        // |g| = sqrt(g·g) overflows beyond ~1.3e154: the direction must not.
        for scale in [1.0, 1e153, 1e154, 1e300, f64::MAX] {
            let g = [0.0, scale, 0.0];
            assert_eq!(danger_vector_from(2.0, g), [0.0, 2.0, 0.0], "{scale:e}");
            let g = [scale, scale, 0.0];
            let d = danger_vector_from(1.0, g);
            let h = std::f64::consts::FRAC_1_SQRT_2;
            assert!(
                (d[0] - h).abs() <= 2e-16 && (d[1] - h).abs() <= 2e-16,
                "{d:?}"
            );
        }
        // Nor underflow: a gradient of 1e-320 still has its direction.
        assert_eq!(
            danger_vector_from(3.0, [0.0, 0.0, -1e-320]),
            [0.0, 0.0, -3.0]
        );
        // An infinite component gives its axis; none is undefined.
        assert_eq!(
            danger_vector_from(1.0, [f64::INFINITY, 1.0, 0.0]),
            [1.0, 0.0, 0.0]
        );
        assert_eq!(danger_vector_from(1.0, [0.0; 3]), [0.0; 3]);
        assert_eq!(danger_vector_from(f64::INFINITY, [1.0, 0.0, 0.0]), [0.0; 3]);
    }
}
