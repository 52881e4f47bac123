//! `[[walls]]`: solid walls of frozen particles (docs/walls.md, docs/configuration.md).
//!
//! A plane wall covers one face of an open axis, with every other axis periodic; a
//! pipe is a cylinder along a periodic axis, with the two other axes open (3D). The
//! checks here refuse what does not combine, each with one message.

use super::{axis, err, positive, vector, ConfigError, TypeConfig};
use fpmd_core::walls::{Shape, Structure, WallSpec};
use serde::{Deserialize, Serialize};

/// `[[walls]]`: one wall.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct WallConfig {
    /// `"plane"` (default) or `"pipe"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shape: Option<String>,
    /// A plane's normal axis (open), or a pipe's axis (periodic): "x", "y" or "z".
    pub axis: String,
    /// A plane's face of the box: "lower" (at 0) or "upper" (at the box length).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub side: Option<String>,
    /// A pipe's radius.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
    /// A pipe's centre along the two other axes (default: the box's centre).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub center: Option<Vec<f64>>,
    /// The wall's velocity, one component per dimension, along its surface (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity: Option<Vec<f64>>,
    /// The type of the wall's frozen particles: a `[[types]]` entry with `count = 0`.
    #[serde(rename = "type")]
    pub type_name: String,
    /// How deep the frozen particles fill the solid (default: the longest cutoff of
    /// the wall's type; at least that).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thickness: Option<f64>,
    /// Where the frozen particles sit: `"equilibrated"` (default: cut from an
    /// equilibrated block of the fluid) or `"random"` (uniformly random, an ideal gas).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub structure: Option<String>,
}

fn axis_index(name: &str, key: &str, d: usize) -> Result<usize, ConfigError> {
    match name {
        "x" => Ok(0),
        "y" => Ok(1),
        "z" if d == 3 => Ok(2),
        other => err(format!(
            "{key}.axis = \"{other}\": allowed are {}",
            if d == 3 {
                "\"x\", \"y\" and \"z\""
            } else {
                "\"x\" and \"y\" (2D)"
            }
        )),
    }
}

fn is_pipe(w: &WallConfig) -> bool {
    w.shape.as_deref() == Some("pipe")
}

/// The volume the fluid fills: the box, less the outside of a pipe.
pub fn fluid_volume(walls: &[WallConfig], box_lengths: &[f64]) -> f64 {
    let volume: f64 = box_lengths.iter().product();
    for w in walls {
        if let (true, Some(r), Ok(a)) = (is_pipe(w), w.radius, axis_index(&w.axis, "", box_lengths.len())) {
            if box_lengths.len() == 3 && r > 0.0 && r.is_finite() {
                return std::f64::consts::PI * r * r * box_lengths[a];
            }
        }
    }
    volume
}

/// The type of a wall's frozen particles or a body's constituents, `name` in the
/// entry `key`: a declared type with `count = 0`; and the longest cutoff of its
/// `[[pairs]]` entries.
pub(super) fn solid_type(
    key: &str,
    name: &str,
    what: &str,
    types: &[TypeConfig],
    counts: &[usize],
    cutoffs: &[(usize, usize, f64)],
) -> Result<(usize, f64), ConfigError> {
    let Some(t) = types.iter().position(|t| t.name == name) else {
        let names: Vec<&str> = types.iter().map(|t| t.name.as_str()).collect();
        return err(format!(
            "{key}.type = \"{name}\" is not a type; declare it in [[types]] (with count = 0) and give its \
             interaction with every type in [[pairs]]; the types are {names:?}"
        ));
    };
    if counts[t] != 0 || types[t].count != Some(0) {
        return err(format!(
            "{key}.type = \"{name}\": a {what}'s type holds no fluid particles; give types[{t}] count = 0"
        ));
    }
    let reach = cutoffs
        .iter()
        .filter(|(p, q, _)| *p == t || *q == t)
        .map(|x| x.2)
        .fold(0.0, f64::max);
    Ok((t, reach))
}

