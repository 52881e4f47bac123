//! Solid walls: frozen particles acting through the pair forces, and the bounce-back
//! of a fluid particle that crosses a wall's surface (docs/model.md §9).
//!
//! A wall is a [`Shape`] (its signed distance), a velocity along its surface and a
//! particle type. The solid next to the surface, at least one cutoff thick, is filled
//! with frozen particles at the fluid's number density, cut from an equilibrated
//! block of the fluid ([`structure`], the default) or at uniformly random positions
//! (both a fixed function of the seed): they are never integrated, move rigidly with
//! the wall's velocity and have zero spin. They are not in [`crate::state::Particles`]:
//! they are partners only, kept in a cell grid of their own in the frame that moves
//! with the wall, so that pairs of two frozen particles are never looked at and a run
//! without walls has no branch for them. Each fluid particle within a cutoff of a
//! surface gets the force and torque of every frozen particle within the cutoff from
//! [`crate::model::pair_force`], the pair evaluator of the pair loop, with the type
//! pair's [[pairs]] model and the pair noise keyed by the two tags (frozen particles
//! are tagged after the fluid's): friction and noise at the wall obey the
//! fluctuation–dissipation theorem as between fluid particles.
//!
//! After each drift, a fluid particle found inside a wall is bounced back: its path
//! is followed to the surface and back with the velocity reversed relative to the
//! wall's, `v' = 2 v_w − v`, and its spin reversed, `ω' = −ω` (the wall's spin is
//! zero), so that its contact velocity relative to the wall is reversed as a whole.
//! The impulse of each bounce is part of that wall's force on the fluid.

pub mod shape;
pub mod structure;

pub use shape::Shape;

use crate::exact::{ExactSum, ExactVirial};
use crate::forces::term::{ForceTerm, TermInput};
use crate::math::{Dim, VectorOps};
use crate::model::{pair_force, pair_torque, Model, PairModel};
use crate::rng::{Rng, Stream};
use crate::threads::CHUNK;
use rayon::prelude::*;
use std::sync::Mutex;

/// The cuts of an equilibrated block tried for each wall
/// ([`structure::most_even`]).
const CUTS: usize = 32;

/// The layers under a surface, over one cutoff, that [`structure::most_even`] evens.
const LAYERS: usize = 4;

/// One wall as configured.
#[derive(Clone, Debug, PartialEq)]
pub struct WallSpec {
    /// Its shape.
    pub shape: Shape,
    /// Its velocity (along its surface), `[x, y, z]`.
    pub velocity: [f64; 3],
    /// The type of its frozen particles.
    pub type_index: usize,
    /// How deep the frozen particles fill the solid (at least the longest cutoff of
    /// its type).
    pub thickness: f64,
    /// Where its frozen particles sit.
    pub structure: Structure,
}

/// Where a wall's frozen particles sit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Structure {
    /// Cut from an equilibrated periodic block of the fluid of this type
    /// ([`structure::equilibrated_block`]), tiled over the solid.
    Equilibrated {
        /// The fluid type whose self pair the block's run simulates.
        fluid_type: usize,
    },
    /// At uniformly random positions (an ideal gas).
    Random,
}

/// The frozen particles of one wall, sorted into a cell grid in the wall's frame.
#[derive(Clone, Debug)]
struct Frozen {
    /// The grid's lower corner and cell sizes, and cells per axis (1 along the axes
    /// of dimension D and beyond).
    lower: [f64; 3],
    cell: [f64; 3],
    cells: [usize; 3],
    /// Whether each axis wraps (the periodic axes of the box).
    periodic: [bool; 3],
    lengths: [f64; 3],
    /// `start[c]..start[c + 1]` are the particles of cell c.
    start: Vec<u32>,
    positions: Vec<[f64; 3]>,
    tags: Vec<u32>,
}

