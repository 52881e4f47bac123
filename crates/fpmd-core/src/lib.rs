//! # fpmd-core: the fluid particle model of Español
//!
//! The physics core of fpmd (no C dependencies): mesoscopic fluid particles with
//! position, velocity and spin, interacting through a soft conservative force, a
//! non-central friction coupling velocities and spins, and a tensorial thermal noise
//! tied to the friction by the fluctuation–dissipation theorem (P. Español,
//! Europhys. Lett. 39, 605 (1997)). Dissipative particle dynamics (DPD) and transverse
//! DPD are special cases.
//!
//! * [`math`]: vectors, and the dimension as a type ([`math::D2`], [`math::D3`]);
//! * [`model`]: weight functions, the three ways of stating a model, the pair terms;
//! * [`rng`]: counter-based random numbers (Philox4x32-10);
//! * [`state`]: the particles, and where those of a new run come from
//!   ([`state::initial`]); [`boundary`]: the box, periodic, open or sheared;
//! * [`neighbor`]: the cell list and its blocks of pairs;
//! * [`forces`]: the loop over pairs, and the force terms beside it;
//!   [`integrate`]: the integrators; [`simulation`]: the state that they step;
//! * [`domain`]: a box split between processes; [`threads`]: the threads of one;
//! * [`exact`]: sums that do not depend on their order; [`virial`]: the pair virial
//!   tensor;
//! * [`observe`]: temperatures, pressure tensor, momenta; [`stats`]: block averages;
//! * [`walls`]: solid walls of frozen particles, with bounce-back.
//!
//! A minimal run, Groot–Warren DPD in 3D:
//!
//! ```
//! use fpmd_core::prelude::*;
//! let dpd = PairSpec {
//!     types: (0, 0),
//!     cutoff: 1.0,
//!     conservative: Conservative::Dpd { a: 25.0 },
//!     dissipation: Dissipation::Friction {
//!         gamma_par: 4.5, gamma_perp: 0.0,
//!         weight_par: Weight::Power { s: 2.0 }, weight_perp: Weight::Power { s: 2.0 },
//!     },
//! };
//! let spec = ModelSpec {
//!     dimension: 3, kt: 1.0, number_density: 3.0,
//!     types: vec![ParticleType { name: "fluid".into(), mass: 1.0, inertia: None }],
//!     pairs: vec![dpd],
//! };
//! let model = Model::new(&spec).unwrap();
//! let sim_box = SimBox::<D3>::new(Vect([4.0, 4.0, 4.0]), [true; 3]);
//! let particles = random_particles(&model, &sim_box, &[192], 7);
//! let settings = Settings {
//!     timestep: 0.04, integrator: Integrator::DpdVelocityVerlet { lambda: 0.5 },
//!     noise_form: NoiseForm::Projected, seed: 7,
//! };
//! let mut sim = Simulation::new(model, sim_box, particles, settings);
//! sim.run(100).unwrap();
//! let t = sim.thermo();
//! assert!(t.temperature > 0.8 && t.temperature < 1.2);
//! ```
#![warn(missing_docs)]

pub mod bodies;
pub mod boundary;
pub mod domain;
pub mod equilibrate;
pub mod exact;
pub mod forces;
pub mod integrate;
pub mod math;
pub mod model;
pub mod neighbor;
pub mod observe;
pub mod rng;
pub mod simulation;
pub mod solid;
pub mod state;
pub mod stats;
pub mod threads;
pub mod virial;
pub mod walls;

/// The names most programs need.
pub mod prelude {
    pub use crate::boundary::SimBox;
    pub use crate::forces::term::ExternalForces;
    pub use crate::integrate::{Integrator, RunError, SplitOrder};
    pub use crate::math::{Dim, Vect, VectorOps, D2, D3};
    pub use crate::model::{
        Amplitude, Conservative, Dissipation, Model, ModelSpec, NoiseForm, PairSpec, ParticleType, Weight,
        WeightFunction,
    };
    pub use crate::observe::Thermo;
    pub use crate::simulation::{Settings, Simulation, Snapshot};
    pub use crate::state::initial::random_particles;
    pub use crate::state::Particles;
}
