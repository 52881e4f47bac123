//! The loop over pairs: forces, torques and (on request) the virial.
//!
//! Generic over the dimension and monomorphised, with the pair formula of
//! [`crate::model::pair_force`] inlined. Each pair is computed once, from the cell list
//! ([`crate::neighbor`]), and its force is added to i and subtracted from j (its torque
//! added to both), in the fixed block order of [`CellList::for_each_block`]; the
//! virial and the potential energy are summed per block and the blocks' sums added
//! exactly ([`crate::exact`]), so the result is bit-identical for any number of
//! threads and any split of the box between processes.
//!
//! On x86-64 with AVX2, in 3D, the distance test takes four candidates at a time
//! (`crate::neighbor::scan`), and on the steps without the virial the pair terms of the models
//! it covers are computed four pairs at a time (`crate::forces::batch`) and added in the order
//! the pairs were found; both give the same forces to the bit (tested below).

#[cfg(target_arch = "x86_64")]
mod batch;
pub mod bonds;
pub mod term;

use crate::boundary::SimBox;
use crate::domain::{Decomposition, Field, ShearRows};
use crate::exact::ExactVirial;
use crate::math::{Dim, VectorOps};
use crate::model::{conservative_force, pair_force, pair_torque, Model, NoiseSource};
#[cfg(target_arch = "x86_64")]
use crate::neighbor::scan::{lanes_avx2, Lanes, LANES};
use crate::neighbor::scan::{select, within, Isa, KEPT};
use crate::neighbor::{BlockPairs, CellList, Pass, SharedMut};
use crate::state::Particles;
use crate::threads::CHUNK;
use crate::virial::outer_add;
use crate::virial::{Tensor, Virial};
#[cfg(target_arch = "x86_64")]
use batch::{Arrays, BatchModel, PairBatch};
use rayon::prelude::*;
#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};

/// Without AVX2 there is no batch form of the pair terms ([`crate::forces::batch`]).
#[cfg(not(target_arch = "x86_64"))]
enum BatchModel {}

#[cfg(target_arch = "x86_64")]
thread_local! {
    /// Each thread's batch of pending pairs ([`crate::forces::batch`]).
    static PAIRS: std::cell::RefCell<Box<PairBatch>> = std::cell::RefCell::new(PairBatch::new());
}

/// What one evaluation of the pair forces needs besides the particles.
pub struct ForceInput<'a, D: Dim> {
    /// The resolved model.
    pub model: &'a Model,
    /// The box.
    pub sim_box: &'a SimBox<D>,
    /// The cell list of the current (sorted) storage order.
    pub cells: &'a CellList,
    /// The velocities to use in the friction (predicted velocities in DPD-VV).
    pub velocities: &'a [D::Vector],
    /// The spins to use in the friction.
    pub spins: &'a [D::Spin],
    /// The random numbers.
    pub noise: NoiseSource,
    /// Only the conservative force (the pair-split integrator treats friction and
    /// noise separately); torques are then zero.
    pub conservative_only: bool,
}

/// Compute the force and torque on every particle into `forces` and `torques`;
/// return the virial if `want_virial`, and then also add each particle's share of the
/// pair virial, `½ Σ_j r_ij ⊗ F_ij`, to `stress` if given. The particles must be
/// stored in the order the cell list was built for.
pub fn compute_forces<D: Dim>(
    input: &ForceInput<'_, D>,
    particles: &Particles<D>,
    forces: &mut [D::Vector],
    torques: &mut [D::Spin],
    want_virial: bool,
    stress: Option<&mut [Tensor]>,
) -> Option<Virial> {
    compute_forces_exact(
        input,
        particles,
        forces,
        (torques, false),
        want_virial,
        stress,
        None,
        Isa::detect(),
    )
    .map(|v| v.value())
}

