//! The danger-field controller's arithmetic after the rigid-body dynamics
//! (eqs. 13–19 of Lacevic & Rocco, with the additions documented in
//! python/dangerfield/control.py): the chain from q, the danger subtask
//! ([`crate::chain`]), the switch and its filter, speed scaling and the
//! trajectory's clock, the task-space model (14)–(16) and the law (18).
//!
//! What it needs of the robot's dynamics at (q, q̇) comes from Pinocchio
//! (through the Python layer, or from any other source for a Rust control
//! loop): the joint-space inertia M and the nonlinear effects b + g. The
//! world-frame joint Jacobian and the tool point's bias acceleration J̇q̇ it
//! takes along the chain itself ([`kinematics::Chain::jacobian`]), unless
//! given. M⁻¹ is never formed: M is factored once (Cholesky) and solved
//! against Jᵀ.
//!
//! A [`Controller`] owns its settings, the robot's chain description, its
//! state (the filter, the speed scale, the clock, the worst points of the last
//! call) and the workspace of a step, sized once for the robot: a step
//! allocates only its outputs and the subtask's per-obstacle results.

use nalgebra::{Matrix3, Vector3};

use crate::chain::{self, Column, Subtask};
use crate::geometry::{cross, V3};
use crate::kernel::Params;
use crate::kinematics;
use crate::obstacle::{Obstacle, Warm};

/// A wrong input or a state the law cannot handle: a message naming it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ControlError(pub String);

impl std::fmt::Display for ControlError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ControlError {}

fn err<T>(msg: String) -> Result<T, ControlError> {
    Err(ControlError(msg))
}

/// The switch m of eq. (17).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Switch {
    /// The paper's: 1 while every danger is at most its threshold, else 0.
    Step,
    /// m = min_j smoothstep((Δ_j − CDF_j)/(w Δ_j)): 1 up to (1 − w)Δ, 0 from Δ.
    Ramp { width: f64 },
}

/// Speed scaling of a trajectory (see python/dangerfield/control.py).
#[derive(Clone, Debug, PartialEq)]
pub struct SpeedScaling {
    /// Δ_s: one for all obstacles, or one each.
    pub threshold: Vec<f64>,
    /// Largest |ṡ|, 1/s.
    pub rate: f64,
    /// Time constant with which s follows s*, s.
    pub lag: f64,
}

/// The controller's settings.
#[derive(Clone, Debug)]
pub struct Settings {
    pub field: Params,
    /// Gain of the virtual force F = k_F CDF⃗ (eq. 19).
    pub k_f: f64,
    /// Δ_j: one for all obstacles (+inf never suspends), or one each.
    pub thresholds: Vec<f64>,
    pub switch: Switch,
    /// Time constant of the low-pass filter on m, s.
    pub m_filter: Option<f64>,
    /// Task stiffness and damping, per task axis.
    pub kp: [f64; 3],
    pub kd: [f64; 3],
    /// ζ of D = ζ M and κ of the posture stiffness κ M (q ⊖ q_rest).
    pub damping: f64,
    pub posture_gain: f64,
    pub speed: Option<SpeedScaling>,
}

/// The robot as the controller sees it.
#[derive(Clone, Debug, PartialEq)]
pub struct Robot {
    pub chain: kinematics::Chain,
    /// (P, nv) and (L, nv), row-major: 1 where dof c moves point p / link k.
    pub point_support: Vec<f64>,
    pub segment_support: Vec<f64>,
    pub link_radii: Vec<f64>,
    pub nq: usize,
    pub nv: usize,
}

/// The task's target at this step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Target {
    /// Hold a point: this one for this call, else the controller's (the tool
    /// point at the first call unless set).
    Fixed(Option<V3>),
    /// A trajectory sampled at the controller's clock τ: x(τ), x'(τ), x''(τ).
    Path { x: V3, dx: V3, ddx: V3 },
}

/// What the dynamics give at (q, q̇).
pub struct Dynamics<'a> {
    pub q: &'a [f64],
    pub dq: &'a [f64],
    /// M, (nv, nv), symmetric (either storage order).
    pub mass: &'a [f64],
    /// b + g, (nv,).
    pub nle: &'a [f64],
    /// The world-frame joint Jacobian, column-major (6, nv) (Pinocchio's
    /// data.J), and J̇q̇ of the tool point (world-aligned, at q̈ = 0); None:
    /// the step computes both along the chain ([`kinematics::Chain::jacobian`]).
    pub joint_jacobian: Option<&'a [f64]>,
    pub tool_bias: Option<V3>,
    /// q ⊖ q_rest, (nv,), where a posture gain is set.
    pub posture_error: Option<&'a [f64]>,
}

