//! The cell list and the fixed, parallel order in which pairs are visited.
//!
//! Every evaluation of the pair interactions (forces and torques, and the pairwise
//! friction sweep of the pair-split integrator) visits each pair within the cutoff exactly once,
//! applies it to both particles (Newton's third law pair by pair), and does so in an
//! order that does not depend on the number of threads:
//!
//! - The box is cut into cells of edge ≥ the largest cutoff, with an even number
//!   (≥ 4) of cells along each periodic axis, or a single cell there (small boxes).
//!   Particles are stored sorted by cell and, inside a cell, by tag (redone whenever
//!   the positions have changed), so a cell is a contiguous range of the arrays and
//!   the storage order depends on nothing but the positions and the tags: not on
//!   history, threads or how the box is split between processes ([`crate::domain`]).
//! - A pair belongs to the 2×…×2 *block* of cells whose lowest corner is the per-axis
//!   minimum of its two cells (periodically). A block owns the cell pairs `(a, b)` of
//!   its 2^D slots with `a & b == 0` (no axis on which both are at offset 1): the cell
//!   itself and half of its neighbours, 14 cell pairs in 3D and 5 in 2D.
//! - Blocks are coloured by the parity of their corner (2^D colours). Two blocks of one
//!   colour share no cell, so they share no particle and write to disjoint parts of
//!   the arrays. The colours run one after another; the blocks of a colour run in
//!   parallel; inside a block the pairs run in a fixed order.
//!
//! Each particle therefore receives its pair terms in the same order for any thread
//! count, and the sums are bit-identical. Blocks are handed out in fixed groups whose
//! accumulators come back in group order ([`CellList::for_each_block`]); sums that do
//! not depend on the order of their terms (the virial, [`crate::exact`]) are folded
//! thread by thread instead ([`CellList::fold_blocks_hooked`]).
//!
//! With fixed periodic shifts per cell pair no pair needs the minimum image, except
//! along periodic axes that have a single cell (boxes shorter than 4 cutoffs there).

use crate::boundary::SimBox;
use crate::math::{Dim, VectorOps};
use crate::state::SortBuffers;
use crate::threads::share_start;
use crate::threads::CHUNK;
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};

/// Blocks per unit of parallel work: fixed, so that per-group sums do not depend on
/// the thread count.
pub const BLOCK_GROUP: usize = 8;

/// What sizes the cell grid besides the box: the number of particles and their
/// extent along each axis (used along open axes). Spans of parts of the system merge
/// exactly ([`GridSpan::merge`]), so processes that each hold a part build the grid
/// of the whole.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridSpan {
    /// The number of particles.
    pub count: usize,
    /// The smallest coordinate along each axis.
    pub lo: [f64; 3],
    /// The largest coordinate along each axis.
    pub hi: [f64; 3],
}

impl GridSpan {
    /// The span of `positions` in `sim_box`: bounds along its open axes only (the grid
    /// does not read them along periodic ones).
    pub fn of<D: Dim>(positions: &[D::Vector], sim_box: &SimBox<D>) -> Self {
        let mut s = GridSpan {
            count: positions.len(),
            lo: [f64::INFINITY; 3],
            hi: [f64::NEG_INFINITY; 3],
        };
        for k in (0..D::D).filter(|&k| !sim_box.periodic[k]) {
            for x in positions {
                s.lo[k] = s.lo[k].min(x[k]);
                s.hi[k] = s.hi[k].max(x[k]);
            }
        }
        s
    }

    /// The span of the union of two sets (exact: counts add, bounds are min and max).
    pub fn merge(&self, o: &GridSpan) -> GridSpan {
        let mut s = *self;
        s.count += o.count;
        for k in 0..3 {
            s.lo[k] = s.lo[k].min(o.lo[k]);
            s.hi[k] = s.hi[k].max(o.hi[k]);
        }
        s
    }
}

/// A box of cells `lo[k]..hi[k]` along each axis: the cells one process owns.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CellRange {
    /// The first cell along each axis.
    pub lo: [usize; 3],
    /// One past the last cell along each axis.
    pub hi: [usize; 3],
}

impl CellRange {
    /// Whether the cell at `c` lies in the range.
    #[inline(always)]
    pub fn contains(&self, c: [usize; 3]) -> bool {
        (0..3).all(|k| c[k] >= self.lo[k] && c[k] < self.hi[k])
    }
}

/// Where a colour hook is called: before the blocks of a colour run, or after.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pass {
    /// Before the blocks of the colour.
    Before,
    /// After them.
    After,
}

/// The cell grid: cells of edge ≥ the largest cutoff.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Grid {
    pub(crate) counts: [usize; 3],
    origin: [f64; 3],
    inv_size: [f64; 3],
    /// Periodic with more than one cell: neighbours across the edge wrap (in the
    /// block pass; the sheared y boundary has a pass of its own).
    pub(crate) wraps: [bool; 3],
    lengths: [f64; 3],
    /// Lees–Edwards with more than one cell along y: `(δ, γ̇ L_y)`.
    shear: Option<(f64, f64)>,
}

impl Grid {
    pub(crate) fn new<D: Dim>(span: &GridSpan, sim_box: &SimBox<D>, cutoff: f64) -> Self {
        let mut g = Grid {
            counts: [1; 3],
            origin: [0.0; 3],
            inv_size: [0.0; 3],
            wraps: [false; 3],
            lengths: [0.0; 3],
            shear: None,
        };
        // At most about N cells in all (open boxes that spread out).
        let cap = (span.count as f64).powf(1.0 / D::D as f64).max(1.0);
        for k in 0..D::D {
            let (lo, extent) = if sim_box.periodic[k] {
                (0.0, sim_box.lengths[k])
            } else if span.count == 0 {
                (0.0, 1.0)
            } else {
                let (lo, hi) = (span.lo[k], span.hi[k]);
                (lo, (hi - lo).max(cutoff) * (1.0 + 1e-12))
            };
            let mut n = (extent / cutoff).floor().clamp(1.0, cap) as usize;
            if sim_box.periodic[k] {
                n -= n % 2;
                if n < 4 {
                    n = 1;
                }
            }
            g.counts[k] = n.max(1);
            g.origin[k] = lo;
            g.inv_size[k] = g.counts[k] as f64 / extent;
            g.wraps[k] = sim_box.periodic[k] && g.counts[k] > 1;
            g.lengths[k] = sim_box.lengths[k];
        }
        if sim_box.is_sheared() {
            if g.counts[1] > 1 {
                g.wraps[1] = false;
                g.shear = Some((sim_box.shear_offset, sim_box.shear_velocity()));
            } else {
                // One cell along y: pairs across the sheared boundary have images
                // displaced by δ along x, so x cannot be cut into cells either.
                g.counts[0] = 1;
                g.inv_size[0] = 1.0 / sim_box.lengths[0];
                g.wraps[0] = false;
            }
        }
        g
    }

    pub(crate) fn total(&self) -> usize {
        self.counts[0] * self.counts[1] * self.counts[2]
    }

    #[inline(always)]
    pub(crate) fn coords_of<D: Dim>(&self, x: D::Vector) -> [usize; 3] {
        let mut c = [0usize; 3];
        for k in 0..D::D {
            // Truncation is the floor here: the argument is clamped at 0 first.
            let v = ((x[k] - self.origin[k]) * self.inv_size[k]).max(0.0) as usize;
            c[k] = v.min(self.counts[k] - 1);
        }
        c
    }

    #[inline(always)]
    pub(crate) fn cell_of<D: Dim>(&self, x: D::Vector) -> usize {
        self.index(self.coords_of::<D>(x))
    }

    /// [`Grid::cell_of`] of each of `positions`, into `out`: four at a time on a
    /// processor with AVX2 in 3D, the same cells.
    pub(crate) fn cells_of<D: Dim>(&self, positions: &[D::Vector], out: &mut [u32]) {
        assert_eq!(positions.len(), out.len());
        #[cfg(target_arch = "x86_64")]
        if D::D == 3 && crate::neighbor::scan::Isa::detect() != crate::neighbor::scan::Isa::Scalar {
            // SAFETY: the processor has AVX2.
            return unsafe { self.cells_of_avx2(D::flat(positions), out) };
        }
        for (c, &x) in out.iter_mut().zip(positions) {
            *c = self.cell_of::<D>(x) as u32;
        }
    }

    /// [`Grid::cells_of`] for 3D positions (components one after another), four at a
    /// time. Each coordinate is clamped to `[0, n_k - 1]` before it is truncated,
    /// where `cell_of` truncates and then takes the smaller of that and `n_k - 1`: the
    /// same cell (a NaN, which `cell_of`'s `max` takes to 0, the `max` here takes to
    /// 0 too); the index is the same sum and products, in 32 bits, as the cell
    /// numbers are.
    ///
    /// # Safety
    /// The processor must have AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn cells_of_avx2(&self, x: &[f64], out: &mut [u32]) {
        use std::arch::x86_64::*;
        let n = out.len();
        assert!(x.len() == 3 * n && self.total() <= 1 << 32 && self.counts.iter().all(|&c| c <= 1 << 31));
        let zero = _mm256_setzero_pd();
        let axis = |k: usize| {
            (
                _mm256_set1_pd(self.origin[k]),
                _mm256_set1_pd(self.inv_size[k]),
                _mm256_set1_pd((self.counts[k] - 1) as f64),
            )
        };
        let (ax, ay, az) = (axis(0), axis(1), axis(2));
        let cell = |c: __m256d, (origin, inv, top): (__m256d, __m256d, __m256d)| {
            let v = _mm256_max_pd(_mm256_mul_pd(_mm256_sub_pd(c, origin), inv), zero);
            _mm256_cvttpd_epi32(_mm256_min_pd(v, top))
        };
        let (nx, ny) = (
            _mm_set1_epi32(self.counts[0] as i32),
            _mm_set1_epi32(self.counts[1] as i32),
        );
        let mut i = 0;
        while i + 4 <= n {
            // SAFETY: the 12 numbers from 3i are in `x`.
            let (cx, cy, cz) = unsafe {
                let p = x.as_ptr().add(3 * i);
                crate::neighbor::scan::columns(_mm256_loadu_pd(p), _mm256_loadu_pd(p.add(4)), _mm256_loadu_pd(p.add(8)))
            };
            let (ix, iy, iz) = (cell(cx, ax), cell(cy, ay), cell(cz, az));
            let index = _mm_add_epi32(_mm_mullo_epi32(_mm_add_epi32(_mm_mullo_epi32(iz, ny), iy), nx), ix);
            // SAFETY: i + 4 <= n.
            unsafe { _mm_storeu_si128(out.as_mut_ptr().add(i).cast::<__m128i>(), index) };
            i += 4;
        }
        for k in i..n {
            out[k] = self.cell_of::<crate::math::D3>(crate::math::Vect([x[3 * k], x[3 * k + 1], x[3 * k + 2]])) as u32;
        }
    }

    #[inline(always)]
    pub(crate) fn index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.counts[1] + c[1]) * self.counts[0] + c[0]
    }

    /// The coordinates of cell `i`.
    #[inline(always)]
    pub(crate) fn coords(&self, i: usize) -> [usize; 3] {
        let x = i % self.counts[0];
        let y = (i / self.counts[0]) % self.counts[1];
        [x, y, i / (self.counts[0] * self.counts[1])]
    }

    /// The colours that exist: a colour's bit k is the parity of the block corners
    /// along k, and only bit 0 exists along an axis of one cell.
    pub(crate) fn colour_ids<D: Dim>(&self) -> Vec<usize> {
        (0..1usize << D::D)
            .filter(|&c| (0..D::D).all(|k| self.counts[k] > 1 || (c >> k) & 1 == 0))
            .collect()
    }

    /// The cell at slot `s` (a bit per axis: +1 along it) of the block at `corner`,
    /// and whether the slot exists (not past an open edge or along a one-cell axis);
    /// with the periodic shift of its image.
    pub(crate) fn slot<D: Dim>(&self, corner: [usize; 3], s: usize) -> Option<([usize; 3], D::Vector)> {
        let mut c = corner;
        let mut shift = D::Vector::zero();
        for k in 0..D::D {
            if (s >> k) & 1 == 0 {
                continue;
            }
            if self.counts[k] == 1 {
                return None;
            }
            c[k] += 1;
            if c[k] == self.counts[k] {
                if self.wraps[k] {
                    c[k] = 0;
                    shift[k] = self.lengths[k];
                } else {
                    return None;
                }
            }
        }
        Some((c, shift))
    }
}