/// [`compute_forces`] with the virial as an exact sum, on one process's part of the
/// system when `decomposition` is given: its blocks only, with the colour-by-colour
/// exchange of the forces, torques and stresses of the cells it shares; the distance
/// test in the form `isa` (one this processor runs, [`Isa::detect`]).
#[allow(clippy::too_many_arguments)]
pub(crate) fn compute_forces_exact<D: Dim>(
    input: &ForceInput<'_, D>,
    particles: &Particles<D>,
    forces: &mut [D::Vector],
    (torques, torques_zero): (&mut [D::Spin], bool),
    want_virial: bool,
    stress: Option<&mut [Tensor]>,
    mut decomposition: Option<&mut Decomposition>,
    isa: Isa,
) -> Option<ExactVirial> {
    let n = particles.len();
    assert_eq!(input.cells.len(), n, "cell list out of date");
    // The raw writes below rely on every array having a slot per particle.
    assert!(forces.len() == n && torques.len() == n && input.velocities.len() == n && input.spins.len() == n);
    assert!(stress.as_ref().is_none_or(|s| s.len() == n));
    forces
        .par_iter_mut()
        .with_min_len(CHUNK)
        .for_each(|f| *f = D::Vector::zero());
    if torques_zero {
        debug_assert!(crate::state::spins_are_zero::<D>(torques));
    } else {
        torques
            .par_iter_mut()
            .with_min_len(CHUNK)
            .for_each(|t| *t = D::Spin::zero());
    }
    let out = Outputs {
        forces: SharedMut::new(forces),
        torques: SharedMut::new(torques),
        stress: stress.filter(|_| want_virial).map(SharedMut::new),
    };
    let mut fields = vec![Field::Vector(out.forces), Field::Spin(out.torques)];
    if let Some(st) = out.stress {
        fields.push(Field::Tensor(st));
    }
    let mut total = {
        // SAFETY: `fold_blocks_hooked` calls the hook between colours only.
        let mut exchange = decomposition
            .as_deref_mut()
            .map(|d| unsafe { d.colour_hook::<D>(input.cells, &fields) });
        let hook = exchange.as_mut().map(|h| h as &mut dyn FnMut(usize, Pass));
        match (want_virial, input.conservative_only) {
            (false, false) => visit::<D, false, false>(input, particles, out, hook, isa),
            (true, false) => visit::<D, true, false>(input, particles, out, hook, isa),
            (false, true) => visit::<D, false, true>(input, particles, out, hook, isa),
            (true, true) => visit::<D, true, true>(input, particles, out, hook, isa),
        }
    };
    if let Some(d) = decomposition.filter(|_| input.cells.has_shear_rows()) {
        // The Lees–Edwards pass of a split system runs on rank 0 (`crate::domain`).
        let read = [
            Field::Vector(SharedMut::read_only(input.velocities)),
            Field::Spin(SharedMut::read_only(input.spins)),
        ];
        let p = particles;
        if let Some(v) = d.shear_rows_on_root::<D, ExactVirial>(
            input.cells,
            (&p.positions, &p.types, &p.tags),
            (input.sim_box, input.model.max_cutoff),
            (&read, &fields),
            |rows| match (want_virial, input.conservative_only) {
                (false, false) => shear_pass::<D, false, false>(input, rows, isa),
                (true, false) => shear_pass::<D, true, false>(input, rows, isa),
                (false, true) => shear_pass::<D, false, true>(input, rows, isa),
                (true, true) => shear_pass::<D, true, true>(input, rows, isa),
            },
        ) {
            total.merge(&v);
        }
    }
    want_virial.then_some(total)
}

#[derive(Clone, Copy)]
struct Outputs<D: Dim> {
    forces: SharedMut<D::Vector>,
    torques: SharedMut<D::Spin>,
    stress: Option<SharedMut<Tensor>>,
}

/// Add half of `r ⊗ f` to the per-particle stress of i and of j.
///
/// # Safety
/// As for the force writes: no other thread touches i or j.
#[inline(always)]
unsafe fn share_stress<D: Dim>(
    stress: &SharedMut<Tensor>,
    i: usize,
    j: usize,
    r: D::Vector,
    f: D::Vector,
    weight: f64,
) {
    outer_add::<D>(stress.at(i), r, f, 0.5 * weight);
    outer_add::<D>(stress.at(j), r, f, 0.5 * weight);
}

