//! The run loop, one for `fpmd run` and for Python: it steps a simulation and hands
//! each step to the run's [`Writer`]s (thermo, trajectory, measurements, and what the
//! caller adds: a progress line, Python's history), writes the checkpoints that record
//! them; [`crate::summary::write`] writes the summary at the end.
//!
//! Per step the loop asks every writer what it needs of the step to come ([`Needs`]:
//! the virial, the whole state); the step computes the virial only where someone reads
//! it, and a split run gathers the state on rank 0 only then. A step whose state nobody
//! reads holds its closing half-kick back for the next step's first pass (the same bits
//! either way). On rank 0 of a split run the loop decides and broadcasts each step's
//! plan; the other ranks [`follow`] it.

pub mod writers;

use crate::checkpoint::{self, Checkpoint, Fingerprinter, OutputOffsets};
use crate::config::Config;
use crate::measure::{self, Measurements};
use crate::outputs::ResumeError;
use fpmd_core::integrate::RunError;
use fpmd_core::math::Dim;
use fpmd_core::observe::Thermo;
use fpmd_core::simulation::Simulation;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use writers::{ThermoFile, Trajectory};

/// The files of a run folder.
pub const THERMO: &str = "thermo.csv";
/// The extended-XYZ trajectory.
pub const TRAJECTORY: &str = "trajectory.xyz";
/// The GSD trajectory.
pub const TRAJECTORY_GSD: &str = "trajectory.gsd";
/// The LAMMPS data file of the last state (`run.final_data`).
pub const FINAL_DATA: &str = "final.data";
/// The checkpoint.
pub const CHECKPOINT: &str = "checkpoint";
/// The summary of the run.
pub const SUMMARY: &str = "summary.json";
/// The configuration as run.
pub const CONFIG_COPY: &str = "config.toml";

/// Every file a run writes in its folder, measurements included.
pub fn run_files() -> impl Iterator<Item = &'static str> {
    [
        THERMO,
        TRAJECTORY,
        TRAJECTORY_GSD,
        FINAL_DATA,
        CHECKPOINT,
        SUMMARY,
        CONFIG_COPY,
    ]
    .into_iter()
    .chain(measure::OUTPUT_FILES.iter().copied())
}

/// Why [`prepare_folder`] refused a folder.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum FolderError {
    /// It holds the files of a run, and overwriting was not asked for.
    HoldsRun {
        /// The run's files found there.
        held: Vec<&'static str>,
        /// Whether a checkpoint is among them.
        checkpoint: bool,
    },
    /// It cannot be made, written in or cleared.
    Cannot(String),
}

/// Make `dir` ready for a new run: created if missing, refused if it holds a run
/// unless `force`, in which case every file of the earlier run goes first (so that the
/// folder never holds a mix of two runs: a new run need not write them all, and may be
/// stopped before it writes its summary). Fails now, not after the first steps, if the
/// folder is not writable.
pub fn prepare_folder(dir: &Path, force: bool) -> Result<(), FolderError> {
    if dir.exists() {
        if !dir.is_dir() {
            return Err(FolderError::Cannot(format!(
                "the output path {} exists and is not a folder",
                dir.display()
            )));
        }
        let held: Vec<&str> = [THERMO, TRAJECTORY, TRAJECTORY_GSD, CHECKPOINT, SUMMARY]
            .into_iter()
            .filter(|f| dir.join(f).exists())
            .collect();
        if !held.is_empty() && !force {
            let checkpoint = held.contains(&CHECKPOINT);
            return Err(FolderError::HoldsRun { held, checkpoint });
        }
        for f in run_files() {
            let path = dir.join(f);
            match std::fs::remove_file(&path) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                    return Err(FolderError::Cannot(format!(
                        "cannot remove {} of the earlier run: {e}",
                        path.display()
                    )));
                }
                _ => {}
            }
        }
    }
    std::fs::create_dir_all(dir)
        .map_err(|e| FolderError::Cannot(format!("cannot create the output folder {}: {e}", dir.display())))?;
    let probe = dir.join(".fpmd-write-test");
    std::fs::File::create(&probe)
        .and_then(|mut f| std::io::Write::write_all(&mut f, b"ok"))
        .map_err(|e| FolderError::Cannot(format!("cannot write in the output folder {}: {e}", dir.display())))?;
    let _ = std::fs::remove_file(probe);
    Ok(())
}

