//! Checkpoints: the exact state of a run, written atomically, read defensively.
//!
//! Layout (little-endian):
//!
//! ```text
//! "FPMDCKPT"  format u32  payload_len u64  fnv1a64(payload) u64  payload
//! payload = program version, configuration TOML, dimension u32, step u64,
//!           thermo.csv length u64, trajectory length u64,
//!           thermo.csv fingerprint, trajectory fingerprint, measurement state,
//!           [clock: step u64, time f64, shear offset f64]      (format ≥ 5)
//!           [topology: u8 (1: present), bonds and angles by tag] (format 6)
//!           [bodies: count u64, 19 f64 each]                    (format 6)
//!           N u64, positions, velocities, spins, types, tags, images, forces, torques
//! fingerprint = u8 (1: present, 0: absent), fnv1a64 of the file's first `length` bytes u64
//! clock     = step u64, time f64, shear offset f64                       (format ≥ 5)
//! topology  = bonds u64, (tag u32, tag u32, type u32) per bond,
//!             angles u64, (tag u32, vertex tag u32, tag u32, type u32) per angle  (format 6)
//! ```
//!
//! The topology (format 6) holds the bonds and angles of the run by tag, so that a
//! resume does not make them again from the `[initial]` file (which may have moved or
//! changed). Each format is written only where it is needed: 6 for a run with bonds,
//! 5 for one whose clock is not the default, else 4, so that a run without them writes
//! the bytes it always did.
//!
//! The fingerprints (format 4) bind a checkpoint to the output files of its own run:
//! before a resume cuts the files back to the checkpoint's lengths, it checks that
//! what they hold up to there is what the run wrote, so that a checkpoint copied into
//! another run's folder is refused before any file is touched.
//!
//! Strings are a u64 byte length and UTF-8 bytes. The measurement state (format 3) is
//! the JSON of the accumulators of [`crate::measure::Measurements`], empty when the
//! run measures nothing, so that a resumed run continues its measurements exactly.
//! Format 2 has no measurement state; format 1 (fpmd 0.1, which kept a Verlet list)
//! has none either, and stored the list's reference positions after the torques,
//! which are read and dropped, since forces are now computed from a cell list rebuilt
//! every step.
//!
//! A checkpoint is written to a temporary file in the same folder, flushed and synced,
//! then renamed over the old one, so a crash at any moment leaves either the old or
//! the new checkpoint, complete. Reading checks the magic, format, length and checksum
//! before decoding, and decoding checks every length: a corrupted, truncated or
//! foreign file gives an error, never a panic or a wrong state.

use crate::polymers::Topology;
use fpmd_core::bodies::BodyState;
use fpmd_core::forces::bonds::{Angle, Bond};
use fpmd_core::math::{Dim, VectorOps};
use fpmd_core::simulation::{Clock, Simulation, Snapshot};
use fpmd_core::state::Particles;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::Path;

const MAGIC: &[u8; 8] = b"FPMDCKPT";
const FORMAT: u32 = 6;
/// The oldest format this fpmd still reads.
const OLDEST_FORMAT: u32 = 1;

/// Byte lengths of the output files at the time of the checkpoint: on resume, the
/// files are cut back to these lengths so that they match an uninterrupted run.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct OutputOffsets {
    /// Length of thermo.csv.
    pub thermo: u64,
    /// Length of trajectory.xyz.
    pub trajectory: u64,
    /// [`fingerprint`] of the first `thermo` bytes of thermo.csv (`None`: not recorded,
    /// as in checkpoints before format 4).
    pub thermo_fingerprint: Option<u64>,
    /// [`fingerprint`] of the first `trajectory` bytes of the trajectory.
    pub trajectory_fingerprint: Option<u64>,
}

/// The fingerprint of an output file's bytes (64-bit FNV-1a).
pub fn fingerprint(bytes: &[u8]) -> u64 {
    fnv1a64(bytes)
}

/// The fingerprint of a file's bytes, built as they are written.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Fingerprinter(u64);

impl Default for Fingerprinter {
    fn default() -> Self {
        Fingerprinter(FNV_OFFSET)
    }
}

impl Fingerprinter {
    /// Add the next bytes.
    pub fn update(&mut self, bytes: &[u8]) {
        self.0 = fnv1a64_update(self.0, bytes);
    }

    /// The fingerprint of every byte so far.
    pub fn value(&self) -> u64 {
        self.0
    }

    /// Continue from the fingerprint `value` of the bytes before.
    pub fn from_value(value: u64) -> Self {
        Fingerprinter(value)
    }
}