fn visit<D: Dim, const VIRIAL: bool, const CONSERVATIVE: bool>(
    input: &ForceInput<'_, D>,
    p: &Particles<D>,
    out: Outputs<D>,
    hook: Option<&mut dyn FnMut(usize, Pass)>,
    isa: Isa,
) -> ExactVirial {
    // The pair terms four at a time where the lanes of `block_by_lanes` run.
    #[cfg(target_arch = "x86_64")]
    let batch = (!VIRIAL && !CONSERVATIVE && D::D == 3 && isa == Isa::Avx2)
        // SAFETY: `isa` is the processor's.
        .then(|| unsafe { BatchModel::new(input.model, &input.noise) })
        .flatten();
    #[cfg(not(target_arch = "x86_64"))]
    let batch: Option<BatchModel> = None;
    // The next block's particles fetched ahead in 3D (`fetch_ahead`), the spins with
    // them where some pair model is not central: decided once per evaluation.
    #[cfg(target_arch = "x86_64")]
    let ahead = (D::D == 3 && !input.cells.needs_image()).then(|| {
        let spins = !input.model.central();
        let arrays = (
            D::flat(&p.positions),
            D::flat(input.velocities),
            D::flat_spins(input.spins),
        );
        (arrays, spins)
    });
    input.cells.fold_blocks_hooked::<D, ExactVirial, _, _, _>(
        ExactVirial::default,
        |total, block| {
            #[cfg(target_arch = "x86_64")]
            if let Some((arrays, spins)) = ahead {
                fetch_ahead(block, arrays, &out, &p.tags, spins);
            }
            let mut vir = Virial::default();
            // SAFETY: a block writes only to the particles of its own cells
            // (`CellList::for_each_block`); `isa` is the processor's.
            unsafe { block_pairs::<D, VIRIAL, CONSERVATIVE>(input, p, out, block, &mut vir, isa, batch.as_ref()) };
            if VIRIAL {
                total.add(&vir);
            }
        },
        |total, part| total.merge(&part),
        hook,
    )
}

/// The Lees–Edwards rows of a split system on rank 0's copy of the boundary rows:
/// read `[velocities, spins]`, written `[forces, torques, stresses?]`.
fn shear_pass<D: Dim, const VIRIAL: bool, const CONSERVATIVE: bool>(
    input: &ForceInput<'_, D>,
    rows: &mut ShearRows<D>,
    isa: Isa,
) -> ExactVirial {
    let ShearRows {
        particles,
        cells,
        read,
        written,
    } = rows;
    let (vel, spin) = read.split_at_mut(1);
    let (f, rest) = written.split_at_mut(1);
    let (t, st) = rest.split_at_mut(1);
    let out = Outputs {
        forces: SharedMut::new(f[0].vectors()),
        torques: SharedMut::new(t[0].spins()),
        stress: st.first_mut().map(|s| SharedMut::new(s.tensors())),
    };
    let local = ForceInput {
        model: input.model,
        sim_box: input.sim_box,
        cells,
        velocities: vel[0].vectors(),
        spins: spin[0].spins(),
        noise: input.noise,
        conservative_only: input.conservative_only,
    };
    let mut total = ExactVirial::default();
    cells.for_each_shear_row::<D>(|block| {
        let mut vir = Virial::default();
        // SAFETY: one thread, and the arrays have a slot per particle; `isa` is the
        // processor's.
        unsafe { block_pairs::<D, VIRIAL, CONSERVATIVE>(&local, particles, out, block, &mut vir, isa, None) };
        if VIRIAL {
            total.add(&vir);
        }
    });
    total
}

/// Every pair of one block (the rows of [`CellList::for_each_block`]), with the
/// distance test of [`crate::neighbor::scan`] in the form `isa`.
///
/// # Safety
/// The caller guarantees that no other thread touches these cells' particles, and
/// `isa` is one this processor runs.
#[inline(always)]
unsafe fn block_pairs<D: Dim, const VIRIAL: bool, const CONSERVATIVE: bool>(
    input: &ForceInput<'_, D>,
    p: &Particles<D>,
    out: Outputs<D>,
    block: &BlockPairs<D>,
    vir: &mut Virial,
    isa: Isa,
    batch: Option<&BatchModel>,
) {
    // The minimum-image test out of the candidate loop (most boxes need none).
    if input.cells.needs_image() {
        return block_rows::<D, VIRIAL, CONSERVATIVE, true>(input, p, out, block, vir, Isa::Scalar, None);
    }
    match isa {
        Isa::Scalar => block_rows::<D, VIRIAL, CONSERVATIVE, false>(input, p, out, block, vir, Isa::Scalar, None),
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => block_rows_avx2::<D, VIRIAL, CONSERVATIVE>(input, p, out, block, vir, batch),
    }
}

/// [`block_rows`] compiled for AVX2, the scan four candidates at a time.
///
/// # Safety
/// As for [`block_pairs`], on a processor with AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn block_rows_avx2<D: Dim, const VIRIAL: bool, const CONSERVATIVE: bool>(
    input: &ForceInput<'_, D>,
    p: &Particles<D>,
    out: Outputs<D>,
    block: &BlockPairs<D>,
    vir: &mut Virial,
    batch: Option<&BatchModel>,
) {
    unsafe { block_rows::<D, VIRIAL, CONSERVATIVE, false>(input, p, out, block, vir, Isa::Avx2, batch) }
}

