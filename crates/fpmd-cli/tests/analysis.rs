//! `[analysis]` in `fpmd run`: the tables, plots and summary entries it writes, exact
//! resume, and two physical checks (an equilibrium profile at rest, the shear rate of a
//! Lees–Edwards run).

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn fpmd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fpmd"))
        .args(args)
        .output()
        .expect("fpmd runs")
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fpmd-analysis-test-{}-{name}", std::process::id()));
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

fn write_config(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn read(p: PathBuf) -> Vec<u8> {
    std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// `fpmd run CONFIG --output DIR [extra...]`, which must succeed; its stdout.
fn run_to(cfg: &Path, dir: &Path, extra: &[&str]) -> String {
    let mut args = vec!["run", cfg.to_str().unwrap(), "--output", dir.to_str().unwrap()];
    args.extend_from_slice(extra);
    let o = fpmd(&args);
    ok(&o);
    String::from_utf8(o.stdout).unwrap()
}

fn summary(dir: &Path) -> Value {
    serde_json::from_slice(&read(dir.join("summary.json"))).unwrap()
}

/// A 2D FPM fluid with spin at rest, 400 particles.
const FLUID_2D: &str = r#"
version = 1
[system]
dimension = 2
box = [10.0, 10.0]
number_density = 4.0
kT = 1.0
seed = 5
[[types]]
name = "fluid"
mass = 1.0
inertia = 0.1
[[pairs]]
types = ["fluid", "fluid"]
cutoff = 1.0
conservative = { kind = "dpd", a = 18.0 }
dissipation = { kind = "friction", gamma_par = 4.5, gamma_perp = 4.5 }
[integrator]
kind = "dpd-vv"
timestep = 0.02
[run]
steps = 1000
equilibration = 100
thermo_every = 10
checkpoint_every = 100
"#;

/// Every measurement, on the 2D fluid.
const EVERYTHING: &str = r#"
[analysis]
profile = { axis = "y", bins = 10, every = 5 }
rdf = { r_max = 3.0, bins = 60, every = 20 }
vacf = { max_lag = 50, every = 2 }
msd = { max_lag = 40, every = 5 }
green_kubo = { max_lag = 100 }
"#;

/// The tables of a run with every measurement, and their headers.
const TABLES: [(&str, &str); 6] = [
    (
        "profile.csv",
        "y,density,density_err,v_x,v_x_err,v_y,v_y_err,omega_z,omega_z_err,temperature,temperature_err,stress,stress_err",
    ),
    ("rdf.csv", "r,g,g_err,n,n_err"),
    ("vacf.csv", "t,C,C_err,normalized,normalized_err,integral,integral_err"),
    ("spin_acf.csv", "t,C,C_err,normalized,normalized_err,integral,integral_err"),
    ("msd.csv", "t,msd,msd_err"),
    (
        "green_kubo.csv",
        "t,acf,acf_err,eta,eta_err,eta_r,eta_r_err,eta_flow,eta_flow_err",
    ),
];

const PLOTS: [&str; 10] = [
    "profile_velocity.png",
    "profile_density.png",
    "profile_temperature.png",
    "profile_spin.png",
    "profile_stress.png",
    "rdf.png",
    "vacf.png",
    "spin_acf.png",
    "msd.png",
    "green_kubo.png",
];

fn assert_png(path: PathBuf) {
    let bytes = read(path.clone());
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}: not a PNG", path.display());
    assert_eq!(&bytes[12..16], b"IHDR", "{}", path.display());
    assert_eq!(&bytes[bytes.len() - 8..bytes.len() - 4], b"IEND", "{}", path.display());
}

/// A CSV file as its header and rows of numbers.
fn table(path: PathBuf) -> (String, Vec<Vec<f64>>) {
    let text = String::from_utf8(read(path)).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().to_string();
    let rows = lines
        .map(|l| l.split(',').map(|x| x.parse::<f64>().unwrap()).collect())
        .collect();
    (header, rows)
}

/// An estimate of summary.json with a finite mean and a positive error.
fn estimate(v: &Value, what: &str) -> (f64, f64) {
    let mean = v["mean"].as_f64().unwrap_or_else(|| panic!("{what}: no mean in {v}"));
    let stderr = v["stderr"]
        .as_f64()
        .unwrap_or_else(|| panic!("{what}: no stderr in {v}"));
    assert!(mean.is_finite() && stderr > 0.0, "{what}: {v}");
    (mean, stderr)
}

#[test]
fn every_measurement_writes_its_table_plot_and_summary_entry() {
    let d = tmpdir("everything");
    let cfg = write_config(&d, "a.toml", &format!("{FLUID_2D}{EVERYTHING}"));
    let out = d.join("run");
    let stdout = run_to(&cfg, &out, &[]);
    for (file, header) in TABLES {
        let (h, rows) = table(out.join(file));
        assert_eq!(h, header, "{file}");
        assert!(!rows.is_empty(), "{file}");
    }
    for p in PLOTS {
        assert_png(out.join(p));
    }
    let a = &summary(&out)["analysis"];
    assert_eq!(a["equilibration"], 100);
    assert_eq!(a["profile"]["samples"], 180);
    // A run this short only checks the plumbing (a finite value with an error bar):
    // the Green–Kubo integral is checked against known answers in fpmd-analysis and
    // against the other two viscosities in studies/viscosity.py.
    estimate(&a["green_kubo"]["viscosity"], "green_kubo");
    let (d_msd, e_msd) = estimate(&a["msd"]["diffusion"], "msd");
    let (d_vacf, e_vacf) = estimate(&a["vacf"]["diffusion"], "vacf");
    // Two routes to the same self-diffusion coefficient.
    assert!(
        (d_msd - d_vacf).abs() < 4.0 * (e_msd * e_msd + e_vacf * e_vacf).sqrt(),
        "D from MSD {d_msd} ± {e_msd}, from VACF {d_vacf} ± {e_vacf}"
    );
    estimate(&a["vacf"]["decay_time"], "vacf decay time");
    estimate(&a["spin_acf"]["decay_time"], "spin decay time");
    let (peak, _) = estimate(&a["rdf"]["first_peak"]["position"], "g(r) peak");
    assert!((0.6..1.2).contains(&peak), "g(r) peaks at {peak}");
    let (w, ew) = estimate(&a["mean_spin"]["omega_z"], "mean spin");
    assert!(w.abs() < 4.0 * ew, "a fluid at rest spins at {w} ± {ew}");
    assert!(a.get("lees_edwards").is_none() && a.get("notes").is_none(), "{a}");
    for what in ["viscosity, Green–Kubo", "self-diffusion, MSD", "g(r) first peak"] {
        assert!(stdout.contains(what), "{stdout}");
    }

    // Measuring does not change the trajectory.
    let plain = write_config(&d, "plain.toml", FLUID_2D);
    let bare = d.join("bare");
    run_to(&plain, &bare, &[]);
    assert!(read(bare.join("thermo.csv")) == read(out.join("thermo.csv")));
    assert!(summary(&bare).get("analysis").is_none());
    assert!(!bare.join("profile.csv").exists());
    // A fresh run over an old one (--force) leaves no tables of the old one behind.
    run_to(&plain, &out, &["--force"]);
    assert!(!out.join("profile.csv").exists() && !out.join("rdf.png").exists());
}

#[test]
fn measurements_resume_byte_identically() {
    let d = tmpdir("resume");
    let cfg = write_config(&d, "a.toml", &format!("{FLUID_2D}{EVERYTHING}"));
    let straight = d.join("straight");
    run_to(&cfg, &straight, &["--threads", "2"]);
    // Stopped at 550, between two checkpoints of a run that checkpoints every 100.
    let split = d.join("split");
    run_to(&cfg, &split, &["--steps", "550", "--threads", "1"]);
    let ck = split.join("checkpoint");
    ok(&fpmd(&["run", "--resume", ck.to_str().unwrap(), "--steps", "1000"]));
    let files = TABLES
        .iter()
        .map(|t| t.0)
        .chain(PLOTS)
        .chain(["thermo.csv", "checkpoint"]);
    for f in files {
        assert!(
            read(straight.join(f)) == read(split.join(f)),
            "{f} differs after resume"
        );
    }
    assert_eq!(summary(&straight)["analysis"], summary(&split)["analysis"]);
}

#[test]
fn resume_refuses_changed_measurements() {
    let d = tmpdir("compat");
    let short = FLUID_2D
        .replace("steps = 1000", "steps = 60")
        .replace("equilibration = 100", "equilibration = 0");
    let cfg = write_config(&d, "a.toml", &format!("{short}{EVERYTHING}"));
    let out = d.join("run");
    run_to(&cfg, &out, &[]);
    let other = write_config(
        &d,
        "b.toml",
        &format!("{short}{EVERYTHING}").replace("bins = 10", "bins = 12"),
    );
    let o = fpmd(&[
        "run",
        other.to_str().unwrap(),
        "--resume",
        out.join("checkpoint").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let msg = String::from_utf8_lossy(&o.stderr);
    assert!(msg.contains("analysis.profile.bins: 10 → 12"), "{msg}");
}

/// 2D Lees–Edwards shear, 1024 particles in a flat box: 4 high, so that the slowest
/// shear mode relaxes in about 60 steps and the block errors see many of its lifetimes
/// (in a square box of 16 it takes some 900 steps, and a run of a few thousand steps
/// underestimates the errors of the profile).
const SHEAR_2D: &str = r#"
version = 1
[system]
dimension = 2
box = [64.0, 4.0]
number_density = 4.0
kT = 1.0
seed = 9
[[types]]
name = "fluid"
mass = 1.0
inertia = 0.1
[[pairs]]
types = ["fluid", "fluid"]
cutoff = 1.0
conservative = { kind = "dpd", a = 18.0 }
dissipation = { kind = "friction", gamma_par = 4.5, gamma_perp = 4.5 }
[integrator]
kind = "dpd-vv"
timestep = 0.02
[flow]
shear_rate = 0.5
[run]
steps = 4000
equilibration = 500
thermo_every = 10
checkpoint_every = 1000
"#;

#[test]
fn a_fluid_at_rest_has_a_flat_velocity_profile() {
    let d = tmpdir("rest");
    let text = SHEAR_2D
        .replace("[flow]\nshear_rate = 0.5\n", "")
        .replace("steps = 4000", "steps = 3000");
    let cfg = write_config(
        &d,
        "rest.toml",
        &format!("{text}[analysis]\nprofile = {{ axis = \"y\", bins = 8, every = 10 }}\n"),
    );
    let out = d.join("run");
    run_to(&cfg, &out, &[]);
    // The mean velocity of every slab is zero within its error bar.
    let (_, rows) = table(out.join("profile.csv"));
    let z: Vec<f64> = rows.iter().map(|r| r[3] / r[4]).collect();
    let chi2 = z.iter().map(|z| z * z).sum::<f64>() / z.len() as f64;
    assert!(
        z.iter().all(|z| z.abs() < 4.0) && chi2 < 3.0,
        "v_x / error per slab: {z:?}"
    );
    assert!(summary(&out)["analysis"]["profile"].get("shear_fit").is_none());
}

#[test]
fn a_lees_edwards_profile_has_the_imposed_shear_rate() {
    let d = tmpdir("shear");
    let cfg = write_config(
        &d,
        "shear.toml",
        &format!("{SHEAR_2D}[analysis]\nprofile = {{ axis = \"y\", bins = 8, every = 10 }}\n"),
    );
    let out = d.join("run");
    let stdout = run_to(&cfg, &out, &[]);
    let a = &summary(&out)["analysis"];
    let fit = &a["profile"]["shear_fit"];
    let (rate, err) = estimate(&fit["shear_rate"], "shear rate");
    assert!(err < 0.02 * 0.5, "the shear rate is measured to {err}");
    assert!((rate - 0.5).abs() < 4.0 * err, "γ̇ = {rate} ± {err}, imposed 0.5");
    let (eta, _) = estimate(&a["lees_edwards"]["viscosity"], "Lees–Edwards viscosity");
    assert!(eta > 0.0);
    // With free spins the antisymmetric stress vanishes on average in steady shear.
    let (anti, e_anti) = estimate(&a["lees_edwards"]["antisymmetric_stress"], "antisymmetric stress");
    assert!(anti.abs() < 4.0 * e_anti, "⟨(Π_xy − Π_yx)/2⟩ = {anti} ± {e_anti}");
    // The spins follow half the vorticity, −γ̇/2.
    let (w, ew) = estimate(&a["mean_spin"]["omega_z"], "mean spin");
    assert_eq!(a["mean_spin"]["expected_omega_z"], -0.25);
    assert!((w + 0.25).abs() < 4.0 * ew, "ω_z = {w} ± {ew}");
    assert!(stdout.contains("shear rate, profile fit") && stdout.contains("viscosity, Lees–Edwards"));
    assert_png(out.join("profile_stress.png"));

    // Under shear the Lees–Edwards viscosity needs no [analysis].
    let bare = write_config(&d, "bare.toml", &SHEAR_2D.replace("steps = 4000", "steps = 700"));
    let out = d.join("bare");
    run_to(&bare, &out, &[]);
    let a = &summary(&out)["analysis"];
    estimate(&a["lees_edwards"]["pressure_yx"], "⟨Π_yx⟩");
    assert!(a.get("profile").is_none() && !out.join("profile.csv").exists(), "{a}");
}
