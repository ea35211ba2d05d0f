//! Obstacles and the danger at an obstacle.
//!
//! One type for every obstacle: an axis from `a` to `b` with the velocities
//! `va`, `vb` of its ends (linear in between) and a radius. Its shape follows
//! from the numbers: a point (`a == b`, radius 0), a sphere (`a == b`,
//! radius > 0), a segment (`a != b`, radius 0) or a capsule (`a != b`,
//! radius > 0). A human arm is three capsules.
//!
//! The danger at an obstacle is the largest value of the cumulative field
//! over it. With the robot outside the obstacle that maximum lies on its
//! surface (the obstacle's boundary; for a point or segment, the obstacle
//! itself), and [`worst_point`] finds it by projected gradient ascent on the
//! surface with the field's exact gradient, from several starts
//! (docs/derivation.md, "The worst point of an obstacle").

use crate::geometry::{add, axpy, closest_on_segment, cross, dot, lerp, norm, scale, sub, V3};

/// A wrong obstacle: a message naming what is wrong.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ObstacleError(pub String);

impl std::fmt::Display for ObstacleError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ObstacleError {}

/// What an obstacle is, read off its numbers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shape {
    Point,
    Sphere,
    Segment,
    Capsule,
}

/// A point, sphere, segment or capsule with the velocities of its axis ends.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Obstacle {
    pub a: V3,
    pub va: V3,
    pub b: V3,
    pub vb: V3,
    pub radius: f64,
}

impl Obstacle {
    /// An obstacle from its axis ends, their velocities and its radius.
    ///
    /// Errors: a non-finite number, a negative radius, or a point or sphere
    /// (`a == b`) given two different velocities.
    pub fn new(a: V3, va: V3, b: V3, vb: V3, radius: f64) -> Result<Obstacle, ObstacleError> {
        let finite = |v: &V3| v.iter().all(|x| x.is_finite());
        for (name, v) in [("a", &a), ("va", &va), ("b", &b), ("vb", &vb)] {
            if !finite(v) {
                return Err(ObstacleError(format!(
                    "the obstacle's {name} must be finite, got {v:?}"
                )));
            }
        }
        if !(radius >= 0.0 && radius.is_finite()) {
            return Err(ObstacleError(format!(
                "the obstacle's radius must be finite and >= 0, got {radius:?}"
            )));
        }
        if a == b && va != vb {
            return Err(ObstacleError(format!(
                "a point or sphere obstacle (a == b) has one velocity, got va = {va:?}, vb = {vb:?}"
            )));
        }
        Ok(Obstacle {
            a,
            va,
            b,
            vb,
            radius,
        })
    }

    /// A point moving with velocity v.
    pub fn point(r: V3, v: V3) -> Result<Obstacle, ObstacleError> {
        Obstacle::new(r, v, r, v, 0.0)
    }

    /// A sphere of the given radius whose centre moves with velocity v.
    pub fn sphere(c: V3, v: V3, radius: f64) -> Result<Obstacle, ObstacleError> {
        Obstacle::new(c, v, c, v, radius)
    }

    pub fn shape(&self) -> Shape {
        match (self.a == self.b, self.radius > 0.0) {
            (true, false) => Shape::Point,
            (true, true) => Shape::Sphere,
            (false, false) => Shape::Segment,
            (false, true) => Shape::Capsule,
        }
    }

    /// The axis point at parameter t ∈ [0, 1] and its velocity.
    #[inline]
    pub fn axis_point(&self, t: f64) -> (V3, V3) {
        (lerp(&self.a, &self.b, t), lerp(&self.va, &self.vb, t))
    }

    /// The point of the obstacle's surface nearest to p, and the outward
    /// normal there (None for a point or a segment, which have no inside).
    /// A p on the axis of a sphere or capsule goes out along `fallback`
    /// (any unit vector normal to the axis will do).
    #[inline]
    pub fn project(&self, p: &V3, fallback: &V3) -> (V3, Option<V3>) {
        let t = closest_on_segment(p, &self.a, &self.b);
        let q = lerp(&self.a, &self.b, t);
        if self.radius == 0.0 {
            return (q, None);
        }
        let d = sub(p, &q);
        let dn = norm(&d);
        let n = if dn > 0.0 {
            scale(&d, 1.0 / dn)
        } else {
            *fallback
        };
        (axpy(&q, self.radius, &n), Some(n))
    }

