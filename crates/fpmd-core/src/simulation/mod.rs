//! A simulation: state, model, neighbour list and integrator, stepped in time.
//!
//! The integrators ([`crate::integrate`]) step it through the operations it implements
//! in `stages.rs`.
//!
//! Between steps whose state nobody reads, [`Simulation::step_holding`] leaves a
//! step's closing kick to the next step, whose first pass over the particles then
//! applies both half-kicks and the drift: the same numbers, one pass fewer.

use crate::bodies::Bodies;
use crate::boundary::SimBox;
use crate::domain::{Carried, Decomposition};
use crate::exact::ExactVirial;
use crate::forces::bonds::Bonds;
use crate::forces::term::ExternalForces;
use crate::forces::term::ForceTerm;
use crate::forces::{compute_forces_exact, ForceInput};
use crate::integrate::{Integrator, RunError};
use crate::math::{Dim, VectorOps};
use crate::model::{Model, NoiseForm, NoiseSource};
use crate::neighbor::scan::Isa;
use crate::neighbor::{CellList, GridSpan};
use crate::rng::{Rng, Stream};
use crate::solid::Solid;
use crate::state::SortBuffers;
use crate::state::{permute, spins_are_zero, Leave, Particles};
use crate::threads::CHUNK;
use crate::virial::{Tensor, Virial};
use crate::walls::Walls;
use rayon::prelude::*;
use std::sync::Arc;
use std::time::{Duration, Instant};

mod stages;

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
    /// Where the simulated time is counted from.
    pub clock: Clock,
    /// The particles, in storage order.
    pub particles: Particles<D>,
    /// The forces of the last evaluation (they carry that step's noise).
    pub forces: Vec<D::Vector>,
    /// The torques of the last evaluation.
    pub torques: Vec<D::Spin>,
}

/// Where the simulated time is counted from: the step and the time of the last change
/// of the time step or of the shear rate, and the Lees–Edwards offset then. A run that
/// never changed them has the default, from step 0 at time 0: its time is `step · dt`
/// and its offset `γ̇ L_y t`, to the bit.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Clock {
    /// The step of the change.
    pub step: u64,
    /// The time then.
    pub time: f64,
    /// The Lees–Edwards offset then.
    pub shear_offset: f64,
}

