//! The state: the simulation box and the particles (docs/model.md §1).
//!
//! Particles are stored as structure-of-arrays with plural names. Each particle has a
//! global `tag` (0..N) that never changes; the storage order may change (particles are
//! sorted by cell for memory locality), so everything random is keyed by tags and
//! every output is written in tag order.

use crate::math::{Dim, VectorOps};
use crate::threads::CHUNK;
use rayon::prelude::*;

/// An orthorhombic box, periodic or open along each axis, optionally sheared by
/// Lees–Edwards boundaries.
///
/// **Lees–Edwards** (Lees & Edwards, J. Phys. C 5, 1921 (1972)): simple shear
/// `v_x = γ̇ y` with flow along x and gradient along y. The periodic images above the
/// box (y + L_y) are displaced along x by `δ(t) = γ̇ L_y t (mod L_x)` and move at
/// `+γ̇ L_y` along x; those below by the opposite. So a particle that leaves through
/// the top re-enters at the bottom shifted by `-δ` in x with `-γ̇ L_y` added to
/// v_x, and a pair that straddles the y boundary sees the image's position and
/// velocity, both shifted ([`SimBox::minimum_image_sheared`]). x and y must both be
/// periodic.
#[derive(Clone, Debug, PartialEq)]
pub struct SimBox<D: Dim> {
    /// Edge lengths. Along an open axis this is the region the particles start in
    /// (and the volume used for the pressure), not a wall.
    pub lengths: D::Vector,
    /// Whether each axis (of the first D) is periodic.
    pub periodic: [bool; 3],
    /// The Lees–Edwards shear rate γ̇ (0: no shear).
    pub shear_rate: f64,
    /// The current image displacement δ ∈ [0, L_x) of the Lees–Edwards boundary.
    pub shear_offset: f64,
}

impl<D: Dim> SimBox<D> {
    /// A box of the given lengths, periodic along the axes where `periodic` is true.
    pub fn new(lengths: D::Vector, periodic: [bool; 3]) -> Self {
        SimBox {
            lengths,
            periodic,
            shear_rate: 0.0,
            shear_offset: 0.0,
        }
    }

    /// This box with Lees–Edwards shear at rate `shear_rate` (flow x, gradient y).
    pub fn sheared(mut self, shear_rate: f64) -> Self {
        self.shear_rate = shear_rate;
        self
    }

    /// Whether Lees–Edwards shear is on.
    #[inline(always)]
    pub fn is_sheared(&self) -> bool {
        self.shear_rate != 0.0
    }

    /// Set the Lees–Edwards displacement for time `t`: `δ = γ̇ L_y t (mod L_x)`.
    pub fn set_shear_time(&mut self, t: f64) {
        if self.is_sheared() {
            let (lx, ly) = (self.lengths[0], self.lengths[1]);
            self.shear_offset = (self.shear_rate * ly * t).rem_euclid(lx);
            if self.shear_offset >= lx {
                self.shear_offset = 0.0;
            }
        }
    }

    /// The velocity of the image box above, relative to the box: `γ̇ L_y` along x.
    #[inline(always)]
    pub fn shear_velocity(&self) -> f64 {
        self.shear_rate * self.lengths[1]
    }