/// What a writer needs of the step that ends at a given step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Needs {
    /// The pair virial (pressure, stress).
    pub virial: bool,
    /// The whole state, after the step (a split run gathers it on rank 0).
    pub state: bool,
}

impl Needs {
    fn or(self, other: Needs) -> Needs {
        Needs {
            virial: self.virial || other.virial,
            state: self.state || other.state,
        }
    }
}

/// A step as the writers see it.
pub struct Seen<'a, D: Dim> {
    /// The state after the step: the whole state where some writer asked for it (on
    /// rank 0 of a split run, the gathered copy), else the simulation itself.
    pub sim: &'a Simulation<D>,
    /// The observables of a thermo step (every `run.thermo_every` steps).
    pub thermo: Option<&'a Thermo>,
}

/// What a checkpoint records of the writers.
#[derive(Clone, Debug, Default)]
pub struct Record {
    /// The lengths and fingerprints of the append-only outputs.
    pub offsets: OutputOffsets,
    /// The measurements' state (JSON), empty without measurements.
    pub measurements: String,
}

/// An output of a run: told what each step needs, handed each step.
pub trait Writer<D: Dim> {
    /// What it needs of the step that ends at `step`.
    fn needs(&self, _step: u64) -> Needs {
        Needs::default()
    }

    /// Take the step just made.
    fn write(&mut self, seen: &Seen<D>) -> Result<(), String>;

    /// Write out what is buffered (before a checkpoint, and when a run ends or fails).
    fn flush(&mut self) -> Result<(), String> {
        Ok(())
    }

    /// Add what a checkpoint must know of it to `record`.
    fn record(&self, _record: &mut Record) {}
}

/// How an [`Run::advance`] ended, when it did not fail.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ended {
    /// Every step asked for was made.
    Done,
    /// A signal (its number) stopped the run after a step; the checkpoint holds it.
    Signal(usize),
}

/// Why an [`Run::advance`] failed.
#[derive(Debug)]
pub enum Failure {
    /// A step failed (non-finite state, a particle too fast); the outputs were
    /// flushed and the last checkpoint was not overwritten.
    Step(RunError),
    /// An output or the checkpoint could not be written; `kept` is the step of the
    /// checkpoint on disk, if the run has checkpoints.
    Write {
        /// What went wrong.
        message: String,
        /// The step of the checkpoint that is kept.
        kept: Option<u64>,
    },
}

/// The steps one call of [`Run::advance`] makes, and what the caller adds to them.
pub struct Advance<'a, D: Dim> {
    /// How many steps.
    pub steps: u64,
    /// Compute the virial on the last step too (so that the caller reads the pressure
    /// of the state it ends at).
    pub virial_at_end: bool,
    /// Writers of this call only, after the run's own.
    pub observers: &'a mut [&'a mut dyn Writer<D>],
    /// The number of a signal received (0: none); read between steps.
    pub signal: &'a dyn Fn() -> usize,
}

/// A writer of the run folder (the run may be moved between threads, as Python does).
type FileWriter<D> = Box<dyn Writer<D> + Send + Sync>;

/// The checkpoints of a run with a folder.
struct Checkpoints {
    path: PathBuf,
    every: u64,
    config: String,
    /// The step of the checkpoint on disk.
    kept: u64,
    /// The time spent writing checkpoints since [`Run::reset_clock`].
    saving: Duration,
}

impl Checkpoints {
    /// The checkpoints of the run folder `dir` under `config` (as TOML, `text`), the
    /// one on disk at `kept`.
    fn new(dir: &Path, config: &Config, text: String, kept: u64) -> Self {
        Checkpoints {
            path: dir.join(CHECKPOINT),
            every: config.checkpoint_every(),
            config: text,
            kept,
            saving: Duration::ZERO,
        }
    }
}

