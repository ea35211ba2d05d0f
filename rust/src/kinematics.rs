//! The positions of a robot's chain points from its configuration.
//!
//! A chain (python/dangerfield/robots.py) is the path of joints from the base
//! to the tool; its points are joint origins and the tool point, each fixed in
//! one joint's body. Only joints whose origin stays fixed in the parent body
//! lie on it (revolute, continuous, spherical, universal), so forward
//! kinematics along the path is a product of constant placements and joint
//! rotations: `ᵒMⱼ = ᵒM_parent · placementⱼ · (Rⱼ(q), 0)`. The joint
//! conventions are Pinocchio's (the tests compare with its
//! `forwardKinematics`), so that the controller can take the chain from q
//! here instead of reading Pinocchio's joint placements one by one.

use crate::geometry::{add, axpy, cross, scale, sub, V3};

/// A 3 × 3 rotation, row-major.
pub type Rot = [[f64; 3]; 3];

const IDENTITY: Rot = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// A joint's motion, by Pinocchio's joint types.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Joint {
    /// Rotation by q about a unit axis (JointModelRX/RY/RZ, RevoluteUnaligned).
    Revolute { axis: V3 },
    /// Rotation about a unit axis given as (cos θ, sin θ) = (q₀, q₁) (the
    /// continuous joints: JointModelRUBX/RUBY/RUBZ, RevoluteUnboundedUnaligned).
    RevoluteUnbounded { axis: V3 },
    /// A unit quaternion (x, y, z, w) = q (JointModelSpherical).
    Spherical,
    /// Rz(q₀) Ry(q₁) Rx(q₂) (JointModelSphericalZYX).
    SphericalZyx,
    /// R(axis1, q₀) R(axis2, q₁) (JointModelUniversal).
    Universal { axis1: V3, axis2: V3 },
}

impl Joint {
    /// How many configuration entries the joint takes.
    pub fn nq(&self) -> usize {
        match self {
            Joint::Revolute { .. } => 1,
            Joint::RevoluteUnbounded { .. } | Joint::Universal { .. } => 2,
            Joint::SphericalZyx => 3,
            Joint::Spherical => 4,
        }
    }

    /// How many velocity entries the joint takes (Pinocchio's nv).
    pub fn nv(&self) -> usize {
        match self {
            Joint::Revolute { .. } | Joint::RevoluteUnbounded { .. } => 1,
            Joint::Universal { .. } => 2,
            Joint::SphericalZyx | Joint::Spherical => 3,
        }
    }

    /// The world angular velocity the joint adds for its velocity entries
    /// `v`, with `pre` the world rotation of its frame before its own motion
    /// (parent · placement) and `post` the one after it. Pinocchio's
    /// conventions: v is the angle rate for the revolute joints, the Euler
    /// angle rates (ż, ẏ, ẋ) for ZYX, (q̇₀, q̇₁) for the universal joint, and
    /// the angular velocity in the joint's own (child) frame for the
    /// spherical joint.
    fn angular_velocity(&self, q: &[f64], v: &[f64], pre: &Rot, post: &Rot) -> V3 {
        match *self {
            Joint::Revolute { axis } | Joint::RevoluteUnbounded { axis } => {
                scale(&apply(pre, &axis), v[0])
            }
            Joint::Spherical => apply(post, &[v[0], v[1], v[2]]),
            Joint::SphericalZyx => {
                let z = axis_angle(&[0.0, 0.0, 1.0], q[0].cos(), q[0].sin());
                let zy = mul(&z, &axis_angle(&[0.0, 1.0, 0.0], q[1].cos(), q[1].sin()));
                let local = axpy(
                    &axpy(&[0.0, 0.0, v[0]], v[1], &[z[0][1], z[1][1], z[2][1]]),
                    v[2],
                    &[zy[0][0], zy[1][0], zy[2][0]],
                );
                apply(pre, &local)
            }
            Joint::Universal { axis1, axis2 } => {
                let r1 = axis_angle(&axis1, q[0].cos(), q[0].sin());
                apply(pre, &axpy(&scale(&axis1, v[0]), v[1], &apply(&r1, &axis2)))
            }
        }
    }

