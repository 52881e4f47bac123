//! `fpmd._fpmd`: the native module of the `fpmd` Python package.
//!
//! A [`PySimulation`] owns a core simulation (2D or 3D), the configuration it was
//! built from (with overrides) and the thermo history recorded while it runs. Runs go
//! step by step exactly as in the `fpmd` command (same configuration and seed give
//! bit-identical states and thermo rows), in chunks of about 50 ms during which the
//! GIL is released; between chunks pending signals are handled, so Ctrl-C stops a run
//! between two steps and leaves the simulation usable.

mod convert;

use convert::{array2, by_tag, int_array2, py_value, read_ints, read_rows, toml_value};
use fpmd_core::boundary::SimBox;
use fpmd_core::math::{Dim, VectorOps, D2, D3};
use fpmd_core::model::Model;
use fpmd_core::simulation::Simulation as CoreSim;
use fpmd_core::state::Particles;
use fpmd_io::checkpoint::{self, OutputOffsets};
use fpmd_io::config::{Config, InitialConfig, Resolved};
use fpmd_io::files::{gsd, lammps_data};
use fpmd_io::{setup, thermo, xyz};
use numpy::ndarray::Array1;
use numpy::IntoPyArray;
use pyo3::exceptions::{
    PyFileNotFoundError, PyImportError, PyIsADirectoryError, PyOSError, PyPermissionError, PyRuntimeError, PyValueError,
};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyTuple};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// The wall time a run holds between two looks at Python (signals, other threads get
/// no more than this latency added by a run).
const CHUNK_SECONDS: f64 = 0.05;

/// The file names of a run folder, as the `fpmd` command writes them.
const THERMO: &str = "thermo.csv";
const TRAJECTORY: &str = "trajectory.xyz";
const CONFIG_COPY: &str = "config.toml";

/// A core simulation of either dimension.
enum Inner {
    D2(CoreSim<D2>),
    D3(CoreSim<D3>),
}

/// `with_sim!(inner, s => expr)`: `expr` with `s` the simulation of either dimension.
macro_rules! with_sim {
    ($inner:expr, $s:ident => $body:expr) => {
        match $inner {
            Inner::D2($s) => $body,
            Inner::D3($s) => $body,
        }
    };
}

fn value_error(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}

/// An OSError of the subclass Python uses for this kind of I/O error, with `msg`.
fn os_error(e: &std::io::Error, msg: String) -> PyErr {
    use std::io::ErrorKind::*;
    match e.kind() {
        NotFound => PyFileNotFoundError::new_err(msg),
        PermissionDenied => PyPermissionError::new_err(msg),
        IsADirectory => PyIsADirectoryError::new_err(msg),
        _ => PyOSError::new_err(msg),
    }
}

/// A fluid-particle-model simulation (Español 1997): particles with position r,
/// velocity v and spin ω, a soft conservative force, a non-central friction coupling
/// velocities and spins, and thermal noise tied to it by the fluctuation–dissipation
/// theorem. DPD and transverse DPD are special cases.
///
/// Build one with `Simulation.from_file(path)`, `Simulation.from_toml(text)`,
/// `Simulation.from_dict(config)` (the schema of the `fpmd` command's TOML files) or
/// `Simulation.load_checkpoint(path)`. Units are those of the configuration: lengths
/// as the box and cutoffs, energies as kT, masses as the types' masses, and time in
/// the derived unit length·sqrt(mass/energy), that of `integrator.timestep`.
///
/// The same configuration and seed give the same run, bit for bit, as
/// `fpmd run CONFIG`, whatever the number of threads.
#[pyclass(module = "fpmd._fpmd", name = "Simulation")]
pub struct PySimulation {
    inner: Inner,
    config: Config,
    resolved: Resolved,
    /// Thermo rows (the columns of `thermo::columns`), step 0 or the loaded
    /// checkpoint's rows first.
    history: Vec<Vec<f64>>,
    /// Why the simulation cannot go on, after a blow-up.
    failed: Option<String>,
    pool: Option<Arc<rayon::ThreadPool>>,
}

fn make_pool(threads: Option<usize>) -> PyResult<Option<Arc<rayon::ThreadPool>>> {
    match threads {
        None => Ok(None),
        Some(0) => Err(value_error("threads = 0: give at least 1 thread")),
        Some(t) => rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .map(|p| Some(Arc::new(p)))
            .map_err(|e| PyRuntimeError::new_err(format!("cannot start {t} threads: {e}"))),
    }
}

fn install<R: Send>(pool: &Option<Arc<rayon::ThreadPool>>, f: impl FnOnce() -> R + Send) -> R {
    match pool {
        Some(p) => p.install(f),
        None => f(),
    }
}

/// Put `particles` into `sim` at the same step: sorted by cell, neighbour list rebuilt,
/// forces, torques and virial evaluated at the new state with the actual velocities
/// and this step's noise.
fn restart<D: Dim>(sim: &mut CoreSim<D>, particles: Particles<D>) {
    sim.particles = particles;
    sim.recompute_forces();
}

/// Advance `n` steps exactly as the command does (the virial on thermo steps, and on
/// the last step if `virial_at_end`, so that `observables()` has it then), recording
/// thermo rows every `thermo_every` steps. Returns the steps done, and the message of
/// a blow-up.
fn advance<D: Dim>(
    sim: &mut CoreSim<D>,
    n: u64,
    virial_at_end: bool,
    thermo_every: u64,
    history: &mut Vec<Vec<f64>>,
) -> (u64, Option<String>) {
    for k in 0..n {
        let next = sim.step + 1;
        let thermo_now = next % thermo_every == 0;
        let last = k + 1 == n;
        let virial = thermo_now || (virial_at_end && last);
        // As the command does: nothing reads the state between these steps, so a
        // step's closing kick can wait for the next step's first pass.
        if let Err(e) = sim.step_holding(virial, !(thermo_now || last)) {
            return (k, Some(e.to_string()));
        }
        if thermo_now {
            history.push(thermo::values(&sim.thermo(), D::D));
        }
    }
    (n, None)
}