/// Every pair between the particles of each cell of a block and its partner cells:
/// the pair terms, added to i and subtracted from j; with (`IMAGE`) or without the
/// minimum image of each separation.
///
/// # Safety
/// As for [`block_pairs`].
#[inline(always)]
unsafe fn block_rows<D: Dim, const VIRIAL: bool, const CONSERVATIVE: bool, const IMAGE: bool>(
    input: &ForceInput<'_, D>,
    p: &Particles<D>,
    out: Outputs<D>,
    block: &BlockPairs<D>,
    vir: &mut Virial,
    isa: Isa,
    batch: Option<&BatchModel>,
) {
    let (pos, vel) = (&p.positions[..], input.velocities);
    // Most candidates lie beyond every cutoff: test against the largest first, and
    // look the pair model up only for the rest.
    let max_cutoff2 = input.model.max_cutoff * input.model.max_cutoff;
    #[cfg(target_arch = "x86_64")]
    if !IMAGE && !VIRIAL && D::D == 3 && isa == Isa::Avx2 {
        // SAFETY: the caller's promises.
        return match batch {
            Some(batch) if !CONSERVATIVE => PAIRS.with_borrow_mut(|pairs| unsafe {
                block_by_batches::<D>(input, p, out, block, max_cutoff2, batch, pairs)
            }),
            _ => unsafe { block_by_lanes::<D, CONSERVATIVE>(input, p, out, block, max_cutoff2) },
        };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = batch;
    let mut kept = [0u32; KEPT];
    for ((a0, a1), partners) in block.rows() {
        for i in a0..a1 {
            let (mut fi, mut tqi) = (D::Vector::zero(), D::Spin::zero());
            for cp in partners {
                let (b0, b1) = cp.range;
                let first = if cp.same { i + 1 } else { b0 };
                let xs = pos[i] - cp.shift;
                let vs = vel[i] - cp.vshift;
                if !IMAGE {
                    // The candidates within the largest cutoff first (a tight loop),
                    // then their pairs.
                    let mut from = first;
                    while from < b1 {
                        // SAFETY: the caller's promise on `isa`.
                        let (n, next) = unsafe { select::<D>(isa, pos, xs, (from, b1), max_cutoff2, &mut kept) };
                        for &j in &kept[..n] {
                            let j = j as usize;
                            let rij = xs - pos[j];
                            let terms = (rij, rij.dot(rij), vs);
                            unsafe {
                                pair::<D, VIRIAL, CONSERVATIVE>(input, p, &out, vir, (i, j), terms, (&mut fi, &mut tqi))
                            };
                        }
                        from = next;
                    }
                    continue;
                }
                for (k, &xj) in pos[first..b1].iter().enumerate() {
                    let (rij, crossings) = input.sim_box.minimum_image_sheared(xs - xj);
                    let mut vsi = vs;
                    if crossings != 0 {
                        vsi[0] -= crossings as f64 * input.sim_box.shear_velocity();
                    }
                    let r2 = rij.dot(rij);
                    if !within(r2, max_cutoff2) {
                        continue;
                    }
                    let j = first + k;
                    unsafe {
                        pair::<D, VIRIAL, CONSERVATIVE>(
                            input,
                            p,
                            &out,
                            vir,
                            (i, j),
                            (rij, r2, vsi),
                            (&mut fi, &mut tqi),
                        )
                    };
                }
            }
            unsafe {
                *out.forces.at(i) += fi;
                *out.torques.at(i) += tqi;
            }
        }
    }
}

/// Fetch the particles the next block along x will visit into the cache while this
/// one runs ([`BlockPairs::ahead`]: inside the grid in 3D, the cells past this block's
/// in each of its four rows of cells; nothing elsewhere): three lines of the positions,
/// velocities and forces (an x-pair of cells holds 6 particles on average at ρ = 3, 144
/// bytes of a 3D array), of the spins when `spins`, and one of the tags. A block
/// reads ~15 streams (three arrays, four or five rows of cells), more than the
/// hardware prefetcher follows: this helps once the arrays leave the core's caches
/// (N ≳ 10⁵), and costs next to nothing where they fit.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn fetch_ahead<D: Dim>(
    block: &BlockPairs<D>,
    (positions, velocities, spin): (&[f64], &[f64], &[f64]),
    out: &Outputs<D>,
    tags: &[u32],
    spins: bool,
) {
    for &(from, to) in block.ahead() {
        if to <= from {
            continue;
        }
        let fetch = |v: *const f64| {
            let at = v.wrapping_add(3 * from).cast::<i8>();
            for line in 0..3 {
                // SAFETY: a prefetch reads nothing and cannot fault.
                unsafe { _mm_prefetch::<_MM_HINT_T0>(at.wrapping_add(64 * line)) };
            }
        };
        fetch(positions.as_ptr());
        fetch(velocities.as_ptr());
        fetch(out.forces.as_ptr().cast::<f64>());
        if spins {
            fetch(spin.as_ptr());
        }
        // SAFETY: as above.
        unsafe { _mm_prefetch::<_MM_HINT_T0>(tags.as_ptr().wrapping_add(from).cast::<i8>()) };
    }
}

