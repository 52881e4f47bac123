//! O(N) neighbour search: a cell list builds a Verlet list with a skin.
//!
//! The list is "full": particle i lists every j within `cutoff + skin`, and j lists i.
//! Each pair force is then computed from both sides and summed into its own particle
//! only, which needs no atomics or locks and makes the result independent of the
//! thread count; the two evaluations give bitwise opposite forces (see
//! [`crate::model::pair_force`]), so Newton's third law holds exactly pair by pair.
//!
//! The list is rebuilt when some particle has moved more than `skin/2` since the last
//! build (then no pair within the cutoff can be missing). Building is a pure function
//! of the positions and their storage order, so rebuilding from the saved reference
//! positions after a restart gives back exactly the same list.

use crate::math::{Dim, VectorOps};
use crate::system::SimBox;
use rayon::prelude::*;

/// Particles per chunk of parallel work: fixed, so that results never depend on the
/// number of threads.
pub const CHUNK: usize = 512;

/// A cell grid covering the box (periodic axes) or the particles' extent (open axes),
/// with cells of edge ≥ `range / reach`, so that all partners within `range` of a
/// particle lie in the cells up to `reach` away along each axis.
#[derive(Clone, Debug)]
struct Grid {
    counts: [usize; 3],
    origin: [f64; 3],
    inv_size: [f64; 3],
    reach: usize,
    /// Whether every periodic axis has at least `2 reach + 1` cells, so that each
    /// stencil cell is distinct and carries one fixed periodic shift (no minimum image
    /// per pair). Otherwise the stencil is deduplicated and pairs use the minimum image.
    shifted: bool,
}

impl Grid {
    fn new<D: Dim>(positions: &[D::Vector], sim_box: &SimBox<D>, range: f64, reach: usize) -> Grid {
        let mut g = Grid {
            counts: [1; 3],
            origin: [0.0; 3],
            inv_size: [0.0; 3],
            reach,
            shifted: true,
        };
        // Never more cells than about 2N in all (open boxes that spread out).
        let cap = (2.0 * positions.len() as f64).powf(1.0 / D::D as f64).max(1.0);
        for k in 0..D::D {
            let (lo, extent) = if sim_box.periodic[k] {
                (0.0, sim_box.lengths[k])
            } else {
                let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                for x in positions {
                    lo = lo.min(x[k]);
                    hi = hi.max(x[k]);
                }
                if positions.is_empty() {
                    (0.0, 1.0)
                } else {
                    (lo, (hi - lo).max(range))
                }
            };
            let n = (extent * reach as f64 / range).clamp(1.0, cap) as usize;
            g.counts[k] = n.max(1);
            g.origin[k] = lo;
            g.inv_size[k] = g.counts[k] as f64 / extent;
            if sim_box.periodic[k] && g.counts[k] < 2 * reach + 1 {
                g.shifted = false;
            }
        }
        g
    }

    /// The finest grid that allows fixed shifts (reach 2, then 1), else reach 1 with
    /// the minimum image.
    fn best<D: Dim>(positions: &[D::Vector], sim_box: &SimBox<D>, range: f64) -> Grid {
        let fine = Grid::new(positions, sim_box, range, 2);
        if fine.shifted {
            return fine;
        }
        Grid::new(positions, sim_box, range, 1)
    }

    fn total(&self) -> usize {
        self.counts[0] * self.counts[1] * self.counts[2]
    }

    #[inline(always)]
    fn coords<D: Dim>(&self, x: D::Vector) -> [usize; 3] {
        let mut c = [0usize; 3];
        for k in 0..D::D {
            // Truncation is the floor here (the argument is clamped at 0 first).
            let v = ((x[k] - self.origin[k]) * self.inv_size[k]).max(0.0) as usize;
            c[k] = v.min(self.counts[k] - 1);
        }
        c
    }