impl Frozen {
    fn new(
        points: Vec<[f64; 3]>,
        first_tag: u32,
        lower: [f64; 3],
        upper: [f64; 3],
        cutoff: f64,
        box_: &BoxInfo,
    ) -> Self {
        let mut cell = [1.0; 3];
        let mut cells = [1usize; 3];
        let mut lo = lower;
        for a in 0..box_.d {
            if box_.periodic[a] {
                lo[a] = 0.0;
                let n = (box_.lengths[a] / cutoff).floor() as usize;
                // Fewer than three cells would visit a cell twice among the neighbours.
                cells[a] = if n >= 3 { n } else { 1 };
                cell[a] = box_.lengths[a] / cells[a] as f64;
            } else {
                // Cells at least a cutoff wide, so that the neighbours reach every partner.
                let n = ((upper[a] - lower[a]) / cutoff).floor().max(1.0) as usize;
                cells[a] = n;
                cell[a] = ((upper[a] - lower[a]) / n as f64).max(cutoff);
            }
        }
        let mut f = Frozen {
            lower: lo,
            cell,
            cells,
            periodic: box_.periodic,
            lengths: box_.lengths,
            start: vec![],
            positions: vec![],
            tags: vec![],
        };
        let total = cells[0] * cells[1] * cells[2];
        let of: Vec<usize> = points.iter().map(|p| f.cell_of(p)).collect();
        let mut count = vec![0u32; total + 1];
        for &c in &of {
            count[c + 1] += 1;
        }
        for c in 0..total {
            count[c + 1] += count[c];
        }
        let mut next = count.clone();
        let mut positions = vec![[0.0; 3]; points.len()];
        let mut tags = vec![0; points.len()];
        for (k, (p, &c)) in points.iter().zip(&of).enumerate() {
            let at = next[c] as usize;
            positions[at] = *p;
            tags[at] = first_tag + k as u32;
            next[c] += 1;
        }
        f.start = count;
        f.positions = positions;
        f.tags = tags;
        f
    }

    fn index(&self, x: &[f64; 3], a: usize) -> isize {
        ((x[a] - self.lower[a]) / self.cell[a]).floor() as isize
    }

    fn cell_of(&self, x: &[f64; 3]) -> usize {
        let mut c = 0;
        for a in (0..3).rev() {
            let k = self.index(x, a).clamp(0, self.cells[a] as isize - 1) as usize;
            c = c * self.cells[a] + k;
        }
        c
    }

    /// Call `f(separation q − p_j, tag_j)` for every frozen particle j in the cells
    /// around the point `q` (wall frame), the separation taken to the nearest image
    /// along the periodic axes; in a fixed order.
    #[inline]
    fn around(&self, q: &[f64; 3], mut f: impl FnMut([f64; 3], u32)) {
        let mut range = [(0isize, 0isize); 3];
        for a in 0..3 {
            let n = self.cells[a] as isize;
            if n == 1 {
                range[a] = (0, 0);
            } else {
                let k = self.index(q, a);
                range[a] = (k - 1, k + 1);
            }
        }
        for kz in range[2].0..=range[2].1 {
            let Some(cz) = self.wrap_index(kz, 2) else { continue };
            for ky in range[1].0..=range[1].1 {
                let Some(cy) = self.wrap_index(ky, 1) else { continue };
                for kx in range[0].0..=range[0].1 {
                    let Some(cx) = self.wrap_index(kx, 0) else { continue };
                    let c = (cz * self.cells[1] + cy) * self.cells[0] + cx;
                    for j in self.start[c] as usize..self.start[c + 1] as usize {
                        let p = &self.positions[j];
                        let mut d = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
                        for a in 0..3 {
                            if self.periodic[a] {
                                let l = self.lengths[a];
                                if d[a] > 0.5 * l {
                                    d[a] -= l;
                                } else if d[a] < -0.5 * l {
                                    d[a] += l;
                                }
                            }
                        }
                        f(d, self.tags[j]);
                    }
                }
            }
        }
    }

    fn wrap_index(&self, k: isize, a: usize) -> Option<usize> {
        let n = self.cells[a] as isize;
        if self.periodic[a] && n > 1 {
            Some(k.rem_euclid(n) as usize)
        } else if (0..n).contains(&k) {
            Some(k as usize)
        } else {
            None
        }
    }
}

#[derive(Clone, Copy, Debug)]
struct BoxInfo {
    d: usize,
    lengths: [f64; 3],
    periodic: [bool; 3],
}