impl Clock {
    /// The time at `step` (at or after the clock's step) with the time step `dt`.
    pub fn time_at(&self, step: u64, dt: f64) -> f64 {
        // The default clock adds +0 to a non-negative time: `step · dt` to the bit.
        self.time + (step - self.step) as f64 * dt
    }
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
    /// The force terms added to the pair forces and the external forces, in order.
    terms: Vec<Arc<dyn ForceTerm<D>>>,
    /// The solids (walls, bodies): each one of the terms too, with its bounce-back
    /// after each drift and, if it moves, its kicks and drifts.
    solids: Vec<Arc<dyn Solid<D>>>,
    /// The walls, if any (among the solids).
    walls: Option<Arc<Walls<D>>>,
    /// The rigid bodies, if any (among the solids).
    bodies: Option<Arc<Bodies<D>>>,
    /// The bonds and angles, if any: one of the terms, kept for the topology's readers.
    bonds: Option<Arc<Bonds>>,
    /// Whether steps that compute the virial also give each particle's share.
    stress_wanted: bool,
    /// Each particle's share of the virial (pairs and bonds) of the last step that
    /// computed it.
    particle_stress: Vec<Tensor>,
    /// The time of the current positions (differs from the step's time inside a step).
    position_time: f64,
    clock: Clock,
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
        sim.evaluate(0, true, None);
        sim
    }

    /// At step 0, the positions wrapped into the box; no forces yet.
    fn fresh(model: Model, sim_box: SimBox<D>, mut particles: Particles<D>, settings: Settings) -> Self {
        for (x, image) in particles.positions.iter_mut().zip(particles.images.iter_mut()) {
            sim_box.wrap(x, image);
        }
        let n = particles.len();
        let arrays = (vec![D::Vector::zero(); n], vec![D::Spin::zero(); n]);
        Self::bare(model, sim_box, particles, settings, (0, Clock::default()), arrays)
    }

    /// Continue exactly from a snapshot taken by [`Simulation::snapshot`].
    pub fn from_snapshot(model: Model, sim_box: SimBox<D>, snapshot: Snapshot<D>, settings: Settings) -> Self {
        let Snapshot {
            step,
            clock,
            particles,
            forces,
            torques,
        } = snapshot;
        // The snapshot's arrays themselves: zeroed arrays made only to be replaced by
        // them were written, so resident, at the peak of a resumed run (48 bytes per
        // particle in 3D).
        Self::bare(model, sim_box, particles, settings, (step, clock), (forces, torques))
    }

    /// A simulation at `step` with these forces and torques (a slot per particle).
    fn bare(
        model: Model,
        mut sim_box: SimBox<D>,
        particles: Particles<D>,
        settings: Settings,
        (step, clock): (u64, Clock),
        (forces, torques): (Vec<D::Vector>, Vec<D::Spin>),
    ) -> Self {
        let time = clock.time_at(step, settings.timestep);
        sim_box.set_shear_origin(clock.time, clock.shear_offset);
        sim_box.set_shear_time(time);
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
            terms: vec![],
            solids: vec![],
            walls: None,
            bodies: None,
            bonds: None,
            stress_wanted: false,
            particle_stress: vec![],
            position_time: time,
            clock,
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
        sim.evaluate(0, true, None);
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
        let mine = Carried {
            particles: &mut self.particles,
            forces: &mut self.forces,
            torques: &mut self.torques,
            stress: &mut self.particle_stress,
            with_stress,
        };
        let whole = dec.gather_whole(mine, &self.sim_box, self.model.max_cutoff)?;
        Some(Gathered {
            snapshot: Snapshot {
                step: self.step,
                clock: self.clock,
                particles: whole.particles,
                forces: whole.forces,
                torques: whole.torques,
            },
            particle_stress: whole.stress,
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
        m.terms = self.terms.clone();
        m.solids = self.solids.clone();
        m.walls = self.walls.clone();
        m.bodies = self.bodies.clone();
        m.bonds = self.bonds.clone();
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
        self.evaluate(self.step, true, None);
    }

    /// The state needed to continue exactly.
    pub fn snapshot(&self) -> Snapshot<D> {
        self.assert_settled("Simulation::snapshot");
        Snapshot {
            step: self.step,
            clock: self.clock,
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
        self.evaluate(self.step, true, None);
    }

    /// Set the external forces for the evaluations to come, keeping the current
    /// forces (a run resumed from a snapshot whose forces already include them).
    pub fn set_external_forces_from_now(&mut self, external: ExternalForces<D>) {
        self.external = external;
    }

    /// Add a force term ([`crate::forces::term`]) from now on, after those already
    /// added, and recompute the current forces with it.
    pub fn add_force_term(&mut self, term: Arc<dyn ForceTerm<D>>) {
        self.assert_settled("Simulation::add_force_term");
        self.terms.push(term);
        self.cells_current = false;
        self.stress_live = self.stress_wanted;
        self.evaluate(self.step, true, None);
    }

    /// Add walls ([`crate::walls`]) from now on: their force term after those already
    /// added, and the bounce-back after every drift; and recompute the current forces
    /// with them. The particles must all be outside the walls.
    pub fn set_walls(&mut self, walls: Arc<Walls<D>>) {
        self.walls = Some(walls.clone());
        self.solids.push(walls.clone());
        self.add_force_term(walls);
    }

    /// [`Simulation::set_walls`], keeping the current forces (a run resumed from a
    /// snapshot whose forces already include the walls').
    pub fn set_walls_from_now(&mut self, walls: Arc<Walls<D>>) {
        self.walls = Some(walls.clone());
        self.solids.push(walls.clone());
        self.terms.push(walls);
    }

    /// The walls, if any.
    pub fn walls(&self) -> Option<&Walls<D>> {
        self.walls.as_deref()
    }

    /// Add rigid bodies ([`crate::bodies`]) from now on: their force term after those
    /// already added, their integration with the fluid's, and the bounce-back after
    /// every drift; and recompute the current forces with them (and so the forces on
    /// the bodies). The particles must all be outside the bodies.
    pub fn set_bodies(&mut self, bodies: Arc<Bodies<D>>) {
        self.bodies = Some(bodies.clone());
        self.solids.push(bodies.clone());
        self.add_force_term(bodies);
    }

    /// [`Simulation::set_bodies`], keeping the current forces of the fluid; the
    /// bodies' own forces are recomputed from the state (a resumed run: the same
    /// noise and state give the same forces).
    pub fn set_bodies_from_now(&mut self, bodies: Arc<Bodies<D>>) {
        self.bodies = Some(bodies.clone());
        self.solids.push(bodies.clone());
        self.terms.push(bodies);
    }

    /// The rigid bodies, if any.
    pub fn bodies(&self) -> Option<&Bodies<D>> {
        self.bodies.as_deref()
    }

    /// Add bonds and angles ([`crate::forces::bonds`]) from now on: their force term
    /// after those already added; and recompute the current forces with them.
    pub fn set_bonds(&mut self, bonds: Arc<Bonds>) {
        self.bonds = Some(bonds.clone());
        self.add_force_term(bonds);
    }

    /// [`Simulation::set_bonds`], keeping the current forces (a run resumed from a
    /// snapshot whose forces already include the bonds').
    pub fn set_bonds_from_now(&mut self, bonds: Arc<Bonds>) {
        self.bonds = Some(bonds.clone());
        self.terms.push(bonds);
    }

    /// The bonds and angles, if any.
    pub fn bonds(&self) -> Option<&Bonds> {
        self.bonds.as_deref()
    }

    /// Add a force term from now on, keeping the current forces (a run resumed from a
    /// snapshot whose forces already include it).
    pub fn add_force_term_from_now(&mut self, term: Arc<dyn ForceTerm<D>>) {
        self.terms.push(term);
    }

    /// What a force term says went wrong in the last evaluation, if any (the first
    /// term that says so): the cause of forces that are not finite.
    pub fn term_failure(&self) -> Option<String> {
        self.terms.iter().find_map(|t| t.failure())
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

    /// Each particle's share of the virial of the last step that computed the virial,
    /// in storage order: `½ Σ_j r_ij ⊗ F_ij` (friction and noise as the impulses of
    /// the pair sweep divided by the sweep time, under `pair-split`), plus its share of
    /// the force terms' virial (bonds: [`ForceTerm::add_particle_stress`]), summing to
    /// the virial. Not divided by any volume. `None` unless requested.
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

    /// The simulated time: `step · dt`, counted from the last change of the time step
    /// ([`Clock`]).
    pub fn time(&self) -> f64 {
        self.clock.time_at(self.step, self.settings.timestep)
    }

    /// Where the time is counted from.
    pub fn clock(&self) -> Clock {
        self.clock
    }

    /// The clock of a continuation from now with another time step or shear rate: the
    /// time and the Lees–Edwards offset from here on are counted from this step's.
    pub fn clock_now(&self) -> Clock {
        Clock {
            step: self.step,
            time: self.time(),
            shear_offset: self.sim_box.shear_offset,
        }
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
        let integrator = self.settings.integrator;
        let done = integrator.step(self, want_virial, hold);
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
                for s in &self.solids {
                    s.kick(h);
                }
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
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::forces::term::TermInput;
    use crate::integrate::{SplitOrder, Stages};
    use crate::math::{Vect, D3};
    use crate::state::initial::random_particles;

    /// A force term written outside the core's own: a constant pull on type 1, and a
    /// harmonic potential `k/2 (y - L_y/2)²` on every particle whose energy and
    /// virial it reports.
    struct PullAndTrap {
        pull: Vect<3>,
        k: f64,
    }

    impl ForceTerm<D3> for PullAndTrap {
        fn add(
            &self,
            input: &TermInput<'_, D3>,
            forces: &mut [Vect<3>],
            _: &mut [Vect<3>],
            virial: Option<&mut ExactVirial>,
        ) {
            let p = input.particles;
            let mid = 0.5 * input.sim_box.lengths[1];
            let mut v = Virial::default();
            for i in 0..p.len() {
                if p.types[i] == 1 {
                    forces[i] += self.pull;
                }
                let dy = p.positions[i][1] - mid;
                forces[i][1] -= self.k * dy;
                v.potential_energy += 0.5 * self.k * dy * dy;
                v.conservative[1][1] -= dy * self.k * dy;
            }
            if let Some(total) = virial {
                total.add(&v);
            }
        }
    }

    /// A term added through the plug-in gives, step for step and to the bit, the run
    /// of the same force given as the built-in external forces; its energy and virial
    /// enter the thermo.
    #[test]
    fn a_force_term_plugs_in_beside_the_pair_forces() {
        let model = crate::forces::tests::model(3, 4.5, 1.0);
        let b = SimBox::<D3>::new(Vect([6.0, 6.0, 6.0]), [true; 3]);
        let p = random_particles(&model, &b, &[300, 348], 5);
        let settings = spinning_settings(0.5);
        let pull = Vect([0.3, 0.0, -0.1]);
        let mut built_in = Simulation::new(model.clone(), b.clone(), p.clone(), settings);
        built_in.set_external_forces(ExternalForces {
            per_type: vec![Vect([0.0; 3]), pull],
            poiseuille: 0.0,
        });
        let mut plugged = Simulation::new(model, b, p, settings);
        plugged.add_force_term(Arc::new(PullAndTrap { pull, k: 0.0 }));
        for _ in 0..30 {
            built_in.step(true).unwrap();
            plugged.step(true).unwrap();
        }
        let (a, b) = (built_in.snapshot(), plugged.snapshot());
        assert_eq!(
            (a.particles.positions, a.particles.velocities),
            (b.particles.positions, b.particles.velocities)
        );
        assert_eq!((a.forces, a.particles.tags), (b.forces, b.particles.tags));
        assert_eq!(built_in.thermo(), plugged.thermo());
        // With the trap on, its energy and its virial join the pair terms'.
        let pairs = *plugged.virial().unwrap();
        let k = 0.7;
        plugged.add_force_term(Arc::new(PullAndTrap {
            pull: Vect([0.0; 3]),
            k,
        }));
        let v = *plugged.virial().unwrap();
        let ys = plugged.particles.positions.iter().map(|x| x[1] - 3.0);
        let energy: f64 = ys.clone().map(|dy| 0.5 * k * dy * dy).sum();
        let yy: f64 = ys.map(|dy| -k * dy * dy).sum();
        let trap_energy = v.potential_energy - pairs.potential_energy;
        assert!((trap_energy - energy).abs() < 1e-9 * energy, "{trap_energy} {energy}");
        let trap_yy = v.conservative[1][1] - pairs.conservative[1][1];
        assert!((trap_yy - yy).abs() < 1e-9 * yy.abs(), "{trap_yy} {yy}");
        assert_eq!(v.conservative[0][0], pairs.conservative[0][0]);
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