/// The controller's state between steps.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct State {
    pub m: Option<f64>,
    pub s: f64,
    pub clock: f64,
    pub x_desired: Option<V3>,
    pub warm: Vec<Warm>,
}

/// What a step computes.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Step {
    pub tau: Vec<f64>,
    pub tau_subtask: Vec<f64>,
    pub tau_task: Vec<f64>,
    /// q̈ = M⁻¹(T − b − g): the joint acceleration the torque gives the
    /// model at (q, q̇), from the step's own factor of M (what Pinocchio's
    /// `aba` computes at q, q̇, T, to rounding).
    pub acceleration: Vec<f64>,
    pub m: f64,
    pub m_raw: f64,
    pub s: f64,
    pub s_target: f64,
    /// The clock τ after the step.
    pub clock: f64,
    pub x: V3,
    pub x_desired: V3,
    pub subtask: Subtask,
}

/// The entries of [`Step::state_row`] and of each row of [`Step::table_rows`].
pub const STATE_COLUMNS: usize = 11;
pub const TABLE_COLUMNS: usize = 17;

impl Step {
    /// [m, m_raw, s, s*, clock, x (3), x_desired (3)]: the step's scalars in
    /// the layout python/dangerfield/control.py names (`STATE`).
    pub fn state_row(&self) -> [f64; STATE_COLUMNS] {
        let (x, xd) = (self.x, self.x_desired);
        [
            self.m,
            self.m_raw,
            self.s,
            self.s_target,
            self.clock,
            x[0],
            x[1],
            x[2],
            xd[0],
            xd[1],
            xd[2],
        ]
    }

    /// Per obstacle, appended to `out`: [worst point (3), velocity
    /// subtracted (3), danger vector (3), static, kinetic, danger, distance,
    /// nearest link, K_o, K₁, field evaluations of the worst point's search]
    /// (python/dangerfield/control.py's `TABLE`).
    pub fn table_rows(&self, out: &mut Vec<f64>) {
        for d in &self.subtask.dangers {
            out.extend_from_slice(&d.point);
            out.extend_from_slice(&d.velocity);
            out.extend_from_slice(&d.danger_vector);
            out.extend_from_slice(&[
                d.static_part,
                d.kinetic_part,
                d.value,
                d.distance,
                d.nearest_link as f64,
                d.kinetic_obstacle,
                d.kinetic_nominal,
                d.evaluations as f64,
            ]);
        }
    }
}

/// The danger-field controller (see the module docs).
pub struct Controller {
    pub settings: Settings,
    pub robot: Robot,
    pub state: State,
    x_desired_init: Option<V3>,
    // workspace
    points: Vec<V3>,
    columns: Vec<Column>,
    chol: Vec<f64>,
    mijt: Vec<[f64; 3]>,
}

fn smoothstep(u: f64) -> f64 {
    if u <= 0.0 || u.is_nan() {
        0.0
    } else if u >= 1.0 {
        1.0
    } else {
        u * u * (3.0 - 2.0 * u)
    }
}

/// The per-obstacle value of a setting given once or per obstacle.
fn each(values: &[f64], j: usize) -> f64 {
    if values.len() == 1 {
        values[0]
    } else {
        values[j]
    }
}

impl Controller {
    pub fn new(
        settings: Settings,
        robot: Robot,
        x_desired: Option<V3>,
    ) -> Result<Controller, ControlError> {
        let (nv, nq) = (robot.nv, robot.nq);
        let p = robot.chain.points.len();
        if nv < 3 {
            return err(format!(
                "the task is the tool point's 3-D position, which needs at least 3 joints; nv = {nv}"
            ));
        }
        if p < 2 {
            return err(format!("the chain must have at least 2 points, got {p}"));
        }
        robot.chain.check(nq, nv).map_err(ControlError)?;
        if robot.point_support.len() != p * nv || robot.segment_support.len() != (p - 1) * nv {
            return err(format!(
                "the supports must have shapes ({p}, {nv}) and ({}, {nv})",
                p - 1
            ));
        }
        if robot.link_radii.len() != p - 1 {
            return err(format!("link_radii must have {} entries", p - 1));
        }
        if settings.thresholds.is_empty() {
            return err("thresholds must not be empty".into());
        }
        Ok(Controller {
            state: State {
                s: 1.0,
                x_desired,
                ..State::default()
            },
            x_desired_init: x_desired,
            points: vec![[0.0; 3]; p],
            columns: vec![[0.0; 6]; nv],
            chol: vec![0.0; nv * nv],
            mijt: vec![[0.0; 3]; nv],
            settings,
            robot,
        })
    }