/// [`block_rows`] without the virial, for 3D with AVX2: up to four particles i of a
/// cell side by side against each candidate j ([`crate::neighbor::scan::lanes_avx2`]). The pairs
/// come in another order, j by j and the i of a j in turn, but every particle's force
/// and torque receive the same terms in the same order as in [`block_rows`]: an i's
/// pairs come partner by partner and j by j as there, a j's from the i in ascending
/// order as there, and an i's sums are added when its group is done, after the pairs
/// in which it is j (those are with earlier i of its own cell, in its group or
/// before). So the forces are the same to the bit; the virial, a sum over all the
/// block's pairs in visiting order, would not be, and takes [`block_rows`].
///
/// # Safety
/// As for [`block_pairs`], on a processor with AVX2.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn block_by_lanes<D: Dim, const CONSERVATIVE: bool>(
    input: &ForceInput<'_, D>,
    p: &Particles<D>,
    out: Outputs<D>,
    block: &BlockPairs<D>,
    max_cutoff2: f64,
) {
    let (pos, vel) = (&p.positions[..], input.velocities);
    let mut vir = Virial::default();
    for ((a0, a1), partners) in block.rows() {
        let mut i0 = a0;
        while i0 < a1 {
            let count = (a1 - i0).min(LANES);
            // SAFETY: the caller's promise of AVX2.
            let lanes = unsafe { Lanes::new::<D>(pos, i0, count) };
            let mut fi = [D::Vector::zero(); LANES];
            let mut tqi = [D::Spin::zero(); LANES];
            for cp in partners {
                let from = if cp.same { i0 + 1 } else { cp.range.0 };
                let run = (from, cp.range.1);
                let each = |l: usize, j: usize| {
                    let i = i0 + l;
                    let rij = (pos[i] - cp.shift) - pos[j];
                    let terms = (rij, rij.dot(rij), vel[i] - cp.vshift);
                    let sums = (&mut fi[l], &mut tqi[l]);
                    unsafe { pair::<D, false, CONSERVATIVE>(input, p, &out, &mut vir, (i, j), terms, sums) };
                };
                // SAFETY: the caller's promise of AVX2.
                unsafe { lanes_avx2::<D>(pos, &lanes, cp.shift, run, cp.same, max_cutoff2, each) };
            }
            for l in 0..count {
                unsafe {
                    *out.forces.at(i0 + l) += fi[l];
                    *out.torques.at(i0 + l) += tqi[l];
                }
            }
            i0 += count;
        }
    }
}

/// [`block_by_lanes`] with the pair terms four at a time ([`crate::forces::batch`]): each
/// pair found is recorded in `pairs`, with the group of lanes it came from; when the
/// batch is full, and at the end of the block, the pairs' terms are computed and
/// added to the running sums of their i and taken from their j in the order the pairs
/// were found, and each group's sums added to its particles where its scan ended. So
/// the forces and torques receive the same terms, in the same order, as in
/// [`block_by_lanes`].
///
/// # Safety
/// As for [`block_pairs`], on a processor with AVX2 and FMA ([`Isa::Avx2`]).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn block_by_batches<D: Dim>(
    input: &ForceInput<'_, D>,
    p: &Particles<D>,
    out: Outputs<D>,
    block: &BlockPairs<D>,
    max_cutoff2: f64,
    model: &BatchModel,
    pairs: &mut PairBatch,
) {
    // SAFETY: the caller's promises.
    unsafe {
        match (model.central, model.single) {
            (true, true) => batches::<D, true, true>(input, p, out, block, max_cutoff2, model, pairs),
            (true, false) => batches::<D, true, false>(input, p, out, block, max_cutoff2, model, pairs),
            (false, true) => batches::<D, false, true>(input, p, out, block, max_cutoff2, model, pairs),
            (false, false) => batches::<D, false, false>(input, p, out, block, max_cutoff2, model, pairs),
        }
    }
}

