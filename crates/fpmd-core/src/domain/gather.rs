//! Between the ranks, for the outputs and the failures: the whole system gathered on
//! rank 0 in the storage order one process would have, and the agreement on the
//! first failure of a step.

use super::{Carried, Decomposition};
use crate::boundary::SimBox;
use crate::math::Dim;
use crate::neighbor::{CellList, GridSpan};
use crate::state::{permute, Particles, SortBuffers};
use crate::virial::Tensor;

/// The most particles a rank sends to rank 0 in one piece of
/// [`Decomposition::gather_whole`] (about 2 MB of records each).
const GATHER_PIECE: usize = 1 << 14;

/// The whole system on rank 0, in the storage order of one process.
pub(crate) struct Whole<D: Dim> {
    pub particles: Particles<D>,
    pub forces: Vec<D::Vector>,
    pub torques: Vec<D::Spin>,
    /// The per-particle stresses, when every rank had them.
    pub stress: Option<Vec<Tensor>>,
}

impl Decomposition {
    /// Gather every rank's own particles of `mine` (with their forces, torques and,
    /// if every rank has them, stresses) on rank 0, sorted by cell as one process
    /// would hold them; `None` on the other ranks. Every rank calls this together.
    pub(crate) fn gather_whole<D: Dim>(
        &mut self,
        mine: Carried<'_, D>,
        sim_box: &SimBox<D>,
        cutoff: f64,
    ) -> Option<Whole<D>> {
        let all_stress = self
            .all_gather(vec![mine.with_stress as u8 as f64])
            .iter()
            .all(|w| w[0] == 1.0);
        let mine = Carried {
            with_stress: all_stress,
            ..mine
        };
        // Every rank's own particles go to rank 0 in pieces of at most GATHER_PIECE,
        // all ranks a piece at a time, so that no rank packs, and rank 0 receives, a
        // copy of its whole part at once.
        let root = self.rank() == 0;
        let owned: Vec<usize> = (0..mine.len()).filter(|&i| self.owns(i)).collect();
        let counts = self.all_gather(vec![owned.len() as f64]);
        let total = counts.iter().map(|c| c[0] as usize).sum();
        let pieces = counts
            .iter()
            .map(|c| (c[0] as usize).div_ceil(GATHER_PIECE))
            .max()
            .unwrap_or(0);
        let span = self.span();
        let mut whole = Particles::<D>::new(0);
        let (mut f, mut t, mut st) = (vec![], vec![], vec![]);
        {
            let mut c = Carried {
                particles: &mut whole,
                forces: &mut f,
                torques: &mut t,
                stress: &mut st,
                with_stress: all_stress,
            };
            if root {
                c.reserve_exact(total);
            }
            for k in 0..pieces {
                let mut data = vec![];
                let piece = owned.chunks(GATHER_PIECE).nth(k).unwrap_or(&[]);
                mine.pack_each(piece, &mut data);
                for part in self.gather_to_root(data).into_iter().flatten() {
                    c.unpack_all(&part, false);
                }
            }
        }
        if !root {
            return None;
        }
        let span = span.unwrap_or_else(|| GridSpan::of::<D>(&whole.positions, sim_box));
        let mut sort = SortBuffers::default();
        CellList::sort_into::<D>(&whole.positions, &whole.tags, &span, sim_box, cutoff, None, &mut sort);
        let order = sort.order();
        whole.permute(order);
        permute(&mut f, order);
        permute(&mut t, order);
        if all_stress {
            permute(&mut st, order);
        }
        Some(Whole {
            particles: whole,
            forces: f,
            torques: t,
            stress: all_stress.then_some(st),
        })
    }

    /// Agree on the first of the ranks' failures: each rank gives its first, if it
    /// has one, as a record whose first two numbers are the cell and the tag of the
    /// particle that failed; every rank gets the record with the smallest (cell, tag),
    /// the one a single process would have met first in its storage order.
    pub(crate) fn first_failure(&mut self, mine: Option<Vec<f64>>) -> Option<Vec<f64>> {
        let all = self.all_gather(mine.unwrap_or_default());
        all.into_iter()
            .filter(|w| !w.is_empty())
            .min_by(|a, b| (a[0], a[1]).partial_cmp(&(b[0], b[1])).unwrap())
    }
}