/// The fingerprint of the first `len` bytes of the file at `path`, read in pieces (an
/// output can be large); `Ok(None)` when the file holds fewer than `len` bytes.
pub fn fingerprint_of_file(path: &Path, len: u64) -> std::io::Result<Option<u64>> {
    let mut f = std::fs::File::open(path)?;
    if f.metadata()?.len() < len {
        return Ok(None);
    }
    let mut h = Fingerprinter::default();
    let mut buf = vec![0u8; 1 << 20];
    let mut left = len;
    while left > 0 {
        let n = buf.len().min(left as usize);
        f.read_exact(&mut buf[..n])?;
        h.update(&buf[..n]);
        left -= n as u64;
    }
    Ok(Some(h.value()))
}

/// A checkpoint read from disk, before its state is decoded for a dimension.
#[derive(Clone, Debug)]
pub struct Checkpoint {
    /// The fpmd version that wrote it.
    pub program_version: String,
    /// The configuration of the run (TOML).
    pub config: String,
    /// The dimension of the state.
    pub dimension: usize,
    /// The step.
    pub step: u64,
    /// Output file lengths.
    pub offsets: OutputOffsets,
    /// The measurement state (JSON; empty: none, and always so before format 3).
    pub measurements: String,
    /// Where the run's time is counted from (the default before format 5).
    pub clock: Clock,
    /// The bonds and angles by tag (format 6; `None`: a run without bonds, or an
    /// older checkpoint).
    pub topology: Option<Topology>,
    /// The rigid bodies' states (format 6; none before).
    pub bodies: Vec<BodyState>,
    format: u32,
    state: State,
}

/// Where the encoded particle state is: in memory ([`decode`]), or still in the file
/// ([`read`]), to be decoded from it without a copy of the whole file in memory.
#[derive(Clone, Debug)]
enum State {
    Bytes(Vec<u8>),
    File {
        path: std::path::PathBuf,
        /// Where the state starts in the file, and its length.
        offset: u64,
        len: u64,
        /// The checksum of the payload before the state, and of the whole payload.
        hash_before: u64,
        sum: u64,
    },
}

impl State {
    fn len(&self) -> u64 {
        match self {
            State::Bytes(b) => b.len() as u64,
            State::File { len, .. } => *len,
        }
    }
}

const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;

