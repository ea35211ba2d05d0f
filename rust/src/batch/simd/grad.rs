//! The gradient path over blocks of points in vector lanes.
//!
//! `kernel::link_field::<Dual3>` is the definition. As the value lanes of the
//! parent module do for `f64`, this evaluates the closed forms for N points
//! at once with [`D`], N lanes of `Dual3`: each lane runs exactly the IEEE
//! operations `Dual3` runs for that point (value and three partials, same
//! association, constants carried as duals with zero gradient where the
//! kernel carries them so, no FMA), so a lane gives the scalar gradient's
//! bits. Branches of the kernel are selects; the lanes the parent module
//! hands to the scalar kernel (and any lane with a non-finite value or
//! partial) are recomputed by `link_field::<Dual3>`. The value part is the
//! value path's value, so both paths return the same bits.

// Lane loops index every array by the lane number on purpose.
#![allow(clippy::needless_range_loop)]

use std::ops::{Add, Div, Mul, Neg, Sub};

use super::{field_block, integrals_block, pick, Group, Isa, Lane, GROUP, K, KL, M, V};
use crate::batch::gradient_over;
use crate::kernel::{link_term, Link, Params};
use crate::real::{atan2_lanes, ln1p_lanes, Dual3, Num};

/// N lanes of [`Dual3`]: values and the three partials.
#[derive(Clone, Copy)]
struct D<const N: usize> {
    v: V<N>,
    g: [V<N>; 3],
}

impl<const N: usize> D<N> {
    /// `Dual3::cst`.
    #[inline(always)]
    fn c(x: f64) -> D<N> {
        D {
            v: V::s(x),
            g: [V::s(0.0); 3],
        }
    }
    /// Lane `i`: the `Dual3` it holds.
    #[inline(always)]
    fn lane(&self, i: usize) -> Dual3 {
        Dual3::new(
            self.v.0[i],
            [self.g[0].0[i], self.g[1].0[i], self.g[2].0[i]],
        )
    }
    /// `f(i)` for every lane i, where f is a `Dual3` operation on lane i.
    /// One loop over the lanes for the value and the three partials rather
    /// than one per component (README, Installing: LLVM's loop passes cost
    /// in proportion to the loops times the size of the function they are
    /// in), and the arithmetic is `Dual3`'s own.
    #[inline(always)]
    fn lanes(f: impl Fn(usize) -> Dual3) -> D<N> {
        let mut r = D::c(0.0);
        for i in 0..N {
            let d = f(i);
            r.v.0[i] = d.v;
            r.g[0].0[i] = d.g[0];
            r.g[1].0[i] = d.g[1];
            r.g[2].0[i] = d.g[2];
        }
        r
    }
    #[inline(always)]
    fn chain(self, v: V<N>, d: V<N>) -> D<N> {
        D::lanes(|i| self.lane(i).chain(v.0[i], d.0[i]))
    }
    #[inline(always)]
    fn sqrt(self) -> D<N> {
        let s = self.v.sqrt();
        self.chain(s, V::s(0.5) / s)
    }
    #[inline(always)]
    fn ln_1p(self) -> D<N> {
        self.chain(ln1p_lanes(self.v), V::s(1.0) / (V::s(1.0) + self.v))
    }
    /// `Dual3::atan2` (self = y).
    #[inline(always)]
    fn atan2(self, x: D<N>) -> D<N> {
        let r2 = x.v * x.v + self.v * self.v;
        let (a, b) = (x.v / r2, -self.v / r2);
        D {
            v: atan2_lanes(self.v, x.v),
            g: [
                a * self.g[0] + b * x.g[0],
                a * self.g[1] + b * x.g[1],
                a * self.g[2] + b * x.g[2],
            ],
        }
    }
    /// A lane constant: `Dual3::cst` of each lane.
    #[inline(always)]
    fn cv(v: V<N>) -> D<N> {
        D {
            v,
            g: [V::s(0.0); 3],
        }
    }
    /// `Real::abs`.
    #[inline(always)]
    fn abs(self) -> D<N> {
        dsel(self.v.lt_(V::s(0.0)), -self, self)
    }
    /// `Real::max0`.
    #[inline(always)]
    fn max0(self) -> D<N> {
        dsel(self.v.gt(V::s(0.0)), self, D::c(0.0))
    }
    /// `Real::recip`: cst(1) / self.
    #[inline(always)]
    fn recip(self) -> D<N> {
        D::c(1.0) / self
    }
    /// Lanes whose value and partials are all finite.
    #[inline(always)]
    #[allow(clippy::eq_op)]
    fn finite(self) -> M<N> {
        let z = V::s(0.0);
        (self.v - self.v)
            .eq_(z)
            .and((self.g[0] - self.g[0]).eq_(z))
            .and((self.g[1] - self.g[1]).eq_(z))
            .and((self.g[2] - self.g[2]).eq_(z))
    }
}

