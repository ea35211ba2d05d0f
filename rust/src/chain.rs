//! The danger subtask of the controller on a robot chain (eqs. 10, 17, 19).
//!
//! One call does, for N obstacle points (or sphere centres) and a chain of
//! P = L + 1 points fixed in the robot's bodies, everything between
//! Pinocchio's kinematics and the task law of the controller
//! (`python/dangerfield/control.py`):
//!
//! * the linear velocity of every chain point from the world-frame joint
//!   Jacobian: `v_p = Σ_c s_pc q̇_c (J_v[:, c] + J_ω[:, c] × r_p)`, with
//!   `s_pc` = 1 if joint dof c moves point p;
//! * the point of every segment closest to every obstacle (clamped
//!   projection), its distance, and the segment nearest each obstacle;
//! * with radii, each sphere's point nearest the robot (the centre moved by
//!   min(radius, distance) towards the nearest segment point) and the
//!   distance of the sphere's surface to the robot (≤ 0: it reaches the robot);
//! * the cumulative field and its gradient at those points
//!   ([`crate::batch::field_gradient`], the same sums as the Python API), set
//!   to (+inf, 0) where a sphere reaches the robot;
//! * the danger vector of eq. (10), `CDF ∇CDF / |∇CDF|` (zero where the
//!   direction is undefined);
//! * the torque of eq. (19), `Σ_j Σ_k J(q, j, k)ᵀ k_F CDF⃗(r_j)`, with
//!   `J(q, j, k)` the Jacobian of the material point of segment k's body at
//!   its point closest to obstacle j. Written with world-frame wrenches about
//!   the origin: `τ_c = Σ_k s_kc (J_v[:, c]·Σ_j F_j + J_ω[:, c]·Σ_j c_jk × F_j)`.
//!
//! Plain data in, plain data out; no input makes it panic (shape mismatches
//! are errors, non-finite numbers propagate as NaN/inf).

use crate::batch;
use crate::kernel::{Link, Params};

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

/// The results of [`subtask`], per obstacle j (N) and segment k (L).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Subtask {
    /// Point of segment k closest to obstacle j, at `closest[j * L + k]`.
    pub closest: Vec<[f64; 3]>,
    /// Where the field is evaluated: the obstacle point, or the sphere's point
    /// nearest the robot.
    pub field_points: Vec<[f64; 3]>,
    /// Distance of the obstacle point (without radii) or of the sphere's
    /// surface (with radii; ≤ 0 if it reaches the robot) to the robot.
    pub distances: Vec<f64>,
    /// CDF at the field points (+inf on the robot).
    pub values: Vec<f64>,
    /// CDF⃗ of eq. (10) at the field points.
    pub danger_vectors: Vec<[f64; 3]>,
    /// The torque of eq. (19), one entry per dof (zeros for k_F = 0).
    pub torque: Vec<f64>,
}

