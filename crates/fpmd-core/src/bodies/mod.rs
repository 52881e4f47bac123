//! Rigid bodies made of constituent particles (docs/model.md §10).
//!
//! A body is a set of constituents of one particle type at fixed offsets in its body
//! frame (the principal frame of their masses), moving as one rigid body: its centre
//! of mass `R`, orientation `q` (a unit quaternion), velocity `V` and angular momentum
//! `L` are integrated from the total force and torque on its constituents
//! ([`rigid`]). A constituent at offset `s` sits at `R + R(q) s`, moves with
//! `V + Ω × R(q) s` and its spin is the body's angular velocity `Ω`, so that the
//! friction between a fluid particle and a constituent sees the body's rotation.
//! The body's inertia includes its constituents' own moments of inertia.
//!
//! Like a wall's frozen particles, the constituents are not in
//! [`crate::state::Particles`]: they are partners in a cell grid of their own, in the
//! body frame ([`crate::solid::grid`]), and constituents of one body never meet.
//! Each fluid particle within reach of a body gets the force and torque of every
//! constituent within the cutoff from [`crate::model::pair_force`], the pair
//! evaluator of the pair loop, with the `[[pairs]]` model of the two types and the
//! pair noise keyed by the two tags (constituents are tagged after the fluid and the
//! walls). The body takes the opposite force, at the constituent, and the
//! constituent's torque: `T = Σ R(q)s × F_c + Σ N_c`. Two bodies within reach of
//! each other interact through their constituents in the same way, and an optional
//! repulsion between their surfaces keeps them apart. The body–fluid pairs add no
//! virial: the pressure is the fluid's.
//!
//! A fluid particle that a drift leaves inside a body is bounced back relative to the
//! body's surface: its path relative to the surface is followed to the surface and
//! back, and its velocity relative to the surface's at the crossing `x_s`,
//! `u = V + Ω × (x_s − R)`, is reversed by an impulse through the effective mass of
//! particle and body, in which the body's mobility at `x_s` (translation and
//! rotation) enters beside the particle's; its spin relative to `Ω` likewise, through
//! the two moments of inertia (unchanged if its type's spin is frozen). The body takes
//! the opposite momentum and the opposite of the particle's change of angular
//! momentum about the centre, so that momentum, and in an open box angular momentum,
//! are exact; the bounce keeps the kinetic energy to first order in the drift. Against
//! a fixed body (infinite mass) it is the walls' rule, `v' = 2u − v`, `ω' = −ω`.
//!
//! Fixed bodies (obstacles) are never integrated; the force on each is reported.

pub mod rigid;

use crate::exact::{ExactSum, ExactVirial};
use crate::forces::term::{ForceTerm, TermInput};
use crate::math::Dim;
use crate::model::{pair_force, pair_torque, Model, PairModel};
use crate::solid::grid::{Axes, PartnerGrid};
use crate::solid::{Bounce, Crossing, Impulses, Keeper, Solid};
use crate::threads::CHUNK;
use crate::walls::Shape;
use rayon::prelude::*;
use rigid::{apply, apply_transposed, cross, Quat};
use std::sync::Mutex;

/// The surface a bounce keeps the fluid out of.
#[derive(Clone, Debug, PartialEq)]
pub enum Surface {
    /// A sphere of this radius about the centre of mass (a disc in 2D).
    Sphere(f64),
    /// The union of balls of this radius about the constituents (a body read from a
    /// file).
    Balls(f64),
}

/// One body as configured.
#[derive(Clone, Debug, PartialEq)]
pub struct BodySpec {
    /// The constituents' positions in the space frame at the start (their centre of
    /// mass is the body's position).
    pub constituents: Vec<[f64; 3]>,
    /// The surface of the bounce-back.
    pub surface: Surface,
    /// The constituents' type.
    pub type_index: usize,
    /// The initial velocity of the centre of mass.
    pub velocity: [f64; 3],
    /// The initial angular velocity.
    pub angular_velocity: [f64; 3],
    /// Whether the body stays where it is (an obstacle).
    pub fixed: bool,
}

/// A repulsion between the surfaces of two bodies: `strength (1 − gap/range)` along
/// the line of centres while the gap between their bounding spheres (spheres: their
/// surfaces) is below `range`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Repulsion {
    /// The force at contact.
    pub strength: f64,
    /// The gap at which it vanishes.
    pub range: f64,
}