/// What the walls report at one step ([`crate::observe::Thermo::walls`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WallReport {
    /// Each wall's force on the fluid: its pair forces at the last evaluation plus the
    /// impulse of the last step's bounces divided by dt, `[x, y, z]`.
    pub forces: Vec<[f64; 3]>,
    /// The number of fluid particles inside a wall now (0 unless something is wrong).
    pub inside: u64,
}

/// The walls of a system: the force term of their frozen particles and the bounce-back.
pub struct Walls<D: Dim> {
    specs: Vec<WallSpec>,
    frozen: Vec<Frozen>,
    /// `pairs[w][t]`: the model of fluid type t with wall w's type.
    pairs: Vec<Vec<PairModel>>,
    /// The longest cutoff of each wall's type.
    reach: Vec<f64>,
    box_: BoxInfo,
    timestep: f64,
    masses: Vec<f64>,
    torques: bool,
    /// The pair forces of the last evaluation on the fluid, per wall.
    forces: Mutex<Vec<[f64; 3]>>,
    /// The impulse of the bounces of the last drift, per wall.
    impulses: Mutex<Vec<[f64; 3]>>,
    /// The number of bounces since the walls were made.
    bounces: Mutex<u64>,
    _d: std::marker::PhantomData<D>,
}

/// The box around a wall's solid, `(lower, upper)`: a slab beyond a plane, the square
/// around a cylinder's shell (over the whole box along the other axes).
fn region(shape: &Shape, thickness: f64, lengths: [f64; 3]) -> ([f64; 3], [f64; 3]) {
    let mut lo = [0.0; 3];
    let mut hi = lengths;
    match *shape {
        Shape::Plane { axis, upper, position } => {
            if upper {
                lo[axis] = position;
                hi[axis] = position + thickness;
            } else {
                lo[axis] = position - thickness;
                hi[axis] = position;
            }
        }
        Shape::Cylinder { axis, center, radius } => {
            let [a, b] = shape::across(axis);
            let outer = radius + thickness;
            lo[a] = center[0] - outer;
            hi[a] = center[0] + outer;
            lo[b] = center[1] - outer;
            hi[b] = center[1] + outer;
        }
    }
    (lo, hi)
}

/// `number_density · V` points at uniformly random positions in wall `w`'s solid
/// (volume V), each from its own draw of `rng`.
fn random_points(
    shape: &Shape,
    thickness: f64,
    lengths: [f64; 3],
    d: usize,
    number_density: f64,
    rng: &Rng,
    w: usize,
) -> Vec<[f64; 3]> {
    let (lower, upper) = region(shape, thickness, lengths);
    let volume = match *shape {
        Shape::Plane { .. } => (0..d).map(|a| upper[a] - lower[a]).product(),
        Shape::Cylinder { axis, radius, .. } => {
            let outer = radius + thickness;
            std::f64::consts::PI * (outer * outer - radius * radius) * lengths[axis]
        }
    };
    let count = (number_density * volume).round() as usize;
    (0..count)
        .map(|k| {
            let u = rng.particle_uniforms(w as u64, 0, 0, k as u32);
            let mut p = [0.0; 3];
            match *shape {
                Shape::Plane { .. } => {
                    for a in 0..d {
                        p[a] = lower[a] + u[a] * (upper[a] - lower[a]);
                    }
                }
                Shape::Cylinder { axis, center, radius } => {
                    let [a, b] = shape::across(axis);
                    let outer = radius + thickness;
                    let r = (radius * radius + u[0] * (outer * outer - radius * radius)).sqrt();
                    let phi = 2.0 * std::f64::consts::PI * u[1];
                    p[a] = center[0] + r * phi.cos();
                    p[b] = center[1] + r * phi.sin();
                    p[axis] = u[2] * lengths[axis];
                }
            }
            p
        })
        .collect()
}

/// Three exact sums.
type Sum3 = [ExactSum; 3];

fn merge3(a: &mut Sum3, b: &Sum3) {
    for k in 0..3 {
        a[k].merge(b[k]);
    }
}

