//! LAMMPS data files, the format of `read_data` and `write_data`.
//!
//! Read: the header (counts, `xlo xhi`, ...; a non-zero `xy xz yz` tilt is refused:
//! fpmd's boxes are orthogonal), and the sections `Masses`, `Atoms`, `Velocities`,
//! `Bonds`, `Angles` and `Atom Type Labels`; every other section (the coefficients
//! among them: the configuration gives the potentials) is skipped. Atom styles
//! `atomic` (`id type x y z`), `sphere` (`id type diameter density x y z`, velocities
//! `id vx vy vz wx wy wz`: the spin), `molecular`/`bond` (`id mol type x y z`) and
//! `full` (`id mol type q x y z`), each with optional image flags. The style is the
//! comment after `Atoms` (as `write_data` writes it), else the configuration's.
//!
//! Written ([`write`]): the final state of a run, `atom_style sphere` where some type
//! has spin, `atomic` otherwise, or `bond` (molecule id 0) for a run with bonds and no
//! spin; the bonds and angles in `Bonds` and `Angles`, their types numbered in the
//! order of `[[bond_types]]` and `[[angle_types]]` and named in `Bond Type Labels` and
//! `Angle Type Labels`. (LAMMPS reads a sphere file with bonds as `atom_style hybrid
//! sphere bond` only after its Atoms are rewritten; fpmd reads it as written.)

use super::{integer, number, Angle, Bond, LoadedParticle, LoadedState, Place, ReadOptions};
use std::collections::HashMap;
use std::fmt::Write;

/// The atom styles read.
const STYLES: [&str; 5] = ["atomic", "sphere", "molecular", "bond", "full"];

/// LAMMPS's moment of inertia of a sphere of mass m and radius r: `0.4 m r²`.
const SPHERE_INERTIA: f64 = 0.4;

/// Sections whose lines are read; any other section is skipped.
fn is_section(word: &str) -> bool {
    // Section names start with a capital letter; entries with a number.
    word.chars().next().is_some_and(|c| c.is_ascii_uppercase())
}

