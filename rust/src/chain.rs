//! The danger subtask of the controller on a robot chain (eqs. 10, 17, 19).
//!
//! One call does, for N obstacles ([`Obstacle`]: points, spheres, segments,
//! capsules, each moving) and a chain of P = L + 1 points fixed in the
//! robot's bodies, everything between Pinocchio's kinematics and the task
//! law of the controller (`python/dangerfield/control.py`):
//!
//! * the linear velocity of every chain point from the world-frame joint
//!   Jacobian: `v_p = Σ_c s_pc q̇_c (J_v[:, c] + J_ω[:, c] × r_p)`, with
//!   `s_pc` = 1 if joint dof c moves point p ([`point_velocities`]);
//! * per obstacle, the distance between its surface and every link's capsule
//!   (the link's segment with its radius): contact where it is ≤ 0;
//! * the obstacle velocity the field subtracts, `v_o`: that of the obstacle's
//!   axis point nearest the robot. The kinetic terms see the robot's motion
//!   relative to the obstacle: every link end velocity minus `v_o`, a
//!   constant, so the closed form stays exact;
//! * the worst point of the obstacle, where the cumulative field of that
//!   relative motion is largest over the obstacle's surface
//!   ([`crate::obstacle::worst_point`]), and there the field split into its
//!   static part S (k1 I1) and kinetic part K (k2 (γ I2 + I3)), its gradient
//!   and the danger vector of eq. (10). In contact the danger is +inf (S =
//!   +inf, K = 0) and the danger vector zero;
//! * for speed scaling, at the worst point: the kinetic part K₁ of the
//!   robot's nominal motion with the obstacle still, and K_o of the obstacle's
//!   motion with the robot still: with the robot moving at s times its
//!   nominal velocity, the danger is at most S + K_o + s K₁ (I3 is linear in
//!   the velocity and I2 subadditive);
//! * the torque of eq. (19), `Σ_j Σ_k J(q, j, k)ᵀ k_F CDF⃗(r_j)`, with
//!   `J(q, j, k)` the Jacobian of the material point of segment k's body at
//!   its point closest to the worst point r_j. Written with world-frame
//!   wrenches about the origin:
//!   `τ_c = Σ_k s_kc (J_v[:, c]·Σ_j F_j + J_ω[:, c]·Σ_j c_jk × F_j)`.
//!
//! Plain data in, plain data out; no input makes it panic (shape mismatches
//! are errors, non-finite numbers propagate as NaN/inf).

use crate::batch;
use crate::geometry::{closest_on_segment, cross, lerp, segment_segment, sub, V3};
use crate::kernel::{link_parts, Link, Params, Seed};
use crate::obstacle::{worst_point, Obstacle, Sym3, Warm};

/// A wrong input: a message naming it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChainError(pub String);

impl std::fmt::Display for ChainError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ChainError {}

/// The world-frame joint Jacobian, one column per dof: `[v; ω]` (Pinocchio's
/// `data.J` after `computeJointJacobians`, column c as `[J[0..3, c], J[3..6, c]]`).
pub type Column = [f64; 6];

/// Linear velocities of the chain points (see the module docs).
///
/// `support` is row-major (P, nv): `support[p * nv + c]` weights dof c for
/// point p (1 if joint c moves point p, else 0).
pub fn point_velocities(
    points: &[V3],
    jacobian: &[Column],
    dq: &[f64],
    support: &[f64],
) -> Result<Vec<V3>, ChainError> {
    let nv = jacobian.len();
    if dq.len() != nv {
        return Err(ChainError(format!(
            "dq must have one entry per Jacobian column ({nv}), got {}",
            dq.len()
        )));
    }
    if support.len() != points.len().saturating_mul(nv) {
        return Err(ChainError(format!(
            "the point support must have shape ({}, {nv}), got {} entries",
            points.len(),
            support.len()
        )));
    }
    let mut out = Vec::with_capacity(points.len());
    for (p, r) in points.iter().enumerate() {
        let row = &support[p * nv..(p + 1) * nv];
        let mut tw = [0.0; 6];
        for c in 0..nv {
            let w = dq[c] * row[c];
            if w != 0.0 {
                for (t, j) in tw.iter_mut().zip(&jacobian[c]) {
                    *t += j * w;
                }
            }
        }
        let wxr = cross(&[tw[3], tw[4], tw[5]], r);
        out.push([tw[0] + wxr[0], tw[1] + wxr[1], tw[2] + wxr[2]]);
    }
    Ok(out)
}

