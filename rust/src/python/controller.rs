//! The controller's binding (rust/src/control.rs), for
//! python/dangerfield/control.py, which builds it from a Robot and calls
//! [`PyController::step`] once per control period with what Pinocchio has
//! just computed.

use nalgebra::{Matrix3, Vector3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use super::{check_copy, check_params, guarded, obstacle_rows, shape_repr, value_error};
use crate::control::{
    self, Controller, Dynamics, Settings, SpeedScaling, Switch, Target, TABLE_COLUMNS,
};
use crate::dynamics::{self, Body, RigidBodies};
use crate::kinematics::{self, Joint, PathJoint};
use crate::simulation::{self, Plant, Record, Stop};

/// A read-only view without numpy's borrow tracking, which costs more than
/// a step's small arrays: every view is copied at once (see
/// rust/src/python.rs, `Raw`, for why that is safe).
fn view1<'a>(a: &'a Bound<'_, PyArray1<f64>>) -> numpy::ndarray::ArrayView1<'a, f64> {
    // SAFETY: the array outlives the view; it is read once, into a copy.
    unsafe { a.as_array() }
}

fn view2<'a>(a: &'a Bound<'_, PyArray2<f64>>) -> numpy::ndarray::ArrayView2<'a, f64> {
    // SAFETY: as for `view1`.
    unsafe { a.as_array() }
}

fn vec3(a: &Bound<'_, PyArray1<f64>>, name: &'static str) -> PyResult<[f64; 3]> {
    let v = vector(a, 3, name)?;
    Ok([v[0], v[1], v[2]])
}

/// An (n,) array, copied, then checked finite (what is checked is what is
/// computed on).
fn vector(a: &Bound<'_, PyArray1<f64>>, n: usize, name: &'static str) -> PyResult<Vec<f64>> {
    let v = view1(a);
    if v.len() != n {
        return value_error(format!("{name} must have shape ({n},), got ({},)", v.len()));
    }
    let out: Vec<f64> = v.iter().copied().collect();
    check_copy(&out, name, 0)?;
    Ok(out)
}

/// A (rows, cols) array, copied row-major, then checked finite.
fn matrix(
    a: &Bound<'_, PyArray2<f64>>,
    rows: usize,
    cols: usize,
    name: &'static str,
) -> PyResult<Vec<f64>> {
    let v = view2(a);
    if v.nrows() != rows || v.ncols() != cols {
        return value_error(format!(
            "{name} must have shape ({rows}, {cols}), got {}",
            shape_repr(v.shape())
        ));
    }
    let out: Vec<f64> = v.iter().copied().collect();
    check_copy(&out, name, cols)?;
    Ok(out)
}

/// The trajectory's sample (x, x', x''), nine floats, each vector checked.
fn path_sample(s: &[f64; 9]) -> PyResult<Target> {
    let mut v = [[0.0; 3]; 3];
    for (k, name) in ["trajectory x", "trajectory dx", "trajectory ddx"]
        .into_iter()
        .enumerate()
    {
        v[k] = [s[3 * k], s[3 * k + 1], s[3 * k + 2]];
        check_copy(&v[k], name, 0)?;
    }
    Ok(Target::Path {
        x: v[0],
        dx: v[1],
        ddx: v[2],
    })
}

/// The chain of `Robot.chain_description()`: per path joint its kind (0
/// revolute, 1 continuous, 2 spherical, 3 spherical ZYX, 4 universal), axes
/// (J, 6), placement (J, 12: rotation row-major, translation) and where its
/// configuration and velocity start; per point its depth and offset (P, 3).
#[allow(clippy::too_many_arguments)]
fn chain_of(
    kinds: &[u8],
    axes: &Bound<'_, PyArray2<f64>>,
    placements: &Bound<'_, PyArray2<f64>>,
    idx_q: &[usize],
    idx_v: &[usize],
    depths: &[usize],
    offsets: &Bound<'_, PyArray2<f64>>,
) -> PyResult<kinematics::Chain> {
    let nj = kinds.len();
    let axes = matrix(axes, nj, 6, "path_axes")?;
    let placements = matrix(placements, nj, 12, "path_placements")?;
    if idx_q.len() != nj || idx_v.len() != nj {
        return value_error(format!("path_idx_q and path_idx_v must have {nj} entries"));
    }
    let mut path = Vec::with_capacity(nj);
    for (i, kind) in kinds.iter().enumerate() {
        let a = &axes[6 * i..6 * i + 6];
        let joint = match kind {
            0 => Joint::Revolute {
                axis: [a[0], a[1], a[2]],
            },
            1 => Joint::RevoluteUnbounded {
                axis: [a[0], a[1], a[2]],
            },
            2 => Joint::Spherical,
            3 => Joint::SphericalZyx,
            4 => Joint::Universal {
                axis1: [a[0], a[1], a[2]],
                axis2: [a[3], a[4], a[5]],
            },
            k => return value_error(format!("unknown path joint kind {k}")),
        };
        let p = &placements[12 * i..12 * i + 12];
        path.push(PathJoint {
            rotation: [[p[0], p[1], p[2]], [p[3], p[4], p[5]], [p[6], p[7], p[8]]],
            translation: [p[9], p[10], p[11]],
            joint,
            idx_q: idx_q[i],
            idx_v: idx_v[i],
        });
    }
    let offsets = matrix(offsets, depths.len(), 3, "point_offsets")?;
    let points = depths
        .iter()
        .enumerate()
        .map(|(i, d)| (*d, [offsets[3 * i], offsets[3 * i + 1], offsets[3 * i + 2]]))
        .collect();
    Ok(kinematics::Chain { path, points })
}

/// The joint Jacobian (6, nv) and the tool point's J̇q̇ (3,).
type JacobianBias<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>);

