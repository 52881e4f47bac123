//! `fpmd run` and `fpmd check`: from files to a simulation and back.

use crate::parallel::Ranks;
use crate::{CliError, RunArgs};
use fpmd_core::domain::Decomposition;
use fpmd_core::math::{Dim, D2, D3};
use fpmd_core::model::Model;
use fpmd_core::simulation::Simulation;
use fpmd_io::checkpoint;
use fpmd_io::config::{Config, Resolved};
use fpmd_io::files::lammps_data;
use fpmd_io::measure::{self, Measurements};
use fpmd_io::outputs::ResumeError;
use fpmd_io::run::{
    agree, follow, prepare_folder, Advance, Ended, Failure, FolderError, Run, Seen, Writer, CHECKPOINT, FINAL_DATA,
};
use fpmd_io::{setup, summary};
use indicatif::{ProgressBar, ProgressStyle};
use signal_hook::consts::{SIGINT, SIGTERM};
use std::fs::File;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::OnceLock;
use std::time::Instant;

/// The largest configuration read (a configuration is a few kB; anything near this is
/// not one, and parsing it would take minutes and gigabytes).
const CONFIG_LIMIT: u64 = 4 << 20;

/// Read a configuration: a regular file, or a pipe or standard input given on purpose
/// (`/dev/stdin`), never more than [`CONFIG_LIMIT`] bytes of it.
fn read_config(path: &Path) -> Result<Config, CliError> {
    let (config, base) = parse_config_file(path)?;
    fpmd_io::initial::complete(&config, &base).map_err(|e| CliError::input(format!("{}: {}", path.display(), e.0)))
}

/// A configuration given to continue the run of `stored`: what it leaves to an
/// [initial] file is what the stored one took from it (the file is not read again).
fn read_config_for_resume(path: &Path, stored: &Config) -> Result<Config, CliError> {
    let (mut config, _) = parse_config_file(path)?;
    if config.awaits_file() {
        if config.system.box_lengths.is_empty() {
            config.system.box_lengths = stored.system.box_lengths.clone();
        }
        if config.system.particles.is_none() && config.system.number_density.is_none() {
            config.system.particles = stored.system.particles;
            config.system.number_density = stored.system.number_density;
        }
        for (t, s) in config.types.iter_mut().zip(&stored.types) {
            if t.count.is_none() && t.fraction.is_none() {
                t.count = s.count;
            }
        }
    }
    config.initial = stored.initial.clone();
    Ok(config)
}

/// Parse a configuration file ([`read_config`] without the [initial] file); the
/// folder its [initial] file is named relative to.
fn parse_config_file(path: &Path) -> Result<(Config, PathBuf), CliError> {
    use std::io::Read;
    let cannot =
        |e: &dyn std::fmt::Display| CliError::input(format!("cannot read the configuration {}: {e}", path.display()));
    let meta = std::fs::metadata(path).map_err(|e| cannot(&e))?;
    {
        use std::os::unix::fs::FileTypeExt;
        let t = meta.file_type();
        if !(t.is_file() || t.is_fifo()) {
            return Err(CliError::input(format!(
                "{}: not a configuration file (a configuration is a regular file, a pipe or /dev/stdin)",
                path.display()
            )));
        }
    }
    let mut bytes = Vec::new();
    File::open(path)
        .and_then(|f| f.take(CONFIG_LIMIT + 1).read_to_end(&mut bytes))
        .map_err(|e| cannot(&e))?;
    if bytes.len() as u64 > CONFIG_LIMIT {
        return Err(CliError::input(format!(
            "{}: larger than {} MiB, far more than any configuration; give the TOML configuration file",
            path.display(),
            CONFIG_LIMIT >> 20
        )));
    }
    let text = String::from_utf8(bytes).map_err(|_| cannot(&"it is not UTF-8 text"))?;
    let config = Config::parse(&text).map_err(|e| CliError::input(format!("{}: {}", path.display(), e.0)))?;
    // An [initial] file is named relative to the configuration's folder (to the
    // working folder for a pipe).
    let base = match path.parent() {
        Some(dir) if meta.is_file() => dir.to_path_buf(),
        _ => PathBuf::new(),
    };
    Ok((config, base))
}

