//! Reading extended XYZ: fpmd's own trajectories ([`crate::xyz`]) and the files of
//! ASE and OVITO. A frame is a count line, a comment line of `key=value` pairs
//! (`Lattice="ax ay az bx by bz cx cy cz"`, orthogonal only; `Origin="x y z"`,
//! OVITO's, default 0; `Properties=name:type:columns:...`) and one line per particle.
//! Read are the properties `species` (the type name), `id` (tags follow it),
//! `pos`, `velo` (or `vel`, `velocities`), `momenta` (ASE's: divided by the mass),
//! `masses` and `spin` (1 column: ω_z; 3: ω); others are skipped.

use super::{LoadedParticle, LoadedState, Place};

/// The `key=value` pairs of a comment line (values may be "quoted").
fn pairs(line: &str) -> Vec<(String, String)> {
    let mut out = vec![];
    let mut chars = line.chars().peekable();
    loop {
        while chars.peek().is_some_and(|c| c.is_whitespace()) {
            chars.next();
        }
        if chars.peek().is_none() {
            break;
        }
        let mut key = String::new();
        while let Some(&c) = chars.peek() {
            if c == '=' || c.is_whitespace() {
                break;
            }
            key.push(c);
            chars.next();
        }
        let mut value = String::new();
        if chars.peek() == Some(&'=') {
            chars.next();
            if chars.peek() == Some(&'"') {
                chars.next();
                for c in chars.by_ref() {
                    if c == '"' {
                        break;
                    }
                    value.push(c);
                }
            } else {
                while let Some(&c) = chars.peek() {
                    if c.is_whitespace() {
                        break;
                    }
                    value.push(c);
                    chars.next();
                }
            }
        }
        out.push((key, value));
    }
    out
}

/// One column group of `Properties`.
struct Column {
    name: String,
    start: usize,
    width: usize,
}

