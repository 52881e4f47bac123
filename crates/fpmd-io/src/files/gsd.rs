//! GSD files (General Simulation Data, HOOMD-blue's format), written and read
//! natively: file layer version 2 (a 256-byte header, a list of names, data chunks
//! and an index of 32-byte entries sorted by frame then name id), HOOMD schema 1.4.
//!
//! Why native, not the `hoomd-gsd` crate: that crate needs Rust 1.95 (fpmd builds
//! with 1.87), and fpmd's resume must cut a trajectory back to a checkpoint so that
//! the file equals an unbroken run's byte for byte, which needs control of where
//! every block lies. The layout fpmd writes ([`Trajectory`]):
//!
//! ```text
//! header (256 bytes) | names | frame 0 | frame 1 | ... | index
//! ```
//!
//! The names are all written at creation; each frame's chunks follow in name order;
//! the index (and the header that points to it) is rewritten after the last frame at
//! every flush (each checkpoint and the end of the run). The bytes from the names to
//! the end of the last frame are therefore a stable prefix, which the checkpoint
//! records and a resume checks and cuts back to, rebuilding the index of the frames
//! kept from their known sizes.
//!
//! What fpmd writes, per frame: `configuration/step`, `particles/position`,
//! `particles/velocity`, `particles/image` and `log/particles/spin` (N×3 float32,
//! the angular velocity ω; ω_z alone is non-zero in 2D); in frame 0 also
//! `configuration/box`, `configuration/dimensions`, `particles/N`, `particles/types`,
//! `particles/typeid` and `particles/mass`, which later frames take from frame 0 as
//! the schema says. A run with bonds writes its topology in frame 0 (`bonds/N`,
//! `bonds/types`, `bonds/typeid`, `bonds/group` and the same for `angles/`, indices in
//! tag order); a run with rigid bodies writes their states in every frame as logged
//! quantities, one row per body, float64: `log/bodies/position` (the centre of mass,
//! not wrapped, in the HOOMD box's frame like the particles), `log/bodies/orientation`
//! (the quaternion w, x, y, z, body frame to space frame), `log/bodies/velocity`,
//! `log/bodies/angular_velocity`, `log/bodies/force` and `log/bodies/torque` (space
//! frame). The bodies are not particles of the file: readers of particles see the
//! fluid alone, and the gsd module reads the bodies as `frame.log["bodies/position"]`. Positions are those of the HOOMD box, centred on the origin:
//! fpmd's `x` in [0, L) is written as `x - L/2`. GSD stores float32: a state read
//! back agrees with the run's to float32 precision (about 6e-8 relative), not exactly.

use super::{Angle, Bond, LoadedParticle, LoadedState, Place};
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

const MAGIC: u64 = 0x65DF_65DF_65DF_65DF;
const HEADER: usize = 256;
const ENTRY: usize = 32;
/// The name list is allocated in segments of this many bytes.
const NAME_SEGMENT: usize = 64;
/// File layer 2.0.
const GSD_VERSION: u32 = 2 << 16;
/// HOOMD schema 1.4.
const SCHEMA_VERSION: u32 = (1 << 16) | 4;

/// GSD's data type codes.
mod kind {
    pub const U8: u8 = 1;
    pub const U16: u8 = 2;
    pub const U32: u8 = 3;
    pub const U64: u8 = 4;
    pub const I8: u8 = 5;
    pub const I16: u8 = 6;
    pub const I32: u8 = 7;
    pub const I64: u8 = 8;
    pub const F32: u8 = 9;
    pub const F64: u8 = 10;
    pub const CHAR: u8 = 11;
}

fn size_of(k: u8) -> Option<usize> {
    Some(match k {
        kind::U8 | kind::I8 | kind::CHAR => 1,
        kind::U16 | kind::I16 => 2,
        kind::U32 | kind::I32 | kind::F32 => 4,
        kind::U64 | kind::I64 | kind::F64 => 8,
        _ => return None,
    })
}

/// One index entry: an N×M array of `kind` at `location`, named `names[id]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Entry {
    frame: u64,
    n: u64,
    location: u64,
    m: u32,
    id: u16,
    kind: u8,
}

impl Entry {
    fn bytes(&self) -> u64 {
        self.n * self.m as u64 * size_of(self.kind).unwrap_or(0) as u64
    }

    fn encode(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.frame.to_le_bytes());
        out.extend_from_slice(&self.n.to_le_bytes());
        out.extend_from_slice(&(self.location as i64).to_le_bytes());
        out.extend_from_slice(&self.m.to_le_bytes());
        out.extend_from_slice(&self.id.to_le_bytes());
        out.push(self.kind);
        out.push(0);
    }
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes"))
}

/// A GSD file in memory, for reading.
pub struct GsdFile<'a> {
    bytes: &'a [u8],
    source: String,
    names: Vec<String>,
    index: Vec<Entry>,
}