    /// The imposed streaming velocity `γ̇ (y - L_y/2)` along x at height y (zero total
    /// momentum for a uniform fluid).
    #[inline(always)]
    pub fn streaming_velocity(&self, y: f64) -> f64 {
        self.shear_rate * (y - 0.5 * self.lengths[1])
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
    /// `minimum_image(-d) == -minimum_image(d)` bitwise. With shear, see
    /// [`SimBox::minimum_image_sheared`], which also gives the velocity shift.
    ///
    /// A compare-and-shift rather than `d - L round(d/L)`: `f64::round` is a library
    /// call on baseline x86-64, and this function runs for every pair.
    #[inline(always)]
    pub fn minimum_image(&self, d: D::Vector) -> D::Vector {
        self.minimum_image_sheared(d).0
    }

    /// The minimum image of `d = x_i - x_j` and the number of times (−1, 0, 1) the
    /// image of j was taken across the sheared y boundary upward: the pair's relative
    /// velocity is then `v_i - v_j - crossings · γ̇ L_y x̂`.
    #[inline(always)]
    pub fn minimum_image_sheared(&self, mut d: D::Vector) -> (D::Vector, i32) {
        let mut crossings = 0;
        if self.is_sheared() {
            let ly = self.lengths[1];
            if d[1] > 0.5 * ly {
                // j's image above: x_j + δ, y_j + L_y.
                d[1] -= ly;
                d[0] -= self.shear_offset;
                crossings = 1;
            } else if d[1] < -0.5 * ly {
                d[1] += ly;
                d[0] += self.shear_offset;
                crossings = -1;
            }
        }
        for k in 0..D::D {
            if self.periodic[k] {
                let l = self.lengths[k];
                // Two passes along x: the shear displacement can add up to one L_x.
                for _ in 0..if k == 0 && crossings != 0 { 2 } else { 1 } {
                    if d[k] > 0.5 * l {
                        d[k] -= l;
                    } else if d[k] < -0.5 * l {
                        d[k] += l;
                    }
                }
            }
        }
        (d, crossings)
    }

    /// Wrap a position into [0, L) along periodic axes; returns the image shifts made.
    /// Without shear only (the velocity does not change); see [`SimBox::wrap_sheared`].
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

    /// Wrap a position into the box, applying the Lees–Edwards jump of x and v_x when
    /// it crosses the sheared y boundary.
    #[inline(always)]
    pub fn wrap_sheared(&self, x: &mut D::Vector, v: &mut D::Vector, image: &mut [i32; 3]) {
        if self.is_sheared() {
            let ly = self.lengths[1];
            if x[1] < 0.0 || x[1] >= ly {
                let s = (x[1] / ly).floor();
                // Leaving through the top (s = 1) re-enters shifted by -δ, -γ̇ L_y.
                x[0] -= s * self.shear_offset;
                v[0] -= s * self.shear_velocity();
            }
        }
        self.wrap(x, image);
    }
}

/// Which per-particle arrays a reordering of the particles leaves as they are
/// ([`Particles::permute_swapping`]): those that hold one value throughout, and the
/// image counters while their owner keeps them elsewhere.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Leave {
    /// Every particle is of type 0.
    pub types: bool,
    /// Every spin is +0 in every component (to the bit: a permutation of +0 and −0
    /// would change the stored bits).
    pub spins: bool,
    /// The image counters are kept by tag, not in this order (the simulation's steps
    /// between a holding step and [`crate::simulation::Simulation::settle`]).
    pub images: bool,
}

