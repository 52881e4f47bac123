//! `[initial]`: where the particles of a new run come from. `kind = "random"` (the
//! default: [`fpmd_core::state::initial::RandomPlacement`]) or `kind = "file"`: a state read
//! from a LAMMPS data file, a GSD frame or an extended-XYZ frame ([`crate::files`]).
//!
//! A file's box and particle count fill what `[system]` leaves out, and each type's
//! count where `[[types]]` gives none ([`complete`]); what the configuration does give
//! must agree with the file. [`FileState`] then reads the particles (rank 0 alone,
//! under MPI) and checks them against the model: type names, masses, counts, the box,
//! the dimension, finite numbers. Positions are wrapped into the box along periodic
//! axes (their image counts keep the unwrapped position) and refused outside it along
//! open ones. Velocities and spins stay as loaded; those the file lacks are drawn
//! from Maxwell–Boltzmann at kT as [`fpmd_core::state::initial::random_particles`] draws
//! them (the same streams, keyed by tag), spins of frozen types are zero. The
//! centre-of-mass velocity stays as loaded unless `remove_drift = true` (drawn
//! velocities have none). Tags follow the file's ids (LAMMPS atom ids; the order of
//! a GSD or XYZ frame, or its `id` column).

use crate::config::{Config, ConfigError, TypeConfig};
use crate::files::{self, Format, LoadedState, ReadOptions};
use crate::generate::{self, GenSpec, Generated, Lattice, RegionConfig};
use fpmd_core::boundary::SimBox;
use fpmd_core::math::Dim;
use fpmd_core::model::Model;
use fpmd_core::rng::{Rng, Stream};
use fpmd_core::state::initial::{add_streaming_profile, thermal_spin, thermal_velocity, InitialState, RandomPlacement};
use fpmd_core::state::Particles;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// `[initial]`.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct InitialConfig {
    /// "random" (default) or "file".
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kind: Option<String>,
    /// The file to read (relative to the configuration file's folder).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
    /// "lammps-data", "gsd" or "xyz" (default: from the file's extension).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub format: Option<String>,
    /// The frame of a GSD or XYZ file (0 the first; negative from the end; default -1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame: Option<i64>,
    /// A LAMMPS file's atom style, where its `Atoms` line does not name it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub atom_style: Option<String>,
    /// The type names of LAMMPS types 1, 2, ...
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub type_names: Option<Vec<String>>,
    /// Remove the centre-of-mass velocity of the loaded state (default false).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub remove_drift: Option<bool>,
    /// kind = "lattice": "sc" or "fcc" (default "fcc").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lattice: Option<String>,
    /// Regions that give their particles a type (kinds "random" and "lattice").
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub regions: Vec<RegionConfig>,
    /// The type of particles outside every region (default: the first type).
    #[serde(rename = "type", default, skip_serializing_if = "Option::is_none")]
    pub fill_type: Option<String>,
}

/// The resolved `[initial]`.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum InitialPlan {
    /// Random positions ([`RandomPlacement`]).
    #[default]
    Random,
    /// A state read from a file.
    File(FileSpec),
    /// Particles on a lattice, or at random with types placed by region.
    Generated(GenSpec),
}

/// A state to read.
#[derive(Clone, Debug, PartialEq)]
pub struct FileSpec {
    /// The file.
    pub path: PathBuf,
    /// Its format.
    pub format: Format,
    /// The frame (GSD, XYZ).
    pub frame: i64,
    /// LAMMPS specifics.
    pub options: ReadOptions,
    /// Whether to remove the centre-of-mass velocity.
    pub remove_drift: bool,
}

const LAMMPS_STYLES: [&str; 5] = ["atomic", "sphere", "molecular", "bond", "full"];

