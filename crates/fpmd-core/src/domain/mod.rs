//! Splitting the system between processes: spatial domain decomposition.
//!
//! The processes ("ranks") form a grid `P_x × P_y × P_z`; each owns a box of whole
//! cells of the global cell grid ([`crate::neighbor`]), cut at even cell indices so that
//! every rank has its share of each block colour. A particle belongs to the rank that
//! owns its cell. A rank holds its own particles and, as *ghosts*, copies of the
//! particles in the other ranks' cells that its blocks reach (one cell layer beyond
//! its upper faces), all in global coordinates: the periodic shifts of the global
//! block structure apply unchanged.
//!
//! **Exactness.** Every rank visits the blocks whose corner it owns, colour by
//! colour, as one process would. Blocks of one colour share no cell, so in a colour
//! each particle is written by one block only, on one rank. Before a colour, the
//! owners send the current values (forces and torques, or velocities and spins in the
//! pair sweep, and stresses) of the cells the colour's foreign blocks will touch;
//! after it, the ranks send back what they wrote, and the owners take it as it is.
//! Each particle therefore receives exactly the floating-point operations, in exactly
//! the order, of a single process: with the storage order canonical (by cell, then
//! tag) and the virial summed exactly ([`crate::exact`]), a run gives bit-identical
//! results on any number of ranks and threads. The cost is two small messages per
//! colour and per neighbour (16 per evaluation in 3D) instead of two.
//!
//! **Transport.** Everything goes through one collective, [`Transport::all_to_all`].
//! The `mpi` feature of the `fpmd` command implements it over MPI; [`LocalTransport`]
//! runs ranks as threads of one process, which is how the tests check the exactness
//! without MPI.

mod gather;

use crate::boundary::SimBox;
use crate::exact::{ExactSum, ExactVirial};
use crate::math::{Dim, VectorOps};
use crate::neighbor::{CellList, CellRange, Grid, GridSpan, Pass, SharedMut};
use crate::state::Particles;
use crate::state::SortBuffers;
use crate::virial::Tensor;
use std::sync::{Arc, Barrier, Mutex};

/// Message passing between the ranks of one run.
pub trait Transport: Send + Sync {
    /// This rank, in `0..size()`.
    fn rank(&self) -> usize;
    /// The number of ranks.
    fn size(&self) -> usize;
    /// Every rank calls this together: `send[r]` goes to rank r (the entry for this
    /// rank is ignored); returns what each rank sent to this one, by rank.
    fn all_to_all(&mut self, send: Vec<Vec<f64>>) -> Vec<Vec<f64>>;

    /// Point to point, with known lengths: send each `(rank, data)` of `send` and
    /// receive from each `(rank, len)` of `recv` exactly `len` values; returns what
    /// came, in the order of `recv`. Every rank calls this together, with lists that
    /// match (what r sends s, s expects from r, with that length). The default goes
    /// through [`Transport::all_to_all`]; MPI sends to the neighbours only.
    fn exchange_with(&mut self, send: Vec<(usize, Vec<f64>)>, recv: &[(usize, usize)]) -> Vec<Vec<f64>> {
        let mut out = vec![vec![]; self.size()];
        for (r, m) in send {
            out[r] = m;
        }
        let mut got = self.all_to_all(out);
        recv.iter()
            .map(|&(r, len)| {
                let m = std::mem::take(&mut got[r]);
                assert_eq!(
                    m.len(),
                    len,
                    "a message of {} values from rank {r}, {len} expected",
                    m.len()
                );
                m
            })
            .collect()
    }
}

/// Ranks as threads of one process, sharing a mailbox: for tests, and for checking a
/// decomposition on one machine without MPI.
pub struct LocalTransport {
    rank: usize,
    size: usize,
    /// `mail[to][from]`.
    mail: Arc<Mutex<Vec<Vec<Vec<f64>>>>>,
    barrier: Arc<Barrier>,
}

impl LocalTransport {
    /// The transports of `size` ranks, one for each thread.
    pub fn group(size: usize) -> Vec<LocalTransport> {
        let mail = Arc::new(Mutex::new(vec![vec![vec![]; size]; size]));
        let barrier = Arc::new(Barrier::new(size));
        (0..size)
            .map(|rank| LocalTransport {
                rank,
                size,
                mail: mail.clone(),
                barrier: barrier.clone(),
            })
            .collect()
    }
}

impl Transport for LocalTransport {
    fn rank(&self) -> usize {
        self.rank
    }

    fn size(&self) -> usize {
        self.size
    }

    fn all_to_all(&mut self, send: Vec<Vec<f64>>) -> Vec<Vec<f64>> {
        assert_eq!(send.len(), self.size, "a message per rank");
        {
            let mut mail = self.mail.lock().unwrap();
            for (to, m) in send.into_iter().enumerate() {
                if to != self.rank {
                    mail[to][self.rank] = m;
                }
            }
        }
        self.barrier.wait();
        let out = std::mem::replace(&mut self.mail.lock().unwrap()[self.rank], vec![vec![]; self.size]);
        // Nobody writes to this rank's mailbox again before every rank has read its own.
        self.barrier.wait();
        out
    }
}