/// The dynamical state of one body.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BodyState {
    /// The centre of mass, not wrapped into the box (its displacement is the body's).
    pub position: [f64; 3],
    /// The orientation: body frame to space frame.
    pub orientation: Quat,
    /// The velocity of the centre of mass.
    pub velocity: [f64; 3],
    /// The angular momentum about the centre of mass, space frame.
    pub angular_momentum: [f64; 3],
    /// The force on the body at the last evaluation (the next kick's).
    pub force: [f64; 3],
    /// The torque on the body about its centre at the last evaluation.
    pub torque: [f64; 3],
}

/// The fixed properties of one body.
#[derive(Clone, Debug)]
struct Rigid {
    grid: PartnerGrid,
    mass: f64,
    inertia: [f64; 3],
    /// The largest distance of a constituent from the centre of mass.
    bound: f64,
    /// The longest cutoff of the constituents' type.
    reach: f64,
}

/// What the bodies report at one step.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BodyReport {
    /// Each body's state.
    pub states: Vec<BodyState>,
    /// Each body's angular velocity.
    pub angular_velocities: Vec<[f64; 3]>,
    /// The force on each body at the last evaluation, plus the bounces of the last
    /// drift divided by dt.
    pub forces: Vec<[f64; 3]>,
    /// The torque on each body, likewise.
    pub torques: Vec<[f64; 3]>,
    /// The number of fluid particles inside a body now (0 unless something is wrong).
    pub inside: u64,
}

/// The rigid bodies of a system: their force term, integration and bounce-back.
pub struct Bodies<D: Dim> {
    specs: Vec<BodySpec>,
    rigid: Vec<Rigid>,
    /// `pairs[b][t]`: the model of type t with body b's type.
    pairs: Vec<Vec<PairModel>>,
    repulsion: Option<Repulsion>,
    /// The walls' surfaces, which the repulsion keeps the bodies off.
    walls: Vec<Shape>,
    axes: Axes,
    timestep: f64,
    torques: bool,
    state: Mutex<Vec<BodyState>>,
    /// What the bounces of the last drift gave each body.
    impulses: Mutex<Impulses>,
    _d: std::marker::PhantomData<D>,
}

/// A body at one evaluation: where it is and how it moves.
#[derive(Clone, Copy)]
struct Placed {
    /// The centre, wrapped into the box.
    centre: [f64; 3],
    matrix: [[f64; 3]; 3],
    velocity: [f64; 3],
    omega: [f64; 3],
}

type Sum3 = [ExactSum; 3];