fn resolve(config: &Config, origin: &str) -> Result<Resolved, CliError> {
    let resolved = config
        .resolve()
        .map_err(|e| CliError::input(format!("{origin}: {}", e.0)))?;
    for w in &resolved.warnings {
        eprintln!("warning: {origin}: {w}");
    }
    Ok(resolved)
}

/// The command as the user ran it, for the commands that messages suggest: `fpmd`
/// when it was found on the PATH, else the path it was run by (`target/release/fpmd`).
pub fn program() -> String {
    match std::env::args().next() {
        Some(p) if p.contains('/') => p,
        _ => "fpmd".into(),
    }
}

/// Write `text` to standard output. A closed pipe (`fpmd check ... | head -1`) is a
/// normal way to stop reading and ends quietly; any other failure (a full disk) is an
/// error.
pub fn emit(text: &str) -> Result<(), CliError> {
    let mut stdout = std::io::stdout().lock();
    match stdout.write_all(text.as_bytes()).and_then(|()| stdout.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        Err(e) => Err(CliError::run(format!("cannot write to standard output: {e}"))),
    }
}

/// `fpmd check CONFIG`.
pub fn check(path: &Path) -> Result<(), CliError> {
    let config = read_config(path)?;
    let resolved = resolve(&config, &path.display().to_string())?;
    let model = Model::new(&resolved.model_spec).map_err(|e| CliError::input(e.0))?;
    let n: usize = resolved.counts.iter().sum();
    let d = resolved.model_spec.dimension;
    // Written at once at the end, so that a closed or full standard output is one error.
    let mut out = String::new();
    macro_rules! outln {
        () => {
            out.push('\n')
        };
        ($($arg:tt)*) => {{
            out.push_str(&format!($($arg)*));
            out.push('\n');
        }};
    }
    outln!("{}: valid (configuration version {})", path.display(), config.version);
    outln!(
        "system: {d}D, box {:?} ({}), {n} particles (number density {:.4}), kT = {}",
        resolved.box_lengths,
        boundary_words(&resolved.periodic, d),
        resolved.model_spec.number_density,
        model.kt
    );
    for (t, c) in model.types.iter().zip(&resolved.counts) {
        let inertia = t.inertia.map_or("frozen (no spin)".to_string(), |i| format!("{i}"));
        outln!("type {}: {c} particles, mass {}, inertia {inertia}", t.name, t.mass);
    }
    for p in model.describe(5) {
        outln!();
        outln!(
            "pair ({}, {}): {} form, cutoff {}, m = {} (mean mass)",
            p.types[0],
            p.types[1],
            p.form,
            p.cutoff,
            p.mass
        );
        outln!(
            "  {:>8} {:>12} {:>12} {:>14} {:>14} {:>12} {:>12}",
            "r",
            "V(r)",
            "-V'(r)",
            "γmT_par(r)",
            "γmT_perp(r)",
            "σ_par(r)",
            "σ_perp(r)"
        );
        for row in &p.rows {
            let amp = |f: f64| (2.0 * model.kt * f.max(0.0)).sqrt();
            outln!(
                "  {:>8.4} {:>12.5} {:>12.5} {:>14.6} {:>14.6} {:>12.5} {:>12.5}",
                row.r,
                row.potential,
                row.force,
                row.friction_par,
                row.friction_perp,
                amp(row.friction_par),
                amp(row.friction_perp)
            );
        }
        let a = model.types.iter().position(|t| t.name == p.types[0]).unwrap_or(0);
        let b = model.types.iter().position(|t| t.name == p.types[1]).unwrap_or(0);
        let pm = model.pair(a, b);
        let bad = pm.negative_friction_ranges();
        if model.kt == 0.0 {
            if bad.is_empty() {
                outln!("  thermal noise: off (kT = 0); it would be consistent (T(r) ≥ 0 everywhere)");
            } else {
                let list: Vec<String> = bad
                    .iter()
                    .map(|(n, a, b)| format!("{n} < 0 for {a:.3} < r < {b:.3}"))
                    .collect();
                outln!(
                    "  thermal noise: off (kT = 0); it could not be added consistently: {}",
                    list.join(", ")
                );
            }
        } else {
            outln!(
                "  thermal noise: consistent (T(r) ≥ 0 everywhere), covariance 2 kT γmT(r) / dt; σ(r) = sqrt(2 kT γmT(r))"
            );
        }
        if pm.central {
            outln!("  T_perp = 0: central friction (standard DPD); spins do not couple");
        }
    }
    let est = model.estimate_timestep(resolved.model_spec.number_density);
    outln!();
    outln!(
        "time step: {} ({}); estimated stability limits: conservative 2/ω ≈ {:.4}, friction 2/λ ≈ {:.4}",
        resolved.settings.timestep,
        config.integrator.kind,
        est.conservative,
        est.friction
    );
    if resolved.settings.timestep > est.limit() {
        outln!(
            "warning: the time step exceeds the estimated stability limit {:.4}; expect the run to blow up",
            est.limit()
        );
    }
    if cfg!(feature = "mpi") {
        outln!("{}", rank_advice(&resolved, &model, n));
    } else {
        outln!("MPI: this build has none (build with --features mpi to split a run between processes)");
    }
    emit(&out)
}

