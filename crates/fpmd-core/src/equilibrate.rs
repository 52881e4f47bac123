//! An equilibrated block of fluid: the structure that walls' frozen particles and
//! bodies' constituents are cut from ([`crate::walls::structure`] tiles it). It runs a
//! simulation of its own, so it sits above the simulation, and the walls are handed
//! it by their caller rather than naming it.

use crate::boundary::SimBox;
use crate::integrate::Integrator;
use crate::math::{Dim, VectorOps, D2, D3};
use crate::model::{Model, NoiseForm};
use crate::simulation::{Settings, Simulation};
use crate::state::initial::random_particles;

/// How long [`equilibrated_block`] runs, in the model's time unit: long enough that
/// every particle has moved several cutoffs from its random start (for Groot–Warren DPD,
/// D ≈ 0.3 r_c²/τ, so √(6 D t) ≈ 6 r_c) and the local structure, which forms within a
/// time unit, has lost every trace of the ideal gas it started as.
pub const BLOCK_TIME: f64 = 20.0;

/// The positions `[x, y, z]` (z = 0 in 2D) of `number_density · V` particles of type
/// `fluid_type`, `V` the volume of a periodic block of edges `lengths` (the first D of
/// them, D the model's dimension), after a run of [`BLOCK_TIME`] from uniformly random
/// positions and thermal velocities at the model's kT: the fluid's own self pair (the
/// model's pair of `fluid_type` with itself: conservative force, friction and noise),
/// integrated by dpd-vv at `timestep` (the run's: one the model is stable at), its
/// random numbers drawn from `seed` (< 2^56). Every position lies in `[0, lengths)`;
/// the order is that of the tags. The same arguments give the same positions, to the
/// bit, on any number of threads.
///
/// An error says why the block's run failed (a time step too long for the model).
///
/// ```
/// use fpmd_core::prelude::*;
/// use fpmd_core::equilibrate::equilibrated_block;
/// let dpd = PairSpec {
///     types: (0, 0),
///     cutoff: 1.0,
///     conservative: Conservative::Dpd { a: 25.0 },
///     dissipation: Dissipation::Friction {
///         gamma_par: 4.5, gamma_perp: 0.0,
///         weight_par: Weight::Power { s: 2.0 }, weight_perp: Weight::Power { s: 2.0 },
///     },
/// };
/// let spec = ModelSpec {
///     dimension: 3, kt: 1.0, number_density: 3.0,
///     types: vec![ParticleType { name: "fluid".into(), mass: 1.0, inertia: None }],
///     pairs: vec![dpd],
/// };
/// let model = Model::new(&spec).unwrap();
/// let block = equilibrated_block(&model, 0, 3.0, [4.0, 4.0, 4.0], 7, 0.04).unwrap();
/// assert_eq!(block.len(), 192);
/// assert!(block.iter().all(|p| p.iter().all(|&x| (0.0..4.0).contains(&x))));
/// ```
pub fn equilibrated_block(
    model: &Model,
    fluid_type: usize,
    number_density: f64,
    lengths: [f64; 3],
    seed: u64,
    timestep: f64,
) -> Result<Vec<[f64; 3]>, String> {
    match model.dimension {
        2 => block::<D2>(model, fluid_type, number_density, lengths, seed, timestep),
        _ => block::<D3>(model, fluid_type, number_density, lengths, seed, timestep),
    }
}

fn block<D: Dim>(
    model: &Model,
    fluid_type: usize,
    number_density: f64,
    lengths: [f64; 3],
    seed: u64,
    timestep: f64,
) -> Result<Vec<[f64; 3]>, String> {
    let mut edges = D::Vector::zero();
    for a in 0..D::D {
        edges[a] = lengths[a];
    }
    let sim_box = SimBox::<D>::new(edges, [true; 3]);
    let mut counts = vec![0; model.ntypes()];
    counts[fluid_type] = (number_density * sim_box.volume()).round() as usize;
    let particles = random_particles(model, &sim_box, &counts, seed);
    let settings = Settings {
        timestep,
        integrator: Integrator::DpdVelocityVerlet { lambda: 0.5 },
        noise_form: NoiseForm::Projected,
        seed,
    };
    let mut sim = Simulation::new(model.clone(), sim_box, particles, settings);
    let steps = (BLOCK_TIME / timestep).ceil() as u64;
    sim.run(steps)
        .map_err(|e| format!("the run that equilibrates the walls' frozen particles failed: {e}"))?;
    let p = &sim.particles;
    Ok(p.index_by_tag()
        .into_iter()
        .map(|i| {
            let x = D::vector_xyz(p.positions[i]);
            // The run wraps into [0, L); round-off may leave L itself.
            std::array::from_fn(|a| {
                if a < D::D && x[a] >= lengths[a] {
                    x[a] - lengths[a]
                } else {
                    x[a]
                }
            })
        })
        .collect())
}