    /// Forget the filter, the target, the clock, the speed scale and the worst points.
    pub fn reset(&mut self) {
        self.state = State {
            s: 1.0,
            x_desired: self.x_desired_init,
            ..State::default()
        };
    }

    /// The chain points at q (P, 3), as the last step (or this call) computed them.
    pub fn chain_points(&mut self, q: &[f64]) -> &[V3] {
        self.robot.chain.positions(q, &mut self.points);
        &self.points
    }

    /// One control period: the torque of eq. (18) and everything on the way.
    pub fn step(
        &mut self,
        dyn_: &Dynamics,
        obstacles: &[Obstacle],
        target: Target,
        dt: Option<f64>,
        speed_scale: Option<f64>,
    ) -> Result<Step, ControlError> {
        let nv = self.robot.nv;
        let set = &self.settings;
        if dyn_.q.len() != self.robot.nq || dyn_.dq.len() != nv || dyn_.nle.len() != nv {
            return err(format!(
                "q, dq and nle must have {}, {nv} and {nv} entries",
                self.robot.nq
            ));
        }
        if dyn_.mass.len() != nv * nv || dyn_.joint_jacobian.is_some_and(|j| j.len() != 6 * nv) {
            return err(format!(
                "mass must be ({nv}, {nv}) and the joint Jacobian (6, {nv})"
            ));
        }
        if set.thresholds.len() != 1 && set.thresholds.len() != obstacles.len() {
            return err(format!(
                "obstacles must number {} (one per threshold), got {}",
                set.thresholds.len(),
                obstacles.len()
            ));
        }
        let needs_dt = set.m_filter.is_some() || matches!(target, Target::Path { .. });
        let dt = match dt {
            Some(d) if d > 0.0 && d.is_finite() => Some(d),
            Some(d) => return err(format!("dt must be a finite number > 0, got {d:?}")),
            None if needs_dt => {
                return err("this controller needs the control period dt".into());
            }
            None => None,
        };

        // The chain, the joint Jacobian's columns, the tool point and its Jacobian.
        let tool_bias = match (dyn_.joint_jacobian, dyn_.tool_bias) {
            (Some(jac), Some(bias)) => {
                self.robot.chain.positions(dyn_.q, &mut self.points);
                for (c, col) in self.columns.iter_mut().enumerate() {
                    col.copy_from_slice(&jac[6 * c..6 * c + 6]);
                }
                bias
            }
            (None, None) => {
                self.robot
                    .chain
                    .jacobian(dyn_.q, dyn_.dq, &mut self.points, &mut self.columns)
            }
            _ => return err("give both the joint Jacobian and the tool bias, or neither".into()),
        };
        let p = self.points.len();
        let x = self.points[p - 1];
        let tool_support = &self.robot.point_support[(p - 1) * nv..p * nv];
        // J[:, c] = s_c (v_c + ω_c × x): the velocity at x of the world twist.
        let jt: Vec<[f64; 3]> = self
            .columns
            .iter()
            .zip(tool_support)
            .map(|(col, s)| {
                let w = cross(&[col[3], col[4], col[5]], &x);
                [
                    s * (col[0] + w[0]),
                    s * (col[1] + w[1]),
                    s * (col[2] + w[2]),
                ]
            })
            .collect();

        // M = LLᵀ once; M⁻¹Jᵀ column by column; S = J M⁻¹ Jᵀ = A⁻¹.
        self.chol.copy_from_slice(dyn_.mass);
        cholesky(&mut self.chol, nv).map_err(|_| {
            ControlError(
                "the joint-space inertia M is not positive definite (or not finite)".into(),
            )
        })?;
        for i in 0..3 {
            let mut col: Vec<f64> = jt.iter().map(|r| r[i]).collect();
            solve_cholesky(&self.chol, nv, &mut col);
            for (row, v) in self.mijt.iter_mut().zip(col) {
                row[i] = v;
            }
        }
        let mut s_mat: Matrix3<f64> = Matrix3::zeros();
        for (a, b) in jt.iter().zip(&self.mijt) {
            for i in 0..3 {
                for j in 0..3 {
                    s_mat[(i, j)] += a[i] * b[j];
                }
            }
        }
        let s_inv = s_mat
            .try_inverse()
            .filter(|m: &Matrix3<f64>| m.iter().all(|x: &f64| x.is_finite()))
            .ok_or_else(|| {
                ControlError(
                "the tool point's task-space inertia is singular (J M⁻¹ Jᵀ is not invertible): \
                 the arm is at a kinematic singularity or the state is not finite"
                    .into(),
            )
            })?;
        let mijt_times = |v: &Vector3<f64>| -> Vec<f64> {
            self.mijt
                .iter()
                .map(|r| r[0] * v[0] + r[1] * v[1] + r[2] * v[2])
                .collect()
        };

        // The target.
        let (xd, path) = match target {
            Target::Fixed(per_call) => {
                if self.state.x_desired.is_none() {
                    self.state.x_desired = Some(x);
                }
                (per_call.or(self.state.x_desired).unwrap_or(x), None)
            }
            Target::Path { x: px, dx, ddx } => (px, Some((dx, ddx))),
        };
        let dq_nominal = match (&set.speed, path) {
            (Some(_), Some((dx, _))) => Some(mijt_times(&(s_inv * Vector3::from(dx)))),
            _ => None,
        };

        // The danger subtask (eqs. 10, 17, 19).
        let vel = chain::point_velocities(
            &self.points,
            &self.columns,
            dyn_.dq,
            &self.robot.point_support,
        )
        .map_err(|e| ControlError(e.0))?;
        let nominal = dq_nominal
            .as_ref()
            .map(|d| {
                chain::point_velocities(&self.points, &self.columns, d, &self.robot.point_support)
            })
            .transpose()
            .map_err(|e| ControlError(e.0))?;
        let chain_view = chain::Chain {
            points: &self.points,
            velocities: &vel,
            radii: &self.robot.link_radii,
            nominal_velocities: nominal.as_deref(),
        };
        let warm = (self.state.warm.len() == obstacles.len()).then_some(&self.state.warm[..]);
        let sub = chain::subtask(
            obstacles,
            warm,
            &chain_view,
            &self.columns,
            &self.robot.segment_support,
            set.k_f,
            &set.field,
        )
        .map_err(|e| ControlError(e.0))?;
        self.state.warm = sub
            .dangers
            .iter()
            .zip(obstacles)
            .map(|(d, o)| d.warm(o))
            .collect();

        // The switch (17) and its filter.
        let m_raw = match set.switch {
            Switch::Step => {
                let ok = sub
                    .dangers
                    .iter()
                    .enumerate()
                    .all(|(j, d)| d.value <= each(&set.thresholds, j));
                if ok {
                    1.0
                } else {
                    0.0
                }
            }
            Switch::Ramp { width } => sub
                .dangers
                .iter()
                .enumerate()
                .map(|(j, d)| {
                    let th = each(&set.thresholds, j);
                    if th == f64::INFINITY {
                        1.0 // an infinite threshold never suspends, whatever the danger
                    } else {
                        smoothstep((th - d.value) / (width * th))
                    }
                })
                .fold(1.0, f64::min),
        };
        let m = match (set.m_filter, self.state.m, dt) {
            (Some(tau), Some(prev), Some(dt)) => prev + -(-dt / tau).exp_m1() * (m_raw - prev),
            _ => m_raw,
        };

        // Speed scaling and the trajectory's clock (rate s·m).
        let mut s_target = 1.0;
        let (mut vd, mut ad) = (None, None);
        let s_old = self.state.s;
        let mut s = s_old;
        if let (Some((dx, ddx)), Some(dt)) = (path, dt) {
            let s_dot;
            if let Some(imposed) = speed_scale {
                s = imposed;
                s_dot = (s - s_old) / dt;
            } else if let Some(sp) = &set.speed {
                s_target = speed_target(&sp.threshold, &sub);
                let rate = ((s_target - s_old) / sp.lag).clamp(-sp.rate, sp.rate);
                s = (s_old + rate * dt).clamp(0.0, 1.0);
                s_dot = (s - s_old) / dt;
            } else {
                s = 1.0;
                s_dot = 0.0;
            }
            let r = s * m;
            vd = Some(Vector3::from(dx) * r);
            ad = Some(Vector3::from(ddx) * (r * r) + Vector3::from(dx) * (s_dot * m));
            self.state.clock += r * dt;
        }

        // The task (14)–(16) and the law (18):
        // T = b + g + u + m Jᵀ A (ẍ* − J̇q̇ − J M⁻¹ u),  u = T_subtask − D q̇.
        let xv = Vector3::from(x);
        let err_v = Vector3::from(xd) - xv;
        let mut xdot = Vector3::zeros();
        for (r, dq) in jt.iter().zip(dyn_.dq) {
            xdot += Vector3::from(*r) * *dq;
        }
        let kp = Vector3::from(set.kp);
        let kd = Vector3::from(set.kd);
        let bias = Vector3::from(tool_bias);
        let w0 = match (vd, ad) {
            (Some(vd), Some(ad)) => {
                kp.component_mul(&err_v) + kd.component_mul(&(vd - xdot)) + ad - bias
            }
            _ => kp.component_mul(&err_v) - kd.component_mul(&xdot) - bias,
        };
        // D q̇ (+ κ M (q ⊖ q_rest)) = M (ζ q̇ + κ e).
        let mut rate_vec: Vec<f64> = dyn_.dq.iter().map(|v| set.damping * v).collect();
        if set.posture_gain != 0.0 {
            let e = dyn_.posture_error.ok_or_else(|| {
                ControlError("a posture gain needs the posture error q ⊖ q_rest".into())
            })?;
            for (r, e) in rate_vec.iter_mut().zip(e) {
                *r += set.posture_gain * e;
            }
        }
        let d_dq: Vec<f64> = (0..nv)
            .map(|i| (0..nv).map(|j| dyn_.mass[i * nv + j] * rate_vec[j]).sum())
            .collect();
        let u: Vec<f64> = sub.torque.iter().zip(&d_dq).map(|(t, d)| t - d).collect();
        let j_minv = |v: &[f64]| -> Vector3<f64> {
            let mut out = Vector3::zeros();
            for (r, x) in self.mijt.iter().zip(v) {
                out += Vector3::from(*r) * *x;
            }
            out
        };
        let jt_times = |y: &Vector3<f64>| -> Vec<f64> {
            jt.iter()
                .map(|r| r[0] * y[0] + r[1] * y[1] + r[2] * y[2])
                .collect()
        };
        let mut tau: Vec<f64> = dyn_.nle.iter().zip(&u).map(|(a, b)| a + b).collect();
        if m != 0.0 {
            let y = s_inv * (w0 - j_minv(&u));
            for (t, v) in tau.iter_mut().zip(jt_times(&y)) {
                *t += m * v;
            }
        }
        if !tau.iter().all(|t| t.is_finite()) {
            return err(
                "the torque is not finite although q, dq and the obstacles are: the state or \
                 the gains are out of range (a diverging simulation?)"
                    .into(),
            );
        }
        // T_task = Jᵀ(A ẍ* + h + p) + Nᵀ(b + g − D q̇) = b + g − D q̇ + Jᵀ A (w0 + J M⁻¹ D q̇).
        let y_task = s_inv * (w0 + j_minv(&d_dq));
        let tau_task: Vec<f64> = dyn_
            .nle
            .iter()
            .zip(&d_dq)
            .zip(jt_times(&y_task))
            .map(|((a, b), c)| a - b + c)
            .collect();
        let mut acceleration: Vec<f64> = tau.iter().zip(dyn_.nle).map(|(t, b)| t - b).collect();
        solve_cholesky(&self.chol, nv, &mut acceleration);
        self.state.m = Some(m);
        self.state.s = s;
        Ok(Step {
            tau,
            tau_subtask: sub.torque.clone(),
            tau_task,
            acceleration,
            m,
            m_raw,
            s,
            s_target,
            clock: self.state.clock,
            x,
            x_desired: xd,
            subtask: sub,
        })
    }
}