/// The fewest particles per rank that keep the exchange under 10 % of a step, on the
/// machine measured in docs/parallel.md (the lower end of its range: the faster the
/// step, the more particles a rank needs).
const PARTICLES_PER_RANK: usize = 24_000;

/// How far the box can be split between MPI ranks (docs/parallel.md).
fn rank_advice(resolved: &Resolved, model: &Model, n: usize) -> String {
    fn advice<D: Dim>(resolved: &Resolved, model: &Model, n: usize) -> String {
        let b = setup::sim_box::<D>(resolved);
        let cells = fpmd_core::domain::cell_counts(&b, n, model.max_cutoff);
        let most: Vec<usize> = (0..D::D).map(|k| cells[k].div_ceil(2)).collect();
        let names = ["x", "y", "z"];
        let per_axis: Vec<String> = (0..D::D).map(|k| format!("{} along {}", most[k], names[k])).collect();
        let worth = if n < 2 * PARTICLES_PER_RANK {
            "this system is best run as one process, with threads".to_string()
        } else {
            format!("up to about {} ranks for this system", n / PARTICLES_PER_RANK)
        };
        format!(
            "MPI: cells of edge ≥ {} make a {} grid, so a split run takes at most {} ranks ({}); the exchange \
             stays under 10 % of a step above about {} {:03} particles per rank on the machine measured in \
             docs/parallel.md: {worth}",
            model.max_cutoff,
            (0..D::D).map(|k| cells[k].to_string()).collect::<Vec<_>>().join(" × "),
            most.iter().product::<usize>(),
            per_axis.join(", "),
            PARTICLES_PER_RANK / 1000,
            PARTICLES_PER_RANK % 1000,
        )
    }
    match resolved.model_spec.dimension {
        2 => advice::<D2>(resolved, model, n),
        _ => advice::<D3>(resolved, model, n),
    }
}

fn boundary_words(periodic: &[bool; 3], d: usize) -> String {
    let w: Vec<&str> = (0..d).map(|k| if periodic[k] { "periodic" } else { "open" }).collect();
    w.join(", ")
}

/// Where a run starts from.
enum Start {
    Fresh,
    Resume(Box<checkpoint::Checkpoint>),
}

/// Everything the run loop needs besides the simulation.
struct Job {
    config: Config,
    resolved: Resolved,
    dir: PathBuf,
    start: Start,
    threads: usize,
    /// The rank grid asked for with --rank-grid.
    rank_grid: Option<[usize; 3]>,
}