impl InitialConfig {
    /// Check `[initial]` against the types of a `d`-dimensional run; the plan of the run.
    pub fn resolve(&self, types: &[TypeConfig], d: usize) -> Result<InitialPlan, ConfigError> {
        let e = |m: String| Err(ConfigError(m));
        let kind = self
            .kind
            .as_deref()
            .unwrap_or(if self.file.is_some() { "file" } else { "random" });
        let file_keys = [
            ("file", self.file.is_some()),
            ("format", self.format.is_some()),
            ("frame", self.frame.is_some()),
            ("atom_style", self.atom_style.is_some()),
            ("type_names", self.type_names.is_some()),
            ("remove_drift", self.remove_drift.is_some()),
        ];
        let generated_keys = [
            ("lattice", self.lattice.is_some()),
            ("regions", !self.regions.is_empty()),
            ("type", self.fill_type.is_some()),
        ];
        let refuse = |keys: &[(&str, bool)], applies: &str| -> Result<(), ConfigError> {
            match keys.iter().find(|(_, given)| *given) {
                Some((k, _)) => Err(ConfigError(format!(
                    "initial.{k} applies to {applies} only, not to kind = \"{kind}\""
                ))),
                None => Ok(()),
            }
        };
        match kind {
            "random" | "lattice" => {
                refuse(&file_keys, "kind = \"file\"")?;
                let lattice = match (kind, self.lattice.as_deref()) {
                    ("random", Some(_)) => return e("initial.lattice applies to kind = \"lattice\" only".into()),
                    ("random", None) => None,
                    (_, None | Some("fcc")) => Some(Lattice::Fcc),
                    (_, Some("sc")) => Some(Lattice::Sc),
                    (_, Some(other)) => {
                        return e(format!(
                            "initial.lattice = \"{other}\": allowed are \"fcc\" (default; in 2D the centred square \
                             lattice) and \"sc\" (simple cubic; in 2D square)"
                        ))
                    }
                };
                if kind == "random" && self.regions.is_empty() {
                    refuse(&generated_keys, "regions")?;
                    return Ok(InitialPlan::Random);
                }
                let names: Vec<String> = types.iter().map(|t| t.name.clone()).collect();
                let regions = generate::resolve_regions(&self.regions, &names, d)?;
                let fill = match &self.fill_type {
                    None => 0,
                    Some(name) => match names.iter().position(|n| n == name) {
                        Some(t) => t,
                        None => {
                            return e(format!(
                                "initial.type = \"{name}\" is not a type; the types are {names:?}"
                            ))
                        }
                    },
                };
                Ok(InitialPlan::Generated(GenSpec { lattice, regions, fill }))
            }
            "file" => {
                refuse(&generated_keys, "kinds \"random\" and \"lattice\"")?;
                let Some(file) = &self.file else {
                    return e("initial.kind = \"file\" needs initial.file, the file to read".into());
                };
                let path = PathBuf::from(file);
                let format = match &self.format {
                    Some(w) => match Format::from_word(w) {
                        Some(f) => f,
                        None => {
                            return e(format!(
                                "initial.format = \"{w}\": allowed are \"lammps-data\", \"gsd\" and \"xyz\""
                            ))
                        }
                    },
                    None => match Format::from_extension(&path) {
                        Some(f) => f,
                        None => {
                            return e(format!(
                                "initial.file = \"{file}\": its extension does not say its format; give \
                                 initial.format = \"lammps-data\", \"gsd\" or \"xyz\""
                            ))
                        }
                    },
                };
                if format == Format::LammpsData && self.frame.is_some() {
                    return e(
                        "initial.frame applies to GSD and XYZ files only: a LAMMPS data file holds one state".into(),
                    );
                }
                if format != Format::LammpsData {
                    for (k, g) in [
                        ("atom_style", self.atom_style.is_some()),
                        ("type_names", self.type_names.is_some()),
                    ] {
                        if g {
                            return e(format!(
                                "initial.{k} applies to LAMMPS data files only ({} files name their types)",
                                format.word()
                            ));
                        }
                    }
                }
                if let Some(s) = &self.atom_style {
                    if !LAMMPS_STYLES.contains(&s.as_str()) {
                        return e(format!("initial.atom_style = \"{s}\": allowed are {LAMMPS_STYLES:?}"));
                    }
                }
                if let Some(names) = &self.type_names {
                    for (k, name) in names.iter().enumerate() {
                        if !types.iter().any(|t| &t.name == name) {
                            let all: Vec<&str> = types.iter().map(|t| t.name.as_str()).collect();
                            return e(format!(
                                "initial.type_names[{k}] = \"{name}\" is not a type; the types are {all:?}"
                            ));
                        }
                    }
                }
                Ok(InitialPlan::File(FileSpec {
                    path,
                    format,
                    frame: self.frame.unwrap_or(-1),
                    options: ReadOptions {
                        atom_style: self.atom_style.clone(),
                        type_names: self.type_names.clone(),
                    },
                    remove_drift: self.remove_drift.unwrap_or(false),
                }))
            }
            other => e(format!(
                "initial.kind = \"{other}\": allowed are \"random\" (default), \"lattice\" and \"file\""
            )),
        }
    }
}

