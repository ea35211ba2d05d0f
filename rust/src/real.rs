//! Number types the closed forms are written over.
//!
//! The kernel is generic over [`Real`] so that one copy of each closed form
//! yields both the value (`f64`) and the exact gradient with respect to the
//! field point ([`Dual3`], forward-mode differentiation). Geometry that needs
//! more than double precision is computed once in `f64`/double-double and seeded
//! into the generic code with its analytic derivative.

// The coefficient tables of ln1p and atan are fdlibm's/musl's, with their
// digits as published.
#![allow(clippy::excessive_precision)]

use std::ops::{Add, Div, Mul, Neg, Sub};

pub trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + Add<f64, Output = Self>
    + Sub<f64, Output = Self>
    + Mul<f64, Output = Self>
    + Div<f64, Output = Self>
{
    fn cst(v: f64) -> Self;
    /// A quantity from its value `v` and its gradient `g` with respect to
    /// the field point (`f64` drops `g`).
    fn seed(v: f64, g: [f64; 3]) -> Self;
    fn val(self) -> f64;
    fn sqrt(self) -> Self;
    fn ln(self) -> Self;
    fn ln_1p(self) -> Self;
    fn atan2(self, x: Self) -> Self;
    fn abs(self) -> Self {
        if self.val() < 0.0 {
            -self
        } else {
            self
        }
    }
    fn max0(self) -> Self {
        if self.val() > 0.0 {
            self
        } else {
            Self::cst(0.0)
        }
    }
    fn recip(self) -> Self {
        Self::cst(1.0) / self
    }
}

/// A number with constants of type `C`: the scalar kernel's [`Real`]s
/// (`f64`, [`Dual3`]) over `f64` constants, the lanes' numbers
/// (`simd::Lane`: `V<N>`, `grad::D<N>`) over a constant per lane (`V<N>`).
/// A closed form written over it is one source for the scalar kernel and
/// the lanes: the far field's series (`kernel::far_series`), the general and
/// the vanishing-speed I2 (`kernel::general_speed_integral`,
/// `kernel::abs_linear_integral`) and their logarithms and arctangents
/// (`kernel::ln_ratio`, `kernel::atan2_over_h`). Each operation is, lane by
/// lane, the scalar one, so the lanes keep the kernel's bits.
pub(crate) trait Num<C: Lanes>:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + Add<C, Output = Self>
    + Sub<C, Output = Self>
    + Mul<C, Output = Self>
    + Mul<f64, Output = Self>
{
    /// One value (`f64`, `Dual3`), not lanes: a function may then branch
    /// where lanes select, and skip what the value does not need (a
    /// constant, so each instantiation keeps only its own path).
    const SCALAR: bool;
    /// A constant.
    fn c(x: f64) -> Self;
    /// A constant of type `C` (one per lane for lanes).
    fn cv(x: C) -> Self;
    /// [`Real::seed`]: a quantity of the closed forms' geometry from its
    /// value `v` and its partials `g` (docs/derivation.md §7); values drop
    /// `g`, and the compiler then removes what computed it.
    fn seeded(v: C, g: [C; 3]) -> Self;
    /// The value (for a dual number, without its partials): tests read it,
    /// and [`Num::sel`] picks by the `C::Mask` they give, a `bool` for a
    /// scalar and a lane mask for lanes.
    fn val(self) -> C;
    fn sqrt(self) -> Self;
    /// 1 / self.
    fn recip(self) -> Self;
    fn ln_1p(self) -> Self;
    /// atan2(self, x).
    fn atan2(self, x: Self) -> Self;
    /// [`Real::abs`] and [`Real::max0`]: the sign of the value decides.
    fn abs(self) -> Self;
    fn max0(self) -> Self;
    /// `a` where `m`, else `b`: a branch for a scalar, a blend for lanes.
    fn sel(m: C::Mask, a: Self, b: Self) -> Self;
}

