//! Initial states: where the particles of a run come from at step 0. A provider
//! makes the particles of a model in a box, `counts[t]` of each type, with tags
//! 0..N in storage order; [`RandomPlacement`] is the one a configuration gets today,
//! and states read from files or built on lattices join it as providers of their own.

use crate::boundary::SimBox;
use crate::math::{Dim, VectorOps};
use crate::model::Model;
use crate::rng::{Rng, Stream};
use crate::state::Particles;

/// A source of the particles of a new run.
pub trait InitialState<D: Dim> {
    /// The particles of `model` in `sim_box`, `counts[t]` of type t; an error names
    /// what does not fit (a file's particle that is not in the box, say).
    fn particles(&self, model: &Model, sim_box: &SimBox<D>, counts: &[usize]) -> Result<Particles<D>, String>;
}

/// Uniformly random positions, Maxwell–Boltzmann velocities and spins
/// ([`random_particles`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RandomPlacement {
    /// The seed of the run.
    pub seed: u64,
}

impl<D: Dim> InitialState<D> for RandomPlacement {
    fn particles(&self, model: &Model, sim_box: &SimBox<D>, counts: &[usize]) -> Result<Particles<D>, String> {
        Ok(random_particles(model, sim_box, counts, self.seed))
    }
}

/// Particles at uniformly random positions in the box with Maxwell–Boltzmann
/// velocities and spins at `kt` (zero total momentum; plus the streaming profile
/// under Lees–Edwards shear), `counts[t]` of each type
/// (types assigned in tag order). Every number comes from its own stream of
/// `seed`, keyed by tag.
pub fn random_particles<D: Dim>(model: &Model, sim_box: &SimBox<D>, counts: &[usize], seed: u64) -> Particles<D> {
    let n: usize = counts.iter().sum();
    let mut p = Particles::<D>::new(n);
    let mut t = 0;
    let mut left = counts.first().copied().unwrap_or(0);
    for i in 0..n {
        while left == 0 {
            t += 1;
            left = counts[t];
        }
        p.types[i] = t as u32;
        left -= 1;
    }
    let pos_rng = Rng::new(seed, Stream::InitialPositions);
    let vel_rng = Rng::new(seed, Stream::InitialVelocities);
    let kt = model.kt;
    for i in 0..n {
        let tag = i as u32;
        let u = pos_rng.particle_uniforms(0, 0, 0, tag);
        for k in 0..D::D {
            p.positions[i][k] = u[k] * sim_box.lengths[k];
        }
        let ty = &model.types[p.types[i] as usize];
        let xv = vel_rng.particle_normals(0, 0, 0, tag);
        let sv = (kt / ty.mass).sqrt();
        for k in 0..D::D {
            p.velocities[i][k] = sv * xv[k];
        }
        if let Some(inertia) = ty.inertia {
            let xw = vel_rng.particle_normals(0, 1, 0, tag);
            let sw = (kt / inertia).sqrt();
            for k in 0..D::SPIN_DOF {
                p.spins[i][k] = sw * xw[k];
            }
        }
    }
    // Remove the centre-of-mass velocity.
    let mut mom = D::Vector::zero();
    let mut mass = 0.0;
    for i in 0..n {
        let m = model.types[p.types[i] as usize].mass;
        mom += p.velocities[i] * m;
        mass += m;
    }
    if mass > 0.0 {
        let vcm = mom * (1.0 / mass);
        for v in &mut p.velocities {
            *v -= vcm;
        }
    }
    // Under Lees–Edwards shear, start in the steady streaming profile.
    if sim_box.is_sheared() {
        for (v, x) in p.velocities.iter_mut().zip(&p.positions) {
            v[0] += sim_box.streaming_velocity(x[1]);
        }
    }
    p
}
