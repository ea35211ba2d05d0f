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
    [det2(u[1], w[2], u[2], w[1]), det2(u[2], w[0], u[0], w[2]), det2(u[0], w[1], u[1], w[0])]
}

#[inline(always)]
pub fn diff3(a: &[f64; 3], b: &[f64; 3]) -> [DD; 3] {
    [two_diff(a[0], b[0]), two_diff(a[1], b[1]), two_diff(a[2], b[2])]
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
        let a = DD { hi: 1.0 + 2f64.powi(-30), lo: 0.0 };
        let d = DD { hi: 1.0 - 2f64.powi(-30), lo: 0.0 };
        let one = DD { hi: 1.0, lo: 0.0 };
        assert_eq!(det2(a, d, one, one), -(2f64.powi(-60)));
    }

    #[test]
    fn two_diff_is_exact() {
        let d = two_diff(1.0, 1e-20);
        assert_eq!(d.hi, 1.0);
        assert_eq!(d.lo, -1e-20);
    }
}