/// [`Lanes::Mask`]: where a test holds, for one value (`bool`) or for lanes.
pub trait Mask: Copy {
    fn and(self, o: Self) -> Self;
    fn or(self, o: Self) -> Self;
    fn not(self) -> Self;
    /// Whether it holds anywhere, everywhere (for a scalar: whether it holds).
    fn any(self) -> bool;
    fn all(self) -> bool;
    /// Holds nowhere.
    fn none() -> Self;
}

impl Mask for bool {
    #[inline(always)]
    fn and(self, o: bool) -> bool {
        self && o
    }
    #[inline(always)]
    fn or(self, o: bool) -> bool {
        self || o
    }
    #[inline(always)]
    fn not(self) -> bool {
        !self
    }
    #[inline(always)]
    fn any(self) -> bool {
        self
    }
    #[inline(always)]
    fn all(self) -> bool {
        self
    }
    #[inline(always)]
    fn none() -> bool {
        false
    }
}

impl<T: Real> Num<f64> for T {
    const SCALAR: bool = true;
    #[inline(always)]
    fn c(x: f64) -> T {
        T::cst(x)
    }
    #[inline(always)]
    fn cv(x: f64) -> T {
        T::cst(x)
    }
    #[inline(always)]
    fn seeded(v: f64, g: [f64; 3]) -> T {
        T::seed(v, g)
    }
    #[inline(always)]
    fn val(self) -> f64 {
        Real::val(self)
    }
    #[inline(always)]
    fn sqrt(self) -> T {
        Real::sqrt(self)
    }
    #[inline(always)]
    fn recip(self) -> T {
        Real::recip(self)
    }
    #[inline(always)]
    fn ln_1p(self) -> T {
        Real::ln_1p(self)
    }
    #[inline(always)]
    fn atan2(self, x: T) -> T {
        Real::atan2(self, x)
    }
    #[inline(always)]
    fn abs(self) -> T {
        Real::abs(self)
    }
    #[inline(always)]
    fn max0(self) -> T {
        Real::max0(self)
    }
    #[inline(always)]
    fn sel(m: bool, a: T, b: T) -> T {
        if m {
            a
        } else {
            b
        }
    }
}

impl Real for f64 {
    #[inline(always)]
    fn cst(v: f64) -> Self {
        v
    }
    #[inline(always)]
    fn seed(v: f64, _g: [f64; 3]) -> Self {
        v
    }
    #[inline(always)]
    fn val(self) -> f64 {
        self
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn ln(self) -> Self {
        f64::ln(self)
    }
    #[inline(always)]
    fn ln_1p(self) -> Self {
        ln1p(self)
    }
    #[inline(always)]
    fn atan2(self, x: Self) -> Self {
        atan2(self, x)
    }
}

/// A value with its gradient with respect to the three coordinates of the field
/// point: forward-mode automatic differentiation of the closed forms.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dual3 {
    pub v: f64,
    pub g: [f64; 3],
}

impl Dual3 {
    #[inline(always)]
    pub fn new(v: f64, g: [f64; 3]) -> Self {
        Dual3 { v, g }
    }
    #[inline(always)]
    pub(crate) fn chain(self, v: f64, d: f64) -> Self {
        Dual3 {
            v,
            g: [self.g[0] * d, self.g[1] * d, self.g[2] * d],
        }
    }
}

