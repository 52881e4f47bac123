//! The files of the field, read and written: LAMMPS data files ([`lammps_data`]),
//! GSD in HOOMD-blue's schema ([`gsd`]) and extended XYZ ([`xyz_read`]; writing is
//! [`crate::xyz`]).
//!
//! A reader gives a [`LoadedState`]: the box and the particles as the file states
//! them, with the place of each particle in the file for the messages. [`crate::initial`]
//! checks it against the configuration and turns it into the particles of a run.

pub mod gsd;
pub mod lammps_data;
pub mod xyz_read;

use std::path::Path;

/// The formats a state can be read from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// A LAMMPS data file (`read_data`).
    LammpsData,
    /// GSD, HOOMD schema.
    Gsd,
    /// Extended XYZ (fpmd's trajectories, ASE, OVITO).
    Xyz,
}

impl Format {
    /// The configuration's word for the format.
    pub fn word(self) -> &'static str {
        match self {
            Format::LammpsData => "lammps-data",
            Format::Gsd => "gsd",
            Format::Xyz => "xyz",
        }
    }

    /// The format of a configuration word.
    pub fn from_word(w: &str) -> Option<Format> {
        match w {
            "lammps-data" => Some(Format::LammpsData),
            "gsd" => Some(Format::Gsd),
            "xyz" => Some(Format::Xyz),
            _ => None,
        }
    }

    /// The format a file name's extension implies, if any.
    pub fn from_extension(path: &Path) -> Option<Format> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "data" | "lmp" | "lammps" => Some(Format::LammpsData),
            "gsd" => Some(Format::Gsd),
            "xyz" | "extxyz" => Some(Format::Xyz),
            _ => None,
        }
    }
}

/// Where a particle stands in its file, for messages.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Place {
    /// A line of a text file (1-based), and the particle's id there.
    Line {
        /// The line.
        line: usize,
        /// The id the file gives it.
        id: u64,
    },
    /// The index of a particle in a binary frame (0-based).
    Index(usize),
}

impl std::fmt::Display for Place {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Place::Line { line, id } => write!(f, "line {line} (atom {id})"),
            Place::Index(i) => write!(f, "particle {i}"),
        }
    }
}

/// One particle as a file states it.
#[derive(Clone, Debug, PartialEq)]
pub struct LoadedParticle {
    /// Where it is in the file.
    pub place: Place,
    /// The file's id (LAMMPS atom id; the index in GSD and XYZ). Tags follow its order.
    pub id: u64,
    /// The index of its type in [`LoadedState::type_names`].
    pub type_index: usize,
    /// The position, in the file's frame (x, y, z; z = 0 in 2D).
    pub position: [f64; 3],
    /// The velocity, where the file gives one.
    pub velocity: Option<[f64; 3]>,
    /// The spin (angular velocity), where the file gives one.
    pub spin: Option<[f64; 3]>,
    /// The mass, where the file gives one per particle.
    pub mass: Option<f64>,
    /// The periodic images the position has crossed.
    pub image: [i32; 3],
}

/// A bond between two particles, by the file's ids: read from LAMMPS `Bonds` and GSD
/// `bonds/*` ([`crate::polymers`] makes them the run's bonds).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Bond {
    /// The bond type's name (or number, as text).
    pub kind: String,
    /// The two particles' ids.
    pub ids: [u64; 2],
}

/// An angle of three particles, by the file's ids, the vertex in the middle: read
/// from LAMMPS `Angles` and GSD `angles/*`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Angle {
    /// The angle type's name (or number, as text).
    pub kind: String,
    /// The three particles' ids: an end, the vertex, the other end.
    pub ids: [u64; 3],
}

/// A state read from a file.
#[derive(Clone, Debug, PartialEq)]
pub struct LoadedState {
    /// The file, and the frame where it has several ("run.gsd, frame 12").
    pub source: String,
    /// 2 when the file says so (GSD `dimensions`, or a LAMMPS/XYZ file whose particles
    /// all lie at z = 0), else 3.
    pub dimension: usize,
    /// The lower corner of the box in the file's coordinates.
    pub lower: [f64; 3],
    /// The box's edge lengths (Lz of a 2D file: whatever it states).
    pub lengths: [f64; 3],
    /// The type names, in the file's order; a particle's `type_index` points here.
    pub type_names: Vec<String>,
    /// A mass per type, where the file gives one per type (LAMMPS `Masses`).
    pub type_masses: Vec<Option<f64>>,
    /// Whether the file's numbers are float32 (GSD): comparisons allow for it.
    pub single_precision: bool,
    /// Whether the velocities are ASE momenta not yet divided by a mass (no mass
    /// column): the configuration's type mass divides them.
    pub momenta_unscaled: bool,
    /// The particles, in the file's order.
    pub particles: Vec<LoadedParticle>,
    /// The bonds.
    pub bonds: Vec<Bond>,
    /// The angles.
    pub angles: Vec<Angle>,
}