/// Parse the text of a data file named `source`.
pub fn parse(text: &str, source: &str, options: &ReadOptions) -> Result<LoadedState, String> {
    let lines: Vec<&str> = text.lines().collect();
    let strip = |l: &str| -> (String, Option<String>) {
        match l.split_once('#') {
            Some((a, c)) => (a.trim().to_string(), Some(c.trim().to_string())),
            None => (l.trim().to_string(), None),
        }
    };
    let mut atoms = None;
    let mut ntypes = None;
    let mut nbonds = 0usize;
    let mut nangles = 0usize;
    let mut bounds = [None; 3];
    let mut at = 1; // the first line is a title
    while at < lines.len() {
        let (body, _) = strip(lines[at]);
        if body.is_empty() {
            at += 1;
            continue;
        }
        if is_section(&body) {
            break;
        }
        let w: Vec<&str> = body.split_whitespace().collect();
        let line = at + 1;
        let tail = w[1..].join(" ");
        match tail.as_str() {
            "atoms" => atoms = Some(count(w[0], "atom count", source, line)?),
            "atom types" => ntypes = Some(count(w[0], "number of atom types", source, line)?),
            "bonds" => nbonds = count(w[0], "bond count", source, line)?,
            "angles" => nangles = count(w[0], "angle count", source, line)?,
            _ if w.len() == 4 && ["xlo xhi", "ylo yhi", "zlo zhi"].contains(&w[2..].join(" ").as_str()) => {
                let k = ["xlo", "ylo", "zlo"].iter().position(|&a| a == w[2]).unwrap_or(0);
                let lo = number(Some(w[0]), &format!("{} bound", w[2]), source, line)?;
                let hi = number(Some(w[1]), &format!("{} bound", w[3]), source, line)?;
                if hi <= lo {
                    return Err(format!(
                        "{source}, line {line}: {} {hi} is not above {} {lo}",
                        w[3], w[2]
                    ));
                }
                bounds[k] = Some((lo, hi));
            }
            _ if w.len() == 6 && w[3..] == ["xy", "xz", "yz"] => {
                for (k, name) in ["xy", "xz", "yz"].iter().enumerate() {
                    let t = number(Some(w[k]), &format!("tilt factor {name}"), source, line)?;
                    if t != 0.0 {
                        return Err(format!(
                            "{source}, line {line}: the box is tilted ({name} = {t}); fpmd's boxes are \
                             orthogonal: give a file with xy = xz = yz = 0"
                        ));
                    }
                }
            }
            // Other counts (angles, extra/bond/per/atom, ...) and ellipsoids: not used.
            _ => {}
        }
        at += 1;
    }
    let Some(n) = atoms else {
        return Err(format!(
            "{source}: the header gives no \"N atoms\" line: not a LAMMPS data file?"
        ));
    };
    let Some(ntypes) = ntypes else {
        return Err(format!("{source}: the header gives no \"N atom types\" line"));
    };
    let mut lower = [0.0; 3];
    let mut lengths = [0.0; 3];
    for k in 0..3 {
        let Some((lo, hi)) = bounds[k] else {
            let a = ["x", "y", "z"][k];
            return Err(format!("{source}: the header gives no \"{a}lo {a}hi\" line"));
        };
        lower[k] = lo;
        lengths[k] = hi - lo;
    }

    let mut masses: Vec<Option<f64>> = vec![None; ntypes];
    let mut comment_names: Vec<Option<String>> = vec![None; ntypes];
    let mut label_names: Vec<Option<String>> = vec![None; ntypes];
    let mut style: Option<String> = None;
    let mut atom_lines: Vec<(usize, Vec<String>)> = vec![];
    let mut velocity_lines: Vec<(usize, Vec<String>)> = vec![];
    let mut bond_lines: Vec<(usize, Vec<String>)> = vec![];
    let mut angle_lines: Vec<(usize, Vec<String>)> = vec![];
    while at < lines.len() {
        let (body, comment) = strip(lines[at]);
        if body.is_empty() {
            at += 1;
            continue;
        }
        let section = body.clone();
        let expected = match section.as_str() {
            "Masses" | "Atom Type Labels" => Some(ntypes),
            "Atoms" => {
                style = comment.filter(|c| !c.is_empty());
                Some(n)
            }
            "Velocities" => Some(n),
            "Bonds" => Some(nbonds),
            "Angles" => Some(nangles),
            _ => None,
        };
        at += 1;
        // The entries: every line up to the next section name.
        let mut entries: Vec<(usize, Vec<String>, Option<String>)> = vec![];
        while at < lines.len() {
            let (body, comment) = strip(lines[at]);
            if body.is_empty() {
                at += 1;
                continue;
            }
            if is_section(&body) {
                break;
            }
            entries.push((at + 1, body.split_whitespace().map(String::from).collect(), comment));
            at += 1;
        }
        let Some(expected) = expected else { continue };
        if entries.len() != expected {
            let what = if entries.len() < expected { "truncated? " } else { "" };
            return Err(format!(
                "{source}: the {section} section holds {} entries, not the {expected} the header announces \
                 ({what}check the file's end and its header counts)",
                entries.len()
            ));
        }
        match section.as_str() {
            "Masses" => {
                for (line, w, c) in entries {
                    let t = type_number(w.first().map(|s| s.as_str()), ntypes, source, line, &label_names)?;
                    masses[t] = Some(number(w.get(1).map(|s| s.as_str()), "mass", source, line)?);
                    comment_names[t] = c.filter(|c| !c.is_empty() && !c.contains(char::is_whitespace));
                }
            }
            "Atom Type Labels" => {
                for (line, w, _) in entries {
                    let t = type_number(w.first().map(|s| s.as_str()), ntypes, source, line, &[])?;
                    label_names[t] = w.get(1).cloned();
                }
            }
            "Atoms" => atom_lines = entries.into_iter().map(|(l, w, _)| (l, w)).collect(),
            "Velocities" => velocity_lines = entries.into_iter().map(|(l, w, _)| (l, w)).collect(),
            "Angles" => angle_lines = entries.into_iter().map(|(l, w, _)| (l, w)).collect(),
            _ => bond_lines = entries.into_iter().map(|(l, w, _)| (l, w)).collect(),
        }
    }
    if atom_lines.len() != n {
        return Err(format!(
            "{source}: no Atoms section, though the header announces {n} atoms (truncated?)"
        ));
    }
    let style = match (style, &options.atom_style) {
        (Some(s), _) => s,
        (None, Some(s)) => s.clone(),
        (None, None) => "atomic".to_string(),
    };
    if !STYLES.contains(&style.as_str()) {
        return Err(format!(
            "{source}: atom style \"{style}\" is not read by fpmd; allowed are {STYLES:?}"
        ));
    }

    // Type names: the configuration's table, else `# name` after Masses, else the
    // Atom Type Labels; a type left unnamed is matched by order ([initial]).
    let mut type_names = vec![];
    for t in 0..ntypes {
        let name = options
            .type_names
            .as_ref()
            .and_then(|names| names.get(t).cloned())
            .or_else(|| comment_names[t].clone())
            .or_else(|| label_names[t].clone())
            .unwrap_or_else(|| (t + 1).to_string());
        type_names.push(name);
    }

    let sphere = style == "sphere";
    let (type_col, pos_col) = match style.as_str() {
        "atomic" => (1, 2),
        "sphere" => (1, 4),
        "full" => (2, 4),
        _ => (2, 3),
    };
    let mut index_of: HashMap<u64, usize> = HashMap::with_capacity(n);
    let mut shapes = Vec::with_capacity(if sphere { n } else { 0 });
    let mut particles = Vec::with_capacity(n);
    for (line, w) in &atom_lines {
        let line = *line;
        let cols = w.len();
        if cols != pos_col + 3 && cols != pos_col + 6 {
            return Err(format!(
                "{source}, line {line}: an atom of style {style} has {} or {} columns, this line {cols}",
                pos_col + 3,
                pos_col + 6
            ));
        }
        let word = |k: usize| w.get(k).map(|s| s.as_str());
        let id = atom_id(word(0), source, line)?;
        let type_index = type_number(word(type_col), ntypes, source, line, &label_names)?;
        let mut position = [0.0; 3];
        for k in 0..3 {
            position[k] = number(word(pos_col + k), ["x", "y", "z"][k], source, line)?;
        }
        let mut image = [0; 3];
        if cols == pos_col + 6 {
            for k in 0..3 {
                let i = integer(word(pos_col + 3 + k), "image flag", source, line)?;
                image[k] =
                    i32::try_from(i).map_err(|_| format!("{source}, line {line}: image flag {i} is too large"))?;
            }
        }
        if sphere {
            let diameter = number(word(2), "diameter", source, line)?;
            let density = number(word(3), "density", source, line)?;
            if diameter < 0.0 || density <= 0.0 {
                return Err(format!(
                    "{source}, line {line}: diameter {diameter} and density {density}: the diameter must be \
                     ≥ 0 and the density > 0"
                ));
            }
            shapes.push((diameter, density));
        }
        if index_of.insert(id, particles.len()).is_some() {
            return Err(format!("{source}, line {line}: atom id {id} is given twice"));
        }
        particles.push(LoadedParticle {
            place: Place::Line { line, id },
            id,
            type_index,
            position,
            velocity: None,
            spin: None,
            mass: None,
            image,
        });
    }
    for (line, w) in &velocity_lines {
        let line = *line;
        let want = if sphere { 7 } else { 4 };
        if w.len() != want {
            return Err(format!(
                "{source}, line {line}: a velocity of style {style} has {want} columns (id vx vy vz{}), this \
                 line {}",
                if sphere { " wx wy wz" } else { "" },
                w.len()
            ));
        }
        let word = |k: usize| w.get(k).map(|s| s.as_str());
        let id = atom_id(word(0), source, line)?;
        let Some(&i) = index_of.get(&id) else {
            return Err(format!(
                "{source}, line {line}: a velocity for atom {id}, which Atoms does not hold"
            ));
        };
        let mut v = [0.0; 3];
        for k in 0..3 {
            v[k] = number(word(1 + k), ["vx", "vy", "vz"][k], source, line)?;
        }
        particles[i].velocity = Some(v);
        if sphere {
            let mut s = [0.0; 3];
            for k in 0..3 {
                s[k] = number(word(4 + k), ["wx", "wy", "wz"][k], source, line)?;
            }
            particles[i].spin = Some(s);
        }
    }
    if !velocity_lines.is_empty() {
        if let Some(p) = particles.iter().find(|p| p.velocity.is_none()) {
            return Err(format!("{source}: the Velocities section gives none for atom {}", p.id));
        }
    }
    let mut bonds = vec![];
    for (line, w) in &bond_lines {
        let line = *line;
        if w.len() < 4 {
            return Err(format!(
                "{source}, line {line}: a bond has 4 columns (id type atom1 atom2)"
            ));
        }
        let a = atom_id(Some(&w[2]), source, line)?;
        let b = atom_id(Some(&w[3]), source, line)?;
        for x in [a, b] {
            if !index_of.contains_key(&x) {
                return Err(format!(
                    "{source}, line {line}: the bond names atom {x}, which Atoms does not hold"
                ));
            }
        }
        bonds.push(Bond {
            kind: w[1].clone(),
            ids: [a, b],
        });
    }
    let mut angles = vec![];
    for (line, w) in &angle_lines {
        let line = *line;
        if w.len() < 5 {
            return Err(format!(
                "{source}, line {line}: an angle has 5 columns (id type atom1 atom2 atom3, atom2 the vertex)"
            ));
        }
        let mut ids = [0; 3];
        for k in 0..3 {
            ids[k] = atom_id(Some(&w[2 + k]), source, line)?;
            if !index_of.contains_key(&ids[k]) {
                return Err(format!(
                    "{source}, line {line}: the angle names atom {}, which Atoms does not hold",
                    ids[k]
                ));
            }
        }
        angles.push(Angle {
            kind: w[1].clone(),
            ids,
        });
    }
    let all_flat = particles
        .iter()
        .all(|p| p.position[2] == 0.0 && p.velocity.is_none_or(|v| v[2] == 0.0));
    let flat = all_flat && !particles.is_empty();
    for (p, (diameter, density)) in particles.iter_mut().zip(shapes) {
        p.mass = Some(sphere_mass(diameter, density));
    }
    // Tags follow the atom ids.
    particles.sort_by_key(|p| p.id);
    Ok(LoadedState {
        source: source.to_string(),
        dimension: if flat { 2 } else { 3 },
        lower,
        lengths,
        type_names,
        type_masses: masses,
        single_precision: false,
        momenta_unscaled: false,
        particles,
        bonds,
        angles,
    })
}

