//! The loop over pairs: forces, torques and (on request) the virial.
//!
//! Generic over the dimension and monomorphised, with the pair formula of
//! [`crate::model::pair_force`] inlined. Each particle sums its own pair terms in its
//! neighbour-list order, in parallel over fixed chunks of particles; the virial and
//! the potential energy are summed per chunk and then over chunks in order, so the
//! result is bit-identical for any number of threads.

use crate::math::{Dim, VectorOps};
use crate::model::{pair_force, pair_torque, Model, NoiseSource};
use crate::neighbor::{NeighborList, CHUNK};
use crate::system::{Particles, SimBox};
use rayon::prelude::*;

/// A 3×3 tensor (the first D×D entries are used).
pub type Tensor = [[f64; 3]; 3];

/// The pair virial `Σ_pairs r_ij ⊗ F_ij`, split by force, and the potential energy.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Virial {
    /// Conservative part.
    pub conservative: Tensor,
    /// Dissipative (friction) part.
    pub dissipative: Tensor,
    /// Random part.
    pub random: Tensor,
    /// `Σ_pairs V(r_ij)`.
    pub potential_energy: f64,
}

impl Virial {
    fn add(&mut self, o: &Virial) {
        for a in 0..3 {
            for b in 0..3 {
                self.conservative[a][b] += o.conservative[a][b];
                self.dissipative[a][b] += o.dissipative[a][b];
                self.random[a][b] += o.random[a][b];
            }
        }
        self.potential_energy += o.potential_energy;
    }
}

#[inline(always)]
fn outer_add<D: Dim>(t: &mut Tensor, r: D::Vector, f: D::Vector, w: f64) {
    for a in 0..D::D {
        for b in 0..D::D {
            t[a][b] += w * r[a] * f[b];
        }
    }
}

/// What one evaluation of the pair forces needs besides the particles.
pub struct ForceInput<'a, D: Dim> {
    /// The resolved model.
    pub model: &'a Model,
    /// The box.
    pub sim_box: &'a SimBox<D>,
    /// The neighbour list (built for the current storage order).
    pub neighbors: &'a NeighborList<D>,
    /// The velocities to use in the friction (predicted velocities in DPD-VV).
    pub velocities: &'a [D::Vector],
    /// The spins to use in the friction.
    pub spins: &'a [D::Spin],
    /// The random numbers.
    pub noise: NoiseSource,
    /// Only the conservative force (the pair-split integrator treats friction and
    /// noise separately); torques are then zero.
    pub conservative_only: bool,
}

/// Compute the force and torque on every particle into `forces` and `torques`;
/// return the virial if `want_virial`.
pub fn compute_forces<D: Dim>(
    input: &ForceInput<'_, D>,
    particles: &Particles<D>,
    forces: &mut [D::Vector],
    torques: &mut [D::Spin],
    want_virial: bool,
) -> Option<Virial> {
    let parts: Vec<Virial> = forces
        .par_chunks_mut(CHUNK)
        .zip(torques.par_chunks_mut(CHUNK))
        .enumerate()
        .map(|(c, (fch, tch))| {
            let mut vir = Virial::default();
            for k in 0..fch.len() {
                let i = c * CHUNK + k;
                let (f, t) = if want_virial {
                    particle_forces::<D, true>(input, particles, i, &mut vir)
                } else {
                    particle_forces::<D, false>(input, particles, i, &mut vir)
                };
                fch[k] = f;
                tch[k] = t;
            }
            vir
        })
        .collect();
    if !want_virial {
        return None;
    }
    let mut total = Virial::default();
    for p in &parts {
        total.add(p);
    }
    Some(total)
}

#[inline(always)]
fn particle_forces<D: Dim, const VIRIAL: bool>(
    input: &ForceInput<'_, D>,
    p: &Particles<D>,
    i: usize,
    vir: &mut Virial,
) -> (D::Vector, D::Spin) {
    let ri = p.positions[i];
    let vi = input.velocities[i];
    let wi = input.spins[i];
    let ti = p.types[i] as usize;
    let tagi = p.tags[i];
    let mut f = D::Vector::zero();
    let mut tq = D::Spin::zero();
    for &j in input.neighbors.of(i) {
        let j = j as usize;
        let rij = input.sim_box.minimum_image(ri - p.positions[j]);
        let r2 = rij.dot(rij);
        let pm = input.model.pair(ti, p.types[j] as usize);
        if r2 >= pm.cutoff * pm.cutoff || r2 == 0.0 {
            continue;
        }
        if input.conservative_only {
            let r = r2.sqrt();
            let fc = rij * (pm.conservative.force.value(r, pm.cutoff) / r);
            f += fc;
            if VIRIAL {
                outer_add::<D>(&mut vir.conservative, rij, fc, 0.5);
                vir.potential_energy += 0.5 * pm.potential(r);
            }
            continue;
        }
        let terms = pair_force::<D>(
            pm,
            rij,
            r2,
            vi - input.velocities[j],
            wi + input.spins[j],
            &input.noise,
            tagi,
            p.tags[j],
        );
        let ft = terms.total();
        f += ft;
        tq += pair_torque::<D>(rij, ft);
        if VIRIAL {
            // Each pair is visited from both sides: half of r_ij ⊗ F_ij each time.
            outer_add::<D>(&mut vir.conservative, rij, terms.conservative, 0.5);
            outer_add::<D>(&mut vir.dissipative, rij, terms.dissipative, 0.5);
            outer_add::<D>(&mut vir.random, rij, terms.random, 0.5);
            vir.potential_energy += 0.5 * pm.potential(r2.sqrt());
        }
    }
    (f, tq)
}
