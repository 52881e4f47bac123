//! The pair terms of four pairs at once (3D, AVX2, steps without the virial).
//!
//! The force loop (`crate::forces`) finds a pair, and instead of computing its terms
//! there, stores what they need in a [`PairBatch`]: the separation, the relative
//! velocity, the spin sum, the tags and the pair model, with a record of the group of
//! particles i it came from. When the batch is full, and at the end of each block,
//! [`PairBatch::compute`] evaluates the terms of its pairs four at a time, and the loop
//! adds them to the particles in the order it found them, each group's running sums
//! where its scan ended. The terms depend only on the positions, velocities and spins, which
//! the loop does not change, so computing them later changes nothing; and the sums
//! receive the same terms in the same order, so the forces are the same to the bit.
//! Where no partner cell is a periodic image (inside the grid), a group's candidates
//! are first listed ([`PairBatch::list`]) and tested in stretches across the partner
//! cells, not run by run: the same candidates in the same order.
//!
//! Each pair's terms are computed by the scalar path's own code, `crate::model::pair`'s
//! `pair_terms` (with the closed form of [`crate::model::PowerForm`] and the projected
//! noise), over four lanes ([`F64x4`]): the same IEEE operations in the same order,
//! lane by lane, with no fused multiply–add, and the random numbers of
//! [`crate::rng`]'s four-pair form, so they are the same to the bit. This module only
//! gathers their inputs, draws the normals and stores the results. Models the batch
//! does not cover (tabulated weights, exponents other than [`CLOSED_EXPONENTS`], the
//! matrix noise, pair models that differ in being central or in their exponents) take
//! the loop's own pair code.

use crate::math::lane::{F64x4, Lane, LaneVect};
use crate::math::{Dim, D3};
use crate::model::{
    along, lane_pair_torque, pair_terms, projected_noise, Model, NoiseForm, NoiseLanes, NoiseSource, PairShape,
    PairState, PowerLanes, CLOSED_EXPONENTS,
};
use crate::neighbor::scan::{columns, test_lanes, Columns, LANES};
use crate::neighbor::Partner;
use crate::rng::avx2::{pair_normal4, pair_normals4, Keys};
use std::arch::x86_64::*;

/// The pairs of one batch.
pub(crate) const BATCH: usize = 64;

/// The most candidates (of a run, or of the list) the scan tests before it records
/// their pairs.
const FILTER: usize = 32;

/// The length of its arrays: a batch with room for another candidate's pairs takes
/// a whole register of them.
const ROOM: usize = BATCH + 4;

/// The model as the batch reads it, for one evaluation of the forces.
pub(crate) struct BatchModel {
    /// Every pair model central (no perpendicular friction, no spin), or none.
    pub(crate) central: bool,
    s_par: f64,
    s_perp: f64,
    /// One pair model for every pair of types: no per-pair look-up.
    pub(crate) single: bool,
    ntypes: usize,
    /// Per pair of types (`a * ntypes + b`): `r_c²` (the loop's test), `r_c`, `a`,
    /// `γ_par`, `γ_perp`.
    pub(crate) cutoff2: Vec<f64>,
    cutoff: Vec<f64>,
    a: Vec<f64>,
    gamma_par: Vec<f64>,
    gamma_perp: Vec<f64>,
    noise: NoiseSource,
    keys: Keys,
}

impl BatchModel {
    /// The batch form of `model` with `noise`, or `None` where the batch does not
    /// cover it.
    ///
    /// # Safety
    /// The processor must have AVX2.
    #[target_feature(enable = "avx2")]
    pub(crate) unsafe fn new(model: &Model, noise: &NoiseSource) -> Option<BatchModel> {
        let first = model.pairs.first()?;
        let central = first.central;
        let forms: Option<Vec<_>> = model
            .pairs
            .iter()
            .map(|p| p.power_form.filter(|_| !p.frictionless && p.central == central))
            .collect();
        let forms = forms?;
        let (s_par, s_perp) = (forms[0].s_par, if central { 0.0 } else { forms[0].s_perp });
        let same_exponents = forms
            .iter()
            .all(|f| f.s_par == s_par && (central || f.s_perp == s_perp));
        let covered = CLOSED_EXPONENTS.contains(&s_par) && CLOSED_EXPONENTS.contains(&s_perp);
        if !same_exponents || !covered || (noise.scale != 0.0 && noise.form != NoiseForm::Projected) {
            return None;
        }
        let single =
            forms.windows(2).all(|w| w[0] == w[1]) && model.pairs.windows(2).all(|w| w[0].cutoff == w[1].cutoff);
        if !single && model.ntypes() > TYPES {
            return None;
        }
        Some(BatchModel {
            central,
            s_par,
            s_perp,
            single,
            ntypes: model.ntypes(),
            cutoff2: model.pairs.iter().map(|p| p.cutoff * p.cutoff).collect(),
            cutoff: model.pairs.iter().map(|p| p.cutoff).collect(),
            a: forms.iter().map(|f| f.a).collect(),
            gamma_par: forms.iter().map(|f| f.gamma_par).collect(),
            gamma_perp: forms.iter().map(|f| if central { 0.0 } else { f.gamma_perp }).collect(),
            noise: *noise,
            // SAFETY: the caller's promise.
            keys: unsafe { Keys::new(&noise.rng) },
        })
    }
}

