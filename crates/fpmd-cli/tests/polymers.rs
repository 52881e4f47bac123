//! Bonded chains through the command: generated chains and a file's bonds, resume and
//! threads to the bit, and the refusals of bad bonds.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn fpmd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fpmd"))
        .args(args)
        .output()
        .expect("fpmd runs")
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fpmd-polymer-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "fpmd failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The message of a run that must fail as bad input (exit code 2) or a failed run (1).
fn fails(o: &Output, code: i32) -> String {
    let msg = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(code), "{msg}");
    assert!(!msg.contains("panicked"), "{msg}");
    msg
}

fn read(p: PathBuf) -> Vec<u8> {
    std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// A solution of 12 chains of 8 beads (harmonic springs of rest length 0) in a 3D box
/// of 375 particles: the chains span several cells and cross the periodic faces.
const SOLUTION: &str = r#"
version = 1
[system]
dimension = 3
box = [5.0, 5.0, 5.0]
number_density = 3.0
kT = 1.0
seed = 7
[[types]]
name = "solvent"
mass = 1.0
inertia = 0.1
[[types]]
name = "bead"
mass = 1.0
inertia = 0.1
count = 96
[[pairs]]
types = ["solvent", "solvent"]
cutoff = 1.0
conservative = { kind = "dpd", a = 25.0 }
dissipation = { kind = "friction", gamma_par = 4.5, gamma_perp = 1.0 }
[[pairs]]
types = ["solvent", "bead"]
cutoff = 1.0
conservative = { kind = "dpd", a = 25.0 }
dissipation = { kind = "friction", gamma_par = 4.5, gamma_perp = 1.0 }
[[pairs]]
types = ["bead", "bead"]
cutoff = 1.0
conservative = { kind = "dpd", a = 25.0 }
dissipation = { kind = "friction", gamma_par = 4.5, gamma_perp = 1.0 }
[[bond_types]]
name = "spring"
style = "harmonic"
k = 4.0
[[chains]]
count = 12
length = 8
type = "bead"
[analysis.polymer]
every = 5
bins = 20
max_lag = 8
[integrator]
kind = "dpd-vv"
timestep = 0.02
[run]
steps = 200
equilibration = 50
thermo_every = 10
trajectory_every = 20
checkpoint_every = 30
"#;

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn assert_same_outputs(a: &Path, b: &Path, what: &str) {
    for f in [
        "thermo.csv",
        "trajectory.xyz",
        "checkpoint",
        "polymer.csv",
        "polymer_bonds.csv",
        "polymer_ree_acf.csv",
    ] {
        assert!(read(a.join(f)) == read(b.join(f)), "{f} differs {what}");
    }
}

/// The angle type of [`SOLUTION`]'s chains with angles.
const BEND: &str = "[[angle_types]]\nname = \"bend\"\nstyle = \"cosine\"\nk = 6.0\ntheta0 = 150.0\n";

#[test]
fn chains_resume_bit_identically_on_any_thread_count() {
    let with_angles = format!(
        "{}{BEND}",
        SOLUTION.replace(
            "type = \"bead\"\n[analysis",
            "type = \"bead\"\nangle_type = \"bend\"\n[analysis"
        )
    );
    assert!(with_angles.contains("angle_type"));
    for (integrator, base, what) in [
        ("dpd-vv", SOLUTION, "bonds"),
        ("pair-split", SOLUTION, "bonds"),
        ("dpd-vv", with_angles.as_str(), "angles"),
        ("pair-split", with_angles.as_str(), "angles"),
    ] {
        let d = tmpdir(&format!("resume-{integrator}-{what}"));
        let text = base.replace("kind = \"dpd-vv\"", &format!("kind = \"{integrator}\""));
        let cfg = write(&d, "config.toml", &text);
        let (straight, split) = (d.join("straight"), d.join("split"));
        let c = cfg.to_str().unwrap();
        ok(&fpmd(&[
            "run",
            c,
            "--output",
            straight.to_str().unwrap(),
            "--threads",
            "1",
        ]));
        ok(&fpmd(&[
            "run",
            c,
            "--output",
            split.to_str().unwrap(),
            "--steps",
            "100",
            "--threads",
            "2",
        ]));
        let ck = split.join("checkpoint");
        ok(&fpmd(&[
            "run",
            "--resume",
            ck.to_str().unwrap(),
            "--steps",
            "200",
            "--threads",
            "2",
        ]));
        assert_same_outputs(&straight, &split, &format!("after resume ({integrator}, {what})"));
        // The bonds act: the chains keep the size of their springs, not of free beads.
        let summary: serde_json::Value = serde_json::from_slice(&read(straight.join("summary.json"))).unwrap();
        let chains = &summary["analysis"]["polymer"]["chains"][0];
        assert_eq!(chains["length"], 8);
        assert_eq!(chains["chains"], 12);
        let b2 = chains["bond_length_squared"]["mean"].as_f64().unwrap();
        assert!((0.5..1.5).contains(&b2), "⟨b²⟩ = {b2}");
    }
}

/// Two chains of three beads, as a LAMMPS data file of atom style bond.
fn chains_data(extra_bond: &str, velocities: &str) -> String {
    format!(
        "two chains\n\n6 atoms\n1 atom types\n{} bonds\n1 bond types\n\n0 4 xlo xhi\n0 4 ylo yhi\n0 4 zlo zhi\n\n\
         Masses\n\n1 1.0\n\nAtoms # bond\n\n1 1 1 0.5 0.5 0.5\n2 1 1 1.0 0.5 0.5\n3 1 1 1.5 0.5 0.5\n\
         4 2 1 0.5 2.5 2.5\n5 2 1 0.5 3.0 2.5\n6 2 1 0.5 3.5 2.5\n{velocities}\nBonds\n\n1 1 1 2\n2 1 2 3\n\
         3 1 4 5\n4 1 5 6\n{extra_bond}",
        if extra_bond.is_empty() { 4 } else { 5 }
    )
}

const FROM_FILE: &str = r#"
version = 1
[system]
dimension = 3
kT = 1.0
seed = 3
[[types]]
name = "bead"
mass = 1.0
inertia = "frozen"
[[pairs]]
types = ["bead", "bead"]
cutoff = 1.0
conservative = { kind = "dpd", a = 25.0 }
dissipation = { kind = "friction", gamma_par = 4.5, gamma_perp = 0.0 }
[[bond_types]]
name = "backbone"
style = "fene"
k = 30.0
r_max = 1.5
[analysis.polymer]
every = 5
[integrator]
kind = "dpd-vv"
timestep = 0.01
[initial]
file = "chains.data"
[run]
steps = 100
equilibration = 0
thermo_every = 10
trajectory_every = 50
"#;

/// The angles of [`chains_data`]'s two chains, at their middle beads.
const ANGLES: &str = "\nAngle Coeffs # harmonic\n\n1 3.0 180.0\n\nAngles\n\n1 1 1 2 3\n2 1 4 5 6\n";

/// [`chains_data`] with [`ANGLES`] and `extra` angles.
fn chains_data_with_angles(extra: &str) -> String {
    chains_data("", "").replace(
        "1 bond types\n",
        &format!("1 bond types\n{} angles\n1 angle types\n", 2 + extra.lines().count()),
    ) + ANGLES
        + extra
}

#[test]
fn a_files_bonds_and_angles_act_and_a_resume_does_not_need_the_file() {
    let mut thermos = vec![];
    for (what, data, config) in [
        ("bonds", chains_data("", ""), FROM_FILE.to_string()),
        (
            "angles",
            chains_data_with_angles(""),
            format!("{FROM_FILE}[[angle_types]]\nname = \"stiff\"\nstyle = \"harmonic\"\nk = 6.0\ntheta0 = 180.0\n"),
        ),
    ] {
        let d = tmpdir(&format!("file-{what}"));
        write(&d, "chains.data", &data);
        let config = config.replace("trajectory_every = 50\n", "trajectory_every = 50\nfinal_data = true\n");
        let cfg = write(&d, "config.toml", &config);
        let (straight, out) = (d.join("straight"), d.join("run"));
        ok(&fpmd(&[
            "run",
            cfg.to_str().unwrap(),
            "--output",
            straight.to_str().unwrap(),
        ]));
        ok(&fpmd(&[
            "run",
            cfg.to_str().unwrap(),
            "--output",
            out.to_str().unwrap(),
            "--steps",
            "50",
        ]));
        // The checkpoint holds the topology (format 6): the file may go (or change)
        // before the resume.
        let ck = out.join("checkpoint");
        assert_eq!(read(ck.clone())[8..12], 6u32.to_le_bytes());
        std::fs::remove_file(d.join("chains.data")).unwrap();
        ok(&fpmd(&["run", "--resume", ck.to_str().unwrap(), "--steps", "100"]));
        for f in ["thermo.csv", "trajectory.xyz", "checkpoint"] {
            assert!(
                read(straight.join(f)) == read(out.join(f)),
                "{f} differs after resume ({what})"
            );
        }
        // The angles act.
        let thermo = read(straight.join("thermo.csv"));
        assert!(
            thermos.iter().all(|t| *t != thermo),
            "{what}: the same thermo as before"
        );
        thermos.push(thermo);
        // The final state keeps them, and a run starts from it.
        let last = std::fs::read_to_string(out.join("final.data")).unwrap();
        assert!(
            last.contains("\nBonds\n\n1 1 1 2\n2 1 2 3\n3 1 4 5\n4 1 5 6\n"),
            "{last}"
        );
        assert_eq!(
            last.contains("\nAngles\n\n1 1 1 2 3\n2 1 4 5 6\n"),
            what == "angles",
            "{last}"
        );
        write(&d, "chains.data", &last);
        ok(&fpmd(&[
            "run",
            cfg.to_str().unwrap(),
            "--output",
            d.join("again").to_str().unwrap(),
            "--steps",
            "10",
        ]));
        // The file's atom ids 1..6 are tags 0..5: the chains are 0-1-2 and 3-4-5.
        let summary: serde_json::Value = serde_json::from_slice(&read(out.join("summary.json"))).unwrap();
        let chains = &summary["analysis"]["polymer"]["chains"][0];
        assert_eq!(chains["length"], 3);
        assert_eq!(chains["chains"], 2);
    }
}

#[test]
fn bad_angles_are_refused_with_what_is_wrong() {
    let d = tmpdir("bad-angles");
    let stiff = "[[angle_types]]\nname = \"stiff\"\nstyle = \"harmonic\"\nk = 6.0\ntheta0 = 180.0\n";
    let cfg = write(&d, "config.toml", &format!("{FROM_FILE}{stiff}"));
    let out = d.join("run");
    let run = |cfg: &Path| {
        fails(
            &fpmd(&[
                "run",
                cfg.to_str().unwrap(),
                "--output",
                out.to_str().unwrap(),
                "--force",
            ]),
            2,
        )
    };
    // An angle to an atom the file does not hold.
    write(&d, "chains.data", &chains_data_with_angles("3 1 5 6 7\n"));
    let msg = run(&cfg);
    assert!(
        msg.contains("the angle names atom 7, which Atoms does not hold"),
        "{msg}"
    );
    // An angle given twice (the other way round).
    write(&d, "chains.data", &chains_data_with_angles("3 1 3 2 1\n"));
    let msg = run(&cfg);
    assert!(
        msg.contains("the angles of the [initial] file: the angle 2-1-0 (vertex 1) is given twice (angle 2)"),
        "{msg}"
    );
    // An angle type the configuration does not have.
    write(&d, "chains.data", &chains_data_with_angles("3 2 3 2 4\n"));
    let msg = run(&cfg);
    assert!(
        msg.contains("angle 3 has angle type \"2\", which is not one of [[angle_types]] [\"stiff\"]"),
        "{msg}"
    );
    // A negative stiffness.
    write(&d, "chains.data", &chains_data_with_angles(""));
    let soft = write(
        &d,
        "soft.toml",
        &format!("{FROM_FILE}{}", stiff.replace("k = 6.0", "k = -6.0")),
    );
    let msg = run(&soft);
    assert!(
        msg.contains("angle_types[0] (\"stiff\").k = -6: must be a finite number ≥ 0"),
        "{msg}"
    );
    // Angle types, but a file without angles.
    write(&d, "chains.data", &chains_data("", ""));
    let msg = run(&cfg);
    assert!(msg.contains("chains.data holds no angles"), "{msg}");
}

#[test]
fn bad_bonds_are_refused_with_what_is_wrong() {
    let d = tmpdir("bad");
    let cfg = write(&d, "config.toml", FROM_FILE);
    let out = d.join("run");
    let run = || {
        fpmd(&[
            "run",
            cfg.to_str().unwrap(),
            "--output",
            out.to_str().unwrap(),
            "--force",
        ])
    };
    // A bond to an atom the file does not hold.
    write(&d, "chains.data", &chains_data("5 1 6 7\n", ""));
    let msg = fails(&run(), 2);
    assert!(
        msg.contains("the bond names atom 7, which Atoms does not hold"),
        "{msg}"
    );
    // A bond given twice (in the other order).
    write(&d, "chains.data", &chains_data("5 1 2 1\n", ""));
    let msg = fails(&run(), 2);
    assert!(
        msg.contains("the bond between particles 1 and 0 is given twice"),
        "{msg}"
    );
    // A FENE bond past its largest extension at the start: the bonds are 0.5 long.
    write(&d, "chains.data", &chains_data("", ""));
    let short = write(&d, "short.toml", &FROM_FILE.replace("r_max = 1.5", "r_max = 0.4"));
    let msg = fails(
        &fpmd(&[
            "run",
            short.to_str().unwrap(),
            "--output",
            out.to_str().unwrap(),
            "--force",
        ]),
        2,
    );
    assert!(
        msg.contains("the bond between particles 0 and 1 is 0.5000 long at the start, past its largest extension 0.4"),
        "{msg}"
    );
    // A bond type the configuration does not have.
    let two = write(
        &d,
        "two.toml",
        &FROM_FILE.replace("name = \"backbone\"", "name = \"other\""),
    );
    std::fs::write(
        d.join("chains.data"),
        chains_data("", "")
            .replace("Bonds\n\n1 1 1 2", "Bonds\n\n1 2 1 2")
            .replace("1 bond types", "2 bond types"),
    )
    .unwrap();
    let msg = fails(
        &fpmd(&[
            "run",
            two.to_str().unwrap(),
            "--output",
            out.to_str().unwrap(),
            "--force",
        ]),
        2,
    );
    assert!(
        msg.contains("bond 1 has bond type \"2\", which is not one of [[bond_types]]"),
        "{msg}"
    );
    // Chains that need more beads than their type has.
    let cfg2 = write(&d, "few.toml", &SOLUTION.replace("count = 96", "count = 90"));
    let msg = fails(&fpmd(&["check", cfg2.to_str().unwrap()]), 2);
    assert!(
        msg.contains("chains[0] needs 96 beads of type \"bead\" (12 chains of 8), but the type has 90 particles"),
        "{msg}"
    );
    // Chains and a file together.
    let both = write(
        &d,
        "both.toml",
        &(FROM_FILE.to_string() + "[[chains]]\ncount = 1\nlength = 2\ntype = \"bead\"\n"),
    );
    write(&d, "chains.data", &chains_data("", ""));
    let msg = fails(
        &fpmd(&[
            "run",
            both.to_str().unwrap(),
            "--output",
            out.to_str().unwrap(),
            "--force",
        ]),
        2,
    );
    assert!(msg.contains("give one or the other"), "{msg}");
}

#[test]
fn a_fene_bond_stretched_during_a_run_is_named_with_its_step() {
    let d = tmpdir("stretch");
    // Beads 1 and 2 fly apart at 60 (relative): their bond passes R0 = 1.5 in two steps.
    let v = "\nVelocities\n\n1 -30 0 0\n2 30 0 0\n3 0 0 0\n4 0 0 0\n5 0 0 0\n6 0 0 0\n";
    write(&d, "chains.data", &chains_data("", v));
    let cfg = write(
        &d,
        "config.toml",
        &FROM_FILE.replace("[analysis.polymer]\nevery = 5\n", ""),
    );
    let out = d.join("run");
    let msg = fails(
        &fpmd(&["run", cfg.to_str().unwrap(), "--output", out.to_str().unwrap()]),
        1,
    );
    assert!(
        msg.contains("at step 2 the bond between particles 0 and 1 is")
            && msg.contains("past its largest extension 1.5"),
        "{msg}"
    );
    assert!(msg.contains("The last good checkpoint is"), "{msg}");
    assert!(out.join("checkpoint").exists(), "the first checkpoint is kept");
}
