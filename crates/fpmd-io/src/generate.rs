//! Generated initial states: particles on a lattice, and types placed by region.
//!
//! A lattice (`lattice = "sc"` or `"fcc"`; in 2D the square lattice and its centred
//! form) has n_k cells along each axis, the fewest with cells as near the cube of the
//! configured density's spacing as the box allows, and so at least N sites; the N
//! particles take N of them spread evenly over the site order (site ⌊k S / N⌋ for the
//! k-th of N particles among S sites), so an N that fills no lattice exactly leaves
//! evenly scattered holes. Regions (`[[initial.regions]]`: slabs, spheres, boxes;
//! spheres see periodic images) give each particle inside them their type, the last
//! region that holds it winning; the others take `initial.type` (default: the first
//! type). Velocities and spins are Maxwell–Boltzmann at kT from the streams and keys of
//! [`fpmd_core::state::initial::random_particles`], with the centre-of-mass velocity removed
//! (then, under shear, the streaming profile added): only where the particles are and
//! which type they have differ from a random start.

use crate::config::ConfigError;
use fpmd_core::boundary::SimBox;
use fpmd_core::math::Dim;
use fpmd_core::model::Model;
use fpmd_core::rng::{Rng, Stream};
use fpmd_core::state::initial::{add_streaming_profile, remove_drift, thermal_spin, thermal_velocity, InitialState};
use fpmd_core::state::Particles;
use serde::{Deserialize, Serialize};

/// `[[initial.regions]]`: a shape and the type of the particles inside it.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RegionConfig {
    /// The type of the particles inside.
    #[serde(rename = "type")]
    pub type_name: String,
    /// `{ axis = "y", from = 0.0, to = 2.0 }`: from ≤ x_axis < to.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slab: Option<SlabConfig>,
    /// `{ center = [..], radius = r }`: within r of the centre (nearest image).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sphere: Option<SphereConfig>,
    /// `{ lower = [..], upper = [..] }`: lower ≤ x < upper on every axis.
    #[serde(rename = "box", default, skip_serializing_if = "Option::is_none")]
    pub block: Option<BlockConfig>,
}

/// A slab across one axis.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SlabConfig {
    /// "x", "y" or "z".
    pub axis: String,
    /// Lower bound.
    pub from: f64,
    /// Upper bound.
    pub to: f64,
}

/// A sphere (a disc in 2D).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SphereConfig {
    /// The centre, one coordinate per dimension.
    pub center: Vec<f64>,
    /// The radius.
    pub radius: f64,
}

/// An axis-aligned box.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BlockConfig {
    /// The lower corner.
    pub lower: Vec<f64>,
    /// The upper corner.
    pub upper: Vec<f64>,
}

/// A resolved region shape.
#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    /// from ≤ x[axis] < to.
    Slab {
        /// The axis.
        axis: usize,
        /// Lower bound.
        from: f64,
        /// Upper bound.
        to: f64,
    },
    /// |x − centre| ≤ radius, nearest image along periodic axes.
    Sphere {
        /// The centre.
        center: [f64; 3],
        /// The radius.
        radius: f64,
    },
    /// lower ≤ x < upper.
    Block {
        /// Lower corner.
        lower: [f64; 3],
        /// Upper corner.
        upper: [f64; 3],
    },
}

impl Shape {
    /// Whether `x` lies inside, in a box of `lengths` periodic along `periodic`.
    pub fn contains(&self, x: &[f64; 3], d: usize, lengths: &[f64], periodic: &[bool; 3]) -> bool {
        match self {
            Shape::Slab { axis, from, to } => (*from..*to).contains(&x[*axis]),
            Shape::Sphere { center, radius } => {
                let mut r2 = 0.0;
                for k in 0..d {
                    let mut dx = x[k] - center[k];
                    if periodic[k] {
                        dx -= lengths[k] * (dx / lengths[k]).round();
                    }
                    r2 += dx * dx;
                }
                r2 <= radius * radius
            }
            Shape::Block { lower, upper } => (0..d).all(|k| (lower[k]..upper[k]).contains(&x[k])),
        }
    }
}

/// The lattices.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Lattice {
    /// Simple cubic (square in 2D).
    Sc,
    /// Face-centred cubic (centred square in 2D).
    Fcc,
}

impl Lattice {
    /// The sites of one cell, in cell units.
    fn basis(self, d: usize) -> Vec<[f64; 3]> {
        match (self, d) {
            (Lattice::Sc, _) => vec![[0.0; 3]],
            (Lattice::Fcc, 2) => vec![[0.0; 3], [0.5, 0.5, 0.0]],
            (Lattice::Fcc, _) => vec![[0.0; 3], [0.5, 0.5, 0.0], [0.5, 0.0, 0.5], [0.0, 0.5, 0.5]],
        }
    }
}

/// The resolved generation plan.
#[derive(Clone, Debug, PartialEq)]
pub struct GenSpec {
    /// A lattice, or random positions.
    pub lattice: Option<Lattice>,
    /// Regions and their types, in order (the last that holds a particle wins).
    pub regions: Vec<(usize, Shape)>,
    /// The type outside every region.
    pub fill: usize,
}