impl<D: Dim> Walls<D> {
    /// The walls `specs` of a box of the given lengths and periodic axes, with
    /// frozen particles at `number_density`, tagged from `first_tag` on (the number
    /// of fluid particles), drawn from `seed`. The caller has checked the
    /// configuration (`fpmd_io::config`): surfaces inside the box, wall types with
    /// their pairs, velocities along periodic axes. An error says why the run that
    /// equilibrates a wall's block of fluid failed ([`structure::equilibrated_block`]).
    pub fn new(
        specs: Vec<WallSpec>,
        model: &Model,
        lengths: [f64; 3],
        periodic: [bool; 3],
        number_density: f64,
        first_tag: u32,
        (seed, timestep): (u64, f64),
    ) -> Result<Self, String> {
        let d = model.dimension;
        // Only the first D axes exist (in 2D, z is no axis, neither periodic nor open).
        let box_ = BoxInfo {
            d,
            lengths,
            periodic: std::array::from_fn(|a| a < d && periodic[a]),
        };
        let rng = Rng::new(seed, Stream::WallParticles);
        let mut tag = first_tag;
        let mut frozen = vec![];
        let mut pairs = vec![];
        let mut reach = vec![];
        for (w, s) in specs.iter().enumerate() {
            let ps: Vec<PairModel> = (0..model.ntypes())
                .map(|t| model.pair(t, s.type_index).clone())
                .collect();
            let cutoff = ps.iter().map(|p| p.cutoff).fold(0.0, f64::max);
            let (lower, upper) = region(&s.shape, s.thickness, lengths);
            let points = match s.structure {
                Structure::Random => random_points(&s.shape, s.thickness, lengths, d, number_density, &rng, w),
                Structure::Equilibrated { fluid_type } => {
                    let own = model.pair(fluid_type, fluid_type).cutoff;
                    let edges = structure::block_lengths(lengths, box_.periodic, own, d);
                    // The block's run has a seed of its own, a fixed draw of the
                    // walls' stream for this wall.
                    let b = rng.block([w as u32, 1, 0, 0]);
                    let block_seed = ((b[1] as u64 & 0x00ff_ffff) << 32) | b[0] as u64;
                    let block =
                        structure::equilibrated_block(model, fluid_type, number_density, edges, block_seed, timestep)?;
                    let fill = |shift: [f64; 3]| {
                        let b = structure::shifted(&block, edges, shift, d);
                        match s.shape {
                            Shape::Plane { axis, upper, position } => {
                                structure::fill_slab(&b, edges, (axis, upper, position), s.thickness, lengths, d)
                            }
                            Shape::Cylinder { axis, center, radius } => {
                                structure::fill_shell(&b, edges, (axis, center, radius), s.thickness, lengths[axis])
                            }
                        }
                    };
                    // Cuts of the block at CUTS shifts along the normal (a plane) or
                    // across the axis (a pipe); the one with the most even layers under
                    // the surface.
                    let shifts: Vec<[f64; 3]> = (0..CUTS)
                        .map(|k| {
                            let f = k as f64 / CUTS as f64;
                            let mut v = [0.0; 3];
                            match s.shape {
                                Shape::Plane { axis, .. } => v[axis] = f * edges[axis],
                                Shape::Cylinder { axis, .. } => {
                                    let [a, b] = shape::across(axis);
                                    // A lattice of shifts over the block's face, 8 × 4.
                                    v[a] = (k % 8) as f64 / 8.0 * edges[a];
                                    v[b] = (k / 8) as f64 / 4.0 * edges[b];
                                }
                            }
                            v
                        })
                        .collect();
                    let fills: Vec<Vec<[f64; 3]>> = shifts.iter().map(|&v| fill(v)).collect();
                    let volume = |d1: f64, d2: f64| match s.shape {
                        Shape::Plane { axis, .. } => {
                            (d2 - d1) * (0..d).filter(|&a| a != axis).map(|a| lengths[a]).product::<f64>()
                        }
                        Shape::Cylinder { axis, radius, .. } => {
                            std::f64::consts::PI * ((radius + d2).powi(2) - (radius + d1).powi(2)) * lengths[axis]
                        }
                    };
                    let best = structure::most_even(
                        &fills,
                        number_density,
                        (LAYERS, own / LAYERS as f64),
                        |x| s.shape.depth(x),
                        volume,
                    );
                    fills.into_iter().nth(best).unwrap()
                }
            };
            let count = points.len();
            frozen.push(Frozen::new(points, tag, lower, upper, cutoff, &box_));
            tag += count as u32;
            pairs.push(ps);
            reach.push(cutoff);
        }
        let torques = pairs.iter().flatten().any(|p| !p.central);
        let nw = specs.len();
        Ok(Walls {
            specs,
            frozen,
            pairs,
            reach,
            box_,
            timestep,
            masses: model.types.iter().map(|t| t.mass).collect(),
            torques,
            forces: Mutex::new(vec![[0.0; 3]; nw]),
            impulses: Mutex::new(vec![[0.0; 3]; nw]),
            bounces: Mutex::new(0),
            _d: std::marker::PhantomData,
        })
    }

