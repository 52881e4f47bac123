//! Faults found by independent testing (docs/robustness.md): a checkpoint in another
//! run's folder, `--force` over an old run, the configuration as run after a resume,
//! a closed or full standard output, signals, failed writes; and command-line habits:
//! a folder for --resume, a finished run said to be finished, --equilibration for
//! short test runs, no MPI line from a build without MPI.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

fn fpmd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fpmd"))
        .args(args)
        .output()
        .expect("fpmd runs")
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fpmd-robust-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A small DPD system in `d` dimensions.
fn config(d: usize, seed: u64) -> String {
    let (dim, boxl) = if d == 2 {
        (2, "[6.0, 6.0]")
    } else {
        (3, "[4.0, 4.0, 4.0]")
    };
    format!(
        r#"
version = 1
[system]
dimension = {dim}
box = {boxl}
number_density = 3.0
kT = 1.0
seed = {seed}
[[types]]
name = "fluid"
mass = 1.0
inertia = "frozen"
[[pairs]]
types = ["fluid", "fluid"]
cutoff = 1.0
conservative = {{ kind = "dpd", a = 25.0 }}
dissipation = {{ kind = "friction", gamma_par = 4.5, gamma_perp = 0.0 }}
[integrator]
kind = "dpd-vv"
timestep = 0.02
[run]
steps = 40
thermo_every = 5
trajectory_every = 10
checkpoint_every = 10
"#
    )
}