/// [`block_by_batches`] for central models or not (`CENTRAL`), with one pair model or
/// several (`SINGLE`).
///
/// # Safety
/// As for [`block_by_batches`].
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn batches<D: Dim, const CENTRAL: bool, const SINGLE: bool>(
    input: &ForceInput<'_, D>,
    p: &Particles<D>,
    out: Outputs<D>,
    block: &BlockPairs<D>,
    max_cutoff2: f64,
    model: &BatchModel,
    pairs: &mut PairBatch,
) {
    let arrays = Arrays {
        positions: D::flat(&p.positions),
        velocities: D::flat(input.velocities),
        spins: D::flat_spins(input.spins),
        tags: &p.tags,
        types: &p.types,
        forces: out.forces.as_ptr().cast::<f64>(),
    };
    // The running sums of the group being added up (it may span two batches).
    let mut sums = ([D::Vector::zero(); LANES], [D::Spin::zero(); LANES]);
    for ((a0, a1), partners) in block.rows() {
        let mut i0 = a0;
        while i0 < a1 {
            let count = (a1 - i0).min(LANES);
            if !pairs.has_room_for_group() {
                unsafe { settle::<D, CENTRAL, SINGLE>(pairs, model, &out, &mut sums) };
            }
            pairs.open_group(i0, count);
            // With no image shifts (inside the grid), the candidates in one list, so
            // that the scan's stretches run across the partners.
            // SAFETY (both calls): the caller's promise of AVX2; the partners are
            // within the arrays, and none is an image when `unshifted`.
            let listed = block.unshifted() && unsafe { pairs.list(i0, partners) };
            let mut from = match partners.first() {
                Some(cp) if !listed => (0, if cp.same { i0 + 1 } else { cp.range.0 }),
                _ => (0, 0),
            };
            while let Some(next) = unsafe {
                pairs.scan::<D, CENTRAL, SINGLE>(&arrays, model, (i0, count), partners, (listed, from), max_cutoff2)
            } {
                unsafe { settle::<D, CENTRAL, SINGLE>(pairs, model, &out, &mut sums) };
                from = next;
            }
            pairs.close_group();
            i0 += count;
        }
    }
    unsafe { settle::<D, CENTRAL, SINGLE>(pairs, model, &out, &mut sums) };
}

/// The terms of the recorded pairs, added to the running sums of their group and
/// taken from their j, in the order the pairs were found, and each closed group's
/// sums added to its particles; then an empty batch (but for the open group, whose
/// sums stay in `sums`).
///
/// The running sums stay in memory, a store and a load per pair: holding them in
/// registers, a lane per particle, was slower.
///
/// # Safety
/// As for the force writes, on a processor with AVX2; `D::D == 3` (the batches
/// run in 3D only).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn settle<D: Dim, const CENTRAL: bool, const SINGLE: bool>(
    pairs: &mut PairBatch,
    model: &BatchModel,
    out: &Outputs<D>,
    sums: &mut ([D::Vector; LANES], [D::Spin; LANES]),
) {
    debug_assert_eq!(D::D, 3);
    if pairs.len() > 0 {
        // SAFETY: the caller's promise of AVX2.
        unsafe { pairs.compute::<CENTRAL, SINGLE>(model) };
    }
    let mut k = 0;
    for g in pairs.groups() {
        // The open group's pairs so far.
        let end = if g.closed { g.end } else { pairs.len() };
        for k in k..end {
            let (i, j, ft, tq) = pairs.terms::<D>(k);
            let l = i - g.first;
            sums.0[l] += ft;
            unsafe { *out.forces.at(j) -= ft };
            if !CENTRAL {
                sums.1[l] += tq;
                unsafe { *out.torques.at(j) += tq };
            }
        }
        k = end;
        if g.closed {
            for l in 0..g.count {
                unsafe {
                    *out.forces.at(g.first + l) += sums.0[l];
                    // Central models add no torques (zero sums to torques that are
                    // zero: the same bits without).
                    if !CENTRAL {
                        *out.torques.at(g.first + l) += sums.1[l];
                    }
                }
            }
            *sums = ([D::Vector::zero(); LANES], [D::Spin::zero(); LANES]);
        }
    }
    pairs.clear();
}

