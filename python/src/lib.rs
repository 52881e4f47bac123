//! `fpmd._fpmd`: the native module of the `fpmd` Python package.
//!
//! A [`PySimulation`] owns a core simulation (2D or 3D) and its run
//! ([`fpmd_io::run::Run`]: the measurements of `[analysis]` and, with an output
//! folder, the files of `fpmd run`), the configuration it was built from (with
//! overrides) and the thermo history recorded while it runs. Runs go through the run
//! loop of the `fpmd` command (same configuration and seed give bit-identical states,
//! thermo rows and files), in chunks of about 50 ms during which the GIL is released;
//! between chunks pending signals are handled, so Ctrl-C stops a run between two steps
//! and leaves the simulation usable.

mod convert;

use convert::{array2, by_tag, int_array2, merge_into, py_value, read_ints, read_rows, toml_value};
use fpmd_core::bodies::BodyState;
use fpmd_core::boundary::SimBox;
use fpmd_core::math::{Dim, VectorOps, D2, D3};
use fpmd_core::model::Model;
use fpmd_core::rng::{Rng, Stream};
use fpmd_core::simulation::Simulation as CoreSim;
use fpmd_core::state::initial::{add_streaming_profile, remove_drift, thermal_spin, thermal_velocity};
use fpmd_core::state::Particles;
use fpmd_io::checkpoint::{self, OutputOffsets};
use fpmd_io::config::{Config, InitialConfig, Resolved};
use fpmd_io::files::{gsd, lammps_data};
use fpmd_io::measure::Measurements;
use fpmd_io::run::{prepare_folder, writers::ThermoRows, Advance, Failure, FolderError, Run};
use fpmd_io::{setup, summary, thermo, xyz};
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

use fpmd_io::run::{CONFIG_COPY, THERMO, TRAJECTORY};

/// A core simulation of either dimension, and its run.
enum Inner {
    D2(CoreSim<D2>, Run<D2>),
    D3(CoreSim<D3>, Run<D3>),
}

/// `with_sim!(inner, s => expr)`: `expr` with `s` the simulation of either dimension.
macro_rules! with_sim {
    ($inner:expr, $s:ident => $body:expr) => {
        match $inner {
            Inner::D2($s, _) => $body,
            Inner::D3($s, _) => $body,
        }
    };
}

/// `with_run!(inner, s, r => expr)`: `expr` with `s` the simulation and `r` its run.
macro_rules! with_run {
    ($inner:expr, $s:ident, $r:ident => $body:expr) => {
        match $inner {
            Inner::D2($s, $r) => $body,
            Inner::D3($s, $r) => $body,
        }
    };
}

