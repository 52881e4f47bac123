//! `fpmd run` under MPI (`cargo test --features mpi`): a run split between 1, 2 or 4
//! ranks writes byte for byte the files of one process — thermo, trajectory,
//! checkpoint, the measurements — whatever the rank count and rank grid, and a
//! checkpoint resumes on any rank count. Ranks are oversubscribed on small machines.

#![cfg(feature = "mpi")]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn mpirun_program() -> String {
    std::env::var("FPMD_MPIRUN").unwrap_or_else(|_| "mpirun.mpich".into())
}

/// `fpmd ARGS` on `np` ranks (`np == 0`: one process, without mpirun), one thread each.
fn fpmd(np: usize, args: &[&str]) -> Output {
    fpmd_threads(np, 1, args)
}

/// `fpmd ARGS` on `np` ranks of `threads` threads each.
fn fpmd_threads(np: usize, threads: usize, args: &[&str]) -> Output {
    let bin = env!("CARGO_BIN_EXE_fpmd");
    let mut cmd = if np == 0 {
        Command::new(bin)
    } else {
        let mut c = Command::new(mpirun_program());
        c.args(["-np", &np.to_string(), bin]);
        c
    };
    cmd.args(args)
        .args(["--threads", &threads.to_string()])
        .output()
        .expect("mpirun runs")
}