/// The configuration's type of each of the file's types: by name; a LAMMPS type left
/// unnamed (its name is its number) is the configuration's type of that place.
pub fn type_map(state: &LoadedState, types: &[String]) -> Result<Vec<usize>, String> {
    let counts = state.type_counts();
    state
        .type_names
        .iter()
        .enumerate()
        .map(|(k, name)| {
            if let Some(t) = types.iter().position(|t| t == name) {
                return Ok(t);
            }
            if *name == (k + 1).to_string() && k < types.len() {
                return Ok(k);
            }
            if counts[k] == 0 {
                // A type with no particle need not be known (LAMMPS files list them all).
                return Ok(usize::MAX);
            }
            Err(format!(
                "{}: its type \"{name}\" is not one of the configuration's types {types:?}; name the file's \
                 types as the configuration does (for a LAMMPS file: initial.type_names, or `# name` \
                 comments after the Masses lines)",
                state.source
            ))
        })
        .collect()
}

fn type_names(config: &Config) -> Vec<String> {
    config.types.iter().map(|t| t.name.clone()).collect()
}

/// The configuration with what `[initial]`'s file gives filled in: the file's path
/// relative to `base` (the configuration file's folder), `system.box` and
/// `system.particles` where left out, and the count of each type that has neither
/// count nor fraction. A configuration without a file comes back as it is.
pub fn complete(config: &Config, base: &Path) -> Result<Config, ConfigError> {
    let mut c = config.clone();
    let Some(initial) = &mut c.initial else { return Ok(c) };
    let d = config.system.dimension;
    let plan = initial.resolve(&config.types, d)?;
    if let InitialPlan::Generated(spec) = &plan {
        complete_regions(&mut c, spec)?;
        return Ok(c);
    }
    let InitialPlan::File(spec) = plan else { return Ok(c) };
    let path = base.join(&spec.path);
    initial.file = Some(path.display().to_string());
    let state = files::read_state(&path, spec.format, spec.frame, &spec.options).map_err(ConfigError)?;
    check_dimension(&state, d).map_err(ConfigError)?;
    if c.system.box_lengths.is_empty() {
        c.system.box_lengths = state.lengths[..d.min(3)].to_vec();
    }
    if c.system.particles.is_none() && c.system.number_density.is_none() {
        c.system.particles = Some(state.particles.len() as u64);
    }
    let names = type_names(config);
    let map = type_map(&state, &names).map_err(ConfigError)?;
    let mut per_type = vec![0u64; names.len()];
    for (k, &n) in state.type_counts().iter().enumerate() {
        if map[k] != usize::MAX {
            per_type[map[k]] += n as u64;
        }
    }
    for (t, ty) in c.types.iter_mut().enumerate() {
        if ty.count.is_none() && ty.fraction.is_none() && names.len() > 1 {
            ty.count = Some(per_type[t]);
        }
    }
    Ok(c)
}

/// Fill each type's count with the particles the regions give it; a count or
/// fraction the configuration gives must be that. A configuration whose box or count
/// is not valid is left for [`Config::resolve`] to refuse.
fn complete_regions(c: &mut Config, spec: &GenSpec) -> Result<(), ConfigError> {
    let s = &c.system;
    if spec.regions.is_empty() || s.box_lengths.len() != s.dimension || c.types.len() < 2 {
        return Ok(());
    }
    let volume: f64 = s.box_lengths.iter().product();
    let n = match (s.particles, s.number_density) {
        (Some(n), None) => n as usize,
        (None, Some(rho)) if rho > 0.0 && (rho * volume).is_finite() => (rho * volume).round() as usize,
        _ => return Ok(()),
    };
    if n as u64 > u32::MAX as u64 {
        return Ok(());
    }
    // The boundaries, for spheres across a periodic edge (a configuration that does
    // not resolve keeps its counts, and fails later with its own message).
    let Ok(resolved) = c.resolve() else { return Ok(()) };
    let periodic = resolved.periodic;
    let s = &c.system;
    let x = generate::positions(spec.lattice, &s.box_lengths, n, s.seed);
    let t = generate::types(spec, &x, &s.box_lengths, &periodic, &[]);
    let counts = generate::region_counts(&t, c.types.len());
    for (k, (ty, count)) in resolved.counts.iter().zip(&counts).enumerate() {
        let given = &c.types[k];
        if (given.count.is_some() || given.fraction.is_some()) && ty != count {
            return Err(ConfigError(format!(
                "initial.regions give type \"{}\" {count} particles, types[{k}] {ty} (its count or fraction): \
                 leave count and fraction out, and the regions decide",
                given.name
            )));
        }
    }
    for (ty, count) in c.types.iter_mut().zip(counts) {
        ty.count = Some(count as u64);
        ty.fraction = None;
    }
    Ok(())
}