/// The thermo values now; the pair parts are NaN when the last force evaluation
/// computed no virial (just after loading a checkpoint).
fn observables<D: Dim>(sim: &CoreSim<D>) -> Vec<f64> {
    let mut v = thermo::values(&sim.thermo(), D::D);
    if sim.virial().is_none() {
        for (k, name) in thermo::columns(D::D).iter().enumerate() {
            if (name.starts_with("pressure") && name != "pressure_kinetic") || name == "potential_energy" {
                v[k] = f64::NAN;
            }
        }
    }
    v
}

/// One row as the command writes it in thermo.csv.
fn csv_row(values: &[f64]) -> String {
    let mut s = format!("{}", values[0] as u64);
    for x in &values[1..] {
        s.push(',');
        s.push_str(&format!("{x}"));
    }
    s.push('\n');
    s
}

/// The thermo rows of `dir/thermo.csv` up to `len` bytes, if that file is there and
/// belongs to a run of dimension `d`.
fn rows_beside(dir: &Path, len: u64, d: usize) -> Vec<Vec<f64>> {
    let Ok(bytes) = std::fs::read(dir.join(THERMO)) else {
        return vec![];
    };
    if (bytes.len() as u64) < len || len == 0 {
        return vec![];
    }
    let Ok(text) = std::str::from_utf8(&bytes[..len as usize]) else {
        return vec![];
    };
    match thermo::parse(text) {
        Ok((cols, rows)) if cols == thermo::columns(d) => rows,
        _ => vec![],
    }
}

/// The folder a new simulation's `[initial]` file is named relative to.
struct Start {
    base: PathBuf,
}

/// The configuration in `text`, starting from the state in the file `initial` (its
/// `frame`) instead of its `[initial]` where given.
fn parse_starting(text: &str, initial: Option<PathBuf>, frame: Option<i64>) -> Result<Config, String> {
    let initial = match (initial, frame) {
        (Some(file), frame) => Some(InitialConfig {
            file: Some(file.display().to_string()),
            frame,
            ..Default::default()
        }),
        (None, Some(_)) => return Err("frame applies with initial = a GSD or XYZ file only".into()),
        (None, None) => None,
    };
    Config::parse_with_initial(text, initial).map_err(|e| e.0)
}

impl PySimulation {
    /// `start.base`: the folder an `[initial]` file is named relative to.
    fn build(
        config: Config,
        origin: Option<&str>,
        start: Start,
        seed: Option<u64>,
        threads: Option<usize>,
    ) -> PyResult<Self> {
        let mut config = config;
        if let Some(s) = seed {
            config.system.seed = s;
        }
        let in_origin = |e: fpmd_io::config::ConfigError| match origin {
            Some(o) => value_error(format!("{o}: {}", e.0)),
            None => value_error(e.0),
        };
        let config = fpmd_io::initial::complete(&config, &start.base).map_err(in_origin)?;
        let resolved = config.resolve().map_err(|e| match origin {
            Some(o) => value_error(format!("{o}: {}", e.0)),
            None => value_error(e.0),
        })?;
        let pool = make_pool(threads)?;
        let inner = install(&pool, || match resolved.model_spec.dimension {
            2 => setup::fresh::<D2>(&resolved).map(Inner::D2),
            _ => setup::fresh::<D3>(&resolved).map(Inner::D3),
        })
        .map_err(value_error)?;
        let first = with_sim!(&inner, s => thermo::values(&s.thermo(), s.model.dimension));
        Ok(PySimulation {
            inner,
            config,
            resolved,
            history: vec![first],
            failed: None,
            pool,
        })
    }

    fn dimension(&self) -> usize {
        self.resolved.model_spec.dimension
    }

    fn n(&self) -> usize {
        with_sim!(&self.inner, s => s.particles.len())
    }

    fn model(&self) -> &Model {
        with_sim!(&self.inner, s => &s.model)
    }

    fn thermo_every(&self) -> u64 {
        self.config.run.thermo_every
    }

    fn check_usable(&self) -> PyResult<()> {
        match &self.failed {
            Some(m) => Err(PyRuntimeError::new_err(format!(
                "this simulation cannot go on: {m} (assign a new state, or load a checkpoint)"
            ))),
            None => Ok(()),
        }
    }

    /// Advance up to `n` steps (no GIL needed): the steps done, and a blow-up.
    fn advance(&mut self, n: u64, virial_at_end: bool) -> (u64, Option<String>) {
        let every = self.thermo_every();
        let history = &mut self.history;
        let (done, err) = match &mut self.inner {
            Inner::D2(s) => install(&self.pool, || advance(s, n, virial_at_end, every, history)),
            Inner::D3(s) => install(&self.pool, || advance(s, n, virial_at_end, every, history)),
        };
        if let Some(m) = &err {
            self.failed = Some(m.clone());
        }
        (done, err)
    }

    /// Change the particles through `f` (storage order; `index[tag]` is the storage
    /// index of a tag), then restart the force evaluation at the new state.
    fn edit(&mut self, f: impl Fn(&mut dyn ParticleEdit) -> PyResult<()>) -> PyResult<()> {
        match &mut self.inner {
            Inner::D2(s) => edit_sim(s, &f)?,
            Inner::D3(s) => edit_sim(s, &f)?,
        }
        self.failed = None;
        Ok(())
    }