/// Particles binned by cell, for a storage order sorted by cell.
#[derive(Clone, Debug, PartialEq)]
pub struct CellList {
    pub(crate) grid: Grid,
    /// Only the blocks whose corner lies here are visited (None: all).
    domain: Option<CellRange>,
    /// Cell c holds the particles `starts[c]..starts[c + 1]` of the storage order.
    starts: Vec<usize>,
    /// Some periodic axis has a single cell: pairs need the minimum image.
    needs_image: bool,
}

/// A partner cell of one cell in a block: the particles `range` (only those after i
/// when `same`, the cell itself). The separation of i and a partner j is
/// `x_i - x_j - shift`.
#[derive(Clone, Copy, Debug)]
pub struct Partner<D: Dim> {
    /// The partner cell's particle range.
    pub range: (usize, usize),
    /// Whether the partner is the cell itself (pairs i < j only).
    pub same: bool,
    /// The periodic shift of the partner's image relative to the cell's.
    pub shift: D::Vector,
    /// The velocity of the partner's image relative to the partner (Lees–Edwards):
    /// the pair's relative velocity is `v_i - v_j - vshift`.
    pub vshift: D::Vector,
}

/// The cell pairs a block owns, grouped by their first cell: a row per cell of the
/// block that has partners (at most 4 rows and 14 partners, in 3D). Inside the grid
/// the rows and runs are fixed, and a row or a run may be empty.
pub struct BlockPairs<D: Dim> {
    rows: [((usize, usize), usize, usize); 4],
    nrows: usize,
    partners: [Partner<D>; 14],
    /// Every partner's image the cell's own: no shift, no velocity shift.
    unshifted: bool,
    /// Every one of the 14 partners' shifts zero (so a block inside the grid need not
    /// write them).
    zeroed: bool,
    /// Inside the grid in 3D: the particles of the next block of the colour along x
    /// (the 2 × 1 × 1 cells past each of this block's four x-pairs of cells), about as
    /// many as this block's own; empty ranges elsewhere.
    ahead: [(usize, usize); 4],
}

impl<D: Dim> BlockPairs<D> {
    /// Set `unshifted` from the first `np` partners, the ones a general or edge
    /// form wrote, and `zeroed` with it (the others may keep an earlier block's).
    fn note_shifts(&mut self, np: usize) {
        let zero = |v: D::Vector| D::vector_xyz(v).iter().all(|c| c.to_bits() == 0);
        self.unshifted = self.partners[..np].iter().all(|p| zero(p.shift) && zero(p.vshift));
        self.zeroed &= self.unshifted;
    }

    fn empty() -> Self {
        let none = Partner {
            range: (0, 0),
            same: false,
            shift: D::Vector::zero(),
            vshift: D::Vector::zero(),
        };
        BlockPairs {
            rows: [((0, 0), 0, 0); 4],
            nrows: 0,
            partners: [none; 14],
            unshifted: false,
            zeroed: true,
            ahead: [(0, 0); 4],
        }
    }

    /// The particles the next block along x will visit, for fetching them into the
    /// cache ahead of it: an estimate (the next x-pair of cells holds about as many
    /// particles as this one), exact in nothing that matters; empty ranges but for
    /// blocks inside the grid in 3D.
    #[inline(always)]
    pub fn ahead(&self) -> &[(usize, usize); 4] {
        &self.ahead
    }

    /// Whether no partner is an image: every shift and velocity shift zero (`+0.0`,
    /// to the bit), as inside the grid.
    #[inline(always)]
    pub fn unshifted(&self) -> bool {
        self.unshifted
    }

    /// The rows in their fixed order: a cell's particle range and its partners.
    #[inline(always)]
    pub fn rows(&self) -> impl Iterator<Item = ((usize, usize), &[Partner<D>])> {
        self.rows[..self.nrows]
            .iter()
            .map(|&(range, lo, hi)| (range, &self.partners[lo..hi]))
    }
}

/// The rows of a block of 2^d cells (module docs): slot a against the slots b ≥ a
/// with `a & b == 0` (itself only for the corner, slot 0), in this fixed order.
fn slot_rows(d: usize) -> &'static [(usize, &'static [usize])] {
    match d {
        2 => &[(0, &[0, 1, 2, 3]), (1, &[2])],
        3 => &[(0, &[0, 1, 2, 3, 4, 5, 6, 7]), (1, &[2, 4, 6]), (2, &[4, 5]), (3, &[4])],
        _ => unreachable!("dimension {d}"),
    }
}

/// [`slot_rows`] as runs of slots that are neighbours along x (slot s and s + 1, s
/// even), for blocks inside the grid: each row's slot and its runs, first to last
/// slot.
fn interior_runs(d: usize) -> &'static [(usize, &'static [(usize, usize)])] {
    match d {
        2 => &[(0, &[(0, 1), (2, 3)]), (1, &[(2, 2)])],
        3 => &[
            (0, &[(0, 1), (2, 3), (4, 5), (6, 7)]),
            (1, &[(2, 2), (4, 4), (6, 6)]),
            (2, &[(4, 5)]),
            (3, &[(4, 4)]),
        ],
        _ => unreachable!("dimension {d}"),
    }
}

impl CellList {
    /// Bin `positions` into cells of edge ≥ `cutoff`; return the list for the sorted
    /// order and that order (new index k holds old index `order[k]`): by cell, and by
    /// tag inside a cell.
    pub fn sorted<D: Dim>(
        positions: &[D::Vector],
        tags: &[u32],
        sim_box: &SimBox<D>,
        cutoff: f64,
    ) -> (CellList, Vec<u32>) {
        let mut buffers = SortBuffers::default();
        let span = GridSpan::of::<D>(positions, sim_box);
        let list = Self::sort_into::<D>(positions, tags, &span, sim_box, cutoff, None, &mut buffers);
        (list, buffers.order)
    }

    /// As [`CellList::sorted`], in `buffers`, which hold the order afterwards
    /// ([`SortBuffers::order`]) and are reused from one sort to the next; for a grid
    /// sized by `span` (the whole system's, when these positions are one process's
    /// part) and visiting only the blocks whose corner lies in `domain`.
    pub fn sort_into<D: Dim>(
        positions: &[D::Vector],
        tags: &[u32],
        span: &GridSpan,
        sim_box: &SimBox<D>,
        cutoff: f64,
        domain: Option<CellRange>,
        buffers: &mut SortBuffers,
    ) -> CellList {
        assert_eq!(positions.len(), tags.len(), "a tag per position");
        let grid = Grid::new(span, sim_box, cutoff);
        let n = positions.len();
        // Every slot of both is written below: no zeroing once they have this length.
        let (cell_of, order) = (&mut buffers.words, &mut buffers.order);
        cell_of.resize(n, 0);
        order.resize(n, 0);
        let total = grid.total();
        // By a team of the pool's threads if there are several and a chunk of
        // particles for each.
        let threads = rayon::current_num_threads();
        let starts = if threads > 1 && n >= threads * CHUNK {
            sort_shared::<D>(&grid, positions, tags, threads, buffers)
        } else {
            grid.cells_of::<D>(positions, cell_of);
            let starts = counting_sort(cell_of, total, &mut buffers.counts, order);
            for c in 0..total {
                sort_cell_by_tag(&mut order[starts[c]..starts[c + 1]], tags);
            }
            starts
        };
        let needs_image = (0..D::D).any(|k| sim_box.periodic[k] && grid.counts[k] == 1);
        CellList {
            grid,
            domain,
            starts,
            needs_image,
        }
    }

    /// The particle range of cell `c`.
    #[inline(always)]
    pub(crate) fn range(&self, c: usize) -> (usize, usize) {
        (self.starts[c], self.starts[c + 1])
    }

    /// The cell that holds stored particle `i`.
    pub(crate) fn cell_holding(&self, i: usize) -> usize {
        self.starts.partition_point(|&s| s <= i) - 1
    }

    /// Whether pair separations need the minimum image (a periodic axis with one cell).
    #[inline(always)]
    pub fn needs_image(&self) -> bool {
        self.needs_image
    }

    /// The number of particles the list was built for.
    pub fn len(&self) -> usize {
        *self.starts.last().unwrap_or(&0)
    }

    /// Whether the list holds no particles.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The block corners of each colour, in order: `(colour, corners)`; only those in
    /// the domain, if there is one.
    fn colours<D: Dim>(&self) -> Vec<(usize, Corners)> {
        let g = &self.grid;
        let all = CellRange {
            lo: [0; 3],
            hi: g.counts,
        };
        let d = self.domain.unwrap_or(all);
        g.colour_ids::<D>()
            .into_iter()
            .map(|colour| {
                (
                    colour,
                    Corners::of(colour, d.lo, std::array::from_fn(|k| d.hi[k].min(g.counts[k]))),
                )
            })
            .collect()
    }