/// `fpmd run`.
pub fn run(args: RunArgs, ranks: &mut Ranks) -> Result<(), CliError> {
    watch_signals()?;
    if args.threads == Some(0) {
        return Err(CliError::input("--threads 0: give at least 1 thread"));
    }
    // The main thread is one of the pool's workers: a parallel loop then starts on it,
    // instead of waking a worker and sleeping until that one is done (on a virtual
    // machine a wake-up is expensive, and on one thread there would be one per loop).
    // MPI calls stay on the main thread.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.unwrap_or(0))
        .use_current_thread()
        .build_global();
    if let (Err(e), Some(t)) = (pool, args.threads) {
        return Err(CliError::run(format!("cannot start {t} threads: {e}")));
    }
    let threads = rayon::current_num_threads();
    let root = ranks.rank == 0;
    let job = match &args.resume {
        Some(path) => prepare_resume(path, &args, threads),
        None => prepare_fresh(&args, threads, root),
    };
    let mut job = ranks.agree(job)?;
    // --rank-grid, else run.rank_grid, else chosen when the box is known.
    let (rank_grid, origin) = match args.rank_grid.as_deref() {
        Some(g) => (Some(parse_rank_grid(g)?), "--rank-grid"),
        None => (
            job.config.run.rank_grid.as_ref().map(|g| {
                let mut p = [1; 3];
                p[..g.len()].copy_from_slice(g);
                p
            }),
            "run.rank_grid",
        ),
    };
    if let Some(g) = rank_grid {
        if g.iter().product::<usize>() != ranks.size {
            return Err(CliError::input(format!(
                "{origin} {}x{}x{} has {} ranks, but the run has {} (the number of MPI processes)",
                g[0],
                g[1],
                g[2],
                g.iter().product::<usize>(),
                ranks.size
            ))
            .in_lockstep());
        }
    }
    job.rank_grid = rank_grid;
    match job.resolved.model_spec.dimension {
        2 => execute::<D2>(job, ranks),
        _ => execute::<D3>(job, ranks),
    }
}

/// `PXxPYxPZ` (or `PXxPY` in 2D).
fn parse_rank_grid(s: &str) -> Result<[usize; 3], CliError> {
    let bad = || {
        CliError::input(format!(
            "--rank-grid {s}: give the ranks along each axis as PXxPYxPZ, e.g. 2x1x1 (each at least 1)"
        ))
    };
    let parts: Vec<usize> = s
        .split('x')
        .map(|p| p.trim().parse::<usize>().map_err(|_| bad()))
        .collect::<Result<_, _>>()?;
    if parts.is_empty() || parts.len() > 3 || parts.contains(&0) {
        return Err(bad());
    }
    let mut g = [1; 3];
    g[..parts.len()].copy_from_slice(&parts);
    Ok(g)
}

fn prepare_fresh(args: &RunArgs, threads: usize, root: bool) -> Result<Job, CliError> {
    let path = args
        .config
        .as_ref()
        .expect("clap requires a configuration without --resume");
    let mut config = read_config(path)?;
    if let Some(e) = args.equilibration {
        config.run.equilibration = e;
    }
    if let Some(s) = args.steps {
        if s < config.run.equilibration {
            return Err(CliError::input(format!(
                "--steps {s} is shorter than run.equilibration = {}: give fewer equilibration steps with it, \
                 e.g. --equilibration {}",
                config.run.equilibration,
                s / 2
            )));
        }
        config.run.steps = s;
    }
    if let Some(s) = args.seed {
        config.system.seed = s;
    }
    let resolved = resolve(&config, &path.display().to_string())?;
    let dir = match &args.output {
        Some(d) => d.clone(),
        None => {
            let stem = path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or("run".into());
            PathBuf::from("runs").join(stem)
        }
    };
    if root {
        prepare_output_dir(&dir, args.force)?;
    }
    Ok(Job {
        config,
        resolved,
        dir,
        start: Start::Fresh,
        threads,
        rank_grid: None,
    })
}

fn prepare_output_dir(dir: &Path, force: bool) -> Result<(), CliError> {
    prepare_folder(dir, force).map_err(|e| match e {
        FolderError::HoldsRun { held, checkpoint } => {
            let resume = if checkpoint {
                format!(", or --resume {}/{CHECKPOINT} to continue it", dir.display())
            } else {
                " (it has no checkpoint to continue from: it stopped before its first one)".into()
            };
            CliError::input(format!(
                "the output folder {} already holds a run ({}); pass --force to overwrite it or --output to \
                 choose another folder{resume}",
                dir.display(),
                held.join(", "),
            ))
        }
        FolderError::Cannot(m) if m.starts_with("cannot remove") => CliError::input(format!("--force: {m}")),
        FolderError::Cannot(m) => CliError::input(m),
    })
}

