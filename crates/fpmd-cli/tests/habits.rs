//! Command-line habits: a folder for --resume, a finished run said to be finished,
//! --equilibration for short test runs, no MPI line from a build without MPI.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn fpmd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fpmd"))
        .args(args)
        .output()
        .expect("fpmd runs")
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fpmd-habits-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

const CONFIG: &str = r#"version = 1
[system]
dimension = 2
box = [6.0, 6.0]
number_density = 3.0
kT = 1.0
seed = 5
[[types]]
name = "fluid"
mass = 1.0
inertia = "frozen"
[[pairs]]
types = ["fluid", "fluid"]
cutoff = 1.0
conservative = { kind = "dpd", a = 25.0 }
dissipation = { kind = "friction", gamma_par = 4.5, gamma_perp = 0.0 }
[integrator]
kind = "dpd-vv"
timestep = 0.02
[run]
steps = 1000
equilibration = 500
thermo_every = 5
trajectory_every = 0
"#;

fn config(dir: &Path) -> PathBuf {
    let p = dir.join("c.toml");
    std::fs::write(&p, CONFIG).unwrap();
    p
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn a_short_run_takes_equilibration_from_the_command_line() {
    let t = tmpdir("equilibration");
    let cfg = config(&t);
    let out = t.join("run");
    let o = fpmd(&[
        "run",
        cfg.to_str().unwrap(),
        "--output",
        out.to_str().unwrap(),
        "--steps",
        "10",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--equilibration"), "{}", stderr(&o));
    let o = fpmd(&[
        "run",
        cfg.to_str().unwrap(),
        "--output",
        out.to_str().unwrap(),
        "--steps",
        "10",
        "--equilibration",
        "0",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let as_run = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(as_run.contains("equilibration = 0"), "{as_run}");
    std::fs::remove_dir_all(&t).unwrap();
}

#[test]
fn resume_takes_a_folder_and_says_when_a_run_is_complete() {
    let t = tmpdir("resume");
    let cfg = config(&t);
    let out = t.join("run");
    let o = fpmd(&[
        "run",
        cfg.to_str().unwrap(),
        "--output",
        out.to_str().unwrap(),
        "--steps",
        "20",
        "--equilibration",
        "0",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The folder stands for its checkpoint.
    let o = fpmd(&["run", "--resume", out.to_str().unwrap(), "--steps", "40"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let thermo = std::fs::read_to_string(out.join("thermo.csv")).unwrap();
    assert_eq!(thermo.lines().count(), 1 + 9, "{thermo}");
    // Complete: said so, with the command that extends it; nothing is changed.
    let before = std::fs::read(out.join("checkpoint")).unwrap();
    let o = fpmd(&["run", "--resume", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("is complete") && stderr(&o).contains("--steps 80"),
        "{}",
        stderr(&o)
    );
    assert!(std::fs::read(out.join("checkpoint")).unwrap() == before);
    std::fs::remove_dir_all(&t).unwrap();
}

#[cfg(not(feature = "mpi"))]
#[test]
fn check_says_that_a_build_without_mpi_has_none() {
    let t = tmpdir("check");
    let cfg = config(&t);
    let o = fpmd(&["check", cfg.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(text.contains("MPI: this build has none"), "{text}");
    assert!(!text.contains("a split run takes"), "{text}");
    std::fs::remove_dir_all(&t).unwrap();
}