    /// The cell pairs owned by the block at `corner`, in a fixed order.
    #[cfg(test)]
    fn block<D: Dim>(&self, corner: [usize; 3]) -> BlockPairs<D> {
        let mut out = BlockPairs::empty();
        self.block_into(corner, &mut out);
        out
    }

    /// `CellList::block` (a test helper), written over `out` (a group of blocks reuses one).
    fn block_into<D: Dim>(&self, corner: [usize; 3], out: &mut BlockPairs<D>) {
        let g = &self.grid;
        let inside = |k: usize| corner[k] + 1 < g.counts[k];
        if (0..D::D).all(inside) {
            self.interior_block_into(corner, out)
        } else if D::D == 3 && (0..3).all(|k| inside(k) || g.wraps[k]) {
            self.wrapped_block_into(corner, out)
        } else {
            self.any_block_into(corner, out)
        }
    }

    /// [`CellList::block_into`] for any block: at the edges of the grid, slots may
    /// lie past an open edge or wrap around a periodic one.
    fn any_block_into<D: Dim>(&self, corner: [usize; 3], out: &mut BlockPairs<D>) {
        let g = &self.grid;
        out.ahead = [(0, 0); 4];
        // Along each axis, the step from the block's first layer of cells to its
        // second (as a change of cell index) and the periodic shift of that layer's
        // image; None past an open edge, or with one cell.
        let stride = [1, g.counts[0], g.counts[0] * g.counts[1]];
        let mut step = [None; 3];
        for (k, st) in step.iter_mut().enumerate().take(D::D) {
            let c = corner[k] + 1;
            *st = match (g.counts[k], c == g.counts[k]) {
                (1, _) => None,
                (_, false) => Some((stride[k] as isize, 0.0)),
                (_, true) if g.wraps[k] => Some((-((corner[k] * stride[k]) as isize), g.lengths[k])),
                (_, true) => None,
            };
        }
        // Each slot's cell and image shift: slot s is the slot without its lowest set
        // bit k, one step along axis k.
        let mut cell = [None; 8];
        let mut shift = [D::Vector::zero(); 8];
        cell[0] = Some(g.index(corner));
        for s in 1..1usize << D::D {
            let (k, prev) = (s.trailing_zeros() as usize, s & (s - 1));
            if let (Some(c), Some((d, sk))) = (cell[prev], step[k]) {
                cell[s] = Some(c.wrapping_add_signed(d));
                shift[s] = shift[prev];
                shift[s][k] = sk;
            }
        }
        // Each slot's particle range (None past an open edge, or empty).
        let range = cell.map(|c| c.map(|i| (self.starts[i], self.starts[i + 1])).filter(|r| r.0 < r.1));
        out.nrows = 0;
        let mut np: usize = 0;
        for &(a, partners) in slot_rows(D::D) {
            let Some(ra) = range[a] else { continue };
            let first = np;
            for &b in partners {
                let Some(rb) = range[b] else { continue };
                let shift = shift[b] - shift[a];
                // A partner stored right after the previous one of the row, with the
                // same image, extends it: the same candidates in the same order, in
                // one longer run (cells along x are stored one after another).
                match np.checked_sub(1).filter(|&p| p >= first) {
                    Some(p) if out.partners[p].range.1 == rb.0 && out.partners[p].shift == shift => {
                        out.partners[p].range.1 = rb.1;
                    }
                    _ => {
                        out.partners[np] = Partner {
                            range: rb,
                            same: a == b,
                            shift,
                            vshift: D::Vector::zero(),
                        };
                        np += 1;
                    }
                }
            }
            if np > first {
                out.rows[out.nrows] = (ra, first, np);
                out.nrows += 1;
            }
        }
        out.note_shifts(np);
    }

    /// [`CellList::block_into`] for a block at a periodic edge in 3D (along each axis,
    /// its second layer of cells inside the grid or the first layer's, wrapped): the
    /// runs of [`interior_runs`] with their image shifts where the second layer along
    /// x is inside the grid, every slot a partner of its own where it wraps; every
    /// row listed, empty or not. The same candidates, in the same order and with the
    /// same shifts, as [`CellList::any_block_into`], at about two thirds of its cost
    /// (a seventh of the blocks lie at an edge at N = 24 000).
    fn wrapped_block_into<D: Dim>(&self, corner: [usize; 3], out: &mut BlockPairs<D>) {
        let g = &self.grid;
        let stride = [1, g.counts[0], g.counts[0] * g.counts[1]];
        // Along each axis, the step from the first layer of cells to the second (as
        // a change of cell index), and that layer's image shift.
        let mut step = [0isize; 3];
        let mut along = [0.0; 3];
        for k in 0..D::D {
            if corner[k] + 1 < g.counts[k] {
                step[k] = stride[k] as isize;
            } else {
                step[k] = -((corner[k] * stride[k]) as isize);
                along[k] = g.lengths[k];
            }
        }
        // Slot s is the slot without its lowest set bit k, one step along axis k.
        let mut cell = [g.index(corner); 8];
        let mut shift = [D::Vector::zero(); 8];
        for s in 1..1usize << D::D {
            let (k, prev) = (s.trailing_zeros() as usize, s & (s - 1));
            cell[s] = cell[prev].wrapping_add_signed(step[k]);
            shift[s] = shift[prev];
            shift[s][k] = along[k];
        }
        let st = &self.starts;
        let range = |s: usize| (st[cell[s]], st[cell[s] + 1]);
        let partner = |a: usize, (b0, b1): (usize, usize)| Partner {
            range: (st[cell[b0]], st[cell[b1] + 1]),
            same: a == b0,
            shift: shift[b0] - shift[a],
            vshift: D::Vector::zero(),
        };
        let (mut np, mut nrows) = (0, 0);
        if step[0] == 1 {
            for &(a, runs) in interior_runs(D::D) {
                let first = np;
                for &run in runs {
                    out.partners[np] = partner(a, run);
                    np += 1;
                }
                out.rows[nrows] = (range(a), first, np);
                nrows += 1;
            }
            // The next block along x: as inside the grid (the slots of even number
            // lie short of the last cell along x, so two cells on is in the list).
            out.ahead = [0, 2, 4, 6].map(|s| {
                let past = st[cell[s] + 2];
                (past, 2 * past - st[cell[s]])
            });
        } else {
            for &(a, partners) in slot_rows(D::D) {
                let first = np;
                for &b in partners {
                    out.partners[np] = partner(a, (b, b));
                    np += 1;
                }
                out.rows[nrows] = (range(a), first, np);
                nrows += 1;
            }
            out.ahead = [(0, 0); 4];
        }
        out.nrows = nrows;
        out.note_shifts(np);
    }

    /// [`CellList::block_into`] for a block inside the grid (its second layer of
    /// cells short of the last along every axis): every slot a cell, one stride
    /// further per set bit, and no image shifts. The runs are fixed
    /// ([`interior_runs`]): each the slots of one row that are neighbours along x,
    /// empty or not, and every row is listed, empty or not; so the same candidates
    /// come in the same order as from the general form, with nothing to test.
    #[inline(always)]
    fn interior_block_into<D: Dim>(&self, corner: [usize; 3], out: &mut BlockPairs<D>) {
        let g = &self.grid;
        let stride = [1, g.counts[0], g.counts[0] * g.counts[1]];
        let base = g.index(corner);
        let cell = |s: usize| base + (0..D::D).filter(|&k| s >> k & 1 == 1).map(|k| stride[k]).sum::<usize>();
        if !out.zeroed {
            for p in out.partners.iter_mut() {
                p.shift = D::Vector::zero();
                p.vshift = D::Vector::zero();
            }
            out.zeroed = true;
        }
        if D::D == 3 {
            // The table of `interior_runs` written out: slot s's cell is `base` plus
            // `stride` of each set bit, and slots s and s + 1 (s even) are neighbours.
            let (c0, c2, c4, c6) = (base, base + stride[1], base + stride[2], base + stride[1] + stride[2]);
            let st = &self.starts[..c6 + 3];
            let (a0, a1, a2) = (st[c0], st[c0 + 1], st[c0 + 2]);
            let (b0, b1, b2) = (st[c2], st[c2 + 1], st[c2 + 2]);
            let (d0, d1, d2) = (st[c4], st[c4 + 1], st[c4 + 2]);
            let (e0, e1, e2) = (st[c6], st[c6 + 1], st[c6 + 2]);
            let runs = [
                (a0, a2),
                (b0, b2),
                (d0, d2),
                (e0, e2),
                (b0, b1),
                (d0, d1),
                (e0, e1),
                (d0, d2),
                (d0, d1),
            ];
            for (k, (p, range)) in out.partners.iter_mut().zip(runs).enumerate() {
                p.range = range;
                p.same = k == 0;
            }
            out.rows = [((a0, a1), 0, 4), ((a1, a2), 4, 7), ((b0, b1), 7, 8), ((b1, b2), 8, 9)];
            out.nrows = 4;
            out.unshifted = true;
            out.ahead = [
                (a2, 2 * a2 - a0),
                (b2, 2 * b2 - b0),
                (d2, 2 * d2 - d0),
                (e2, 2 * e2 - e0),
            ];
            return;
        }
        let mut np = 0;
        for (row, &(a, runs)) in interior_runs(D::D).iter().enumerate() {
            let first = np;
            for &(b0, b1) in runs {
                let p = &mut out.partners[np];
                p.range = (self.starts[cell(b0)], self.starts[cell(b1) + 1]);
                p.same = a == b0;
                np += 1;
            }
            let ca = cell(a);
            out.rows[row] = ((self.starts[ca], self.starts[ca + 1]), first, np);
        }
        out.nrows = interior_runs(D::D).len();
        out.unshifted = true;
        out.ahead = [(0, 0); 4];
    }