impl<D: Dim> Bodies<D> {
    /// The bodies `specs` in a box of `lengths` with `periodic` axes and walls of
    /// surfaces `walls`; constituents tagged from `first_tag` on. The caller has
    /// checked the configuration.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        specs: Vec<BodySpec>,
        model: &Model,
        (lengths, periodic): ([f64; 3], [bool; 3]),
        walls: Vec<Shape>,
        first_tag: u32,
        repulsion: Option<Repulsion>,
        timestep: f64,
    ) -> Self {
        let d = model.dimension;
        let axes = Axes {
            d,
            lengths,
            periodic: std::array::from_fn(|a| a < d && periodic[a]),
        };
        // The body frame has no periodic axis.
        let open = Axes {
            d,
            lengths,
            periodic: [false; 3],
        };
        let mut tag = first_tag;
        let (mut rigid, mut pairs, mut state) = (vec![], vec![], vec![]);
        for s in &specs {
            let t = &model.types[s.type_index];
            let n = s.constituents.len();
            let p = rigid::principal(&s.constituents, &vec![t.mass; n], &vec![t.inertia.unwrap_or(0.0); n]);
            let m = rigid::matrix(p.orientation);
            let offsets: Vec<[f64; 3]> = s
                .constituents
                .iter()
                .map(|x| {
                    let mut o = apply_transposed(&m, std::array::from_fn(|a| x[a] - p.centre[a]));
                    // Only the first D axes exist.
                    for c in o.iter_mut().skip(d) {
                        *c = 0.0;
                    }
                    o
                })
                .collect();
            let ps: Vec<PairModel> = (0..model.ntypes())
                .map(|u| model.pair(u, s.type_index).clone())
                .collect();
            let reach = ps.iter().map(|p| p.cutoff).fold(0.0, f64::max);
            let bound = offsets.iter().map(|o| norm(*o)).fold(0.0, f64::max);
            let lower = [-bound; 3];
            let upper = [bound; 3];
            let grid = PartnerGrid::new(offsets, tag, lower, upper, reach, &open);
            tag += n as u32;
            state.push(BodyState {
                position: p.centre,
                orientation: p.orientation,
                velocity: if s.fixed { [0.0; 3] } else { s.velocity },
                angular_momentum: if s.fixed {
                    [0.0; 3]
                } else {
                    rigid::angular_momentum(p.orientation, s.angular_velocity, p.inertia)
                },
                force: [0.0; 3],
                torque: [0.0; 3],
            });
            rigid.push(Rigid {
                grid,
                mass: p.mass,
                inertia: p.inertia,
                bound,
                reach,
            });
            pairs.push(ps);
        }
        let torques = pairs.iter().flatten().any(|p| !p.central);
        Bodies {
            specs,
            rigid,
            pairs,
            repulsion,
            walls,
            axes,
            timestep,
            torques,
            state: Mutex::new(state),
            impulses: Mutex::new(Impulses::default()),
            _d: std::marker::PhantomData,
        }
    }

    /// The bodies as configured.
    pub fn specs(&self) -> &[BodySpec] {
        &self.specs
    }

    /// The number of bodies.
    pub fn len(&self) -> usize {
        self.specs.len()
    }

    /// Whether there is no body.
    pub fn is_empty(&self) -> bool {
        self.specs.is_empty()
    }

    /// Each body's mass.
    pub fn masses(&self) -> Vec<f64> {
        self.rigid.iter().map(|r| r.mass).collect()
    }

    /// Each body's principal moments of inertia.
    pub fn inertia(&self) -> Vec<[f64; 3]> {
        self.rigid.iter().map(|r| r.inertia).collect()
    }

    /// The bodies' states now.
    pub fn states(&self) -> Vec<BodyState> {
        self.state.lock().unwrap().clone()
    }

    /// Replace the bodies' states (a resumed run), one per body.
    pub fn set_states(&self, states: Vec<BodyState>) {
        assert_eq!(states.len(), self.specs.len(), "one state per body");
        *self.state.lock().unwrap() = states;
    }

    /// Each body's angular velocity now.
    pub fn angular_velocities(&self) -> Vec<[f64; 3]> {
        let st = self.state.lock().unwrap();
        st.iter()
            .zip(&self.rigid)
            .map(|(s, r)| rigid::angular_velocity(s.orientation, s.angular_momentum, r.inertia))
            .collect()
    }

    /// Total momentum and angular momentum (about the origin, with the unwrapped
    /// centres) of the bodies.
    pub fn momentum(&self) -> ([f64; 3], [f64; 3]) {
        let st = self.state.lock().unwrap();
        let (mut p, mut l) = ([0.0; 3], [0.0; 3]);
        for (s, r) in st.iter().zip(&self.rigid) {
            let pb: [f64; 3] = std::array::from_fn(|a| r.mass * s.velocity[a]);
            let lb = cross(s.position, pb);
            for a in 0..3 {
                p[a] += pb[a];
                l[a] += lb[a] + s.angular_momentum[a];
            }
        }
        (p, l)
    }

    /// The translational and rotational kinetic energies of each body.
    pub fn kinetic_energies(&self) -> Vec<(f64, f64)> {
        let st = self.state.lock().unwrap();
        st.iter()
            .zip(&self.rigid)
            .map(|(s, r)| {
                let v2: f64 = s.velocity.iter().map(|v| v * v).sum();
                (
                    0.5 * r.mass * v2,
                    rigid::rotational_energy(s.orientation, s.angular_momentum, r.inertia),
                )
            })
            .collect()
    }

    /// The report of the bodies for the fluid particles at `positions`.
    pub fn report(&self, positions: &[D::Vector]) -> BodyReport {
        let placed = self.placed();
        let inside = positions
            .par_iter()
            .filter(|x| self.containing(&placed, D::vector_xyz(**x)).is_some())
            .count() as u64;
        let states = self.states();
        let imp = self.impulses.lock().unwrap().clone();
        let dt = self.timestep;
        let with = |k: usize, base: [f64; 3], extra: &[[f64; 3]]| -> [f64; 3] {
            // The bounces gave the fluid `extra`; the body took the opposite.
            std::array::from_fn(|a| base[a] - extra.get(k).map_or(0.0, |e| e[a]) / dt)
        };
        BodyReport {
            angular_velocities: self.angular_velocities(),
            forces: states
                .iter()
                .enumerate()
                .map(|(k, s)| with(k, s.force, &imp.momentum))
                .collect(),
            torques: states
                .iter()
                .enumerate()
                .map(|(k, s)| with(k, s.torque, &imp.angular))
                .collect(),
            states,
            inside,
        }
    }

    fn wrap(&self, mut x: [f64; 3]) -> [f64; 3] {
        for a in 0..3 {
            if self.axes.periodic[a] {
                x[a] = x[a].rem_euclid(self.axes.lengths[a]);
            }
        }
        x
    }

    /// `x − y` to the nearest image along the periodic axes.
    fn separation(&self, x: [f64; 3], y: [f64; 3]) -> [f64; 3] {
        let mut d: [f64; 3] = std::array::from_fn(|a| x[a] - y[a]);
        for a in 0..3 {
            if self.axes.periodic[a] {
                let l = self.axes.lengths[a];
                d[a] -= l * (d[a] / l).round();
            }
        }
        d
    }

    fn placed(&self) -> Vec<Placed> {
        let st = self.state.lock().unwrap();
        st.iter()
            .zip(&self.rigid)
            .map(|(s, r)| Placed {
                centre: self.wrap(s.position),
                matrix: rigid::matrix(s.orientation),
                velocity: s.velocity,
                omega: rigid::angular_velocity(s.orientation, s.angular_momentum, r.inertia),
            })
            .collect()
    }

    /// Body `b`'s inverse mass and inverse inertia tensor in the space frame (zero for
    /// a fixed body, and about an axis of zero moment).
    fn mobility(&self, b: usize, p: &Placed) -> (f64, [[f64; 3]; 3]) {
        if self.specs[b].fixed {
            return (0.0, [[0.0; 3]; 3]);
        }
        let r = &self.rigid[b];
        let inv: [f64; 3] = r.inertia.map(|i| if i > 0.0 { 1.0 / i } else { 0.0 });
        let m = &p.matrix;
        let t = std::array::from_fn(|a| std::array::from_fn(|c| (0..3).map(|k| m[a][k] * inv[k] * m[c][k]).sum()));
        (1.0 / r.mass, t)
    }

    /// The signed distance of the point at `d` from body `b`'s centre to its surface
    /// (negative inside), and the outward normal there.
    fn distance(&self, b: usize, p: &Placed, d: [f64; 3]) -> (f64, [f64; 3]) {
        match self.specs[b].surface {
            Surface::Sphere(radius) => {
                let r = norm(d);
                let n = if r > 0.0 { d.map(|x| x / r) } else { [1.0, 0.0, 0.0] };
                (r - radius, n)
            }
            Surface::Balls(radius) => {
                let s = apply_transposed(&p.matrix, d);
                let mut best = (f64::INFINITY, [1.0, 0.0, 0.0]);
                self.rigid[b].grid.around(&s, |sep, _| {
                    let r = norm(sep);
                    if r < best.0 {
                        best = (r, sep);
                    }
                });
                if !best.0.is_finite() {
                    return (f64::INFINITY, [1.0, 0.0, 0.0]);
                }
                let n = if best.0 > 0.0 {
                    apply(&p.matrix, best.1.map(|x| x / best.0))
                } else {
                    [1.0, 0.0, 0.0]
                };
                (best.0 - radius, n)
            }
        }
    }

    /// The body that `x` is inside, with the separation from its centre.
    fn containing(&self, placed: &[Placed], x: [f64; 3]) -> Option<(usize, [f64; 3])> {
        for (b, p) in placed.iter().enumerate() {
            let d = self.separation(x, p.centre);
            let bound = self.rigid[b].bound + surface_radius(&self.specs[b].surface);
            if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] >= bound * bound {
                continue;
            }
            if self.distance(b, p, d).0 < 0.0 {
                return Some((b, d));
            }
        }
        None
    }

    /// The forces between bodies: their constituents' pairs and the repulsion.
    fn body_pairs(&self, placed: &[Placed], input: &TermInput<'_, D>, loads: &mut [([f64; 3], [f64; 3])]) {
        let nb = self.specs.len();
        for a in 0..nb {
            for b in a + 1..nb {
                if self.specs[a].fixed && self.specs[b].fixed {
                    continue;
                }
                let (pa, pb) = (&placed[a], &placed[b]);
                let dab = self.separation(pa.centre, pb.centre);
                let rab = norm(dab);
                if let Some(rep) = self.repulsion {
                    let gap = rab
                        - surface_extent(&self.specs[a].surface, self.rigid[a].bound)
                        - surface_extent(&self.specs[b].surface, self.rigid[b].bound);
                    if gap < rep.range && rab > 0.0 {
                        let f = rep.strength * (1.0 - gap / rep.range);
                        for k in 0..3 {
                            loads[a].0[k] += f * dab[k] / rab;
                            loads[b].0[k] -= f * dab[k] / rab;
                        }
                    }
                }
                let pm = &self.pairs[b][self.specs[a].type_index];
                let reach = pm.cutoff;
                if rab > self.rigid[a].bound + self.rigid[b].bound + reach {
                    continue;
                }
                let rc2 = reach * reach;
                let (ga, gb) = (&self.rigid[a].grid, &self.rigid[b].grid);
                for (sa, &tag_a) in ga.positions.iter().zip(&ga.tags) {
                    let ca = apply(&pa.matrix, *sa);
                    let xa: [f64; 3] = std::array::from_fn(|k| pa.centre[k] + ca[k]);
                    let d = self.separation(xa, pb.centre);
                    let ua = add(pa.velocity, cross(pa.omega, ca));
                    let s = apply_transposed(&pb.matrix, d);
                    gb.around(&s, |sep, tag_b| {
                        let r2 = sep[0] * sep[0] + sep[1] * sep[1] + sep[2] * sep[2];
                        if r2 >= rc2 || r2 == 0.0 {
                            return;
                        }
                        let rij = apply(&pb.matrix, sep);
                        let cb: [f64; 3] = std::array::from_fn(|k| d[k] - rij[k]);
                        let ub = add(pb.velocity, cross(pb.omega, cb));
                        let vij = D::vector_from_xyz(std::array::from_fn(|k| ua[k] - ub[k]));
                        let wsum = D::spin_from_xyz(add(pa.omega, pb.omega));
                        let rv = D::vector_from_xyz(rij);
                        let terms = pair_force::<D>(pm, rv, r2, vij, wsum, &input.noise, tag_a, tag_b);
                        let f = D::vector_xyz(terms.total());
                        let n = if pm.central {
                            [0.0; 3]
                        } else {
                            D::spin_xyz(pair_torque::<D>(rv, terms.total()))
                        };
                        let ta = cross(ca, f);
                        let tb = cross(cb, f);
                        for k in 0..3 {
                            loads[a].0[k] += f[k];
                            loads[a].1[k] += ta[k] + n[k];
                            loads[b].0[k] -= f[k];
                            loads[b].1[k] += n[k] - tb[k];
                        }
                    });
                }
            }
        }
    }
}

