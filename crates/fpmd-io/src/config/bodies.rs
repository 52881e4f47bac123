//! `[[bodies]]` and `[body_contact]`: rigid bodies made of constituent particles
//! (docs/colloids.md, docs/configuration.md). The checks here refuse what does not
//! combine, each with one message; the constituents are made in `crate::setup`.

use super::{err, positive, vector, ConfigError, TypeConfig};
use fpmd_core::bodies::Repulsion;
use fpmd_core::walls::WallSpec;
use serde::{Deserialize, Serialize};

/// `[[bodies]]`: one rigid body.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BodyConfig {
    /// `"sphere"` (default; a disc in 2D) or `"file"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shape: Option<String>,
    /// A sphere's radius.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
    /// A file of constituent positions relative to the body's centre: one `x y [z]`
    /// per line (`#` starts a comment).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
    /// A file body's surface: the union of balls of this radius about its
    /// constituents (default: the radius of the volume per particle of the fluid,
    /// (3/(4πn))^(1/3) in 3D, (1/(πn))^(1/2) in 2D).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub contact_radius: Option<f64>,
    /// The constituents' type: a `[[types]]` entry with `count = 0`.
    #[serde(rename = "type")]
    pub type_name: String,
    /// The centre, one coordinate per dimension.
    pub center: Vec<f64>,
    /// The initial velocity (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity: Option<Vec<f64>>,
    /// The initial angular velocity: three components in 3D, one (about z) in 2D
    /// (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angular_velocity: Option<Vec<f64>>,
    /// Whether the body stays where it is, an obstacle (default false).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fixed: Option<bool>,
}

/// `[body_contact]`: a repulsion between the surfaces of two bodies, and between a
/// body and a wall.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BodyContactConfig {
    /// The force at contact (> 0).
    pub strength: f64,
    /// The gap at which it vanishes (> 0).
    pub range: f64,
}

/// A body's shape, resolved.
#[derive(Clone, Debug, PartialEq)]
pub enum BodyShape {
    /// A sphere of constituents at the fluid's density.
    Sphere {
        /// Its radius.
        radius: f64,
    },
    /// Constituents read from a file, relative to the centre.
    Points {
        /// The offsets.
        offsets: Vec<[f64; 3]>,
        /// The radius of the balls whose union is the surface.
        contact_radius: f64,
    },
}

/// One body, resolved.
#[derive(Clone, Debug, PartialEq)]
pub struct BodyPlan {
    /// The shape.
    pub shape: BodyShape,
    /// The constituents' type.
    pub type_index: usize,
    /// The centre.
    pub centre: [f64; 3],
    /// The initial velocity.
    pub velocity: [f64; 3],
    /// The initial angular velocity.
    pub angular_velocity: [f64; 3],
    /// Whether it is fixed.
    pub fixed: bool,
}

impl BodyPlan {
    /// The radius of the sphere that holds the body's surface, about its centre.
    pub fn extent(&self) -> f64 {
        match &self.shape {
            BodyShape::Sphere { radius } => *radius,
            BodyShape::Points {
                offsets,
                contact_radius,
            } => offsets.iter().map(|o| norm(*o)).fold(0.0, f64::max) + contact_radius,
        }
    }

    /// The volume the body takes from the fluid (a file body's: its constituents'
    /// share at the fluid's density `n`).
    pub fn volume(&self, d: usize, n: f64) -> f64 {
        match &self.shape {
            BodyShape::Sphere { radius } if d == 3 => 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3),
            BodyShape::Sphere { radius } => std::f64::consts::PI * radius * radius,
            BodyShape::Points { offsets, .. } => offsets.len() as f64 / n,
        }
    }
}