    /// The pairs across the sheared y boundary owned by the top cell `(x, top, z)`:
    /// that cell against the bottom-row cells that its Lees–Edwards image neighbours,
    /// as one row. A bottom particle's image above is at `x_j + δ + m L_x` (m = −1, 0,
    /// 1), `y_j + L_y`, and moves at `v_j + γ̇ L_y x̂`.
    fn shear_boundary<D: Dim>(&self, x: usize, z: usize, offset: f64, velocity: f64) -> BlockPairs<D> {
        let g = &self.grid;
        let top = g.counts[1] - 1;
        let mut out = BlockPairs::empty();
        let ca = g.index([x, top, z]);
        let ra = (self.starts[ca], self.starts[ca + 1]);
        if ra.0 == ra.1 {
            return out;
        }
        // Along x: the bottom cells whose images can lie within one cell edge of the
        // top cell (edge ≥ cutoff), i.e. x_j + δ in [x_lo - edge, x_hi + edge).
        let nx = g.counts[0] as i64;
        let edge_x = g.lengths[0] / nx as f64;
        let xs: Vec<(usize, f64)> = if nx == 1 {
            vec![(0, offset)] // one cell: the minimum image along x does the rest
        } else {
            // The window is three edges long, so four consecutive cells always cover
            // it (computing its end by a second floor could round to a fifth).
            let lo = ((x as f64 * edge_x - edge_x - offset) / edge_x).floor() as i64;
            (lo..=lo + 3)
                .map(|k| {
                    let w = k.rem_euclid(nx);
                    (w as usize, offset + ((k - w) / nx) as f64 * g.lengths[0])
                })
                .collect()
        };
        let zs: Vec<(usize, f64)> = if D::D < 3 || g.counts[2] == 1 {
            vec![(0, 0.0)]
        } else if g.wraps[2] {
            let nz = g.counts[2] as i64;
            (-1..=1)
                .map(|o| {
                    let k = z as i64 + o;
                    let w = k.rem_euclid(nz);
                    (w as usize, ((k - w) / nz) as f64 * g.lengths[2])
                })
                .collect()
        } else {
            (z.saturating_sub(1)..=(z + 1).min(g.counts[2] - 1))
                .map(|k| (k, 0.0))
                .collect()
        };
        let mut np = 0;
        for &(cz, sz) in &zs {
            for &(cx, sx) in &xs {
                let cb = g.index([cx, 0, cz]);
                let rb = (self.starts[cb], self.starts[cb + 1]);
                if rb.0 < rb.1 {
                    let mut shift = D::Vector::zero();
                    shift[0] = sx;
                    shift[1] = g.lengths[1];
                    if D::D == 3 {
                        shift[2] = sz;
                    }
                    let mut vshift = D::Vector::zero();
                    vshift[0] = velocity;
                    out.partners[np] = Partner {
                        range: rb,
                        same: false,
                        shift,
                        vshift,
                    };
                    np += 1;
                }
            }
        }
        if np > 0 {
            out.rows[0] = (ra, 0, np);
            out.nrows = 1;
        }
        out
    }

    /// Run `visit` on every block, colour by colour, the blocks of a colour in parallel
    /// in fixed groups of [`BLOCK_GROUP`]; `visit` folds a group's blocks into an
    /// accumulator started by `init`, and the accumulators come back in the fixed
    /// order (colour, group), the sheared boundary's last.
    ///
    /// `visit` may write to the particles of the block's cells and to nothing else:
    /// blocks of one colour share no cell, so such writes never overlap while they run
    /// in parallel (see the module docs). This is what makes writes through
    /// [`SharedMut`] sound.
    pub fn for_each_block<D, A, I, F>(&self, init: I, visit: F) -> Vec<A>
    where
        D: Dim,
        A: Send,
        I: Fn() -> A + Sync,
        F: Fn(&mut A, &BlockPairs<D>) + Sync,
    {
        // Each group's accumulator with its place, the lists joined and put in order.
        let mut groups = self.fold_groups::<D, Vec<(usize, usize, A)>, _, _, _>(
            Vec::new,
            |list, c, corners, g| {
                let mut acc = init();
                self.group_blocks::<D>(corners, g, |block| visit(&mut acc, block));
                list.push((c, g, acc));
            },
            |list, other| list.extend(other),
            None,
        );
        groups.sort_unstable_by_key(|&(c, g, _)| (c, g));
        let mut out: Vec<A> = groups.into_iter().map(|(_, _, acc)| acc).collect();
        if self.has_shear_rows() && self.domain.is_none() {
            let mut acc = init();
            self.for_each_shear_row(|b| visit(&mut acc, b));
            out.push(acc);
        }
        out
    }

    /// As [`CellList::for_each_block`], with one accumulator per thread instead of one
    /// per group (started by `init`, over whatever groups the thread runs), the
    /// threads' combined by `merge` at the end: for sums whose value does not depend on
    /// the order of their terms ([`crate::exact`]), which the per-group accumulators
    /// were only added up for. (At N = 192 000 in 3D, 8 000 groups' virials of 448
    /// bytes were started, stored and added up in every evaluation: 3.6 MB, 19 bytes
    /// per particle, on top of the particles' arrays.) Calls `hook(colour, pass)`
    /// before and after the blocks of each colour (while no block runs), if given:
    /// where processes that share the system exchange what the colour reads and writes
    /// ([`crate::domain`]).
    ///
    /// Without a hook and with more than one thread, the colours run in one team of
    /// all the pool's threads ([`crate::threads::together`]): member t of T (the
    /// calling thread is member 0) takes the t-th T-th of every colour's groups, from
    /// its front; a thread done with its own
    /// takes the others' last groups, from their back (a thread held up, by the
    /// machine or by a denser part of the system, then holds up nobody); and it
    /// waits for the others at a barrier that spins and yields but never sleeps. A
    /// parallel loop per colour let the thread that finished first fall asleep while
    /// the other worked off its last group (on a virtual machine waking it cost more
    /// than the wait), and the same share of every colour keeps a thread's particles
    /// in its own cache: handing out all groups first come, first served makes the
    /// threads write to each other's particles in turn, which is much slower. Which thread
    /// runs a group changes nothing: the groups are fixed, each particle gets its
    /// terms in the same order, and the folded sums are exact (with per-group
    /// accumulators, [`CellList::for_each_block`] puts them back in group order).
    pub fn fold_blocks_hooked<D, A, I, F, M>(
        &self,
        init: I,
        visit: F,
        merge: M,
        hook: Option<&mut dyn FnMut(usize, Pass)>,
    ) -> A
    where
        D: Dim,
        A: Send,
        I: Fn() -> A + Sync,
        F: Fn(&mut A, &BlockPairs<D>) + Sync,
        M: Fn(&mut A, A) + Sync,
    {
        let mut total = self.fold_groups::<D, A, _, _, _>(
            &init,
            |acc, _, corners, g| self.group_blocks::<D>(corners, g, |block| visit(acc, block)),
            &merge,
            hook,
        );
        // The sheared boundary, serially (its cells overlap the blocks'; it is a small
        // share of the pairs, 1/n_y). A process's part of a split system leaves it to
        // rank 0, which runs it on the boundary rows of all ranks
        // ([`crate::domain::Decomposition::shear_rows_on_root`]).
        if self.has_shear_rows() && self.domain.is_none() {
            self.for_each_shear_row(|b| visit(&mut total, b));
        }
        total
    }

    /// The blocks of group `g` of a colour's `corners`, in order, each passed to `f`.
    #[inline(always)]
    fn group_blocks<D: Dim>(&self, corners: &Corners, g: usize, mut f: impl FnMut(&BlockPairs<D>)) {
        let mut block = BlockPairs::empty();
        for corner in corners.group(g) {
            self.block_into::<D>(corner, &mut block);
            f(&block);
        }
    }

    /// The groups of blocks of every colour, run as [`CellList::fold_blocks_hooked`]
    /// says: `group(acc, colour index, corners, group)` on each; one accumulator per
    /// thread (per parallel piece of a colour, with a hook), started by `init`,
    /// combined by `merge`.
    fn fold_groups<D, A, I, G, M>(&self, init: I, group: G, merge: M, hook: Option<&mut dyn FnMut(usize, Pass)>) -> A
    where
        D: Dim,
        A: Send,
        I: Fn() -> A + Sync,
        G: Fn(&mut A, usize, &Corners, usize) + Sync,
        M: Fn(&mut A, A) + Sync,
    {
        let colours = self.colours::<D>();
        let mut total = init();
        match hook {
            Some(hook) => {
                for (c, (colour, corners)) in colours.iter().enumerate() {
                    hook(*colour, Pass::Before);
                    let part = (0..corners.groups())
                        .into_par_iter()
                        .fold(&init, |mut acc, g| {
                            group(&mut acc, c, corners, g);
                            acc
                        })
                        .reduce(&init, |mut a, b| {
                            merge(&mut a, b);
                            a
                        });
                    hook(*colour, Pass::After);
                    merge(&mut total, part);
                }
            }
            None if rayon::current_num_threads() == 1 => {
                for (c, (_, corners)) in colours.iter().enumerate() {
                    for g in 0..corners.groups() {
                        group(&mut total, c, corners, g);
                    }
                }
            }
            None => {
                for part in team(&colours, &init, &group) {
                    merge(&mut total, part);
                }
            }
        }
        total
    }

    /// Whether the grid has a sheared y boundary with a pass of its own.
    pub(crate) fn has_shear_rows(&self) -> bool {
        self.grid.shear.is_some()
    }

    /// The cells on either side of the sheared boundary (the bottom and the top row of
    /// cells along y), whose pairs the Lees–Edwards pass visits.
    pub(crate) fn is_shear_row(&self, cell: usize) -> bool {
        let y = self.grid.coords(cell)[1];
        self.grid.shear.is_some() && (y == 0 || y + 1 == self.grid.counts[1])
    }

    /// Run `visit` on the rows of the sheared boundary, serially, in their fixed order.
    pub(crate) fn for_each_shear_row<D: Dim>(&self, mut visit: impl FnMut(&BlockPairs<D>)) {
        let Some((offset, velocity)) = self.grid.shear else {
            return;
        };
        let g = &self.grid;
        for z in 0..g.counts[2] {
            for x in 0..g.counts[0] {
                visit(&self.shear_boundary::<D>(x, z, offset, velocity));
            }
        }
    }
}

/// The stable counting sort of particles by cell: the first particle of each cell
/// and one past the last (`total + 1` of them), and the particles in cell order
/// (new index k holds old index `order[k]`), those of a cell in their old order.
/// On one thread ([`sort_shared`] is the form for several).
///
/// The counts and the next place in each cell are 32-bit (the tags are, so there
/// are fewer than 2³² particles): at N = 24 000 the array of them is then 32 kB
/// and stays in the L1 cache.
fn counting_sort(cell_of: &[u32], total: usize, next: &mut Vec<u32>, order: &mut [u32]) -> Vec<usize> {
    assert!(u32::try_from(cell_of.len()).is_ok(), "fewer than 2^32 particles");
    assert_eq!(order.len(), cell_of.len(), "a place per particle");
    next.clear();
    next.resize(total, 0);
    for &c in cell_of {
        next[c as usize] += 1;
    }
    let mut starts = Vec::with_capacity(total + 1);
    let mut sum = 0u32;
    for v in next.iter_mut() {
        starts.push(sum as usize);
        let count = *v;
        *v = sum;
        sum += count;
    }
    starts.push(sum as usize);
    for (i, &c) in cell_of.iter().enumerate() {
        let at = &mut next[c as usize];
        order[*at as usize] = i as u32;
        *at += 1;
    }
    starts
}