    fn save(&self, path: &Path, outputs: bool) -> PyResult<()> {
        let d = self.dimension();
        let config_text = self.config.to_toml();
        let dir = path
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let mut offsets = OutputOffsets::default();
        if outputs {
            let mut text = thermo::header(d);
            for row in &self.history {
                text.push_str(&csv_row(row));
            }
            offsets.thermo = text.len() as u64;
            offsets.thermo_fingerprint = Some(checkpoint::fingerprint(text.as_bytes()));
            let write = |name: &str, bytes: &[u8]| -> PyResult<()> {
                let p = dir.join(name);
                checkpoint::write_atomic(&p, bytes)
                    .map_err(|e| os_error(&e, format!("cannot write {}: {e}", p.display())))
            };
            write(THERMO, text.as_bytes())?;
            write(CONFIG_COPY, config_text.as_bytes())?;
            if self.config.run.trajectory_every > 0 {
                let frame = with_sim!(&self.inner, s => xyz::frame(s));
                offsets.trajectory = frame.len() as u64;
                offsets.trajectory_fingerprint = Some(checkpoint::fingerprint(frame.as_bytes()));
                write(TRAJECTORY, frame.as_bytes())?;
            }
        }
        with_sim!(&self.inner, s => checkpoint::write_checkpoint(path, s, &config_text, offsets, ""))
            .map_err(|e| os_error(&e, format!("cannot write the checkpoint {}: {e}", path.display())))
    }

    fn load(path: &Path, threads: Option<usize>) -> PyResult<Self> {
        let bytes = std::fs::read(path)
            .map_err(|e| os_error(&e, format!("cannot read the checkpoint {}: {e}", path.display())))?;
        let ck = checkpoint::decode(&bytes).map_err(|e| value_error(format!("{}: {e}", path.display())))?;
        let config = Config::parse(&ck.config).map_err(|e| {
            value_error(format!(
                "{}: the stored configuration is invalid: {}",
                path.display(),
                e.0
            ))
        })?;
        let resolved = config
            .resolve()
            .map_err(|e| value_error(format!("{}: {}", path.display(), e.0)))?;
        let pool = make_pool(threads)?;
        let inner = match resolved.model_spec.dimension {
            2 => setup::from_checkpoint::<D2>(&resolved, &ck).map(Inner::D2),
            _ => setup::from_checkpoint::<D3>(&resolved, &ck).map(Inner::D3),
        }
        .map_err(|e| value_error(format!("{}: {e}", path.display())))?;
        let dir = path
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let history = rows_beside(dir, ck.offsets.thermo, resolved.model_spec.dimension);
        Ok(PySimulation {
            inner,
            config,
            resolved,
            history,
            failed: None,
            pool,
        })
    }
}

/// What a state edit may do to the particles of either dimension.
trait ParticleEdit {
    /// Set positions (tag order, `n × D`): wrapped into the box, image counters reset.
    fn set_positions(&mut self, data: &[f64]);
    fn set_velocities(&mut self, data: &[f64]);
    /// Set spins; `Err(tag)` if a frozen particle would get a spin.
    fn set_spins(&mut self, data: &[f64]) -> Result<(), usize>;
    /// Set types; zero the spins of particles whose new type is frozen.
    fn set_types(&mut self, data: &[u32]);
}

struct Editing<'a, D: Dim> {
    p: &'a mut Particles<D>,
    index: Vec<usize>,
    sim_box: &'a SimBox<D>,
    model: &'a Model,
}

impl<D: Dim> ParticleEdit for Editing<'_, D> {
    fn set_positions(&mut self, data: &[f64]) {
        for (tag, &i) in self.index.iter().enumerate() {
            let mut x = D::Vector::zero();
            for k in 0..D::D {
                x[k] = data[tag * D::D + k];
            }
            let mut image = [0; 3];
            self.sim_box.wrap(&mut x, &mut image);
            self.p.positions[i] = x;
            self.p.images[i] = image;
        }
    }
    fn set_velocities(&mut self, data: &[f64]) {
        for (tag, &i) in self.index.iter().enumerate() {
            for k in 0..D::D {
                self.p.velocities[i][k] = data[tag * D::D + k];
            }
        }
    }
    fn set_spins(&mut self, data: &[f64]) -> Result<(), usize> {
        let w = D::SPIN_DOF;
        for (tag, &i) in self.index.iter().enumerate() {
            let frozen = self.model.types[self.p.types[i] as usize].inertia.is_none();
            let row = &data[tag * w..(tag + 1) * w];
            if frozen && row.iter().any(|&x| x != 0.0) {
                return Err(tag);
            }
            for (k, &x) in row.iter().enumerate() {
                self.p.spins[i][k] = x;
            }
        }
        Ok(())
    }
    fn set_types(&mut self, data: &[u32]) {
        for (tag, &i) in self.index.iter().enumerate() {
            self.p.types[i] = data[tag];
            if self.model.types[data[tag] as usize].inertia.is_none() {
                self.p.spins[i] = D::Spin::zero();
            }
        }
    }
}

fn edit_sim<D: Dim>(sim: &mut CoreSim<D>, f: &dyn Fn(&mut dyn ParticleEdit) -> PyResult<()>) -> PyResult<()> {
    let mut p = sim.particles.clone();
    let index = p.index_by_tag();
    {
        let mut e = Editing {
            p: &mut p,
            index,
            sim_box: &sim.sim_box,
            model: &sim.model,
        };
        f(&mut e)?;
    }
    restart(sim, p);
    Ok(())
}