    /// The walls as configured.
    pub fn specs(&self) -> &[WallSpec] {
        &self.specs
    }

    /// The number of frozen particles of each wall.
    pub fn frozen_counts(&self) -> Vec<usize> {
        self.frozen.iter().map(|f| f.positions.len()).collect()
    }

    /// The total number of frozen particles (their tags follow the fluid's).
    pub fn frozen_total(&self) -> usize {
        self.frozen.iter().map(|f| f.positions.len()).sum()
    }

    /// The positions of wall `w`'s frozen particles at time `time`, `[x, y, z]`.
    pub fn frozen_positions(&self, w: usize, time: f64) -> Vec<[f64; 3]> {
        let v = self.specs[w].velocity;
        self.frozen[w]
            .positions
            .iter()
            .map(|p| {
                let mut x = *p;
                for a in 0..3 {
                    x[a] += v[a] * time;
                    if self.box_.periodic[a] {
                        x[a] = x[a].rem_euclid(self.box_.lengths[a]);
                    }
                }
                x
            })
            .collect()
    }

    /// The pair forces of the frozen particles on the fluid at the last evaluation,
    /// per wall.
    pub fn pair_forces(&self) -> Vec<[f64; 3]> {
        self.forces.lock().unwrap().clone()
    }

    /// The impulse given to the fluid by the bounces of the last drift, per wall.
    pub fn bounce_impulses(&self) -> Vec<[f64; 3]> {
        self.impulses.lock().unwrap().clone()
    }

    /// The number of bounces since the walls were made (in this process).
    pub fn bounces(&self) -> u64 {
        *self.bounces.lock().unwrap()
    }

    /// Whether `x` is inside some wall (depth > 0).
    pub fn inside(&self, x: [f64; 3]) -> bool {
        self.specs.iter().any(|s| s.shape.depth(x) > 0.0)
    }

    /// The report of the walls for the particles at `positions`.
    pub fn report(&self, positions: &[D::Vector]) -> WallReport {
        let inside = positions.par_iter().filter(|x| self.inside(D::vector_xyz(**x))).count() as u64;
        let f = self.forces.lock().unwrap();
        let j = self.impulses.lock().unwrap();
        let forces = f
            .iter()
            .zip(j.iter())
            .map(|(f, j)| std::array::from_fn(|a| f[a] + j[a] / self.timestep))
            .collect();
        WallReport { forces, inside }
    }

    /// Bounce-back of one particle after a drift of length `h` with velocity `v` that
    /// ended at `x`: `None` if `x` is in the fluid, else the wall it entered, the new
    /// position and the new velocity `2 v_w − v` (the caller reverses the spin). The
    /// path is followed to the surface and back for the rest of the drift; a path that
    /// would end inside a wall again (a corner, a curved wall) ends where the drift
    /// started instead, and round-off that leaves it a hair inside is pushed out along
    /// the normal.
    #[inline]
    pub fn bounce(&self, x: [f64; 3], v: [f64; 3], h: f64) -> Option<(usize, [f64; 3], [f64; 3])> {
        let w = self.specs.iter().position(|s| s.shape.depth(x) > 0.0)?;
        let s = &self.specs[w];
        let old: [f64; 3] = std::array::from_fn(|a| x[a] - h * v[a]);
        let frac = s.shape.crossing(old, x);
        let vw = s.velocity;
        let v2: [f64; 3] = std::array::from_fn(|a| 2.0 * vw[a] - v[a]);
        let mut y: [f64; 3] = std::array::from_fn(|a| old[a] + frac * h * v[a] + (1.0 - frac) * h * v2[a]);
        if self.inside(y) {
            y = old;
        }
        for _ in 0..4 {
            let Some(k) = self.specs.iter().position(|s| s.shape.depth(y) > 0.0) else {
                break;
            };
            let sh = &self.specs[k].shape;
            let (dp, n) = (sh.depth(y), sh.normal(y));
            let push = dp + 1e-12 * (1.0 + dp.abs());
            for a in 0..3 {
                y[a] -= push * n[a];
            }
        }
        Some((w, y, v2))
    }