/// Inside a cell (its particles `cell`, in the order of the counting sort), by tag.
/// The counting sort is stable and the particles come in the last storage order,
/// so a cell is out of order only where particles arrived from other cells: an
/// insertion sort, which does next to nothing for a cell in order.
#[inline]
fn sort_cell_by_tag(cell: &mut [u32], tags: &[u32]) {
    for k in 1..cell.len() {
        let moving = cell[k];
        let t = tags[moving as usize];
        let mut m = k;
        while m > 0 && tags[cell[m - 1] as usize] > t {
            cell[m] = cell[m - 1];
            m -= 1;
        }
        cell[m] = moving;
    }
}

/// The sort of [`CellList::sort_into`] by a team of every thread of the pool
/// ([`crate::threads::together`]): the cells of the particles into
/// `buffers.words`, the order into `buffers.order`, the starts returned; the same
/// as on one thread. Member t takes the t-th stretch of the storage order (in whole
/// chunks of [`CHUNK`]; the calling thread the first, as it takes the first share
/// of every colour's groups in the force loop's team) and the t-th share of the
/// cells, in five phases: it finds its particles' cells and
/// counts them, into counts of its own; after a barrier, it sums every member's
/// counts cell by cell, into the first place of its particles in each cell (those
/// of the members before it come first, so the order is the serial one) and the
/// starts of its cells; it places its particles; and after a second barrier it
/// sorts its cells by tag. No member writes a line that another wrote in this
/// sort, which matters where moving data between CPUs is slow (`crate::threads`):
/// a serial counting and placing on the calling thread reads the cells the other
/// threads found and writes the order they then read. (A parallel counting and
/// placing whose calling thread summed the pieces' counts gained nothing: that
/// serial merge and the placing were the cost.) `buffers.counts` holds each
/// member's counts and then each member's next places, on lines of their own: 4
/// bytes a cell per member, twice (at N = 10⁷ on two threads, about 5 bytes a
/// particle).
fn sort_shared<D: Dim>(
    grid: &Grid,
    positions: &[D::Vector],
    tags: &[u32],
    threads: usize,
    buffers: &mut SortBuffers,
) -> Vec<usize> {
    let n = positions.len();
    assert!(u32::try_from(n).is_ok(), "fewer than 2^32 particles");
    assert!(buffers.words.len() == n && buffers.order.len() == n && tags.len() == n);
    let total = grid.total();
    let chunks = n.div_ceil(CHUNK);
    let stride = total.next_multiple_of(32);
    // Not zeroed here: each member zeroes its own counts.
    buffers.counts.resize(2 * threads * stride, 0);
    let mut starts: Vec<usize> = Vec::with_capacity(total + 1);
    let (cells, slots, places, firsts) = (
        SharedMut::new(&mut buffers.words),
        SharedMut::new(&mut buffers.counts),
        SharedMut::new(&mut buffers.order),
        SharedMut::new(&mut starts.spare_capacity_mut()[..total + 1]),
    );
    crate::threads::together(|member| {
        let t = member.index();
        let piece = share_start(chunks, t, threads) * CHUNK..(share_start(chunks, t + 1, threads) * CHUNK).min(n);
        let my_cells = share_start(total, t, threads)..share_start(total, t + 1, threads);
        // SAFETY (of every access through `cells`, `slots`, `places` and `firsts`):
        // member t alone writes the cells of its particles, its counts (slots
        // t·stride + ..total) and, after the first barrier, when every member's
        // counts are complete and only read, its next places (slots (threads +
        // t)·stride + ..total), the starts of its cells and the places of its
        // particles in each cell of the order, which no other member's particles
        // take. After the second barrier, when every place and start is written and
        // only read, it alone writes the places of its cells. All are in bounds:
        // the cells are below `total` (the grid's), the places below `n`.
        let mine = unsafe { std::slice::from_raw_parts_mut(cells.at(piece.start), piece.len()) };
        grid.cells_of::<D>(&positions[piece.clone()], mine);
        {
            let counts = unsafe { std::slice::from_raw_parts_mut(slots.at(t * stride), total) };
            counts.fill(0);
            for &c in mine.iter() {
                counts[c as usize] += 1;
            }
        }
        if !member.wait() {
            return None;
        }
        let all: Vec<&[u32]> = (0..threads)
            .map(|u| unsafe { std::slice::from_raw_parts(slots.at(u * stride) as *const u32, total) })
            .collect();
        let next = unsafe { std::slice::from_raw_parts_mut(slots.at((threads + t) * stride), total) };
        // Each loop over the cells by itself (all but the running sum vectorise): every
        // member's count of each cell, its first place, and the first place of this
        // member's particles in it, after those of the members before.
        let add = |next: &mut [u32], counts: &[u32]| {
            for (x, &y) in next.iter_mut().zip(counts) {
                *x += y;
            }
        };
        next.copy_from_slice(all[0]);
        for counts in &all[1..] {
            add(next, counts);
        }
        let mut sum = 0u32;
        for at in next.iter_mut() {
            let count = *at;
            *at = sum;
            sum += count;
        }
        for c in my_cells.clone() {
            unsafe { firsts.at(c).write(next[c] as usize) };
        }
        if t + 1 == threads {
            unsafe { firsts.at(total).write(sum as usize) };
        }
        for counts in &all[..t] {
            add(next, counts);
        }
        for (i, &c) in piece.zip(mine.iter()) {
            let at = &mut next[c as usize];
            unsafe { *places.at(*at as usize) = i as u32 };
            *at += 1;
        }
        if !member.wait() {
            return None;
        }
        let start = |c: usize| unsafe { firsts.at(c).assume_init() };
        let (first, last) = (start(my_cells.start), start(my_cells.end));
        let order = unsafe { std::slice::from_raw_parts_mut(places.at(first), last - first) };
        let mut from = first;
        for c in my_cells {
            let to = start(c + 1);
            sort_cell_by_tag(&mut order[from - first..to - first], tags);
            from = to;
        }
        Some(())
    });
    // SAFETY: the members wrote every start, 0..total in their stretches and the
    // last one past them.
    unsafe { starts.set_len(total + 1) };
    starts
}

/// The block corners of one colour, every other cell along each axis from `from`,
/// `count` of them along each: computed from their index, x fastest, z slowest.
#[derive(Clone, Copy, Debug)]
struct Corners {
    from: [usize; 3],
    count: [usize; 3],
}

impl Corners {
    /// The corners of `colour` (bit k: the parity along axis k) in `lo..hi`.
    fn of(colour: usize, lo: [usize; 3], hi: [usize; 3]) -> Self {
        // The first corner of this parity at or after lo along each axis, and how
        // many there are before hi.
        let from: [usize; 3] = std::array::from_fn(|k| lo[k] + ((lo[k] + ((colour >> k) & 1)) & 1));
        let count = std::array::from_fn(|k| hi[k].saturating_sub(from[k]).div_ceil(2));
        Corners { from, count }
    }

    /// How many corners there are.
    fn len(&self) -> usize {
        self.count.iter().product()
    }

    /// Corner `k` of the order.
    #[inline]
    fn get(&self, k: usize) -> [usize; 3] {
        let [nx, ny, _] = self.count;
        [
            self.from[0] + 2 * (k % nx),
            self.from[1] + 2 * ((k / nx) % ny),
            self.from[2] + 2 * (k / (nx * ny)),
        ]
    }

    /// The corners `range` of the order: from the first, one step along x at a time,
    /// carried into y and z (no division per corner).
    fn range(&self, range: std::ops::Range<usize>) -> impl Iterator<Item = [usize; 3]> + '_ {
        let mut at = if range.is_empty() {
            self.from
        } else {
            self.get(range.start)
        };
        let end = [self.from[0] + 2 * self.count[0], self.from[1] + 2 * self.count[1]];
        range.map(move |_| {
            let here = at;
            at[0] += 2;
            if at[0] == end[0] {
                at[0] = self.from[0];
                at[1] += 2;
                if at[1] == end[1] {
                    at[1] = self.from[1];
                    at[2] += 2;
                }
            }
            here
        })
    }

    /// Every corner, in order.
    #[cfg(test)]
    fn iter(&self) -> impl Iterator<Item = [usize; 3]> + '_ {
        self.range(0..self.len())
    }

    /// The corners of group `g` of [`BLOCK_GROUP`].
    fn group(&self, g: usize) -> impl Iterator<Item = [usize; 3]> + '_ {
        self.range(BLOCK_GROUP * g..(BLOCK_GROUP * (g + 1)).min(self.len()))
    }

    /// How many groups of [`BLOCK_GROUP`] there are.
    fn groups(&self) -> usize {
        self.len().div_ceil(BLOCK_GROUP)
    }
}

/// The groups of every colour, run by all the pool's threads together (see
/// [`CellList::fold_blocks_hooked`]): each thread starts its state with `start`
/// and runs `run(state, colour index, corners, group)` on each group it takes; the
/// members' states in member order.
fn team<S, T, R>(colours: &[(usize, Corners)], start: &T, run: &R) -> Vec<S>
where
    S: Send,
    T: Fn() -> S + Sync,
    R: Fn(&mut S, usize, &Corners, usize) + Sync,
{
    // The same share of every colour's groups for each thread: a thread's blocks are
    // then near those of its other colours, and the particles they write stay in its
    // cache instead of moving between cores.
    let threads = rayon::current_num_threads();
    let shares: Vec<Vec<Share>> = colours
        .iter()
        .map(|(_, corners)| {
            let groups = corners.groups();
            (0..threads)
                .map(|t| Share::new(share_start(groups, t, threads), share_start(groups, t + 1, threads)))
                .collect()
        })
        .collect();
    // The calling thread takes the first share: its sort by cell (`sort_shared`)
    // found the cells of the first stretch of the storage order and placed those
    // particles, which lie near this share's blocks.
    crate::threads::together(|member| {
        let t = member.index();
        let mut state = start();
        for (c, (_, corners)) in colours.iter().enumerate() {
            // Its own share from the front; then the others' last groups, from
            // their back, where they would come to them last.
            while let Some(g) = shares[c][t].take_front() {
                run(&mut state, c, corners, g);
            }
            for u in (1..threads).map(|k| (t + k) % threads) {
                while let Some(g) = shares[c][u].take_back() {
                    run(&mut state, c, corners, g);
                }
            }
            // The barrier: the next colour's blocks share cells with this one's.
            if !member.wait() {
                return None;
            }
        }
        Some(state)
    })
}