/// Run `steps` steps of `slf` in chunks, the GIL released during each; `done` counts
/// the steps made even when an error stops the run.
fn run_steps(
    slf: &Bound<'_, PySimulation>,
    steps: u64,
    callback: Option<&Bound<'_, PyAny>>,
    every: u64,
    done: &mut u64,
) -> PyResult<()> {
    let py = slf.py();
    slf.borrow().check_usable()?;
    let mut chunk: u64 = 1;
    let start = *done;
    while *done - start < steps {
        let made = *done - start;
        let to_callback = match callback {
            Some(_) => every - made % every,
            None => u64::MAX,
        };
        let n = chunk.min(steps - made).min(to_callback);
        // The virial where Python looks next (the end of the run, a callback), as the
        // command computes it only on thermo steps: chunk ends cost nothing extra.
        let virial_at_end = n == steps - made || n == to_callback;
        let t0 = Instant::now();
        let (k, err) = {
            let mut guard = slf.try_borrow_mut().map_err(|_| {
                PyRuntimeError::new_err("the simulation is in use (by another thread, or by the callback's caller)")
            })?;
            let this: &mut PySimulation = &mut guard;
            py.detach(|| this.advance(n, virial_at_end))
        };
        *done += k;
        if let Some(m) = err {
            return Err(PyRuntimeError::new_err(m));
        }
        let secs = t0.elapsed().as_secs_f64();
        chunk = if secs > 0.0 {
            ((n as f64) * CHUNK_SECONDS / secs).clamp(1.0, (4 * n).min(1 << 20) as f64) as u64
        } else {
            (4 * n).min(1 << 20)
        };
        py.check_signals()?;
        if let Some(cb) = callback {
            if (*done - start) % every == 0 {
                let r = cb.call1((slf,))?;
                if r.is_instance_of::<PyBool>() && !r.is_truthy()? {
                    break;
                }
            }
        }
    }
    Ok(())
}

fn check_steps(steps: i64, what: &str) -> PyResult<u64> {
    u64::try_from(steps).map_err(|_| value_error(format!("{what} = {steps}: must be ≥ 0")))
}

#[pymethods]
impl PySimulation {
    /// Build a simulation from a TOML configuration file (the `fpmd` command's
    /// format; see docs/configuration.md). `seed` overrides `system.seed` (as `fpmd run
    /// --seed`), `threads` sets the number of threads of this simulation (default: all
    /// cores), which never changes the results.
    ///
    /// Raises OSError if the file cannot be read, ValueError (with the message
    /// `fpmd run` prints) if the configuration is invalid.
    ///
    /// `initial` starts from the state in a file instead of the configuration's
    /// `[initial]`: a LAMMPS data file, a GSD or an extended-XYZ file (`frame`: which
    /// frame, default the last), whose box and counts fill what `[system]` leaves out
    /// (docs/configuration.md, "Initial state"). An `[initial]` file of the
    /// configuration is named relative to its folder.
    #[staticmethod]
    #[pyo3(signature = (path, *, seed = None, threads = None, initial = None, frame = None))]
    fn from_file(
        path: PathBuf,
        seed: Option<u64>,
        threads: Option<usize>,
        initial: Option<PathBuf>,
        frame: Option<i64>,
    ) -> PyResult<Self> {
        let text = std::fs::read_to_string(&path)
            .map_err(|e| os_error(&e, format!("cannot read the configuration {}: {e}", path.display())))?;
        let origin = path.display().to_string();
        let config = parse_starting(&text, initial, frame).map_err(|e| value_error(format!("{origin}: {e}")))?;
        let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let start = Start { base };
        Self::build(config, Some(&origin), start, seed, threads)
    }

    /// Build a simulation from the text of a TOML configuration. See `from_file`
    /// (files are named relative to the working folder).
    #[staticmethod]
    #[pyo3(signature = (text, *, seed = None, threads = None, initial = None, frame = None))]
    fn from_toml(
        text: &str,
        seed: Option<u64>,
        threads: Option<usize>,
        initial: Option<PathBuf>,
        frame: Option<i64>,
    ) -> PyResult<Self> {
        let config = parse_starting(text, initial, frame).map_err(value_error)?;
        let start = Start { base: PathBuf::new() };
        Self::build(config, None, start, seed, threads)
    }

    /// Write the current state as a one-frame GSD file (HOOMD schema, float32; the
    /// spin in `log/particles/spin`), as `run.trajectory_format = "gsd"` writes frames.
    fn write_gsd(&self, path: PathBuf) -> PyResult<()> {
        self.check_usable()?;
        let io = |e: String| PyOSError::new_err(e);
        let mut t = gsd::Trajectory::create(path).map_err(io)?;
        with_sim!(&self.inner, s => t.write_simulation(s)).map_err(io)?;
        t.flush().map_err(io)
    }

    /// Write the current state as a LAMMPS data file (`atom_style sphere` where some
    /// type has spin, `atomic` otherwise), as `run.final_data = true` writes final.data.
    fn write_data(&self, path: PathBuf) -> PyResult<()> {
        self.check_usable()?;
        let text = with_sim!(&self.inner, s => lammps_data::write_simulation(s));
        std::fs::write(&path, text).map_err(|e| os_error(&e, format!("cannot write {}: {e}", path.display())))
    }

    /// Build a simulation from a dict with the schema of the TOML configuration
    /// (`{"version": 1, "system": {...}, "types": [{...}], "pairs": [{...}],
    /// "integrator": {...}, "run": {...}}`); values are str, int, float, bool, lists
    /// and dicts (numpy scalars and arrays are accepted too). See `from_file`.
    #[staticmethod]
    #[pyo3(signature = (config, *, seed = None, threads = None))]
    fn from_dict(config: &Bound<'_, PyAny>, seed: Option<u64>, threads: Option<usize>) -> PyResult<Self> {
        let value = toml_value(config, "")?;
        if !value.is_table() {
            return Err(pyo3::exceptions::PyTypeError::new_err(
                "from_dict: the configuration must be a dict (a mapping of section names to tables)",
            ));
        }
        let text = toml::to_string(&value)
            .map_err(|e| value_error(format!("the configuration cannot be written as TOML: {e}")))?;
        let config = Config::parse(&text).map_err(|e| value_error(e.0))?;
        let start = Start { base: PathBuf::new() };
        Self::build(config, None, start, seed, threads)
    }

