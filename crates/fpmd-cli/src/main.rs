//! The `fpmd` command: `fpmd run` and `fpmd check`.

mod pages;
mod parallel;
mod run;

#[global_allocator]
static ALLOCATOR: pages::HugePages = pages::HugePages;

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

/// fpmd: simulations of the fluid particle model (Español 1997), DPD and transverse DPD.
#[derive(Parser, Debug)]
#[command(version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run a simulation from a configuration, or resume one from its checkpoint.
    Run(RunArgs),
    /// Validate a configuration and print the resolved model, without running.
    Check {
        /// The configuration file (TOML).
        config: PathBuf,
    },
}

/// Arguments of `fpmd run`.
#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// The configuration file (TOML). With --resume it may change only [run] (steps,
    /// output intervals); without a file the checkpoint's own configuration is used.
    #[arg(required_unless_present = "resume")]
    pub config: Option<PathBuf>,
    /// Continue the run whose checkpoint is given (DIR/checkpoint, or the folder DIR);
    /// outputs are appended in DIR.
    #[arg(long, value_name = "CHECKPOINT")]
    pub resume: Option<PathBuf>,
    /// Total number of steps (overrides run.steps).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Steps of equilibration before statistics (overrides run.equilibration).
    #[arg(long, conflicts_with = "resume")]
    pub equilibration: Option<u64>,
    /// Number of threads (default: all cores). Results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Output folder (default: runs/<configuration name>).
    #[arg(long, value_name = "DIR", conflicts_with = "resume")]
    pub output: Option<PathBuf>,
    /// Random seed (overrides system.seed).
    #[arg(long, conflicts_with = "resume")]
    pub seed: Option<u64>,
    /// Overwrite an output folder that already holds a run.
    #[arg(long, conflicts_with = "resume")]
    pub force: bool,
    /// Under MPI, the grid of ranks along x, y and z, as PXxPYxPZ (default: chosen
    /// for the least communication). Results do not depend on it.
    #[arg(long, value_name = "PXxPYxPZ")]
    pub rank_grid: Option<String>,
}

/// An error for the user, with the exit code it implies.
#[derive(Debug)]
pub struct CliError {
    /// The message.
    pub message: String,
    /// 2 for bad input, 1 for a failed run.
    pub code: u8,
    /// In a split run: every rank stops with this error together (otherwise rank 0
    /// ends the job, whose other ranks would wait for it).
    pub lockstep: bool,
}

impl CliError {
    /// Bad input.
    pub fn input(message: impl Into<String>) -> Self {
        CliError {
            message: message.into(),
            code: 2,
            lockstep: false,
        }
    }
    /// Nothing to do, and why (exit 0, the message on standard error).
    pub fn nothing_to_do(message: impl Into<String>) -> Self {
        CliError {
            message: message.into(),
            code: 0,
            lockstep: false,
        }
    }
    /// A run that failed.
    pub fn run(message: impl Into<String>) -> Self {
        CliError {
            message: message.into(),
            code: 1,
            lockstep: false,
        }
    }

    /// The same error, met by every rank of a split run together.
    pub fn in_lockstep(mut self) -> Self {
        self.lockstep = true;
        self
    }
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    let mut ranks = parallel::Ranks::start();
    let result = match cli.command {
        Command::Run(args) => run::run(args, &mut ranks),
        Command::Check { config } => run::check(&config),
    };
    // Rank 0 speaks for a split run; the others only exit with its code.
    if ranks.rank != 0 {
        return match result {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => ExitCode::from(e.code),
        };
    }
    let code = match &result {
        Ok(()) => return ExitCode::SUCCESS,
        Err(e) if e.code == 0 => {
            eprintln!("{}", e.message);
            return ExitCode::SUCCESS;
        }
        Err(e) if e.code >= 128 => {
            eprintln!("{}", e.message);
            e.code
        }
        Err(e) => {
            eprintln!("error: {}", e.message);
            e.code
        }
    };
    if result.as_ref().is_err_and(|e| !e.lockstep) {
        // The other ranks may be waiting for this one: end the job.
        ranks.abort(code);
    }
    ExitCode::from(code)
}