impl Add for Dual3 {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        Dual3 {
            v: self.v + o.v,
            g: [self.g[0] + o.g[0], self.g[1] + o.g[1], self.g[2] + o.g[2]],
        }
    }
}
impl Sub for Dual3 {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        Dual3 {
            v: self.v - o.v,
            g: [self.g[0] - o.g[0], self.g[1] - o.g[1], self.g[2] - o.g[2]],
        }
    }
}
impl Mul for Dual3 {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        Dual3 {
            v: self.v * o.v,
            g: [
                self.g[0] * o.v + self.v * o.g[0],
                self.g[1] * o.v + self.v * o.g[1],
                self.g[2] * o.v + self.v * o.g[2],
            ],
        }
    }
}
impl Div for Dual3 {
    type Output = Self;
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        let q = self.v / o.v;
        let inv = 1.0 / o.v;
        Dual3 {
            v: q,
            g: [
                (self.g[0] - q * o.g[0]) * inv,
                (self.g[1] - q * o.g[1]) * inv,
                (self.g[2] - q * o.g[2]) * inv,
            ],
        }
    }
}
impl Neg for Dual3 {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Dual3 {
            v: -self.v,
            g: [-self.g[0], -self.g[1], -self.g[2]],
        }
    }
}
impl Add<f64> for Dual3 {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: f64) -> Self {
        Dual3 {
            v: self.v + o,
            g: self.g,
        }
    }
}
impl Sub<f64> for Dual3 {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: f64) -> Self {
        Dual3 {
            v: self.v - o,
            g: self.g,
        }
    }
}
impl Mul<f64> for Dual3 {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: f64) -> Self {
        self.chain(self.v * o, o)
    }
}
impl Div<f64> for Dual3 {
    type Output = Self;
    #[inline(always)]
    fn div(self, o: f64) -> Self {
        self.chain(self.v / o, 1.0 / o)
    }
}

impl Real for Dual3 {
    #[inline(always)]
    fn cst(v: f64) -> Self {
        Dual3 { v, g: [0.0; 3] }
    }
    #[inline(always)]
    fn seed(v: f64, g: [f64; 3]) -> Self {
        Dual3::new(v, g)
    }
    #[inline(always)]
    fn val(self) -> f64 {
        self.v
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        let s = self.v.sqrt();
        self.chain(s, 0.5 / s)
    }
    #[inline(always)]
    fn ln(self) -> Self {
        self.chain(self.v.ln(), 1.0 / self.v)
    }
    #[inline(always)]
    fn ln_1p(self) -> Self {
        self.chain(ln1p(self.v), 1.0 / (1.0 + self.v))
    }
    #[inline(always)]
    fn atan2(self, x: Self) -> Self {
        // d atan2(y, x) = (x dy − y dx) / (x² + y²)
        let r2 = x.v * x.v + self.v * self.v;
        let (a, b) = (x.v / r2, -self.v / r2);
        Dual3 {
            v: atan2(self.v, x.v),
            g: [
                a * self.g[0] + b * x.g[0],
                a * self.g[1] + b * x.g[1],
                a * self.g[2] + b * x.g[2],
            ],
        }
    }
}

// ---------------------------------------------------------------------------
// Elementary functions written once over lanes.
//
// The value path evaluates many points at once in vector lanes
// (`batch::simd`), and every lane must give the same bits as the scalar
// kernel (and as the value part of `Dual3`), which the gradient path and the
// special regimes use. So ln(1 + x) and atan2 are not taken from libm but
// written here, branch-free, generic over [`Lanes`]: `f64` (the scalar
// kernel) and the vector type of `batch::simd` run the very same sequence of
// IEEE operations. Both are accurate to about one ulp (tests below and in
// the tests of batch/simd.rs compare them to libm).
// ---------------------------------------------------------------------------

/// A number type of one or more f64 lanes with lane-wise selects: the
/// minimum the branch-free elementary functions need.
pub trait Lanes:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    type Mask: Mask;
    fn splat(v: f64) -> Self;
    fn lt(self, o: Self) -> Self::Mask;
    fn le(self, o: Self) -> Self::Mask;
    fn gt(self, o: Self) -> Self::Mask;
    fn ge(self, o: Self) -> Self::Mask;
    fn eq(self, o: Self) -> Self::Mask;
    /// Lane-wise `if m { a } else { b }`.
    fn select(m: Self::Mask, a: Self, b: Self) -> Self;
    /// |x| by clearing the sign bit.
    fn abs_bits(self) -> Self;
    /// |self| with the sign bit of `sign`.
    fn copysign(self, sign: Self) -> Self;
    /// For positive normal u: (k, m, 2^−k) with u = 2^k m, √2/2 ≤ m < √2
    /// (k as f64).
    fn log_split(self) -> (Self, Self, Self);
    fn sqrt(self) -> Self;
    /// Per lane: the power of two that brings a non-negative value into
    /// [1, 2), its exponent field as an exact f64, and the power of two that
    /// brings √(self·o) into [1, 2√2) (`unscale_bits`, `exp_f64_bits`,
    /// `mid_unscale_bits`).
    fn unscale(self) -> Self;
    fn exp_f(self) -> Self;
    fn mid_unscale(self, o: Self) -> Self;
}

