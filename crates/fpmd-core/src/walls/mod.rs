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
use crate::solid::grid::{Axes, PartnerGrid};
use crate::solid::{Bounce, Crossing, Impulses, Keeper, Solid};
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
    /// (`crate::equilibrate::equilibrated_block`), tiled over the solid.
    Equilibrated {
        /// The fluid type whose self pair the block's run simulates.
        fluid_type: usize,
    },
    /// At uniformly random positions (an ideal gas).
    Random,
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
    frozen: Vec<PartnerGrid>,
    /// `pairs[w][t]`: the model of fluid type t with wall w's type.
    pairs: Vec<Vec<PairModel>>,
    /// The longest cutoff of each wall's type.
    reach: Vec<f64>,
    box_: Axes,
    timestep: f64,
    torques: bool,
    /// The pair forces of the last evaluation on the fluid, per wall (over the
    /// whole system: a split run adds up its ranks' sums).
    forces: Mutex<Vec<Sum3>>,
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
    /// their pairs, velocities along periodic axes. `equilibrate(fluid_type, edges,
    /// seed)` gives the equilibrated periodic block of fluid that an equilibrated wall
    /// is cut from (`crate::equilibrate::equilibrated_block` at the run's density and
    /// time step; it runs a simulation, which the walls do not name); its error says
    /// why that run failed.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        specs: Vec<WallSpec>,
        model: &Model,
        lengths: [f64; 3],
        periodic: [bool; 3],
        number_density: f64,
        first_tag: u32,
        (seed, timestep): (u64, f64),
        equilibrate: &dyn Fn(usize, [f64; 3], u64) -> Result<Vec<[f64; 3]>, String>,
    ) -> Result<Self, String> {
        let d = model.dimension;
        // Only the first D axes exist (in 2D, z is no axis, neither periodic nor open).
        let box_ = Axes {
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
                    let block = equilibrate(fluid_type, edges, block_seed)?;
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
            frozen.push(PartnerGrid::new(points, tag, lower, upper, cutoff, &box_));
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
            torques,
            forces: Mutex::new(vec![Sum3::default(); nw]),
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
        self.forces
            .lock()
            .unwrap()
            .iter()
            .map(|s| s.map(|x| x.value()))
            .collect()
    }

    /// The impulse given to the fluid by the bounces of the last drift, per wall.
    pub fn bounce_impulses(&self) -> Vec<[f64; 3]> {
        self.impulses.lock().unwrap().clone()
    }

    /// The number of bounces since the walls were made.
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
        let f = self.pair_forces();
        let j = self.impulses.lock().unwrap();
        let forces = f
            .iter()
            .zip(j.iter())
            .map(|(f, j)| std::array::from_fn(|a| f[a] + j[a] / self.timestep))
            .collect();
        WallReport { forces, inside }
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
        // In a split run, the ghosts' forces are not used: they are left out, and of
        // the wall's sums too.
        let dec = input.decomposition;
        let sums: Vec<Vec<Sum3>> = forces
            .par_chunks_mut(CHUNK)
            .zip(torques.par_chunks_mut(CHUNK))
            .enumerate()
            .map(|(c, (fs, ns))| {
                let mut sums = vec![Sum3::default(); nw];
                for (k, (f, n)) in fs.iter_mut().zip(ns.iter_mut()).enumerate() {
                    let i = c * CHUNK + k;
                    if dec.is_some_and(|d| !d.owns(i)) {
                        continue;
                    }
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
        *self.forces.lock().unwrap() = total;
    }

    fn exerts_torques(&self) -> bool {
        self.torques
    }
}

impl<D: Dim> Solid<D> for Walls<D> {
    fn parts(&self) -> usize {
        self.specs.len()
    }

    fn keeper(&self) -> Box<dyn Keeper + '_> {
        Box::new(self)
    }

    fn record_bounces(&self, impulses: Impulses) {
        *self.impulses.lock().unwrap() = impulses.momentum;
        *self.bounces.lock().unwrap() += impulses.count;
    }

    fn force_sums(&self) -> Vec<ExactSum> {
        self.forces.lock().unwrap().iter().flatten().copied().collect()
    }

    fn set_force_sums(&self, totals: Vec<ExactSum>) {
        let mut f = self.forces.lock().unwrap();
        for (w, s) in f.iter_mut().zip(totals.chunks_exact(3)) {
            w.copy_from_slice(s);
        }
    }
}

impl<D: Dim> Keeper for &Walls<D> {
    fn inside(&self, x: [f64; 3]) -> bool {
        Walls::inside(self, x)
    }

    /// Bounce-back of a particle that a drift left inside a wall: its path is
    /// followed to the surface and back for the rest of the drift with the velocity
    /// `2 v_w − v` and the spin `−ω`. A path that would end inside a wall again (a
    /// corner, a curved wall) ends where the drift started instead, and round-off that
    /// leaves it a hair inside is pushed out along the normal.
    fn bounce(&self, c: &Crossing) -> Option<Bounce> {
        let (x, v, h) = (c.position, c.velocity, c.h);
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
        // −ω, written so that a zero spin stays +0.
        let spin = std::array::from_fn(|a| 0.0 - c.spin[a]);
        Some(Bounce {
            part: w,
            position: y,
            velocity: v2,
            spin,
            angular: [0.0; 3],
        })
    }
}