/// Resolve the regions of `[initial]` for `types` in `d` dimensions.
pub fn resolve_regions(
    regions: &[RegionConfig],
    names: &[String],
    d: usize,
) -> Result<Vec<(usize, Shape)>, ConfigError> {
    let e = |m: String| Err(ConfigError(m));
    let mut out = vec![];
    for (k, r) in regions.iter().enumerate() {
        let key = format!("initial.regions[{k}]");
        let Some(t) = names.iter().position(|n| *n == r.type_name) else {
            return e(format!(
                "{key}.type = \"{}\" is not a type; the types are {names:?}",
                r.type_name
            ));
        };
        let finite = |v: &[f64], what: &str| -> Result<[f64; 3], ConfigError> {
            if v.len() != d || v.iter().any(|x| !x.is_finite()) {
                return Err(ConfigError(format!(
                    "{key}.{what} = {v:?}: give {d} finite numbers, one per dimension"
                )));
            }
            let mut a = [0.0; 3];
            a[..d].copy_from_slice(v);
            Ok(a)
        };
        let shape = match (&r.slab, &r.sphere, &r.block) {
            (Some(s), None, None) => {
                let axis = match s.axis.as_str() {
                    "x" => 0,
                    "y" => 1,
                    "z" if d == 3 => 2,
                    other => {
                        return e(format!(
                            "{key}.slab.axis = \"{other}\": allowed are the axes of a {d}D box"
                        ))
                    }
                };
                if !(s.from.is_finite() && s.to.is_finite() && s.from < s.to) {
                    return e(format!("{key}.slab: from = {} must be below to = {}", s.from, s.to));
                }
                Shape::Slab {
                    axis,
                    from: s.from,
                    to: s.to,
                }
            }
            (None, Some(s), None) => {
                if !(s.radius > 0.0 && s.radius.is_finite()) {
                    return e(format!(
                        "{key}.sphere.radius = {}: must be a finite number > 0",
                        s.radius
                    ));
                }
                Shape::Sphere {
                    center: finite(&s.center, "sphere.center")?,
                    radius: s.radius,
                }
            }
            (None, None, Some(b)) => {
                let lower = finite(&b.lower, "box.lower")?;
                let upper = finite(&b.upper, "box.upper")?;
                if (0..d).any(|a| lower[a] >= upper[a]) {
                    return e(format!(
                        "{key}.box: lower = {:?} must be below upper = {:?} on every axis",
                        b.lower, b.upper
                    ));
                }
                Shape::Block { lower, upper }
            }
            _ => return e(format!("{key}: give exactly one shape: slab, sphere or box")),
        };
        out.push((t, shape));
    }
    Ok(out)
}

/// The positions of `n` particles (x, y, z; z = 0 in 2D): on `lattice`, else at the
/// random places of [`fpmd_core::state::initial::random_particles`] for `seed`.
pub fn positions(lattice: Option<Lattice>, lengths: &[f64], n: usize, seed: u64) -> Vec<[f64; 3]> {
    let d = lengths.len();
    let Some(lattice) = lattice else {
        let rng = Rng::new(seed, Stream::InitialPositions);
        return (0..n)
            .map(|i| {
                let u = rng.particle_uniforms(0, 0, 0, i as u32);
                let mut x = [0.0; 3];
                for k in 0..d {
                    x[k] = u[k] * lengths[k];
                }
                x
            })
            .collect();
    };
    let basis = lattice.basis(d);
    let volume: f64 = lengths.iter().product();
    let spacing = (volume * basis.len() as f64 / n.max(1) as f64).powf(1.0 / d as f64);
    let cells: Vec<usize> = lengths
        .iter()
        .map(|l| ((l / spacing).round() as usize).max(1))
        .collect();
    let mut cells = cells;
    // At least n sites: grow the axis whose cells are longest.
    while cells.iter().product::<usize>() * basis.len() < n {
        let k = (0..d)
            .max_by(|&a, &b| (lengths[a] / cells[a] as f64).total_cmp(&(lengths[b] / cells[b] as f64)))
            .unwrap_or(0);
        cells[k] += 1;
    }
    let sites = cells.iter().product::<usize>() * basis.len();
    (0..n)
        .map(|k| {
            let s = (k as u128 * sites as u128 / n as u128) as usize;
            let (mut cell, b) = (s / basis.len(), s % basis.len());
            let mut x = [0.0; 3];
            for a in 0..d {
                let c = cell % cells[a];
                cell /= cells[a];
                // A quarter cell in from the walls keeps sites off open boundaries.
                x[a] = (c as f64 + basis[b][a] + 0.25) * lengths[a] / cells[a] as f64;
            }
            x
        })
        .collect()
}

/// The type of each particle: by region, or (without regions) `counts[t]` of type t in
/// tag order, as a random start assigns them.
pub fn types(spec: &GenSpec, x: &[[f64; 3]], lengths: &[f64], periodic: &[bool; 3], counts: &[usize]) -> Vec<u32> {
    let d = lengths.len();
    if spec.regions.is_empty() {
        let mut out = Vec::with_capacity(x.len());
        for (t, &c) in counts.iter().enumerate() {
            out.extend(std::iter::repeat_n(t as u32, c));
        }
        return out;
    }
    x.iter()
        .map(|p| {
            let mut t = spec.fill;
            for (rt, shape) in &spec.regions {
                if shape.contains(p, d, lengths, periodic) {
                    t = *rt;
                }
            }
            t as u32
        })
        .collect()
}