    /// The part of the joint's angular acceleration (world frame) at q̈ = 0
    /// that its own motion subspace's change with q adds: ṡ(q, q̇) v with
    /// s the map from v to the angular velocity in the frame `pre`, zero
    /// where that map is constant (revolute, continuous, spherical).
    fn subspace_rate(&self, q: &[f64], v: &[f64], pre: &Rot) -> V3 {
        match *self {
            Joint::Revolute { .. } | Joint::RevoluteUnbounded { .. } | Joint::Spherical => [0.0; 3],
            Joint::SphericalZyx => {
                // local = v₀ e_z + v₁ Rz e_y + v₂ Rz Ry e_x; Rz turns at v₀ e_z
                // and Rz Ry at v₀ e_z + v₁ Rz e_y.
                let z = axis_angle(&[0.0, 0.0, 1.0], q[0].cos(), q[0].sin());
                let zy = mul(&z, &axis_angle(&[0.0, 1.0, 0.0], q[1].cos(), q[1].sin()));
                let z_ey = [z[0][1], z[1][1], z[2][1]];
                let zy_ex = [zy[0][0], zy[1][0], zy[2][0]];
                let spin_z = [0.0, 0.0, v[0]];
                let local = add(
                    &scale(&cross(&spin_z, &z_ey), v[1]),
                    &scale(&cross(&axpy(&spin_z, v[1], &z_ey), &zy_ex), v[2]),
                );
                apply(pre, &local)
            }
            Joint::Universal { axis1, axis2 } => {
                // local = v₀ a₁ + v₁ R₁ a₂; R₁ turns at v₀ a₁.
                let r1 = axis_angle(&axis1, q[0].cos(), q[0].sin());
                let local = scale(&cross(&scale(&axis1, v[0]), &apply(&r1, &axis2)), v[1]);
                apply(pre, &local)
            }
        }
    }

    fn rotation(&self, q: &[f64]) -> Rot {
        match *self {
            Joint::Revolute { axis } => axis_angle(&axis, q[0].cos(), q[0].sin()),
            Joint::RevoluteUnbounded { axis } => axis_angle(&axis, q[0], q[1]),
            Joint::Spherical => quaternion(q[0], q[1], q[2], q[3]),
            Joint::SphericalZyx => {
                let z = axis_angle(&[0.0, 0.0, 1.0], q[0].cos(), q[0].sin());
                let y = axis_angle(&[0.0, 1.0, 0.0], q[1].cos(), q[1].sin());
                let x = axis_angle(&[1.0, 0.0, 0.0], q[2].cos(), q[2].sin());
                mul(&mul(&z, &y), &x)
            }
            Joint::Universal { axis1, axis2 } => mul(
                &axis_angle(&axis1, q[0].cos(), q[0].sin()),
                &axis_angle(&axis2, q[1].cos(), q[1].sin()),
            ),
        }
    }
}

/// Rodrigues' rotation about a unit axis by the angle with this cosine and sine.
fn axis_angle(a: &V3, c: f64, s: f64) -> Rot {
    let t = 1.0 - c;
    let [x, y, z] = *a;
    [
        [c + t * x * x, t * x * y - s * z, t * x * z + s * y],
        [t * x * y + s * z, c + t * y * y, t * y * z - s * x],
        [t * x * z - s * y, t * y * z + s * x, c + t * z * z],
    ]
}

/// The rotation of the unit quaternion w + xi + yj + zk.
fn quaternion(x: f64, y: f64, z: f64, w: f64) -> Rot {
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - z * w),
            2.0 * (x * z + y * w),
        ],
        [
            2.0 * (x * y + z * w),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - x * w),
        ],
        [
            2.0 * (x * z - y * w),
            2.0 * (y * z + x * w),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

fn mul(a: &Rot, b: &Rot) -> Rot {
    let mut out = [[0.0; 3]; 3];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, x) in row.iter_mut().enumerate() {
            *x = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    out
}

fn apply(r: &Rot, v: &V3) -> V3 {
    [
        r[0][0] * v[0] + r[0][1] * v[1] + r[0][2] * v[2],
        r[1][0] * v[0] + r[1][1] * v[1] + r[1][2] * v[2],
        r[2][0] * v[0] + r[2][1] * v[1] + r[2][2] * v[2],
    ]
}

/// One joint of the path: its constant placement in its parent's frame, its
/// motion and where its configuration starts in q.
#[derive(Clone, Debug, PartialEq)]
pub struct PathJoint {
    pub rotation: Rot,
    pub translation: V3,
    pub joint: Joint,
    pub idx_q: usize,
    /// Where its velocity starts in q̇.
    pub idx_v: usize,
}

/// The path of joints from the base and the chain points fixed along it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Chain {
    /// The joints from the base, each the child of the one before.
    pub path: Vec<PathJoint>,
    /// Each point: the number of path joints its body sits after (0: the
    /// base) and its offset in that body's frame.
    pub points: Vec<(usize, V3)>,
}

impl Chain {
    /// Checks the description against configurations of nq and velocities
    /// of nv entries.
    pub fn check(&self, nq: usize, nv: usize) -> Result<(), String> {
        for (i, j) in self.path.iter().enumerate() {
            if j.idx_q + j.joint.nq() > nq {
                return Err(format!(
                    "path joint {i} reads q[{}..{}] beyond nq = {nq}",
                    j.idx_q,
                    j.idx_q + j.joint.nq()
                ));
            }
            if j.idx_v + j.joint.nv() > nv {
                return Err(format!(
                    "path joint {i} reads v[{}..{}] beyond nv = {nv}",
                    j.idx_v,
                    j.idx_v + j.joint.nv()
                ));
            }
        }
        if let Some((depth, _)) = self.points.iter().find(|(d, _)| *d > self.path.len()) {
            return Err(format!(
                "a chain point sits after path joint {depth}, beyond the path's {}",
                self.path.len()
            ));
        }
        Ok(())
    }