/// The most particle types for which the batch looks the pair model up per pair.
const TYPES: usize = 8;

/// The particles' arrays as the scan reads them (3D, components one after another).
#[derive(Clone, Copy)]
pub(crate) struct Arrays<'a> {
    pub(crate) positions: &'a [f64],
    pub(crate) velocities: &'a [f64],
    pub(crate) spins: &'a [f64],
    pub(crate) tags: &'a [u32],
    pub(crate) types: &'a [u32],
    /// Where the forces are (3D vectors), to fetch a pair's j into the cache before
    /// the batch adds up its terms; never read through.
    pub(crate) forces: *const f64,
}

/// One group's record in a batch: its first particle, its size, the end of its
/// pairs, and whether its scan is done.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct GroupRecord {
    pub(crate) first: usize,
    pub(crate) count: usize,
    pub(crate) end: usize,
    pub(crate) closed: bool,
}

/// The most groups one batch records.
const GROUPS: usize = 8;

/// Up to [`BATCH`] pairs, by component (so four pairs are one load), the groups they
/// came from, and their terms once computed.
#[repr(C, align(32))]
pub(crate) struct PairBatch {
    len: usize,
    groups: [GroupRecord; GROUPS],
    ngroups: usize,
    /// `r_ij` and `|r_ij|²`.
    r: [[f64; ROOM]; 4],
    /// `v_ij`.
    v: [[f64; ROOM]; 3],
    /// `ω_i + ω_j` (non-central models).
    w: [[f64; ROOM]; 3],
    /// i and j, their tags and their types.
    i: [u64; ROOM],
    j: [u64; ROOM],
    tag_i: [u64; ROOM],
    tag_j: [u64; ROOM],
    kind: [u64; ROOM],
    /// The pair's normals (one for central models, three for others).
    xi: [[f64; ROOM]; 3],
    /// The force `F_ij`, and the torque on each of i and j.
    f: [[f64; ROOM]; 3],
    t: [[f64; ROOM]; 3],
    /// The candidates of the group being scanned ([`PairBatch::list`]), with room
    /// for a last whole register.
    listed: [u32; LISTED + 8],
    nlisted: usize,
    /// The listed candidates below this place take the own cell's rule (those of the
    /// own cell that can come before a lane; the rule keeps every lane for others).
    nown: usize,
}

/// The most candidates of a group that [`PairBatch::list`] lists.
const LISTED: usize = 256;

/// For each mask of four lanes, the 32-bit permutation that packs the kept 64-bit
/// lanes to the front, in order, and fills the rest with whole copies of lane 0 (so
/// that a packed index is always one of the lanes').
const PACK: [[i32; 8]; 16] = {
    let mut table = [[0, 1, 0, 1, 0, 1, 0, 1]; 16];
    let mut mask = 0;
    while mask < 16 {
        let (mut lane, mut out) = (0i32, 0usize);
        while lane < 4 {
            if (mask >> lane) & 1 == 1 {
                table[mask][2 * out] = 2 * lane;
                table[mask][2 * out + 1] = 2 * lane + 1;
                out += 1;
            }
            lane += 1;
        }
        mask += 1;
    }
    table
};

/// The particles i of one scan, side by side in four lanes.
struct Group {
    /// Positions, velocities and spins (zeros for central models).
    x: Columns,
    v: Columns,
    w: Columns,
    /// Each lane's particle, its tag, and (several pair models) its row of the
    /// pair models, `type * ntypes`.
    index: __m256i,
    tag: __m256i,
    kind: __m256i,
    /// Several pair models: each lane's `r_c²` with a j of type t.
    type_cutoff2: [__m256d; TYPES],
    /// The lanes that hold particles of the group, the first being particle `first`.
    valid: u32,
    first: usize,
}

