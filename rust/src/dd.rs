//! Error-free transformations for the link geometry.
//!
//! Next to a link the field depends on the perpendicular distance h, which is
//! the small difference of large numbers when computed from the rounded vector
//! r − r_a: its relative error grows like eps·|r − r_a|/h (1e-7 at h = 1e-9 of
//! the link length). Differences of the inputs are therefore kept exactly as
//! double-double numbers, and the cross product (r − r_a) × (r_b − r_a), whose
//! norm is h·L, is evaluated with compensated products. Dekker's splitting is
//! used so that no FMA instruction (absent from baseline x86-64) is needed.

#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DD {
    pub hi: f64,
    pub lo: f64,
}

/// a − b exactly, as hi + lo (Knuth's TwoSum).
#[inline(always)]
pub fn two_diff(a: f64, b: f64) -> DD {
    let s = a - b;
    let bb = s - a;
    let err = (a - (s - bb)) - (b + bb);
    DD { hi: s, lo: err }
}

/// a + b exactly, as hi + lo (Knuth's TwoSum).
#[inline(always)]
pub fn two_sum(a: f64, b: f64) -> DD {
    let s = a + b;
    let bb = s - a;
    let err = (a - (s - bb)) + (b - bb);
    DD { hi: s, lo: err }
}

// Named methods rather than operator traits: double-double arithmetic is
// kept visibly distinct from f64 arithmetic at every call site.
#[allow(clippy::should_implement_trait)]
impl DD {
    #[inline(always)]
    pub fn from(x: f64) -> DD {
        DD { hi: x, lo: 0.0 }
    }
    #[inline(always)]
    pub fn to_f64(self) -> f64 {
        self.hi + self.lo
    }
    #[inline(always)]
    fn renorm(hi: f64, lo: f64) -> DD {
        let s = hi + lo;
        DD {
            hi: s,
            lo: lo - (s - hi),
        }
    }
    #[inline(always)]
    pub fn add(self, o: DD) -> DD {
        let s = two_sum(self.hi, o.hi);
        DD::renorm(s.hi, s.lo + self.lo + o.lo)
    }
    #[inline(always)]
    pub fn neg(self) -> DD {
        DD {
            hi: -self.hi,
            lo: -self.lo,
        }
    }
    #[inline(always)]
    pub fn sub(self, o: DD) -> DD {
        self.add(o.neg())
    }
    #[inline(always)]
    pub fn mul(self, o: DD) -> DD {
        let p = two_prod(self.hi, o.hi);
        DD::renorm(p.hi, p.lo + self.hi * o.lo + self.lo * o.hi)
    }
    #[inline(always)]
    pub fn mul_f(self, o: f64) -> DD {
        let p = two_prod(self.hi, o);
        DD::renorm(p.hi, p.lo + self.lo * o)
    }
    /// Division by an f64 (a small integer, say): one correction step.
    #[inline(always)]
    pub fn div_f(self, o: f64) -> DD {
        let q1 = self.hi / o;
        let p = two_prod(q1, o);
        let r = ((self.hi - p.hi) - p.lo + self.lo) / o;
        DD::renorm(q1, r)
    }
    #[inline(always)]
    pub fn div(self, o: DD) -> DD {
        let q1 = self.hi / o.hi;
        let r = self.sub(o.mul_f(q1));
        let q2 = r.hi / o.hi;
        let r2 = r.sub(o.mul_f(q2));
        let q3 = r2.hi / o.hi;
        DD::renorm(q1, q2).add(DD::from(q3))
    }
    pub fn sqrt(self) -> DD {
        if self.hi <= 0.0 {
            return DD::from(0.0);
        }
        let x = self.hi.sqrt();
        // One Newton step in double-double: x + (a − x²)/(2x).
        let r = self.sub(two_prod(x, x));
        DD::renorm(x, r.hi / (2.0 * x))
    }
    /// Natural logarithm: one Newton step on exp from the f64 logarithm.
    pub fn ln(self) -> DD {
        let y = self.hi.ln();
        // ln a = y + a·exp(−y) − 1 to double-double accuracy.
        let e = exp_dd(-y);
        self.mul(e).sub(DD::from(1.0)).add(DD::from(y))
    }
}