    /// The mass of type `t`.
    pub fn mass(&self, t: usize) -> f64 {
        self.masses[t]
    }

    /// Record the bounce impulses (momentum, per wall) of a drift and their number.
    pub fn record_bounces(&self, impulses: Vec<[f64; 3]>, count: u64) {
        *self.impulses.lock().unwrap() = impulses;
        *self.bounces.lock().unwrap() += count;
    }

    /// The number of walls.
    pub fn len(&self) -> usize {
        self.specs.len()
    }

    /// Whether there is no wall.
    pub fn is_empty(&self) -> bool {
        self.specs.is_empty()
    }
}

impl<D: Dim> ForceTerm<D> for Walls<D> {
    fn add(
        &self,
        input: &TermInput<'_, D>,
        forces: &mut [D::Vector],
        torques: &mut [D::Spin],
        _: Option<&mut ExactVirial>,
    ) {
        let p = input.particles;
        let nw = self.specs.len();
        let time = input.time;
        let noise = &input.noise;
        let vels = input.velocities;
        let spins = input.spins;
        let with_torque = self.torques;
        let sums: Vec<Vec<Sum3>> = forces
            .par_chunks_mut(CHUNK)
            .zip(torques.par_chunks_mut(CHUNK))
            .enumerate()
            .map(|(c, (fs, ns))| {
                let mut sums = vec![Sum3::default(); nw];
                for (k, (f, n)) in fs.iter_mut().zip(ns.iter_mut()).enumerate() {
                    let i = c * CHUNK + k;
                    let x = D::vector_xyz(p.positions[i]);
                    let t = p.types[i] as usize;
                    for w in 0..nw {
                        let s = &self.specs[w];
                        if s.shape.depth(x) < -self.reach[w] {
                            continue;
                        }
                        let pm = &self.pairs[w][t];
                        let rc2 = pm.cutoff * pm.cutoff;
                        let vw = s.velocity;
                        // The position in the frame that moves with the wall.
                        let mut q = x;
                        for a in 0..3 {
                            q[a] -= vw[a] * time;
                            if self.box_.periodic[a] {
                                q[a] = q[a].rem_euclid(self.box_.lengths[a]);
                            }
                        }
                        let vij = vels[i] - D::vector_from_xyz(vw);
                        let wsum = spins[i];
                        let tag = p.tags[i];
                        let mut total = D::Vector::zero();
                        self.frozen[w].around(&q, |d, tag_j| {
                            let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                            if r2 < rc2 && r2 > 0.0 {
                                let rij = D::vector_from_xyz(d);
                                let terms = pair_force::<D>(pm, rij, r2, vij, wsum, noise, tag, tag_j);
                                let fij = terms.total();
                                total += fij;
                                if with_torque && !pm.central {
                                    *n += pair_torque::<D>(rij, fij);
                                }
                            }
                        });
                        *f += total;
                        let t3 = D::vector_xyz(total);
                        for a in 0..3 {
                            sums[w][a].add(t3[a]);
                        }
                    }
                }
                sums
            })
            .collect();
        let mut total = vec![Sum3::default(); nw];
        for s in &sums {
            for w in 0..nw {
                merge3(&mut total[w], &s[w]);
            }
        }
        *self.forces.lock().unwrap() = total.iter().map(|s| std::array::from_fn(|a| s[a].value())).collect();
    }

    fn exerts_torques(&self) -> bool {
        self.torques
    }
}

/// Exact per-wall sums of the bounce impulses of a drift, merged over chunks.
pub fn sum_impulses(parts: &[Vec<[ExactSum; 3]>], nw: usize) -> Vec<[f64; 3]> {
    let mut total = vec![Sum3::default(); nw];
    for s in parts {
        for w in 0..nw {
            merge3(&mut total[w], &s[w]);
        }
    }
    total.iter().map(|s| std::array::from_fn(|a| s[a].value())).collect()
}