impl<'a> GsdFile<'a> {
    /// Open the bytes of a GSD file named `source` (its header, names and index).
    pub fn open(bytes: &'a [u8], source: &str) -> Result<Self, String> {
        let bad = |what: &str| format!("{source}: {what}");
        if bytes.len() < HEADER || u64_at(bytes, 0) != MAGIC {
            return Err(bad("not a GSD file (no GSD header), or truncated"));
        }
        let index_at = u64_at(bytes, 8) as usize;
        let index_entries = u64_at(bytes, 16) as usize;
        let names_at = u64_at(bytes, 24) as usize;
        // The name list's size, in segments of 64 bytes (its names packed within).
        let names_len = (u64_at(bytes, 32) as usize).saturating_mul(NAME_SEGMENT);
        let version = u32_at(bytes, 44);
        if version >> 16 != 2 {
            return Err(bad(&format!(
                "GSD file layer {}.{} is not read by fpmd (version 2.x is); rewrite it with the gsd package ≥ 2",
                version >> 16,
                version & 0xffff
            )));
        }
        let schema = String::from_utf8_lossy(&bytes[112..176]);
        let schema = schema.trim_end_matches('\0');
        if schema != "hoomd" {
            return Err(bad(&format!("its schema is \"{schema}\", not HOOMD's (\"hoomd\")")));
        }
        let truncated = || bad("truncated: its index or names lie beyond the end of the file");
        let index_end = index_entries.checked_mul(ENTRY).and_then(|l| l.checked_add(index_at));
        let names_end = names_at.checked_add(names_len);
        if index_end.is_none_or(|e| e > bytes.len()) || names_end.is_none_or(|e| e > bytes.len()) {
            return Err(truncated());
        }
        let mut names = vec![];
        for name in bytes[names_at..names_at + names_len].split(|&c| c == 0) {
            if name.is_empty() {
                break;
            }
            names.push(String::from_utf8_lossy(name).into_owned());
        }
        let mut index = vec![];
        for k in 0..index_entries {
            let e = &bytes[index_at + k * ENTRY..index_at + (k + 1) * ENTRY];
            let entry = Entry {
                frame: u64_at(e, 0),
                n: u64_at(e, 8),
                location: u64_at(e, 16),
                m: u32_at(e, 24),
                id: u16::from_le_bytes([e[28], e[29]]),
                kind: e[30],
            };
            if entry.location == 0 {
                break;
            }
            if size_of(entry.kind).is_none() || entry.id as usize >= names.len() {
                return Err(bad(&format!("index entry {k} is corrupted (unknown type or name)")));
            }
            if entry.location.saturating_add(entry.bytes()) > bytes.len() as u64 {
                return Err(bad(&format!(
                    "truncated: the chunk {} of frame {} ends beyond the end of the file",
                    names[entry.id as usize], entry.frame
                )));
            }
            index.push(entry);
        }
        Ok(GsdFile {
            bytes,
            source: source.to_string(),
            names,
            index,
        })
    }

    /// The number of frames.
    pub fn frames(&self) -> u64 {
        self.index.last().map_or(0, |e| e.frame + 1)
    }

    fn find(&self, frame: u64, name: &str) -> Option<&Entry> {
        let id = self.names.iter().position(|n| n == name)? as u16;
        self.index.iter().find(|e| e.frame == frame && e.id == id)
    }

    /// The chunk `name` of `frame`, or of frame 0 where the frame lacks it (the
    /// HOOMD schema's rule), as f64 values with its N and M.
    fn values(&self, frame: u64, name: &str) -> Option<(Vec<f64>, u64, u32)> {
        let e = self.find(frame, name).or_else(|| self.find(0, name))?;
        let data = &self.bytes[e.location as usize..(e.location + e.bytes()) as usize];
        let size = size_of(e.kind).unwrap_or(1);
        let v = data
            .chunks_exact(size)
            .map(|c| match e.kind {
                kind::U8 | kind::CHAR => c[0] as f64,
                kind::I8 => c[0] as i8 as f64,
                kind::U16 => u16::from_le_bytes([c[0], c[1]]) as f64,
                kind::I16 => i16::from_le_bytes([c[0], c[1]]) as f64,
                kind::U32 => u32::from_le_bytes(c.try_into().expect("4")) as f64,
                kind::I32 => i32::from_le_bytes(c.try_into().expect("4")) as f64,
                kind::F32 => f32::from_le_bytes(c.try_into().expect("4")) as f64,
                kind::U64 => u64::from_le_bytes(c.try_into().expect("8")) as f64,
                kind::I64 => i64::from_le_bytes(c.try_into().expect("8")) as f64,
                _ => f64::from_le_bytes(c.try_into().expect("8")),
            })
            .collect();
        Some((v, e.n, e.m))
    }

    /// A chunk of names (N rows of M bytes, each up to its first 0).
    fn strings(&self, frame: u64, name: &str) -> Option<Vec<String>> {
        let e = self.find(frame, name).or_else(|| self.find(0, name))?;
        let data = &self.bytes[e.location as usize..(e.location + e.bytes()) as usize];
        if e.m == 0 || size_of(e.kind) != Some(1) {
            return None;
        }
        Some(
            data.chunks(e.m as usize)
                .map(|row| {
                    let end = row.iter().position(|&c| c == 0).unwrap_or(row.len());
                    String::from_utf8_lossy(&row[..end]).into_owned()
                })
                .collect(),
        )
    }

    /// A chunk of `frame` that must hold `n` rows of `m` numbers.
    fn rows(&self, frame: u64, name: &str, n: usize, m: u32) -> Result<Option<Vec<f64>>, String> {
        match self.values(frame, name) {
            None => Ok(None),
            Some((v, rn, rm)) if rn as usize == n && rm == m => Ok(Some(v)),
            Some((_, rn, rm)) => Err(format!(
                "{}, frame {frame}: {name} is {rn}×{rm}, not the {n}×{m} of particles/N = {n}",
                self.source
            )),
        }
    }
}