impl Lanes for f64 {
    type Mask = bool;
    #[inline(always)]
    fn splat(v: f64) -> Self {
        v
    }
    #[inline(always)]
    fn lt(self, o: Self) -> bool {
        self < o
    }
    #[inline(always)]
    fn le(self, o: Self) -> bool {
        self <= o
    }
    #[inline(always)]
    fn gt(self, o: Self) -> bool {
        self > o
    }
    #[inline(always)]
    fn ge(self, o: Self) -> bool {
        self >= o
    }
    #[inline(always)]
    fn eq(self, o: Self) -> bool {
        self == o
    }
    #[inline(always)]
    fn select(m: bool, a: Self, b: Self) -> Self {
        if m {
            a
        } else {
            b
        }
    }
    #[inline(always)]
    fn abs_bits(self) -> Self {
        // f64::abs clears the sign bit (the same bits), without the round
        // trip through an integer register.
        self.abs()
    }
    #[inline(always)]
    fn copysign(self, sign: Self) -> Self {
        // f64::copysign takes the magnitude's bits and the sign bit of
        // `sign` (NaN included): the same bits as masking them.
        f64::copysign(self, sign)
    }
    #[inline(always)]
    fn log_split(self) -> (Self, Self, Self) {
        log_split_bits(self)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn unscale(self) -> Self {
        unscale_bits(self)
    }
    #[inline(always)]
    fn exp_f(self) -> Self {
        exp_f64_bits(self)
    }
    #[inline(always)]
    fn mid_unscale(self, o: Self) -> Self {
        mid_unscale_bits(self, o)
    }
}

pub(crate) const SIGN_BIT: u64 = 1 << 63;

/// The bit manipulation of [`Lanes::log_split`] for one lane (musl's log1p
/// reduction): shift the mantissa range so that m ∈ [√2/2, √2), read the
/// exponent and convert it to f64 exactly (2^52 + e − (2^52 + 1023)).
#[inline(always)]
pub(crate) fn log_split_bits(u: f64) -> (f64, f64, f64) {
    let b = u
        .to_bits()
        .wrapping_add((0x3ff0_0000u64 - 0x3fe6_a09e) << 32);
    let k = f64::from_bits(0x4330_0000_0000_0000 | (b >> 52)) - 4_503_599_627_371_519.0;
    let m = f64::from_bits((b & 0x000f_ffff_ffff_ffff) + (0x3fe6_a09eu64 << 32));
    // 2^−k: exponent field 2046 − (k + 1023) (meaningless for k ≥ 1023,
    // where the caller does not use it).
    let inv2k = f64::from_bits(0x7fe0_0000_0000_0000u64.wrapping_sub(b & 0x7ff0_0000_0000_0000));
    (k, m, inv2k)
}

/// Exponent bits of a non-negative x, read as if x were at most 2^1022 (so
/// that the scale factors below stay normal numbers; zero and subnormals
/// read 0). The clamp is a float min; the bit patterns are those of
/// [`log_split_bits`].
#[inline(always)]
fn exp_bits(x: f64) -> u64 {
    const TOP: f64 = 4.494_232_837_155_789_769_3e307; // 2^1022
    let x = if x < TOP { x } else { TOP };
    x.to_bits() & 0x7ff0_0000_0000_0000
}

/// The power of two that brings a non-negative x into [1, 2) (a subnormal
/// into [2^−51, 2)): 2^(1023 − e), e the exponent field. Scaling by it
/// cannot round, overflow or underflow.
#[inline(always)]
pub(crate) fn unscale_bits(x: f64) -> f64 {
    f64::from_bits(0x7fe0_0000_0000_0000u64.wrapping_sub(exp_bits(x)))
}

/// The power of two that brings √(a b) into [1, 2√2), a, b ≥ 0: from the
/// exponents only (their mean, rounded down), so the product is never formed.
#[inline(always)]
pub(crate) fn mid_unscale_bits(a: f64, b: f64) -> f64 {
    let mean = ((exp_bits(a) + exp_bits(b)) >> 1) & 0x7ff0_0000_0000_0000;
    f64::from_bits(0x7fe0_0000_0000_0000u64.wrapping_sub(mean))
}

/// The exponent field of a non-negative x (as [`unscale_bits`] reads it) as
/// an exact f64: sums and differences of a few of them are exact too.
#[inline(always)]
pub(crate) fn exp_f64_bits(x: f64) -> f64 {
    f64::from_bits(0x4330_0000_0000_0000 | (exp_bits(x) >> 52)) - 4_503_599_627_370_496.0
}

const LN2_HI: f64 = 6.931_471_803_691_238_164_90e-01;
const LN2_LO: f64 = 1.908_214_929_270_587_700_02e-10;
const LG1: f64 = 6.666_666_666_666_735_130e-01;
const LG2: f64 = 3.999_999_999_940_941_908e-01;
const LG3: f64 = 2.857_142_874_366_239_149e-01;
const LG4: f64 = 2.222_219_843_214_978_396e-01;
const LG5: f64 = 1.818_357_216_161_805_012e-01;
const LG6: f64 = 1.531_383_769_920_937_332e-01;
const LG7: f64 = 1.479_819_860_511_658_591e-01;

/// ln(1 + x), branch-free (musl/fdlibm log1p with its branches as selects):
/// below one ulp over (−1, +inf]; ln1p(−1) = −inf, NaN below −1.
#[inline(always)]
pub fn ln1p_lanes<L: Lanes>(x: L) -> L {
    let s = L::splat;
    // 1 + x ∈ [√2/2, √2): no reduction, f = x exactly.
    let small = x
        .lt(s(0.414_213_538_169_860_84))
        .and(s(-0.292_893_290_519_714_36).lt(x));
    let u = x + s(1.0);
    let (k, m, inv2k) = u.log_split();
    // ln(1 + x) − ln(u) = (rounding error of 1 + x)/u, |·| ≤ 2^−53: 1/u =
    // 2^−k/m to 1e-5 (two Newton steps from the best linear start on
    // [√2/2, √2]) is plenty, and saves a division.
    let r = s(1.996_536_793_938_487) - s(0.941_176_470_588_235_3) * m;
    let r = r * (s(2.0) - m * r);
    let r = r * (s(2.0) - m * r);
    let c = L::select(s(2.0).le(k), s(1.0) - (u - x), x - (u - s(1.0))) * (inv2k * r);
    let c = L::select(k.lt(s(54.0)), c, s(0.0));
    let f = L::select(small, x, m - s(1.0));
    let c = L::select(small, s(0.0), c);
    let k = L::select(small, s(0.0), k);
    let hfsq = s(0.5) * f * f;
    let sf = f / (s(2.0) + f);
    let z = sf * sf;
    let w = z * z;
    let t1 = w * (s(LG2) + w * (s(LG4) + w * s(LG6)));
    let t2 = z * (s(LG1) + w * (s(LG3) + w * (s(LG5) + w * s(LG7))));
    let r = t2 + t1;
    let y = sf * (hfsq + r) + (k * s(LN2_LO) + c) - hfsq + f + k * s(LN2_HI);
    // +inf and NaN pass through; −1 → −inf; below −1 → NaN.
    let y = L::select(x.lt(s(f64::INFINITY)), y, x);
    let y = L::select(x.eq(s(-1.0)), s(f64::NEG_INFINITY), y);
    L::select(x.lt(s(-1.0)), s(f64::NAN), y)
}

const ATAN_HI: [f64; 4] = [
    4.636_476_090_008_060_935_15e-01,
    std::f64::consts::FRAC_PI_4,
    9.827_937_232_473_290_540_82e-01,
    std::f64::consts::FRAC_PI_2,
];
const ATAN_LO: [f64; 4] = [
    2.269_877_745_296_168_709_24e-17,
    3.061_616_997_868_383_017_93e-17,
    1.390_331_103_123_099_845_16e-17,
    6.123_233_995_736_766_035_87e-17,
];
const AT: [f64; 11] = [
    3.333_333_333_333_293_180_27e-01,
    -1.999_999_999_987_648_324_76e-01,
    1.428_571_427_250_346_637_11e-01,
    -1.111_111_040_546_235_578_80e-01,
    9.090_887_133_436_506_561_96e-02,
    -7.691_876_205_044_829_994_95e-02,
    6.661_073_137_387_531_206_69e-02,
    -5.833_570_133_790_573_486_45e-02,
    4.976_877_994_615_932_360_17e-02,
    -3.653_157_274_421_691_552_70e-02,
    1.628_582_011_536_578_236_23e-02,
];
const PI: f64 = std::f64::consts::PI;
const PI_LO: f64 = 1.224_646_799_147_353_207_2e-16;

/// atan2(y, x), branch-free: fdlibm's atan with the argument reduction
/// written homogeneously in (|y|, |x|), so that one division gives the
/// reduced argument (atan2(u, 1) is then fdlibm's atan(u) exactly).
/// About one ulp; atan2(±0, x) = ±0 (x ≥ 0) or ±π (x < 0).
#[inline(always)]
pub fn atan2_lanes<L: Lanes>(y: L, x: L) -> L {
    let s = L::splat;
    let (ay, ax) = (y.abs_bits(), x.abs_bits());
    // t = |y|/|x| in [0, 7/16), [7/16, 11/16), [11/16, 19/16), [19/16, 39/16), beyond.
    let r0 = ay.le(s(0.4375) * ax);
    let r1 = ay.lt(s(0.6875) * ax);
    let r2 = ay.lt(s(1.1875) * ax);
    let r3 = ay.lt(s(2.4375) * ax);
    #[inline(always)]
    fn pick5<L: Lanes>(r: [L::Mask; 4], v: [L; 5]) -> L {
        L::select(
            r[0],
            v[0],
            L::select(
                r[1],
                v[1],
                L::select(r[2], v[2], L::select(r[3], v[3], v[4])),
            ),
        )
    }
    let pick =
        |v0: L, v1: L, v2: L, v3: L, v4: L| pick5::<L>([r0, r1, r2, r3], [v0, v1, v2, v3, v4]);
    // atan t = hi + atan z, z = (t − c)/(1 + c t) for c = 0, ½, 1, 3/2, ∞.
    let num = pick(ay, s(2.0) * ay - ax, ay - ax, ay - s(1.5) * ax, -ax);
    let den = pick(ax, s(2.0) * ax + ay, ay + ax, ax + s(1.5) * ay, ay);
    let hi = pick(
        s(0.0),
        s(ATAN_HI[0]),
        s(ATAN_HI[1]),
        s(ATAN_HI[2]),
        s(ATAN_HI[3]),
    );
    let lo = pick(
        s(0.0),
        s(ATAN_LO[0]),
        s(ATAN_LO[1]),
        s(ATAN_LO[2]),
        s(ATAN_LO[3]),
    );
    let z = L::select(ay.eq(s(0.0)), s(0.0), num / den);
    let zz = z * z;
    let w = zz * zz;
    let s1 = zz
        * (s(AT[0])
            + w * (s(AT[2]) + w * (s(AT[4]) + w * (s(AT[6]) + w * (s(AT[8]) + w * s(AT[10]))))));
    let s2 = w * (s(AT[1]) + w * (s(AT[3]) + w * (s(AT[5]) + w * (s(AT[7]) + w * s(AT[9])))));
    let a = hi - ((z * (s1 + s2) - lo) - z);
    let a = L::select(x.lt(s(0.0)), s(PI) - (a - s(PI_LO)), a);
    a.copysign(y)
}

/// ln(1 + x) as used by the kernel (see [`ln1p_lanes`]).
#[inline(always)]
pub fn ln1p(x: f64) -> f64 {
    ln1p_lanes(x)
}

/// atan2(y, x) as used by the kernel (see [`atan2_lanes`]).
#[inline(always)]
pub fn atan2(y: f64, x: f64) -> f64 {
    atan2_lanes(y, x)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Distance in ulps between two finite f64 of the same sign.
    fn ulps(a: f64, b: f64) -> f64 {
        if a == b {
            return 0.0;
        }
        (a - b).abs() / (f64::EPSILON * a.abs().max(b.abs()).max(f64::MIN_POSITIVE))
    }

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
        /// log-uniform magnitude in [10^lo, 10^hi]
        fn mag(&mut self, lo: f64, hi: f64) -> f64 {
            10f64.powf(lo + (hi - lo) * self.unit())
        }
    }