impl Group {
    /// Particles `first..first + count` (1 ≤ count ≤ 4), after checking that they
    /// and the candidates of `partners` lie within the arrays.
    ///
    /// # Safety
    /// The processor must have AVX2.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn load<D: Dim, const CENTRAL: bool, const SINGLE: bool>(
        a: &Arrays<'_>,
        m: &BatchModel,
        (first, count): (usize, usize),
        partners: &[Partner<D>],
    ) -> Group {
        let end = partners.iter().map(|p| p.range.1).max().unwrap_or(0).max(first + count);
        let n = a.tags.len();
        assert!((1..=4).contains(&count) && end <= n && a.types.len() == n);
        assert!(a.positions.len() == 3 * n && a.velocities.len() == 3 * n);
        assert!(CENTRAL || a.spins.len() == 3 * n);
        // The lanes: the four particles from `first` where the arrays hold them (lanes
        // past `count` are never kept, whatever they hold), else lanes past `count`
        // repeat the first.
        let whole = first + 4 <= a.tags.len();
        let lane = |l: usize| first + if l < count || whole { l } else { 0 };
        let (l0, l1, l2, l3) = (lane(0), lane(1), lane(2), lane(3));
        // SAFETY: every lane and every candidate is below `end`, or, when `whole`,
        // the four particles from `first` are in the arrays (their vectors are the
        // 12 numbers from 3 first, read as three registers).
        let columns = |v: &[f64]| unsafe {
            if whole {
                let p = v.as_ptr().add(3 * first);
                columns(_mm256_loadu_pd(p), _mm256_loadu_pd(p.add(4)), _mm256_loadu_pd(p.add(8)))
            } else {
                let at = |i: usize, k: usize| *v.get_unchecked(3 * i + k);
                let column = |k: usize| _mm256_setr_pd(at(l0, k), at(l1, k), at(l2, k), at(l3, k));
                (column(0), column(1), column(2))
            }
        };
        let ints = |v: &[u32], scale: u64| unsafe {
            let at = |i: usize| (*v.get_unchecked(i) as u64 * scale) as i64;
            _mm256_setr_epi64x(at(l0), at(l1), at(l2), at(l3))
        };
        let (x, v) = (columns(a.positions), columns(a.velocities));
        let w = if CENTRAL {
            let z = _mm256_setzero_pd();
            (z, z, z)
        } else {
            columns(a.spins)
        };
        let (index, tag) = if whole {
            // SAFETY: the four tags from `first` are in the array.
            let tags = unsafe { _mm_loadu_si128(a.tags.as_ptr().add(first).cast::<__m128i>()) };
            let index = _mm256_add_epi64(_mm256_set1_epi64x(first as i64), _mm256_setr_epi64x(0, 1, 2, 3));
            (index, _mm256_cvtepu32_epi64(tags))
        } else {
            (
                _mm256_setr_epi64x(l0 as i64, l1 as i64, l2 as i64, l3 as i64),
                ints(a.tags, 1),
            )
        };
        // Several pair models: each lane's model index and r_c² with a j of type t.
        let mut kind = _mm256_setzero_si256();
        let mut type_cutoff2 = [_mm256_setzero_pd(); TYPES];
        if !SINGLE {
            kind = ints(a.types, m.ntypes as u64);
            let row = |l: usize| a.types[l] as usize * m.ntypes;
            let (r0, r1, r2, r3) = (row(l0), row(l1), row(l2), row(l3));
            for (t, c) in type_cutoff2.iter_mut().enumerate().take(m.ntypes) {
                let at = |r: usize| m.cutoff2[r + t];
                *c = _mm256_setr_pd(at(r0), at(r1), at(r2), at(r3));
            }
        }
        Group {
            x,
            v,
            w,
            index,
            tag,
            kind,
            type_cutoff2,
            valid: (1u32 << count) - 1,
            first,
        }
    }

    /// The test of the lanes at `xs` against candidate j ([`test_lanes`]): the
    /// separations, their squares, and the lanes that keep j (only those before j
    /// when `same`).
    ///
    /// # Safety
    /// The processor must have AVX2; j lies within the arrays.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn test(
        &self,
        a: &Arrays<'_>,
        xs: Columns,
        limit: __m256d,
        same: bool,
        j: usize,
    ) -> (Columns, __m256d, u32) {
        let p = a.positions.as_ptr();
        // SAFETY: the caller's promises.
        unsafe {
            let xj = (bcast(p, j, 0), bcast(p, j, 1), bcast(p, j, 2));
            test_lanes(xs, xj, limit, self.valid, same, (self.first, j))
        }
    }

    /// The group's positions and velocities as seen from the partner cell `cp`
    /// (less its image shift).
    #[target_feature(enable = "avx2")]
    #[inline]
    fn shifted<D: Dim>(&self, cp: &Partner<D>) -> (Columns, Columns) {
        let (shift, vshift) = (D::vector_xyz(cp.shift), D::vector_xyz(cp.vshift));
        let less = |c: Columns, s: [f64; 3]| {
            (
                _mm256_sub_pd(c.0, _mm256_set1_pd(s[0])),
                _mm256_sub_pd(c.1, _mm256_set1_pd(s[1])),
                _mm256_sub_pd(c.2, _mm256_set1_pd(s[2])),
            )
        };
        (less(self.x, shift), less(self.v, vshift))
    }
}

/// Component k of particle j's vector (of 3D vectors stored one after another) in
/// every lane.
///
/// # Safety
/// The processor must have AVX2; j lies within the array.
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn bcast(v: *const f64, j: usize, k: usize) -> __m256d {
    // SAFETY: the caller's promise.
    unsafe { _mm256_broadcast_sd(&*v.add(3 * j + k)) }
}