/// LAMMPS's mass of a sphere: density × its volume 4π r³/3 (in 2D runs too, as
/// LAMMPS 2025 reads it), or the density itself for a point particle (diameter 0).
fn sphere_mass(diameter: f64, density: f64) -> f64 {
    let r = 0.5 * diameter;
    if diameter == 0.0 {
        density
    } else {
        4.0 / 3.0 * std::f64::consts::PI * r * r * r * density
    }
}

fn count(w: &str, what: &str, source: &str, line: usize) -> Result<usize, String> {
    w.parse()
        .map_err(|_| format!("{source}, line {line}: the {what} \"{w}\" is not a whole number"))
}

fn atom_id(w: Option<&str>, source: &str, line: usize) -> Result<u64, String> {
    let i = integer(w, "atom id", source, line)?;
    u64::try_from(i).map_err(|_| format!("{source}, line {line}: atom id {i} is negative"))
}

/// A type number 1..=ntypes (or a type label) as an index 0..ntypes.
fn type_number(
    w: Option<&str>,
    ntypes: usize,
    source: &str,
    line: usize,
    labels: &[Option<String>],
) -> Result<usize, String> {
    if let Some(w) = w {
        if let Some(t) = labels.iter().position(|l| l.as_deref() == Some(w)) {
            return Ok(t);
        }
    }
    let t = integer(w, "atom type", source, line)?;
    if t < 1 || t as usize > ntypes {
        return Err(format!(
            "{source}, line {line}: atom type {t} is not one of the {ntypes} types the header announces"
        ));
    }
    Ok(t as usize - 1)
}