    #[test]
    fn ln1p_matches_libm() {
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        let mut worst: f64 = 0.0;
        let mut check = |x: f64| {
            let (a, b) = (ln1p(x), x.ln_1p());
            let e = ulps(a, b);
            assert!(e <= 2.0, "ln1p({x:e}) = {a:e}, libm {b:e} ({e} ulp)");
            worst = worst.max(e);
        };
        for _ in 0..400_000 {
            check(rng.mag(-320.0, 308.0));
            check(-rng.mag(-320.0, -1e-12)); // (−1, 0)
            check(-1.0 + rng.mag(-16.0, -0.3)); // near −1
            check(rng.unit() * 0.8 - 0.3); // around the small/reduced boundary
            check(rng.mag(-3.0, 3.0));
        }
        for x in [
            0.0,
            1e-300,
            5e-324,
            f64::MIN_POSITIVE,
            1e-17,
            1.1e-16,
            2f64.powi(-53),
            1.0,
            0.414_213_538_169_860_84,
            0.414_213_5,
            -0.292_893_290_519_714_36,
            -0.29,
            f64::MAX,
            1e308,
            2.0f64.powi(53),
            2.0f64.powi(54),
            -0.5,
            -0.999_999_999_999,
            1.0 - 1e-16,
        ] {
            check(x);
            if x != 0.0 && x > -1.0 && -x > -1.0 {
                check(-x);
            }
        }
        assert_eq!(ln1p(f64::INFINITY), f64::INFINITY);
        assert_eq!(ln1p(-1.0), f64::NEG_INFINITY);
        assert!(ln1p(-1.5).is_nan() && ln1p(f64::NAN).is_nan());
        assert!(worst < 1.0, "worst {worst} ulp");
    }