/// The first pass of [`PairBatch::stretch`]: write to `found` the places `from..upto`
/// whose candidate `candidate(k)` may lie within `limit` (`r_c²`) of some lane of
/// `valid` at `xs`, and return how many. A superset of the candidates of which
/// [`Group::test`] keeps a lane, in fewer instructions: it leaves out that test's two
/// other rules (no lane on top of j, and in the own cell only the lanes before j), and
/// takes `|r|²` with fused multiply–adds, against a limit larger by a part in 2^48.
/// A fused `|r|²` of three positive squares lies within a few units in the last
/// place of the one the test takes, so whatever that test keeps, this one keeps. The
/// second pass records only what the test keeps, so the pairs are the same.
///
/// With the own cell's rule in the second pass only where it can remove a lane
/// ([`PairBatch::list`]), this is a few per cent of the force time cheaper than the
/// full test in the first pass.
///
/// # Safety
/// The processor must have AVX2 and FMA; every candidate lies within the positions.
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn filter(
    (positions, xs, limit, valid): (*const f64, Columns, __m256d, u32),
    (from, upto): (usize, usize),
    candidate: impl Fn(usize) -> usize,
    found: &mut [std::mem::MaybeUninit<u32>; FILTER],
) -> usize {
    debug_assert!(upto - from <= FILTER);
    let limit = _mm256_mul_pd(limit, _mm256_set1_pd(1.0 + 1.0 / (1u64 << 48) as f64));
    let mut n = 0;
    for k in from..upto {
        let j = candidate(k);
        // SAFETY: the caller's promise.
        let (x, y, z) = unsafe { (bcast(positions, j, 0), bcast(positions, j, 1), bcast(positions, j, 2)) };
        let (dx, dy, dz) = (_mm256_sub_pd(xs.0, x), _mm256_sub_pd(xs.1, y), _mm256_sub_pd(xs.2, z));
        let r2 = _mm256_fmadd_pd(dz, dz, _mm256_fmadd_pd(dy, dy, _mm256_mul_pd(dx, dx)));
        let keep = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_NGE_UQ>(r2, limit)) as u32 & valid;
        // SAFETY: n <= k - from < FILTER.
        unsafe { *found.get_unchecked_mut(n) = std::mem::MaybeUninit::new(k as u32) };
        n += (keep != 0) as usize;
    }
    n
}

impl PairBatch {
    /// An empty batch (on the heap: it is about 14 kB).
    pub(crate) fn new() -> Box<PairBatch> {
        Box::new(PairBatch {
            len: 0,
            groups: [GroupRecord::default(); GROUPS],
            ngroups: 0,
            r: [[0.0; ROOM]; 4],
            v: [[0.0; ROOM]; 3],
            w: [[0.0; ROOM]; 3],
            i: [0; ROOM],
            j: [0; ROOM],
            tag_i: [0; ROOM],
            tag_j: [1; ROOM],
            kind: [0; ROOM],
            xi: [[0.0; ROOM]; 3],
            f: [[0.0; ROOM]; 3],
            t: [[0.0; ROOM]; 3],
            listed: [0; LISTED + 8],
            nlisted: 0,
            nown: 0,
        })
    }

    /// How many pairs it holds.
    #[inline(always)]
    pub(crate) fn len(&self) -> usize {
        self.len
    }

    /// The groups of its pairs, in order (the last may still be open).
    #[inline(always)]
    pub(crate) fn groups(&self) -> &[GroupRecord] {
        &self.groups[..self.ngroups]
    }

    /// Whether another group can be recorded.
    #[inline(always)]
    pub(crate) fn has_room_for_group(&self) -> bool {
        self.ngroups < GROUPS
    }

    /// Start recording the pairs of particles `first..first + count`.
    #[inline(always)]
    pub(crate) fn open_group(&mut self, first: usize, count: usize) {
        assert!(self.ngroups < GROUPS);
        self.groups[self.ngroups] = GroupRecord {
            first,
            count,
            end: self.len,
            closed: false,
        };
        self.ngroups += 1;
    }

    /// The open group's scan is done.
    #[inline(always)]
    pub(crate) fn close_group(&mut self) {
        let g = &mut self.groups[self.ngroups - 1];
        g.end = self.len;
        g.closed = true;
    }

    /// Pair k's i, j, force and torque (after [`PairBatch::compute`]).
    #[inline(always)]
    pub(crate) fn terms<D: Dim>(&self, k: usize) -> (usize, usize, D::Vector, D::Spin) {
        let f = [self.f[0][k], self.f[1][k], self.f[2][k]];
        let t = [self.t[0][k], self.t[1][k], self.t[2][k]];
        (
            self.i[k] as usize,
            self.j[k] as usize,
            D::vector_from_xyz(f),
            D::spin_from_xyz(t),
        )
    }

    /// Empty the batch, keeping the open group (if any) as its first, with no pairs.
    #[inline(always)]
    pub(crate) fn clear(&mut self) {
        let open = self.groups[..self.ngroups].last().filter(|g| !g.closed).copied();
        self.len = 0;
        self.ngroups = 0;
        if let Some(g) = open {
            self.open_group(g.first, g.count);
        }
    }

