//! Solids in the fluid: walls ([`crate::walls`]) and rigid bodies
//! ([`crate::bodies`]). A solid is a force term (its particles act on the fluid
//! through the pair forces) that also keeps the fluid out: after every drift, a fluid
//! particle found inside it is put back by its bounce rule. A solid that moves has
//! its own kicks and drifts, which the simulation applies with the fluid's.
//!
//! A solid is made of parts (each wall, each body); the momentum and angular
//! momentum the bounces give to the fluid are summed per part, exactly, so that the
//! thread count does not change them. In a split run each process sums over the
//! particles it owns, and the simulation adds those exact sums up over the ranks, so
//! that the rank count does not change them either.

pub mod grid;

use crate::exact::ExactSum;
use crate::forces::term::ForceTerm;
use crate::math::Dim;

/// What a bounce did to one fluid particle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounce {
    /// The part (wall, body) it bounced off.
    pub part: usize,
    /// Its new position (the caller wraps it into the box).
    pub position: [f64; 3],
    /// Its new velocity.
    pub velocity: [f64; 3],
    /// Its new spin.
    pub spin: [f64; 3],
    /// The angular momentum given to it about the part's reference point (a body's
    /// centre of mass; zero for a wall, which takes no torque).
    pub angular: [f64; 3],
}

/// A particle that a bounce looks at: where the drift of length `h` left it, its
/// velocity and spin, its mass and inverse moment of inertia (0: frozen spin).
#[derive(Clone, Copy, Debug)]
pub struct Crossing {
    /// The position after the drift.
    pub position: [f64; 3],
    /// The velocity of the drift.
    pub velocity: [f64; 3],
    /// The spin.
    pub spin: [f64; 3],
    /// The length of the drift.
    pub h: f64,
    /// The mass.
    pub mass: f64,
    /// The inverse moment of inertia (0 for a frozen spin).
    pub inverse_inertia: f64,
}

/// What the bounces of one drift gave the fluid: per part, the momentum and the
/// angular momentum about the part's reference point; and their number.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Impulses {
    /// Momentum per part.
    pub momentum: Vec<[f64; 3]>,
    /// Angular momentum per part.
    pub angular: Vec<[f64; 3]>,
    /// The number of bounces.
    pub count: u64,
}

/// The bounce rule of a solid where it is now: a moving solid is placed once for a
/// pass over the particles.
pub trait Keeper: Sync {
    /// Whether `x` is inside the solid.
    fn inside(&self, x: [f64; 3]) -> bool;
    /// The bounce of a particle found inside after a drift, if it is inside.
    fn bounce(&self, c: &Crossing) -> Option<Bounce>;
}

/// A solid: a force term that keeps the fluid out of itself and may move.
pub trait Solid<D: Dim>: ForceTerm<D> {
    /// The number of parts.
    fn parts(&self) -> usize;
    /// The bounce rule where the solid is now.
    fn keeper(&self) -> Box<dyn Keeper + '_>;
    /// Take what the bounces of the last drift gave the fluid (a moving part takes
    /// the opposite).
    fn record_bounces(&self, impulses: Impulses);
    /// `V += h F/M`, `L += h T` for the parts that move, from the forces of the last
    /// evaluation.
    fn kick(&self, _h: f64) {}
    /// `R += h V` and the free rotation over `h` for the parts that move (before the
    /// fluid's drift, so that its bounces see the solid where it now is).
    fn drift(&self, _h: f64) {}
    /// The exact sums behind what the solid reports of the last evaluation (a
    /// wall's pair forces on the fluid), over the particles this process owns: a
    /// split run adds them up over its ranks and hands the totals back through
    /// [`Solid::set_force_sums`]. None by default.
    fn force_sums(&self) -> Vec<ExactSum> {
        vec![]
    }
    /// Take the totals over the ranks of [`Solid::force_sums`].
    fn set_force_sums(&self, _totals: Vec<ExactSum>) {}
}