    #[test]
    fn atan2_matches_libm() {
        let mut rng = Rng(0x1234_5678_9abc_def1);
        let mut worst: f64 = 0.0;
        let mut check = |y: f64, x: f64| {
            let (a, b) = (atan2(y, x), y.atan2(x));
            let e = ulps(a, b);
            assert!(
                e <= 2.0,
                "atan2({y:e}, {x:e}) = {a:e}, libm {b:e} ({e} ulp)"
            );
            worst = worst.max(e);
        };
        for _ in 0..400_000 {
            let sy = if rng.next() & 1 == 0 { 1.0 } else { -1.0 };
            let sx = if rng.next() & 1 == 0 { 1.0 } else { -1.0 };
            check(sy * rng.mag(-300.0, 300.0), sx * rng.mag(-300.0, 300.0));
            // ratios near the reduction boundaries and near 1
            let x = rng.mag(-5.0, 5.0);
            check(sy * x * rng.mag(-3.0, 1.0), sx * x);
            check(sy * rng.mag(-20.0, 20.0), 1.0); // atan
            check(sy * x * (0.3 + 2.5 * rng.unit()), sx * x);
        }
        for t in [
            7.0 / 16.0,
            11.0 / 16.0,
            19.0 / 16.0,
            39.0 / 16.0,
            1.0,
            1e-300,
            1e300,
            1e-8,
        ] {
            for f in [1.0 - 1e-16, 1.0, 1.0 + 2e-16] {
                check(t * f, 1.0);
                check(-t * f, 1.0);
                check(t * f, -1.0);
                check(1.0, t * f);
            }
        }
        for (y, x) in [
            (0.0, 1.0),
            (0.0, -1.0),
            (-0.0, -1.0),
            (1.0, 0.0),
            (-1.0, 0.0),
            (0.0, 0.0),
        ] {
            assert_eq!(
                atan2(y, x).to_bits(),
                y.atan2(x).to_bits(),
                "atan2({y}, {x})"
            );
        }
        assert_eq!(atan2(1.0, f64::INFINITY), 0.0);
        assert_eq!(atan2(f64::INFINITY, 1.0), y_half_pi());
        assert!(worst <= 1.5, "worst {worst} ulp");
    }