/// The state of `frame` (negative: from the end) of the HOOMD-schema GSD file whose
/// bytes are `bytes`.
pub fn read_hoomd_frame(bytes: &[u8], source: &str, frame: i64) -> Result<LoadedState, String> {
    let file = GsdFile::open(bytes, source)?;
    let frames = file.frames();
    if frames == 0 {
        return Err(format!("{source}: the file holds no frame"));
    }
    let f = if frame < 0 { frames as i64 + frame } else { frame };
    if f < 0 || f as u64 >= frames {
        return Err(format!(
            "{source}: frame {frame} does not exist; the file holds {frames} frames (0 to {}, or -1 for the last)",
            frames - 1
        ));
    }
    let f = f as u64;
    let here = format!("{source}, frame {f}");
    let n = file
        .values(f, "particles/N")
        .and_then(|(v, _, _)| v.first().copied())
        .unwrap_or(0.0) as usize;
    let dimension = file
        .values(f, "configuration/dimensions")
        .and_then(|(v, _, _)| v.first().copied())
        .unwrap_or(3.0) as usize;
    let b = file
        .values(f, "configuration/box")
        .map(|(v, _, _)| v)
        .unwrap_or_else(|| vec![1.0, 1.0, 1.0, 0.0, 0.0, 0.0]);
    if b.len() != 6 {
        return Err(format!("{here}: configuration/box has {} numbers, not 6", b.len()));
    }
    for (k, name) in ["xy", "xz", "yz"].iter().enumerate() {
        if b[3 + k] != 0.0 {
            return Err(format!(
                "{here}: the box is tilted ({name} = {}); fpmd's boxes are orthogonal",
                b[3 + k]
            ));
        }
    }
    if let Some(x) = b.iter().find(|x| !x.is_finite()) {
        return Err(format!("{here}: configuration/box holds {x}, not a finite number"));
    }
    let lengths = [b[0], b[1], b[2]];
    let lower = [-0.5 * b[0], -0.5 * b[1], if dimension == 2 { 0.0 } else { -0.5 * b[2] }];
    let type_names = file.strings(f, "particles/types").unwrap_or_else(|| vec!["A".into()]);
    let position = file.rows(f, "particles/position", n, 3)?;
    let Some(position) = position.or_else(|| (n == 0).then(Vec::new)) else {
        return Err(format!("{here}: no particles/position"));
    };
    let velocity = file.rows(f, "particles/velocity", n, 3)?;
    let typeid = file.rows(f, "particles/typeid", n, 1)?;
    let mass = file.rows(f, "particles/mass", n, 1)?;
    let image = file.rows(f, "particles/image", n, 3)?;
    let spin = file.rows(f, "log/particles/spin", n, 3)?;
    let mut particles = Vec::with_capacity(n);
    for i in 0..n {
        let three = |v: &[f64]| [v[3 * i], v[3 * i + 1], v[3 * i + 2]];
        let type_index = typeid.as_ref().map_or(0, |t| t[i] as usize);
        if type_index >= type_names.len() {
            return Err(format!(
                "{here}, particle {i}: typeid {type_index} is not one of the {} particles/types",
                type_names.len()
            ));
        }
        let img = image.as_ref().map_or([0.0; 3], |v| three(v));
        particles.push(LoadedParticle {
            place: Place::Index(i),
            id: i as u64,
            type_index,
            position: three(&position),
            velocity: Some(velocity.as_ref().map_or([0.0; 3], |v| three(v))),
            spin: spin.as_ref().map(|v| three(v)),
            // particles/mass defaults to 1 in the schema.
            mass: Some(mass.as_ref().map_or(1.0, |m| m[i])),
            image: [img[0] as i32, img[1] as i32, img[2] as i32],
        });
    }
    let bonds = read_bonds(&file, f, n, &here)?;
    let angles = read_angles(&file, f, n, &here)?;
    let ntypes = type_names.len();
    Ok(LoadedState {
        source: here,
        dimension,
        lower,
        lengths,
        type_names,
        type_masses: vec![None; ntypes],
        single_precision: true,
        momenta_unscaled: false,
        particles,
        bonds,
        angles,
    })
}

fn read_bonds(file: &GsdFile, f: u64, n: usize, here: &str) -> Result<Vec<Bond>, String> {
    let nb = file
        .values(f, "bonds/N")
        .and_then(|(v, _, _)| v.first().copied())
        .unwrap_or(0.0) as usize;
    if nb == 0 {
        return Ok(vec![]);
    }
    let types = file.strings(f, "bonds/types").unwrap_or_default();
    let typeid = file.rows(f, "bonds/typeid", nb, 1)?.unwrap_or_else(|| vec![0.0; nb]);
    let Some(group) = file.rows(f, "bonds/group", nb, 2)? else {
        return Err(format!("{here}: bonds/N = {nb} but no bonds/group"));
    };
    let mut bonds = Vec::with_capacity(nb);
    for b in 0..nb {
        let ids = [group[2 * b] as u64, group[2 * b + 1] as u64];
        if ids.iter().any(|&i| i as usize >= n) {
            return Err(format!(
                "{here}: bond {b} joins particle {ids:?}, beyond the {n} particles"
            ));
        }
        let t = typeid[b] as usize;
        bonds.push(Bond {
            kind: types.get(t).cloned().unwrap_or_else(|| t.to_string()),
            ids,
        });
    }
    Ok(bonds)
}

fn read_angles(file: &GsdFile, f: u64, n: usize, here: &str) -> Result<Vec<Angle>, String> {
    let na = file
        .values(f, "angles/N")
        .and_then(|(v, _, _)| v.first().copied())
        .unwrap_or(0.0) as usize;
    if na == 0 {
        return Ok(vec![]);
    }
    let types = file.strings(f, "angles/types").unwrap_or_default();
    let typeid = file.rows(f, "angles/typeid", na, 1)?.unwrap_or_else(|| vec![0.0; na]);
    let Some(group) = file.rows(f, "angles/group", na, 3)? else {
        return Err(format!("{here}: angles/N = {na} but no angles/group"));
    };
    let mut angles = Vec::with_capacity(na);
    for a in 0..na {
        let ids = [group[3 * a] as u64, group[3 * a + 1] as u64, group[3 * a + 2] as u64];
        if ids.iter().any(|&i| i as usize >= n) {
            return Err(format!(
                "{here}: angle {a} joins particles {ids:?}, beyond the {n} particles"
            ));
        }
        let t = typeid[a] as usize;
        angles.push(Angle {
            kind: types.get(t).cloned().unwrap_or_else(|| t.to_string()),
            ids,
        });
    }
    Ok(angles)
}

/// The particles' chunks, which every trajectory holds.
const NAMES: [&str; 11] = [
    "configuration/box",
    "configuration/dimensions",
    "configuration/step",
    "log/particles/spin",
    "particles/N",
    "particles/image",
    "particles/mass",
    "particles/position",
    "particles/typeid",
    "particles/types",
    "particles/velocity",
];

