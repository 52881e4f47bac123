//! A simulation: state, model, neighbour list and integrator, stepped in time.
//!
//! The integrator is Groot & Warren's modified velocity Verlet (J. Chem. Phys. 107,
//! 4423 (1997)) applied to velocities and spins together (docs/model.md §5), written as
//! kick–drift–kick:
//!
//! ```text
//! v ← v + (dt/2) F/m,           ω ← ω + (dt/2) N/I
//! r ← r + dt v
//! ṽ = v + (λ - 1/2) dt F/m,     ω̃ = ω + (λ - 1/2) dt N/I     (= GW's v + λ dt F(t)/m)
//! F, N ← forces at (r, ṽ, ω̃) with the noise of the new step
//! v ← v + (dt/2) F/m,           ω ← ω + (dt/2) N/I
//! ```
//!
//! Force and torque kicks are applied at the same positions, so total angular
//! momentum is conserved to round-off in an open box (docs/model.md §3).
//!
//! Between steps whose state nobody reads, [`Simulation::step_holding`] leaves a
//! step's closing kick to the next step, whose first pass over the particles then
//! applies both half-kicks and the drift: the same numbers, one pass fewer.

use crate::boundary::SimBox;
use crate::domain::{Carried, Decomposition};
use crate::exact::ExactVirial;
use crate::forces::{compute_forces_exact, ForceInput};
use crate::math::{Dim, VectorOps};
use crate::model::{Model, NoiseForm, NoiseSource};
use crate::neighbor::scan::Isa;
use crate::neighbor::{CellList, GridSpan};
use crate::rng::{Rng, Stream};
pub use crate::state::initial::random_particles;
use crate::state::SortBuffers;
use crate::state::{permute, spins_are_zero, Leave, Particles};
use crate::threads::CHUNK;
use crate::virial::{Tensor, Virial};
use rayon::prelude::*;
use std::time::{Duration, Instant};

/// The most particles a rank sends to rank 0 in one piece of [`Simulation::gather`]
/// (about 2 MB of records each).
const GATHER_PIECE: usize = 1 << 14;

/// The time integrator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Integrator {
    /// Groot–Warren DPD velocity Verlet with the prediction parameter λ (0.5: plain VV).
    DpdVelocityVerlet {
        /// λ.
        lambda: f64,
    },
    /// Exact pairwise splitting of friction and noise (docs/model.md §5, `split.rs`)
    /// with velocity Verlet for the conservative force.
    PairSplit {
        /// The order of the sub-steps.
        order: SplitOrder,
        /// Velocity-Verlet steps of the conservative force per step (each of dt/n);
        /// 1 is plain splitting. Orders `Before` and `Symmetric` only.
        substeps: u32,
    },
}

/// Where the pair sweep sits in a pair-split step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SplitOrder {
    /// A sweep over dt, then a velocity-Verlet step of the conservative force.
    Before,
    /// A sweep over dt/2, the velocity-Verlet step, another sweep over dt/2 (Strang).
    Symmetric,
    /// Kick dt/2, drift dt/2, a sweep over dt at the mid-step positions, drift dt/2,
    /// kick dt/2 (the pairwise analogue of Leimkuhler–Matthews BAOAB).
    Middle,
}

impl Integrator {
    fn conservative_only(&self) -> bool {
        matches!(self, Integrator::PairSplit { .. })
    }
}

/// Numerical settings of a run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    /// The time step dt.
    pub timestep: f64,
    /// The integrator.
    pub integrator: Integrator,
    /// How pair noise is drawn.
    pub noise_form: NoiseForm,
    /// The user seed (< 2^56).
    pub seed: u64,
}

/// Why a run had to stop.
#[derive(Clone, Debug, PartialEq)]
pub enum RunError {
    /// A position, velocity or spin became NaN or infinite.
    NonFinite {
        /// The step at which it was found.
        step: u64,
        /// The tag of the first bad particle.
        tag: u32,
    },
    /// A particle moved too far in one step for the forces to be trusted.
    TooFast {
        /// The step.
        step: u64,
        /// The tag of the particle.
        tag: u32,
        /// Its displacement in that step.
        displacement: f64,
        /// The allowed displacement (the smallest cutoff).
        limit: f64,
    },
}

impl std::fmt::Display for RunError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RunError::NonFinite { step, tag } => write!(
                f,
                "the simulation blew up at step {step}: particle {tag} has a non-finite position, velocity or spin; \
                 the time step is probably too large for this model (try a smaller [integrator] timestep, \
                 see `fpmd check` for an estimate of the stability limit)"
            ),
            RunError::TooFast {
                step,
                tag,
                displacement,
                limit,
            } => write!(
                f,
                "the simulation blew up at step {step}: particle {tag} moved {displacement:.3} in one step, more than \
                 the safe {limit:.3} (the smallest cutoff: farther, it could pass through a neighbour unseen); use a smaller [integrator] timestep \
                 (see `fpmd check` for an estimate of the stability limit)"
            ),
        }
    }
}
impl std::error::Error for RunError {}

/// Wall time spent in each stage.
#[derive(Clone, Copy, Debug, Default)]
pub struct Timings {
    /// Binning and sorting the particles by cell.
    pub neighbors: Duration,
    /// Pair forces.
    pub forces: Duration,
    /// Kicks and drifts.
    pub integration: Duration,
}

/// External forces on the particles, added to the pair forces at every evaluation.
///
/// * A constant body force per type (gravity, a pressure gradient).
/// * The periodic Poiseuille set-up (Backer et al., J. Chem. Phys. 122, 154503
///   (2005)): `+g x̂` on every particle with `y < L_y/2` and `-g x̂` on the others, so
///   that the total force is zero on average and the two halves of the box carry
///   opposite parabolic flows.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ExternalForces<D: Dim> {
    /// The body force on each particle of each type (empty: none).
    pub per_type: Vec<D::Vector>,
    /// The periodic Poiseuille force g along x (0: none).
    pub poiseuille: f64,
}

impl<D: Dim> ExternalForces<D> {
    /// Whether there is no external force.
    pub fn is_none(&self) -> bool {
        self.poiseuille == 0.0 && self.per_type.iter().all(|f| *f == D::Vector::zero())
    }

    /// The external force on a particle of type `t` at height `y` in a box of height
    /// `ly`.
    #[inline(always)]
    pub fn on(&self, t: usize, y: f64, ly: f64) -> D::Vector {
        let mut f = self.per_type.get(t).copied().unwrap_or(D::Vector::zero());
        if self.poiseuille != 0.0 {
            f[0] += if y < 0.5 * ly {
                self.poiseuille
            } else {
                -self.poiseuille
            };
        }
        f
    }
}

/// A split run's whole state on rank 0: see [`Simulation::gather`].
pub struct Gathered<D: Dim> {
    /// As [`Simulation::snapshot`] would give on one process.
    pub snapshot: Snapshot<D>,
    /// The per-particle stresses, in the same order, when they were summed.
    pub particle_stress: Option<Vec<Tensor>>,
}

/// Everything needed to continue a run exactly: see [`Simulation::snapshot`].
#[derive(Clone, Debug, PartialEq)]
pub struct Snapshot<D: Dim> {
    /// The step counter.
    pub step: u64,
    /// The particles, in storage order.
    pub particles: Particles<D>,
    /// The forces of the last evaluation (they carry that step's noise).
    pub forces: Vec<D::Vector>,
    /// The torques of the last evaluation.
    pub torques: Vec<D::Spin>,
}