fn prepare_resume(path: &Path, args: &RunArgs, threads: usize) -> Result<Job, CliError> {
    // A run's folder stands for its checkpoint.
    let in_folder = path.join(CHECKPOINT);
    let path = if path.is_dir() { in_folder.as_path() } else { path };
    let ck = checkpoint::read(path).map_err(CliError::input)?;
    if ck.program_version != env!("CARGO_PKG_VERSION") {
        eprintln!(
            "warning: {} was written by fpmd {}, this is fpmd {}: the run continues, but need not be \
             bit-identical to one that never stopped",
            path.display(),
            ck.program_version,
            env!("CARGO_PKG_VERSION")
        );
    }
    let stored = Config::parse(&ck.config).map_err(|e| {
        CliError::input(format!(
            "{}: the stored configuration is invalid: {}",
            path.display(),
            e.0
        ))
    })?;
    let mut config = match &args.config {
        None => stored,
        Some(file) => {
            let new = read_config_for_resume(file, &stored)?;
            let changes = fpmd_io::compat::physics_changes(&stored, &new);
            if !changes.is_empty() {
                return Err(CliError::input(format!(
                    "{} changes the physics or the measurements of the run in {}: {}; only [run] may change \
                     on resume (start a new run to change anything else)",
                    file.display(),
                    path.display(),
                    changes.join("; ")
                )));
            }
            if new.run.trajectory_format() != stored.run.trajectory_format() {
                return Err(CliError::input(format!(
                    "{} changes run.trajectory_format of the run in {}: a run keeps the format of its \
                     trajectory (start a new run to change it)",
                    file.display(),
                    path.display()
                )));
            }
            new
        }
    };
    if let Some(s) = args.steps {
        if s < ck.step {
            return Err(CliError::input(format!(
                "--steps {s} is before the checkpoint's step {}: give at least {}",
                ck.step, ck.step
            )));
        }
        config.run.steps = s;
    }
    let resolved = resolve(&config, &path.display().to_string())?;
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
        .to_path_buf();
    Ok(Job {
        config,
        resolved,
        dir,
        start: Start::Resume(Box::new(ck)),
        threads,
        rank_grid: None,
    })
}

/// A file that does not belong to the checkpoint is bad input; one that cannot be
/// read or cut, a failed run.
fn resume_error(e: ResumeError) -> CliError {
    match e {
        ResumeError::Mismatch(m) => CliError::input(m),
        ResumeError::Io(m) => CliError::run(m),
    }
}

fn build_simulation<D: Dim>(job: &Job, ranks: &mut Ranks) -> Result<Simulation<D>, CliError> {
    let Some(transport) = ranks.transport.take() else {
        return match &job.start {
            Start::Fresh => setup::fresh(&job.resolved).map_err(CliError::input),
            Start::Resume(ck) => setup::from_checkpoint(&job.resolved, ck).map_err(CliError::input),
        };
    };
    let dec = Decomposition::new(transport, job.rank_grid);
    // Every failure here is met by all ranks together (the setup agrees on them).
    match &job.start {
        Start::Fresh => setup::fresh_decomposed(&job.resolved, dec),
        Start::Resume(ck) => {
            let root = (ranks.rank == 0).then_some(&**ck);
            setup::from_checkpoint_decomposed(&job.resolved, root, ck.step, dec)
        }
    }
    .map_err(|e| CliError::input(e).in_lockstep())
}

/// The measurements of the run: new, or continued from the checkpoint.
fn build_measurements<D: Dim>(job: &Job, sim: &Simulation<D>) -> Result<Option<Measurements<D>>, CliError> {
    let equilibration = job.config.run.equilibration;
    let fresh = || Measurements::new(&job.resolved, equilibration, sim).map_err(CliError::input);
    match &job.start {
        Start::Fresh => fresh(),
        Start::Resume(ck) if ck.measurements.is_empty() => {
            let m = fresh()?;
            if m.is_some() {
                eprintln!(
                    "warning: the checkpoint holds no measurement state (it was written by an older fpmd): the \
                     measurements start again from step {}",
                    ck.step
                );
            }
            Ok(m)
        }
        Start::Resume(_) if !measure::wanted(&job.resolved) => Ok(None),
        Start::Resume(ck) => Measurements::restore(&job.resolved, equilibration, &ck.measurements, sim)
            .map(Some)
            .map_err(CliError::input),
    }
}