/// What the checks of the walls need from the rest of the configuration.
pub(super) struct Context<'a> {
    pub dimension: usize,
    pub box_lengths: &'a [f64],
    pub periodic: &'a [bool; 3],
    pub types: &'a [TypeConfig],
    /// The particles of each type.
    pub counts: &'a [usize],
    /// `(type a, type b, cutoff)` of every `[[pairs]]` entry.
    pub cutoffs: &'a [(usize, usize, f64)],
    /// Whether there is Lees–Edwards shear.
    pub sheared: bool,
    /// Where the particles come from: "random", "generated" (a lattice or regions)
    /// or "file".
    pub initial_kind: &'a str,
}

/// Check the walls and resolve them.
pub(super) fn resolve(walls: &[WallConfig], c: &Context<'_>) -> Result<Vec<WallSpec>, ConfigError> {
    if walls.is_empty() {
        return Ok(vec![]);
    }
    let d = c.dimension;
    if c.sheared {
        return err("[[walls]] and flow.shear_rate do not combine: drive the flow by a moving wall's velocity");
    }
    let mut out = vec![];
    let mut plane_axis: Option<usize> = None;
    for (k, w) in walls.iter().enumerate() {
        let key = format!("walls[{k}]");
        let a = axis_index(&w.axis, &key, d)?;
        let (t, reach) = solid_type(&key, &w.type_name, "wall", c.types, c.counts, c.cutoffs)?;
        let thickness = match w.thickness {
            None => reach,
            Some(th) => {
                positive(&format!("{key}.thickness"), th)?;
                if th < reach {
                    return err(format!(
                        "{key}.thickness = {th} is thinner than the longest cutoff of its type ({reach}): the frozen \
                         particles must fill at least one cutoff"
                    ));
                }
                th
            }
        };
        let velocity = match &w.velocity {
            Some(v) => vector(&format!("{key}.velocity"), v, d)?,
            None => [0.0; 3],
        };
        let shape = match w.shape.as_deref().unwrap_or("plane") {
            "plane" => {
                if w.radius.is_some() || w.center.is_some() {
                    return err(format!("{key}: radius and center apply to shape = \"pipe\" only"));
                }
                if c.periodic[a] {
                    return err(format!(
                        "{key}: a plane wall needs an open axis, but {} is periodic; set system.boundary open \
                         along {}",
                        axis(a),
                        axis(a)
                    ));
                }
                if let Some(other) = (0..d).find(|&b| b != a && !c.periodic[b]) {
                    return err(format!(
                        "{key}: a plane wall normal to {} needs every other axis periodic, but {} is open \
                         (walls on two axes meet at corners, which are not supported)",
                        axis(a),
                        axis(other)
                    ));
                }
                if let Some(p) = plane_axis {
                    if p != a {
                        return err(format!(
                            "{key}: plane walls on two axes ({} and {}) do not combine",
                            axis(p),
                            axis(a)
                        ));
                    }
                }
                plane_axis = Some(a);
                let upper = match w.side.as_deref() {
                    Some("lower") => false,
                    Some("upper") => true,
                    Some(other) => {
                        return err(format!(
                            "{key}.side = \"{other}\": allowed are \"lower\" (the face at 0) and \"upper\" (the \
                             face at the box length)"
                        ))
                    }
                    None => {
                        return err(format!(
                            "{key}: give side = \"lower\" or \"upper\" (which face of the box)"
                        ))
                    }
                };
                if velocity[a] != 0.0 {
                    return err(format!(
                        "{key}.velocity has a component {} along the wall's normal {}: a wall moves along its \
                         surface only",
                        velocity[a],
                        axis(a)
                    ));
                }
                let gap = c.box_lengths[a];
                if gap < reach {
                    return err(format!(
                        "{key}: the box along {} ({gap}) is shorter than the cutoff of the wall's type ({reach}): \
                         walls must be at least one cutoff apart",
                        axis(a)
                    ));
                }
                Shape::Plane {
                    axis: a,
                    upper,
                    position: if upper { gap } else { 0.0 },
                }
            }
            "pipe" => {
                if d != 3 {
                    return err(format!(
                        "{key}: a pipe needs a 3D system (in 2D, a channel is two plane walls)"
                    ));
                }
                if w.side.is_some() {
                    return err(format!("{key}.side applies to plane walls only"));
                }
                if !c.periodic[a] {
                    return err(format!(
                        "{key}: a pipe runs along a periodic axis, but {} is open",
                        axis(a)
                    ));
                }
                let across = fpmd_core::walls::shape::across(a);
                if let Some(&b) = across.iter().find(|&&b| c.periodic[b]) {
                    return err(format!(
                        "{key}: a pipe along {} needs the two other axes open, but {} is periodic",
                        axis(a),
                        axis(b)
                    ));
                }
                let Some(radius) = w.radius else {
                    return err(format!("{key}: a pipe needs a radius"));
                };
                positive(&format!("{key}.radius"), radius)?;
                if 2.0 * radius < reach {
                    return err(format!(
                        "{key}.radius = {radius}: the pipe's diameter is shorter than the cutoff of the wall's type \
                         ({reach}): its walls must be at least one cutoff apart"
                    ));
                }
                let center = match &w.center {
                    None => [0.5 * c.box_lengths[across[0]], 0.5 * c.box_lengths[across[1]]],
                    Some(v) if v.len() == 2 && v.iter().all(|x| x.is_finite()) => [v[0], v[1]],
                    Some(v) => {
                        return err(format!(
                            "{key}.center = {v:?}: give the two coordinates of the centre along {} and {}",
                            axis(across[0]),
                            axis(across[1])
                        ))
                    }
                };
                for (i, &b) in across.iter().enumerate() {
                    if center[i] - radius < 0.0 || center[i] + radius > c.box_lengths[b] {
                        return err(format!(
                            "{key}: the pipe (radius {radius}, centre {} along {}) does not fit in the box along {} \
                             (0 to {}), where the fluid starts",
                            center[i],
                            axis(b),
                            axis(b),
                            c.box_lengths[b]
                        ));
                    }
                }
                if velocity[across[0]] != 0.0 || velocity[across[1]] != 0.0 {
                    return err(format!("{key}.velocity: a pipe moves along its axis {} only", axis(a)));
                }
                if walls.len() > 1 {
                    return err(format!("{key}: a pipe combines with no other wall"));
                }
                if c.initial_kind == "generated" {
                    return err(format!(
                        "{key}: a pipe needs the default random initial state (no [initial] lattice or regions), \
                         which places the fluid inside it, or a state read from a file"
                    ));
                }
                Shape::Cylinder {
                    axis: a,
                    center,
                    radius,
                }
            }
            other => {
                return err(format!(
                    "{key}.shape = \"{other}\": allowed are \"plane\" (default) and \"pipe\""
                ))
            }
        };
        if let Some(j) = out.iter().position(|o: &WallSpec| o.shape == shape) {
            return err(format!(
                "{key} and walls[{j}] are the same wall (they would overlap): give each face once"
            ));
        }
        let structure = match w.structure.as_deref().unwrap_or("equilibrated") {
            "equilibrated" => {
                // The fluid with the most particles (the first of them on a tie).
                let fluid_type =
                    (0..c.counts.len()).fold(0, |best, u| if c.counts[u] > c.counts[best] { u } else { best });
                Structure::Equilibrated { fluid_type }
            }
            "random" => Structure::Random,
            other => {
                return err(format!(
                    "{key}.structure = \"{other}\": allowed are \"equilibrated\" (default: frozen particles cut from \
                     an equilibrated block of the fluid) and \"random\" (uniformly random positions)"
                ))
            }
        };
        out.push(WallSpec {
            shape,
            velocity,
            type_index: t,
            thickness,
            structure,
        });
    }
    Ok(out)
}