#[inline(always)]
fn dsel<const N: usize>(m: M<N>, a: D<N>, b: D<N>) -> D<N> {
    D::lanes(|i| {
        let (a, b, m) = (a.lane(i), b.lane(i), m.0[i]);
        Dual3::new(
            pick(m, a.v, b.v),
            [
                pick(m, a.g[0], b.g[0]),
                pick(m, a.g[1], b.g[1]),
                pick(m, a.g[2], b.g[2]),
            ],
        )
    })
}

impl<const N: usize> Add for D<N> {
    type Output = D<N>;
    #[inline(always)]
    fn add(self, o: D<N>) -> D<N> {
        D::lanes(|i| self.lane(i) + o.lane(i))
    }
}
impl<const N: usize> Sub for D<N> {
    type Output = D<N>;
    #[inline(always)]
    fn sub(self, o: D<N>) -> D<N> {
        D::lanes(|i| self.lane(i) - o.lane(i))
    }
}
impl<const N: usize> Mul for D<N> {
    type Output = D<N>;
    #[inline(always)]
    fn mul(self, o: D<N>) -> D<N> {
        D::lanes(|i| self.lane(i) * o.lane(i))
    }
}
impl<const N: usize> Div for D<N> {
    type Output = D<N>;
    #[inline(always)]
    fn div(self, o: D<N>) -> D<N> {
        D::lanes(|i| self.lane(i) / o.lane(i))
    }
}
impl<const N: usize> Neg for D<N> {
    type Output = D<N>;
    #[inline(always)]
    fn neg(self) -> D<N> {
        D::lanes(|i| -self.lane(i))
    }
}
// `Dual3` op `f64` with an f64 that varies by lane (a link constant of a
// block of links, or one link's broadcast).
impl<const N: usize> Add<V<N>> for D<N> {
    type Output = D<N>;
    #[inline(always)]
    fn add(self, o: V<N>) -> D<N> {
        D::lanes(|i| self.lane(i) + o.0[i])
    }
}
impl<const N: usize> Sub<V<N>> for D<N> {
    type Output = D<N>;
    #[inline(always)]
    fn sub(self, o: V<N>) -> D<N> {
        D::lanes(|i| self.lane(i) - o.0[i])
    }
}
impl<const N: usize> Mul<V<N>> for D<N> {
    type Output = D<N>;
    #[inline(always)]
    fn mul(self, o: V<N>) -> D<N> {
        D::lanes(|i| self.lane(i) * o.0[i])
    }
}
impl<const N: usize> Add<f64> for D<N> {
    type Output = D<N>;
    #[inline(always)]
    fn add(self, o: f64) -> D<N> {
        D::lanes(|i| self.lane(i) + o)
    }
}
impl<const N: usize> Sub<f64> for D<N> {
    type Output = D<N>;
    #[inline(always)]
    fn sub(self, o: f64) -> D<N> {
        D::lanes(|i| self.lane(i) - o)
    }
}
impl<const N: usize> Mul<f64> for D<N> {
    type Output = D<N>;
    #[inline(always)]
    fn mul(self, o: f64) -> D<N> {
        D::lanes(|i| self.lane(i) * o)
    }
}
impl<const N: usize> Div<f64> for D<N> {
    type Output = D<N>;
    #[inline(always)]
    fn div(self, o: f64) -> D<N> {
        D::lanes(|i| self.lane(i) / o)
    }
}

impl<const N: usize> Num<V<N>> for D<N> {
    const SCALAR: bool = false;
    #[inline(always)]
    fn c(x: f64) -> D<N> {
        D::c(x)
    }
    #[inline(always)]
    fn cv(v: V<N>) -> D<N> {
        D::cv(v)
    }
    #[inline(always)]
    fn seeded(v: V<N>, g: [V<N>; 3]) -> D<N> {
        D { v, g }
    }
    #[inline(always)]
    fn val(self) -> V<N> {
        self.v
    }
    #[inline(always)]
    fn sqrt(self) -> D<N> {
        D::sqrt(self)
    }
    #[inline(always)]
    fn recip(self) -> D<N> {
        D::recip(self)
    }
    #[inline(always)]
    fn ln_1p(self) -> D<N> {
        D::ln_1p(self)
    }
    #[inline(always)]
    fn atan2(self, x: D<N>) -> D<N> {
        D::atan2(self, x)
    }
    #[inline(always)]
    fn abs(self) -> D<N> {
        D::abs(self)
    }
    #[inline(always)]
    fn max0(self) -> D<N> {
        D::max0(self)
    }
    #[inline(always)]
    fn sel(m: M<N>, a: D<N>, b: D<N>) -> D<N> {
        dsel(m, a, b)
    }
}