/// Where the particles of a new run come from.
pub enum Provider {
    /// At random.
    Random(RandomPlacement),
    /// From a file.
    File(FileState),
    /// On a lattice, or by region.
    Generated(Generated),
}

impl<D: Dim> InitialState<D> for Provider {
    fn particles(&self, model: &Model, sim_box: &SimBox<D>, counts: &[usize]) -> Result<Particles<D>, String> {
        match self {
            Provider::Random(r) => r.particles(model, sim_box, counts),
            Provider::File(f) => f.particles(model, sim_box, counts),
            Provider::Generated(g) => g.particles(model, sim_box, counts),
        }
    }
}

/// A state read from a file ([`crate::files`]), checked and converted.
pub struct FileState {
    /// What to read.
    pub spec: FileSpec,
    /// The run's seed (for velocities and spins the file lacks).
    pub seed: u64,
}

/// Whether `a` and `b` agree to `tol` relative.
fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * a.abs().max(b.abs())
}

impl<D: Dim> InitialState<D> for FileState {
    fn particles(&self, model: &Model, sim_box: &SimBox<D>, counts: &[usize]) -> Result<Particles<D>, String> {
        let s = &self.spec;
        let state = files::read_state(&s.path, s.format, s.frame, &s.options)?;
        convert(&state, model, sim_box, counts, self.seed, s.remove_drift)
    }
}

/// A 2D state starts a 2D run only, a 3D state a 3D run.
fn check_dimension(state: &LoadedState, d: usize) -> Result<(), String> {
    let src = &state.source;
    if state.dimension == 2 && d == 3 {
        return Err(format!(
            "{src}: a 2D state (every particle at z = 0, or GSD dimensions = 2) cannot start a 3D run \
             (system.dimension = 3)"
        ));
    }
    if state.dimension == 3 && d == 2 {
        let culprit = state
            .particles
            .iter()
            .find(|p| p.position[2] != 0.0 || p.velocity.is_some_and(|v| v[2] != 0.0));
        return Err(match culprit {
            Some(p) => format!(
                "{src}, {}: z = {}, v_z = {}: a 3D state cannot start a 2D run (system.dimension = 2), whose \
                 particles lie at z = 0",
                p.place,
                p.position[2],
                p.velocity.map_or(0.0, |v| v[2])
            ),
            None => format!("{src}: the file is 3D (its dimensions say so); the run is 2D (system.dimension = 2)"),
        });
    }
    Ok(())
}

