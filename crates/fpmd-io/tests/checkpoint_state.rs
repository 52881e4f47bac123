//! A checkpoint whose state cannot be continued is refused on load, naming the
//! particle and what is wrong: non-finite numbers, positions far outside the box.

use fpmd_core::math::D3;
use fpmd_core::simulation::Simulation;
use fpmd_io::checkpoint::{self, OutputOffsets};
use fpmd_io::config::Config;
use fpmd_io::setup;

const CONFIG: &str = r#"version = 1
[system]
dimension = 3
box = [4.0, 4.0, 4.0]
number_density = 3.0
kT = 1.0
seed = 1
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
[run]
steps = 10
"#;

#[test]
fn a_checkpoint_with_a_state_that_cannot_continue_is_refused() {
    let resolved = Config::parse(CONFIG).unwrap().resolve().unwrap();
    let dir = std::env::temp_dir().join(format!("fpmd-ckstate-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("checkpoint");
    type Spoil = fn(&mut Simulation<D3>);
    let cases: [(&str, Spoil); 4] = [
        ("non-finite velocity", |s| s.particles.velocities[3][1] = f64::NAN),
        ("non-finite position", |s| s.particles.positions[2][0] = f64::INFINITY),
        ("non-finite spin", |s| s.particles.spins[5][2] = f64::NAN),
        ("outside the periodic box", |s| s.particles.positions[1][2] = 1e300),
    ];
    for (what, spoil) in cases {
        let mut sim = setup::fresh::<D3>(&resolved).unwrap();
        sim.run(2).unwrap();
        spoil(&mut sim);
        checkpoint::write_checkpoint(&path, &sim, CONFIG, OutputOffsets::default(), "").unwrap();
        let ck = checkpoint::read(&path).unwrap();
        let e = setup::from_checkpoint::<D3>(&resolved, &ck).err().expect(what);
        assert!(e.contains(what) && e.contains("tag"), "{what}: {e}");
    }
    // Unspoiled, it continues.
    let mut sim = setup::fresh::<D3>(&resolved).unwrap();
    sim.run(2).unwrap();
    checkpoint::write_checkpoint(&path, &sim, CONFIG, OutputOffsets::default(), "").unwrap();
    assert!(setup::from_checkpoint::<D3>(&resolved, &checkpoint::read(&path).unwrap()).is_ok());
    std::fs::remove_dir_all(&dir).unwrap();
}
