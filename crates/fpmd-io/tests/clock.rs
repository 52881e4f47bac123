//! A run continued under a new time step or shear rate
//! ([`fpmd_io::setup::continued_under`]) counts its time and its Lees–Edwards offset on
//! from where they were, and its checkpoint (format 5) holds that clock, so that it
//! continues exactly; a run that never changed them keeps the format-4 bytes.

use fpmd_core::math::D3;
use fpmd_io::checkpoint::{self, OutputOffsets};
use fpmd_io::config::Config;
use fpmd_io::setup;

const CONFIG: &str = r#"version = 1
[system]
dimension = 3
box = [5.0, 5.0, 5.0]
number_density = 3.0
kT = 1.0
seed = 2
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
kind = "pair-split"
timestep = 0.02
[flow]
shear_rate = 0.5
[run]
steps = 100
"#;

#[test]
fn a_new_time_step_and_shear_rate_go_on_from_the_clock_of_now() {
    let before = Config::parse(CONFIG).unwrap().resolve().unwrap();
    let after = Config::parse(
        &CONFIG
            .replace("timestep = 0.02", "timestep = 0.01")
            .replace("0.5", "0.2"),
    )
    .unwrap()
    .resolve()
    .unwrap();
    let mut sim = setup::fresh::<D3>(&before).unwrap();
    sim.run(30).unwrap();
    let (t, offset) = (sim.time(), sim.sim_box.shear_offset);
    assert_eq!(t, 30.0 * 0.02);
    assert!(offset > 0.0);
    let mut next = setup::continued_under(&after, &sim).unwrap();
    assert_eq!(next.time(), t, "the time goes on from where it was");
    assert_eq!(next.sim_box.shear_offset, offset, "so does the Lees–Edwards offset");
    next.run(10).unwrap();
    let dt = next.time() - t;
    assert!((dt - 10.0 * 0.01).abs() < 1e-12, "{dt}");
    let moved = (next.sim_box.shear_offset - offset).rem_euclid(5.0);
    assert!((moved - 0.2 * 5.0 * dt).abs() < 1e-12, "{moved}");

    // The checkpoint holds the clock (format 5) and continues exactly.
    let dir = std::env::temp_dir().join(format!("fpmd-clock-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("checkpoint");
    checkpoint::write_checkpoint(&path, &next, CONFIG, OutputOffsets::default(), "").unwrap();
    assert_eq!(std::fs::read(&path).unwrap()[8..12], 5u32.to_le_bytes());
    let ck = checkpoint::read(&path).unwrap();
    assert_eq!(ck.clock, next.clock());
    let mut back = setup::from_checkpoint::<D3>(&after, &ck).unwrap();
    assert_eq!(back.time(), next.time());
    assert_eq!(back.sim_box.shear_offset, next.sim_box.shear_offset);
    next.run(20).unwrap();
    back.run(20).unwrap();
    assert_eq!(back.particles.positions, next.particles.positions);
    assert_eq!(back.particles.velocities, next.particles.velocities);

    // A run that never changed its clock is written as format 4, as before.
    checkpoint::write_checkpoint(&path, &sim, CONFIG, OutputOffsets::default(), "").unwrap();
    assert_eq!(std::fs::read(&path).unwrap()[8..12], 4u32.to_le_bytes());
    std::fs::remove_dir_all(&dir).unwrap();
}
