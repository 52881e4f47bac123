//! The three viscosities of one fluid agree: Lees–Edwards (`−⟨Π_yx⟩/γ̇`), periodic
//! Poiseuille (the fit of the velocity profile) and Green–Kubo (`η + η_r`, the
//! integral that a shear flow sees, docs/model.md §6). For transverse DPD (frozen
//! spins, perpendicular friction) the stress is far from symmetric, and averaging
//! `Π_xy` with `Π_yx` gives 0.99 against 1.30; for Groot–Warren DPD and the FPM with
//! free spins the antisymmetric stress vanishes on average.
//!
//! Fixed seeds; each run on one thread, the fluids side by side. Every comparison is
//! within 4 combined standard errors.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fpmd-viscosity-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

struct Fluid {
    inertia: &'static str,
    gamma_perp: f64,
}

const TRANSVERSE_DPD: Fluid = Fluid {
    inertia: "\"frozen\"",
    gamma_perp: 4.5,
};
const GROOT_WARREN: Fluid = Fluid {
    inertia: "\"frozen\"",
    gamma_perp: 0.0,
};
const FPM: Fluid = Fluid {
    inertia: "0.1",
    gamma_perp: 4.5,
};

fn config(f: &Fluid, box_y: f64, seed: u64, steps: u64, extra: &str) -> String {
    format!(
        r#"version = 1
[system]
dimension = 3
box = [6.0, {box_y}, 6.0]
number_density = 3.0
kT = 1.0
seed = {seed}
[[types]]
name = "fluid"
mass = 1.0
inertia = {inertia}
[[pairs]]
types = ["fluid", "fluid"]
cutoff = 1.0
conservative = {{ kind = "dpd", a = 25.0 }}
dissipation = {{ kind = "friction", gamma_par = 4.5, gamma_perp = {gp}, s_par = 2.0, s_perp = 2.0 }}
[integrator]
kind = "pair-split"
timestep = 0.02
{extra}
[run]
steps = {steps}
equilibration = 500
thermo_every = 5
trajectory_every = 0
"#,
        inertia = f.inertia,
        gp = f.gamma_perp
    )
}

