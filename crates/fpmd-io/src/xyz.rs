//! Trajectories in extended XYZ, as read by OVITO and ASE.
//!
//! Each frame is
//!
//! ```text
//! N
//! Lattice="Lx 0 0 0 Ly 0 0 0 Lz" Properties=species:S:1:id:I:1:pos:R:3:velo:R:3:omega:R:3:image:I:3:type_name:S:1 Time=t Step=n pbc="T T T"
//! H 17 x y z vx vy vz wx wy wz ix iy iz fluid
//! ```
//!
//! one line per particle in tag order, positions wrapped into the box, with the image
//! counters that unwrap them (`x + ix L_x`). `species` must be a chemical symbol for
//! ASE: the type names themselves where every one is a distinct element symbol, else
//! H, He, Li, … by type ([`species`]); `type_name` is the configuration's name. In 2D,
//! z = 0, Lz = 1, pbc's third flag is F and the spin is the single column `omega:R:1`
//! (ω_z).

use fpmd_core::math::Dim;
use fpmd_core::simulation::Simulation;
use std::fmt::Write;

/// The chemical symbols, by atomic number (1 to 118).
const ELEMENTS: &str = "H He Li Be B C N O F Ne Na Mg Al Si P S Cl Ar K Ca Sc Ti V Cr Mn Fe Co Ni Cu Zn \
    Ga Ge As Se Br Kr Rb Sr Y Zr Nb Mo Tc Ru Rh Pd Ag Cd In Sn Sb Te I Xe Cs Ba La Ce Pr Nd Pm Sm Eu Gd Tb \
    Dy Ho Er Tm Yb Lu Hf Ta W Re Os Ir Pt Au Hg Tl Pb Bi Po At Rn Fr Ra Ac Th Pa U Np Pu Am Cm Bk Cf Es Fm \
    Md No Lr Rf Db Sg Bh Hs Mt Ds Rg Cn Nh Fl Mc Lv Ts Og";

/// The `species` column of each type: a chemical symbol, as ASE requires. The type
/// names themselves if every one is a distinct element symbol; else the elements by
/// type number (H for type 0, He for 1, ...), and X (ASE's dummy atom) past the last.
pub fn species(names: &[&str]) -> Vec<String> {
    let elements: Vec<&str> = ELEMENTS.split_whitespace().collect();
    let distinct = names.iter().enumerate().all(|(k, n)| !names[..k].contains(n));
    if distinct && names.iter().all(|n| elements.contains(n)) {
        return names.iter().map(|n| n.to_string()).collect();
    }
    (0..names.len())
        .map(|t| elements.get(t).unwrap_or(&"X").to_string())
        .collect()
}

/// One frame of the simulation as text.
pub fn frame<D: Dim>(sim: &Simulation<D>) -> String {
    let p = &sim.particles;
    let n = p.len();
    let l = D::vector_xyz(sim.sim_box.lengths);
    let lz = if D::D == 2 { 1.0 } else { l[2] };
    let flag = |k: usize| if k < D::D && sim.sim_box.periodic[k] { "T" } else { "F" };
    // Not `spin`: OVITO reads that name as its scalar magnetic Spin property.
    let spin_cols = if D::D == 2 { "omega:R:1" } else { "omega:R:3" };
    let names: Vec<&str> = sim.model.types.iter().map(|t| t.name.as_str()).collect();
    let symbols = species(&names);
    let mut s = String::with_capacity(n * 120 + 256);
    let _ = writeln!(s, "{n}");
    let _ = writeln!(
        s,
        "Lattice=\"{} 0 0 0 {} 0 0 0 {}\" Properties=species:S:1:id:I:1:pos:R:3:velo:R:3:{spin_cols}:image:I:3:type_name:S:1 Time={} Step={} pbc=\"{} {} {}\"",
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
        let t = p.types[i] as usize;
        let _ = write!(
            s,
            "{} {} {} {} {} {} {} {}",
            symbols[t], p.tags[i], x[0], x[1], x[2], v[0], v[1], v[2]
        );
        if D::D == 2 {
            let _ = write!(s, " {}", w[2]);
        } else {
            let _ = write!(s, " {} {} {}", w[0], w[1], w[2]);
        }
        let m = p.images[i];
        let _ = writeln!(s, " {} {} {} {}", m[0], m[1], m[2], names[t]);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::species;

    #[test]
    fn species_are_chemical_symbols() {
        assert_eq!(species(&["fluid", "wall"]), ["H", "He"]);
        assert_eq!(species(&["Ar", "Ne"]), ["Ar", "Ne"]);
        // A name that is not an element, or two types of one element: by type number.
        assert_eq!(species(&["Ar", "wall"]), ["H", "He"]);
        assert_eq!(species(&["C", "C"]), ["H", "He"]);
        let many: Vec<String> = (0..120).map(|k| format!("t{k}")).collect();
        let names: Vec<&str> = many.iter().map(|s| s.as_str()).collect();
        let s = species(&names);
        assert_eq!((s[0].as_str(), s[117].as_str(), s[118].as_str()), ("H", "Og", "X"));
    }
}