/// A running simulation.
pub struct Simulation<D: Dim> {
    /// The resolved model.
    pub model: Model,
    /// The box.
    pub sim_box: SimBox<D>,
    /// The particles.
    pub particles: Particles<D>,
    /// Numerical settings.
    pub settings: Settings,
    /// Steps taken since the start of the run (the noise counter).
    pub step: u64,
    forces: Vec<D::Vector>,
    torques: Vec<D::Spin>,
    predicted_velocities: Vec<D::Vector>,
    predicted_spins: Vec<D::Spin>,
    /// The cell list, valid while `cells_current`.
    cells: CellList,
    /// The working arrays of the sort by cell, kept between sorts.
    sort: SortBuffers,
    cells_current: bool,
    sorts: u64,
    external: ExternalForces<D>,
    /// Whether steps that compute the virial also give each particle's share.
    stress_wanted: bool,
    /// Each particle's share of the pair virial of the last step that computed it.
    particle_stress: Vec<Tensor>,
    /// The time of the current positions (differs from `step · dt` inside a step).
    position_time: f64,
    inv_mass: Vec<f64>,
    inv_inertia: Vec<f64>,
    virial: Option<Virial>,
    /// This process's part of a run split between processes ([`crate::domain`]).
    decomposition: Option<Decomposition>,
    /// Whether the current step sums per-particle stresses (the same on every rank).
    stress_live: bool,
    /// The closing half-kick of the last step (its h), when [`Simulation::step_holding`]
    /// held it back for the next step's first pass.
    held_kick: Option<f64>,
    /// Every type's spin is frozen and every spin is +0 (checked when the particles
    /// come in: [`Simulation::new`], [`Simulation::from_snapshot`],
    /// [`Simulation::recompute_forces`]): no step changes them, and a sort of a run
    /// that is not split leaves them in place.
    still_spins: bool,
    /// The torques hold +0 only and the evaluations write none (every pair model is
    /// central, the run is not split): the next evaluation need not zero them.
    zero_torques: bool,
    /// The image counters are kept by tag in the sort's spare for them (`sort.images`,
    /// the counters of tag t at t), not in `particles.images`: from a holding step
    /// ([`Simulation::step_holding`]) to [`Simulation::settle`], which puts them back.
    /// The sorts in between leave them alone, and the drift changes only those of
    /// the particles that wrap.
    images_held: bool,
    /// Time spent per stage.
    pub timings: Timings,
}

impl<D: Dim> Simulation<D> {
    /// A simulation of `particles` at step 0: sorts them by cell and computes the
    /// initial forces.
    pub fn new(model: Model, sim_box: SimBox<D>, particles: Particles<D>, settings: Settings) -> Self {
        let mut sim = Self::fresh(model, sim_box, particles, settings);
        sim.evaluate_forces(0, true);
        sim
    }

    /// At step 0, the positions wrapped into the box; no forces yet.
    fn fresh(model: Model, sim_box: SimBox<D>, mut particles: Particles<D>, settings: Settings) -> Self {
        for (x, image) in particles.positions.iter_mut().zip(particles.images.iter_mut()) {
            sim_box.wrap(x, image);
        }
        let n = particles.len();
        let arrays = (vec![D::Vector::zero(); n], vec![D::Spin::zero(); n]);
        Self::bare(model, sim_box, particles, settings, 0, arrays)
    }

    /// Continue exactly from a snapshot taken by [`Simulation::snapshot`].
    pub fn from_snapshot(model: Model, sim_box: SimBox<D>, snapshot: Snapshot<D>, settings: Settings) -> Self {
        let Snapshot {
            step,
            particles,
            forces,
            torques,
        } = snapshot;
        // The snapshot's arrays themselves: zeroed arrays made only to be replaced by
        // them were written, so resident, at the peak of a resumed run (48 bytes per
        // particle in 3D).
        Self::bare(model, sim_box, particles, settings, step, (forces, torques))
    }

    /// A simulation at `step` with these forces and torques (a slot per particle).
    fn bare(
        model: Model,
        mut sim_box: SimBox<D>,
        particles: Particles<D>,
        settings: Settings,
        step: u64,
        (forces, torques): (Vec<D::Vector>, Vec<D::Spin>),
    ) -> Self {
        sim_box.set_shear_time(step as f64 * settings.timestep);
        let inv_mass = model.types.iter().map(|t| 1.0 / t.mass).collect();
        let inv_inertia = model.types.iter().map(|t| t.inertia.map_or(0.0, |i| 1.0 / i)).collect();
        let (cells, _) = CellList::sorted::<D>(&[], &[], &sim_box, model.max_cutoff);
        let mut sim = Simulation {
            model,
            sim_box,
            particles,
            settings,
            step,
            forces,
            torques,
            predicted_velocities: vec![],
            predicted_spins: vec![],
            cells,
            sort: SortBuffers::default(),
            cells_current: false,
            sorts: 0,
            external: ExternalForces::default(),
            stress_wanted: false,
            particle_stress: vec![],
            position_time: step as f64 * settings.timestep,
            inv_mass,
            inv_inertia,
            virial: None,
            decomposition: None,
            stress_live: false,
            held_kick: None,
            still_spins: false,
            zero_torques: false,
            images_held: false,
            timings: Timings::default(),
        };
        sim.check_spins();
        sim
    }

    /// Find whether the spins are still: every type frozen, every spin +0.
    fn check_spins(&mut self) {
        self.still_spins = self.inv_inertia.iter().all(|&x| x == 0.0) && spins_are_zero::<D>(&self.particles.spins);
    }

    /// This rank's part of a run split between ranks ([`crate::domain`]), at step 0:
    /// each particle of `particles` (any share of the system on each rank, e.g. all
    /// on rank 0 and none elsewhere) goes to the rank that owns its cell, and the
    /// initial forces are computed. Every rank calls this together. Fails (on every
    /// rank alike) if the ranks do not fit the box.
    pub fn new_decomposed(
        model: Model,
        sim_box: SimBox<D>,
        particles: Particles<D>,
        settings: Settings,
        decomposition: Decomposition,
    ) -> Result<Self, String> {
        let mut sim = Self::fresh(model, sim_box, particles, settings);
        sim.decomposition = Some(decomposition);
        sim.first_distribution()?;
        sim.evaluate_forces(0, true);
        Ok(sim)
    }

    /// As [`Simulation::from_snapshot`], on one rank of a split run: each rank gives
    /// any share of the snapshot's particles (with their forces and torques).
    pub fn from_snapshot_decomposed(
        model: Model,
        sim_box: SimBox<D>,
        snapshot: Snapshot<D>,
        settings: Settings,
        decomposition: Decomposition,
    ) -> Result<Self, String> {
        let mut sim = Self::from_snapshot(model, sim_box, snapshot, settings);
        sim.decomposition = Some(decomposition);
        sim.first_distribution()?;
        Ok(sim)
    }

    fn first_distribution(&mut self) -> Result<(), String> {
        self.cells_current = false;
        self.try_sort_by_cell(true)?;
        // Rank 0 read the whole system and handed most of it out: its arrays would
        // keep the whole system's room, written and so resident, for the whole run.
        self.particles.shrink_to_fit();
        self.forces.shrink_to_fit();
        self.torques.shrink_to_fit();
        self.particle_stress.shrink_to_fit();
        Ok(())
    }

    /// The decomposition, when this is one rank's part of a split run.
    pub fn decomposition(&self) -> Option<&Decomposition> {
        self.decomposition.as_ref()
    }

    /// The decomposition, to exchange outputs over (see [`Simulation::gather`]).
    pub fn decomposition_mut(&mut self) -> Option<&mut Decomposition> {
        self.decomposition.as_mut()
    }

