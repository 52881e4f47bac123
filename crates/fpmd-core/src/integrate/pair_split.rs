//! The pair-split integrator (docs/model.md §5): friction and noise leave the force
//! evaluation for a sweep over the pairs that applies the exact update of each pair's
//! contact velocity ([`super::sweep`]); the conservative force is integrated by
//! velocity Verlet around it, in one of three orders ([`SplitOrder`]).

use super::{RunError, SplitOrder, Stages};
use crate::math::Dim;

/// One step in the order `order`, with `substeps` velocity-Verlet steps of the
/// conservative force (orders `Before` and `Symmetric`).
pub(super) fn step<D: Dim, S: Stages<D>>(
    order: SplitOrder,
    substeps: u32,
    s: &mut S,
    want_virial: bool,
) -> Result<(), RunError> {
    s.settle()?;
    let dt = s.timestep();
    let next = s.step_number() + 1;
    let mut friction = match order {
        SplitOrder::Before => s.sweep(dt, next, 1, want_virial, 1.0),
        SplitOrder::Symmetric => s.sweep(0.5 * dt, next, 1, want_virial, 0.5),
        SplitOrder::Middle => None,
    };
    if order == SplitOrder::Middle {
        s.drift(None, Some(0.5 * dt), 0.5 * dt)?;
        friction = s.sweep(dt, next, 1, want_virial, 1.0);
        s.drift(None, None, 0.5 * dt)?;
        s.evaluate_forces(next, want_virial, None);
        s.kick(0.5 * dt);
    } else {
        // `substeps` velocity-Verlet steps of the conservative force, each of h.
        let h = dt / substeps as f64;
        for k in 0..substeps {
            s.drift(None, Some(0.5 * h), h)?;
            s.evaluate_forces(next, want_virial && k + 1 == substeps, None);
            s.kick(0.5 * h);
        }
    }
    s.finish_step();
    if order == SplitOrder::Symmetric {
        let second = s.sweep(0.5 * dt, next, 2, want_virial, 0.5);
        if let (Some(a), Some(b)) = (friction.as_mut(), second) {
            // Each half reports Σ r J / (dt/2); the step's mean is their average.
            for x in 0..3 {
                for y in 0..3 {
                    a.dissipative[x][y] = 0.5 * (a.dissipative[x][y] + b.dissipative[x][y]);
                    a.random[x][y] = 0.5 * (a.random[x][y] + b.random[x][y]);
                }
            }
        }
    }
    if let Some(f) = friction {
        s.set_friction_virial(f);
    }
    s.check_finite()
}
