//! # fpmd-io: configuration, outputs and checkpoints
//!
//! * [`config`]: the versioned TOML configuration and its validation;
//! * [`initial`]: where a run's particles come from; [`files`]: the LAMMPS data, GSD
//!   and extended-XYZ files read and written;
//! * [`thermo`]: `thermo.csv`; [`xyz`]: extended-XYZ trajectories;
//! * [`checkpoint`]: exact, atomic, checksummed checkpoints; [`outputs`]: the
//!   append-only outputs, bound to their checkpoint by a fingerprint;
//! * [`run`]: the run loop of the command and of Python, and the writers it hands
//!   each step to;
//! * [`polymers`]: bonded chains: their topology, layout and force term;
//! * [`summary`]: `summary.json`, means and standard errors of the thermo columns;
//! * [`measure`]: the measurements of `[analysis]` (profiles, correlation functions,
//!   viscosities, g(r)), sampled during a run and written as CSV, PNG and summary
//!   entries.
#![warn(missing_docs)]

pub mod checkpoint;
pub mod compat;
pub mod config;
pub mod files;
pub mod generate;
pub mod initial;
pub mod measure;
pub mod outputs;
pub mod polymers;
pub mod run;
pub mod setup;
pub mod summary;
pub mod thermo;
pub mod xyz;