    /// Record the pairs of particles `first..first + count` (1 ≤ count ≤ 4, side by
    /// side) with the candidates of their cell's `partners`, from partner `from.0`
    /// and candidate `from.1` on (the scan of `crate::neighbor::scan::lanes_avx2`: the same
    /// test, then the pair model's own cutoff), until the partners are done (`None`)
    /// or the batch is full (`Some` of where to go on). Each stretch of up to
    /// [`FILTER`] candidates of a run in two passes: the candidates with a kept lane
    /// first, then their pairs, in the same order. When `listed`, the candidates are
    /// those [`PairBatch::list`] listed, taken in stretches across the partners
    /// ([`PairBatch::scan_listed`]; where to go on is then `(0, k)`, the k-th listed).
    ///
    /// # Safety
    /// The processor must have AVX2 and FMA; the partners lie within the arrays; when
    /// `listed`, [`PairBatch::list`] listed the candidates of `first` with the same
    /// `partners`, and none of them is an image (`BlockPairs::unshifted`).
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    #[allow(clippy::too_many_arguments)]
    pub(crate) unsafe fn scan<D: Dim, const CENTRAL: bool, const SINGLE: bool>(
        &mut self,
        a: &Arrays<'_>,
        m: &BatchModel,
        (first, count): (usize, usize),
        partners: &[Partner<D>],
        (listed, from): (bool, (usize, usize)),
        cutoff2: f64,
    ) -> Option<(usize, usize)> {
        // SAFETY: the caller's promises.
        let g = unsafe { Group::load::<D, CENTRAL, SINGLE>(a, m, (first, count), partners) };
        let limit = _mm256_set1_pd(cutoff2);
        if listed {
            // SAFETY: the caller's promises.
            return unsafe { self.scan_listed::<CENTRAL, SINGLE>(a, &g, from.1, limit) }.map(|k| (0, k));
        }
        let (mut run, mut j) = from;
        while run < partners.len() {
            let cp = &partners[run];
            let columns = g.shifted::<D>(cp);
            // In the own cell, every candidate takes the own cell's rule.
            let (stop, own) = (cp.range.1, if cp.same { usize::MAX } else { 0 });
            while j < stop {
                let upto = stop.min(j + FILTER);
                // SAFETY: the candidates are below `end`, checked against the arrays
                // in `Group::load`; the caller's promise of AVX2.
                let stretch = (j, upto);
                if let Some(k) =
                    unsafe { self.stretch::<CENTRAL, SINGLE>(a, &g, columns, limit, own, stretch, |_, k| k) }
                {
                    return Some((run, k));
                }
                j = upto;
            }
            run += 1;
            if let Some(next) = partners.get(run) {
                j = if next.same { first + 1 } else { next.range.0 };
            }
        }
        None
    }