/// Run a configuration on one thread; its summary's `"analysis"`.
fn run(dir: &Path, name: &str, text: &str) -> Value {
    let cfg = dir.join(format!("{name}.toml"));
    std::fs::write(&cfg, text).unwrap();
    let out = dir.join(name);
    let o = Command::new(env!("CARGO_BIN_EXE_fpmd"))
        .args([
            "run",
            cfg.to_str().unwrap(),
            "--output",
            out.to_str().unwrap(),
            "--threads",
            "1",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{name}: {}", String::from_utf8_lossy(&o.stderr));
    let s: Value = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    s["analysis"].clone()
}

fn estimate(v: &Value, what: &str) -> (f64, f64) {
    let (mean, err) = maybe_exact(v, what);
    assert!(err > 0.0, "{what}: {v}");
    (mean, err)
}

/// An estimate that may be exactly zero with a zero error (the antisymmetric stress of
/// a central force).
fn maybe_exact(v: &Value, what: &str) -> (f64, f64) {
    let mean = v["mean"].as_f64().unwrap_or_else(|| panic!("{what}: no mean in {v}"));
    let err = v["stderr"]
        .as_f64()
        .unwrap_or_else(|| panic!("{what}: no stderr in {v}"));
    assert!(mean.is_finite() && err >= 0.0, "{what}: {v}");
    (mean, err)
}

fn agree(a: (f64, f64), b: (f64, f64), what: &str) {
    let tol = 4.0 * (a.1 * a.1 + b.1 * b.1).sqrt();
    assert!(
        (a.0 - b.0).abs() < tol,
        "{what}: {} ± {} against {} ± {}",
        a.0,
        a.1,
        b.0,
        b.1
    );
}

/// The viscosities of `fluid`; returns (Lees–Edwards, antisymmetric stress / γ̇,
/// Green–Kubo η + η_r, Green–Kubo η_r).
fn measure(name: &str, fluid: &Fluid, poiseuille: bool) -> [(f64, f64); 4] {
    let d = tmpdir(name);
    let rate = 0.5;
    let le = run(
        &d,
        "shear",
        &config(fluid, 6.0, 21, 10_500, &format!("[flow]\nshear_rate = {rate}\n")),
    );
    let gk = run(
        &d,
        "green_kubo",
        &config(fluid, 6.0, 22, 20_500, "[analysis]\ngreen_kubo = { max_lag = 100 }\n"),
    );
    let eta_le = estimate(&le["lees_edwards"]["viscosity"], "Lees–Edwards η");
    let (anti, e_anti) = maybe_exact(&le["lees_edwards"]["antisymmetric_stress"], "antisymmetric stress");
    let flow = estimate(&gk["green_kubo"]["flow_viscosity"], "Green–Kubo η + η_r");
    let rot = maybe_exact(&gk["green_kubo"]["rotational_viscosity"], "Green–Kubo η_r");
    agree(
        eta_le,
        flow,
        &format!("{name}: Lees–Edwards against Green–Kubo η + η_r"),
    );
    if poiseuille {
        // Half-channels 6 wide: the flow develops over ~ρ (L_y/4)²/η ≈ 20 time units.
        let p = run(
            &d,
            "poiseuille",
            &config(
                fluid,
                12.0,
                23,
                12_000,
                "[flow]\npoiseuille_force = 0.05\n[analysis]\nprofile = { axis = \"y\", bins = 24, every = 10 }\n",
            )
            .replace("equilibration = 500", "equilibration = 2000"),
        );
        let eta_p = estimate(&p["profile"]["poiseuille_fit"]["viscosity"], "Poiseuille η");
        eprintln!("{name}: η (Poiseuille) = {eta_p:?}");
        agree(eta_le, eta_p, &format!("{name}: Lees–Edwards against Poiseuille"));
    }
    eprintln!("{name}: η (Lees–Edwards) = {eta_le:?}, η + η_r (Green–Kubo) = {flow:?}, η_r (Green–Kubo) = {rot:?}, antisymmetric stress / γ̇ = {:?}", (anti / rate, e_anti / rate));
    std::fs::remove_dir_all(&d).unwrap();
    [eta_le, (anti / rate, e_anti / rate), flow, rot]
}

#[test]
#[ignore = "long statistical tier: cargo test --workspace --release -- --include-ignored (as CI does)"]
fn transverse_dpd_has_one_viscosity_and_a_rotational_one() {
    let [_, anti, _, rot] = measure("transverse", &TRANSVERSE_DPD, true);
    // Frozen spins: the antisymmetric stress under shear is η_r γ̇, far from zero.
    assert!(anti.0 > 10.0 * anti.1, "⟨(Π_xy − Π_yx)/2⟩/γ̇ = {} ± {}", anti.0, anti.1);
    agree(
        anti,
        rot,
        "transverse DPD: η_r from the sheared stress against Green–Kubo",
    );
}

#[test]
#[ignore = "long statistical tier: cargo test --workspace --release -- --include-ignored (as CI does)"]
fn groot_warren_dpd_and_the_fpm_with_spin_have_a_symmetric_stress() {
    for (name, fluid) in [("groot_warren", &GROOT_WARREN), ("fpm", &FPM)] {
        let [_, anti, _, rot] = measure(name, fluid, false);
        // Zero within error; zero to round-off for the central friction of Groot–Warren
        // DPD, whose pair forces lie along r_ij.
        let zero = |(m, e): (f64, f64)| m.abs() <= 4.0 * e + 1e-12;
        assert!(zero(anti), "{name}: ⟨(Π_xy − Π_yx)/2⟩/γ̇ = {} ± {}", anti.0, anti.1);
        assert!(zero(rot), "{name}: η_r = {} ± {}", rot.0, rot.1);
    }
}