/// One thread's share of a colour's groups in [`team`], `front..back`: its thread
/// takes them from the front, and a thread that has run out of its own from the back.
/// Each on a cache line of its own, so that one thread's takes do not move the
/// line another thread reads its own share from.
#[repr(align(128))]
struct Share(AtomicU64);

impl Share {
    fn new(front: usize, back: usize) -> Share {
        assert!(back < 1 << 32);
        Share(AtomicU64::new((back as u64) << 32 | front as u64))
    }

    /// The group at the front, if any is left.
    fn take_front(&self) -> Option<usize> {
        self.take(|front, back| (front < back).then_some((front + 1, back, front)))
    }

    /// The group at the back, if any is left.
    fn take_back(&self) -> Option<usize> {
        // Lazily: `back - 1` of an empty share at 0 would overflow.
        self.take(|front, back| (front < back).then(|| (front, back - 1, back - 1)))
    }

    /// Replace `(front, back)` by the first two of what `rule` makes of them, if it
    /// makes anything, and return the third: the group taken.
    fn take(&self, rule: impl Fn(u64, u64) -> Option<(u64, u64, u64)>) -> Option<usize> {
        let mut taken = None;
        self.0
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |s| {
                let (front, back, g) = rule(s & 0xffff_ffff, s >> 32)?;
                taken = Some(g as usize);
                Some(back << 32 | front)
            })
            .ok()?;
        taken
    }
}

/// A raw view of a per-particle array that blocks write to in parallel.
///
/// Sound only under the rule of [`CellList::for_each_block`]: while blocks of one
/// colour run, each index is touched by at most one block.
#[derive(Clone, Copy)]
pub struct SharedMut<T> {
    ptr: *mut T,
    len: usize,
}

unsafe impl<T: Send> Send for SharedMut<T> {}
unsafe impl<T: Send> Sync for SharedMut<T> {}

impl<T> SharedMut<T> {
    /// A view of `v`; `v` must outlive every use.
    pub fn new(v: &mut [T]) -> Self {
        SharedMut {
            ptr: v.as_mut_ptr(),
            len: v.len(),
        }
    }

    /// The first element's address (for prefetching: reading through it is not
    /// covered by the block rule).
    #[inline(always)]
    pub fn as_ptr(&self) -> *const T {
        self.ptr
    }

    /// The element at `i`.
    ///
    /// # Safety
    /// No other reference to element `i` may be live (the block rule above).
    #[inline(always)]
    #[allow(clippy::mut_from_ref)]
    pub unsafe fn at(&self, i: usize) -> &mut T {
        debug_assert!(i < self.len);
        &mut *self.ptr.add(i)
    }