    /// In a split run, the whole system as one process would hold it, on rank 0
    /// (`None` on the others; every rank calls this together): the particles in
    /// the same storage order, with forces, torques, per-particle stresses and the
    /// virial, ready for the observers and for checkpoints. Without a decomposition,
    /// a copy of this simulation's state.
    pub fn gather(&mut self) -> Option<Gathered<D>> {
        self.assert_settled("Simulation::gather");
        let Some(dec) = self.decomposition.as_mut() else {
            return Some(Gathered {
                snapshot: self.snapshot(),
                particle_stress: self.particle_stress().map(|s| s.to_vec()),
            });
        };
        let with_stress = self.stress_wanted && self.particle_stress.len() == self.particles.len();
        let all_stress = dec
            .all_gather(vec![with_stress as u8 as f64])
            .iter()
            .all(|w| w[0] == 1.0);
        // Every rank's own particles go to rank 0 in pieces of at most GATHER_PIECE,
        // all ranks a piece at a time, so that no rank packs, and rank 0 receives, a
        // copy of its whole part at once.
        let root = dec.rank() == 0;
        let mine = Carried {
            particles: &mut self.particles,
            forces: &mut self.forces,
            torques: &mut self.torques,
            stress: &mut self.particle_stress,
            with_stress: all_stress,
        };
        let owned: Vec<usize> = (0..mine.len()).filter(|&i| dec.owns(i)).collect();
        let counts = dec.all_gather(vec![owned.len() as f64]);
        let total = counts.iter().map(|c| c[0] as usize).sum();
        let pieces = counts
            .iter()
            .map(|c| (c[0] as usize).div_ceil(GATHER_PIECE))
            .max()
            .unwrap_or(0);
        let span = dec.span();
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
                for part in dec.gather_to_root(data).into_iter().flatten() {
                    c.unpack_all(&part, false);
                }
            }
        }
        if !root {
            return None;
        }
        let span = span.unwrap_or_else(|| crate::neighbor::GridSpan::of::<D>(&whole.positions, &self.sim_box));
        let mut sort = SortBuffers::default();
        let cutoff = self.model.max_cutoff;
        CellList::sort_into::<D>(
            &whole.positions,
            &whole.tags,
            &span,
            &self.sim_box,
            cutoff,
            None,
            &mut sort,
        );
        let order = sort.order();
        whole.permute(order);
        permute(&mut f, order);
        permute(&mut t, order);
        if all_stress {
            permute(&mut st, order);
        }
        Some(Gathered {
            snapshot: Snapshot {
                step: self.step,
                particles: whole,
                forces: f,
                torques: t,
            },
            particle_stress: all_stress.then_some(st),
        })
    }

    /// A simulation that holds a gathered state (for its observers and checkpoint):
    /// the virial and the per-particle stresses given, the rest as in `self`.
    pub fn mirror(&self, gathered: Gathered<D>) -> Simulation<D> {
        let mut m = Self::from_snapshot(
            self.model.clone(),
            self.sim_box.clone(),
            gathered.snapshot,
            self.settings,
        );
        m.virial = self.virial;
        m.external = self.external.clone();
        m.stress_wanted = self.stress_wanted;
        if let Some(st) = gathered.particle_stress {
            m.particle_stress = st;
        }
        m.sorts = self.sorts;
        m.timings = self.timings;
        m
    }

    /// Recompute forces, torques and the virial for the current state at the current
    /// step (its noise), after the particles were changed from outside (positions
    /// inside the box, e.g. through [`SimBox::wrap`]): re-sorts them by cell, and uses
    /// the actual velocities in the friction.
    pub fn recompute_forces(&mut self) {
        self.assert_settled("Simulation::recompute_forces");
        self.predicted_velocities.clear();
        self.predicted_spins.clear();
        let n = self.particles.len();
        self.forces.resize(n, D::Vector::zero());
        self.torques.resize(n, D::Spin::zero());
        self.check_spins();
        self.cells_current = false;
        self.stress_live = self.stress_wanted;
        self.evaluate_forces(self.step, true);
    }

    /// The state needed to continue exactly.
    pub fn snapshot(&self) -> Snapshot<D> {
        self.assert_settled("Simulation::snapshot");
        Snapshot {
            step: self.step,
            particles: self.particles.clone(),
            forces: self.forces.clone(),
            torques: self.torques.clone(),
        }
    }

    /// Add external forces (body forces, the Poiseuille set-up) from now on, and
    /// recompute the current forces with them.
    pub fn set_external_forces(&mut self, external: ExternalForces<D>) {
        self.assert_settled("Simulation::set_external_forces");
        self.external = external;
        self.cells_current = false;
        self.stress_live = self.stress_wanted;
        self.evaluate_forces_predicted(self.step, true, None);
    }

    /// Set the external forces for the evaluations to come, keeping the current
    /// forces (a run resumed from a snapshot whose forces already include them).
    pub fn set_external_forces_from_now(&mut self, external: ExternalForces<D>) {
        self.external = external;
    }

    /// Ask steps that compute the virial (`step(true)`) to give also each particle's
    /// share of it ([`Simulation::particle_stress`]).
    pub fn request_particle_stress(&mut self, wanted: bool) {
        self.stress_wanted = wanted;
        if !wanted {
            self.particle_stress = vec![];
        }
    }

    /// Whether steps that compute the virial also give each particle's share.
    pub fn particle_stress_requested(&self) -> bool {
        self.stress_wanted
    }

    /// Each particle's share of the pair virial of the last step that computed the
    /// virial, in storage order: `½ Σ_j r_ij ⊗ F_ij` (friction and noise as the
    /// impulses of the pair sweep divided by the sweep time, under `pair-split`),
    /// summing to the virial. Not divided by any volume. `None` unless requested.
    pub fn particle_stress(&self) -> Option<&[Tensor]> {
        (self.stress_wanted && self.particle_stress.len() == self.particles.len()).then_some(&self.particle_stress[..])
    }

    /// Give the per-particle stress a slot per particle before an evaluation that
    /// adds to it (evaluations outside `step`, e.g. `recompute_forces`, start from none).
    fn size_particle_stress(&mut self, want_virial: bool) {
        if want_virial && self.stress_wanted && self.particle_stress.len() != self.particles.len() {
            self.particle_stress = vec![[[0.0; 3]; 3]; self.particles.len()];
        }
    }

    /// The external forces.
    pub fn external_forces(&self) -> &ExternalForces<D> {
        &self.external
    }

    /// The simulated time `step · dt`.
    pub fn time(&self) -> f64 {
        self.step as f64 * self.settings.timestep
    }

    /// Forces of the last evaluation, in storage order.
    pub fn forces(&self) -> &[D::Vector] {
        &self.forces
    }

    /// Torques of the last evaluation, in storage order.
    pub fn torques(&self) -> &[D::Spin] {
        &self.torques
    }

    /// The virial of the last evaluation, if it was requested.
    pub fn virial(&self) -> Option<&Virial> {
        self.virial.as_ref()
    }

    /// How many times the particles were binned and sorted by cell.
    pub fn cell_sorts(&self) -> u64 {
        self.sorts
    }

    /// 1/m of each type.
    pub fn inverse_masses(&self) -> &[f64] {
        &self.inv_mass
    }

    /// 1/I of each type (0 for frozen spins).
    pub fn inverse_inertias(&self) -> &[f64] {
        &self.inv_inertia
    }

    fn noise(&self, step: u64, stage: u8) -> NoiseSource {
        let kt = self.model.kt;
        NoiseSource {
            rng: Rng::new(self.settings.seed, Stream::PairNoise),
            step,
            stage,
            scale: if kt > 0.0 {
                (2.0 * kt / self.settings.timestep).sqrt()
            } else {
                0.0
            },
            form: self.settings.noise_form,
        }
    }

    /// Sort the particles by cell (every per-particle array) and rebuild the cell
    /// list, unless the positions are unchanged since the last sort. In a split run,
    /// first hand the particles that left this rank's cells to their new owners and
    /// fetch the ghosts.
    fn sort_by_cell(&mut self) {
        self.sort_by_cell_keeping(true);
    }

    /// [`Simulation::sort_by_cell`]; the forces and torques are reordered with the
    /// particles only if `keep_forces` (an evaluation about to overwrite them need not).
    fn sort_by_cell_keeping(&mut self, keep_forces: bool) {
        if let Err(e) = self.try_sort_by_cell(keep_forces) {
            // Only a first distribution can fail (the rank grid is fixed after it).
            panic!("{e}");
        }
    }

    fn try_sort_by_cell(&mut self, keep_forces: bool) -> Result<(), String> {
        if self.cells_current && self.cells.len() == self.particles.len() {
            return Ok(());
        }
        let t0 = Instant::now();
        let cutoff = self.model.max_cutoff;
        let (span, domain) = match self.decomposition.as_mut() {
            None => (GridSpan::of::<D>(&self.particles.positions, &self.sim_box), None),
            Some(dec) => {
                let with_stress = self.stress_wanted && self.stress_live;
                if with_stress {
                    self.particle_stress.resize(self.particles.len(), [[0.0; 3]; 3]);
                }
                let (span, domain) = dec.redistribute(
                    &self.sim_box,
                    cutoff,
                    &mut Carried {
                        particles: &mut self.particles,
                        forces: &mut self.forces,
                        torques: &mut self.torques,
                        stress: &mut self.particle_stress,
                        with_stress,
                    },
                )?;
                if !with_stress {
                    self.particle_stress.clear();
                }
                (span, Some(domain))
            }
        };
        let p = &self.particles;
        let cells = CellList::sort_into::<D>(
            &p.positions,
            &p.tags,
            &span,
            &self.sim_box,
            cutoff,
            domain,
            &mut self.sort,
        );
        let order = self.sort.order();
        let moved = order
            .par_chunks(CHUNK)
            .enumerate()
            .any(|(c, o)| o.iter().enumerate().any(|(k, &i)| i as usize != c * CHUNK + k));
        // Arrays of one value throughout, which a permutation leaves as they are: the
        // types of a one-type model; the spins, when still (each rank of a split run
        // takes particles from the others, whose spins it has not seen).
        let leave = Leave {
            types: self.model.types.len() == 1,
            spins: self.still_spins && self.decomposition.is_none(),
            images: self.images_held,
        };
        if moved {
            if !self.particle_stress.is_empty() {
                permute(&mut self.particle_stress, order);
            }
            if keep_forces {
                // One array at a time: each permutation holds a scratch copy of its array.
                self.particles.permute_leaving(order, leave);
                permute(&mut self.forces, order);
                if !self.zero_torques {
                    permute(&mut self.torques, order);
                }
            } else {
                // The evaluation after this sort overwrites the forces and torques
                // (sized to the particles, whatever they held): their arrays take the
                // gathered vectors.
                let n = self.particles.len();
                self.forces.resize(n, D::Vector::zero());
                self.torques.resize(n, D::Spin::zero());
                self.particles
                    .permute_swapping(&mut self.sort, (&mut self.forces, &mut self.torques), leave);
                // The torques' array now holds the old spins, unless they stayed.
                self.zero_torques &= leave.spins;
            }
        }
        if let Some(dec) = self.decomposition.as_mut() {
            dec.mark_owned(&cells);
        }
        self.cells = cells;
        self.cells_current = true;
        self.sorts += 1;
        self.timings.neighbors += t0.elapsed();
        Ok(())
    }

    /// The virial of an evaluation: summed over the ranks of a split run.
    fn total_virial(&mut self, v: Option<ExactVirial>) -> Option<Virial> {
        let v = v?;
        Some(match self.decomposition.as_mut() {
            Some(dec) => dec.sum_virial(&v).value(),
            None => v.value(),
        })
    }

    /// Agree between the ranks of a split run on the first failure: the one one
    /// process would report, at the smallest (cell, tag) of the storage order.
    fn agree_on_failure(&mut self, local: Option<(usize, RunError)>) -> Result<(), RunError> {
        let Some(dec) = self.decomposition.as_mut() else {
            return local.map_or(Ok(()), |(_, e)| Err(e));
        };
        let mine = match &local {
            None => vec![],
            Some((i, e)) => {
                let (kind, d, limit) = match e {
                    RunError::NonFinite { .. } => (0.0, 0.0, 0.0),
                    RunError::TooFast {
                        displacement, limit, ..
                    } => (1.0, *displacement, *limit),
                };
                let (step, tag) = match e {
                    RunError::NonFinite { step, tag } | RunError::TooFast { step, tag, .. } => (*step, *tag),
                };
                vec![
                    self.cells.cell_holding(*i) as f64,
                    tag as f64,
                    kind,
                    d,
                    limit,
                    step as f64,
                ]
            }
        };
        let all = dec.all_gather(mine);
        let first = all
            .iter()
            .filter(|w| !w.is_empty())
            .min_by(|a, b| (a[0], a[1]).partial_cmp(&(b[0], b[1])).unwrap());
        match first {
            None => Ok(()),
            Some(w) => Err(if w[2] == 0.0 {
                RunError::NonFinite {
                    step: w[5] as u64,
                    tag: w[1] as u32,
                }
            } else {
                RunError::TooFast {
                    step: w[5] as u64,
                    tag: w[1] as u32,
                    displacement: w[3],
                    limit: w[4],
                }
            }),
        }
    }

    /// Evaluate forces at the current positions, with the predicted velocities
    /// `v + h F/m` (and spins) in the friction when `predict` is `Some(h)`.
    fn evaluate_forces_predicted(&mut self, step: u64, want_virial: bool, predict: Option<f64>) {
        // The evaluation overwrites the forces and torques; only the prediction reads
        // them before that.
        self.sort_by_cell_keeping(predict.is_some());
        let t0 = Instant::now();
        match predict {
            Some(h) => self.predict(h),
            None => {
                self.predicted_velocities.clear();
                self.predicted_spins.clear();
            }
        }
        self.timings.integration += t0.elapsed();
        let t1 = Instant::now();
        self.size_particle_stress(want_virial);
        let predicted = !self.predicted_velocities.is_empty();
        let input = ForceInput {
            model: &self.model,
            sim_box: &self.sim_box,
            cells: &self.cells,
            velocities: if predicted {
                &self.predicted_velocities
            } else {
                &self.particles.velocities
            },
            spins: if predicted {
                &self.predicted_spins
            } else {
                &self.particles.spins
            },
            noise: self.noise(step, 0),
            conservative_only: self.settings.integrator.conservative_only(),
        };
        let stress = (want_virial && self.stress_wanted).then_some(&mut self.particle_stress[..]);
        let exact = compute_forces_exact(
            &input,
            &self.particles,
            &mut self.forces,
            (&mut self.torques, self.zero_torques),
            want_virial,
            stress,
            self.decomposition.as_mut(),
            Isa::detect(),
        );
        // Zeroed, or zero already; and central pairs exert no torque.
        self.zero_torques = self.decomposition.is_none() && self.model.central();
        self.virial = self.total_virial(exact);
        if !self.external.is_none() {
            let ly = self.sim_box.lengths[1];
            let (ext, p) = (&self.external, &self.particles);
            self.forces.par_chunks_mut(CHUNK).enumerate().for_each(|(c, fs)| {
                for (k, f) in fs.iter_mut().enumerate() {
                    let i = c * CHUNK + k;
                    *f += ext.on(p.types[i] as usize, p.positions[i][1], ly);
                }
            });
        }
        self.timings.forces += t1.elapsed();
    }

    /// Evaluate forces at the current positions with the actual velocities.
    fn evaluate_forces(&mut self, step: u64, want_virial: bool) {
        self.evaluate_forces_predicted(step, want_virial, None);
    }

    /// Advance one step; compute the virial of the new forces if `want_virial`.
    pub fn step(&mut self, want_virial: bool) -> Result<(), RunError> {
        self.step_holding(want_virial, false)
    }

    /// [`Simulation::step`]; and if `hold` (for a step after which nothing reads the
    /// state), with the DPD velocity-Verlet integrator the step's closing half-kick
    /// (`v += dt/2 F/m`, `ω += dt/2 N/I`) and its check that every number is finite
    /// are held back: the next step applies them in its first pass
    /// over the particles, before its own opening half-kick and drift, with the same
    /// operations in the same order (one pass over the particles fewer per step, the
    /// same results to the bit). Until then the velocities and spins are half a kick
    /// short: a step or [`Simulation::settle`] must come before anything reads the
    /// state ([`Simulation::thermo`], [`Simulation::snapshot`] and the others that
    /// read it panic while a kick is held). A failure of the held check is reported
    /// by the call that applies it, with the held step's number. Until then, too,
    /// the image counters are kept by tag, where the sorts need not move them
    /// (`particles.images` is stale until the settle puts them back).
    pub fn step_holding(&mut self, want_virial: bool, hold: bool) -> Result<(), RunError> {
        self.stress_live = want_virial && self.stress_wanted;
        if self.stress_live {
            self.particle_stress.clear();
            self.particle_stress.resize(self.particles.len(), [[0.0; 3]; 3]);
        }
        let done = match self.settings.integrator {
            Integrator::DpdVelocityVerlet { lambda } => {
                if hold {
                    self.hold_images();
                }
                self.dpd_velocity_verlet(lambda, want_virial, hold)
            }
            Integrator::PairSplit { order, substeps } => {
                self.settle()?;
                self.pair_split(order, substeps.max(1), want_virial)
            }
        };
        if done.is_err() {
            // A failed step leaves a state to report on, not one to continue.
            self.release_images();
        }
        done
    }

    /// Apply the closing half-kick that [`Simulation::step_holding`] held back, if
    /// there is one, and check the state.
    pub fn settle(&mut self) -> Result<(), RunError> {
        self.release_images();
        match self.held_kick.take() {
            Some(h) => {
                let t0 = Instant::now();
                let checked = self.kick_checked(h);
                self.timings.integration += t0.elapsed();
                checked
            }
            None => Ok(()),
        }
    }

    /// Whether [`Simulation::step_holding`] holds back a closing half-kick.
    pub fn holds_kick(&self) -> bool {
        self.held_kick.is_some()
    }

    /// Panic if a kick is held: `what` would read or change a state that is half a
    /// kick short.
    pub(crate) fn assert_settled(&self, what: &str) {
        assert!(
            self.held_kick.is_none() && !self.images_held,
            "{what} while a closing half-kick is held back: call Simulation::settle first"
        );
    }

    /// Keep the image counters by tag until [`Simulation::settle`] (`images_held`),
    /// unless the run is split between processes (each holds some of the tags).
    fn hold_images(&mut self) {
        if self.images_held || self.decomposition.is_some() {
            return;
        }
        let p = &self.particles;
        let by_tag = &mut self.sort.images;
        // Every slot is written below: the tags are a permutation of 0..N (checked
        // where they come in).
        by_tag.resize(p.len(), [0; 3]);
        for (image, &t) in p.images.iter().zip(&p.tags) {
            by_tag[t as usize] = *image;
        }
        self.images_held = true;
    }

    /// Put the image counters held by tag back into `particles.images`.
    fn release_images(&mut self) {
        if !self.images_held {
            return;
        }
        let by_tag = &self.sort.images;
        let p = &mut self.particles;
        for (image, &t) in p.images.iter_mut().zip(&p.tags) {
            *image = by_tag[t as usize];
        }
        self.images_held = false;
    }

    /// Advance `n` steps, computing the virial on the last (each closing kick but the
    /// last held for the next step's first pass: [`Simulation::step_holding`]).
    pub fn run(&mut self, n: u64) -> Result<(), RunError> {
        for k in 0..n {
            let last = k + 1 == n;
            self.step_holding(last, !last)?;
        }
        Ok(())
    }

    fn dpd_velocity_verlet(&mut self, lambda: f64, want_virial: bool, hold: bool) -> Result<(), RunError> {
        let dt = self.settings.timestep;
        let t0 = Instant::now();
        let held = self.held_kick.take();
        self.drift(held, Some(0.5 * dt), dt)?;
        self.timings.integration += t0.elapsed();
        self.step += 1;
        self.sync_position_time();
        // The prediction is made after the sort by cell, in the new storage order.
        let predict = (lambda != 0.5).then_some((lambda - 0.5) * dt);
        self.evaluate_forces_predicted(self.step, want_virial, predict);
        self.held_kick = Some(0.5 * dt);
        if hold {
            Ok(())
        } else {
            self.settle()
        }
    }

    fn pair_split(&mut self, order: SplitOrder, substeps: u32, want_virial: bool) -> Result<(), RunError> {
        let dt = self.settings.timestep;
        let next = self.step + 1;
        self.predicted_velocities.clear();
        self.predicted_spins.clear();
        let mut friction = match order {
            SplitOrder::Before => self.sweep(dt, next, 1, want_virial, 1.0),
            SplitOrder::Symmetric => self.sweep(0.5 * dt, next, 1, want_virial, 0.5),
            SplitOrder::Middle => None,
        };
        if order == SplitOrder::Middle {
            let t0 = Instant::now();
            self.drift(None, Some(0.5 * dt), 0.5 * dt)?;
            self.timings.integration += t0.elapsed();
            friction = self.sweep(dt, next, 1, want_virial, 1.0);
            let t = Instant::now();
            self.drift(None, None, 0.5 * dt)?;
            self.timings.integration += t.elapsed();
            self.evaluate_forces(next, want_virial);
            let t2 = Instant::now();
            self.kick(0.5 * dt);
            self.timings.integration += t2.elapsed();
        } else {
            // `substeps` velocity-Verlet steps of the conservative force, each of h.
            let h = dt / substeps as f64;
            for k in 0..substeps {
                let t0 = Instant::now();
                self.drift(None, Some(0.5 * h), h)?;
                self.timings.integration += t0.elapsed();
                self.evaluate_forces(next, want_virial && k + 1 == substeps);
                let t2 = Instant::now();
                self.kick(0.5 * h);
                self.timings.integration += t2.elapsed();
            }
        }
        self.step = next;
        self.sync_position_time();
        if order == SplitOrder::Symmetric {
            let second = self.sweep(0.5 * dt, next, 2, want_virial, 0.5);
            if let (Some(a), Some(b)) = (friction.as_mut(), second) {
                // Each half reports Σ r J / (dt/2); the step's mean is their average.
                for x in 0..3 {
                    for y in 0..3 {
                        a.dissipative[x][y] = 0.5 * (a.dissipative[x][y] + b.dissipative[x][y]);
                        a.random[x][y] = 0.5 * (a.random[x][y] + b.random[x][y]);
                    }
                }
            }
        }
        if let (Some(v), Some(f)) = (self.virial.as_mut(), friction) {
            v.dissipative = f.dissipative;
            v.random = f.random;
        }
        self.check_finite()
    }

    /// A pair sweep over h; its impulse virial enters the per-particle stress with
    /// `weight` (the two half sweeps of the symmetric order are averaged).
    fn sweep(&mut self, h: f64, step: u64, stage: u8, want_virial: bool, weight: f64) -> Option<Virial> {
        self.sort_by_cell();
        self.size_particle_stress(want_virial);
        let t0 = Instant::now();
        let ctx = crate::integrate::sweep::SweepContext {
            model: &self.model,
            sim_box: &self.sim_box,
            inv_mass: &self.inv_mass,
            inv_inertia: &self.inv_inertia,
            seed: self.settings.seed,
        };
        let v = crate::integrate::sweep::sweep(
            &ctx,
            &self.cells,
            &mut self.particles,
            crate::integrate::sweep::Sweep { h, step, stage },
            want_virial,
            (want_virial && self.stress_wanted).then_some((&mut self.particle_stress[..], weight)),
            self.decomposition.as_mut(),
        );
        let v = self.total_virial(v);
        self.timings.forces += t0.elapsed();
        v
    }

    /// At a step boundary the positions are at `step · dt` exactly (no sum of
    /// sub-steps), so that a resumed run sees the same shear displacement.
    fn sync_position_time(&mut self) {
        self.position_time = self.step as f64 * self.settings.timestep;
        let before = self.sim_box.shear_offset;
        self.sim_box.set_shear_time(self.position_time);
        if self.sim_box.shear_offset != before {
            // The cell list carries the displacement: rebuild it (a re-sort of
            // unmoved particles leaves their order as it is).
            self.cells_current = false;
        }
    }

    /// `v += h F/m`, `ω += h N/I`.
    fn kick(&mut self, h: f64) {
        let kick = Kick::<D>::new(h, &self.inv_mass, &self.inv_inertia, &self.forces, &self.torques);
        let types = &self.particles.types;
        self.particles
            .velocities
            .par_chunks_mut(CHUNK)
            .zip(self.particles.spins.par_chunks_mut(CHUNK))
            .enumerate()
            .for_each(|(c, (vs, ws))| kick.chunk(c * CHUNK, types, vs, ws));
    }

    /// [`Simulation::kick`], then [`Simulation::check_finite`] in the same pass over
    /// the particles (a pass over every velocity and spin fewer).
    fn kick_checked(&mut self, h: f64) -> Result<(), RunError> {
        let kick = Kick::<D>::new(h, &self.inv_mass, &self.inv_inertia, &self.forces, &self.torques);
        let types = &self.particles.types;
        let xs = &self.particles.positions;
        let dec = self.decomposition.as_ref();
        let check_spins = !self.still_spins;
        let bad: Vec<Option<usize>> = self
            .particles
            .velocities
            .par_chunks_mut(CHUNK)
            .zip(self.particles.spins.par_chunks_mut(CHUNK))
            .enumerate()
            .map(|(c, (vs, ws))| {
                let first = c * CHUNK;
                kick.chunk(first, types, vs, ws);
                let ws = check_spins.then_some(&*ws);
                first_not_finite::<D>(first, &xs[first..first + vs.len()], vs, ws, dec)
            })
            .collect();
        let bad = bad.into_iter().flatten().next();
        self.report_not_finite(bad)
    }

    /// `r += h v`, wrapping into the box, after the kick `kick` if there is one; fails
    /// if a particle moves too far. Before those, in the same pass over the particles,
    /// the last step's closing kick `held` if there is one and the check of that
    /// step's state (of [`Simulation::kick_checked`]), whose failure comes first.
    fn drift(&mut self, held: Option<f64>, kick: Option<f64>, h: f64) -> Result<(), RunError> {
        self.cells_current = false;
        self.position_time += h;
        self.sim_box.set_shear_time(self.position_time);
        let sim_box = &self.sim_box;
        let limit = self.model.min_cutoff;
        let limit2 = limit * limit;
        let p = &mut self.particles;
        let kick_of = |h| Kick::<D>::new(h, &self.inv_mass, &self.inv_inertia, &self.forces, &self.torques);
        let (held_kick, kick) = (held.map(kick_of), kick.map(kick_of));
        let types = &p.types;
        let dec = self.decomposition.as_ref();
        let check_spins = !self.still_spins;
        let plain = !sim_box.is_sheared() && dec.is_none();
        let too_far = |d2: f64| d2 > limit2 || d2.is_nan();
        // Coordinates below the first or at or past the second are wrapped along the
        // periodic axes (an infinite one along an open axis is let through to `wrap`,
        // which leaves it). The bounds are chosen here, once per pass: chosen inside
        // `SimBox::wrap` at every call, they made the pass slower.
        let (lower, upper): ([f64; 3], [f64; 3]) = {
            let periodic = |a: usize| a < D::D && sim_box.periodic[a];
            (
                std::array::from_fn(|a| if periodic(a) { 0.0 } else { f64::NEG_INFINITY }),
                std::array::from_fn(|a| if periodic(a) { sim_box.lengths[a] } else { f64::INFINITY }),
            )
        };
        // The image counters are not read here: each chunk lists the particles that
        // wrapped, with the change of their counters, for after the pass (a few in a
        // thousand a step), so that the pass leaves the counters' array alone.
        let passes = p
            .positions
            .par_chunks_mut(CHUNK)
            .zip(p.velocities.par_chunks_mut(CHUNK))
            .zip(p.spins.par_chunks_mut(CHUNK))
            .enumerate()
            .map(|(c, ((xs, vs), ws))| {
                let first = c * CHUNK;
                let bad = held_kick.as_ref().and_then(|held| {
                    held.chunk(first, types, vs, ws);
                    first_not_finite::<D>(first, xs, vs, check_spins.then_some(&*ws), dec)
                });
                if let Some(kick) = &kick {
                    kick.chunk(first, types, vs, ws);
                }
                let mut worst: Option<(usize, f64)> = None;
                let mut wrapped = Vec::new();
                // Without shear or a split, and with no particle of the chunk too fast:
                // the drift over the components one after another (it vectorises),
                // then each position wrapped. The same operations as the loop below.
                let far = || {
                    vs.iter().fold(false, |any, &v| {
                        let dx = v * h;
                        any | too_far(dx.dot(dx))
                    })
                };
                if plain && !far() {
                    for (x, &v) in D::flat_mut(xs).iter_mut().zip(D::flat(vs)) {
                        *x += v * h;
                    }
                    for (k, x) in xs.iter_mut().enumerate() {
                        // Outside the box along some axis (a test with no branch per
                        // axis): then wrapped, as `wrap` tests each axis again.
                        let out = (0..D::D).fold(false, |o, a| o | (x[a] < lower[a]) | (x[a] >= upper[a]));
                        if out {
                            let mut change = [0; 3];
                            sim_box.wrap(x, &mut change);
                            if change != [0; 3] {
                                wrapped.push((c * CHUNK + k, change));
                            }
                        }
                    }
                    return (bad, worst, wrapped);
                }
                for k in 0..xs.len() {
                    let dx = vs[k] * h;
                    let d2 = dx.dot(dx);
                    if too_far(d2) && worst.is_none() && dec.is_none_or(|d| d.owns(c * CHUNK + k)) {
                        worst = Some((c * CHUNK + k, d2));
                    }
                    xs[k] += dx;
                    let mut change = [0; 3];
                    sim_box.wrap_sheared(&mut xs[k], &mut vs[k], &mut change);
                    if change != [0; 3] {
                        wrapped.push((c * CHUNK + k, change));
                    }
                }
                (bad, worst, wrapped)
            })
            .collect::<Vec<_>>();
        // The counters of the particles that wrapped, where they are held.
        let held_by_tag = self.images_held;
        for (k, change) in passes.iter().flat_map(|(_, _, w)| w) {
            let image = if held_by_tag {
                &mut self.sort.images[self.particles.tags[*k] as usize]
            } else {
                &mut self.particles.images[*k]
            };
            for a in 0..3 {
                image[a] += change[a];
            }
        }
        if held.is_some() {
            // The held step's failure (its number is still `self.step`).
            let bad = passes.iter().find_map(|&(bad, _, _)| bad);
            self.report_not_finite(bad)?;
        }
        let p = &self.particles;
        let worst = passes.iter().find_map(|&(_, worst, _)| worst);
        let failure = worst.map(|(i, d2)| {
            let tag = p.tags[i];
            let e = if !d2.is_finite() {
                RunError::NonFinite {
                    step: self.step + 1,
                    tag,
                }
            } else {
                RunError::TooFast {
                    step: self.step + 1,
                    tag,
                    displacement: d2.sqrt(),
                    limit,
                }
            };
            (i, e)
        });
        self.agree_on_failure(failure)
    }

    fn predict(&mut self, h: f64) {
        let p = &self.particles;
        self.predicted_velocities.clear();
        self.predicted_spins.clear();
        for i in 0..p.len() {
            let t = p.types[i] as usize;
            self.predicted_velocities
                .push(p.velocities[i] + self.forces[i] * (h * self.inv_mass[t]));
            self.predicted_spins
                .push(p.spins[i] + self.torques[i] * (h * self.inv_inertia[t]));
        }
    }

    /// Fail if a position, velocity or spin is not finite: at the first such particle
    /// (of those this process owns).
    fn check_finite(&mut self) -> Result<(), RunError> {
        let p = &self.particles;
        let n = p.len();
        let dec = self.decomposition.as_ref();
        let check_spins = !self.still_spins;
        let bad = (0..n.div_ceil(CHUNK)).into_par_iter().find_map_first(|c| {
            let r = c * CHUNK..((c + 1) * CHUNK).min(n);
            first_not_finite::<D>(
                c * CHUNK,
                &p.positions[r.clone()],
                &p.velocities[r.clone()],
                check_spins.then_some(&p.spins[r]),
                dec,
            )
        });
        self.report_not_finite(bad)
    }

    /// The failure of the check that every number is finite, at particle `bad` if
    /// there is one, agreed between the ranks of a split run.
    fn report_not_finite(&mut self, bad: Option<usize>) -> Result<(), RunError> {
        let failure = bad.map(|i| {
            (
                i,
                RunError::NonFinite {
                    step: self.step,
                    tag: self.particles.tags[i],
                },
            )
        });
        self.agree_on_failure(failure)
    }
}