/// A run: its writers, checkpoints and, in a split run, rank 0's copy of the whole
/// state.
pub struct Run<D: Dim> {
    thermo_every: u64,
    /// The configured total (`run.steps`): the step that ends a run gets a checkpoint.
    total: u64,
    files: Vec<FileWriter<D>>,
    /// The measurements of `[analysis]`, on rank 0.
    pub measurements: Option<Measurements<D>>,
    checkpoints: Option<Checkpoints>,
    /// Rank 0's gathered copy of a split run's state (`None` in one process: the
    /// simulation is its own view).
    mirror: Option<Simulation<D>>,
}

/// The whole state on rank 0 of a split run (`None` on the others, and in one
/// process); every rank calls this together.
fn gather_view<D: Dim>(sim: &mut Simulation<D>) -> Option<Simulation<D>> {
    sim.decomposition()?;
    let g = sim.gather()?;
    Some(sim.mirror(g))
}

/// Rank 0's `words`, the same on every rank of a split run; every rank calls this
/// together.
pub fn agree<D: Dim>(sim: &mut Simulation<D>, words: [f64; 3]) -> [f64; 3] {
    match sim.decomposition_mut() {
        None => words,
        Some(dec) => {
            let w = dec.broadcast(words.to_vec());
            [w[0], w[1], w[2]]
        }
    }
}

/// The loop of a rank other than 0 in a split run: step as rank 0 says and take part
/// in its gathers, up to `total`. Returns the signal that stopped rank 0, if one did.
pub fn follow<D: Dim>(sim: &mut Simulation<D>, total: u64) -> Result<Ended, RunError> {
    while sim.step < total {
        let [virial, gather_now, caught] = agree(sim, [0.0; 3]);
        sim.step_holding(virial == 1.0, gather_now != 1.0)?;
        if gather_now == 1.0 {
            gather_view(sim);
        }
        if caught != 0.0 && sim.step < total {
            return Ok(Ended::Signal(caught as usize));
        }
    }
    Ok(Ended::Done)
}

impl<D: Dim> Run<D> {
    /// A run of `sim` under `config`'s `[run]`, with no outputs yet. Every rank of a
    /// split run calls this together (rank 0 gathers the state).
    pub fn new(config: &Config, sim: &mut Simulation<D>) -> Self {
        Run {
            thermo_every: config.run.thermo_every,
            total: config.run.steps,
            files: Vec::new(),
            measurements: None,
            checkpoints: None,
            mirror: gather_view(sim),
        }
    }

    /// The state the writers see: rank 0's copy of a split run, else `sim`.
    pub fn view<'a>(&'a self, sim: &'a Simulation<D>) -> &'a Simulation<D> {
        self.mirror.as_ref().unwrap_or(sim)
    }

    /// Measure `[analysis]` with `m` (on rank 0).
    pub fn set_measurements(&mut self, m: Option<Measurements<D>>, sim: &mut Simulation<D>) {
        if let Some(m) = &m {
            m.prepare(sim);
        }
        self.measurements = m;
    }

    /// Start the outputs of a new run in the folder `dir` (rank 0): config.toml,
    /// thermo.csv with the first row, the trajectory with the first frame, and the
    /// first checkpoint. The tables and plots of an earlier run there are removed.
    pub fn create_folder(&mut self, dir: &Path, config: &Config, sim: &Simulation<D>) -> Result<(), String> {
        for f in measure::OUTPUT_FILES {
            let _ = std::fs::remove_file(dir.join(f));
        }
        let text = config.to_toml();
        let copy = dir.join(CONFIG_COPY);
        std::fs::write(&copy, &text).map_err(|e| format!("cannot write {}: {e}", copy.display()))?;
        let view = self.mirror.as_ref().unwrap_or(sim);
        let mut files: Vec<FileWriter<D>> = vec![Box::new(ThermoFile::create(dir.join(THERMO), view)?)];
        if config.run.trajectory_every > 0 {
            let format = config.run.trajectory_format();
            let (bonds, angles) = topology_names(config);
            files.push(Box::new(Trajectory::create(
                dir,
                format,
                config.run.trajectory_every,
                view,
                Some((&bonds, &angles)),
            )?));
        }
        self.files = files;
        self.checkpoints = Some(Checkpoints::new(dir, config, text, sim.step));
        self.checkpoint(sim)
    }