/// The volume of the spheres among `bodies` (in 2D, their discs' area), which the
/// fluid does not fill.
pub fn sphere_volume(bodies: &[BodyConfig], d: usize) -> f64 {
    bodies
        .iter()
        .filter(|b| b.shape.as_deref().unwrap_or("sphere") == "sphere")
        .filter_map(|b| b.radius.filter(|r| *r > 0.0 && r.is_finite()))
        .map(|r| {
            if d == 3 {
                4.0 / 3.0 * std::f64::consts::PI * r.powi(3)
            } else {
                std::f64::consts::PI * r * r
            }
        })
        .sum()
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// What the checks of the bodies need from the rest of the configuration.
pub(super) struct Context<'a> {
    pub dimension: usize,
    pub box_lengths: &'a [f64],
    pub periodic: &'a [bool; 3],
    pub types: &'a [TypeConfig],
    pub counts: &'a [usize],
    /// `(type a, type b, cutoff)` of every `[[pairs]]` entry.
    pub cutoffs: &'a [(usize, usize, f64)],
    pub walls: &'a [WallSpec],
    pub number_density: f64,
    pub sheared: bool,
    /// Where the particles come from: "random", "generated" or "file".
    pub initial_kind: &'a str,
}

/// Read a file of constituent offsets.
fn read_offsets(key: &str, path: &str, d: usize) -> Result<Vec<[f64; 3]>, ConfigError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| ConfigError(format!("{key}.file = \"{path}\": cannot read it: {e}")))?;
    let mut out = vec![];
    for (k, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let words: Vec<&str> = line.split_whitespace().collect();
        let values: Result<Vec<f64>, _> = words.iter().map(|w| w.parse::<f64>()).collect();
        match values {
            Ok(v) if v.len() == d && v.iter().all(|x| x.is_finite()) => {
                let mut p = [0.0; 3];
                p[..d].copy_from_slice(&v);
                out.push(p);
            }
            _ => {
                return err(format!(
                    "{key}.file = \"{path}\", line {}: \"{line}\" is not {d} numbers (the constituent's position \
                     relative to the body's centre)",
                    k + 1
                ))
            }
        }
    }
    if out.len() < 2 {
        return err(format!(
            "{key}.file = \"{path}\" holds {} constituents: a body needs at least two",
            out.len()
        ));
    }
    Ok(out)
}