/// The pair (i, j) at separation `rij` (|rij|² = `r2`), with `vsi` the velocity of i
/// less that of j's image over j's own: its terms added to i's running sums `(fi,
/// tqi)` and taken from j, and added to the virial if wanted.
///
/// # Safety
/// As for the force writes: no other thread touches i or j.
#[inline(always)]
unsafe fn pair<D: Dim, const VIRIAL: bool, const CONSERVATIVE: bool>(
    input: &ForceInput<'_, D>,
    p: &Particles<D>,
    out: &Outputs<D>,
    vir: &mut Virial,
    (i, j): (usize, usize),
    (rij, r2, vsi): (D::Vector, f64, D::Vector),
    (fi, tqi): (&mut D::Vector, &mut D::Spin),
) {
    let pm = input.model.pair(p.types[i] as usize, p.types[j] as usize);
    if r2 >= pm.cutoff * pm.cutoff {
        return;
    }
    if CONSERVATIVE {
        let fc = conservative_force::<D>(pm, rij, r2);
        *fi += fc;
        unsafe { *out.forces.at(j) -= fc };
        if VIRIAL {
            outer_add::<D>(&mut vir.conservative, rij, fc, 1.0);
            vir.potential_energy += pm.potential(r2.sqrt());
            if let Some(st) = &out.stress {
                unsafe { share_stress::<D>(st, i, j, rij, fc, 1.0) };
            }
        }
        return;
    }
    // Central pairs do not read the spins (nor load them).
    let wsum = if pm.central {
        D::Spin::zero()
    } else {
        input.spins[i] + input.spins[j]
    };
    let vij = vsi - input.velocities[j];
    let terms = pair_force::<D>(pm, rij, r2, vij, wsum, &input.noise, p.tags[i], p.tags[j]);
    let ft = terms.total();
    *fi += ft;
    unsafe { *out.forces.at(j) -= ft };
    if !pm.central {
        // Central pairs exert no torque: r_ij × F_ij = 0 (up to round-off).
        let tq = pair_torque::<D>(rij, ft);
        *tqi += tq;
        unsafe { *out.torques.at(j) += tq };
    }
    if VIRIAL {
        terms.add_virial(rij, vir);
        vir.potential_energy += pm.potential(r2.sqrt());
        if let Some(st) = &out.stress {
            unsafe { share_stress::<D>(st, i, j, rij, ft, 1.0) };
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::math::{D2, D3};
    use crate::model::{Conservative, Dissipation, ModelSpec, NoiseForm, PairSpec, ParticleType, Weight};
    use crate::rng::{Rng, Stream};

    /// Two types, DPD repulsion, and central or non-central friction with noise; the
    /// pairs of unlike types with their own cutoff (several pair models), or the same
    /// (one).
    pub(crate) fn model(d: usize, gamma_perp: f64, cutoff_ab: f64) -> Model {
        let pair = |a, b, cutoff| PairSpec {
            types: (a, b),
            cutoff,
            conservative: Conservative::Dpd { a: 25.0 },
            dissipation: Dissipation::Friction {
                gamma_par: 4.5,
                gamma_perp,
                weight_par: Weight::Power { s: 2.0 },
                weight_perp: Weight::Power { s: 2.0 },
            },
        };
        let kind = |name: &str| ParticleType {
            name: name.into(),
            mass: 1.0,
            inertia: Some(0.1),
        };
        Model::new(&ModelSpec {
            dimension: d,
            kt: 1.0,
            number_density: 3.0,
            types: vec![kind("a"), kind("b")],
            pairs: vec![pair(0, 0, 1.0), pair(0, 1, cutoff_ab), pair(1, 1, 1.0)],
        })
        .unwrap()
    }

    /// The forces, torques, virial and stresses of a random system, sorted by cell;
    /// the noise in `form`, or none (`None`, then the matrix form at scale zero).
    fn forces_of<D: Dim>(
        model: &Model,
        (edge, density): (f64, f64),
        isa: Isa,
        form: Option<NoiseForm>,
        virial: bool,
    ) -> Vec<u64> {
        let mut lengths = D::Vector::zero();
        for k in 0..D::D {
            lengths[k] = edge;
        }
        let b = SimBox::<D>::new(lengths, [true; 3]);
        let n = (density * edge.powi(D::D as i32)) as usize;
        let draw = Rng::new(5, Stream::InitialPositions);
        let mut p = Particles::<D>::new(n);
        for i in 0..n {
            let (x, v) = (
                draw.particle_uniforms(0, 0, 0, i as u32),
                draw.particle_normals(1, 0, 0, i as u32),
            );
            for k in 0..D::D {
                p.positions[i][k] = x[k] * edge;
                p.velocities[i][k] = v[k];
            }
            p.spins[i][0] = v[3];
            p.types[i] = (i % 3 == 0) as u32;
        }
        let (cells, order) = CellList::sorted::<D>(&p.positions, &p.tags, &b, model.max_cutoff);
        p.positions = order.iter().map(|&k| p.positions[k as usize]).collect();
        p.velocities = order.iter().map(|&k| p.velocities[k as usize]).collect();
        p.spins = order.iter().map(|&k| p.spins[k as usize]).collect();
        p.types = order.iter().map(|&k| p.types[k as usize]).collect();
        p.tags = order.iter().map(|&k| p.tags[k as usize]).collect();
        let input = ForceInput {
            model,
            sim_box: &b,
            cells: &cells,
            velocities: &p.velocities,
            spins: &p.spins,
            noise: NoiseSource {
                rng: Rng::new(7, Stream::PairNoise),
                step: 12,
                stage: 0,
                scale: if form.is_some() { 10.0 } else { 0.0 },
                form: form.unwrap_or(NoiseForm::Matrix),
            },
            conservative_only: false,
        };
        let (mut f, mut t, mut st) = (
            vec![D::Vector::zero(); n],
            vec![D::Spin::zero(); n],
            vec![[[0.0; 3]; 3]; n],
        );
        let v = compute_forces_exact(&input, &p, &mut f, (&mut t, false), virial, Some(&mut st), None, isa);
        let mut bits: Vec<u64> = f.iter().flat_map(|x| D::vector_xyz(*x)).map(f64::to_bits).collect();
        bits.extend(t.iter().flat_map(|x| D::spin_xyz(*x)).map(f64::to_bits));
        if let Some(v) = v.map(|v| v.value()) {
            bits.extend(st.iter().flatten().flatten().map(|x| x.to_bits()));
            let sums = [v.conservative, v.dissipative, v.random];
            bits.extend(sums.iter().flatten().flatten().map(|x| x.to_bits()));
            bits.push(v.potential_energy.to_bits());
        }
        bits
    }

    /// Every form of the distance test gives the same forces, torques, virial and
    /// stresses to the bit, and the same forces and torques without the virial (where
    /// AVX2 takes four particles of a cell against each candidate): central and
    /// non-central friction, one pair model or several, both noise forms and none, 2D
    /// and 3D, cells of up to about ten particles (so groups of four and their
    /// remainders), cells of about thirty (runs of candidates longer than the batch's
    /// scan tests at once), and a box of one cell a side whose pairs need the minimum
    /// image.
    #[test]
    fn every_form_of_the_scan_gives_the_same_forces() {
        for cutoff_ab in [0.9, 1.0] {
            for gamma_perp in [0.0, 3.0] {
                for form in [Some(NoiseForm::Projected), Some(NoiseForm::Matrix), None] {
                    for size in [(6.0, 3.0), (4.0, 8.0), (4.0, 30.0), (1.5, 6.0)] {
                        for virial in [true, false] {
                            let (m3, m2) = (model(3, gamma_perp, cutoff_ab), model(2, gamma_perp, cutoff_ab));
                            let size2 = (3.0 * size.0, size.1);
                            let want3 = forces_of::<D3>(&m3, size, Isa::Scalar, form, virial);
                            let want2 = forces_of::<D2>(&m2, size2, Isa::Scalar, form, virial);
                            assert!(want3.iter().any(|&b| f64::from_bits(b).abs() > 1.0));
                            for isa in Isa::available() {
                                let case =
                                    format!("{isa:?} {cutoff_ab} {gamma_perp} {form:?} {size:?} virial {virial}");
                                assert!(forces_of::<D3>(&m3, size, isa, form, virial) == want3, "3D {case}");
                                assert!(forces_of::<D2>(&m2, size2, isa, form, virial) == want2, "2D {case}");
                            }
                        }
                    }
                }
            }
        }
    }
}