    /// Continue exactly from a checkpoint written by `fpmd run` or by
    /// `save_checkpoint`: the state, step and configuration are those stored. When a
    /// thermo.csv lies beside the checkpoint (a run folder), its rows up to the
    /// checkpoint become the start of `thermo()`'s history.
    ///
    /// Raises OSError if the file cannot be read, ValueError if it is not a valid
    /// checkpoint (with the messages of `fpmd run --resume`).
    #[staticmethod]
    #[pyo3(signature = (path, *, threads = None))]
    fn load_checkpoint(path: PathBuf, threads: Option<usize>) -> PyResult<Self> {
        Self::load(&path, threads)
    }

    /// Write the exact state to `path` (atomically: a temporary file, synced, renamed
    /// over `path`), in the format of the `fpmd` command's checkpoints: both
    /// `load_checkpoint` and `fpmd run --resume PATH` continue from it bit-identically.
    ///
    /// With `outputs=True` (default), the files `fpmd run --resume` needs are written
    /// beside it, overwriting those there: thermo.csv (this simulation's thermo
    /// history), config.toml and, when `run.trajectory_every > 0`, trajectory.xyz
    /// holding the current frame. With `outputs=False` only the checkpoint is written.
    #[pyo3(signature = (path, *, outputs = true))]
    fn save_checkpoint(&self, py: Python<'_>, path: PathBuf, outputs: bool) -> PyResult<()> {
        py.detach(|| self.save(&path, outputs))
    }

    /// Advance the simulation by `steps` time steps (default: up to the configured
    /// total `run.steps`, as `fpmd run` does). Thermo rows are recorded every
    /// `run.thermo_every` steps (see `thermo()`).
    ///
    /// `callback(sim)` is called after every `every` steps of this call (default
    /// `run.thermo_every`); if it returns False the run stops there.
    ///
    /// The GIL is released while steps are computed (other Python threads run), and
    /// Ctrl-C (KeyboardInterrupt) stops the run between two steps within about 50 ms;
    /// the simulation stays usable and `step_count` tells how far it got. A run that blows up
    /// raises RuntimeError with the message of `fpmd run` (the simulation then refuses
    /// to go on until a new state is assigned).
    #[pyo3(signature = (steps = None, *, callback = None, every = None))]
    fn run(
        slf: &Bound<'_, Self>,
        steps: Option<i64>,
        callback: Option<Bound<'_, PyAny>>,
        every: Option<i64>,
    ) -> PyResult<()> {
        let (steps, every) = {
            let s = slf.borrow();
            let steps = match steps {
                Some(k) => check_steps(k, "steps")?,
                None => with_sim!(&s.inner, x => s.config.run.steps.saturating_sub(x.step)),
            };
            let every = match every {
                Some(e) => check_steps(e, "every")?,
                None => s.thermo_every(),
            };
            (steps, every)
        };
        if every == 0 {
            return Err(value_error("every = 0: must be at least 1"));
        }
        let mut done = 0;
        run_steps(slf, steps, callback.as_ref(), every, &mut done)
    }

    /// Advance one time step.
    fn step(slf: &Bound<'_, Self>) -> PyResult<()> {
        let mut done = 0;
        run_steps(slf, 1, None, 1, &mut done)
    }

    /// An iterator that advances the simulation `every` steps at a time (default
    /// `run.thermo_every`) for `steps` steps in all (default: up to `run.steps`),
    /// yielding the simulation after each advance:
    /// `for sim in sim.iterate(1000, every=100): ...`.
    #[pyo3(signature = (steps = None, *, every = None))]
    fn iterate(slf: &Bound<'_, Self>, steps: Option<i64>, every: Option<i64>) -> PyResult<SimulationIterator> {
        let s = slf.borrow();
        let steps = match steps {
            Some(k) => check_steps(k, "steps")?,
            None => with_sim!(&s.inner, x => s.config.run.steps.saturating_sub(x.step)),
        };
        let every = match every {
            Some(e) => check_steps(e, "every")?,
            None => s.thermo_every(),
        };
        if every == 0 {
            return Err(value_error("every = 0: must be at least 1"));
        }
        Ok(SimulationIterator {
            sim: slf.clone().unbind(),
            remaining: steps,
            every,
        })
    }

    /// An exact, independent copy (continuing it gives the same run as continuing
    /// this one), with the same thermo history.
    fn copy(&self) -> Self {
        fn dup<D: Dim>(s: &CoreSim<D>) -> CoreSim<D> {
            let mut c = CoreSim::from_snapshot(s.model.clone(), s.sim_box.clone(), s.snapshot(), s.settings);
            c.set_external_forces_from_now(s.external_forces().clone());
            c.timings = s.timings;
            c
        }
        let inner = match &self.inner {
            Inner::D2(s) => Inner::D2(dup(s)),
            Inner::D3(s) => Inner::D3(dup(s)),
        };
        PySimulation {
            inner,
            config: self.config.clone(),
            resolved: self.resolved.clone(),
            history: self.history.clone(),
            failed: self.failed.clone(),
            pool: self.pool.clone(),
        }
    }