    /// Check the outputs in `dir` against the checkpoint `ck` (at `ckpt`) before
    /// anything is cut.
    pub fn check_folder(dir: &Path, config: &Config, ck: &Checkpoint, ckpt: &Path) -> Result<Checked, ResumeError> {
        let o = &ck.offsets;
        let thermo = ThermoFile::check(&dir.join(THERMO), o, ckpt)?;
        let trajectory = match config.run.trajectory_every {
            0 => None,
            _ => Some(Trajectory::check(dir, config.run.trajectory_format(), o, ckpt)?),
        };
        Ok(Checked {
            offsets: *o,
            thermo,
            trajectory,
        })
    }

    /// Continue the outputs of the checked folder `dir` (rank 0): config.toml becomes
    /// `config` (its `[run]` may have changed), the outputs are cut back to the
    /// checkpoint and appended to.
    pub fn resume_folder(
        &mut self,
        dir: &Path,
        config: &Config,
        checked: Checked,
        sim: &Simulation<D>,
    ) -> Result<(), ResumeError> {
        let text = config.to_toml();
        let copy = dir.join(CONFIG_COPY);
        checkpoint::write_atomic(&copy, text.as_bytes())
            .map_err(|e| ResumeError::Io(format!("cannot write {}: {e}", copy.display())))?;
        let o = &checked.offsets;
        let mut files: Vec<FileWriter<D>> = vec![Box::new(ThermoFile::resume(dir.join(THERMO), o, checked.thermo)?)];
        if let Some(at) = checked.trajectory {
            let (format, every) = (config.run.trajectory_format(), config.run.trajectory_every);
            let (bonds, angles) = topology_names(config);
            let names = Some((&bonds[..], &angles[..]));
            files.push(Box::new(Trajectory::resume(
                dir,
                format,
                every,
                o,
                at,
                self.view(sim),
                names,
            )?));
        }
        self.files = files;
        self.checkpoints = Some(Checkpoints::new(dir, config, text, sim.step));
        Ok(())
    }

    /// Go on under `config` (its `[run]`, and what Python changed mid-run): the
    /// intervals, the total, and the configuration the checkpoints store and the
    /// folder's config.toml holds. The trajectory keeps its interval and format.
    pub fn set_config(&mut self, config: &Config, dir: Option<&Path>) -> Result<(), String> {
        self.thermo_every = config.run.thermo_every;
        self.total = config.run.steps;
        if let Some(c) = &mut self.checkpoints {
            c.every = config.checkpoint_every();
            c.config = config.to_toml();
            if let Some(dir) = dir {
                let copy = dir.join(CONFIG_COPY);
                checkpoint::write_atomic(&copy, c.config.as_bytes())
                    .map_err(|e| format!("cannot write {}: {e}", copy.display()))?;
            }
        }
        Ok(())
    }

    /// Whether the run writes a folder.
    pub fn has_folder(&self) -> bool {
        self.checkpoints.is_some()
    }

    /// The step of the checkpoint on disk.
    pub fn kept(&self) -> Option<u64> {
        self.checkpoints.as_ref().map(|c| c.kept)
    }

    /// The time spent writing checkpoints since the last [`Run::reset_clock`].
    pub fn saving(&self) -> Duration {
        self.checkpoints.as_ref().map_or(Duration::ZERO, |c| c.saving)
    }

    /// Start counting the checkpoints' time again.
    pub fn reset_clock(&mut self) {
        if let Some(c) = &mut self.checkpoints {
            c.saving = Duration::ZERO;
        }
    }

    /// What a checkpoint records now.
    pub fn record(&self) -> Record {
        let mut r = Record::default();
        for w in &self.files {
            w.record(&mut r);
        }
        if let Some(m) = &self.measurements {
            Writer::record(m, &mut r);
        }
        r
    }

    /// Flush the outputs and write the checkpoint of the state now (nothing without a
    /// folder).
    pub fn checkpoint(&mut self, sim: &Simulation<D>) -> Result<(), String> {
        let view = self.mirror.as_ref().unwrap_or(sim);
        save(&mut self.files, &self.measurements, &mut self.checkpoints, view)
    }

    /// Flush the outputs.
    pub fn flush(&mut self) -> Result<(), String> {
        self.files.iter_mut().try_for_each(|w| w.flush())
    }