    /// The obstacle's size along its surface: the length over which a step
    /// of the ascent may go at most.
    fn extent(&self) -> f64 {
        self.radius.max(norm(&sub(&self.b, &self.a)))
    }
}

/// Ascents run from at most this many of the starting points: the warm
/// start (the last worst point) and the surface points nearest each link,
/// where the local maxima a robot's chain makes on a body of human size lie.
pub const ASCENTS: usize = 3;
/// A further start is climbed from only if its field is at least this share
/// of the best top found: near a link the field changes by far less than
/// that between the nearest surface point and the local maximum it leads to,
/// so a start below it leads to a lower top.
pub const CLIMB_RATIO: f64 = 0.8;
/// Ascent stops when the field's gradient along the surface is this small
/// against the whole gradient: the field is then within ~(1e-9)² of its
/// local maximum relative to its value, far below double precision.
pub const TANGENT_TOL: f64 = 1e-9;
/// The step of the differences of the gradient that give the Hessian along
/// the surface, relative to the field's length scale: their truncation error
/// (~1e-6) and rounding error (~1e-16/1e-6) are both far below what Newton's
/// method needs to converge in a few steps.
const HESSIAN_STEP: f64 = 1e-6;
/// And after at most this many accepted steps.
pub const MAX_STEPS: usize = 200;
/// Step halvings per step before the point counts as converged: a Newton
/// step that 2⁻³⁰ of itself does not improve was below rounding already.
const MAX_HALVINGS: usize = 30;
/// A Newton step whose predicted gain is below this share of the field is
/// below what comparing two values can resolve: it is taken unchecked, at
/// most [`MAX_BLIND_STEPS`] times (a value that drops by more than rounding
/// stops it).
const GAIN_TOL: f64 = 1e-13;
const MAX_BLIND_STEPS: usize = 3;

/// The result of [`worst_point`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Worst {
    pub point: V3,
    pub value: f64,
    pub gradient: V3,
    /// The field's Hessian as the ascent last modelled it (ambient, 3 × 3;
    /// exact along the surface's tangents at the point): a warm start for
    /// the next search.
    pub hessian: Sym3,
    /// Field evaluations spent.
    pub evaluations: usize,
}

/// A symmetric 3 × 3 matrix.
pub type Sym3 = [[f64; 3]; 3];

/// A warm start for [`worst_point`]: the last worst point and the Hessian
/// model there (all zeros: none), and, if known, where the point sat on its
/// obstacle: the axis parameter t of its foot and its offset from the axis
/// point there.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Warm {
    pub point: V3,
    pub hessian: Sym3,
    pub anchor: Option<(f64, V3)>,
}

impl Warm {
    /// A warm start at `point` of obstacle `o`, anchored to it.
    pub fn on(o: &Obstacle, point: V3, hessian: Sym3) -> Warm {
        let t = closest_on_segment(&point, &o.a, &o.b);
        Warm {
            point,
            hessian,
            anchor: Some((t, sub(&point, &o.axis_point(t).0))),
        }
    }

    /// Where the next search on `o` starts: at the anchor's place on `o`,
    /// wherever `o` has moved since (the worst point moves with a person's
    /// limb far more than across it), else at the last point.
    pub fn start(&self, o: &Obstacle) -> V3 {
        match self.anchor {
            Some((t, offset)) => add(&o.axis_point(t).0, &offset),
            None => self.point,
        }
    }
}

fn mat_vec(m: &Sym3, v: &V3) -> V3 {
    [dot(&m[0], v), dot(&m[1], v), dot(&m[2], v)]
}