fn execute<D: Dim>(mut job: Job, ranks: &mut Ranks) -> Result<(), CliError> {
    let root = ranks.rank == 0;
    let mut sim = build_simulation::<D>(&job, ranks)?;
    if let Start::Resume(ck) = &mut job.start {
        // The state now lives in `sim`: keep only the checkpoint's metadata.
        ck.release_state();
    }
    // A split run keeps the whole state on rank 0 only when it is written out.
    let mut run = Run::new(&job.config, &mut sim);
    if root {
        let m = build_measurements(&job, run.view(&sim))?;
        run.set_measurements(m, &mut sim);
    }
    let asked = sim.particle_stress_requested() as u8 as f64;
    let stress = agree(&mut sim, [asked, 0.0, 0.0])[0] == 1.0;
    sim.request_particle_stress(stress);
    let total = job.config.run.steps;
    let dir = job.dir.clone();
    let ckpt_path = dir.join(CHECKPOINT);
    let first_step = sim.step;
    if !root {
        let _awake = fpmd_core::threads::KeepAwake::start();
        return match follow(&mut sim, total).map_err(|e| CliError::run(e.to_string()).in_lockstep())? {
            Ended::Done => Ok(()),
            Ended::Signal(sig) => Err(CliError {
                message: String::new(),
                code: 128 + sig as u8,
                lockstep: true,
            }),
        };
    }
    let caught = CAUGHT.load(Ordering::SeqCst);
    if caught != 0 {
        return Err(stopped_at_start(caught, matches!(job.start, Start::Fresh)));
    }
    expect_second_signal(&ckpt_path);
    match &job.start {
        Start::Fresh => run.create_folder(&dir, &job.config, &sim).map_err(CliError::run)?,
        Start::Resume(ck) => {
            // Every file is checked before any is cut or written.
            let checked = Run::<D>::check_folder(&dir, &job.config, ck, &ckpt_path).map_err(resume_error)?;
            if ck.step >= total {
                return Err(CliError::nothing_to_do(format!(
                    "the run of {} is complete: its checkpoint holds step {} of {}. To extend it, give the \
                     new total: `{} run --resume {} --steps {}`",
                    ckpt_path.display(),
                    ck.step,
                    total,
                    program(),
                    dir.display(),
                    2 * ck.step.max(1)
                )));
            }
            // The configuration as run is the one that continues (--steps, [run]).
            run.resume_folder(&dir, &job.config, checked, &sim)
                .map_err(resume_error)?;
        }
    }
    let advise = |message: String, kept: Option<u64>| {
        CliError::run(format!(
            "{message}. The checkpoint {} (step {}) is kept: fix the cause (free space, for a full disk) and \
             continue with `{} run --resume {}`",
            ckpt_path.display(),
            kept.unwrap_or(first_step),
            program(),
            ckpt_path.display()
        ))
    };
    // Without a terminal (a batch job, nohup, CI) the progress goes to standard output
    // as plain lines, as the logs of LAMMPS and HOOMD do: one at the start, one every
    // tenth of the run, and one at the end.
    let log_lines = !std::io::stderr().is_terminal();
    if log_lines {
        let n = run.view(&sim).particles.len();
        let split = if ranks.size > 1 {
            format!(" on each of {} ranks", ranks.size)
        } else {
            String::new()
        };
        emit(&format!(
            "fpmd run: {n} particles in {}D, steps {first_step} to {total}, {} thread{}{split}; outputs in {}\n",
            D::D,
            job.threads,
            if job.threads == 1 { "" } else { "s" },
            dir.display()
        ))?;
    }
    // The other threads wait for work by spinning until the run ends (fpmd_core::threads).
    let _awake = fpmd_core::threads::KeepAwake::start();
    run.reset_clock();
    let wall = Instant::now();
    // The step loop's communication, without the start-up's (distribution, first forces).
    let comm_start = sim.decomposition().map(|d| d.comm_stats()).unwrap_or_default();
    let mut progress = Progress::new(first_step, total, log_lines, wall);
    let ended = run.advance(
        &mut sim,
        Advance {
            steps: total.saturating_sub(first_step),
            virial_at_end: false,
            observers: &mut [&mut progress],
            signal: &|| CAUGHT.load(Ordering::Relaxed),
        },
    );
    progress.finish();
    let ended = match ended {
        Ok(e) => e,
        Err(Failure::Step(e)) => {
            // A force term's own account of the blow-up (a bond overstretched) first.
            let e = sim.term_failure().unwrap_or_else(|| e.to_string());
            return Err(CliError::run(format!(
                "{e}. The last good checkpoint is {} (it was not overwritten).",
                ckpt_path.display()
            ))
            .in_lockstep());
        }
        Err(Failure::Write { message, kept }) => return Err(advise(message, kept)),
    };
    run.flush().map_err(|m| advise(m, run.kept()))?;
    let elapsed = wall.elapsed().as_secs_f64();
    let perf = summary::Performance {
        wall_time_s: elapsed,
        checkpoint_s: run.saving().as_secs_f64(),
        steps: sim.step - first_step,
        threads: job.threads,
        ranks: ranks.size,
        communication: sim.decomposition().map(|d| d.comm_stats().since(&comm_start)),
    };
    let view = run.view(&sim);
    if let Ended::Signal(sig) = ended {
        write_summary(&job, view, run.measurements.as_ref(), &perf).map_err(|m| advise(m, run.kept()))?;
        return Err(stopped_by(sig, sim.step, total, &ckpt_path));
    }
    if job.config.run.final_data == Some(true) {
        let path = dir.join(FINAL_DATA);
        let names = job
            .resolved
            .polymers
            .as_ref()
            .map(|p| (&p.names[..], &p.angle_names[..]));
        checkpoint::write_atomic(&path, lammps_data::write_simulation(view, names).as_bytes())
            .map_err(|e| CliError::run(format!("cannot write {}: {e}", path.display())))?;
    }
    if let Some(lines) = write_summary(&job, view, run.measurements.as_ref(), &perf).map_err(CliError::run)? {
        emit(&format!("{}\n", lines.join("\n")))?;
    }
    let done = format!(
        "done: {} steps of {} particles in {:.1} s; outputs in {}",
        sim.step - first_step,
        view.particles.len(),
        elapsed,
        dir.display()
    );
    if log_lines {
        emit(&format!("{done}\n"))?;
    } else {
        eprintln!("{done}");
    }
    Ok(())
}