fn ok(o: &Output, what: &str) {
    assert!(
        o.status.success(),
        "{what}: fpmd failed ({}): {}{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fpmd-mpi-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn read(p: PathBuf) -> Vec<u8> {
    std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// 3D FPM with spins, 1536 particles in an 8×8×8 box, with every measurement.
const FLUID: &str = r#"
version = 1
[system]
dimension = 3
box = [8.0, 8.0, 8.0]
number_density = 3.0
kT = 1.0
seed = 5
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
timestep = 0.02
lambda = 0.65
[analysis]
profile = { axis = "y", bins = 8, every = 5, stress = true }
rdf = { r_max = 2.5, bins = 50, every = 10 }
vacf = { max_lag = 10, every = 2 }
msd = { max_lag = 8, every = 5 }
green_kubo = { max_lag = 20 }
[run]
steps = 60
equilibration = 10
thermo_every = 5
trajectory_every = 20
checkpoint_every = 30
"#;

const OUTPUTS: &[&str] = &[
    "thermo.csv",
    "trajectory.xyz",
    "checkpoint",
    "profile.csv",
    "rdf.csv",
    "vacf.csv",
    "msd.csv",
    "green_kubo.csv",
];

fn assert_same_outputs(a: &Path, b: &Path, files: &[&str], what: &str) {
    for f in files {
        assert!(read(a.join(f)) == read(b.join(f)), "{f} differs: {what}");
    }
}

/// The configuration without its [analysis] table.
fn without_analysis(config: &str) -> String {
    let a = config.find("[analysis]").expect("an [analysis] table");
    let b = config.find("[run]").expect("a [run] table");
    format!("{}{}", &config[..a], &config[b..])
}

fn run(np: usize, cfg: &Path, out: &Path, extra: &[&str]) {
    let mut args = vec!["run", cfg.to_str().unwrap(), "--output", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    ok(&fpmd(np, &args), &format!("{} on {np} ranks", cfg.display()));
}

#[test]
fn split_runs_write_the_files_of_one_process() {
    let d = tmpdir("split");
    let cfg = d.join("fluid.toml");
    std::fs::write(&cfg, FLUID).unwrap();
    let one = d.join("one");
    run(0, &cfg, &one, &[]);
    for (np, grid) in [(1, None), (2, None), (4, None), (4, Some("1x2x2"))] {
        let out = d.join(format!("np{np}-{}", grid.unwrap_or("auto")));
        let extra: Vec<&str> = grid.map(|g| vec!["--rank-grid", g]).unwrap_or_default();
        run(np, &cfg, &out, &extra);
        assert_same_outputs(&one, &out, OUTPUTS, &format!("{np} ranks, grid {grid:?}"));
        let summary: serde_json::Value = serde_json::from_slice(&read(out.join("summary.json"))).unwrap();
        assert_eq!(summary["ranks"], np, "summary.json names the rank count");
        assert_eq!(summary["particles"], 1536);
    }
    // Threads inside the ranks (MPI × rayon).
    let out = d.join("np2-threads2");
    let args = ["run", cfg.to_str().unwrap(), "--output", out.to_str().unwrap()];
    ok(&fpmd_threads(2, 2, &args), "2 ranks of 2 threads");
    assert_same_outputs(&one, &out, OUTPUTS, "2 ranks of 2 threads");
}

#[test]
fn a_checkpoint_resumes_on_any_rank_count() {
    let d = tmpdir("resume");
    let cfg = d.join("fluid.toml");
    std::fs::write(&cfg, FLUID).unwrap();
    let whole = d.join("whole");
    run(0, &cfg, &whole, &[]);
    // Stop at step 30 on 4 ranks, go on to 60 on 2 ranks, and on one process.
    for (first, then) in [(4, 2), (2, 0), (0, 4)] {
        let part = d.join(format!("from{first}to{then}"));
        run(first, &cfg, &part, &["--steps", "30"]);
        let ck = part.join("checkpoint");
        ok(
            &fpmd(then, &["run", "--resume", ck.to_str().unwrap(), "--steps", "60"]),
            "resume",
        );
        assert_same_outputs(
            &whole,
            &part,
            OUTPUTS,
            &format!("stopped on {first} ranks, resumed on {then}"),
        );
    }
}

/// Pair-split under a strong periodic Poiseuille flow: particles cross the rank
/// boundaries all the time (migration), and the result is still that of one
/// process. Without the driving force the total momentum stays zero to round-off.
#[test]
fn migration_under_strong_flow_and_momentum_conservation() {
    let d = tmpdir("flow");
    let base = without_analysis(FLUID).replace(
        "kind = \"dpd-vv\"\ntimestep = 0.02\nlambda = 0.65",
        "kind = \"pair-split\"\ntimestep = 0.03",
    );
    let base = base.replace(
        "[run]",
        "[analysis]\nprofile = { axis = \"y\", bins = 8, every = 5 }\n[run]",
    );
    let flow = base.replace("[analysis]", "[flow]\npoiseuille_force = 2.0\n[analysis]");
    let cfg = d.join("flow.toml");
    std::fs::write(&cfg, &flow).unwrap();
    let one = d.join("one");
    run(0, &cfg, &one, &[]);
    let two = d.join("two");
    run(2, &cfg, &two, &["--rank-grid", "1x2x1"]);
    let files = ["thermo.csv", "trajectory.xyz", "checkpoint", "profile.csv"];
    assert_same_outputs(&one, &two, &files, "Poiseuille flow on 2 ranks");
    let four = d.join("four");
    run(4, &cfg, &four, &[]);
    assert_same_outputs(&one, &four, &files, "Poiseuille flow on 4 ranks");
    // The velocity profile of the flow was measured and written.
    let profile = String::from_utf8(read(one.join("profile.csv"))).unwrap();
    assert!(profile.lines().count() > 8, "{profile}");

    let cfg = d.join("still.toml");
    std::fs::write(&cfg, &base).unwrap();
    let still = d.join("still");
    run(4, &cfg, &still, &[]);
    let thermo = String::from_utf8(read(still.join("thermo.csv"))).unwrap();
    let cols: Vec<&str> = thermo.lines().next().unwrap().split(',').collect();
    let pick: Vec<usize> = (0..cols.len()).filter(|&k| cols[k].starts_with("momentum_")).collect();
    assert_eq!(pick.len(), 3, "{cols:?}");
    for line in thermo.lines().skip(1) {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        for &k in &pick {
            assert!(v[k].abs() < 1e-9, "momentum {} = {} on 4 ranks", cols[k], v[k]);
        }
    }
}

/// Lees–Edwards shear with a stress profile: the same files on 2 and 4 ranks, split
/// along the gradient (y) too.
#[test]
fn a_sheared_run_is_the_same_on_any_rank_count() {
    let d = tmpdir("shear");
    let sheared = without_analysis(FLUID).replace(
        "[run]",
        "[flow]\nshear_rate = 0.3\n[analysis]\nprofile = { axis = \"y\", bins = 8, every = 5, stress = true }\n[run]",
    );
    let cfg = d.join("shear.toml");
    std::fs::write(&cfg, &sheared).unwrap();
    let one = d.join("one");
    run(0, &cfg, &one, &[]);
    let files = ["thermo.csv", "trajectory.xyz", "checkpoint", "profile.csv"];
    for (np, grid) in [(2, "1x2x1"), (4, "2x2x1")] {
        let out = d.join(format!("np{np}"));
        run(np, &cfg, &out, &["--rank-grid", grid]);
        assert_same_outputs(&one, &out, &files, &format!("sheared on {np} ranks ({grid})"));
    }
}

#[test]
fn bad_rank_grids_are_refused_clearly() {
    let d = tmpdir("refuse");
    let cfg = d.join("fluid.toml");
    std::fs::write(&cfg, FLUID).unwrap();
    let out = d.join("g");
    let args = ["run", cfg.to_str().unwrap(), "--output", out.to_str().unwrap()];
    let o = fpmd(2, &[&args[..], &["--rank-grid", "3x1x1"]].concat());
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--rank-grid 3x1x1 has 3 ranks, but the run has 2"),
        "{err}"
    );
    assert_eq!(err.matches("error:").count(), 1, "one message, from rank 0: {err}");
    // Two ranks along z of a 2D box, which has no z.
    let two_d = FLUID
        .replace("dimension = 3", "dimension = 2")
        .replace("box = [8.0, 8.0, 8.0]", "box = [8.0, 8.0]");
    let cfg2 = d.join("flat.toml");
    std::fs::write(&cfg2, without_analysis(&two_d)).unwrap();
    let args = ["run", cfg2.to_str().unwrap(), "--output", out.to_str().unwrap()];
    let o = fpmd(2, &[&args[..], &["--rank-grid", "1x1x2"]].concat());
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("puts 2 ranks along z"), "{err}");
    assert_eq!(err.matches("error:").count(), 1, "one message, from rank 0: {err}");
    assert_eq!(o.status.code(), Some(2), "bad input: {err}");
    // The grid in the configuration: used, and checked the same way.
    let cfg3 = d.join("grid.toml");
    std::fs::write(&cfg3, FLUID.replace("[run]\n", "[run]\nrank_grid = [1, 1, 4]\n")).unwrap();
    let o = fpmd(2, &["run", cfg3.to_str().unwrap(), "--output", out.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("run.rank_grid 1x1x4 has 4 ranks, but the run has 2"),
        "{err}"
    );
    assert_eq!(o.status.code(), Some(2), "bad input: {err}");
}

/// `fpmd check` says how far the box splits between ranks: a 5³ box makes 4 cells per
/// axis (an even number), 2 ranks along each.
#[test]
fn check_gives_the_rank_grid_a_box_allows() {
    let d = tmpdir("check");
    let cfg = d.join("c.toml");
    std::fs::write(&cfg, FLUID.replace("box = [8.0, 8.0, 8.0]", "box = [5.0, 5.0, 5.0]")).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_fpmd"))
        .args(["check", cfg.to_str().unwrap()])
        .output()
        .unwrap();
    ok(&o, "check");
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("make a 4 × 4 × 4 grid, so a split run takes at most 8 ranks (2 along x, 2 along y, 2 along z)")
            && text.contains("best run as one process"),
        "{text}"
    );
}

/// Groot–Warren DPD from the LAMMPS fixture of tests/files.rs, box and count from the
/// file, with a GSD trajectory and final.data.
fn from_file(file: &Path) -> String {
    format!(
        r#"
version = 1
[system]
dimension = 3
kT = 1.0
seed = 1
[[types]]
name = "fluid"
mass = 1.0
inertia = "frozen"
[[pairs]]
types = ["fluid", "fluid"]
cutoff = 1.0
conservative = {{ kind = "dpd", a = 25.0 }}
dissipation = {{ kind = "friction", gamma_par = 4.5, gamma_perp = 0.0, s_par = 2.0 }}
[integrator]
kind = "dpd-vv"
timestep = 0.04
[run]
steps = 40
thermo_every = 10
trajectory_every = 20
trajectory_format = "gsd"
final_data = true
[initial]
file = {:?}
"#,
        file.to_str().unwrap()
    )
}

#[test]
fn a_state_read_by_rank_0_runs_as_in_one_process() {
    let d = tmpdir("from-file");
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/gw_lammps.data");
    let cfg = d.join("gw.toml");
    std::fs::write(&cfg, from_file(&data)).unwrap();
    let one = d.join("one");
    run(0, &cfg, &one, &[]);
    let two = d.join("two");
    run(2, &cfg, &two, &[]);
    assert_same_outputs(
        &one,
        &two,
        &["thermo.csv", "trajectory.gsd", "final.data", "checkpoint"],
        "2 ranks",
    );
    // A bad file stops every rank with the message, instead of leaving them waiting.
    let bad = d.join("bad.data");
    let text = std::fs::read_to_string(&data).unwrap().replace("\n1 1\n", "\n1 2.0\n");
    std::fs::write(&bad, text).unwrap();
    let cfg = d.join("bad.toml");
    std::fs::write(&cfg, from_file(&bad)).unwrap();
    let out = d.join("bad-out");
    let o = fpmd(2, &["run", cfg.to_str().unwrap(), "--output", out.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("Masses gives type 1 (\"fluid\") mass 2"),
        "{err}"
    );
}

/// FPM with spin in a channel between a plane wall at rest and one moving along x,
/// open along y, with a body force along x: walls make the same files on any rank
/// count, split across the walls (y) and along them, under both integrators, and a
/// run stopped on 2 ranks resumes on 4 as if it had not stopped.
const CHANNEL: &str = r#"
version = 1
[system]
dimension = 3
box = [8.0, 10.0, 6.0]
boundary = ["periodic", "open", "periodic"]
number_density = 3.0
kT = 1.0
seed = 17
[[types]]
name = "fluid"
mass = 1.0
inertia = 0.1
[[types]]
name = "wall"
mass = 1.0
inertia = 0.1
count = 0
[[pairs]]
types = ["fluid", "fluid"]
cutoff = 1.0
conservative = { kind = "dpd", a = 25.0 }
dissipation = { kind = "friction", gamma_par = 4.5, gamma_perp = 4.5 }
[[pairs]]
types = ["fluid", "wall"]
cutoff = 1.0
conservative = { kind = "dpd", a = 25.0 }
dissipation = { kind = "friction", gamma_par = 4.5, gamma_perp = 4.5 }
[[pairs]]
types = ["wall", "wall"]
cutoff = 1.0
conservative = { kind = "none" }
dissipation = { kind = "none" }
[[walls]]
axis = "y"
side = "lower"
type = "wall"
[[walls]]
axis = "y"
side = "upper"
type = "wall"
velocity = [2.0, 0.0, 0.0]
[flow]
body_force = [{ force = [0.3, 0.0, 0.0], types = ["fluid"] }]
[integrator]
kind = "dpd-vv"
timestep = 0.02
[analysis]
profile = { axis = "y", bins = 10, every = 5, stress = true }
[run]
steps = 60
equilibration = 10
thermo_every = 5
trajectory_every = 20
checkpoint_every = 30
"#;

#[test]
fn walls_give_the_files_of_one_process_on_any_rank_count() {
    let d = tmpdir("walls");
    let files = ["thermo.csv", "trajectory.xyz", "checkpoint", "profile.csv"];
    let split = CHANNEL.replace(
        "kind = \"dpd-vv\"\ntimestep = 0.02",
        "kind = \"pair-split\"\ntimestep = 0.03",
    );
    for (name, text) in [("vv", CHANNEL.to_string()), ("split", split)] {
        let cfg = d.join(format!("{name}.toml"));
        std::fs::write(&cfg, &text).unwrap();
        let one = d.join(format!("{name}-one"));
        run(0, &cfg, &one, &[]);
        let thermo = String::from_utf8(read(one.join("thermo.csv"))).unwrap();
        assert!(
            thermo.lines().next().unwrap().contains("wall1_fx"),
            "the walls' forces are in thermo.csv"
        );
        // Every split under dpd-vv; under pair-split (whose sweep exchanges the most),
        // the one across and along the walls at once.
        let grids: &[(usize, &str)] = if name == "vv" {
            &[(2, "1x2x1"), (2, "2x1x1"), (4, "2x2x1")]
        } else {
            &[(4, "2x2x1")]
        };
        for &(np, grid) in grids {
            let out = d.join(format!("{name}-np{np}-{grid}"));
            run(np, &cfg, &out, &["--rank-grid", grid]);
            assert_same_outputs(&one, &out, &files, &format!("{name}: walls on {np} ranks ({grid})"));
        }
        let part = d.join(format!("{name}-resumed"));
        run(2, &cfg, &part, &["--steps", "30", "--rank-grid", "1x2x1"]);
        let ck = part.join("checkpoint");
        ok(
            &fpmd(4, &["run", "--resume", ck.to_str().unwrap(), "--steps", "60"]),
            "resume with walls on 4 ranks",
        );
        assert_same_outputs(
            &one,
            &part,
            &files,
            &format!("{name}: stopped on 2 ranks, resumed on 4"),
        );
    }
}
