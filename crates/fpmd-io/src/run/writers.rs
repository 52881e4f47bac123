//! The writers of a run folder: `thermo.csv`, the trajectory, and the measurements of
//! `[analysis]`, each a [`Writer`] that the run loop hands its steps to.

use super::{Needs, Record, Seen, Writer};
use crate::checkpoint::{Fingerprinter, OutputOffsets};
use crate::config::TrajectoryFormat;
use crate::files::gsd;
use crate::measure::Measurements;
use crate::outputs::{check_prefix, AppendFile, ResumeError};
use crate::{thermo, xyz};
use fpmd_core::math::Dim;
use fpmd_core::simulation::Simulation;
use std::path::{Path, PathBuf};

/// `thermo.csv`: a row at every thermo step.
pub struct ThermoFile(AppendFile);

impl ThermoFile {
    /// A new file with its header and the row of the state now.
    pub fn create<D: Dim>(path: PathBuf, sim: &Simulation<D>) -> Result<Self, String> {
        let mut f = AppendFile::create(path)?;
        let first = sim.thermo();
        f.write(&thermo::header_for(&first, D::D))?;
        f.write(&thermo::row(&first, D::D))?;
        Ok(ThermoFile(f))
    }

    /// Check the file against a checkpoint's offsets (nothing is cut yet).
    pub fn check(path: &Path, o: &OutputOffsets, ckpt: &Path) -> Result<Fingerprinter, ResumeError> {
        check_prefix(path, o.thermo, o.thermo_fingerprint, ckpt)
    }

    /// Continue the file after cutting it back to the checkpoint's length.
    pub fn resume(path: PathBuf, o: &OutputOffsets, at: Fingerprinter) -> Result<Self, ResumeError> {
        AppendFile::resume(path, o.thermo, at).map(ThermoFile)
    }
}

impl<D: Dim> Writer<D> for ThermoFile {
    fn write(&mut self, seen: &Seen<D>) -> Result<(), String> {
        match seen.thermo {
            Some(t) => self.0.write(&thermo::row(t, D::D)),
            None => Ok(()),
        }
    }

    fn flush(&mut self) -> Result<(), String> {
        self.0.flush()
    }

    fn record(&self, record: &mut Record) {
        record.offsets.thermo = self.0.len();
        record.offsets.thermo_fingerprint = Some(self.0.fingerprint());
    }
}

/// The thermo rows kept in memory (Python's history), as the numbers of
/// [`thermo::values`].
#[derive(Clone, Debug, Default)]
pub struct ThermoRows(pub Vec<Vec<f64>>);

impl<D: Dim> Writer<D> for ThermoRows {
    fn write(&mut self, seen: &Seen<D>) -> Result<(), String> {
        if let Some(t) = seen.thermo {
            self.0.push(thermo::values(t, D::D));
        }
        Ok(())
    }
}

/// The trajectory, in the format of `run.trajectory_format`, a frame every `every`
/// steps.
pub struct Trajectory {
    every: u64,
    out: TrajectoryOut,
}

enum TrajectoryOut {
    Xyz(AppendFile),
    Gsd(Box<gsd::Trajectory>),
}

impl Trajectory {
    /// Its file in the run folder `dir`.
    pub fn path(dir: &Path, format: TrajectoryFormat) -> PathBuf {
        dir.join(match format {
            TrajectoryFormat::Xyz => super::TRAJECTORY,
            TrajectoryFormat::Gsd => super::TRAJECTORY_GSD,
        })
    }

    /// A new trajectory with the frame of the state now; `names` names the bond and
    /// angle types (of a GSD trajectory's topology).
    pub fn create<D: Dim>(
        dir: &Path,
        format: TrajectoryFormat,
        every: u64,
        sim: &Simulation<D>,
        names: Option<(&[String], &[String])>,
    ) -> Result<Self, String> {
        let path = Self::path(dir, format);
        let out = match format {
            TrajectoryFormat::Xyz => TrajectoryOut::Xyz(AppendFile::create(path)?),
            TrajectoryFormat::Gsd => {
                TrajectoryOut::Gsd(Box::new(gsd::Trajectory::create(path, gsd::Extras::of(sim, names))?))
            }
        };
        let mut t = Trajectory { every, out };
        t.frame(sim)?;
        Ok(t)
    }