/// The particles of `state`, checked against the model, box and counts.
pub fn convert<D: Dim>(
    state: &LoadedState,
    model: &Model,
    sim_box: &SimBox<D>,
    counts: &[usize],
    seed: u64,
    remove_drift: bool,
) -> Result<Particles<D>, String> {
    check_dimension(state, D::D)?;
    let src = &state.source;
    let d = D::D;
    let tol = if state.single_precision { 2e-6 } else { 1e-9 };
    // The box.
    for k in 0..d {
        if !close(state.lengths[k], sim_box.lengths[k], tol) {
            let file: Vec<f64> = state.lengths[..d].to_vec();
            let conf: Vec<f64> = (0..d).map(|a| sim_box.lengths[a]).collect();
            return Err(format!(
                "the box of {src} is {file:?}, system.box is {conf:?}: leave system.box out to take the file's, \
                 or make them agree"
            ));
        }
    }
    let names: Vec<String> = model.types.iter().map(|t| t.name.clone()).collect();
    let map = type_map(state, &names)?;
    // Masses: per type (LAMMPS Masses), then per particle.
    for (k, m) in state.type_masses.iter().enumerate() {
        if let (Some(m), Some(&t)) = (m, map.get(k)) {
            if t != usize::MAX && !close(*m, model.types[t].mass, tol) {
                return Err(format!(
                    "{src}: Masses gives type {} (\"{}\") mass {m}, the configuration's type \"{}\" has mass {} \
                     (types[{t}].mass)",
                    k + 1,
                    state.type_names[k],
                    names[t],
                    model.types[t].mass
                ));
            }
        }
    }
    let n = state.particles.len();
    let mut have = vec![0usize; names.len()];
    for p in &state.particles {
        have[map[p.type_index]] += 1;
    }
    let want: usize = counts.iter().sum();
    if n != want {
        return Err(format!(
            "{src} holds {n} particles, the configuration {want} (system.particles or number_density × \
             volume): leave them out to take the file's count, or make them agree"
        ));
    }
    for (t, (&h, &c)) in have.iter().zip(counts).enumerate() {
        if h != c {
            return Err(format!(
                "{src} holds {h} particles of type \"{}\", the configuration {c} (types[{t}].count or \
                 fraction): leave count and fraction out to take the file's, or make them agree",
                names[t]
            ));
        }
    }
    let mut p = Particles::<D>::new(n);
    let vel_rng = Rng::new(seed, Stream::InitialVelocities);
    let all_velocities = state.particles.iter().all(|q| q.velocity.is_some());
    for (i, q) in state.particles.iter().enumerate() {
        let at = || format!("{src}, {}", q.place);
        let t = map[q.type_index];
        let ty = &model.types[t];
        p.types[i] = t as u32;
        if let Some(m) = q.mass {
            if !close(m, ty.mass, tol) {
                return Err(format!(
                    "{}: mass {m} for a particle of type \"{}\", whose mass in the configuration is {} \
                     (types[{t}].mass)",
                    at(),
                    ty.name,
                    ty.mass
                ));
            }
        }
        let finite = |v: &[f64; 3], what: &str| {
            if v.iter().all(|x| x.is_finite()) {
                Ok(())
            } else {
                Err(format!("{}: its {what} {v:?} is not finite", at()))
            }
        };
        finite(&q.position, "position")?;
        let mut x = [0.0; 3];
        for k in 0..d {
            x[k] = q.position[k] - state.lower[k];
            let l = sim_box.lengths[k];
            if !sim_box.periodic[k] && !(0.0..=l).contains(&x[k]) {
                return Err(format!(
                    "{}: {} = {} lies outside the box ({} to {}) along the open axis {}; fpmd refuses it \
                     (along periodic axes positions are wrapped)",
                    at(),
                    ["x", "y", "z"][k],
                    q.position[k],
                    state.lower[k],
                    state.lower[k] + l,
                    ["x", "y", "z"][k]
                ));
            }
        }
        p.positions[i] = D::vector_from_xyz(x);
        p.images[i] = [q.image[0], q.image[1], if d == 2 { 0 } else { q.image[2] }];
        let tag = i as u32;
        match q.velocity {
            Some(v) => {
                finite(&v, "velocity")?;
                let scale = if state.momenta_unscaled { 1.0 / ty.mass } else { 1.0 };
                p.velocities[i] = D::vector_from_xyz([v[0] * scale, v[1] * scale, v[2] * scale]);
            }
            None => p.velocities[i] = thermal_velocity::<D>(&vel_rng, model.kt, ty.mass, tag),
        }
        if let Some(inertia) = ty.inertia {
            match q.spin {
                Some(w) => {
                    finite(&w, "spin")?;
                    if d == 2 && (w[0] != 0.0 || w[1] != 0.0) {
                        return Err(format!(
                            "{}: spin {w:?}: a 2D run's spin is ω_z alone (ω_x = ω_y = 0)",
                            at()
                        ));
                    }
                    p.spins[i] = D::spin_from_xyz(w);
                }
                None => p.spins[i] = thermal_spin::<D>(&vel_rng, model.kt, inertia, tag),
            }
        }
    }
    // Drawn velocities carry no drift; loaded ones keep theirs unless asked.
    if !all_velocities || remove_drift {
        fpmd_core::state::initial::remove_drift(model, &mut p);
        if !all_velocities {
            add_streaming_profile(sim_box, &mut p);
        }
    }
    Ok(p)
}