    /// Make `call.steps` steps (rank 0 of a split run: the others [`follow`]).
    pub fn advance(&mut self, sim: &mut Simulation<D>, call: Advance<D>) -> Result<Ended, Failure> {
        let Advance {
            steps,
            virial_at_end,
            observers,
            signal,
        } = call;
        let write_failure = |message: String, c: &Option<Checkpoints>| Failure::Write {
            message,
            kept: c.as_ref().map(|c| c.kept),
        };
        for k in 0..steps {
            let next = sim.step + 1;
            let last = k + 1 == steps;
            let thermo_now = next.is_multiple_of(self.thermo_every);
            let mut needs = Needs {
                virial: thermo_now,
                state: thermo_now,
            };
            for w in self.files.iter().map(|w| &**w) {
                needs = needs.or(w.needs(next));
            }
            if let Some(m) = &self.measurements {
                needs = needs.or(Writer::needs(m, next));
            }
            for w in observers.iter() {
                needs = needs.or(w.needs(next));
            }
            let ckpt_now = self
                .checkpoints
                .as_ref()
                .is_some_and(|c| next.is_multiple_of(c.every) || next == self.total);
            let caught = signal();
            let gather_now = needs.state || ckpt_now || caught != 0 || last;
            let virial = needs.virial || (virial_at_end && last);
            agree(sim, [virial as u8 as f64, gather_now as u8 as f64, caught as f64]);
            if let Err(e) = sim.step_holding(virial, !gather_now) {
                for w in self.files.iter_mut() {
                    let _ = w.flush();
                }
                return Err(Failure::Step(e));
            }
            if gather_now {
                drop(self.mirror.take()); // one copy of the whole state at a time
                self.mirror = gather_view(sim);
            }
            let view = self.mirror.as_ref().filter(|_| gather_now).unwrap_or(sim);
            let row = thermo_now.then(|| view.thermo());
            let seen = Seen {
                sim: view,
                thermo: row.as_ref(),
            };
            let mut written = Ok(());
            for w in self.files.iter_mut() {
                written = written.and_then(|_| w.write(&seen));
            }
            if let Some(m) = self.measurements.as_mut() {
                written = written.and_then(|_| m.write(&seen));
            }
            for w in observers.iter_mut() {
                written = written.and_then(|_| w.write(&seen));
            }
            written.map_err(|m| write_failure(m, &self.checkpoints))?;
            if ckpt_now || (caught != 0 && sim.step < self.total) {
                save(&mut self.files, &self.measurements, &mut self.checkpoints, view)
                    .map_err(|m| write_failure(m, &self.checkpoints))?;
            }
            if caught != 0 && sim.step < self.total {
                return Ok(Ended::Signal(caught));
            }
        }
        Ok(Ended::Done)
    }
}

/// What [`Run::check_folder`] found: where each output continues from.
pub struct Checked {
    offsets: OutputOffsets,
    thermo: Fingerprinter,
    trajectory: Option<Fingerprinter>,
}

fn save<D: Dim>(
    files: &mut [FileWriter<D>],
    measurements: &Option<Measurements<D>>,
    checkpoints: &mut Option<Checkpoints>,
    view: &Simulation<D>,
) -> Result<(), String> {
    let Some(c) = checkpoints.as_mut() else {
        return Ok(());
    };
    let mut record = Record::default();
    for w in files.iter_mut() {
        w.flush()?;
        w.record(&mut record);
    }
    if let Some(m) = measurements {
        Writer::record(m, &mut record);
    }
    let t0 = Instant::now();
    let written = checkpoint::write_checkpoint(&c.path, view, &c.config, record.offsets, &record.measurements)
        .map_err(|e| format!("cannot write the checkpoint {}: {e}", c.path.display()));
    c.saving += t0.elapsed();
    if written.is_ok() {
        c.kept = view.step;
    }
    written
}

/// The names of the bond types and of the angle types of `config`, in their order.
fn topology_names(config: &Config) -> (Vec<String>, Vec<String>) {
    (
        config.bond_types.iter().map(|b| b.name.clone()).collect(),
        config.angle_types.iter().map(|a| a.name.clone()).collect(),
    )
}
