//! Time integration (docs/model.md §5).
//!
//! An integrator is a part of its own (`velocity_verlet.rs`, `pair_split.rs`) that
//! makes one step out of the operations of the `Stages` trait: drifts, kicks, force
//! evaluations and pair sweeps, which the simulation implements over its state.
//! [`Integrator`] is the choice a configuration makes; `Integrator::step` hands the
//! step to its part. A new integrator is a new file here, a variant of [`Integrator`]
//! and its line in `Integrator::step`.

pub(crate) mod kick;
mod pair_split;
pub(crate) mod sweep;
mod velocity_verlet;

use crate::math::Dim;
use crate::virial::Virial;

/// The time integrator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Integrator {
    /// Groot–Warren DPD velocity Verlet with the prediction parameter λ (0.5: plain VV).
    DpdVelocityVerlet {
        /// λ.
        lambda: f64,
    },
    /// Exact pairwise splitting of friction and noise (docs/model.md §5, `integrate/sweep.rs`)
    /// with velocity Verlet for the conservative force.
    PairSplit {
        /// The order of the sub-steps.
        order: SplitOrder,
        /// Velocity-Verlet steps of the conservative force per step (each of dt/n);
        /// 1 is plain splitting. Orders `Before` and `Symmetric` only.
        substeps: u32,
    },
}

/// Where the pair sweep sits in a pair-split step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SplitOrder {
    /// A sweep over dt, then a velocity-Verlet step of the conservative force.
    Before,
    /// A sweep over dt/2, the velocity-Verlet step, another sweep over dt/2 (Strang).
    Symmetric,
    /// Kick dt/2, drift dt/2, a sweep over dt at the mid-step positions, drift dt/2,
    /// kick dt/2 (the pairwise analogue of Leimkuhler–Matthews BAOAB).
    Middle,
}

impl Integrator {
    /// Whether the pair loop leaves friction and noise to the integrator (which then
    /// applies them itself, as the pair sweep of pair-split does).
    pub(crate) fn conservative_only(&self) -> bool {
        matches!(self, Integrator::PairSplit { .. })
    }

    /// Advance `stages` by one step; see [`Stages`] for `want_virial` and `hold`.
    pub(crate) fn step<D: Dim, S: Stages<D>>(
        &self,
        stages: &mut S,
        want_virial: bool,
        hold: bool,
    ) -> Result<(), RunError> {
        match *self {
            Integrator::DpdVelocityVerlet { lambda } => velocity_verlet::step(lambda, stages, want_virial, hold),
            Integrator::PairSplit { order, substeps } => pair_split::step(order, substeps.max(1), stages, want_virial),
        }
    }
}

/// The operations a step is made of, on the state of a simulation. `want_virial`
/// asks the step for the virial of its final forces; `hold` lets an integrator hold
/// the closing half-kick back for the next step's first pass
/// ([`crate::simulation::Simulation::step_holding`]).
pub(crate) trait Stages<D: Dim> {
    /// The time step dt.
    fn timestep(&self) -> f64;
    /// The number of steps finished.
    fn step_number(&self) -> u64;
    /// The closing half-kick held back by the last step, if any, taken.
    fn take_held_kick(&mut self) -> Option<f64>;
    /// Hold back the closing half-kick `h` of this step.
    fn hold_kick(&mut self, h: f64);
    /// Apply a held half-kick, if there is one, and check the state.
    fn settle(&mut self) -> Result<(), RunError>;
    /// Keep the image counters aside while kicks are held (bit-identical either way).
    fn hold_images(&mut self);
    /// `r += h v` with the wrap into the box, after the kick `kick` if any; before
    /// both, in the same pass, the held kick `held` and its check. Fails if a
    /// particle moves too far.
    fn drift(&mut self, held: Option<f64>, kick: Option<f64>, h: f64) -> Result<(), RunError>;
    /// `v += h F/m`, `ω += h N/I`.
    fn kick(&mut self, h: f64);
    /// The forces of step `step` (its noise) at the current positions, with the
    /// predicted velocities `v + h F/m` in the friction when `predict` is `Some(h)`.
    fn evaluate_forces(&mut self, step: u64, want_virial: bool, predict: Option<f64>);
    /// A pair sweep of friction and noise over `h` ([`sweep`]) at stage `stage` of
    /// step `step`; its impulse virial (per unit time) when `want_virial`, entering
    /// the per-particle stress with `weight`.
    fn sweep(&mut self, h: f64, step: u64, stage: u8, want_virial: bool, weight: f64) -> Option<Virial>;
    /// The step is done: count it, and put the positions' time at `step · dt`.
    fn finish_step(&mut self);
    /// Replace the friction and noise parts of the last evaluation's virial by `v`'s.
    fn set_friction_virial(&mut self, v: Virial);
    /// Fail if a position, velocity or spin is not finite.
    fn check_finite(&mut self) -> Result<(), RunError>;
}

/// Why a run had to stop.
#[derive(Clone, Debug, PartialEq)]
pub enum RunError {
    /// A position, velocity or spin became NaN or infinite.
    NonFinite {
        /// The step at which it was found.
        step: u64,
        /// The tag of the first bad particle.
        tag: u32,
    },
    /// A particle moved too far in one step for the forces to be trusted.
    TooFast {
        /// The step.
        step: u64,
        /// The tag of the particle.
        tag: u32,
        /// Its displacement in that step.
        displacement: f64,
        /// The allowed displacement (the smallest cutoff).
        limit: f64,
    },
}

impl std::fmt::Display for RunError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RunError::NonFinite { step, tag } => write!(
                f,
                "the simulation blew up at step {step}: particle {tag} has a non-finite position, velocity or spin; \
                 the time step is probably too large for this model (try a smaller [integrator] timestep, \
                 see `fpmd check` for an estimate of the stability limit)"
            ),
            RunError::TooFast {
                step,
                tag,
                displacement,
                limit,
            } => write!(
                f,
                "the simulation blew up at step {step}: particle {tag} moved {displacement:.3} in one step, more than \
                 the safe {limit:.3} (the smallest cutoff: farther, it could pass through a neighbour unseen); use a smaller [integrator] timestep \
                 (see `fpmd check` for an estimate of the stability limit)"
            ),
        }
    }
}
impl std::error::Error for RunError {}