/// The bonds' chunks (frame 0), with a topology.
const BOND_NAMES: [&str; 4] = ["bonds/N", "bonds/group", "bonds/typeid", "bonds/types"];
/// The angles' chunks (frame 0), with angles.
const ANGLE_NAMES: [&str; 4] = ["angles/N", "angles/group", "angles/typeid", "angles/types"];
/// The bodies' chunks (every frame), with rigid bodies.
const BODY_NAMES: [&str; 6] = [
    "log/bodies/angular_velocity",
    "log/bodies/force",
    "log/bodies/orientation",
    "log/bodies/position",
    "log/bodies/torque",
    "log/bodies/velocity",
];

/// The chunks written in every frame (the others in frame 0 only).
const DYNAMIC: [&str; 5] = [
    "configuration/step",
    "log/particles/spin",
    "particles/image",
    "particles/position",
    "particles/velocity",
];

/// What a trajectory holds besides its particles: the bonds and angles (by tag, with
/// the index of their type) and their types' names, and the number of rigid bodies.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Extras {
    /// The bond types' names.
    pub bond_types: Vec<String>,
    /// The bonds: type and tags.
    pub bonds: Vec<(u32, [u32; 2])>,
    /// The angle types' names.
    pub angle_types: Vec<String>,
    /// The angles: type and tags (end, vertex, end).
    pub angles: Vec<(u32, [u32; 3])>,
    /// The number of rigid bodies.
    pub bodies: usize,
}

impl Extras {
    /// The topology and bodies of `sim`; the types are named by `names` (bond types,
    /// angle types) where it names them all, else numbered from 1.
    pub fn of<D: fpmd_core::math::Dim>(
        sim: &fpmd_core::simulation::Simulation<D>,
        names: Option<(&[String], &[String])>,
    ) -> Self {
        let mut x = Extras {
            bodies: sim.bodies().map_or(0, |b| b.len()),
            ..Default::default()
        };
        if let Some(b) = sim.bonds() {
            let named = |given: Option<&[String]>, n: usize| match given {
                Some(v) if v.len() == n => v.to_vec(),
                _ => (1..=n).map(|k| k.to_string()).collect(),
            };
            x.bond_types = named(names.map(|n| n.0), b.styles.len());
            x.angle_types = named(names.map(|n| n.1), b.angle_styles.len());
            x.bonds = b
                .bonds()
                .iter()
                .map(|b| (b.style as u32, [b.tags.0, b.tags.1]))
                .collect();
            x.angles = b
                .angles()
                .iter()
                .map(|a| (a.style as u32, [a.tags.0, a.tags.1, a.tags.2]))
                .collect();
        }
        x
    }

    /// Every chunk's name, in name order (which is also their id order).
    fn names(&self) -> Vec<&'static str> {
        let mut v = NAMES.to_vec();
        if !self.bonds.is_empty() {
            v.extend(BOND_NAMES);
        }
        if !self.angles.is_empty() {
            v.extend(ANGLE_NAMES);
        }
        if self.bodies > 0 {
            v.extend(BODY_NAMES);
        }
        v.sort_unstable();
        v
    }
}

/// The length of the longest of `names` plus its terminating 0.
fn name_len(names: &[String]) -> u32 {
    names.iter().map(|t| t.len()).max().unwrap_or(0) as u32 + 1
}

/// The shape of a trajectory's particles: their number and types.
#[derive(Clone, Copy, Debug)]
struct Shape {
    n: u64,
    types: u64,
    type_len: u32,
}

impl Shape {
    fn new(n: u64, type_names: &[String]) -> Self {
        Shape {
            n,
            types: type_names.len() as u64,
            type_len: name_len(type_names),
        }
    }

    /// The shape (N, M, type) of each chunk of frame `frame`, with its id, in id order,
    /// for the chunks `names` (those of `x`, [`Extras::names`]).
    fn layout(&self, frame: u64, names: &[&str], x: &Extras) -> Vec<(u16, u64, u32, u8)> {
        let (n, nb, na) = (self.n, x.bonds.len() as u64, x.angles.len() as u64);
        names
            .iter()
            .enumerate()
            .filter(|(_, name)| frame == 0 || DYNAMIC.contains(name) || name.starts_with("log/bodies/"))
            .map(|(id, &name)| {
                let (rows, cols, k) = match name {
                    "configuration/box" => (6, 1, kind::F32),
                    "configuration/dimensions" => (1, 1, kind::U8),
                    "configuration/step" => (1, 1, kind::U64),
                    "particles/N" => (1, 1, kind::U32),
                    "particles/types" => (self.types, self.type_len, kind::I8),
                    "particles/typeid" => (n, 1, kind::U32),
                    "particles/mass" => (n, 1, kind::F32),
                    "particles/image" => (n, 3, kind::I32),
                    "bonds/N" | "angles/N" => (1, 1, kind::U32),
                    "bonds/types" => (x.bond_types.len() as u64, name_len(&x.bond_types), kind::I8),
                    "angles/types" => (x.angle_types.len() as u64, name_len(&x.angle_types), kind::I8),
                    "bonds/typeid" => (nb, 1, kind::U32),
                    "bonds/group" => (nb, 2, kind::U32),
                    "angles/typeid" => (na, 1, kind::U32),
                    "angles/group" => (na, 3, kind::U32),
                    "log/bodies/orientation" => (x.bodies as u64, 4, kind::F64),
                    b if b.starts_with("log/bodies/") => (x.bodies as u64, 3, kind::F64),
                    _ => (n, 3, kind::F32),
                };
                (id as u16, rows, cols, k)
            })
            .collect()
    }
}

fn names_block(names: &[&str]) -> Vec<u8> {
    let mut b = vec![];
    for name in names {
        b.extend_from_slice(name.as_bytes());
        b.push(0);
    }
    // An empty name ends the list; pad to whole segments.
    b.push(0);
    while !b.len().is_multiple_of(NAME_SEGMENT) {
        b.push(0);
    }
    b
}