fn fnv1a64_update(mut h: u64, bytes: &[u8]) -> u64 {
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

fn fnv1a64(bytes: &[u8]) -> u64 {
    fnv1a64_update(FNV_OFFSET, bytes)
}

/// The payload encoder: writes to any sink, counting the bytes and hashing them as it
/// goes, so that a checkpoint can be streamed to its file without a copy of the state
/// in memory.
struct Writer<W: Write> {
    out: W,
    len: u64,
    hash: u64,
}
impl<W: Write> Writer<W> {
    fn new(out: W) -> Self {
        Writer {
            out,
            len: 0,
            hash: FNV_OFFSET,
        }
    }
    fn bytes(&mut self, b: &[u8]) -> std::io::Result<()> {
        self.len += b.len() as u64;
        self.hash = fnv1a64_update(self.hash, b);
        self.out.write_all(b)
    }
    fn u32(&mut self, x: u32) -> std::io::Result<()> {
        self.bytes(&x.to_le_bytes())
    }
    fn u64(&mut self, x: u64) -> std::io::Result<()> {
        self.bytes(&x.to_le_bytes())
    }
    fn f64(&mut self, x: f64) -> std::io::Result<()> {
        self.bytes(&x.to_bits().to_le_bytes())
    }
    fn str(&mut self, s: &str) -> std::io::Result<()> {
        self.u64(s.len() as u64)?;
        self.bytes(s.as_bytes())
    }
    fn vectors<V: VectorOps>(&mut self, v: &[V]) -> std::io::Result<()> {
        for x in v {
            for k in 0..V::LEN {
                self.f64(x[k])?;
            }
        }
        Ok(())
    }
}

/// The payload decoder: reads from any source, hashing what it reads and never
/// past `left` bytes, so that every length is checked before it is trusted.
struct Reader<R: Read> {
    src: R,
    left: u64,
    hash: u64,
}
impl<R: Read> Reader<R> {
    fn new(src: R, len: u64, hash: u64) -> Self {
        Reader { src, left: len, hash }
    }
    fn fill(&mut self, buf: &mut [u8]) -> Result<(), String> {
        if (buf.len() as u64) > self.left {
            return Err("the checkpoint ends early (truncated)".into());
        }
        self.src
            .read_exact(buf)
            .map_err(|e| format!("the checkpoint cannot be read to its end: {e}"))?;
        self.left -= buf.len() as u64;
        self.hash = fnv1a64_update(self.hash, buf);
        Ok(())
    }
    fn u8(&mut self) -> Result<u8, String> {
        let mut b = [0; 1];
        self.fill(&mut b)?;
        Ok(b[0])
    }
    fn u32(&mut self) -> Result<u32, String> {
        let mut b = [0; 4];
        self.fill(&mut b)?;
        Ok(u32::from_le_bytes(b))
    }
    fn u64(&mut self) -> Result<u64, String> {
        let mut b = [0; 8];
        self.fill(&mut b)?;
        Ok(u64::from_le_bytes(b))
    }
    fn f64(&mut self) -> Result<f64, String> {
        Ok(f64::from_bits(self.u64()?))
    }
    fn str(&mut self) -> Result<String, String> {
        let n = self.u64()?;
        if n > self.left {
            return Err("the checkpoint holds an impossible string length (corrupted)".into());
        }
        let mut b = vec![0; n as usize];
        self.fill(&mut b)?;
        String::from_utf8(b).map_err(|_| "the checkpoint holds invalid text (corrupted)".into())
    }
    fn vectors<V: VectorOps>(&mut self, n: usize) -> Result<Vec<V>, String> {
        let mut out = Vec::with_capacity(n);
        for _ in 0..n {
            let mut x = V::zero();
            for k in 0..V::LEN {
                x[k] = self.f64()?;
            }
            out.push(x);
        }
        Ok(out)
    }
    /// Hash the rest without keeping it.
    fn skip_rest(&mut self) -> Result<(), String> {
        let mut buf = vec![0u8; 1 << 16];
        while self.left > 0 {
            let n = (self.left as usize).min(buf.len());
            self.fill(&mut buf[..n])?;
        }
        Ok(())
    }
}

/// Encode a checkpoint of `sim` with the state of its measurements
/// ([`crate::measure::Measurements::state`]; empty: none), in memory.
/// [`write_checkpoint`] streams the same bytes to a file instead.
pub fn encode_with_measurements<D: Dim>(
    sim: &Simulation<D>,
    config: &str,
    offsets: OutputOffsets,
    measurements: &str,
) -> Vec<u8> {
    let mut w = Writer::new(vec![0u8; 28]);
    payload(&mut w, sim, config, offsets, measurements).expect("writing to memory cannot fail");
    let header = header_of(format_of(sim), w.len, w.hash);
    let mut out = w.out;
    out[..28].copy_from_slice(&header);
    out
}

/// Write a checkpoint of `sim` to `path` atomically (a temporary file in the same
/// folder, synced, renamed over `path`), streaming the state: the memory of a run does
/// not grow while its checkpoint is written. The bytes are those of
/// [`encode_with_measurements`].
pub fn write_checkpoint<D: Dim>(
    path: &Path,
    sim: &Simulation<D>,
    config: &str,
    offsets: OutputOffsets,
    measurements: &str,
) -> std::io::Result<()> {
    use std::io::{Seek, SeekFrom};
    write_atomic_with(path, |file| {
        let mut w = Writer::new(std::io::BufWriter::with_capacity(1 << 20, &mut *file));
        w.bytes(&[0u8; 28])?;
        // The placeholder header is not part of the payload's length or checksum.
        (w.len, w.hash) = (0, FNV_OFFSET);
        payload(&mut w, sim, config, offsets, measurements)?;
        let (len, hash) = (w.len, w.hash);
        w.out.flush()?;
        drop(w);
        file.seek(SeekFrom::Start(0))?;
        file.write_all(&header_of(format_of(sim), len, hash))
    })
}

/// The payload, in the order of the module docs.
fn payload<D: Dim, W: Write>(
    w: &mut Writer<W>,
    sim: &Simulation<D>,
    config: &str,
    offsets: OutputOffsets,
    measurements: &str,
) -> std::io::Result<()> {
    // Borrowed, not cloned: a checkpoint must not double the memory of a run.
    let p = &sim.particles;
    w.str(env!("CARGO_PKG_VERSION"))?;
    w.str(config)?;
    w.u32(D::D as u32)?;
    w.u64(sim.step)?;
    w.u64(offsets.thermo)?;
    w.u64(offsets.trajectory)?;
    for f in [offsets.thermo_fingerprint, offsets.trajectory_fingerprint] {
        w.bytes(&[f.is_some() as u8])?;
        w.u64(f.unwrap_or(0))?;
    }
    w.str(measurements)?;
    if format_of(sim) >= 5 {
        let c = sim.clock();
        w.u64(c.step)?;
        w.f64(c.time)?;
        w.f64(c.shear_offset)?;
    }
    if format_of(sim) >= 6 {
        w.bytes(&[sim.bonds().is_some() as u8])?;
    }
    if let Some(b) = sim.bonds() {
        w.u64(b.bonds().len() as u64)?;
        for bond in b.bonds() {
            w.u32(bond.tags.0)?;
            w.u32(bond.tags.1)?;
            w.u32(bond.style as u32)?;
        }
        w.u64(b.angles().len() as u64)?;
        for a in b.angles() {
            w.u32(a.tags.0)?;
            w.u32(a.tags.1)?;
            w.u32(a.tags.2)?;
            w.u32(a.style as u32)?;
        }
    }
    if format_of(sim) >= 6 {
        let states = sim.bodies().map(|b| b.states()).unwrap_or_default();
        w.u64(states.len() as u64)?;
        for b in &states {
            for x in body_words(b) {
                w.f64(x)?;
            }
        }
    }
    w.u64(p.len() as u64)?;
    w.vectors(&p.positions)?;
    w.vectors(&p.velocities)?;
    w.vectors(&p.spins)?;
    for &t in &p.types {
        w.u32(t)?;
    }
    for &t in &p.tags {
        w.u32(t)?;
    }
    for im in &p.images {
        for &k in im {
            w.u32(k as u32)?;
        }
    }
    w.vectors(sim.forces())?;
    w.vectors(sim.torques())
}

/// The format a checkpoint of `sim` is written in: 6 holds the topology of a run with
/// bonds and the states of rigid bodies (and the clock); 5 the clock of a run whose time step or shear rate
/// changed; a run with neither is written as format 4, byte for byte as before.
fn format_of<D: Dim>(sim: &Simulation<D>) -> u32 {
    if sim.bodies().is_some() || sim.bonds().is_some() {
        6
    } else if sim.clock() == Clock::default() {
        4
    } else {
        5
    }
}

/// The numbers of one body's state, in the order of the checkpoint: position,
/// orientation, velocity, angular momentum, force, torque.
fn body_words(b: &BodyState) -> Vec<f64> {
    let parts: [&[f64]; 6] = [
        &b.position,
        &b.orientation,
        &b.velocity,
        &b.angular_momentum,
        &b.force,
        &b.torque,
    ];
    parts.concat()
}

fn body_from_words(w: &[f64]) -> BodyState {
    let at = |k: usize| -> [f64; 3] { [w[k], w[k + 1], w[k + 2]] };
    BodyState {
        position: at(0),
        orientation: [w[3], w[4], w[5], w[6]],
        velocity: at(7),
        angular_momentum: at(10),
        force: at(13),
        torque: at(16),
    }
}

/// The numbers per body in a checkpoint.
const BODY_WORDS: usize = 19;

fn header_of(format: u32, len: u64, hash: u64) -> [u8; 28] {
    let mut h = [0u8; 28];
    h[..8].copy_from_slice(MAGIC);
    h[8..12].copy_from_slice(&format.to_le_bytes());
    h[12..20].copy_from_slice(&len.to_le_bytes());
    h[20..28].copy_from_slice(&hash.to_le_bytes());
    h
}

fn header(payload: &[u8]) -> [u8; 28] {
    header_of(FORMAT, payload.len() as u64, fnv1a64(payload))
}

/// A payload with the header (magic, format, length, checksum) in front: a complete
/// checkpoint file if the payload is well formed. Public for fuzzing the decoder
/// behind the checksum.
pub fn seal(payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(payload.len() + 28);
    out.extend_from_slice(&header(payload));
    out.extend_from_slice(payload);
    out
}

/// Write `bytes` to `path` atomically: a temporary file, synced, renamed over `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_atomic_with(path, |f| f.write_all(bytes))
}

