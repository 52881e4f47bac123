//! Force terms: the forces of a step other than the pair interaction, each a part
//! of its own (docs/architecture.md). After the pair loop, every evaluation asks each
//! term in turn to add its forces and torques, and its virial on the steps that
//! measure one. Today's terms are the external forces ([`ExternalForces`]: body forces
//! and the periodic Poiseuille set-up); walls, rigid bodies and bonds are terms too.
//!
//! A term must give the same numbers whatever the thread count and the split between
//! processes, as the pair loop does: it adds to each particle what depends on that
//! particle (and the state), in storage order, and sums its virial over the
//! particles this process owns only.

use crate::boundary::SimBox;
use crate::domain::Decomposition;
use crate::exact::ExactVirial;
use crate::math::{Dim, VectorOps};
use crate::model::NoiseSource;
use crate::state::Particles;
use crate::threads::CHUNK;
use crate::virial::Tensor;
use rayon::prelude::*;

/// What a force term sees of the state: the particles at the current positions (the
/// velocities and spins of the step's start), the velocities and spins the pair
/// loop's friction saw, its noise, the box, the step and the time.
pub struct TermInput<'a, D: Dim> {
    /// The particles, in storage order (with ghosts in a split run).
    pub particles: &'a Particles<D>,
    /// The velocities in the friction of this evaluation (the predicted ones, with a
    /// prediction), in storage order.
    pub velocities: &'a [D::Vector],
    /// The spins in the friction of this evaluation.
    pub spins: &'a [D::Spin],
    /// The pair noise of this evaluation.
    pub noise: NoiseSource,
    /// The time of the current positions.
    pub time: f64,
    /// The box.
    pub sim_box: &'a SimBox<D>,
    /// The step whose forces these are.
    pub step: u64,
    /// This process's part of a split run, if it is one (whose particles it owns:
    /// [`Decomposition::owns`]).
    pub decomposition: Option<&'a Decomposition>,
}

/// A force on the particles other than the pair interaction.
pub trait ForceTerm<D: Dim>: Send + Sync {
    /// Add this term's forces and torques to `forces` and `torques` (storage order);
    /// and, when `virial` is given, its conservative virial `Σ r ⊗ F` and potential
    /// energy, over the particles this process owns. A force that no particle exerts,
    /// such as a body force, adds no virial: its work is not a pressure.
    fn add(
        &self,
        input: &TermInput<'_, D>,
        forces: &mut [D::Vector],
        torques: &mut [D::Spin],
        virial: Option<&mut ExactVirial>,
    );

    /// Add this term's share of each particle's virial to `stress` (storage order),
    /// as the pair loop adds `½ Σ_j r_ij ⊗ F_ij`, for the stress profiles: the shares
    /// of all the particles add up to the virial that [`ForceTerm::add`] adds. None by
    /// default (a force that no particle exerts has no virial).
    fn add_particle_stress(&self, _input: &TermInput<'_, D>, _stress: &mut [Tensor]) {}

    /// Whether the term ever adds a torque (the evaluations then zero the torques
    /// before the pair loop, even where every pair is central).
    fn exerts_torques(&self) -> bool {
        false
    }

    /// What went wrong in the last evaluation that made the forces not finite, in
    /// the user's words (a bond stretched past its largest extension), if anything.
    fn failure(&self) -> Option<String> {
        None
    }
}

/// External forces on the particles, added to the pair forces at every evaluation.
///
/// * A constant body force per type (gravity, a pressure gradient).
/// * The periodic Poiseuille set-up (Backer et al., J. Chem. Phys. 122, 154503
///   (2005)): `+g x̂` on every particle with `y < L_y/2` and `-g x̂` on the others, so
///   that the total force is zero on average and the two halves of the box carry
///   opposite parabolic flows.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ExternalForces<D: Dim> {
    /// The body force on each particle of each type (empty: none).
    pub per_type: Vec<D::Vector>,
    /// The periodic Poiseuille force g along x (0: none).
    pub poiseuille: f64,
}

impl<D: Dim> ExternalForces<D> {
    /// Whether there is no external force.
    pub fn is_none(&self) -> bool {
        self.poiseuille == 0.0 && self.per_type.iter().all(|f| *f == D::Vector::zero())
    }

    /// The external force on a particle of type `t` at height `y` in a box of height
    /// `ly`.
    #[inline(always)]
    pub fn on(&self, t: usize, y: f64, ly: f64) -> D::Vector {
        let mut f = self.per_type.get(t).copied().unwrap_or(D::Vector::zero());
        if self.poiseuille != 0.0 {
            f[0] += if y < 0.5 * ly {
                self.poiseuille
            } else {
                -self.poiseuille
            };
        }
        f
    }
}

impl<D: Dim> ForceTerm<D> for ExternalForces<D> {
    fn add(&self, input: &TermInput<'_, D>, forces: &mut [D::Vector], _: &mut [D::Spin], _: Option<&mut ExactVirial>) {
        if self.is_none() {
            return;
        }
        let ly = input.sim_box.lengths[1];
        let p = input.particles;
        forces.par_chunks_mut(CHUNK).enumerate().for_each(|(c, fs)| {
            for (k, f) in fs.iter_mut().enumerate() {
                let i = c * CHUNK + k;
                *f += self.on(p.types[i] as usize, p.positions[i][1], ly);
            }
        });
    }
}
