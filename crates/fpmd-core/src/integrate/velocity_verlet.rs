//! Groot–Warren DPD velocity Verlet with the prediction parameter λ
//! (docs/model.md §5): the friction of a force evaluation sees the velocities
//! predicted λ dt ahead (λ = 1/2: plain velocity Verlet, no prediction).
//!
//! Groot & Warren's modified velocity Verlet (J. Chem. Phys. 107,
//! 4423 (1997)) applied to velocities and spins together (docs/model.md §5), written as
//! kick–drift–kick:
//!
//! ```text
//! v ← v + (dt/2) F/m,           ω ← ω + (dt/2) N/I
//! r ← r + dt v
//! ṽ = v + (λ - 1/2) dt F/m,     ω̃ = ω + (λ - 1/2) dt N/I     (= GW's v + λ dt F(t)/m)
//! F, N ← forces at (r, ṽ, ω̃) with the noise of the new step
//! v ← v + (dt/2) F/m,           ω ← ω + (dt/2) N/I
//! ```
//!
//! Force and torque kicks are applied at the same positions, so total angular
//! momentum is conserved to round-off in an open box (docs/model.md §3).
//!

use super::{RunError, Stages};
use crate::math::Dim;

/// One step: the opening half-kick and the drift (after the held closing half-kick of
/// the last step, if there is one), the forces at the new positions, and the closing
/// half-kick, held back for the next step if `hold`.
pub(super) fn step<D: Dim, S: Stages<D>>(
    lambda: f64,
    s: &mut S,
    want_virial: bool,
    hold: bool,
) -> Result<(), RunError> {
    let dt = s.timestep();
    if hold {
        s.hold_images();
    }
    let held = s.take_held_kick();
    s.drift(held, Some(0.5 * dt), dt)?;
    s.finish_step();
    // The prediction is made after the sort by cell, in the new storage order.
    let predict = (lambda != 0.5).then_some((lambda - 0.5) * dt);
    s.evaluate_forces(s.step_number(), want_virial, predict);
    s.hold_kick(0.5 * dt);
    if hold {
        Ok(())
    } else {
        s.settle()
    }
}
