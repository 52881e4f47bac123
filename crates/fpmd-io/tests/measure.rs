//! The measurement driver on real simulations: the stress profile adds up to the
//! pressure tensor of the thermo (peculiar velocities under shear included), and the
//! state survives a round trip through its JSON.

use fpmd_core::math::{Dim, D2, D3};
use fpmd_io::config::Config;
use fpmd_io::measure::Measurements;
use fpmd_io::setup;

fn config(dimension: usize, integrator: &str, extra: &str) -> String {
    let (box_lengths, density) = if dimension == 2 {
        ("[8.0, 8.0]", 4.0)
    } else {
        ("[5.0, 5.0, 5.0]", 3.0)
    };
    format!(
        r#"
version = 1
[system]
dimension = {dimension}
box = {box_lengths}
number_density = {density}
kT = 1.0
seed = 3
[[types]]
name = "fluid"
mass = 1.5
inertia = 0.1
[[pairs]]
types = ["fluid", "fluid"]
cutoff = 1.0
conservative = {{ kind = "dpd", a = 25.0 }}
dissipation = {{ kind = "friction", gamma_par = 4.5, gamma_perp = 4.5 }}
[integrator]
kind = "{integrator}"
timestep = 0.02
{extra}
[run]
steps = 10
"#
    )
}

/// After one sampled step: Σ_slabs (stress × slab volume), and V Π_ax (the flux of
/// x-momentum across planes normal to the axis) from the thermo of that step.
fn stress_sum_and_thermo<D: Dim>(text: &str, axis: usize) -> (f64, f64) {
    let resolved = Config::parse(text).unwrap().resolve().unwrap();
    let mut sim = setup::fresh::<D>(&resolved).unwrap();
    let mut m = Measurements::<D>::new(&resolved, 0, &sim).unwrap().unwrap();
    m.prepare(&mut sim);
    assert!(m.needs_virial(1));
    sim.step(true).unwrap();
    let t = sim.thermo();
    m.observe(&sim, Some(&t));
    let state = m.state();
    let back = Measurements::<D>::restore(&resolved, 0, &state, &sim).unwrap();
    assert_eq!(back.state(), state);

    let volume = sim.sim_box.volume();
    let report = m.report();
    let stress = report.profile().unwrap().stress.clone().unwrap();
    let slab = volume / stress.len() as f64;
    let sum = stress.iter().map(|e| e.mean * slab).sum::<f64>();
    (sum, volume * t.pressure_tensor[axis][0])
}

#[test]
fn the_stress_profile_adds_up_to_the_pressure_tensor() {
    let cases = [
        (
            config(
                2,
                "dpd-vv",
                "[flow]\nshear_rate = 0.4\n[analysis]\nprofile = { bins = 7, every = 1 }",
            ),
            2,
            1,
        ),
        (
            config(
                3,
                "pair-split",
                "[analysis]\nprofile = { axis = \"z\", bins = 5, every = 1 }",
            ),
            3,
            2,
        ),
        (
            config(
                3,
                "dpd-vv",
                "[flow]\npoiseuille_force = 0.3\n[analysis]\nprofile = { every = 1 }",
            ),
            3,
            1,
        ),
    ];
    for (text, d, axis) in cases {
        let (sum, expected) = match d {
            2 => stress_sum_and_thermo::<D2>(&text, axis),
            _ => stress_sum_and_thermo::<D3>(&text, axis),
        };
        assert!(
            (sum - expected).abs() < 1e-9 * expected.abs().max(1.0),
            "{d}D, axis {axis}: Σ s_i = {sum}, V P = {expected}"
        );
    }
}
