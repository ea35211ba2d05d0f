//! The simulation loop: the controller driving the rigid-body model.
//!
//! What python/dangerfield/simulation.py's loop does with Pinocchio, for the
//! models [`crate::dynamics`] covers: at each sample the dynamics M and b + g
//! at (q, q̇), one controller step, then semi-implicit Euler with the
//! step's q̈ = M⁻¹(T − b − g): q̇ₖ₊₁ = q̇ₖ + dt q̈ₖ, qₖ₊₁ = qₖ + dt q̇ₖ₊₁ (the
//! joints are revolute or prismatic, so q ⊕ v is a sum). Running the whole
//! loop here spares each step the Python calls around it.

use crate::control::{ControlError, Controller, Dynamics, Target, STATE_COLUMNS};
use crate::dynamics::{RigidBodies, Workspace};
use crate::obstacle::Obstacle;

/// The model a run integrates, and what the controller's posture term needs.
pub struct Plant<'a> {
    pub bodies: &'a RigidBodies,
    /// The posture term's rest configuration (used where the posture gain is set).
    pub q_rest: &'a [f64],
    pub dt: f64,
}

/// What a run records, one row per sample, row-major: q (nq), q̇ (nv), the
/// torque (nv), the step's state row and its obstacle table rows
/// ([`crate::control::Step::state_row`], [`crate::control::Step::table_rows`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Record {
    pub q: Vec<f64>,
    pub dq: Vec<f64>,
    pub tau: Vec<f64>,
    pub state: Vec<f64>,
    pub table: Vec<f64>,
}

impl Record {
    /// The number of samples recorded.
    pub fn len(&self) -> usize {
        self.state.len() / STATE_COLUMNS
    }

    pub fn is_empty(&self) -> bool {
        self.state.is_empty()
    }
}

/// Why a run stopped before its last sample.
#[derive(Clone, Debug, PartialEq)]
pub enum Stop {
    /// The state (q, q̇) at this sample is not finite.
    NotFinite { sample: usize },
    /// The controller failed at this sample.
    Controller { sample: usize, error: ControlError },
}

/// Runs one sample per entry of `obstacles` from (q, q̇), appending to
/// `record`, and leaves in `q`, `dq` the state after the last sample's step
/// (the next sample's; a run cut into pieces continues from it). `path`
/// gives the trajectory's target at the controller's clock (None: hold the
/// controller's point); its error ends the run at once.
///
/// Returns where the run stopped early, if it did; the samples before are
/// recorded.
pub fn run<E>(
    controller: &mut Controller,
    plant: &Plant,
    q: &mut [f64],
    dq: &mut [f64],
    obstacles: &[Vec<Obstacle>],
    mut path: impl FnMut(f64) -> Result<Option<Target>, E>,
    record: &mut Record,
) -> Result<Option<Stop>, E> {
    let nv = dq.len();
    let (mut mass, mut bias) = (vec![0.0; nv * nv], vec![0.0; nv]);
    let mut posture = vec![0.0; nv];
    let mut ws = Workspace::default();
    let posture_on = controller.settings.posture_gain != 0.0;
    for (sample, obs) in obstacles.iter().enumerate() {
        if !q.iter().chain(dq.iter()).all(|x| x.is_finite()) {
            return Ok(Some(Stop::NotFinite { sample }));
        }
        plant
            .bodies
            .mass_and_bias(q, dq, &mut mass, &mut bias, &mut ws);
        if !mass.iter().chain(&bias).all(|x| x.is_finite()) {
            let error = ControlError(
                "M and b + g are not finite at this state (they overflowed: a diverging \
                 simulation?)"
                    .into(),
            );
            return Ok(Some(Stop::Controller { sample, error }));
        }
        if posture_on {
            for ((e, x), r) in posture.iter_mut().zip(q.iter()).zip(plant.q_rest) {
                *e = x - r;
            }
        }
        let target = path(controller.state.clock)?.unwrap_or(Target::Fixed(None));
        let dynamics = Dynamics {
            q,
            dq,
            mass: &mass,
            nle: &bias,
            joint_jacobian: None,
            tool_bias: None,
            posture_error: posture_on.then_some(&posture[..]),
        };
        let step = match controller.step(&dynamics, obs, target, Some(plant.dt), None) {
            Ok(step) => step,
            Err(error) => return Ok(Some(Stop::Controller { sample, error })),
        };
        record.q.extend_from_slice(q);
        record.dq.extend_from_slice(dq);
        record.tau.extend_from_slice(&step.tau);
        record.state.extend_from_slice(&step.state_row());
        step.table_rows(&mut record.table);
        for (v, a) in dq.iter_mut().zip(&step.acceleration) {
            *v += plant.dt * a;
        }
        for (x, v) in q.iter_mut().zip(dq.iter()) {
            *x += v * plant.dt;
        }
    }
    Ok(None)
}
