//! # fpmd-analysis: measurements of fluid-particle-model runs
//!
//! Pure analysis code, fed one sample at a time during a run and finished at the end
//! into results with standard errors. Every accumulator is serialisable (serde), so
//! that a checkpoint can store it and a resumed run continues it exactly; every error
//! bar comes from block averaging over the run ([`blocks`], built on
//! [`fpmd_core::stats::block_average`]).
//!
//! * [`profile`]: profiles along an axis of density, velocity, spin, temperature and
//!   shear stress;
//! * [`correlation`]: time autocorrelation functions (velocity, spin, any signal),
//!   their decay times, and self-diffusion from the velocity autocorrelation;
//! * [`msd`]: mean-square displacement and self-diffusion from its slope;
//! * [`green_kubo`]: shear viscosity from the pressure-tensor autocorrelation;
//! * [`rdf`]: the radial distribution function g(r) with a cell list;
//! * [`fit`]: periodic Poiseuille and Lees–Edwards viscosities, linear fits;
//! * [`polymer`]: bond length, end-to-end distance and radius of gyration of chains;
//! * [`plot`]: PNG plots with an embedded font (no system libraries).
//!
//! Per-particle signals must come in a fixed particle order (tag order): the core
//! sorts its arrays by cell, so the caller passes them re-ordered by tag.
//!
//! A velocity profile across a 2D box, two slabs along y:
//!
//! ```
//! use fpmd_analysis::profile::{Masses, Profile, ProfileSample, ProfileSettings};
//! use fpmd_core::math::{Vect, D2};
//! use fpmd_core::boundary::SimBox;
//! let sim_box = SimBox::<D2>::new(Vect([4.0, 4.0]), [true; 3]);
//! let settings = ProfileSettings { axis: 1, nbins: 2, stress: false };
//! let mut profile = Profile::<D2>::new(settings).unwrap();
//! let positions = [Vect([1.0, 1.0]), Vect([3.0, 1.0]), Vect([1.0, 3.0]), Vect([3.0, 3.0])];
//! let velocities = [Vect([-0.5, 0.0]), Vect([-1.5, 0.0]), Vect([0.5, 0.0]), Vect([1.5, 0.0])];
//! let sample = ProfileSample {
//!     positions: &positions,
//!     velocities: &velocities,
//!     spins: &[Vect([0.0]); 4],
//!     masses: Masses::Uniform(1.0),
//!     stress: None,
//! };
//! profile.sample(&sim_box, &sample);
//! let p = profile.finish();
//! assert_eq!(p.velocity[0][0].mean, -1.0); // mean v_x of the slab y < 2
//! assert_eq!(p.density[1].mean, 0.25); // two particles on an area of 8
//! // Velocities ±0.5 about the slab mean: Σ m |v - u|² = 0.5 over D (N_b - 1) = 2.
//! assert_eq!(p.temperature[0].mean, 0.25);
//! ```
#![warn(missing_docs)]

pub mod blocks;
pub mod correlation;
pub mod fit;
pub mod green_kubo;
pub mod msd;
pub mod plot;
pub mod polymer;
pub mod profile;
pub mod rdf;

pub use fpmd_core::stats::Estimate;

use std::fmt;

/// A setting that cannot work, with a message that names it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SettingError(pub String);

impl fmt::Display for SettingError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for SettingError {}

/// Write a CSV table: a header line, then one row of numbers per line, numbers in
/// Rust's shortest round-trip form (as `thermo.csv`).
pub(crate) fn write_table<W: std::io::Write>(mut w: W, columns: &[String], rows: &[Vec<f64>]) -> std::io::Result<()> {
    writeln!(w, "{}", columns.join(","))?;
    for row in rows {
        let cells: Vec<String> = row.iter().map(|x| format!("{x}")).collect();
        writeln!(w, "{}", cells.join(","))?;
    }
    Ok(())
}

/// Axis names for columns.
pub(crate) const AXES: [&str; 3] = ["x", "y", "z"];

/// The means and standard errors of a list of estimates, as two vectors (for fits
/// and plots).
pub fn split_estimates(e: &[Estimate]) -> (Vec<f64>, Vec<f64>) {
    (e.iter().map(|x| x.mean).collect(), e.iter().map(|x| x.stderr).collect())
}