/// Whether every component of every spin is +0, to the bit.
pub(crate) fn spins_are_zero<D: Dim>(spins: &[D::Spin]) -> bool {
    D::flat_spins(spins).iter().all(|x| x.to_bits() == 0)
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
    /// Give back the room of every array beyond its length.
    pub fn shrink_to_fit(&mut self) {
        self.positions.shrink_to_fit();
        self.velocities.shrink_to_fit();
        self.spins.shrink_to_fit();
        self.types.shrink_to_fit();
        self.tags.shrink_to_fit();
        self.images.shrink_to_fit();
    }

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

    /// Reorder every array by `order` (new index k holds old index `order[k]`), one
    /// after another, each in parallel.
    pub fn permute(&mut self, order: &[u32]) {
        self.permute_leaving(order, Leave::default());
    }

    /// That the arrays `leave` names as of one value hold it (debug builds).
    fn debug_check(&self, leave: Leave) {
        debug_assert!(!leave.types || self.types.iter().all(|&t| t == 0));
        debug_assert!(!leave.spins || spins_are_zero::<D>(&self.spins));
    }

    /// [`Particles::permute`], leaving as they are the arrays that `leave` names.
    pub fn permute_leaving(&mut self, order: &[u32], leave: Leave) {
        self.debug_check(leave);
        permute(&mut self.positions, order);
        permute(&mut self.velocities, order);
        if !leave.spins {
            permute(&mut self.spins, order);
        }
        if !leave.types {
            permute(&mut self.types, order);
        }
        permute(&mut self.tags, order);
        if !leave.images {
            permute(&mut self.images, order);
        }
    }

    /// [`Particles::permute`] by the order in `buffers` ([`SortBuffers::order`]),
    /// gathering each array into a spare of its kind and swapping the gathered array
    /// in, where `permute` copies it back from a scratch copy: the positions and
    /// velocities into `spare` and the spins into `spare_spins` (arrays of this length
    /// whose contents are not needed, the forces and torques an evaluation is about to
    /// overwrite, left holding the particles' old arrays), the tags and types into
    /// the buffers' word per particle and the image counters into their spare (left
    /// holding the old ones). Half the memory traffic, and nothing allocated. The
    /// arrays that `leave` names are left as they are, and their spares are then not
    /// touched (`spare_spins`; the images' spare, which holds the counters by tag
    /// while `leave.images`).
    pub fn permute_swapping(
        &mut self,
        buffers: &mut SortBuffers,
        (spare, spare_spins): (&mut Vec<D::Vector>, &mut Vec<D::Spin>),
        leave: Leave,
    ) {
        let n = self.len();
        assert!(
            spare.len() == n && spare_spins.len() == n && buffers.order.len() == n,
            "a spare slot per particle"
        );
        self.debug_check(leave);
        let SortBuffers {
            order, words, images, ..
        } = buffers;
        for v in [&mut self.positions, &mut self.velocities] {
            gather(v, order, spare);
            std::mem::swap(v, spare);
        }
        if !leave.spins {
            gather(&self.spins, order, spare_spins);
            std::mem::swap(&mut self.spins, spare_spins);
        }
        words.resize(n, 0);
        for v in [&mut self.tags]
            .into_iter()
            .chain((!leave.types).then_some(&mut self.types))
        {
            gather(v, order, words);
            std::mem::swap(v, words);
        }
        if !leave.images {
            images.resize(n, [0; 3]);
            gather(&self.images, order, images);
            std::mem::swap(&mut self.images, images);
        }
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
///
/// Gathered into a scratch copy in parallel, then copied back in parallel, both in
/// the fixed chunks of [`CHUNK`]: each thread writes its own stretch of the array,
/// the stretch it then works on in the force loop, where an in-place permutation
/// (following the cycles, serially) left every array in one core's cache. The
/// scratch copy is one array at a time ([`Particles::permute`] and the sort take
/// them in turn), so it adds the size of the largest array to the peak, 24 bytes
/// per particle for vectors. The copy back is deliberate: replacing each array by
/// its gathered copy instead raised the peak resident set by about 30 bytes a
/// particle (the freed arrays' memory did not serve the next ones). Where arrays
/// of the same kind are free to take the gathered values (the forces before an
/// evaluation), [`Particles::permute_swapping`] needs neither.
pub(crate) fn permute<T: Copy + Send + Sync>(v: &mut [T], order: &[u32]) {
    assert_eq!(v.len(), order.len(), "a permutation per element");
    let src: &[T] = v;
    // Gathered chunk by chunk into the spare capacity (a plain loop: a parallel
    // `collect` cost about four times the instructions of the gather itself).
    let mut gathered: Vec<T> = Vec::with_capacity(src.len());
    gather_into(src, order, &mut gathered.spare_capacity_mut()[..src.len()]);
    // SAFETY: every one of the first `src.len()` slots was written by the gather.
    unsafe { gathered.set_len(src.len()) };
    v.par_chunks_mut(CHUNK)
        .zip(gathered.par_chunks(CHUNK))
        .for_each(|(d, s)| d.copy_from_slice(s));
}

/// `out[k] = src[order[k]]`, in parallel over the chunks of [`CHUNK`].
fn gather<T: Copy + Send + Sync>(src: &[T], order: &[u32], out: &mut [T]) {
    assert!(
        src.len() == order.len() && out.len() == order.len(),
        "a permutation per element"
    );
    // SAFETY: a `T` is a valid `MaybeUninit<T>`, and the gather writes only values.
    let out = unsafe { &mut *(out as *mut [T] as *mut [std::mem::MaybeUninit<T>]) };
    gather_into(src, order, out);
}

/// [`gather`] into slots that may be uninitialised; writes every one.
fn gather_into<T: Copy + Send + Sync>(src: &[T], order: &[u32], out: &mut [std::mem::MaybeUninit<T>]) {
    assert!(order.len() == out.len(), "a slot per element");
    out.par_chunks_mut(CHUNK)
        .zip(order.par_chunks(CHUNK))
        .for_each(|(d, o)| {
            for (x, &k) in d.iter_mut().zip(o) {
                x.write(src[k as usize]);
            }
        });
}

/// The working arrays of the sort by cell and of the permutation after it, kept
/// from one sort to the next so that a sort allocates, and zeroes, nothing per
/// particle once they have grown to the particles: the order found
/// ([`SortBuffers::order`], 32-bit: the tags are, so there are fewer than 2³²
/// particles), a 32-bit word per particle (the cell of each particle while sorting;
/// then the spare the tags and types are gathered into, and swapped with), the
/// spare of the image counters, and the per-cell counts (of each member of a team
/// that sorts, and then its next places: `sort_shared`).
#[derive(Clone, Debug, Default)]
pub struct SortBuffers {
    pub(crate) order: Vec<u32>,
    pub(crate) words: Vec<u32>,
    pub(crate) images: Vec<[i32; 3]>,
    pub(crate) counts: Vec<u32>,
}

impl SortBuffers {
    /// The order of the last sort: new index k holds old index `order[k]`.
    pub fn order(&self) -> &[u32] {
        &self.order
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Vect, D2, D3};

    #[test]
    fn permutation_is_a_gather() {
        // Cycles of several lengths, fixed points, and one long shift.
        let mut order: Vec<u32> = (0..1000).collect();
        order.rotate_left(1);
        order.swap(10, 500);
        order[700..710].reverse();
        let original: Vec<u32> = (0..1000).map(|k| k * 7 + 3).collect();
        let mut v = original.clone();
        permute(&mut v, &order);
        let want: Vec<u32> = order.iter().map(|&k| original[k as usize]).collect();
        assert_eq!(v, want);
    }

    #[test]
    fn permuting_through_spare_arrays_is_the_same_permutation() {
        // Longer than a chunk, so that the gather runs over several.
        let n = 3 * CHUNK + 17;
        let mut order: Vec<u32> = (0..n as u32).collect();
        order.rotate_left(5);
        order[100..n / 2].reverse();
        for (one_type, no_spin) in [(false, false), (true, false), (false, true), (true, true)] {
            let mut p = Particles::<D3>::new(n);
            for i in 0..n {
                let x = i as f64;
                p.positions[i] = Vect([x, -x, 0.5 * x]);
                p.velocities[i] = Vect([1.0 / (x + 1.0), x * x, 3.0]);
                p.spins[i] = if no_spin {
                    Vect([0.0; 3])
                } else {
                    Vect([0.0, x, -2.0 * x])
                };
                p.types[i] = if one_type { 0 } else { (i % 3) as u32 };
                p.tags[i] = ((i * 7) % n) as u32;
                p.images[i] = [i as i32, -(i as i32), 1];
            }
            let mut want = p.clone();
            want.permute(&order);
            let (old_v, old_w) = (p.velocities.clone(), p.spins.clone());
            let (mut spare, mut spare_spins) = (vec![Vect([9.0; 3]); n], vec![Vect([-9.0; 3]); n]);
            // The buffers as a sort of fewer particles left them.
            let mut buffers = SortBuffers {
                order: order.clone(),
                words: vec![5; n / 2],
                images: vec![[3; 3]; n / 3],
                ..SortBuffers::default()
            };
            let leave = Leave {
                types: one_type,
                spins: no_spin,
                images: false,
            };
            assert_eq!(leave.spins, spins_are_zero::<D3>(&p.spins));
            p.permute_swapping(&mut buffers, (&mut spare, &mut spare_spins), leave);
            assert_eq!(p.positions, want.positions);
            assert_eq!(p.velocities, want.velocities);
            assert_eq!(p.spins, want.spins);
            assert_eq!((&p.types, &p.tags, &p.images), (&want.types, &want.tags, &want.images));
            // The spares are left holding old arrays: the velocities, swapped out last,
            // and the spins (untouched when they were left in place).
            assert_eq!(spare, old_v);
            if no_spin {
                assert_eq!(spare_spins, vec![Vect([-9.0; 3]); n]);
            } else {
                assert_eq!(spare_spins, old_w);
            }
        }
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    /// Lees–Edwards known answers: a 10 × 8 box sheared at γ̇ = 0.5, so the image
    /// box above moves at γ̇ L_y = 4 and is displaced by δ = 4 t (mod 10).
    #[test]
    fn lees_edwards_images_positions_and_velocities() {
        let mut b = SimBox::<D2>::new(Vect([10.0, 8.0]), [true; 3]).sheared(0.5);
        assert_eq!(b.shear_velocity(), 4.0);
        for (t, delta) in [(0.0, 0.0), (0.5, 2.0), (3.0, 2.0), (4.5, 8.0), (7.25, 9.0)] {
            b.set_shear_time(t);
            assert!(close(b.shear_offset, delta), "t = {t}: δ = {}", b.shear_offset);
            // i near the top, j near the bottom: j's image above is at
            // (x_j + δ mod 10, y_j + 8) with velocity v_j + 4 x̂.
            let (xi, xj) = (Vect([1.0, 7.8]), Vect([9.5, 0.3]));
            let (d, crossings) = b.minimum_image_sheared(xi - xj);
            assert_eq!(crossings, 1);
            let mut want_x = 1.0 - (9.5 + delta);
            while want_x < -5.0 {
                want_x += 10.0;
            }
            assert!(close(d[0], want_x) && close(d[1], -0.5), "t = {t}: {d:?}");
            // Seen from j, the image of i is below, with the opposite shift.
            let (d2, c2) = b.minimum_image_sheared(xj - xi);
            assert_eq!(c2, -1);
            assert!(close(d2[0], -d[0]) && close(d2[1], -d[1]));
            // A particle leaving through the top re-enters at the bottom, moved back
            // by δ along x and slowed by 4 along x; through the bottom the opposite.
            let (mut x, mut v, mut image) = (Vect([1.0, 8.1]), Vect([0.3, 1.0]), [0; 3]);
            b.wrap_sheared(&mut x, &mut v, &mut image);
            assert!(close(x[1], 0.1) && close(v[0], 0.3 - 4.0) && close(v[1], 1.0));
            assert!(close(x[0], (1.0 - delta).rem_euclid(10.0)), "t = {t}: x = {}", x[0]);
            assert_eq!(image[1], 1);
            let (mut x, mut v, mut image) = (Vect([1.0, -0.1]), Vect([0.3, -1.0]), [0; 3]);
            b.wrap_sheared(&mut x, &mut v, &mut image);
            assert!(close(x[1], 7.9) && close(v[0], 4.3));
            assert!(close(x[0], (1.0 + delta).rem_euclid(10.0)));
            assert_eq!(image[1], -1);
        }
        // Pairs that do not straddle the boundary are unaffected by the shear.
        b.set_shear_time(0.5);
        let (d, c) = b.minimum_image_sheared(Vect([9.6, 1.0]) - Vect([0.2, 2.0]));
        assert_eq!(c, 0);
        assert!(close(d[0], -0.6) && close(d[1], -1.0));
    }

    #[test]
    fn lees_edwards_in_3d_leaves_z_alone() {
        let mut b = SimBox::<D3>::new(Vect([10.0, 8.0, 6.0]), [true; 3]).sheared(-0.25);
        b.set_shear_time(1.0);
        // δ = -2 (mod 10) = 8.
        assert!(close(b.shear_offset, 8.0));
        let (d, c) = b.minimum_image_sheared(Vect([5.0, 0.2, 5.9]) - Vect([5.5, 7.9, 0.1]));
        assert_eq!(c, -1);
        // j's image below: (5.5 - 8, 7.9 - 8, 0.1 + 6).
        assert!(close(d[0], 5.0 - (5.5 - 8.0)) || close(d[0], 5.0 - (5.5 - 8.0) - 10.0));
        assert!(close(d[1], 0.3) && close(d[2], -0.2));
    }
}
