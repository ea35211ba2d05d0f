//! The value path over blocks of points in vector lanes, the link set-up N
//! links at a time (`links_chunk`), and a few points against blocks of links
//! in lanes (`field_rows`, a control loop's single call).
//!
//! `kernel::link_field::<f64>` is the definition. This module evaluates the
//! same closed forms for N points at once, each lane running exactly the
//! sequence of IEEE operations the scalar kernel runs for that point (same
//! association, no FMA, the same branch-free ln1p/atan2 of `real`), so a lane
//! gives the scalar kernel's bits. What the scalar kernel decides by a branch
//! is computed for the whole block and selected per lane (both sides where
//! both occur in the block); the regimes not written here are detected per
//! lane and that lane is recomputed by the scalar kernel:
//!
//! * vectorised: the general closed forms (foot inside or outside), the
//!   vanishing-speed form of I2, the far-field series, links at rest (the
//!   forms of I2 and the series are `kernel.rs`'s own functions, over
//!   `real::Num`);
//! * scalar, per lane: the compensated cross product (h ≪ |r − r_a|), the
//!   double-double foot velocity, singular points (on a link), any
//!   non-finite lane; per link: zero-length links.
//!
//! A point's value therefore does not depend on its lane, its block, or
//! whether it went through the vector or the scalar code. The gradient path
//! (`grad`) does the same for `kernel::link_field::<Dual3>`.

// Lane loops index every array by the lane number on purpose: one body, one
// lane, the same operations as the scalar kernel.
#![allow(clippy::needless_range_loop)]

use std::ops::{Add, Div, Mul, Neg, Sub};

use crate::geometry::{norm, sub};
use crate::kernel::{
    cross_trusted, dot_c, far_series, foot_normal, lanes_take, link_field, near_integrals,
    point_potential, rounded, seeded_geometry, setup, speed_as_written, speed_moments, FarLink,
    Frame, GeomK, Geometry, Link, NearK, NearPoint, Params, Rounded, RoundedLink, Setup, SpeedK,
    FAR_TERMS, LANE_MAX, LANE_MIN_LEN,
};
use crate::real::{
    atan2_lanes, exp_f64_bits, ln1p_lanes, log_split_bits, mid_unscale_bits, unscale_bits, Lanes,
    Mask, Num, SIGN_BIT,
};