/// `[r]×`: the matrix of `v ↦ r × v`.
fn cross_matrix(r: [f64; 3]) -> [[f64; 3]; 3] {
    [[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]]
}

fn mat_mul(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
}

/// The inverse of an invertible 3×3 matrix (by its cofactors).
fn inverse(m: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let c = |i: usize, j: usize| {
        let (i1, i2) = ((i + 1) % 3, (i + 2) % 3);
        let (j1, j2) = ((j + 1) % 3, (j + 2) % 3);
        m[i1][j1] * m[i2][j2] - m[i1][j2] * m[i2][j1]
    };
    let det = m[0][0] * c(0, 0) + m[0][1] * c(0, 1) + m[0][2] * c(0, 2);
    std::array::from_fn(|i| std::array::from_fn(|j| c(j, i) / det))
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|k| a[k] + b[k])
}

/// How far beyond the outermost constituent the bounce surface reaches.
fn surface_radius(s: &Surface) -> f64 {
    match s {
        Surface::Sphere(_) => 0.0,
        Surface::Balls(r) => *r,
    }
}

/// The radius of a body's surface for the repulsion: a sphere's own, else the
/// bounding sphere's.
fn surface_extent(s: &Surface, bound: f64) -> f64 {
    match s {
        Surface::Sphere(r) => *r,
        Surface::Balls(r) => bound + r,
    }
}