/// One particle of a state to write.
pub struct Atom {
    /// The type's number, 1-based.
    pub type_number: usize,
    /// Position in [0, L) (z = 0 in 2D).
    pub position: [f64; 3],
    /// Velocity.
    pub velocity: [f64; 3],
    /// Spin (zero for frozen types).
    pub spin: [f64; 3],
    /// Periodic images crossed.
    pub image: [i32; 3],
}

/// The bonds and angles of a state to write, by atom id (1-based, the tag + 1), with
/// 1-based type numbers.
#[derive(Clone, Debug, Default)]
pub struct Bonded {
    /// The bond types' names (type n is the n-th).
    pub bond_types: Vec<String>,
    /// Each bond: its type and its two atoms.
    pub bonds: Vec<(usize, [usize; 2])>,
    /// The angle types' names.
    pub angle_types: Vec<String>,
    /// Each angle: its type and its three atoms, the vertex in the middle.
    pub angles: Vec<(usize, [usize; 3])>,
}

/// One type of a state to write.
pub struct AtomType {
    /// Its name (written as the `# name` comment after its mass).
    pub name: String,
    /// Its mass.
    pub mass: f64,
    /// Its moment of inertia (`None`: frozen, no spin).
    pub inertia: Option<f64>,
}

/// A data file of the state, readable by LAMMPS's `read_data` and by [`parse`]:
/// `atom_style sphere` if `sphere` (each type's diameter makes LAMMPS's
/// `0.4 m r²` equal its inertia; a frozen type is a point particle; the type names
/// in `Atom Type Labels`, as LAMMPS takes no Masses for a per-atom mass), `atomic`
/// otherwise (the names as `# name` after the Masses). Numbers in Rust's shortest round-trip form, so nothing is lost. In 2D
/// the box spans z from -0.5 to 0.5 and every z is 0 (LAMMPS's `dimension 2`).
pub fn write(
    title: &str,
    lengths: [f64; 3],
    dimension: usize,
    types: &[AtomType],
    atoms: &[Atom],
    sphere: bool,
    bonded: &Bonded,
) -> String {
    let mut s = String::with_capacity(atoms.len() * 140 + 512);
    let _ = writeln!(s, "{title}\n");
    let _ = writeln!(s, "{} atoms", atoms.len());
    let _ = writeln!(s, "{} atom types", types.len());
    let has_bonds = !bonded.bond_types.is_empty();
    if has_bonds {
        let _ = writeln!(s, "{} bonds", bonded.bonds.len());
        let _ = writeln!(s, "{} bond types", bonded.bond_types.len());
    }
    if !bonded.angle_types.is_empty() {
        let _ = writeln!(s, "{} angles", bonded.angles.len());
        let _ = writeln!(s, "{} angle types", bonded.angle_types.len());
    }
    let _ = writeln!(s);
    let _ = writeln!(s, "0 {} xlo xhi", lengths[0]);
    let _ = writeln!(s, "0 {} ylo yhi", lengths[1]);
    if dimension == 2 {
        let _ = writeln!(s, "-0.5 0.5 zlo zhi");
    } else {
        let _ = writeln!(s, "0 {} zlo zhi", lengths[2]);
    }
    if sphere {
        // LAMMPS refuses Masses for a per-atom mass: the names go to type labels.
        let _ = writeln!(s, "\nAtom Type Labels\n");
        for (k, t) in types.iter().enumerate() {
            let _ = writeln!(s, "{} {}", k + 1, t.name);
        }
    } else {
        let _ = writeln!(s, "\nMasses\n");
        for (k, t) in types.iter().enumerate() {
            let _ = writeln!(s, "{} {} # {}", k + 1, t.mass, t.name);
        }
    }
    for (section, names) in [
        ("Bond Type Labels", &bonded.bond_types),
        ("Angle Type Labels", &bonded.angle_types),
    ] {
        if !names.is_empty() {
            let _ = writeln!(s, "\n{section}\n");
            for (k, name) in names.iter().enumerate() {
                let _ = writeln!(s, "{} {name}", k + 1);
            }
        }
    }
    let molecular = has_bonds && !sphere;
    let style = match (sphere, molecular) {
        (true, _) => "sphere",
        (false, true) => "bond",
        (false, false) => "atomic",
    };
    let _ = writeln!(s, "\nAtoms # {style}\n");
    // Per type: LAMMPS's diameter and density for that mass and inertia.
    let shape: Vec<(f64, f64)> = types
        .iter()
        .map(|t| match t.inertia {
            Some(i) => {
                let d = (i / (SPHERE_INERTIA * t.mass)).sqrt() * 2.0;
                (d, t.mass / sphere_mass(d, 1.0))
            }
            None => (0.0, t.mass),
        })
        .collect();
    for (k, a) in atoms.iter().enumerate() {
        let x = a.position;
        let im = a.image;
        if sphere {
            let (d, rho) = shape[a.type_number - 1];
            let _ = writeln!(
                s,
                "{} {} {d} {rho} {} {} {} {} {} {}",
                k + 1,
                a.type_number,
                x[0],
                x[1],
                x[2],
                im[0],
                im[1],
                im[2]
            );
        } else {
            let _ = writeln!(
                s,
                "{} {}{} {} {} {} {} {} {}",
                k + 1,
                if molecular { "0 " } else { "" },
                a.type_number,
                x[0],
                x[1],
                x[2],
                im[0],
                im[1],
                im[2]
            );
        }
    }
    let _ = writeln!(s, "\nVelocities\n");
    for (k, a) in atoms.iter().enumerate() {
        let v = a.velocity;
        if sphere {
            let w = a.spin;
            let _ = writeln!(s, "{} {} {} {} {} {} {}", k + 1, v[0], v[1], v[2], w[0], w[1], w[2]);
        } else {
            let _ = writeln!(s, "{} {} {} {}", k + 1, v[0], v[1], v[2]);
        }
    }
    if has_bonds {
        let _ = writeln!(s, "\nBonds\n");
        for (k, (t, [i, j])) in bonded.bonds.iter().enumerate() {
            let _ = writeln!(s, "{} {t} {i} {j}", k + 1);
        }
    }
    if !bonded.angle_types.is_empty() {
        let _ = writeln!(s, "\nAngles\n");
        for (k, (t, [i, j, l])) in bonded.angles.iter().enumerate() {
            let _ = writeln!(s, "{} {t} {i} {j} {l}", k + 1);
        }
    }
    s
}

