//! A robot's joint-space inertia M(q) and its bias forces b(q, q̇) + g(q).
//!
//! What Pinocchio's `crba` and `nonLinearEffects` compute, for a tree of
//! one-degree-of-freedom joints whose motion subspace is constant in the
//! joint's frame (revolute and prismatic, about or along any axis). The
//! simulation loop (rust/src/simulation.rs) needs them every step and cannot
//! call Pinocchio from Rust; the tests compare both with Pinocchio.
//!
//! Everything is written in the world frame (docs/derivation.md §14): a
//! spatial vector is (linear, angular) at the world origin, so the twists
//! of a chain add, the spatial inertias of a subtree add, and no frame
//! changes are needed between bodies. With Sᵢ the world motion subspace of
//! joint i (its twist per unit q̇ᵢ),
//!
//! - recursive Newton–Euler at q̈ = 0: Vᵢ = V_parent + Sᵢ q̇ᵢ,
//!   Aᵢ = A_parent + (Vᵢ × Sᵢ) q̇ᵢ with A₀ = (−g, 0), Fᵢ = Iᵢ Aᵢ + Vᵢ ×* Iᵢ Vᵢ;
//!   (b + g)ᵢ = Sᵢ · Σ_{j in subtree(i)} Fⱼ;
//! - composite rigid bodies: M[i, j] = Sⱼ · (I_subtree(i) Sᵢ) for j an
//!   ancestor of i (or i), zero otherwise, plus the armature on the diagonal.

use nalgebra::{Matrix3, Vector3};

/// How a joint moves its child body, in the joint's own frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Motion {
    /// Rotation by q about a unit axis.
    Revolute(Vector3<f64>),
    /// Translation by q along a unit axis.
    Prismatic(Vector3<f64>),
}

/// One joint and the body it carries.
#[derive(Clone, Debug, PartialEq)]
pub struct Body {
    /// The parent's index in [`RigidBodies::bodies`], None for the base.
    pub parent: Option<usize>,
    /// The joint frame in the parent's frame at q = 0.
    pub rotation: Matrix3<f64>,
    pub translation: Vector3<f64>,
    pub motion: Motion,
    /// Where the joint's entry sits in q (and q̇: nq = nv here).
    pub index: usize,
    pub mass: f64,
    /// The centre of mass, in the joint's frame.
    pub com: Vector3<f64>,
    /// The rotational inertia about the centre of mass, in the joint's frame.
    pub inertia: Matrix3<f64>,
    /// Added to M's diagonal entry of the joint (rotor inertia, as Pinocchio's
    /// `model.armature`).
    pub armature: f64,
}

/// A robot's bodies, parents before children (Pinocchio's joint order).
#[derive(Clone, Debug, PartialEq)]
pub struct RigidBodies {
    pub bodies: Vec<Body>,
    /// The gravity vector, world frame (m/s²).
    pub gravity: Vector3<f64>,
}

/// A spatial vector: (linear, angular) at the world origin.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Spatial {
    lin: Vector3<f64>,
    ang: Vector3<f64>,
}

impl Spatial {
    fn dot(&self, o: &Spatial) -> f64 {
        self.lin.dot(&o.lin) + self.ang.dot(&o.ang)
    }

    fn scaled(&self, s: f64) -> Spatial {
        Spatial {
            lin: self.lin * s,
            ang: self.ang * s,
        }
    }

    fn add(&self, o: &Spatial) -> Spatial {
        Spatial {
            lin: self.lin + o.lin,
            ang: self.ang + o.ang,
        }
    }

    /// The motion cross product self × m (the rate of a motion vector
    /// carried by a body with twist self).
    fn cross_motion(&self, m: &Spatial) -> Spatial {
        Spatial {
            lin: self.ang.cross(&m.lin) + self.lin.cross(&m.ang),
            ang: self.ang.cross(&m.ang),
        }
    }

    /// The force cross product self ×* f.
    fn cross_force(&self, f: &Spatial) -> Spatial {
        Spatial {
            lin: self.ang.cross(&f.lin),
            ang: self.ang.cross(&f.ang) + self.lin.cross(&f.lin),
        }
    }
}

/// A spatial inertia at the world origin: mass, first moment h = m c and
/// the rotational inertia about the origin.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Inertia {
    mass: f64,
    h: Vector3<f64>,
    rot: Matrix3<f64>,
}

impl Inertia {
    fn zero() -> Inertia {
        Inertia {
            mass: 0.0,
            h: Vector3::zeros(),
            rot: Matrix3::zeros(),
        }
    }