    /// Check the trajectory against a checkpoint's offsets (nothing is cut yet).
    pub fn check(
        dir: &Path,
        format: TrajectoryFormat,
        o: &OutputOffsets,
        ckpt: &Path,
    ) -> Result<Fingerprinter, ResumeError> {
        let path = Self::path(dir, format);
        match format {
            TrajectoryFormat::Xyz => check_prefix(&path, o.trajectory, o.trajectory_fingerprint, ckpt),
            TrajectoryFormat::Gsd => gsd::check_prefix(&path, o.trajectory, o.trajectory_fingerprint, ckpt),
        }
    }

    /// Continue the trajectory after cutting it back to the checkpoint's length.
    #[allow(clippy::too_many_arguments)]
    pub fn resume<D: Dim>(
        dir: &Path,
        format: TrajectoryFormat,
        every: u64,
        o: &OutputOffsets,
        at: Fingerprinter,
        sim: &Simulation<D>,
        topology_names: Option<(&[String], &[String])>,
    ) -> Result<Self, ResumeError> {
        let path = Self::path(dir, format);
        let out = match format {
            TrajectoryFormat::Xyz => TrajectoryOut::Xyz(AppendFile::resume(path, o.trajectory, at)?),
            TrajectoryFormat::Gsd => {
                let names: Vec<String> = sim.model.types.iter().map(|t| t.name.clone()).collect();
                TrajectoryOut::Gsd(Box::new(gsd::Trajectory::resume(
                    path,
                    o.trajectory,
                    at,
                    sim.particles.len(),
                    &names,
                    gsd::Extras::of(sim, topology_names),
                )?))
            }
        };
        Ok(Trajectory { every, out })
    }

    fn frame<D: Dim>(&mut self, sim: &Simulation<D>) -> Result<(), String> {
        match &mut self.out {
            TrajectoryOut::Xyz(x) => x.write(&xyz::frame(sim)),
            TrajectoryOut::Gsd(g) => g.write_simulation(sim),
        }
    }
}

impl<D: Dim> Writer<D> for Trajectory {
    fn needs(&self, step: u64) -> Needs {
        Needs {
            virial: false,
            state: step.is_multiple_of(self.every),
        }
    }

    fn write(&mut self, seen: &Seen<D>) -> Result<(), String> {
        if seen.sim.step.is_multiple_of(self.every) {
            self.frame(seen.sim)?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), String> {
        match &mut self.out {
            TrajectoryOut::Xyz(x) => x.flush(),
            TrajectoryOut::Gsd(g) => g.flush(),
        }
    }

    fn record(&self, record: &mut Record) {
        let (len, fingerprint) = match &self.out {
            TrajectoryOut::Xyz(x) => (x.len(), x.fingerprint()),
            TrajectoryOut::Gsd(g) => (g.len(), g.fingerprint()),
        };
        record.offsets.trajectory = len;
        record.offsets.trajectory_fingerprint = Some(fingerprint);
    }
}

impl<D: Dim> Writer<D> for Measurements<D> {
    fn needs(&self, step: u64) -> Needs {
        Needs {
            virial: self.needs_virial(step),
            state: self.needs_state(step),
        }
    }

    fn write(&mut self, seen: &Seen<D>) -> Result<(), String> {
        // A split run's measurements read the gathered state only.
        if seen.sim.decomposition().is_none() {
            self.observe(seen.sim, seen.thermo);
        }
        Ok(())
    }

    fn record(&self, record: &mut Record) {
        record.measurements = self.state();
    }
}