/// One frame of fpmd's state, as [`Trajectory::write`] takes it.
pub struct Frame<'a> {
    /// The step.
    pub step: u64,
    /// 2 or 3.
    pub dimension: usize,
    /// The box's edge lengths (the third is ignored in 2D: written as 0, HOOMD's 2D).
    pub lengths: [f64; 3],
    /// The type names.
    pub type_names: &'a [String],
    /// The mass of each type.
    pub type_masses: &'a [f64],
    /// Per particle in tag order: type, position in [0, L), velocity, spin, image.
    pub types: &'a [u32],
    /// Positions (x, y, z; z = 0 in 2D).
    pub positions: &'a [[f64; 3]],
    /// Velocities.
    pub velocities: &'a [[f64; 3]],
    /// Spins.
    pub spins: &'a [[f64; 3]],
    /// Images.
    pub images: &'a [[i32; 3]],
    /// The rigid bodies (as many as the trajectory's extras say).
    pub bodies: &'a [BodyRow],
}

/// What a frame holds of one rigid body (space frame; the centre not wrapped).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BodyRow {
    /// The centre of mass.
    pub position: [f64; 3],
    /// The orientation quaternion (w, x, y, z).
    pub orientation: [f64; 4],
    /// The velocity of the centre.
    pub velocity: [f64; 3],
    /// The angular velocity.
    pub angular_velocity: [f64; 3],
    /// The force on the body.
    pub force: [f64; 3],
    /// The torque about its centre.
    pub torque: [f64; 3],
}

/// Rows of names as a chunk of `m` bytes each.
fn name_rows(b: &mut Vec<u8>, names: &[String], m: usize) {
    for t in names {
        let mut row = t.as_bytes().to_vec();
        row.resize(m, 0);
        b.extend_from_slice(&row);
    }
}

impl Frame<'_> {
    /// The bytes of chunk `name` (`x`: the trajectory's extras).
    fn chunk(&self, name: &str, x: &Extras) -> Vec<u8> {
        let mut b = vec![];
        let f32s = |b: &mut Vec<u8>, v: &mut dyn Iterator<Item = f64>| {
            for x in v {
                b.extend_from_slice(&(x as f32).to_le_bytes());
            }
        };
        let lz = if self.dimension == 2 { 0.0 } else { self.lengths[2] };
        let half = [0.5 * self.lengths[0], 0.5 * self.lengths[1], 0.5 * lz];
        match name {
            "configuration/box" => f32s(
                &mut b,
                &mut [self.lengths[0], self.lengths[1], lz, 0.0, 0.0, 0.0].into_iter(),
            ),
            "configuration/dimensions" => b.push(self.dimension as u8),
            "configuration/step" => b.extend_from_slice(&self.step.to_le_bytes()),
            "particles/N" => b.extend_from_slice(&(self.types.len() as u32).to_le_bytes()),
            "particles/types" => name_rows(&mut b, self.type_names, name_len(self.type_names) as usize),
            "bonds/N" => b.extend_from_slice(&(x.bonds.len() as u32).to_le_bytes()),
            "angles/N" => b.extend_from_slice(&(x.angles.len() as u32).to_le_bytes()),
            "bonds/types" => name_rows(&mut b, &x.bond_types, name_len(&x.bond_types) as usize),
            "angles/types" => name_rows(&mut b, &x.angle_types, name_len(&x.angle_types) as usize),
            "bonds/typeid" | "angles/typeid" => {
                let ids: Vec<u32> = if name == "bonds/typeid" {
                    x.bonds.iter().map(|b| b.0).collect()
                } else {
                    x.angles.iter().map(|a| a.0).collect()
                };
                for t in ids {
                    b.extend_from_slice(&t.to_le_bytes());
                }
            }
            "bonds/group" => {
                for t in x.bonds.iter().flat_map(|b| b.1) {
                    b.extend_from_slice(&t.to_le_bytes());
                }
            }
            "angles/group" => {
                for t in x.angles.iter().flat_map(|a| a.1) {
                    b.extend_from_slice(&t.to_le_bytes());
                }
            }
            body if body.starts_with("log/bodies/") => {
                for st in self.bodies {
                    let row: Vec<f64> = match body {
                        "log/bodies/position" => (0..3).map(|k| st.position[k] - half[k]).collect(),
                        "log/bodies/orientation" => st.orientation.to_vec(),
                        "log/bodies/velocity" => st.velocity.to_vec(),
                        "log/bodies/angular_velocity" => st.angular_velocity.to_vec(),
                        "log/bodies/force" => st.force.to_vec(),
                        _ => st.torque.to_vec(),
                    };
                    for v in row {
                        b.extend_from_slice(&v.to_le_bytes());
                    }
                }
            }
            "particles/typeid" => {
                for &t in self.types {
                    b.extend_from_slice(&t.to_le_bytes());
                }
            }
            "particles/mass" => f32s(&mut b, &mut self.types.iter().map(|&t| self.type_masses[t as usize])),
            "particles/image" => {
                for im in self.images {
                    for &k in im {
                        b.extend_from_slice(&k.to_le_bytes());
                    }
                }
            }
            "particles/position" => f32s(
                &mut b,
                &mut self.positions.iter().flat_map(|x| (0..3).map(move |k| x[k] - half[k])),
            ),
            "particles/velocity" => f32s(&mut b, &mut self.velocities.iter().flat_map(|v| v.iter().copied())),
            _ => f32s(&mut b, &mut self.spins.iter().flat_map(|w| w.iter().copied())),
        }
        b
    }
}

