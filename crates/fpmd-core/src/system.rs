//! The state: the simulation box and the particles (MODEL.md §1).
//!
//! Particles are stored as structure-of-arrays with plural names. Each particle has a
//! global `tag` (0..N) that never changes; the storage order may change (particles are
//! sorted by cell for memory locality), so everything random is keyed by tags and
//! every output is written in tag order.

use crate::math::{Dim, VectorOps};

/// An orthorhombic box, periodic or open along each axis.
#[derive(Clone, Debug, PartialEq)]
pub struct SimBox<D: Dim> {
    /// Edge lengths. Along an open axis this is the region the particles start in
    /// (and the volume used for the pressure), not a wall.
    pub lengths: D::Vector,
    /// Whether each axis (of the first D) is periodic.
    pub periodic: [bool; 3],
}

impl<D: Dim> SimBox<D> {
    /// A box of the given lengths, periodic along the axes where `periodic` is true.
    pub fn new(lengths: D::Vector, periodic: [bool; 3]) -> Self {
        SimBox { lengths, periodic }
    }

    /// The volume (area in 2D).
    pub fn volume(&self) -> f64 {
        (0..D::D).map(|k| self.lengths[k]).product()
    }

    /// Whether the box is open along every axis (angular momentum is conserved).
    pub fn is_open(&self) -> bool {
        (0..D::D).all(|k| !self.periodic[k])
    }

    /// The minimum-image separation of two positions inside the box (so that each
    /// component of `d` is within (-L, L)). Exactly antisymmetric:
    /// `minimum_image(-d) == -minimum_image(d)` bitwise.
    ///
    /// A compare-and-shift rather than `d - L round(d/L)`: `f64::round` is a library
    /// call on baseline x86-64, and this function runs for every pair.
    #[inline(always)]
    pub fn minimum_image(&self, mut d: D::Vector) -> D::Vector {
        for k in 0..D::D {
            if self.periodic[k] {
                let l = self.lengths[k];
                if d[k] > 0.5 * l {
                    d[k] -= l;
                } else if d[k] < -0.5 * l {
                    d[k] += l;
                }
            }
        }
        d
    }

    /// Wrap a position into [0, L) along periodic axes; returns the image shifts made.
    #[inline(always)]
    pub fn wrap(&self, x: &mut D::Vector, image: &mut [i32; 3]) {
        for k in 0..D::D {
            if self.periodic[k] {
                let l = self.lengths[k];
                if x[k] < 0.0 || x[k] >= l {
                    let s = (x[k] / l).floor();
                    x[k] -= s * l;
                    if x[k] >= l {
                        // x was a tiny negative number: x + l rounds to l.
                        x[k] = 0.0;
                    }
                    image[k] += s as i32;
                }
            }
        }
    }
}

/// The particles, structure-of-arrays.
#[derive(Clone, Debug, PartialEq)]
pub struct Particles<D: Dim> {
    /// Positions r_i (wrapped into the box along periodic axes).
    pub positions: Vec<D::Vector>,
    /// Velocities v_i.
    pub velocities: Vec<D::Vector>,
    /// Angular velocities ω_i (zero and unchanged for frozen types).
    pub spins: Vec<D::Spin>,
    /// Type indices.
    pub types: Vec<u32>,
    /// Global tags, a permutation of 0..N.
    pub tags: Vec<u32>,
    /// Periodic image counters: unwrapped position = r + image · L.
    pub images: Vec<[i32; 3]>,
}

impl<D: Dim> Particles<D> {
    /// `n` particles at the origin, at rest, of type 0, tagged 0..n.
    pub fn new(n: usize) -> Self {
        Particles {
            positions: vec![D::Vector::zero(); n],
            velocities: vec![D::Vector::zero(); n],
            spins: vec![D::Spin::zero(); n],
            types: vec![0; n],
            tags: (0..n as u32).collect(),
            images: vec![[0; 3]; n],
        }
    }

    /// The number of particles.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// Whether there are no particles.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Reorder every array by `order` (new index k holds old index `order[k]`).
    pub fn permute(&mut self, order: &[usize]) {
        permute(&mut self.positions, order);
        permute(&mut self.velocities, order);
        permute(&mut self.spins, order);
        permute(&mut self.types, order);
        permute(&mut self.tags, order);
        permute(&mut self.images, order);
    }

    /// The storage index of each tag: `index[tag]`.
    pub fn index_by_tag(&self) -> Vec<usize> {
        let mut idx = vec![0; self.len()];
        for (k, &t) in self.tags.iter().enumerate() {
            idx[t as usize] = k;
        }
        idx
    }
}

/// Reorder `v` by `order` (new index k holds old index `order[k]`): the one permutation
/// applied to every per-particle array.
pub(crate) fn permute<T: Copy>(v: &mut Vec<T>, order: &[usize]) {
    let out: Vec<T> = order.iter().map(|&k| v[k]).collect();
    *v = out;
}