/// The grid of ranks along each axis that fits `size` ranks on a cell grid of
/// `cells` cells: the factorisation with the least ghost surface (`Σ_k P_k / n_k`),
/// each axis having at least one block (two cells) per rank. `None` if no
/// factorisation fits.
pub fn choose_rank_grid(size: usize, cells: [usize; 3], dimension: usize) -> Option<[usize; 3]> {
    let blocks = |k: usize| cells[k].div_ceil(2);
    let mut best: Option<([usize; 3], f64)> = None;
    for px in 1..=size {
        if !size.is_multiple_of(px) {
            continue;
        }
        for py in 1..=size / px {
            if !(size / px).is_multiple_of(py) {
                continue;
            }
            let pz = size / px / py;
            let p = [px, py, pz];
            if (dimension..3).any(|k| p[k] != 1) || (0..3).any(|k| p[k] > blocks(k)) {
                continue;
            }
            let cost: f64 = (0..dimension).map(|k| p[k] as f64 / cells[k] as f64).sum();
            if best.is_none_or(|(_, c)| cost < c - 1e-12) {
                best = Some((p, cost));
            }
        }
    }
    best.map(|(p, _)| p)
}

/// What a rank has sent so far, and the time it spent in the collective.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CommStats {
    /// Calls of [`Transport::all_to_all`].
    pub exchanges: u64,
    /// Messages sent (non-empty ones, to other ranks).
    pub messages: u64,
    /// Bytes sent to other ranks.
    pub bytes: u64,
    /// Wall time inside the collective (waiting for the other ranks included).
    pub seconds: f64,
}

impl CommStats {
    /// What was sent after `earlier`.
    pub fn since(&self, earlier: &CommStats) -> CommStats {
        CommStats {
            exchanges: self.exchanges - earlier.exchanges,
            messages: self.messages - earlier.messages,
            bytes: self.bytes - earlier.bytes,
            seconds: self.seconds - earlier.seconds,
        }
    }
}

/// The cells of the grid a periodic box of these lengths is cut into for `n`
/// particles (open axes count their initial extent, the box length): what bounds the
/// rank grid ([`choose_rank_grid`]: at most `cells / 2` ranks along an axis).
pub fn cell_counts<D: Dim>(sim_box: &SimBox<D>, n: usize, cutoff: f64) -> [usize; 3] {
    let mut span = GridSpan {
        count: n,
        lo: [0.0; 3],
        hi: [0.0; 3],
    };
    for k in 0..D::D {
        span.hi[k] = sim_box.lengths[k];
    }
    Grid::new(&span, sim_box, cutoff).counts
}

/// One exchange list: the cells of one colour shared with one other rank.
type Lists = Vec<Vec<Vec<usize>>>;

/// What a rank exchanges on a given cell grid.
struct Plan {
    counts: [usize; 3],
    wraps: [bool; 3],
    /// The first cell of each rank along each axis (P_k + 1 entries).
    bounds: [Vec<usize>; 3],
    /// The rank coordinate of each cell index along each axis.
    axis_owner: [Vec<usize>; 3],
    domain: CellRange,
    /// `touched[colour][r]`: my cells that rank r's blocks of that colour touch.
    touched: Lists,
    /// `ghost[colour][r]`: rank r's cells that my blocks of that colour touch.
    ghost: Lists,
    /// Whether any rank exchanges anything in each colour.
    active: Vec<bool>,
    /// For each of my cells (dense over the domain), the ranks that need its
    /// particles as ghosts: `ghost_to[starts[c]..starts[c + 1]]`.
    ghost_starts: Vec<usize>,
    ghost_to: Vec<usize>,
}

/// One rank's part in a decomposed run: the rank grid, the exchange plan of the
/// current cell grid, and which stored particles it owns.
pub struct Decomposition {
    transport: Box<dyn Transport>,
    /// The rank grid, once chosen.
    dims: Option<[usize; 3]>,
    plan: Option<Plan>,
    /// The grid span of the whole system at the last redistribution.
    span: Option<GridSpan>,
    /// Per stored particle (storage order of the current cell list): owned, or a
    /// ghost.
    owned: Vec<bool>,
    stats: CommStats,
}

/// The `n` components at `r[*at..]` as a vector (or spin); advances `at`.
fn take<V: VectorOps>(r: &[f64], at: &mut usize, n: usize) -> V {
    let mut v = V::zero();
    for k in 0..n {
        v[k] = r[*at + k];
    }
    *at += n;
    v
}

/// The 9 components at `r[*at..]` as a tensor, row by row; advances `at`.
fn take_tensor(r: &[f64], at: &mut usize) -> Tensor {
    let mut t = [[0.0; 3]; 3];
    for a in 0..3 {
        for b in 0..3 {
            t[a][b] = r[*at + 3 * a + b];
        }
    }
    *at += 9;
    t
}

/// A per-particle array that the colour exchange sends and receives.
pub(crate) enum Field<D: Dim> {
    /// Vectors (forces, velocities).
    Vector(SharedMut<D::Vector>),
    /// Spins (torques, angular velocities).
    Spin(SharedMut<D::Spin>),
    /// Tensors (per-particle stress).
    Tensor(SharedMut<Tensor>),
}

impl<D: Dim> Field<D> {
    /// # Safety
    /// No other reference to element `i` may be live.
    unsafe fn pack(&self, i: usize, out: &mut Vec<f64>) {
        match self {
            Field::Vector(v) => out.extend((0..D::D).map(|k| v.at(i)[k])),
            Field::Spin(w) => out.extend((0..D::SPIN_DOF).map(|k| w.at(i)[k])),
            Field::Tensor(t) => out.extend(t.at(i).iter().flatten()),
        }
    }

    /// # Safety
    /// As for [`Field::pack`].
    unsafe fn unpack(&self, i: usize, data: &[f64], at: &mut usize) {
        match self {
            Field::Vector(v) => *v.at(i) = take(data, at, D::D),
            Field::Spin(w) => *w.at(i) = take(data, at, D::SPIN_DOF),
            Field::Tensor(t) => *t.at(i) = take_tensor(data, at),
        }
    }
}