/// The 2D system with 1000 steps, 500 of them equilibration, as `c.toml` in `dir`.
fn long_2d(dir: &Path) -> PathBuf {
    let text = config(2, 5).replace("steps = 40", "steps = 1000\nequilibration = 500");
    write(
        dir,
        "c.toml",
        &text.replace("trajectory_every = 10", "trajectory_every = 0"),
    )
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "fpmd failed: {}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

fn run_to(cfg: &Path, dir: &Path, extra: &[&str]) {
    let mut args = vec!["run", cfg.to_str().unwrap(), "--output", dir.to_str().unwrap()];
    args.extend_from_slice(extra);
    ok(&fpmd(&args));
}

/// Every file of a folder, by name.
fn contents(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect();
    out.sort();
    out
}

#[test]
fn a_checkpoint_from_another_run_is_refused_before_any_file_is_touched() {
    let t = tmpdir("foreign");
    let c3 = write(&t, "c3.toml", &config(3, 1));
    let c2 = write(&t, "c2.toml", &config(2, 1));
    let c3b = write(&t, "c3b.toml", &config(3, 2));
    let half3 = t.join("half3");
    run_to(&c3, &half3, &["--steps", "20"]);
    let ref2 = t.join("ref2");
    run_to(&c2, &ref2, &["--steps", "20"]);
    let other = t.join("other");
    run_to(&c3b, &other, &[]);
    // A 2D checkpoint into a 3D run's folder, and a checkpoint of another seed into a
    // finished run's folder.
    for (name, donor, host) in [("x2", &ref2, &half3), ("x3", &other, &half3), ("xf", &half3, &other)] {
        let x = t.join(name);
        std::fs::create_dir_all(&x).unwrap();
        for (f, bytes) in contents(host) {
            std::fs::write(x.join(f), bytes).unwrap();
        }
        std::fs::copy(donor.join("checkpoint"), x.join("checkpoint")).unwrap();
        let before = contents(&x);
        let ck = x.join("checkpoint");
        let o = fpmd(&["run", "--resume", ck.to_str().unwrap(), "--steps", "40"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(
            err.contains("is not the output of the run in") || err.contains("fewer than the"),
            "{name}: {err}"
        );
        assert!(err.contains("nothing was changed"), "{name}: {err}");
        assert!(contents(&x) == before, "{name}: a file was touched");
    }
    std::fs::remove_dir_all(&t).unwrap();
}

#[test]
fn force_leaves_only_the_new_runs_files_and_resume_records_what_ran() {
    let t = tmpdir("force");
    let cfg = write(&t, "a.toml", &config(3, 1));
    let dir = t.join("run");
    run_to(&cfg, &dir, &[]);
    assert!(dir.join("trajectory.xyz").exists());
    let no_traj = write(
        &t,
        "b.toml",
        &config(3, 1).replace("trajectory_every = 10", "trajectory_every = 0"),
    );
    run_to(&no_traj, &dir, &["--force", "--steps", "20"]);
    assert!(!dir.join("trajectory.xyz").exists(), "the old trajectory stayed");
    // The configuration as run follows a resume that extends the run.
    let ck = dir.join("checkpoint");
    ok(&fpmd(&["run", "--resume", ck.to_str().unwrap(), "--steps", "40"]));
    let as_run = std::fs::read_to_string(dir.join("config.toml")).unwrap();
    assert!(as_run.contains("steps = 40"), "{as_run}");
    std::fs::remove_dir_all(&t).unwrap();
}

#[test]
fn a_closed_standard_output_ends_quietly_and_a_full_one_is_an_error() {
    let t = tmpdir("stdout");
    let cfg = write(&t, "a.toml", &config(3, 1));
    // A reader that closes at once.
    let mut child = Command::new(env!("CARGO_BIN_EXE_fpmd"))
        .args(["check", cfg.to_str().unwrap()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    if Path::new("/dev/full").exists() {
        let full = std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap();
        let o = Command::new(env!("CARGO_BIN_EXE_fpmd"))
            .args(["check", cfg.to_str().unwrap()])
            .stdout(full)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(err.contains("cannot write to standard output"), "{err}");
    }
    std::fs::remove_dir_all(&t).unwrap();
}

#[test]
fn the_matrix_noise_is_refused_under_pair_split() {
    let t = tmpdir("matrix");
    let text = config(3, 1).replace(
        "kind = \"dpd-vv\"\ntimestep = 0.02",
        "kind = \"pair-split\"\ntimestep = 0.02\nnoise = \"matrix\"",
    );
    let cfg = write(&t, "a.toml", &text);
    let o = fpmd(&["check", cfg.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("integrator.noise = \"matrix\" applies to kind = \"dpd-vv\" only"),
        "{err}"
    );
    std::fs::remove_dir_all(&t).unwrap();
}

#[test]
fn a_configuration_that_is_not_a_file_or_is_huge_is_refused_before_parsing() {
    let t = tmpdir("huge");
    let o = fpmd(&["check", "/dev/zero"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("not a configuration file"), "{err}");
    // 5 MB under an unknown key.
    let mut text = config(3, 1);
    text.push_str("junk = [");
    text.push_str(&"0,".repeat(2_500_000));
    text.push_str("0]\n");
    let cfg = write(&t, "big.toml", &text);
    let o = fpmd(&["check", cfg.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("larger than 4 MiB"), "{err}");
    std::fs::remove_dir_all(&t).unwrap();
}

fn wait_for_rows(path: &Path, rows: usize) {
    for _ in 0..4000 {
        if let Ok(t) = std::fs::read_to_string(path) {
            if t.lines().count() > rows {
                return;
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    panic!("{} never reached {rows} rows", path.display());
}

#[cfg(target_os = "linux")]
fn signal(child: &std::process::Child, sig: i32) {
    // SAFETY: kill(2) on our own child.
    assert_eq!(unsafe { libc::kill(child.id() as libc::pid_t, sig) }, 0);
}

/// Two signals 15 ms apart: the first asks for a checkpoint and a stop, the second
/// stops at once. Either way the exit code is 128 + the number of the signal that
/// ended the run, with a message, and the checkpoint resumes.
#[cfg(target_os = "linux")]
#[test]
fn a_second_signal_stops_at_once_with_its_own_message() {
    let t = tmpdir("second");
    let long = config(3, 1)
        .replace("steps = 40", "steps = 200000")
        .replace("thermo_every = 5", "thermo_every = 10")
        .replace("trajectory_every = 10", "trajectory_every = 0")
        .replace("checkpoint_every = 10", "checkpoint_every = 50");
    let cfg = write(&t, "long.toml", &long);
    for (first, second) in [(libc::SIGTERM, libc::SIGTERM), (libc::SIGTERM, libc::SIGINT)] {
        let out = t.join(format!("run{first}{second}"));
        let child = Command::new(env!("CARGO_BIN_EXE_fpmd"))
            .args(["run", cfg.to_str().unwrap(), "--output", out.to_str().unwrap()])
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        wait_for_rows(&out.join("thermo.csv"), 10);
        signal(&child, first);
        std::thread::sleep(std::time::Duration::from_millis(15));
        signal(&child, second);
        let o = child.wait_with_output().unwrap();
        let msg = String::from_utf8_lossy(&o.stderr);
        let code = o.status.code();
        if code == Some(128 + second) && msg.contains("second signal") {
            let name = if second == libc::SIGINT { "SIGINT" } else { "SIGTERM" };
            assert!(msg.contains(name) && msg.contains("--resume"), "{msg}");
        } else {
            // The first stop was complete before the second signal came.
            assert_eq!(code, Some(128 + first), "{msg}");
            assert!(msg.contains("stopped by SIGTERM"), "{msg}");
        }
        let ck = out.join("checkpoint");
        ok(&fpmd(&["run", "--resume", ck.to_str().unwrap(), "--steps", "400"]));
    }
    std::fs::remove_dir_all(&t).unwrap();
}

/// A signal during the start-up of a large system stops it cleanly, with a message
/// and 143, before anything is written.
#[cfg(target_os = "linux")]
#[test]
fn a_signal_during_start_up_stops_cleanly() {
    let t = tmpdir("startup");
    let big = config(3, 1).replace("box = [4.0, 4.0, 4.0]", "box = [60.0, 60.0, 60.0]");
    let cfg = write(&t, "big.toml", &big);
    let out = t.join("run");
    let child = Command::new(env!("CARGO_BIN_EXE_fpmd"))
        .args(["run", cfg.to_str().unwrap(), "--output", out.to_str().unwrap()])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Before the first checkpoint of 648 000 particles.
    std::thread::sleep(std::time::Duration::from_millis(100));
    signal(&child, libc::SIGTERM);
    let o = child.wait_with_output().unwrap();
    let msg = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(143), "{msg}");
    if msg.contains("during start-up") {
        assert!(msg.contains("nothing was written"), "{msg}");
        assert!(!out.join("thermo.csv").exists() && !out.join("checkpoint").exists());
    } else {
        assert!(msg.contains("stopped by SIGTERM at step"), "{msg}");
    }
    std::fs::remove_dir_all(&t).unwrap();
}

/// A write that fails mid-run (here the checkpoint's temporary file is /dev/full)
/// names the file, the step of the checkpoint that is kept and how to continue; and
/// continuing from it gives the run that never failed.
#[cfg(target_os = "linux")]
#[test]
fn a_failed_write_names_the_kept_checkpoint_and_how_to_continue() {
    let t = tmpdir("full");
    let cfg = write(&t, "a.toml", &config(3, 1));
    let straight = t.join("straight");
    run_to(&cfg, &straight, &[]);
    let dir = t.join("run");
    run_to(&cfg, &dir, &["--steps", "20"]);
    std::os::unix::fs::symlink("/dev/full", dir.join(".checkpoint.tmp")).unwrap();
    let ck = dir.join("checkpoint");
    let o = fpmd(&["run", "--resume", ck.to_str().unwrap(), "--steps", "40"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("cannot write the checkpoint"), "{err}");
    assert!(err.contains("(step 20) is kept") && err.contains("--resume"), "{err}");
    let _ = std::fs::remove_file(dir.join(".checkpoint.tmp"));
    ok(&fpmd(&["run", "--resume", ck.to_str().unwrap(), "--steps", "40"]));
    for f in ["thermo.csv", "trajectory.xyz", "checkpoint"] {
        assert!(
            std::fs::read(straight.join(f)).unwrap() == std::fs::read(dir.join(f)).unwrap(),
            "{f}"
        );
    }
    std::fs::remove_dir_all(&t).unwrap();
}

/// A folder left by a run stopped before its first checkpoint: the advice does not
/// offer a checkpoint that does not exist.
#[test]
fn a_run_without_a_checkpoint_is_not_offered_for_resume() {
    let t = tmpdir("early");
    let cfg = write(&t, "a.toml", &config(3, 1));
    let dir = t.join("early");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("thermo.csv"), "step,time\n").unwrap();
    let o = fpmd(&["run", cfg.to_str().unwrap(), "--output", dir.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--force") && !err.contains("--resume"), "{err}");
    assert!(err.contains("no checkpoint"), "{err}");
    std::fs::remove_dir_all(&t).unwrap();
}

#[test]
fn a_short_run_takes_equilibration_from_the_command_line() {
    let t = tmpdir("equilibration");
    let cfg = long_2d(&t);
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
    let t = tmpdir("resume-folder");
    let cfg = long_2d(&t);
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
    let cfg = long_2d(&t);
    let o = fpmd(&["check", cfg.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(text.contains("MPI: this build has none"), "{text}");
    assert!(!text.contains("a split run takes"), "{text}");
    std::fs::remove_dir_all(&t).unwrap();
}

/// Without a terminal, a run logs plain lines on standard output: where it starts, a
/// line every tenth of the run, and where it ends.
#[test]
fn a_run_without_a_terminal_logs_its_progress_in_lines() {
    let t = tmpdir("log");
    let cfg = write(&t, "a.toml", &config(3, 1));
    let out = t.join("out");
    let o = fpmd(&[
        "run",
        cfg.to_str().unwrap(),
        "--output",
        out.to_str().unwrap(),
        "--threads",
        "1",
    ]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let lines: Vec<&str> = text.lines().collect();
    assert!(
        lines[0].starts_with("fpmd run: ") && lines[0].contains("particles in 3D, steps 0 to 40, 1 thread;"),
        "{text}"
    );
    let progress: Vec<&&str> = lines.iter().filter(|l| l.starts_with("step ")).collect();
    assert_eq!(progress.len(), 9, "{text}");
    assert!(progress[0].starts_with("step 4 of 40 (10%), "), "{text}");
    assert!(progress[8].starts_with("step 36 of 40 (90%), "), "{text}");
    assert!(lines.last().unwrap().starts_with("done: 40 steps of "), "{text}");
    std::fs::remove_dir_all(&t).unwrap();
}