    /// The world positions of the chain points at q, into `out` (one per point).
    pub fn positions(&self, q: &[f64], out: &mut [V3]) {
        let mut r = IDENTITY;
        let mut t = [0.0; 3];
        let mut depth = 0;
        for (point, (d, local)) in out.iter_mut().zip(&self.points) {
            while depth < *d {
                let j = &self.path[depth];
                t = add(&t, &apply(&r, &j.translation));
                r = mul(&mul(&r, &j.rotation), &j.joint.rotation(&q[j.idx_q..]));
                depth += 1;
            }
            *point = add(&t, &apply(&r, local));
        }
    }

    /// The chain points at q, into `pos`; the world-frame joint Jacobian of
    /// the path's velocity entries into `columns` (one per entry of q̇,
    /// `[linear; angular]` of the twist about the world origin, as
    /// Pinocchio's `data.J` after `computeJointJacobians`; entries off the
    /// path get zeros, they move no chain point); and, returned, J̇q̇ of the
    /// last chain point (the tool point): its classical acceleration at
    /// velocity v and q̈ = 0, world frame.
    ///
    /// Along the path, with ω, α the body's angular velocity and
    /// acceleration at q̈ = 0 and o, ȯ, ö its origin's motion, a joint at
    /// d = R tⱼ from the parent's origin gives ö' = ö + α × d + ω × (ω × d),
    /// ω' = ω + wⱼ and α' = α + ω × wⱼ + ṡⱼ with wⱼ the angular velocity it
    /// adds and ṡⱼ the rate of its motion subspace along q̇ (docs/derivation.md §12).
    pub fn jacobian(&self, q: &[f64], v: &[f64], pos: &mut [V3], columns: &mut [[f64; 6]]) -> V3 {
        const ZERO: V3 = [0.0; 3];
        for c in columns.iter_mut() {
            *c = [0.0; 6];
        }
        let mut r = IDENTITY;
        let (mut t, mut acc) = (ZERO, ZERO);
        let (mut omega, mut alpha) = (ZERO, ZERO);
        let mut depth = 0;
        let mut bias = ZERO;
        for (point, (d, local)) in pos.iter_mut().zip(&self.points) {
            while depth < *d {
                let j = &self.path[depth];
                let step = apply(&r, &j.translation);
                acc = add(
                    &add(&acc, &cross(&alpha, &step)),
                    &cross(&omega, &cross(&omega, &step)),
                );
                t = add(&t, &step);
                let pre = mul(&r, &j.rotation);
                let qj = &q[j.idx_q..];
                r = mul(&pre, &j.joint.rotation(qj));
                let mut unit = [0.0; 3];
                for k in 0..j.joint.nv() {
                    unit[k] = 1.0;
                    let w = j.joint.angular_velocity(qj, &unit, &pre, &r);
                    unit[k] = 0.0;
                    let lin = cross(&t, &w);
                    columns[j.idx_v + k] = [lin[0], lin[1], lin[2], w[0], w[1], w[2]];
                }
                let vj = &v[j.idx_v..];
                let w = j.joint.angular_velocity(qj, vj, &pre, &r);
                alpha = add(
                    &add(&alpha, &cross(&omega, &w)),
                    &j.joint.subspace_rate(qj, vj, &pre),
                );
                omega = add(&omega, &w);
                depth += 1;
            }
            *point = add(&t, &apply(&r, local));
            let arm = sub(point, &t);
            bias = add(
                &add(&acc, &cross(&alpha, &arm)),
                &cross(&omega, &cross(&omega, &arm)),
            );
        }
        bias
    }

    /// The world positions of the chain points at q and their velocities at
    /// joint velocity v: a point after joints i moves at Σᵢ ωᵢ × (x − oᵢ),
    /// ωᵢ the angular velocity joint i adds and oᵢ its origin (every path
    /// joint rotates about its origin).
    pub fn motion(&self, q: &[f64], v: &[f64], pos: &mut [V3], vel: &mut [V3]) {
        let mut r = IDENTITY;
        let mut t = [0.0; 3];
        let mut depth = 0;
        let mut spins: Vec<(V3, V3)> = Vec::with_capacity(self.path.len());
        for ((point, speed), (d, local)) in pos.iter_mut().zip(vel.iter_mut()).zip(&self.points) {
            while depth < *d {
                let j = &self.path[depth];
                t = add(&t, &apply(&r, &j.translation));
                let pre = mul(&r, &j.rotation);
                let qj = &q[j.idx_q..];
                r = mul(&pre, &j.joint.rotation(qj));
                let omega = j.joint.angular_velocity(qj, &v[j.idx_v..], &pre, &r);
                spins.push((omega, t));
                depth += 1;
            }
            *point = add(&t, &apply(&r, local));
            *speed = spins[..*d]
                .iter()
                .fold([0.0; 3], |acc, (w, o)| add(&acc, &cross(w, &sub(point, o))));
        }
    }
}