/// The one instruction-set dispatch of the lanes: calls the lane function
/// `f::<N>(args)` compiled for `isa`, with N the lane count given for it
/// (`avx512`, `avx2`, and `generic` for the baseline code every x86-64 and
/// every other target runs). Each set's call sits in a `#[target_feature]`
/// wrapper, so that the generic lane code inlined into it is compiled for
/// that set, and each wrapper in a module of its own, which rustc gives a
/// codegen unit of its own: the copies compile in parallel (README,
/// Installing). The caller vouches that `isa` runs on this CPU (`best_isa`,
/// `batch::isa_available`). With `generic: else { … }` the sets without a
/// lane count run the block instead (no lanes compiled for them).
macro_rules! on_isa {
    ($isa:expr, $f:ident::<avx512: $n8:literal, avx2: $n4:literal, generic: $n:literal>
        ($($a:ident: $t:ty = $v:expr),* $(,)?)) => {{
        on_isa!(@wrapper generic: $f::<$n>($($a: $t),*));
        on_isa!($isa, $f::<avx512: $n8, avx2: $n4, generic: else {
            // SAFETY: baseline code, which every CPU of the target runs.
            unsafe { generic::run($($v),*) }
        }>($($a: $t = $v),*))
    }};
    ($isa:expr, $f:ident::<avx512: $n8:literal, avx2: $n4:literal, generic: else $other:block>
        ($($a:ident: $t:ty = $v:expr),* $(,)?)) => {{
        #[cfg(target_arch = "x86_64")]
        on_isa!(@wrapper avx512 #[target_feature(enable = "avx512f")]: $f::<$n8>($($a: $t),*));
        #[cfg(target_arch = "x86_64")]
        on_isa!(@wrapper avx2 #[target_feature(enable = "avx2")]: $f::<$n4>($($a: $t),*));
        match $isa {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the caller's isa runs on this CPU (see the macro).
            Isa::Avx512 => unsafe { avx512::run($($v),*) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as above.
            Isa::Avx2 => unsafe { avx2::run($($v),*) },
            _ => $other,
        }
    }};
    ($isa:expr, $f:ident::<avx512: $n8:literal, generic: else $other:block>
        ($($a:ident: $t:ty = $v:expr),* $(,)?)) => {{
        #[cfg(target_arch = "x86_64")]
        on_isa!(@wrapper avx512 #[target_feature(enable = "avx512f")]: $f::<$n8>($($a: $t),*));
        match $isa {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the caller's isa runs on this CPU (see the macro).
            Isa::Avx512 => unsafe { avx512::run($($v),*) },
            _ => $other,
        }
    }};
    // One instruction set's wrapper, in a module of its own.
    (@wrapper $set:ident $(#[$attr:meta])*: $f:ident::<$n:literal>($($a:ident: $t:ty),*)) => {
        mod $set {
            use super::*;
            $(#[$attr])*
            pub(super) unsafe fn run($($a: $t),*) {
                $f::<$n>($($a),*)
            }
        }
    };
}

mod grad;
pub(crate) use grad::{gradient_chunk, has_link_lanes, integrals_at, LinkConsts};

/// N f64 lanes.
#[derive(Clone, Copy)]
pub(crate) struct V<const N: usize>([f64; N]);
/// A lane mask: all ones (true) or zero.
#[derive(Clone, Copy)]
pub(crate) struct M<const N: usize>([u64; N]);

macro_rules! binop {
    ($tr:ident, $f:ident, $op:tt) => {
        impl<const N: usize> $tr for V<N> {
            type Output = V<N>;
            #[inline(always)]
            fn $f(self, o: V<N>) -> V<N> {
                let mut r = [0.0; N];
                for i in 0..N {
                    r[i] = self.0[i] $op o.0[i];
                }
                V(r)
            }
        }
        impl<const N: usize> $tr<f64> for V<N> {
            type Output = V<N>;
            #[inline(always)]
            fn $f(self, o: f64) -> V<N> {
                let mut r = [0.0; N];
                for i in 0..N {
                    r[i] = self.0[i] $op o;
                }
                V(r)
            }
        }
    };
}
binop!(Add, add, +);
binop!(Sub, sub, -);
binop!(Mul, mul, *);
binop!(Div, div, /);

impl<const N: usize> From<f64> for V<N> {
    #[inline(always)]
    fn from(v: f64) -> V<N> {
        V([v; N])
    }
}

impl<const N: usize> Neg for V<N> {
    type Output = V<N>;
    #[inline(always)]
    fn neg(self) -> V<N> {
        let mut r = [0.0; N];
        for i in 0..N {
            r[i] = -self.0[i];
        }
        V(r)
    }
}

macro_rules! cmp {
    ($f:ident, $op:tt) => {
        #[inline(always)]
        fn $f(self, o: V<N>) -> M<N> {
            let mut r = [0u64; N];
            for i in 0..N {
                r[i] = if self.0[i] $op o.0[i] { u64::MAX } else { 0 };
            }
            M(r)
        }
    };
}

impl<const N: usize> V<N> {
    #[inline(always)]
    fn s(v: f64) -> V<N> {
        V([v; N])
    }
    #[inline(always)]
    fn sqrt(self) -> V<N> {
        let mut r = [0.0; N];
        for i in 0..N {
            r[i] = self.0[i].sqrt();
        }
        V(r)
    }
    cmp!(gt, >);
    cmp!(ge, >=);
    cmp!(lt_, <);
    cmp!(le_, <=);
    cmp!(eq_, ==);
    /// `Real::abs` of the kernel: −x where x < 0 (so −0 stays −0).
    #[inline(always)]
    fn rabs(self) -> V<N> {
        sel(self.lt_(V::s(0.0)), -self, self)
    }
    /// `Real::max0` of the kernel.
    #[inline(always)]
    fn max0(self) -> V<N> {
        sel(self.gt(V::s(0.0)), self, V::s(0.0))
    }
    /// `real::unscale_bits` per lane.
    #[inline(always)]
    fn unscale(self) -> V<N> {
        let mut r = [0.0; N];
        for i in 0..N {
            r[i] = unscale_bits(self.0[i]);
        }
        V(r)
    }
    /// `real::exp_f64_bits` per lane.
    #[inline(always)]
    fn exp_f(self) -> V<N> {
        let mut r = [0.0; N];
        for i in 0..N {
            r[i] = exp_f64_bits(self.0[i]);
        }
        V(r)
    }
}

impl<const N: usize> M<N> {
    #[inline(always)]
    fn and(self, o: M<N>) -> M<N> {
        let mut r = [0u64; N];
        for i in 0..N {
            r[i] = self.0[i] & o.0[i];
        }
        M(r)
    }
    #[inline(always)]
    fn or(self, o: M<N>) -> M<N> {
        let mut r = [0u64; N];
        for i in 0..N {
            r[i] = self.0[i] | o.0[i];
        }
        M(r)
    }
    #[inline(always)]
    fn not(self) -> M<N> {
        let mut r = [0u64; N];
        for i in 0..N {
            r[i] = !self.0[i];
        }
        M(r)
    }
    #[inline(always)]
    fn any(self) -> bool {
        let mut a = 0;
        for i in 0..N {
            a |= self.0[i];
        }
        a != 0
    }
    #[inline(always)]
    fn all(self) -> bool {
        let mut a = u64::MAX;
        for i in 0..N {
            a &= self.0[i];
        }
        a != 0
    }
    #[inline(always)]
    fn none() -> M<N> {
        M([0; N])
    }
    /// Every lane `b`.
    #[inline(always)]
    fn splat(b: bool) -> M<N> {
        M([0u64.wrapping_sub(b as u64); N])
    }
}

#[inline(always)]
fn sel<const N: usize>(m: M<N>, a: V<N>, b: V<N>) -> V<N> {
    let mut r = [0.0; N];
    for i in 0..N {
        r[i] = pick(m.0[i], a.0[i], b.0[i]);
    }
    V(r)
}

/// One lane of [`sel`]: a where the mask is all ones, b where it is zero.
#[inline(always)]
fn pick(m: u64, a: f64, b: f64) -> f64 {
    f64::from_bits((a.to_bits() & m) | (b.to_bits() & !m))
}

impl<const N: usize> Lanes for V<N> {
    type Mask = M<N>;
    #[inline(always)]
    fn splat(v: f64) -> Self {
        V([v; N])
    }
    #[inline(always)]
    fn lt(self, o: Self) -> M<N> {
        self.lt_(o)
    }
    #[inline(always)]
    fn le(self, o: Self) -> M<N> {
        self.le_(o)
    }
    #[inline(always)]
    fn gt(self, o: Self) -> M<N> {
        V::gt(self, o)
    }
    #[inline(always)]
    fn ge(self, o: Self) -> M<N> {
        V::ge(self, o)
    }
    #[inline(always)]
    fn eq(self, o: Self) -> M<N> {
        self.eq_(o)
    }
    #[inline(always)]
    fn select(m: M<N>, a: Self, b: Self) -> Self {
        sel(m, a, b)
    }
    #[inline(always)]
    fn abs_bits(self) -> Self {
        let mut r = [0.0; N];
        for i in 0..N {
            r[i] = f64::from_bits(self.0[i].to_bits() & !SIGN_BIT);
        }
        V(r)
    }
    #[inline(always)]
    fn copysign(self, sign: Self) -> Self {
        let mut r = [0.0; N];
        for i in 0..N {
            r[i] = f64::from_bits(
                (self.0[i].to_bits() & !SIGN_BIT) | (sign.0[i].to_bits() & SIGN_BIT),
            );
        }
        V(r)
    }
    #[inline(always)]
    fn log_split(self) -> (Self, Self, Self) {
        let (mut k, mut m, mut p) = ([0.0; N], [0.0; N], [0.0; N]);
        for i in 0..N {
            (k[i], m[i], p[i]) = log_split_bits(self.0[i]);
        }
        (V(k), V(m), V(p))
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        V::sqrt(self)
    }
    #[inline(always)]
    fn unscale(self) -> Self {
        V::unscale(self)
    }
    #[inline(always)]
    fn exp_f(self) -> Self {
        V::exp_f(self)
    }
    #[inline(always)]
    fn mid_unscale(self, o: Self) -> Self {
        let mut r = [0.0; N];
        for i in 0..N {
            r[i] = mid_unscale_bits(self.0[i], o.0[i]);
        }
        V(r)
    }
}

/// A number in N lanes: `V<N>`, values, or `grad::D<N>`, values with
/// their three partials. Its arithmetic, constants, tests (on `val`),
/// selects and functions are those of `real::Num` over a constant per lane,
/// over which the closed forms of `kernel.rs` are written once; this adds
/// what only the lanes' assembly uses, the test of the lanes whose result
/// stands. Each operation is, lane
/// by lane, the one the scalar kernel runs on `f64` or on `Dual3`, so
/// either gives the kernel's bits.
pub(crate) trait Lane<const N: usize>: Num<V<N>> {
    /// The lanes whose result `kernel::link_field` returns as it is.
    fn kept(self) -> M<N>;
}

impl<const N: usize> Mask for M<N> {
    #[inline(always)]
    fn and(self, o: M<N>) -> M<N> {
        M::and(self, o)
    }
    #[inline(always)]
    fn or(self, o: M<N>) -> M<N> {
        M::or(self, o)
    }
    #[inline(always)]
    fn not(self) -> M<N> {
        M::not(self)
    }
    #[inline(always)]
    fn any(self) -> bool {
        M::any(self)
    }
    #[inline(always)]
    fn all(self) -> bool {
        M::all(self)
    }
    #[inline(always)]
    fn none() -> M<N> {
        M::none()
    }
}

impl<const N: usize> Num<V<N>> for V<N> {
    const SCALAR: bool = false;
    #[inline(always)]
    fn c(x: f64) -> V<N> {
        V::s(x)
    }
    #[inline(always)]
    fn cv(v: V<N>) -> V<N> {
        v
    }
    #[inline(always)]
    fn seeded(v: V<N>, _: [V<N>; 3]) -> V<N> {
        v
    }
    #[inline(always)]
    fn val(self) -> V<N> {
        self
    }
    #[inline(always)]
    fn sqrt(self) -> V<N> {
        V::sqrt(self)
    }
    #[inline(always)]
    fn recip(self) -> V<N> {
        V::s(1.0) / self
    }
    #[inline(always)]
    fn ln_1p(self) -> V<N> {
        ln1p_lanes(self)
    }
    #[inline(always)]
    fn atan2(self, x: V<N>) -> V<N> {
        atan2_lanes(self, x)
    }
    #[inline(always)]
    fn abs(self) -> V<N> {
        self.rabs()
    }
    #[inline(always)]
    fn max0(self) -> V<N> {
        V::max0(self)
    }
    #[inline(always)]
    fn sel(m: M<N>, a: V<N>, b: V<N>) -> V<N> {
        sel(m, a, b)
    }
}

impl<const N: usize> Lane<N> for V<N> {
    #[inline(always)]
    fn kept(self) -> M<N> {
        kept(self)
    }
}

/// Per-link constants, in the form the scalar kernel computes them.
struct K<'a> {
    link: &'a Link,
    /// Weight of the link (1, or L under length weighting).
    w: f64,
}

impl<'a> K<'a> {
    fn new(link: &'a Link, p: &Params) -> K<'a> {
        K {
            link,
            w: p.weight(link),
        }
    }
}

/// `kernel::link_field` for a lane the vector code hands over, out of line
/// (the lane loops stay small).
#[inline(never)]
fn scalar_field(link: &Link, r: &[f64; 3], p: &Params) -> f64 {
    link_field::<f64>(link, r, p)
}

/// The lanes whose value `kernel::link_field` returns as it is: finite
/// and not negative (NaN, ±inf and a negative rounding are its to decide;
/// so is −0). Written as x − x = 0 and a clear sign bit: LLVM folds
/// `0 <= x && x < inf` into an `is_fpclass` that it lowers lane by lane in
/// scalar code (20 % of the value path).
#[inline(always)]
#[allow(clippy::eq_op)]
fn kept<const N: usize>(val: V<N>) -> M<N> {
    let mut sign = [0u64; N];
    for i in 0..N {
        sign[i] = ((val.0[i].to_bits() as i64) >> 63) as u64;
    }
    (val - val).eq_(V::s(0.0)).and(M(sign).not())
}

/// `kernel::far_field`: (I2, I3) by the series about the links' midpoints
/// (`kernel::far_series`, the kernel's own source), with `mu` their speed
/// moments.
#[inline(always)]
fn far_field<const N: usize, T: Lane<N>>(
    k: &KL<N>,
    dc: &[T; 3],
    mu: &[V<N>; FAR_TERMS + 1],
) -> (T, T) {
    far_series(dc, &k.e, k.len, &k.far, mu)
}

/// A group of points in structure-of-arrays form (one array per coordinate,
/// loaded once and read by every link), and its split into the points a
/// link sees in its near field and those in its far field.
struct Group {
    xyz: [[f64; GROUP]; 3],
    n: usize,
    is_far: [bool; GROUP],
    near: [u16; GROUP],
    far: [u16; GROUP],
    nf: usize,
}

impl Group {
    fn new() -> Group {
        Group {
            xyz: [[0.0; GROUP]; 3],
            n: 0,
            is_far: [false; GROUP],
            near: [0; GROUP],
            far: [0; GROUP],
            nf: 0,
        }
    }

    #[inline(always)]
    fn load(&mut self, pts: &[[f64; 3]]) {
        self.n = pts.len().min(GROUP);
        for (i, q) in pts.iter().take(GROUP).enumerate() {
            self.xyz[0][i] = q[0];
            self.xyz[1][i] = q[1];
            self.xyz[2][i] = q[2];
        }
    }

    /// Sorts the points by the kernel's far-field test for link `k`, so that
    /// a block of lanes needs one closed form (the value lanes test each
    /// lane again, the gradient lanes take the block's side). The test runs
    /// in lanes over the coordinate arrays; the sort is branch-free (both
    /// lists take each index, one count moves), since near and far points
    /// interleave unpredictably around a short link: a scalar loop with a
    /// branch took ≈ 10 % of the value path. A group wholly on one side (for
    /// a long link, every group of a robot's workspace) is not sorted: its
    /// side's list is the group's own order, `ORDER`.
    #[inline(always)]
    fn split(&mut self, k: &K) {
        let (n, mid, far2) = (self.n, k.link.geom.mid, k.link.geom.far2);
        let [x, y, z] = &self.xyz;
        let mut nf = 0;
        // A link at rest has no far field (every point near: nf = 0).
        if !k.link.at_rest {
            for i in 0..n {
                let (dx, dy, dz) = (x[i] - mid[0], y[i] - mid[1], z[i] - mid[2]);
                let far = dx * dx + dy * dy + dz * dz >= far2;
                self.is_far[i] = far;
                nf += far as usize;
            }
        }
        self.nf = nf;
        if nf == 0 || nf == n {
            return;
        }
        let mut nf = 0;
        for i in 0..n {
            // i − nf and nf are at most i < GROUP; the mask tells the
            // compiler so, and the bounds checks go.
            self.near[(i - nf) & (GROUP - 1)] = i as u16;
            self.far[nf & (GROUP - 1)] = i as u16;
            nf += self.is_far[i] as usize;
        }
    }

    /// The near points, then the far ones, in blocks of at most N, each
    /// with whether it is far.
    #[inline(always)]
    fn blocks<const N: usize>(&self) -> impl Iterator<Item = (&[u16], bool)> {
        let (near, far): (&[u16], &[u16]) = if self.nf == 0 {
            (&ORDER[..self.n], &[])
        } else if self.nf == self.n {
            (&[], &ORDER[..self.n])
        } else {
            (&self.near[..self.n - self.nf], &self.far[..self.nf])
        };
        near.chunks(N)
            .map(|b| (b, false))
            .chain(far.chunks(N).map(|b| (b, true)))
    }

    /// The points `blk` (a block from `blocks`) in lanes; a partial block is
    /// padded with copies of its last point. A full block of consecutive
    /// points (every full block of a link that sees the whole group on one
    /// side of its far-field sphere) is read straight from the coordinate
    /// arrays.
    #[inline(always)]
    fn lanes<const N: usize>(&self, blk: &[u16]) -> [V<N>; 3] {
        let cnt = blk.len();
        let first = blk[0] as usize;
        let mut r = [V::<N>::s(0.0); 3];
        if consecutive::<N>(blk) {
            for (rc, c) in r.iter_mut().zip(&self.xyz) {
                rc.0.copy_from_slice(&c[first..first + N]);
            }
        } else {
            for l in 0..N {
                let i = blk[l.min(cnt - 1)] as usize;
                for (rc, c) in r.iter_mut().zip(&self.xyz) {
                    rc.0[l] = c[i];
                }
            }
        }
        r
    }
}

/// Whether `blk` (a block from `Group::blocks`) is N consecutive points;
/// its indices increase, so the last one tells.
#[inline(always)]
fn consecutive<const N: usize>(blk: &[u16]) -> bool {
    blk.len() == N && blk[N - 1] as usize == blk[0] as usize + N - 1
}

/// Points per group: each link's points are sorted into near and far ones
/// within a group, so that a block of lanes needs one closed form.
const GROUP: usize = 256;
const _: () = assert!(GROUP.is_power_of_two() && GROUP <= 1 << 16);

/// 0, 1, …, GROUP − 1: the list of a group's points in their own order.
static ORDER: [u16; GROUP] = {
    let mut o = [0u16; GROUP];
    let mut i = 0;
    while i < GROUP {
        o[i] = i as u16;
        i += 1;
    }
    o
};

/// The field at `points` (eq. 9). For each group of points the links are
/// taken in order, and each link's contribution is added to every point's
/// running sum: per point, the same sum in the same order as `field_at`.
#[inline(always)]
fn field_lanes<const N: usize>(points: &[[f64; 3]], ks: &[K], p: &Params, out: &mut [f64]) {
    let mut acc = [0.0f64; GROUP];
    let mut g = Group::new();
    for (pts, out) in points.chunks(GROUP).zip(out.chunks_mut(GROUP)) {
        let n = pts.len();
        acc[..n].fill(0.0);
        g.load(pts);
        for k in ks {
            let link = k.link;
            if k.w == 0.0 {
                for a in &mut acc[..n] {
                    *a += 0.0;
                }
                continue;
            }
            if !link.in_lanes() {
                for (a, r) in acc[..n].iter_mut().zip(pts) {
                    *a += scalar_field(link, r, p);
                }
                continue;
            }
            g.split(k);
            // The lanes test the far field themselves: passing each block's
            // side instead, and so evaluating one closed form without the
            // masks, made this path 8 % slower (it did not for the gradient).
            let kl = KL::<N>::gather(std::slice::from_ref(k));
            let moments = |_| link.speed_moments().map(V::s);
            for (blk, _) in g.blocks::<N>() {
                let (v, redo) =
                    field_block::<N, V<N>>(&kl, p, &g.lanes::<N>(blk), None, Some(moments));
                if consecutive::<N>(blk) && !redo.any() {
                    let first = blk[0] as usize;
                    for (a, val) in acc[first..first + N].iter_mut().zip(v.0) {
                        *a += val;
                    }
                    continue;
                }
                for (l, &i) in blk.iter().enumerate() {
                    let i = i as usize;
                    let val = if redo.0[l] != 0 {
                        scalar_field(link, &pts[i], p)
                    } else {
                        v.0[l]
                    };
                    acc[i] += val;
                }
            }
        }
        out.copy_from_slice(&acc[..n]);
    }
}

/// Up to N links in lanes (the last one repeated past the block's end):
/// their ends and end velocities, and their `Setup`.
struct LinkBlock<const N: usize> {
    ends: [[V<N>; 3]; 4],
    setup: Setup<V<N>>,
}

impl<const N: usize> LinkBlock<N> {
    #[inline(always)]
    fn new(blk: &[[[f64; 3]; 4]]) -> LinkBlock<N> {
        // Each lane's row looked up once (a partial block repeats its last
        // link), then transposed: indexing `blk` per number checked its
        // bounds 48 times a block of four, a twentieth of a state's time.
        let last = blk.len() - 1;
        let lane: [&[[f64; 3]; 4]; N] = std::array::from_fn(|l| &blk[l.min(last)]);
        let ends = std::array::from_fn(|j| {
            std::array::from_fn(|c| V(std::array::from_fn(|l| lane[l][j][c])))
        });
        let [ra, va, rb, vb] = ends;
        LinkBlock {
            ends,
            setup: setup(ra, va, rb, vb),
        }
    }

    /// The block's link `l` as `Link::new` builds it, bit for bit.
    #[inline(always)]
    fn link(&self, l: usize, row: &[[f64; 3]; 4]) -> Link {
        Link::from_setup(row, &self.setup, |x| x.0[l])
    }
}

/// N links in lanes: what `Link` and `K` hold for one, computed from the
/// links' `Setup` in lanes by the operations `Link::from_setup` and
/// `K::new` apply to one (so each lane has their bits).
struct KL<const N: usize> {
    ra: [V<N>; 3],
    rb: [V<N>; 3],
    va: [V<N>; 3],
    e: [V<N>; 3],
    u: [V<N>; 3],
    w_hat: [V<N>; 3],
    len: V<N>,
    w: V<N>,
    geom: GeomK<V<N>>,
    near: NearK<V<N>>,
    far: FarLink<V<N>>,
    kinds: Kinds<N>,
}

/// Which of the lanes' links are at rest, turn, or are the scalar kernel's,
/// and whether all or any are: tested once for the links, not once per
/// block of points against them.
struct Kinds<const N: usize> {
    at_rest: M<N>,
    /// Ω > 0: the vanishing-speed form of I2 may apply.
    turning: M<N>,
    /// Lanes the scalar kernel takes whole: links whose length is out of
    /// `kernel::LANE_MIN_LEN..=LANE_MAX` (a zero-length one is a point
    /// source), of zero weight, or with speeds out of range (as
    /// `Link::in_lanes`).
    scalar: M<N>,
    all_at_rest: bool,
    any_at_rest: bool,
    any_turning: bool,
    any_scalar: bool,
}

impl<const N: usize> Kinds<N> {
    #[inline(always)]
    fn new(at_rest: M<N>, turning: M<N>, scalar: M<N>) -> Kinds<N> {
        Kinds {
            all_at_rest: at_rest.all(),
            any_at_rest: at_rest.any(),
            any_turning: turning.any(),
            any_scalar: scalar.any(),
            at_rest,
            turning,
            scalar,
        }
    }
}

impl<const N: usize> KL<N> {
    #[inline(always)]
    fn new(b: &LinkBlock<N>, p: &Params) -> KL<N> {
        let ([ra, va, rb, vb], s) = (b.ends, &b.setup);
        let zero = V::s(0.0);
        let (len, om) = (s.len, s.omega);
        let w = if p.length_weighted { len } else { V::s(1.0) };
        let at_rest = s.na.eq_(zero).and(s.nb.eq_(zero));
        let turning = om.gt(zero);
        let scalar = len
            .lt_(V::s(LANE_MIN_LEN))
            .or(len.gt(V::s(LANE_MAX)))
            .or(w.eq_(zero))
            .or(speed_as_written(&va, &vb).not());
        KL {
            ra,
            rb,
            va,
            e: s.e,
            u: s.u,
            w_hat: s.w_hat,
            len,
            w,
            geom: GeomK::new(&ra, &rb, len, s.inv_len, s.na, s.nb),
            near: NearK::from_setup(s),
            far: FarLink::new(&va, &vb, &s.e),
            kinds: Kinds::new(at_rest, turning, scalar),
        }
    }
}

impl<const N: usize> KL<N> {
    /// The constants of `ks[l]` in lane l (the last one in the lanes past
    /// `ks.len()`): one link in every lane for a slice of one, a block of
    /// points against it. Each lane has `K::new`'s bits.
    #[inline(always)]
    fn gather(ks: &[K]) -> KL<N> {
        let last = ks.len() - 1;
        // (Field reads, not closures or function pointers: these inline.)
        macro_rules! v {
            ($($f:ident).+) => {
                V(std::array::from_fn(|l| ks[l.min(last)].$($f).+))
            };
        }
        macro_rules! v3 {
            ($($f:ident).+) => {
                std::array::from_fn(|c| V(std::array::from_fn(|l| ks[l.min(last)].$($f).+[c])))
            };
        }
        macro_rules! m {
            ($e:expr) => {
                M(std::array::from_fn(|l| {
                    let k = &ks[l.min(last)];
                    M::<1>::splat($e(k)).0[0]
                }))
            };
        }
        let at_rest = m!(|k: &K| k.link.at_rest);
        let turning = m!(|k: &K| k.link.near.speed.om > 0.0);
        let scalar = m!(|k: &K| k.w == 0.0 || !k.link.in_lanes());
        KL {
            ra: v3!(link.ra),
            rb: v3!(link.rb),
            va: v3!(link.va),
            e: v3!(link.e),
            u: v3!(link.u),
            w_hat: v3!(link.w_hat),
            len: v!(link.len),
            w: v!(w),
            geom: GeomK {
                inv_l2: v!(link.geom.inv_l2),
                mid: v3!(link.geom.mid),
                far2: v!(link.geom.far2),
                foot_speed: v!(link.geom.foot_speed),
                lane_floor: v!(link.geom.lane_floor),
            },
            near: NearK {
                inv_len: v!(link.near.inv_len),
                inv_omega: v!(link.near.inv_omega),
                omega_vec: v3!(link.near.omega_vec),
                gam: v!(link.near.gam),
                u_va: v!(link.near.u_va),
                abs_thr: v!(link.near.abs_thr),
                speed: SpeedK {
                    om: v!(link.near.speed.om),
                    kap2: v!(link.near.speed.kap2),
                    om2: v!(link.near.speed.om2),
                    two_om: v!(link.near.speed.two_om),
                    sp0: v!(link.near.speed.sp0),
                    sp1: v!(link.near.speed.sp1),
                    sm0: v!(link.near.speed.sm0),
                    sm1: v!(link.near.speed.sm1),
                    len: v!(link.near.speed.len),
                    omega2_j0: v!(link.near.speed.omega2_j0),
                },
            },
            far: FarLink {
                vm: v3!(link.far.vm),
                wv: v3!(link.far.wv),
                c1k: v!(link.far.c1k),
                c2: v!(link.far.c2),
            },
            kinds: Kinds::new(at_rest, turning, scalar),
        }
    }
}

/// The integrals (I1, I2, I3) of the links of `k` at the points `r` in N
/// lanes, and the lanes to redo in scalar: values (`T = V<N>`) or values
/// with their gradients (`T = grad::D<N>`, the geometry seeded with its
/// derivatives). `k` holds one link in every lane (a block of points `r`:
/// `KL::gather` of one) or one link per lane (`r` one point in every lane).
/// `far`: the lanes in the links' far field by the kernel's test, if the
/// caller knows them (a block of points is on one side, `Group::split`),
/// else tested here lane by lane. `moments(far)` gives the far lanes' speed
/// moments, asked for only if a lane is far; without them the far lanes are
/// left to the scalar kernel with the other regimes these lanes leave to
/// it. Where lanes are on both sides, both closed forms are evaluated and
/// selected lane by lane.
#[inline(always)]
fn integrals_block<const N: usize, T: Lane<N>>(
    k: &KL<N>,
    r: &[V<N>; 3],
    far: Option<M<N>>,
    moments: Option<impl FnOnce(M<N>) -> [V<N>; FAR_TERMS + 1]>,
) -> ([T; 3], M<N>) {
    let len = k.len;
    let zero = V::s(0.0);
    // --- geometry (kernel::geometry) ---
    // The kernel's hi + lo of dd::two_diff rounds back to hi = r − r_a (lo
    // is hi's exact rounding error), so a plain difference has its bits.
    // Only where r − r_a overflows do they differ (NaN there, ±inf here),
    // and either makes the lane non-finite and so redone in scalar.
    let Rounded { dv, d1v, c, vf } = rounded(
        &RoundedLink {
            ra: &k.ra,
            rb: &k.rb,
            e: &k.e,
            inv_l2: k.geom.inv_l2,
            va: &k.va,
            wv: &k.far.wv,
        },
        r,
    );
    let cross_ok = cross_trusted(&c, &dv, len);
    let nvec = foot_normal(&k.e, &c, k.geom.inv_l2);
    let hv = norm(&c) * k.near.inv_len;
    let rho0v = norm(&dv);
    let rho1v = norm(&d1v);
    let vf_ok = norm(&vf).ge(k.geom.foot_speed);
    let frame = Frame {
        dv,
        d1v,
        n: nvec,
        h: hv,
        rho0: rho0v,
        rho1: rho1v,
        vf,
    };
    let g: Geometry<T> = seeded_geometry(&frame, &k.u, &k.w_hat, &k.near);
    let (s0, s1, h, rho0, rho1) = (g.s0, g.s1, g.h, g.rho0, g.rho1);
    // --- link_integrals ---
    let foot_inside = s0.val().le_(zero).and(s1.val().ge(zero));
    let singular = rho0v
        .eq_(zero)
        .or(rho1v.eq_(zero))
        .or(hv.eq_(zero).and(foot_inside));
    let mut redo = cross_ok
        .and(vf_ok)
        .and(lanes_take(rho0v, k.geom.lane_floor))
        .not()
        .or(singular);
    if k.kinds.any_scalar {
        redo = redo.or(k.kinds.scalar);
    }
    let h2 = h * h;
    let pot = point_potential(len, rho0, rho1, s0, s1, h2);
    let i1 = pot * k.near.inv_len;
    // (No closures for the two closed forms: a closure is compiled without
    // the caller's target features and, this large, not inlined: 3× slower.)
    let (i2, i3) = if k.kinds.all_at_rest {
        (T::c(0.0), T::c(0.0))
    } else {
        let dcv = from_mid(k, r);
        let far = far.unwrap_or_else(|| far_lanes(k, &dcv));
        let mut far_part = None;
        match moments {
            Some(mu) if far.any() => {
                let dc = [
                    T::seeded(dcv[0], [V::s(1.0), zero, zero]),
                    T::seeded(dcv[1], [zero, V::s(1.0), zero]),
                    T::seeded(dcv[2], [zero, zero, V::s(1.0)]),
                ];
                far_part = Some(far_field(k, &dc, &mu(far)));
            }
            Some(_) => {}
            None => redo = redo.or(far),
        }
        let near_part = if far.all() {
            None
        } else {
            let q = NearPoint {
                g,
                h2,
                pot,
                foot_inside,
            };
            Some(near_integrals(
                &k.near,
                &q,
                far.not(),
                k.kinds.turning,
                k.kinds.any_turning,
            ))
        };
        let (i2, i3) = match (far_part, near_part) {
            (Some(f), None) => f,
            (None, Some(n)) => n,
            (Some((f2, f3)), Some((n2, n3))) => (T::sel(far, f2, n2), T::sel(far, f3, n3)),
            // Every lane far and left to the scalar kernel.
            (None, None) => (T::c(0.0), T::c(0.0)),
        };
        if k.kinds.any_at_rest {
            (
                T::sel(k.kinds.at_rest, T::c(0.0), i2),
                T::sel(k.kinds.at_rest, T::c(0.0), i3),
            )
        } else {
            (i2, i3)
        }
    };
    redo = redo.or(i1.val().eq_(V::s(f64::INFINITY)));
    ([i1, i2, i3], redo)
}

/// The point relative to the links' midpoints.
#[inline(always)]
fn from_mid<const N: usize>(k: &KL<N>, r: &[V<N>; 3]) -> [V<N>; 3] {
    sub(r, &k.geom.mid)
}

/// The lanes in the far field of their link (`kernel::segment_integrals`'
/// test), `dcv` the point from its midpoint; never a link at rest's, which
/// has no I2 or I3.
#[inline(always)]
fn far_lanes<const N: usize>(k: &KL<N>, dcv: &[V<N>; 3]) -> M<N> {
    let far = dot_c(dcv, dcv).ge(k.geom.far2);
    if k.kinds.any_at_rest {
        far.and(k.kinds.at_rest.not())
    } else {
        far
    }
}

/// The links' contribution to the field at the points (see
/// [`integrals_block`]), values or values with gradients, and the lanes to
/// redo in scalar (those of `integrals_block`, and any lane whose result
/// `kernel::link_field` would not return as it is).
#[inline(always)]
fn field_block<const N: usize, T: Lane<N>>(
    k: &KL<N>,
    p: &Params,
    r: &[V<N>; 3],
    far: Option<M<N>>,
    moments: Option<impl FnOnce(M<N>) -> [V<N>; FAR_TERMS + 1]>,
) -> (T, M<N>) {
    let ([i1, i2, i3], redo) = integrals_block::<N, T>(k, r, far, moments);
    let val = (i1 * p.k1 + i2 * (p.k2 * p.gamma) + i3 * p.k2) * k.w;
    (val, redo.or(val.kept().not()))
}

/// The field of the links of `rows`, one per lane (the last one repeated
/// past the block's end), at `n` points of each lane: `point(l, i)` is lane
/// l's i-th point, and lane l's value there goes to `add(l, i, value)`, the
/// lanes of a point in order. A lane `field_block` cannot take goes to the
/// scalar kernel, so each value has the bits of `kernel::link_field`. The
/// far field's speed moments (`kernel::speed_moments` in lanes) and each
/// lane's `Link` for the scalar kernel are computed on first need, once
/// for the block.
#[inline(always)]
fn block_at_points<'p, const N: usize>(
    rows: &[[[f64; 3]; 4]],
    p: &Params,
    n: usize,
    point: impl Fn(usize, usize) -> &'p [f64; 3],
    mut add: impl FnMut(usize, usize, f64),
) {
    let b = LinkBlock::<N>::new(rows);
    let k = KL::new(&b, p);
    let mut scalar: [Option<Link>; N] = std::array::from_fn(|_| None);
    let mut moments = [V::s(0.0); FAR_TERMS + 1];
    let mut have = M::none();
    let last = rows.len() - 1;
    for i in 0..n {
        let r = [0, 1, 2].map(|c| V(std::array::from_fn(|l| point(l.min(last), i)[c])));
        let far = if k.kinds.all_at_rest {
            M::none()
        } else {
            far_lanes(&k, &from_mid(&k, &r))
        };
        // Here, not in a closure for `field_block` to call: a closure is
        // compiled without this function's target features, and one this
        // large is not inlined (README, the state batch).
        let need = far.and(have.not());
        if need.any() {
            have = have.or(block_moments(&b, rows, need, &mut moments));
        }
        let (v, redo) = field_block::<N, V<N>>(&k, p, &r, Some(far), Some(|_| moments));
        for (l, row) in rows.iter().enumerate() {
            add(
                l,
                i,
                if redo.0[l] != 0 {
                    let link = scalar[l].get_or_insert_with(|| b.link(l, row));
                    scalar_field(link, point(l, i), p)
                } else {
                    v.0[l]
                },
            );
        }
    }
}

/// The field at a few points against links given as rows (r_a, v_a, r_b,
/// v_b), N links at a time in lanes, without building the `Link`s: a
/// control loop's single call. Each point's sum runs over the links in
/// order, so every value has the bits of `batch::field_at`.
#[inline(always)]
fn field_rows_lanes<const N: usize>(
    points: &[[f64; 3]],
    rows: &[[[f64; 3]; 4]],
    p: &Params,
    out: &mut [f64],
) {
    out.fill(0.0);
    for blk in rows.chunks(N) {
        block_at_points::<N>(
            blk,
            p,
            points.len(),
            |_, i| &points[i],
            |_, i, x| out[i] += x,
        );
    }
}

/// The field of N states at a time, one state per lane: link l of each
/// state in lanes, then each point i of each state in lanes. A state's
/// sums run over its links in order, so every value has the bits of
/// `batch::field_at` for its state; a block of lanes holds one link of the
/// robot (the base link at rest at one end, the hand's short link that
/// most points see from its far field), where one state's links in lanes
/// mix them.
#[inline(always)]
fn field_states_lanes<const N: usize>(
    rows: &[[[f64; 3]; 4]],
    links: usize,
    points: &[[f64; 3]],
    shared: bool,
    p: &Params,
    out: &mut [f64],
) {
    let states = rows.len() / links;
    let n = out.len() / states;
    out.fill(0.0);
    for first in (0..states).step_by(N) {
        let g = N.min(states - first);
        let out = &mut out[first * n..(first + g) * n];
        let point = |q: usize, i: usize| &points[if shared { i } else { (first + q) * n + i }];
        for l in 0..links {
            let blk: [[[f64; 3]; 4]; N] =
                std::array::from_fn(|q| rows[(first + q.min(g - 1)) * links + l]);
            block_at_points::<N>(&blk[..g], p, n, point, |q, i, x| out[q * n + i] += x);
        }
    }
}

/// From this many links of a block that need their speed moments, they are
/// computed in lanes, for all of the block's links at once; below it, link
/// by link. Both give the same bits; in lanes they cost about as much as
/// for three links one by one (the series runs as long as its slowest lane
/// needs, and both routes are taken where lanes differ).
const MOMENTS_IN_LANES: usize = 4;

/// The speed moments (`kernel::speed_moments`) of the links of `blk` in the
/// lanes of `need`, written to `mu`; the lanes written. Link by link they
/// are inline here, not `kernel::link_moments`: out of line they are
/// compiled for the baseline instruction set (2-wide SSE2 where AVX2 has 4
/// lanes), and the single call takes one far link's moments a call (README,
/// Speed).
#[inline(always)]
fn block_moments<const N: usize>(
    b: &LinkBlock<N>,
    blk: &[[[f64; 3]; 4]],
    need: M<N>,
    mu: &mut [V<N>; FAR_TERMS + 1],
) -> M<N> {
    if (0..blk.len()).filter(|&l| need.0[l] != 0).count() >= MOMENTS_IN_LANES {
        *mu = speed_moments(&b.ends[1], &b.ends[3]);
        return M::none().not();
    }
    for (l, row) in blk.iter().enumerate() {
        if need.0[l] != 0 {
            for (v, m) in mu.iter_mut().zip(speed_moments::<f64>(&row[1], &row[3])) {
                v.0[l] = m;
            }
        }
    }
    need
}

/// The field at `points` against the links of `rows`, links in lanes (see
/// `field_rows_lanes`).
pub(crate) fn field_rows(
    points: &[[f64; 3]],
    rows: &[[[f64; 3]; 4]],
    p: &Params,
    out: &mut [f64],
    isa: Isa,
) {
    assert_eq!(points.len(), out.len());
    on_isa!(isa, field_rows_lanes::<avx512: 8, avx2: 4, generic: 4>(
        points: &[[f64; 3]] = points,
        rows: &[[[f64; 3]; 4]] = rows,
        p: &Params = p,
        out: &mut [f64] = out,
    ))
}

/// The field of a group of states at their points (see
/// `field_states_lanes`): `rows` holds each state's `links` rows, state
/// after state, `points` each state's points (or, `shared`, the points of
/// all), `out` each state's values.
pub(crate) fn field_states(
    rows: &[[[f64; 3]; 4]],
    links: usize,
    points: &[[f64; 3]],
    shared: bool,
    p: &Params,
    out: &mut [f64],
    isa: Isa,
) {
    assert!(links > 0 && rows.len().is_multiple_of(links));
    assert_eq!(out.len() % (rows.len() / links), 0);
    on_isa!(isa, field_states_lanes::<avx512: 8, avx2: 4, generic: 4>(
        rows: &[[[f64; 3]; 4]] = rows,
        links: usize = links,
        points: &[[f64; 3]] = points,
        shared: bool = shared,
        p: &Params = p,
        out: &mut [f64] = out,
    ))
}

/// `Link::new` for each (r_a, v_a, r_b, v_b), N links at a time: the set-up
/// is a chain of square roots and divisions per link, which lanes overlap.
#[inline(always)]
fn links_lanes<const N: usize>(rows: &[[[f64; 3]; 4]], out: &mut Vec<Link>) {
    for blk in rows.chunks(N) {
        let b = LinkBlock::<N>::new(blk);
        for (l, row) in blk.iter().enumerate() {
            out.push(b.link(l, row));
        }
    }
}

/// The links of `rows` (r_a, v_a, r_b, v_b each), bit-identical to
/// `Link::new` of each row.
pub(crate) fn links_chunk(rows: &[[[f64; 3]; 4]], isa: Isa) -> Vec<Link> {
    let mut out = Vec::with_capacity(rows.len());
    on_isa!(isa, links_lanes::<avx512: 8, avx2: 4, generic: 4>(
        rows: &[[[f64; 3]; 4]] = rows,
        out: &mut Vec<Link> = &mut out,
    ));
    out
}

/// Which lane width to use; all give the same bits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Isa {
    Generic,
    Avx2,
    Avx512,
}

/// The widest lanes this CPU runs.
pub(crate) fn best_isa() -> Isa {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            return Isa::Avx512;
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            return Isa::Avx2;
        }
    }
    Isa::Generic
}

/// The field at every point of `points` (a chunk), written to `out`.
pub(crate) fn field_chunk(
    points: &[[f64; 3]],
    links: &[Link],
    p: &Params,
    out: &mut [f64],
    isa: Isa,
) {
    assert_eq!(points.len(), out.len());
    let ks: Vec<K> = links.iter().map(|l| K::new(l, p)).collect();
    if points.len() >= WIDE_MIN_POINTS {
        wide_lanes(points, &ks, p, out, isa);
    } else {
        narrow_lanes(points, &ks, p, out, isa);
    }
}

/// From this many points on, a chunk's blocks are two registers wide
/// (`wide_lanes`); below it one (`narrow_lanes`), whose partial blocks
/// (a link's near and far points each end in one) leave fewer lanes idle.
/// Both give the same bits.
const WIDE_MIN_POINTS: usize = 32;

/// Two registers per value (16 lanes in zmm, 8 in ymm): a block's closed
/// form is one long dependency chain (square roots, divisions, a logarithm,
/// an arctangent) of some thousand instructions, more than the core looks
/// ahead, and a single register's block leaves it waiting on that chain;
/// two independent halves interleaved keep it busy. Three registers spill
/// (README, Speed). The gradient lanes, four times wider already, gain
/// nothing from it and stay at one register.
fn wide_lanes(points: &[[f64; 3]], ks: &[K], p: &Params, out: &mut [f64], isa: Isa) {
    on_isa!(isa, field_lanes::<avx512: 16, avx2: 8, generic: 4>(
        points: &[[f64; 3]] = points,
        ks: &[K] = ks,
        p: &Params = p,
        out: &mut [f64] = out,
    ))
}

/// One register per value, for a chunk of few points; the baseline code
/// has one width, `wide_lanes`'.
fn narrow_lanes(points: &[[f64; 3]], ks: &[K], p: &Params, out: &mut [f64], isa: Isa) {
    on_isa!(isa, field_lanes::<avx512: 8, avx2: 4, generic: else {
        wide_lanes(points, ks, p, out, isa)
    }>(
        points: &[[f64; 3]] = points,
        ks: &[K] = ks,
        p: &Params = p,
        out: &mut [f64] = out,
    ))
}

/// The lanes against the scalar kernel: every point's value must be
/// bit-identical to `batch::field_at` (and to the value of the gradient
/// path), whatever the lane width, block position or batch, in every regime.
#[cfg(test)]
mod tests {

    use super::{best_isa, grad, has_link_lanes, links_chunk};
    use crate::batch::{self, Isa};
    use crate::geometry;
    use crate::kernel::{Link, Params};
    use crate::real;

    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            self.0
        }
        fn unit(&mut self) -> f64 {
            (self.next() >> 11) as f64 / (1u64 << 53) as f64
        }
        fn sym(&mut self) -> f64 {
            2.0 * self.unit() - 1.0
        }
        fn v3(&mut self, s: f64) -> [f64; 3] {
            [s * self.sym(), s * self.sym(), s * self.sym()]
        }
        fn mag(&mut self, lo: f64, hi: f64) -> f64 {
            10f64.powf(lo + (hi - lo) * self.unit())
        }
        fn pick(&mut self, n: usize) -> usize {
            (self.next() % n as u64) as usize
        }
    }

    // By value, for the scenes below.
    fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
        geometry::add(&a, &b)
    }
    fn scale(a: [f64; 3], s: f64) -> [f64; 3] {
        geometry::scale(&a, s)
    }
    fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
        geometry::cross(&a, &b)
    }

    /// A link's rows: r_a, v_a, r_b, v_b.
    type LinkRow = ([f64; 3], [f64; 3], [f64; 3], [f64; 3]);

    /// A link in one of the kinematic situations the kernel distinguishes.
    fn random_link(rng: &mut Rng) -> LinkRow {
        let ra = rng.v3(1.0);
        let rb = match rng.pick(8) {
            0 => ra, // zero length
            1 => {
                let d = rng.v3(1e-6);
                add(ra, d)
            } // very short
            _ => {
                let m = rng.mag(-1.0, 0.5);
                add(ra, rng.v3(m))
            }
        };
        let (va, vb) = match rng.pick(9) {
            0 => ([0.0; 3], [0.0; 3]),    // at rest
            1 => ([0.0; 3], rng.v3(1.0)), // one end at rest
            2 => {
                let v = rng.v3(1.0);
                (v, v) // translation
            }
            3 => {
                let v = rng.v3(1.0);
                (v, scale(v, -0.7 * rng.unit())) // parallel, speed vanishing inside
            }
            4 => {
                // rotation about an axis through a point of the link
                let w = rng.v3(2.0);
                let c = add(ra, scale(add(rb, scale(ra, -1.0)), rng.unit()));
                (
                    cross(w, add(ra, scale(c, -1.0))),
                    cross(w, add(rb, scale(c, -1.0))),
                )
            }
            5 => {
                let w = rng.v3(2.0);
                (cross(w, ra), cross(w, rb)) // rotation about the origin
            }
            6 => (rng.v3(1e3), rng.v3(1e-3)),
            _ => (rng.v3(1.0), rng.v3(1.0)),
        };
        (ra, va, rb, vb)
    }

    /// 1 to `most` random links: their rows and their `Link`s.
    fn random_links(rng: &mut Rng, most: usize) -> (Vec<LinkRow>, Vec<Link>) {
        let n_links = 1 + rng.pick(most);
        let raw: Vec<LinkRow> = (0..n_links).map(|_| random_link(rng)).collect();
        let links = raw
            .iter()
            .map(|&(a, va, b, vb)| Link::new(a, va, b, vb))
            .collect();
        (raw, links)
    }

    /// Whether `r` is beyond 8 link lengths of the link's midpoint (the
    /// kernel's far field, up to the rounding of its own test).
    fn far_from(l: &Link, r: &[f64; 3]) -> bool {
        let m = [0, 1, 2].map(|c| 0.5 * (l.ra[c] + l.rb[c]) - r[c]);
        m.iter().map(|x| x * x).sum::<f64>() > 64.0 * l.len * l.len
    }

    fn random_point(rng: &mut Rng, links: &[LinkRow]) -> [f64; 3] {
        let (ra, _, rb, _) = links[rng.pick(links.len())];
        let e = add(rb, scale(ra, -1.0));
        let t = 2.0 * rng.sym() + 0.5;
        let on_line = add(ra, scale(e, t));
        match rng.pick(10) {
            0 => on_line, // on the line (or the link)
            1 => {
                let m = rng.mag(-12.0, -3.0);
                add(on_line, rng.v3(m))
            } // next to it
            2 => add(ra, scale(e, rng.unit())), // on the link
            3 => {
                if rng.pick(2) == 0 {
                    ra
                } else {
                    rb
                }
            } // at an end
            4 => {
                let m = rng.mag(0.5, 6.0);
                rng.v3(m)
            } // far
            5 => {
                let m = rng.mag(-9.0, -1.0);
                add(ra, rng.v3(m))
            } // near an end
            _ => rng.v3(2.0),
        }
    }

    fn isas() -> Vec<Isa> {
        vec![Isa::Generic, Isa::Avx2, Isa::Avx512]
    }

    fn bits(x: &[f64]) -> Vec<u64> {
        x.iter().map(|v| v.to_bits()).collect()
    }

    fn check_scene(pts: &[[f64; 3]], links: &[Link], p: &Params) {
        let want: Vec<f64> = pts.iter().map(|r| batch::field_at(r, links, p)).collect();
        let mut grad = vec![(0.0, [0.0; 3]); pts.len()];
        batch::field_gradient(pts, links, p, &mut grad);
        let gv: Vec<f64> = grad.iter().map(|g| g.0).collect();
        assert_eq!(bits(&gv), bits(&want), "gradient path value vs field_at");
        for isa in isas() {
            let mut got = vec![0.0; pts.len()];
            if batch::field_with_isa(pts, links, p, &mut got, isa).is_none() {
                continue;
            }
            for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                assert_eq!(
                    g.to_bits(),
                    w.to_bits(),
                    "{isa:?}: point {i} {:?}: lanes {g:e}, scalar {w:e}",
                    pts[i]
                );
            }
            // every offset into a block (of up to 16): drop the first j points
            for j in 1..17.min(pts.len()) {
                let mut part = vec![0.0; pts.len() - j];
                batch::field_with_isa(&pts[j..], links, p, &mut part, isa).unwrap();
                assert_eq!(bits(&part), bits(&want[j..]), "{isa:?}: offset {j}");
            }
        }
        let mut got = vec![0.0; pts.len()];
        batch::field(pts, links, p, &mut got);
        assert_eq!(bits(&got), bits(&want), "batch::field");
        check_gradient(pts, links, p);
    }

    fn gbits(x: &[(f64, [f64; 3])]) -> Vec<[u64; 4]> {
        x.iter()
            .map(|(v, g)| [v.to_bits(), g[0].to_bits(), g[1].to_bits(), g[2].to_bits()])
            .collect()
    }

    /// The gradient lanes against `batch::field_gradient_at` (scalar `Dual3`),
    /// bit for bit, for every lane width and block offset; the danger vector
    /// against `batch::danger_vector_at`.
    fn check_gradient(pts: &[[f64; 3]], links: &[Link], p: &Params) {
        let want: Vec<(f64, [f64; 3])> = pts
            .iter()
            .map(|r| batch::field_gradient_at(r, links, p))
            .collect();
        let wb = gbits(&want);
        for isa in isas() {
            let mut got = vec![(0.0, [0.0; 3]); pts.len()];
            if batch::field_gradient_with_isa(pts, links, p, &mut got, isa).is_none() {
                continue;
            }
            for (i, (g, w)) in gbits(&got).iter().zip(&wb).enumerate() {
                assert_eq!(
                    g, w,
                    "{isa:?}: gradient at point {i} {:?}: lanes {:?}, scalar {:?}",
                    pts[i], got[i], want[i]
                );
            }
            for j in 1..9.min(pts.len()) {
                let mut part = vec![(0.0, [0.0; 3]); pts.len() - j];
                batch::field_gradient_with_isa(&pts[j..], links, p, &mut part, isa).unwrap();
                assert_eq!(gbits(&part), wb[j..], "{isa:?}: gradient offset {j}");
            }
        }
        let mut got = vec![(0.0, [0.0; 3]); pts.len()];
        batch::field_gradient(pts, links, p, &mut got);
        assert_eq!(gbits(&got), wb, "batch::field_gradient");
        let mut dv = vec![[0.0; 3]; pts.len()];
        batch::danger_vector(pts, links, p, &mut dv);
        for (i, d) in dv.iter().enumerate() {
            let w = batch::danger_vector_at(&pts[i], links, p);
            assert_eq!(
                d.map(f64::to_bits),
                w.map(f64::to_bits),
                "danger vector {i}"
            );
        }
    }

    /// The speed moments of eight links in lanes have each link's own bits
    /// (`f64`), whichever route each lane takes (at rest, series,
    /// recurrence) and however long its series runs beside the others'.
    #[test]
    fn speed_moments_in_lanes_match_one_link_each() {
        use super::{FAR_TERMS, V};
        use crate::kernel::speed_moments;
        let mut rng = Rng(0xbb67_ae85_84ca_a73b);
        for _ in 0..30000 {
            let rows: Vec<[[f64; 3]; 2]> = (0..8)
                .map(|_| {
                    let (_, va, _, vb) = random_link(&mut rng);
                    let s = [1.0, 1e-150, 1e150, rng.mag(-8.0, 8.0)][rng.pick(4)];
                    [scale(va, s), scale(vb, s)]
                })
                .collect();
            let lanes =
                |end: usize| [0, 1, 2].map(|c| V::<8>(std::array::from_fn(|l| rows[l][end][c])));
            let mu = speed_moments(&lanes(0), &lanes(1));
            for (l, [va, vb]) in rows.iter().enumerate() {
                let one = speed_moments(va, vb);
                for k in 0..=FAR_TERMS {
                    assert_eq!(
                        mu[k].0[l].to_bits(),
                        one[k].to_bits(),
                        "μ_{k} of v_a = {va:?}, v_b = {vb:?}: {} in lanes, {} alone",
                        mu[k].0[l],
                        one[k]
                    );
                }
            }
        }
    }

    #[test]
    fn lanes_match_scalar_kernel_in_every_regime() {
        let mut rng = Rng(0x2545_f491_4f6c_dd1d);
        for scene in 0..300 {
            let (raw, links) = random_links(&mut rng, 7);
            let n = 1 + rng.pick(70);
            let pts: Vec<[f64; 3]> = (0..n).map(|_| random_point(&mut rng, &raw)).collect();
            let p = Params {
                k1: [1.0, 0.0, 0.7][scene % 3],
                k2: [1.0, 2.0, 0.0, 1.3][scene % 4],
                gamma: 1.0 + (scene % 5) as f64 * 0.4,
                length_weighted: scene % 2 == 1,
            };
            check_scene(&pts, &links, &p);
        }
    }

    /// A few points against links in lanes (`batch::field_from_rows`, the
    /// path of a single call and of a small batch) give `field_at`'s bits,
    /// whatever the lane width, a link's place in its block or the number
    /// of blocks, in every regime (the lanes the link path leaves to the
    /// scalar kernel included).
    #[test]
    fn link_lanes_match_scalar_kernel_in_every_regime() {
        let mut rng = Rng(0x6a09_e667_f3bc_c908);
        for scene in 0..600 {
            let (raw, links) = random_links(&mut rng, 19);
            let rows: Vec<[[f64; 3]; 4]> =
                raw.iter().map(|&(a, va, b, vb)| [a, va, b, vb]).collect();
            // 1 to 10: `field_from_rows` takes up to 7 through the link
            // lanes, 8 or more through the point lanes.
            let n = 1 + rng.pick(10);
            let pts: Vec<[f64; 3]> = (0..n).map(|_| random_point(&mut rng, &raw)).collect();
            let p = Params {
                k1: [1.0, 0.0, 0.7][scene % 3],
                k2: [1.0, 2.0, 0.0, 1.3][scene % 4],
                gamma: 1.0 + (scene % 5) as f64 * 0.4,
                length_weighted: scene % 2 == 1,
            };
            let want: Vec<f64> = pts.iter().map(|r| batch::field_at(r, &links, &p)).collect();
            for isa in isas() {
                let mut got = vec![0.0; n];
                if batch::field_from_rows_with_isa(&pts, &rows, &p, &mut got, isa).is_none() {
                    continue;
                }
                for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                    assert_eq!(
                        g.to_bits(),
                        w.to_bits(),
                        "{isa:?}: scene {scene}, point {i} {:?}: link lanes {g:e}, scalar {w:e}",
                        pts[i]
                    );
                }
            }
            let mut got = vec![0.0; n];
            batch::field_from_rows(&pts, &rows, &p, &mut got);
            assert_eq!(bits(&got), bits(&want), "batch::field_from_rows");
        }
    }

    /// States one per lane (`field_states`, a state batch's path for fewer
    /// than 8 points a state) give `field_at`'s bits for each state's points
    /// against its own links, whatever the lane width, the number of states
    /// (a last block of lanes partly filled included), the number of links
    /// and points, shared or per-state points, in every regime (lanes whose
    /// states' links differ in kind, and the lanes left to the kernel).
    #[test]
    fn state_lanes_match_scalar_kernel_in_every_regime() {
        let mut rng = Rng(0x3c6e_f372_fe94_f82b);
        for scene in 0..500 {
            let states = 1 + rng.pick(11);
            let n_links = 1 + rng.pick(9);
            let n = 1 + rng.pick(7);
            let shared = scene % 2 == 0;
            let raw: Vec<Vec<LinkRow>> = (0..states)
                .map(|_| (0..n_links).map(|_| random_link(&mut rng)).collect())
                .collect();
            let rows: Vec<[[f64; 3]; 4]> = raw
                .iter()
                .flatten()
                .map(|&(a, va, b, vb)| [a, va, b, vb])
                .collect();
            let pts: Vec<[f64; 3]> = (0..if shared { n } else { states * n })
                .map(|j| {
                    let k = if shared { rng.pick(states) } else { j / n };
                    random_point(&mut rng, &raw[k])
                })
                .collect();
            let p = Params {
                k1: [1.0, 0.0, 0.7][scene % 3],
                k2: [1.0, 2.0, 0.0, 1.3][scene % 4],
                gamma: 1.0 + (scene % 5) as f64 * 0.4,
                length_weighted: scene % 7 == 1,
            };
            let want: Vec<f64> = (0..states * n)
                .map(|j| {
                    let links: Vec<Link> = raw[j / n]
                        .iter()
                        .map(|&(a, va, b, vb)| Link::new(a, va, b, vb))
                        .collect();
                    batch::field_at(&pts[if shared { j % n } else { j }], &links, &p)
                })
                .collect();
            for isa in isas() {
                if !batch::isa_available(isa) {
                    continue;
                }
                let mut got = vec![0.0; states * n];
                super::field_states(&rows, n_links, &pts, shared, &p, &mut got, isa);
                for (j, (g, w)) in got.iter().zip(&want).enumerate() {
                    assert_eq!(
                        g.to_bits(),
                        w.to_bits(),
                        "{isa:?}: scene {scene}, state {}, point {}: state lanes {g:e}, scalar {w:e}",
                        j / n,
                        j % n
                    );
                }
            }
            // Every width, whatever this CPU runs: 8 is AVX-512's.
            for (width, f) in [
                (
                    2,
                    super::field_states_lanes::<2> as fn(_, _, _, _, _, &mut [f64]),
                ),
                (8, super::field_states_lanes::<8>),
            ] {
                let mut got = vec![0.0; states * n];
                f(&rows, n_links, &pts, shared, &p, &mut got);
                assert_eq!(bits(&got), bits(&want), "{width} lanes, scene {scene}");
            }
            let mut got = vec![0.0; states * n];
            batch::field_of_states(states, &rows, &pts, shared, &p, &mut got);
            assert_eq!(
                bits(&got),
                bits(&want),
                "batch::field_of_states, scene {scene}"
            );
        }
    }

    /// The static and kinetic parts with their gradients at one point, links
    /// in lanes (`batch::PartsLanes`, the worst-point search's evaluation),
    /// give the bits of the scalar loop `chain::field_parts::<Dual3>`, and the
    /// single call's gradient and danger vector those of `field_gradient_at`
    /// and `danger_vector_at`,
    /// whatever the lane width or a link's place in its block, in every
    /// regime (the far field in lanes, and the lanes left to the kernel).
    #[test]
    fn parts_in_link_lanes_match_scalar_kernel_in_every_regime() {
        let mut rng = Rng(0xbb67_ae85_84ca_a73b);
        let (mut lanes_used, mut far_points) = (0, 0);
        for scene in 0..600 {
            let (raw, links) = random_links(&mut rng, 19);
            let p = Params {
                k1: [1.0, 0.0, 0.7][scene % 3],
                k2: [1.0, 2.0, 0.0, 1.3][scene % 4],
                gamma: 1.0 + (scene % 5) as f64 * 0.4,
                length_weighted: scene % 2 == 1,
            };
            let pts: Vec<[f64; 3]> = (0..4).map(|_| random_point(&mut rng, &raw)).collect();
            for r in &pts {
                let want = crate::chain::field_parts::<real::Dual3>(r, &links, &p);
                let wb = |(s, k): (real::Dual3, real::Dual3)| {
                    [s.v, s.g[0], s.g[1], s.g[2], k.v, k.g[0], k.g[1], k.g[2]].map(f64::to_bits)
                };
                for isa in isas() {
                    let Some(mut pl) = batch::PartsLanes::with_isa(&links, &p, isa) else {
                        continue;
                    };
                    let got = pl.at(r, &p);
                    assert_eq!(
                        wb(got),
                        wb(want),
                        "{isa:?}: scene {scene}, point {r:?}: lanes {got:?}, scalar {want:?}"
                    );
                    lanes_used += pl.lanes_taken().iter().filter(|&&t| t).count();
                    // The single call's gradient and danger vector, links in lanes.
                    let (fg, dv) = batch::gradient_link_lanes_with_isa(r, &links, &p, isa).unwrap();
                    let want = batch::field_gradient_at(r, &links, &p);
                    assert_eq!(gbits(&[fg]), gbits(&[want]), "{isa:?}: gradient at {r:?}");
                    let want = batch::danger_vector_at(r, &links, &p);
                    assert_eq!(
                        dv.map(f64::to_bits),
                        want.map(f64::to_bits),
                        "{isa:?}: {r:?}"
                    );
                }
                far_points += links.iter().filter(|l| far_from(l, r)).count();
            }
        }
        // The lanes took most links (the test is not vacuous), far ones too.
        if has_link_lanes(best_isa()) {
            assert!(lanes_used > 5000, "lanes took {lanes_used} links");
        }
        assert!(far_points > 500, "{far_points} far link-points");
    }

    /// The gradient's link lanes (`grad::integrals_at`, which only AVX-512
    /// runs) at 4 and 8 links a pass, as baseline code on any CPU: every
    /// link they take has the bits of the kernel's own integrals and their
    /// partials, in every regime (the far field in lanes, and the lanes left
    /// to the kernel), whatever its place in its block.
    #[test]
    fn gradient_link_lanes_of_any_width_match_scalar_kernel() {
        let mut rng = Rng(0x510e_527f_ade6_82d1);
        let (mut taken, mut far_taken) = (0, 0);
        for scene in 0..600 {
            let (raw, links) = random_links(&mut rng, 19);
            let p = Params {
                k1: 1.0,
                k2: 1.0,
                gamma: 1.0,
                length_weighted: scene % 2 == 1,
            };
            let consts = grad::LinkConsts::new(&links, &p);
            for _ in 0..4 {
                let r = random_point(&mut rng, &raw);
                for width in [4, 8] {
                    let mut got = vec![None; links.len()];
                    match width {
                        4 => grad::integrals_at_lanes::<4>(&r, &consts, &mut got),
                        _ => grad::integrals_at_lanes::<8>(&r, &consts, &mut got),
                    }
                    for (l, (link, lane)) in links.iter().zip(&got).enumerate() {
                        let Some(i) = lane else { continue };
                        let want = crate::kernel::link_integrals::<real::Dual3>(link, &r);
                        let b = |d: &[real::Dual3; 3]| {
                            d.map(|x| [x.v, x.g[0], x.g[1], x.g[2]].map(f64::to_bits))
                        };
                        assert_eq!(
                            b(i),
                            b(&want),
                            "{width} lanes: scene {scene}, link {l}, point {r:?}"
                        );
                        taken += 1;
                        far_taken += far_from(link, &r) as usize;
                    }
                }
            }
        }
        // Not vacuous: the lanes took most links, far ones among them.
        assert!(taken > 20_000, "the lanes took {taken} links");
        assert!(far_taken > 500, "{far_taken} far links taken");
    }

    /// A block of links that holds near and far links at once: long links
    /// passing near the point alternate with short links far from it (over
    /// 8 link lengths), so every block of 4 or 8 evaluates both closed forms
    /// and selects lane by lane, with the bits of the scalar loop.
    #[test]
    fn link_lanes_mix_near_and_far_links_in_one_block() {
        let mut rng = Rng(0x3c6e_f372_fe94_f82b);
        let (mut lanes_used, mut offered) = (0, 0);
        for scene in 0..200 {
            let r = rng.v3(0.2);
            let links: Vec<Link> = (0..16)
                .map(|i| {
                    let (a, b) = if i % 2 == 0 {
                        // Length 0.6 or more, the midpoint within 0.52.
                        let c = add(r, rng.v3(0.3));
                        let d = [0.5 + 0.2 * rng.sym(), 0.3 * rng.sym(), 0.3 * rng.sym()];
                        (add(c, d), add(c, scale(d, -1.0)))
                    } else {
                        // Length under 0.035, the midpoint 1.5 away.
                        let u = rng.v3(1.0);
                        let n = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
                        let c = add(r, scale(u, 1.5 / n));
                        (c, add(c, rng.v3(0.02)))
                    };
                    Link::new(a, rng.v3(1.0), b, rng.v3(1.0))
                })
                .collect();
            let far = |l: &Link| far_from(l, &r);
            assert!(links.iter().step_by(2).all(|l| !far(l)));
            assert!(links.iter().skip(1).step_by(2).all(far));
            let p = Params {
                k2: [1.0, 0.0][scene % 2],
                length_weighted: scene % 3 == 0,
                ..Params::default()
            };
            let want = crate::chain::field_parts::<real::Dual3>(&r, &links, &p);
            let wb = |(s, k): (real::Dual3, real::Dual3)| {
                [s.v, s.g[0], s.g[1], s.g[2], k.v, k.g[0], k.g[1], k.g[2]].map(f64::to_bits)
            };
            for isa in isas().into_iter().filter(|&isa| has_link_lanes(isa)) {
                let Some(mut pl) = batch::PartsLanes::with_isa(&links, &p, isa) else {
                    continue;
                };
                assert_eq!(wb(pl.at(&r, &p)), wb(want), "{isa:?}: scene {scene}");
                // Each block of lanes took a near and a far link, so it
                // selected between the two forms (the lanes hand a link over
                // where its foot's speed nearly vanishes, about 1 %).
                let taken = pl.lanes_taken();
                for (b, blk) in taken.chunks(8).enumerate() {
                    let near = blk.iter().step_by(2).any(|&t| t);
                    let far = blk.iter().skip(1).step_by(2).any(|&t| t);
                    assert!(near && far, "{isa:?}: scene {scene}, block {b}: {blk:?}");
                }
                lanes_used += taken.iter().filter(|&&t| t).count();
                offered += taken.len();
                let (fg, dv) = batch::gradient_link_lanes_with_isa(&r, &links, &p, isa).unwrap();
                let want = batch::field_gradient_at(&r, &links, &p);
                assert_eq!(gbits(&[fg]), gbits(&[want]), "{isa:?}: scene {scene}");
                let want = batch::danger_vector_at(&r, &links, &p);
                assert_eq!(dv.map(f64::to_bits), want.map(f64::to_bits));
            }
        }
        assert!(
            lanes_used * 100 >= offered * 97,
            "{lanes_used} of {offered}"
        );
    }

    /// Links set up in lanes (`batch::links`) have every bit of `Link::new`,
    /// whatever the lane width or their place in a block, in every regime
    /// (zero length, at rest, translation, vanishing speed, extreme scales).
    #[test]
    fn link_setup_in_lanes_matches_link_new() {
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        let extreme = |rng: &mut Rng| match rng.pick(4) {
            0 => 1e-150,
            1 => 1e150,
            _ => 1.0,
        };
        for _ in 0..400 {
            let n = 1 + rng.pick(19);
            let rows: Vec<[[f64; 3]; 4]> = (0..n)
                .map(|_| {
                    let (ra, va, rb, vb) = random_link(&mut rng);
                    let (s, t) = (extreme(&mut rng), extreme(&mut rng));
                    [scale(ra, s), scale(va, t), scale(rb, s), scale(vb, t)]
                })
                .collect();
            let want: Vec<String> = rows
                .iter()
                .map(|[a, va, b, vb]| format!("{:?}", Link::new(*a, *va, *b, *vb)))
                .collect();
            for isa in isas() {
                if !crate::batch::isa_available(isa) {
                    continue;
                }
                let got: Vec<String> = links_chunk(&rows, isa)
                    .iter()
                    .map(|l| format!("{l:?}"))
                    .collect();
                assert_eq!(got, want, "{isa:?}");
            }
        }
    }

    /// The benchmark scene (benches/conftest.py): a 7-link arm turning about two
    /// axes, points uniform over its workspace, and the same points moved
    /// beyond every link's far-field sphere.
    #[test]
    fn lanes_match_scalar_kernel_on_robot_scene() {
        let joints = [
            [0.0, 0.0, 0.0],
            [0.0, 0.0, 0.333],
            [0.0, 0.1, 0.55],
            [0.15, 0.1, 0.75],
            [0.35, 0.05, 0.8],
            [0.5, 0.0, 0.7],
            [0.6, -0.05, 0.6],
            [0.65, -0.05, 0.5],
        ];
        let (w1, w2) = ([0.2, -0.3, 1.0], [0.5, 0.8, -0.2]);
        let v: Vec<[f64; 3]> = joints
            .iter()
            .enumerate()
            .map(|(i, &p)| {
                let mut v = cross(w1, p);
                if i >= 3 {
                    v = add(v, cross(w2, add(p, scale(joints[3], -1.0))));
                }
                v
            })
            .collect();
        let links: Vec<Link> = (0..7)
            .map(|i| Link::new(joints[i], v[i], joints[i + 1], v[i + 1]))
            .collect();
        let mut rng = Rng(7);
        let pts: Vec<[f64; 3]> = (0..5000)
            .map(|_| {
                [
                    -0.8 + 2.0 * rng.unit(),
                    -1.0 + 2.0 * rng.unit(),
                    -0.2 + 1.7 * rng.unit(),
                ]
            })
            .collect();
        // The same points 5 m along x: beyond 8 L of every link, so that
        // every group is wholly in each link's far field (as the near
        // points are wholly in the long links' near field).
        let far: Vec<[f64; 3]> = pts.iter().map(|r| [r[0] + 5.0, r[1], r[2]]).collect();
        assert!(far.iter().all(|r| links.iter().all(|l| far_from(l, r))));
        for lw in [false, true] {
            let p = Params {
                length_weighted: lw,
                ..Params::default()
            };
            check_scene(&pts, &links, &p);
            check_scene(&far, &links, &p);
        }
    }

    /// The branch-free ln1p and atan2 the kernel uses against libm.
    #[test]
    fn elementary_functions_match_libm() {
        let ulps = |a: f64, b: f64| {
            if a == b {
                0.0
            } else {
                (a - b).abs() / (f64::EPSILON * a.abs().max(b.abs()))
            }
        };
        let mut rng = Rng(99);
        for _ in 0..1_000_000 {
            let x = rng.mag(-300.0, 300.0);
            assert!(ulps(real::ln1p(x), x.ln_1p()) <= 1.0, "ln1p({x:e})");
            let x = -rng.mag(-300.0, -1e-15);
            assert!(ulps(real::ln1p(x), x.ln_1p()) <= 1.0, "ln1p({x:e})");
            let (y, x) = (
                rng.sym() * rng.mag(-200.0, 200.0),
                rng.sym() * rng.mag(-200.0, 200.0),
            );
            assert!(
                ulps(real::atan2(y, x), y.atan2(x)) <= 1.5,
                "atan2({y:e}, {x:e})"
            );
            let u = rng.sym() * rng.mag(-30.0, 30.0);
            assert!(ulps(real::atan2(u, 1.0), u.atan()) <= 1.5, "atan({u:e})");
        }
    }
}