    fn y_half_pi() -> f64 {
        std::f64::consts::FRAC_PI_2
    }
}

/// x · 2ⁿ for any n, rounded once (musl's scalbn: the steps into the
/// subnormal range stop 53 binary places short, so that only the last
/// multiplication rounds).
#[inline]
pub fn scalbn(x: f64, n: i32) -> f64 {
    const UP: f64 = f64::from_bits(0x7fe0_0000_0000_0000); // 2^1023
    const DOWN: f64 = f64::from_bits((1023 - 969) << 52); // 2^−1022 · 2^53
    let (mut y, mut n) = (x, n);
    if n > 1023 {
        y *= UP;
        n -= 1023;
        if n > 1023 {
            y *= UP;
            n = (n - 1023).min(1023);
        }
    } else if n < -1022 {
        y *= DOWN;
        n += 1022 - 53;
        if n < -1022 {
            y *= DOWN;
            n = (n + 1022 - 53).max(-1022);
        }
    }
    y * f64::from_bits(((0x3ff + n) as u64) << 52)
}

/// The binary exponent e of a positive x, 2^e ≤ x < 2^(e+1) (subnormals
/// included; 1024 for +inf, 0 for 0).
#[inline]
pub(crate) fn exponent(x: f64) -> i32 {
    if x == 0.0 {
        return 0;
    }
    let field = ((x.to_bits() >> 52) & 0x7ff) as i32;
    if field == 0 {
        // 2^64 brings a subnormal into the normal range exactly.
        return exponent(x * f64::from_bits((1023 + 64) << 52)) - 64;
    }
    field - 1023
}