impl<const N: usize> Lane<N> for D<N> {
    /// As `simd::kept`, and every partial finite.
    #[inline(always)]
    fn kept(self) -> M<N> {
        self.finite().and(self.v.ge(V::s(0.0)))
    }
}

/// Adds one link's `Dual3` contribution to a point's sums as
/// `batch::field_gradient_at` does.
#[inline(always)]
fn accumulate(v: &mut f64, g: &mut [f64; 3], d: Dual3) {
    *v += d.v;
    if d.v.is_finite() {
        g[0] += d.g[0];
        g[1] += d.g[1];
        g[2] += d.g[2];
    }
}

/// A link's term from the scalar kernel, added to a point's sums as
/// `batch::gradient_over` adds it where it was not rescaled; a rescaled one
/// marks the point `whole`, to be summed again by `gradient_over`, in range.
#[inline(always)]
fn kernel_term(
    v: &mut f64,
    g: &mut [f64; 3],
    whole: &mut bool,
    link: &Link,
    r: &[f64; 3],
    p: &Params,
) {
    let t = link_term::<Dual3>(link, r, p);
    if t.e == 0 && t.de == 0 {
        accumulate(v, g, t.m);
    } else {
        *whole = true;
    }
}

/// A point's field and gradient from its sums (see [`kernel_term`]).
#[inline(always)]
fn summed(v: f64, g: [f64; 3], whole: bool, r: &[f64; 3], ks: &[K], p: &Params) -> (f64, [f64; 3]) {
    let g = if v == f64::INFINITY { [0.0; 3] } else { g };
    if whole {
        gradient_over(r, ks.iter().map(|k| k.link), p)
    } else {
        (v, g)
    }
}

/// The field and its gradient at `points`: per point, the same sums in the
/// same order as `batch::field_gradient_at`. `rescaled[i]`, where given, is
/// whether point i had a term the kernel rescaled (its gradient then came
/// back from m·2^e and may have lost bits to the range).
#[inline(always)]
fn gradient_lanes<const N: usize>(
    points: &[[f64; 3]],
    ks: &[K],
    p: &Params,
    out: &mut [(f64, [f64; 3])],
    mut rescaled: Option<&mut [bool]>,
) {
    let mut acc = [0.0f64; GROUP];
    let mut accg = [[0.0f64; 3]; GROUP];
    let mut whole = [false; GROUP];
    let mut g = Group::new();
    for (c, (pts, out)) in points.chunks(GROUP).zip(out.chunks_mut(GROUP)).enumerate() {
        let n = pts.len();
        acc[..n].fill(0.0);
        accg[..n].fill([0.0; 3]);
        whole[..n].fill(false);
        g.load(pts);
        for k in ks {
            let link = k.link;
            if k.w == 0.0 || !link.in_lanes() {
                for i in 0..n {
                    kernel_term(&mut acc[i], &mut accg[i], &mut whole[i], link, &pts[i], p);
                }
                continue;
            }
            g.split(k);
            let kl = KL::<N>::gather(std::slice::from_ref(k));
            let moments = |_| {
                let mu = link.speed_moments();
                mu.map(V::s)
            };
            for (blk, far) in g.blocks::<N>() {
                let (d, redo) = field_block::<N, D<N>>(
                    &kl,
                    p,
                    &g.lanes::<N>(blk),
                    Some(M::splat(far)),
                    Some(moments),
                );
                for (l, &i) in blk.iter().enumerate() {
                    let i = i as usize;
                    if redo.0[l] != 0 {
                        kernel_term(&mut acc[i], &mut accg[i], &mut whole[i], link, &pts[i], p);
                    } else {
                        acc[i] += d.v.0[l];
                        accg[i][0] += d.g[0].0[l];
                        accg[i][1] += d.g[1].0[l];
                        accg[i][2] += d.g[2].0[l];
                    }
                }
            }
        }
        for i in 0..n {
            out[i] = summed(acc[i], accg[i], whole[i], &pts[i], ks, p);
        }
        if let Some(r) = rescaled.as_deref_mut() {
            r[c * GROUP..c * GROUP + n].copy_from_slice(&whole[..n]);
        }
    }
}

/// [`gradient_lanes`] with every term from the scalar kernel (the same
/// bits): the baseline code's, for CPUs without AVX2. SSE2 lanes would be
/// about 1.3× faster and took a quarter of the crate's build (README,
/// Installing).
fn gradient_by_kernel(
    points: &[[f64; 3]],
    ks: &[K],
    p: &Params,
    out: &mut [(f64, [f64; 3])],
    mut rescaled: Option<&mut [bool]>,
) {
    for (i, (r, o)) in points.iter().zip(out.iter_mut()).enumerate() {
        let (mut v, mut g, mut whole) = (0.0, [0.0; 3], false);
        for k in ks {
            kernel_term(&mut v, &mut g, &mut whole, k.link, r, p);
        }
        *o = summed(v, g, whole, r, ks, p);
        if let Some(rs) = rescaled.as_deref_mut() {
            rs[i] = whole;
        }
    }
}