/// An fpmd trajectory in GSD (layout in the module's documentation).
pub struct Trajectory {
    file: BufWriter<File>,
    path: PathBuf,
    /// The end of the last frame's data.
    end: u64,
    index: Vec<Entry>,
    frames: u64,
    fingerprint: crate::checkpoint::Fingerprinter,
    /// What it holds besides the particles.
    extras: Extras,
    /// Its chunks' names, in id order ([`Extras::names`]).
    names: Vec<&'static str>,
    /// Particles and types, fixed by frame 0 (needed to rebuild the index on resume).
    shape: Option<Shape>,
}

impl Trajectory {
    /// A new file at `path`, with its header and names: those of the particles, and
    /// of the topology and bodies of `extras`.
    pub fn create(path: PathBuf, extras: Extras) -> Result<Self, String> {
        let f = File::create(&path).map_err(|e| format!("cannot create {}: {e}", path.display()))?;
        let names = extras.names();
        let block = names_block(&names);
        let mut t = Trajectory {
            file: BufWriter::new(f),
            path,
            end: 0,
            index: vec![],
            frames: 0,
            fingerprint: Default::default(),
            extras,
            names,
            shape: None,
        };
        t.put(&header(0, 0, (block.len() / NAME_SEGMENT) as u64))?;
        t.put(&block)?;
        t.fingerprint.update(&block);
        t.end = (HEADER + block.len()) as u64;
        Ok(t)
    }

    fn put(&mut self, b: &[u8]) -> Result<(), String> {
        self.file
            .write_all(b)
            .map_err(|e| format!("cannot write {}: {e}", self.path.display()))
    }

    /// Append a frame.
    pub fn write(&mut self, frame: &Frame) -> Result<(), String> {
        if self.frames == 0 {
            self.shape = Some(Shape::new(frame.types.len() as u64, frame.type_names));
        }
        let shape = self.shape.expect("frame 0 fixed the shape");
        for (id, rows, cols, k) in shape.layout(self.frames, &self.names, &self.extras) {
            let bytes = frame.chunk(self.names[id as usize], &self.extras);
            debug_assert_eq!(bytes.len() as u64, rows * cols as u64 * size_of(k).unwrap_or(0) as u64);
            self.index.push(Entry {
                frame: self.frames,
                n: rows,
                location: self.end,
                m: cols,
                id,
                kind: k,
            });
            self.put(&bytes)?;
            self.fingerprint.update(&bytes);
            self.end += bytes.len() as u64;
        }
        self.frames += 1;
        Ok(())
    }

    /// Write the index after the last frame, and the header that points to it: from
    /// here the file is a complete GSD file.
    pub fn flush(&mut self) -> Result<(), String> {
        let io = |e: std::io::Error, p: &Path| format!("cannot write {}: {e}", p.display());
        let mut idx = Vec::with_capacity(self.index.len() * ENTRY);
        for e in &self.index {
            e.encode(&mut idx);
        }
        let segments = (names_block(&self.names).len() / NAME_SEGMENT) as u64;
        let head = header(self.end, self.index.len() as u64, segments);
        let path = self.path.clone();
        self.file.flush().map_err(|e| io(e, &path))?;
        let f = self.file.get_mut();
        f.seek(SeekFrom::Start(self.end)).map_err(|e| io(e, &path))?;
        f.write_all(&idx).map_err(|e| io(e, &path))?;
        f.set_len(self.end + idx.len() as u64).map_err(|e| io(e, &path))?;
        f.seek(SeekFrom::Start(0)).map_err(|e| io(e, &path))?;
        f.write_all(&head).map_err(|e| io(e, &path))?;
        // The next frame overwrites the index (the next flush writes it anew).
        f.seek(SeekFrom::Start(self.end)).map_err(|e| io(e, &path))?;
        Ok(())
    }

    /// Append the state of `sim` as a frame.
    pub fn write_simulation<D: fpmd_core::math::Dim>(
        &mut self,
        sim: &fpmd_core::simulation::Simulation<D>,
    ) -> Result<(), String> {
        let s = super::TagOrdered::of(sim);
        let bodies: Vec<BodyRow> = match sim.bodies() {
            None => vec![],
            Some(b) => b
                .states()
                .iter()
                .zip(b.angular_velocities())
                .map(|(st, w)| BodyRow {
                    position: st.position,
                    orientation: st.orientation,
                    velocity: st.velocity,
                    angular_velocity: w,
                    force: st.force,
                    torque: st.torque,
                })
                .collect(),
        };
        let names: Vec<String> = sim.model.types.iter().map(|t| t.name.clone()).collect();
        let masses: Vec<f64> = sim.model.types.iter().map(|t| t.mass).collect();
        let l = D::vector_xyz(sim.sim_box.lengths);
        self.write(&Frame {
            step: sim.step,
            dimension: D::D,
            lengths: l,
            type_names: &names,
            type_masses: &masses,
            types: &s.types,
            positions: &s.positions,
            velocities: &s.velocities,
            spins: &s.spins,
            images: &s.images,
            bodies: &bodies,
        })
    }

    /// The length of the stable prefix: the end of the last frame.
    pub fn len(&self) -> u64 {
        self.end
    }

    /// Whether no frame is written yet.
    pub fn is_empty(&self) -> bool {
        self.frames == 0
    }

    /// The fingerprint of the bytes from the names to the end of the last frame.
    pub fn fingerprint(&self) -> u64 {
        self.fingerprint.value()
    }