/// Positions and velocities, (K, P, 3) each.
type Motion<'py> = (Bound<'py, PyArray3<f64>>, Bound<'py, PyArray3<f64>>);

/// A robot's chain points for many states at once (planning): positions
/// and velocities from (q, q̇) by rust/src/kinematics.rs, without a
/// Pinocchio call per state.
#[pyclass(name = "ChainKinematics", module = "dangerfield._core", frozen)]
pub struct PyChainKinematics {
    chain: kinematics::Chain,
    nq: usize,
    nv: usize,
}

#[pymethods]
impl PyChainKinematics {
    /// Arguments as ``Robot.chain_description()`` returns them, then nq, nv.
    #[new]
    #[allow(clippy::too_many_arguments)]
    fn new(
        path_kinds: Vec<u8>,
        path_axes: Bound<'_, PyArray2<f64>>,
        path_placements: Bound<'_, PyArray2<f64>>,
        path_idx_q: Vec<usize>,
        path_idx_v: Vec<usize>,
        point_depths: Vec<usize>,
        point_offsets: Bound<'_, PyArray2<f64>>,
        nq: usize,
        nv: usize,
    ) -> PyResult<Self> {
        guarded("ChainKinematics", || {
            let chain = chain_of(
                &path_kinds,
                &path_axes,
                &path_placements,
                &path_idx_q,
                &path_idx_v,
                &point_depths,
                &point_offsets,
            )?;
            chain.check(nq, nv).map_err(PyValueError::new_err)?;
            Ok(PyChainKinematics { chain, nq, nv })
        })
    }

