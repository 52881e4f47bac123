//! `thermo.csv`: one row of observables every `thermo_every` steps.
//!
//! Numbers are written in Rust's shortest round-trip form, so a row read back gives
//! the exact values computed.

use fpmd_core::observe::Thermo;

const AXES: [&str; 3] = ["x", "y", "z"];

/// The column names for dimension `d`.
pub fn columns(d: usize) -> Vec<String> {
    let mut c: Vec<String> = [
        "step",
        "time",
        "temperature",
        "spin_temperature",
        "pressure",
        "pressure_kinetic",
        "pressure_conservative",
        "pressure_dissipative",
        "pressure_random",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    for a in 0..d {
        for b in 0..d {
            c.push(format!("pressure_{}{}", AXES[a], AXES[b]));
        }
    }
    for a in AXES {
        c.push(format!("momentum_{a}"));
    }
    for a in AXES {
        c.push(format!("angular_momentum_{a}"));
    }
    c.push("potential_energy".into());
    c.push("kinetic_energy".into());
    c
}

/// The header line (with newline).
pub fn header(d: usize) -> String {
    columns(d).join(",") + "\n"
}

/// The columns of the rows of `t`: [`columns`], then, with walls, each wall's force
/// on the fluid (`wall0_fx`, ...) and the number of particles inside a wall; with
/// rigid bodies, each body's centre of mass (`body0_x`, ..., not wrapped into the
/// box), orientation quaternion (`body0_qw`, ...), velocity (`body0_vx`), angular
/// velocity (`body0_wx`; only `wz` in 2D), force (`body0_fx`) and torque
/// (`body0_tx`), and the number of fluid particles inside a body.
pub fn columns_for(t: &Thermo, d: usize) -> Vec<String> {
    let mut c = columns(d);
    if let Some(w) = &t.walls {
        for k in 0..w.forces.len() {
            for a in &AXES[..d] {
                c.push(format!("wall{k}_f{a}"));
            }
        }
        c.push("wall_inside".into());
    }
    if let Some(b) = &t.bodies {
        let rot: &[&str] = if d == 3 { &AXES } else { &["z"] };
        for k in 0..b.states.len() {
            let mut push = |what: &str, axes: &[&str]| {
                for a in axes {
                    c.push(format!("body{k}_{what}{a}"));
                }
            };
            push("", &AXES[..d]);
            push("q", &["w", "x", "y", "z"]);
            push("v", &AXES[..d]);
            push("w", rot);
            push("f", &AXES[..d]);
            push("t", rot);
        }
        c.push("body_inside".into());
    }
    c
}

/// The header line for rows like `t` (with newline): [`columns_for`].
pub fn header_for(t: &Thermo, d: usize) -> String {
    columns_for(t, d).join(",") + "\n"
}

/// The values of one row, in the order of [`columns_for`].
pub fn values(t: &Thermo, d: usize) -> Vec<f64> {
    let mut v = vec![
        t.step as f64,
        t.time,
        t.temperature,
        t.spin_temperature,
        t.pressure,
        t.pressure_kinetic,
        t.pressure_conservative,
        t.pressure_dissipative,
        t.pressure_random,
    ];
    for a in 0..d {
        for b in 0..d {
            v.push(t.pressure_tensor[a][b]);
        }
    }
    v.extend_from_slice(&t.momentum);
    v.extend_from_slice(&t.angular_momentum);
    v.push(t.potential_energy);
    v.push(t.kinetic_energy);
    if let Some(w) = &t.walls {
        for f in &w.forces {
            v.extend_from_slice(&f[..d]);
        }
        v.push(w.inside as f64);
    }
    if let Some(b) = &t.bodies {
        let rot = |x: &[f64; 3]| if d == 3 { x.to_vec() } else { vec![x[2]] };
        for k in 0..b.states.len() {
            let s = &b.states[k];
            v.extend_from_slice(&s.position[..d]);
            v.extend_from_slice(&s.orientation);
            v.extend_from_slice(&s.velocity[..d]);
            v.extend(rot(&b.angular_velocities[k]));
            v.extend_from_slice(&b.forces[k][..d]);
            v.extend(rot(&b.torques[k]));
        }
        v.push(b.inside as f64);
    }
    v
}

/// One row (with newline).
pub fn row(t: &Thermo, d: usize) -> String {
    let vals = values(t, d);
    let mut s = format!("{}", t.step);
    for x in &vals[1..] {
        s.push(',');
        s.push_str(&format!("{x}"));
    }
    s.push('\n');
    s
}

/// Parse the text of a thermo.csv: header and rows of numbers. Incomplete last lines
/// (a run killed mid-write) are ignored.
pub fn parse(text: &str) -> Result<(Vec<String>, Vec<Vec<f64>>), String> {
    let mut lines = text.split_inclusive('\n');
    let header = lines.next().ok_or("thermo.csv is empty")?;
    let cols: Vec<String> = header.trim_end().split(',').map(|s| s.to_string()).collect();
    let mut rows = vec![];
    for (k, line) in lines.enumerate() {
        if !line.ends_with('\n') {
            break;
        }
        let vals: Result<Vec<f64>, _> = line.trim_end().split(',').map(|x| x.parse::<f64>()).collect();
        match vals {
            Ok(v) if v.len() == cols.len() => rows.push(v),
            _ => {
                return Err(format!(
                    "thermo.csv line {} is not a row of {} numbers",
                    k + 2,
                    cols.len()
                ))
            }
        }
    }
    Ok((cols, rows))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_round_trip_exactly() {
        let t = Thermo {
            step: 40,
            time: 0.4,
            temperature: 1.0 / 3.0,
            spin_temperature: f64::NAN,
            pressure: 23.8,
            ..Default::default()
        };
        let text = header(3) + &row(&t, 3);
        let (cols, rows) = parse(&text).unwrap();
        assert_eq!(cols.len(), columns(3).len());
        assert_eq!(rows[0][2], 1.0 / 3.0);
        assert!(rows[0][3].is_nan());
        assert_eq!(columns(2).len() + 5, columns(3).len());
    }
}