/// The cumulative field at r split into its static part S = Σ k1 I1 and its
/// kinetic part K = Σ k2 (γ I2 + I3) (each link weighted as `p` says).
/// On a link: (+inf, 0), the danger being +inf and its split undefined.
/// With k2 = 0 the kinetic integrals are not used.
#[inline]
pub fn field_parts<T: Seed>(r: &V3, links: &[Link], p: &Params) -> (T, T) {
    let mut s = T::cst(0.0);
    let mut k = T::cst(0.0);
    for link in links {
        let Some((a, b)) = link_parts::<T>(link, r, p) else {
            return (T::cst(f64::INFINITY), T::cst(0.0));
        };
        s = s + a;
        if p.k2 != 0.0 {
            k = k + b;
        }
    }
    (s, k)
}

/// The links of a chain whose point velocities are `vel` minus `v_o`, set
/// up in vector lanes (`batch::links`: the bits of `Link::new`, and cheaper
/// for a chain's several links than one by one).
fn relative_links(chain: &[V3], vel: &[V3], v_o: &V3) -> Vec<Link> {
    let rows: Vec<[V3; 4]> = (0..chain.len() - 1)
        .map(|k| {
            [
                chain[k],
                sub(&vel[k], v_o),
                chain[k + 1],
                sub(&vel[k + 1], v_o),
            ]
        })
        .collect();
    batch::links(&rows)
}

/// The rows (r_a, v_a, r_b, v_b) of the links of the chain standing still
/// while the obstacle moves at `v_o`: every end moves at −v_o relative to it.
fn still_rows(chain: &[V3], v_o: &V3) -> Vec<[V3; 4]> {
    let v = [-v_o[0], -v_o[1], -v_o[2]];
    chain.windows(2).map(|e| [e[0], v, e[1], v]).collect()
}

/// The kinetic part K of `rows`' field at r: the field with k1 = 0, links in
/// vector lanes, no `Link` built (the bits of [`field_parts`]' K).
fn kinetic_at(r: &V3, rows: &[[V3; 4]], p: &Params) -> f64 {
    let mut out = [0.0];
    batch::field_from_rows(&[*r], rows, &Params { k1: 0.0, ..*p }, &mut out);
    out[0]
}

/// What the subtask finds at one obstacle.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Danger {
    /// The worst point: where the field is evaluated.
    pub point: V3,
    /// The obstacle velocity subtracted from the robot's (`v_o`).
    pub velocity: V3,
    /// S, K and the danger S + K at the worst point.
    pub static_part: f64,
    pub kinetic_part: f64,
    pub value: f64,
    pub gradient: V3,
    /// CDF⃗ of eq. (10) at the worst point.
    pub danger_vector: V3,
    /// Least distance between the obstacle's surface and the robot's link
    /// capsules (≤ 0: contact), and the link where it is reached.
    pub distance: f64,
    pub nearest_link: usize,
    /// K_o and K₁ (see the module docs); zero without nominal velocities.
    pub kinetic_obstacle: f64,
    pub kinetic_nominal: f64,
    /// Field evaluations spent on the worst point.
    pub evaluations: usize,
    /// The Hessian model at the worst point (a warm start for the next call).
    pub hessian: Sym3,
}

impl Danger {
    /// The warm start this result, at `obstacle`, gives the next search.
    pub fn warm(&self, obstacle: &Obstacle) -> Warm {
        Warm::on(obstacle, self.point, self.hessian)
    }
}

/// The results of [`subtask`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Subtask {
    pub dangers: Vec<Danger>,
    /// Point of segment k closest to the worst point of obstacle j, at
    /// `closest[j * L + k]`.
    pub closest: Vec<V3>,
    /// The torque of eq. (19), one entry per dof (zeros for k_F = 0).
    pub torque: Vec<f64>,
}

/// The chain the subtask acts on: its P ≥ 2 points, their velocities, the
/// radii of its L = P − 1 links, and (for speed scaling) the velocities of
/// the points in the nominal motion.
pub struct Chain<'a> {
    pub points: &'a [V3],
    pub velocities: &'a [V3],
    pub radii: &'a [f64],
    pub nominal_velocities: Option<&'a [V3]>,
}

