//! The state: the particles (docs/model.md §1); their box is [`crate::boundary`].
//!
//! Particles are stored as structure-of-arrays with plural names. Each particle has a
//! global `tag` (0..N) that never changes; the storage order may change (particles are
//! sorted by cell for memory locality), so everything random is keyed by tags and
//! every output is written in tag order.

pub mod initial;

use crate::math::{Dim, VectorOps};
use crate::threads::CHUNK;
use rayon::prelude::*;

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
    use crate::math::{Vect, D3};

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
}