impl<D: Dim> Field<D> {
    fn width(&self) -> usize {
        match self {
            Field::Vector(_) => D::D,
            Field::Spin(_) => D::SPIN_DOF,
            Field::Tensor(_) => 9,
        }
    }
}

/// Owned per-particle arrays of rank 0's copy of the sheared boundary rows.
pub(crate) enum FieldData<D: Dim> {
    Vector(Vec<D::Vector>),
    Spin(Vec<D::Spin>),
    Tensor(Vec<Tensor>),
}

impl<D: Dim> FieldData<D> {
    fn like(f: &Field<D>) -> Self {
        match f {
            Field::Vector(_) => FieldData::Vector(vec![]),
            Field::Spin(_) => FieldData::Spin(vec![]),
            Field::Tensor(_) => FieldData::Tensor(vec![]),
        }
    }

    fn push(&mut self, r: &[f64]) {
        match self {
            FieldData::Vector(v) => v.push(take(r, &mut 0, D::D)),
            FieldData::Spin(v) => v.push(take(r, &mut 0, D::SPIN_DOF)),
            FieldData::Tensor(v) => v.push(take_tensor(r, &mut 0)),
        }
    }

    fn write(&self, i: usize, out: &mut [f64]) {
        match self {
            FieldData::Vector(v) => (0..D::D).for_each(|k| out[k] = v[i][k]),
            FieldData::Spin(v) => (0..D::SPIN_DOF).for_each(|k| out[k] = v[i][k]),
            FieldData::Tensor(v) => out[..9].copy_from_slice(&v[i].concat()),
        }
    }

    fn permute(&mut self, order: &[u32]) {
        match self {
            FieldData::Vector(v) => crate::state::permute(v, order),
            FieldData::Spin(v) => crate::state::permute(v, order),
            FieldData::Tensor(v) => crate::state::permute(v, order),
        }
    }

    /// The vectors (for a field made like a [`Field::Vector`]).
    pub(crate) fn vectors(&mut self) -> &mut Vec<D::Vector> {
        match self {
            FieldData::Vector(v) => v,
            _ => panic!("not a vector field"),
        }
    }

    /// The spins (for a field made like a [`Field::Spin`]).
    pub(crate) fn spins(&mut self) -> &mut Vec<D::Spin> {
        match self {
            FieldData::Spin(v) => v,
            _ => panic!("not a spin field"),
        }
    }

    /// The tensors (for a field made like a [`Field::Tensor`]).
    pub(crate) fn tensors(&mut self) -> &mut Vec<Tensor> {
        match self {
            FieldData::Tensor(v) => v,
            _ => panic!("not a tensor field"),
        }
    }
}

/// Rank 0's copy of the particles on either side of the sheared boundary of a split
/// system, stored as one process would store them: the particles (positions, types,
/// tags), the cell list, and the fields read (`read`) and written (`written`) by the
/// Lees–Edwards pass, in the order they were given.
pub(crate) struct ShearRows<D: Dim> {
    pub particles: Particles<D>,
    pub cells: CellList,
    pub read: Vec<FieldData<D>>,
    pub written: Vec<FieldData<D>>,
}

/// The state a particle carries from rank to rank.
pub(crate) struct Carried<'a, D: Dim> {
    pub particles: &'a mut Particles<D>,
    pub forces: &'a mut Vec<D::Vector>,
    pub torques: &'a mut Vec<D::Spin>,
    /// The per-particle stresses, carried when `with_stress` (the same on every rank).
    pub stress: &'a mut Vec<Tensor>,
    pub with_stress: bool,
}

