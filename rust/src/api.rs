//! The field for Rust callers: links and points as nalgebra types.
//!
//! ```
//! use dangerfield::api::{Field, MovingSegment};
//! use dangerfield::{Params, Point3, Vector3};
//!
//! // One link from the origin to (1, 0, 0), its far end moving along +y.
//! let link = MovingSegment {
//!     a: Point3::origin(),
//!     va: Vector3::zeros(),
//!     b: Point3::new(1.0, 0.0, 0.0),
//!     vb: Vector3::new(0.0, 1.0, 0.0),
//! };
//! let field = Field::new(&[link], Params::default());
//! let p = Point3::new(0.5, 0.3, 0.0);
//! let (value, gradient) = field.gradient(&p);
//! assert!(value > 0.0 && gradient.y < 0.0); // rising towards the link
//! assert_eq!(field.value(&p), value);
//! ```
//!
//! [`Field`] holds the links' point-independent constants (set up once per
//! control period) and evaluates the closed form at any point, alone or in
//! batches, with the same bits as the Python API. The controller's danger
//! subtask and its whole control law are [`crate::chain::subtask`] and
//! [`crate::control::Controller`].

use nalgebra::{Point3, Vector3};

use crate::batch;
use crate::chain;
use crate::kernel::{Link, Params, Seed};

/// A link: a segment from `a` to `b` whose ends move with `va` and `vb`
/// (the velocity is linear in between), metres and metres per second.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MovingSegment {
    pub a: Point3<f64>,
    pub va: Vector3<f64>,
    pub b: Point3<f64>,
    pub vb: Vector3<f64>,
}

fn arr(p: &Point3<f64>) -> [f64; 3] {
    [p.x, p.y, p.z]
}

fn varr(v: &Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// The cumulative field of a chain of moving segments (eqs. 9, 12).
#[derive(Clone, Debug)]
pub struct Field {
    links: Vec<Link>,
    params: Params,
}

impl Field {
    /// The field of these links with these parameters (k1, k2 ≥ 0, γ ≥ 1;
    /// not checked here: the Python layer's checks are the place for input
    /// from users).
    pub fn new(segments: &[MovingSegment], params: Params) -> Field {
        let rows: Vec<[[f64; 3]; 4]> = segments
            .iter()
            .map(|s| [arr(&s.a), varr(&s.va), arr(&s.b), varr(&s.vb)])
            .collect();
        Field {
            links: batch::links(&rows),
            params,
        }
    }

    /// CDF at p; +inf on a link.
    pub fn value(&self, p: &Point3<f64>) -> f64 {
        batch::field_at(&arr(p), &self.links, &self.params)
    }

    /// CDF at many points (threads and vector lanes for large batches; the
    /// same bits as one point at a time).
    pub fn values(&self, points: &[Point3<f64>]) -> Vec<f64> {
        let pts: Vec<[f64; 3]> = points.iter().map(arr).collect();
        let mut out = vec![0.0; pts.len()];
        batch::field(&pts, &self.links, &self.params, &mut out);
        out
    }

    /// CDF and its exact gradient at p (zero gradient on a link).
    pub fn gradient(&self, p: &Point3<f64>) -> (f64, Vector3<f64>) {
        let (v, g) = batch::field_gradient_at(&arr(p), &self.links, &self.params);
        (v, Vector3::from(g))
    }

    /// The danger vector of eq. (10), CDF ∇CDF/|∇CDF| (zero where undefined).
    pub fn danger_vector(&self, p: &Point3<f64>) -> Vector3<f64> {
        Vector3::from(batch::danger_vector_at(&arr(p), &self.links, &self.params))
    }

    /// The static part (k1 I1) and the kinetic part (k2 (γ I2 + I3)) of CDF
    /// at p: scaling every velocity by s gives static + s · kinetic.
    pub fn parts(&self, p: &Point3<f64>) -> (f64, f64) {
        parts::<f64>(&arr(p), &self.links, &self.params)
    }
}

fn parts<T: Seed>(p: &[f64; 3], links: &[Link], params: &Params) -> (T, T) {
    chain::field_parts::<T>(p, links, params)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chain() -> Vec<MovingSegment> {
        let pts = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(0.0, 0.0, 0.4),
            Point3::new(0.3, 0.0, 0.6),
            Point3::new(0.5, 0.1, 0.5),
        ];
        let w = Vector3::new(0.2, -0.3, 1.0);
        (0..3)
            .map(|k| MovingSegment {
                a: pts[k],
                va: w.cross(&pts[k].coords),
                b: pts[k + 1],
                vb: w.cross(&pts[k + 1].coords),
            })
            .collect()
    }

    #[test]
    fn the_api_gives_the_kernel_bits() {
        let segs = chain();
        let p = Params {
            k1: 1.0,
            k2: 0.5,
            gamma: 1.5,
            length_weighted: false,
        };
        let f = Field::new(&segs, p);
        let links: Vec<Link> = segs
            .iter()
            .map(|s| Link::new(arr(&s.a), varr(&s.va), arr(&s.b), varr(&s.vb)))
            .collect();
        let pts: Vec<Point3<f64>> = (0..40)
            .map(|i| {
                let t = i as f64 * 0.37;
                Point3::new(t.sin(), t.cos() * 0.8, 0.2 + 0.01 * i as f64)
            })
            .collect();
        let batch = f.values(&pts);
        for (q, b) in pts.iter().zip(&batch) {
            let v = batch::field_at(&arr(q), &links, &p);
            assert_eq!(f.value(q), v);
            assert_eq!(*b, v);
            let (gv, g) = f.gradient(q);
            assert_eq!(gv, v);
            let dv = f.danger_vector(q);
            assert!((dv - g * (v / g.norm())).norm() <= 1e-12 * v.abs());
            let (s, k) = f.parts(q);
            assert!((s + k - v).abs() <= 1e-14 * v.abs());
        }
        // On a link: +inf, and no direction.
        let on = Point3::new(0.0, 0.0, 0.2);
        assert_eq!(f.value(&on), f64::INFINITY);
        assert_eq!(f.danger_vector(&on), Vector3::zeros());
    }
}
