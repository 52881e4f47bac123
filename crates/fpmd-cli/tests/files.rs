//! Starting from files and writing them: LAMMPS data files (against LAMMPS's own
//! numbers), GSD trajectories and their resume, extended XYZ frames, the final
//! state as a data file, and the message of every bad input.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn fpmd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fpmd"))
        .args(args)
        .output()
        .expect("fpmd runs")
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fpmd-files-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// Groot–Warren DPD as the LAMMPS fixture states it (make_lammps_fixture.py), the
/// box and count left to the file named by `initial`.
fn gw(initial: &str, run: &str) -> String {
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
thermo_every = 10
{run}
[initial]
{initial}
"#
    )
}

fn run_ok(dir: &Path, config: &str, extra: &[&str]) -> PathBuf {
    let cfg = dir.join("config.in.toml");
    std::fs::write(&cfg, config).unwrap();
    let out = dir.join("out");
    let mut args = vec![
        "run",
        cfg.to_str().unwrap(),
        "--output",
        out.to_str().unwrap(),
        "--force",
    ];
    args.extend_from_slice(extra);
    let o = fpmd(&args);
    assert!(
        o.status.success(),
        "fpmd failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    out
}

/// Run `config` (in `dir`), which must fail as bad input with a message holding
/// every one of `wanted`.
fn run_fails(dir: &Path, config: &str, wanted: &[&str]) {
    let cfg = dir.join("bad.toml");
    std::fs::write(&cfg, config).unwrap();
    let out = dir.join("bad-out");
    let o = fpmd(&[
        "run",
        cfg.to_str().unwrap(),
        "--output",
        out.to_str().unwrap(),
        "--force",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "not refused as bad input: {err}");
    assert!(!err.contains("panicked"), "{err}");
    for w in wanted {
        assert!(err.contains(w), "the message lacks «{w}»: {err}");
    }
}

/// The first thermo row's columns by name.
fn first_row(out: &Path) -> std::collections::HashMap<String, f64> {
    let text = String::from_utf8(read(&out.join("thermo.csv"))).unwrap();
    let mut lines = text.lines();
    let cols: Vec<&str> = lines.next().unwrap().split(',').collect();
    let vals: Vec<f64> = lines.next().unwrap().split(',').map(|x| x.parse().unwrap()).collect();
    cols.iter().map(|c| c.to_string()).zip(vals).collect()
}

fn json_number(text: &str, key: &str) -> f64 {
    let at = text.find(&format!("\"{key}\"")).unwrap() + key.len() + 3;
    let rest = text[at..].trim_start_matches([':', ' ']);
    let end = rest.find([',', '\n', '}']).unwrap();
    rest[..end].trim().parse().unwrap()
}

#[test]
fn a_lammps_data_file_gives_lammps_step_0_energy_and_pressure() {
    let d = tmpdir("lammps");
    let data = fixture("gw_lammps.data");
    let initial = format!("file = {:?}", data.to_str().unwrap());
    let out = run_ok(&d, &gw(&initial, "steps = 0"), &[]);
    let row = first_row(&out);
    let reference = String::from_utf8(read(&fixture("gw_lammps.json"))).unwrap();
    let pe = json_number(&reference, "pe_per_atom");
    let press = json_number(&reference, "pressure");
    // LAMMPS's pe is per atom (lj units), as fpmd's potential_energy; its press at
    // gamma = 0 is the kinetic plus conservative parts.
    let fpmd_pe = row["potential_energy"];
    let fpmd_p = row["pressure_kinetic"] + row["pressure_conservative"];
    eprintln!("step 0: pe fpmd {fpmd_pe:.17} LAMMPS {pe:.17}; pressure fpmd {fpmd_p:.17} LAMMPS {press:.17}");
    assert!(((fpmd_pe - pe) / pe).abs() < 1e-9, "pe {fpmd_pe} vs LAMMPS {pe}");
    assert!(
        ((fpmd_p - press) / press).abs() < 1e-9,
        "pressure {fpmd_p} vs LAMMPS {press}"
    );
    // The box and the count came from the file.
    let config = String::from_utf8(read(&out.join("config.toml"))).unwrap();
    assert!(
        config.contains("box = [5.0, 5.0, 5.0]") && config.contains("particles = 375"),
        "{config}"
    );
}

#[test]
fn a_gsd_trajectory_resumes_byte_identically() {
    let d = tmpdir("gsd-resume");
    let data = fixture("gw_lammps.data");
    let initial = format!("file = {:?}", data.to_str().unwrap());
    let run = "steps = 200\ntrajectory_every = 20\ncheckpoint_every = 30\ntrajectory_format = \"gsd\"";
    let config = gw(&initial, run);
    let straight = d.join("straight");
    std::fs::create_dir_all(&straight).unwrap();
    let straight_out = run_ok(&straight, &config, &[]);
    let split = d.join("split");
    std::fs::create_dir_all(&split).unwrap();
    let split_out = run_ok(&split, &config, &["--steps", "90"]);
    // A crash after the checkpoint at 90: a stray frame's bytes.
    use std::io::Write;
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(split_out.join("trajectory.gsd"))
        .unwrap();
    f.write_all(&[7u8; 5000]).unwrap();
    drop(f);
    let ck = split_out.join("checkpoint");
    let o = fpmd(&["run", "--resume", ck.to_str().unwrap(), "--steps", "200"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["thermo.csv", "trajectory.gsd", "checkpoint"] {
        assert!(
            read(&straight_out.join(f)) == read(&split_out.join(f)),
            "{f} differs after resume"
        );
    }
    assert!(!straight_out.join("trajectory.xyz").exists());
    // The trajectory's last frame starts a run of its own, in the same state.
    let last = straight_out.join("trajectory.gsd");
    let out = run_ok(
        &d,
        &gw(&format!("file = {:?}", last.to_str().unwrap()), "steps = 0"),
        &[],
    );
    let a = first_row(&out);
    let b = String::from_utf8(read(&straight_out.join("thermo.csv"))).unwrap();
    let row200: Vec<f64> = b
        .lines()
        .last()
        .unwrap()
        .split(',')
        .map(|x| x.parse().unwrap())
        .collect();
    // float32 positions: the energy agrees to about 1e-6.
    let pe200 = row200[row200.len() - 2];
    assert!(
        ((a["potential_energy"] - pe200) / pe200).abs() < 1e-5,
        "{} vs {pe200}",
        a["potential_energy"]
    );
}

#[test]
fn a_frame_of_an_xyz_trajectory_continues_the_run_and_the_final_state_reads_back() {
    let d = tmpdir("xyz");
    let data = fixture("gw_lammps.data");
    let initial = format!("file = {:?}", data.to_str().unwrap());
    let out = run_ok(
        &d,
        &gw(&initial, "steps = 40\ntrajectory_every = 20\nfinal_data = true"),
        &[],
    );
    let traj = out.join("trajectory.xyz");
    let rows = String::from_utf8(read(&out.join("thermo.csv"))).unwrap();
    let last: Vec<f64> = rows
        .lines()
        .last()
        .unwrap()
        .split(',')
        .map(|x| x.parse().unwrap())
        .collect();
    let pe40 = last[last.len() - 2];
    // Frame 2 (step 40) of the trajectory: positions in shortest round-trip form, so
    // the energy is the run's to round-off.
    let from_xyz = d.join("from-xyz");
    std::fs::create_dir_all(&from_xyz).unwrap();
    let o = run_ok(
        &from_xyz,
        &gw(&format!("file = {:?}\nframe = 2", traj.to_str().unwrap()), "steps = 0"),
        &[],
    );
    let pe = first_row(&o)["potential_energy"];
    assert!(((pe - pe40) / pe40).abs() < 1e-12, "{pe} vs {pe40}");
    // final.data holds the same state.
    let fin = out.join("final.data");
    let from_data = d.join("from-data");
    std::fs::create_dir_all(&from_data).unwrap();
    let o = run_ok(
        &from_data,
        &gw(&format!("file = {:?}", fin.to_str().unwrap()), "steps = 0"),
        &[],
    );
    let r = first_row(&o);
    assert!(((r["potential_energy"] - pe40) / pe40).abs() < 1e-12);
    let t40 = last[2];
    assert!(
        ((r["temperature"] - t40) / t40).abs() < 1e-12,
        "{} vs {t40}",
        r["temperature"]
    );
    let text = String::from_utf8(read(&fin)).unwrap();
    assert!(
        text.contains("Atoms # atomic") && text.contains("1 1 # fluid"),
        "{}",
        &text[..300]
    );
}

/// A 2D FPM fluid with spin, for the 2D files.
fn two_d(initial: &str) -> String {
    format!(
        r#"
version = 1
[system]
dimension = 2
kT = 1.0
seed = 3
[[types]]
name = "fluid"
mass = 1.0
inertia = 0.1
[[pairs]]
types = ["fluid", "fluid"]
cutoff = 1.0
conservative = {{ kind = "dpd", a = 25.0 }}
dissipation = {{ kind = "friction", gamma_par = 4.5, gamma_perp = 4.5 }}
[integrator]
kind = "dpd-vv"
timestep = 0.01
[run]
steps = 0
[initial]
{initial}
"#
    )
}

#[test]
fn a_2d_sphere_data_file_keeps_its_spins() {
    let d = tmpdir("sphere2d");
    let data = d.join("s.data");
    // diameter sqrt(10 I / m) = 1 makes LAMMPS's 0.4 m r² the inertia 0.1; mass =
    // density × 4π r³/3 (in 2D too, as LAMMPS reads it).
    let rho = 1.0 / (4.0 / 3.0 * std::f64::consts::PI * 0.125);
    std::fs::write(
        &data,
        format!(
            "2D\n\n3 atoms\n1 atom types\n0 4 xlo xhi\n0 4 ylo yhi\n-0.5 0.5 zlo zhi\n\nMasses\n\n1 1 # fluid\n\n\
             Atoms # sphere\n\n1 1 1 {rho} 0.5 0.5 0\n2 1 1 {rho} 1.2 0.5 0\n3 1 1 {rho} 4.5 3.0 0\n\n\
             Velocities\n\n1 0.1 0 0 0 0 2.5\n2 0 0 0 0 0 0\n3 -0.1 0 0 0 0 -1\n"
        ),
    )
    .unwrap();
    let mut config = two_d(&format!("file = {:?}", data.to_str().unwrap()));
    config = config.replace(
        "[run]\nsteps = 0",
        "[run]\nsteps = 0\ntrajectory_every = 1\nfinal_data = true",
    );
    let out = run_ok(&d, &config, &[]);
    let traj = String::from_utf8(read(&out.join("trajectory.xyz"))).unwrap();
    // Particle 3 at x = 4.5 is wrapped to 0.5, one image along x.
    assert!(traj.contains("H 2 0.5 3 0 -0.1 0 0 -1 1 0 0 fluid\n"), "{traj}");
    assert!(traj.contains("H 0 0.5 0.5 0 0.1 0 0 2.5 0 0 0 fluid\n"), "{traj}");
    let fin = String::from_utf8(read(&out.join("final.data"))).unwrap();
    assert!(
        fin.contains("Atoms # sphere") && fin.contains("-0.5 0.5 zlo zhi"),
        "{fin}"
    );
    assert!(fin.contains("1 0.1 0 0 0 0 2.5\n"), "{fin}");
    // The same file into a 3D run.
    let three = gw(&format!("file = {:?}", data.to_str().unwrap()), "steps = 0");
    run_fails(&d, &three, &["s.data: a 2D state", "cannot start a 3D run"]);
}

#[test]
fn bad_states_are_refused_with_their_file_line_and_particle() {
    let d = tmpdir("bad");
    let write = |name: &str, text: &str| {
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        format!("file = {:?}", p.to_str().unwrap())
    };
    let head = "t\n\n2 atoms\n1 atom types\n0 4 xlo xhi\n0 4 ylo yhi\n0 4 zlo zhi\n";
    let atoms = "\nAtoms # atomic\n\n1 1 0.5 0.5 0.5\n2 1 1.5 0.5 0.5\n";
    let steps = "steps = 0";
    // A mass that is not the configuration's.
    let f = write("mass.data", &format!("{head}\nMasses\n\n1 2.0 # fluid\n{atoms}"));
    run_fails(
        &d,
        &gw(&f, steps),
        &["mass.data: Masses gives type 1", "mass 2", "has mass 1"],
    );
    // An unknown type name.
    let f = write("name.data", &format!("{head}\nMasses\n\n1 1.0 # water\n{atoms}"));
    run_fails(
        &d,
        &gw(&f, steps),
        &["name.data: its type \"water\" is not one of", "initial.type_names"],
    );
    // A tilted box.
    let f = write("tilt.data", &format!("{head}0.5 0 0 xy xz yz\n{atoms}"));
    run_fails(&d, &gw(&f, steps), &["tilt.data, line 8: the box is tilted (xy = 0.5)"]);
    // Truncated.
    let f = write("cut.data", &format!("{head}\nAtoms # atomic\n\n1 1 0.5 0.5 0.5\n"));
    run_fails(
        &d,
        &gw(&f, steps),
        &["cut.data: the Atoms section holds 1 entries, not the 2", "truncated"],
    );
    // A number that is not finite.
    let f = write(
        "nan.data",
        &format!("{head}\nAtoms # atomic\n\n1 1 0.5 0.5 0.5\n2 1 nan 0.5 0.5\n"),
    );
    run_fails(
        &d,
        &gw(&f, steps),
        &["nan.data, line 12: the x is nan, not a finite number"],
    );
    // A count that disagrees with the configuration's.
    let f = write("count.data", &format!("{head}{atoms}"));
    let counted = gw(&f, steps).replace("seed = 1", "seed = 1\nparticles = 3");
    run_fails(&d, &counted, &["count.data holds 2 particles, the configuration 3"]);
    // A box that disagrees with the configuration's.
    let boxed = gw(&f, steps).replace("seed = 1", "seed = 1\nbox = [4.0, 4.0, 5.0]");
    run_fails(
        &d,
        &boxed,
        &[
            "the box of",
            "count.data is [4.0, 4.0, 4.0], system.box is [4.0, 4.0, 5.0]",
        ],
    );
    // Outside the box along an open axis.
    let open = gw(&f, steps).replace(
        "seed = 1",
        "seed = 1\nboundary = [\"periodic\", \"periodic\", \"open\"]",
    );
    let f2 = write(
        "out.data",
        &format!("{head}\nAtoms # atomic\n\n1 1 0.5 0.5 0.5\n2 1 1.5 0.5 4.5\n"),
    );
    let open2 = open.replace(&f, &f2);
    run_fails(
        &d,
        &open2,
        &["out.data, line 12 (atom 2): z = 4.5 lies outside the box (0 to 4) along the open axis z"],
    );
    // A 3D file into a 2D run.
    let f3 = write(
        "three.data",
        &format!("{head}\nAtoms # atomic\n\n1 1 0.5 0.5 0.5\n2 1 1.5 0.5 0\n"),
    );
    run_fails(
        &d,
        &two_d(&f3),
        &[
            "three.data, line 11 (atom 1): z = 0.5",
            "a 3D state cannot start a 2D run",
        ],
    );
    // An unknown format, and keys that do not fit.
    run_fails(
        &d,
        &gw("file = \"state.txt\"", steps),
        &["initial.file = \"state.txt\": its extension does not say its format"],
    );
    run_fails(
        &d,
        &gw(&format!("{f}\nframe = 2"), steps),
        &["initial.frame applies to GSD and XYZ files only"],
    );
    run_fails(
        &d,
        &gw("kind = \"crystal\"", steps),
        &["initial.kind = \"crystal\": allowed are \"random\" (default), \"lattice\" and \"file\""],
    );
    run_fails(
        &d,
        &gw("file = \"missing.gsd\"", steps),
        &["cannot read", "missing.gsd"],
    );
    // A GSD frame that does not exist.
    let gsd_dir = d.join("g");
    std::fs::create_dir_all(&gsd_dir).unwrap();
    let data = fixture("gw_lammps.data");
    let g = run_ok(
        &gsd_dir,
        &gw(
            &format!("file = {:?}", data.to_str().unwrap()),
            "steps = 0\ntrajectory_every = 1\ntrajectory_format = \"gsd\"",
        ),
        &[],
    );
    let gsd = g.join("trajectory.gsd");
    run_fails(
        &d,
        &gw(&format!("file = {:?}\nframe = 5", gsd.to_str().unwrap()), steps),
        &["trajectory.gsd: frame 5 does not exist; the file holds 1 frames"],
    );
    // A truncated GSD file.
    let bytes = read(&gsd);
    let cut = d.join("cut.gsd");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    run_fails(
        &d,
        &gw(&format!("file = {:?}", cut.to_str().unwrap()), steps),
        &["cut.gsd: truncated"],
    );
    run_fails(
        &d,
        &gw("", "steps = 0\ntrajectory_format = \"dcd\"")
            .replace("seed = 1", "seed = 1\nbox = [5.0, 5.0, 5.0]\nparticles = 375"),
        &["run.trajectory_format = \"dcd\": allowed are \"xyz\""],
    );
}

/// Two types that differ by name only, on a lattice or at random, by region.
fn mixture(initial: &str) -> String {
    let mut s = gw("", "steps = 0\ntrajectory_every = 1")
        .replace("seed = 1", "seed = 1\nbox = [6.0, 6.0, 6.0]\nnumber_density = 3.0");
    s = s.replace(
        "[[pairs]]",
        "[[types]]\nname = \"drop\"\nmass = 1.0\ninertia = \"frozen\"\n[[pairs]]\ntypes = [\"fluid\", \"drop\"]\ncutoff = 1.0\n\
         conservative = { kind = \"dpd\", a = 25.0 }\ndissipation = { kind = \"friction\", gamma_par = 4.5 }\n\
         [[pairs]]\ntypes = [\"drop\", \"drop\"]\ncutoff = 1.0\nconservative = { kind = \"dpd\", a = 25.0 }\n\
         dissipation = { kind = \"friction\", gamma_par = 4.5 }\n[[pairs]]",
    );
    s.replace("[initial]\n\n", &format!("[initial]\n{initial}\n"))
}

/// The frame-0 lines of a run's trajectory.xyz: (type name, x, y, z).
fn frame0(out: &Path) -> Vec<(String, [f64; 3])> {
    let text = String::from_utf8(read(&out.join("trajectory.xyz"))).unwrap();
    let n: usize = text.lines().next().unwrap().parse().unwrap();
    text.lines()
        .skip(2)
        .take(n)
        .map(|l| {
            let w: Vec<&str> = l.split_whitespace().collect();
            (
                w[w.len() - 1].to_string(),
                [w[2].parse().unwrap(), w[3].parse().unwrap(), w[4].parse().unwrap()],
            )
        })
        .collect()
}

#[test]
fn lattices_and_regions_place_the_particles_and_their_types() {
    let d = tmpdir("generated");
    // A drop in a random fluid: the positions of a plain random start, types by region.
    let plain = run_ok(&d, &mixture(""), &[]);
    let p = frame0(&plain);
    let with_drop = d.join("drop");
    std::fs::create_dir_all(&with_drop).unwrap();
    let region = "[[initial.regions]]\ntype = \"drop\"\nsphere = { center = [0.0, 0.0, 0.0], radius = 2.0 }";
    let r = frame0(&run_ok(&with_drop, &mixture(region), &[]));
    assert_eq!(p.len(), r.len());
    let mut drops = 0;
    for ((_, x), (name, y)) in p.iter().zip(&r) {
        assert_eq!(x, y);
        // Within 2 of a corner, through the periodic images.
        let r2: f64 = x.iter().map(|c| (c - 6.0 * (c / 6.0).round()).powi(2)).sum();
        assert_eq!(name == "drop", r2 <= 4.0, "{name} at {x:?}");
        drops += (name == "drop") as usize;
    }
    assert!(drops > 60 && drops < 140, "{drops}");
    // An fcc lattice with a slab of the second type.
    let lattice = d.join("lattice");
    std::fs::create_dir_all(&lattice).unwrap();
    let slab = "kind = \"lattice\"\nlattice = \"fcc\"\n[[initial.regions]]\ntype = \"drop\"\nslab = { axis = \"z\", from = 0.0, to = 3.0 }";
    let out = run_ok(&lattice, &mixture(slab), &[]);
    let f = frame0(&out);
    assert_eq!(f.len(), 648);
    assert!(f.iter().all(|(name, x)| (name == "drop") == (x[2] < 3.0)));
    let config = String::from_utf8(read(&out.join("config.toml"))).unwrap();
    assert!(config.contains("count = 324"), "{config}");
    // Bad input.
    run_fails(
        &d,
        &mixture("kind = \"lattice\"\nlattice = \"bcc\""),
        &["initial.lattice = \"bcc\": allowed are \"fcc\""],
    );
    run_fails(
        &d,
        &mixture("[[initial.regions]]\ntype = \"oil\"\nslab = { axis = \"x\", from = 0.0, to = 1.0 }"),
        &["initial.regions[0].type = \"oil\" is not a type"],
    );
    run_fails(
        &d,
        &mixture("[[initial.regions]]\ntype = \"drop\"\nslab = { axis = \"x\", from = 2.0, to = 1.0 }"),
        &["initial.regions[0].slab: from = 2 must be below to = 1"],
    );
    run_fails(
        &d,
        &mixture("[[initial.regions]]\ntype = \"drop\""),
        &["initial.regions[0]: give exactly one shape: slab, sphere or box"],
    );
    run_fails(
        &d,
        &mixture(region).replace(
            "inertia = \"frozen\"\n[[pairs]]",
            "inertia = \"frozen\"\ncount = 10\n[[pairs]]",
        ),
        &[
            "initial.regions give type \"drop\"",
            "types[1] 10 (its count or fraction)",
        ],
    );
    run_fails(
        &d,
        &mixture("kind = \"lattice\"\nframe = 1"),
        &["initial.frame applies to kind = \"file\" only"],
    );
}

#[test]
fn the_loaded_drift_stays_unless_removed_and_ase_momenta_are_divided_by_the_mass() {
    let d = tmpdir("drift");
    let xyz = d.join("drift.xyz");
    // ASE's columns: momenta without a mass column, divided by the type's mass (2).
    std::fs::write(
        &xyz,
        "3\nLattice=\"4 0 0 0 4 0 0 0 4\" Properties=species:S:1:pos:R:3:momenta:R:3 pbc=\"T T T\"\n\
         fluid 0.5 0.5 0.5 2 0 0\nfluid 2.5 0.5 0.5 2 0 0\nfluid 0.5 2.5 2.5 2 0 0\n",
    )
    .unwrap();
    let config = |extra: &str| {
        gw(
            &format!("file = {:?}\n{extra}", xyz.to_str().unwrap()),
            "steps = 0\ntrajectory_every = 1",
        )
        .replace("mass = 1.0", "mass = 2.0")
    };
    let kept = run_ok(&d, &config(""), &[]);
    assert_eq!(first_row(&kept)["momentum_x"], 6.0);
    let traj = String::from_utf8(read(&kept.join("trajectory.xyz"))).unwrap();
    assert!(traj.contains("H 0 0.5 0.5 0.5 1 0 0 0 0 0 0 0 0 fluid\n"), "{traj}");
    let removed = run_ok(&d, &config("remove_drift = true"), &[]);
    assert_eq!(first_row(&removed)["momentum_x"], 0.0);
}