    /// The current observables, a dict with the columns of thermo.csv: step, time,
    /// temperature (translational, Σ m|v − V_cm|²/(D(N − 1)), in units of kT),
    /// spin_temperature (Σ I ω²/(D_rot N_spin); NaN without spins), pressure and its
    /// kinetic, conservative, dissipative and random parts (tr Π / D), the pressure
    /// tensor components pressure_xx, pressure_xy, ... (not symmetric), momentum_x/y/z,
    /// angular_momentum_x/y/z (orbital + spin, unwrapped positions), and the potential
    /// and kinetic energies per particle. The pair parts of the pressure and the
    /// potential energy are those of the last force evaluation, computed on thermo steps,
    /// at the end of `run()` and before a callback; they are NaN where that evaluation
    /// did not compute them (right after `load_checkpoint`, or after a run stopped by
    /// KeyboardInterrupt off a thermo step) until the next `run()` or `step()`.
    fn observables<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = self.dimension();
        let values = with_sim!(&self.inner, s => observables(s));
        let out = PyDict::new(py);
        for (name, v) in thermo::columns(d).iter().zip(values) {
            if name == "step" {
                out.set_item(name, v as u64)?;
            } else {
                out.set_item(name, v)?;
            }
        }
        Ok(out)
    }

    /// The thermo history: one row every `run.thermo_every` steps since the start
    /// (step 0, or the rows of the loaded checkpoint's thermo.csv), the same rows as
    /// thermo.csv of `fpmd run`, bit for bit. A dict of numpy arrays keyed by the
    /// thermo.csv column names (see `observables`; "step" is int64), or with
    /// `as_frame=True` a pandas DataFrame (ImportError without pandas).
    #[pyo3(signature = (*, as_frame = false))]
    fn thermo<'py>(&self, py: Python<'py>, as_frame: bool) -> PyResult<Bound<'py, PyAny>> {
        let cols = thermo::columns(self.dimension());
        let out = PyDict::new(py);
        for (k, name) in cols.iter().enumerate() {
            if k == 0 {
                let v: Vec<i64> = self.history.iter().map(|r| r[0] as i64).collect();
                out.set_item(name, Array1::from(v).into_pyarray(py))?;
            } else {
                let v: Vec<f64> = self.history.iter().map(|r| r[k]).collect();
                out.set_item(name, Array1::from(v).into_pyarray(py))?;
            }
        }
        if !as_frame {
            return Ok(out.into_any());
        }
        let pandas = py.import("pandas").map_err(|_| {
            PyImportError::new_err(
                "thermo(as_frame=True) needs pandas (pip install pandas); thermo() without it returns a dict of \
                 numpy arrays",
            )
        })?;
        pandas.getattr("DataFrame")?.call1((out,))
    }

    /// Forget the thermo history recorded so far (rows recorded from now on only).
    fn clear_thermo(&mut self) {
        self.history.clear();
    }

    /// The resolved model of every pair of types, as `fpmd check` prints it, sampled
    /// at `samples` values r = r_c (k + 1/2)/samples: a dict keyed by the pair of
    /// type names, each a dict with numpy arrays `r`, `potential` V(r), `force`
    /// −V′(r), `friction_par` and `friction_perp` (γ m T_par(r), γ m T_perp(r), force
    /// per velocity), `t_par` and `t_perp` (γ T(r) = friction / m, per time), `sigma_par`
    /// and `sigma_perp` (noise amplitudes sqrt(2 kT γ m T(r))), and the scalars `form`,
    /// `cutoff`, `mass` (the m used, the mean mass of the two types) and
    /// `noise_consistent` (T(r) positive semi-definite for every r).
    #[pyo3(signature = (samples = 100))]
    fn resolved_model<'py>(&self, py: Python<'py>, samples: usize) -> PyResult<Bound<'py, PyDict>> {
        if samples == 0 {
            return Err(value_error("samples = 0: must be at least 1"));
        }
        let model = self.model();
        let kt = model.kt;
        let out = PyDict::new(py);
        for p in model.describe(samples) {
            let d = PyDict::new(py);
            let col = |f: &dyn Fn(&fpmd_core::model::ResolvedRow) -> f64| {
                Array1::from(p.rows.iter().map(f).collect::<Vec<f64>>()).into_pyarray(py)
            };
            d.set_item("r", col(&|r| r.r))?;
            d.set_item("potential", col(&|r| r.potential))?;
            d.set_item("force", col(&|r| r.force))?;
            d.set_item("friction_par", col(&|r| r.friction_par))?;
            d.set_item("friction_perp", col(&|r| r.friction_perp))?;
            d.set_item("t_par", col(&|r| r.t_par))?;
            d.set_item("t_perp", col(&|r| r.t_perp))?;
            d.set_item("sigma_par", col(&|r| (2.0 * kt * r.friction_par.max(0.0)).sqrt()))?;
            d.set_item("sigma_perp", col(&|r| (2.0 * kt * r.friction_perp.max(0.0)).sqrt()))?;
            d.set_item("form", &p.form)?;
            d.set_item("cutoff", p.cutoff)?;
            d.set_item("mass", p.mass)?;
            d.set_item("noise_consistent", p.noise_consistent)?;
            let key = PyTuple::new(py, [p.types[0].as_str(), p.types[1].as_str()])?;
            out.set_item(key, d)?;
        }
        Ok(out)
    }

    /// Estimates of the largest stable time step (as `fpmd check` prints them): a
    /// dict with `conservative` (2/ω, ω an Einstein-frequency bound of the
    /// conservative force), `friction` (2/λ, λ the relaxation rate of the contact
    /// velocity) and `limit` (the smaller), in time units.
    fn timestep_limits<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let est = self.model().estimate_timestep(self.resolved.model_spec.number_density);
        let d = PyDict::new(py);
        d.set_item("conservative", est.conservative)?;
        d.set_item("friction", est.friction)?;
        d.set_item("limit", est.limit())?;
        Ok(d)
    }

    /// Positions r_i, shape (N, D), rows in tag order, wrapped into the box along
    /// periodic axes. Assigning sets them (array-like of shape (N, D)): they are
    /// wrapped into the box, the image counters are reset so that the unwrapped
    /// positions are the ones given, and forces, torques and virial are recomputed at
    /// the new state as at a fresh start (particles re-sorted, neighbour list rebuilt,
    /// friction with the actual velocities, the random force drawn for the current
    /// step). The step counter is kept.
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        let d = self.dimension();
        let data = with_sim!(&self.inner, s => by_tag(&s.particles.positions, &s.particles.tags));
        array2(py, data, d, false)
    }

    #[setter]
    fn set_positions(&mut self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        let data = read_rows(value, "positions", self.n(), self.dimension(), false)?;
        self.edit(|e| {
            e.set_positions(&data);
            Ok(())
        })
    }

    /// Velocities v_i, shape (N, D), in tag order. Assigning sets them and recomputes
    /// the forces (the friction depends on the velocities). The centre-of-mass
    /// velocity is not removed.
    #[getter]
    fn velocities<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        let d = self.dimension();
        let data = with_sim!(&self.inner, s => by_tag(&s.particles.velocities, &s.particles.tags));
        array2(py, data, d, false)
    }

    #[setter]
    fn set_velocities(&mut self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        let data = read_rows(value, "velocities", self.n(), self.dimension(), false)?;
        self.edit(|e| {
            e.set_velocities(&data);
            Ok(())
        })
    }

    /// Spins (angular velocities) ω_i in tag order: shape (N,) in 2D (ω_z), (N, 3) in
    /// 3D; 0 for particles of a frozen type. Assigning sets them (ValueError if a
    /// frozen particle would get a spin) and recomputes the forces.
    #[getter]
    fn spins<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        let (data, w) = with_sim!(&self.inner, s => (by_tag(&s.particles.spins, &s.particles.tags), spin_width(s)));
        array2(py, data, w, self.dimension() == 2)
    }

    #[setter]
    fn set_spins(&mut self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        let w = if self.dimension() == 2 { 1 } else { 3 };
        let data = read_rows(value, "spins", self.n(), w, true)?;
        let names: Vec<String> = self.model().types.iter().map(|t| t.name.clone()).collect();
        let types = self.type_indices();
        self.edit(|e| {
            e.set_spins(&data).map_err(|tag| {
                value_error(format!(
                    "spins: particle {tag} is of type \"{}\", whose spin is frozen (inertia = \"frozen\"): its spin \
                     must stay 0",
                    names[types[tag] as usize]
                ))
            })
        })
    }

    /// Type indices (into `type_names`), shape (N,), in tag order. Assigning sets them
    /// (integers in 0..len(type_names)); particles that become of a frozen type lose
    /// their spin; forces are recomputed.
    #[getter]
    fn types<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        let t: Vec<i64> = self.type_indices().into_iter().map(i64::from).collect();
        int_array2(py, t, 1, true)
    }

    #[setter]
    fn set_types(&mut self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        let nt = self.model().ntypes();
        let raw = read_ints(value, "types", self.n())?;
        let mut data = Vec::with_capacity(raw.len());
        for (tag, &t) in raw.iter().enumerate() {
            if t < 0 || t as usize >= nt {
                return Err(value_error(format!(
                    "types: particle {tag} has type {t}; allowed are 0 to {} (the indices of type_names)",
                    nt - 1
                )));
            }
            data.push(t as u32);
        }
        self.edit(|e| {
            e.set_types(&data);
            Ok(())
        })
    }

    /// Tags, shape (N,): the particles' identities, 0..N. Every array here is in tag
    /// order, so this is always `arange(N)` (read-only: the random numbers of a pair
    /// are keyed by its tags).
    #[getter]
    fn tags<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        int_array2(py, (0..self.n() as i64).collect(), 1, true)
    }

    /// Periodic image counters, shape (N, D) int64, in tag order: the unwrapped
    /// position is `positions + images * box` (read-only).
    #[getter]
    fn images<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        let d = self.dimension();
        let data = with_sim!(&self.inner, s => {
            let mut out = vec![0i64; s.particles.len() * d];
            for (im, &t) in s.particles.images.iter().zip(&s.particles.tags) {
                for k in 0..d {
                    out[t as usize * d + k] = im[k] as i64;
                }
            }
            out
        });
        int_array2(py, data, d, false)
    }

    /// Forces F_i of the last evaluation, shape (N, D), in tag order (with that step's
    /// noise; read-only).
    #[getter]
    fn forces<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        let d = self.dimension();
        let data = with_sim!(&self.inner, s => by_tag(s.forces(), &s.particles.tags));
        array2(py, data, d, false)
    }

    /// Torques N_i of the last evaluation, in tag order: (N,) in 2D, (N, 3) in 3D
    /// (read-only).
    #[getter]
    fn torques<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        let (data, w) = with_sim!(&self.inner, s => (by_tag(s.torques(), &s.particles.tags), spin_width(s)));
        array2(py, data, w, self.dimension() == 2)
    }

    /// The step counter: steps since the start of the run (step 0), the step of the
    /// current state. It keys the noise.
    #[getter]
    fn step_count(&self) -> u64 {
        with_sim!(&self.inner, s => s.step)
    }

    /// The simulated time, step × timestep.
    #[getter]
    fn time(&self) -> f64 {
        with_sim!(&self.inner, s => s.time())
    }

    /// The time step dt.
    #[getter]
    fn timestep(&self) -> f64 {
        self.resolved.settings.timestep
    }

    /// The dimension D (2 or 3).
    #[getter(dimension)]
    fn get_dimension(&self) -> usize {
        self.dimension()
    }

    /// The number of particles N.
    #[getter]
    fn n_particles(&self) -> usize {
        self.n()
    }

    fn __len__(&self) -> usize {
        self.n()
    }

    /// The box edge lengths, shape (D,).
    #[getter(r#box)]
    fn get_box<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        array2(py, self.resolved.box_lengths.clone(), 1, true)
    }

    /// Whether each axis is periodic, a tuple of D bools.
    #[getter]
    fn periodic<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        PyTuple::new(py, &self.resolved.periodic[..self.dimension()])
    }

    /// The thermal energy k_B T.
    #[getter(kT)]
    fn kt(&self) -> f64 {
        self.model().kt
    }

    /// The random seed.
    #[getter]
    fn seed(&self) -> u64 {
        self.resolved.settings.seed
    }

    /// The names of the particle types; `types` holds indices into this list.
    #[getter]
    fn type_names(&self) -> Vec<String> {
        self.model().types.iter().map(|t| t.name.clone()).collect()
    }

    /// The mass of each type.
    #[getter]
    fn masses(&self) -> Vec<f64> {
        self.model().types.iter().map(|t| t.mass).collect()
    }

    /// The moment of inertia of each type (None: frozen spin).
    #[getter]
    fn inertias(&self) -> Vec<Option<f64>> {
        self.model().types.iter().map(|t| t.inertia).collect()
    }

    /// The thermo interval run.thermo_every, in steps.
    #[getter(thermo_every)]
    fn get_thermo_every(&self) -> u64 {
        self.thermo_every()
    }

    /// The names of the thermo columns, as in thermo.csv.
    #[getter]
    fn thermo_columns(&self) -> Vec<String> {
        thermo::columns(self.dimension())
    }

    /// The configuration as run (with overrides) as a dict, in the schema of the TOML
    /// file (a copy: changing it changes nothing).
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v = toml::Value::try_from(&self.config)
            .map_err(|e| PyRuntimeError::new_err(format!("cannot convert the configuration: {e}")))?;
        py_value(py, &v)
    }

    /// The configuration as run (with overrides), as TOML text: what checkpoints
    /// store and `fpmd run` writes to config.toml.
    #[getter]
    fn config_toml(&self) -> String {
        self.config.to_toml()
    }

    /// The number of threads this simulation runs on.
    #[getter]
    fn threads(&self) -> usize {
        install(&self.pool, rayon::current_num_threads)
    }

    /// Wall time spent so far in neighbour search, forces and integration (seconds),
    /// and the number of neighbour-list builds.
    fn timings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let (t, builds) = with_sim!(&self.inner, s => (s.timings, s.cell_sorts()));
        let d = PyDict::new(py);
        d.set_item("neighbors", t.neighbors.as_secs_f64())?;
        d.set_item("forces", t.forces.as_secs_f64())?;
        d.set_item("integration", t.integration.as_secs_f64())?;
        d.set_item("cell_sorts", builds)?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        let step = with_sim!(&self.inner, s => s.step);
        format!(
            "<fpmd.Simulation {}D, {} particles, step {step}, dt = {}, kT = {}{}>",
            self.dimension(),
            self.n(),
            self.resolved.settings.timestep,
            self.model().kt,
            if self.failed.is_some() { ", failed" } else { "" }
        )
    }

    fn __copy__(&self) -> Self {
        self.copy()
    }

    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> Self {
        self.copy()
    }
}

