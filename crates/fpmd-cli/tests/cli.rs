//! The `fpmd` command as a user runs it: outputs, resume, threads, bad input.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn fpmd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fpmd"))
        .args(args)
        .output()
        .expect("fpmd runs")
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fpmd-cli-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A small FPM system with spin and noise: 3D, 375 particles.
const SMALL: &str = r#"
version = 1
[system]
dimension = 3
box = [5.0, 5.0, 5.0]
number_density = 3.0
kT = 1.0
seed = 11
[[types]]
name = "fluid"
mass = 1.0
inertia = 0.1
[[pairs]]
types = ["fluid", "fluid"]
cutoff = 1.0
conservative = { kind = "dpd", a = 25.0 }
dissipation = { kind = "friction", gamma_par = 4.5, gamma_perp = 4.5 }
[integrator]
kind = "dpd-vv"
timestep = 0.01
lambda = 0.65
[run]
steps = 200
equilibration = 50
thermo_every = 10
trajectory_every = 20
checkpoint_every = 30
"#;

fn write_config(dir: &Path, text: &str) -> PathBuf {
    let p = dir.join("config.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn read(p: PathBuf) -> Vec<u8> {
    std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// `fpmd run CONFIG --output DIR [extra...]`, which must succeed.
fn run_to(cfg: &Path, dir: &Path, extra: &[&str]) {
    let mut args = vec!["run", cfg.to_str().unwrap(), "--output", dir.to_str().unwrap()];
    args.extend_from_slice(extra);
    ok(&fpmd(&args));
}

/// `fpmd run --resume DIR/checkpoint [extra...]`, which must succeed.
fn resume(dir: &Path, extra: &[&str]) {
    let ck = dir.join("checkpoint");
    let mut args = vec!["run", "--resume", ck.to_str().unwrap()];
    args.extend_from_slice(extra);
    ok(&fpmd(&args));
}

/// The outputs of two runs are byte for byte the same.
fn assert_same_outputs(a: &Path, b: &Path, what: &str) {
    for f in ["thermo.csv", "trajectory.xyz", "checkpoint"] {
        assert!(read(a.join(f)) == read(b.join(f)), "{f} differs {what}");
    }
}

fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "fpmd failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn a_run_writes_every_output() {
    let d = tmpdir("outputs");
    let cfg = write_config(&d, SMALL);
    let out = d.join("run");
    let o = fpmd(&["run", cfg.to_str().unwrap(), "--output", out.to_str().unwrap()]);
    ok(&o);
    let thermo = String::from_utf8(read(out.join("thermo.csv"))).unwrap();
    let header = thermo.lines().next().unwrap();
    for col in [
        "step",
        "time",
        "temperature",
        "spin_temperature",
        "pressure",
        "pressure_xy",
        "pressure_zz",
        "momentum_x",
        "momentum_z",
        "angular_momentum_x",
        "angular_momentum_z",
    ] {
        assert!(header.split(',').any(|c| c == col), "thermo.csv lacks {col}: {header}");
    }
    // Rows at steps 0, 10, ..., 200.
    assert_eq!(thermo.lines().count(), 1 + 21);
    let traj = String::from_utf8(read(out.join("trajectory.xyz"))).unwrap();
    let frames = traj.lines().filter(|l| l.starts_with("Lattice=")).count();
    assert_eq!(frames, 11);
    assert!(traj.contains("Properties=species:S:1:id:I:1:pos:R:3:velo:R:3:omega:R:3:image:I:3:type_name:S:1"));
    let summary: serde_json::Value = serde_json::from_slice(&read(out.join("summary.json"))).unwrap();
    let t = &summary["statistics"]["temperature"];
    assert_eq!(t["samples"], 15);
    assert!(t["stderr"].as_f64().unwrap() > 0.0);
    assert!(summary["performance"]["particle_steps_per_second"].as_f64().unwrap() > 0.0);
    // The checkpoint written at the end is timed apart, inside the loop's wall time.
    let perf = &summary["performance"];
    let checkpoint_s = perf["checkpoint_s"].as_f64().unwrap();
    assert!(checkpoint_s > 0.0 && checkpoint_s < perf["wall_time_s"].as_f64().unwrap());
    assert_eq!(summary["model"]["pairs"][0]["form"], "friction");
    assert!(out.join("checkpoint").exists());
}

#[test]
fn resume_continues_bit_identically_and_threads_do_not_matter() {
    let d = tmpdir("resume");
    let cfg = write_config(&d, SMALL);
    let straight = d.join("straight");
    run_to(&cfg, &straight, &["--threads", "1"]);
    // Stop at step 100 (not a checkpoint multiple: the last checkpoint is at 100 = end).
    let split = d.join("split");
    run_to(&cfg, &split, &["--steps", "100", "--threads", "2"]);
    resume(&split, &["--steps", "200", "--threads", "2"]);
    assert_same_outputs(&straight, &split, "after resume");
}

#[test]
fn resume_discards_rows_written_after_the_checkpoint() {
    let d = tmpdir("discard");
    let cfg = write_config(&d, SMALL);
    let straight = d.join("straight");
    run_to(&cfg, &straight, &[]);
    let split = d.join("split");
    run_to(&cfg, &split, &["--steps", "90"]);
    // Simulate a crash after the checkpoint at 90: half a row and a stray frame.
    use std::io::Write;
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(split.join("thermo.csv"))
        .unwrap();
    f.write_all(b"100,1.0,0.9").unwrap();
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(split.join("trajectory.xyz"))
        .unwrap();
    f.write_all(b"375\nLattice=\"5 0 0").unwrap();
    resume(&split, &["--steps", "200"]);
    assert_same_outputs(&straight, &split, "after resume");
}

#[test]
fn an_existing_run_is_never_overwritten_without_force() {
    let d = tmpdir("force");
    let cfg = write_config(
        &d,
        &SMALL
            .replace("steps = 200", "steps = 20")
            .replace("equilibration = 50", "equilibration = 0"),
    );
    let out = d.join("run");
    ok(&fpmd(&[
        "run",
        cfg.to_str().unwrap(),
        "--output",
        out.to_str().unwrap(),
    ]));
    let before = read(out.join("thermo.csv"));
    let o = fpmd(&[
        "run",
        cfg.to_str().unwrap(),
        "--output",
        out.to_str().unwrap(),
        "--seed",
        "3",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let msg = String::from_utf8_lossy(&o.stderr);
    assert!(msg.contains("already holds a run") && msg.contains("--force"), "{msg}");
    assert_eq!(before, read(out.join("thermo.csv")));
    ok(&fpmd(&[
        "run",
        cfg.to_str().unwrap(),
        "--output",
        out.to_str().unwrap(),
        "--seed",
        "3",
        "--force",
    ]));
    assert_ne!(before, read(out.join("thermo.csv")));
}

#[test]
fn bad_input_gives_one_clear_message_and_exit_code_2() {
    let d = tmpdir("bad");
    let cases = [
        (SMALL.replace("mass = 1.0", "mass = -1.0"), "mass"),
        (SMALL.replace("timestep = 0.01", "timestep = 0.01\nfoo = 1"), "foo"),
        (
            SMALL.replace("box = [5.0, 5.0, 5.0]", "box = [5.0, 1.5, 5.0]"),
            "half the periodic box",
        ),
    ];
    for (text, needle) in cases {
        let cfg = write_config(&d, &text);
        for sub in ["run", "check"] {
            let o = fpmd(
                &[sub, cfg.to_str().unwrap(), "--output", d.join("x").to_str().unwrap()]
                    [..if sub == "run" { 4 } else { 2 }],
            );
            let msg = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{sub}: {msg}");
            assert!(msg.contains(needle), "{sub}: {msg}");
            assert!(
                !msg.contains("panicked") && msg.trim().lines().count() == 1,
                "{sub}: {msg}"
            );
        }
    }
    let o = fpmd(&["run", d.join("missing.toml").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot read the configuration"));
    // A foreign file as checkpoint.
    let o = fpmd(&["run", "--resume", write_config(&d, SMALL).to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not an fpmd checkpoint"));
}

#[test]
fn a_run_that_blows_up_stops_with_advice_and_keeps_its_checkpoint() {
    let d = tmpdir("blowup");
    let cfg = write_config(&d, &SMALL.replace("timestep = 0.01", "timestep = 0.5"));
    let out = d.join("run");
    let o = fpmd(&["run", cfg.to_str().unwrap(), "--output", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let msg = String::from_utf8_lossy(&o.stderr);
    assert!(msg.contains("blew up at step") && msg.contains("smaller"), "{msg}");
    assert!(!msg.contains("panicked"), "{msg}");
    // The checkpoint of step 0 is still there and loads: resuming fails the same way,
    // not with a checkpoint error.
    let o = fpmd(&["run", "--resume", out.join("checkpoint").to_str().unwrap()]);
    let msg = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{msg}");
    assert!(msg.contains("blew up"), "{msg}");
}

#[test]
fn check_prints_the_resolved_model_and_refuses_inconsistent_noise() {
    let lucy = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/smoothed_lucy.toml");
    let o = fpmd(&["check", lucy.to_str().unwrap()]);
    ok(&o);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("T_perp < 0 for 0.000 < r < 0.938"), "{text}");
    assert!(text.contains("stability limits"), "{text}");
    let d = tmpdir("lucy");
    let body = std::fs::read_to_string(&lucy).unwrap().replace("kT = 0.0", "kT = 1.0");
    let cfg = write_config(&d, &body);
    let o = fpmd(&["check", cfg.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let msg = String::from_utf8_lossy(&o.stderr);
    assert!(
        msg.contains("0.625 times the cutoff") && msg.contains("kT = 0"),
        "{msg}"
    );
}

fn wait_for_rows(path: &Path, rows: usize) {
    for _ in 0..2000 {
        if let Ok(t) = std::fs::read_to_string(path) {
            if t.lines().count() > rows {
                return;
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    panic!("{} never reached {rows} rows", path.display());
}

/// A longer run of the small system, for interrupting.
fn long_config(dir: &Path) -> PathBuf {
    write_config(
        dir,
        &SMALL
            .replace("steps = 200", "steps = 3000")
            .replace("checkpoint_every = 30", "checkpoint_every = 50"),
    )
}

#[test]
fn sigterm_and_sigint_checkpoint_and_resume_bit_identically() {
    let d = tmpdir("signals");
    let cfg = long_config(&d);
    let straight = d.join("straight");
    run_to(&cfg, &straight, &[]);
    for (sig, code) in [("-TERM", 143), ("-INT", 130)] {
        let out = d.join(format!("sig{code}"));
        let child = Command::new(env!("CARGO_BIN_EXE_fpmd"))
            .args(["run", cfg.to_str().unwrap(), "--output", out.to_str().unwrap()])
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        wait_for_rows(&out.join("thermo.csv"), 20);
        let status = Command::new("kill")
            .args([sig, &child.id().to_string()])
            .status()
            .unwrap();
        assert!(status.success());
        let o = child.wait_with_output().unwrap();
        let msg = String::from_utf8_lossy(&o.stderr);
        if o.status.success() {
            // The run finished before the signal arrived: nothing to resume.
            continue;
        }
        assert_eq!(o.status.code(), Some(code), "{msg}");
        assert!(msg.contains("stopped by SIG") && msg.contains("--resume"), "{msg}");
        resume(&out, &[]);
        assert_same_outputs(&straight, &out, &format!("after {sig} and resume"));
    }
}

#[test]
fn sigkill_at_random_moments_loses_nothing() {
    let d = tmpdir("sigkill");
    let cfg = long_config(&d);
    let straight = d.join("straight");
    run_to(&cfg, &straight, &[]);
    let out = d.join("killed");
    let mut resumed = false;
    // Kill after a varying number of thermo rows; resume each time from what is left.
    for (k, rows) in [15usize, 60, 140].into_iter().enumerate() {
        let mut args = vec!["run".to_string()];
        if k == 0 {
            args.extend([
                cfg.to_str().unwrap().into(),
                "--output".into(),
                out.to_str().unwrap().into(),
            ]);
        } else {
            args.extend(["--resume".into(), out.join("checkpoint").to_str().unwrap().into()]);
        }
        let mut child = Command::new(env!("CARGO_BIN_EXE_fpmd")).args(&args).spawn().unwrap();
        wait_for_rows(&out.join("thermo.csv"), rows);
        child.kill().unwrap(); // SIGKILL
        let _ = child.wait();
        resumed = true;
    }
    assert!(resumed);
    resume(&out, &[]);
    assert_same_outputs(&straight, &out, "after kills and resumes");
}

#[test]
fn resume_refuses_a_configuration_that_changes_the_physics() {
    let d = tmpdir("compat");
    let cfg = write_config(&d, SMALL);
    let out = d.join("run");
    run_to(&cfg, &out, &["--steps", "60"]);
    let ck = out.join("checkpoint");
    let hot = d.join("hot.toml");
    std::fs::write(&hot, SMALL.replace("kT = 1.0", "kT = 2.0")).unwrap();
    let o = fpmd(&["run", hot.to_str().unwrap(), "--resume", ck.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let msg = String::from_utf8_lossy(&o.stderr);
    assert!(msg.contains("system.kT: 1.0 → 2.0"), "{msg}");
    // More steps and other output intervals are fine.
    let longer = d.join("longer.toml");
    std::fs::write(
        &longer,
        SMALL
            .replace("steps = 200", "steps = 240")
            .replace("thermo_every = 10", "thermo_every = 20"),
    )
    .unwrap();
    ok(&fpmd(&[
        "run",
        longer.to_str().unwrap(),
        "--resume",
        ck.to_str().unwrap(),
    ]));
    let summary: serde_json::Value = serde_json::from_slice(&read(out.join("summary.json"))).unwrap();
    assert_eq!(summary["steps"], 240);
}

/// The Couette example between walls: resumed on two threads it writes what one
/// straight run on one thread writes; a wall that does not fit is one message.
#[test]
fn walls_resume_bit_identically_and_refuse_with_one_message() {
    let d = tmpdir("walls");
    let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/couette_walls.toml");
    let text = std::fs::read_to_string(example)
        .unwrap()
        .replace("steps = 4000", "steps = 200")
        .replace("equilibration = 1000", "equilibration = 50");
    let cfg = write_config(&d, &text);
    let straight = d.join("straight");
    run_to(&cfg, &straight, &["--threads", "1"]);
    let split = d.join("split");
    run_to(&cfg, &split, &["--steps", "130", "--threads", "2"]);
    resume(&split, &["--steps", "200", "--threads", "2"]);
    for f in ["thermo.csv", "profile.csv", "checkpoint"] {
        assert!(
            read(straight.join(f)) == read(split.join(f)),
            "{f} differs after resume"
        );
    }
    let header = String::from_utf8(read(straight.join("thermo.csv"))).unwrap();
    assert!(header
        .lines()
        .next()
        .unwrap()
        .ends_with(",wall0_fx,wall0_fy,wall0_fz,wall1_fx,wall1_fy,wall1_fz,wall_inside"));
    let bad = text.replace(
        r#"boundary = ["periodic", "open", "periodic"]"#,
        r#"boundary = "periodic""#,
    );
    let cfg = write_config(&d, &bad);
    let out = d.join("x");
    for sub in ["run", "check"] {
        let args = [sub, cfg.to_str().unwrap(), "--output", out.to_str().unwrap()];
        let o = fpmd(&args[..if sub == "run" { 4 } else { 2 }]);
        let msg = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{sub}: {msg}");
        assert!(msg.contains("walls[0]") && msg.contains("periodic"), "{sub}: {msg}");
        assert!(
            !msg.contains("panicked") && msg.trim().lines().count() == 1,
            "{sub}: {msg}"
        );
    }
}