/// Parse frame `frame` (negative: from the end) of the extended XYZ text `text`.
pub fn parse(text: &str, source: &str, frame: i64) -> Result<LoadedState, String> {
    let lines: Vec<&str> = text.lines().collect();
    // Where each frame starts, from the count lines.
    let mut starts = vec![];
    let mut at = 0;
    while at < lines.len() {
        if lines[at].trim().is_empty() {
            at += 1;
            continue;
        }
        let n: usize = lines[at].trim().parse().map_err(|_| {
            format!(
                "{source}, line {}: \"{}\" is not a particle count: not an XYZ file, or a frame's particles \
                 disagree with its count",
                at + 1,
                lines[at].trim()
            )
        })?;
        let have = lines.len().saturating_sub(at + 2);
        if have < n {
            return Err(format!(
                "{source}, frame {}: truncated: line {} announces {n} particles, the file holds {have} more lines",
                starts.len(),
                at + 1
            ));
        }
        starts.push((at, n));
        at += n + 2;
    }
    let frames = starts.len() as i64;
    if frames == 0 {
        return Err(format!("{source}: the file holds no frame"));
    }
    let f = if frame < 0 { frames + frame } else { frame };
    if f < 0 || f >= frames {
        return Err(format!(
            "{source}: frame {frame} does not exist; the file holds {frames} frames (0 to {}, or -1 for the last)",
            frames - 1
        ));
    }
    let (at, n) = starts[f as usize];
    let here = format!("{source}, frame {f}");
    let info = pairs(lines[at + 1]);
    let get = |k: &str| {
        info.iter()
            .find(|(key, _)| key.eq_ignore_ascii_case(k))
            .map(|(_, v)| v.as_str())
    };
    let Some(lattice) = get("Lattice") else {
        return Err(format!(
            "{here}: no Lattice=\"...\" on line {}: fpmd needs the box",
            at + 2
        ));
    };
    let l: Vec<f64> = lattice
        .split_whitespace()
        .map(|w| w.parse().unwrap_or(f64::NAN))
        .collect();
    if l.len() != 9 || l.iter().any(|x| !x.is_finite()) {
        return Err(format!("{here}: Lattice=\"{lattice}\" is not nine finite numbers"));
    }
    for (k, &x) in l.iter().enumerate() {
        if k % 4 != 0 && x != 0.0 {
            return Err(format!(
                "{here}: the Lattice is not orthogonal (component {k} is {x}); fpmd's boxes are orthogonal"
            ));
        }
    }
    let lengths = [l[0], l[4], l[8]];
    let mut lower = [0.0; 3];
    if let Some(o) = get("Origin") {
        let o: Vec<f64> = o.split_whitespace().map(|w| w.parse().unwrap_or(f64::NAN)).collect();
        if o.len() != 3 || o.iter().any(|x| !x.is_finite()) {
            return Err(format!("{here}: Origin is not three finite numbers"));
        }
        lower = [o[0], o[1], o[2]];
    }
    let props = get("Properties").unwrap_or("species:S:1:pos:R:3");
    let fields: Vec<&str> = props.split(':').collect();
    if !fields.len().is_multiple_of(3) {
        return Err(format!(
            "{here}: Properties=\"{props}\" is not name:type:columns triples"
        ));
    }
    let mut columns = vec![];
    let mut start = 0;
    for t in fields.chunks(3) {
        let width: usize = t[2]
            .parse()
            .map_err(|_| format!("{here}: Properties gives {} \"{}\" columns", t[0], t[2]))?;
        columns.push(Column {
            name: t[0].to_string(),
            start,
            width,
        });
        start += width;
    }
    let col = |names: &[&str], widths: &[usize]| -> Result<Option<&Column>, String> {
        match columns.iter().find(|c| names.contains(&c.name.as_str())) {
            Some(c) if !widths.contains(&c.width) => Err(format!(
                "{here}: the property {} has {} columns, not {widths:?}",
                c.name, c.width
            )),
            other => Ok(other),
        }
    };
    // fpmd's own files name the type in `type_name` (their species is a chemical symbol).
    let species = match col(&["type_name"], &[1])? {
        Some(c) => Some(c),
        None => col(&["species"], &[1])?,
    };
    let images = col(&["image"], &[3])?;
    let Some(pos) = col(&["pos"], &[3])? else {
        return Err(format!("{here}: Properties has no pos:R:3"));
    };
    let id = col(&["id"], &[1])?;
    let velo = col(&["velo", "vel", "velocities"], &[3])?;
    let momenta = col(&["momenta"], &[3])?;
    let masses = col(&["masses", "mass"], &[1])?;
    let spin = col(&["omega", "spin"], &[1, 3])?;
    let mut type_names: Vec<String> = vec![];
    let mut particles = Vec::with_capacity(n);
    for i in 0..n {
        let line = at + 3 + i;
        let w: Vec<&str> = lines[line - 1].split_whitespace().collect();
        if w.len() < start {
            return Err(format!(
                "{here}, line {line}: {} columns, Properties announces {start}",
                w.len()
            ));
        }
        let num = |c: &Column, k: usize| super::number(Some(w[c.start + k]), &c.name, source, line);
        let three = |c: &Column| -> Result<[f64; 3], String> { Ok([num(c, 0)?, num(c, 1)?, num(c, 2)?]) };
        let name = species.map_or("A", |c| w[c.start]).to_string();
        let type_index = match type_names.iter().position(|t| *t == name) {
            Some(t) => t,
            None => {
                type_names.push(name);
                type_names.len() - 1
            }
        };
        let pid = match id {
            Some(c) => {
                let x = super::integer(Some(w[c.start]), "id", source, line)?;
                u64::try_from(x).map_err(|_| format!("{source}, line {line}: id {x} is negative"))?
            }
            None => i as u64,
        };
        let mass = masses.map(|c| num(c, 0)).transpose()?;
        let velocity = match (velo, momenta) {
            (Some(c), _) => Some(three(c)?),
            (None, Some(c)) => {
                let p = three(c)?;
                // Without a mass column the configuration's mass divides (crate::initial).
                let m = mass.unwrap_or(1.0);
                Some([p[0] / m, p[1] / m, p[2] / m])
            }
            (None, None) => None,
        };
        let spin = match spin {
            Some(c) if c.width == 1 => Some([0.0, 0.0, num(c, 0)?]),
            Some(c) => Some(three(c)?),
            None => None,
        };
        particles.push(LoadedParticle {
            place: Place::Line { line, id: pid },
            id: pid,
            type_index,
            position: three(pos)?,
            velocity,
            spin,
            mass,
            image: match images {
                Some(c) => {
                    let m = |k: usize| super::integer(Some(w[c.start + k]), "image", source, line);
                    [m(0)? as i32, m(1)? as i32, m(2)? as i32]
                }
                None => [0; 3],
            },
        });
    }
    particles.sort_by_key(|p| p.id);
    if let Some(w) = particles.windows(2).find(|w| w[0].id == w[1].id) {
        return Err(format!("{here}: id {} is given twice", w[0].id));
    }
    let flat = !particles.is_empty()
        && particles
            .iter()
            .all(|p| p.position[2] == 0.0 && p.velocity.is_none_or(|v| v[2] == 0.0));
    let ntypes = type_names.len();
    Ok(LoadedState {
        source: here,
        dimension: if flat { 2 } else { 3 },
        lower,
        lengths,
        type_names,
        type_masses: vec![None; ntypes],
        single_precision: false,
        momenta_unscaled: momenta.is_some() && velo.is_none() && masses.is_none(),
        particles,
        bonds: vec![],
        angles: vec![],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn comment_pairs_keep_quoted_values() {
        let p = pairs(r#"Lattice="1 0 0 0 2 0 0 0 3" Properties=species:S:1:pos:R:3 Time=0.5 pbc="T T F""#);
        assert_eq!(p[0], ("Lattice".into(), "1 0 0 0 2 0 0 0 3".into()));
        assert_eq!(p[1].1, "species:S:1:pos:R:3");
        assert_eq!(p[3], ("pbc".into(), "T T F".into()));
    }

    #[test]
    fn a_frame_of_two_reads_with_its_types_and_spins() {
        let text = "2\nLattice=\"4 0 0 0 4 0 0 0 4\" Properties=species:S:1:id:I:1:pos:R:3:velo:R:3:spin:R:3\n\
                    b 1 1 2 3 0.1 0.2 0.3 1 2 3\na 0 0.5 0.5 0.5 0 0 0 0 0 0\n";
        let s = parse(text, "t.xyz", -1).unwrap();
        assert_eq!(s.type_names, vec!["b", "a"]);
        assert_eq!(s.particles[0].id, 0);
        assert_eq!(s.particles[0].type_index, 1);
        assert_eq!(s.particles[1].spin, Some([1.0, 2.0, 3.0]));
        assert_eq!(s.dimension, 3);
        let cut: String = text.lines().take(3).map(|l| format!("{l}\n")).collect();
        let err = parse(&cut, "t.xyz", 0).unwrap_err();
        assert!(err.contains("truncated: line 1 announces 2 particles"), "{err}");
        let bad = text.replace("\"4 0 0 0 4", "\"4 1 0 0 4");
        assert!(parse(&bad, "t.xyz", 0).unwrap_err().contains("not orthogonal"));
    }
}
