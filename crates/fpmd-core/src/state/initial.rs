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
        p.velocities[i] = thermal_velocity::<D>(&vel_rng, kt, ty.mass, tag);
        if let Some(inertia) = ty.inertia {
            p.spins[i] = thermal_spin::<D>(&vel_rng, kt, inertia, tag);
        }
    }
    remove_drift(model, &mut p);
    add_streaming_profile(sim_box, &mut p);
    p
}

/// A Maxwell–Boltzmann velocity at `kt` for a particle of mass `mass` and tag `tag`,
/// from `rng`, the stream of initial velocities (`Stream::InitialVelocities` of the
/// run's seed).
pub fn thermal_velocity<D: Dim>(rng: &Rng, kt: f64, mass: f64, tag: u32) -> D::Vector {
    let xv = rng.particle_normals(0, 0, 0, tag);
    let sv = (kt / mass).sqrt();
    let mut v = D::Vector::zero();
    for k in 0..D::D {
        v[k] = sv * xv[k];
    }
    v
}

/// A Maxwell–Boltzmann spin at `kt` for a particle of moment of inertia `inertia` and
/// tag `tag`, from the stream of [`thermal_velocity`] (other numbers of it).
pub fn thermal_spin<D: Dim>(rng: &Rng, kt: f64, inertia: f64, tag: u32) -> D::Spin {
    let xw = rng.particle_normals(0, 1, 0, tag);
    let sw = (kt / inertia).sqrt();
    let mut w = D::Spin::zero();
    for k in 0..D::SPIN_DOF {
        w[k] = sw * xw[k];
    }
    w
}

/// Remove the centre-of-mass velocity.
pub fn remove_drift<D: Dim>(model: &Model, p: &mut Particles<D>) {
    let mut mom = D::Vector::zero();
    let mut mass = 0.0;
    for i in 0..p.len() {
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
}

/// Under Lees–Edwards shear, add the steady streaming profile to the velocities.
pub fn add_streaming_profile<D: Dim>(sim_box: &SimBox<D>, p: &mut Particles<D>) {
    if sim_box.is_sheared() {
        for (v, x) in p.velocities.iter_mut().zip(&p.positions) {
            v[0] += sim_box.streaming_velocity(x[1]);
        }
    }
}
