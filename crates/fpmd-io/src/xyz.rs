//! Trajectories in extended XYZ, as read by OVITO and ASE.
//!
//! Each frame is
//!
//! ```text
//! N
//! Lattice="Lx 0 0 0 Ly 0 0 0 Lz" Properties=species:S:1:id:I:1:pos:R:3:velo:R:3:spin:R:3 Time=t Step=n pbc="T T T"
//! fluid 17 x y z vx vy vz wx wy wz
//! ```
//!
//! one line per particle in tag order, positions wrapped into the box. In 2D, z = 0,
//! Lz = 1, pbc's third flag is F and the spin is the single column `spin:R:1` (ω_z).

use fpmd_core::math::Dim;
use fpmd_core::simulation::Simulation;
use std::fmt::Write;

/// One frame of the simulation as text.
pub fn frame<D: Dim>(sim: &Simulation<D>) -> String {
    let p = &sim.particles;
    let n = p.len();
    let l = D::vector_xyz(sim.sim_box.lengths);
    let lz = if D::D == 2 { 1.0 } else { l[2] };
    let flag = |k: usize| if k < D::D && sim.sim_box.periodic[k] { "T" } else { "F" };
    let spin_cols = if D::D == 2 { "spin:R:1" } else { "spin:R:3" };
    let mut s = String::with_capacity(n * 120 + 256);
    let _ = writeln!(s, "{n}");
    let _ = writeln!(
        s,
        "Lattice=\"{} 0 0 0 {} 0 0 0 {}\" Properties=species:S:1:id:I:1:pos:R:3:velo:R:3:{spin_cols} Time={} Step={} pbc=\"{} {} {}\"",
        l[0],
        l[1],
        lz,
        sim.time(),
        sim.step,
        flag(0),
        flag(1),
        flag(2)
    );
    for i in p.index_by_tag() {
        let x = D::vector_xyz(p.positions[i]);
        let v = D::vector_xyz(p.velocities[i]);
        let w = D::spin_xyz(p.spins[i]);
        let name = &sim.model.types[p.types[i] as usize].name;
        let _ = write!(
            s,
            "{name} {} {} {} {} {} {} {}",
            p.tags[i], x[0], x[1], x[2], v[0], v[1], v[2]
        );
        if D::D == 2 {
            let _ = writeln!(s, " {}", w[2]);
        } else {
            let _ = writeln!(s, " {} {} {}", w[0], w[1], w[2]);
        }
    }
    s
}