    /// A view of `v` that is only ever read through (the colour exchange packs from
    /// it); `v` must outlive every use.
    pub(crate) fn read_only(v: &[T]) -> Self {
        SharedMut {
            ptr: v.as_ptr() as *mut T,
            len: v.len(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Vect, D2, D3};
    use crate::rng::{Rng, Stream};
    use std::sync::atomic::AtomicBool;

    /// The pairs of one block-like set of rows that lie within the cutoff, checked
    /// against the minimum image: separation and image velocity shift.
    fn pairs_of<D: Dim>(
        blk: &BlockPairs<D>,
        cells: &CellList,
        b: &SimBox<D>,
        pos: &[D::Vector],
        cutoff: f64,
        touched: &mut Vec<usize>,
    ) -> Vec<(usize, usize)> {
        let mut out = vec![];
        for ((a0, a1), partners) in blk.rows() {
            for cp in partners {
                for i in a0..a1 {
                    for j in if cp.same { i + 1 } else { cp.range.0 }..cp.range.1 {
                        touched.push(i);
                        touched.push(j);
                        let mut d = pos[i] - pos[j] - cp.shift;
                        let mut vshift = cp.vshift[0];
                        if cells.needs_image() {
                            let (dd, crossings) = b.minimum_image_sheared(d);
                            d = dd;
                            vshift += crossings as f64 * b.shear_velocity();
                        }
                        if d.dot(d) < cutoff * cutoff {
                            let (want, crossings) = b.minimum_image_sheared(pos[i] - pos[j]);
                            let dd = d - want;
                            assert!(dd.dot(dd) < 1e-24, "{d:?} vs {want:?}");
                            let want_v = crossings as f64 * b.shear_velocity();
                            assert!((vshift - want_v).abs() < 1e-12, "velocity shift {vshift} vs {want_v}");
                            out.push((i.min(j), i.max(j)));
                        }
                    }
                }
            }
        }
        out
    }

    /// `n` positions uniform in the box, from `seed`.
    fn random_positions<D: Dim>(b: &SimBox<D>, n: usize, seed: u64) -> Vec<D::Vector> {
        let rng = Rng::new(seed, Stream::InitialPositions);
        (0..n as u32)
            .map(|t| {
                let u = rng.particle_uniforms(0, 0, 0, t);
                let mut x = D::Vector::zero();
                for k in 0..D::D {
                    x[k] = u[k] * b.lengths[k];
                }
                x
            })
            .collect()
    }

    /// Every pair within the cutoff is visited exactly once, with the right
    /// separation, and no block of a colour shares a particle with another.
    fn check<D: Dim>(b: SimBox<D>, n: usize, cutoff: f64) {
        let mut pos = random_positions(&b, n, 5);
        let tags: Vec<u32> = (0..n as u32).collect();
        let (cells, order) = CellList::sorted::<D>(&pos, &tags, &b, cutoff);
        pos = order.iter().map(|&k| pos[k as usize]).collect();
        let mut want = vec![];
        for i in 0..n {
            for j in i + 1..n {
                let d = b.minimum_image(pos[i] - pos[j]);
                if d.dot(d) < cutoff * cutoff {
                    want.push((i, j));
                }
            }
        }
        let mut seen = vec![];
        for (_, corners) in cells.colours::<D>() {
            // Within a colour, each particle belongs to at most one block.
            let mut owner = vec![usize::MAX; n];
            for (bi, corner) in corners.iter().enumerate() {
                let mut touched = vec![];
                seen.extend(pairs_of(
                    &cells.block::<D>(corner),
                    &cells,
                    &b,
                    &pos,
                    cutoff,
                    &mut touched,
                ));
                for k in touched {
                    assert!(owner[k] == usize::MAX || owner[k] == bi, "blocks of a colour overlap");
                    owner[k] = bi;
                }
            }
        }
        if let Some((offset, velocity)) = cells.grid.shear {
            for z in 0..cells.grid.counts[2] {
                for x in 0..cells.grid.counts[0] {
                    let blk = cells.shear_boundary::<D>(x, z, offset, velocity);
                    seen.extend(pairs_of(&blk, &cells, &b, &pos, cutoff, &mut vec![]));
                }
            }
        }
        seen.sort();
        if seen != want {
            let missing: Vec<_> = want.iter().filter(|p| !seen.contains(p)).take(5).collect();
            let extra: Vec<_> = seen.windows(2).filter(|w| w[0] == w[1]).map(|w| w[0]).take(5).collect();
            panic!(
                "box {:?} shear {} δ {}: {} pairs seen, {} wanted; missing {missing:?}, twice {extra:?}",
                b.lengths,
                b.shear_rate,
                b.shear_offset,
                seen.len(),
                want.len()
            );
        }
    }

    #[test]
    fn every_pair_once_in_periodic_open_and_small_boxes() {
        check::<D3>(SimBox::new(Vect([5.0, 4.0, 6.0]), [true; 3]), 400, 1.0);
        check::<D3>(SimBox::new(Vect([2.7, 2.7, 2.7]), [true; 3]), 100, 1.0);
        check::<D3>(SimBox::new(Vect([5.0, 2.5, 4.0]), [true; 3]), 200, 1.0);
        check::<D3>(SimBox::new(Vect([5.0, 5.0, 5.0]), [false, true, false]), 300, 1.0);
        check::<D2>(SimBox::new(Vect([7.0, 5.0]), [true; 3]), 300, 1.0);
        check::<D2>(SimBox::new(Vect([8.0, 5.0]), [false; 3]), 300, 1.0);
    }

    /// The same under Lees–Edwards shear, at several displacements δ (including 0
    /// and values near L_x), with many cells and with a single cell along x or y.
    #[test]
    fn every_pair_once_under_shear() {
        // t = 0.6 in a 10 × 10 box at γ̇ = 0.5: δ = 3.0000000000000004, just above a
        // cell edge (it once made the x window five cells long).
        let mut b = SimBox::new(Vect([10.0, 10.0, 10.0]), [true; 3]).sheared(0.5);
        b.set_shear_time(15.0 * 0.04);
        check::<D3>(b, 1000, 1.0);
        for t in [0.0, 0.37, 1.9, 7.3, 12.499] {
            let mut b = SimBox::new(Vect([6.0, 5.0, 4.0]), [true; 3]).sheared(0.4);
            b.set_shear_time(t);
            assert!(b.shear_offset >= 0.0 && b.shear_offset < 6.0);
            check::<D3>(b, 400, 1.0);
            let mut b = SimBox::new(Vect([5.0, 6.0, 2.5]), [true; 3]).sheared(0.4);
            b.set_shear_time(t);
            check::<D3>(b, 300, 1.0);
            let mut b = SimBox::new(Vect([7.0, 6.0]), [true; 3]).sheared(-0.7);
            b.set_shear_time(t);
            check::<D2>(b, 300, 1.0);
            let mut b = SimBox::new(Vect([2.5, 6.0]), [true; 3]).sheared(0.9);
            b.set_shear_time(t);
            check::<D2>(b, 150, 1.0);
            let mut b = SimBox::new(Vect([6.0, 2.5]), [true; 3]).sheared(0.9);
            b.set_shear_time(t);
            check::<D2>(b, 150, 1.0);
        }
    }

    /// The order is by cell, then by tag, whatever order the particles come in.
    #[test]
    fn sorting_is_canonical_and_idempotent() {
        let (b, pos, tags) = random_cube(6.0, 500, 9);
        let (cells, order) = CellList::sorted::<D3>(&pos, &tags, &b, 1.0);
        let sorted: Vec<Vect<3>> = order.iter().map(|&k| pos[k as usize]).collect();
        let sorted_tags: Vec<u32> = order.iter().map(|&k| tags[k as usize]).collect();
        for c in 0..cells.grid.total() {
            let (a, e) = cells.range(c);
            assert!(
                sorted_tags[a..e].windows(2).all(|w| w[0] < w[1]),
                "cell {c} not in tag order"
            );
        }
        let (_, again) = CellList::sorted::<D3>(&sorted, &sorted_tags, &b, 1.0);
        assert_eq!(again, (0..500).collect::<Vec<_>>());
        // Reversed input: the same storage order.
        let rev_pos: Vec<Vect<3>> = pos.iter().rev().copied().collect();
        let rev_tags: Vec<u32> = tags.iter().rev().copied().collect();
        let (_, order_rev) = CellList::sorted::<D3>(&rev_pos, &rev_tags, &b, 1.0);
        let from_rev: Vec<u32> = order_rev.iter().map(|&k| rev_tags[k as usize]).collect();
        assert_eq!(from_rev, sorted_tags);
    }

    /// `n` particles uniformly in a periodic cube of edge `edge`, tagged 0..n.
    fn random_cube(edge: f64, n: u32, seed: u64) -> (SimBox<D3>, Vec<Vect<3>>, Vec<u32>) {
        let b = SimBox::new(Vect([edge; 3]), [true; 3]);
        let pos = random_positions(&b, n as usize, seed);
        (b, pos, (0..n).collect())
    }

    #[test]
    fn corners_are_every_other_cell_of_the_domain_from_its_parity() {
        // Domains that start on either parity and end before or at the grid's edge.
        let counts = [7, 4, 5];
        for (lo, hi) in [([0, 0, 0], counts), ([1, 0, 3], [6, 4, 5]), ([2, 1, 0], [3, 9, 2])] {
            for colour in 0..8 {
                let from = |k: usize| lo[k] + ((lo[k] + ((colour >> k) & 1)) & 1);
                let mut want = vec![];
                for z in (from(2)..hi[2].min(counts[2])).step_by(2) {
                    for y in (from(1)..hi[1].min(counts[1])).step_by(2) {
                        for x in (from(0)..hi[0].min(counts[0])).step_by(2) {
                            want.push([x, y, z]);
                        }
                    }
                }
                let c = Corners::of(colour, lo, std::array::from_fn(|k| hi[k].min(counts[k])));
                assert_eq!(c.iter().collect::<Vec<_>>(), want, "{lo:?}..{hi:?}, colour {colour}");
                let grouped: Vec<_> = (0..c.groups()).flat_map(|g| c.group(g)).collect();
                assert_eq!(grouped, want);
            }
        }
    }

    #[test]
    fn the_counting_sort_is_stable() {
        let (n, total) = (5000, 1000);
        // Mostly in order, as after a step, with some particles in other cells.
        let cell_of: Vec<u32> = (0..n)
            .map(|i| {
                let c = i * total / n;
                (if i % 7 == 3 { (c * 31 + 5) % total } else { c }) as u32
            })
            .collect();
        let mut want: Vec<u32> = (0..n as u32).collect();
        want.sort_by_key(|&i| cell_of[i as usize]);
        // The counts' buffer as a sort of another system left it: more cells, each
        // counted to its end.
        let mut next = vec![7u32; 3 * total];
        let mut order = vec![u32::MAX; n];
        let starts = counting_sort(&cell_of, total, &mut next, &mut order);
        assert_eq!(order, want);
        assert_eq!(starts.len(), total + 1);
        for c in 0..total {
            assert!(order[starts[c]..starts[c + 1]]
                .iter()
                .all(|&i| cell_of[i as usize] as usize == c));
        }
        assert_eq!(starts[total], n);
    }

    /// The sort by a team of two or three threads (each member finding the cells of
    /// its stretch of the particles, counting and placing them, and sorting its
    /// stretch of the cells by tag) gives the order and cell list of the sort on one
    /// thread, after a step's worth of moves (some particles in other cells, tags
    /// out of storage order, so that cells need their sort by tag), from buffers that
    /// a sort of another system left.
    #[test]
    fn a_sort_by_a_team_is_the_sort_on_one_thread() {
        let (sim_box, mut positions, tags) = random_cube(12.0, 3 * CHUNK as u32 + 77, 8);
        let serial = |positions: &[Vect<3>]| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
            pool.install(|| CellList::sorted::<D3>(positions, &tags, &sim_box, 1.0))
        };
        let (_, order) = serial(&positions);
        // In the sorted order, then moved a little: a few particles change cell.
        positions = order.iter().map(|&i| positions[i as usize]).collect();
        let tags: Vec<u32> = order.iter().map(|&i| tags[i as usize]).collect();
        for (k, x) in positions.iter_mut().enumerate() {
            if k % 5 == 0 {
                x[k % 3] = (x[k % 3] + 0.4).rem_euclid(12.0);
            }
        }
        let span = GridSpan::of::<D3>(&positions, &sim_box);
        let sort = |threads: usize, buffers: &mut SortBuffers| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| CellList::sort_into::<D3>(&positions, &tags, &span, &sim_box, 1.0, None, buffers))
        };
        let mut one = SortBuffers::default();
        let want = sort(1, &mut one);
        assert!(
            (0..want.grid.total()).any(|c| {
                let (a, b) = want.range(c);
                one.order[a..b].windows(2).any(|w| w[0] > w[1])
            }),
            "some cell needed its sort by tag"
        );
        for threads in [2, 3] {
            let mut buffers = SortBuffers {
                order: vec![5; 40],
                words: vec![9; 7000],
                counts: vec![3; 100_000],
                ..SortBuffers::default()
            };
            let got = sort(threads, &mut buffers);
            assert_eq!(got, want, "{threads} threads: the cell list");
            assert_eq!(buffers.order, one.order, "{threads} threads: the order");
        }
    }

    /// A share hands out each of its groups once, from the front in ascending order
    /// and from the back in descending order, also to two threads taking from both
    /// ends at once.
    #[test]
    fn a_share_hands_out_each_group_once() {
        let s = Share::new(3, 9);
        let got: Vec<Option<usize>> = vec![s.take_front(), s.take_back(), s.take_front(), s.take_back()];
        assert_eq!(got, [Some(3), Some(8), Some(4), Some(7)]);
        assert_eq!(
            (s.take_back(), s.take_front(), s.take_front(), s.take_back()),
            (Some(6), Some(5), None, None)
        );
        assert_eq!(Share::new(4, 4).take_front(), None);
        // An empty share at 0 (fewer groups than threads): nothing, and no overflow.
        assert_eq!(
            (Share::new(0, 0).take_back(), Share::new(0, 0).take_front()),
            (None, None)
        );
        let s = Share::new(0, 100_000);
        let (front, back) = std::thread::scope(|scope| {
            let f = scope.spawn(|| std::iter::from_fn(|| s.take_front()).collect::<Vec<_>>());
            let b = scope.spawn(|| std::iter::from_fn(|| s.take_back()).collect::<Vec<_>>());
            (f.join().unwrap(), b.join().unwrap())
        });
        assert!(front.windows(2).all(|w| w[0] + 1 == w[1]) && back.windows(2).all(|w| w[0] == w[1] + 1));
        let mut all: Vec<usize> = front.into_iter().chain(back).collect();
        all.sort_unstable();
        assert_eq!(all, (0..100_000).collect::<Vec<_>>());
    }

    /// The cells of many positions at once are `cell_of`'s, inside the grid and
    /// beyond it, at its edges, and for infinities, NaNs and signed zeros, in open
    /// and periodic grids (with four-wide and scalar remainders).
    #[test]
    fn cells_of_many_positions_are_cell_of() {
        let odd = [
            0.0,
            -0.0,
            -1e-300,
            1.0,
            0.999_999_999_999_999_9,
            6.0,
            5.999_999_999_999_999,
            -3.0,
            1e300,
            -1e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ];
        for periodic in [true, false] {
            let b = SimBox::<D3>::new(Vect([6.0, 5.0, 8.0]), [periodic; 3]);
            let mut pos = random_positions(&b, 301, 5);
            if !periodic {
                for x in pos.iter_mut() {
                    x[1] -= 2.5;
                }
            }
            let span = GridSpan::of::<D3>(&pos, &b);
            for (k, &v) in odd.iter().enumerate() {
                for a in 0..3 {
                    pos[3 * k + a][a] = v;
                    pos[3 * k + 100 + a] = Vect([v, odd[(k + a) % odd.len()], v * 0.5]);
                }
            }
            let grid = Grid::new::<D3>(&span, &b, 1.0);
            let want: Vec<u32> = pos.iter().map(|&x| grid.cell_of::<D3>(x) as u32).collect();
            for n in [pos.len(), 4, 3, 0] {
                let mut got = vec![u32::MAX; n];
                grid.cells_of::<D3>(&pos[..n], &mut got);
                assert_eq!(got, want[..n], "periodic {periodic}, {n} positions");
            }
        }
    }

    /// 600 particles in an 8³ box of unit cells: 64 blocks, 8 groups of 8 per colour.
    fn team_fixture() -> (CellList, Vec<Vect<3>>) {
        let (b, pos, tags) = random_cube(8.0, 600, 4);
        let (cells, order) = CellList::sorted::<D3>(&pos, &tags, &b, 1.0);
        (cells, order.iter().map(|&k| pos[k as usize]).collect())
    }

    /// A block inside the grid gets the same pairs in the same order, with the same
    /// shifts, from the interior form as from the general one, particle i by i and,
    /// for each i of a row, partner run by run (the interior form's runs are fixed,
    /// and may be empty or split where the general form joins them), in 2D and 3D,
    /// periodic and not, with empty cells (a few particles a cell), and in grids of
    /// two cells along x and y, where the general form joins more runs; both call it
    /// unshifted, and the general form calls a block at a periodic edge shifted where
    /// a partner is an image. Also through one buffer for every block, in the colours'
    /// order, as the force loop fills it.
    #[test]
    fn interior_blocks_are_the_general_form() {
        fn compare<D: Dim>(b: SimBox<D>, n: usize) {
            let pos = random_positions(&b, n, 9);
            let tags: Vec<u32> = (0..n as u32).collect();
            let (cells, _) = CellList::sorted::<D>(&pos, &tags, &b, 1.0);
            let describe = |blk: &BlockPairs<D>| {
                let mut pairs = vec![];
                for ((a0, a1), ps) in blk.rows() {
                    for i in a0..a1 {
                        for p in ps {
                            let shift = (D::vector_xyz(p.shift), D::vector_xyz(p.vshift));
                            let from = if p.same { i + 1 } else { p.range.0 };
                            pairs.extend((from..p.range.1).map(|j| format!("{i} {j} {shift:?}")));
                        }
                    }
                }
                pairs
            };
            let (mut interior, mut shifted, mut wrapped) = (0, 0, 0);
            // One buffer for every block, as `for_each_block` keeps it: a block inside
            // the grid after one at a periodic edge must not keep its shifts.
            let mut reused = BlockPairs::empty();
            for (_, corners) in cells.colours::<D>() {
                for corner in corners.iter() {
                    let mut general = BlockPairs::empty();
                    cells.any_block_into(corner, &mut general);
                    cells.block_into(corner, &mut reused);
                    assert_eq!(describe(&reused), describe(&general), "corner {corner:?}");
                    let images = general
                        .rows()
                        .flat_map(|(_, ps)| ps)
                        .any(|p| p.shift != D::Vector::zero());
                    assert_eq!(general.unshifted(), !images, "corner {corner:?}");
                    shifted += images as usize;
                    if (0..D::D).all(|k| corner[k] + 1 < cells.grid.counts[k]) {
                        let mut fast = BlockPairs::empty();
                        cells.interior_block_into(corner, &mut fast);
                        assert_eq!(describe(&fast), describe(&general), "corner {corner:?}");
                        assert!(fast.unshifted() && general.unshifted(), "corner {corner:?}");
                        // The prefetch hint: from the first particle past each of the
                        // block's four x-pairs of cells (the next block's along x), in 3D.
                        let g = &cells.grid;
                        let past = |dy: usize, dz: usize| {
                            cells.starts[g.index([corner[0] + 2, corner[1] + dy, corner[2] + dz])]
                        };
                        let starts: Vec<usize> = fast.ahead().iter().map(|r| r.0).collect();
                        if D::D == 3 {
                            assert_eq!(
                                starts,
                                [past(0, 0), past(1, 0), past(0, 1), past(1, 1)],
                                "corner {corner:?}"
                            );
                        } else {
                            assert!(fast.ahead().iter().all(|r| r.0 == r.1), "corner {corner:?}");
                        }
                        interior += 1;
                    } else if D::D == 3 && (0..3).all(|k| corner[k] + 1 < cells.grid.counts[k] || cells.grid.wraps[k]) {
                        // At a periodic edge: the next block's cells along x, where
                        // the second layer along x is inside the grid.
                        let g = &cells.grid;
                        let layer = |k: usize| if corner[k] + 1 < g.counts[k] { corner[k] + 1 } else { 0 };
                        let starts: Vec<usize> = reused.ahead().iter().map(|r| r.0).collect();
                        if corner[0] + 1 < g.counts[0] {
                            let past = |y: usize, z: usize| cells.starts[g.index([corner[0] + 2, y, z])];
                            let (y, z) = (layer(1), layer(2));
                            let want = [
                                past(corner[1], corner[2]),
                                past(y, corner[2]),
                                past(corner[1], z),
                                past(y, z),
                            ];
                            assert_eq!(starts, want, "corner {corner:?}");
                        } else {
                            assert!(reused.ahead().iter().all(|r| r.0 == r.1), "corner {corner:?}");
                        }
                        wrapped += 1;
                    } else {
                        assert!(reused.ahead().iter().all(|r| r.0 == r.1), "corner {corner:?}");
                    }
                }
            }
            assert!(interior > 0, "no block inside the grid {:?}", cells.grid.counts);
            assert_eq!(shifted > 0, b.periodic[..D::D].iter().any(|&p| p));
            let wraps = cells.grid.wraps;
            assert_eq!(
                wrapped > 0,
                D::D == 3 && wraps.iter().any(|&w| w),
                "{:?}",
                cells.grid.counts
            );
        }
        for periodic in [true, false] {
            compare(SimBox::<D3>::new(Vect([6.0, 5.0, 8.0]), [periodic; 3]), 300);
            compare(SimBox::<D2>::new(Vect([9.0, 6.0]), [periodic; 3]), 60);
        }
        // Two cells along x and y (open: a periodic axis takes four or more).
        compare(SimBox::<D3>::new(Vect([2.7, 2.7, 5.0]), [false, false, true]), 300);
        // Sheared: the y boundary has a pass of its own, the x and z edges wrap.
        let mut sheared = SimBox::<D3>::new(Vect([6.0, 5.0, 8.0]), [true; 3]).sheared(0.4);
        sheared.set_shear_time(0.37);
        compare(sheared, 300);
        // Open along x, periodic along y and z.
        compare(SimBox::<D3>::new(Vect([6.0, 5.0, 8.0]), [false, true, true]), 300);
        compare(SimBox::<D2>::new(Vect([2.7, 6.0]), [false, true, true]), 100);
    }

    /// The interior form's fixed runs cover the rows of `slot_rows`, slot by slot,
    /// each run two neighbours along x (an even slot and the next) or one slot.
    #[test]
    fn interior_runs_are_the_slot_rows() {
        for d in [2, 3] {
            let rows: Vec<(usize, Vec<usize>)> = interior_runs(d)
                .iter()
                .map(|&(a, runs)| {
                    for &(b0, b1) in runs {
                        assert!(b1 == b0 || (b0 % 2 == 0 && b1 == b0 + 1), "run {b0}..={b1}");
                    }
                    (a, runs.iter().flat_map(|&(b0, b1)| b0..=b1).collect())
                })
                .collect();
            let want: Vec<(usize, Vec<usize>)> = slot_rows(d).iter().map(|&(a, bs)| (a, bs.to_vec())).collect();
            assert_eq!(rows, want, "d = {d}");
        }
    }

    #[test]
    fn slot_rows_are_the_rule_a_and_b_share_no_bit() {
        for d in [2, 3] {
            let slots = 1usize << d;
            let rule: Vec<(usize, usize)> = (0..slots)
                .flat_map(|a| (a..slots).filter(move |&b| a & b == 0).map(move |b| (a, b)))
                .collect();
            let table: Vec<(usize, usize)> = slot_rows(d)
                .iter()
                .flat_map(|&(a, bs)| bs.iter().map(move |&b| (a, b)))
                .collect();
            assert_eq!(table, rule, "d = {d}");
        }
    }

    /// The team of threads hands back the same accumulators, in the same order, as
    /// one thread, and the colours do not overlap: a block's cells are marked busy
    /// while it runs, and no other block may find them busy. Also when the first
    /// thread's blocks are slow, so that the others take groups of its share.
    #[test]
    fn team_of_threads_gives_one_threads_groups() {
        let (cells, pos) = team_fixture();
        let busy: Vec<AtomicBool> = (0..pos.len()).map(|_| AtomicBool::new(false)).collect();
        // Particles whose blocks run slowly, and whether another thread than the first
        // ran one of those.
        let slow_below = pos.len() / 3;
        let taken = AtomicBool::new(false);
        let run = |threads: usize, slow: bool| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                cells.for_each_block::<D3, Vec<(usize, usize)>, _, _>(Vec::new, |acc, block| {
                    for ((a0, a1), partners) in block.rows() {
                        let mut mine: Vec<usize> = (a0..a1).collect();
                        mine.extend(partners.iter().flat_map(|p| p.range.0..p.range.1));
                        mine.sort_unstable();
                        mine.dedup();
                        for &k in &mine {
                            assert!(
                                !busy[k].swap(true, Ordering::SeqCst),
                                "particle {k} in two blocks at once"
                            );
                        }
                        if slow && a0 < slow_below {
                            std::thread::sleep(std::time::Duration::from_micros(300));
                            if rayon::current_thread_index() != Some(0) {
                                taken.store(true, Ordering::SeqCst);
                            }
                        }
                        std::thread::yield_now();
                        for &k in &mine {
                            busy[k].store(false, Ordering::SeqCst);
                        }
                        acc.push((a0, a1));
                    }
                })
            })
        };
        let one = run(1, false);
        assert_eq!(one.len(), 8 * 8, "8 colours of 8 groups");
        for threads in [2, 3, 4] {
            assert_eq!(run(threads, false), one, "{threads} threads");
        }
        assert_eq!(run(2, true), one, "2 threads, the first one slow");
        assert!(
            taken.load(Ordering::SeqCst),
            "the second thread took groups of the first's"
        );
    }

    /// Folded thread by thread, every block is visited once, on any thread count and
    /// with a hook between the colours: the same order-free sums (the number of rows
    /// and a sum of their ranges) as the per-group accumulators of `for_each_block`.
    #[test]
    fn folding_blocks_visits_each_once_on_any_thread_count() {
        let (cells, _) = team_fixture();
        let row_key = |a0: usize, a1: usize| (a0 as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ a1 as u64;
        let groups = cells.for_each_block::<D3, (u64, u64), _, _>(
            || (0, 0),
            |acc, block| {
                for ((a0, a1), _) in block.rows() {
                    *acc = (acc.0 + 1, acc.1.wrapping_add(row_key(a0, a1)));
                }
            },
        );
        let want = groups
            .iter()
            .fold((0u64, 0u64), |t, g| (t.0 + g.0, t.1.wrapping_add(g.1)));
        assert!(want.0 > 0);
        for threads in [1, 2, 3] {
            for hooked in [false, true] {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                let mut passes = vec![];
                let mut hook = |colour: usize, pass: Pass| passes.push((colour, pass == Pass::Before));
                let got = pool.install(|| {
                    cells.fold_blocks_hooked::<D3, (u64, u64), _, _, _>(
                        || (0, 0),
                        |acc, block| {
                            for ((a0, a1), _) in block.rows() {
                                *acc = (acc.0 + 1, acc.1.wrapping_add(row_key(a0, a1)));
                            }
                        },
                        |acc, part| *acc = (acc.0 + part.0, acc.1.wrapping_add(part.1)),
                        hooked.then_some(&mut hook as &mut dyn FnMut(usize, Pass)),
                    )
                });
                assert_eq!(got, want, "{threads} threads, hooked {hooked}");
                let colours: Vec<(usize, bool)> = (0..8).flat_map(|c| [(c, true), (c, false)]).collect();
                assert_eq!(passes, if hooked { colours } else { vec![] }, "{threads} threads");
            }
        }
    }

    /// A panic in one block reaches the caller; the other threads do not wait for the
    /// thread that panicked.
    #[test]
    fn a_panic_in_a_block_reaches_the_caller() {
        let (cells, _) = team_fixture();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let caught = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            pool.install(|| {
                cells.for_each_block::<D3, (), _, _>(
                    || (),
                    |_, block| {
                        if block.rows().any(|((a0, _), _)| a0 == 0) {
                            panic!("block of particle 0");
                        }
                    },
                )
            })
        }));
        let message = caught.expect_err("the panic came back");
        assert_eq!(message.downcast_ref::<&str>(), Some(&"block of particle 0"));
    }
}