    /// The chain points (P, 3) at one configuration q (nq,).
    fn positions<'py>(
        &self,
        py: Python<'py>,
        q: Bound<'py, PyArray1<f64>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        guarded("ChainKinematics.positions", || {
            let q = vector(&q, self.nq, "q")?;
            check_copy(&q, "q", 0)?;
            let mut pos = vec![[0.0; 3]; self.chain.points.len()];
            self.chain.positions(&q, &mut pos);
            super::rows_array(py, pos.into_iter())
        })
    }

    /// The world-frame joint Jacobian (6, nv) of the path's velocity
    /// entries (Pinocchio's ``data.J``; zero columns off the path) and J̇q̇
    /// of the tool point (3,) at q (nq,) and q̇ (nv,).
    fn jacobian<'py>(
        &self,
        py: Python<'py>,
        q: Bound<'py, PyArray1<f64>>,
        dq: Bound<'py, PyArray1<f64>>,
    ) -> PyResult<JacobianBias<'py>> {
        guarded("ChainKinematics.jacobian", || {
            let q = vector(&q, self.nq, "q")?;
            let dq = vector(&dq, self.nv, "dq")?;
            check_copy(&q, "q", 0)?;
            check_copy(&dq, "dq", 0)?;
            let mut pos = vec![[0.0; 3]; self.chain.points.len()];
            let mut columns = vec![[0.0; 6]; self.nv];
            let bias = self.chain.jacobian(&q, &dq, &mut pos, &mut columns);
            let jac = numpy::ndarray::Array2::from_shape_fn((6, self.nv), |(r, c)| columns[c][r]);
            Ok((
                PyArray2::from_array(py, &jac),
                PyArray1::from_slice(py, &bias),
            ))
        })
    }

    /// Chain points (K, P, 3) and their velocities (K, P, 3) at q (K, nq)
    /// and q̇ (K, nv).
    fn motion<'py>(
        &self,
        py: Python<'py>,
        q: Bound<'py, PyArray2<f64>>,
        dq: Bound<'py, PyArray2<f64>>,
    ) -> PyResult<Motion<'py>> {
        guarded("ChainKinematics.motion", || {
            let k = view2(&q).nrows();
            let q = matrix(&q, k, self.nq, "q")?;
            let dq = matrix(&dq, k, self.nv, "dq")?;
            check_copy(&q, "q", self.nq)?;
            check_copy(&dq, "dq", self.nv)?;
            let p = self.chain.points.len();
            let mut pos = vec![[0.0; 3]; k * p];
            let mut vel = vec![[0.0; 3]; k * p];
            for i in 0..k {
                self.chain.motion(
                    &q[i * self.nq..(i + 1) * self.nq],
                    &dq[i * self.nv..(i + 1) * self.nv],
                    &mut pos[i * p..(i + 1) * p],
                    &mut vel[i * p..(i + 1) * p],
                );
            }
            let shape = |rows: Vec<[f64; 3]>| {
                numpy::ndarray::Array3::from_shape_vec((k, p, 3), rows.into_flattened())
                    .expect("K·P rows")
                    .into_pyarray(py)
            };
            Ok((shape(pos), shape(vel)))
        })
    }
}

/// M (n, n) and b + g (n,).
type MassBias<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>);

/// A robot's rigid bodies for its dynamics (rust/src/dynamics.rs): what
/// ``Robot.rigid_bodies_description()`` returns.
#[pyclass(name = "RigidBodies", module = "dangerfield._core", frozen)]
pub struct PyRigidBodies {
    inner: RigidBodies,
}