/// A kick `v += h F/m`, `ω += h N/I` (of the non-frozen types), applied chunk by
/// chunk.
struct Kick<'a, D: Dim> {
    h: f64,
    inv_mass: &'a [f64],
    inv_inertia: &'a [f64],
    forces: &'a [D::Vector],
    torques: &'a [D::Spin],
}

impl<'a, D: Dim> Kick<'a, D> {
    fn new(
        h: f64,
        inv_mass: &'a [f64],
        inv_inertia: &'a [f64],
        forces: &'a [D::Vector],
        torques: &'a [D::Spin],
    ) -> Self {
        Kick {
            h,
            inv_mass,
            inv_inertia,
            forces,
            torques,
        }
    }

    /// Kick the particles `first..first + vs.len()`, whose velocities and spins are
    /// `vs` and `ws`, of the types `types[first..]`.
    #[inline(always)]
    fn chunk(&self, first: usize, types: &[u32], vs: &mut [D::Vector], ws: &mut [D::Spin]) {
        let n = vs.len();
        let (types, forces, torques) = (
            &types[first..first + n],
            &self.forces[first..first + n],
            &self.torques[first..first + n],
        );
        if let [inv_mass] = *self.inv_mass {
            // One type: the same product and sum for each component, over the
            // components one after another (the loops vectorise).
            let s = self.h * inv_mass;
            for (v, &f) in D::flat_mut(vs).iter_mut().zip(D::flat(forces)) {
                *v += f * s;
            }
            if self.inv_inertia[0] != 0.0 {
                let s = self.h * self.inv_inertia[0];
                for (w, &t) in D::flat_spins_mut(&mut ws[..n]).iter_mut().zip(D::flat_spins(torques)) {
                    *w += t * s;
                }
            }
            return;
        }
        for k in 0..n {
            let t = types[k] as usize;
            vs[k] += forces[k] * (self.h * self.inv_mass[t]);
            if self.inv_inertia[t] != 0.0 {
                ws[k] += torques[k] * (self.h * self.inv_inertia[t]);
            }
        }
    }
}