    /// List the candidates of particles `first..` with `partners`, in the order
    /// [`PairBatch::scan`] takes them, if they are at most [`LISTED`]; whether it
    /// did. Then [`PairBatch::scan_listed`] takes them in one stretch, not run by run.
    ///
    /// # Safety
    /// The processor must have AVX2.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(crate) unsafe fn list<D: Dim>(&mut self, first: usize, partners: &[Partner<D>]) -> bool {
        let iota = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        let (mut n, mut own) = (0, 0);
        for cp in partners {
            let from = if cp.same { first + 1 } else { cp.range.0 };
            let len = cp.range.1.saturating_sub(from);
            if cp.same {
                // Only j below first + LANES can be before a lane.
                own = n + len.min(LANES - 1);
            }
            if n + len > LISTED {
                return false;
            }
            assert!(cp.range.1 <= u32::MAX as usize);
            // Eight at a time, the last eight past the run into the slack.
            let mut k = 0;
            while k < len {
                let at = _mm256_add_epi32(iota, _mm256_set1_epi32((from + k) as i32));
                // SAFETY: n + k < LISTED, and the list has 8 of slack.
                unsafe { _mm256_storeu_si256(self.listed.as_mut_ptr().add(n + k).cast::<__m256i>(), at) };
                k += 8;
            }
            n += len;
        }
        self.nlisted = n;
        self.nown = own;
        true
    }

    /// [`PairBatch::scan`] of group `g` over the candidates of [`PairBatch::list`],
    /// from the `from`-th on: the same pairs in the same order, with the stretches of
    /// up to [`FILTER`] candidates running across the partners. Returns where to go
    /// on when the batch is full.
    ///
    /// # Safety
    /// As for [`PairBatch::scan`] with `listed`.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    unsafe fn scan_listed<const CENTRAL: bool, const SINGLE: bool>(
        &mut self,
        a: &Arrays<'_>,
        g: &Group,
        from: usize,
        limit: __m256d,
    ) -> Option<usize> {
        // No image shifts (each `+0.0`, whose subtraction leaves every number as it
        // is); the own cell's rule for the listed candidates of the own cell that can
        // come before a lane (`lanes_before` keeps every lane for the others).
        let columns = (g.x, g.v);
        let (mut k, n) = (from, self.nlisted);
        while k < n {
            let upto = n.min(k + FILTER);
            // SAFETY: k < nlisted <= LISTED.
            let listed = |b: &PairBatch, k: usize| unsafe { *b.listed.get_unchecked(k) } as usize;
            // SAFETY: the listed candidates are those of the partners, below `end`,
            // checked against the arrays in `Group::load`; the caller's promise of AVX2.
            if let Some(k) =
                unsafe { self.stretch::<CENTRAL, SINGLE>(a, g, columns, limit, self.nown, (k, upto), listed) }
            {
                return Some(k);
            }
            k = upto;
        }
        None
    }

    /// One stretch of at most [`FILTER`] candidates, the `from..upto`-th of a sequence
    /// whose k-th is `candidate(self, k)`, in two passes: first the candidates that
    /// have a kept lane, with no branch on the test (it is as good as random, and a
    /// missed branch cost more than testing each candidate twice); then their pairs,
    /// in the same order. Returns the place in the sequence of the first candidate
    /// whose pairs are not recorded, when the batch is full.
    ///
    /// # Safety
    /// The processor must have AVX2 and FMA; every candidate lies within the arrays.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    #[allow(clippy::too_many_arguments)]
    unsafe fn stretch<const CENTRAL: bool, const SINGLE: bool>(
        &mut self,
        a: &Arrays<'_>,
        g: &Group,
        columns: (Columns, Columns),
        limit: __m256d,
        own: usize,
        (from, upto): (usize, usize),
        candidate: impl Fn(&PairBatch, usize) -> usize,
    ) -> Option<usize> {
        debug_assert!(upto - from <= FILTER);
        // Not zeroed: each entry is written before it is read, and zeroing the list
        // at every call was measurable. Places below 2^32, as the tags.
        let mut found = [std::mem::MaybeUninit::<u32>::uninit(); FILTER];
        let nfound = {
            let this = &*self;
            let pass = (a.positions.as_ptr(), columns.0, limit, g.valid);
            // SAFETY: the caller's promises.
            unsafe { filter(pass, (from, upto), |k| candidate(this, k), &mut found) }
        };
        for k in &found[..nfound] {
            // SAFETY: the first nfound were written.
            let k = unsafe { k.assume_init() } as usize;
            if self.len + 4 > BATCH {
                return Some(k);
            }
            // SAFETY: the caller's promises; len + 4 <= BATCH.
            unsafe { self.record::<CENTRAL, SINGLE>(a, g, columns, limit, k < own, candidate(self, k)) };
        }
        None
    }

    /// Record the pairs of group `g` (at `xs` with velocities `vs`, as seen from
    /// the candidate's partner cell) with candidate j: the lanes [`Group::test`]
    /// keeps, less (several pair models) those beyond their own pair model's cutoff.
    ///
    /// # Safety
    /// The processor must have AVX2; j lies within the arrays; `len + 4 <= BATCH`.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn record<const CENTRAL: bool, const SINGLE: bool>(
        &mut self,
        a: &Arrays<'_>,
        g: &Group,
        (xs, (vx, vy, vz)): (Columns, Columns),
        limit: __m256d,
        same: bool,
        j: usize,
    ) {
        let (vel, spin) = (a.velocities.as_ptr(), a.spins.as_ptr());
        // SAFETY: the caller's promises.
        let at = |v: *const f64, k: usize| unsafe { bcast(v, j, k) };
        // SAFETY: the caller's promises.
        let ((dx, dy, dz), r2, mut keep) = unsafe { g.test(a, xs, limit, same, j) };
        if !SINGLE {
            // SAFETY: j within the arrays.
            let t = unsafe { *a.types.get_unchecked(j) } as usize;
            let beyond = _mm256_cmp_pd::<_CMP_GE_OQ>(r2, g.type_cutoff2[t]);
            keep &= !(_mm256_movemask_pd(beyond) as u32);
        }
        _mm_prefetch::<_MM_HINT_T0>(a.forces.wrapping_add(3 * j).cast::<i8>());
        // SAFETY: len + 4 <= BATCH (+ 4 of slack), and keep < 16.
        unsafe {
            let pack = _mm256_loadu_si256(PACK.get_unchecked(keep as usize).as_ptr().cast::<__m256i>());
            let n = self.len;
            let put = |dst: *mut f64, v: __m256d| {
                let packed = _mm256_castps_pd(_mm256_permutevar8x32_ps(_mm256_castpd_ps(v), pack));
                _mm256_storeu_pd(dst.add(n), packed)
            };
            let put_int = |dst: *mut u64, v: __m256i| {
                _mm256_storeu_si256(dst.add(n).cast::<__m256i>(), _mm256_permutevar8x32_epi32(v, pack))
            };
            let splat =
                |dst: *mut u64, x: u64| _mm256_storeu_si256(dst.add(n).cast::<__m256i>(), _mm256_set1_epi64x(x as i64));
            put(self.r[0].as_mut_ptr(), dx);
            put(self.r[1].as_mut_ptr(), dy);
            put(self.r[2].as_mut_ptr(), dz);
            put(self.r[3].as_mut_ptr(), r2);
            put(self.v[0].as_mut_ptr(), _mm256_sub_pd(vx, at(vel, 0)));
            put(self.v[1].as_mut_ptr(), _mm256_sub_pd(vy, at(vel, 1)));
            put(self.v[2].as_mut_ptr(), _mm256_sub_pd(vz, at(vel, 2)));
            if !CENTRAL {
                put(self.w[0].as_mut_ptr(), _mm256_add_pd(g.w.0, at(spin, 0)));
                put(self.w[1].as_mut_ptr(), _mm256_add_pd(g.w.1, at(spin, 1)));
                put(self.w[2].as_mut_ptr(), _mm256_add_pd(g.w.2, at(spin, 2)));
            }
            put_int(self.i.as_mut_ptr(), g.index);
            put_int(self.tag_i.as_mut_ptr(), g.tag);
            splat(self.j.as_mut_ptr(), j as u64);
            splat(self.tag_j.as_mut_ptr(), *a.tags.get_unchecked(j) as u64);
            if !SINGLE {
                let t = *a.types.get_unchecked(j) as i64;
                put_int(self.kind.as_mut_ptr(), _mm256_add_epi64(g.kind, _mm256_set1_epi64x(t)));
            }
            // Several pair models: a candidate may keep no lane after all.
            self.len = n + keep.count_ones() as usize;
        }
    }

    /// The terms of every pair held (the torques only for non-central models), for
    /// a model central or not (`CENTRAL`, as `m.central`) with one pair model or
    /// several (`SINGLE`, as `m.single`).
    ///
    /// # Safety
    /// The processor must have AVX2.
    #[target_feature(enable = "avx2")]
    pub(crate) unsafe fn compute<const CENTRAL: bool, const SINGLE: bool>(&mut self, m: &BatchModel) {
        debug_assert!(CENTRAL == m.central && SINGLE == m.single);
        let zero = _mm256_setzero_pd();
        let noise = m.noise;
        // The normals first, in a loop of their own: the four-pair draws are long
        // chains of dependent operations, which the processor overlaps only when
        // nothing else stands between them.
        if noise.scale != 0.0 {
            let mut g = 0;
            while g < self.len {
                let valid = (1u32 << (self.len - g).min(4)) - 1;
                // SAFETY: g < len <= BATCH, and the arrays have 4 of slack.
                let at_int = |a: &[u64; ROOM]| unsafe { _mm256_loadu_si256(a.as_ptr().add(g).cast::<__m256i>()) };
                let (ti, tj) = (at_int(&self.tag_i), at_int(&self.tag_j));
                let (lo, hi) = (_mm256_min_epu32(ti, tj), _mm256_max_epu32(ti, tj));
                let when = (noise.step, noise.stage);
                unsafe {
                    if CENTRAL {
                        let xe = pair_normal4(&noise.rng, &m.keys, when, lo, hi, valid);
                        _mm256_storeu_pd(self.xi[0].as_mut_ptr().add(g), xe);
                    } else {
                        let xi = pair_normals4(&noise.rng, &m.keys, when, lo, hi, valid);
                        for k in 0..3 {
                            _mm256_storeu_pd(self.xi[k].as_mut_ptr().add(g), xi[k]);
                        }
                    }
                }
                g += 4;
            }
        }
        let mut g = 0;
        let shape = PairShape {
            central: CENTRAL,
            frictionless: false,
        };
        while g < self.len {
            // SAFETY: g < len <= BATCH, and the arrays have 4 of slack; the lanes past
            // `len` hold earlier pairs or zeros, and their results are not read.
            let at = |a: &[f64; ROOM]| F64x4(unsafe { _mm256_loadu_pd(a.as_ptr().add(g)) });
            let at3 = |a: &[[f64; ROOM]; 3]| LaneVect([at(&a[0]), at(&a[1]), at(&a[2])]);
            let at_int = |a: &[u64; ROOM]| unsafe { _mm256_loadu_si256(a.as_ptr().add(g).cast::<__m256i>()) };
            let kind = at_int(&self.kind);
            let lanes = _mm256_castsi256_pd(_mm256_cmpgt_epi64(
                _mm256_set1_epi64x((self.len - g) as i64),
                _mm256_setr_epi64x(0, 1, 2, 3),
            ));
            let param = |table: &[f64]| {
                F64x4(if SINGLE {
                    _mm256_set1_pd(table[0])
                } else {
                    // SAFETY: the kinds of the valid lanes index the table
                    // (`Group::load`); the other lanes are not read.
                    unsafe { _mm256_mask_i64gather_pd::<8>(zero, table.as_ptr(), kind, lanes) }
                })
            };
            let form = PowerLanes {
                cutoff: param(&m.cutoff),
                a: param(&m.a),
                gamma_par: param(&m.gamma_par),
                gamma_perp: if CENTRAL { F64x4(zero) } else { param(&m.gamma_perp) },
                s_par: m.s_par,
                s_perp: m.s_perp,
                central: CENTRAL,
            };
            let rij = LaneVect([at(&self.r[0]), at(&self.r[1]), at(&self.r[2])]);
            let state = PairState {
                rij,
                r2: at(&self.r[3]),
                vij: at3(&self.v),
                // Central models read no spins.
                wsum: if CENTRAL { LaneVect::zero() } else { at3(&self.w) },
            };
            let normals = Normals::<CENTRAL> {
                batch: self,
                g,
                scale: noise.scale,
            };
            let terms = pair_terms::<D3, F64x4>(shape, state, form, normals);
            let f = terms.total();
            // SAFETY: g < BATCH, 4 of slack.
            unsafe {
                for k in 0..3 {
                    _mm256_storeu_pd(self.f[k].as_mut_ptr().add(g), f[k].0);
                }
            }
            if !CENTRAL {
                let t = lane_pair_torque::<D3, F64x4>(rij, f);
                unsafe {
                    for k in 0..3 {
                        _mm256_storeu_pd(self.t[k].as_mut_ptr().add(g), t[k].0);
                    }
                }
            }
            g += 4;
        }
    }
}