/// Fill a temporary file in the folder of `path` with `fill`, sync it and rename it
/// over `path`; on any error the temporary file is removed and `path` is untouched.
fn write_atomic_with(path: &Path, fill: impl FnOnce(&mut std::fs::File) -> std::io::Result<()>) -> std::io::Result<()> {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp"));
    let written = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        fill(&mut f)?;
        f.sync_all()
    })();
    if let Err(e) = written.and_then(|_| std::fs::rename(&tmp, path)) {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// Decode checkpoint bytes (header, checksum, metadata).
pub fn decode(bytes: &[u8]) -> Result<Checkpoint, String> {
    let header = bytes.get(..28).ok_or_else(not_a_checkpoint)?;
    let (format, len, sum) = check_header(header, bytes.len() as u64 - 28)?;
    if fnv1a64(&bytes[28..]) != sum {
        return Err(CHECKSUM.into());
    }
    let mut r = Reader::new(&bytes[28..], len, FNV_OFFSET);
    let mut ck = decode_metadata(&mut r, format)?;
    let start = (28 + len - r.left) as usize;
    ck.state = State::Bytes(bytes[start..].to_vec());
    Ok(ck)
}

const CHECKSUM: &str = "the checkpoint's checksum does not match its contents (corrupted)";

fn not_a_checkpoint() -> String {
    "this is not an fpmd checkpoint (wrong magic bytes)".into()
}

/// Magic, format and length of the 28-byte header, against the `present` payload
/// bytes; returns the format, the payload length and its checksum.
fn check_header(h: &[u8], present: u64) -> Result<(u32, u64, u64), String> {
    if h.len() < 28 || &h[..8] != MAGIC {
        return Err(not_a_checkpoint());
    }
    let format = u32::from_le_bytes(h[8..12].try_into().unwrap());
    if !(OLDEST_FORMAT..=FORMAT).contains(&format) {
        return Err(format!(
            "checkpoint format {format} is not one of the formats {OLDEST_FORMAT} to {FORMAT} this fpmd reads"
        ));
    }
    let len = u64::from_le_bytes(h[12..20].try_into().unwrap());
    let sum = u64::from_le_bytes(h[20..28].try_into().unwrap());
    if present < len {
        return Err(format!(
            "the checkpoint is truncated: {present} of {len} bytes of state are present"
        ));
    }
    if present != len {
        return Err("the checkpoint has trailing bytes after its state (corrupted)".into());
    }
    Ok((format, len, sum))
}

/// The metadata at the start of a payload.
fn decode_metadata<R: Read>(r: &mut Reader<R>, format: u32) -> Result<Checkpoint, String> {
    let program_version = r.str()?;
    let config = r.str()?;
    let dimension = r.u32()? as usize;
    if dimension != 2 && dimension != 3 {
        return Err(format!("the checkpoint claims dimension {dimension} (corrupted)"));
    }
    let step = r.u64()?;
    let mut offsets = OutputOffsets {
        thermo: r.u64()?,
        trajectory: r.u64()?,
        ..OutputOffsets::default()
    };
    if format >= 4 {
        let mut fingerprint = || -> Result<Option<u64>, String> {
            let present = r.u8()?;
            let value = r.u64()?;
            match present {
                0 => Ok(None),
                1 => Ok(Some(value)),
                _ => Err("the checkpoint's output fingerprints do not decode (corrupted)".into()),
            }
        };
        offsets.thermo_fingerprint = fingerprint()?;
        offsets.trajectory_fingerprint = fingerprint()?;
    }
    let measurements = if format >= 3 { r.str()? } else { String::new() };
    let clock = if format >= 5 {
        let c = Clock {
            step: r.u64()?,
            time: r.f64()?,
            shear_offset: r.f64()?,
        };
        if c.step > step || !c.time.is_finite() || !c.shear_offset.is_finite() {
            return Err("the checkpoint's clock does not decode (corrupted)".into());
        }
        c
    } else {
        Clock::default()
    };
    let topology = if format >= 6 {
        match r.u8()? {
            0 => None,
            1 => Some(decode_topology(r)?),
            _ => return Err("the checkpoint's bonds and angles do not decode (corrupted)".into()),
        }
    } else {
        None
    };
    let mut bodies = vec![];
    if format >= 6 {
        let n = r.u64()?;
        if n > 1 << 24 {
            return Err("the checkpoint's body count does not decode (corrupted)".into());
        }
        for _ in 0..n {
            let mut w = [0.0; BODY_WORDS];
            for x in w.iter_mut() {
                *x = r.f64()?;
            }
            bodies.push(body_from_words(&w));
        }
    }
    Ok(Checkpoint {
        program_version,
        config,
        dimension,
        step,
        offsets,
        measurements,
        clock,
        topology,
        bodies,
        format,
        state: State::Bytes(vec![]),
    })
}

/// The bonds and angles of a format-6 checkpoint; the tags and types are checked
/// against the run when its bonds term is made ([`crate::polymers::bonds_term_of`]).
fn decode_topology<R: Read>(r: &mut Reader<R>) -> Result<Topology, String> {
    let corrupted = |_| "the checkpoint's bonds and angles do not decode (corrupted)".to_string();
    let mut t = Topology::default();
    // Each count is checked by the reads it makes: a count past the payload fails.
    let bonds = r.u64().map_err(corrupted)?;
    for _ in 0..bonds {
        let (a, b, style) = (r.u32(), r.u32(), r.u32());
        t.bonds.push(Bond {
            tags: (a.map_err(corrupted)?, b.map_err(corrupted)?),
            style: style.map_err(corrupted)? as usize,
        });
    }
    let angles = r.u64().map_err(corrupted)?;
    for _ in 0..angles {
        let (a, v, c, style) = (r.u32(), r.u32(), r.u32(), r.u32());
        t.angles.push(Angle {
            tags: (a.map_err(corrupted)?, v.map_err(corrupted)?, c.map_err(corrupted)?),
            style: style.map_err(corrupted)? as usize,
        });
    }
    Ok(t)
}

/// Read and check a checkpoint file: its header, metadata and checksum (the whole
/// file is read once, in pieces); the particle state stays in the file until
/// [`Checkpoint::snapshot`] decodes it from there.
pub fn read(path: &Path) -> Result<Checkpoint, String> {
    let open = || std::fs::File::open(path).map_err(|e| format!("cannot read the checkpoint {}: {e}", path.display()));
    let at = |e: String| format!("{}: {e}", path.display());
    let mut f = std::io::BufReader::new(open()?);
    let size = f.get_ref().metadata().map(|m| m.len()).unwrap_or(0);
    let mut header = [0u8; 28];
    if size < 28 {
        return Err(at(not_a_checkpoint()));
    }
    f.read_exact(&mut header)
        .map_err(|e| at(format!("cannot read the header: {e}")))?;
    let (format, len, sum) = check_header(&header, size - 28).map_err(at)?;
    let mut r = Reader::new(f, len, FNV_OFFSET);
    let mut ck = match decode_metadata(&mut r, format) {
        Ok(ck) => ck,
        Err(e) => {
            // Say "corrupted" by the checksum when it fails, as `decode` does.
            let mut whole = Reader::new(std::io::BufReader::new(open()?), len + 28, 0);
            let mut h = [0u8; 28];
            whole.fill(&mut h).map_err(at)?;
            whole.hash = FNV_OFFSET;
            whole.skip_rest().map_err(at)?;
            return Err(at(if whole.hash != sum { CHECKSUM.into() } else { e }));
        }
    };
    let (hash_before, left) = (r.hash, r.left);
    r.skip_rest().map_err(at)?;
    if r.hash != sum {
        return Err(at(CHECKSUM.into()));
    }
    ck.state = State::File {
        path: path.to_path_buf(),
        offset: 28 + len - left,
        len: left,
        hash_before,
        sum,
    };
    Ok(ck)
}

impl Checkpoint {
    /// Free the encoded state (after [`Checkpoint::snapshot`]): the metadata stay.
    pub fn release_state(&mut self) {
        self.state = State::Bytes(Vec::new());
    }

    /// The state, for dimension `D` (which must match); [`Checkpoint::release_state`]
    /// frees the encoded bytes once it is no longer needed. A checkpoint [`read`] from
    /// a file is decoded from the file, checked against its checksum again (the file
    /// must not have changed since).
    pub fn snapshot<D: Dim>(&self) -> Result<Snapshot<D>, String> {
        if self.dimension != D::D {
            return Err(format!("the checkpoint is {}D, not {}D", self.dimension, D::D));
        }
        match &self.state {
            State::Bytes(b) => self
                .decode_state(Reader::new(&b[..], b.len() as u64, 0))
                .map(|(s, _)| s),
            State::File {
                path,
                offset,
                len,
                hash_before,
                sum,
            } => {
                let at = |e: String| format!("{}: {e}", path.display());
                let mut f =
                    std::fs::File::open(path).map_err(|e| at(format!("cannot read the checkpoint again: {e}")))?;
                f.seek(SeekFrom::Start(*offset))
                    .map_err(|e| at(format!("cannot seek in the checkpoint: {e}")))?;
                let r = Reader::new(std::io::BufReader::new(f), *len, *hash_before);
                let (snap, hash) = self.decode_state(r).map_err(at)?;
                if hash != *sum {
                    return Err(at("the checkpoint changed while it was being read".into()));
                }
                Ok(snap)
            }
        }
    }

    /// Decode the particle state; returns it and the reader's final hash.
    fn decode_state<D: Dim, R: Read>(&self, mut r: Reader<R>) -> Result<(Snapshot<D>, u64), String> {
        let n = r.u64()? as usize;
        let position_like = if self.format == 1 { 4 } else { 3 };
        let per = (position_like * D::D + 2 * D::SPIN_DOF) * 8 + 20;
        if (n as u64).saturating_mul(per as u64) > self.state.len() {
            return Err("the checkpoint's particle count does not match its size (corrupted)".into());
        }
        let mut p = Particles::<D>::new(0);
        p.positions = r.vectors(n)?;
        p.velocities = r.vectors(n)?;
        p.spins = r.vectors(n)?;
        p.types = (0..n).map(|_| r.u32()).collect::<Result<_, _>>()?;
        p.tags = (0..n).map(|_| r.u32()).collect::<Result<_, _>>()?;
        p.images = (0..n)
            .map(|_| Ok([r.u32()? as i32, r.u32()? as i32, r.u32()? as i32]))
            .collect::<Result<_, String>>()?;
        let forces = r.vectors(n)?;
        let torques = r.vectors(n)?;
        if self.format == 1 {
            let _reference_positions: Vec<D::Vector> = r.vectors(n)?;
        }
        if r.left != 0 {
            return Err("the checkpoint has bytes left after its state (corrupted)".into());
        }
        let mut seen = vec![false; n];
        for &t in &p.tags {
            if (t as usize) >= n || std::mem::replace(&mut seen[t as usize], true) {
                return Err("the checkpoint's particle tags are not a permutation (corrupted)".into());
            }
        }
        Ok((
            Snapshot {
                step: self.step,
                clock: self.clock,
                particles: p,
                forces,
                torques,
            },
            r.hash,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fpmd_core::math::D2;

    /// A hand-built 2D checkpoint of one particle, in the order of `payload`.
    fn sample() -> Vec<u8> {
        seal(&sample_payload(FORMAT))
    }

    /// The payload of `sample` in a given format (1 also stores reference positions).
    fn sample_payload(format: u32) -> Vec<u8> {
        let mut w2 = Writer::new(vec![]);
        w2.str("0.1.0").unwrap();
        w2.str("version = 1").unwrap();
        w2.u32(2).unwrap();
        w2.u64(7).unwrap();
        w2.u64(100).unwrap();
        w2.u64(0).unwrap();
        if format >= 4 {
            w2.bytes(&[1]).unwrap();
            w2.u64(0xfeed).unwrap(); // thermo fingerprint
            w2.bytes(&[0]).unwrap();
            w2.u64(0).unwrap(); // no trajectory fingerprint
        }
        if format >= 3 {
            w2.str("{\"x\":1}").unwrap(); // measurement state
        }
        if format >= 5 {
            w2.u64(2).unwrap(); // the clock: step 2, time 0.5, shear offset 0.25
            w2.f64(0.5).unwrap();
            w2.f64(0.25).unwrap();
        }
        if format >= 6 {
            w2.bytes(&[1]).unwrap(); // a topology
            w2.u64(1).unwrap(); // the topology: one bond (of the particle to itself: decoded, not checked)
            for x in [0, 0, 1] {
                w2.u32(x).unwrap();
            }
            w2.u64(0).unwrap(); // no angle
            w2.u64(0).unwrap(); // no bodies
        }
        w2.u64(1).unwrap(); // one particle
        w2.vectors(&[fpmd_core::math::Vect([0.5, 0.25])]).unwrap(); // positions
        w2.vectors(&[fpmd_core::math::Vect([1.0, -1.0])]).unwrap(); // velocities
        w2.vectors(&[fpmd_core::math::Vect([0.3])]).unwrap(); // spins
        w2.u32(0).unwrap(); // type
        w2.u32(0).unwrap(); // tag
        for _ in 0..3 {
            w2.u32(0).unwrap(); // image
        }
        w2.vectors(&[fpmd_core::math::Vect([0.0, 0.0])]).unwrap(); // forces
        w2.vectors(&[fpmd_core::math::Vect([0.0])]).unwrap(); // torques
        if format == 1 {
            w2.vectors(&[fpmd_core::math::Vect([0.5, 0.25])]).unwrap(); // reference positions
        }
        w2.out
    }

    /// A payload sealed under an older format number.
    fn sealed_as(format: u32) -> Vec<u8> {
        let mut old = seal(&sample_payload(format));
        old[8..12].copy_from_slice(&format.to_le_bytes());
        old
    }

    /// The streamed file holds exactly the bytes of the in-memory encoding.
    #[test]
    fn a_streamed_checkpoint_equals_the_encoded_one() {
        use fpmd_core::prelude::*;
        let spec = ModelSpec {
            dimension: 2,
            kt: 1.0,
            number_density: 3.0,
            types: vec![ParticleType {
                name: "a".into(),
                mass: 1.0,
                inertia: Some(0.1),
            }],
            pairs: vec![PairSpec {
                types: (0, 0),
                cutoff: 1.0,
                conservative: Conservative::Dpd { a: 25.0 },
                dissipation: Dissipation::Friction {
                    gamma_par: 4.5,
                    gamma_perp: 4.5,
                    weight_par: Weight::Power { s: 2.0 },
                    weight_perp: Weight::Power { s: 2.0 },
                },
            }],
        };
        let model = Model::new(&spec).unwrap();
        let b = SimBox::<D2>::new(Vect([6.0, 6.0]), [true; 3]);
        let p = random_particles(&model, &b, &[108], 3);
        let settings = Settings {
            timestep: 0.01,
            integrator: Integrator::DpdVelocityVerlet { lambda: 0.5 },
            noise_form: NoiseForm::Projected,
            seed: 3,
        };
        let mut sim = Simulation::new(model, b, p, settings);
        sim.run(5).unwrap();
        let offsets = OutputOffsets {
            thermo: 12,
            trajectory: 34,
            thermo_fingerprint: Some(fingerprint(b"thermo")),
            trajectory_fingerprint: None,
        };
        let dir = std::env::temp_dir().join(format!("fpmd-ckpt-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("checkpoint");
        write_checkpoint(&path, &sim, "version = 1", offsets, "{}").unwrap();
        let streamed = std::fs::read(&path).unwrap();
        assert_eq!(streamed, encode_with_measurements(&sim, "version = 1", offsets, "{}"));
        let from_bytes = decode(&streamed).unwrap().snapshot::<D2>().unwrap();
        // Read from the file, decoded from the file: the same state.
        let ck = read(&path).unwrap();
        assert_eq!((ck.step, ck.offsets, ck.measurements.as_str()), (5, offsets, "{}"));
        assert_eq!(format!("{:?}", ck.snapshot::<D2>().unwrap()), format!("{from_bytes:?}"));
        // A file changed between reading its metadata and decoding its state.
        let mut changed = streamed.clone();
        let k = changed.len() - 3;
        changed[k] ^= 1;
        std::fs::write(&path, &changed).unwrap();
        assert!(ck
            .snapshot::<D2>()
            .unwrap_err()
            .contains("changed while it was being read"));
        // Files cut short or corrupted are refused by `read` as by `decode`.
        for cut in [0, 10, 27, 28, streamed.len() / 2, streamed.len() - 1] {
            std::fs::write(&path, &streamed[..cut]).unwrap();
            let e = read(&path).unwrap_err();
            assert!(
                e.contains("truncated") || e.contains("not an fpmd checkpoint"),
                "cut {cut}: {e}"
            );
        }
        for k in [30, 200, streamed.len() / 2, streamed.len() - 1] {
            let mut bad = streamed.clone();
            bad[k] ^= 0x10;
            std::fs::write(&path, &bad).unwrap();
            assert!(read(&path).unwrap_err().contains("checksum"), "byte {k}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn checkpoints_of_formats_1_to_3_still_decode() {
        for format in [1, 2, 3] {
            let ck = decode(&sealed_as(format)).unwrap();
            assert_eq!(ck.measurements.is_empty(), format < 3, "format {format}");
            assert_eq!(ck.offsets.thermo_fingerprint, None, "format {format}");
            let snap = ck.snapshot::<D2>().unwrap();
            assert_eq!(snap.particles.velocities[0].0, [1.0, -1.0]);
        }
        // The format 1 payload read as format 2 has bytes left over.
        let mut as_2 = seal(&sample_payload(1));
        as_2[8..12].copy_from_slice(&2u32.to_le_bytes());
        assert!(decode(&as_2).unwrap().snapshot::<D2>().is_err());
    }

    #[test]
    fn a_sealed_state_decodes() {
        let ck = decode(&sample()).unwrap();
        assert_eq!((ck.dimension, ck.step, ck.offsets.thermo), (2, 7, 100));
        assert_eq!(
            (ck.offsets.thermo_fingerprint, ck.offsets.trajectory_fingerprint),
            (Some(0xfeed), None)
        );
        assert_eq!(ck.measurements, "{\"x\":1}");
        let t = ck.topology.as_ref().expect("a format-6 checkpoint holds its topology");
        assert_eq!((t.bonds[0].tags, t.bonds[0].style, t.angles.len()), ((0, 0), 1, 0));
        let snap = ck.snapshot::<D2>().unwrap();
        assert_eq!(snap.particles.velocities[0].0, [1.0, -1.0]);
        assert!(ck.snapshot::<fpmd_core::math::D3>().is_err());
    }

    #[test]
    fn truncated_corrupted_and_foreign_files_are_refused() {
        let good = sample();
        for cut in [0, 10, 27, 28, good.len() / 2, good.len() - 1] {
            let e = decode(&good[..cut]).unwrap_err();
            assert!(
                e.contains("truncated") || e.contains("not an fpmd checkpoint"),
                "cut {cut}: {e}"
            );
        }
        for k in 28..good.len() {
            let mut bad = good.clone();
            bad[k] ^= 0x10;
            let e = decode(&bad).unwrap_err();
            assert!(e.contains("checksum"), "byte {k}: {e}");
        }
        let mut longer = good.clone();
        longer.push(0);
        assert!(decode(&longer).unwrap_err().contains("trailing"));
        assert!(decode(b"version = 1\n[system]\n...............")
            .unwrap_err()
            .contains("not an fpmd checkpoint"));
        let mut other = good.clone();
        other[8] = 9;
        assert!(decode(&other).unwrap_err().contains("format 9"));
    }

    #[test]
    fn a_state_that_passes_the_checksum_but_is_inconsistent_is_refused() {
        // A particle count larger than the data, sealed with a valid checksum.
        let mut w = Writer::new(vec![]);
        w.str("0.1.0").unwrap();
        w.str("version = 1").unwrap();
        w.u32(2).unwrap();
        w.u64(0).unwrap();
        w.u64(0).unwrap();
        w.u64(0).unwrap();
        w.bytes(&[0; 18]).unwrap(); // no output fingerprints
        w.str("").unwrap();
        w.bytes(&[0; 24]).unwrap(); // the clock (format 5): step 0, time 0, offset 0
        let before_topology = w.out.clone();
        w.bytes(&[1]).unwrap(); // a topology (format 6): no bonds, no angles
        w.bytes(&[0; 16]).unwrap();
        w.u64(0).unwrap(); // no bodies
        w.u64(1 << 40).unwrap();
        let ck = decode(&seal(&w.out)).unwrap();
        assert!(ck.snapshot::<D2>().unwrap_err().contains("particle count"));
        // A bond count past the end of the payload.
        let mut w = Writer::new(before_topology.clone());
        w.bytes(&[1]).unwrap();
        w.u64(1 << 40).unwrap();
        w.u64(0).unwrap();
        assert_eq!(
            decode(&seal(&w.out)).unwrap_err(),
            "the checkpoint's bonds and angles do not decode (corrupted)"
        );
        // A body count past the end of the payload.
        let mut w = Writer::new(before_topology);
        w.bytes(&[0]).unwrap();
        w.u64(1 << 20).unwrap();
        w.u64(0).unwrap();
        assert!(decode(&seal(&w.out)).is_err());
    }
}