/// The integrals (I1, I2, I3) and their gradients at one point r for each
/// link of `ks`, N links at a time in lanes (`integrals_block` with the
/// roles swapped): `out[l]` has the bits of the kernel's own integrals of
/// link l where it takes the point as written, and is None where the
/// kernel must take the link itself (a lane the lanes hand over, or a
/// non-finite integral or partial).
#[inline(always)]
fn integrals_links<const N: usize>(r: &[f64; 3], ks: &[K], out: &mut [Option<[Dual3; 3]>]) {
    let rl = [V::s(r[0]), V::s(r[1]), V::s(r[2])];
    for (blk, o) in ks.chunks(N).zip(out.chunks_mut(N)) {
        let k = KL::<N>::gather(blk);
        // The moments of the far lanes' links only (each computed once per
        // link, on first need, as the kernel does).
        let moments = |far: M<N>| {
            std::array::from_fn(|t| {
                V(std::array::from_fn(|l| match blk.get(l) {
                    Some(kl) if far.0[l] != 0 => kl.link.speed_moments()[t],
                    _ => 0.0,
                }))
            })
        };
        let (i, redo) = integrals_block::<N, D<N>>(&k, &rl, None, Some(moments));
        let ok = redo
            .not()
            .and(i[0].finite())
            .and(i[1].finite())
            .and(i[2].finite());
        for (l, o) in o.iter_mut().enumerate() {
            *o = (ok.0[l] != 0).then(|| [i[0].lane(l), i[1].lane(l), i[2].lane(l)]);
        }
    }
}

/// The field and its gradient at every point of `points` (a chunk).
pub(crate) fn gradient_chunk(
    points: &[[f64; 3]],
    links: &[Link],
    p: &Params,
    out: &mut [(f64, [f64; 3])],
    rescaled: Option<&mut [bool]>,
    isa: Isa,
) {
    assert_eq!(points.len(), out.len());
    if let Some(r) = &rescaled {
        assert_eq!(r.len(), out.len());
    }
    let ks: Vec<K> = links.iter().map(|l| K::new(l, p)).collect();
    on_isa!(isa, gradient_lanes::<avx512: 8, avx2: 4, generic: else {
        gradient_by_kernel(points, &ks, p, out, rescaled)
    }>(
        points: &[[f64; 3]] = points,
        ks: &[K] = &ks,
        p: &Params = p,
        out: &mut [(f64, [f64; 3])] = out,
        rescaled: Option<&mut [bool]> = rescaled,
    ))
}

/// Link constants in the form the lanes read them, set up once for a
/// sequence of evaluations at one point each against the same links (the
/// worst-point search of `chain`).
pub(crate) struct LinkConsts<'a>(Vec<K<'a>>);

impl<'a> LinkConsts<'a> {
    pub(crate) fn new(links: &'a [Link], p: &Params) -> LinkConsts<'a> {
        LinkConsts(links.iter().map(|l| K::new(l, p)).collect())
    }
}

/// [`integrals_at`] with N links a pass whatever the CPU (as baseline
/// code): the link lanes' tests on machines without AVX-512.
#[cfg(test)]
pub(crate) fn integrals_at_lanes<const N: usize>(
    r: &[f64; 3],
    ks: &LinkConsts,
    out: &mut [Option<[Dual3; 3]>],
) {
    integrals_links::<N>(r, &ks.0, out)
}

/// Whether `isa` takes links in lanes ([`integrals_at`]): only AVX-512's 8
/// lanes do; with AVX2's 4 the link lanes cost more than the scalar kernel
/// they replace (README, Speed).
pub(crate) fn has_link_lanes(isa: Isa) -> bool {
    isa == Isa::Avx512
}

/// [`integrals_links`] for the links of `ks`, one entry of `out` each; for
/// an `isa` without link lanes ([`has_link_lanes`]) every entry is None and
/// the scalar kernel takes every link.
pub(crate) fn integrals_at(
    r: &[f64; 3],
    ks: &LinkConsts,
    out: &mut [Option<[Dual3; 3]>],
    isa: Isa,
) {
    assert_eq!(ks.0.len(), out.len());
    on_isa!(isa, integrals_links::<avx512: 8, generic: else { out.fill(None) }>(
        r: &[f64; 3] = r,
        ks: &[K] = &ks.0,
        out: &mut [Option<[Dual3; 3]>] = out,
    ))
}