    /// The momentum (m v − h × ω, h × v + I ω) of a twist (v, ω).
    fn apply(&self, t: &Spatial) -> Spatial {
        Spatial {
            lin: t.lin * self.mass - self.h.cross(&t.ang),
            ang: self.h.cross(&t.lin) + self.rot * t.ang,
        }
    }

    fn add(&mut self, o: &Inertia) {
        self.mass += o.mass;
        self.h += o.h;
        self.rot += o.rot;
    }
}

/// Per-body quantities of one evaluation, kept to avoid allocating per step.
#[derive(Clone, Debug, Default)]
pub struct Workspace {
    /// Per body: its world rotation and origin, twist and acceleration.
    frames: Vec<(Matrix3<f64>, Vector3<f64>, Spatial, Spatial)>,
    subspace: Vec<Spatial>,
    inertia: Vec<Inertia>,
    force: Vec<Spatial>,
}

impl RigidBodies {
    /// Checks that parents come before children and that the joints' entries
    /// are 0..n in some order; `nv` is the length of q and q̇.
    pub fn check(&self, nv: usize) -> Result<(), String> {
        let mut seen = vec![false; nv];
        for (i, b) in self.bodies.iter().enumerate() {
            if b.parent.is_some_and(|p| p >= i) {
                return Err(format!("body {i}'s parent must come before it"));
            }
            if b.index >= nv || seen[b.index] {
                return Err(format!(
                    "body {i}'s joint index {} is out of range or repeated",
                    b.index
                ));
            }
            seen[b.index] = true;
        }
        if seen.iter().any(|s| !s) {
            return Err(format!(
                "the joints must take all {nv} velocity entries, they take {}",
                self.bodies.len()
            ));
        }
        Ok(())
    }

    /// M(q) into `mass` (n × n, row-major and symmetric) and b + g at (q, q̇)
    /// into `bias` (n,); n is the number of bodies.
    pub fn mass_and_bias(
        &self,
        q: &[f64],
        dq: &[f64],
        mass: &mut [f64],
        bias: &mut [f64],
        ws: &mut Workspace,
    ) {
        let n = self.bodies.len();
        ws.subspace.resize(n, Spatial::default());
        ws.inertia.resize(n, Inertia::zero());
        ws.force.resize(n, Spatial::default());
        ws.frames.clear();
        // Placements, world motion subspaces, twists, accelerations, forces.
        for (i, b) in self.bodies.iter().enumerate() {
            let (r0, p0, v0, a0) = match b.parent {
                Some(p) => ws.frames[p],
                None => (
                    Matrix3::identity(),
                    Vector3::zeros(),
                    Spatial::default(),
                    Spatial {
                        lin: -self.gravity,
                        ang: Vector3::zeros(),
                    },
                ),
            };
            let r_pre = r0 * b.rotation;
            let p_pre = p0 + r0 * b.translation;
            let x = q[b.index];
            let (r, p, s) = match b.motion {
                Motion::Revolute(axis) => {
                    let w = r_pre * axis;
                    let (sin, cos) = x.sin_cos();
                    (
                        r_pre * rodrigues(&axis, cos, sin),
                        p_pre,
                        Spatial {
                            lin: p_pre.cross(&w),
                            ang: w,
                        },
                    )
                }
                Motion::Prismatic(axis) => {
                    let w = r_pre * axis;
                    (
                        r_pre,
                        p_pre + w * x,
                        Spatial {
                            lin: w,
                            ang: Vector3::zeros(),
                        },
                    )
                }
            };
            let c = p + r * b.com;
            let inertia = Inertia {
                mass: b.mass,
                h: c * b.mass,
                rot: r * b.inertia * r.transpose()
                    + (Matrix3::identity() * c.norm_squared() - c * c.transpose()) * b.mass,
            };
            let rate = dq[b.index];
            let v = v0.add(&s.scaled(rate));
            let a = a0.add(&v.cross_motion(&s).scaled(rate));
            let momentum = inertia.apply(&v);
            ws.force[i] = inertia.apply(&a).add(&v.cross_force(&momentum));
            ws.subspace[i] = s;
            ws.inertia[i] = inertia;
            ws.frames.push((r, p, v, a));
        }
        // Backward: subtree forces and inertias, then the entries.
        for i in (0..n).rev() {
            let b = &self.bodies[i];
            bias[b.index] = ws.subspace[i].dot(&ws.force[i]);
            if let Some(p) = b.parent {
                let (f, inertia) = (ws.force[i], ws.inertia[i]);
                ws.force[p] = ws.force[p].add(&f);
                ws.inertia[p].add(&inertia);
            }
        }
        // Joints on different branches do not couple: their entries stay 0.
        mass.fill(0.0);
        for (i, b) in self.bodies.iter().enumerate() {
            let f = ws.inertia[i].apply(&ws.subspace[i]);
            let a = b.index;
            mass[a * n + a] = ws.subspace[i].dot(&f) + b.armature;
            let mut j = b.parent;
            while let Some(k) = j {
                let c = self.bodies[k].index;
                let m = ws.subspace[k].dot(&f);
                mass[a * n + c] = m;
                mass[c * n + a] = m;
                j = self.bodies[k].parent;
            }
        }
    }
}