#[pymethods]
impl PyRigidBodies {
    /// Per joint (parents first): its parent (-1: the base), its motion (0
    /// revolute, 1 prismatic), its axis (n, 3), its placement in the parent's
    /// frame (n, 12: rotation row-major, then translation), its entry in q,
    /// its body's mass, centre of mass (n, 3) and rotational inertia about it
    /// (n, 9), and its armature; then the gravity vector.
    #[new]
    #[allow(clippy::too_many_arguments)]
    fn new(
        parents: Vec<i64>,
        kinds: Vec<u8>,
        axes: Bound<'_, PyArray2<f64>>,
        placements: Bound<'_, PyArray2<f64>>,
        indices: Vec<usize>,
        masses: Bound<'_, PyArray1<f64>>,
        coms: Bound<'_, PyArray2<f64>>,
        inertias: Bound<'_, PyArray2<f64>>,
        armature: Bound<'_, PyArray1<f64>>,
        gravity: Bound<'_, PyArray1<f64>>,
    ) -> PyResult<Self> {
        guarded("RigidBodies", || {
            let n = parents.len();
            if kinds.len() != n || indices.len() != n {
                return value_error(format!("kinds and indices must have {n} entries"));
            }
            let axes = matrix(&axes, n, 3, "axes")?;
            let placements = matrix(&placements, n, 12, "placements")?;
            let masses = vector(&masses, n, "masses")?;
            let coms = matrix(&coms, n, 3, "coms")?;
            let inertias = matrix(&inertias, n, 9, "inertias")?;
            let armature = vector(&armature, n, "armature")?;
            let gravity = vec3(&gravity, "gravity")?;
            let v3 = |a: &[f64]| Vector3::new(a[0], a[1], a[2]);
            let mut bodies = Vec::with_capacity(n);
            for i in 0..n {
                let axis = v3(&axes[3 * i..]);
                let motion = match kinds[i] {
                    0 => dynamics::Motion::Revolute(axis),
                    1 => dynamics::Motion::Prismatic(axis),
                    k => return value_error(format!("unknown joint motion {k} (0 or 1)")),
                };
                let p = &placements[12 * i..12 * i + 12];
                let parent = match parents[i] {
                    -1 => None,
                    k if k >= 0 => Some(k as usize),
                    k => return value_error(format!("parent {k} of joint {i} is not an index")),
                };
                bodies.push(Body {
                    parent,
                    rotation: Matrix3::from_row_slice(&p[..9]),
                    translation: v3(&p[9..]),
                    motion,
                    index: indices[i],
                    mass: masses[i],
                    com: v3(&coms[3 * i..]),
                    inertia: Matrix3::from_row_slice(&inertias[9 * i..9 * i + 9]),
                    armature: armature[i],
                });
            }
            let inner = RigidBodies {
                bodies,
                gravity: v3(&gravity),
            };
            inner.check(n).map_err(PyValueError::new_err)?;
            Ok(PyRigidBodies { inner })
        })
    }

    /// M(q) (n, n) and b + g at (q, q̇) (n,): Pinocchio's ``crba`` and
    /// ``nonLinearEffects``.
    fn mass_and_bias<'py>(
        &self,
        py: Python<'py>,
        q: Bound<'py, PyArray1<f64>>,
        dq: Bound<'py, PyArray1<f64>>,
    ) -> PyResult<MassBias<'py>> {
        guarded("RigidBodies.mass_and_bias", || {
            let n = self.inner.bodies.len();
            let q = vector(&q, n, "q")?;
            let dq = vector(&dq, n, "dq")?;
            let (mut mass, mut bias) = (vec![0.0; n * n], vec![0.0; n]);
            let mut ws = dynamics::Workspace::default();
            self.inner
                .mass_and_bias(&q, &dq, &mut mass, &mut bias, &mut ws);
            let mass = numpy::ndarray::Array2::from_shape_vec((n, n), mass)
                .map_err(|e| PyValueError::new_err(e.to_string()))?;
            Ok((mass.into_pyarray(py), bias.into_pyarray(py)))
        })
    }
}

/// A piece of a run (see [`PyController::simulate`]): q, q̇, τ, the state
/// rows, the obstacle tables, the state after it, and where it stopped
/// early: (sample, whether the state was finite, the controller's message).
type RunArrays<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray3<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Option<(usize, bool, String)>,
);

/// (τ (nv,), T_subtask (nv,), T_task (nv,), state (11,) = [m, m_raw, s, s*,
/// clock, x (3), x_desired (3)], obstacles (N, 17) = [worst point (3),
/// velocity subtracted (3), danger vector (3), static, kinetic, danger,
/// distance, nearest link, K_o, K₁, field evaluations of the worst point's
/// search], closest points (N, L, 3)).
type StepArrays<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray3<f64>>,
    Bound<'py, PyArray1<f64>>,
);

/// The controller's state and arithmetic (see rust/src/control.rs). It may
/// be built on one thread and stepped on another (a control loop's own);
/// two threads stepping one controller at once get pyo3's borrow error, as
/// its state is one control loop's.
#[pyclass(name = "Controller", module = "dangerfield._core")]
pub struct PyController {
    inner: Controller,
}