impl PySimulation {
    fn type_indices(&self) -> Vec<u32> {
        with_sim!(&self.inner, s => {
            let mut t = vec![0; s.particles.len()];
            for (&ty, &tag) in s.particles.types.iter().zip(&s.particles.tags) {
                t[tag as usize] = ty;
            }
            t
        })
    }
}

fn spin_width<D: Dim>(_: &CoreSim<D>) -> usize {
    D::SPIN_DOF
}

/// Advances a simulation `every` steps at a time, yielding it: see
/// `Simulation.iterate`.
#[pyclass(module = "fpmd._fpmd")]
pub struct SimulationIterator {
    sim: Py<PySimulation>,
    remaining: u64,
    every: u64,
}

#[pymethods]
impl SimulationIterator {
    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__(&mut self, py: Python<'_>) -> PyResult<Option<Py<PySimulation>>> {
        if self.remaining == 0 {
            return Ok(None);
        }
        let n = self.every.min(self.remaining);
        let mut done = 0;
        let result = run_steps(self.sim.bind(py), n, None, n, &mut done);
        self.remaining -= done;
        result?;
        Ok(Some(self.sim.clone_ref(py)))
    }

    /// The steps left to run.
    #[getter]
    fn remaining(&self) -> u64 {
        self.remaining
    }
}