/// The point of the obstacle's surface where the field is largest:
/// Newton ascents on the surface (see `ascend`) from the best of the starts
/// (each first projected onto the surface). `value` gives the field,
/// `field` its value and gradient. A point obstacle is its own worst point.
///
/// The starts are the warm start, if any, then `starts`. A start on the slope
/// of the warm start (closer to it than the field's length scale there) is
/// not evaluated: it leads back to it. The others are ranked by their field;
/// the best is climbed from, and the next ones only while their field is at
/// least [`CLIMB_RATIO`] of the best top found and they are not on the slope
/// of a top already found, at most [`ASCENTS`] in all. A start where the
/// field is +inf (on a link) is returned at once.
pub fn worst_point(
    obstacle: &Obstacle,
    warm: Option<&Warm>,
    starts: &[V3],
    mut value: impl FnMut(&V3) -> f64,
    mut field: impl FnMut(&V3) -> (f64, V3),
) -> Worst {
    let fallback = axis_normal(obstacle);
    if obstacle.shape() == Shape::Point {
        let (value, gradient) = field(&obstacle.a);
        return Worst {
            point: obstacle.a,
            value,
            gradient,
            hessian: [[0.0; 3]; 3],
            evaluations: 1,
        };
    }
    let mut evaluations = 0;
    let mut best: Option<Worst> = None;
    // The tops found, each with the length over which the field there
    // changes by its own size (v/|∇v|): a start closer to a top than that
    // lies on its slope and leads back to it.
    let mut tops = Tops::default();
    let mut climb = |p: V3, n: Option<V3>, h: Option<&Sym3>, evaluations: &mut usize| {
        let (v, g) = field(&p);
        *evaluations += 1;
        if v == f64::INFINITY {
            return Worst {
                point: p,
                value: v,
                gradient: [0.0; 3],
                hessian: [[0.0; 3]; 3],
                evaluations: 0,
            };
        }
        let (top, used) = ascend(obstacle, &fallback, p, n, v, g, h, &mut field);
        *evaluations += used;
        top
    };
    if let Some(w) = warm {
        let (p, n) = obstacle.project(&w.start(obstacle), &fallback);
        let known = w.hessian != [[0.0; 3]; 3];
        let top = climb(p, n, known.then_some(&w.hessian), &mut evaluations);
        if top.value == f64::INFINITY {
            return Worst { evaluations, ..top };
        }
        tops.push(top.point, top.value / norm(&top.gradient));
        best = Some(top);
    }
    let mut evaluated: Vec<(V3, Option<V3>, f64)> = Vec::with_capacity(starts.len());
    for s in starts {
        let (p, n) = obstacle.project(s, &fallback);
        if tops.near(&p) {
            continue;
        }
        evaluations += 1;
        evaluated.push((p, n, value(&p)));
    }
    // Highest first; ties keep the earlier start (the sort is stable).
    evaluated.sort_by(|a, b| b.2.total_cmp(&a.2));
    for &(p, n, v) in evaluated.iter() {
        // (a NaN start climbs nowhere: below any top)
        let low = |b: Worst| v < CLIMB_RATIO * b.value || v.is_nan();
        if tops.len == ASCENTS || best.is_some_and(low) {
            break;
        }
        if tops.near(&p) {
            continue;
        }
        let top = climb(p, n, None, &mut evaluations);
        if top.value == f64::INFINITY {
            return Worst { evaluations, ..top };
        }
        tops.push(top.point, top.value / norm(&top.gradient));
        if best.is_none_or(|b| top.value > b.value) {
            best = Some(top);
        }
    }
    let mut best = best.expect("a warm start or starts are needed");
    best.evaluations = evaluations;
    best
}

/// The tops an ascent found (at most [`ASCENTS`]), each with the length over
/// which the field there changes by its own size: a start closer than that
/// lies on its slope.
#[derive(Default)]
struct Tops {
    at: [(V3, f64); ASCENTS],
    len: usize,
}

impl Tops {
    fn push(&mut self, p: V3, slope: f64) {
        if self.len < ASCENTS {
            self.at[self.len] = (p, slope);
            self.len += 1;
        }
    }

    fn near(&self, p: &V3) -> bool {
        self.at[..self.len]
            .iter()
            .any(|(t, slope)| norm(&sub(t, p)) < *slope)
    }
}

/// The surface at one of its points: two tangent directions (one for a
/// segment) and its curvature in their basis, (κ11, κ12, κ22), with the
/// outward normal n (zero for a segment).
struct Frame {
    n: V3,
    t: [V3; 2],
    dims: usize,
    curv: [f64; 3],
}

impl Obstacle {
    fn frame(&self, p: &V3, n: Option<V3>) -> Frame {
        let e = sub(&self.b, &self.a);
        let ee = dot(&e, &e);
        let Some(n) = n else {
            let t1 = if ee > 0.0 {
                scale(&e, 1.0 / ee.sqrt())
            } else {
                [0.0; 3]
            };
            return Frame {
                n: [0.0; 3],
                t: [t1, [0.0; 3]],
                dims: 1,
                curv: [0.0; 3],
            };
        };
        let k = 1.0 / self.radius;
        let t = if ee > 0.0 {
            dot(&sub(p, &self.a), &e) / ee
        } else {
            0.0
        };
        if ee > 0.0 && t > 0.0 && t < 1.0 {
            // On the cylinder: straight along the axis, curved around it.
            let ax = scale(&e, 1.0 / ee.sqrt());
            let t1 = axpy(&ax, -dot(&ax, &n), &n);
            let t1 = scale(&t1, 1.0 / norm(&t1));
            return Frame {
                n,
                t: [t1, cross(&n, &t1)],
                dims: 2,
                curv: [0.0, 0.0, k],
            };
        }
        // On a sphere or a cap.
        let m = axis_normal(&Obstacle {
            a: [0.0; 3],
            va: [0.0; 3],
            b: n,
            vb: [0.0; 3],
            radius: 0.0,
        });
        Frame {
            n,
            t: [m, cross(&n, &m)],
            dims: 2,
            curv: [k, 0.0, k],
        }
    }
}