impl<D: Dim> Carried<'_, D> {
    pub(crate) fn len(&self) -> usize {
        self.particles.len()
    }

    fn pack(&self, i: usize, out: &mut Vec<f64>) {
        let p = &*self.particles;
        out.push(p.tags[i] as f64);
        out.push(p.types[i] as f64);
        out.extend(p.images[i].iter().map(|&m| m as f64));
        out.extend((0..D::D).map(|k| p.positions[i][k]));
        out.extend((0..D::D).map(|k| p.velocities[i][k]));
        out.extend((0..D::SPIN_DOF).map(|k| p.spins[i][k]));
        out.extend((0..D::D).map(|k| self.forces[i][k]));
        out.extend((0..D::SPIN_DOF).map(|k| self.torques[i][k]));
        if self.with_stress {
            out.extend(self.stress[i].iter().flatten());
        }
    }

    pub(crate) fn record_len(&self) -> usize {
        5 + 3 * D::D + 2 * D::SPIN_DOF + if self.with_stress { 9 } else { 0 }
    }

    /// Append the particles of `data` (records of [`Carried::pack`]); ghosts get a
    /// zero stress (the colour exchange fills it before it is read).
    pub(crate) fn unpack_all(&mut self, data: &[f64], ghost: bool) {
        let len = self.record_len();
        assert_eq!(data.len() % len, 0, "particle records out of step between ranks");
        for r in data.chunks_exact(len) {
            let p = &mut *self.particles;
            p.tags.push(r[0] as u32);
            p.types.push(r[1] as u32);
            p.images.push([r[2] as i32, r[3] as i32, r[4] as i32]);
            let mut at = 5;
            p.positions.push(take(r, &mut at, D::D));
            p.velocities.push(take(r, &mut at, D::D));
            p.spins.push(take(r, &mut at, D::SPIN_DOF));
            self.forces.push(take(r, &mut at, D::D));
            self.torques.push(take(r, &mut at, D::SPIN_DOF));
            if self.with_stress {
                let t = take_tensor(r, &mut at);
                self.stress.push(if ghost { [[0.0; 3]; 3] } else { t });
            }
        }
    }

    /// The records of the particles `which`, in that order (`out` grown once, to the
    /// size they take).
    pub(crate) fn pack_each(&self, which: &[usize], out: &mut Vec<f64>) {
        out.reserve_exact(which.len() * self.record_len());
        for &i in which {
            self.pack(i, out);
        }
    }

    /// Room for `n` more particles in every array, exactly (before unpacking records
    /// whose number is known).
    pub(crate) fn reserve_exact(&mut self, n: usize) {
        let p = &mut *self.particles;
        p.tags.reserve_exact(n);
        p.types.reserve_exact(n);
        p.images.reserve_exact(n);
        p.positions.reserve_exact(n);
        p.velocities.reserve_exact(n);
        p.spins.reserve_exact(n);
        self.forces.reserve_exact(n);
        self.torques.reserve_exact(n);
        if self.with_stress {
            self.stress.reserve_exact(n);
        }
    }

    /// Keep the particles where `keep` is true, in order.
    pub(crate) fn retain(&mut self, keep: &[bool]) {
        fn filter<T: Copy>(v: &mut Vec<T>, keep: &[bool]) {
            let mut k = 0;
            v.retain(|_| {
                k += 1;
                keep[k - 1]
            });
        }
        let p = &mut *self.particles;
        filter(&mut p.positions, keep);
        filter(&mut p.velocities, keep);
        filter(&mut p.spins, keep);
        filter(&mut p.types, keep);
        filter(&mut p.tags, keep);
        filter(&mut p.images, keep);
        filter(self.forces, keep);
        filter(self.torques, keep);
        if self.with_stress {
            filter(self.stress, keep);
        }
    }
}

impl Decomposition {
    /// A rank's part in a decomposed run, over `transport`; the rank grid `dims`, or
    /// `None` to choose it from the first cell grid.
    pub fn new(transport: Box<dyn Transport>, dims: Option<[usize; 3]>) -> Self {
        Decomposition {
            transport,
            dims,
            plan: None,
            span: None,
            owned: vec![],
            stats: CommStats::default(),
        }
    }

    /// What this rank has sent so far.
    pub fn comm_stats(&self) -> CommStats {
        self.stats
    }

    /// Point to point, counted.
    fn exchange_with(
        transport: &mut dyn Transport,
        stats: &mut CommStats,
        send: Vec<(usize, Vec<f64>)>,
        recv: &[(usize, usize)],
    ) -> Vec<Vec<f64>> {
        stats.exchanges += 1;
        for (_, m) in &send {
            stats.messages += 1;
            stats.bytes += 8 * m.len() as u64;
        }
        let t0 = std::time::Instant::now();
        let got = transport.exchange_with(send, recv);
        stats.seconds += t0.elapsed().as_secs_f64();
        got
    }

    /// The collective, counted.
    fn all_to_all(transport: &mut dyn Transport, stats: &mut CommStats, send: Vec<Vec<f64>>) -> Vec<Vec<f64>> {
        let me = transport.rank();
        stats.exchanges += 1;
        for (r, m) in send.iter().enumerate() {
            if r != me && !m.is_empty() {
                stats.messages += 1;
                stats.bytes += 8 * m.len() as u64;
            }
        }
        let t0 = std::time::Instant::now();
        let got = transport.all_to_all(send);
        stats.seconds += t0.elapsed().as_secs_f64();
        got
    }

    /// This rank.
    pub fn rank(&self) -> usize {
        self.transport.rank()
    }

    /// The number of ranks.
    pub fn size(&self) -> usize {
        self.transport.size()
    }

    /// The rank grid (once the first cell grid is known).
    pub fn dims(&self) -> Option<[usize; 3]> {
        self.dims
    }

    /// Whether stored particle `i` is this rank's own (not a ghost).
    #[inline(always)]
    pub fn owns(&self, i: usize) -> bool {
        self.owned.get(i).copied().unwrap_or(true)
    }

    /// The grid span of the whole system at the last redistribution.
    pub(crate) fn span(&self) -> Option<GridSpan> {
        self.span
    }

    /// The same values on every rank, from each rank's `mine`: `all[r]` is rank r's.
    pub fn all_gather(&mut self, mine: Vec<f64>) -> Vec<Vec<f64>> {
        let size = self.size();
        let me = self.rank();
        let mut all = Self::all_to_all(&mut *self.transport, &mut self.stats, vec![mine.clone(); size]);
        all[me] = mine;
        all
    }

    /// Every rank's `mine` on rank 0 (`Some` there, `None` elsewhere).
    pub fn gather_to_root(&mut self, mine: Vec<f64>) -> Option<Vec<Vec<f64>>> {
        let size = self.size();
        let me = self.rank();
        let mut send = vec![vec![]; size];
        if me == 0 {
            let mut all = Self::all_to_all(&mut *self.transport, &mut self.stats, send);
            all[0] = mine;
            Some(all)
        } else {
            send[0] = mine;
            Self::all_to_all(&mut *self.transport, &mut self.stats, send);
            None
        }
    }