/// The progress of a run: a bar on a terminal, else a plain line at every tenth.
struct Progress {
    first: u64,
    total: u64,
    bar: Option<ProgressBar>,
    log_lines: bool,
    wall: Instant,
}

impl Progress {
    fn new(first: u64, total: u64, log_lines: bool, wall: Instant) -> Self {
        let bar = (std::io::stderr().is_terminal() && total > first).then(|| {
            let pb = ProgressBar::new(total - first);
            pb.set_style(
                ProgressStyle::with_template("{bar:40} {pos}/{len} steps  {per_sec}  {elapsed} elapsed, {eta} left")
                    .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            pb
        });
        Progress {
            first,
            total,
            bar,
            log_lines,
            wall,
        }
    }

    fn finish(&self) {
        if let Some(pb) = &self.bar {
            pb.finish_and_clear();
        }
    }
}

impl<D: Dim> Writer<D> for Progress {
    fn write(&mut self, seen: &Seen<D>) -> Result<(), String> {
        if let Some(pb) = &self.bar {
            pb.inc(1);
        }
        let (span, done) = (self.total - self.first, seen.sim.step - self.first);
        if self.log_lines && done < span && done * 10 / span > (done - 1) * 10 / span {
            let elapsed = self.wall.elapsed().as_secs_f64();
            emit(&format!(
                "step {} of {} ({}%), {elapsed:.1} s, {:.0} steps/s\n",
                seen.sim.step,
                self.total,
                done * 100 / span,
                done as f64 / elapsed.max(1e-9)
            ))
            .map_err(|e| e.message)?;
        }
        Ok(())
    }
}

/// The error that ends a run stopped by a signal (the checkpoint holds its step).
fn stopped_by(caught: usize, step: u64, total: u64, ckpt_path: &Path) -> CliError {
    let name = signal_name(caught);
    CliError {
        message: format!(
            "stopped by {name} at step {step} of {total}; the checkpoint {} holds that step: continue with \
             `{} run --resume {}`",
            ckpt_path.display(),
            program(),
            ckpt_path.display()
        ),
        code: 128 + caught as u8,
        lockstep: true,
    }
}

/// The number of the first SIGINT or SIGTERM received (0: none yet). The run checks it
/// between steps: the first signal means checkpoint and stop.
static CAUGHT: AtomicUsize = AtomicUsize::new(0);

/// What a second signal prints before it ends the process at once, once the run's
/// checkpoint is known ([`expect_second_signal`]).
static SECOND: OnceLock<[Vec<u8>; 2]> = OnceLock::new();

fn signal_name(sig: usize) -> &'static str {
    if sig == SIGINT as usize {
        "SIGINT"
    } else {
        "SIGTERM"
    }
}