/// Rodrigues' rotation about a unit axis by the angle with this cosine and sine.
fn rodrigues(a: &Vector3<f64>, c: f64, s: f64) -> Matrix3<f64> {
    let k = a.cross_matrix();
    Matrix3::identity() * c + k * s + a * a.transpose() * (1.0 - c)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A branching tree of five bodies with revolute and prismatic joints.
    fn tree() -> RigidBodies {
        let axis = |x: f64, y: f64, z: f64| Vector3::new(x, y, z).normalize();
        let rot = |a: Vector3<f64>, t: f64| rodrigues(&a.normalize(), t.cos(), t.sin());
        let body = |parent, index, motion, k: f64| Body {
            parent,
            rotation: rot(Vector3::new(0.3, -0.2, 1.0), 0.4 * k),
            translation: Vector3::new(0.1 * k, -0.05, 0.3),
            motion,
            index,
            mass: 1.0 + k,
            com: Vector3::new(0.02, 0.1 * k, -0.03),
            inertia: Matrix3::new(0.3, 0.01, 0.02, 0.01, 0.2, -0.01, 0.02, -0.01, 0.25) * k,
            armature: 0.01 * k,
        };
        RigidBodies {
            bodies: vec![
                body(None, 0, Motion::Revolute(axis(0.0, 0.0, 1.0)), 1.0),
                body(Some(0), 2, Motion::Revolute(axis(1.0, 2.0, -0.5)), 2.0),
                body(Some(1), 1, Motion::Prismatic(axis(0.0, 1.0, 1.0)), 3.0),
                body(Some(0), 4, Motion::Revolute(axis(0.0, 1.0, 0.0)), 1.5),
                body(Some(3), 3, Motion::Prismatic(axis(1.0, 0.0, 0.0)), 0.5),
            ],
            gravity: Vector3::new(0.0, 0.0, -9.81),
        }
    }

    const Q: [f64; 5] = [0.3, -0.7, 1.1, 0.2, -0.4];
    const DQ: [f64; 5] = [0.9, -0.4, 0.3, 1.2, -0.8];

    fn evaluate(m: &RigidBodies, q: &[f64], dq: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let n = m.bodies.len();
        let (mut mass, mut bias) = (vec![f64::NAN; n * n], vec![f64::NAN; n]);
        m.mass_and_bias(q, dq, &mut mass, &mut bias, &mut Workspace::default());
        (mass, bias)
    }

    /// Each body's centre-of-mass velocity and angular velocity, by finite
    /// differences of its placement along q + t q̇: an independent route
    /// to the kinetic and potential energies.
    fn energies(m: &RigidBodies, q: &[f64], dq: &[f64]) -> (f64, f64) {
        let place = |q: &[f64]| -> Vec<(Matrix3<f64>, Vector3<f64>)> {
            let mut out: Vec<(Matrix3<f64>, Vector3<f64>)> = Vec::new();
            for b in &m.bodies {
                let (r0, p0) = b
                    .parent
                    .map_or((Matrix3::identity(), Vector3::zeros()), |p| out[p]);
                let (r, p) = match b.motion {
                    Motion::Revolute(a) => (
                        r0 * b.rotation * rodrigues(&a, q[b.index].cos(), q[b.index].sin()),
                        p0 + r0 * b.translation,
                    ),
                    Motion::Prismatic(a) => (
                        r0 * b.rotation,
                        p0 + r0 * (b.translation + b.rotation * a * q[b.index]),
                    ),
                };
                out.push((r, p));
            }
            out
        };
        let h = 1e-6;
        let shifted = |t: f64| -> Vec<f64> { q.iter().zip(dq).map(|(x, v)| x + t * v).collect() };
        let (lo, mid, hi) = (place(&shifted(-h)), place(q), place(&shifted(h)));
        let (mut kinetic, mut potential) = (0.0, 0.0);
        for (i, b) in m.bodies.iter().enumerate() {
            let com = |f: &(Matrix3<f64>, Vector3<f64>)| f.1 + f.0 * b.com;
            let v = (com(&hi[i]) - com(&lo[i])) / (2.0 * h);
            let rdot = (hi[i].0 - lo[i].0) / (2.0 * h);
            let w_skew = rdot * mid[i].0.transpose();
            let w = Vector3::new(w_skew[(2, 1)], w_skew[(0, 2)], w_skew[(1, 0)]);
            let r = mid[i].0;
            kinetic +=
                0.5 * b.mass * v.norm_squared() + 0.5 * w.dot(&(r * b.inertia * r.transpose() * w));
            potential -= b.mass * m.gravity.dot(&com(&mid[i]));
        }
        (kinetic, potential)
    }

    #[test]
    fn kinetic_energy_is_half_dq_m_dq() {
        let m = tree();
        let (mass, _) = evaluate(&m, &Q, &DQ);
        let n = 5;
        let armature: f64 = m
            .bodies
            .iter()
            .map(|b| b.armature * DQ[b.index].powi(2))
            .sum();
        let mut e = 0.0;
        for i in 0..n {
            for j in 0..n {
                e += 0.5 * DQ[i] * mass[i * n + j] * DQ[j];
                assert_eq!(mass[i * n + j], mass[j * n + i]);
            }
        }
        let (kinetic, _) = energies(&m, &Q, &DQ);
        assert!(
            (e - 0.5 * armature - kinetic).abs() < 1e-8 * kinetic,
            "{e} {kinetic}"
        );
    }

    #[test]
    fn bias_at_rest_is_the_potentials_gradient() {
        let m = tree();
        let (_, g) = evaluate(&m, &Q, &[0.0; 5]);
        for i in 0..5 {
            let h = 1e-6;
            let mut e = [0.0; 5];
            e[i] = 1.0;
            let mut qp = Q;
            qp[i] += h;
            let mut qm = Q;
            qm[i] -= h;
            let (_, pp) = energies(&m, &qp, &e);
            let (_, pm) = energies(&m, &qm, &e);
            let grad = (pp - pm) / (2.0 * h);
            assert!((g[i] - grad).abs() < 1e-6, "{i}: {} {grad}", g[i]);
        }
    }

    /// Lagrange: b(q, q̇) = Ṁ q̇ − ½ ∂(q̇ᵀ M q̇)/∂q, Ṁ along q̇, by central
    /// differences of M.
    #[test]
    fn velocity_terms_follow_from_m() {
        let m = tree();
        let n = 5;
        let (_, with) = evaluate(&m, &Q, &DQ);
        let (_, rest) = evaluate(&m, &Q, &[0.0; 5]);
        let h = 1e-5;
        let at = |q: [f64; 5]| evaluate(&m, &q, &[0.0; 5]).0;
        let step = |t: f64| {
            let mut q = Q;
            for (x, v) in q.iter_mut().zip(DQ) {
                *x += t * v;
            }
            q
        };
        let (mp, mm) = (at(step(h)), at(step(-h)));
        for i in 0..n {
            let mut mdot_dq = 0.0;
            for j in 0..n {
                mdot_dq += (mp[i * n + j] - mm[i * n + j]) / (2.0 * h) * DQ[j];
            }
            let (mut qp, mut qm) = (Q, Q);
            qp[i] += h;
            qm[i] -= h;
            let (ap, am) = (at(qp), at(qm));
            let mut half = 0.0;
            for a in 0..n {
                for b in 0..n {
                    half += 0.5 * DQ[a] * (ap[a * n + b] - am[a * n + b]) / (2.0 * h) * DQ[b];
                }
            }
            let expected = mdot_dq - half;
            let got = with[i] - rest[i];
            assert!((got - expected).abs() < 1e-7, "{i}: {got} {expected}");
        }
    }

    #[test]
    fn branches_do_not_couple_and_check_catches_bad_trees() {
        let m = tree();
        let (mass, _) = evaluate(&m, &Q, &DQ);
        // Bodies 1 and 3 sit on different branches (entries 2 and 3).
        assert_eq!(mass[2 * 5 + 3], 0.0);
        assert!(m.check(5).is_ok());
        assert!(m.check(6).is_err());
        let mut bad = m.clone();
        bad.bodies[1].parent = Some(3);
        assert!(bad.check(5).unwrap_err().contains("parent"));
        bad = m.clone();
        bad.bodies[2].index = 0;
        assert!(bad.check(5).unwrap_err().contains("repeated"));
    }
}