    /// Rank 0's `data` on every rank.
    pub fn broadcast(&mut self, data: Vec<f64>) -> Vec<f64> {
        let size = self.size();
        let send = if self.rank() == 0 {
            vec![data.clone(); size]
        } else {
            vec![vec![]; size]
        };
        let got = Self::all_to_all(&mut *self.transport, &mut self.stats, send);
        if self.rank() == 0 {
            data
        } else {
            got.into_iter().next().unwrap_or_default()
        }
    }

    /// The exact sum over ranks of a virial.
    pub(crate) fn sum_virial(&mut self, v: &ExactVirial) -> ExactVirial {
        ExactVirial::from_sums(&self.sum_exact(&v.sums()))
    }

    /// The exact sums over ranks of every rank's `sums` (the same length on each),
    /// term by term: the same bits whatever the number of ranks.
    pub(crate) fn sum_exact(&mut self, sums: &[ExactSum]) -> Vec<ExactSum> {
        let words: Vec<f64> = sums.iter().flat_map(|s| s.to_words()).map(f64::from_bits).collect();
        let mut total = vec![ExactSum::default(); sums.len()];
        for w in self.all_gather(words) {
            for (t, c) in total.iter_mut().zip(w.chunks_exact(2)) {
                t.merge(ExactSum::from_words([c[0].to_bits(), c[1].to_bits()]));
            }
        }
        total
    }

    /// [`Decomposition::sum_exact`] of several groups of sums in one exchange: each
    /// group is replaced by its totals over the ranks.
    pub(crate) fn sum_exact_groups(&mut self, groups: &mut [Vec<ExactSum>]) {
        let flat = self.sum_exact(&groups.concat());
        let mut rest = &flat[..];
        for g in groups.iter_mut() {
            let (mine, more) = rest.split_at(g.len());
            g.copy_from_slice(mine);
            rest = more;
        }
    }

    /// The grid span of the union of every rank's `local` span.
    fn global_span(&mut self, local: GridSpan) -> GridSpan {
        let mut mine = vec![local.count as f64];
        mine.extend(local.lo);
        mine.extend(local.hi);
        let mut s = GridSpan {
            count: 0,
            lo: [f64::INFINITY; 3],
            hi: [f64::NEG_INFINITY; 3],
        };
        for w in self.all_gather(mine) {
            s = s.merge(&GridSpan {
                count: w[0] as usize,
                lo: [w[1], w[2], w[3]],
                hi: [w[4], w[5], w[6]],
            });
        }
        s
    }

    /// Drop the ghosts, send every particle to the rank that owns its cell and fetch
    /// the ghosts of the new positions; return the global grid span and this rank's
    /// cells, for sorting the result by cell ([`Decomposition::mark_owned`] after).
    /// A particle given to one rank only at the start is sent on the same way.
    pub(crate) fn redistribute<D: Dim>(
        &mut self,
        sim_box: &SimBox<D>,
        cutoff: f64,
        c: &mut Carried<'_, D>,
    ) -> Result<(GridSpan, CellRange), String> {
        let me = self.rank();
        let size = self.size();
        // 1. Drop the ghosts.
        if self.owned.len() == c.len() && self.owned.iter().any(|o| !o) {
            let keep = std::mem::take(&mut self.owned);
            c.retain(&keep);
        }
        self.owned.clear();
        // 2. The grid of the whole system, and the plan for it.
        // The span changes only along open axes (the particle count is conserved).
        let span = match self.span {
            Some(s) if (0..D::D).all(|k| sim_box.periodic[k]) => s,
            _ => self.global_span(GridSpan::of::<D>(&c.particles.positions, sim_box)),
        };
        let grid = Grid::new(&span, sim_box, cutoff);
        self.ensure_plan::<D>(&grid)?;
        let Decomposition {
            transport, plan, stats, ..
        } = self;
        let plan = plan.as_ref().expect("plan");
        // 3. Migration.
        let mut send = vec![vec![]; size];
        let mut keep = vec![true; c.len()];
        let mut moved = false;
        for i in 0..c.len() {
            let r = rank_of(plan, grid.coords_of::<D>(c.particles.positions[i]));
            if r != me {
                c.pack(i, &mut send[r]);
                keep[i] = false;
                moved = true;
            }
        }
        if moved {
            c.retain(&keep);
        }
        let got = Self::all_to_all(&mut **transport, stats, send);
        for (r, data) in got.iter().enumerate() {
            if r != me {
                c.unpack_all(data, false);
            }
        }
        // 4. Ghosts: copies of my particles in the cells other ranks' blocks reach.
        let d = plan.domain;
        let width = [d.hi[0] - d.lo[0], d.hi[1] - d.lo[1], d.hi[2] - d.lo[2]];
        let mut send = vec![vec![]; size];
        let owned_now = c.len();
        for i in 0..owned_now {
            let cc = grid.coords_of::<D>(c.particles.positions[i]);
            debug_assert!(d.contains(cc));
            let local = (cc[0] - d.lo[0]) + width[0] * ((cc[1] - d.lo[1]) + width[1] * (cc[2] - d.lo[2]));
            for &r in &plan.ghost_to[plan.ghost_starts[local]..plan.ghost_starts[local + 1]] {
                c.pack(i, &mut send[r]);
            }
        }
        let got = Self::all_to_all(&mut **transport, stats, send);
        for (r, data) in got.iter().enumerate() {
            if r != me {
                c.unpack_all(data, true);
            }
        }
        self.span = Some(span);
        Ok((span, d))
    }