#[cfg(test)]
mod scaling_tests {
    use super::{exponent, scalbn};

    #[test]
    fn scalbn_rounds_once_and_saturates() {
        assert_eq!(scalbn(1.5, 3), 12.0);
        assert_eq!(scalbn(1.0, 1023), f64::from_bits(0x7fe0_0000_0000_0000));
        assert_eq!(scalbn(1.0, 1024), f64::INFINITY);
        assert_eq!(scalbn(1.0, -1074), f64::from_bits(1));
        assert_eq!(scalbn(1.0, -1075), 0.0);
        assert_eq!(scalbn(f64::MAX, -2098), f64::from_bits(1)); // 2^-1074·(2 − 2^-52) rounds to 2^-1074
        assert_eq!(
            scalbn(f64::from_bits(1), 2097),
            f64::from_bits(0x7fe0_0000_0000_0000)
        );
        assert_eq!(scalbn(3.0, 5000), f64::INFINITY);
        assert_eq!(scalbn(-3.0, -5000), -0.0);
        // Into the subnormals: the low bits round away, once.
        let x = 1.0 + f64::EPSILON;
        assert_eq!(scalbn(x, -1060), f64::from_bits(1 << 14));
        assert_eq!(scalbn(scalbn(1.25, -1000), 1000), 1.25);
        assert_eq!(scalbn(scalbn(1.25, 1000), -1000), 1.25);
    }

    #[test]
    fn exponent_reads_normals_and_subnormals() {
        assert_eq!(exponent(1.0), 0);
        assert_eq!(exponent(1.999), 0);
        assert_eq!(exponent(0.5), -1);
        assert_eq!(exponent(f64::MAX), 1023);
        assert_eq!(exponent(f64::INFINITY), 1024);
        assert_eq!(exponent(f64::from_bits(1)), -1074);
        assert_eq!(exponent(f64::MIN_POSITIVE), -1022);
        assert_eq!(exponent(f64::MIN_POSITIVE / 2.0), -1023);
    }
}