/// The state of `sim` as a data file ([`write`]): `sphere` where some type has spin;
/// its bonds and angles with their types numbered (and named, where `names` gives the
/// names of the bond types and of the angle types).
pub fn write_simulation<D: fpmd_core::math::Dim>(
    sim: &fpmd_core::simulation::Simulation<D>,
    names: Option<(&[String], &[String])>,
) -> String {
    let mut bonded = Bonded::default();
    if let Some(b) = sim.bonds() {
        let named = |names: Option<&[String]>, n: usize| -> Vec<String> {
            (0..n)
                .map(|k| {
                    names
                        .and_then(|v| v.get(k).cloned())
                        .unwrap_or_else(|| (k + 1).to_string())
                })
                .collect()
        };
        bonded.bond_types = named(names.map(|n| n.0), b.styles.len());
        bonded.angle_types = named(names.map(|n| n.1), b.angle_styles.len());
        let id = |t: u32| t as usize + 1;
        bonded.bonds = b
            .bonds()
            .iter()
            .map(|b| (b.style + 1, [id(b.tags.0), id(b.tags.1)]))
            .collect();
        bonded.angles = b
            .angles()
            .iter()
            .map(|a| (a.style + 1, [id(a.tags.0), id(a.tags.1), id(a.tags.2)]))
            .collect();
    }
    let s = super::TagOrdered::of(sim);
    let types: Vec<AtomType> = sim
        .model
        .types
        .iter()
        .map(|t| AtomType {
            name: t.name.clone(),
            mass: t.mass,
            inertia: t.inertia,
        })
        .collect();
    let sphere = types.iter().any(|t| t.inertia.is_some());
    let atoms: Vec<Atom> = (0..s.types.len())
        .map(|i| Atom {
            type_number: s.types[i] as usize + 1,
            position: s.positions[i],
            velocity: s.velocities[i],
            spin: s.spins[i],
            image: s.images[i],
        })
        .collect();
    let title = format!(
        "LAMMPS data file of fpmd {}, step {}, time {}",
        env!("CARGO_PKG_VERSION"),
        sim.step,
        sim.time()
    );
    write(
        &title,
        D::vector_xyz(sim.sim_box.lengths),
        D::D,
        &types,
        &atoms,
        sphere,
        &bonded,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    const FULL: &str = "chain\n\n3 atoms\n2 atom types\n2 bonds\n1 bond types\n\n0 3 xlo xhi\n0 3 ylo yhi\n\
                        0 3 zlo zhi\n\nMasses\n\n1 1.0 # bead\n2 2.0\n\nPair Coeffs # dpd\n\n1 25 4.5\n2 25 4.5\n\n\
                        Atoms # full\n\n3 1 2 0.0 2.5 0.5 0.5 1 0 0\n1 1 1 0.0 0.5 0.5 0.5 0 0 0\n\
                        2 1 1 0.0 1.5 0.5 0.5 0 0 0\n\nBonds\n\n1 1 1 2\n2 1 2 3\n";

    #[test]
    fn a_full_style_file_keeps_its_bonds_and_names() {
        let s = parse(FULL, "chain.data", &ReadOptions::default()).unwrap();
        assert_eq!(s.type_names, vec!["bead", "2"]);
        assert_eq!(s.type_masses, vec![Some(1.0), Some(2.0)]);
        // Sorted by atom id; the Pair Coeffs section is skipped.
        let ids: Vec<u64> = s.particles.iter().map(|p| p.id).collect();
        assert_eq!(ids, vec![1, 2, 3]);
        assert_eq!(s.particles[2].type_index, 1);
        assert_eq!(s.particles[2].image, [1, 0, 0]);
        assert_eq!(s.particles[2].place, Place::Line { line: 24, id: 3 });
        assert_eq!(
            s.bonds[1],
            Bond {
                kind: "1".into(),
                ids: [2, 3]
            }
        );
        assert_eq!(s.dimension, 3);
        // The configuration's names come first.
        let named = ReadOptions {
            type_names: Some(vec!["a".into(), "b".into()]),
            ..Default::default()
        };
        assert_eq!(parse(FULL, "chain.data", &named).unwrap().type_names, vec!["a", "b"]);
        let bad = FULL.replace("2 1 2 3\n", "2 1 2 4\n");
        let err = parse(&bad, "chain.data", &ReadOptions::default()).unwrap_err();
        assert_eq!(
            err,
            "chain.data, line 31: the bond names atom 4, which Atoms does not hold"
        );
    }

    #[test]
    fn angles_are_read_with_their_vertex_in_the_middle() {
        let text = FULL.replace("2 bonds\n", "2 bonds\n1 angles\n")
            + "\nAngle Coeffs # harmonic\n\n1 5.0 120.0\n\nAngles\n\n1 1 3 2 1\n";
        let s = parse(&text, "chain.data", &ReadOptions::default()).unwrap();
        assert_eq!(
            s.angles,
            vec![Angle {
                kind: "1".into(),
                ids: [3, 2, 1]
            }]
        );
        let bad = text.replace("1 1 3 2 1\n", "1 1 3 2 9\n");
        assert_eq!(
            parse(&bad, "chain.data", &ReadOptions::default()).unwrap_err(),
            "chain.data, line 40: the angle names atom 9, which Atoms does not hold"
        );
        let short = text.replace("1 1 3 2 1\n", "1 1 3 2\n");
        assert!(parse(&short, "chain.data", &ReadOptions::default())
            .unwrap_err()
            .contains("an angle has 5 columns"));
        let missing = text.replace("1 angles\n", "2 angles\n");
        assert!(parse(&missing, "chain.data", &ReadOptions::default())
            .unwrap_err()
            .contains("the Angles section holds 1 entries, not the 2 the header announces"));
    }

    #[test]
    fn written_files_read_back_exactly() {
        let types = [
            AtomType {
                name: "fluid".into(),
                mass: 1.5,
                inertia: Some(0.3),
            },
            AtomType {
                name: "wall".into(),
                mass: 2.0,
                inertia: None,
            },
        ];
        let atoms = [
            Atom {
                type_number: 1,
                position: [0.1, 0.2, 0.30000000000000004],
                velocity: [1.0 / 3.0, -2.0, 0.5],
                spin: [0.25, 0.5, -1.0],
                image: [0, -1, 2],
            },
            Atom {
                type_number: 2,
                position: [1.0, 2.0, 3.0],
                velocity: [0.0; 3],
                spin: [0.0; 3],
                image: [0; 3],
            },
        ];
        let text = write("t", [4.0, 5.0, 6.0], 3, &types, &atoms, true, &Bonded::default());
        let s = parse(&text, "t.data", &ReadOptions::default()).unwrap();
        assert_eq!(s.type_names, vec!["fluid", "wall"]);
        let p = &s.particles[0];
        assert_eq!(p.position, atoms[0].position);
        assert_eq!(p.velocity, Some(atoms[0].velocity));
        assert_eq!(p.spin, Some(atoms[0].spin));
        assert_eq!(p.image, atoms[0].image);
        assert!((p.mass.unwrap() - 1.5).abs() < 1e-14);
        assert_eq!(s.particles[1].mass, Some(2.0));
        assert_eq!(s.lengths, [4.0, 5.0, 6.0]);
        // With bonds and angles, and without spin: atom style bond.
        let bonded = Bonded {
            bond_types: vec!["spring".into()],
            bonds: vec![(1, [1, 2])],
            angle_types: vec!["bend".into(), "kink".into()],
            angles: vec![(2, [2, 1, 2])],
        };
        let plain: Vec<AtomType> = types
            .iter()
            .map(|t| AtomType {
                inertia: None,
                name: t.name.clone(),
                mass: t.mass,
            })
            .collect();
        for (sphere, types) in [(false, &plain[..]), (true, &types[..])] {
            let text = write("t", [4.0, 5.0, 6.0], 3, types, &atoms, sphere, &bonded);
            assert_eq!(text.contains("Atoms # bond"), !sphere);
            let s = parse(&text, "t.data", &ReadOptions::default()).unwrap();
            assert_eq!(s.particles[0].position, atoms[0].position);
            assert_eq!(
                s.bonds,
                vec![Bond {
                    kind: "1".into(),
                    ids: [1, 2]
                }]
            );
            assert_eq!(
                s.angles,
                vec![Angle {
                    kind: "2".into(),
                    ids: [2, 1, 2]
                }]
            );
        }
    }
}