/// s* = min_j clamp((Δ_s − S − K_o)/K₁, 0, 1) over the obstacles with K₁ > 0.
fn speed_target(threshold: &[f64], sub: &Subtask) -> f64 {
    let mut s = 1.0f64;
    for (j, d) in sub.dangers.iter().enumerate() {
        if d.kinetic_nominal > 0.0 {
            let room =
                (each(threshold, j) - d.static_part - d.kinetic_obstacle) / d.kinetic_nominal;
            s = s.min(room.clamp(0.0, 1.0));
        }
    }
    s
}

/// In-place Cholesky factor (lower triangle, row-major) of an SPD n × n matrix.
fn cholesky(a: &mut [f64], n: usize) -> Result<(), ()> {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if !(d > 0.0 && d.is_finite()) {
            return Err(());
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
    Ok(())
}

/// x ← (LLᵀ)⁻¹ x with L from [`cholesky`].
fn solve_cholesky(l: &[f64], n: usize, x: &mut [f64]) {
    for i in 0..n {
        let mut s = x[i];
        for k in 0..i {
            s -= l[i * n + k] * x[k];
        }
        x[i] = s / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = x[i];
        for k in i + 1..n {
            s -= l[k * n + i] * x[k];
        }
        x[i] = s / l[i * n + i];
    }
}