/// The projected noise of the pairs `g..g + 4` of `batch`, from the normals that
/// [`PairBatch::compute`] drew for them (none at `scale` zero).
struct Normals<'a, const CENTRAL: bool> {
    batch: &'a PairBatch,
    g: usize,
    scale: f64,
}

impl<const CENTRAL: bool> NoiseLanes<D3, F64x4> for Normals<'_, CENTRAL> {
    #[inline(always)]
    fn force(&self, _: F64x4, e: LaneVect<F64x4, 3>, frictions: (F64x4, F64x4)) -> LaneVect<F64x4, 3> {
        if self.scale == 0.0 {
            return LaneVect::zero();
        }
        let (b, g) = (self.batch, self.g);
        // SAFETY: an `F64x4` exists, so the processor has AVX2; g < BATCH, and the
        // arrays have 4 of slack.
        let at = |a: &[f64; ROOM]| F64x4(unsafe { _mm256_loadu_pd(a.as_ptr().add(g)) });
        let at_int = |a: &[u64; ROOM]| unsafe { _mm256_loadu_si256(a.as_ptr().add(g).cast::<__m256i>()) };
        let normals = if CENTRAL {
            (at(&b.xi[0]), LaneVect::zero())
        } else {
            let full = LaneVect([at(&b.xi[0]), at(&b.xi[1]), at(&b.xi[2])]);
            (along::<D3, F64x4>(full, e), full)
        };
        // tag_i < tag_j (tags below 2^32, so the signed 64-bit compare is exact).
        let oriented = unsafe { _mm256_castsi256_pd(_mm256_cmpgt_epi64(at_int(&b.tag_j), at_int(&b.tag_i))) };
        projected_noise::<D3, F64x4>(e, frictions, normals, (F64x4::splat(self.scale), oriented), CENTRAL)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::neighbor::scan::{uniforms, within};

    /// The first pass keeps every candidate of which the full test keeps a lane: at
    /// separations a few units in the last place inside the cutoff (where the fused
    /// `|r|²` can round above the full test's), exactly at it, on top of a lane, and
    /// NaN; and it leaves out candidates well beyond it. Fails if the first pass's
    /// limit is not widened (some candidates just inside are then missed).
    #[test]
    fn the_first_pass_keeps_every_candidate_the_full_test_keeps() {
        if !(is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")) {
            return;
        }
        let mut next = uniforms(0x9e37_79b9_7f4a_7c15);
        let cutoff2: f64 = 1.3 * 1.3;
        let lanes = [[0.31, 2.7, -1.4], [0.9, 2.2, -0.8], [-0.5, 3.1, -1.1], [0.2, 1.9, -2.0]];
        let column = |c: usize| unsafe { _mm256_setr_pd(lanes[0][c], lanes[1][c], lanes[2][c], lanes[3][c]) };
        let xs = (column(0), column(1), column(2));
        let r2_of = |l: usize, x: [f64; 3]| {
            let d = [lanes[l][0] - x[0], lanes[l][1] - x[1], lanes[l][2] - x[2]];
            (d[0] * d[0] + d[1] * d[1]) + d[2] * d[2]
        };
        let (mut positions, mut inside) = (vec![], 0);
        for k in 0..40_000 {
            let l = k % 4;
            let u = [next() - 0.5, next() - 0.5, next() - 0.5];
            let norm = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
            let at = |scale: f64| std::array::from_fn(|c| lanes[l][c] - u[c] / norm * scale);
            let x: [f64; 3] = match k % 10 {
                // Beyond every lane (the lanes lie within 1.7 of each other).
                0 => at(cutoff2.sqrt() + 2.0),
                1 => at(0.0),
                _ => {
                    // The last separation (by units in the last place of the distance)
                    // that the full test keeps, or one at the cutoff itself.
                    let mut s = cutoff2.sqrt() * (1.0 + 4.0 * f64::EPSILON);
                    while r2_of(l, at(s)) >= cutoff2 {
                        s = f64::from_bits(s.to_bits() - 1);
                    }
                    if k % 10 == 2 {
                        s = f64::from_bits(s.to_bits() + 1);
                    }
                    at(s)
                }
            };
            inside += usize::from(within(r2_of(l, x), cutoff2));
            positions.extend(x);
        }
        positions.extend([f64::NAN, 0.0, 0.0]);
        let n = positions.len() / 3;
        assert!(inside > n / 2, "most candidates are kept");
        for valid in [0b1111, 0b0111, 0b0001] {
            let kept = |j: usize| {
                let x = [positions[3 * j], positions[3 * j + 1], positions[3 * j + 2]];
                (0..4).any(|l| valid >> l & 1 == 1 && within(r2_of(l, x), cutoff2))
            };
            let (mut found, mut beyond) = (vec![], 0);
            let mut out = [std::mem::MaybeUninit::<u32>::uninit(); FILTER];
            for from in (0..n).step_by(FILTER) {
                let upto = n.min(from + FILTER);
                let pass = (positions.as_ptr(), xs, unsafe { _mm256_set1_pd(cutoff2) }, valid);
                let m = unsafe { filter(pass, (from, upto), |k| k, &mut out) };
                found.extend(out[..m].iter().map(|k| unsafe { k.assume_init() } as usize));
            }
            for j in 0..n {
                if kept(j) {
                    assert!(
                        found.binary_search(&j).is_ok(),
                        "candidate {j} missed (lanes {valid:04b})"
                    );
                } else if j % 10 == 0 && found.binary_search(&j).is_ok() {
                    beyond += 1;
                }
            }
            assert_eq!(beyond, 0, "candidates well beyond the cutoff found");
            assert!(found.binary_search(&(n - 1)).is_ok(), "the NaN kept");
        }
    }

    /// Packing keeps the lanes of a mask in order and fills the rest with lane 0.
    #[test]
    fn packing_keeps_the_masked_lanes_in_order() {
        for (mask, perm) in PACK.iter().enumerate() {
            let kept: Vec<i32> = (0..4).filter(|l| mask >> l & 1 == 1).collect();
            for (out, pair) in perm.chunks(2).enumerate() {
                let lane = kept.get(out).copied().unwrap_or(0);
                assert_eq!(pair, [2 * lane, 2 * lane + 1], "mask {mask:04b}, output {out}");
            }
        }
    }
}