    #[inline(always)]
    fn index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.counts[1] + c[1]) * self.counts[0] + c[0]
    }

    /// The cells near `c` with the periodic shift of each (the vector to add to a
    /// position in that cell to bring it next to `c`), in a fixed order. Without
    /// fixed shifts the cells are deduplicated and the shifts are zero.
    fn stencil_into<D: Dim>(&self, c: [usize; 3], sim_box: &SimBox<D>, out: &mut Vec<(usize, D::Vector)>) {
        let r = self.reach as i64;
        // Per axis: at most 2 reach + 1 = 5 (cell, shift) entries, without allocating.
        let axis = |k: usize| -> ([(usize, f64); 5], usize) {
            let mut v = [(0usize, 0.0f64); 5];
            if k >= D::D {
                return (v, 1);
            }
            let n = self.counts[k] as i64;
            let mut len = 0;
            for o in -r..=r {
                let x = c[k] as i64 + o;
                let (x, shift) = if sim_box.periodic[k] {
                    let w = x.rem_euclid(n);
                    let wraps = (x - w) / n; // -1, 0 or 1 (more only without fixed shifts)
                    (w, wraps as f64 * sim_box.lengths[k])
                } else if x < 0 || x >= n {
                    continue;
                } else {
                    (x, 0.0)
                };
                if self.shifted {
                    v[len] = (x as usize, shift);
                    len += 1;
                } else if !v[..len].iter().any(|&(y, _)| y == x as usize) {
                    v[len] = (x as usize, 0.0);
                    len += 1;
                }
            }
            (v, len)
        };
        let ((ax, nx), (ay, ny), (az, nz)) = (axis(0), axis(1), axis(2));
        let (ax, ay, az) = (&ax[..nx], &ay[..ny], &az[..nz]);
        out.clear();
        for &(z, sz) in az {
            for &(y, sy) in ay {
                let row = (z * self.counts[1] + y) * self.counts[0];
                for &(x, sx) in ax {
                    out.push((row + x, D::vector_from_xyz([sx, sy, sz])));
                }
            }
        }
    }
}

/// Particles binned by cell: `particles[starts[c]..starts[c + 1]]`.
struct Bins {
    grid: Grid,
    starts: Vec<usize>,
    particles: Vec<u32>,
}

fn bin<D: Dim>(positions: &[D::Vector], grid: Grid) -> Bins {
    let cell_of: Vec<usize> = positions
        .par_iter()
        .with_min_len(CHUNK)
        .map(|&x| grid.index(grid.coords::<D>(x)))
        .collect();
    let mut starts = vec![0usize; grid.total() + 1];
    for &c in &cell_of {
        starts[c + 1] += 1;
    }
    for c in 0..grid.total() {
        starts[c + 1] += starts[c];
    }
    let mut fill = starts.clone();
    let mut particles = vec![0u32; positions.len()];
    for (i, &c) in cell_of.iter().enumerate() {
        particles[fill[c]] = i as u32;
        fill[c] += 1;
    }
    Bins {
        grid,
        starts,
        particles,
    }
}

/// A storage order that groups particles by cell (stable), for memory locality.
pub fn cell_order<D: Dim>(positions: &[D::Vector], sim_box: &SimBox<D>, range: f64) -> Vec<usize> {
    let grid = Grid::new(positions, sim_box, range, 1);
    bin::<D>(positions, grid)
        .particles
        .iter()
        .map(|&i| i as usize)
        .collect()
}

/// A Verlet neighbour list with a skin, in compressed rows.
#[derive(Clone, Debug)]
pub struct NeighborList<D: Dim> {
    /// The list radius minus the skin: the largest pair cutoff.
    pub cutoff: f64,
    /// The skin.
    pub skin: f64,
    /// Row starts: the neighbours of i are `neighbors[starts[i]..starts[i + 1]]`.
    pub starts: Vec<usize>,
    /// Neighbour indices.
    pub neighbors: Vec<u32>,
    /// The positions the list was built from.
    pub reference: Vec<D::Vector>,
    /// How many times the list has been built.
    pub builds: u64,
}

impl<D: Dim> NeighborList<D> {
    /// An empty list for pair cutoffs up to `cutoff`, with `skin`.
    pub fn new(cutoff: f64, skin: f64) -> Self {
        NeighborList {
            cutoff,
            skin,
            starts: vec![0],
            neighbors: vec![],
            reference: vec![],
            builds: 0,
        }
    }

    /// The list radius `cutoff + skin`.
    pub fn range(&self) -> f64 {
        self.cutoff + self.skin
    }

    /// Whether a particle has moved more than `skin/2` since the last build.
    pub fn needs_rebuild(&self, positions: &[D::Vector], sim_box: &SimBox<D>) -> bool {
        if self.reference.len() != positions.len() {
            return true;
        }
        let limit = 0.25 * self.skin * self.skin;
        positions
            .par_iter()
            .with_min_len(CHUNK)
            .zip(self.reference.par_iter())
            .any(|(&x, &x0)| {
                let d = sim_box.minimum_image(x - x0);
                let d2 = d.dot(d);
                d2 > limit || d2.is_nan()
            })
    }