/// Check the bodies and resolve them.
pub(super) fn resolve(
    bodies: &[BodyConfig],
    contact: Option<&BodyContactConfig>,
    c: &Context<'_>,
) -> Result<(Vec<BodyPlan>, Option<Repulsion>), ConfigError> {
    let repulsion = match contact {
        None => None,
        Some(k) => {
            if bodies.is_empty() {
                return err("[body_contact] is given but there are no [[bodies]]");
            }
            positive("body_contact.strength", k.strength)?;
            positive("body_contact.range", k.range)?;
            Some(Repulsion {
                strength: k.strength,
                range: k.range,
            })
        }
    };
    if bodies.is_empty() {
        return Ok((vec![], None));
    }
    let d = c.dimension;
    if c.sheared {
        return err(
            "[[bodies]] and flow.shear_rate do not combine yet (bodies across the Lees–Edwards boundary): shear a \
             suspension between moving [[walls]]",
        );
    }
    if c.initial_kind == "generated" {
        return err(
            "[[bodies]] need the default random initial state (no [initial] lattice or regions), which places the \
             fluid outside them, or a state read from a file",
        );
    }
    let wall_types: Vec<usize> = c.walls.iter().map(|w| w.type_index).collect();
    let mut out: Vec<BodyPlan> = vec![];
    for (k, b) in bodies.iter().enumerate() {
        let key = format!("bodies[{k}]");
        let (t, reach) = super::walls::solid_type(&key, &b.type_name, "body", c.types, c.counts, c.cutoffs)?;
        if wall_types.contains(&t) {
            return err(format!(
                "{key}.type = \"{}\" is also a wall's type: give bodies a type of their own",
                b.type_name
            ));
        }
        let centre = vector(&format!("{key}.center"), &b.center, d)?;
        let velocity = match &b.velocity {
            Some(v) => vector(&format!("{key}.velocity"), v, d)?,
            None => [0.0; 3],
        };
        let angular_velocity = match &b.angular_velocity {
            None => [0.0; 3],
            Some(w) if d == 3 => vector(&format!("{key}.angular_velocity"), w, 3)?,
            Some(w) if w.len() == 1 && w[0].is_finite() => [0.0, 0.0, w[0]],
            Some(w) => {
                return err(format!(
                    "{key}.angular_velocity = {w:?}: in 2D give one finite component (about z)"
                ))
            }
        };
        let fixed = b.fixed.unwrap_or(false);
        if fixed && (velocity != [0.0; 3] || angular_velocity != [0.0; 3]) {
            return err(format!("{key}: a fixed body has no velocity or angular velocity"));
        }
        let shape = match b.shape.as_deref().unwrap_or("sphere") {
            "sphere" => {
                if b.file.is_some() || b.contact_radius.is_some() {
                    return err(format!("{key}: file and contact_radius apply to shape = \"file\" only"));
                }
                let Some(radius) = b.radius else {
                    return err(format!("{key}: a sphere needs a radius"));
                };
                positive(&format!("{key}.radius"), radius)?;
                if (radius.powi(d as i32) * c.number_density) < 2.0 {
                    return err(format!(
                        "{key}.radius = {radius}: a sphere this small holds fewer than two constituents at the \
                         fluid's density {}",
                        c.number_density
                    ));
                }
                BodyShape::Sphere { radius }
            }
            "file" => {
                if b.radius.is_some() {
                    return err(format!("{key}.radius applies to shape = \"sphere\" only"));
                }
                let Some(path) = &b.file else {
                    return err(format!("{key}: shape = \"file\" needs file = \"...\""));
                };
                let offsets = read_offsets(&key, path, d)?;
                let contact_radius = match b.contact_radius {
                    Some(r) => {
                        positive(&format!("{key}.contact_radius"), r)?;
                        r
                    }
                    None if d == 3 => (3.0 / (4.0 * std::f64::consts::PI * c.number_density)).cbrt(),
                    None => (1.0 / (std::f64::consts::PI * c.number_density)).sqrt(),
                };
                if contact_radius >= reach {
                    return err(format!(
                        "{key}.contact_radius = {contact_radius} is not below the cutoff of the body's type ({reach})"
                    ));
                }
                BodyShape::Points {
                    offsets,
                    contact_radius,
                }
            }
            other => {
                return err(format!(
                    "{key}.shape = \"{other}\": allowed are \"sphere\" (default) and \"file\""
                ))
            }
        };
        let plan = BodyPlan {
            shape,
            type_index: t,
            centre,
            velocity,
            angular_velocity,
            fixed,
        };
        let extent = plan.extent();
        for (w, spec) in c.walls.iter().enumerate() {
            let gap = -spec.shape.depth(centre) - extent;
            if gap < 0.0 {
                return err(format!(
                    "{key}: the body (centre {:?}, radius {extent:.3}) crosses walls[{w}]: start it clear of the wall",
                    &centre[..d]
                ));
            }
        }
        for a in 0..d {
            let l = c.box_lengths[a];
            if c.periodic[a] && (4.0 * extent > l || 2.0 * (extent + reach) > l) {
                return err(format!(
                    "{key}: the body (radius {extent:.3}) is larger than half the box along {} ({l}): its diameter \
                     must be at most half the box, and its radius with the cutoff ({reach}) below half the box, so \
                     that a fluid particle meets one image of it; use a larger box",
                    ["x", "y", "z"][a]
                ));
            }
            if !c.periodic[a] && (centre[a] - extent < 0.0 || centre[a] + extent > l) {
                return err(format!(
                    "{key}: the body (centre {} along {}, radius {extent:.3}) crosses the open box face along {} \
                     (0 to {l})",
                    centre[a],
                    ["x", "y", "z"][a],
                    ["x", "y", "z"][a]
                ));
            }
        }
        if !c.walls.is_empty() && !fixed && repulsion.is_none() {
            return err(format!(
                "{key}: a body that moves between [[walls]] needs [body_contact] (strength, range), the repulsion \
                 that keeps it off the walls"
            ));
        }
        for (j, o) in out.iter().enumerate() {
            let mut dist2 = 0.0;
            for a in 0..d {
                let mut x = centre[a] - o.centre[a];
                if c.periodic[a] {
                    let l = c.box_lengths[a];
                    x -= l * (x / l).round();
                }
                dist2 += x * x;
            }
            let dist: f64 = f64::sqrt(dist2);
            if dist < extent + o.extent() {
                return err(format!(
                    "{key} and bodies[{j}] overlap: their centres are {dist:.3} apart, closer than the sum of their \
                     radii ({:.3})",
                    extent + o.extent()
                ));
            }
        }
        out.push(plan);
    }
    Ok((out, repulsion))
}