impl LoadedState {
    /// The particle count of each of the file's types.
    pub fn type_counts(&self) -> Vec<usize> {
        let mut c = vec![0; self.type_names.len()];
        for p in &self.particles {
            c[p.type_index] += 1;
        }
        c
    }
}

/// Read a state from `path` in `format`; `frame` picks a frame of a trajectory
/// (negative: from the end, -1 the last); `options` carries the LAMMPS specifics.
pub fn read_state(path: &Path, format: Format, frame: i64, options: &ReadOptions) -> Result<LoadedState, String> {
    match format {
        Format::LammpsData => {
            let text = read_text(path)?;
            lammps_data::parse(&text, &path.display().to_string(), options)
        }
        Format::Gsd => {
            let bytes = std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
            gsd::read_hoomd_frame(&bytes, &path.display().to_string(), frame)
        }
        Format::Xyz => {
            let text = read_text(path)?;
            xyz_read::parse(&text, &path.display().to_string(), frame)
        }
    }
}

/// What a reader needs beyond the file (LAMMPS: its atom style and type names).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReadOptions {
    /// The atom style, where the `Atoms` line does not name it.
    pub atom_style: Option<String>,
    /// The names of LAMMPS types 1, 2, ... (before the names in the file).
    pub type_names: Option<Vec<String>>,
}

fn read_text(path: &Path) -> Result<String, String> {
    std::fs::read_to_string(path).map_err(|e| format!("cannot read {}: {e}", path.display()))
}

/// Parse a number of a text file, naming the file, the line and what it is.
pub(crate) fn number(word: Option<&str>, what: &str, source: &str, line: usize) -> Result<f64, String> {
    let Some(w) = word else {
        return Err(format!("{source}, line {line}: the {what} is missing"));
    };
    let x: f64 = w
        .parse()
        .map_err(|_| format!("{source}, line {line}: the {what} \"{w}\" is not a number"))?;
    if !x.is_finite() {
        return Err(format!("{source}, line {line}: the {what} is {w}, not a finite number"));
    }
    Ok(x)
}

/// Parse an integer of a text file (see [`number`]).
pub(crate) fn integer(word: Option<&str>, what: &str, source: &str, line: usize) -> Result<i64, String> {
    let Some(w) = word else {
        return Err(format!("{source}, line {line}: the {what} is missing"));
    };
    w.parse()
        .map_err(|_| format!("{source}, line {line}: the {what} \"{w}\" is not an integer"))
}

/// The state of a simulation in tag order, as three-component arrays (z = 0 and
/// spins (0, 0, ω_z) in 2D): what the writers take.
pub struct TagOrdered {
    /// Type of each particle.
    pub types: Vec<u32>,
    /// Positions in [0, L) along periodic axes.
    pub positions: Vec<[f64; 3]>,
    /// Velocities.
    pub velocities: Vec<[f64; 3]>,
    /// Spins.
    pub spins: Vec<[f64; 3]>,
    /// Periodic images crossed.
    pub images: Vec<[i32; 3]>,
}

impl TagOrdered {
    /// The particles of `sim`, by tag.
    pub fn of<D: fpmd_core::math::Dim>(sim: &fpmd_core::simulation::Simulation<D>) -> Self {
        let p = &sim.particles;
        let order = p.index_by_tag();
        TagOrdered {
            types: order.iter().map(|&i| p.types[i]).collect(),
            positions: order.iter().map(|&i| D::vector_xyz(p.positions[i])).collect(),
            velocities: order.iter().map(|&i| D::vector_xyz(p.velocities[i])).collect(),
            spins: order.iter().map(|&i| D::spin_xyz(p.spins[i])).collect(),
            images: order.iter().map(|&i| p.images[i]).collect(),
        }
    }
}
