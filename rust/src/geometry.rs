//! Small 3-vector helpers and closest points between segments, for the chain
//! and the obstacles (the field kernel keeps its own, compensated, geometry,
//! and takes only the plain products from here).

use std::ops::{Add, Mul, Sub};

use crate::real::Lanes;

pub type V3 = [f64; 3];

#[inline(always)]
pub fn add(a: &V3, b: &V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// a − b, for `f64` or for vector lanes (the kernel's links in lanes).
#[inline(always)]
pub fn sub<T: Copy + Sub<Output = T>>(a: &[T; 3], b: &[T; 3]) -> [T; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline(always)]
pub fn scale(a: &V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// a + s b, for `f64` or for vector lanes.
#[inline(always)]
pub fn axpy<T: Copy + Add<Output = T> + Mul<Output = T>>(a: &[T; 3], s: T, b: &[T; 3]) -> [T; 3] {
    [a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2]]
}

#[inline(always)]
pub fn dot<T: Copy + Add<Output = T> + Mul<Output = T>>(a: &[T; 3], b: &[T; 3]) -> T {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// a × b, for `f64` or for vector lanes.
#[inline(always)]
pub fn cross<T: Copy + Sub<Output = T> + Mul<Output = T>>(a: &[T; 3], b: &[T; 3]) -> [T; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// |a| = √(a·a), for `f64` or for vector lanes.
#[inline(always)]
pub fn norm<L: Lanes>(a: &[L; 3]) -> L {
    dot(a, a).sqrt()
}

/// (1 − t) a + t b
#[inline(always)]
pub fn lerp(a: &V3, b: &V3, t: f64) -> V3 {
    axpy(a, t, &sub(b, a))
}

/// The parameter t ∈ [0, 1] of the point of segment a → b closest to p
/// (0 for a segment of zero length).
#[inline]
pub fn closest_on_segment(p: &V3, a: &V3, b: &V3) -> f64 {
    let e = sub(b, a);
    let ee = dot(&e, &e);
    if !positive(ee) {
        return 0.0;
    }
    clamp01(dot(&sub(p, a), &e) / ee)
}

/// x > 0, false for NaN (a zero-length or non-finite segment).
#[inline(always)]
fn positive(x: f64) -> bool {
    x > 0.0
}

/// NaN clamps to 0: f64::max ignores NaN, f64::clamp would keep it.
#[inline(always)]
#[allow(clippy::manual_clamp)]
fn clamp01(t: f64) -> f64 {
    t.max(0.0).min(1.0)
}

/// The closest points of segments p0 → p1 and q0 → q1: their parameters
/// (s, t) ∈ [0, 1]² and the distance between them.
///
/// Ericson, *Real-Time Collision Detection* §5.1.9: the unconstrained
/// minimum of |P(s) − Q(t)|², clamped to the square one coordinate at a time;
/// a segment of zero length, and parallel segments (where any s works and
/// s = 0 is taken), are the degenerate cases.
pub fn segment_segment(p0: &V3, p1: &V3, q0: &V3, q1: &V3) -> (f64, f64, f64) {
    let d1 = sub(p1, p0);
    let d2 = sub(q1, q0);
    let r = sub(p0, q0);
    let a = dot(&d1, &d1);
    let e = dot(&d2, &d2);
    let f = dot(&d2, &r);
    let (s, t) = if !positive(a) && !positive(e) {
        (0.0, 0.0)
    } else if !positive(a) {
        (0.0, clamp01(f / e))
    } else {
        let c = dot(&d1, &r);
        if !positive(e) {
            (clamp01(-c / a), 0.0)
        } else {
            let b = dot(&d1, &d2);
            // a e − b² = |d1 × d2|², without the cancellation of the difference.
            let denom = dot(&cross(&d1, &d2), &cross(&d1, &d2));
            let mut s = if denom > 0.0 {
                clamp01((b * f - c * e) / denom)
            } else {
                0.0
            };
            let mut t = (b * s + f) / e;
            if t < 0.0 {
                t = 0.0;
                s = clamp01(-c / a);
            } else if t > 1.0 {
                t = 1.0;
                s = clamp01((b - c) / a);
            }
            (s, t)
        }
    };
    let cp = lerp(p0, p1, s);
    let cq = lerp(q0, q1, t);
    (s, t, norm(&sub(&cp, &cq)))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute force over a fine grid, refined: the distance of two segments.
    fn brute(p0: &V3, p1: &V3, q0: &V3, q1: &V3) -> f64 {
        let n = 400;
        let mut best = f64::INFINITY;
        for i in 0..=n {
            let cp = lerp(p0, p1, i as f64 / n as f64);
            let t = closest_on_segment(&cp, q0, q1);
            best = best.min(norm(&sub(&cp, &lerp(q0, q1, t))));
        }
        for j in 0..=n {
            let cq = lerp(q0, q1, j as f64 / n as f64);
            let s = closest_on_segment(&cq, p0, p1);
            best = best.min(norm(&sub(&cq, &lerp(p0, p1, s))));
        }
        best
    }

    #[test]
    fn segment_distances_match_brute_force() {
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut rnd = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for case in 0..500 {
            let mut v = || [rnd(), rnd(), rnd()];
            let (p0, mut p1, q0, mut q1) = (v(), v(), v(), v());
            match case % 5 {
                0 => p1 = p0,                                     // a point
                1 => q1 = q0,                                     // a point
                2 => q1 = add(&q0, &sub(&p1, &p0)),               // parallel
                3 => q1 = add(&q0, &scale(&sub(&p1, &p0), -0.5)), // antiparallel
                _ => {}
            }
            let (s, t, d) = segment_segment(&p0, &p1, &q0, &q1);
            assert!((0.0..=1.0).contains(&s) && (0.0..=1.0).contains(&t));
            let again = norm(&sub(&lerp(&p0, &p1, s), &lerp(&q0, &q1, t)));
            assert_eq!(d, again);
            let b = brute(&p0, &p1, &q0, &q1);
            assert!(d <= b + 1e-12, "case {case}: {d} > brute {b}");
            assert!(d >= b - 1e-4, "case {case}: {d} far below brute {b}");
        }
    }

    #[test]
    fn crossing_segments_touch() {
        let (s, t, d) = segment_segment(
            &[-1.0, 0.0, 0.0],
            &[1.0, 0.0, 0.0],
            &[0.0, -1.0, 0.0],
            &[0.0, 3.0, 0.0],
        );
        assert_eq!((s, t, d), (0.5, 0.25, 0.0));
    }
}