    /// Continue the trajectory at `path` after cutting it back to `len` bytes (the
    /// end of the frames the checkpoint had), whose fingerprint `check_prefix` gave;
    /// `particles` and `type_names` are the run's.
    pub fn resume(
        path: PathBuf,
        len: u64,
        fingerprint: crate::checkpoint::Fingerprinter,
        particles: usize,
        type_names: &[String],
        extras: Extras,
    ) -> Result<Self, crate::outputs::ResumeError> {
        use crate::outputs::ResumeError;
        let io = |what: &str, e: std::io::Error| ResumeError::Io(format!("cannot {what} {}: {e}", path.display()));
        let shape = Shape::new(particles as u64, type_names);
        let names = extras.names();
        // Rebuild the index of the frames that fill the first `len` bytes.
        let mut index = vec![];
        let mut end = (HEADER + names_block(&names).len()) as u64;
        let mut frames = 0;
        while end < len {
            for (id, rows, cols, k) in shape.layout(frames, &names, &extras) {
                let e = Entry {
                    frame: frames,
                    n: rows,
                    location: end,
                    m: cols,
                    id,
                    kind: k,
                };
                end += e.bytes();
                index.push(e);
            }
            frames += 1;
        }
        if end != len {
            return Err(ResumeError::Mismatch(format!(
                "{}: the checkpoint's length of it ({len} bytes) does not end a frame of {particles} particles \
                 (corrupted checkpoint, or another run's); nothing was changed",
                path.display()
            )));
        }
        let mut f = OpenOptions::new()
            .read(true)
            .write(true)
            .open(&path)
            .map_err(|e| io("open", e))?;
        f.set_len(len).map_err(|e| io("cut back to the checkpoint", e))?;
        f.seek(SeekFrom::End(0)).map_err(|e| io("seek in", e))?;
        Ok(Trajectory {
            file: BufWriter::new(f),
            path,
            end,
            index,
            frames,
            fingerprint,
            extras,
            names,
            shape: Some(shape),
        })
    }
}

/// Check that bytes `HEADER..len` (the names and the frames) of the GSD trajectory at `path` are the ones
/// the checkpoint's run wrote (`expected`: their fingerprint); returns the fingerprint
/// to continue from. The header, rewritten at every flush, is not part of it.
pub fn check_prefix(
    path: &Path,
    len: u64,
    expected: Option<u64>,
    ckpt: &Path,
) -> Result<crate::checkpoint::Fingerprinter, crate::outputs::ResumeError> {
    use crate::outputs::ResumeError;
    let mut f =
        File::open(path).map_err(|e| ResumeError::Io(format!("cannot read {} to continue it: {e}", path.display())))?;
    let have = f.metadata().map(|m| m.len()).unwrap_or(0);
    if have < len || len < HEADER as u64 {
        return Err(ResumeError::Mismatch(format!(
            "{} holds {have} bytes, fewer than the {len} it had at the checkpoint {}: it was changed since, or \
             the checkpoint belongs to another run; nothing was changed",
            path.display(),
            ckpt.display()
        )));
    }
    let mut fp = crate::checkpoint::Fingerprinter::default();
    f.seek(SeekFrom::Start(HEADER as u64))
        .map_err(|e| ResumeError::Io(format!("cannot read {}: {e}", path.display())))?;
    let mut left = len - HEADER as u64;
    let mut buf = vec![0u8; 1 << 16];
    while left > 0 {
        let k = left.min(buf.len() as u64) as usize;
        f.read_exact(&mut buf[..k])
            .map_err(|e| ResumeError::Io(format!("cannot read {}: {e}", path.display())))?;
        fp.update(&buf[..k]);
        left -= k as u64;
    }
    if expected.is_some_and(|x| x != fp.value()) {
        return Err(ResumeError::Mismatch(format!(
            "{} is not the output of the run in {}: its first {len} bytes differ from those that run wrote (the \
             checkpoint belongs to another run, or the file was changed); nothing was changed. Resume a \
             checkpoint in its own run's folder, or start a new run with --output",
            path.display(),
            ckpt.display()
        )));
    }
    Ok(fp)
}