impl<D: Dim> ForceTerm<D> for Bodies<D> {
    fn add(
        &self,
        input: &TermInput<'_, D>,
        forces: &mut [D::Vector],
        torques: &mut [D::Spin],
        _: Option<&mut ExactVirial>,
    ) {
        let p = input.particles;
        let nb = self.specs.len();
        let placed = self.placed();
        let noise = &input.noise;
        let vels = input.velocities;
        let spins = input.spins;
        let with_torque = self.torques;
        // Per chunk and body: the force and torque on the body, summed exactly.
        let sums: Vec<Vec<(Sum3, Sum3)>> = forces
            .par_chunks_mut(CHUNK)
            .zip(torques.par_chunks_mut(CHUNK))
            .enumerate()
            .map(|(c, (fs, ns))| {
                let mut sums = vec![(Sum3::default(), Sum3::default()); nb];
                for (k, (f, n)) in fs.iter_mut().zip(ns.iter_mut()).enumerate() {
                    let i = c * CHUNK + k;
                    let x = D::vector_xyz(p.positions[i]);
                    let t = p.types[i] as usize;
                    for (b, pl) in placed.iter().enumerate() {
                        let rg = &self.rigid[b];
                        let d = self.separation(x, pl.centre);
                        let far = rg.bound + rg.reach;
                        if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] >= far * far {
                            continue;
                        }
                        let pm = &self.pairs[b][t];
                        let rc2 = pm.cutoff * pm.cutoff;
                        let s = apply_transposed(&pl.matrix, d);
                        let vi = D::vector_xyz(vels[i]);
                        let wsum = spins[i] + D::spin_from_xyz(pl.omega);
                        let tag = p.tags[i];
                        let (mut total, mut torque) = ([0.0; 3], [0.0; 3]);
                        rg.grid.around(&s, |sep, tag_c| {
                            let r2 = sep[0] * sep[0] + sep[1] * sep[1] + sep[2] * sep[2];
                            if r2 >= rc2 || r2 == 0.0 {
                                return;
                            }
                            let rij = apply(&pl.matrix, sep);
                            // The constituent's offset from the centre, and its velocity.
                            let oc: [f64; 3] = std::array::from_fn(|a| d[a] - rij[a]);
                            let uc = add(pl.velocity, cross(pl.omega, oc));
                            let vij = D::vector_from_xyz(std::array::from_fn(|a| vi[a] - uc[a]));
                            let rv = D::vector_from_xyz(rij);
                            let terms = pair_force::<D>(pm, rv, r2, vij, wsum, noise, tag, tag_c);
                            let fij = terms.total();
                            *f += fij;
                            let f3 = D::vector_xyz(fij);
                            let tc = cross(oc, f3);
                            for a in 0..3 {
                                total[a] += f3[a];
                                torque[a] -= tc[a];
                            }
                            if with_torque && !pm.central {
                                let nt = pair_torque::<D>(rv, fij);
                                *n += nt;
                                let n3 = D::spin_xyz(nt);
                                for a in 0..3 {
                                    torque[a] += n3[a];
                                }
                            }
                        });
                        for a in 0..3 {
                            sums[b].0[a].add(-total[a]);
                            sums[b].1[a].add(torque[a]);
                        }
                    }
                }
                sums
            })
            .collect();
        let mut total = vec![(Sum3::default(), Sum3::default()); nb];
        for s in &sums {
            for b in 0..nb {
                for a in 0..3 {
                    total[b].0[a].merge(s[b].0[a]);
                    total[b].1[a].merge(s[b].1[a]);
                }
            }
        }
        let mut loads: Vec<([f64; 3], [f64; 3])> = total
            .iter()
            .map(|(f, t)| (f.map(|x| x.value()), t.map(|x| x.value())))
            .collect();
        if nb > 1 {
            self.body_pairs(&placed, input, &mut loads);
        }
        if let Some(rep) = self.repulsion {
            // Each body and each wall: the gap between the wall's surface and the
            // sphere that holds the body.
            for (b, pl) in placed.iter().enumerate() {
                let extent = surface_extent(&self.specs[b].surface, self.rigid[b].bound);
                for w in &self.walls {
                    let gap = -w.depth(pl.centre) - extent;
                    if gap < rep.range {
                        let n = w.normal(pl.centre);
                        let f = rep.strength * (1.0 - gap / rep.range);
                        for a in 0..3 {
                            loads[b].0[a] -= f * n[a];
                        }
                    }
                }
            }
        }
        if self.axes.d == 2 {
            // A planar body neither leaves the plane nor tilts.
            for l in loads.iter_mut() {
                l.0[2] = 0.0;
                l.1[0] = 0.0;
                l.1[1] = 0.0;
            }
        }
        let mut st = self.state.lock().unwrap();
        for (s, (f, t)) in st.iter_mut().zip(loads) {
            s.force = f;
            s.torque = t;
        }
    }

    fn exerts_torques(&self) -> bool {
        self.torques
    }
}