/// The thermo.csv column names for dimension `d` (2 or 3).
#[pyfunction]
fn thermo_columns(d: usize) -> PyResult<Vec<String>> {
    if d != 2 && d != 3 {
        return Err(value_error(format!("dimension {d}: allowed values are 2 and 3")));
    }
    Ok(thermo::columns(d))
}

/// Read a thermo.csv written by `fpmd run` into a dict of numpy arrays (the same form
/// as `Simulation.thermo()`); a last line cut short by a killed run is ignored.
#[pyfunction]
fn read_thermo<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let text =
        std::fs::read_to_string(&path).map_err(|e| os_error(&e, format!("cannot read {}: {e}", path.display())))?;
    let (cols, rows) = thermo::parse(&text).map_err(|e| value_error(format!("{}: {e}", path.display())))?;
    let out = PyDict::new(py);
    for (k, name) in cols.iter().enumerate() {
        if k == 0 && name == "step" {
            let v: Vec<i64> = rows.iter().map(|r| r[0] as i64).collect();
            out.set_item(name, Array1::from(v).into_pyarray(py))?;
        } else {
            let v: Vec<f64> = rows.iter().map(|r| r[k]).collect();
            out.set_item(name, Array1::from(v).into_pyarray(py))?;
        }
    }
    Ok(out)
}

/// The fluid particle model of Español, DPD and transverse DPD: the native module.
#[pymodule]
fn _fpmd(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PySimulation>()?;
    m.add_class::<SimulationIterator>()?;
    m.add_function(wrap_pyfunction!(thermo_columns, m)?)?;
    m.add_function(wrap_pyfunction!(read_thermo, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("CONFIG_VERSION", fpmd_io::config::CONFIG_VERSION)?;
    Ok(())
}
