//! `summary.json`: what a run measured, with error bars, and how it was run.
//!
//! For every thermo column: the mean and its standard error over the production part
//! of the run (rows with step > equilibration), by block averaging
//! ([`fpmd_core::stats::block_average`]).

use crate::checkpoint::write_atomic;
use crate::config::{Config, Resolved};
use crate::measure::Measurements;
use crate::run::{SUMMARY, THERMO};
use crate::thermo;
use fpmd_core::domain::CommStats;
use fpmd_core::math::Dim;
use fpmd_core::simulation::Simulation;
use fpmd_core::stats::block_average;
use serde_json::{json, Map, Value};
use std::path::Path;

/// Means and standard errors of every column over rows with `step > equilibration`.
pub fn column_statistics(columns: &[String], rows: &[Vec<f64>], equilibration: u64) -> Value {
    let production: Vec<&Vec<f64>> = rows.iter().filter(|r| r[0] > equilibration as f64).collect();
    let mut out = Map::new();
    for (k, name) in columns.iter().enumerate().skip(2) {
        let x: Vec<f64> = production.iter().map(|r| r[k]).collect();
        let e = block_average(&x);
        out.insert(
            name.clone(),
            json!({ "mean": finite(e.mean), "stderr": finite(e.stderr), "samples": e.samples }),
        );
    }
    Value::Object(out)
}

/// JSON has no NaN: write null.
pub fn finite(x: f64) -> Value {
    if x.is_finite() {
        json!(x)
    } else {
        Value::Null
    }
}

/// How a run went, for the `"performance"` block and the header of `summary.json`.
#[derive(Clone, Debug, Default)]
pub struct Performance {
    /// The step loop's wall time.
    pub wall_time_s: f64,
    /// The part of it spent writing checkpoints.
    pub checkpoint_s: f64,
    /// The steps made by this invocation.
    pub steps: u64,
    /// The threads of each process.
    pub threads: usize,
    /// The MPI ranks (1 without MPI).
    pub ranks: usize,
    /// Rank 0's communication over the step loop, in a split run.
    pub communication: Option<CommStats>,
}

/// What [`write`] wrote.
pub struct Written {
    /// The whole summary.
    pub summary: Value,
    /// The lines that tell the user what was measured (with `[analysis]` or a shear
    /// flow).
    pub lines: Option<Vec<String>>,
    /// Warnings about the measurements' files (a plot that could not be drawn).
    pub warnings: Vec<String>,
}

/// Write `summary.json` in the run folder `dir` from its thermo.csv, and the tables
/// and plots of the measurements.
pub fn write<D: Dim>(
    dir: &Path,
    config: &Config,
    resolved: &Resolved,
    sim: &Simulation<D>,
    measures: Option<&Measurements<D>>,
    perf: &Performance,
) -> Result<Written, String> {
    let thermo_path = dir.join(THERMO);
    let text = std::fs::read_to_string(&thermo_path)
        .map_err(|e| format!("cannot read back {}: {e}", thermo_path.display()))?;
    let (cols, rows) = thermo::parse(&text)?;
    let stats = column_statistics(&cols, &rows, config.run.equilibration);
    let n = sim.particles.len();
    let est = sim.model.estimate_timestep(resolved.model_spec.number_density);
    let t = sim.timings;
    let elapsed = perf.wall_time_s;
    let steps = perf.steps;
    let mut value = json!({
        "program": "fpmd",
        "version": env!("CARGO_PKG_VERSION"),
        "dimension": D::D,
        "particles": n,
        "steps": sim.step,
        "equilibration": config.run.equilibration,
        "timestep": resolved.settings.timestep,
        "seed": resolved.settings.seed,
        "threads": perf.threads,
        "ranks": perf.ranks,
        "statistics": stats,
        "model": {
            "kT": sim.model.kt,
            "pairs": sim.model.describe(8),
            "timestep_limits": est,
        },
        "performance": {
            "wall_time_s": elapsed,
            "steps_this_invocation": steps,
            "particle_steps_per_second": if elapsed > 0.0 { (n as f64 * steps as f64) / elapsed } else { 0.0 },
            "neighbor_s": t.neighbors.as_secs_f64(),
            "forces_s": t.forces.as_secs_f64(),
            "integration_s": t.integration.as_secs_f64(),
            "checkpoint_s": perf.checkpoint_s,
            "cell_sorts": sim.cell_sorts(),
        },
    });
    let flow = &resolved.flow;
    if flow.poiseuille_force != 0.0 || flow.body_force.iter().flatten().any(|&f| f != 0.0) {
        value["temperature_note"] = json!(
            "statistics.temperature is Σ m |v − V_cm|² / (D (N − 1)): under a driving force it includes the \
             kinetic energy of the mean flow. The temperature relative to the local flow is that of the slabs, \
             analysis.profile.temperature (their mean: analysis.profile.mean_temperature)"
        );
    }
    if let Some(b) = sim.bodies() {
        // What a body's columns in thermo.csv need beside them: its mass and
        // principal moments (the rotational energy is ½ Σ I_k Ω_k² in its frame).
        value["bodies"] = b
            .masses()
            .iter()
            .zip(b.inertia())
            .zip(b.specs())
            .map(|((m, i), s)| json!({"mass": m, "principal_moments": i, "constituents": s.constituents.len(), "fixed": s.fixed}))
            .collect();
    }
    if let Some(c) = &perf.communication {
        // Rank 0's share, over the step loop (as wall_time_s): the time in the
        // collectives includes waiting for the others.
        value["performance"]["communication"] = json!({
            "rank": 0,
            "exchanges": c.exchanges,
            "messages": c.messages,
            "bytes_sent": c.bytes,
            "seconds": c.seconds,
        });
    }
    let (lines, warnings) = match measures {
        None => (None, vec![]),
        Some(m) => {
            let report = m.report();
            let warnings = report.write_files(dir)?;
            value["analysis"] = report.summary();
            (Some(report.lines()), warnings)
        }
    };
    let text = serde_json::to_string_pretty(&value).map_err(|e| e.to_string())? + "\n";
    let path = dir.join(SUMMARY);
    write_atomic(&path, text.as_bytes()).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    Ok(Written {
        summary: value,
        lines,
        warnings,
    })
}