#[pymethods]
impl PyController {
    /// ``path_kinds`` per path joint: 0 revolute, 1 continuous (cos, sin),
    /// 2 spherical (quaternion x, y, z, w), 3 spherical ZYX, 4 universal;
    /// ``path_axes`` (J, 6): the axis (axis1, axis2 for a universal joint);
    /// ``path_placements`` (J, 12): rotation (row-major) then translation;
    /// ``point_depths`` (P,) and ``point_offsets`` (P, 3): each chain point's
    /// body (the number of path joints before it) and offset in it.
    #[new]
    #[pyo3(signature = (path_kinds, path_axes, path_placements, path_idx_q, path_idx_v, point_depths, point_offsets, point_support, segment_support, link_radii, nq, k1, k2, gamma, weighting, k_f, thresholds, ramp, m_filter, kp, kd, damping, posture_gain, speed_threshold, speed_rate, speed_lag, x_desired))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        path_kinds: Vec<u8>,
        path_axes: Bound<'_, PyArray2<f64>>,
        path_placements: Bound<'_, PyArray2<f64>>,
        path_idx_q: Vec<usize>,
        path_idx_v: Vec<usize>,
        point_depths: Vec<usize>,
        point_offsets: Bound<'_, PyArray2<f64>>,
        point_support: Bound<'_, PyArray2<f64>>,
        segment_support: Bound<'_, PyArray2<f64>>,
        link_radii: Bound<'_, PyArray1<f64>>,
        nq: usize,
        k1: f64,
        k2: f64,
        gamma: f64,
        weighting: u8,
        k_f: f64,
        thresholds: Vec<f64>,
        ramp: Option<f64>,
        m_filter: Option<f64>,
        kp: [f64; 3],
        kd: [f64; 3],
        damping: f64,
        posture_gain: f64,
        speed_threshold: Option<Vec<f64>>,
        speed_rate: f64,
        speed_lag: f64,
        x_desired: Option<[f64; 3]>,
    ) -> PyResult<Self> {
        guarded("Controller", || {
            let chain = chain_of(
                &path_kinds,
                &path_axes,
                &path_placements,
                &path_idx_q,
                &path_idx_v,
                &point_depths,
                &point_offsets,
            )?;
            let np = point_depths.len();
            let nv = view2(&point_support).ncols();
            let robot = control::Robot {
                chain,
                point_support: matrix(&point_support, np, nv, "point_support")?,
                segment_support: matrix(
                    &segment_support,
                    np.saturating_sub(1),
                    nv,
                    "segment_support",
                )?,
                link_radii: vector(&link_radii, np.saturating_sub(1), "link_radii")?,
                nq,
                nv,
            };
            if weighting > 1 {
                return value_error(format!("weighting must be 0 or 1, got {weighting}"));
            }
            let settings = Settings {
                field: check_params(k1, k2, gamma, weighting == 1)?,
                k_f,
                thresholds,
                switch: ramp.map_or(Switch::Step, |width| Switch::Ramp { width }),
                m_filter,
                kp,
                kd,
                damping,
                posture_gain,
                speed: speed_threshold.map(|threshold| SpeedScaling {
                    threshold,
                    rate: speed_rate,
                    lag: speed_lag,
                }),
            };
            let inner = Controller::new(settings, robot, x_desired)
                .map_err(|e| PyValueError::new_err(e.0))?;
            Ok(PyController { inner })
        })
    }

    fn reset(&mut self) {
        self.inner.reset();
    }

    /// The fixed target the controller holds (None until the first call sets it).
    #[getter]
    fn x_desired(&self) -> Option<[f64; 3]> {
        self.inner.state.x_desired
    }

    fn set_thresholds(&mut self, thresholds: Vec<f64>) -> PyResult<()> {
        if thresholds.is_empty() || thresholds.iter().any(|t| t.is_nan() || *t <= 0.0) {
            return value_error(format!(
                "thresholds must be > 0 (inf allowed), got {thresholds:?}"
            ));
        }
        self.inner.settings.thresholds = thresholds;
        Ok(())
    }

    fn set_gains(&mut self, kp: [f64; 3], kd: [f64; 3]) {
        self.inner.settings.kp = kp;
        self.inner.settings.kd = kd;
    }

    /// The chain points at q, (P, 3).
    fn chain_points<'py>(
        &mut self,
        py: Python<'py>,
        q: Bound<'py, PyArray1<f64>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let q = vector(&q, self.inner.robot.nq, "q")?;
        let pts = self.inner.chain_points(&q).to_vec();
        super::rows_array(py, pts.into_iter())
    }

    /// One control period (see rust/src/control.rs, `Controller::step`).
    /// ``target``: None (hold the controller's point), a (3,) point for this
    /// call, or (x, dx, ddx) of a trajectory at the controller's clock.
    #[pyo3(signature = (q, dq, mass, nle, joint_jacobian, tool_bias, posture_error, obstacles, point=None, path=None, dt=None, speed_scale=None))]
    #[allow(clippy::too_many_arguments)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        q: Bound<'py, PyArray1<f64>>,
        dq: Bound<'py, PyArray1<f64>>,
        mass: Bound<'py, PyArray2<f64>>,
        nle: Bound<'py, PyArray1<f64>>,
        joint_jacobian: Option<Bound<'py, PyArray2<f64>>>,
        tool_bias: Option<Bound<'py, PyArray1<f64>>>,
        posture_error: Option<Bound<'py, PyArray1<f64>>>,
        obstacles: Bound<'py, PyArray2<f64>>,
        point: Option<Bound<'py, PyArray1<f64>>>,
        path: Option<[f64; 9]>,
        dt: Option<f64>,
        speed_scale: Option<f64>,
    ) -> PyResult<StepArrays<'py>> {
        guarded("Controller.step", || {
            let (nq, nv) = (self.inner.robot.nq, self.inner.robot.nv);
            let qv = vector(&q, nq, "q")?;
            let dqv = vector(&dq, nv, "dq")?;
            let mass = matrix(&mass, nv, nv, "mass")?;
            let nle = vector(&nle, nv, "nle")?;
            // Column by column, as Dynamics takes it.
            let jcols = joint_jacobian
                .as_ref()
                .map(|j| -> PyResult<Vec<f64>> {
                    let jac = matrix(j, 6, nv, "joint_jacobian")?;
                    Ok((0..6 * nv).map(|i| jac[(i % 6) * nv + i / 6]).collect())
                })
                .transpose()?;
            let bias = tool_bias
                .as_ref()
                .map(|b| vec3(b, "tool_bias"))
                .transpose()?;
            let posture = posture_error
                .as_ref()
                .map(|p| vector(p, nv, "posture_error"))
                .transpose()?;
            let obs = obstacle_rows(view2(&obstacles))?;
            let target = match (&point, &path) {
                (_, Some(s)) => path_sample(s)?,
                (Some(p), None) => Target::Fixed(Some(vec3(p, "x_desired")?)),
                (None, None) => Target::Fixed(None),
            };
            let dyn_ = Dynamics {
                q: &qv,
                dq: &dqv,
                mass: &mass,
                nle: &nle,
                joint_jacobian: jcols.as_deref(),
                tool_bias: bias,
                posture_error: posture.as_deref(),
            };
            // Without the GIL: the application's other Python threads run
            // meanwhile (a control loop beside a GUI or a ROS node).
            let inner = &mut self.inner;
            let step = py
                .detach(|| inner.step(&dyn_, &obs, target, dt, speed_scale))
                .map_err(|e| PyValueError::new_err(e.0))?;
            let n = obs.len();
            let l = self.inner.robot.link_radii.len();
            let state = step.state_row();
            let mut table = Vec::with_capacity(n * TABLE_COLUMNS);
            step.table_rows(&mut table);
            let shape = |e: numpy::ndarray::ShapeError| PyValueError::new_err(e.to_string());
            let table =
                numpy::ndarray::Array2::from_shape_vec((n, TABLE_COLUMNS), table).map_err(shape)?;
            let closest = numpy::ndarray::Array3::from_shape_vec(
                (n, l, 3),
                step.subtask.closest.iter().flatten().copied().collect(),
            )
            .map_err(shape)?;
            // Copies into arrays numpy owns: cheaper for a step's few numbers
            // than handing over each Vec with an owner object of its own.
            Ok((
                PyArray1::from_slice(py, &step.tau),
                PyArray1::from_slice(py, &step.tau_subtask),
                PyArray1::from_slice(py, &step.tau_task),
                PyArray1::from_slice(py, &state),
                PyArray2::from_array(py, &table),
                PyArray3::from_array(py, &closest),
                PyArray1::from_slice(py, &step.acceleration),
            ))
        })
    }

    /// Samples of a simulation from (q, q̇), one per entry of ``obstacles``
    /// (S, N, 13), with the dynamics of ``bodies`` (rust/src/simulation.rs);
    /// ``path``: the trajectory's ``sample`` (called with the controller's
    /// clock, returning nine floats), or None to hold the point.
    #[pyo3(signature = (bodies, q, dq, obstacles, path, dt, q_rest))]
    #[allow(clippy::too_many_arguments)]
    fn simulate<'py>(
        &mut self,
        py: Python<'py>,
        bodies: &PyRigidBodies,
        q: Bound<'py, PyArray1<f64>>,
        dq: Bound<'py, PyArray1<f64>>,
        obstacles: Bound<'py, PyArray3<f64>>,
        path: Option<Py<PyAny>>,
        dt: f64,
        q_rest: Bound<'py, PyArray1<f64>>,
    ) -> PyResult<RunArrays<'py>> {
        guarded("Controller.simulate", || {
            let (nq, nv) = (self.inner.robot.nq, self.inner.robot.nv);
            if nq != nv || bodies.inner.bodies.len() != nv {
                return value_error(format!(
                    "bodies must have one joint per velocity entry ({nv}), got {} (nq = {nq})",
                    bodies.inner.bodies.len()
                ));
            }
            if !(dt > 0.0 && dt.is_finite()) {
                return value_error(format!("dt must be a finite number > 0, got {dt:?}"));
            }
            let mut qv = vector(&q, nq, "q")?;
            let mut dqv = vector(&dq, nv, "dq")?;
            let q_rest = vector(&q_rest, nq, "q_rest")?;
            // SAFETY: as for `view1`.
            let rows = unsafe { obstacles.as_array() };
            let steps = rows
                .outer_iter()
                .map(|r| obstacle_rows(r))
                .collect::<PyResult<Vec<_>>>()?;
            let n = rows.shape()[1];
            let plant = Plant {
                bodies: &bodies.inner,
                q_rest: &q_rest,
                dt,
            };
            let sample = |clock: f64| -> PyResult<Option<Target>> {
                let Some(f) = &path else { return Ok(None) };
                let s: [f64; 9] = Python::attach(|py| f.call1(py, (clock,))?.extract(py))?;
                path_sample(&s).map(Some)
            };
            let mut record = Record::default();
            let inner = &mut self.inner;
            // Without the GIL but for the trajectory's calls.
            let stop = py.detach(|| {
                simulation::run(
                    inner,
                    &plant,
                    &mut qv,
                    &mut dqv,
                    &steps,
                    sample,
                    &mut record,
                )
            })?;
            let stop = stop.map(|s| match s {
                Stop::NotFinite { sample } => (sample, false, String::new()),
                Stop::Controller { sample, error } => (sample, true, error.0),
            });
            let k = record.len();
            let shape = |e: numpy::ndarray::ShapeError| PyValueError::new_err(e.to_string());
            let rows2 = |v: Vec<f64>, c: usize| -> PyResult<Bound<'py, PyArray2<f64>>> {
                Ok(numpy::ndarray::Array2::from_shape_vec((k, c), v)
                    .map_err(shape)?
                    .into_pyarray(py))
            };
            let table = numpy::ndarray::Array3::from_shape_vec((k, n, TABLE_COLUMNS), record.table)
                .map_err(shape)?
                .into_pyarray(py);
            Ok((
                rows2(record.q, nq)?,
                rows2(record.dq, nv)?,
                rows2(record.tau, nv)?,
                rows2(record.state, control::STATE_COLUMNS)?,
                table,
                qv.into_pyarray(py),
                dqv.into_pyarray(py),
                stop,
            ))
        })
    }
}