impl Chain<'_> {
    fn check(&self) -> Result<usize, ChainError> {
        let n = self.points.len();
        if n < 2 {
            return Err(ChainError(format!(
                "the chain must have at least 2 points (one segment), got {n}"
            )));
        }
        for (what, v) in [
            ("velocities", Some(self.velocities)),
            ("nominal velocities", self.nominal_velocities),
        ] {
            if let Some(v) = v {
                if v.len() != n {
                    return Err(ChainError(format!(
                        "the chain has {n} points but {} {what}",
                        v.len()
                    )));
                }
            }
        }
        if self.radii.len() != n - 1 {
            return Err(ChainError(format!(
                "the link radii must have one entry per link ({}), got {}",
                n - 1,
                self.radii.len()
            )));
        }
        if let Some(bad) = self.radii.iter().find(|r| !(**r >= 0.0 && r.is_finite())) {
            return Err(ChainError(format!(
                "the link radii must be finite and >= 0, got {bad:?}"
            )));
        }
        Ok(n - 1)
    }
}

/// The distance between an obstacle's surface and the capsule of radius
/// `radius` around the link r0 → r1 (≤ 0: contact), with the parameters of
/// the closest points on the link and on the obstacle's axis.
#[inline]
pub fn link_gap(obstacle: &Obstacle, r0: &V3, r1: &V3, radius: f64) -> (f64, f64, f64) {
    let (s, t, d) = segment_segment(r0, r1, &obstacle.a, &obstacle.b);
    (s, t, d - obstacle.radius - radius)
}

/// The distances of [`link_gap`] of every obstacle to every link of a chain
/// of points, row-major (N, L).
pub fn link_distances(obstacles: &[Obstacle], points: &[V3], radii: &[f64]) -> Vec<f64> {
    let l = points.len().saturating_sub(1);
    let mut out = Vec::with_capacity(obstacles.len() * l);
    for o in obstacles {
        for k in 0..l {
            out.push(link_gap(o, &points[k], &points[k + 1], radii[k]).2);
        }
    }
    out
}

/// The danger at one obstacle (see the module docs); `warm` is a start for
/// the worst point's search (the last one found).
pub fn obstacle_danger(
    obstacle: &Obstacle,
    chain: &Chain,
    p: &Params,
    warm: Option<&Warm>,
) -> Danger {
    danger_at(obstacle, chain, p, warm, nominal_links(chain).as_deref())
}

/// [`obstacle_danger`] with the nominal motion's links already set up (once
/// for every obstacle: their far-field speed moments are computed once).
fn danger_at(
    obstacle: &Obstacle,
    chain: &Chain,
    p: &Params,
    warm: Option<&Warm>,
    nominal_links: Option<&[Link]>,
) -> Danger {
    let pts = chain.points;
    let l = pts.len() - 1;
    // Distances between the axis and each link: the nearest robot point of
    // each link (a start for the search) and the obstacle's nearest axis point.
    let mut starts = Vec::with_capacity(l);
    let (mut distance, mut nearest, mut t_near) = (f64::INFINITY, 0, 0.0);
    for k in 0..l {
        let (s, t, gap) = link_gap(obstacle, &pts[k], &pts[k + 1], chain.radii[k]);
        if gap < distance || k == 0 {
            (distance, nearest, t_near) = (gap, k, t);
        }
        starts.push(lerp(&pts[k], &pts[k + 1], s));
    }
    let (_, v_o) = obstacle.axis_point(t_near);
    let mut out = Danger {
        velocity: v_o,
        distance,
        nearest_link: nearest,
        ..Danger::default()
    };
    if distance <= 0.0 {
        // Contact: the worst point is the surface point nearest that link.
        let fallback = [0.0, 0.0, 1.0];
        out.point = obstacle.project(&starts[nearest], &fallback).0;
        out.static_part = f64::INFINITY;
        out.value = f64::INFINITY;
        return out;
    }
    let links = relative_links(pts, chain.velocities, &v_o);
    let mut lanes = batch::PartsLanes::new(&links, p);
    // The parts of the last evaluations (a ring): the worst point's are
    // among them but for a long search, and need no evaluation of their own.
    let mut seen = [([f64::NAN; 3], 0.0, 0.0); 8];
    let mut count = 0;
    let worst = worst_point(
        obstacle,
        warm,
        &starts,
        |r| {
            let (s, k) = field_parts::<f64>(r, &links, p);
            s + k
        },
        |r| {
            // `field_parts::<Dual3>`'s bits, links in lanes.
            let (s, k) = lanes.at(r, p);
            let d = s + k;
            seen[count % seen.len()] = (*r, s.v, k.v);
            count += 1;
            (d.v, d.g)
        },
    );
    let (s, k) = match seen.iter().find(|(r, _, _)| *r == worst.point) {
        Some(&(_, s, k)) => (s, k),
        None => {
            let (s, k) = field_parts::<f64>(&worst.point, &links, p);
            (s, k)
        }
    };
    out.point = worst.point;
    out.static_part = s;
    out.kinetic_part = k;
    out.value = worst.value;
    out.gradient = if worst.value.is_finite() {
        worst.gradient
    } else {
        [0.0; 3]
    };
    out.danger_vector = batch::danger_vector_from(worst.value, out.gradient);
    out.evaluations = worst.evaluations;
    out.hessian = worst.hessian;
    if let Some(robot) = nominal_links {
        if p.k2 != 0.0 {
            out.kinetic_nominal = field_parts::<f64>(&out.point, robot, p).1;
            out.kinetic_obstacle = kinetic_at(&out.point, &still_rows(pts, &v_o), p);
        }
    }
    out
}