/// The first particle of a chunk (the positions `xs`, velocities `vs` and spins `ws`
/// of the particles from `first` on; no spins where they are still, +0 by
/// construction) that this process owns with a number that is not finite. First the
/// common case, every number finite, which a test with no branch per number shows (it
/// vectorises, where a test of each particle in turn does not); only if it fails, the
/// particles in turn.
fn first_not_finite<D: Dim>(
    first: usize,
    xs: &[D::Vector],
    vs: &[D::Vector],
    ws: Option<&[D::Spin]>,
    dec: Option<&Decomposition>,
) -> Option<usize> {
    if all_finite(D::flat(xs)) && all_finite(D::flat(vs)) && ws.is_none_or(|ws| all_finite(D::flat_spins(ws))) {
        return None;
    }
    (0..xs.len())
        .find(|&k| {
            !(vs[k].is_finite() && ws.is_none_or(|ws| ws[k].is_finite()) && xs[k].is_finite())
                && dec.is_none_or(|d| d.owns(first + k))
        })
        .map(|k| first + k)
}

/// Whether every number of `x` is finite: none has the exponent of an infinity or a
/// NaN (a test with no branch per number).
fn all_finite(x: &[f64]) -> bool {
    const EXPONENT: u64 = 0x7ff0_0000_0000_0000;
    x.iter()
        .fold(0, |any, v| any | u64::from(v.to_bits() & EXPONENT == EXPONENT))
        == 0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Vect, D3};

    #[test]
    fn all_finite_tells_infinities_and_nans_from_every_finite_number() {
        let finite = [0.0, -0.0, 1.0, -3.5, f64::MAX, f64::MIN, f64::MIN_POSITIVE, 5e-324];
        assert!(all_finite(&finite));
        assert!(all_finite(&[]));
        for odd in [
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            -f64::NAN,
            f64::from_bits(0x7ff0_0000_0000_0001),
        ] {
            for at in 0..finite.len() {
                let mut x = finite.to_vec();
                x[at] = odd;
                assert!(!all_finite(&x), "{odd} at {at}");
            }
        }
    }

    /// A kick of a one-type system (over the components, vectorised) gives the bits
    /// of the kick particle by particle that systems of several types take: here the
    /// same type twice, so that the general form runs on the same numbers.
    #[test]
    fn a_one_type_kick_is_the_kick_particle_by_particle() {
        let n = 37;
        let rng = crate::rng::Rng::new(5, crate::rng::Stream::InitialVelocities);
        let mut k = 0;
        let mut vector = || {
            k += 1;
            let g = rng.particle_normals(0, 0, 0, k);
            Vect([g[0], 1e3 * g[1], 1e-3 * g[2]])
        };
        let forces: Vec<Vect<3>> = (0..n).map(|_| vector()).collect();
        let torques: Vec<Vect<3>> = (0..n).map(|_| vector()).collect();
        let velocities: Vec<Vect<3>> = (0..n).map(|_| vector()).collect();
        let spins: Vec<Vect<3>> = (0..n).map(|_| vector()).collect();
        let types = vec![0u32; n + 5];
        for inertia in [0.0, 1.0 / 0.37] {
            let (inv_mass, inv_inertia) = ([1.0 / 1.7], [inertia]);
            let one = Kick::<D3>::new(0.013, &inv_mass, &inv_inertia, &forces, &torques);
            let (mass2, inertia2) = ([inv_mass[0]; 2], [inertia; 2]);
            let general = Kick::<D3>::new(0.013, &mass2, &inertia2, &forces, &torques);
            for first in [0, 3] {
                let m = n - first;
                let (mut v1, mut w1) = (velocities[..m].to_vec(), spins[..m].to_vec());
                let (mut v2, mut w2) = (v1.clone(), w1.clone());
                one.chunk(first, &types, &mut v1, &mut w1);
                general.chunk(first, &types, &mut v2, &mut w2);
                let bits = |v: &[Vect<3>]| D3::flat(v).iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&v1), bits(&v2), "velocities, inertia {inertia}, from {first}");
                assert_eq!(bits(&w1), bits(&w2), "spins, inertia {inertia}, from {first}");
                assert_ne!(bits(&v1), bits(&velocities[..m]), "the kick changed the velocities");
                assert_eq!(
                    inertia == 0.0,
                    bits(&w1) == bits(&spins[..m]),
                    "spins kicked unless frozen"
                );
            }
        }
    }

    fn spinning_settings(lambda: f64) -> Settings {
        Settings {
            timestep: 0.02,
            integrator: Integrator::DpdVelocityVerlet { lambda },
            noise_form: NoiseForm::Projected,
            seed: 11,
        }
    }

    /// Steps whose closing kicks are held back and applied in the next step's first
    /// pass (and whose image counters are kept by tag meanwhile) give the same states
    /// to the bit as steps that apply them at once: with spins, λ ≠ 1/2, shear (whose
    /// boundary the particles cross) and an external force, settled midway and at the
    /// end.
    #[test]
    fn held_kicks_give_the_same_steps_to_the_bit() {
        for lambda in [0.5, 0.65] {
            let model = crate::forces::tests::model(3, 4.5, 1.0);
            let b = SimBox::<D3>::new(Vect([6.0, 6.0, 6.0]), [true; 3]).sheared(0.3);
            let p = random_particles(&model, &b, &[300, 348], 5);
            let external = ExternalForces {
                per_type: vec![Vect([0.0, 0.0, 0.2]), Vect([0.0, 0.0, 0.0])],
                poiseuille: 0.0,
            };
            let mut start = Simulation::new(model, b, p, spinning_settings(lambda));
            start.set_external_forces(external);
            let mut plain = Simulation::from_snapshot(
                start.model.clone(),
                start.sim_box.clone(),
                start.snapshot(),
                start.settings,
            );
            plain.set_external_forces_from_now(start.external.clone());
            let mut held = start;
            for k in 0..9 {
                let virial = k % 4 == 3;
                plain.step(virial).unwrap();
                if k == 4 || k == 8 {
                    held.step(virial).unwrap();
                } else {
                    held.step_holding(virial, true).unwrap();
                    assert!(held.holds_kick());
                    if k == 2 {
                        held.settle().unwrap();
                    }
                }
                if !held.holds_kick() {
                    let (h, q) = (held.snapshot(), plain.snapshot());
                    let what = format!("λ = {lambda}, step {k}");
                    assert_eq!(h.particles.positions, q.particles.positions, "{what}");
                    assert_eq!(h.particles.velocities, q.particles.velocities, "{what}");
                    assert_eq!(h.particles.spins, q.particles.spins, "{what}");
                    assert_eq!(h.particles.images, q.particles.images, "{what}");
                    assert_eq!(h.particles.tags, q.particles.tags, "{what}");
                    assert_eq!((h.forces, h.torques), (q.forces, q.torques), "{what}");
                    assert_eq!(held.thermo(), plain.thermo());
                }
            }
            assert!(!held.holds_kick());
        }
    }

    /// With every spin frozen at zero, the steps that leave the spins in place in the
    /// sort, skip their check, and keep the torques' zeros instead of zeroing them
    /// give the same states to the bit as steps that do all of it: central and
    /// non-central friction, both integrators, λ ≠ 1/2, shear.
    #[test]
    fn still_spins_and_zero_torques_change_no_bit() {
        let integrators = [
            Integrator::DpdVelocityVerlet { lambda: 0.5 },
            Integrator::DpdVelocityVerlet { lambda: 0.65 },
            Integrator::PairSplit {
                order: SplitOrder::Symmetric,
                substeps: 1,
            },
            Integrator::PairSplit {
                order: SplitOrder::Middle,
                substeps: 1,
            },
        ];
        for gamma_perp in [0.0, 4.5] {
            for integrator in integrators {
                let mut model = crate::forces::tests::model(3, gamma_perp, 1.0);
                for t in &mut model.types {
                    t.inertia = None;
                }
                let b = SimBox::<D3>::new(Vect([6.0, 6.0, 6.0]), [true; 3]).sheared(0.3);
                let p = random_particles(&model, &b, &[300, 348], 5);
                let settings = Settings {
                    integrator,
                    ..spinning_settings(0.5)
                };
                let mut fast = Simulation::new(model, b, p, settings);
                let mut full =
                    Simulation::from_snapshot(fast.model.clone(), fast.sim_box.clone(), fast.snapshot(), fast.settings);
                assert!(fast.still_spins, "frozen spins at zero are still");
                for k in 0..12 {
                    full.still_spins = false;
                    full.zero_torques = false;
                    let virial = k % 4 == 3;
                    fast.step(virial).unwrap();
                    full.step(virial).unwrap();
                    let what = format!("γ⊥ = {gamma_perp}, {integrator:?}, step {k}");
                    // The paths this test is about are taken.
                    assert!(fast.still_spins, "{what}");
                    assert_eq!(fast.zero_torques, gamma_perp == 0.0, "{what}");
                    let (f, q) = (fast.snapshot(), full.snapshot());
                    let bits = |v: &[Vect<3>]| D3::flat(v).iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    let (a, b) = (&f.particles, &q.particles);
                    for (x, y) in [
                        (&a.positions, &b.positions),
                        (&a.velocities, &b.velocities),
                        (&a.spins, &b.spins),
                        (&f.forces, &q.forces),
                        (&f.torques, &q.torques),
                    ] {
                        assert_eq!(bits(x), bits(y), "{what}");
                    }
                    assert_eq!((&a.types, &a.tags, &a.images), (&b.types, &b.tags, &b.images), "{what}");
                    assert!(spins_are_zero::<D3>(&f.particles.spins), "{what}");
                    // (Debug: the spin temperature of no spins is NaN, which equals nothing.)
                    assert_eq!(format!("{:?}", fast.thermo()), format!("{:?}", full.thermo()), "{what}");
                }
                assert!(fast.sorts > 10, "the particles were sorted again and again");
            }
        }
    }

    /// A holding step that fails gives back a state to report on: the image counters
    /// it kept by tag are back in place, and the particle that moved too far has
    /// wrapped with its counter changed, as in a step that does not hold.
    #[test]
    fn a_failed_holding_step_puts_the_images_back() {
        let model = crate::forces::tests::model(3, 4.5, 1.0);
        let b = SimBox::<D3>::new(Vect([6.0, 6.0, 6.0]), [true; 3]);
        let p = random_particles(&model, &b, &[100, 100], 7);
        let [held, plain] = [true, false].map(|hold| {
            let mut sim = Simulation::new(model.clone(), b.clone(), p.clone(), spinning_settings(0.5));
            sim.step_holding(false, hold).unwrap();
            sim.settle().unwrap();
            // Across the box and a half along x in one step: too fast, and it wraps.
            let i = sim.particles.tags.iter().position(|&t| t == 17).unwrap();
            let before = sim.particles.images[i][0];
            sim.particles.velocities[i] = Vect([9.0 / 0.02, 0.0, 0.0]);
            sim.recompute_forces();
            let failed = sim.step_holding(false, hold);
            assert!(matches!(failed, Err(RunError::TooFast { tag: 17, .. })), "{failed:?}");
            assert!(!sim.images_held);
            let s = sim.snapshot();
            let i = s.particles.tags.iter().position(|&t| t == 17).unwrap();
            let crossed = s.particles.images[i][0] - before;
            assert!(crossed == 1 || crossed == 2, "crossed {crossed} times");
            s.particles.images
        });
        assert_eq!(held, plain);
    }

    /// Reading the state while a kick is held back is a mistake that panics, not a
    /// state half a kick short.
    #[test]
    #[should_panic(expected = "held back")]
    fn reading_a_state_with_a_held_kick_panics() {
        let model = crate::forces::tests::model(3, 4.5, 1.0);
        let b = SimBox::<D3>::new(Vect([5.0, 5.0, 5.0]), [true; 3]);
        let p = random_particles(&model, &b, &[200, 175], 2);
        let mut sim = Simulation::new(model, b, p, spinning_settings(0.5));
        sim.step_holding(false, true).unwrap();
        let _ = sim.thermo();
    }

    /// The first particle in storage order with a number that is not finite is the one
    /// reported, wherever it lies among the chunks.
    #[test]
    fn the_first_particle_that_is_not_finite_is_reported() {
        let model = crate::forces::tests::model(3, 4.5, 1.0);
        let b = SimBox::<D3>::new(Vect([8.0, 8.0, 8.0]), [true; 3]);
        let n = 1536;
        assert!(n > 2 * CHUNK);
        let p = random_particles(&model, &b, &[n / 2, n / 2], 3);
        let settings = Settings {
            timestep: 0.01,
            integrator: Integrator::DpdVelocityVerlet { lambda: 0.5 },
            noise_form: NoiseForm::Projected,
            seed: 3,
        };
        let mut sim = Simulation::new(model, b, p, settings);
        let tags = sim.particles.tags.clone();
        let mut reported = |bad: &[(usize, usize, f64)]| {
            let kept = sim.particles.clone();
            for &(i, what, x) in bad {
                match what {
                    0 => sim.particles.positions[i][2] = x,
                    1 => sim.particles.velocities[i][1] = x,
                    _ => sim.particles.spins[i][0] = x,
                }
            }
            let tag_of = |r: Result<(), RunError>| match r {
                Ok(()) => None,
                Err(RunError::NonFinite { tag, .. }) => Some(tag),
                Err(e) => panic!("{e}"),
            };
            let got = tag_of(sim.check_finite());
            // The check in the pass of the closing kick (of nothing: the forces are
            // finite) reports the same particle.
            assert!(sim.forces.iter().all(|f| f.is_finite()));
            assert_eq!(tag_of(sim.kick_checked(0.0)), got, "{bad:?}");
            // And so does the check of a held kick in the next step's first pass,
            // before the failure of the drift it also makes.
            assert_eq!(tag_of(sim.drift(Some(0.0), Some(0.0), 0.0)), got, "{bad:?}");
            sim.particles = kept;
            got
        };
        let tag = |i: usize| Some(tags[i]);
        assert_eq!(reported(&[]), None);
        assert_eq!(reported(&[(700, 2, f64::NAN)]), tag(700));
        assert_eq!(
            reported(&[(n - 1, 1, f64::INFINITY), (CHUNK + 3, 0, f64::NAN)]),
            tag(CHUNK + 3)
        );
        assert_eq!(
            reported(&[(CHUNK + 9, 2, f64::NAN), (CHUNK + 4, 1, -f64::INFINITY)]),
            tag(CHUNK + 4)
        );
        assert_eq!(
            reported(&[(2 * CHUNK, 0, f64::NAN), (CHUNK - 1, 2, f64::INFINITY)]),
            tag(CHUNK - 1)
        );
    }
}