    /// Record which stored particles are owned, for the storage order of `cells`.
    pub(crate) fn mark_owned(&mut self, cells: &CellList) {
        let plan = self.plan.as_ref().expect("plan");
        let g = &cells.grid;
        self.owned.clear();
        self.owned.resize(cells.len(), false);
        for c in 0..g.total() {
            if plan.domain.contains(g.coords(c)) {
                let (a, e) = cells.range(c);
                self.owned[a..e].iter_mut().for_each(|o| *o = true);
            }
        }
    }

    /// The plan for `grid`, made anew when the grid changed.
    fn ensure_plan<D: Dim>(&mut self, grid: &Grid) -> Result<(), String> {
        if let Some(p) = &self.plan {
            if p.counts == grid.counts && p.wraps == grid.wraps {
                return Ok(());
            }
        }
        let size = self.size();
        let first = self.plan.is_none();
        let dims = match self.dims {
            Some(d) => {
                let blocks = |k: usize| grid.counts[k].div_ceil(2);
                if first {
                    if let Some(k) = (0..3).find(|&k| d[k] > blocks(k) || (k >= D::D && d[k] != 1)) {
                        let axis = ["x", "y", "z"][k];
                        return Err(format!(
                            "the rank grid {}x{}x{} puts {} ranks along {axis}, but the box has {} cells of edge ≥ the \
                             cutoff there, room for at most {} (each rank needs 2 cells along an axis it is split along)",
                            d[0],
                            d[1],
                            d[2],
                            d[k],
                            grid.counts[k],
                            if k < D::D { blocks(k) } else { 1 }
                        ));
                    }
                }
                d
            }
            None => {
                let d = choose_rank_grid(size, grid.counts, D::D).ok_or_else(|| {
                    format!(
                        "{size} ranks do not fit this box: it has {:?} cells of edge ≥ the cutoff, and each rank needs \
                         at least 2 cells along every axis it is split along; use fewer ranks",
                        &grid.counts[..D::D]
                    )
                })?;
                self.dims = Some(d);
                d
            }
        };
        if dims.iter().product::<usize>() != size {
            return Err(format!(
                "the rank grid {dims:?} has {} ranks, but the run has {size}",
                dims.iter().product::<usize>()
            ));
        }
        self.plan = Some(make_plan::<D>(grid, dims, self.rank(), size));
        Ok(())
    }

    /// The Lees–Edwards pass of a split system, run on rank 0 as one process runs it:
    /// every rank sends its own particles of the two boundary rows of cells (position,
    /// type, tag and the fields `read` and `written`), rank 0 stores them as one process
    /// would, runs `pass` on them and sends the `written` fields back, which the owners
    /// take as they are. Returns what `pass` returned, on rank 0.
    pub(crate) fn shear_rows_on_root<D: Dim, R>(
        &mut self,
        cells: &CellList,
        (positions, types, tags): (&[D::Vector], &[u32], &[u32]),
        (sim_box, cutoff): (&SimBox<D>, f64),
        (read, written): (&[Field<D>], &[Field<D>]),
        pass: impl FnOnce(&mut ShearRows<D>) -> R,
    ) -> Option<R> {
        let me = self.rank();
        let size = self.size();
        let plan = self.plan.as_ref().expect("plan");
        let g = &cells.grid;
        // My particles of the boundary rows, in storage order.
        let mut mine = vec![];
        for c in 0..g.total() {
            if cells.is_shear_row(c) && plan.domain.contains(g.coords(c)) {
                let (a, e) = cells.range(c);
                mine.extend(a..e);
            }
        }
        let mut data = Vec::new();
        for &i in &mine {
            data.push(tags[i] as f64);
            data.push(types[i] as f64);
            data.extend((0..D::D).map(|k| positions[i][k]));
            for f in read.iter().chain(written) {
                // SAFETY: no block runs while the pass is prepared.
                unsafe { f.pack(i, &mut data) };
            }
        }
        let span = self.span.expect("a distribution before the Lees–Edwards pass");
        let gathered = self.gather_to_root(data);
        let read_w: usize = read.iter().map(|f| f.width()).sum();
        let written_w: usize = written.iter().map(|f| f.width()).sum();
        let record = 2 + D::D + read_w + written_w;
        let (result, replies) = match gathered {
            None => (None, vec![vec![]; size]),
            Some(parts) => {
                let mut p = Particles::<D>::new(0);
                let mut rd: Vec<FieldData<D>> = read.iter().map(FieldData::like).collect();
                let mut wr: Vec<FieldData<D>> = written.iter().map(FieldData::like).collect();
                let mut origin = vec![];
                for (r, part) in parts.iter().enumerate() {
                    assert_eq!(part.len() % record, 0, "Lees–Edwards rows out of step");
                    for (k, rec) in part.chunks_exact(record).enumerate() {
                        p.tags.push(rec[0] as u32);
                        p.types.push(rec[1] as u32);
                        let mut x = D::Vector::zero();
                        for a in 0..D::D {
                            x[a] = rec[2 + a];
                        }
                        p.positions.push(x);
                        p.velocities.push(D::Vector::zero());
                        p.spins.push(D::Spin::zero());
                        p.images.push([0; 3]);
                        let mut at = 2 + D::D;
                        for (fd, f) in rd.iter_mut().zip(read) {
                            fd.push(&rec[at..]);
                            at += f.width();
                        }
                        for (fd, f) in wr.iter_mut().zip(written) {
                            fd.push(&rec[at..]);
                            at += f.width();
                        }
                        origin.push((r, k));
                    }
                }
                let mut sort = SortBuffers::default();
                let list = CellList::sort_into::<D>(&p.positions, &p.tags, &span, sim_box, cutoff, None, &mut sort);
                let order = sort.order();
                p.permute(order);
                rd.iter_mut().for_each(|f| f.permute(order));
                wr.iter_mut().for_each(|f| f.permute(order));
                crate::state::permute(&mut origin, order);
                let mut rows = ShearRows {
                    particles: p,
                    cells: list,
                    read: rd,
                    written: wr,
                };
                let result = pass(&mut rows);
                let mut replies: Vec<Vec<f64>> = parts
                    .iter()
                    .map(|part| vec![0.0; part.len() / record * written_w])
                    .collect();
                for (j, &(r, k)) in origin.iter().enumerate() {
                    let mut at = k * written_w;
                    for (fd, f) in rows.written.iter().zip(written) {
                        fd.write(j, &mut replies[r][at..]);
                        at += f.width();
                    }
                }
                let own = std::mem::take(&mut replies[0]);
                (Some(result), {
                    replies[0] = own;
                    replies
                })
            }
        };
        // Rank 0's own rows stay here; the others' go back.
        let mut own = vec![];
        let mut send = replies;
        if me == 0 {
            own = std::mem::take(&mut send[0]);
        }
        let got = Self::all_to_all(&mut *self.transport, &mut self.stats, send);
        let back = if me == 0 { own } else { got[0].clone() };
        assert_eq!(back.len(), mine.len() * written_w, "Lees–Edwards reply out of step");
        let mut at = 0;
        for &i in &mine {
            for f in written {
                // SAFETY: as above.
                unsafe { f.unpack(i, &back, &mut at) };
            }
        }
        result
    }