/// Catch SIGINT and SIGTERM from the start of the process: the first is noted in
/// [`CAUGHT`]; a second of either kind writes its own message and ends the process at
/// once with 128 + its number (the checkpoint on disk is always complete: it is
/// replaced only by rename).
fn watch_signals() -> Result<(), CliError> {
    for sig in [SIGINT, SIGTERM] {
        let handler = move || {
            if CAUGHT
                .compare_exchange(0, sig as usize, Ordering::SeqCst, Ordering::SeqCst)
                .is_ok()
            {
                return;
            }
            let which = (sig == SIGTERM) as usize;
            let fallback: &[u8] = if sig == SIGTERM {
                b"stopped at once by a second signal (SIGTERM) during start-up; no step was run\n"
            } else {
                b"stopped at once by a second signal (SIGINT) during start-up; no step was run\n"
            };
            let msg = SECOND.get().map_or(fallback, |m| &m[which]);
            write_stderr(msg);
            signal_hook::low_level::exit(128 + sig as usize as i32);
        };
        // SAFETY: the handler only does what is safe in a signal handler: atomic
        // operations, a read of a set OnceLock, write(2) and _exit(2).
        unsafe { signal_hook::low_level::register(sig, handler) }
            .map_err(|e| CliError::run(format!("cannot install the signal handler: {e}")))?;
    }
    Ok(())
}

/// write(2) to standard error, safe in a signal handler.
fn write_stderr(msg: &[u8]) {
    #[cfg(target_os = "linux")]
    // SAFETY: write(2) of a valid buffer; the result is ignored as nothing can be done.
    unsafe {
        libc::write(2, msg.as_ptr().cast(), msg.len());
    }
    #[cfg(not(target_os = "linux"))]
    let _ = msg;
}

/// From now on a second signal points to the checkpoint at `ckpt`.
fn expect_second_signal(ckpt: &Path) {
    let msg = |sig: usize| {
        format!(
            "stopped at once by a second signal ({}): the checkpoint {} is complete (it holds the last step \
             checkpointed); continue with `{} run --resume {}`\n",
            signal_name(sig),
            ckpt.display(),
            program(),
            ckpt.display()
        )
        .into_bytes()
    };
    let _ = SECOND.set([msg(SIGINT as usize), msg(SIGTERM as usize)]);
}

/// The error of a run stopped by a signal during its start-up, before it wrote
/// anything.
fn stopped_at_start(caught: usize, fresh: bool) -> CliError {
    CliError {
        message: format!(
            "stopped by {} during start-up, before the first step; {}",
            signal_name(caught),
            if fresh {
                "nothing was written"
            } else {
                "the run's files are as they were"
            }
        ),
        code: 128 + caught as u8,
        lockstep: false,
    }
}

/// Write `summary.json`, and the tables and plots of the measurements; returns the
/// lines that tell the user what was measured.
fn write_summary<D: Dim>(
    job: &Job,
    sim: &Simulation<D>,
    measures: Option<&Measurements<D>>,
    perf: &summary::Performance,
) -> Result<Option<Vec<String>>, String> {
    let written = summary::write(&job.dir, &job.config, &job.resolved, sim, measures, perf)?;
    for note in written.warnings {
        eprintln!("warning: {note}");
    }
    Ok(written.lines)
}