/// The bodies placed where they are for one pass over the fluid.
struct Placement<'a, D: Dim> {
    bodies: &'a Bodies<D>,
    placed: Vec<Placed>,
}

impl<D: Dim> Keeper for Placement<'_, D> {
    fn inside(&self, x: [f64; 3]) -> bool {
        self.bodies.containing(&self.placed, x).is_some()
    }

    fn bounce(&self, c: &Crossing) -> Option<Bounce> {
        let bodies = self.bodies;
        let (b, d) = bodies.containing(&self.placed, c.position)?;
        let pl = &self.placed[b];
        let h = c.h;
        let surface_velocity = |y: [f64; 3]| add(pl.velocity, cross(pl.omega, y));
        // The path relative to the surface, back to where the drift started.
        let u = surface_velocity(d);
        let old: [f64; 3] = std::array::from_fn(|a| d[a] - h * (c.velocity[a] - u[a]));
        let inside = |y: [f64; 3]| bodies.distance(b, pl, y).0 < 0.0;
        let (frac, xs) = if inside(old) {
            (1.0, d)
        } else {
            // Bisection for the crossing on the segment old → d.
            let (mut lo, mut hi) = (0.0, 1.0);
            for _ in 0..40 {
                let mid = 0.5 * (lo + hi);
                let y = std::array::from_fn(|a| old[a] + mid * (d[a] - old[a]));
                if inside(y) {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            (lo, std::array::from_fn(|a| old[a] + lo * (d[a] - old[a])))
        };
        let us = surface_velocity(xs);
        let vrel: [f64; 3] = std::array::from_fn(|a| c.velocity[a] - us[a]);
        let mut y: [f64; 3] = std::array::from_fn(|a| xs[a] - (1.0 - frac) * h * vrel[a]);
        for _ in 0..8 {
            let (dist, n) = bodies.distance(b, pl, y);
            if dist >= 0.0 {
                break;
            }
            let push = -dist + 1e-12 * (1.0 + dist.abs());
            for a in 0..3 {
                y[a] += push * n[a];
            }
        }
        // The contact velocity reversed by an impulse through the pair's effective
        // mass, in which the body's mobility (translation and rotation about the
        // contact) enters with the particle's: K = (1/m + 1/M) 1 − [x_s]× I⁻¹ [x_s]×,
        // J = −2 K⁻¹ (v − u_s). Elastic: the energy of particle and body is kept.
        let (inv_m, inv_i) = bodies.mobility(b, pl);
        let mut k = [[0.0; 3]; 3];
        let rx = cross_matrix(xs);
        let rir = mat_mul(&mat_mul(&rx, &inv_i), &rx);
        for p in 0..3 {
            for q in 0..3 {
                k[p][q] = -rir[p][q];
            }
            k[p][p] += 1.0 / c.mass + inv_m;
        }
        let jv = apply(&inverse(&k), vrel);
        let j: [f64; 3] = jv.map(|x| -2.0 * x);
        let v2: [f64; 3] = std::array::from_fn(|a| c.velocity[a] + j[a] / c.mass);
        // The particle's angular momentum about the centre, before (at d with v) and
        // after (at y with v'): the body takes its opposite, so that the total angular
        // momentum is exact in an open box (the impulse's arm is x_s only to first
        // order in the drift).
        let (before, after) = (cross(d, c.velocity), cross(y, v2));
        let mut angular: [f64; 3] = std::array::from_fn(|a| c.mass * (after[a] - before[a]));
        // The relative spin reversed likewise, through (1/I_f + I⁻¹)⁻¹.
        let spin = if c.inverse_inertia > 0.0 {
            let mut ks = inv_i;
            for (p, row) in ks.iter_mut().enumerate() {
                row[p] += c.inverse_inertia;
            }
            let rel: [f64; 3] = std::array::from_fn(|a| pl.omega[a] - c.spin[a]);
            let am = apply(&inverse(&ks), rel).map(|x| 2.0 * x);
            for a in 0..3 {
                angular[a] += am[a];
            }
            std::array::from_fn(|a| c.spin[a] + am[a] * c.inverse_inertia)
        } else {
            c.spin
        };
        let position = std::array::from_fn(|a| pl.centre[a] + y[a]);
        Some(Bounce {
            part: b,
            position,
            velocity: v2,
            spin,
            angular,
        })
    }
}

impl<D: Dim> Solid<D> for Bodies<D> {
    fn parts(&self) -> usize {
        self.specs.len()
    }

    fn keeper(&self) -> Box<dyn Keeper + '_> {
        Box::new(Placement {
            bodies: self,
            placed: self.placed(),
        })
    }

    fn record_bounces(&self, impulses: Impulses) {
        let mut st = self.state.lock().unwrap();
        for (b, s) in st.iter_mut().enumerate() {
            if self.specs[b].fixed {
                continue;
            }
            let (j, l) = (impulses.momentum[b], impulses.angular[b]);
            let m = self.rigid[b].mass;
            for a in 0..3 {
                s.velocity[a] -= j[a] / m;
                s.angular_momentum[a] -= l[a];
            }
            if self.axes.d == 2 {
                s.velocity[2] = 0.0;
                s.angular_momentum[0] = 0.0;
                s.angular_momentum[1] = 0.0;
            }
        }
        *self.impulses.lock().unwrap() = impulses;
    }

    fn kick(&self, h: f64) {
        let mut st = self.state.lock().unwrap();
        for (b, s) in st.iter_mut().enumerate() {
            if self.specs[b].fixed {
                continue;
            }
            let m = self.rigid[b].mass;
            for a in 0..3 {
                s.velocity[a] += h * s.force[a] / m;
                s.angular_momentum[a] += h * s.torque[a];
            }
        }
    }

    fn drift(&self, h: f64) {
        let mut st = self.state.lock().unwrap();
        for (b, s) in st.iter_mut().enumerate() {
            if self.specs[b].fixed {
                continue;
            }
            for a in 0..3 {
                s.position[a] += h * s.velocity[a];
            }
            s.orientation = rigid::free_rotation(s.orientation, s.angular_momentum, self.rigid[b].inertia, h);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::D3;
    use crate::model::{Conservative, Dissipation, ModelSpec, PairSpec, ParticleType, Weight};

    fn model() -> Model {
        let t = |name: &str| ParticleType {
            name: name.into(),
            mass: 1.0,
            inertia: Some(0.1),
        };
        Model::new(&ModelSpec {
            dimension: 3,
            kt: 1.0,
            number_density: 3.0,
            types: vec![t("fluid"), t("body")],
            pairs: [(0, 0), (0, 1), (1, 1)]
                .into_iter()
                .map(|types| PairSpec {
                    types,
                    cutoff: 1.0,
                    conservative: Conservative::Dpd { a: 25.0 },
                    dissipation: Dissipation::Friction {
                        gamma_par: 4.5,
                        gamma_perp: 4.5,
                        weight_par: Weight::Power { s: 2.0 },
                        weight_perp: Weight::Power { s: 2.0 },
                    },
                })
                .collect(),
        })
        .unwrap()
    }

    /// A free asymmetric body with no fluid: its drifts conserve its momentum and
    /// angular momentum to round-off and its kinetic energy to the splitting's
    /// bounded error, over many turns.
    #[test]
    fn a_free_body_conserves_its_momenta_and_energy() {
        let points = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.2, 0.0],
            [0.1, 0.7, 0.3],
            [-0.4, 0.1, 0.9],
            [0.5, -0.6, -0.2],
        ];
        let spec = BodySpec {
            constituents: points,
            surface: Surface::Balls(0.3),
            type_index: 1,
            velocity: [0.1, -0.2, 0.05],
            angular_velocity: [0.7, -1.3, 2.1],
            fixed: false,
        };
        let bodies = Bodies::<D3>::new(vec![spec], &model(), ([20.0; 3], [true; 3]), vec![], 0, None, 0.01);
        let (p0, l0) = bodies.momentum();
        let e0: f64 = bodies.kinetic_energies().iter().map(|(t, r)| t + r).sum();
        let mut worst: f64 = 0.0;
        for _ in 0..20000 {
            Solid::<D3>::kick(&bodies, 0.005);
            Solid::<D3>::drift(&bodies, 0.01);
            Solid::<D3>::kick(&bodies, 0.005);
            let e: f64 = bodies.kinetic_energies().iter().map(|(t, r)| t + r).sum();
            worst = worst.max((e - e0).abs() / e0);
        }
        let (p, l) = bodies.momentum();
        let s = bodies.states()[0];
        for a in 0..3 {
            assert_eq!(p[a], p0[a], "momentum");
            assert!((l[a] - l0[a]).abs() < 1e-10, "angular momentum {l:?} {l0:?}");
            assert_eq!(s.angular_momentum[a], bodies.states()[0].angular_momentum[a]);
        }
        // Twenty thousand steps turned it about a hundred times.
        assert!(worst < 1e-4, "energy drift {worst}");
        let q = s.orientation;
        assert!((q.iter().map(|x| x * x).sum::<f64>() - 1.0).abs() < 1e-14);
    }
}