/// The run of `sim`, measuring `[analysis]` (continued from `state` where a
/// checkpoint holds it).
fn start_run<D: Dim>(
    sim: &mut CoreSim<D>,
    config: &Config,
    resolved: &Resolved,
    state: Option<&str>,
) -> Result<Run<D>, String> {
    let mut run = Run::new(config, sim);
    let equilibration = config.run.equilibration;
    let m = match state {
        Some(st) if !st.is_empty() && fpmd_io::measure::wanted(resolved) => {
            Some(Measurements::restore(resolved, equilibration, st, sim)?)
        }
        _ => Measurements::new(resolved, equilibration, sim)?,
    };
    run.set_measurements(m, sim);
    Ok(run)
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
///
/// The particle arrays (`positions`, `velocities`, `spins`, `types`, `forces`, ...)
/// are read-only copies in tag order: change the particles by assigning a whole
/// array, `x = sim.positions.copy(); x[0, 0] += 0.1; sim.positions = x`.
#[pyclass(module = "fpmd._fpmd", name = "Simulation")]
pub struct PySimulation {
    inner: Inner,
    config: Config,
    resolved: Resolved,
    /// Thermo rows (the columns of `thermo::columns`), step 0 or the loaded
    /// checkpoint's rows first.
    history: ThermoRows,
    /// The output folder, when runs write the command's files.
    output: Option<PathBuf>,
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

/// The thermo values now; the pair parts are NaN when the last force evaluation
/// computed no virial (just after loading a checkpoint).
fn observables<D: Dim>(sim: &CoreSim<D>) -> Vec<f64> {
    let mut v = thermo::values(&sim.thermo(), D::D);
    if sim.virial().is_none() {
        for (k, name) in thermo::columns_for(&sim.thermo(), D::D).iter().enumerate() {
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
/// has the thermo `columns` of the run.
fn rows_beside(dir: &Path, len: u64, columns: &[String]) -> Vec<Vec<f64>> {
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
        Ok((cols, rows)) if cols == columns => rows,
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
            2 => setup::fresh::<D2>(&resolved)
                .and_then(|mut s| start_run(&mut s, &config, &resolved, None).map(|r| Inner::D2(s, r))),
            _ => setup::fresh::<D3>(&resolved)
                .and_then(|mut s| start_run(&mut s, &config, &resolved, None).map(|r| Inner::D3(s, r))),
        })
        .map_err(value_error)?;
        let first = with_sim!(&inner, s => thermo::values(&s.thermo(), s.model.dimension));
        Ok(PySimulation {
            inner,
            config,
            resolved,
            history: ThermoRows(vec![first]),
            output: None,
            failed: None,
            pool,
        })
    }

    /// From now on, write the files of `fpmd run` into `dir` (made ready as the command
    /// does: refused if it holds a run, unless `force`).
    fn open_output(&mut self, dir: &Path, force: bool) -> PyResult<()> {
        if self.output.is_some() {
            return Err(value_error("this simulation already writes an output folder"));
        }
        prepare_folder(dir, force).map_err(|e| match e {
            FolderError::HoldsRun { held, .. } => value_error(format!(
                "the output folder {} already holds a run ({}); pass force=True to overwrite it, or choose \
                 another folder",
                dir.display(),
                held.join(", ")
            )),
            FolderError::Cannot(m) => PyOSError::new_err(m),
        })?;
        let config = &self.config;
        with_run!(&mut self.inner, s, r => install(&self.pool, || r.create_folder(dir, config, s)))
            .map_err(PyOSError::new_err)?;
        self.output = Some(dir.to_path_buf());
        Ok(())
    }

    /// `config` for the particles of `state` (their count and types).
    fn config_for(config: Config, state: &Bound<'_, PyAny>) -> PyResult<Config> {
        let n = state_count(state)?;
        let names: Vec<String> = config.types.iter().map(|t| t.name.clone()).collect();
        let types = match state.get_item("types") {
            Ok(t) => Some(state_types(&t, &names, n)?),
            Err(_) => None,
        };
        config_for_state(config, n, types.as_deref())
    }

    /// Apply a constructor's `state=` and `output=`.
    fn with_start(mut self, state: Option<&Bound<'_, PyAny>>, output: Option<PathBuf>, force: bool) -> PyResult<Self> {
        if let Some(st) = state {
            self.set_state(st)?;
        }
        if let Some(dir) = output {
            self.open_output(&dir, force)?;
        }
        Ok(self)
    }

    /// Take the particles of a `state=` dict (its count and types are already those
    /// of the configuration, [`config_for_state`]); what it leaves out is drawn as a new
    /// run draws it. The run starts again from this state.
    fn set_state(&mut self, state: &Bound<'_, PyAny>) -> PyResult<()> {
        let d = state.cast::<PyDict>()?;
        let (n, dim) = (self.n(), self.dimension());
        let names: Vec<String> = self.model().types.iter().map(|t| t.name.clone()).collect();
        let get = |k: &str| d.get_item(k);
        let types = get("types")?.map(|t| state_types(&t, &names, n)).transpose()?;
        let x = match get("positions")? {
            Some(x) => read_rows(&x, "state: positions", n, dim, false)?,
            None => return Err(value_error("state: positions is required (an array of shape (N, D))")),
        };
        let v = get("velocities")?
            .map(|v| read_rows(&v, "state: velocities", n, dim, false))
            .transpose()?;
        let w = if dim == 2 { 1 } else { 3 };
        let spins = get("spins")?
            .map(|v| read_rows(&v, "state: spins", n, w, true))
            .transpose()?;
        let seed = self.resolved.settings.seed;
        let types_now = types.clone().unwrap_or_else(|| vec![0; n]);
        self.edit(|e| {
            if let Some(t) = &types {
                e.set_types(t);
            }
            e.set_positions(&x);
            e.thermalize(seed, v.is_none(), spins.is_none());
            if let Some(v) = &v {
                e.set_velocities(v);
            }
            if let Some(sp) = &spins {
                e.set_spins(sp).map_err(|tag| {
                    value_error(format!(
                        "state: spins: particle {tag} is of type \"{}\", whose spin is frozen (inertia = \"frozen\"): \
                         its spin must be 0",
                        names[types_now[tag] as usize]
                    ))
                })?;
            }
            Ok(())
        })?;
        let (config, resolved) = (&self.config, &self.resolved);
        with_run!(&mut self.inner, s, r => {
            *r = start_run(s, config, resolved, None).map_err(value_error)?;
        });
        let first = with_sim!(&self.inner, s => thermo::values(&s.thermo(), s.model.dimension));
        self.history = ThermoRows(vec![first]);
        Ok(())
    }

    /// With an output folder: the checkpoint of the state now, the summary, and the
    /// tables and plots of the measurements (as `fpmd run` writes them at its end).
    fn close_outputs(&mut self, wall_time_s: f64, steps: u64) -> PyResult<()> {
        let Some(dir) = self.output.clone() else {
            return Ok(());
        };
        let threads = match &self.pool {
            Some(p) => p.current_num_threads(),
            None => rayon::current_num_threads(),
        };
        let (config, resolved) = (&self.config, &self.resolved);
        let written = with_run!(&mut self.inner, s, r => install(&self.pool, || {
            r.checkpoint(s)?;
            let perf = summary::Performance {
                wall_time_s,
                checkpoint_s: r.saving().as_secs_f64(),
                steps,
                threads,
                ranks: 1,
                communication: None,
            };
            summary::write(&dir, config, resolved, s, r.measurements.as_ref(), &perf)
        }));
        written.map(|_| ()).map_err(PyOSError::new_err)
    }

    fn dimension(&self) -> usize {
        self.resolved.model_spec.dimension
    }

    /// The thermo columns of this simulation (with walls, theirs after the others).
    fn columns(&self) -> Vec<String> {
        with_sim!(&self.inner, s => thermo::columns_for(&s.thermo(), s.model.dimension))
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

    /// Advance up to `n` steps through the run loop of the command (no GIL needed):
    /// the steps done, and why it stopped early (a blow-up, or an output that could not
    /// be written).
    fn advance(&mut self, n: u64, virial_at_end: bool) -> (u64, Option<PyErr>) {
        let history = &mut self.history;
        let (done, failure) = with_run!(&mut self.inner, s, r => install(&self.pool, || {
            let first = s.step;
            let call = Advance {
                steps: n,
                virial_at_end,
                observers: &mut [history],
                signal: &|| 0,
            };
            // A force term's own account of a blow-up (a bond overstretched) first.
            let failure = r.advance(s, call).err().map(|f| (s.term_failure(), f));
            (s.step - first, failure)
        }));
        let err = match failure {
            None => None,
            Some((cause, Failure::Step(e))) => {
                let m = cause.unwrap_or_else(|| e.to_string());
                self.failed = Some(m.clone());
                Some(PyRuntimeError::new_err(m))
            }
            Some((_, Failure::Write { message, kept })) => Some(PyOSError::new_err(match kept {
                Some(k) => format!("{message}; the checkpoint of step {k} is kept"),
                None => message,
            })),
        };
        (done, err)
    }

    /// Change the particles through `f` (storage order; `index[tag]` is the storage
    /// index of a tag), then restart the force evaluation at the new state.
    fn edit(&mut self, f: impl Fn(&mut dyn ParticleEdit) -> PyResult<()>) -> PyResult<()> {
        match &mut self.inner {
            Inner::D2(s, _) => edit_sim(s, &f)?,
            Inner::D3(s, _) => edit_sim(s, &f)?,
        }
        self.failed = None;
        Ok(())
    }

    fn save(&self, path: &Path, outputs: bool) -> PyResult<()> {
        let config_text = self.config.to_toml();
        let dir = path
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        if !dir.is_dir() {
            return Err(PyFileNotFoundError::new_err(format!(
                "cannot write the checkpoint {}: the folder {} does not exist",
                path.display(),
                dir.display()
            )));
        }
        let mut offsets = OutputOffsets::default();
        if outputs {
            let mut text = self.columns().join(",") + "\n";
            for row in &self.history.0 {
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
        let state = with_run!(&self.inner, _s, r => r.record().measurements);
        with_sim!(&self.inner, s => checkpoint::write_checkpoint(path, s, &config_text, offsets, &state))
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
        let state = Some(ck.measurements.as_str());
        let inner = install(&pool, || match resolved.model_spec.dimension {
            2 => setup::from_checkpoint::<D2>(&resolved, &ck)
                .and_then(|mut s| start_run(&mut s, &config, &resolved, state).map(|r| Inner::D2(s, r))),
            _ => setup::from_checkpoint::<D3>(&resolved, &ck)
                .and_then(|mut s| start_run(&mut s, &config, &resolved, state).map(|r| Inner::D3(s, r))),
        })
        .map_err(|e| value_error(format!("{}: {e}", path.display())))?;
        let dir = path
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let columns = with_sim!(&inner, s => thermo::columns_for(&s.thermo(), s.model.dimension));
        let history = ThermoRows(rows_beside(dir, ck.offsets.thermo, &columns));
        Ok(PySimulation {
            inner,
            config,
            resolved,
            history,
            output: None,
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
    /// Draw velocities and (or) spins from the Maxwell–Boltzmann distribution at kT for
    /// each particle's type, as a new run does (its stream of `seed`, keyed by tag; the
    /// velocities without drift, plus the streaming profile under shear).
    fn thermalize(&mut self, seed: u64, velocities: bool, spins: bool);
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
    fn thermalize(&mut self, seed: u64, velocities: bool, spins: bool) {
        let rng = Rng::new(seed, Stream::InitialVelocities);
        let kt = self.model.kt;
        for i in 0..self.p.len() {
            let (tag, ty) = (self.p.tags[i], &self.model.types[self.p.types[i] as usize]);
            if velocities {
                self.p.velocities[i] = thermal_velocity::<D>(&rng, kt, ty.mass, tag);
            }
            if spins {
                self.p.spins[i] = match ty.inertia {
                    Some(inertia) => thermal_spin::<D>(&rng, kt, inertia, tag),
                    None => D::Spin::zero(),
                };
            }
        }
        if velocities {
            remove_drift(self.model, self.p);
            add_streaming_profile(self.sim_box, self.p);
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
        if let Some(e) = err {
            return Err(e);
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

/// The keys `update` may change (prefixes of the dotted paths of
/// `fpmd_io::compat::physics_changes`).
const CHANGEABLE: [&str; 6] = [
    "system.kT",
    "pairs",
    "integrator.timestep",
    "flow.shear_rate",
    "flow.body_force",
    "flow.poiseuille_force",
];

/// A CSV table (a header line, then numbers) as a dict of numpy arrays by column.
fn csv_columns<'py>(py: Python<'py>, csv: &str) -> PyResult<Bound<'py, PyDict>> {
    let mut lines = csv.lines().filter(|l| !l.starts_with('#') && !l.trim().is_empty());
    let names: Vec<&str> = lines.next().unwrap_or("").split(',').map(str::trim).collect();
    let mut cols = vec![Vec::new(); names.len()];
    for line in lines {
        for (k, x) in line.split(',').enumerate().take(names.len()) {
            cols[k].push(x.trim().parse::<f64>().unwrap_or(f64::NAN));
        }
    }
    let out = PyDict::new(py);
    for (name, col) in names.into_iter().zip(cols) {
        out.set_item(name, Array1::from(col).into_pyarray(py))?;
    }
    Ok(out)
}

/// A seed given to a constructor: an integer from 0 to 2^64 − 1.
fn seed_arg(seed: Option<i128>) -> PyResult<Option<u64>> {
    seed.map(|s| {
        u64::try_from(s).map_err(|_| value_error(format!("seed = {s}: must be an integer from 0 to 2**64 - 1")))
    })
    .transpose()
}

/// The keys of a constructor's `state=`.
const STATE_KEYS: [&str; 4] = ["positions", "velocities", "spins", "types"];

/// The particle count of a `state=` dict, after checking its keys.
fn state_count(state: &Bound<'_, PyAny>) -> PyResult<usize> {
    let d = state.cast::<PyDict>().map_err(|_| {
        value_error(format!(
            "state: expected a dict with the keys {}",
            STATE_KEYS.join(", ")
        ))
    })?;
    for k in d.keys() {
        let k: String = k.extract().unwrap_or_default();
        if !STATE_KEYS.contains(&k.as_str()) {
            return Err(value_error(format!(
                "state: unknown key {k:?}; allowed are {} (positions required)",
                STATE_KEYS.join(", ")
            )));
        }
    }
    let x = d
        .get_item("positions")?
        .ok_or_else(|| value_error("state: positions is required (an array of shape (N, D))"))?;
    let n = x
        .len()
        .map_err(|_| value_error("state: positions must be an array of shape (N, D)"))?;
    if n == 0 {
        return Err(value_error("state: positions holds no particles"));
    }
    Ok(n)
}

/// The type index of every particle of a `state=` dict's `types` (indices or names).
fn state_types(types: &Bound<'_, PyAny>, names: &[String], n: usize) -> PyResult<Vec<u32>> {
    let as_names: Option<Vec<String>> = types.extract().ok().filter(|v: &Vec<String>| !v.is_empty());
    let indices: Vec<i64> = match as_names {
        Some(v) => {
            if v.len() != n {
                return Err(value_error(format!(
                    "state: types has {} entries, positions {n}",
                    v.len()
                )));
            }
            v.iter()
                .map(|name| {
                    names.iter().position(|t| t == name).map(|k| k as i64).ok_or_else(|| {
                        value_error(format!(
                            "state: types names {name:?}; the types are {}",
                            names.join(", ")
                        ))
                    })
                })
                .collect::<PyResult<_>>()?
        }
        None => read_ints(types, "state: types", n)?,
    };
    indices
        .iter()
        .enumerate()
        .map(|(tag, &t)| {
            u32::try_from(t)
                .ok()
                .filter(|&t| (t as usize) < names.len())
                .ok_or_else(|| {
                    value_error(format!(
                        "state: particle {tag} has type {t}; allowed are 0 to {} (or the names {})",
                        names.len() - 1,
                        names.join(", ")
                    ))
                })
        })
        .collect()
}

/// `config` made for the `n` particles of a `state=` (their types `types`, if given):
/// `system.particles = n`, and each type's count.
fn config_for_state(mut config: Config, n: usize, types: Option<&[u32]>) -> PyResult<Config> {
    config.system.particles = Some(n as u64);
    config.system.number_density = None;
    match types {
        Some(t) => {
            for (k, ty) in config.types.iter_mut().enumerate() {
                ty.count = Some(t.iter().filter(|&&x| x as usize == k).count() as u64);
                ty.fraction = None;
            }
        }
        None if config.types.len() > 1 => {
            return Err(value_error(format!(
                "state: the configuration has {} types: give state[\"types\"] (indices or names)",
                config.types.len()
            )))
        }
        None => {
            config.types[0].count = None;
            config.types[0].fraction = None;
        }
    }
    Ok(config)
}

/// The dict of [`PySimulation::bonds`] and [`PySimulation::angles`].
fn topology_dict<'py>(
    py: Python<'py>,
    tags: Vec<i64>,
    width: usize,
    types: Vec<i64>,
    names: Vec<String>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("tags", int_array2(py, tags, width, false))?;
    d.set_item("types", int_array2(py, types, 1, true))?;
    d.set_item("type_names", names)?;
    Ok(d)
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
    ///
    /// `output` names a folder that runs write the files of `fpmd run` into (see
    /// `write_outputs`; `force=True` overwrites a run there).
    #[staticmethod]
    #[pyo3(signature = (path, *, seed = None, threads = None, initial = None, frame = None, output = None, force = false))]
    #[allow(clippy::too_many_arguments)]
    fn from_file(
        path: PathBuf,
        seed: Option<i128>,
        threads: Option<usize>,
        initial: Option<PathBuf>,
        frame: Option<i64>,
        output: Option<PathBuf>,
        force: bool,
    ) -> PyResult<Self> {
        let seed = seed_arg(seed)?;
        let text = std::fs::read_to_string(&path)
            .map_err(|e| os_error(&e, format!("cannot read the configuration {}: {e}", path.display())))?;
        let origin = path.display().to_string();
        let config = parse_starting(&text, initial, frame).map_err(|e| value_error(format!("{origin}: {e}")))?;
        let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let start = Start { base };
        Self::build(config, Some(&origin), start, seed, threads)?.with_start(None, output, force)
    }

    /// Build a simulation from the text of a TOML configuration. See `from_file`
    /// (files are named relative to the working folder) and, for `state`, `from_dict`.
    #[staticmethod]
    #[pyo3(signature = (text, *, seed = None, threads = None, initial = None, frame = None, state = None, output = None, force = false))]
    #[allow(clippy::too_many_arguments)]
    fn from_toml(
        text: &str,
        seed: Option<i128>,
        threads: Option<usize>,
        initial: Option<PathBuf>,
        frame: Option<i64>,
        state: Option<Bound<'_, PyAny>>,
        output: Option<PathBuf>,
        force: bool,
    ) -> PyResult<Self> {
        let seed = seed_arg(seed)?;
        let config = parse_starting(text, initial, frame).map_err(value_error)?;
        let config = match &state {
            Some(st) => Self::config_for(config, st)?,
            None => config,
        };
        let start = Start { base: PathBuf::new() };
        Self::build(config, None, start, seed, threads)?.with_start(state.as_ref(), output, force)
    }

    /// Write the current state as a one-frame GSD file (HOOMD schema, float32; the
    /// spin in `log/particles/spin`; the bonds and angles, and the rigid bodies in
    /// `log/bodies/*`), as `run.trajectory_format = "gsd"` writes frames.
    fn write_gsd(&self, path: PathBuf) -> PyResult<()> {
        self.check_usable()?;
        let io = |e: String| PyOSError::new_err(e);
        let names = self
            .resolved
            .polymers
            .as_ref()
            .map(|p| (&p.names[..], &p.angle_names[..]));
        let extras = with_sim!(&self.inner, s => gsd::Extras::of(s, names));
        let mut t = gsd::Trajectory::create(path, extras).map_err(io)?;
        with_sim!(&self.inner, s => t.write_simulation(s)).map_err(io)?;
        t.flush().map_err(io)
    }

    /// Write the current state as a LAMMPS data file (`atom_style sphere` where some
    /// type has spin, `atomic` otherwise), as `run.final_data = true` writes final.data.
    fn write_data(&self, path: PathBuf) -> PyResult<()> {
        self.check_usable()?;
        let text = with_sim!(&self.inner, s => lammps_data::write_simulation(s, self.resolved.polymers.as_ref().map(|p| (&p.names[..], &p.angle_names[..]))));
        std::fs::write(&path, text).map_err(|e| os_error(&e, format!("cannot write {}: {e}", path.display())))
    }

    /// Build a simulation from a dict with the schema of the TOML configuration
    /// (`{"version": 1, "system": {...}, "types": [{...}], "pairs": [{...}],
    /// "integrator": {...}, "run": {...}}`); values are str, int, float, bool, lists
    /// and dicts (numpy scalars and arrays are accepted too). An error names the key
    /// path (`system.kT`). See `from_file`.
    ///
    /// `state` builds the simulation from arrays: a dict with `positions` (N, D) and,
    /// optionally, `velocities` (N, D), `spins` ((N,) in 2D, (N, 3) in 3D) and `types`
    /// (N type indices or names). N is the length of `positions` (`system.particles`
    /// and each type's count follow from the arrays; the box comes from the
    /// configuration); velocities and spins left out are drawn from the
    /// Maxwell–Boltzmann distribution at kT, as a new run draws them.
    #[staticmethod]
    #[pyo3(signature = (config, *, seed = None, threads = None, state = None, output = None, force = false))]
    fn from_dict(
        config: &Bound<'_, PyAny>,
        seed: Option<i128>,
        threads: Option<usize>,
        state: Option<Bound<'_, PyAny>>,
        output: Option<PathBuf>,
        force: bool,
    ) -> PyResult<Self> {
        let seed = seed_arg(seed)?;
        let value = toml_value(config, "")?;
        if !value.is_table() {
            return Err(pyo3::exceptions::PyTypeError::new_err(
                "from_dict: the configuration must be a dict (a mapping of section names to tables)",
            ));
        }
        let value = match &state {
            Some(st) => {
                let n = state_count(st)?;
                let mut v = value;
                if let Some(sys) = v.get_mut("system").and_then(|x| x.as_table_mut()) {
                    sys.insert("particles".into(), toml::Value::Integer(n as i64));
                    sys.remove("number_density");
                }
                // Each type's count follows from the arrays (`config_for`).
                if let Some(types) = v.get_mut("types").and_then(|x| x.as_array_mut()) {
                    for t in types.iter_mut().filter_map(|t| t.as_table_mut()) {
                        t.remove("count");
                        t.remove("fraction");
                    }
                }
                v
            }
            None => value,
        };
        let config = Config::from_value(value).map_err(|e| value_error(e.0))?;
        let config = match &state {
            Some(st) => Self::config_for(config, st)?,
            None => config,
        };
        let start = Start { base: PathBuf::new() };
        Self::build(config, None, start, seed, threads)?.with_start(state.as_ref(), output, force)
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
        let t0 = Instant::now();
        let result = run_steps(slf, steps, callback.as_ref(), every, &mut done);
        // Whether it ended or was stopped, the folder gets what `fpmd run` writes at
        // its end, so that nothing is lost.
        let closed = slf.borrow_mut().close_outputs(t0.elapsed().as_secs_f64(), done);
        result.and(closed)
    }

    /// With an output folder (`output=` of the constructors, or `write_outputs`): write
    /// now the checkpoint of the state, summary.json and the tables and plots of the
    /// measurements, as `fpmd run` does at its end. `run()` does this itself when it
    /// ends; call it after `step()` or `iterate()`. Nothing without an output folder.
    fn finish(&mut self) -> PyResult<()> {
        self.close_outputs(0.0, 0)
    }

    /// From now on, write the files of `fpmd run` into the folder `path`: config.toml,
    /// thermo.csv (from the state now), the trajectory (`run.trajectory_every`), the
    /// checkpoint every `run.checkpoint_every` steps and at the end of each `run()`,
    /// summary.json and the measurements' tables and plots. Started at step 0, the files
    /// are those `fpmd run` writes, byte for byte (summary.json's timings aside).
    /// A folder that holds a run is refused (ValueError) unless `force=True`, which
    /// removes that run's files first.
    #[pyo3(signature = (path, *, force = false))]
    fn write_outputs(&mut self, path: PathBuf, force: bool) -> PyResult<()> {
        self.check_usable()?;
        self.open_output(&path, force)
    }

    /// The output folder runs write into, or None.
    #[getter]
    fn output(&self) -> Option<String> {
        self.output.as_ref().map(|p| p.display().to_string())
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
        fn dup<D: Dim>(s: &CoreSim<D>, r: &Run<D>, config: &Config) -> (CoreSim<D>, Run<D>) {
            let mut c = CoreSim::from_snapshot(s.model.clone(), s.sim_box.clone(), s.snapshot(), s.settings);
            c.set_external_forces_from_now(s.external_forces().clone());
            c.timings = s.timings;
            let mut run = Run::new(config, &mut c);
            run.set_measurements(r.measurements.clone(), &mut c);
            (c, run)
        }
        let inner = match &self.inner {
            Inner::D2(s, r) => {
                let (s, r) = dup(s, r, &self.config);
                Inner::D2(s, r)
            }
            Inner::D3(s, r) => {
                let (s, r) = dup(s, r, &self.config);
                Inner::D3(s, r)
            }
        };
        PySimulation {
            inner,
            config: self.config.clone(),
            resolved: self.resolved.clone(),
            history: self.history.clone(),
            output: None,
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
        let values = with_sim!(&self.inner, s => observables(s));
        let out = PyDict::new(py);
        for (name, v) in self.columns().iter().zip(values) {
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
        let cols = self.columns();
        let out = PyDict::new(py);
        for (k, name) in cols.iter().enumerate() {
            if k == 0 {
                let v: Vec<i64> = self.history.0.iter().map(|r| r[0] as i64).collect();
                out.set_item(name, Array1::from(v).into_pyarray(py))?;
            } else {
                let v: Vec<f64> = self.history.0.iter().map(|r| r[k]).collect();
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
        self.history.0.clear();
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
    /// periodic axes (a read-only copy). Assigning sets them (array-like of shape (N, D)): they are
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

    /// Velocities v_i, shape (N, D), in tag order (a read-only copy). Assigning sets them and recomputes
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

    /// The bonds, by tag: a dict of `tags` (M, 2) int64 (the two particles of each
    /// bond), `types` (M,) int64 (indices into `type_names`) and `type_names` (the
    /// names of `[[bond_types]]`), in the order the bonds are evaluated; M = 0 without
    /// bonds.
    fn bonds<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let (tags, types) = with_sim!(&self.inner, s => match s.bonds() {
            Some(b) => b
                .bonds()
                .iter()
                .map(|b| ([b.tags.0 as i64, b.tags.1 as i64], b.style as i64))
                .unzip(),
            None => (vec![], vec![]),
        });
        let names = self
            .resolved
            .polymers
            .as_ref()
            .map(|p| p.names.clone())
            .unwrap_or_default();
        topology_dict(py, tags.concat(), 2, types, names)
    }

    /// The angles, by tag: a dict of `tags` (M, 3) int64 (an end, the vertex, the
    /// other end), `types` (M,) int64 (indices into `type_names`) and `type_names`
    /// (the names of `[[angle_types]]`), in the order the angles are evaluated; M = 0
    /// without angles.
    fn angles<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let (tags, types) = with_sim!(&self.inner, s => match s.bonds() {
            Some(b) => b
                .angles()
                .iter()
                .map(|a| ([a.tags.0 as i64, a.tags.1 as i64, a.tags.2 as i64], a.style as i64))
                .unzip(),
            None => (vec![], vec![]),
        });
        let names = self
            .resolved
            .polymers
            .as_ref()
            .map(|p| p.angle_names.clone())
            .unwrap_or_default();
        topology_dict(py, tags.concat(), 3, types, names)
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

    /// Forces F_i of the last evaluation, shape (N, D), in tag order (read-only). What
    /// they hold depends on the integrator:
    ///
    /// * `dpd-vv`: the total force of the last step, conservative, friction and noise
    ///   (that step's draw), plus body forces;
    /// * `pair-split`: the conservative pair force plus body forces only. Friction and
    ///   noise are applied by the pair sweeps as exact updates of the velocities, not
    ///   as forces; `pair_forces()` gives them at the current state.
    #[getter]
    fn forces<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        let d = self.dimension();
        let data = with_sim!(&self.inner, s => by_tag(s.forces(), &s.particles.tags));
        array2(py, data, d, false)
    }

    /// Torques N_i of the last evaluation, in tag order: (N,) in 2D, (N, 3) in 3D
    /// (read-only). As for `forces`: under `pair-split` the pair torques, which come
    /// from friction and noise only, are zero here; `pair_forces()` gives them.
    #[getter]
    fn torques<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        let (data, w) = with_sim!(&self.inner, s => (by_tag(s.torques(), &s.particles.tags), spin_width(s)));
        array2(py, data, w, self.dimension() == 2)
    }

    /// Recompute the forces, torques and virial at the current state (the current
    /// step's noise), without stepping; `forces`, `torques` and `observables()` then
    /// hold them.
    fn compute_forces(&mut self) -> PyResult<()> {
        self.check_usable()?;
        let pool = self.pool.clone();
        with_sim!(&mut self.inner, s => install(&pool, || s.recompute_forces()));
        Ok(())
    }

    /// The rigid bodies' state now, or None without `[[bodies]]`: a dict of numpy
    /// arrays, one row per body in the configuration's order: `position` (B, 3; the
    /// centre of mass, not wrapped into the box), `orientation` (B, 4; the unit
    /// quaternion w, x, y, z from the body frame to the space frame), `velocity`
    /// (B, 3), `angular_velocity` (B, 3), `angular_momentum` (B, 3), `force` and
    /// `torque` (B, 3; of the last evaluation), `mass` (B,), `principal_moments`
    /// (B, 3; the inertia in the body frame) and `fixed` (B,). In 2D the third
    /// components of positions, velocities and forces, and the first two of the
    /// rotations, are zero.
    fn bodies<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        type Rows = (Vec<BodyState>, Vec<[f64; 3]>, Vec<f64>, Vec<[f64; 3]>, Vec<bool>);
        let found: Option<Rows> = with_sim!(&self.inner, s => s.bodies().map(|b| {
            (
                b.states(),
                b.angular_velocities(),
                b.masses(),
                b.inertia(),
                b.specs().iter().map(|x| x.fixed).collect(),
            )
        }));
        let Some((states, omega, mass, moments, fixed)) = found else {
            return Ok(None);
        };
        let out = PyDict::new(py);
        let rows = |f: &dyn Fn(&BodyState) -> Vec<f64>| states.iter().flat_map(f).collect::<Vec<f64>>();
        out.set_item("position", array2(py, rows(&|b| b.position.to_vec()), 3, false))?;
        out.set_item("orientation", array2(py, rows(&|b| b.orientation.to_vec()), 4, false))?;
        out.set_item("velocity", array2(py, rows(&|b| b.velocity.to_vec()), 3, false))?;
        out.set_item(
            "angular_momentum",
            array2(py, rows(&|b| b.angular_momentum.to_vec()), 3, false),
        )?;
        out.set_item("force", array2(py, rows(&|b| b.force.to_vec()), 3, false))?;
        out.set_item("torque", array2(py, rows(&|b| b.torque.to_vec()), 3, false))?;
        out.set_item("angular_velocity", array2(py, omega.concat(), 3, false))?;
        out.set_item("mass", array2(py, mass, 1, true))?;
        out.set_item("principal_moments", array2(py, moments.concat(), 3, false))?;
        out.set_item("fixed", numpy::PyArray1::from_vec(py, fixed))?;
        Ok(Some(out))
    }

    /// The full pair forces and torques at the current state, whatever the
    /// integrator: conservative, friction (with the current velocities and spins) and
    /// noise (the current step's draw, as `dpd-vv` takes it), without body forces. A
    /// dict of `forces` (N, D) and `torques` ((N,) in 2D, (N, 3) in 3D), tag order.
    /// The state does not change.
    fn pair_forces<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.check_usable()?;
        let (d, pool) = (self.dimension(), self.pool.clone());
        let (f, t, w) = with_sim!(&mut self.inner, s => install(&pool, || {
            let (f, t) = s.pair_forces();
            (by_tag(&f, &s.particles.tags), by_tag(&t, &s.particles.tags), spin_width(s))
        }));
        let out = PyDict::new(py);
        out.set_item("forces", array2(py, f, d, false))?;
        out.set_item("torques", array2(py, t, w, d == 2))?;
        Ok(out)
    }

    /// The measurements of `[analysis]` so far, or None without `[analysis]` (and
    /// without a shear flow): a dict with `summary` (the `"analysis"` block of
    /// summary.json: every estimate with its standard error) and, for each table the
    /// run writes (`profile`, `rdf`, `vacf`, `spin_acf`, `msd`, `green_kubo`), a dict
    /// of numpy arrays keyed by the CSV file's columns (values and their `_err`).
    fn measurements<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let found = with_run!(&self.inner, _s, r => r.measurements.as_ref().map(|m| {
            let report = m.report();
            (report.summary().to_string(), report.tables())
        }));
        let Some((summary, tables)) = found else {
            return Ok(None);
        };
        let out = PyDict::new(py);
        out.set_item("summary", py.import("json")?.call_method1("loads", (summary,))?)?;
        for (name, csv) in tables {
            out.set_item(name, csv_columns(py, &csv)?)?;
        }
        Ok(Some(out))
    }

    /// Change parameters between runs: `changes` is a dict in the schema of the
    /// configuration, merged into it (tables key by key; a list of tables, such as
    /// `pairs`, entry by entry when it has as many entries): for example
    /// `{"system": {"kT": 1.5}}`, `{"pairs": [{"conservative": {"a": 18.0}}]}`,
    /// `{"flow": {"body_force": [{"force": [0.1, 0, 0]}]}}` or `{"run": {"thermo_every": 50}}`.
    ///
    /// What may change: kT, the pair models, the time step, the shear rate, the body
    /// and Poiseuille forces, and `[run]`. The step counter and the seed carry on, so
    /// that the continuation is as reproducible as the run before it; the time and the
    /// Lees–Edwards offset go on from their values now (`time` stays continuous); forces
    /// are recomputed at the state now, and the measurements of `[analysis]` start
    /// again (their accumulators belong to the old parameters). Refused, with
    /// ValueError: the dimension, box, particles, types and seed (they define the state
    /// and its noise), the integrator's kind and options, `[analysis]`, and the
    /// trajectory of an output folder. Checkpoints store the changed configuration and
    /// the clock, so that `fpmd run --resume` continues the changed run exactly.
    fn update(&mut self, changes: &Bound<'_, PyAny>) -> PyResult<()> {
        self.check_usable()?;
        let patch = toml_value(changes, "")?;
        if !patch.is_table() {
            return Err(pyo3::exceptions::PyTypeError::new_err(
                "update: the changes must be a dict in the schema of the configuration",
            ));
        }
        let mut value = toml::Value::try_from(&self.config).expect("a configuration serialises");
        merge_into(&mut value, patch);
        let new = Config::from_value(value).map_err(|e| value_error(e.0))?;
        let changed = fpmd_io::compat::physics_changes(&self.config, &new);
        let mut refused: Vec<String> = changed
            .iter()
            .filter(|c| !CHANGEABLE.iter().any(|p| c.starts_with(p)))
            .cloned()
            .collect();
        let old_run = &self.config.run;
        if self.output.is_some()
            && (new.run.trajectory_every != old_run.trajectory_every
                || new.run.trajectory_format() != old_run.trajectory_format())
        {
            refused
                .push("run.trajectory_every or run.trajectory_format (an output folder keeps its trajectory)".into());
        }
        if !refused.is_empty() {
            return Err(value_error(format!(
                "update: cannot change {} during a run; what may change is system.kT, pairs, \
                 integrator.timestep, flow.shear_rate, flow.body_force, flow.poiseuille_force and [run] (start a new \
                 simulation, e.g. from_dict(..., state=...), to change the rest)",
                refused.join("; ")
            )));
        }
        let resolved = new.resolve().map_err(|e| value_error(e.0))?;
        let (pool, dir) = (self.pool.clone(), self.output.clone());
        let physics = !changed.is_empty();
        with_run!(&mut self.inner, s, r => install(&pool, || -> PyResult<()> {
            if physics {
                *s = setup::continued_under(&resolved, s).map_err(value_error)?;
                let m = Measurements::new(&resolved, new.run.equilibration, s).map_err(value_error)?;
                r.set_measurements(m, s);
            }
            r.set_config(&new, dir.as_deref()).map_err(PyOSError::new_err)
        }))?;
        self.config = new;
        self.resolved = resolved;
        Ok(())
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
        self.columns()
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