fn header(index_at: u64, entries: u64, name_segments: u64) -> Vec<u8> {
    let mut h = Vec::with_capacity(HEADER);
    h.extend_from_slice(&MAGIC.to_le_bytes());
    h.extend_from_slice(&index_at.to_le_bytes());
    h.extend_from_slice(&entries.to_le_bytes());
    h.extend_from_slice(&(HEADER as u64).to_le_bytes());
    h.extend_from_slice(&name_segments.to_le_bytes());
    h.extend_from_slice(&SCHEMA_VERSION.to_le_bytes());
    h.extend_from_slice(&GSD_VERSION.to_le_bytes());
    let mut text = |s: &str, len: usize| {
        let mut b = s.as_bytes().to_vec();
        b.resize(len, 0);
        h.extend_from_slice(&b);
    };
    text(concat!("fpmd ", env!("CARGO_PKG_VERSION")), 64);
    text("hoomd", 64);
    text("", 80);
    debug_assert_eq!(h.len(), HEADER);
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Three particles of two types, moving with the step.
    fn frame_data(step: u64) -> super::super::TagOrdered {
        let s = step as f64;
        super::super::TagOrdered {
            types: vec![0, 1, 0],
            positions: vec![[0.5, 1.0, 2.0], [3.9, 0.1, 0.2], [1.0 + s * 0.1, 2.0, 3.0]],
            velocities: vec![[0.25, -0.5, 1.0], [0.0, 0.0, 0.0], [s, 1.0, -1.0]],
            spins: vec![[0.0, 0.0, 0.5], [0.0, 0.0, 0.0], [1.0, 2.0, 3.0]],
            images: vec![[0, 0, 0], [1, -1, 0], [0, 0, 2]],
        }
    }

    fn write_frames(steps: &[u64], t: &mut Trajectory) {
        let names = vec!["fluid".to_string(), "wall".to_string()];
        let body = |step: u64| BodyRow {
            position: [2.5 + step as f64, 2.0, 2.0],
            orientation: [1.0, 0.0, 0.0, 0.0],
            angular_velocity: [0.0, 0.0, step as f64],
            ..Default::default()
        };
        for &step in steps {
            let bodies: Vec<BodyRow> = (0..t.extras.bodies).map(|_| body(step)).collect();
            let f = frame_data(step);
            t.write(&Frame {
                step,
                dimension: 3,
                lengths: [4.0, 4.0, 4.0],
                type_names: &names,
                type_masses: &[1.0, 2.0],
                types: &f.types,
                positions: &f.positions,
                velocities: &f.velocities,
                spins: &f.spins,
                images: &f.images,
                bodies: &bodies,
            })
            .unwrap();
        }
        t.flush().unwrap();
    }

    #[test]
    fn a_written_trajectory_reads_back_at_any_frame() {
        let dir = std::env::temp_dir().join(format!("fpmd-gsd-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.gsd");
        let mut t = Trajectory::create(path.clone(), Extras::default()).unwrap();
        write_frames(&[0, 10, 20], &mut t);
        drop(t);
        let bytes = std::fs::read(&path).unwrap();
        let s = read_hoomd_frame(&bytes, "t.gsd", -1).unwrap();
        assert_eq!(s.source, "t.gsd, frame 2");
        assert_eq!(s.type_names, vec!["fluid", "wall"]);
        assert_eq!(s.lengths, [4.0, 4.0, 4.0]);
        let p = &s.particles[2];
        assert_eq!(p.type_index, 0);
        assert_eq!(p.position, [3.0 - 2.0, 0.0, 1.0]);
        assert_eq!(p.velocity, Some([20.0, 1.0, -1.0]));
        assert_eq!(p.spin, Some([1.0, 2.0, 3.0]));
        assert_eq!(p.mass, Some(1.0));
        assert_eq!(p.image, [0, 0, 2]);
        assert_eq!(s.particles[1].mass, Some(2.0));
        let s0 = read_hoomd_frame(&bytes, "t.gsd", 0).unwrap();
        assert_eq!(s0.particles[2].velocity, Some([0.0, 1.0, -1.0]));
        let err = read_hoomd_frame(&bytes, "t.gsd", 3).unwrap_err();
        assert!(err.contains("frame 3 does not exist; the file holds 3 frames"), "{err}");
        let err = read_hoomd_frame(&bytes[..bytes.len() - 40], "t.gsd", 0).unwrap_err();
        assert!(err.contains("truncated"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// Bonds, angles and a body.
    fn extras() -> Extras {
        Extras {
            bond_types: vec!["spring".into(), "stiff".into()],
            bonds: vec![(0, [0, 1]), (1, [1, 2])],
            angle_types: vec!["bend".into()],
            angles: vec![(0, [0, 1, 2])],
            bodies: 1,
        }
    }

    #[test]
    fn the_topology_and_the_bodies_are_written_and_resume_exactly() {
        let dir = std::env::temp_dir().join(format!("fpmd-gsd-extras-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let whole = dir.join("whole.gsd");
        let mut t = Trajectory::create(whole.clone(), extras()).unwrap();
        write_frames(&[0, 10, 20], &mut t);
        drop(t);
        let bytes = std::fs::read(&whole).unwrap();
        let s = read_hoomd_frame(&bytes, "t.gsd", 2).unwrap();
        let kinds: Vec<(&str, [u64; 2])> = s.bonds.iter().map(|b| (b.kind.as_str(), b.ids)).collect();
        assert_eq!(kinds, vec![("spring", [0, 1]), ("stiff", [1, 2])]);
        assert_eq!(s.angles.len(), 1);
        assert_eq!((s.angles[0].kind.as_str(), s.angles[0].ids), ("bend", [0, 1, 2]));
        let file = GsdFile::open(&bytes, "t.gsd").unwrap();
        let (pos, n, m) = file.values(2, "log/bodies/position").unwrap();
        assert_eq!((n, m), (1, 3));
        // In the HOOMD box's frame, float64.
        assert_eq!(pos, vec![2.5 + 20.0 - 2.0, 0.0, 0.0]);
        assert_eq!(
            file.values(1, "log/bodies/angular_velocity").unwrap().0,
            vec![0.0, 0.0, 10.0]
        );
        assert_eq!(file.values(0, "log/bodies/orientation").unwrap().1, 1);
        // Frame 1 holds no bonds of its own (frame 0's stand).
        assert!(file.find(1, "bonds/group").is_none() && file.find(0, "bonds/group").is_some());

        let cut = dir.join("cut.gsd");
        let mut t = Trajectory::create(cut.clone(), extras()).unwrap();
        write_frames(&[0, 10], &mut t);
        let (len, fp) = (t.len(), t.fingerprint());
        write_frames(&[15], &mut t);
        drop(t);
        let at = check_prefix(&cut, len, Some(fp), Path::new("ck")).unwrap();
        let names = vec!["fluid".to_string(), "wall".to_string()];
        let mut t = Trajectory::resume(cut.clone(), len, at, 3, &names, extras()).unwrap();
        write_frames(&[20], &mut t);
        drop(t);
        assert_eq!(std::fs::read(&whole).unwrap(), std::fs::read(&cut).unwrap());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_resumed_trajectory_equals_an_unbroken_one() {
        let dir = std::env::temp_dir().join(format!("fpmd-gsd-resume-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let whole = dir.join("whole.gsd");
        let mut t = Trajectory::create(whole.clone(), Extras::default()).unwrap();
        write_frames(&[0, 10, 20, 30], &mut t);
        drop(t);
        let cut = dir.join("cut.gsd");
        let mut t = Trajectory::create(cut.clone(), Extras::default()).unwrap();
        write_frames(&[0, 10], &mut t);
        let (len, fp) = (t.len(), t.fingerprint());
        // Frames after the checkpoint, then a stop.
        write_frames(&[20, 25], &mut t);
        drop(t);
        let at = check_prefix(&cut, len, Some(fp), Path::new("ck")).unwrap();
        let names = vec!["fluid".to_string(), "wall".to_string()];
        let mut t = Trajectory::resume(cut.clone(), len, at, 3, &names, Extras::default()).unwrap();
        write_frames(&[20, 30], &mut t);
        drop(t);
        assert_eq!(std::fs::read(&whole).unwrap(), std::fs::read(&cut).unwrap());
        let err = check_prefix(&cut, len, Some(fp ^ 1), Path::new("ck")).unwrap_err();
        assert!(
            err.message().contains("is not the output of the run in ck"),
            "{}",
            err.message()
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