/// The links of the chain's nominal motion (for K₁), if it has one.
fn nominal_links(chain: &Chain) -> Option<Vec<Link>> {
    chain
        .nominal_velocities
        .map(|v| relative_links(chain.points, v, &[0.0; 3]))
}

/// The danger subtask of the controller (see the module docs).
///
/// * `obstacles`: N obstacles; `warm`: none, or N warm starts for their
///   worst points (the last results' [`Danger::warm`]; a point with a zero
///   Hessian is a start without a model);
/// * `chain`: the robot's chain;
/// * `jacobian`: nv world-frame Jacobian columns;
/// * `segment_support`: row-major (L, nv), 1 where dof c moves segment k;
/// * `k_f` ≥ 0: the gain of the virtual force, `p`: the field parameters.
pub fn subtask(
    obstacles: &[Obstacle],
    warm: Option<&[Warm]>,
    chain: &Chain,
    jacobian: &[Column],
    segment_support: &[f64],
    k_f: f64,
    p: &Params,
) -> Result<Subtask, ChainError> {
    let n = obstacles.len();
    let nv = jacobian.len();
    let l = chain.check()?;
    if segment_support.len() != l.saturating_mul(nv) {
        return Err(ChainError(format!(
            "the segment support must have shape ({l}, {nv}), got {} entries",
            segment_support.len()
        )));
    }
    if let Some(w) = warm {
        if w.len() != n {
            return Err(ChainError(format!(
                "the warm starts must have one row per obstacle ({n}), got {}",
                w.len()
            )));
        }
    }
    if !(k_f >= 0.0 && k_f.is_finite()) {
        return Err(ChainError(format!(
            "k_F must be finite and >= 0, got {k_f:?}"
        )));
    }
    let nominal = nominal_links(chain);
    let dangers: Vec<Danger> = obstacles
        .iter()
        .enumerate()
        .map(|(j, o)| {
            let start = warm
                .map(|w| &w[j])
                .filter(|w| w.point.iter().all(|x| x.is_finite()));
            danger_at(o, chain, p, start, nominal.as_deref())
        })
        .collect();
    let pts = chain.points;
    let mut closest = Vec::with_capacity(n * l);
    for d in &dangers {
        for k in 0..l {
            let t = closest_on_segment(&d.point, &pts[k], &pts[k + 1]);
            closest.push(lerp(&pts[k], &pts[k + 1], t));
        }
    }

    // Eq. (19): world wrenches about the origin, mapped by the joint Jacobian.
    let mut torque = vec![0.0; nv];
    if k_f > 0.0 && n > 0 {
        let mut force = [0.0; 3];
        let mut moments = vec![[0.0; 3]; l];
        for (j, d) in dangers.iter().enumerate() {
            let f = [
                k_f * d.danger_vector[0],
                k_f * d.danger_vector[1],
                k_f * d.danger_vector[2],
            ];
            for i in 0..3 {
                force[i] += f[i];
            }
            for (k, m) in moments.iter_mut().enumerate() {
                let cm = cross(&closest[j * l + k], &f);
                for i in 0..3 {
                    m[i] += cm[i];
                }
            }
        }
        for (c, (col, tc)) in jacobian.iter().zip(torque.iter_mut()).enumerate() {
            let lin = col[0] * force[0] + col[1] * force[1] + col[2] * force[2];
            let mut acc = 0.0;
            for (k, m) in moments.iter().enumerate() {
                let s = segment_support[k * nv + c];
                if s != 0.0 {
                    acc += s * (lin + col[3] * m[0] + col[4] * m[1] + col[5] * m[2]);
                }
            }
            *tc = acc;
        }
    }
    Ok(Subtask {
        dangers,
        closest,
        torque,
    })
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;
    use crate::geometry::{axpy, dot, norm, scale};

    fn params() -> Params {
        Params {
            k1: 1.0,
            k2: 0.5,
            gamma: 1.5,
            length_weighted: false,
        }
    }

    /// A planar 2-link arm along x, joints about z at the origin and at (1, 0, 0).
    fn arm() -> (Vec<V3>, Vec<Column>, Vec<f64>, Vec<f64>) {
        let chain = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]];
        // World Jacobian columns [v; ω] of revolute z joints at p: v = −ω × p.
        let jac = vec![
            [0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
            [0.0, -1.0, 0.0, 0.0, 0.0, 1.0],
        ];
        let point_support = vec![0.0, 0.0, 1.0, 0.0, 1.0, 1.0];
        let segment_support = vec![1.0, 0.0, 1.0, 1.0];
        (chain, jac, point_support, segment_support)
    }

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
    }

    fn pt(r: V3, v: V3) -> Obstacle {
        Obstacle::point(r, v).unwrap()
    }

    #[test]
    fn velocities_of_a_planar_arm() {
        let (chain, jac, ps, _) = arm();
        let v = point_velocities(&chain, &jac, &[1.0, 2.0], &ps).unwrap();
        // Point 1 moves with joint 1 only: ω = 1 about z at r = (1,0,0) → (0, 1, 0).
        assert_eq!(v[0], [0.0; 3]);
        assert!(close(v[1][1], 1.0, 1e-15) && v[1][0] == 0.0);
        // Point 2: joint 1 gives (0, 2, 0), joint 2 (at x = 1) gives 2·(0, 1, 0).
        assert!(close(v[2][1], 4.0, 1e-15));
    }

    #[test]
    fn points_see_the_batch_field_and_its_parts() {
        let (chain, jac, ps, ss) = arm();
        let vel = point_velocities(&chain, &jac, &[0.3, -0.7], &ps).unwrap();
        let radii = [0.0, 0.0];
        let c = Chain {
            points: &chain,
            velocities: &vel,
            radii: &radii,
            nominal_velocities: None,
        };
        let obs: Vec<Obstacle> = [[0.5, 0.4, 0.1], [1.7, -0.3, 0.2], [-0.5, 0.0, 0.9]]
            .iter()
            .map(|r| pt(*r, [0.0; 3]))
            .collect();
        let s = subtask(&obs, None, &c, &jac, &ss, 2.0, &params()).unwrap();
        let links: Vec<Link> = (0..2)
            .map(|k| Link::new(chain[k], vel[k], chain[k + 1], vel[k + 1]))
            .collect();
        for (o, d) in obs.iter().zip(&s.dangers) {
            assert_eq!(d.point, o.a);
            let (v, g) = batch::field_gradient_at(&o.a, &links, &params());
            assert!(close(d.value, v, 1e-15), "{} {v}", d.value);
            let stat = batch::field_at(
                &o.a,
                &links,
                &Params {
                    k2: 0.0,
                    ..params()
                },
            );
            assert!(close(d.static_part, stat, 1e-15));
            for i in 0..3 {
                assert!(close(d.gradient[i], g[i], 1e-14));
                assert!(close(d.danger_vector[i], v * g[i] / norm(&g), 1e-14));
            }
            // The danger vector is the batch path's function of the value and
            // gradient, bit for bit.
            assert_eq!(
                d.danger_vector,
                batch::danger_vector_from(d.value, d.gradient)
            );
        }
    }

    #[test]
    fn an_obstacle_moving_with_a_link_sees_only_the_static_part() {
        // One link translating at v; a point obstacle moving at v too.
        let chain = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]];
        let v = [0.3, -0.2, 0.7];
        let vel = [v, v];
        let radii = [0.0];
        let c = Chain {
            points: &chain,
            velocities: &vel,
            radii: &radii,
            nominal_velocities: None,
        };
        let jac: Vec<Column> = vec![];
        let o = pt([0.4, 0.5, 0.1], v);
        let d = &subtask(&[o], None, &c, &jac, &[], 1.0, &params())
            .unwrap()
            .dangers[0];
        assert_eq!(d.velocity, v);
        assert_eq!(d.kinetic_part, 0.0);
        assert!(d.static_part > 0.0 && d.value == d.static_part);
        // Standing still, the same point sees the link's motion.
        let still = pt(o.a, [0.0; 3]);
        let d2 = &subtask(&[still], None, &c, &jac, &[], 1.0, &params())
            .unwrap()
            .dangers[0];
        assert_eq!(d2.static_part, d.static_part);
        assert!(d2.kinetic_part > 0.0);
    }

    #[test]
    fn approaching_is_more_dangerous_than_retreating() {
        let chain = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]];
        let vel = [[0.0; 3]; 2];
        let radii = [0.05];
        let c = Chain {
            points: &chain,
            velocities: &vel,
            radii: &radii,
            nominal_velocities: None,
        };
        let jac: Vec<Column> = vec![];
        let r = [0.5, 0.6, 0.0];
        for speed in [0.1, 1.0, 3.0] {
            let towards = pt(r, [0.0, -speed, 0.0]);
            let away = pt(r, [0.0, speed, 0.0]);
            let s = subtask(&[towards, away], None, &c, &jac, &[], 0.0, &params()).unwrap();
            let (a, b) = (&s.dangers[0], &s.dangers[1]);
            assert_eq!(a.static_part, b.static_part);
            assert!(a.value > b.value, "{speed}: {} <= {}", a.value, b.value);
            assert!(a.kinetic_part > 0.0);
        }
    }

    /// Points spread evenly over the unit sphere (a Fibonacci lattice).
    fn sphere_points(n: usize) -> Vec<V3> {
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        (0..n)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
                let r = (1.0 - z * z).sqrt();
                let phi = golden * i as f64;
                [r * phi.cos(), r * phi.sin(), z]
            })
            .collect()
    }

    #[test]
    fn the_worst_point_of_a_sphere_beats_a_dense_sampling() {
        let (chain, jac, ps, ss) = arm();
        let vel = point_velocities(&chain, &jac, &[0.8, -1.3], &ps).unwrap();
        let radii = [0.02, 0.02];
        let c = Chain {
            points: &chain,
            velocities: &vel,
            radii: &radii,
            nominal_velocities: None,
        };
        let p = params();
        for (centre, radius, v) in [
            ([0.6, 0.5, 0.1], 0.2, [0.0; 3]),
            ([1.4, -0.4, 0.3], 0.15, [0.3, 0.4, 0.0]),
            ([2.3, 0.2, 0.0], 0.25, [-0.5, 0.0, 0.2]),
            ([0.9, 0.0, 0.6], 0.4, [0.0, 0.0, -1.0]),
        ] {
            let o = Obstacle::sphere(centre, v, radius).unwrap();
            let d = &subtask(&[o], None, &c, &jac, &ss, 1.0, &p).unwrap().dangers[0];
            assert!(d.distance > 0.0);
            assert!((norm(&sub(&d.point, &centre)) - radius).abs() < 1e-14);
            let links = relative_links(&chain, &vel, &d.velocity);
            let mut sampled = f64::NEG_INFINITY;
            for u in sphere_points(10_000) {
                sampled = sampled.max(batch::field_at(&axpy(&centre, radius, &u), &links, &p));
            }
            assert!(
                d.value >= sampled * (1.0 - 1e-12),
                "{} < {sampled}",
                d.value
            );
            // The gradient is normal to the sphere there.
            let n = scale(&sub(&d.point, &centre), 1.0 / radius);
            let gt = axpy(&d.gradient, -dot(&d.gradient, &n), &n);
            assert!(norm(&gt) <= 1e-8 * norm(&d.gradient), "{gt:?}");
        }
    }

    #[test]
    fn kinetic_parts_in_lanes_have_the_bits_of_field_parts() {
        // A 6-link chain (links in lanes, some near, some in the far field)
        // moving, and the obstacle velocity subtracted or alone.
        let chain: Vec<V3> = (0..7)
            .map(|i| {
                let t = i as f64;
                [0.3 * t, 0.1 * (t * 1.3).sin(), 0.05 * t * t]
            })
            .collect();
        let vel: Vec<V3> = (0..7)
            .map(|i| {
                let t = i as f64;
                [0.2 * t.cos(), -0.4 + 0.1 * t, 0.3 * (2.0 * t).sin()]
            })
            .collect();
        let p = params();
        let moving = |v_o: &V3| -> Vec<[V3; 4]> {
            (0..6)
                .map(|k| {
                    [
                        chain[k],
                        sub(&vel[k], v_o),
                        chain[k + 1],
                        sub(&vel[k + 1], v_o),
                    ]
                })
                .collect()
        };
        for v_o in [[0.0; 3], [0.5, -0.2, 0.1]] {
            for rows in [moving(&v_o), still_rows(&chain, &v_o)] {
                let links = batch::links(&rows);
                for r in [
                    [0.4, 0.5, 0.1],
                    [0.9, -0.3, 0.6],
                    [12.0, 5.0, -3.0],
                    [1.5, 0.1, 0.5],
                ] {
                    let k = field_parts::<f64>(&r, &links, &p).1;
                    assert_eq!(kinetic_at(&r, &rows, &p).to_bits(), k.to_bits(), "{r:?}");
                }
            }
        }
    }

    #[test]
    fn contact_is_infinite_danger() {
        let (chain, jac, ps, ss) = arm();
        let vel = point_velocities(&chain, &jac, &[0.1, 0.2], &ps).unwrap();
        let radii = [0.1, 0.1];
        let c = Chain {
            points: &chain,
            velocities: &vel,
            radii: &radii,
            nominal_velocities: None,
        };
        // A sphere 0.25 from the second link: touching with its radius 0.15.
        let o = Obstacle::sphere([1.5, 0.25, 0.0], [0.0; 3], 0.15).unwrap();
        let s = subtask(&[o], None, &c, &jac, &ss, 1.0, &params()).unwrap();
        let d = &s.dangers[0];
        assert_eq!(d.value, f64::INFINITY);
        assert_eq!(d.nearest_link, 1);
        assert!(d.distance <= 0.0 && d.distance > -1e-15);
        assert_eq!(d.danger_vector, [0.0; 3]);
        assert!(s.torque.iter().all(|t| t.is_finite()));
        assert!((norm(&sub(&d.point, &o.a)) - 0.15).abs() < 1e-15);
    }

    #[test]
    fn speed_parts_bound_the_scaled_danger() {
        // Robot moving at s times its nominal velocity, obstacle moving:
        // danger ≤ S + K_o + s K₁, with equality for a still obstacle.
        let (chain, jac, ps, ss) = arm();
        let nominal = point_velocities(&chain, &jac, &[0.9, -0.4], &ps).unwrap();
        let radii = [0.0, 0.0];
        let p = params();
        for v_o in [[0.0; 3], [0.2, -0.5, 0.1]] {
            let o = Obstacle::sphere([1.2, 0.6, 0.1], v_o, 0.1).unwrap();
            for s in [0.0, 0.3, 1.0] {
                let vel: Vec<V3> = nominal.iter().map(|v| scale(v, s)).collect();
                let c = Chain {
                    points: &chain,
                    velocities: &vel,
                    radii: &radii,
                    nominal_velocities: Some(&nominal),
                };
                let d = &subtask(&[o], None, &c, &jac, &ss, 1.0, &p).unwrap().dangers[0];
                let bound = d.static_part + d.kinetic_obstacle + s * d.kinetic_nominal;
                assert!(d.value <= bound * (1.0 + 1e-14), "{} > {bound}", d.value);
                if v_o == [0.0; 3] {
                    assert_eq!(d.kinetic_obstacle, 0.0);
                    assert!(close(d.value, bound, 1e-14), "{} {bound}", d.value);
                }
            }
        }
    }

    #[test]
    fn torque_is_the_sum_of_point_jacobians() {
        // τ = Σ_j Σ_k J(c_jk)ᵀ F_j with J(c) column c = s_kc (v_c + ω_c × c).
        let (chain, jac, ps, ss) = arm();
        let vel = point_velocities(&chain, &jac, &[0.1, 0.2], &ps).unwrap();
        let radii = [0.0, 0.0];
        let c = Chain {
            points: &chain,
            velocities: &vel,
            radii: &radii,
            nominal_velocities: None,
        };
        let obs = [
            pt([0.5, 0.4, 0.1], [0.0; 3]),
            Obstacle::sphere([1.7, -0.3, 0.2], [0.1, 0.0, 0.0], 0.05).unwrap(),
        ];
        let kf = 0.7;
        let s = subtask(&obs, None, &c, &jac, &ss, kf, &params()).unwrap();
        let mut expected = [0.0; 2];
        for j in 0..2 {
            let f = s.dangers[j].danger_vector.map(|x| kf * x);
            for k in 0..2 {
                let cp = s.closest[j * 2 + k];
                let t = closest_on_segment(&s.dangers[j].point, &chain[k], &chain[k + 1]);
                assert_eq!(cp, lerp(&chain[k], &chain[k + 1], t));
                for (col, e) in expected.iter_mut().enumerate() {
                    let jc = &jac[col];
                    let w = cross(&[jc[3], jc[4], jc[5]], &cp);
                    let v = [jc[0] + w[0], jc[1] + w[1], jc[2] + w[2]];
                    *e += ss[k * 2 + col] * dot(&v, &f);
                }
            }
        }
        for c in 0..2 {
            assert!(
                close(s.torque[c], expected[c], 1e-14),
                "{:?} {expected:?}",
                s.torque
            );
        }
        let zero = subtask(&obs, None, &c, &jac, &ss, 0.0, &params()).unwrap();
        assert_eq!(zero.torque, vec![0.0, 0.0]);
        assert_eq!(zero.dangers, s.dangers);
    }

    #[test]
    fn no_obstacles() {
        let (chain, jac, ps, ss) = arm();
        let vel = point_velocities(&chain, &jac, &[0.1, 0.2], &ps).unwrap();
        let radii = [0.0, 0.0];
        let c = Chain {
            points: &chain,
            velocities: &vel,
            radii: &radii,
            nominal_velocities: None,
        };
        let s = subtask(&[], None, &c, &jac, &ss, 1.0, &params()).unwrap();
        assert!(s.closest.is_empty() && s.dangers.is_empty());
        assert_eq!(s.torque, vec![0.0, 0.0]);
    }

    #[test]
    fn wrong_inputs_are_errors() {
        let (chain, jac, ps, ss) = arm();
        let vel = point_velocities(&chain, &jac, &[0.0, 0.0], &ps).unwrap();
        let p = params();
        let obs = [pt([0.5, 1.0, 0.0], [0.0; 3])];
        assert!(point_velocities(&chain, &jac, &[0.0], &ps).is_err());
        assert!(point_velocities(&chain, &jac, &[0.0, 0.0], &ps[..4]).is_err());
        let chain_of = |points: &'static [V3], velocities: &'static [V3], radii: &'static [f64]| {
            subtask(
                &obs,
                None,
                &Chain {
                    points,
                    velocities,
                    radii,
                    nominal_velocities: None,
                },
                &jac,
                &ss,
                1.0,
                &p,
            )
            .unwrap_err()
        };
        const P: [V3; 3] = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]];
        const Z: [V3; 3] = [[0.0; 3]; 3];
        assert!(chain_of(&P[..1], &Z[..1], &[])
            .0
            .contains("at least 2 points"));
        assert!(chain_of(&P, &Z[..2], &[0.0, 0.0])
            .0
            .contains("3 points but 2 velocities"));
        assert!(chain_of(&P, &Z, &[0.0]).0.contains("link radii"));
        assert!(chain_of(&P, &Z, &[0.0, -1.0]).0.contains("link radii"));
        let radii = [0.0, 0.0];
        let good = Chain {
            points: &chain,
            velocities: &vel,
            radii: &radii,
            nominal_velocities: None,
        };
        assert!(subtask(&obs, None, &good, &jac, &ss[..3], 1.0, &p).is_err());
        assert!(subtask(&obs, Some(&[]), &good, &jac, &ss, 1.0, &p).is_err());
        assert!(subtask(&obs, None, &good, &jac, &ss, -1.0, &p).is_err());
        assert!(subtask(&obs, None, &good, &jac, &ss, f64::NAN, &p).is_err());
        let e = subtask(&obs, None, &good, &jac, &ss, f64::INFINITY, &p).unwrap_err();
        assert!(e.to_string().contains("k_F"));
    }

    #[test]
    fn degenerate_inputs_do_not_panic() {
        // Zero-length segments, coincident points, huge values, no dofs.
        let p = params();
        let chain = [[0.0; 3], [0.0; 3], [1.0, 0.0, 0.0]];
        let vel = [[0.0; 3]; 3];
        let radii = [0.0, 0.0];
        let c = Chain {
            points: &chain,
            velocities: &vel,
            radii: &radii,
            nominal_velocities: Some(&vel),
        };
        let jac: Vec<Column> = vec![];
        for r in [[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [1e300, -1e300, 1e-300]] {
            for radius in [0.0, 1e-300, 1e300] {
                let o = Obstacle::sphere(r, [0.0; 3], radius).unwrap();
                let s = subtask(&[o], None, &c, &jac, &[], 1.0, &p).unwrap();
                assert_eq!(s.closest.len(), 2);
                // (NaN-freedom at 1e±300 is the kernel's; here: no panic.)
                if r[0].abs() < 1e3 && radius < 1e3 {
                    assert!(!s.dangers[0].value.is_nan(), "{r:?} {radius}");
                }
                assert!(s.torque.is_empty());
            }
        }
        let bad = [[f64::NAN; 3], [1.0, f64::INFINITY, 0.0]];
        let jac = vec![[f64::NAN; 6]];
        let v = point_velocities(&bad, &jac, &[f64::INFINITY], &[1.0, 1.0]).unwrap();
        let c = Chain {
            points: &bad,
            velocities: &v,
            radii: &[0.1],
            nominal_velocities: None,
        };
        let o = Obstacle::sphere([0.0; 3], [0.0; 3], 0.1).unwrap();
        let s = subtask(&[o], None, &c, &jac, &[1.0], 1.0, &p).unwrap();
        assert_eq!(s.torque.len(), 1);
    }
}