/// One ascent from a surface point p (normal n, field v, gradient g):
/// Newton steps on the surface with the Riemannian Hessian
/// `tᵢ·∇²f tⱼ − (∇f·n) κᵢⱼ`. The field's Hessian ∇²f comes from the warm
/// start's model `hessian` if given, else from differences of the exact
/// gradient along the tangents, and is corrected after every step by the
/// symmetric rank-one update from the change of the gradient; where the
/// model is not negative definite on the surface the differences are taken
/// afresh, and where even they are not, a gradient step. Every step is kept
/// monotone by halving; the ascent stops when the tangential gradient is
/// below [`TANGENT_TOL`] of the gradient, or when the step's predicted gain
/// is below rounding.
#[allow(clippy::too_many_arguments)]
fn ascend(
    obstacle: &Obstacle,
    fallback: &V3,
    mut p: V3,
    mut n: Option<V3>,
    mut v: f64,
    mut g: V3,
    hessian: Option<&Sym3>,
    field: &mut impl FnMut(&V3) -> (f64, V3),
) -> (Worst, usize) {
    let mut used = 0;
    let mut blind = 0;
    let mut h: Option<Sym3> = hessian.copied();
    for _ in 0..MAX_STEPS {
        if !v.is_finite() {
            break;
        }
        let fr = obstacle.frame(&p, n);
        let gt = [dot(&fr.t[0], &g), dot(&fr.t[1], &g)];
        let gtn = (gt[0] * gt[0] + gt[1] * gt[1]).sqrt();
        let gn = norm(&g);
        if gtn <= TANGENT_TOL * gn || gtn.is_nan() {
            break;
        }
        // The length over which the field changes by its own size, within
        // the obstacle: the scale of the steps and of the differences.
        let len = obstacle.extent().min(v / gn);
        let gnrm = dot(&g, &fr.n);
        let riemann = |hm: &Sym3| {
            let h11 = dot(&fr.t[0], &mat_vec(hm, &fr.t[0])) - gnrm * fr.curv[0];
            if fr.dims == 2 {
                let h12 = dot(&fr.t[0], &mat_vec(hm, &fr.t[1])) - gnrm * fr.curv[1];
                let h22 = dot(&fr.t[1], &mat_vec(hm, &fr.t[1])) - gnrm * fr.curv[2];
                (h11, h12, h22)
            } else {
                (h11, 0.0, -1.0)
            }
        };
        let definite = |(a, b, c): (f64, f64, f64)| a < 0.0 && a * c - b * b > 0.0;
        let mut hr = h.as_ref().map(riemann);
        if !hr.is_some_and(definite) {
            // Differences of the exact gradient along the tangents.
            let eps = HESSIAN_STEP * len;
            let mut hd = [[0.0; 3]; 2];
            for (hdi, t) in hd.iter_mut().zip(&fr.t).take(fr.dims) {
                let (_, gi) = field(&axpy(&p, eps, t));
                used += 1;
                *hdi = scale(&sub(&gi, &g), 1.0 / eps);
            }
            // The model: exact on the tangent plane, H tᵢ = hdᵢ, symmetrised.
            let mut m = [[0.0; 3]; 3];
            for i in 0..fr.dims {
                for j in 0..fr.dims {
                    let hij = 0.5 * (dot(&fr.t[i], &hd[j]) + dot(&fr.t[j], &hd[i]));
                    for (r, mr) in m.iter_mut().enumerate() {
                        for (c, x) in mr.iter_mut().enumerate() {
                            *x += hij * fr.t[i][r] * fr.t[j][c];
                        }
                    }
                }
            }
            h = Some(m);
            hr = h.as_ref().map(riemann);
        }
        let (h11, h12, h22) = hr.expect("set above");
        let det = h11 * h22 - h12 * h12;
        let newton = definite((h11, h12, h22));
        let mut d = if newton {
            // δ = −H⁻¹ g_t
            [
                -(h22 * gt[0] - h12 * gt[1]) / det,
                -(h11 * gt[1] - h12 * gt[0]) / det,
            ]
        } else {
            [gt[0] * (0.25 * len / gtn), gt[1] * (0.25 * len / gtn)]
        };
        let dn = (d[0] * d[0] + d[1] * d[1]).sqrt();
        if dn > 0.5 * len {
            d = [d[0] * (0.5 * len / dn), d[1] * (0.5 * len / dn)];
        }
        // The gain the quadratic model predicts. Where it is below what a
        // comparison of values can resolve, Newton's step is taken as it is
        // (its quadratic convergence no longer needs the check), a few times.
        let gain = gt[0] * d[0]
            + gt[1] * d[1]
            + 0.5 * (h11 * d[0] * d[0] + 2.0 * h12 * d[0] * d[1] + h22 * d[1] * d[1]);
        if newton && gain <= GAIN_TOL * v.abs() {
            if blind == MAX_BLIND_STEPS {
                break;
            }
            blind += 1;
            let step = axpy(&scale(&fr.t[0], d[0]), d[1], &fr.t[1]);
            let (q, nq) = obstacle.project(&axpy(&p, 1.0, &step), fallback);
            let (vq, gq) = field(&q);
            used += 1;
            if !(vq.is_finite() && vq >= v * (1.0 - 4.0 * f64::EPSILON)) {
                break;
            }
            (p, n, v, g) = (q, nq, vq, gq);
            continue;
        }
        let mut accepted = None;
        for _ in 0..MAX_HALVINGS {
            let step = axpy(&scale(&fr.t[0], d[0]), d[1], &fr.t[1]);
            let (q, nq) = obstacle.project(&axpy(&p, 1.0, &step), fallback);
            if q == p {
                break;
            }
            let (vq, gq) = field(&q);
            used += 1;
            if vq >= v {
                accepted = Some((q, nq, vq, gq));
                break;
            }
            d = [0.5 * d[0], 0.5 * d[1]];
        }
        let Some((q, nq, vq, gq)) = accepted else {
            break; // no step within rounding raises the field: a maximum
        };
        // Symmetric rank-one correction of the model from the step s and the
        // change y of the gradient: H s = y afterwards.
        if let Some(m) = h.as_mut() {
            let s_vec = sub(&q, &p);
            let y = sub(&gq, &g);
            let r = sub(&y, &mat_vec(m, &s_vec));
            let rs = dot(&r, &s_vec);
            if rs.abs() > 1e-8 * norm(&r) * norm(&s_vec) {
                for (i, mi) in m.iter_mut().enumerate() {
                    for (j, x) in mi.iter_mut().enumerate() {
                        *x += r[i] * r[j] / rs;
                    }
                }
            }
        }
        (p, n, v, g) = (q, nq, vq, gq);
    }
    (
        Worst {
            point: p,
            value: v,
            gradient: g,
            hessian: h.unwrap_or([[0.0; 3]; 3]),
            evaluations: used,
        },
        used,
    )
}