    /// Build the list from `positions` (which become the reference).
    pub fn build(&mut self, positions: &[D::Vector], sim_box: &SimBox<D>) {
        let range = self.range();
        let range2 = range * range;
        let bins = bin::<D>(positions, Grid::best(positions, sim_box, range));
        let n = positions.len();
        let g = &bins.grid;
        let shifted = g.shifted;
        // Cell by cell, in fixed chunks of cells: each cell's stencil is made once,
        // into a buffer reused across the chunk (no stencil is stored per cell).
        let cells = g.total();
        let per_chunk = CHUNK.div_ceil(8).max(1);
        let parts: Vec<(Vec<u32>, Vec<u32>, Vec<u32>)> = (0..cells.div_ceil(per_chunk))
            .into_par_iter()
            .map(|chunk| {
                let (mut who, mut counts, mut list) = (vec![], vec![], vec![]);
                let mut stencil = Vec::with_capacity(125);
                for c in chunk * per_chunk..((chunk + 1) * per_chunk).min(cells) {
                    let members = &bins.particles[bins.starts[c]..bins.starts[c + 1]];
                    if members.is_empty() {
                        continue;
                    }
                    let cc = [
                        c % g.counts[0],
                        (c / g.counts[0]) % g.counts[1],
                        c / (g.counts[0] * g.counts[1]),
                    ];
                    g.stencil_into::<D>(cc, sim_box, &mut stencil);
                    for &i in members {
                        let xi = positions[i as usize];
                        let before = list.len();
                        for &(c2, shift) in &stencil {
                            let xs = xi - shift;
                            for &j in &bins.particles[bins.starts[c2]..bins.starts[c2 + 1]] {
                                if j == i {
                                    continue;
                                }
                                let d = if shifted {
                                    xs - positions[j as usize]
                                } else {
                                    sim_box.minimum_image(xi - positions[j as usize])
                                };
                                if d.dot(d) < range2 {
                                    list.push(j);
                                }
                            }
                        }
                        who.push(i);
                        counts.push((list.len() - before) as u32);
                    }
                }
                (who, counts, list)
            })
            .collect();
        // Assemble the rows in particle order.
        let mut count = vec![0usize; n];
        for (who, counts, _) in &parts {
            for (&i, &k) in who.iter().zip(counts) {
                count[i as usize] = k as usize;
            }
        }
        self.starts.clear();
        self.starts.reserve(n + 1);
        self.starts.push(0);
        for i in 0..n {
            let last = self.starts[i];
            self.starts.push(last + count[i]);
        }
        self.neighbors.clear();
        self.neighbors.resize(self.starts[n], 0);
        for (who, counts, list) in &parts {
            let mut at = 0;
            for (&i, &k) in who.iter().zip(counts) {
                let s0 = self.starts[i as usize];
                self.neighbors[s0..s0 + k as usize].copy_from_slice(&list[at..at + k as usize]);
                at += k as usize;
            }
        }
        self.neighbors.shrink_to_fit();
        self.reference.clear();
        self.reference.extend_from_slice(positions);
        self.builds += 1;
    }

    /// The neighbours of particle i.
    #[inline(always)]
    pub fn of(&self, i: usize) -> &[u32] {
        &self.neighbors[self.starts[i]..self.starts[i + 1]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Vect, D2, D3};
    use crate::rng::{Rng, Stream};

    fn brute<D: Dim>(pos: &[D::Vector], b: &SimBox<D>, range: f64) -> Vec<Vec<u32>> {
        (0..pos.len())
            .map(|i| {
                let mut v: Vec<u32> = (0..pos.len())
                    .filter(|&j| {
                        j != i && {
                            let d = b.minimum_image(pos[i] - pos[j]);
                            d.dot(d) < range * range
                        }
                    })
                    .map(|j| j as u32)
                    .collect();
                v.sort();
                v
            })
            .collect()
    }

    fn check<D: Dim>(b: SimBox<D>, n: usize, cutoff: f64, skin: f64) {
        let rng = Rng::new(5, Stream::InitialPositions);
        let pos: Vec<D::Vector> = (0..n as u32)
            .map(|t| {
                let u = rng.particle_uniforms(0, 0, 0, t);
                let mut x = D::Vector::zero();
                for k in 0..D::D {
                    x[k] = u[k] * b.lengths[k];
                }
                x
            })
            .collect();
        let mut nl = NeighborList::<D>::new(cutoff, skin);
        nl.build(&pos, &b);
        let want = brute(&pos, &b, cutoff + skin);
        for i in 0..n {
            let mut got = nl.of(i).to_vec();
            got.sort();
            assert_eq!(got, want[i], "particle {i}");
        }
    }

    #[test]
    fn matches_brute_force_in_periodic_open_and_small_boxes() {
        check::<D3>(SimBox::new(Vect([5.0, 4.0, 6.0]), [true; 3]), 400, 1.0, 0.3);
        check::<D3>(SimBox::new(Vect([2.7, 2.7, 2.7]), [true; 3]), 100, 1.0, 0.3);
        check::<D3>(SimBox::new(Vect([5.0, 5.0, 5.0]), [false, true, false]), 300, 1.0, 0.3);
        check::<D2>(SimBox::new(Vect([7.0, 5.0]), [true; 3]), 300, 1.0, 0.25);
        check::<D2>(SimBox::new(Vect([7.0, 5.0]), [false; 3]), 300, 1.0, 0.25);
    }
}