/// exp(x) for f64 x, to double-double accuracy (argument reduction by
/// ln 2 and a Taylor series).
fn exp_dd(x: f64) -> DD {
    const LN2: DD = DD {
        hi: std::f64::consts::LN_2,
        lo: 2.319_046_813_846_299_6e-17,
    };
    let k = (x / LN2.hi).round();
    // r = x − k ln2, |r| ≤ ln2/2, in double-double.
    let r = DD::from(x).sub(LN2.mul_f(k));
    // Taylor series of exp(r/2^8) (|r/2^8| < 1.4e-3: ten terms reach 1e-33),
    // then square 8 times.
    let r = DD {
        hi: r.hi / 256.0,
        lo: r.lo / 256.0,
    };
    let mut term = DD::from(1.0);
    let mut sum = DD::from(1.0);
    for n in 1..=10 {
        term = term.mul(r).div_f(n as f64);
        sum = sum.add(term);
    }
    for _ in 0..8 {
        sum = sum.mul(sum);
    }
    let scale = 2f64.powi(k as i32);
    DD {
        hi: sum.hi * scale,
        lo: sum.lo * scale,
    }
}

/// Dot product of double-double 3-vectors.
#[inline(always)]
pub fn dot3(u: &[DD; 3], w: &[DD; 3]) -> DD {
    u[0].mul(w[0]).add(u[1].mul(w[1])).add(u[2].mul(w[2]))
}

#[inline(always)]
fn split(a: f64) -> (f64, f64) {
    const SPLITTER: f64 = 134_217_729.0; // 2^27 + 1
    let c = SPLITTER * a;
    let hi = c - (c - a);
    (hi, a - hi)
}

/// a · b exactly, as hi + lo (Dekker's TwoProduct).
#[inline(always)]
pub fn two_prod(a: f64, b: f64) -> DD {
    let p = a * b;
    let (ah, al) = split(a);
    let (bh, bl) = split(b);
    let err = ((ah * bh - p) + ah * bl + al * bh) + al * bl;
    DD { hi: p, lo: err }
}

/// a·d − b·c for double-double a, b, c, d, accurate to a few ulps of the
/// result even when the two products nearly cancel.
#[inline(always)]
pub fn det2(a: DD, d: DD, b: DD, c: DD) -> f64 {
    let p = two_prod(a.hi, d.hi);
    let q = two_prod(b.hi, c.hi);
    let s = two_diff(p.hi, q.hi);
    let small = (p.lo - q.lo) + (a.hi * d.lo + a.lo * d.hi) - (b.hi * c.lo + b.lo * c.hi);
    s.hi + (s.lo + small)
}

/// Cross product u × w of double-double 3-vectors, each component accurate
/// relative to itself.
#[inline(always)]
pub fn cross(u: &[DD; 3], w: &[DD; 3]) -> [f64; 3] {
    [
        det2(u[1], w[2], u[2], w[1]),
        det2(u[2], w[0], u[0], w[2]),
        det2(u[0], w[1], u[1], w[0]),
    ]
}

#[inline(always)]
pub fn diff3(a: &[f64; 3], b: &[f64; 3]) -> [DD; 3] {
    [
        two_diff(a[0], b[0]),
        two_diff(a[1], b[1]),
        two_diff(a[2], b[2]),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_prod_is_exact_on_representable_case() {
        // (1 + 2^-30)^2 = 1 + 2^-29 + 2^-60: the last term is the rounding error.
        let a = 1.0 + 2f64.powi(-30);
        let p = two_prod(a, a);
        assert_eq!(p.hi, 1.0 + 2f64.powi(-29));
        assert_eq!(p.lo, 2f64.powi(-60));
    }

    #[test]
    fn det2_recovers_cancelled_difference() {
        // (1 + 2^-30)(1 - 2^-30) − 1 = −2^-60 exactly; plain f64 gives 0.
        let a = DD {
            hi: 1.0 + 2f64.powi(-30),
            lo: 0.0,
        };
        let d = DD {
            hi: 1.0 - 2f64.powi(-30),
            lo: 0.0,
        };
        let one = DD { hi: 1.0, lo: 0.0 };
        assert_eq!(det2(a, d, one, one), -(2f64.powi(-60)));
    }

    #[test]
    fn dd_ln_and_sqrt_are_double_double_accurate() {
        // ln 2 to 32 digits: 0.69314718055994530941723212145818
        let l = DD::from(2.0).ln();
        assert_eq!(l.hi, std::f64::consts::LN_2);
        assert!((l.lo - 2.319_046_813_846_299_6e-17).abs() < 1e-31);
        // sqrt(2) = 1.4142135623730950488016887242097
        let s = DD::from(2.0).sqrt();
        assert_eq!(s.hi, std::f64::consts::SQRT_2);
        assert!((s.lo - (-9.667_293_313_452_913e-17)).abs() < 1e-31);
        // (1/3)·3 = 1 to double-double accuracy
        let third = DD::from(1.0).div(DD::from(3.0));
        let one = third.mul_f(3.0);
        assert!((one.hi - 1.0 + one.lo).abs() < 1e-31);
    }

    #[test]
    fn two_diff_is_exact() {
        let d = two_diff(1.0, 1e-20);
        assert_eq!(d.hi, 1.0);
        assert_eq!(d.lo, -1e-20);
    }
}