/// A unit vector normal to the obstacle's axis (any, for a sphere).
fn axis_normal(o: &Obstacle) -> V3 {
    let e = sub(&o.b, &o.a);
    // The coordinate axis least aligned with e, made normal to it.
    let k = (0..3)
        .min_by(|&i, &j| e[i].abs().total_cmp(&e[j].abs()))
        .unwrap_or(0);
    let mut x = [0.0; 3];
    x[k] = 1.0;
    let ee = dot(&e, &e);
    let m = if ee > 0.0 {
        axpy(&x, -dot(&x, &e) / ee, &e)
    } else {
        x
    };
    scale(&m, 1.0 / norm(&m))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_follow_from_the_numbers() {
        let z = [0.0; 3];
        let x = [1.0, 0.0, 0.0];
        assert_eq!(Obstacle::point(z, x).unwrap().shape(), Shape::Point);
        assert_eq!(Obstacle::sphere(z, x, 0.1).unwrap().shape(), Shape::Sphere);
        assert_eq!(
            Obstacle::new(z, z, x, z, 0.0).unwrap().shape(),
            Shape::Segment
        );
        assert_eq!(
            Obstacle::new(z, z, x, x, 0.2).unwrap().shape(),
            Shape::Capsule
        );
    }

    #[test]
    fn bad_obstacles_are_errors() {
        let z = [0.0; 3];
        let x = [1.0, 0.0, 0.0];
        let e = Obstacle::new(z, z, x, z, -1.0).unwrap_err();
        assert!(e.0.contains("radius"), "{e}");
        let e = Obstacle::new([f64::NAN, 0.0, 0.0], z, x, z, 1.0).unwrap_err();
        assert!(e.0.contains("obstacle's a"), "{e}");
        let e = Obstacle::new(z, z, z, x, 1.0).unwrap_err();
        assert!(e.0.contains("one velocity"), "{e}");
        assert!(Obstacle::new(z, z, x, z, f64::INFINITY).is_err());
    }

    #[test]
    fn a_warm_start_moves_with_its_obstacle() {
        let o = Obstacle::new([0.0; 3], [0.0; 3], [1.0, 0.0, 0.0], [0.0; 3], 0.25).unwrap();
        let p = [0.3, 0.0, 0.25]; // on the cylinder, above t = 0.3
        let w = Warm::on(&o, p, [[0.0; 3]; 3]);
        assert_eq!(w.anchor, Some((0.3, [0.0, 0.0, 0.25])));
        // Translated: the same point of the body. Turned about a: the same
        // offset from the axis point at t = 0.3, wherever that has gone.
        let moved = Obstacle::new([0.5; 3], [0.0; 3], [1.5, 0.5, 0.5], [0.0; 3], 0.25).unwrap();
        assert_eq!(w.start(&moved), [0.8, 0.5, 0.75]);
        let turned = Obstacle::new([0.0; 3], [0.0; 3], [0.0, 2.0, 0.0], [0.0; 3], 0.25).unwrap();
        assert_eq!(w.start(&turned), [0.0, 0.6, 0.25]);
        // Without an anchor (a start given from outside) it stays put.
        let plain = Warm {
            point: p,
            ..Warm::default()
        };
        assert_eq!(plain.start(&moved), p);
    }

    #[test]
    fn projection_lands_on_the_surface() {
        let o = Obstacle::new([0.0; 3], [0.0; 3], [1.0, 0.0, 0.0], [0.0; 3], 0.25).unwrap();
        let f = axis_normal(&o);
        for p in [
            [0.5, 2.0, 0.0],
            [-1.0, 0.3, 0.4],
            [3.0, -1.0, 1.0],
            [0.5, 0.0, 0.0],
        ] {
            let (q, n) = o.project(&p, &f);
            let t = closest_on_segment(&q, &o.a, &o.b);
            let d = norm(&sub(&q, &lerp(&o.a, &o.b, t)));
            assert!((d - 0.25).abs() < 1e-15, "{p:?} -> {q:?}");
            assert!((norm(&n.unwrap()) - 1.0).abs() < 1e-15);
        }
    }

    #[test]
    fn ascent_finds_the_nearest_point_to_a_source() {
        // f = 1/|r − s| has its maximum over a sphere at the point nearest s.
        let src = [2.0, 1.0, -0.5];
        let f = |r: &V3| {
            let d = sub(r, &src);
            let rho = norm(&d);
            (1.0 / rho, scale(&d, -1.0 / (rho * rho * rho)))
        };
        let o = Obstacle::sphere([0.0; 3], [0.0; 3], 0.5).unwrap();
        let w = worst_point(
            &o,
            None,
            &[[0.0, -1.0, 0.0], [0.0, 0.0, 1.0]],
            |r| f(r).0,
            f,
        );
        let expect = scale(&src, 0.5 / norm(&src));
        assert!(norm(&sub(&w.point, &expect)) < 1e-8, "{w:?}");
        assert!((w.value - 1.0 / (norm(&src) - 0.5)).abs() < 1e-14 * w.value);
        // A capsule: the nearest point of its surface to the source.
        let o = Obstacle::new([-1.0, 0.0, 0.0], [0.0; 3], [1.0, 0.0, 0.0], [0.0; 3], 0.3).unwrap();
        let w = worst_point(&o, None, &[[0.0, 0.0, 1.0]], |r| f(r).0, f);
        let axis = [1.0, 0.0, 0.0];
        let dir = sub(&src, &axis);
        let expect = axpy(&axis, 0.3 / norm(&dir), &dir);
        assert!(norm(&sub(&w.point, &expect)) < 1e-8, "{w:?} {expect:?}");
    }
}