/// The particle count of each of `ntypes` types that regions give.
pub fn region_counts(types: &[u32], ntypes: usize) -> Vec<usize> {
    let mut c = vec![0; ntypes];
    for &t in types {
        c[t as usize] += 1;
    }
    c
}

/// A generated state ([`GenSpec`]) as an [`InitialState`].
pub struct Generated {
    /// What to generate.
    pub spec: GenSpec,
    /// The run's seed.
    pub seed: u64,
}

impl<D: Dim> InitialState<D> for Generated {
    fn particles(&self, model: &Model, sim_box: &SimBox<D>, counts: &[usize]) -> Result<Particles<D>, String> {
        let lengths: Vec<f64> = (0..D::D).map(|k| sim_box.lengths[k]).collect();
        let n: usize = counts.iter().sum();
        let x = positions(self.spec.lattice, &lengths, n, self.seed);
        let t = types(&self.spec, &x, &lengths, &sim_box.periodic, counts);
        let have = region_counts(&t, counts.len());
        if have != counts {
            return Err(format!(
                "initial.regions place {have:?} particles of the types, the configuration counts {counts:?}"
            ));
        }
        let mut p = Particles::<D>::new(n);
        for i in 0..n {
            p.positions[i] = D::vector_from_xyz(x[i]);
            p.types[i] = t[i];
        }
        thermalise(&mut p, model, sim_box, self.seed);
        Ok(p)
    }
}

/// Maxwell–Boltzmann velocities and spins at kT, by the streams and keys of
/// [`fpmd_core::state::initial::random_particles`]; no centre-of-mass velocity; the streaming
/// profile under shear.
pub fn thermalise<D: Dim>(p: &mut Particles<D>, model: &Model, sim_box: &SimBox<D>, seed: u64) {
    let vel_rng = Rng::new(seed, Stream::InitialVelocities);
    for i in 0..p.len() {
        let tag = i as u32;
        let ty = &model.types[p.types[i] as usize];
        p.velocities[i] = thermal_velocity::<D>(&vel_rng, model.kt, ty.mass, tag);
        if let Some(inertia) = ty.inertia {
            p.spins[i] = thermal_spin::<D>(&vel_rng, model.kt, inertia, tag);
        }
    }
    remove_drift(model, p);
    add_streaming_profile(sim_box, p);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_fcc_lattice_that_fits_exactly_is_a_perfect_one() {
        // 4 × 3³ = 108 sites in a box of 3 cells of 2.
        let x = positions(Some(Lattice::Fcc), &[6.0, 6.0, 6.0], 108, 0);
        let mut nearest = f64::INFINITY;
        for i in 0..x.len() {
            for j in 0..i {
                let mut r2 = 0.0;
                for k in 0..3 {
                    let mut dx = x[i][k] - x[j][k];
                    dx -= 6.0 * (dx / 6.0).round();
                    r2 += dx * dx;
                }
                nearest = nearest.min(r2.sqrt());
            }
        }
        // fcc: nearest neighbours at a / √2.
        assert!((nearest - 2.0 / 2f64.sqrt()).abs() < 1e-12, "{nearest}");
        assert!(x.iter().all(|p| p.iter().all(|&c| (0.0..6.0).contains(&c))));
    }

    #[test]
    fn regions_place_types_and_spheres_see_images() {
        let names = vec!["fluid".to_string(), "drop".to_string(), "wall".to_string()];
        let regions = vec![
            RegionConfig {
                type_name: "drop".into(),
                slab: None,
                sphere: Some(SphereConfig {
                    center: vec![0.0, 0.0],
                    radius: 1.0,
                }),
                block: None,
            },
            RegionConfig {
                type_name: "wall".into(),
                slab: Some(SlabConfig {
                    axis: "y".into(),
                    from: 4.0,
                    to: 5.0,
                }),
                sphere: None,
                block: None,
            },
        ];
        let r = resolve_regions(&regions, &names, 2).unwrap();
        let spec = GenSpec {
            lattice: Some(Lattice::Sc),
            regions: r,
            fill: 0,
        };
        let x = vec![[9.5, 0.5, 0.0], [5.0, 2.0, 0.0], [9.5, 4.5, 0.0]];
        let t = types(&spec, &x, &[10.0, 10.0], &[true, true, true], &[]);
        // The first is within 1 of (0, 0) through the periodic image; the third is in
        // the slab only.
        assert_eq!(t, vec![1, 0, 2]);
        let bad = vec![RegionConfig {
            type_name: "glass".into(),
            ..regions[0].clone()
        }];
        let err = resolve_regions(&bad, &names, 2).unwrap_err().0;
        assert!(
            err.starts_with("initial.regions[0].type = \"glass\" is not a type"),
            "{err}"
        );
    }
}