    /// The colour hook of [`CellList::fold_blocks_hooked`] for this process's part
    /// of the system: [`Decomposition::exchange`] of `fields` around each colour.
    ///
    /// # Safety
    /// The hook may only be called while no block runs, as `fold_blocks_hooked`
    /// calls it (between colours).
    pub(crate) unsafe fn colour_hook<'a, D: Dim>(
        &'a mut self,
        cells: &'a CellList,
        fields: &'a [Field<D>],
    ) -> impl FnMut(usize, Pass) + 'a {
        // SAFETY: the caller's promise.
        move |colour, pass| unsafe { self.exchange::<D>(cells, colour, pass, fields) }
    }

    /// Before a colour, fetch the current `fields` of the ghost cells its blocks
    /// touch; after it, return what they wrote to the owners.
    ///
    /// # Safety
    /// No block may run while this does (the fields are written through raw views).
    pub(crate) unsafe fn exchange<D: Dim>(&mut self, cells: &CellList, colour: usize, pass: Pass, fields: &[Field<D>]) {
        let me = self.rank();
        let size = self.size();
        let Decomposition {
            transport, plan, stats, ..
        } = self;
        let Some(plan) = plan.as_ref() else { return };
        if !plan.active.get(colour).copied().unwrap_or(false) {
            return;
        }
        // Before: my touched cells go out, my ghost cells come in; after: the reverse.
        let (out_lists, in_lists) = match pass {
            Pass::Before => (&plan.touched[colour], &plan.ghost[colour]),
            Pass::After => (&plan.ghost[colour], &plan.touched[colour]),
        };
        // Both sides walk the same cells in the same order: the lengths are known.
        let width: usize = fields.iter().map(|f| f.width()).sum();
        let mut send = vec![];
        for r in (0..size).filter(|&r| r != me && !out_lists[r].is_empty()) {
            let mut m = vec![];
            for &cell in &out_lists[r] {
                let (a, e) = cells.range(cell);
                for i in a..e {
                    for f in fields {
                        f.pack(i, &mut m);
                    }
                }
            }
            send.push((r, m));
        }
        let recv: Vec<(usize, usize)> = (0..size)
            .filter(|&r| r != me && !in_lists[r].is_empty())
            .map(|r| {
                let n: usize = in_lists[r].iter().map(|&c| cells.range(c).1 - cells.range(c).0).sum();
                (r, n * width)
            })
            .collect();
        let got = Self::exchange_with(&mut **transport, stats, send, &recv);
        for (&(r, _), data) in recv.iter().zip(&got) {
            let mut at = 0;
            for &cell in &in_lists[r] {
                let (a, e) = cells.range(cell);
                for i in a..e {
                    for f in fields {
                        f.unpack(i, data, &mut at);
                    }
                }
            }
            debug_assert_eq!(at, data.len(), "colour exchange out of step between ranks {me} and {r}");
        }
    }
}

/// The rank that owns the cell at `c`.
fn rank_of(plan: &Plan, c: [usize; 3]) -> usize {
    let p = [
        plan.axis_owner[0][c[0]],
        plan.axis_owner[1][c[1]],
        plan.axis_owner[2][c[2]],
    ];
    let dims = [
        plan.bounds[0].len() - 1,
        plan.bounds[1].len() - 1,
        plan.bounds[2].len() - 1,
    ];
    p[0] + dims[0] * (p[1] + dims[1] * p[2])
}