#[inline]
fn sub(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline]
fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline]
fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Linear velocities of the chain points (see the module docs).
///
/// `support` is row-major (P, nv): `support[p * nv + c]` weights dof c for
/// point p (1 if joint c moves point p, else 0).
pub fn point_velocities(
    points: &[[f64; 3]],
    jacobian: &[Column],
    dq: &[f64],
    support: &[f64],
) -> Result<Vec<[f64; 3]>, ChainError> {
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

/// The danger subtask of the controller (see the module docs).
///
/// * `obstacles`: N points (sphere centres if `radii` is given, N radii ≥ 0);
/// * `chain`, `chain_velocities`: the P ≥ 2 chain points and their linear
///   velocities (segment k runs from point k to point k + 1);
/// * `jacobian`: nv world-frame Jacobian columns;
/// * `segment_support`: row-major (L, nv), 1 where dof c moves segment k;
/// * `k_f` ≥ 0: the gain of the virtual force, `p`: the field parameters.
#[allow(clippy::too_many_arguments)]
pub fn subtask(
    obstacles: &[[f64; 3]],
    radii: Option<&[f64]>,
    chain: &[[f64; 3]],
    chain_velocities: &[[f64; 3]],
    jacobian: &[Column],
    segment_support: &[f64],
    k_f: f64,
    p: &Params,
) -> Result<Subtask, ChainError> {
    let n = obstacles.len();
    let nv = jacobian.len();
    if chain.len() < 2 {
        return Err(ChainError(format!(
            "the chain must have at least 2 points (one segment), got {}",
            chain.len()
        )));
    }
    let l = chain.len() - 1;
    if chain_velocities.len() != chain.len() {
        return Err(ChainError(format!(
            "the chain has {} points but {} velocities",
            chain.len(),
            chain_velocities.len()
        )));
    }
    if segment_support.len() != l.saturating_mul(nv) {
        return Err(ChainError(format!(
            "the segment support must have shape ({l}, {nv}), got {} entries",
            segment_support.len()
        )));
    }
    if let Some(r) = radii {
        if r.len() != n {
            return Err(ChainError(format!(
                "radii must have one entry per obstacle ({n}), got {}",
                r.len()
            )));
        }
        if let Some(bad) = r.iter().find(|x| x.is_nan() || **x < 0.0) {
            return Err(ChainError(format!("radii must be >= 0, got {bad}")));
        }
    }
    if !(k_f >= 0.0 && k_f.is_finite()) {
        return Err(ChainError(format!(
            "k_F must be finite and >= 0, got {k_f}"
        )));
    }

    // Closest points, nearest segment, sphere points.
    let mut closest = Vec::with_capacity(n * l);
    let mut field_points = Vec::with_capacity(n);
    let mut distances = Vec::with_capacity(n);
    for (j, r) in obstacles.iter().enumerate() {
        let mut best = f64::INFINITY;
        let mut best_diff = [0.0; 3];
        let mut found = false;
        for k in 0..l {
            let a = &chain[k];
            let e = sub(&chain[k + 1], a);
            // NaN (a zero-length segment) clamps to 0: f64::max ignores NaN, clamp would not.
            #[allow(clippy::manual_clamp)]
            let t = (dot(&sub(r, a), &e) / dot(&e, &e)).max(0.0).min(1.0);
            let c = [a[0] + t * e[0], a[1] + t * e[1], a[2] + t * e[2]];
            let d = sub(r, &c);
            let d2 = dot(&d, &d);
            // The first minimum, as numpy's argmin; a NaN distance wins.
            if !found || d2 < best || (d2.is_nan() && !best.is_nan()) {
                best = d2;
                best_diff = d;
                found = true;
            }
            closest.push(c);
        }
        let dmin = best.sqrt();
        match radii {
            None => {
                field_points.push(*r);
                distances.push(dmin);
            }
            Some(rad) => {
                let step = rad[j].min(dmin);
                let scale = if dmin > 0.0 { step / dmin } else { 0.0 };
                field_points.push([
                    r[0] - scale * best_diff[0],
                    r[1] - scale * best_diff[1],
                    r[2] - scale * best_diff[2],
                ]);
                distances.push(dmin - step);
            }
        }
    }

    // The field at those points.
    let links: Vec<Link> = (0..l)
        .map(|k| {
            Link::new(
                chain[k],
                chain_velocities[k],
                chain[k + 1],
                chain_velocities[k + 1],
            )
        })
        .collect();
    let mut fg = vec![(0.0, [0.0; 3]); n];
    batch::field_gradient(&field_points, &links, p, &mut fg);
    let mut values = Vec::with_capacity(n);
    let mut danger_vectors = Vec::with_capacity(n);
    for (j, (v, g)) in fg.into_iter().enumerate() {
        let (v, g) = if radii.is_some() && distances[j] <= 0.0 {
            (f64::INFINITY, [0.0; 3]) // the sphere reaches the robot
        } else {
            (v, g)
        };
        let gn = dot(&g, &g).sqrt();
        let dv = if gn > 0.0 && v.is_finite() {
            let s = v / gn;
            [g[0] * s, g[1] * s, g[2] * s]
        } else {
            [0.0; 3]
        };
        values.push(v);
        danger_vectors.push(dv);
    }

    // Eq. (19): world wrenches about the origin, mapped by the joint Jacobian.
    let mut torque = vec![0.0; nv];
    if k_f > 0.0 && n > 0 {
        let mut force = [0.0; 3];
        let mut moments = vec![[0.0; 3]; l];
        for (j, dv) in danger_vectors.iter().enumerate() {
            let f = [k_f * dv[0], k_f * dv[1], k_f * dv[2]];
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
        closest,
        field_points,
        distances,
        values,
        danger_vectors,
        torque,
    })
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;

    fn params() -> Params {
        Params {
            k1: 1.0,
            k2: 0.5,
            gamma: 1.5,
            length_weighted: false,
        }
    }

    /// A planar 2-link arm along x, joints about z at the origin and at (1, 0, 0).
    fn arm() -> (Vec<[f64; 3]>, Vec<Column>, Vec<f64>, Vec<f64>) {
        let chain = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]];
        // World Jacobian columns [v; ω] of revolute z joints at p: v = p × ω... = −ω × p.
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
    fn closest_points_and_sphere_points() {
        let (chain, jac, ps, ss) = arm();
        let vel = point_velocities(&chain, &jac, &[0.0, 0.0], &ps).unwrap();
        let obs = [[0.5, 1.0, 0.0], [3.0, 0.0, 0.0]];
        let s = subtask(&obs, None, &chain, &vel, &jac, &ss, 1.0, &params()).unwrap();
        assert_eq!(s.closest.len(), 4);
        assert_eq!(s.closest[0], [0.5, 0.0, 0.0]);
        assert_eq!(s.closest[1], [1.0, 0.0, 0.0]);
        assert_eq!(s.closest[3], [2.0, 0.0, 0.0]);
        assert_eq!(s.distances, vec![1.0, 1.0]);
        assert_eq!(s.field_points, obs.to_vec());
        let radii = [0.25, 2.0];
        let s = subtask(&obs, Some(&radii), &chain, &vel, &jac, &ss, 1.0, &params()).unwrap();
        assert_eq!(s.field_points[0], [0.5, 0.75, 0.0]);
        assert_eq!(s.distances[0], 0.75);
        // The second sphere reaches the robot: its point is on it, the danger infinite.
        assert_eq!(s.field_points[1], [2.0, 0.0, 0.0]);
        assert_eq!(s.distances[1], 0.0);
        assert_eq!(s.values[1], f64::INFINITY);
        assert_eq!(s.danger_vectors[1], [0.0; 3]);
        assert!(s.torque.iter().all(|t| t.is_finite()));
    }

    #[test]
    fn field_matches_the_batch_kernel() {
        let (chain, jac, ps, ss) = arm();
        let vel = point_velocities(&chain, &jac, &[0.3, -0.7], &ps).unwrap();
        let obs = [[0.5, 0.4, 0.1], [1.7, -0.3, 0.2], [-0.5, 0.0, 0.9]];
        let s = subtask(&obs, None, &chain, &vel, &jac, &ss, 2.0, &params()).unwrap();
        let links: Vec<Link> = (0..2)
            .map(|k| Link::new(chain[k], vel[k], chain[k + 1], vel[k + 1]))
            .collect();
        for (j, r) in obs.iter().enumerate() {
            let (v, g) = batch::field_gradient_at(r, &links, &params());
            assert_eq!(s.values[j], v);
            let n = dot(&g, &g).sqrt();
            for i in 0..3 {
                assert!(close(s.danger_vectors[j][i], v * g[i] / n, 1e-15));
            }
        }
    }

    #[test]
    fn torque_is_the_sum_of_point_jacobians() {
        // τ = Σ_j Σ_k J(c_jk)ᵀ F_j with J(c) column c = s_kc (v_c + ω_c × c).
        let (chain, jac, ps, ss) = arm();
        let vel = point_velocities(&chain, &jac, &[0.1, 0.2], &ps).unwrap();
        let obs = [[0.5, 0.4, 0.1], [1.7, -0.3, 0.2]];
        let kf = 0.7;
        let s = subtask(&obs, None, &chain, &vel, &jac, &ss, kf, &params()).unwrap();
        let mut expected = [0.0; 2];
        for j in 0..2 {
            let f = s.danger_vectors[j].map(|x| kf * x);
            for k in 0..2 {
                let c = s.closest[j * 2 + k];
                for (col, e) in expected.iter_mut().enumerate() {
                    let jc = &jac[col];
                    let w = cross(&[jc[3], jc[4], jc[5]], &c);
                    let v = [jc[0] + w[0], jc[1] + w[1], jc[2] + w[2]];
                    *e += ss[k * 2 + col] * dot(&v, &f);
                }
            }
        }
        for c in 0..2 {
            assert!(
                close(s.torque[c], expected[c], 1e-14),
                "{:?} {:?}",
                s.torque,
                expected
            );
        }
        let zero = subtask(&obs, None, &chain, &vel, &jac, &ss, 0.0, &params()).unwrap();
        assert_eq!(zero.torque, vec![0.0, 0.0]);
        assert_eq!(zero.values, s.values);
    }

    #[test]
    fn no_obstacles() {
        let (chain, jac, ps, ss) = arm();
        let vel = point_velocities(&chain, &jac, &[0.1, 0.2], &ps).unwrap();
        let s = subtask(&[], None, &chain, &vel, &jac, &ss, 1.0, &params()).unwrap();
        assert!(s.closest.is_empty() && s.values.is_empty());
        assert_eq!(s.torque, vec![0.0, 0.0]);
    }

    #[test]
    fn wrong_inputs_are_errors() {
        let (chain, jac, ps, ss) = arm();
        let vel = point_velocities(&chain, &jac, &[0.0, 0.0], &ps).unwrap();
        let p = params();
        let obs = [[0.5, 1.0, 0.0]];
        assert!(point_velocities(&chain, &jac, &[0.0], &ps).is_err());
        assert!(point_velocities(&chain, &jac, &[0.0, 0.0], &ps[..4]).is_err());
        assert!(subtask(&obs, None, &chain[..1], &vel[..1], &jac, &[], 1.0, &p).is_err());
        assert!(subtask(&obs, None, &chain, &vel[..2], &jac, &ss, 1.0, &p).is_err());
        assert!(subtask(&obs, None, &chain, &vel, &jac, &ss[..3], 1.0, &p).is_err());
        assert!(subtask(&obs, Some(&[]), &chain, &vel, &jac, &ss, 1.0, &p).is_err());
        assert!(subtask(&obs, Some(&[-1.0]), &chain, &vel, &jac, &ss, 1.0, &p).is_err());
        assert!(subtask(&obs, Some(&[f64::NAN]), &chain, &vel, &jac, &ss, 1.0, &p).is_err());
        assert!(subtask(&obs, None, &chain, &vel, &jac, &ss, -1.0, &p).is_err());
        assert!(subtask(&obs, None, &chain, &vel, &jac, &ss, f64::NAN, &p).is_err());
        let e = subtask(&obs, None, &chain, &vel, &jac, &ss, f64::INFINITY, &p).unwrap_err();
        assert!(e.to_string().contains("k_F"));
    }

    #[test]
    fn degenerate_inputs_do_not_panic() {
        // Zero-length segments, coincident points, NaN and inf inputs, no dofs.
        let p = params();
        let chain = [[0.0; 3], [0.0; 3], [1.0, 0.0, 0.0]];
        let vel = [[0.0; 3]; 3];
        let jac: Vec<Column> = vec![];
        for obs in [
            [0.0, 0.0, 0.0],
            [0.5, 0.0, 0.0],
            [f64::NAN, 0.0, 0.0],
            [f64::INFINITY, 1.0, 0.0],
            [1e300, -1e300, 1e-300],
        ] {
            for radii in [
                None,
                Some(&[0.0][..]),
                Some(&[f64::INFINITY][..]),
                Some(&[1e300][..]),
            ] {
                let s = subtask(&[obs], radii, &chain, &vel, &jac, &[], 1.0, &p).unwrap();
                assert_eq!(s.closest.len(), 2);
                assert_eq!(s.values.len(), 1);
                assert!(s.torque.is_empty());
            }
        }
        let bad = [[f64::NAN; 3], [1.0, f64::INFINITY, 0.0]];
        let jac = vec![[f64::NAN; 6]];
        let v = point_velocities(&bad, &jac, &[f64::INFINITY], &[1.0, 1.0]).unwrap();
        let s = subtask(&[[0.0; 3]], Some(&[0.1]), &bad, &v, &jac, &[1.0], 1.0, &p).unwrap();
        assert_eq!(s.torque.len(), 1);
    }
}