fn make_plan<D: Dim>(grid: &Grid, dims: [usize; 3], me: usize, size: usize) -> Plan {
    let counts = grid.counts;
    let bounds: [Vec<usize>; 3] = std::array::from_fn(|k| {
        let blocks = counts[k].div_ceil(2);
        (0..=dims[k])
            .map(|p| (2 * (p * blocks / dims[k])).min(counts[k]))
            .collect()
    });
    let axis_owner: [Vec<usize>; 3] = std::array::from_fn(|k| {
        let mut o = vec![0; counts[k]];
        for p in 0..dims[k] {
            for x in bounds[k][p]..bounds[k][p + 1] {
                o[x] = p;
            }
        }
        o
    });
    let domain_of = |r: usize| {
        let p = [r % dims[0], (r / dims[0]) % dims[1], r / (dims[0] * dims[1])];
        CellRange {
            lo: std::array::from_fn(|k| bounds[k][p[k]]),
            hi: std::array::from_fn(|k| bounds[k][p[k] + 1]),
        }
    };
    let mut plan = Plan {
        counts,
        wraps: grid.wraps,
        bounds: bounds.clone(),
        axis_owner,
        domain: domain_of(me),
        touched: vec![],
        ghost: vec![],
        active: vec![],
        ghost_starts: vec![],
        ghost_to: vec![],
    };
    let ncol = 1usize << D::D;
    let mut touched = vec![vec![vec![]; size]; ncol];
    let mut ghost = vec![vec![vec![]; size]; ncol];
    let mut active = vec![false; ncol];
    // The foreign cells each rank's blocks touch: only corners on its upper faces can
    // reach past its domain (a block spans the corner cell and the next).
    for r in 0..size {
        let d = domain_of(r);
        if (0..3).any(|k| d.lo[k] >= d.hi[k]) {
            continue;
        }
        for z in d.lo[2]..d.hi[2] {
            for y in d.lo[1]..d.hi[1] {
                let interior = (D::D < 3 || z + 1 < d.hi[2]) && y + 1 < d.hi[1];
                let xs = if interior {
                    d.hi[0] - 1..d.hi[0]
                } else {
                    d.lo[0]..d.hi[0]
                };
                for x in xs {
                    let corner = [x, y, z];
                    let colour = (x & 1) | (y & 1) << 1 | (z & 1) << 2;
                    for s in 1..1usize << D::D {
                        let Some((cell, _)) = grid.slot::<D>(corner, s) else {
                            continue;
                        };
                        if d.contains(cell) {
                            continue;
                        }
                        let owner = rank_of(&plan, cell);
                        if owner == r {
                            continue; // a periodic wrap onto its own cells
                        }
                        active[colour] = true;
                        let index = grid.index(cell);
                        if r == me {
                            ghost[colour][owner].push(index);
                        }
                        if owner == me {
                            touched[colour][r].push(index);
                        }
                    }
                }
            }
        }
    }
    for lists in touched.iter_mut().chain(ghost.iter_mut()) {
        for l in lists.iter_mut() {
            l.sort_unstable();
            l.dedup();
        }
    }
    // Ghost targets per cell of mine: the union over colours.
    let d = plan.domain;
    let width = [
        d.hi[0].saturating_sub(d.lo[0]),
        d.hi[1].saturating_sub(d.lo[1]),
        d.hi[2].saturating_sub(d.lo[2]),
    ];
    let ncells = width[0] * width[1] * width[2];
    let mut targets: Vec<Vec<usize>> = vec![vec![]; ncells];
    for lists in &touched {
        for (r, l) in lists.iter().enumerate() {
            for &cell in l {
                let c = grid.coords(cell);
                let local = (c[0] - d.lo[0]) + width[0] * ((c[1] - d.lo[1]) + width[1] * (c[2] - d.lo[2]));
                if !targets[local].contains(&r) {
                    targets[local].push(r);
                }
            }
        }
    }
    let mut starts = Vec::with_capacity(ncells + 1);
    let mut to = vec![];
    starts.push(0);
    for t in &mut targets {
        t.sort_unstable();
        to.extend_from_slice(t);
        starts.push(to.len());
    }
    plan.touched = touched;
    plan.ghost = ghost;
    plan.active = active;
    plan.ghost_starts = starts;
    plan.ghost_to = to;
    plan
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rank_grids_fit_and_cut_the_long_axis() {
        assert_eq!(choose_rank_grid(1, [20, 20, 20], 3), Some([1, 1, 1]));
        assert_eq!(choose_rank_grid(2, [20, 10, 10], 3), Some([2, 1, 1]));
        assert_eq!(choose_rank_grid(2, [10, 20, 10], 3), Some([1, 2, 1]));
        assert_eq!(choose_rank_grid(4, [20, 20, 1], 2), Some([2, 2, 1]));
        assert_eq!(choose_rank_grid(8, [20, 20, 20], 3), Some([2, 2, 2]));
        // Each rank needs a block (two cells) along a split axis.
        assert_eq!(choose_rank_grid(4, [4, 1, 1], 3), None);
        assert_eq!(choose_rank_grid(2, [4, 1, 1], 3), Some([2, 1, 1]));
        assert_eq!(choose_rank_grid(3, [4, 4, 4], 3), None);
    }

    #[test]
    fn local_transport_delivers_by_rank() {
        let group = LocalTransport::group(3);
        let handles: Vec<_> = group
            .into_iter()
            .map(|mut t| {
                std::thread::spawn(move || {
                    let me = t.rank();
                    let send = (0..3).map(|r| vec![(10 * me + r) as f64]).collect();
                    let got = t.all_to_all(send);
                    let again = t.all_to_all((0..3).map(|r| vec![r as f64; me]).collect());
                    (me, got, again)
                })
            })
            .collect();
        for h in handles {
            let (me, got, again) = h.join().unwrap();
            for (r, m) in got.iter().enumerate() {
                if r != me {
                    assert_eq!(m, &vec![(10 * r + me) as f64]);
                }
            }
            for (r, m) in again.iter().enumerate() {
                if r != me {
                    assert_eq!(m, &vec![me as f64; r]);
                }
            }
        }
    }
}
